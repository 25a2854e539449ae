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
//!   uniform brake at the acceleration limits could still stop before every safety threshold,
//!   curved ones (distances, manipulability) looked ahead along the brake's path; where the
//!   limited command is not, the nearest one within the limit that is. So a path replace, a
//!   switch, servo start and stop, a pause and a safety task's activation do not step the
//!   command, and the limit never yields. Where no command within the limit can keep a
//!   threshold (an obstacle set arrived inside the braking distance), the tick reports a pass
//!   forced by braking. A safety stop (stale or bad state, a solver error) is not limited.
//! - **Live hierarchy switch**: a [`Prepared`] hierarchy (built and validated off the control
//!   thread) is taken at a tick boundary; for `switch_blend_s` both hierarchies are solved and
//!   the command moves from the old one's to the new one's along
//!   q̇ = (1 − α)·q̇_old + α·q̇_new, α = t/T rising from 0 to 1, so it has no jump. The
//!   trajectory and the goal queue carry over. Both commands are within the velocity limits
//!
//! Its parts each own their state: the [`watchdog`] (the state estimate), the [`goals`]
//! tracker (trajectory, approach, outcomes, pause ramp), the [`servo_drive`], the switch
//! [`blend`] and the command [`limits`]; [`Controller::tick`] chains them.

mod blend;
mod brake;
mod events;
pub mod forced;
mod goals;
pub mod limits;
mod prepared;
pub mod record;
mod servo_drive;
mod steer;
mod watchdog;

use nalgebra::Isometry3;

pub use events::{Drive, Event, GoalError, Hold, ServoError, Status, Takeover, TrajectoryError};
pub use limits::{BrakingLatch, BrakingPass, CommandLimits, Limited};
pub use prepared::{ControllerOptions, Prepared, JOG_LEVEL, POSTURE_GAIN, POSTURE_LEVEL};

use crate::config::Config;
use crate::hierarchy::Role;
use crate::servo::{TwistFrame, TwistReference};
use crate::solver::StepError;
use crate::trajectory::Waypoint;
use crate::{Error, Solver, StepOutput};
use blend::Switch;
use events::Pending;
use goals::GoalTracker;
use prepared::Reference;
use record::{Input, Recording};
use servo_drive::ServoDrive;
use watchdog::Watchdog;

