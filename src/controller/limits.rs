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
//! For a curved σ (a distance, the manipulability) the tangent is not enough: a capsule tilting
//! over the table moves its witness point from one end to the other, a second pair comes in
//! under the soft minimum, and σ along the brake's path falls faster than J u says. The rule
//! then also **looks ahead**: σ itself at the end of the brake's path, q + (T/2 + dt)·u, a
//! straight segment in joint space since the brake keeps the direction ([`worst_excess`],
//! `solver/probe.rs`). The deceleration the rule credits a σ with is therefore what the uniform
//! brake gives it along its real path, not a constant bound derived from the joint limits:
//! ā = |σ̇|/T to first order, exact for that brake and conservative for a joint's own limit
//! (it could brake alone at a_j ≥ |q̇_j|/T), with the path's bend looked ahead for the rest.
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
//! 3. Else the **nearest command within the acceleration limit that keeps the rule** goes out
//!    (`steer.rs`: the projection onto the acceleration box and one half-space per side,
//!    each curved side's room shrunk by its bend; checked against the full rule, and projected
//!    once more from there if the bend moved). This is what holds a task that eq. (10) keeps at
//!    σ_s while the tip slides along it: braking uniformly would follow a straight line through
//!    the curved threshold (8.7 mm into the table in one of 200 runs), slowing down within the
//!    old command's direction left a held task sinking 1 µm a tick for seconds, while steering
//!    keeps its approach within its room at every tick.
//! 4. Else (the half-spaces and the box do not meet in a command the full rule accepts), the
//!    command goes as far from the brake b = u_prev·(1 − dt/T(u_prev)) towards the limited one
//!    as the rule allows (bisection on the segment; both ends are within the acceleration
//!    limits, so every point between is).
//! 5. If even the brake breaks the rule, nothing tried within the acceleration limit keeps it:
//!    the threshold was already inside the braking distance when the tick began (an obstacle
//!    set arrived in front of a moving arm, a threshold or the acceleration limit was changed at
//!    run time). It is reported ([`BrakingPass`]), and the command is the limited one, the
//!    steered one or the brake, whichever keeps the threshold best.
//!
//! The acceleration limit holds on every tick: the envelope never steps the command, and never
//! yields. In 10⁴ random runs of the default at up to 0.3 m/s, and in 10⁴ among random
//! obstacles near the paths, no safety threshold of any kind is passed, forced or not
//! (`tests/safety_limits.rs`; docs/how-it-works.md, "The acceleration limit and the braking envelope"). A
//! safety stop (stale or bad state, a solver error, a command that is not finite) is not
//! limited: it is zero at once.
//!
//! Allocation-free after [`CommandLimits::new`].

pub use super::brake::ENVELOPE_SLACK;
use super::brake::{sides, stop_time, Side};
use crate::solver::Solver;

/// Projections in step 3: the second starts from the first's command, with the curved levels'
/// bend along its own brake path.
const STEER_ROUNDS: usize = 2;

/// Bisection steps on the segment from the brake to the limited command: the command comes
/// within 2⁻¹² of the segment's length of the largest that keeps the rule.
const BISECTION_STEPS: usize = 12;

/// A safety threshold that braking cannot keep (step 5 of the module docs).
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
    /// 1 when the acceleration-limited command kept the braking rule; below 1 the envelope
    /// changed it: steered (step 3), 1 less the largest change as a share of a joint's
    /// acceleration box; slowed (step 4), how far from the brake towards it the command went;
    /// 0 when nothing kept the rule (step 5).
    pub envelope: f64,
    /// A threshold the brake could not keep, if any.
    pub braking: Option<BrakingPass>,
}

