//! The node's per-tick logic as plain data, with time as an argument: measurements and goals in,
//! a joint velocity command out. No ROS, no clock, no allocation per tick (a goal that arrives
//! may allocate when it is queued, never the tick).
//!
//! What it adds around [`Solver`]:
//! - **Start without a jump**: until the first valid state nothing moves; then the target is the
//!   current pose, and waypoints are queued behind it ([`Trajectory`]).
//! - **Watchdog**: no measurement for `state_timeout` ⇒ zero command and [`Status::StaleState`];
//!   the trajectory clock stops meanwhile, so the target does not run away while the arm waits,
//!   and control resumes from where it was when fresh states return.
//! - **Bad state**: NaN/inf or wrong length never reaches the solver: zero command,
//!   [`Status::BadState`].
//! - **Slow feedback**: between measurements the state is predicted from the node's own
//!   commands, q̂ ← q̂ + q̇_cmd·dt within the position limits (the kinova driver reports at
//!   10 Hz but needs 100 Hz commands); a measurement replaces the prediction.
//! - **Goal outcomes** ([`GoalOptions`]): the reference waits at each waypoint until the *tip*
//!   is there (within the position and orientation tolerances; its hold counts from then), and
//!   then [`Event::WaypointReached`]; [`Event::PathDone`] when the last one is. A waypoint the
//!   tip cannot reach ends in [`Event::GoalBlocked`] (a set-based task active and the error
//!   down by no more than 0.5 mm over `stall_s`; it names that task) or [`Event::GoalTimeout`]
//!   (`time_tolerance` after the reference arrived), and then `on_failure`: hold, skip or clear.
//! - **Servoing** ([`crate::servo`]): a twist drives the operational task's reference
//!   ([`Controller::twist`]); a joint jog puts a joint-velocity task in the operational task's
//!   place, below the safety tasks ([`Controller::jog`]). A servo command takes over from a
//!   running path, which is dropped ([`Event::PathDropped`]); a goal takes over from servoing.
//!   After `incoming_command_timeout` without a command the reference decelerates to rest and
//!   holds ([`Event::ServoStopped`]).
//! - **Pause, resume, cancel**: a pause slows the path's clock to a stop within 1.5 times the
//!   path's own acceleration bound (and a servo reference to rest) and keeps the queue; a cancel drops the queue
//!   and the servo command, and the reference comes to rest from where it is.
//! - **Acceleration limit** (`max_joint_acceleration`) and **braking envelope** ([`limits`]):
//!   after the velocity saturation, the change of the command is scaled (one factor for all
//!   joints, keeping its direction) to within a_i·dt, a joint whose joint-limit task is active
//!   limited on its own so that it brakes at its full a_i. The command is then kept one that a
//!   uniform brake at the acceleration limits could still stop before every safety threshold.
//!   So a path replace, a switch, servo start and stop, a pause and a safety task's activation
//!   do not step the command. Only where no command within the limit can keep a threshold (a
//!   distance whose Jacobian turned within a step) does the limit yield for that tick, and the
//!   tick says so. A safety stop (stale or bad state, a solver error) is not limited.
//! - **Live hierarchy switch**: a [`Prepared`] hierarchy (built and validated off the control
//!   thread) is taken at a tick boundary; for `switch_blend_s` both hierarchies are solved and
//!   the command moves from the old one's to the new one's along
//!   q̇ = (1 − α)·q̇_old + α·q̇_new, α = t/T rising from 0 to 1, so it has no jump. The
//!   trajectory and the goal queue carry over. Both commands are within the velocity limits
//!   and so is any convex combination of them.

pub mod limits;

use nalgebra::Isometry3;

pub use limits::{BrakingPass, CommandLimits, Limited};

use crate::config::Config;
use crate::error::StepError;
use crate::hierarchy::Role;
use crate::servo::{JogReference, TwistFrame, TwistReference};
use crate::task::joint::JointPositions;
use crate::task::{Target, Task};
use crate::trajectory::Trajectory;
use crate::trajectory::{GoalOptions, Limits, OnGoalFailure, Waypoint};
use crate::{Error, Level, Solver, StepOutput};

/// Why the last command was what it was.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Status {
    /// No valid joint state received yet: zero command.
    WaitingForState,
    /// Solving normally.
    Running,
    /// The last measurement is older than the timeout: zero command.
    StaleState {
        /// Age of the last measurement [s].
        age_s: f64,
    },
    /// The last measurement was rejected: zero command.
    BadState(StepError),
    /// The solver refused the (predicted) state: zero command.
    SolverError(StepError),
}

impl Status {
    /// True when the command is the zero (safe) command.
    pub fn is_safe_stop(&self) -> bool {
        !matches!(self, Status::Running)
    }
}

/// A goal event, for the node's event topic.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// The tip reached waypoint `index` (counted over the node's life), within the tolerances.
    WaypointReached {
        /// Index.
        index: usize,
    },
    /// The tip cannot reach waypoint `index`: the set-based level `level` is active and the
    /// error has stalled.
    GoalBlocked {
        /// Waypoint index.
        index: usize,
        /// The hierarchy level holding the arm (the highest-priority active set-based one).
        level: usize,
        /// Distance from the tip to the waypoint [m].
        error_m: f64,
    },
    /// The tip has not reached waypoint `index` within the time tolerance after the reference.
    GoalTimeout {
        /// Waypoint index.
        index: usize,
        /// Distance from the tip to the waypoint [m].
        error_m: f64,
    },
    /// A servo command started driving (`jog`: a joint jog, else a twist).
    ServoStarted {
        /// A joint jog.
        jog: bool,
    },
    /// No servo command for `incoming_command_timeout`: the reference decelerates to rest.
    ServoStopped {
        /// The timeout [s].
        timeout_s: f64,
    },
    /// A servo command took over from a running path, which is dropped.
    PathDropped {
        /// The waypoint that was being approached.
        index: usize,
    },
    /// Paused: the reference decelerates to rest and holds; the queue is kept.
    Paused,
    /// Resumed.
    Resumed,
    /// Cancelled: the queue and the servo command are dropped.
    Cancelled {
        /// Waypoints dropped (those not reached yet).
        dropped: usize,
    },
    /// A switched-in hierarchy has fully taken over (the blend is over).
    SwitchDone,
    /// The incoming hierarchy could not be solved at the current state; the running one stays.
    SwitchAborted(StepError),
    /// The queue is done; tracking figures over the path.
    PathDone {
        /// RMS of |p_d − p| [m].
        rms_error_m: f64,
        /// Max of |p_d − p| [m].
        max_error_m: f64,
        /// Distance from the tip to the final waypoint [m].
        final_error_m: f64,
    },
}

