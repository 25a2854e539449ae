//! `plane`, `obstacle_distance`, `self_collision`: the distance entries, one set-based level
//! each (the clearance of the listed links' bodies from a plane, the obstacles, or each other)
//! with a one-sided twin that keeps a clearance beyond the activation threshold.

use super::{entry_common, raw_entry, Build, Entry, RawRole, Twin};
use crate::collision::Body;
use crate::config::collision::{half_space, Collision};
use crate::config::fields::{built, err, finite3, forbid, gains, nonneg, twin_gain, RawGain, R};
use crate::hierarchy::{Level, Role};
use crate::model::Model;
use crate::set_based::{Side, Thresholds};
use crate::task::distance::{Against, Distance};
use crate::task::{Target, Task};

/// Default soft-minimum length of a distance task [m].
///
/// With 5 mm, the levels below moving in the null space of one row could drive a second close
/// pair in while the closest one opened: the soft minimum's curvature (about 1/s) made one step's
/// first-order prediction wrong by a millimetre, step after step, and 6 of 10⁴ random rollouts
/// passed σ_s by more than a step (4 of them into the padding). With 1 cm, none of those six.
pub const DEFAULT_SMOOTHING: f64 = 0.01;

raw_entry! {
    /// A `plane` entry's keys.
    RawPlane {
        /// The links whose bodies keep away.
        pub(crate) links: Option<Vec<String>>,
        /// The plane's outward normal (its free side) and a point of it [m].
        pub(crate) normal: Option<[f64; 3]>,
        pub(crate) point: Option<[f64; 3]>,
        /// Soft-minimum length over the pairs [m].
        pub(crate) smoothing: Option<f64>,
        pub(crate) physical_min: Option<f64>,
        pub(crate) safety_min: Option<f64>,
        pub(crate) activation_min: Option<f64>,
        pub(crate) release_rate: Option<f64>,
        #[serde(default)]
        pub(crate) twin: bool,
        pub(crate) twin_gain: Option<f64>,
        pub(crate) twin_desired: Option<f64>,
    }
}

raw_entry! {
    /// An `obstacle_distance` entry's keys.
    RawObstacleDistance {
        /// The links whose bodies keep away.
        pub(crate) links: Option<Vec<String>>,
        /// Whether the live obstacles (`~/obstacles`) count (default true).
        pub(crate) live: Option<bool>,
        /// Soft-minimum length over the pairs [m].
        pub(crate) smoothing: Option<f64>,
        pub(crate) physical_min: Option<f64>,
        pub(crate) safety_min: Option<f64>,
        pub(crate) activation_min: Option<f64>,
        pub(crate) release_rate: Option<f64>,
        #[serde(default)]
        pub(crate) twin: bool,
        pub(crate) twin_gain: Option<f64>,
        pub(crate) twin_desired: Option<f64>,
    }
}

raw_entry! {
    /// A `self_collision` entry's keys.
    RawSelfCollision {
        /// Pairs of links, at least two joints apart.
        pub(crate) pairs: Option<Vec<[String; 2]>>,
        /// Soft-minimum length over the pairs [m].
        pub(crate) smoothing: Option<f64>,
        pub(crate) physical_min: Option<f64>,
        pub(crate) safety_min: Option<f64>,
        pub(crate) activation_min: Option<f64>,
        pub(crate) release_rate: Option<f64>,
        #[serde(default)]
        pub(crate) twin: bool,
        pub(crate) twin_gain: Option<f64>,
        pub(crate) twin_desired: Option<f64>,
    }
}

/// The keys every distance entry shares: its clearance thresholds and twin.
struct Clearance<'a> {
    name: &'a str,
    task: &'a str,
    role: RawRole,
    gain: &'a Option<RawGain>,
    smoothing: Option<f64>,
    physical_min: Option<f64>,
    safety_min: Option<f64>,
    activation_min: Option<f64>,
    release_rate: Option<f64>,
    twin: bool,
    twin_gain: Option<f64>,
    twin_desired: Option<f64>,
}

/// [`Clearance`] of a distance entry's struct.
macro_rules! clearance_of {
    ($l:expr) => {
        Clearance {
            name: &$l.name,
            task: &$l.task,
            role: $l.role,
            gain: &$l.gain,
            smoothing: $l.smoothing,
            physical_min: $l.physical_min,
            safety_min: $l.safety_min,
            activation_min: $l.activation_min,
            release_rate: $l.release_rate,
            twin: $l.twin,
            twin_gain: $l.twin_gain,
            twin_desired: $l.twin_desired,
        }
    };
}

