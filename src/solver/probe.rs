//! The curved safety levels' σ at a configuration ahead of the step: the braking envelope's
//! look-ahead (`controller::limits`).
//!
//! A joint limit's σ is q_j, linear in q, and the envelope's first-order prediction σ + s·J u is
//! exact for it. A distance or the manipulability is curved: a capsule tilting over the table
//! moves its witness point from one end to the other, a second pair comes in under the soft
//! minimum, and σ along the brake's path falls faster than its tangent says. The envelope then
//! asks the probe for σ itself at the end of that path, q + s·u (the uniform brake keeps the
//! direction of q̇, so its path is that straight segment in joint space).
//!
//! The manipulability of an arm with as many joints as its Jacobian has rows is |det J|, with
//! a kink where det J changes sign. A brake whose path crosses that singularity ends with w > 0
//! again although it passed w = 0 on the way: a UR5e's elbow stretched out at 3 rad/s by an
//! unreachable pose went through it in 11 of 1000 runs, its σ_s a tenth of the elbow's
//! braking distance from the singularity. For such an arm the probe gives w at the end with the
//! sign of det J relative to the step's, −w on the other side: the signed det J, smooth along
//! the path, for which the envelope's end test holds ([`singularity_side`]).
//!
//! The probe evaluates copies of those levels' tasks, made when the solver is built, on its own
//! kinematic data and shared scratch: the step's values, witness points and caches, which the
//! node's diagnostics and markers read after the tick, are left as the step computed them. The
//! live obstacles are lent to it for the evaluation ([`Probe::evaluate`]) and given back.
//!
//! Allocation-free after [`Probe::new`].

use nalgebra::DMatrix;

use crate::hierarchy::Hierarchy;
#[cfg(test)]
use crate::hierarchy::Role;
use crate::model::{forward_kinematics, Data, Model};
use crate::task::manipulability::singularity_side;
use crate::task::{Context, Rows, Shared, Task};

/// The look-ahead's copies of the curved set-based levels, and its scratch.
#[derive(Debug, Clone)]
pub(crate) struct Probe {
    /// The configuration of the last step.
    pub(crate) q: Vec<f64>,
    /// The configuration probed.
    at: Vec<f64>,
    data: Data,
    shared: Shared,
    /// (level, a copy of its task): the 1-row set-based levels that do not limit one joint.
    tasks: Vec<(usize, Task)>,
    /// σ at the configuration probed, per level (NaN for a level not probed or disabled).
    values: Vec<f64>,
    jac: DMatrix<f64>,
}

impl Probe {
    /// A probe for `hierarchy`'s curved set-based levels on `model`.
    pub(crate) fn new(model: &Model, hierarchy: &Hierarchy) -> Self {
        let n = model.dof();
        let tasks: Vec<(usize, Task)> = hierarchy
            .safety_levels()
            .filter(|&k| hierarchy.limited_joint(k).is_none())
            .map(|k| (k, hierarchy.levels[k].task().clone()))
            .filter(|(_, t)| t.dim() == 1)
            .collect();
        Self {
            q: vec![0.0; n],
            at: vec![0.0; n],
            data: model.data(),
            shared: Shared::for_tasks(model, tasks.iter().map(|(_, t)| t)),
            tasks,
            values: vec![f64::NAN; hierarchy.levels.len()],
            jac: DMatrix::zeros(1, n),
        }
    }

    /// Whether level `k` is probed (a curved set-based level).
    pub(crate) fn probes(&self, k: usize) -> bool {
        self.tasks.iter().any(|(l, _)| *l == k)
    }

    /// Any level to probe.
    pub(crate) fn is_empty(&self) -> bool {
        self.tasks.is_empty()
    }

    /// σ of every probed level at q + s·u (q: [`Probe::q`], `step` its kinematics), against
    /// `obstacles` (the step's live set, lent for the evaluation); `enabled` per level. Read
    /// with [`Probe::value`].
    pub(crate) fn evaluate(
        &mut self,
        model: &Model,
        step: &Data,
        u: &[f64],
        s: f64,
        obstacles: &mut crate::collision::ObstacleSet,
        enabled: &[bool],
    ) {
        for ((at, q), u) in self.at.iter_mut().zip(&self.q).zip(u) {
            *at = q + s * u;
        }
        forward_kinematics(model, &mut self.data, &self.at);
        self.shared.begin_step();
        std::mem::swap(&mut self.shared.obstacles, obstacles);
        let (mut err, mut rate) = ([0.0], [0.0]);
        for (k, task) in &mut self.tasks {
            self.values[*k] = f64::NAN;
            if !enabled[*k] {
                continue;
            }
            let mut ctx = Context {
                model,
                data: &self.data,
                q: &self.at,
                shared: &mut self.shared,
            };
            let mut rows = Rows {
                value: &mut self.values[*k],
                error: &mut err,
                rate: &mut rate,
                jacobian: &mut self.jac,
            };
            task.evaluate(&mut ctx, &mut rows);
            if let Some(m) = task.as_manipulability() {
                let here = singularity_side(step, m.rows());
                if here.is_some() && here != singularity_side(&self.data, m.rows()) {
                    // The signed det J: the path crossed w = 0 (module docs).
                    self.values[*k] = -self.values[*k];
                }
            }
        }
        std::mem::swap(&mut self.shared.obstacles, obstacles);
    }

    /// σ of level `k` at the configuration last probed (NaN if not probed).
    pub(crate) fn value(&self, k: usize) -> f64 {
        self.values.get(k).copied().unwrap_or(f64::NAN)
    }
}

/// Whether the hierarchy's level `k` is one the probe copies: set-based, 1 row, not a joint's
/// own limit. For tests of the selection.
#[cfg(test)]
fn curved(h: &Hierarchy, k: usize) -> bool {
    matches!(h.levels[k].role(), Role::SetBased(_))
        && h.limited_joint(k).is_none()
        && h.levels[k].task().dim() == 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_probe_copies_the_curved_safety_levels_and_gives_the_steps_sigma_at_the_steps_q() {
        let cfg = crate::config::load_default().unwrap();
        let h = &cfg.hierarchy;
        let mut solver = cfg.solver().unwrap();
        let mut out = solver.output();
        let q = crate::simulation::JACO2_HOME.to_vec();
        solver.step(&q, &mut out).unwrap();
        let zero = vec![0.0; q.len()];
        solver.probe_ahead(&zero, 0.0);
        let mut probed = 0;
        for row in solver.safety_rows() {
            let v = solver.probed(row.level);
            if curved(h, row.level) {
                probed += 1;
                assert!(
                    (v - row.value).abs() < 1e-12,
                    "level {}: probe {v} vs step {}",
                    row.level,
                    row.value
                );
            } else {
                assert!(v.is_nan(), "joint level {} is not probed", row.level);
            }
        }
        // table, self_collision, manipulability (the live obstacles are empty: σ = ∞, no row).
        assert!(probed >= 3, "{probed} levels probed");
    }
}