impl Event {
    /// The event as text, as the node's `~/events` (std_msgs/String) and `setik simulate`
    /// print it: `kind key=value ...`; `level_names` name the levels it refers to.
    pub fn text(&self, level_names: &[String]) -> String {
        match self {
            Event::WaypointReached { index } => format!("waypoint_reached index={index}"),
            Event::GoalBlocked {
                index,
                level,
                error_m,
            } => format!(
                "goal_blocked index={index} task={} error_m={error_m:.6}",
                level_names.get(*level).map_or("?", String::as_str)
            ),
            Event::GoalTimeout { index, error_m } => {
                format!("goal_timeout index={index} error_m={error_m:.6}")
            }
            Event::ServoStarted { jog: true } => "servo_started mode=joint_jog".to_string(),
            Event::ServoStarted { jog: false } => "servo_started mode=twist".to_string(),
            Event::ServoStopped { timeout_s } => format!(
                "servo_stopped reason=no command for incoming_command_timeout={timeout_s}s; decelerating to rest"
            ),
            Event::PathDropped { index } => {
                format!("path_dropped index={index} reason=a servo command took over")
            }
            Event::Paused => "paused".to_string(),
            Event::Resumed => "resumed".to_string(),
            Event::Cancelled { dropped } => format!("cancelled dropped={dropped}"),
            Event::SwitchDone => "hierarchy_switched".to_string(),
            Event::SwitchAborted(e) => format!("hierarchy_switch_aborted reason={e}"),
            Event::PathDone {
                rms_error_m,
                max_error_m,
                final_error_m,
            } => format!(
                "path_done rms_error_m={rms_error_m:.6} max_error_m={max_error_m:.6} final_error_m={final_error_m:.6}"
            ),
        }
    }
}

/// Why the arm is held rather than driven (for `/diagnostics`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Hold {
    /// Nothing holds it: tracking a path or a servo command, or at rest with nothing to do.
    None,
    /// Zero command: no state yet, a stale or bad state, or a solver error.
    Status(Status),
    /// Paused ([`Controller::pause`]).
    Paused,
    /// The pending waypoint is blocked by this set-based level ([`Event::GoalBlocked`]).
    Blocked {
        /// The level.
        level: usize,
    },
    /// The servo command timed out; the reference is at rest or coming to rest.
    CommandTimeout,
}

/// What drives the operational level.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Drive {
    /// The waypoint queue.
    Path,
    /// A twist ([`Controller::twist`]).
    Twist,
    /// A joint jog ([`Controller::jog`]).
    Jog,
}

impl Drive {
    /// As in `/diagnostics`.
    pub fn name(self) -> &'static str {
        match self {
            Drive::Path => "path",
            Drive::Twist => "twist",
            Drive::Jog => "joint_jog",
        }
    }
}

/// A servo command refused (the reason is for `~/events`).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ServoError {
    /// Before the first state.
    #[error("no joint state received yet: the start pose is unknown")]
    NotStarted,
    /// While paused.
    #[error("paused: call ~/resume first")]
    Paused,
    /// A NaN or infinite entry.
    #[error("entry {index} is {value}: every entry must be finite")]
    NonFinite {
        /// Entry.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A jog of the wrong length.
    #[error("{given} velocities for {joints} joints")]
    Length {
        /// Given.
        given: usize,
        /// The chain's.
        joints: usize,
    },
    /// The chain has more joints than a joint-velocity task holds.
    #[error("joint jog needs a joint-velocity task of {joints} rows; at most {max}")]
    NoJogTask {
        /// The chain's joints.
        joints: usize,
        /// [`crate::task::MAX_ROWS`].
        max: usize,
    },
}

/// Name of the joint-velocity level appended for jogging (last, switched off until a jog).
pub const JOG_LEVEL: &str = "joint_jog";

/// Node timing and limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerOptions {
    /// Watchdog [s].
    pub state_timeout_s: f64,
    /// Predict the state from the commands between measurements.
    pub predict: bool,
    /// Trajectory bounds for incoming waypoints.
    pub limits: Limits,
    /// When a waypoint is reached, blocked or timed out.
    pub goal: GoalOptions,
    /// A servo command older than this stops driving [s].
    pub command_timeout_s: f64,
}

impl ControllerOptions {
    /// The options a configuration gives.
    pub fn from_config(cfg: &Config) -> Self {
        Self {
            state_timeout_s: cfg.timing.state_timeout_ms / 1000.0,
            predict: cfg.node.predict_state,
            limits: cfg.node.limits,
            goal: cfg.node.goal,
            command_timeout_s: cfg.node.incoming_command_timeout_s,
        }
    }
}

/// A hierarchy and its options, built off the control thread for [`Controller::switch`] (and
/// for the controller's start).
#[derive(Debug)]
pub struct Prepared {
    solver: Solver,
    out: StepOutput,
    op_level: usize,
    /// The first manipulability level, for the diagnostics.
    manipulability_level: Option<usize>,
    options: ControllerOptions,
    lower: Vec<f64>,
    upper: Vec<f64>,
    blend_s: f64,
    rate_hz: f64,
    /// The joint-velocity level for jogging (last), if the chain fits one.
    jog_level: Option<usize>,
    velocity_limits: Vec<f64>,
    /// The acceleration limit and the braking envelope ([`limits`]).
    limits: CommandLimits,
    /// The joint-limit levels and their joints: while one is active its joint brakes on its
    /// own ([`crate::servo::limit_acceleration`]).
    joint_limits: Vec<(usize, usize)>,
}

