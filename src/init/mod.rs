//! `setik init`: a commented configuration to start from, written from a URDF alone.
//!
//! What MoveIt's Setup Assistant does for a planner, for this controller:
//! - joint-limit thresholds from the URDF's limits and the arm's speed ([`margins`]);
//! - collision bodies from the URDF's own `<collision>` (else `<visual>`) geometry: spheres
//!   and capsules as they are, cylinders as the capsule that encloses them, boxes and meshes as
//!   fitted enclosing capsules ([`fit`], [`mesh`]);
//! - self-collision pairs as the Setup Assistant chooses its allowed-collision matrix, and the
//!   manipulability thresholds and the home from seeded random configurations ([`sample`]);
//! - written out with a comment for every number ([`render`]).
//!
//! Setup-time code: it allocates freely and never runs in the control loop.

mod error;
pub(crate) mod fit;
pub mod mesh;
mod render;
mod sample;

use std::path::{Path, PathBuf};

pub use error::InitError;
pub use mesh::Packages;

use crate::collision::Capsule;
use crate::model::{JointKind, Model};

/// What `setik init` is asked for.
#[derive(Debug, Clone)]
pub struct InitOptions {
    /// The URDF file.
    pub urdf: PathBuf,
    /// The chain's base link.
    pub base: String,
    /// The chain's tip link.
    pub tip: String,
    /// Where `package://` URIs point.
    pub packages: Packages,
    /// `--max-joint-acceleration`: one value for every joint, or one per joint [rad/s²].
    pub max_joint_acceleration: Option<Vec<f64>>,
    /// `--joint-limits`: a ros2_control `joint_limits.yaml` (its `max_acceleration`s).
    pub joint_limits: Option<PathBuf>,
    /// `--table`: the arm stands on a table (the plane of its base), so the table task is on.
    pub table: bool,
    /// Seeded random configurations sampled.
    pub samples: usize,
    /// Their seed.
    pub seed: u64,
    /// The control rate the thresholds are chosen for [Hz].
    pub rate_hz: f64,
    /// Links left without bodies on purpose: chain links, or links hanging off the chain.
    pub skip_links: Vec<String>,
    /// `--home`: the home, instead of the one chosen from the samples.
    pub home: Option<Vec<f64>>,
    /// The directory the configuration is written to (its `robot.urdf` is relative to it);
    /// `None`: the URDF's path is written absolute.
    pub out_dir: Option<PathBuf>,
}

impl InitOptions {
    /// The defaults for a chain of `urdf`: 10 000 samples (the Setup Assistant's default
    /// density), seed 1, 100 Hz, no table.
    pub fn new(urdf: PathBuf, base: &str, tip: &str) -> Self {
        Self {
            urdf,
            base: base.into(),
            tip: tip.into(),
            packages: Packages::default(),
            max_joint_acceleration: None,
            joint_limits: None,
            table: false,
            samples: 10_000,
            seed: 1,
            rate_hz: 100.0,
            skip_links: Vec::new(),
            home: None,
            out_dir: None,
        }
    }
}

/// How long a joint takes to reach its velocity limit when no acceleration limit is given [s]
/// (the Jaco²'s hand-made default reaches its datasheet speed in 0.14–0.16 s).
pub const DEFAULT_TIME_TO_SPEED_S: f64 = 0.2;
/// The velocity limit assumed for a joint whose URDF gives none [rad/s or m/s].
pub const DEFAULT_VELOCITY: f64 = 1.0;

/// A body of the generated configuration.
#[derive(Debug, Clone)]
pub struct GeneratedBody {
    /// The chain link it is on.
    pub link: String,
    /// The capsule in the link's frame, unpadded (the radius that encloses the geometry).
    pub capsule: Capsule,
    /// Where it came from.
    pub source: String,
    /// The points it must enclose (a mesh's vertices or a box's corners; empty for primitives
    /// that are their own body), in the link's frame.
    pub points: Vec<nalgebra::Vector3<f64>>,
}

