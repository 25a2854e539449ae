//! What a tick says: its status, its events, why the arm is held, what drives it; and the few
//! events that wait for their tick.

use crate::solver::StepError;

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
    /// A servo command started driving: a twist, a joint jog or a pose target.
    ServoStarted {
        /// What it drives.
        drive: Drive,
    },
    /// No servo command for `incoming_command_timeout`: the reference decelerates to rest.
    ServoStopped {
        /// The timeout [s].
        timeout_s: f64,
    },
    /// Another command took over from a running path, which is dropped.
    PathDropped {
        /// The waypoint that was being approached.
        index: usize,
        /// What took over.
        by: Takeover,
    },
    /// A timed trajectory ([`crate::controller::Controller::trajectory`]) started: its
    /// points are queued, and the events of the path from here on are its own.
    TrajectoryStarted {
        /// The caller's id of it.
        id: u64,
    },
    /// A timed trajectory was not started.
    TrajectoryRefused {
        /// The caller's id of it.
        id: u64,
        /// Why.
        error: TrajectoryError,
    },
    /// A timed trajectory's tracking left its path tolerance on one axis: the path is dropped
    /// and the reference comes to rest.
    PathToleranceViolated {
        /// The point being approached (its last).
        index: usize,
        /// The axis ([`crate::trajectory::Tolerance::AXES`]).
        axis: usize,
        /// |error| on it [m or rad].
        error: f64,
        /// Its tolerance.
        tolerance: f64,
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
            Event::ServoStarted { drive } => format!("servo_started mode={}", drive.name()),
            Event::ServoStopped { timeout_s } => format!(
                "servo_stopped reason=no command for incoming_command_timeout={timeout_s}s; decelerating to rest"
            ),
            Event::PathDropped { index, by } => {
                format!("path_dropped index={index} reason={} took over", by.text())
            }
            Event::TrajectoryStarted { id } => format!("trajectory_started id={id}"),
            Event::TrajectoryRefused { id, error } => {
                format!("trajectory_refused id={id} reason={error}")
            }
            Event::PathToleranceViolated {
                index,
                axis,
                error,
                tolerance,
            } => format!(
                "path_tolerance_violated index={index} axis={} error={error:.6} tolerance={tolerance}",
                crate::trajectory::Tolerance::AXES[*axis % 6]
            ),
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
    /// A stream of pose targets ([`Controller::pose_target`]): the twist reference aimed at
    /// the latest.
    PoseTarget,
}

impl Drive {
    /// As in `/diagnostics`.
    pub fn name(self) -> &'static str {
        match self {
            Drive::Path => "path",
            Drive::Twist => "twist",
            Drive::Jog => "joint_jog",
            Drive::PoseTarget => "pose_target",
        }
    }
}

/// What took over from a running path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Takeover {
    /// A servo command: a twist, a jog or a pose target.
    Servo(Drive),
    /// A waypoint (`~/waypoint`), which a timed trajectory is not appended to.
    Waypoint,
    /// A new path (`~/path`).
    Path,
    /// A new timed trajectory (a new action goal).
    Trajectory,
}

impl Takeover {
    /// As the sentence's subject: "a servo command", "a new goal", ….
    pub fn text(self) -> &'static str {
        match self {
            Takeover::Servo(_) => "a servo command",
            Takeover::Waypoint => "a ~/waypoint",
            Takeover::Path => "a ~/path",
            Takeover::Trajectory => "a new goal",
        }
    }
}

/// A timed trajectory not started.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// Before the first state.
    #[error("no joint state received yet: the start pose is unknown")]
    NotStarted,
    /// Its first segment, from where the reference was when it started, asks more than a
    /// bound.
    #[error("from where the reference was when the goal started, {0}")]
    Excess(#[from] crate::trajectory::Excess),
    /// More points than the queue holds.
    #[error("{given} points; the queue holds {capacity} (node.max_path_poses)")]
    TooLong {
        /// Points given.
        given: usize,
        /// The queue's size.
        capacity: usize,
    },
    /// A posture for a chain too long for the posture's joint task.
    #[error(
        "a posture needs a joint task of {joints} rows; the posture level holds at most {max}"
    )]
    NoPostureLevel {
        /// The chain's joints.
        joints: usize,
        /// [`crate::task::MAX_ROWS`].
        max: usize,
    },
}

/// A goal refused (the reason is for `~/events`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum GoalError {
    /// Before the first state.
    #[error("no joint state received yet: the start pose is unknown")]
    NotStarted,
    /// More waypoints than the queue has room for.
    #[error("{given} waypoints do not fit: the queue holds {capacity} (node.max_path_poses); nothing was queued")]
    QueueFull {
        /// Waypoints given.
        given: usize,
        /// The queue's size.
        capacity: usize,
    },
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

/// A few events waiting for their tick, without allocating (inputs between two ticks rarely
/// make more than two; a fifth drops the oldest).
#[derive(Debug, Default)]
pub(super) struct Pending {
    slots: [Option<Event>; 4],
}

impl Pending {
    pub(super) fn push(&mut self, e: Event) {
        if self.slots[3].is_some() {
            self.slots.rotate_left(1);
            self.slots[3] = None;
        }
        if let Some(free) = self.slots.iter_mut().find(|s| s.is_none()) {
            *free = Some(e);
        }
    }

    pub(super) fn pop(&mut self) -> Option<Event> {
        let e = self.slots[0].take();
        self.slots.rotate_left(1);
        e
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