impl Prepared {
    /// Build the solver of a validated configuration; the options are the configuration's
    /// ([`ControllerOptions::from_config`]).
    ///
    /// # Errors
    /// [`Error::Invalid`] if the hierarchy has no equality frame task to follow goals, or the
    /// solver cannot be built.
    pub fn new(cfg: &Config) -> Result<Self, Error> {
        // The hierarchy, and the joint-velocity level that takes the operational level's place
        // while jogging: last, so that the configuration's level numbers stay; with the levels
        // between switched off it is right below the safety tasks (see `Controller::jog`).
        let n = cfg.model.dof();
        let mut hierarchy = cfg.hierarchy.clone();
        let jog_level = (n <= crate::task::MAX_ROWS).then_some(hierarchy.levels.len());
        if jog_level.is_some() {
            let gain = cfg
                .hierarchy
                .levels
                .iter()
                .find(|l| matches!(l.role(), Role::Equality) && !l.task().is_scalar())
                .map_or(1.0, |l| l.gain()[0]);
            let level = Level::new(
                JOG_LEVEL,
                Task::JointPositions(JointPositions::new((0..n).collect())),
                Role::Equality,
                gain,
            )
            .map_err(|e| Error::Invalid(e.to_string()))?;
            hierarchy.levels.push(level);
        }
        let mut solver = Solver::new(cfg.model.clone(), hierarchy, cfg.params.clone())?;
        if let Some(k) = jog_level {
            let _ = solver.set_enabled(k, false);
        }
        let h = solver.hierarchy();
        let joint_limits = h
            .safety_levels()
            .filter_map(|k| h.limited_joint(k).map(|j| (k, j)))
            .collect();
        let Some(op_level) = solver
            .hierarchy()
            .levels
            .iter()
            .position(|l| matches!(l.role(), Role::Equality) && !l.task().is_scalar())
        else {
            return Err(Error::Invalid(
                "the hierarchy has no equality position/orientation/pose level for the goals"
                    .into(),
            ));
        };
        Ok(Self {
            out: solver.output(),
            op_level,
            manipulability_level: solver
                .hierarchy()
                .levels
                .iter()
                .position(|l| matches!(l.task(), Task::Manipulability(_))),
            options: ControllerOptions::from_config(cfg),
            lower: cfg.model.joints.iter().map(|j| j.lower).collect(),
            upper: cfg.model.joints.iter().map(|j| j.upper).collect(),
            blend_s: cfg.node.switch_blend_s,
            rate_hz: cfg.timing.rate_hz,
            jog_level,
            velocity_limits: cfg.params.velocity_limits.clone(),
            limits: CommandLimits::new(n, cfg.node.max_joint_acceleration.clone()),
            joint_limits,
            solver,
        })
    }

    /// Switch the equality and optimization levels for `drive`: while jogging only the
    /// joint-velocity level (the set-based levels always stay); else all but it.
    fn set_drive(&mut self, drive: Drive) {
        let Some(jog) = self.jog_level else { return };
        for k in 0..self.solver.hierarchy().levels.len() {
            if matches!(self.solver.hierarchy().levels[k].role(), Role::SetBased(_)) {
                continue;
            }
            let _ = self
                .solver
                .set_enabled(k, (k == jog) == (drive == Drive::Jog));
        }
    }

    /// Set the joint-velocity level's target and feed-forward from the jog reference, then step.
    fn track_joints(&mut self, r: &JogReference, q: &[f64]) -> Result<(), StepError> {
        if let Some(k) = self.jog_level {
            let mut target = [0.0; crate::task::MAX_ROWS];
            target[..r.q.len()].copy_from_slice(&r.q);
            let _ = self.solver.set_target(k, Target::Joints(target), &r.qdot);
        }
        self.solver.step(q, &mut self.out)
    }

    /// The joints whose joint-limit level is active (bit i: joint i).
    fn braking_joints(&self) -> u64 {
        self.joint_limits
            .iter()
            .filter(|(k, j)| self.out.active[*k] && *j < 64)
            .fold(0u64, |m, (_, j)| m | 1 << j)
    }

    /// The acceleration limit and the braking envelope on `cmd`, after `prev`.
    fn limit(&mut self, cmd: &mut [f64], prev: &[f64], dt: f64) -> Limited {
        let own = self.braking_joints();
        self.limits.apply(cmd, prev, dt, own, &self.solver)
    }

    /// True if set-based level `k` is past its safety threshold at the last step.
    fn past_safety(&self, k: usize) -> bool {
        self.solver
            .hierarchy()
            .levels
            .get(k)
            .and_then(|l| l.thresholds())
            .is_some_and(|t| t.margin_to_safety(self.out.value[k]) < 0.0)
    }

    /// The control rate it was configured for [Hz] (the caller's loop runs at it).
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// Set the operational task's target and feed-forward, then step.
    fn track(
        &mut self,
        pose: &Isometry3<f64>,
        twist: &[f64; 6],
        q: &[f64],
    ) -> Result<(), StepError> {
        // Cannot fail: the pose and twist are finite, and a frame task takes its part of both.
        let _ = self
            .solver
            .set_target(self.op_level, Target::Pose(*pose), twist);
        self.solver.step(q, &mut self.out)
    }

    /// Step for the reference of `drive`.
    fn follow(&mut self, r: &Reference<'_>, q: &[f64]) -> Result<(), StepError> {
        match r {
            Reference::Pose(pose, twist) => self.track(pose, twist, q),
            Reference::Joints(j) => self.track_joints(j, q),
        }
    }
}

/// What the operational level follows this tick.
enum Reference<'a> {
    /// σ_d, σ̇_d of the operational (pose) level.
    Pose(Isometry3<f64>, [f64; 6]),
    /// The jog reference, for the joint-velocity level.
    Joints(&'a JogReference),
}

