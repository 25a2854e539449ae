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
        // The elements of links hanging off it from moving joints, after its own.
        let mut hanging = Vec::new();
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
                    match swept(&robot, j, at, &chain_link.name) {
                        Ok(elements) => hanging.extend(elements),
                        Err(why) => out.off_chain.push(super::LeftOut {
                            link: j.child.link.clone(),
                            joint: j.name.clone(),
                            why,
                        }),
                    }
                }
            }
            k += 1;
        }
        let mut any = false;
        for (name, at) in &attached {
            let Some(l) = link(name) else { continue };
            let visual = l.collision.is_empty();
            for (o, g) in elements(l) {
                any = true;
                out.elements.push(super::UrdfElement {
                    chain_link: chain_link.name.clone(),
                    link: name.clone(),
                    link_from_shape: at * origin(o),
                    shape: shape_of(g),
                    visual,
                    sweep: None,
                });
            }
        }
        if !any {
            out.without_geometry.push(chain_link.name.clone());
        }
        out.elements.append(&mut hanging);
    }
    Ok(out)
}

/// A link's elements: its `<collision>` ones, or its `<visual>` ones where it has none.
fn elements(l: &urdf_rs::Link) -> Vec<(&urdf_rs::Pose, &urdf_rs::Geometry)> {
    if l.collision.is_empty() {
        l.visual.iter().map(|v| (&v.origin, &v.geometry)).collect()
    } else {
        l.collision
            .iter()
            .map(|c| (&c.origin, &c.geometry))
            .collect()
    }
}

/// Radians between two samples of a revolute joint off the chain, at most: a point 10 cm from
/// the axis leaves the sampled hull by at most 0.125 mm between them
/// ([`super::Sweep::sagitta`]).
const SWEEP_STEP: f64 = 0.1;

/// Samples of an off-chain subtree's joints together, at most.
const SWEEP_MAX_POSES: usize = 4096;

/// The values an off-chain joint is sampled at, or why it cannot be.
fn sweep_values(j: &urdf_rs::Joint) -> Result<Vec<f64>, String> {
    use urdf_rs::JointType as T;
    let (lo, hi) = (j.limit.lower, j.limit.upper);
    let limited = lo.is_finite() && hi.is_finite() && lo <= hi;
    match j.joint_type {
        T::Fixed => Ok(vec![0.0]),
        T::Prismatic if limited => Ok(if hi > lo { vec![lo, hi] } else { vec![lo] }),
        T::Revolute if limited => {
            let k = ((hi - lo) / SWEEP_STEP).ceil().max(1.0) as usize;
            Ok((0..=k)
                .map(|i| lo + (hi - lo) * i as f64 / k as f64)
                .collect())
        }
        T::Continuous => {
            let k = (std::f64::consts::TAU / SWEEP_STEP).ceil() as usize;
            Ok((0..k)
                .map(|i| std::f64::consts::TAU * i as f64 / k as f64)
                .collect())
        }
        _ => Err(format!(
            "its {} joint {} has no range to sweep",
            kind_name(&j.joint_type),
            j.name
        )),
    }
}

/// The motion of an off-chain joint at `v`, after its origin.
fn motion(j: &urdf_rs::Joint, v: f64) -> Isometry3<f64> {
    let axis = Vector3::from(j.axis.xyz.0);
    let Some(axis) = Unit::try_new(axis, 1e-9) else {
        return Isometry3::identity();
    };
    match j.joint_type {
        urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&axis, v),
        ),
        urdf_rs::JointType::Prismatic => Isometry3::from_parts(
            Translation3::from(axis.into_inner() * v),
            UnitQuaternion::identity(),
        ),
        _ => Isometry3::identity(),
    }
}

/// The joints of the subtree below `root`, parents before children: (joint, index of the joint
/// above; None for the root). A URDF is a tree; one that loops back is cut at as many joints as
/// it has.
fn subtree<'r>(
    robot: &'r urdf_rs::Robot,
    root: &'r urdf_rs::Joint,
) -> Vec<(&'r urdf_rs::Joint, Option<usize>)> {
    let mut tree = vec![(root, None)];
    let mut k = 0;
    while k < tree.len() && tree.len() <= robot.joints.len() {
        let below = &tree[k].0.child.link;
        for j in robot.joints.iter().filter(|j| &j.parent.link == below) {
            tree.push((j, Some(k)));
        }
        k += 1;
    }
    tree
}

