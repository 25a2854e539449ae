//! `joint_limits`: one set-based joint-position level per limited joint (§IV-A: the joints'
//! limits as safety tasks), and their twin, the paper's "joint optimization" level.

use std::collections::BTreeMap;

use serde::Deserialize;

use super::{entry_common, raw_entry, Build, Entry, RawRole, Twin};
use crate::config::fields::{built, err, gains, nonneg, positive, twin_gain, R};
use crate::hierarchy::{Level, Role, MAX_ROWS};
use crate::model::JointKind;
use crate::set_based::{Side, Thresholds};
use crate::task::{Target, Task};

/// Safety thresholds this far inside the physical limits by default [rad].
pub(crate) const DEFAULT_SAFETY_MARGIN_RAD: f64 = 0.05;
/// Activation thresholds this far inside the safety thresholds by default [rad].
pub(crate) const DEFAULT_ACTIVATION_MARGIN_RAD: f64 = 0.1;

raw_entry! {
    /// A `joint_limits` entry's keys.
    RawJointLimits {
        /// The joints, each with its own thresholds if given; default: every limited joint.
        pub(crate) joints: Option<BTreeMap<String, RawJointLimit>>,
        pub(crate) safety_margin_rad: Option<f64>,
        pub(crate) activation_margin_rad: Option<f64>,
        /// Hysteresis on deactivation [rad/s]; see `Thresholds::with_release_rate`.
        pub(crate) release_rate: Option<f64>,
        #[serde(default)]
        pub(crate) twin: bool,
        pub(crate) twin_gain: Option<f64>,
    }
}

/// One joint of a `joint_limits` entry.
#[derive(Debug, Deserialize, Default, Clone)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawJointLimit {
    /// Explicit safety thresholds [σ_s,l, σ_s,u] [rad]; default: physical limits ∓ safety margin.
    pub(crate) safety: Option<[f64; 2]>,
    /// ε for this joint [rad].
    pub(crate) activation_margin_rad: Option<f64>,
}

impl RawJointLimits {
    /// The safety and activation margins, defaults filled in [rad].
    pub(crate) fn margins(&self) -> (f64, f64) {
        (
            self.safety_margin_rad.unwrap_or(DEFAULT_SAFETY_MARGIN_RAD),
            self.activation_margin_rad
                .unwrap_or(DEFAULT_ACTIVATION_MARGIN_RAD),
        )
    }

    /// The joints the entry limits, in chain order, each with its own settings: the listed
    /// ones, else every joint with finite limits.
    fn chosen(&self, b: &Build<'_>) -> R<Vec<(usize, RawJointLimit)>> {
        let path = b.path;
        let mut chosen: Vec<(usize, RawJointLimit)> = Vec::new();
        match &self.joints {
            Some(map) => {
                if map.is_empty() {
                    return Err(err(
                        format!("{path}.joints"),
                        "is empty: list at least one joint",
                    ));
                }
                for (name, spec) in map {
                    let j = b
                        .model
                        .joint_index(name)
                        .map_err(|m| err(format!("{path}.joints.{name}"), m))?;
                    chosen.push((j, spec.clone()));
                }
                chosen.sort_by_key(|(j, _)| *j);
            }
            None => {
                for (j, joint) in b.model.joints.iter().enumerate() {
                    if joint.lower.is_finite() && joint.upper.is_finite() {
                        chosen.push((j, RawJointLimit::default()));
                    }
                }
                if chosen.is_empty() {
                    return Err(err(
                        format!("{path}.joints"),
                        "no joint of the chain has finite position limits: list joints with explicit `safety: [lower, upper]`",
                    ));
                }
            }
        }
        Ok(chosen)
    }