/// The per-tick controller.
#[derive(Debug)]
pub struct Controller {
    /// The running hierarchy.
    active: Box<Prepared>,
    /// A hierarchy being blended in, and how long it has been.
    incoming: Option<(Box<Prepared>, f64)>,
    /// A hierarchy no longer used, for the caller to drop off the control thread.
    retired: Option<Box<Prepared>>,
    traj: Trajectory,
    /// Estimated configuration (measurement or prediction).
    q_est: Vec<f64>,
    last_cmd: Vec<f64>,
    /// Time of the last valid measurement [s].
    last_measurement: Option<f64>,
    /// A measurement arrived since the last tick.
    fresh: bool,
    bad_state: Option<StepError>,
    status: Status,
    /// Trajectory time: advances only while running.
    traj_time: f64,
    last_tick: Option<f64>,
    started: bool,
    /// Path statistics since the queue last became non-empty.
    sum_sq: f64,
    max_err: f64,
    samples: usize,
    path_active: bool,
    /// The waypoint the tip is to reach next, and how its approach goes.
    goal: Approach,
    /// The last waypoint was reached: [`Event::PathDone`] at the next tick.
    done_pending: bool,
    drive: Drive,
    twist_ref: TwistReference,
    jog_ref: JogReference,
    /// A servo command drives (it has not timed out, been cancelled or paused).
    servo_driving: bool,
    /// Controller time of the last servo command [s].
    servo_at: f64,
    /// The servo command timed out (cleared by the next command).
    timed_out: bool,
    paused: bool,
    /// The path clock's rate: 1 running, ramping to 0 when paused.
    warp: f64,
    /// What the command's limits did at the last tick ([`limits`]).
    limited: Limited,
    /// A safety threshold that braking could not keep, latched while its level is past it.
    braking: Option<BrakingPass>,
    /// Events of inputs, or of a tick that had another: sent one per tick, oldest first.
    pending: Pending,
}

/// A few events waiting for their tick, without allocating (inputs between two ticks rarely
/// make more than two; a fifth drops the oldest).
#[derive(Debug, Default)]
struct Pending {
    slots: [Option<Event>; 4],
}

impl Pending {
    fn push(&mut self, e: Event) {
        if self.slots[3].is_some() {
            self.slots.rotate_left(1);
            self.slots[3] = None;
        }
        if let Some(free) = self.slots.iter_mut().find(|s| s.is_none()) {
            *free = Some(e);
        }
    }

    fn pop(&mut self) -> Option<Event> {
        let e = self.slots[0].take();
        self.slots.rotate_left(1);
        e
    }
}

/// How the tip's approach to the pending waypoint goes, once the reference is there.
#[derive(Debug, Clone, Copy, Default)]
struct Approach {
    /// Waypoint index (as [`crate::trajectory::Sample::waypoint`]).
    index: usize,
    /// Time since the reference arrived [s].
    held_s: f64,
    /// The smallest error so far [m], and when it was reached [s since arrival].
    best_m: f64,
    best_at_s: f64,
    /// A blocked or timed-out event was sent for it.
    failed: bool,
    /// The level a blocked event named.
    blocked_by: Option<usize>,
}

impl Approach {
    fn at(index: usize) -> Self {
        Self {
            index,
            best_m: f64::INFINITY,
            ..Self::default()
        }
    }
}

impl Controller {
    /// A controller for a validated configuration.
    ///
    /// # Errors
    /// As [`Prepared::new`].
    pub fn new(cfg: &Config) -> Result<Self, Error> {
        let active = Box::new(Prepared::new(cfg)?);
        let n = cfg.model.dof();
        Ok(Self {
            traj: Trajectory::new(Isometry3::identity(), active.options.limits, 1024),
            active,
            incoming: None,
            retired: None,
            q_est: vec![0.0; n],
            last_cmd: vec![0.0; n],
            last_measurement: None,
            fresh: false,
            bad_state: None,
            status: Status::WaitingForState,
            traj_time: 0.0,
            last_tick: None,
            started: false,
            sum_sq: 0.0,
            max_err: 0.0,
            samples: 0,
            path_active: false,
            goal: Approach::at(0),
            done_pending: false,
            drive: Drive::Path,
            twist_ref: TwistReference::new(Isometry3::identity(), [0.0; 6]),
            jog_ref: JogReference::new(n),
            servo_driving: false,
            servo_at: f64::NEG_INFINITY,
            timed_out: false,
            paused: false,
            warp: 1.0,
            limited: Limited::NONE,
            braking: None,
            pending: Pending::default(),
        })
    }

    /// Take `next` at this tick boundary: it is blended in over its `switch_blend_s` (at once
    /// when the command is zero anyway). Allocation-free. Returns a hierarchy that was still
    /// being blended in and is replaced, for the caller to drop off the control thread.
    ///
    /// # Errors
    /// `next` back if its chain has another number of joints (it cannot be switched to).
    pub fn switch(
        &mut self,
        mut next: Box<Prepared>,
    ) -> Result<Option<Box<Prepared>>, Box<Prepared>> {
        if next.solver.model().dof() != self.q_est.len() {
            return Err(next);
        }
        self.traj.set_limits(next.options.limits);
        next.set_drive(self.drive);
        // The live obstacles are the world's, not the hierarchy's: the incoming one sees them
        // too (as many as its slots hold; the node refuses more than the running one holds).
        let live = self.active.solver.obstacles().shapes();
        let slots = next.solver.shared_mut().obstacles.capacity();
        let _ = next
            .solver
            .shared_mut()
            .obstacles
            .copy_from(&live[..live.len().min(slots)]);
        let replaced = self.incoming.take().map(|(p, _)| p);
        self.incoming = Some((next, 0.0));
        Ok(replaced)
    }

    /// Take the live obstacles in `set` (prepared off the control thread), handing the
    /// previous set back in it for the caller to drop elsewhere. A hierarchy being blended in
    /// gets a copy. Allocation-free.
    ///
    /// # Errors
    /// The set has more obstacles than the running hierarchy has slots (its
    /// `collision.max_obstacles`): nothing changes, and the error gives (given, slots).
    pub fn set_obstacles(
        &mut self,
        set: &mut crate::collision::ObstacleSet,
    ) -> Result<(), (usize, usize)> {
        let slots = self.active.solver.obstacles().capacity();
        if set.len() > slots {
            return Err((set.len(), slots));
        }
        if let Some((next, _)) = &mut self.incoming {
            let o = &mut next.solver.shared_mut().obstacles;
            let n = set.len().min(o.capacity());
            let _ = o.copy_from(&set.shapes()[..n]);
        }
        self.active.solver.shared_mut().obstacles.swap(set);
        Ok(())
    }