/// The elements of the links below the off-chain moving joint `root` (a finger and what hangs
/// from it), whose parent is at `at` in the chain link's frame, with their poses over every
/// sample of the subtree's joints together ([`super::Sweep`]). A mimic joint follows its
/// joint; every other moving joint is sampled over its range. Err: why the subtree cannot be
/// bounded.
fn swept(
    robot: &urdf_rs::Robot,
    root: &urdf_rs::Joint,
    at: Isometry3<f64>,
    chain_link: &str,
) -> Result<Vec<super::UrdfElement>, String> {
    use urdf_rs::JointType as T;
    let tree = subtree(robot, root);
    let turns = |i: usize| matches!(tree[i].0.joint_type, T::Revolute | T::Continuous);
    // Per joint of the tree, found once: its child link and that link's elements, and the joint
    // of the tree it mimics, with (multiplier, offset).
    let child: Vec<Option<&urdf_rs::Link>> = tree
        .iter()
        .map(|(j, _)| robot.links.iter().find(|l| l.name == j.child.link))
        .collect();
    let shapes: Vec<Vec<(&urdf_rs::Pose, &urdf_rs::Geometry)>> = child
        .iter()
        .map(|l| l.map_or(Vec::new(), elements))
        .collect();
    let mimics: Vec<Option<(usize, f64, f64)>> = tree
        .iter()
        .map(|(j, _)| {
            let m = j.mimic.as_ref()?;
            let of = tree.iter().position(|(t, _)| t.name == m.joint)?;
            Some((of, m.multiplier.unwrap_or(1.0), m.offset.unwrap_or(0.0)))
        })
        .collect();
    // The independent moving joints, (index in the tree, samples).
    let mut free: Vec<(usize, Vec<f64>)> = Vec::new();
    for (i, (j, _)) in tree.iter().enumerate() {
        if !matches!(j.joint_type, T::Fixed) && mimics[i].is_none() {
            free.push((i, sweep_values(j)?));
        }
    }
    // The largest turn between two samples of each joint of the tree [rad]: a free revolute
    // joint's step, a mimic's the largest step of its joint times its multiplier, 0 for a
    // joint that does not turn (its motion between samples is a straight line, within the
    // hull). A continuous joint's samples are evenly round the circle.
    let step: Vec<f64> = (0..tree.len())
        .map(|i| {
            if !turns(i) {
                return 0.0;
            }
            let (of, times) = mimics[i].map_or((i, 1.0), |(of, m, _)| (of, m.abs()));
            let gap = free.iter().find(|(f, _)| *f == of).map_or(0.0, |(_, v)| {
                v.windows(2)
                    .map(|w| (w[1] - w[0]).abs())
                    .fold(0.0, f64::max)
            });
            times * gap
        })
        .collect();
    let count = free
        .iter()
        .try_fold(1usize, |n, (_, v)| n.checked_mul(v.len()))
        .filter(|&n| n <= SWEEP_MAX_POSES)
        .ok_or_else(|| {
            format!(
                "its {} moving joints have more than {SWEEP_MAX_POSES} samples together",
                free.len()
            )
        })?;
    // Per joint of the tree, per element of its child: the sampled poses.
    let mut poses: Vec<Vec<Vec<Isometry3<f64>>>> =
        shapes.iter().map(|e| vec![Vec::new(); e.len()]).collect();
    let mut pivots = Vec::new();
    let mut values: Vec<f64> = vec![0.0; tree.len()];
    let mut frames: Vec<Isometry3<f64>> = vec![Isometry3::identity(); tree.len()];
    for sample in 0..count {
        // The sample's value of each free joint (mixed radix), then of each mimic.
        let mut rest = sample;
        for (i, v) in &free {
            values[*i] = v[rest % v.len()];
            rest /= v.len();
        }
        for (i, (j, parent)) in tree.iter().enumerate() {
            if let Some((of, m, offset)) = mimics[i] {
                values[i] = m * values[of] + offset;
            }
            let joint_frame = parent.map_or(at, |p| frames[p]) * origin(&j.origin);
            if turns(i) {
                pivots.push(joint_frame.translation.vector);
            }
            frames[i] = joint_frame * motion(j, values[i]);
            for (e, (o, _)) in shapes[i].iter().enumerate() {
                poses[i][e].push(frames[i] * origin(o));
            }
        }
    }
    let centre = pivots.iter().sum::<Vector3<f64>>() / pivots.len().max(1) as f64;
    let spread = pivots
        .iter()
        .map(|p| (p - centre).norm())
        .fold(0.0, f64::max);
    let mut out = Vec::new();
    for (i, l) in child.iter().enumerate() {
        let Some(l) = l else { continue };
        // The joints from the root down to this one, and the turns of those that turn.
        let mut path = Vec::new();
        let mut up = Some(i);
        while let Some(u) = up {
            path.push(u);
            up = tree[u].1;
        }
        let turning: Vec<f64> = path.iter().map(|&u| step[u]).filter(|s| *s > 0.0).collect();
        for (e, (_, g)) in shapes[i].iter().enumerate() {
            // The samples of joints below or beside this link repeat its poses.
            let mut sampled: Vec<Isometry3<f64>> = Vec::new();
            for p in std::mem::take(&mut poses[i][e]) {
                if !sampled.contains(&p) {
                    sampled.push(p);
                }
            }
            out.push(super::UrdfElement {
                chain_link: chain_link.to_string(),
                link: l.name.clone(),
                link_from_shape: sampled[0],
                shape: shape_of(g),
                visual: l.collision.is_empty(),
                sweep: Some(super::Sweep {
                    poses: sampled,
                    joints: free
                        .iter()
                        .filter(|(f, _)| path.contains(f))
                        .map(|(f, v)| (tree[*f].0.name.clone(), v[0], v[v.len() - 1]))
                        .collect(),
                    step: turning.iter().copied().fold(0.0, f64::max),
                    revolute: turning.len(),
                    pivots: (centre, spread),
                }),
            });
        }
    }
    Ok(out)
}
