//! The command's limits after the solver: the acceleration limit and the **braking envelope**,
//! which together keep every safety threshold under the acceleration limit.
//!
//! # Why an envelope
//! The set-based framework (Di Lillo et al. 2019, eqs. 10–12) inserts a task at its activation
//! threshold σ_a and drives it to its safety threshold σ_s. That holds σ_s as long as the command
//! can turn round within the band |σ_a − σ_s|. Under an acceleration limit it cannot always: the
//! Jaco²'s joint 4 reaches its activation threshold at 0.628 rad/s, and braking at 4 rad/s² takes
//! v²/2a + v·dt = 0.056 rad against a band of 0.03 rad, so it went 0.02 rad past σ_s.
//!
//! # The rule
//! At every tick the command u must be one that can still be **braked to rest in time**: if from
//! now on the command were scaled down uniformly at the joint acceleration limits (every joint
//! slowing together, which keeps the direction of q̇ and so the priorities), no safety threshold
//! would be passed. That brake takes T(u) = max_i |u_i|/a_i, during which each σ keeps moving
//! along its row J (σ̇ = J u falls linearly to 0 with q̇), so the travel towards σ_s is
//!
//!   D(u) = σ̇_towards · (T(u)/2 + dt)
//!
//! (the dt for the one period the command runs before the next tick sees its effect). The rule is
//! D(u) ≤ σ − σ_s for every side of every set-based level: joint limits, distances,
//! manipulability alike. This is the velocity damper of Faverjon and Tournassoud (the approach
//! speed bounded by the distance) in the form the acceleration limiter can always honour: the
//! brake itself, u·(1 − dt/T), changes each joint by |u_i|·dt/T ≤ a_i·dt, and keeps the rule
//! true at the next tick (to first order: D_{k+1} = D_k − σ̇·dt − σ̇·dt²/2T ≤ d_{k+1}). So the
//! deceleration a σ is credited with is not a constant bound but what the uniform brake gives it,
//! ā = |σ̇|/T: exact for that brake, and conservative for a joint's own limit (it could brake
//! alone at a_j ≥ |q̇_j|/T).
//!
//! # One tick
//! 1. The acceleration limit: the change u − u_prev scaled by one factor to within a_i·dt
//!    (joints whose joint-limit task is active change on their own, so that they brake at
//!    their full a_i).
//! 2. If that command keeps the rule, it goes out. Else, if some joints changed on their own,
//!    the change is scaled by one factor for all joints instead: a convex combination of the
//!    last command and the solver's, so a σ that both move away from its threshold is moved
//!    away by it too (the mix with a joint at its own rate approached it: an active
//!    self-collision task held at 3 % of its way out for seconds, beside a joint at its limit).
//!    If that keeps the rule, it goes out.
//! 3. Else the command goes as far from the brake b = u_prev·(1 − dt/T(u_prev)) towards it as
//!    the rule allows (bisection on the segment; both ends are within the acceleration limits,
//!    so every point between is). The arm slows before the threshold as much as needed, and not
//!    earlier.
//! 4. If even the brake breaks the rule, no command on that segment can keep it: the threshold
//!    was already inside the braking distance when the tick began (an obstacle set arrived in
//!    front of a moving arm, a threshold or the acceleration limit was changed at run time, or a
//!    curved σ turned faster than the first-order prediction saw: below). It is reported
//!    ([`BrakingPass`]), and the command is the brake or the limited command, whichever keeps
//!    the threshold better, or
//! 5. the solver's own command, if that keeps the threshold better and the pass predicted
//!    within the limit is more than [`YIELD_ABOVE`] of the band: the acceleration limit yields
//!    for this tick ([`Limited::yielded`]), since the safety threshold is the framework's
//!    promise and the acceleration limit a comfort of the hardware's; for less, the limit
//!    holds.
//!
//! For a joint limit σ is linear, the prediction exact, and steps 4–5 never happen with a fair
//! start (`tests/safety_limits.rs`). A distance's J can turn within a step (the witness point of
//! a capsule moving from one end to the other as it tilts over the table, a second pair coming
//! in under the soft minimum), and then the first-order prediction is late: in 200 random runs
//! of the default, the brake alone let the table be passed by up to 4.5 mm.
//!
//! Outside step 5 the acceleration limit holds on every tick, and the envelope never steps the
//! command.
//! A safety stop (stale or bad state, a solver error) is not limited: it is zero at once.
//!
//! Allocation-free after [`CommandLimits::new`].

