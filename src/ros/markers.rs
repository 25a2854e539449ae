//! visualization_msgs/MarkerArray both ways: live obstacles in on `~/obstacles`, and the arm's
//! bodies and the obstacles out on `~/markers`, colored by their distance task's state.
//!
//! Markers in (`~/obstacles`), each keyed by (ns, id):
//! - SPHERE: `scale.x` is the diameter; a non-uniform scale is refused (an ellipsoid is not a
//!   sphere, and taking its largest axis would silently grow it).
//! - CUBE: a box, `scale` its sizes, `pose` its centre and orientation.
//! - CYLINDER: `scale.x` the diameter (`scale.y` equal), `scale.z` the height along the pose's
//!   z axis. Modelled as the capsule on its axis with its radius, which **encloses** it: the
//!   caps reach one radius beyond its ends (conservative, and a capsule's distance is exact
//!   and cheap).
//! - ADD/MODIFY put, DELETE removes, DELETEALL clears the live set (not the YAML obstacles).
//! - `header.frame_id` is any frame the caller can place in the base (the node: through TF,
//!   [`super::tf`]); empty is the base.
//!
//! A message is applied all or nothing: one bad marker refuses the whole array, with the
//! marker and the reason on `~/events`, and the previous set stays.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::msg::{Header, Point, Pose, RosDuration, Vector3Msg};
use crate::collision::{Capsule, Cuboid, Obstacle, Update};

/// [std_msgs/msg/ColorRGBA](https://github.com/ros2/common_interfaces/blob/rolling/std_msgs/msg/ColorRGBA.msg).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRgba {
    /// red 0..1
    pub r: f32,
    /// green 0..1
    pub g: f32,
    /// blue 0..1
    pub b: f32,
    /// alpha 0..1
    pub a: f32,
}

/// [sensor_msgs/msg/CompressedImage](https://github.com/ros2/common_interfaces/blob/rolling/sensor_msgs/msg/CompressedImage.msg)
/// (a Marker's texture; always empty here).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Header.
    pub header: Header,
    /// Format.
    #[serde(deserialize_with = "super::bounded::field::resource")]
    pub format: String,
    /// Bytes.
    #[serde(deserialize_with = "super::bounded::field::marker_bytes")]
    pub data: Vec<u8>,
}

/// [visualization_msgs/msg/UVCoordinate](https://github.com/ros2/common_interfaces/blob/rolling/visualization_msgs/msg/UVCoordinate.msg).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UvCoordinate {
    /// u
    pub u: f32,
    /// v
    pub v: f32,
}

/// [visualization_msgs/msg/MeshFile](https://github.com/ros2/common_interfaces/blob/rolling/visualization_msgs/msg/MeshFile.msg).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshFile {
    /// File name.
    #[serde(deserialize_with = "super::bounded::field::resource")]
    pub filename: String,
    /// Contents.
    #[serde(deserialize_with = "super::bounded::field::marker_bytes")]
    pub data: Vec<u8>,
}

/// [visualization_msgs/msg/Marker](https://github.com/ros2/common_interfaces/blob/jazzy/visualization_msgs/msg/Marker.msg),
/// Jazzy's fields in their order (CDR is positional).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// Frame and stamp.
    pub header: Header,
    /// Namespace.
    #[serde(deserialize_with = "super::bounded::field::ns")]
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// ARROW=0, CUBE=1, SPHERE=2, CYLINDER=3, ...
    #[serde(rename = "type")]
    pub marker_type: i32,
    /// ADD/MODIFY=0, DELETE=2, DELETEALL=3.
    pub action: i32,
    /// Pose of the shape.
    pub pose: Pose,
    /// Sizes [m].
    pub scale: Vector3Msg,
    /// Color.
    pub color: ColorRgba,
    /// 0: forever.
    pub lifetime: RosDuration,
    /// Re-transform every frame.
    pub frame_locked: bool,
    /// Points (line and list types).
    #[serde(deserialize_with = "super::bounded::field::marker_points")]
    pub points: Vec<Point>,
    /// Per-point colors.
    #[serde(deserialize_with = "super::bounded::field::marker_colors")]
    pub colors: Vec<ColorRgba>,
    /// Texture URI.
    #[serde(deserialize_with = "super::bounded::field::resource")]
    pub texture_resource: String,
    /// Texture.
    pub texture: CompressedImage,
    /// Texture coordinates.
    #[serde(deserialize_with = "super::bounded::field::marker_points")]
    pub uv_coordinates: Vec<UvCoordinate>,
    /// Text (TEXT_VIEW_FACING).
    #[serde(deserialize_with = "super::bounded::field::text")]
    pub text: String,
    /// Mesh URI.
    #[serde(deserialize_with = "super::bounded::field::resource")]
    pub mesh_resource: String,
    /// Mesh file.
    pub mesh_file: MeshFile,
    /// Use the mesh's materials.
    pub mesh_use_embedded_materials: bool,
}

