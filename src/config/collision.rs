//! The `collision:` and `obstacles:` sections: YAML → the arm's [`Body`]s and the fixed
//! [`Obstacle`]s (the distance entries that use them are `tasks/distance.rs`).

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::Deserialize;
use serde_saphyr::Spanned;

use super::fields::{err, finite3, forbid, nonneg, R};
use crate::collision::{Body, Capsule, Cuboid, HalfSpace, Obstacle};
use crate::model::Model;

/// The `collision:` section: bodies on links, and the live obstacle slots.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawCollision {
    /// Added to every body's radius [m] (default 0.01).
    pub(crate) padding: Option<f64>,
    /// Slots for live obstacles on `~/obstacles` (default 256).
    pub(crate) max_obstacles: Option<usize>,
    /// Link name → its bodies, in the link's frame.
    #[serde(default)]
    pub(crate) links: BTreeMap<String, Vec<RawShape>>,
}

/// A shape: a body of the arm (sphere, capsule) or an obstacle (also cylinder, box, plane).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawShape {
    /// An obstacle's name, for reports.
    pub(crate) name: Option<String>,
    pub(crate) shape: String,
    /// sphere, box [m].
    pub(crate) center: Option<[f64; 3]>,
    /// capsule, cylinder: the axis ends [m].
    pub(crate) from: Option<[f64; 3]>,
    pub(crate) to: Option<[f64; 3]>,
    /// sphere, capsule, cylinder [m].
    pub(crate) radius: Option<f64>,
    /// box: full sizes along its axes [m].
    pub(crate) size: Option<[f64; 3]>,
    /// box: orientation, fixed-axis roll-pitch-yaw as URDF [rad].
    pub(crate) rpy: Option<[f64; 3]>,
    /// plane: outward normal (free side), and a point of the plane [m].
    pub(crate) normal: Option<[f64; 3]>,
    pub(crate) point: Option<[f64; 3]>,
}

/// Default padding added to every body's radius [m].
pub const DEFAULT_PADDING: f64 = 0.01;
/// Default number of live obstacle slots.
pub const DEFAULT_MAX_OBSTACLES: usize = 256;
/// The validated collision model.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    /// Added to every radius [m].
    pub padding: f64,
    /// Slots for live obstacles.
    pub max_obstacles: usize,
    /// Every body of the arm, in the order of the YAML (links alphabetical, bodies in order).
    pub bodies: Vec<Body>,
    /// The fixed obstacles, with their names.
    pub obstacles: Vec<(String, Obstacle)>,
}

impl Collision {
    /// The bodies on link `link`.
    pub(crate) fn on_link(&self, link: &str) -> Vec<Body> {
        self.bodies
            .iter()
            .filter(|b| b.link == link)
            .cloned()
            .collect()
    }
}

fn radius(r: Option<f64>, path: &str, what: &str) -> R<f64> {
    match r {
        None => Err(err(
            format!("{path}.radius"),
            format!("is required for {what}"),
        )),
        Some(r) if r.is_finite() && r > 0.0 => Ok(r),
        Some(r) => Err(err(
            format!("{path}.radius"),
            format!("{r}: a radius must be a finite number > 0 [m]"),
        )),
    }
}

