//! A hierarchy built off the control thread ([`Prepared`]): its solver, its options, and the
//! steps the controller takes on it (follow a reference, switch levels for a drive, limit the
//! command).

use std::sync::Arc;

use nalgebra::Isometry3;

use super::forced::ForcedLatches;
use super::limits::{CommandLimits, Limited};
use super::Drive;
use crate::config::{Config, IdleNullSpace};
use crate::hierarchy::Role;
use crate::servo::JogReference;
use crate::solver::StepError;
use crate::task::{Target, Task};
use crate::trajectory::{GoalOptions, Limits};
use crate::{Error, Level, Solver, StepOutput};

/// Name of the joint-velocity level appended for jogging (last, switched off until a jog).
pub const JOG_LEVEL: &str = "joint_jog";

/// Name of the joint-position level appended for a timed trajectory's posture (after the jog
/// level, switched off until a goal gives one).
pub const POSTURE_LEVEL: &str = "posture";

/// The posture level's gain [1/s]: a gentle pull in the null space, slower than the
/// operational task's convergence.
pub const POSTURE_GAIN: f64 = 1.0;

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
    /// What the optimization levels do while nothing drives.
    pub idle: IdleNullSpace,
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
            idle: cfg.node.idle_null_space,
        }
    }
}

/// A hierarchy and its options, built off the control thread for [`Controller::switch`] (and
/// for the controller's start).
#[derive(Debug)]
pub struct Prepared {
    pub(super) solver: Solver,
    pub(super) out: StepOutput,
    pub(super) op_level: usize,
    /// The first manipulability level, for the diagnostics.
    pub(super) manipulability_level: Option<usize>,
    pub(super) options: ControllerOptions,
    pub(super) lower: Vec<f64>,
    pub(super) upper: Vec<f64>,
    pub(super) blend_s: f64,
    pub(super) rate_hz: f64,
    /// The joint-velocity level for jogging (last), if the chain fits one.
    pub(super) jog_level: Option<usize>,
    pub(super) velocity_limits: Vec<f64>,
    /// The acceleration limit and the braking envelope ([`limits`]).
    pub(super) limits: CommandLimits,
    /// The joint-limit levels and their joints: while one is active its joint brakes on its
    /// own ([`crate::servo::limit_acceleration`]).
    pub(super) joint_limits: Vec<(usize, usize)>,
    /// The configuration it was built from (for [`super::record`]: a switch replays from it).
    pub(super) source: Arc<Config>,
    /// Passes the tasks above force, followed until they are over ([`ForcedLatches`]).
    pub(super) forced: ForcedLatches,
    /// The joint-position level for a timed trajectory's posture (after the jog level), if
    /// the chain fits one.
    pub(super) posture_level: Option<usize>,
    /// The posture being followed, in model order (NaN: a joint it does not name, kept where
    /// the levels above put it).
    posture: Option<[f64; crate::task::MAX_ROWS]>,
    /// The drive, idleness and posture the levels are switched for ([`Prepared::set_levels`]).
    drive: Drive,
    idle: bool,
    posture_on: bool,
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
                Task::joint_positions((0..n).collect()),
                Role::Equality,
                gain,
            )?;
            hierarchy.levels.push(level);
        }
        // A goal's posture (FollowCartesianTrajectory's): a joint-position optimization level,
        // last; while it is on the other optimization levels are off, so that it has the null
        // space of the tasks above to itself (see `set_levels`).
        let posture_level = jog_level.map(|_| hierarchy.levels.len());
        if posture_level.is_some() {
            hierarchy.levels.push(Level::new(
                POSTURE_LEVEL,
                Task::joint_positions((0..n).collect()),
                Role::Optimization { twin_of: None },
                POSTURE_GAIN,
            )?);
        }
        let mut solver = Solver::new(cfg.model.clone(), hierarchy, cfg.params.clone())?;
        for k in jog_level.iter().chain(&posture_level) {
            let _ = solver.set_enabled(*k, false);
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
            return Err(Error::NoOperationalTask);
        };
        Ok(Self {
            out: solver.output(),
            op_level,
            manipulability_level: solver.hierarchy().manipulability_level(),
            options: ControllerOptions::from_config(cfg),
            lower: cfg.model.joints.iter().map(|j| j.lower).collect(),
            upper: cfg.model.joints.iter().map(|j| j.upper).collect(),
            blend_s: cfg.node.switch_blend_s,
            rate_hz: cfg.timing.rate_hz,
            jog_level,
            velocity_limits: cfg.params.velocity_limits.clone(),
            limits: CommandLimits::new(
                n,
                cfg.hierarchy.set_based_count(),
                cfg.node.max_joint_acceleration.clone(),
            ),
            joint_limits,
            source: Arc::new(cfg.clone()),
            forced: ForcedLatches::new(solver.hierarchy()),
            posture_level,
            posture: None,
            drive: Drive::Path,
            idle: false,
            posture_on: false,
            solver,
        })
    }

    /// Switch the equality and optimization levels for `drive` and for whether anything drives
    /// (`idle`); the set-based levels always stay:
    /// - jogging: only the joint-velocity level; else all but it;
    /// - idle with `idle_null_space: hold`: no optimization level either, so the twins' pull
    ///   stops (the acceleration limit brings the null-space motion to rest); with `optimize`
    ///   the levels below the safety tasks are bounded to its speed instead.
    ///
    /// Nothing is done if neither changed, so a tick pays for it only when one does.
    pub(super) fn set_levels(&mut self, drive: Drive, idle: bool) {
        // The posture acts only while a goal drives the arm along a timed trajectory.
        let posture = self.posture.is_some() && drive == Drive::Path && !idle;
        if (drive, idle, posture) == (self.drive, self.idle, self.posture_on) {
            return;
        }
        (self.drive, self.idle, self.posture_on) = (drive, idle, posture);
        let hold = idle && self.options.idle == IdleNullSpace::Hold;
        for k in 0..self.solver.hierarchy().levels.len() {
            let on = match self.solver.hierarchy().levels[k].role() {
                Role::SetBased(_) => continue,
                Role::Optimization { .. } if Some(k) == self.posture_level => posture,
                Role::Optimization { .. } => !hold && drive != Drive::Jog && !posture,
                Role::Equality => match self.jog_level {
                    Some(jog) => (k == jog) == (drive == Drive::Jog),
                    None => true,
                },
            };
            let _ = self.solver.set_enabled(k, on);
        }
        let cap = match self.options.idle {
            IdleNullSpace::Optimize { speed } if idle => speed,
            _ => f64::INFINITY,
        };
        self.solver.cap_below_safety(cap);
    }

    /// The posture set, if any.
    pub(super) fn posture(&self) -> Option<&[f64; crate::task::MAX_ROWS]> {
        self.posture.as_ref()
    }

    /// Follow `posture` (model order, NaN for a joint it does not name) in the null space
    /// while a timed trajectory drives, or stop (`None`); the levels are switched at once.
    ///
    /// # Errors
    /// [`super::TrajectoryError::NoPostureLevel`] if the chain has no posture level (more
    /// joints than a joint task holds): nothing changes.
    pub(super) fn set_posture(
        &mut self,
        posture: Option<&[f64; crate::task::MAX_ROWS]>,
    ) -> Result<(), super::TrajectoryError> {
        if posture.is_some() && self.posture_level.is_none() {
            return Err(super::TrajectoryError::NoPostureLevel {
                joints: self.lower.len(),
                max: crate::task::MAX_ROWS,
            });
        }
        self.posture = posture.copied();
        // Whether the posture level is on is part of what `set_levels` compares: it switches
        // the levels if that changed (a new posture for one on only changes its targets).
        self.set_levels(self.drive, self.idle);
        Ok(())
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

    /// The acceleration limit and the braking envelope on `cmd`, after `prev`; `arrived`: the
    /// thresholds' surroundings changed since the last tick.
    pub(super) fn limit(
        &mut self,
        cmd: &mut [f64],
        prev: &[f64],
        dt: f64,
        arrived: bool,
    ) -> Limited {
        let own = self.braking_joints();
        self.limits
            .apply(cmd, prev, dt, own, arrived, &mut self.solver)
    }

    /// σ − σ_s of set-based level `k` at the last step, towards its nearer safety threshold
    /// (negative past it; infinite for a level without thresholds).
    pub(super) fn margin_to_safety(&self, k: usize) -> f64 {
        self.solver
            .hierarchy()
            .levels
            .get(k)
            .and_then(|l| l.thresholds())
            .map_or(f64::INFINITY, |t| t.margin_to_safety(self.out.value[k]))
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
        if let (true, Some(k), Some(p)) = (self.posture_on, self.posture_level, &self.posture) {
            // A joint the posture does not name is held where it is, in the null space.
            let mut target = [0.0; crate::task::MAX_ROWS];
            for (i, (t, qi)) in target.iter_mut().zip(q).enumerate() {
                *t = if p[i].is_nan() { *qi } else { p[i] };
            }
            let _ = self.solver.set_target(
                k,
                Target::Joints(target),
                &[0.0; crate::task::MAX_ROWS][..q.len()],
            );
        }
        self.solver.step(q, &mut self.out)
    }

    /// Step for the reference of `drive`, and follow the passes the tasks above force.
    pub(super) fn follow(&mut self, r: &Reference<'_>, q: &[f64]) -> Result<(), StepError> {
        match r {
            Reference::Pose(pose, twist) => self.track(pose, twist, q),
            Reference::Joints(j) => self.track_joints(j, q),
        }?;
        self.forced.update(self.solver.hierarchy(), &self.out);
        Ok(())
    }
}

/// What the operational level follows this tick.
pub(super) enum Reference<'a> {
    /// σ_d, σ̇_d of the operational (pose) level.
    Pose(Isometry3<f64>, [f64; 6]),
    /// The jog reference, for the joint-velocity level.
    Joints(&'a JogReference),
}