/// One limited joint's thresholds.
#[derive(Debug, Clone, PartialEq)]
pub struct JointMargins {
    /// Joint index.
    pub joint: usize,
    /// Safety thresholds [rad or m].
    pub safety: [f64; 2],
    /// ε [rad or m].
    pub activation: f64,
    /// v²/2a + v·dt: the distance to stop from full speed [rad or m].
    pub braking: f64,
}

/// What `setik init` wrote, and the figures behind it.
#[derive(Debug, Clone)]
pub struct Generated {
    /// The configuration's text.
    pub yaml: String,
    /// The bodies, per link.
    pub bodies: Vec<GeneratedBody>,
    /// The padding added to every body.
    pub padding: f64,
    /// The home.
    pub home: Vec<f64>,
    /// The self-collision pairs kept.
    pub pairs: Vec<(String, String)>,
    /// Per joint: its acceleration limit and where it came from.
    pub accelerations: Vec<(f64, String)>,
    /// The limited joints' thresholds.
    pub joints: Vec<JointMargins>,
    /// The manipulability's safety and activation thresholds.
    pub manipulability: (f64, f64),
}

/// Padding of every body: the software's margin on the enclosing radius [m] (the Jaco²'s
/// default's).
pub const PADDING: f64 = 0.01;

/// Write a configuration for the chain `base → tip` of the URDF.
///
/// # Errors
/// [`InitError`] naming the file, the link and what to do: an unreadable URDF or mesh, a
/// package not found, a moving link without geometry, a chain with a floating joint, an option
/// out of range.
pub fn init(o: &InitOptions) -> Result<Generated, InitError> {
    if !(o.rate_hz.is_finite() && o.rate_hz > 0.0) {
        return Err(InitError::Option {
            what: "--rate-hz",
            value: o.rate_hz.to_string(),
            allowed: "a number > 0 [Hz]".into(),
        });
    }
    if o.samples < 100 {
        return Err(InitError::Option {
            what: "--samples",
            value: o.samples.to_string(),
            allowed: "at least 100 configurations".into(),
        });
    }
    let text = std::fs::read_to_string(&o.urdf).map_err(|e| InitError::Read {
        path: o.urdf.clone(),
        why: e.to_string(),
    })?;
    let source = o.urdf.display().to_string();
    let model =
        Model::from_urdf_str(&text, &source, &o.base, &o.tip).map_err(|e| InitError::Chain {
            path: o.urdf.clone(),
            source: e,
        })?;
    let (bodies, left_out) = bodies(o, &model, &text)?;
    let velocities: Vec<(f64, bool)> = model
        .joints
        .iter()
        .map(|j| {
            if j.velocity_limit.is_finite() {
                (j.velocity_limit, true)
            } else {
                (DEFAULT_VELOCITY, false)
            }
        })
        .collect();
    let accelerations = accelerations(o, &model, &velocities)?;
    let dt = 1.0 / o.rate_hz;
    let joints = margins(&model, &velocities, &accelerations, dt);
    let sampled = sample::sample(o, &model, &bodies, &joints)?;
    let defaults = crate::config::load_default().map_err(|e| InitError::Default {
        source: Box::new(e),
    })?;
    let yaml = render::render(&render::Input {
        options: o,
        defaults: &defaults,
        model: &model,
        bodies: &bodies,
        left_out: &left_out,
        velocities: &velocities,
        accelerations: &accelerations,
        joints: &joints,
        sampled: &sampled,
    });
    Ok(Generated {
        yaml,
        bodies,
        padding: PADDING,
        home: sampled.home.clone(),
        pairs: sampled
            .pairs
            .iter()
            .map(|p| (p.a.clone(), p.b.clone()))
            .collect(),
        accelerations,
        joints,
        manipulability: (sampled.w_safety, sampled.w_activation),
    })
}