use crate::solver::Solver;

/// The fraction of a side's band |σ_a − σ_s| the envelope's prediction may exceed the room by
/// before a command counts as breaking the rule: numerical slack only (3·10⁻⁶ rad on a Jaco²
/// joint), so that a task held at its threshold by eq. (10) is not braked for rounding.
pub const ENVELOPE_SLACK: f64 = 1e-4;

/// The predicted pass, as a fraction of the band, below which the acceleration limit never
/// yields (step 5): 1 % of the band (0.1 mm of a distance task's 1 cm, 3·10⁻⁴ rad of a joint's
/// 0.03), the tolerance within which a sample does not count as past σ_s. Yielding a step of up
/// to 1 rad/s for a pass of micrometres was most of the yields in the rollouts.
pub const YIELD_ABOVE: f64 = 0.01;

/// Bisection steps on the segment from the brake to the limited command: the command comes
/// within 2⁻¹² of the segment's length of the largest that keeps the rule.
const BISECTION_STEPS: usize = 12;

/// A safety threshold that braking cannot keep (step 4 of the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrakingPass {
    /// The set-based level.
    pub level: usize,
    /// How far past σ_s the brake is predicted to take it [σ units].
    pub predicted_past: f64,
}

/// A pass forced by braking, followed from the tick it was found until it is over: while the
/// level goes on towards its safety threshold, while it is past it, and never once it is back
/// at it or turned round before reaching it. So every sample past σ_s that the brake could not
/// avoid is counted as forced, however many ticks later it comes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrakingLatch {
    /// The pass as found.
    pub pass: BrakingPass,
    /// σ − σ_s at the last tick [σ units].
    margin: f64,
    /// The level has been past σ_s since.
    reached: bool,
}

impl BrakingLatch {
    /// Follow `pass`, found where the level's margin to σ_s is `margin`.
    pub fn new(pass: BrakingPass, margin: f64) -> Self {
        Self {
            pass,
            margin,
            reached: margin < 0.0,
        }
    }

    /// The next tick's margin: `None` once the pass is over.
    pub fn follow(mut self, margin: f64) -> Option<Self> {
        let over = if margin < 0.0 {
            self.reached = true;
            false
        } else {
            // Back inside after the pass, or turned round before it (a tick that did not move
            // it, dt = 0 under a slow /clock, has not turned round).
            self.reached || margin > self.margin
        };
        self.margin = margin;
        (!over).then_some(self)
    }
}

/// What the limits did at one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limited {
    /// The largest change of a joint's command [rad/s].
    pub change: f64,
    /// 1 when the acceleration-limited command kept the braking rule; below 1, how far from the
    /// brake towards it the command went (0: the brake).
    pub envelope: f64,
    /// A threshold the brake could not keep, if any.
    pub braking: Option<BrakingPass>,
    /// The acceleration limit yielded at this tick: the brake could not keep a threshold and
    /// the solver's own command kept it better (step 5 of the module docs).
    pub yielded: bool,
}

impl Limited {
    /// Nothing limited yet.
    pub const NONE: Self = Self {
        change: 0.0,
        envelope: 1.0,
        braking: None,
        yielded: false,
    };