    /// A hierarchy that is no longer used, to drop off the control thread.
    pub fn take_retired(&mut self) -> Option<Box<Prepared>> {
        self.retired.take()
    }

    /// True while a switch is being blended in.
    pub fn switching(&self) -> bool {
        self.incoming.is_some()
    }

    /// Drop the hierarchy being blended in and keep the running one, as when it fails to step.
    /// Returns [`Event::SwitchAborted`] with `why` if a switch was in progress.
    pub fn abort_switch(&mut self, why: StepError) -> Option<Event> {
        let (incoming, _) = self.incoming.take()?;
        self.retired = Some(incoming);
        Some(Event::SwitchAborted(why))
    }

    /// The running hierarchy's control rate [Hz] (a switch being blended in brings its own).
    pub fn running_rate_hz(&self) -> f64 {
        self.active.rate_hz
    }

    /// The incoming hierarchy becomes the running one; the old one is retired.
    fn promote(&mut self) {
        if let Some((next, _)) = self.incoming.take() {
            let old = std::mem::replace(&mut self.active, next);
            self.retired = Some(old);
        }
    }

    /// The solver (model, hierarchy, last outputs).
    pub fn solver(&self) -> &Solver {
        &self.active.solver
    }

    /// The last step's output of the running hierarchy (valid when [`Controller::status`] is
    /// running).
    pub fn output(&self) -> &StepOutput {
        &self.active.out
    }

    /// Manipulability w of the running hierarchy's first manipulability level at the last step,
    /// NaN if it has none.
    pub fn manipulability(&self) -> f64 {
        self.active
            .manipulability_level
            .map_or(f64::NAN, |k| self.active.out.value[k])
    }

    /// The running hierarchy's options.
    pub fn options(&self) -> &ControllerOptions {
        &self.active.options
    }

    /// Status of the last tick.
    pub fn status(&self) -> Status {
        self.status
    }

    /// The estimated configuration.
    pub fn q_estimate(&self) -> &[f64] {
        &self.q_est
    }

    /// The current desired pose of the operational task (after the last tick; while jogging,
    /// the tip's).
    pub fn desired_pose(&mut self) -> Isometry3<f64> {
        match self.drive {
            Drive::Path => self.traj.sample(self.traj_time).pose,
            Drive::Twist => self.twist_ref.pose,
            Drive::Jog => self.active.out.tip,
        }
    }

    /// The operational level (the pose task the goals and twists drive).
    pub fn operational_level(&self) -> usize {
        self.active.op_level
    }

    /// What drives the operational level.
    pub fn drive(&self) -> Drive {
        self.drive
    }

    /// True while paused.
    pub fn paused(&self) -> bool {
        self.paused
    }

    /// Why the arm is held, if it is.
    pub fn hold(&self) -> Hold {
        if self.status != Status::Running {
            return Hold::Status(self.status);
        }
        if self.paused {
            return Hold::Paused;
        }
        match (self.drive, self.goal.blocked_by) {
            (Drive::Path, Some(level)) if self.path_active => Hold::Blocked { level },
            (Drive::Twist | Drive::Jog, _) if self.timed_out => Hold::CommandTimeout,
            _ => Hold::None,
        }
    }

    /// The largest change of a joint's command at the last tick [rad/s].
    pub fn command_change(&self) -> f64 {
        self.limited.change
    }

    /// How much of the acceleration-limited command the braking envelope let through at the
    /// last tick: 1 all of it, 0 the brake ([`limits`]).
    pub fn envelope(&self) -> f64 {
        self.limited.envelope
    }

    /// True if the acceleration limit yielded at the last tick: braking could not keep a
    /// safety threshold and the solver's own command kept it better ([`limits`]).
    pub fn yielded(&self) -> bool {
        self.limited.yielded
    }

    /// A safety threshold that braking could not keep (it was inside the braking distance when
    /// the tick began), while its level is still past it: a pass forced by braking.
    pub fn braking_pass(&self) -> Option<BrakingPass> {
        self.braking
    }

    /// True once a valid state has been seen (the tip pose is then known).
    pub fn started(&self) -> bool {
        self.started
    }

    /// Waypoints still queued or running.
    pub fn has_path(&self) -> bool {
        self.path_active
    }

    /// A joint measurement at time `t` [s], in the model's joint order. Allocation-free.
    ///
    /// # Errors
    /// The [`StepError`] of a wrong length or a non-finite entry; the measurement is dropped
    /// and the next tick commands zero.
    pub fn measurement(&mut self, q: &[f64], t: f64) -> Result<(), StepError> {
        if let Err(e) = self.active.solver.model().check_q(q) {
            self.bad_state = Some(e);
            return Err(e);
        }
        self.bad_state = None;
        self.q_est.copy_from_slice(q);
        self.last_measurement = Some(t);
        self.fresh = true;
        Ok(())
    }