/// The bodies of every chain link, from its URDF geometry and that of the links hanging off it
/// (fingers, swept over their joints' ranges); a moving link with none is an error unless
/// skipped. Also the off-chain links no sweep bounds.
fn bodies(
    o: &InitOptions,
    model: &Model,
    text: &str,
) -> Result<(Vec<GeneratedBody>, Vec<crate::model::LeftOut>), InitError> {
    let geometry = model
        .urdf_geometry(text, &o.urdf.display().to_string())
        .map_err(|e| InitError::Chain {
            path: o.urdf.clone(),
            source: e,
        })?;
    let urdf_dir = o.urdf.parent().unwrap_or(Path::new("."));
    let mut out = Vec::new();
    for e in &geometry.elements {
        if o.skip_links.contains(&e.chain_link) || o.skip_links.contains(&e.link) {
            continue;
        }
        let f = mesh::fit_element(e, &o.packages, urdf_dir)?;
        out.push(GeneratedBody {
            link: e.chain_link.clone(),
            capsule: f.capsule,
            source: f.source,
            points: f.points,
        });
    }
    // Each moving frame must have a body: the first link placed on it by its joint (the
    // fixed links after it may be bare, as a flange or a tool0 are).
    for (j, joint) in model.joints.iter().enumerate() {
        let on_frame: Vec<_> = model
            .chain_links
            .iter()
            .filter(|l| l.frame == j + 1)
            .collect();
        let bare = on_frame
            .iter()
            .all(|l| !out.iter().any(|b| b.link == l.name));
        let skipped = on_frame.iter().any(|l| o.skip_links.contains(&l.name));
        if bare && !skipped {
            return Err(InitError::NoGeometry {
                path: o.urdf.clone(),
                link: on_frame[0].name.clone(),
                joint: joint.name.clone(),
            });
        }
    }
    Ok((out, geometry.off_chain))
}

/// Each joint's acceleration limit and its source: `--max-joint-acceleration`, else the
/// `--joint-limits` file's `max_acceleration`, else the velocity limit reached in
/// [`DEFAULT_TIME_TO_SPEED_S`].
fn accelerations(
    o: &InitOptions,
    model: &Model,
    velocities: &[(f64, bool)],
) -> Result<Vec<(f64, String)>, InitError> {
    let n = model.dof();
    let given = match &o.max_joint_acceleration {
        None => None,
        Some(v) if v.len() == 1 => Some(vec![v[0]; n]),
        Some(v) if v.len() == n => Some(v.clone()),
        Some(v) => {
            return Err(InitError::Option {
                what: "--max-joint-acceleration",
                value: format!("{v:?}"),
                allowed: format!(
                    "one value for every joint, or {n}, one per joint in chain order: {}",
                    model.joint_names().join(", ")
                ),
            })
        }
    };
    if let Some(v) = &given {
        if let Some(bad) = v.iter().find(|a| !(a.is_finite() && **a > 0.0)) {
            return Err(InitError::Option {
                what: "--max-joint-acceleration",
                value: bad.to_string(),
                allowed: "finite numbers > 0 [rad/s² or m/s²]".into(),
            });
        }
    }
    let file = match &o.joint_limits {
        Some(p) => read_joint_limits(p)?,
        None => Default::default(),
    };
    Ok((0..n)
        .map(|j| {
            let name = &model.joints[j].name;
            if let Some(v) = &given {
                return (v[j], "--max-joint-acceleration".to_string());
            }
            if let Some(a) = file.get(name) {
                let p = o
                    .joint_limits
                    .as_ref()
                    .map(|p| p.display().to_string())
                    .unwrap_or_default();
                return (*a, format!("{p} max_acceleration"));
            }
            let v = velocities[j].0;
            (
                v / DEFAULT_TIME_TO_SPEED_S,
                format!("none given: the velocity limit reached in {DEFAULT_TIME_TO_SPEED_S} s"),
            )
        })
        .collect())
}