    /// A safety stop's command `cmd` (zero, at once), after `prev`.
    pub fn stop(cmd: &[f64], prev: &[f64]) -> Self {
        Self {
            change: crate::servo::largest_change(cmd, prev),
            ..Self::NONE
        }
    }
}

/// The acceleration limit and the braking envelope, with their scratch space.
#[derive(Debug, Clone)]
pub struct CommandLimits {
    /// a_i [rad/s²], if the command's acceleration is limited.
    accel: Option<Vec<f64>>,
    /// The braking envelope on (always, but for [`CommandLimits::plain_rate_limit`]).
    envelope: bool,
    scratch: Scratch,
}

/// The commands the envelope compares, allocated once.
#[derive(Debug, Clone)]
struct Scratch {
    /// The solver's command, before the acceleration limit.
    desired: Vec<f64>,
    brake: Vec<f64>,
    /// The acceleration-limited command.
    limited: Vec<f64>,
    trial: Vec<f64>,
}

impl CommandLimits {
    /// Limits for `n` joints; `accel` is `max_joint_acceleration` (none: no limit and no
    /// envelope, the solver's own set-based logic alone holds the thresholds).
    pub fn new(n: usize, accel: Option<Vec<f64>>) -> Self {
        Self {
            accel,
            envelope: true,
            scratch: Scratch {
                desired: vec![0.0; n],
                brake: vec![0.0; n],
                limited: vec![0.0; n],
                trial: vec![0.0; n],
            },
        }
    }

    /// The acceleration limit alone, without the braking envelope: what the controller did
    /// before it, which passes joint 4's safety threshold in issue 17's reproducer. For the
    /// comparison `setik reproduce` plots; nothing else turns the envelope off.
    pub(crate) fn plain_rate_limit(&mut self) {
        self.envelope = false;
    }

    /// The acceleration limit, if any.
    pub fn acceleration(&self) -> Option<&[f64]> {
        self.accel.as_deref()
    }

    /// Limit `cmd` (the solver's q̇, saturated) given the previous command `prev`, the period
    /// `dt` and the running `solver` (its set-based rows at this state). `own`: joints (bit i)
    /// whose joint-limit level is active, which change on their own.
    pub fn apply(
        &mut self,
        cmd: &mut [f64],
        prev: &[f64],
        dt: f64,
        own: u64,
        solver: &Solver,
    ) -> Limited {
        let mut limited = Limited::NONE;
        if let Some(a) = self.accel.as_deref() {
            self.scratch.desired.copy_from_slice(cmd);
            crate::servo::limit_acceleration(cmd, prev, a, dt, own);
            if self.envelope && worst_excess(solver, cmd, a, dt).excess > ENVELOPE_SLACK {
                // The joints that change on their own break the command's direction: their
                // mix with the others can approach a threshold that both the last command and
                // the solver's move away from (an active self-collision task, stuck at 3 % of
                // its way out for seconds, beside a joint at its limit). The envelope works on
                // the uniformly limited command, a convex combination of the two.
                if own != 0 {
                    cmd.copy_from_slice(&self.scratch.desired);
                    crate::servo::limit_acceleration(cmd, prev, a, dt, 0);
                }
                if worst_excess(solver, cmd, a, dt).excess > ENVELOPE_SLACK {
                    self.scratch
                        .envelope(cmd, prev, a, dt, solver, &mut limited);
                }
            }
        }
        limited.change = crate::servo::largest_change(cmd, prev);
        limited
    }
}