/// [visualization_msgs/msg/MarkerArray](https://github.com/ros2/common_interfaces/blob/rolling/visualization_msgs/msg/MarkerArray.msg).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    /// Markers.
    #[serde(deserialize_with = "super::bounded::field::markers")]
    pub markers: Vec<Marker>,
}
impl ros2_client::Message for MarkerArray {}

/// Marker types and actions.
pub const CUBE: i32 = 1;
/// Sphere.
pub const SPHERE: i32 = 2;
/// Cylinder.
pub const CYLINDER: i32 = 3;
/// Add or modify.
pub const ADD: i32 = 0;
/// Delete one.
pub const DELETE: i32 = 2;
/// Delete all.
pub const DELETEALL: i32 = 3;

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// A marker of `~/obstacles` that is not an obstacle: which marker, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("marker {ns}/{id}: {why}")]
pub struct MarkerError {
    /// The marker's namespace.
    pub ns: String,
    /// Its id.
    pub id: i32,
    /// What is wrong with it.
    pub why: BadMarker,
}

/// What is wrong with a marker: its value and what is allowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BadMarker {
    /// A frame that cannot be placed in the base.
    #[error("{0}")]
    Frame(String),
    /// An action other than ADD/MODIFY, DELETE, DELETEALL.
    #[error("action {0}; allowed are ADD/MODIFY (0), DELETE (2), DELETEALL (3)")]
    Action(i32),
    /// A NaN or infinite pose entry.
    #[error(
        "pose position [{}, {}, {}] orientation [{}, {}, {}, {}] is not finite",
        .position[0], .position[1], .position[2],
        .orientation[0], .orientation[1], .orientation[2], .orientation[3]
    )]
    Pose {
        /// [x, y, z].
        position: [f64; 3],
        /// [x, y, z, w].
        orientation: [f64; 4],
    },
    /// A size that is not a finite number > 0.
    #[error("scale [{}, {}, {}]; every size must be a finite number > 0 [m]", .0[0], .0[1], .0[2])]
    Scale([f64; 3]),
    /// The zero quaternion on a shape whose orientation matters.
    #[error("orientation [0, 0, 0, 0] is not a rotation (identity is [0, 0, 0, 1])")]
    ZeroOrientation,
    /// A sphere whose three sizes differ.
    #[error(
        "SPHERE with non-uniform scale [{}, {}, {}]; a sphere's scale is its diameter on all three axes",
        .0[0], .0[1], .0[2]
    )]
    SphereScale([f64; 3]),
    /// An elliptic cylinder.
    #[error("CYLINDER with scale.x {x} ≠ scale.y {y}: only circular cylinders (scale.x = scale.y = the diameter)")]
    CylinderScale {
        /// scale.x.
        x: f64,
        /// scale.y.
        y: f64,
    },
    /// A marker type that is no obstacle shape.
    #[error("type {0}; allowed obstacle types are CUBE (1), SPHERE (2), CYLINDER (3)")]
    Type(i32),
}

/// The markers of one `~/obstacles` message as obstacle updates, or the first bad marker and
/// why (the whole message is then refused).
///
/// # Errors
/// [`MarkerError`], naming the marker (`ns/id`), its offending value and what is allowed.
pub fn obstacle_updates(
    msg: &MarkerArray,
    place: impl Fn(&Header) -> Result<Option<Isometry3<f64>>, String>,
) -> Result<Vec<Update>, MarkerError> {
    msg.markers
        .iter()
        .map(|m| {
            update(m, &place).map_err(|why| MarkerError {
                ns: m.ns.clone(),
                id: m.id,
                why,
            })
        })
        .collect()
}