/// The settable numbers of every distance entry.
macro_rules! distance_entry {
    () => {
        entry_common!(
            smoothing,
            physical_min,
            safety_min,
            activation_min,
            release_rate,
            twin_gain,
            twin_desired
        );
    };
}

impl Entry for RawPlane {
    distance_entry!();

    fn build(&self, b: &mut Build<'_>) -> R<()> {
        let c = clearance_of!(self);
        c.role_is_set_based(b)?;
        let what = b.what(&self.task);
        let bodies = bodies_of(links(&self.links, b.path, &what)?, b)?;
        let n = finite3(self.normal, b.path, "normal", &what)?;
        let p = finite3(self.point, b.path, "point", &what)?;
        let plane = Against::Plane(half_space(n, p, b.path)?);
        c.build(bodies, plane, b)
    }
}

impl Entry for RawObstacleDistance {
    distance_entry!();

    fn build(&self, b: &mut Build<'_>) -> R<()> {
        let c = clearance_of!(self);
        c.role_is_set_based(b)?;
        let what = b.what(&self.task);
        let bodies = bodies_of(links(&self.links, b.path, &what)?, b)?;
        let live = self.live.unwrap_or(true);
        let col = b.collision;
        if !live && col.obstacles.is_empty() {
            return Err(err(
                format!("{}.live", b.path),
                "is false and the configuration has no `obstacles:`: this task would have nothing to keep away from",
            ));
        }
        let obstacles = Against::Obstacles {
            fixed: col.obstacles.iter().map(|o| o.1).collect(),
            live,
            max_live: if live { col.max_obstacles } else { 0 },
        };
        c.build(bodies, obstacles, b)
    }
}

impl Entry for RawSelfCollision {
    distance_entry!();

    fn build(&self, b: &mut Build<'_>) -> R<()> {
        let c = clearance_of!(self);
        c.role_is_set_based(b)?;
        let path = b.path;
        let Some(pairs) = self.pairs.as_ref().filter(|p| !p.is_empty()) else {
            return Err(err(
                format!("{path}.pairs"),
                "is required and not empty: pairs of links, e.g. [[link_a, link_b]]",
            ));
        };
        let model: &Model = b.model;
        let mut bodies: Vec<Body> = Vec::new();
        let mut body_pairs = Vec::new();
        for (i, [a, bl]) in pairs.iter().enumerate() {
            let ppath = format!("{path}.pairs[{i}]");
            let (la, lb) = (
                model.chain_link(a).map_err(|m| err(&ppath, m))?.clone(),
                model.chain_link(bl).map_err(|m| err(&ppath, m))?.clone(),
            );
            if a == bl {
                return Err(err(&ppath, format!("[{a}, {bl}]: a link against itself")));
            }
            // Adjacent links touch at their joint by construction: a pair of them would be in
            // collision at every configuration.
            if la.frame.abs_diff(lb.frame) <= 1 {
                return Err(err(
                    &ppath,
                    format!(
                        "[{a}, {bl}]: adjacent links (at most one joint apart) always touch at their joint; choose links at least two joints apart"
                    ),
                ));
            }
            let ia = index_of(&mut bodies, a, &ppath, b)?;
            let ib = index_of(&mut bodies, bl, &ppath, b)?;
            for &x in &ia {
                for &y in &ib {
                    // The body nearer the tip first, so n̂ pushes it away from the other.
                    body_pairs.push(if la.frame >= lb.frame { (x, y) } else { (y, x) });
                }
            }
        }
        c.build(bodies, Against::Pairs(body_pairs), b)
    }
}

/// The indices in `bodies` of `link`'s bodies, added at the end the first time.
fn index_of(bodies: &mut Vec<Body>, link: &str, path: &str, b: &Build<'_>) -> R<Vec<usize>> {
    if let Some(first) = bodies.iter().position(|x| x.link == link) {
        return Ok((first..bodies.len())
            .filter(|&i| bodies[i].link == link)
            .collect());
    }
    let start = bodies.len();
    bodies.extend(bodies_of_at(
        &[link.to_string()],
        path,
        b.model,
        b.collision,
    )?);
    Ok((start..bodies.len()).collect())
}

/// `links:`, required and not empty.
fn links<'a>(links: &'a Option<Vec<String>>, path: &str, what: &str) -> R<&'a [String]> {
    match links {
        Some(v) if !v.is_empty() => Ok(v),
        Some(_) => Err(err(
            format!("{path}.links"),
            "is empty: list at least one link",
        )),
        None => Err(err(
            format!("{path}.links"),
            format!("is required for {what}: the links whose bodies keep away"),
        )),
    }
}