impl Scratch {
    /// Steps 3–5 of the module docs, for an acceleration-limited `cmd` that breaks the rule.
    fn envelope(
        &mut self,
        cmd: &mut [f64],
        prev: &[f64],
        a: &[f64],
        dt: f64,
        solver: &Solver,
        limited: &mut Limited,
    ) {
        let factor = (1.0 - dt / stop_time(prev, a).max(f64::MIN_POSITIVE)).max(0.0);
        for (b, p) in self.brake.iter_mut().zip(prev) {
            *b = p * factor;
        }
        let brake = worst_excess(solver, &self.brake, a, dt);
        if brake.excess > ENVELOPE_SLACK {
            limited.envelope = 0.0;
            // Within the acceleration limit, the brake or the limited command, whichever
            // keeps the threshold better.
            let within = worst_excess(solver, cmd, a, dt);
            let best = if within.excess < brake.excess {
                within
            } else {
                cmd.copy_from_slice(&self.brake);
                brake
            };
            limited.braking = Some(BrakingPass {
                level: best.level,
                predicted_past: best.excess.max(0.0) * best.band,
            });
            // Step 5: the solver's own command, if it keeps the threshold where nothing
            // within the limit can (the acceleration limit yields for this tick, and says so).
            limited.yielded = best.excess > YIELD_ABOVE
                && worst_excess(solver, &self.desired, a, dt).excess < best.excess;
            if limited.yielded {
                cmd.copy_from_slice(&self.desired);
            }
            return;
        }
        self.limited.copy_from_slice(cmd);
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..BISECTION_STEPS {
            let mid = 0.5 * (lo + hi);
            blend(&mut self.trial, &self.brake, &self.limited, mid);
            if worst_excess(solver, &self.trial, a, dt).excess <= ENVELOPE_SLACK {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        blend(cmd, &self.brake, &self.limited, lo);
        limited.envelope = lo;
    }
}

/// out = b + t·(c − b).
fn blend(out: &mut [f64], b: &[f64], c: &[f64], t: f64) {
    for ((o, b), c) in out.iter_mut().zip(b).zip(c) {
        *o = b + t * (c - b);
    }
}

/// T(u) = max_i |u_i|/a_i: how long the uniform brake takes to bring `u` to rest [s].
pub fn stop_time(u: &[f64], a: &[f64]) -> f64 {
    u.iter()
        .zip(a)
        .map(|(u, a)| u.abs() / a)
        .fold(0.0, f64::max)
}

/// The side of a set-based level that a command comes closest to breaking the rule on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Excess {
    /// (D(u) − room) / band: ≤ 0 where the rule holds.
    pub excess: f64,
    /// The level.
    pub level: usize,
    /// That side's band |σ_a − σ_s|.
    pub band: f64,
}

/// The largest (D(u) − room) / band over every side of every set-based level, with its level
/// and band: ≤ 0 when braking `u` uniformly from now on keeps every safety threshold (module
/// docs).
///
/// First order: a second-order term from J̇ ≈ (J_k − J_{k−1})/dt was tried and made the
/// distance tasks' passes worse (46 of 200 runs past σ_s against 17): the estimate follows the
/// witness points' jumps a step late. The curvature is answered in the solver instead, by the
/// active task's feed-forward (`solver::curvature_drift`).
pub fn worst_excess(solver: &Solver, u: &[f64], a: &[f64], dt: f64) -> Excess {
    let lead = 0.5 * stop_time(u, a) + dt;
    let mut worst = Excess {
        excess: f64::NEG_INFINITY,
        level: 0,
        band: 1.0,
    };
    for row in solver.safety_rows() {
        let rate: f64 = row.jacobian.iter().zip(u).map(|(j, v)| j * v).sum();
        let t = row.thresholds;
        // (σ − σ_s towards the side, the approach speed towards it, the band).
        let sides = [
            t.lower()
                .map(|s| (row.value - s.safety, -rate, s.activation - s.safety)),
            t.upper()
                .map(|s| (s.safety - row.value, rate, s.safety - s.activation)),
        ];
        for (room, approach, band) in sides.into_iter().flatten() {
            if approach <= 0.0 {
                continue;
            }
            let excess = (approach * lead - room.max(0.0)) / band;
            if excess > worst.excess {
                worst = Excess {
                    excess,
                    level: row.level,
                    band,
                };
            }
        }
    }
    worst
}