/// `place` for markers given in the base frame only (or an empty frame_id).
pub fn base_only(base: &str) -> impl Fn(&Header) -> Result<Option<Isometry3<f64>>, String> + '_ {
    move |h: &Header| {
        let f = h.frame_id.trim_start_matches('/');
        if f.is_empty() || f == base {
            Ok(None)
        } else {
            Err(format!(
                "frame_id {:?}; obstacles are given in the base frame {base:?} (or an empty frame_id)",
                h.frame_id
            ))
        }
    }
}

fn update(
    m: &Marker,
    place: &impl Fn(&Header) -> Result<Option<Isometry3<f64>>, String>,
) -> Result<Update, BadMarker> {
    match m.action {
        DELETE => {
            return Ok(Update::Delete {
                ns: m.ns.clone(),
                id: m.id,
            })
        }
        DELETEALL => return Ok(Update::DeleteAll),
        ADD => {}
        other => return Err(BadMarker::Action(other)),
    }
    let base_from_marker = place(&m.header).map_err(BadMarker::Frame)?;
    let p = &m.pose.position;
    let o = &m.pose.orientation;
    if !finite(&[p.x, p.y, p.z, o.x, o.y, o.z, o.w]) {
        return Err(BadMarker::Pose {
            position: [p.x, p.y, p.z],
            orientation: [o.x, o.y, o.z, o.w],
        });
    }
    let s = m.scale;
    let scale = [s.x, s.y, s.z];
    if !(finite(&scale) && s.x > 0.0 && s.y > 0.0 && s.z > 0.0) {
        return Err(BadMarker::Scale(scale));
    }
    let q = nalgebra::Quaternion::new(o.w, o.x, o.y, o.z);
    let rotation = if q.norm() > 1e-9 {
        UnitQuaternion::from_quaternion(q)
    } else if m.marker_type == SPHERE {
        // A sphere's orientation does not matter; rviz draws a zero quaternion as identity.
        UnitQuaternion::identity()
    } else {
        return Err(BadMarker::ZeroOrientation);
    };
    // In the base frame.
    let (center, rotation) = match base_from_marker {
        None => (Vector3::new(p.x, p.y, p.z), rotation),
        Some(t) => (
            t.transform_point(&nalgebra::Point3::new(p.x, p.y, p.z))
                .coords,
            t.rotation * rotation,
        ),
    };
    let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(b.abs());
    let obstacle = match m.marker_type {
        SPHERE => {
            if !(same(s.x, s.y) && same(s.x, s.z)) {
                return Err(BadMarker::SphereScale(scale));
            }
            Obstacle::Capsule(Capsule::sphere(center, s.x / 2.0))
        }
        CUBE => Obstacle::Cuboid(Cuboid {
            pose: Isometry3::from_parts(Translation3::from(center), rotation),
            half: Vector3::new(s.x, s.y, s.z) / 2.0,
        }),
        CYLINDER => {
            if !same(s.x, s.y) {
                return Err(BadMarker::CylinderScale { x: s.x, y: s.y });
            }
            let axis = rotation * Vector3::z() * (s.z / 2.0);
            Obstacle::Capsule(Capsule {
                a: center - axis,
                b: center + axis,
                radius: s.x / 2.0,
            })
        }
        other => return Err(BadMarker::Type(other)),
    };
    Ok(Update::Put {
        ns: m.ns.clone(),
        id: m.id,
        obstacle,
    })
}

/// The state a marker is drawn in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Shade {
    /// No distance task in band.
    Inactive,
    /// Within the activation threshold, not yet in the hierarchy.
    InBand,
    /// In the hierarchy, holding its safety threshold.
    Active,
}

impl Shade {
    fn color(self) -> ColorRgba {
        match self {
            Shade::Inactive => ColorRgba {
                r: 0.2,
                g: 0.7,
                b: 0.3,
                a: 0.4,
            },
            Shade::InBand => ColorRgba {
                r: 1.0,
                g: 0.75,
                b: 0.0,
                a: 0.6,
            },
            Shade::Active => ColorRgba {
                r: 0.9,
                g: 0.1,
                b: 0.1,
                a: 0.8,
            },
        }
    }
}