/// The per-tick controller.
#[derive(Debug)]
pub struct Controller {
    /// The running hierarchy.
    active: Box<Prepared>,
    /// A hierarchy being blended in, and one retired.
    switch: Switch,
    watchdog: Watchdog,
    goals: GoalTracker,
    servo: ServoDrive,
    drive: Drive,
    /// Nothing drove the arm at the last tick ([`Controller::idle`]).
    idle: bool,
    last_cmd: Vec<f64>,
    status: Status,
    last_tick: Option<f64>,
    started: bool,
    /// What the command's limits did at the last tick ([`limits`]).
    limited: Limited,
    /// A safety threshold that braking could not keep, followed until the pass is over.
    braking: Option<BrakingLatch>,
    /// What the thresholds are measured against changed since the last tick (the start, an
    /// obstacle set, a switch promoted): a level then found inside its braking distance is a
    /// pass forced by braking ([`limits::CommandLimits::apply`]).
    arrived: bool,
    /// Events of inputs, or of a tick that had another: sent one per tick, oldest first.
    pending: Pending,
    /// Every input and command, when recording ([`Controller::recorded`]).
    record: Option<Box<Recording>>,
    /// Forward kinematics of the first state, allocated with the controller.
    start_fk: crate::model::Data,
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
            goals: GoalTracker::new(active.options.limits, cfg.node.wire.path_poses),
            active,
            switch: Switch::default(),
            watchdog: Watchdog::new(n),
            servo: ServoDrive::new(n),
            drive: Drive::Path,
            idle: false,
            last_cmd: vec![0.0; n],
            status: Status::WaitingForState,
            last_tick: None,
            started: false,
            limited: Limited::NONE,
            braking: None,
            arrived: false,
            pending: Pending::default(),
            record: None,
            start_fk: cfg.model.data(),
        })
    }

    /// A controller that records its inputs and commands ([`record`]), with room for `ticks`
    /// control cycles allocated now; [`Controller::take_recording`] hands them over.
    ///
    /// # Errors
    /// As [`Controller::new`].
    pub fn recorded(cfg: &Config, ticks: usize) -> Result<Self, Error> {
        let mut c = Self::new(cfg)?;
        let start = c.active.source.clone();
        c.record = Some(Box::new(Recording::new(start, cfg.model.dof(), ticks)));
        Ok(c)
    }

    /// The acceleration limit without its braking envelope, for the running hierarchy (see
    /// [`CommandLimits::plain_rate_limit`]): `simulate`'s comparison only.
    pub(crate) fn plain_rate_limit(&mut self) {
        self.active.limits.plain_rate_limit();
    }

    /// The recording so far, if recording; recording stops.
    pub fn take_recording(&mut self) -> Option<Box<Recording>> {
        self.record.take()
    }

    /// Record an input (built only when recording) with its joint values.
    fn note(&mut self, values: &[f64], input: impl FnOnce(usize) -> Input) {
        if let Some(r) = &mut self.record {
            let at = r.next_at();
            r.push(input(at), values);
        }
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
        self.note(&[], |_| Input::Switch(next.source.clone()));
        if next.solver.model().dof() != self.last_cmd.len() {
            return Err(next);
        }
        self.goals.set_limits(next.options.limits);
        // Cannot fail: the chains have the same joints, so both have a posture level or neither.
        let _ = next.set_posture(self.active.posture());
        next.set_levels(self.drive, self.idle);
        // The live obstacles are the world's, not the hierarchy's: the incoming one sees them
        // too (as many as its slots hold; the node refuses more than the running one holds).
        let live = self.active.solver.obstacles().shapes();
        let slots = next.solver.shared_mut().obstacles.capacity();
        let _ = next
            .solver
            .shared_mut()
            .obstacles
            .copy_from(&live[..live.len().min(slots)]);
        let replaced = self.switch.incoming.take().map(|(p, _)| p);
        self.switch.incoming = Some((next, 0.0));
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
        self.note(&[], |_| Input::Obstacles {
            shapes: set.shapes().to_vec(),
            capacity: set.capacity(),
        });
        let slots = self.active.solver.obstacles().capacity();
        if set.len() > slots {
            return Err((set.len(), slots));
        }
        if let Some((next, _)) = &mut self.switch.incoming {
            let o = &mut next.solver.shared_mut().obstacles;
            let n = set.len().min(o.capacity());
            let _ = o.copy_from(&set.shapes()[..n]);
        }
        self.active.solver.shared_mut().obstacles.swap(set);
        self.arrived = true;
        Ok(())
    }

    /// A hierarchy that is no longer used, to drop off the control thread.
    pub fn take_retired(&mut self) -> Option<Box<Prepared>> {
        self.switch.retired.take()
    }

    /// True while a switch is being blended in.
    pub fn switching(&self) -> bool {
        self.switch.incoming.is_some()
    }

    /// Drop the hierarchy being blended in and keep the running one, as when it fails to step.
    /// Returns [`Event::SwitchAborted`] with `why` if a switch was in progress.
    pub fn abort_switch(&mut self, why: StepError) -> Option<Event> {
        self.note(&[], |_| Input::AbortSwitch(why));
        let (incoming, _) = self.switch.incoming.take()?;
        self.switch.retired = Some(incoming);
        Some(Event::SwitchAborted(why))
    }

    /// The running hierarchy's control rate [Hz] (a switch being blended in brings its own).
    pub fn running_rate_hz(&self) -> f64 {
        self.active.rate_hz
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
        self.watchdog.q()
    }

    /// The current desired pose of the operational task (after the last tick; while jogging,
    /// the tip's).
    pub fn desired_pose(&mut self) -> Isometry3<f64> {
        match self.drive {
            Drive::Path => self.goals.desired_pose(),
            Drive::Twist | Drive::PoseTarget => self.servo.twist.pose,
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
        self.goals.paused()
    }

    /// Why the arm is held, if it is.
    pub fn hold(&self) -> Hold {
        if self.status != Status::Running {
            return Hold::Status(self.status);
        }
        if self.goals.paused() {
            return Hold::Paused;
        }
        match (self.drive, self.goals.blocked_by()) {
            (Drive::Path, Some(level)) if self.goals.active() => Hold::Blocked { level },
            (Drive::Twist | Drive::Jog | Drive::PoseTarget, _) if self.servo.timed_out => {
                Hold::CommandTimeout
            }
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

    /// A safety threshold that braking could not keep (it was inside the braking distance when
    /// the tick began), from that tick while its level goes on towards it and while it is past
    /// it ([`BrakingLatch`]): a pass forced by braking.
    pub fn braking_pass(&self) -> Option<BrakingPass> {
        self.braking.map(|b| b.pass)
    }

    /// The level that forced set-based level `k` past its safety threshold, from the step the
    /// solver found it until the level is back at σ_s ([`forced`]).
    pub fn forced_by(&self, k: usize) -> Option<usize> {
        self.active.forced.by(k)
    }

    /// The highest-priority level in a pass the tasks above forced, while it lasts
    /// ([`forced`]): what `/diagnostics` reports as `forced_pass`.
    pub fn forced_pass(&self) -> Option<crate::solver::ForcedPass> {
        self.active
            .forced
            .first(self.active.solver.hierarchy(), &self.active.out)
    }

    /// True once a valid state has been seen (the tip pose is then known).
    pub fn started(&self) -> bool {
        self.started
    }

    /// Waypoints still queued or running.
    pub fn has_path(&self) -> bool {
        self.goals.active()
    }

    /// A joint measurement at time `t` [s], in the model's joint order. Allocation-free.
    ///
    /// # Errors
    /// The [`StepError`] of a wrong length or a non-finite entry; the measurement is dropped
    /// and the next tick commands zero.
    pub fn measurement(&mut self, q: &[f64], t: f64) -> Result<(), StepError> {
        self.note(q, |at| Input::Measurement {
            t,
            at,
            len: q.len(),
        });
        self.watchdog.measure(self.active.solver.model(), q, t)
    }

    /// Append waypoints to the queue (`replace = false`, the node's `~/waypoint`) or replace
    /// the queue, starting from the current desired pose (`replace = true`, `~/path`).
    /// Before the first state, goals are refused (there is no pose to start from).
    ///
    /// # Errors
    /// A message if no state has been received yet.
    pub fn goal(&mut self, waypoints: &[Waypoint], replace: bool) -> Result<(), GoalError> {
        self.note(&[], |_| Input::Goal {
            waypoints: waypoints.to_vec(),
            replace,
        });
        if !self.started {
            return Err(GoalError::NotStarted);
        }
        if !self
            .goals
            .fits(waypoints.len(), replace || self.goals.timed())
        {
            return Err(GoalError::QueueFull {
                given: waypoints.len(),
                capacity: self.goals.capacity(),
            });
        }
        self.onto_path();
        if self.goals.timed() {
            // A waypoint is not appended to a timed trajectory: it ends it.
            let by = if replace {
                Takeover::Path
            } else {
                Takeover::Waypoint
            };
            self.pending.push(Event::PathDropped {
                index: self.goals.approached(),
                by,
            });
        }
        self.goals.queue(waypoints, replace);
        Ok(())
    }

    /// A goal takes over from servoing, from where the reference is.
    fn onto_path(&mut self) {
        if self.drive != Drive::Path {
            let here = match self.drive {
                Drive::Twist | Drive::PoseTarget => self.servo.twist.pose,
                _ => self.active.out.tip,
            };
            self.set_drive(Drive::Path);
            self.servo.release();
            self.goals.take_over(here);
        }
    }

    /// A timed trajectory (the FollowCartesianTrajectory action's goal `id`): it replaces the
    /// path from the current desired pose, starting `delay_s` from now, through `points`
    /// (base frame, times from its start) without stopping at them, and waits only for the
    /// last, within `options`' tolerances ([`crate::trajectory::timed`]). A running path is
    /// dropped ([`Event::PathDropped`]), then [`Event::TrajectoryStarted`]. The caller checked
    /// every segment against the limits from the pose reported then; the first is checked
    /// again here, from where the reference is. Allocation-free for up to
    /// `node.max_path_poses` points.
    ///
    /// # Errors
    /// Before the first state, more points than the queue holds, or a posture the chain has no
    /// level for: nothing changes. A first segment beyond the limits: a running path is
    /// dropped all the same and the reference holds.
    pub fn trajectory(
        &mut self,
        id: u64,
        points: &[crate::trajectory::TimedPoint],
        delay_s: f64,
        options: crate::trajectory::TimedOptions,
    ) -> Result<(), TrajectoryError> {
        self.note(&[], |_| Input::Trajectory {
            id,
            points: points.to_vec(),
            delay_s,
            options,
        });
        if !self.started {
            return Err(TrajectoryError::NotStarted);
        }
        if !self.goals.fits(points.len(), true) {
            return Err(TrajectoryError::TooLong {
                given: points.len(),
                capacity: self.goals.capacity(),
            });
        }
        // Refused before anything changes: the running path goes on.
        self.set_posture(options.posture.as_ref())?;
        self.onto_path();
        if self.goals.active() {
            self.pending.push(Event::PathDropped {
                index: self.goals.approached(),
                by: Takeover::Trajectory,
            });
        }
        if let Err(e) = self.goals.queue_timed(points, delay_s, options) {
            let _ = self.set_posture(None);
            return Err(e.into());
        }
        self.pending.push(Event::TrajectoryStarted { id });
        Ok(())
    }

    /// The posture for both hierarchies (running and incoming).
    fn set_posture(
        &mut self,
        posture: Option<&[f64; crate::task::MAX_ROWS]>,
    ) -> Result<(), TrajectoryError> {
        self.active.set_posture(posture)?;
        if let Some((next, _)) = &mut self.switch.incoming {
            let _ = next.set_posture(posture);
        }
        Ok(())
    }

    /// Switch the levels of both hierarchies (running and incoming) for `drive`.
    fn set_drive(&mut self, drive: Drive) {
        self.drive = drive;
        self.set_levels();
    }

    /// Switch the levels of both hierarchies for the drive and whether anything drives.
    fn set_levels(&mut self) {
        self.active.set_levels(self.drive, self.idle);
        if let Some((next, _)) = &mut self.switch.incoming {
            next.set_levels(self.drive, self.idle);
        }
    }

    /// True if nothing drove the arm at the last tick: no running path (a path held after
    /// `goal_blocked` or `goal_timeout` is not running), no servo command within its timeout,
    /// or paused. The optimization levels then do what `idle_null_space` says.
    pub fn idle(&self) -> bool {
        self.idle
    }

    /// Whether anything drives the arm now (see [`Controller::idle`]).
    fn driving(&self) -> bool {
        if self.goals.paused() {
            return false;
        }
        match self.drive {
            Drive::Path => self.goals.active() && !self.goals.held_after_failure(),
            Drive::Twist | Drive::Jog | Drive::PoseTarget => self.servo.driving,
        }
    }

    /// Check a servo input before taking it.
    fn servo_allowed(&self, values: &[f64]) -> Result<(), ServoError> {
        if !self.started {
            return Err(ServoError::NotStarted);
        }
        if self.goals.paused() {
            return Err(ServoError::Paused);
        }
        if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ServoError::NonFinite { index, value });
        }
        Ok(())
    }

    /// Mark a servo command taken at `t`: [`Event::ServoStarted`] if it was not driving.
    fn servo_taken(&mut self, t: f64, dropped: Option<Event>) -> Option<Event> {
        let drive = self.drive;
        let started = self.servo.taken(t).then_some(Event::ServoStarted { drive });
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
        self.note(&[], |_| Input::Twist { twist, frame, t });
        self.servo_allowed(&twist)?;
        let dropped = self.onto_twist_reference(Drive::Twist);
        self.servo.twist.command(twist, frame);
        Ok(self.servo_taken(t, dropped))
    }

    /// The twist being held, given in a frame that moves (a TF frame, an arm link), with its
    /// axes turned into the base's again at the latest transform: the held command takes the
    /// new direction, its timeout runs on from the last command (this is not a new one).
    /// Nothing happens unless a twist drives the arm. Allocation-free.
    pub fn reframe_twist(&mut self, twist: [f64; 6]) {
        self.note(&[], |_| Input::ReframeTwist { twist });
        if self.drive == Drive::Twist && self.servo.driving && twist.iter().all(|v| v.is_finite()) {
            self.servo.twist.command(twist, TwistFrame::Base);
        }
    }

    /// A pose target at controller time `t` (`~/pose_target_cmds`): the latest wins, no queue.
    /// The twist reference is aimed at it and moves there within the speed and acceleration
    /// limits ([`TwistReference::aim`]), coming to rest on it; with no new target for
    /// `incoming_command_timeout` it decelerates to rest and holds, as a twist does. It takes
    /// over from a running path (dropped), a twist or a jog, from where the reference is.
    /// Allocation-free.
    ///
    /// # Errors
    /// As [`Controller::twist`]; nothing changes.
    pub fn pose_target(
        &mut self,
        target: Isometry3<f64>,
        t: f64,
    ) -> Result<Option<Event>, ServoError> {
        self.note(&[], |_| Input::PoseTarget { target, t });
        let p = target.translation.vector;
        let r = target.rotation.quaternion().coords;
        self.servo_allowed(&[p.x, p.y, p.z, r.x, r.y, r.z, r.w])?;
        let dropped = self.onto_twist_reference(Drive::PoseTarget);
        self.servo.target = target;
        Ok(self.servo_taken(t, dropped))
    }

    /// Make `drive` (a twist or a pose target) drive the twist reference, which goes on from
    /// where the one before left it: a path's sample (the path is dropped: its event), the
    /// other's reference, or the tip after a jog.
    fn onto_twist_reference(&mut self, drive: Drive) -> Option<Event> {
        let mut dropped = None;
        match self.drive {
            Drive::Twist | Drive::PoseTarget => {}
            Drive::Path => {
                let (pose, v, event) = self
                    .goals
                    .drop_path(&self.active.out.tip, Takeover::Servo(drive));
                self.servo.twist = TwistReference::new(pose, v);
                dropped = event;
            }
            Drive::Jog => {
                self.servo.twist = TwistReference::new(self.active.out.tip, [0.0; 6]);
                self.servo.driving = false;
            }
        }
        if self.drive != drive {
            // A new kind of command: a start event, and a twist starts from no command.
            self.servo.twist.stop();
            self.servo.driving = false;
        }
        self.set_drive(drive);
        dropped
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
        self.note(velocities, |at| Input::Jog {
            t,
            at,
            len: velocities.len(),
        });
        let n = self.last_cmd.len();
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
                dropped = self
                    .goals
                    .drop_path(&self.active.out.tip, Takeover::Servo(Drive::Jog))
                    .2;
            }
            // From the command the arm has now: the jog reference does not step it.
            self.servo.jog.start(self.watchdog.q(), &self.last_cmd);
            self.servo.driving = false;
            self.set_drive(Drive::Jog);
        }
        self.servo.jog.command(velocities);
        Ok(self.servo_taken(t, dropped))
    }

    /// Pause: the path's clock slows to a stop within the path's acceleration, a servo
    /// reference comes to rest, and the arm holds; the queue is kept. Returns false (and does
    /// nothing) if already paused.
    pub fn pause(&mut self) -> bool {
        self.note(&[], |_| Input::Pause);
        if !self.goals.pause() {
            return false;
        }
        self.servo.driving = false;
        self.pending.push(Event::Paused);
        true
    }

    /// Resume after [`Controller::pause`]: the path's clock speeds up again (servoing waits for
    /// the next command). Returns false if not paused.
    pub fn resume(&mut self) -> bool {
        self.note(&[], |_| Input::Resume);
        if !self.goals.resume() {
            return false;
        }
        self.pending.push(Event::Resumed);
        true
    }

    /// Cancel: drop the queue and the servo command; the reference comes to rest from where
    /// it is (within the acceleration limits) and holds. A pause stays. Returns the number of
    /// waypoints dropped.
    pub fn cancel(&mut self) -> usize {
        self.note(&[], |_| Input::Cancel);
        let tip = self.active.out.tip;
        let (dropped, done) = self.goals.cancelled(&tip);
        if let Some(done) = done {
            self.pending.push(done);
        }
        match self.drive {
            Drive::Path => self.stop_path(),
            Drive::Twist | Drive::PoseTarget => self.servo.twist.stop(),
            Drive::Jog => self.servo.jog.stop(),
        }
        if self.drive == Drive::PoseTarget {
            // The reference decelerates to rest from where it is, not on to the target.
            self.set_drive(Drive::Twist);
        }
        self.servo.twist.stop();
        self.servo.driving = false;
        self.servo.timed_out = false;
        self.pending.push(Event::Cancelled { dropped });
        dropped
    }

    /// Drop the path and bring the reference to rest from where it is, within the
    /// acceleration limits (a cancel without its event).
    fn stop_path(&mut self) {
        let tip = self.active.out.tip;
        let (pose, v, _) = self.goals.drop_path(&tip, Takeover::Path);
        self.servo.twist = TwistReference::new(pose, v);
        self.set_drive(Drive::Twist);
        self.servo.twist.stop();
        self.servo.driving = false;
        self.servo.timed_out = false;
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
        let event = match event {
            Some(e) => Some(e),
            None => self.pending.pop(),
        };
        self.note(cmd, |at| Input::Tick {
            t,
            at,
            event: event.clone(),
        });
        event
    }

    /// The tick's chain: watchdog, start, servo timeout, the drive's reference, the solver,
    /// the switch blend, the command limits, then the goal outcomes.
    fn step_tick(&mut self, t: f64, cmd: &mut [f64]) -> Option<Event> {
        let dt = self.last_tick.map_or(0.0, |last| (t - last).max(0.0));
        self.last_tick = Some(t);
        cmd.fill(0.0);
        let running = self.status == Status::Running;
        self.status = self
            .watchdog
            .tick(t, dt, running, &self.last_cmd, &self.active);
        if self.status != Status::Running {
            return self.safety_stop(cmd);
        }
        if !self.started {
            self.start();
        }
        let options = self.active.options;
        if let Some(e) = self.servo.expire(t, options.command_timeout_s) {
            self.pending.push(e);
        }
        let idle = !self.driving();
        if idle != self.idle {
            self.idle = idle;
            self.set_levels();
        }
        let tip = self.active.out.tip;
        let q = self.watchdog.q();
        let reference = match self.drive {
            Drive::Path => {
                let (pose, twist) = self.goals.reference(dt, self.warp_time());
                Reference::Pose(pose, twist)
            }
            Drive::Twist => {
                let s = &mut self.servo;
                s.twist.step(dt, s.driving, &options.limits, &tip);
                Reference::Pose(s.twist.pose, s.twist.feedforward)
            }
            Drive::PoseTarget => {
                let s = &mut self.servo;
                if s.driving {
                    s.twist.aim(&s.target, &options.limits, dt);
                }
                s.twist.step(dt, s.driving, &options.limits, &tip);
                Reference::Pose(s.twist.pose, s.twist.feedforward)
            }
            Drive::Jog => {
                let s = &mut self.servo;
                let p = &self.active;
                s.jog.step(
                    dt,
                    s.driving,
                    &p.velocity_limits,
                    p.limits.acceleration(),
                    q,
                );
                Reference::Joints(&self.servo.jog)
            }
        };
        if let Err(e) = self.active.follow(&reference, q) {
            return self.solver_stop(e, cmd);
        }
        cmd.copy_from_slice(&self.active.out.qdot);
        let event = self.switch.blend(&reference, q, cmd, dt);
        // The acceleration limit and the braking envelope (see [`limits`]): every safety
        // threshold of the running hierarchy is kept within the acceleration limit; where no
        // command within it can keep one, the pass is reported as forced by braking.
        let arrived = std::mem::take(&mut self.arrived);
        self.limited = self.active.limit(cmd, &self.last_cmd, dt, arrived);
        if cmd.iter().any(|v| !v.is_finite()) {
            // The solver's command was finite (it checks), so the limits made this: a defect,
            // stopped as a solver error is, never sent.
            return self.solver_stop(StepError::NonFiniteOutput, cmd);
        }
        self.braking = match (self.limited.braking, self.braking) {
            (Some(b), _) => Some(BrakingLatch::new(b, self.active.margin_to_safety(b.level))),
            (None, Some(latch)) => latch.follow(self.active.margin_to_safety(latch.pass.level)),
            (None, None) => None,
        };
        let desired = match reference {
            Reference::Pose(pose, _) => Some(pose),
            Reference::Joints(_) => None,
        };
        if matches!(event, Some(Event::SwitchDone)) {
            self.switch.promote(&mut self.active);
            self.arrived = true;
        }
        self.last_cmd.copy_from_slice(cmd);
        match desired {
            Some(desired) if self.drive == Drive::Path => {
                let tip = self.active.out.tip;
                // A path tolerance left wins over the goal's outcome at the same tick.
                if let Some(violated) = self.goals.record(&desired, &tip) {
                    self.stop_path();
                    return match event {
                        Some(e) => {
                            self.pending.push(violated);
                            Some(e)
                        }
                        None => Some(violated),
                    };
                }
                let event = event.or_else(|| self.outcomes(dt));
                self.end_posture();
                event
            }
            _ => {
                self.end_posture();
                event
            }
        }
    }

    /// A posture lasts as long as its timed trajectory.
    fn end_posture(&mut self) {
        if self.active.posture().is_some() && !self.goals.timed() {
            let _ = self.set_posture(None);
        }
    }

    /// A solver error's tick: a safety stop with the error as the status, the command zero at
    /// once.
    fn solver_stop(&mut self, e: StepError, cmd: &mut [f64]) -> Option<Event> {
        self.status = Status::SolverError(e);
        cmd.fill(0.0);
        self.limited = Limited::stop(cmd, &self.last_cmd);
        self.last_cmd.fill(0.0);
        None
    }

    /// A safety stop: zero at once, not within the acceleration limit; the servo references
    /// stop where they are. Nothing moves, so a switch has no command to blend: it is
    /// immediate.
    fn safety_stop(&mut self, cmd: &mut [f64]) -> Option<Event> {
        self.limited = Limited::stop(cmd, &self.last_cmd);
        self.last_cmd.fill(0.0);
        self.servo.halt();
        if self.switch.incoming.is_some() {
            self.switch.promote(&mut self.active);
            return Some(Event::SwitchDone);
        }
        None
    }

    /// The first valid state: the target is where the arm is (no jump at start).
    fn start(&mut self) {
        self.arrived = true;
        let p = &mut self.active;
        let data = &mut self.start_fk;
        crate::model::forward_kinematics(p.solver.model(), data, self.watchdog.q());
        self.goals.start(data.tip, p.options.limits);
        self.servo.twist = TwistReference::new(data.tip, [0.0; 6]);
        p.out.tip = data.tip;
        self.started = true;
    }

    /// The path's goal outcomes at this tick: its end, or the pending waypoint's.
    fn outcomes(&mut self, dt: f64) -> Option<Event> {
        let tip = self.active.out.tip;
        if self.goals.done_pending() {
            return Some(self.goals.path_done(&tip));
        }
        // Paused, a waypoint is neither reached late nor blocked: nothing moves on purpose.
        if self.goals.paused() {
            return None;
        }
        let (levels, active) = (
            &self.active.solver.hierarchy().levels,
            &self.active.out.active,
        );
        self.goals
            .approach(dt, &self.active.options.goal, &tip, || {
                (0..levels.len())
                    .find(|&k| active[k] && matches!(levels[k].role(), Role::SetBased(_)))
            })
    }
}