    /// Append waypoints to the queue (`replace = false`, the node's `~/waypoint`) or replace
    /// the queue, starting from the current desired pose (`replace = true`, `~/path`).
    /// Before the first state, goals are refused (there is no pose to start from).
    ///
    /// # Errors
    /// A message if no state has been received yet.
    pub fn goal(&mut self, waypoints: &[Waypoint], replace: bool) -> Result<(), String> {
        if !self.started {
            return Err("no joint state received yet: the start pose is unknown".into());
        }
        // A goal takes over from servoing, from where the reference is.
        if self.drive != Drive::Path {
            let here = match self.drive {
                Drive::Twist => self.twist_ref.pose,
                _ => self.active.out.tip,
            };
            self.set_drive(Drive::Path);
            // The servo command is over: no timeout of it later, and the next one starts anew.
            self.servo_driving = false;
            self.timed_out = false;
            self.twist_ref.stop();
            self.jog_ref.stop();
            self.traj.replace(here);
            self.goal = Approach::at(self.traj.next_index());
            self.path_active = false;
            self.warp = if self.paused { 0.0 } else { 1.0 };
        }
        if !self.path_active || replace {
            // The approach starts at the first waypoint added now.
            self.done_pending = false;
        }
        if replace {
            let here = self.traj.sample(self.traj_time).pose;
            self.traj.replace(here);
            self.goal = Approach::at(self.traj.first_index());
            // Segments restart at the trajectory clock.
            for w in waypoints {
                self.traj.push(w, self.traj_time);
            }
        } else {
            for w in waypoints {
                self.traj.push(w, self.traj_time);
            }
        }
        if !waypoints.is_empty() {
            if !self.path_active && !replace {
                self.goal = Approach::at(self.traj.next_index() - waypoints.len());
            }
            if !self.path_active {
                self.sum_sq = 0.0;
                self.max_err = 0.0;
                self.samples = 0;
            }
            self.path_active = true;
        }
        Ok(())
    }

    /// Switch the levels of both hierarchies (running and incoming) for `drive`.
    fn set_drive(&mut self, drive: Drive) {
        self.drive = drive;
        self.active.set_drive(drive);
        if let Some((next, _)) = &mut self.incoming {
            next.set_drive(drive);
        }
    }

    /// Drop a running path for a servo command: [`Event::PathDropped`] if one was running.
    /// Returns the reference's pose and twist where it was.
    fn drop_path(&mut self) -> (Isometry3<f64>, [f64; 6], Option<Event>) {
        let s = self.traj.sample(self.traj_time);
        let twist = s.twist.map(|v| v * self.warp);
        // A path whose last waypoint was just reached is done, not dropped.
        let event = if self.done_pending {
            Some(self.path_done())
        } else {
            self.path_active.then_some(Event::PathDropped {
                index: self.goal.index,
            })
        };
        self.traj.replace(s.pose);
        self.goal = Approach::at(self.traj.next_index());
        self.path_active = false;
        self.done_pending = false;
        (s.pose, twist, event)
    }

    /// The path is over: [`Event::PathDone`] with its figures.
    fn path_done(&mut self) -> Event {
        self.done_pending = false;
        self.path_active = false;
        let tip = self.active.out.tip.translation.vector;
        Event::PathDone {
            rms_error_m: (self.sum_sq / self.samples.max(1) as f64).sqrt(),
            max_error_m: self.max_err,
            final_error_m: (self.traj.final_pose().translation.vector - tip).norm(),
        }
    }