/// Appends the markers of `shape` (ns, ids from `*id`) to `out`. A capsule is drawn as a
/// cylinder and two spheres (rviz has no capsule).
pub fn shape_markers(
    shape: &Obstacle,
    ns: &str,
    id: &mut i32,
    shade: Shade,
    header: &Header,
    out: &mut Vec<Marker>,
) {
    let mut push = |marker_type: i32, pose: Isometry3<f64>, scale: Vector3<f64>| {
        out.push(Marker {
            header: header.clone(),
            ns: ns.to_string(),
            id: *id,
            marker_type,
            action: ADD,
            pose: Pose::from_isometry(&pose),
            scale: Vector3Msg {
                x: scale.x,
                y: scale.y,
                z: scale.z,
            },
            color: shade.color(),
            ..Default::default()
        });
        *id += 1;
    };
    let at =
        |p: Vector3<f64>| Isometry3::from_parts(Translation3::from(p), UnitQuaternion::identity());
    match shape {
        Obstacle::Capsule(c) => {
            let d = 2.0 * c.radius;
            push(SPHERE, at(c.a), Vector3::new(d, d, d));
            let axis = c.b - c.a;
            if axis.norm() > 1e-9 {
                push(SPHERE, at(c.b), Vector3::new(d, d, d));
                let rot =
                    UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
                        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0)
                    });
                push(
                    CYLINDER,
                    Isometry3::from_parts(Translation3::from((c.a + c.b) / 2.0), rot),
                    Vector3::new(d, d, axis.norm()),
                );
            }
        }
        Obstacle::Cuboid(b) => push(CUBE, b.pose, 2.0 * b.half),
        Obstacle::HalfSpace(h) => {
            // A 2 m square slab, 2 mm thick, just below the plane.
            let n = h.normal.into_inner();
            let rot = UnitQuaternion::rotation_between(&Vector3::z(), &n).unwrap_or_else(|| {
                UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0)
            });
            push(
                CUBE,
                Isometry3::from_parts(Translation3::from(n * (h.offset - 0.001)), rot),
                Vector3::new(2.0, 2.0, 0.002),
            );
        }
    }
}

/// What `~/markers` draws and `/diagnostics` names for the distance levels of one hierarchy:
/// built off the control thread with the hierarchy, and used by the publisher thread with the
/// configuration of the status report (its own kinematics: the control thread only copies q).
#[derive(Debug, Clone)]
pub struct Scene {
    model: crate::Model,
    data: crate::model::Data,
    /// Every body of the arm.
    bodies: Vec<crate::collision::Body>,
    /// The YAML obstacles, with their names.
    fixed: Vec<(String, Obstacle)>,
    levels: Vec<SceneLevel>,
}

/// A distance level of the hierarchy.
#[derive(Debug, Clone)]
struct SceneLevel {
    /// Its index in the hierarchy.
    level: usize,
    /// Its bodies' indices in [`Scene::bodies`].
    bodies: Vec<usize>,
    /// Its plane, if it is a plane task.
    plane: Option<crate::collision::HalfSpace>,
}

/// The state of level `k` in a status report.
fn shade(active: &[bool], in_band: &[bool], k: usize) -> Shade {
    if active.get(k).copied().unwrap_or(false) {
        Shade::Active
    } else if in_band.get(k).copied().unwrap_or(false) {
        Shade::InBand
    } else {
        Shade::Inactive
    }
}

impl Scene {
    /// The scene of a validated configuration.
    pub fn new(cfg: &crate::config::Config) -> Self {
        use crate::task::distance::Against;
        let bodies = cfg.collision.bodies.clone();
        let levels = cfg
            .hierarchy
            .distance_levels()
            .map(|(k, d)| SceneLevel {
                level: k,
                bodies: d
                    .bodies()
                    .iter()
                    .map(|b| bodies.iter().position(|x| x == b).unwrap_or(usize::MAX))
                    .collect(),
                plane: match d.against() {
                    Against::Plane(h) => Some(*h),
                    _ => None,
                },
            })
            .collect();
        Self {
            data: cfg.model.data(),
            model: cfg.model.clone(),
            bodies,
            fixed: cfg.collision.obstacles.clone(),
            levels,
        }
    }

    /// Whether there is anything to draw.
    pub fn is_empty(&self) -> bool {
        self.bodies.is_empty() && self.fixed.is_empty() && self.levels.is_empty()
    }

    /// Whether level `k` is a distance task.
    pub fn is_distance(&self, k: usize) -> bool {
        self.levels.iter().any(|l| l.level == k)
    }