/// The `max_acceleration` of each joint of a ros2_control `joint_limits.yaml` whose
/// `has_acceleration_limits` is true.
fn read_joint_limits(path: &Path) -> Result<std::collections::BTreeMap<String, f64>, InitError> {
    #[derive(serde::Deserialize, Default)]
    struct Limit {
        #[serde(default)]
        has_acceleration_limits: bool,
        max_acceleration: Option<f64>,
    }
    #[derive(serde::Deserialize)]
    struct File {
        joint_limits: std::collections::BTreeMap<String, Limit>,
    }
    let bad = |why: String| InitError::JointLimits {
        path: path.to_path_buf(),
        why,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    let text = degrees_tag(&text).map_err(|value| {
        bad(format!(
            "!degrees {value:?}: a number of degrees is expected after the tag"
        ))
    })?;
    let file: File = serde_saphyr::from_str(&text).map_err(|e| {
        bad(format!("{e}; a ros2_control joint_limits.yaml is expected: joint_limits: {{<joint>: {{has_acceleration_limits: true, max_acceleration: <rad/s²>}}}}"))
    })?;
    let mut out = std::collections::BTreeMap::new();
    for (name, l) in file.joint_limits {
        if !l.has_acceleration_limits {
            continue;
        }
        match l.max_acceleration {
            Some(a) if a.is_finite() && a > 0.0 => {
                out.insert(name, a);
            }
            other => return Err(bad(format!("joint_limits.{name}.max_acceleration {other:?}: with has_acceleration_limits: true it must be a number > 0"))),
        }
    }
    Ok(out)
}

/// `!degrees X` (a tag Universal Robots' description package registers with its YAML loader)
/// as the radians it stands for, so that a plain YAML parser reads the file; or the text after
/// a tag that is not followed by a number.
fn degrees_tag(text: &str) -> Result<String, &str> {
    const TAG: &str = "!degrees";
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(at) = rest.find(TAG) {
        out.push_str(&rest[..at]);
        let after = rest[at + TAG.len()..].trim_start_matches([' ', '\t']);
        let end = after
            .find(|c: char| c.is_whitespace() || ",]}#".contains(c))
            .unwrap_or(after.len());
        let value: f64 = after[..end].parse().map_err(|_| &after[..end])?;
        out.push_str(&format!("{}", value.to_radians()));
        rest = &after[end..];
    }
    out.push_str(rest);
    Ok(out)
}

/// The thresholds of every joint with finite limits (continuous joints are left out).
///
/// σ_s is kept by the braking envelope at any acceleration limit (docs/how-it-works.md, "The
/// acceleration limit and the braking envelope"): it slows a joint before its band as much as
/// its braking distance v²/2a + v·dt needs. So the margins need not hold that distance; they are
/// chosen from one tick of motion at full speed, v·dt:
/// - the band ε = σ_a − σ_s: at least two ticks, and 0.03 rad (the Jaco²'s), so that no tick
///   crosses it between two evaluations of eqs. (11)–(12);
/// - the margin from the URDF's limit to σ_s: at least three ticks, and 0.05 rad, what a driver
///   lagging its command by a few ticks may overrun.
///
/// Both rounded up to the next 0.01.
pub(crate) fn margins(
    model: &Model,
    velocities: &[(f64, bool)],
    accelerations: &[(f64, String)],
    dt: f64,
) -> Vec<JointMargins> {
    let up = |x: f64| (x * 100.0 - 1e-9).ceil() / 100.0;
    model
        .joints
        .iter()
        .enumerate()
        .filter(|(_, j)| {
            j.kind != JointKind::Continuous && j.lower.is_finite() && j.upper.is_finite()
        })
        .map(|(k, j)| {
            let (v, a) = (velocities[k].0, accelerations[k].0);
            let step = v * dt;
            let mut margin = up((3.0 * step).max(0.05));
            let mut activation = up((2.0 * step).max(0.03));
            // A narrow joint keeps at least half its range between its safety thresholds.
            let room = 0.25 * (j.upper - j.lower);
            if margin + activation > room {
                let scale = room / (margin + activation);
                (margin, activation) = (margin * scale, activation * scale);
            }
            JointMargins {
                joint: k,
                safety: [j.lower + margin, j.upper - margin],
                activation,
                braking: v * v / (2.0 * a) + step,
            }
        })
        .collect()
}
