//! `joint_position` and `manipulability`, and what every one-row kind shares (the orientation
//! cone's file builds on it): one-row tasks in any role. Set-based, with explicit thresholds
//! (eqs. 10–12) and an optional twin; equality or optimization, with a desired value.

use super::{Build, Entry, RawRole, Twin};
use crate::config::fields::{built, err, finite, forbid, gains, positive, twin_gain, RawGain, R};
use crate::hierarchy::{Level, Role};
use crate::model::{forward_kinematics, Model};
use crate::set_based::{Side, Thresholds};
use crate::task::{manipulability, Gradient, ManipulabilityRows, Target, Task};

/// A one-row kind's raw struct: [`raw_entry!`] with the kind's own keys (each followed by a
/// comma), then the keys every one-row kind shares (its role's part: desired value, thresholds,
/// twin), read by [`scalar_of!`]. So those keys are written once, here.
macro_rules! raw_scalar_entry {
    ($(#[$meta:meta])* $name:ident { $($own:tt)* }) => {
        crate::config::tasks::raw_entry! {
            $(#[$meta])*
            $name {
                $($own)*
                pub(crate) desired: Option<f64>,
                pub(crate) physical_min: Option<f64>,
                pub(crate) physical_max: Option<f64>,
                pub(crate) safety_min: Option<f64>,
                pub(crate) safety_max: Option<f64>,
                pub(crate) activation_min: Option<f64>,
                pub(crate) activation_max: Option<f64>,
                pub(crate) activation_margin_rad: Option<f64>,
                pub(crate) release_rate: Option<f64>,
                #[serde(default)]
                pub(crate) twin: bool,
                pub(crate) twin_gain: Option<f64>,
                pub(crate) twin_desired: Option<f64>,
            }
        }
    };
}
pub(super) use raw_scalar_entry;

/// [`Entry`]'s common part for a [`raw_scalar_entry!`] struct: [`entry_common!`] with the
/// kind's own number keys `$field`s and the shared ones.
macro_rules! scalar_entry_common {
    ($($field:ident),* $(,)?) => {
        crate::config::tasks::entry_common!(
            $($field,)*
            desired,
            physical_min,
            physical_max,
            safety_min,
            safety_max,
            activation_min,
            activation_max,
            activation_margin_rad,
            release_rate,
            twin_gain,
            twin_desired
        );
    };
}
pub(super) use scalar_entry_common;

raw_scalar_entry! {
    /// A `joint_position` entry's keys.
    RawJointPosition {
        /// The joint's name.
        pub(crate) joint: Option<String>,
    }
}

raw_scalar_entry! {
    /// A `manipulability` entry's keys.
    RawManipulability {
        /// `pose` (6×n, default) or `position` (3×n).
        pub(crate) jacobian: Option<String>,
        /// `analytic` (default) or `finite_difference` (the paper's Algorithm 1).
        pub(crate) gradient: Option<String>,
        pub(crate) finite_difference_step: Option<f64>,
    }
}

/// Where a one-row task's σ lives.
#[derive(Debug, Clone, Copy)]
pub(super) struct Span {
    /// The physical limits when the entry gives none (a joint's own, or 0 and ∞).
    pub(super) physical: (f64, f64),
    /// The smallest and largest value σ can take, for the twins' one-sided desired values
    /// (§III: "greater than the maximum task value").
    pub(super) range: (f64, f64),
    /// The desired value of an equality or optimization entry that gives none; `None` holds the
    /// value of the first step.
    pub(super) desired: Option<f64>,
}

/// The keys every one-row kind shares: the role's part of the entry.
pub(super) struct Scalar<'a> {
    pub(super) name: &'a str,
    pub(super) role: RawRole,
    pub(super) gain: &'a Option<RawGain>,
    pub(super) desired: Option<f64>,
    /// physical, safety, activation: min and max.
    pub(super) bounds: [Option<f64>; 6],
    pub(super) activation_margin_rad: Option<f64>,
    pub(super) release_rate: Option<f64>,
    pub(super) twin: bool,
    pub(super) twin_gain: Option<f64>,
    pub(super) twin_desired: Option<f64>,
}

/// The names of [`Scalar::bounds`], in order.
const BOUNDS: [&str; 6] = [
    "physical_min",
    "physical_max",
    "safety_min",
    "safety_max",
    "activation_min",
    "activation_max",
];

/// [`Scalar`] of a [`raw_scalar_entry!`] struct.
macro_rules! scalar_of {
    ($l:expr) => {
        crate::config::tasks::scalar::Scalar {
            name: &$l.name,
            role: $l.role,
            gain: &$l.gain,
            desired: $l.desired,
            bounds: [
                $l.physical_min,
                $l.physical_max,
                $l.safety_min,
                $l.safety_max,
                $l.activation_min,
                $l.activation_max,
            ],
            activation_margin_rad: $l.activation_margin_rad,
            release_rate: $l.release_rate,
            twin: $l.twin,
            twin_gain: $l.twin_gain,
            twin_desired: $l.twin_desired,
        }
    };
}
pub(super) use scalar_of;

impl Entry for RawJointPosition {
    scalar_entry_common!();

    fn build(&self, b: &mut Build<'_>) -> R<()> {
        let Some(name) = &self.joint else {
            return Err(err(
                format!("{}.joint", b.path),
                "is required: the joint's name",
            ));
        };
        let j = b
            .model
            .joint_index(name)
            .map_err(|m| err(format!("{}.joint", b.path), m))?;
        let limits = (b.model.joints[j].lower, b.model.joints[j].upper);
        let span = Span {
            physical: limits,
            range: limits,
            desired: None,
        };
        scalar_of!(self).build(Task::joint_position(j), span, b)
    }
}

impl Entry for RawManipulability {
    scalar_entry_common!(finite_difference_step);

    fn build(&self, b: &mut Build<'_>) -> R<()> {
        let path = b.path;
        let rows = match self.jacobian.as_deref().unwrap_or("pose") {
            "pose" => ManipulabilityRows::Pose,
            "position" => ManipulabilityRows::Position,
            other => {
                return Err(err(
                    format!("{path}.jacobian"),
                    format!("{other:?}: allowed values are \"pose\" (6×n) and \"position\" (3×n)"),
                ))
            }
        };
        let gradient = match self.gradient.as_deref().unwrap_or("analytic") {
            "analytic" => {
                forbid(
                    path,
                    "an analytic gradient",
                    &[(
                        "finite_difference_step",
                        self.finite_difference_step.is_some(),
                    )],
                )?;
                Gradient::Analytic
            }
            "finite_difference" => Gradient::FiniteDifference {
                step: positive(
                    self.finite_difference_step,
                    1e-6,
                    &format!("{path}.finite_difference_step"),
                )?,
            },
            other => {
                return Err(err(
                    format!("{path}.gradient"),
                    format!("{other:?}: allowed values are \"analytic\" and \"finite_difference\" (the paper's Algorithm 1)"),
                ))
            }
        };
        // "Greater than the maximum value the arm can exhibit" (§III): 1.5 × the largest value
        // over 4096 seeded configurations within the limits (the paper picks 1.2 for its Jaco²),
        // also an optimization entry's default.
        let max = 1.5 * sampled_max_manipulability(b.model, rows);
        let span = Span {
            physical: (0.0, f64::INFINITY),
            range: (0.0, max),
            desired: (self.role == RawRole::Optimization).then_some(max),
        };
        scalar_of!(self).build(Task::manipulability(rows, gradient), span, b)
    }
}

impl Scalar<'_> {
    /// The level of `task`, whose σ lives in `span`, in the entry's role, and its twin.
    pub(super) fn build(&self, task: Task, span: Span, b: &mut Build<'_>) -> R<()> {
        let path = b.path;
        let gain = gains(self.gain, 1, 1.0, path, b.rate_hz)?[0];
        let (tmin, tmax) = span.range;
        let role_keys = |s: &Self| {
            let mut keys: Vec<(&str, bool)> = BOUNDS
                .iter()
                .zip(s.bounds)
                .map(|(k, v)| (*k, v.is_some()))
                .collect();
            keys.extend([
                ("twin", s.twin),
                ("twin_gain", s.twin_gain.is_some()),
                ("twin_desired", s.twin_desired.is_some()),
                ("release_rate", s.release_rate.is_some()),
                ("activation_margin_rad", s.activation_margin_rad.is_some()),
            ]);
            keys
        };
        if self.role != RawRole::SetBased {
            let role = self.role.name();
            forbid(path, &format!("an {role} task"), &role_keys(self))?;
            let desired = match self.desired {
                Some(d) => Some(Target::Scalar(finite(d, &format!("{path}.desired"))?)),
                None => span.desired.map(Target::Scalar),
            };
            let r = if self.role == RawRole::Equality {
                Role::Equality
            } else {
                Role::Optimization { twin_of: None }
            };
            let level = Level::new(self.name, task, r, gain).and_then(|level| match desired {
                Some(d) => level.with_target(d),
                None => Ok(level),
            });
            b.levels.push(built(level, path)?);
            return Ok(());
        }
        forbid(
            path,
            "a set-based task (its desired value is its safety threshold, eq. 10)",
            &[("desired", self.desired.is_some())],
        )?;
        let t = self.thresholds(span, b)?;
        let k = b.levels.len();
        b.levels.push(built(
            Level::new(self.name, task, Role::SetBased(t), gain),
            path,
        )?);
        if self.twin {
            let desired = match self.twin_desired {
                Some(d) => finite(d, &format!("{path}.twin_desired"))?,
                None => t.twin_desired(tmin, tmax),
            };
            b.twins.push(Twin {
                path: path.to_string(),
                name: format!("{}/twin", self.name),
                task: b.levels[k].task().clone(),
                desired: Target::Scalar(desired),
                gain: twin_gain(self.twin_gain, path, b.rate_hz)?,
                twin_of: k,
            });
        } else {
            forbid(
                path,
                "an entry without `twin: true`",
                &[
                    ("twin", self.twin),
                    ("twin_gain", self.twin_gain.is_some()),
                    ("twin_desired", self.twin_desired.is_some()),
                ],
            )?;
        }
        Ok(())
    }

    /// A set-based entry's thresholds: each side from its safety threshold and its activation
    /// threshold or `activation_margin_rad`; the physical limits the joint's (or 0 and ∞).
    fn thresholds(&self, span: Span, b: &Build<'_>) -> R<Thresholds> {
        let path = b.path;
        let [pmin, pmax, smin, smax, amin, amax] = self.bounds;
        let (pmin_default, pmax_default) = span.physical;
        let eps = self.activation_margin_rad;
        let side = |s: Option<f64>, a: Option<f64>, sign: f64, key: &str| -> R<Option<Side>> {
            match (s, a) {
                (None, None) => Ok(None),
                (Some(s), Some(a)) => Ok(Some(Side {
                    safety: s,
                    activation: a,
                })),
                (Some(s), None) => match eps {
                    Some(e) => Ok(Some(Side {
                        safety: s,
                        activation: s + sign * e,
                    })),
                    None => Err(err(
                        format!("{path}.activation_{key}"),
                        format!("is required with safety_{key} (or give activation_margin_rad)"),
                    )),
                },
                (None, Some(_)) => Err(err(
                    format!("{path}.safety_{key}"),
                    format!("is required with activation_{key}"),
                )),
            }
        };
        let lower = side(smin, amin, 1.0, "min")?;
        let upper = side(smax, amax, -1.0, "max")?;
        Thresholds::new(
            pmin.unwrap_or(pmin_default),
            pmax.unwrap_or(pmax_default),
            lower,
            upper,
        )
        .and_then(|t| t.with_release_rate(self.release_rate.unwrap_or(0.0)))
        .map_err(|m| err(path, m))
    }
}

/// Largest manipulability over a fixed pseudo-random sample of configurations (setup-time only).
pub fn sampled_max_manipulability(model: &Model, rows: ManipulabilityRows) -> f64 {
    let mut data = model.data();
    let mut q = vec![0.0; model.dof()];
    let mut rng = crate::numeric::SplitMix64(0x5e71_c0de);
    let mut best: f64 = 0.0;
    for _ in 0..4096 {
        for (qi, j) in q.iter_mut().zip(&model.joints) {
            let (lo, hi) = if j.lower.is_finite() && j.upper.is_finite() {
                (j.lower, j.upper)
            } else {
                (-std::f64::consts::PI, std::f64::consts::PI)
            };
            *qi = lo + (hi - lo) * rng.next_f64();
        }
        forward_kinematics(model, &mut data, &q);
        best = best.max(manipulability::value(&data, rows));
    }
    best
}
