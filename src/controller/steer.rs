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
//! by **Dykstra's alternating projections** (Boyle and Dykstra 1986): each set's projection is
//! closed-form (a clamp, a step along J), the iteration converges to the nearest point of the
//! intersection, and it allocates nothing. If the intersection is empty, no command within the
//! acceleration limit keeps every threshold: a pass forced by braking.
//!
//! Allocation-free after [`Steer::new`].

use crate::solver::Solver;

/// Most Dykstra sweeps (each (sides + 1)·n multiply-adds); a sweep that no longer moves the
/// point ends them sooner.
const SWEEPS: usize = 60;

/// The half-spaces, the box and Dykstra's increments, allocated once.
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
    /// Dykstra's increments: one per half-space, then the box's.
    increment: Vec<f64>,
    /// x + increment, the point projected.
    y: Vec<f64>,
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
            increment: vec![0.0; (sides + 1) * n],
            y: vec![0.0; n],
        }
    }

    /// Move `cmd` to the nearest command within the acceleration limit from `prev` (`a`, `dt`)
    /// and the velocity limits that keeps the first-order braking rule of every set-based level
    /// of `solver`. True if the sets meet (to 10⁻⁹); `cmd` is then that command.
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
        let own_lead = 0.5 * super::limits::stop_time(cmd, a) + dt;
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
            for side in super::limits::sides(&row) {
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
        self.increment.fill(0.0);
        for _ in 0..SWEEPS {
            let mut moved: f64 = 0.0;
            for k in 0..=self.sides {
                let inc = &mut self.increment[k * n..(k + 1) * n];
                for ((y, x), p) in self.y.iter_mut().zip(cmd.iter()).zip(inc.iter()) {
                    *y = x + p;
                }
                if k < self.sides {
                    let w = &self.normal[k * n..(k + 1) * n];
                    let ww: f64 = w.iter().map(|w| w * w).sum();
                    let over = dot(w, &self.y) - self.offset[k];
                    if over > 0.0 && ww > 0.0 {
                        for (y, w) in self.y.iter_mut().zip(w) {
                            *y -= over / ww * w;
                        }
                    }
                } else {
                    for ((y, lo), hi) in self.y.iter_mut().zip(&self.lo).zip(&self.hi) {
                        *y = y.clamp(*lo, *hi);
                    }
                }
                for ((p, x), y) in inc.iter_mut().zip(cmd.iter_mut()).zip(&self.y) {
                    *p += *x - *y;
                    moved = moved.max((*x - *y).abs());
                    *x = *y;
                }
            }
            // A sweep that moved the point by less than 10⁻¹² has converged.
            if moved < 1e-12 {
                break;
            }
        }
        self.feasible(cmd)
    }

    /// `u` within the box and every half-space (to 10⁻⁹).
    fn feasible(&self, u: &[f64]) -> bool {
        let n = self.n;
        let in_box = u
            .iter()
            .zip(&self.lo)
            .zip(&self.hi)
            .all(|((u, lo), hi)| *u >= lo - 1e-9 && *u <= hi + 1e-9);
        in_box
            && (0..self.sides)
                .all(|k| dot(&self.normal[k * n..(k + 1) * n], u) <= self.offset[k] + 1e-9)
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}