/// The bodies of the entry's `links`.
fn bodies_of(links: &[String], b: &Build<'_>) -> R<Vec<Body>> {
    bodies_of_at(links, &format!("{}.links", b.path), b.model, b.collision)
}

/// The bodies of `links` (at YAML path `path`), each link on the chain and with at least one
/// body.
fn bodies_of_at(links: &[String], path: &str, model: &Model, c: &Collision) -> R<Vec<Body>> {
    let mut out = Vec::new();
    for (i, link) in links.iter().enumerate() {
        let lpath = format!("{path}[{i}]");
        model.chain_link(link).map_err(|m| err(&lpath, m))?;
        let on = c.on_link(link);
        if on.is_empty() {
            return Err(err(
                &lpath,
                format!("link {link:?} has no collision body: add it under collision.links"),
            ));
        }
        if links[..i].contains(link) {
            return Err(err(&lpath, format!("link {link:?} is listed twice")));
        }
        out.extend(on);
    }
    Ok(out)
}

impl Clearance<'_> {
    fn role_is_set_based(&self, b: &Build<'_>) -> R<()> {
        if self.role == RawRole::SetBased {
            return Ok(());
        }
        Err(err(
            format!("{}.role", b.path),
            format!(
                "{:?}: a {} task is always set_based (with `twin: true` for its optimization twin)",
                self.role.name(),
                self.task
            ),
        ))
    }

    /// The set-based level keeping `bodies` at a clearance from `against`, and its twin.
    fn build(&self, bodies: Vec<Body>, against: Against, b: &mut Build<'_>) -> R<()> {
        let path = b.path;
        let smoothing = nonneg(
            self.smoothing,
            DEFAULT_SMOOTHING,
            &format!("{path}.smoothing"),
        )?;
        let gain = gains(self.gain, 1, 1.0, path, b.rate_hz)?[0];
        let Some(safety) = self.safety_min else {
            return Err(err(
                format!("{path}.safety_min"),
                "is required: the smallest clearance the task holds [m]",
            ));
        };
        let Some(activation) = self.activation_min else {
            return Err(err(
                format!("{path}.activation_min"),
                "is required: the clearance at which the task enters the hierarchy [m]",
            ));
        };
        // σ_m: the unpadded bodies touching.
        let physical = self.physical_min.unwrap_or(-b.collision.padding);
        let t = Thresholds::new(
            physical,
            f64::INFINITY,
            Some(Side { safety, activation }),
            None,
        )
        .and_then(|t| t.with_release_rate(self.release_rate.unwrap_or(0.0)))
        .map_err(|m| err(path, format!("{m} [m]")))?;
        let k = b.levels.len();
        // The broad phase reaches as far as the farthest threshold that acts: the twin's
        // clearance (checked below), else the activation threshold.
        let farthest = match self.twin_desired {
            Some(d) if self.twin && d.is_finite() => d.max(activation),
            _ if self.twin => activation + (activation - safety),
            _ => activation,
        };
        let task = Distance::new(bodies, against, smoothing, k).with_broad_phase(farthest);
        b.levels.push(built(
            Level::new(
                self.name,
                Task::Distance(task.clone()),
                Role::SetBased(t),
                gain,
            ),
            path,
        )?);
        if !self.twin {
            return forbid(
                path,
                "an entry without `twin: true`",
                &[
                    ("twin_gain", self.twin_gain.is_some()),
                    ("twin_desired", self.twin_desired.is_some()),
                ],
            );
        }
        // The twin keeps a clearance beyond the activation threshold, so that the set-based
        // task activates less (§III): by default as far again beyond it as the band is wide.
        let clearance = match self.twin_desired {
            Some(d) if d.is_finite() && d > activation => d,
            Some(d) => {
                return Err(err(
                    format!("{path}.twin_desired"),
                    format!("{d}: the twin's clearance must be a finite number above activation_min = {activation} [m]"),
                ))
            }
            None => activation + (activation - safety),
        };
        // Fading in over the distance from the clearance to the activation threshold.
        let twin = task
            .twin(clearance, clearance - activation)
            .map_err(|e| err(format!("{path}.twin_desired"), e.to_string()))?;
        b.twins.push(Twin {
            path: path.to_string(),
            name: format!("{}/twin", self.name),
            task: Task::Distance(twin),
            desired: Target::Scalar(clearance),
            gain: twin_gain(self.twin_gain, path, b.rate_hz)?,
            twin_of: k,
        });
        Ok(())
    }
}