    /// Joint `j`'s thresholds: its own safety thresholds or the physical limits ∓ the safety
    /// margin; its own activation margin or the entry's (`margins`: the entry's safety and
    /// activation margins, checked).
    fn thresholds(
        &self,
        j: usize,
        spec: &RawJointLimit,
        (safety_margin, eps): (f64, f64),
        b: &Build<'_>,
    ) -> R<Thresholds> {
        let path = b.path;
        let joint = &b.model.joints[j];
        let jpath = format!("{path}.joints.{}", joint.name);
        let (plo, phi) = (joint.lower, joint.upper);
        let (slo, shi) = match spec.safety {
            Some([a, b]) => (a, b),
            None => {
                if !(plo.is_finite() && phi.is_finite()) {
                    return Err(err(
                        format!("{jpath}.safety"),
                        format!(
                            "joint {} is {} (no position limits): give its safety thresholds explicitly, `safety: [lower, upper]` [rad]",
                            joint.name,
                            if joint.kind == JointKind::Continuous { "continuous" } else { "unlimited" }
                        ),
                    ));
                }
                (plo + safety_margin, phi - safety_margin)
            }
        };
        let e = positive(
            spec.activation_margin_rad.or(Some(eps)),
            eps,
            &format!("{jpath}.activation_margin_rad"),
        )?;
        Thresholds::new(
            plo,
            phi,
            Some(Side {
                safety: slo,
                activation: slo + e,
            }),
            Some(Side {
                safety: shi,
                activation: shi - e,
            }),
        )
        .and_then(|t| t.with_release_rate(self.release_rate.unwrap_or(0.0)))
        .map_err(|m| err(&jpath, format!("joint {} [rad]: {m}", joint.name)))
    }
}

impl Entry for RawJointLimits {
    entry_common!(
        safety_margin_rad,
        activation_margin_rad,
        release_rate,
        twin_gain
    );

    fn build(&self, b: &mut Build<'_>) -> R<()> {
        let path = b.path;
        if self.role != RawRole::SetBased {
            return Err(err(
                format!("{path}.role"),
                format!("{:?}: joint_limits is always set_based (use joint_position for an equality or optimization task on a joint)", self.role.name()),
            ));
        }
        let gain = gains(&self.gain, 1, 1.0, path, b.rate_hz)?[0];
        let twin_gain = twin_gain(self.twin_gain, path, b.rate_hz)?;
        // Checked once, before any joint, so that a bad margin names the entry's key.
        let margins = (
            nonneg(
                self.safety_margin_rad,
                DEFAULT_SAFETY_MARGIN_RAD,
                &format!("{path}.safety_margin_rad"),
            )?,
            positive(
                self.activation_margin_rad,
                DEFAULT_ACTIVATION_MARGIN_RAD,
                &format!("{path}.activation_margin_rad"),
            )?,
        );
        // The twin of a joint_limits entry is one level, the paper's "joint optimization"
        // (§IV-A: hierarchy item 3): one row per joint, each driven to the mid-point of its
        // safety thresholds, sharing the null space in the least-squares sense instead of
        // ranking the joints against each other. More than MAX_ROWS joints: several levels.
        let mut group: Vec<(usize, f64, usize)> = Vec::new();
        for (j, spec) in self.chosen(b)? {
            let t = self.thresholds(j, &spec, margins, b)?;
            let joint = &b.model.joints[j];
            let k = b.levels.len();
            b.levels.push(built(
                Level::new(
                    format!("{}/{}", self.name, joint.name),
                    Task::joint_position(j),
                    Role::SetBased(t),
                    gain,
                ),
                &format!("{path}.joints.{}", joint.name),
            )?);
            group.push((j, t.twin_desired(joint.lower, joint.upper), k));
        }
        if self.twin {
            let chunks: Vec<&[(usize, f64, usize)]> = group.chunks(MAX_ROWS).collect();
            for (c, chunk) in chunks.iter().enumerate() {
                let mut desired = [0.0; MAX_ROWS];
                for (d, (_, v, _)) in desired.iter_mut().zip(chunk.iter()) {
                    *d = *v;
                }
                b.twins.push(Twin {
                    path: path.to_string(),
                    name: if chunks.len() == 1 {
                        format!("{}/twin", self.name)
                    } else {
                        format!("{}/twin{}", self.name, c + 1)
                    },
                    task: Task::joint_positions(chunk.iter().map(|(j, _, _)| *j).collect()),
                    desired: Target::Joints(desired),
                    gain: twin_gain,
                    twin_of: chunk[0].2,
                });
            }
        }
        Ok(())
    }
}
