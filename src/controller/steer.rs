//! Steering within the acceleration limit: the command nearest a given one that the
//! acceleration limit allows and that approaches no safety threshold faster than the braking
//! rule allows (step 3 of `limits.rs`).
//!
//! # Why
//! The uniform brake keeps the direction of q̇, and with it the priorities, but along a curved
//! σ it is not a safe fallback: a hand sliding along the table at full speed, the table task
//! held at σ_s by eq. (10), follows a straight line in joint space when braked uniformly, and
//! that line bends down through the table (8.7 mm in one of 200 random runs). What does hold
//! the threshold is to keep steering: the solver's command keeps J u ≥ 0 for a held task, and
//! when a mode change makes it jump further than the acceleration limit allows, the command
//! that goes out must still keep every level's approach within its room.
//!
//! # The set
//! With the lead ℓ = T/2 + dt of the brake (module docs of `limits.rs`), frozen at its largest
//! over the box so that the sets are convex, the braking rule's first-order test for each side
//! of each set-based level is a half-space
//!
//!   s·J u ≤ max(σ − σ_s towards the side, 0) / ℓ        (s = +1 for an upper side, −1 a lower)
//!
//! and the acceleration limit with the velocity limits is a box
//!
//!   max(u_prev,i − a_i·dt, −v_i) ≤ u_i ≤ min(u_prev,i + a_i·dt, v_i).
//!
//! A curved level's room is first shrunk by how far σ bends towards the side along the brake
//! path of the command given, beyond its tangent (the look-ahead of `limits.rs`), scaled to the
//! frozen lead: so the projected command keeps the look-ahead test too, to the accuracy of that
//! scaling (the caller checks it, and projects once more from there if needed).
//!
//! The command is the Euclidean projection of the limited command onto their intersection,
//! computed exactly by the dual active-set method ([`crate::numeric::nearest`]): finitely many
//! steps, each adding or dropping one constraint, and either the nearest point or a proof that
//! the intersection is empty. (Dykstra's alternating projections, used first, converge only
//! linearly at a rate set by the angle between the sets: for two safety tasks on opposite
//! sides of a wrist, rows at cos = −0.96, 60 sweeps stopped 2 % short and an existing command
//! was reported as none.) If the intersection is empty, no command within the acceleration
//! limit keeps every threshold: a pass forced by braking.
//!
//! Allocation-free after [`Steer::new`].

use crate::numeric::nearest::{Nearest, Polytope};
use crate::solver::Solver;

/// The half-spaces, the box and the projection's scratch, allocated once.
#[derive(Debug, Clone)]
pub(super) struct Steer {
    n: usize,
    /// Half-space normals s·J, row-major (sides × n).
    normal: Vec<f64>,
    /// Half-space offsets.
    offset: Vec<f64>,
    /// Sides in use this call.
    sides: usize,
    lo: Vec<f64>,
    hi: Vec<f64>,
    nearest: Nearest,
    /// The command given, restored when the sets do not meet.
    given: Vec<f64>,
}

impl Steer {
    /// Scratch for `n` joints and `levels` set-based levels (two sides each).
    pub(super) fn new(n: usize, levels: usize) -> Self {
        let sides = 2 * levels;
        Self {
            n,
            normal: vec![0.0; sides * n],
            offset: vec![0.0; sides],
            sides: 0,
            lo: vec![0.0; n],
            hi: vec![0.0; n],
            nearest: Nearest::new(n),
            given: vec![0.0; n],
        }
    }

    /// Move `cmd` to the nearest command within the acceleration limit from `prev` (`a`, `dt`)
    /// and the velocity limits that keeps the first-order braking rule of every set-based level
    /// of `solver`. True if the sets meet; `cmd` is then that command, else it is unchanged.
    pub(super) fn project(
        &mut self,
        cmd: &mut [f64],
        prev: &[f64],
        a: &[f64],
        dt: f64,
        solver: &mut Solver,
    ) -> bool {
        let n = self.n;
        let mut stop: f64 = 0.0;
        {
            let v = &solver.params().velocity_limits;
            for i in 0..n {
                self.lo[i] = (prev[i] - a[i] * dt).max(-v[i]);
                self.hi[i] = (prev[i] + a[i] * dt).min(v[i]);
                stop = stop.max(self.lo[i].abs().max(self.hi[i].abs()) / a[i]);
            }
        }
        let lead = 0.5 * stop + dt;
        // The curved levels' bend along `cmd`'s brake path: σ there, less its tangent's
        // prediction (`limits::worst_excess`). It grows with the square of the lead.
        let own_lead = 0.5 * super::brake::stop_time(cmd, a) + dt;
        let probed = solver.has_curved();
        if probed {
            solver.probe_ahead(cmd, own_lead);
        }
        let stretch = (lead / own_lead).powi(2);
        self.sides = 0;
        for row in solver.safety_rows() {
            let ahead = solver.probed(row.level);
            let bend = if probed && ahead.is_finite() {
                let rate: f64 = row
                    .jacobian
                    .iter()
                    .zip(cmd.iter())
                    .map(|(j, u)| j * u)
                    .sum();
                ahead - row.value - own_lead * rate
            } else {
                0.0
            };
            for side in super::brake::sides(&row) {
                if self.sides * n >= self.normal.len() {
                    break;
                }
                let k = self.sides;
                for (w, j) in self.normal[k * n..(k + 1) * n].iter_mut().zip(row.jacobian) {
                    *w = side.sign * j;
                }
                // The room, less the bend towards this side: a level held at σ_s on a surface
                // that bends towards it must be pulled away at the rate the bend would take it.
                let towards = (side.sign * bend).max(0.0) * stretch;
                self.offset[k] = (side.room.max(0.0) - towards) / lead;
                self.sides += 1;
            }
        }
        let polytope = Polytope {
            rows: &self.normal[..self.sides * n],
            offsets: &self.offset[..self.sides],
            lo: &self.lo,
            hi: &self.hi,
        };
        // The solver's last point when the sets do not meet is outside some of them, the box
        // perhaps too: the command given stays.
        self.given.copy_from_slice(cmd);
        let found = self.nearest.solve(cmd, &polytope).is_ok();
        if !found {
            cmd.copy_from_slice(&self.given);
            return false;
        }
        // The box is the acceleration limit, kept exactly: the point is clamped into it, a
        // move of rounding size (10⁻⁹ rad/s where nearly dependent rows were active), which the
        // caller's check of the rule sees.
        for ((u, lo), hi) in cmd.iter_mut().zip(&self.lo).zip(&self.hi) {
            *u = u.clamp(*lo, *hi);
        }
        true
    }
}
