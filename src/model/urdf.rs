//! urdf-rs → [`Model`]. The only file that names `urdf_rs`.

use std::collections::HashMap;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use super::ModelError;
use super::{ChainLink, Joint, JointKind, Model};

/// URDF `origin` (xyz + fixed-axis roll-pitch-yaw, R = Rz(y)·Ry(p)·Rx(r)) as an isometry.
fn origin(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = pose.xyz.0;
    let [r, p, yaw] = pose.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        // nalgebra's from_euler_angles applies roll, then pitch, then yaw about fixed axes:
        // exactly URDF's convention.
        UnitQuaternion::from_euler_angles(r, p, yaw),
    )
}

fn kind_name(t: &urdf_rs::JointType) -> &'static str {
    match t {
        urdf_rs::JointType::Revolute => "revolute",
        urdf_rs::JointType::Continuous => "continuous",
        urdf_rs::JointType::Prismatic => "prismatic",
        urdf_rs::JointType::Fixed => "fixed",
        urdf_rs::JointType::Floating => "floating",
        urdf_rs::JointType::Planar => "planar",
        urdf_rs::JointType::Spherical => "spherical",
    }
}

pub(super) fn chain_from_str(
    text: &str,
    source_name: &str,
    base: &str,
    tip: &str,
) -> Result<Model, ModelError> {
    let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::Parse {
        source_name: source_name.to_string(),
        message: e.to_string(),
    })?;
    let links: Vec<String> = robot.links.iter().map(|l| l.name.clone()).collect();
    for (name, role) in [(base, "base"), (tip, "tip")] {
        if !links.iter().any(|l| l == name) {
            return Err(ModelError::UnknownLink {
                name: name.to_string(),
                role,
                available: links.clone(),
            });
        }
    }
    let chain = chain_joints(&robot, base, tip)?;

    let mut joints = Vec::new();
    let mut chain_links = vec![ChainLink {
        name: base.to_string(),
        frame: 0,
        frame_from_link: Isometry3::identity(),
    }];
    // Fixed transforms accumulated since the last moving joint (or the base).
    let mut pending = Isometry3::identity();
    for j in chain {
        let placement = pending * origin(&j.origin);
        for v in j.origin.xyz.0.iter().chain(j.origin.rpy.0.iter()) {
            if !v.is_finite() {
                return Err(ModelError::InvalidJoint {
                    joint: j.name.clone(),
                    message: format!("origin has a non-finite value {v}"),
                });
            }
        }
        let kind = match j.joint_type {
            urdf_rs::JointType::Fixed => {
                pending = placement;
                chain_links.push(ChainLink {
                    name: j.child.link.clone(),
                    frame: joints.len(),
                    frame_from_link: pending,
                });
                continue;
            }
            urdf_rs::JointType::Revolute => JointKind::Revolute,
            urdf_rs::JointType::Continuous => JointKind::Continuous,
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            ref other => {
                return Err(ModelError::UnsupportedJoint {
                    joint: j.name.clone(),
                    kind: kind_name(other),
                })
            }
        };
        joints.push(moving_joint(j, kind, placement)?);
        chain_links.push(ChainLink {
            name: j.child.link.clone(),
            frame: joints.len(),
            frame_from_link: Isometry3::identity(),
        });
        pending = Isometry3::identity();
    }
    if joints.is_empty() {
        return Err(ModelError::NoJoints {
            base: base.to_string(),
            tip: tip.to_string(),
        });
    }
    Ok(Model {
        base: base.to_string(),
        tip: tip.to_string(),
        joints,
        last_from_tip: pending,
        links,
        chain_links,
        tool: None,
    })
}

/// The joints from `base` to `tip`, in order. Branches off the chain are never visited, so
/// they are ignored.
fn chain_joints<'a>(
    robot: &'a urdf_rs::Robot,
    base: &str,
    tip: &str,
) -> Result<Vec<&'a urdf_rs::Joint>, ModelError> {
    // child link -> the joint that has it as child.
    let mut parent_joint: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
    for j in &robot.joints {
        if let Some(other) = parent_joint.insert(j.child.link.as_str(), j) {
            return Err(ModelError::Tree(format!(
                "link {:?} is the child of two joints, {:?} and {:?}",
                j.child.link, other.name, j.name
            )));
        }
    }

    // Walk from the tip up to the base.
    let mut chain: Vec<&urdf_rs::Joint> = Vec::new();
    let mut ancestors = vec![tip.to_string()];
    let mut link = tip;
    while link != base {
        let Some(j) = parent_joint.get(link) else {
            return Err(ModelError::NoChain {
                base: base.to_string(),
                tip: tip.to_string(),
                tip_ancestors: ancestors,
            });
        };
        if chain.len() > robot.joints.len() {
            return Err(ModelError::Tree(format!("cycle through link {link:?}")));
        }
        chain.push(j);
        link = j.parent.link.as_str();
        ancestors.push(link.to_string());
    }
    chain.reverse();
    Ok(chain)
}

