//! The goal tracker: the waypoint queue and its clock, the pause ramp, the tip's approach to
//! each waypoint and its outcome (reached, blocked, timed out), and the path's figures.

use nalgebra::Isometry3;

use super::events::Takeover;
use super::Event;
use crate::trajectory::{
    Excess, GoalOptions, Limits, OnGoalFailure, TimedOptions, TimedPoint, Trajectory, Waypoint,
};

/// The path the operational level follows while [`super::Drive::Path`] drives it.
#[derive(Debug)]
pub(super) struct GoalTracker {
    traj: Trajectory,
    /// Trajectory time: advances only while running, waits at a waypoint for the tip.
    time: f64,
    /// The path clock's rate: 1 running, ramping to 0 when paused.
    warp: f64,
    paused: bool,
    /// The waypoint the tip is to reach next, and how its approach goes.
    goal: Approach,
    /// The last waypoint was reached: [`Event::PathDone`] at the next tick.
    done_pending: bool,
    /// Waypoints queued or running.
    active: bool,
    /// Path statistics since the queue last became non-empty.
    sum_sq: f64,
    max_err: f64,
    samples: usize,
    /// The running path is a timed trajectory: its tolerances.
    timed: Option<TimedOptions>,
}

impl GoalTracker {
    /// A tracker whose queue holds `capacity` waypoints or points, allocated now
    /// (`node.max_path_poses`).
    pub(super) fn new(limits: Limits, capacity: usize) -> Self {
        Self {
            traj: Trajectory::new(Isometry3::identity(), limits, capacity),
            time: 0.0,
            warp: 1.0,
            paused: false,
            goal: Approach::at(0),
            done_pending: false,
            active: false,
            sum_sq: 0.0,
            max_err: 0.0,
            samples: 0,
            timed: None,
        }
    }

    /// The waypoint being approached (as the events count them).
    pub(super) fn approached(&self) -> usize {
        self.goal.index
    }

    /// Waypoints the queue holds.
    pub(super) fn capacity(&self) -> usize {
        self.traj.capacity()
    }

    /// Whether `more` waypoints fit the queue behind those queued (`replace`: instead of them).
    pub(super) fn fits(&self, more: usize, replace: bool) -> bool {
        let queued = if replace || !self.active {
            0
        } else {
            self.traj.len()
        };
        queued + more <= self.traj.capacity()
    }

    /// A timed trajectory is running (queued, not yet done or dropped).
    pub(super) fn timed(&self) -> bool {
        self.active && self.timed.is_some()
    }

    /// Replace the path with the timed `points` from the current desired pose, starting
    /// `delay_s` from now on the path clock; only the last point is approached. Its first
    /// segment is checked against the limits from where the reference is (the rest were
    /// checked off the control thread from the pose reported then, and do not depend on it).
    ///
    /// # Errors
    /// The first segment's [`Excess`]: nothing is queued, the reference holds.
    pub(super) fn queue_timed(
        &mut self,
        points: &[TimedPoint],
        delay_s: f64,
        options: TimedOptions,
    ) -> Result<(), Excess> {
        let here = self.traj.sample(self.time).pose;
        self.traj.replace(here);
        self.traj.push_timed(points, self.time + delay_s.max(0.0));
        if let Err(e) = self.traj.check_segment(0) {
            self.traj.replace(here);
            self.goal = Approach::at(self.traj.next_index());
            self.active = false;
            self.timed = None;
            return Err(e);
        }
        self.goal = Approach::at(self.traj.next_index().saturating_sub(1));
        self.done_pending = false;
        self.sum_sq = 0.0;
        self.max_err = 0.0;
        self.samples = 0;
        self.active = !points.is_empty();
        self.timed = Some(options);
        Ok(())
    }

    /// Start at the tip: the target is where the arm is (no jump at start). Nothing is queued
    /// before the start (goals are refused), so this is the trajectory `new` would make, in
    /// the storage allocated with the tracker.
    pub(super) fn start(&mut self, tip: Isometry3<f64>, limits: Limits) {
        self.traj.set_limits(limits);
        self.traj.replace(tip);
    }

    pub(super) fn set_limits(&mut self, limits: Limits) {
        self.traj.set_limits(limits);
    }

    /// Waypoints still queued or running.
    pub(super) fn active(&self) -> bool {
        self.active
    }

    pub(super) fn paused(&self) -> bool {
        self.paused
    }