/// One shape. `body` allows only what an arm body may be (sphere, capsule).
fn shape(s: &RawShape, path: &str, body: bool) -> R<Obstacle> {
    let allowed = if body {
        "sphere, capsule"
    } else {
        "sphere, capsule, cylinder, box, plane"
    };
    let what = format!("a {}", s.shape);
    let keys = |k: &[&str]| -> R<()> {
        let present = [
            ("center", s.center.is_some()),
            ("from", s.from.is_some()),
            ("to", s.to.is_some()),
            ("radius", s.radius.is_some()),
            ("size", s.size.is_some()),
            ("rpy", s.rpy.is_some()),
            ("normal", s.normal.is_some()),
            ("point", s.point.is_some()),
            ("name", s.name.is_some() && body),
        ];
        let extra: Vec<(&str, bool)> = present
            .into_iter()
            .filter(|(name, _)| !k.contains(name))
            .collect();
        forbid(path, &what, &extra)
    };
    match s.shape.as_str() {
        "sphere" => {
            keys(&["center", "radius", "name"])?;
            Ok(Obstacle::Capsule(Capsule::sphere(
                finite3(s.center, path, "center", &what)?,
                radius(s.radius, path, &what)?,
            )))
        }
        "capsule" | "cylinder" if !body || s.shape == "capsule" => {
            keys(&["from", "to", "radius", "name"])?;
            let a = finite3(s.from, path, "from", &what)?;
            let b = finite3(s.to, path, "to", &what)?;
            if (a - b).norm() < 1e-9 {
                return Err(err(
                    format!("{path}.to"),
                    format!(
                        "{:?} is `from`: a degenerate {} (zero length); use a sphere",
                        s.to.unwrap_or_default(),
                        s.shape
                    ),
                ));
            }
            // A cylinder is taken as the capsule on its axis with its radius: the capsule
            // encloses it (its caps reach one radius beyond the cylinder's ends).
            Ok(Obstacle::Capsule(Capsule {
                a,
                b,
                radius: radius(s.radius, path, &what)?,
            }))
        }
        "box" if !body => {
            keys(&["center", "size", "rpy", "name"])?;
            let c = finite3(s.center, path, "center", &what)?;
            let size = finite3(s.size, path, "size", &what)?;
            if size.iter().any(|v| *v <= 0.0) {
                return Err(err(
                    format!("{path}.size"),
                    format!(
                        "{:?}: every size of a box must be > 0 [m]",
                        s.size.unwrap_or_default()
                    ),
                ));
            }
            let [r, p, y] = s.rpy.unwrap_or([0.0; 3]);
            if ![r, p, y].iter().all(|v| v.is_finite()) {
                return Err(err(
                    format!("{path}.rpy"),
                    format!("{:?}: must be finite [rad]", s.rpy.unwrap_or_default()),
                ));
            }
            Ok(Obstacle::Cuboid(Cuboid {
                pose: Isometry3::from_parts(
                    Translation3::from(c),
                    UnitQuaternion::from_euler_angles(r, p, y),
                ),
                half: size / 2.0,
            }))
        }
        "plane" if !body => {
            keys(&["normal", "point", "name"])?;
            let n = finite3(s.normal, path, "normal", &what)?;
            let point = finite3(s.point, path, "point", &what)?;
            Ok(Obstacle::HalfSpace(half_space(n, point, path)?))
        }
        other => Err(err(
            format!("{path}.shape"),
            format!("{other:?}: allowed shapes are {allowed}"),
        )),
    }
}

/// The half-space of a plane's outward normal `n` and a `point` of it.
pub(crate) fn half_space(n: Vector3<f64>, point: Vector3<f64>, path: &str) -> R<HalfSpace> {
    let Some(normal) = Unit::try_new(n, 1e-9) else {
        return Err(err(
            format!("{path}.normal"),
            format!(
                "[{}, {}, {}] has zero length: give the plane's outward normal",
                n.x, n.y, n.z
            ),
        ));
    };
    Ok(HalfSpace {
        offset: normal.dot(&point),
        normal,
    })
}

/// The `collision:` section `c` and the `obstacles:`.
pub(crate) fn collision(
    c: &RawCollision,
    fixed: &[Spanned<RawShape>],
    model: &Model,
) -> R<Collision> {
    let padding = nonneg(c.padding, DEFAULT_PADDING, "collision.padding")?;
    let max_obstacles = c.max_obstacles.unwrap_or(DEFAULT_MAX_OBSTACLES);
    if max_obstacles > 1024 {
        return Err(err(
            "collision.max_obstacles",
            format!(
                "{max_obstacles}: at most 1024 (each is checked against every body, every step)"
            ),
        ));
    }
    let mut bodies = Vec::new();
    for (link, shapes) in &c.links {
        let lpath = format!("collision.links.{link}");
        model.chain_link(link).map_err(|m| err(&lpath, m))?;
        if shapes.is_empty() {
            return Err(err(
                &lpath,
                "is empty: give the link at least one body, or remove it",
            ));
        }
        for (i, s) in shapes.iter().enumerate() {
            let path = format!("{lpath}[{i}]");
            let Obstacle::Capsule(capsule) = shape(s, &path, true)? else {
                unreachable!("shape(.., body = true) returns capsules only");
            };
            bodies.push(Body::on_link(model, link, capsule, padding).map_err(|m| err(&path, m))?);
        }
    }
    let mut obstacles = Vec::new();
    for (i, spanned) in fixed.iter().enumerate() {
        let path = format!("obstacles[{i}]");
        let s = &spanned.value;
        let o = shape(s, &path, false)
            .map_err(|e| e.at_line(spanned.referenced.line(), spanned.referenced.column()))?;
        obstacles.push((s.name.clone().unwrap_or_else(|| format!("obstacle {i}")), o));
    }
    Ok(Collision {
        padding,
        max_obstacles,
        bodies,
        obstacles,
    })
}