    /// Check a servo input before taking it.
    fn servo_allowed(&self, values: &[f64]) -> Result<(), ServoError> {
        if !self.started {
            return Err(ServoError::NotStarted);
        }
        if self.paused {
            return Err(ServoError::Paused);
        }
        if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ServoError::NonFinite { index, value });
        }
        Ok(())
    }

    /// Mark a servo command taken at `t`: [`Event::ServoStarted`] if it was not driving.
    fn servo_taken(&mut self, t: f64, jog: bool, dropped: Option<Event>) -> Option<Event> {
        let started = (!self.servo_driving).then_some(Event::ServoStarted { jog });
        self.servo_driving = true;
        self.timed_out = false;
        self.servo_at = t;
        // The path event first; the start follows at the next tick.
        match (dropped, started) {
            (Some(d), s) => {
                if let Some(s) = s {
                    self.pending.push(s);
                }
                Some(d)
            }
            (None, s) => s,
        }
    }

    /// A twist `[v; ω]` [m/s, rad/s] in `frame`, at controller time `t`: the operational task's
    /// σ̇_d until the next one, or `incoming_command_timeout` (see [`crate::servo`]). It takes
    /// over from a running path (dropped: [`Event::PathDropped`]) or a jog. Allocation-free.
    ///
    /// # Errors
    /// [`ServoError`] before the first state, while paused, or for a NaN/inf entry; nothing
    /// changes.
    pub fn twist(
        &mut self,
        twist: [f64; 6],
        frame: TwistFrame,
        t: f64,
    ) -> Result<Option<Event>, ServoError> {
        self.servo_allowed(&twist)?;
        let mut dropped = None;
        match self.drive {
            Drive::Twist => {}
            Drive::Path => {
                let (pose, v, event) = self.drop_path();
                self.twist_ref = TwistReference::new(pose, v);
                dropped = event;
            }
            Drive::Jog => {
                self.twist_ref = TwistReference::new(self.active.out.tip, [0.0; 6]);
                self.servo_driving = false;
            }
        }
        self.set_drive(Drive::Twist);
        self.twist_ref.command(twist, frame);
        Ok(self.servo_taken(t, false, dropped))
    }

    /// A joint jog at controller time `t`: one velocity per model joint [rad/s or m/s], 0 for
    /// the joints it does not name (they are held). While jogging a joint-velocity task takes
    /// the operational task's place: the set-based tasks stay above it, the equality and
    /// optimization levels are switched off. It takes over from a running path (dropped) or a
    /// twist. Allocation-free.
    ///
    /// # Errors
    /// As [`Controller::twist`], a wrong length, or a chain too long for the jog task.
    pub fn jog(&mut self, velocities: &[f64], t: f64) -> Result<Option<Event>, ServoError> {
        let n = self.q_est.len();
        if velocities.len() != n {
            return Err(ServoError::Length {
                given: velocities.len(),
                joints: n,
            });
        }
        if self.active.jog_level.is_none() {
            return Err(ServoError::NoJogTask {
                joints: n,
                max: crate::task::MAX_ROWS,
            });
        }
        self.servo_allowed(velocities)?;
        let mut dropped = None;
        if self.drive != Drive::Jog {
            if self.drive == Drive::Path {
                dropped = self.drop_path().2;
            }
            // From the command the arm has now: the jog reference does not step it.
            self.jog_ref.start(&self.q_est, &self.last_cmd);
            self.servo_driving = false;
            self.set_drive(Drive::Jog);
        }
        self.jog_ref.command(velocities);
        Ok(self.servo_taken(t, true, dropped))
    }

    /// Pause: the path's clock slows to a stop within the path's acceleration, a servo
    /// reference comes to rest, and the arm holds; the queue is kept. Returns false (and does
    /// nothing) if already paused.
    pub fn pause(&mut self) -> bool {
        if self.paused {
            return false;
        }
        self.paused = true;
        self.servo_driving = false;
        self.pending.push(Event::Paused);
        true
    }

    /// Resume after [`Controller::pause`]: the path's clock speeds up again (servoing waits for
    /// the next command). Returns false if not paused.
    pub fn resume(&mut self) -> bool {
        if !self.paused {
            return false;
        }
        self.paused = false;
        self.pending.push(Event::Resumed);
        true
    }

    /// Cancel: drop the queue and the servo command; the reference comes to rest from where
    /// it is (within the acceleration limits) and holds. A pause stays. Returns the number of
    /// waypoints dropped.
    pub fn cancel(&mut self) -> usize {
        if self.done_pending {
            let done = self.path_done();
            self.pending.push(done);
        }
        let dropped = if self.path_active {
            self.traj.next_index().saturating_sub(self.goal.index)
        } else {
            0
        };
        match self.drive {
            Drive::Path => {
                let (pose, v, _) = self.drop_path();
                self.twist_ref = TwistReference::new(pose, v);
                self.set_drive(Drive::Twist);
            }
            Drive::Twist => self.twist_ref.stop(),
            Drive::Jog => self.jog_ref.stop(),
        }
        self.twist_ref.stop();
        self.servo_driving = false;
        self.timed_out = false;
        self.pending.push(Event::Cancelled { dropped });
        dropped
    }

    /// The pause ramp of the path clock: the time from full rate to rest [s], twice the longer
    /// of the path's own speed-to-rest times. The reference's acceleration while the clock
    /// slows is σ̈·τ̇² + σ̇·τ̈: the path's own (at most a) and the slowing's (at most v/T = a/2),
    /// so at most 1.5 times the path's bound.
    fn warp_time(&self) -> f64 {
        let l = self.active.options.limits;
        2.0 * (l.linear_speed / l.linear_acceleration)
            .max(l.angular_speed / l.angular_acceleration)
            .max(1e-3)
    }

    /// One control tick at time `t` [s]: writes the joint velocity command into `cmd` (zero
    /// whenever [`Status::is_safe_stop`]), and an event if one happened. Allocation-free.
    pub fn tick(&mut self, t: f64, cmd: &mut [f64]) -> Option<Event> {
        let event = self.step_tick(t, cmd);
        // One event per tick: one that waited goes out at the next.
        match event {
            Some(e) => Some(e),
            None => self.pending.pop(),
        }
    }

    fn step_tick(&mut self, t: f64, cmd: &mut [f64]) -> Option<Event> {
        let dt = self.last_tick.map_or(0.0, |last| (t - last).max(0.0));
        self.last_tick = Some(t);
        cmd.fill(0.0);
        let options = self.active.options;
        // Predict across missing measurements from what was commanded.
        if !self.fresh && options.predict && self.status == Status::Running {
            let (lower, upper) = (&self.active.lower, &self.active.upper);
            for i in 0..self.q_est.len() {
                self.q_est[i] = (self.q_est[i] + self.last_cmd[i] * dt).clamp(lower[i], upper[i]);
            }
        }
        self.fresh = false;
        self.status = match (self.bad_state, self.last_measurement) {
            (Some(e), _) => Status::BadState(e),
            (None, None) => Status::WaitingForState,
            (None, Some(tm)) if t - tm > options.state_timeout_s => {
                Status::StaleState { age_s: t - tm }
            }
            _ => Status::Running,
        };
        if self.status != Status::Running {
            // A safety stop: zero at once, not within the acceleration limit. The servo
            // references stop where they are, so that nothing runs on when states return.
            self.limited = Limited::stop(cmd, &self.last_cmd);
            self.last_cmd.fill(0.0);
            self.servo_driving = false;
            self.twist_ref.twist = [0.0; 6];
            self.twist_ref.feedforward = [0.0; 6];
            self.twist_ref.stop();
            self.jog_ref.qdot.fill(0.0);
            self.jog_ref.stop();
            // Nothing moves: there is no command to blend, the switch is immediate.
            if self.incoming.is_some() {
                self.promote();
                return Some(Event::SwitchDone);
            }
            return None;
        }
        if !self.started {
            // No jump at start: the target is where the arm is.
            let model = self.active.solver.model();
            let mut data = self.active.solver.data().clone();
            crate::model::forward_kinematics(model, &mut data, &self.q_est);
            self.traj = Trajectory::new(data.tip, options.limits, 1024);
            self.twist_ref = TwistReference::new(data.tip, [0.0; 6]);
            self.active.out.tip = data.tip;
            self.started = true;
        }
        // A servo command that is not renewed stops driving.
        if self.servo_driving && t - self.servo_at > options.command_timeout_s {
            self.servo_driving = false;
            self.timed_out = true;
            self.pending.push(Event::ServoStopped {
                timeout_s: options.command_timeout_s,
            });
        }
        let tip = self.active.out.tip;
        let reference = match self.drive {
            Drive::Path => {
                // A pause slows the path's clock to a stop; a resume speeds it up again.
                let target = if self.paused { 0.0 } else { 1.0 };
                let step = dt / self.warp_time();
                self.warp = if self.warp < target {
                    (self.warp + step).min(target)
                } else {
                    (self.warp - step).max(target)
                };
                self.traj_time += self.warp * dt;
                // The reference waits at the pending waypoint until the tip is there (so its
                // hold, and the next segment, count from the tip's arrival).
                if let Some(a) = self.traj.arrival(self.goal.index) {
                    self.traj_time = self.traj_time.min(a.time);
                }
                let s = self.traj.sample(self.traj_time);
                // d/dt σ_d(τ(t)) = σ̇_d(τ)·τ̇.
                Reference::Pose(s.pose, s.twist.map(|v| v * self.warp))
            }
            Drive::Twist => {
                self.twist_ref
                    .step(dt, self.servo_driving, &options.limits, &tip);
                Reference::Pose(self.twist_ref.pose, self.twist_ref.feedforward)
            }
            Drive::Jog => {
                self.jog_ref.step(
                    dt,
                    self.servo_driving,
                    &self.active.velocity_limits,
                    self.active.limits.acceleration(),
                    &self.q_est,
                );
                Reference::Joints(&self.jog_ref)
            }
        };
        if let Err(e) = self.active.follow(&reference, &self.q_est) {
            self.status = Status::SolverError(e);
            self.limited = Limited::stop(cmd, &self.last_cmd);
            self.last_cmd.fill(0.0);
            return None;
        }
        cmd.copy_from_slice(&self.active.out.qdot);
        let mut event = None;
        if let Some((next, elapsed)) = &mut self.incoming {
            match next.follow(&reference, &self.q_est) {
                Ok(()) => {
                    *elapsed += dt;
                    let alpha = if next.blend_s > 0.0 {
                        (*elapsed / next.blend_s).min(1.0)
                    } else {
                        1.0
                    };
                    for (c, v) in cmd.iter_mut().zip(&next.out.qdot) {
                        *c = (1.0 - alpha) * *c + alpha * v;
                    }
                    if alpha >= 1.0 {
                        event = Some(Event::SwitchDone);
                    }
                }
                Err(e) => {
                    self.retired = self.incoming.take().map(|(p, _)| p);
                    event = Some(Event::SwitchAborted(e));
                }
            }
        }
        let reference_pose = match reference {
            Reference::Pose(pose, _) => Some(pose),
            Reference::Joints(_) => None,
        };
        // The acceleration limit and the braking envelope (see [`limits`]): every safety
        // threshold of the running hierarchy is kept within the acceleration limit, which
        // yields only where no command within it could keep one.
        self.limited = self.active.limit(cmd, &self.last_cmd, dt);
        self.braking = match (self.limited.braking, self.braking) {
            (Some(b), _) => Some(b),
            // Latched until that level is back inside its safety threshold.
            (None, Some(b)) if self.active.past_safety(b.level) => Some(b),
            _ => None,
        };
        if matches!(event, Some(Event::SwitchDone)) {
            self.promote();
        }
        self.last_cmd.copy_from_slice(cmd);
        let tip = self.active.out.tip.translation.vector;
        let Some(desired) = reference_pose else {
            return event;
        };
        if self.drive != Drive::Path {
            return event;
        }
        // Tracking figures and events.
        let err = (desired.translation.vector - tip).norm();
        if self.path_active {
            self.sum_sq += err * err;
            self.max_err = self.max_err.max(err);
            self.samples += 1;
        }
        if event.is_some() {
            return event;
        }
        if self.done_pending {
            return Some(self.path_done());
        }
        // Paused, a waypoint is neither reached late nor blocked: nothing moves on purpose.
        if self.paused {
            return None;
        }
        self.approach(dt)
    }

    /// Goal outcomes at this tick (see the module docs): reached, blocked, timed out.
    fn approach(&mut self, dt: f64) -> Option<Event> {
        let a = self.traj.arrival(self.goal.index)?;
        if self.traj_time < a.time {
            return None;
        }
        let goal = self.active.options.goal;
        let tip = self.active.out.tip;
        let error_m = (a.pose.translation.vector - tip.translation.vector).norm();
        let angle = if a.oriented {
            a.pose.rotation.angle_to(&tip.rotation)
        } else {
            0.0
        };
        if error_m <= goal.position_tolerance && angle <= goal.orientation_tolerance {
            let index = self.goal.index;
            self.goal = Approach::at(index + 1);
            self.done_pending = a.last;
            return Some(Event::WaypointReached { index });
        }
        if self.goal.failed {
            return None;
        }
        let g = &mut self.goal;
        g.held_s += dt;
        if error_m < g.best_m - GoalOptions::STALL_PROGRESS_M {
            g.best_m = error_m;
            g.best_at_s = g.held_s;
        }
        let index = g.index;
        let blocked_by = (g.held_s - g.best_at_s >= goal.stall_s)
            .then(|| {
                let levels = &self.active.solver.hierarchy().levels;
                (0..levels.len()).find(|&k| {
                    self.active.out.active[k] && matches!(levels[k].role(), Role::SetBased(_))
                })
            })
            .flatten();
        let event = match blocked_by {
            Some(level) => Event::GoalBlocked {
                index,
                level,
                error_m,
            },
            None if g.held_s >= goal.time_tolerance => Event::GoalTimeout { index, error_m },
            None => return None,
        };
        g.failed = true;
        g.blocked_by = blocked_by;
        match goal.on_failure {
            OnGoalFailure::Hold => {}
            OnGoalFailure::Skip => {
                self.goal = Approach::at(index + 1);
                if a.last {
                    self.path_active = false;
                }
            }
            OnGoalFailure::Clear => {
                self.traj.replace(tip);
                self.goal = Approach::at(self.traj.next_index());
                self.path_active = false;
            }
        }
        Some(event)
    }
}

#[cfg(test)]
mod tests {
    use super::{Event, Pending};

    /// Events come out oldest first; a fifth between two ticks drops the oldest, never a newer
    /// one, and the queue keeps working after it emptied.
    #[test]
    fn the_pending_queue_is_first_in_first_out_and_drops_the_oldest_when_full() {
        let mut q = Pending::default();
        assert_eq!(q.pop(), None);
        for dropped in 0..5 {
            q.push(Event::Cancelled { dropped });
        }
        let out: Vec<Event> = std::iter::from_fn(|| q.pop()).collect();
        assert_eq!(
            out,
            (1..5)
                .map(|dropped| Event::Cancelled { dropped })
                .collect::<Vec<_>>()
        );
        q.push(Event::Paused);
        q.push(Event::Resumed);
        assert_eq!(q.pop(), Some(Event::Paused));
        q.push(Event::Cancelled { dropped: 7 });
        assert_eq!(q.pop(), Some(Event::Resumed));
        assert_eq!(q.pop(), Some(Event::Cancelled { dropped: 7 }));
        assert_eq!(q.pop(), None);
    }
}