impl Limited {
    /// Nothing limited yet.
    pub const NONE: Self = Self {
        change: 0.0,
        envelope: 1.0,
        braking: None,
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
    steer: super::steer::Steer,
}

impl CommandLimits {
    /// Limits for `n` joints and `levels` set-based levels; `accel` is `max_joint_acceleration` (none: no limit and no
    /// envelope, the solver's own set-based logic alone holds the thresholds).
    pub fn new(n: usize, levels: usize, accel: Option<Vec<f64>>) -> Self {
        Self {
            accel,
            envelope: true,
            scratch: Scratch {
                desired: vec![0.0; n],
                brake: vec![0.0; n],
                limited: vec![0.0; n],
                steer: super::steer::Steer::new(n, levels),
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
    /// whose joint-limit level is active, which change on their own. `arrived`: what the
    /// thresholds are measured against changed since the last tick (the start, a new obstacle
    /// set, a new hierarchy); a level then already inside its braking distance is reported as
    /// a pass forced by braking ([`inside_braking_distance`]), whatever the envelope manages.
    pub fn apply(
        &mut self,
        cmd: &mut [f64],
        prev: &[f64],
        dt: f64,
        own: u64,
        arrived: bool,
        solver: &mut Solver,
    ) -> Limited {
        let mut limited = Limited::NONE;
        if let Some(a) = self.accel.as_deref() {
            if arrived {
                limited.braking = inside_braking_distance(solver, prev, a, dt);
            }
            self.scratch.desired.copy_from_slice(cmd);
            crate::servo::limit_acceleration(cmd, prev, a, dt, own);
            if self.envelope {
                let mut within = worst_excess(solver, cmd, a, dt);
                // The joints that change on their own break the command's direction: their
                // mix with the others can approach a threshold that both the last command and
                // the solver's move away from (an active self-collision task, stuck at 3 % of
                // its way out for seconds, beside a joint at its limit). The envelope works on
                // the uniformly limited command, a convex combination of the two.
                if within.excess > 0.0 && own != 0 {
                    cmd.copy_from_slice(&self.scratch.desired);
                    crate::servo::limit_acceleration(cmd, prev, a, dt, 0);
                    within = worst_excess(solver, cmd, a, dt);
                }
                if within.excess > 0.0 {
                    self.scratch
                        .envelope(cmd, within, prev, a, dt, solver, &mut limited);
                }
            }
        }
        limited.change = crate::servo::largest_change(cmd, prev);
        limited
    }
}

impl Scratch {
    /// Steps 3–5 of the module docs, for an acceleration-limited `cmd` that breaks the rule
    /// by `within` ([`worst_excess`] of `cmd`).
    #[allow(clippy::too_many_arguments)]
    fn envelope(
        &mut self,
        cmd: &mut [f64],
        within: Excess,
        prev: &[f64],
        a: &[f64],
        dt: f64,
        solver: &mut Solver,
        limited: &mut Limited,
    ) {
        // Step 3: the nearest command within the acceleration limit that keeps the rule
        // (`steer.rs`), if there is one.
        self.trial.copy_from_slice(cmd);
        let mut steered = Excess {
            excess: f64::INFINITY,
            ..within
        };
        for _ in 0..STEER_ROUNDS {
            if !self.steer.project(&mut self.trial, prev, a, dt, solver) {
                break;
            }
            steered = worst_excess(solver, &self.trial, a, dt);
            if steered.excess <= 0.0 {
                limited.envelope = 1.0 - box_share(&self.trial, cmd, a, dt);
                cmd.copy_from_slice(&self.trial);
                return;
            }
        }
        // Step 4: as far from the brake towards the limited command as the rule allows.
        let factor = (1.0 - dt / stop_time(prev, a).max(f64::MIN_POSITIVE)).max(0.0);
        for (b, p) in self.brake.iter_mut().zip(prev) {
            *b = p * factor;
        }
        let brake = worst_excess(solver, &self.brake, a, dt);
        if brake.excess <= 0.0 {
            self.limited.copy_from_slice(cmd);
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..BISECTION_STEPS {
                let mid = 0.5 * (lo + hi);
                blend(&mut self.trial, &self.brake, &self.limited, mid);
                if worst_excess(solver, &self.trial, a, dt).excess <= 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            blend(cmd, &self.brake, &self.limited, lo);
            limited.envelope = lo;
            return;
        }
        // Step 5: nothing within the acceleration limit keeps the rule. The limited command,
        // the steered one or the brake, whichever keeps the threshold best; a pass forced by
        // braking.
        limited.envelope = 0.0;
        let mut best = within;
        if steered.excess < best.excess {
            cmd.copy_from_slice(&self.trial);
            best = steered;
        }
        if brake.excess < best.excess {
            cmd.copy_from_slice(&self.brake);
            best = brake;
        }
        limited.braking = Some(BrakingPass {
            level: best.level,
            predicted_past: best.past(),
        });
    }
}

/// The level furthest inside its braking distance, if any: where the last command `prev`,
/// braked uniformly, travels further towards σ_s than σ − σ_s (first order; a level already
/// past σ_s counts however it moves), by more than [`ENVELOPE_SLACK`] of its band. This is the
/// issue's definition of a pass braking cannot avoid: σ̇²/2ā + |σ̇|·dt > σ − σ_s, with ā what
/// the uniform brake gives σ.
pub fn inside_braking_distance(
    solver: &Solver,
    prev: &[f64],
    a: &[f64],
    dt: f64,
) -> Option<BrakingPass> {
    let mut worst: Option<(f64, BrakingPass)> = None;
    for (level, side, travel) in tangent_travels(solver, prev, a, dt) {
        let past = travel - side.room;
        let over = past / side.band;
        if over > ENVELOPE_SLACK && worst.is_none_or(|(w, _)| over > w) {
            let pass = BrakingPass {
                level,
                predicted_past: past,
            };
            worst = Some((over, pass));
        }
    }
    worst.map(|(_, p)| p)
}

/// The largest |u_i − c_i| as a share of joint i's acceleration box (2·a_i·dt wide).
fn box_share(u: &[f64], c: &[f64], a: &[f64], dt: f64) -> f64 {
    u.iter()
        .zip(c)
        .zip(a)
        .map(|((u, c), a)| (u - c).abs() / (2.0 * a * dt))
        .fold(0.0, f64::max)
        .min(1.0)
}

/// out = b + t·(c − b).
fn blend(out: &mut [f64], b: &[f64], c: &[f64], t: f64) {
    for ((o, b), c) in out.iter_mut().zip(b).zip(c) {
        *o = b + t * (c - b);
    }
}

/// The side of a set-based level that a command comes closest to breaking the rule on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Excess {
    /// (floor − σ at the brake's end) / band, both as σ − σ_s ([`Side::floor`]): ≤ 0 where
    /// the rule holds.
    pub excess: f64,
    /// The level.
    pub level: usize,
    /// σ − σ_s towards the side at the brake's end, as predicted (negative: past it).
    pub end: f64,
}

impl Excess {
    /// How far past σ_s the brake's end is predicted to be [σ units]; 0 if not past.
    pub fn past(&self) -> f64 {
        (-self.end).max(0.0)
    }

    /// Take the prediction that `side` of `level` ends at `end` (σ − σ_s) if it breaks the
    /// rule the most.
    fn raise(&mut self, end: f64, level: usize, side: Side) {
        // A prediction that is not a number keeps nothing: it breaks the rule.
        let excess = match (side.floor() - end) / side.band {
            e if e.is_nan() => f64::INFINITY,
            e => e,
        };
        if excess > self.excess {
            *self = Self { excess, level, end };
        }
    }
}

/// The side of every set-based level whose brake from `u` ends furthest below its floor, as
/// (floor − σ at the end) / band, with its level: ≤ 0 when braking `u` uniformly from
/// now on keeps every safety threshold (module docs; [`Side::floor`]).
///
/// Two tests, both of which the command must pass:
/// - **the tangent**: σ̇ = J u falling linearly to 0 over the brake, D(u) = σ̇·(T/2 + dt), for
///   every level (exact for a joint limit);
/// - **the look-ahead**, for a curved level (a distance, the manipulability) whose tangent ends
///   within [`PROBE_WITHIN`] bands of σ_s, or, for a distance, whose fastest possible closing
///   over the brake does ([`Solver::closing_speed_bound`]: the soft minimum's row hides a
///   second pair closing fast a few s beyond the closest; on a UR5e at 3.14 rad/s such a pair
///   went 2.2 cm through the padded bodies): σ itself at the end of the brake's path,
///   q + (T/2 + dt)·u ([`Solver::probe_ahead`]), must not be below the floor either. Along
///   that short straight path σ is, to second order, a parabola: if it bends away from σ_s
///   its tangent is below it and the first test holds the whole path; if it bends towards
///   σ_s its lowest point is an end, and the second test holds it. Either way the brake
///   of the next tick, a part of the same path, keeps it too, so the brake never has to be
///   refused (step 5) for a curved σ that the tangent alone saw too late. A 6-joint arm's
///   w = |det J| is not smooth at its singularity; the probe gives it the sign of det J
///   relative to the step's, so that a path across the singularity ends below σ_s
///   (`solver/probe.rs`).
///
/// A second-order term from J̇ ≈ (J_k − J_{k−1})/dt was tried before the look-ahead and made
/// the distance tasks' passes worse (46 of 200 runs past σ_s against 17): the estimate follows
/// the witness points' jumps a step late. The look-ahead evaluates σ where the arm will be.
pub fn worst_excess(solver: &mut Solver, u: &[f64], a: &[f64], dt: f64) -> Excess {
    let mut worst = Excess {
        excess: f64::NEG_INFINITY,
        level: 0,
        end: f64::INFINITY,
    };
    let lead = 0.5 * stop_time(u, a) + dt;
    let mut probe = false;
    for (level, side, travel) in tangent_travels(solver, u, a, dt) {
        // A distance's row is the soft minimum's mean over its pairs: a second pair a few s
        // beyond the closest, closing fast, hardly moves it. Its travel is bounded by the
        // fastest any pair can close over the brake, and within that the look-ahead runs.
        let near = |travel: f64| side.room - travel < PROBE_WITHIN * side.band;
        probe |= solver.is_curved(level)
            && (near(travel) || near(solver.closing_speed_bound(level, u) * lead));
        worst.raise(side.room - travel, level, side);
    }
    if probe {
        solver.probe_ahead(u, lead);
        for row in solver.safety_rows() {
            let ahead = solver.probed(row.level);
            if ahead.is_nan() {
                continue;
            }
            for side in sides(&row) {
                worst.raise(side.sign * (side.safety - ahead), row.level, side);
            }
        }
    }
    worst
}

/// How many bands short of σ_s the tangent's prediction may end and still be looked ahead
/// along (the look-ahead's trigger). A link's path bends away from its tangent by about
/// r·θ²/2 over the brake: 1 mm at the Jaco²'s full speed (0.63 rad/s for 0.09 s at 0.7 m), a
/// tenth of a distance task's 1 cm band; two bands leave room for the witness points' jumps.
/// Beyond it the look-ahead is not run, and the tick costs what the tangent costs.
pub const PROBE_WITHIN: f64 = 2.0;

/// The tangent's prediction for every side of every set-based level: (level, side, travel),
/// the travel towards σ_s of braking `u` uniformly, σ̇·(T(u)/2 + dt) with σ̇ = J u, or 0 where
/// σ moves away (module docs, "The rule").
fn tangent_travels<'a>(
    solver: &'a Solver,
    u: &'a [f64],
    a: &[f64],
    dt: f64,
) -> impl Iterator<Item = (usize, Side, f64)> + 'a {
    let lead = 0.5 * stop_time(u, a) + dt;
    solver.safety_rows().flat_map(move |row| {
        let rate: f64 = row.jacobian.iter().zip(u).map(|(j, v)| j * v).sum();
        sides(&row).map(move |side| (row.level, side, (side.sign * rate).max(0.0) * lead))
    })
}