    /// What the closest pair of level `k` is, in words: "<link> to <other> at <d> m".
    pub fn witness(
        &self,
        k: usize,
        closest: &crate::task::distance::Closest,
        live: &[(String, i32, Obstacle)],
    ) -> Option<(String, String)> {
        use crate::task::distance::Other;
        let l = self.levels.iter().find(|l| l.level == k)?;
        let body = |i: usize| {
            l.bodies
                .get(i)
                .and_then(|&b| self.bodies.get(b))
                .map_or_else(|| format!("body {i}"), |b| b.link.clone())
        };
        let other = match closest.other {
            Other::Plane => "the plane".to_string(),
            Other::Fixed(j) => self.fixed.get(j).map_or_else(
                || format!("obstacle {j}"),
                |o| format!("obstacle {:?}", o.0),
            ),
            Other::Live(j) => live.get(j).map_or_else(
                || format!("live obstacle {j}"),
                |e| format!("marker {}/{}", e.0, e.1),
            ),
            Other::Body(j) => body(j),
        };
        Some((body(closest.body), other))
    }

    /// `~/markers`: a DELETEALL (so removed obstacles disappear), then every body at `q` and
    /// every obstacle, each shaded by the state of the distance level whose closest pair it is
    /// in (the worst, if several).
    #[allow(clippy::too_many_arguments)]
    pub fn markers(
        &mut self,
        q: &[f64],
        active: &[bool],
        in_band: &[bool],
        closest: &[Option<crate::task::distance::Closest>],
        live: &[(String, i32, Obstacle)],
        header: &Header,
    ) -> MarkerArray {
        use crate::task::distance::Other;
        let mut body_shade = vec![Shade::Inactive; self.bodies.len()];
        let mut fixed_shade = vec![Shade::Inactive; self.fixed.len()];
        let mut live_shade = vec![Shade::Inactive; live.len()];
        let mut planes = Vec::new();
        for l in &self.levels {
            let s = shade(active, in_band, l.level);
            if let Some(h) = l.plane {
                planes.push((h, s));
            }
            let Some(c) = closest.get(l.level).copied().flatten() else {
                continue;
            };
            let mut mark = |i: usize| {
                if let Some(b) = l.bodies.get(i).and_then(|&b| body_shade.get_mut(b)) {
                    *b = (*b).max(s);
                }
            };
            mark(c.body);
            match c.other {
                Other::Body(j) => mark(j),
                Other::Fixed(j) => {
                    if let Some(f) = fixed_shade.get_mut(j) {
                        *f = (*f).max(s);
                    }
                }
                Other::Live(j) => {
                    if let Some(f) = live_shade.get_mut(j) {
                        *f = (*f).max(s);
                    }
                }
                Other::Plane => {}
            }
        }
        let mut out = vec![Marker {
            header: header.clone(),
            action: DELETEALL,
            ..Default::default()
        }];
        if q.len() == self.model.dof() && q.iter().all(|v| v.is_finite()) {
            crate::model::forward_kinematics(&self.model, &mut self.data, q);
            let mut id = 0;
            for (b, s) in self.bodies.iter().zip(&body_shade) {
                let c = Obstacle::Capsule(b.world(&self.data));
                shape_markers(&c, "setik/bodies", &mut id, *s, header, &mut out);
            }
        }
        let mut id = 0;
        for ((_, o), s) in self.fixed.iter().zip(&fixed_shade) {
            shape_markers(o, "setik/obstacles", &mut id, *s, header, &mut out);
        }
        for (h, s) in planes {
            shape_markers(
                &Obstacle::HalfSpace(h),
                "setik/planes",
                &mut id,
                s,
                header,
                &mut out,
            );
        }
        let mut id = 0;
        for ((_, _, o), s) in live.iter().zip(&live_shade) {
            shape_markers(o, "setik/live_obstacles", &mut id, *s, header, &mut out);
        }
        MarkerArray { markers: out }
    }
}

#[cfg(test)]
mod tests {
    use super::super::msg::Quaternion;
    use super::*;

    const BASE: &str = "j2s7s300_link_base";