    /// The level a blocked event named for the pending waypoint, if one did.
    pub(super) fn blocked_by(&self) -> Option<usize> {
        self.goal.blocked_by
    }

    /// True if the pending waypoint failed (blocked or timed out) and the path holds there.
    pub(super) fn held_after_failure(&self) -> bool {
        self.active && self.goal.failed
    }

    /// The last waypoint was reached at the last tick: [`Event::PathDone`] is due.
    pub(super) fn done_pending(&self) -> bool {
        self.done_pending
    }

    /// Pause; false if already paused.
    pub(super) fn pause(&mut self) -> bool {
        !std::mem::replace(&mut self.paused, true)
    }

    /// Resume; false if not paused.
    pub(super) fn resume(&mut self) -> bool {
        std::mem::replace(&mut self.paused, false)
    }

    /// The desired pose at the path clock.
    pub(super) fn desired_pose(&mut self) -> Isometry3<f64> {
        self.traj.sample(self.time).pose
    }

    /// The reference for this tick, `dt` after the last: σ_d and σ̇_d. A pause slows the path's
    /// clock to a stop over `warp_time` [s], a resume speeds it up again; the reference waits
    /// at the pending waypoint until the tip is there (so its hold, and the next segment, count
    /// from the tip's arrival).
    pub(super) fn reference(&mut self, dt: f64, warp_time: f64) -> (Isometry3<f64>, [f64; 6]) {
        let target = if self.paused { 0.0 } else { 1.0 };
        let step = dt / warp_time;
        self.warp = if self.warp < target {
            (self.warp + step).min(target)
        } else {
            (self.warp - step).max(target)
        };
        self.time += self.warp * dt;
        if let Some(a) = self.traj.arrival(self.goal.index) {
            self.time = self.time.min(a.time);
        }
        let s = self.traj.sample(self.time);
        // d/dt σ_d(τ(t)) = σ̇_d(τ)·τ̇.
        (s.pose, s.twist.map(|v| v * self.warp))
    }

    /// A goal takes over from servoing, from `here` (the servo reference's pose).
    pub(super) fn take_over(&mut self, here: Isometry3<f64>) {
        self.traj.replace(here);
        self.goal = Approach::at(self.traj.next_index());
        self.active = false;
        self.warp = if self.paused { 0.0 } else { 1.0 };
    }

    /// Append `waypoints` to the queue, or replace it from the current desired pose.
    pub(super) fn queue(&mut self, waypoints: &[Waypoint], replace: bool) {
        // A timed trajectory is not appended to: it is replaced.
        let replace = replace || self.timed.take().is_some();
        if !self.active || replace {
            // The approach starts at the first waypoint added now.
            self.done_pending = false;
        }
        if replace {
            let here = self.traj.sample(self.time).pose;
            self.traj.replace(here);
            self.goal = Approach::at(self.traj.first_index());
        }
        // Segments start at the trajectory clock.
        for w in waypoints {
            self.traj.push(w, self.time);
        }
        if waypoints.is_empty() {
            return;
        }
        if !self.active && !replace {
            self.goal = Approach::at(self.traj.next_index() - waypoints.len());
        }
        if !self.active {
            self.sum_sq = 0.0;
            self.max_err = 0.0;
            self.samples = 0;
        }
        self.active = true;
    }

    /// Drop the path for a servo command or a cancel: [`Event::PathDropped`] if one was
    /// running ([`Event::PathDone`] if its last waypoint was just reached). Returns the
    /// reference's pose and twist where it was.
    pub(super) fn drop_path(
        &mut self,
        tip: &Isometry3<f64>,
        by: Takeover,
    ) -> (Isometry3<f64>, [f64; 6], Option<Event>) {
        let s = self.traj.sample(self.time);
        let twist = s.twist.map(|v| v * self.warp);
        let event = if self.done_pending {
            Some(self.path_done(tip))
        } else {
            self.active.then_some(Event::PathDropped {
                index: self.goal.index,
                by,
            })
        };
        self.traj.replace(s.pose);
        self.goal = Approach::at(self.traj.next_index());
        self.active = false;
        self.done_pending = false;
        self.timed = None;
        (s.pose, twist, event)
    }

