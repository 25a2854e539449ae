//! Passes the tasks above force, followed until they are over ([`ForcedLatches`]).
//!
//! The solver reports at each step the highest set-based level an active level above pushes
//! past its safety threshold ([`crate::solver::ForcedPass`], the rank rule of the module docs
//! of `solver`). Once the level above lets go, eq. (10) brings the level back within the
//! acceleration limit, and the mode search often leaves it out of the hierarchy on the way
//! since it moves away: the solver no longer names it, yet every sample until it is back at
//! σ_s is that pass's, not a new unforced one. So a pass lasts, per level, while the level
//! stays past σ_s and no deeper than it was forced to. `setik simulate`'s summary and the
//! node's `/diagnostics` both read these latches, so they count the same passes.
//!
//! Allocation-free after [`ForcedLatches::new`].

use crate::hierarchy::Hierarchy;
use crate::solver::ForcedPass;
use crate::StepOutput;

/// The fraction of a set-based level's band by which σ may be past its safety threshold before
/// a sample counts as a pass (numerical slack of eq. 10's hold, not a tolerance of the promise:
/// 3·10⁻⁴ rad on a Jaco² joint).
pub const SAFETY_TOLERANCE_OF_BAND: f64 = 0.01;

/// A pass being followed: the level that forced it and the deepest margin σ − σ_s since.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Latched {
    by: usize,
    deepest: f64,
}

/// Per level, the forced pass it is in, if any.
#[derive(Debug, Clone)]
pub struct ForcedLatches {
    latched: Vec<Option<Latched>>,
    /// Per level: [`SAFETY_TOLERANCE_OF_BAND`] of its band (0 for a level without one).
    tolerance: Vec<f64>,
}

impl ForcedLatches {
    /// Latches for the levels of `hierarchy`.
    pub fn new(hierarchy: &Hierarchy) -> Self {
        let tolerance = hierarchy
            .levels
            .iter()
            .map(|l| {
                l.thresholds()
                    .map_or(0.0, |t| SAFETY_TOLERANCE_OF_BAND * t.band_width())
            })
            .collect();
        Self {
            latched: vec![None; hierarchy.levels.len()],
            tolerance,
        }
    }

    /// Follow the passes after a step whose output is `out`.
    pub fn update(&mut self, hierarchy: &Hierarchy, out: &StepOutput) {
        for (k, latch) in self.latched.iter_mut().enumerate() {
            let Some(th) = hierarchy.levels[k].thresholds() else {
                continue;
            };
            let margin = th.margin_to_safety(out.value[k]);
            let tolerance = self.tolerance[k];
            *latch = if margin >= -tolerance || margin.is_nan() {
                None
            } else {
                match (out.forced.filter(|f| f.level == k), *latch) {
                    (Some(f), since) => Some(Latched {
                        by: f.by,
                        deepest: since.map_or(margin, |l| l.deepest.min(margin)),
                    }),
                    (None, Some(l)) if margin >= l.deepest - tolerance => Some(l),
                    (None, _) => None,
                }
            };
        }
    }

    /// The level that forced level `k` past its safety threshold, while that pass lasts.
    pub fn by(&self, k: usize) -> Option<usize> {
        self.latched.get(k).copied().flatten().map(|l| l.by)
    }

    /// The highest-priority level in a forced pass, as the solver names one: its level, the
    /// level that forced it and how far past σ_s it is at `out`.
    pub fn first(&self, hierarchy: &Hierarchy, out: &StepOutput) -> Option<ForcedPass> {
        let (level, l) = self
            .latched
            .iter()
            .enumerate()
            .find_map(|(k, l)| l.map(|l| (k, l)))?;
        let past = hierarchy.levels[level]
            .thresholds()
            .map_or(0.0, |t| -t.margin_to_safety(out.value[level]));
        Some(ForcedPass {
            level,
            by: l.by,
            past,
        })
    }
}