    fn marker(marker_type: i32, scale: [f64; 3]) -> Marker {
        Marker {
            header: Header {
                frame_id: BASE.into(),
                ..Default::default()
            },
            ns: "scene".into(),
            id: 7,
            marker_type,
            action: ADD,
            pose: Pose {
                position: Point {
                    x: 0.4,
                    y: -0.1,
                    z: 0.5,
                },
                orientation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                },
            },
            scale: Vector3Msg {
                x: scale[0],
                y: scale[1],
                z: scale[2],
            },
            ..Default::default()
        }
    }

    fn one(m: Marker) -> Result<Update, MarkerError> {
        obstacle_updates(&MarkerArray { markers: vec![m] }, base_only(BASE))
            .map(|mut v| v.remove(0))
    }

    fn put(m: Marker) -> Obstacle {
        match one(m) {
            Ok(Update::Put { obstacle, .. }) => obstacle,
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn shapes_are_read_as_the_markers_define_them() {
        // SPHERE: scale is the diameter.
        let Obstacle::Capsule(s) = put(marker(SPHERE, [0.1; 3])) else {
            panic!()
        };
        assert_eq!(
            (s.a, s.b, s.radius),
            (Vector3::new(0.4, -0.1, 0.5), s.a, 0.05)
        );
        // CUBE: the half sizes, at the pose.
        let Obstacle::Cuboid(b) = put(marker(CUBE, [0.2, 0.4, 0.6])) else {
            panic!()
        };
        assert_eq!(b.half, Vector3::new(0.1, 0.2, 0.3));
        // CYLINDER along the pose's z, turned 90° about x: its axis is along −y; the capsule
        // has the cylinder's radius and axis, so it encloses it.
        let mut m = marker(CYLINDER, [0.1, 0.1, 0.3]);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        m.pose.orientation = Quaternion {
            x: h,
            y: 0.0,
            z: 0.0,
            w: h,
        };
        let Obstacle::Capsule(c) = put(m) else {
            panic!()
        };
        assert!((c.radius - 0.05).abs() < 1e-12);
        assert!((c.a - Vector3::new(0.4, 0.05, 0.5)).norm() < 1e-12, "{c:?}");
        assert!(
            (c.b - Vector3::new(0.4, -0.25, 0.5)).norm() < 1e-12,
            "{c:?}"
        );
        // An empty frame is the base frame; DELETE and DELETEALL.
        let mut m = marker(SPHERE, [0.1; 3]);
        m.header.frame_id.clear();
        assert!(one(m).is_ok());
        let mut m = marker(SPHERE, [0.1; 3]);
        m.action = DELETE;
        assert_eq!(
            one(m),
            Ok(Update::Delete {
                ns: "scene".into(),
                id: 7
            })
        );
        let mut m = marker(0, [0.0; 3]);
        m.action = DELETEALL;
        assert_eq!(one(m), Ok(Update::DeleteAll));
    }

    #[track_caller]
    fn refused(m: Marker, parts: &[&str]) {
        let e = one(m).expect_err("refused").to_string();
        assert!(e.contains("marker scene/7"), "{e}");
        for p in parts {
            assert!(e.contains(p), "{p:?} not in {e}");
        }
    }

    #[test]
    fn bad_markers_are_refused_with_the_marker_the_value_and_what_is_allowed() {
        refused(marker(SPHERE, [0.1, 0.2, 0.1]), &["non-uniform", "0.2"]);
        refused(marker(SPHERE, [0.0; 3]), &["scale", "> 0"]);
        refused(marker(CUBE, [0.1, -0.2, 0.1]), &["-0.2", "> 0"]);
        refused(marker(CYLINDER, [0.1, 0.2, 0.3]), &["scale.y", "circular"]);
        refused(
            marker(0, [0.1; 3]),
            &["type 0", "CUBE (1), SPHERE (2), CYLINDER (3)"],
        );
        let mut m = marker(SPHERE, [0.1; 3]);
        m.pose.position.y = f64::NAN;
        refused(m, &["pose", "NaN", "not finite"]);
        let mut m = marker(SPHERE, [0.1; 3]);
        m.header.frame_id = "world".into();
        refused(m, &["\"world\"", BASE]);
        let mut m = marker(SPHERE, [0.1; 3]);
        m.action = 1;
        refused(m, &["action 1", "DELETEALL (3)"]);
        let mut m = marker(CUBE, [0.1; 3]);
        m.pose.orientation.w = 0.0;
        refused(m, &["[0, 0, 0, 0]", "identity"]);
        // One bad marker refuses the whole message.
        let good = marker(SPHERE, [0.1; 3]);
        let bad = marker(SPHERE, [0.1, 0.2, 0.1]);
        assert!(obstacle_updates(
            &MarkerArray {
                markers: vec![good, bad]
            },
            base_only(BASE)
        )
        .is_err());
    }
}