/// A moving joint of the chain: its axis (a unit vector), position limits (none for a
/// continuous joint) and velocity limit (infinite when the URDF gives none).
fn moving_joint(
    j: &urdf_rs::Joint,
    kind: JointKind,
    placement: Isometry3<f64>,
) -> Result<Joint, ModelError> {
    let axis = Vector3::from(j.axis.xyz.0);
    let Some(axis) = Unit::try_new(axis, 1e-9).filter(|a| a.iter().all(|v| v.is_finite())) else {
        return Err(ModelError::InvalidJoint {
            joint: j.name.clone(),
            message: format!(
                "axis {:?} has zero length or is not finite; a unit (or non-zero) vector is required",
                j.axis.xyz.0
            ),
        });
    };
    let (lower, upper) = match kind {
        JointKind::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
        _ => {
            let (lo, hi) = (j.limit.lower, j.limit.upper);
            if lo.is_nan() || hi.is_nan() || lo >= hi {
                return Err(ModelError::InvalidJoint {
                    joint: j.name.clone(),
                    message: format!(
                        "position limits lower={lo} upper={hi}: lower must be below upper \
                         (a {} joint needs <limit lower=.. upper=..>)",
                        kind_name(&j.joint_type)
                    ),
                });
            }
            (lo, hi)
        }
    };
    let v = j.limit.velocity;
    let velocity_limit = if v.is_finite() && v > 0.0 {
        v
    } else {
        f64::INFINITY
    };
    Ok(Joint {
        name: j.name.clone(),
        kind,
        parent_from_joint: placement,
        axis,
        lower,
        upper,
        velocity_limit,
    })
}

/// A shape of a URDF `<collision>` or `<visual>` element, in the element's own frame.
fn shape_of(g: &urdf_rs::Geometry) -> super::UrdfShape {
    use super::UrdfShape as S;
    match g {
        urdf_rs::Geometry::Box { size } => S::Box { size: size.0 },
        urdf_rs::Geometry::Cylinder { radius, length } => S::Cylinder {
            radius: *radius,
            length: *length,
        },
        urdf_rs::Geometry::Capsule { radius, length } => S::Capsule {
            radius: *radius,
            length: *length,
        },
        urdf_rs::Geometry::Sphere { radius } => S::Sphere { radius: *radius },
        urdf_rs::Geometry::Mesh { filename, scale } => S::Mesh {
            filename: filename.clone(),
            scale: scale.map(|s| s.0).unwrap_or([1.0; 3]),
        },
    }
}

/// The geometry of the chain's links ([`super::Model::urdf_geometry`]): each chain link's own
/// elements and those of the links fixed to it off the chain (a UR's `base_link_inertia`, a
/// flange), placed in the chain link's frame; `<collision>` where a link has it, else
/// `<visual>`.
pub(super) fn geometry_from_str(
    model: &Model,
    text: &str,
    source_name: &str,
) -> Result<super::UrdfGeometry, ModelError> {
    let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::Parse {
        source_name: source_name.to_string(),
        message: e.to_string(),
    })?;
    let on_chain = |name: &str| model.chain_links.iter().any(|l| l.name == name);
    let link = |name: &str| robot.links.iter().find(|l| l.name == name);
    let mut out = super::UrdfGeometry::default();
    for chain_link in &model.chain_links {
        // The links rigidly attached to this one (itself first), each in its frame.
        let mut attached = vec![(chain_link.name.clone(), Isometry3::identity())];
        let mut k = 0;
        while k < attached.len() {
            let (parent, at) = attached[k].clone();
            for j in robot.joints.iter().filter(|j| j.parent.link == parent) {
                if on_chain(&j.child.link) {
                    continue;
                }
                if matches!(j.joint_type, urdf_rs::JointType::Fixed) {
                    attached.push((j.child.link.clone(), at * origin(&j.origin)));
                } else {
                    out.off_chain.push((j.child.link.clone(), j.name.clone()));
                }
            }
            k += 1;
        }
        let mut any = false;
        for (name, at) in &attached {
            let Some(l) = link(name) else { continue };
            let (elements, visual): (Vec<_>, bool) = if l.collision.is_empty() {
                (
                    l.visual.iter().map(|v| (&v.origin, &v.geometry)).collect(),
                    true,
                )
            } else {
                (
                    l.collision
                        .iter()
                        .map(|c| (&c.origin, &c.geometry))
                        .collect(),
                    false,
                )
            };
            for (o, g) in elements {
                any = true;
                out.elements.push(super::UrdfElement {
                    chain_link: chain_link.name.clone(),
                    link: name.clone(),
                    link_from_shape: at * origin(o),
                    shape: shape_of(g),
                    visual,
                });
            }
        }
        if !any {
            out.without_geometry.push(chain_link.name.clone());
        }
    }
    Ok(out)
}