    /// The waypoints a cancel drops (those not reached yet), and the path's end if its last
    /// waypoint was just reached.
    pub(super) fn cancelled(&mut self, tip: &Isometry3<f64>) -> (usize, Option<Event>) {
        let done = self.done_pending.then(|| self.path_done(tip));
        let dropped = if self.active {
            self.traj.next_index().saturating_sub(self.goal.index)
        } else {
            0
        };
        (dropped, done)
    }

    /// The path is over: [`Event::PathDone`] with its figures.
    pub(super) fn path_done(&mut self, tip: &Isometry3<f64>) -> Event {
        self.done_pending = false;
        self.active = false;
        self.timed = None;
        Event::PathDone {
            rms_error_m: (self.sum_sq / self.samples.max(1) as f64).sqrt(),
            max_error_m: self.max_err,
            final_error_m: (self.traj.final_pose().translation.vector - tip.translation.vector)
                .norm(),
        }
    }

    /// Count this tick's tracking error |p_d − p| in the path's figures; for a timed
    /// trajectory with a path tolerance, [`Event::PathToleranceViolated`] when an axis of the
    /// error leaves it (the caller then drops the path).
    pub(super) fn record(
        &mut self,
        desired: &Isometry3<f64>,
        tip: &Isometry3<f64>,
    ) -> Option<Event> {
        if !self.active {
            return None;
        }
        let err = (desired.translation.vector - tip.translation.vector).norm();
        self.sum_sq += err * err;
        self.max_err = self.max_err.max(err);
        self.samples += 1;
        let timed = self.timed.as_ref()?;
        let path = timed.path.as_ref()?;
        // 0 on an axis: not checked (the node has no default path tolerance, as
        // ros2_controllers' trajectory controller).
        let (axis, error, tolerance) =
            path.worst(&timed.frame, desired, tip, &[f64::INFINITY; 6])?;
        Some(Event::PathToleranceViolated {
            index: self.goal.index,
            axis,
            error,
            tolerance,
        })
    }

    /// Goal outcomes at this tick, `dt` after the last: reached, blocked (`blocking` names the
    /// highest active set-based level, asked only once the error stalled), timed out.
    pub(super) fn approach(
        &mut self,
        dt: f64,
        options: &GoalOptions,
        tip: &Isometry3<f64>,
        blocking: impl FnOnce() -> Option<usize>,
    ) -> Option<Event> {
        let a = self.traj.arrival(self.goal.index)?;
        if self.time < a.time {
            return None;
        }
        let error_m = (a.pose.translation.vector - tip.translation.vector).norm();
        let angle = if a.oriented {
            a.pose.rotation.angle_to(&tip.rotation)
        } else {
            0.0
        };
        let timed = self.timed.filter(|_| a.last);
        let reached = match timed.as_ref().and_then(|t| t.goal.as_ref().map(|g| (t, g))) {
            // Per axis in the trajectory's frame; an axis given 0 takes the node's tolerance.
            Some((t, g)) => {
                let (p, o) = (options.position_tolerance, options.orientation_tolerance);
                g.worst(&t.frame, &a.pose, tip, &[p, p, p, o, o, o])
                    .is_none()
            }
            None => error_m <= options.position_tolerance && angle <= options.orientation_tolerance,
        };
        if reached {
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
        let blocked_by = (g.held_s - g.best_at_s >= options.stall_s)
            .then(blocking)
            .flatten();
        let event = match blocked_by {
            Some(level) => Event::GoalBlocked {
                index,
                level,
                error_m,
            },
            None if g.held_s
                >= timed
                    .and_then(|t| t.time_tolerance_s)
                    .unwrap_or(options.time_tolerance) =>
            {
                Event::GoalTimeout { index, error_m }
            }
            None => return None,
        };
        g.failed = true;
        g.blocked_by = blocked_by;
        // A timed trajectory's goal ends there (its action reports the failure): the path is
        // cleared and the arm holds, as ros2_controllers' trajectory controller holds.
        let on_failure = if timed.is_some() {
            OnGoalFailure::Clear
        } else {
            options.on_failure
        };
        match on_failure {
            OnGoalFailure::Hold => {}
            OnGoalFailure::Skip => {
                self.goal = Approach::at(index + 1);
                if a.last {
                    self.active = false;
                }
            }
            OnGoalFailure::Clear => {
                self.traj.replace(*tip);
                self.goal = Approach::at(self.traj.next_index());
                self.active = false;
                self.timed = None;
            }
        }
        Some(event)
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
