//! What the node's threads hand each other ([`Out`], [`Command`], [`StatusReport`], …) and the
//! bounds that size them: fixed-size values where the control thread sends or receives, so
//! that nothing on its side of a channel allocates per cycle. The control loop
//! ([`super::control`]), the publisher thread ([`super::publishers`]), the input readers
//! ([`super::inputs`]) and the wiring ([`super::node`]) all import this file, and it imports
//! none of them.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use nalgebra::Isometry3;

use super::markers::Scene;
use super::param_state::ParamState;
use super::params as srv;
use super::stats::Histogram;
use crate::collision::{Obstacle, ObstacleSet};
use crate::config::params::Value;
use crate::config::Config;
use crate::controller::{Drive, Event, Hold, Prepared, Status};
use crate::task::distance::Closest;

/// Most joints a command carries (a 7-DOF arm plus fingers fits easily).
pub const MAX_JOINTS: usize = 32;

/// Most levels the diagnostics report (fixed-size arrays: the status report is copied out of the
/// control thread without allocating).
pub const MAX_LEVELS: usize = 32;

/// Slots of the control thread's input queue (goals, servo commands, pause/resume/cancel):
/// more than a second of servo commands at 100 Hz.
pub(super) const INPUT_QUEUE: usize = 256;

/// The latest joint state, in model order, written by the subscription and read by the loop.
#[derive(Debug, Clone, Copy)]
pub(super) struct Latest {
    pub(super) q: [f64; MAX_JOINTS],
    /// Incremented by every message.
    pub(super) seq: u64,
    /// When it arrived.
    pub(super) at: Option<Instant>,
}

impl Latest {
    /// No state yet.
    pub(super) fn none() -> Self {
        Self {
            q: [f64::NAN; MAX_JOINTS],
            seq: 0,
            at: None,
        }
    }
}

/// From the control thread to the publisher thread: fixed-size values only (the command is
/// held inline on purpose: boxing it would allocate every cycle).
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
pub(super) enum Out {
    /// The command, when it was computed, and when the state it was computed from arrived.
    Command(Command, Instant, Option<Instant>),
    /// At shutdown: the control thread's timing (boxed: sent once).
    Final(Box<LoopStats>),
    Status(StatusReport),
    Event(Event),
    /// A text event from a subscription (goal rejected); allocated off the control thread.
    Text(String),
    /// A servo command the controller refused.
    ServoRefused(crate::controller::ServoError),
    /// The level names and thresholds of a hierarchy being switched in (for the diagnostics,
    /// once it has taken over).
    Levels(Box<LevelInfo>),
    /// The running hierarchy has fewer live obstacle slots than the set given (after a switch).
    ObstaclesRefused {
        given: usize,
        slots: usize,
    },
    /// A live obstacle set the controller no longer uses: dropped here.
    RetiredObstacles(#[allow(dead_code)] Box<ObstacleSet>),
    /// A timed trajectory's points, taken by the controller: dropped here.
    RetiredPoints(#[allow(dead_code)] Vec<crate::trajectory::TimedPoint>),
    /// A hierarchy the controller no longer uses: dropped here, not on the control thread.
    Retired(#[allow(dead_code)] Box<Prepared>),
    /// The command became zero, or stopped being zero (logged on the publisher thread).
    StatusChanged(Status),
    /// The accepted configuration of this generation is now the running one.
    Switched(u64),
    /// The switch to this generation was aborted: the parameters go back to the running one.
    Aborted(u64),
    Shutdown,
}

/// The parameter services' configurations and `/parameter_events`: shared by the services (on
/// tokio) and the publisher thread, which hears from the control thread how each switch ended.
pub(super) struct Params {
    pub(super) state: Mutex<ParamState>,
    pub(super) events: ros2_client::Publisher<ros2_client::parameters::raw::ParameterEvent>,
    pub(super) node_fqn: String,
}

impl Params {
    /// Publish changed values on `/parameter_events`, as rclcpp does for every change.
    pub(super) fn publish_changed(&self, changed: &[(String, Value)]) {
        let _ = self
            .events
            .publish(ros2_client::parameters::raw::ParameterEvent {
                stamp: ros2_client::builtin_interfaces::Time::now(),
                node: self.node_fqn.clone(),
                new_parameters: vec![],
                changed_parameters: changed
                    .iter()
                    .map(|(n, v)| ros2_client::parameters::raw::Parameter {
                        name: n.clone(),
                        value: srv::to_raw(v),
                    })
                    .collect(),
                deleted_parameters: vec![],
            });
    }
}

/// One command: q̇ [rad/s], and for the trajectory output the joint positions it starts from
/// and the period it covers (model order; the first `dof` entries).
#[derive(Debug, Clone, Copy)]
pub(super) struct Command {
    pub(super) qdot: [f64; MAX_JOINTS],
    pub(super) q: [f64; MAX_JOINTS],
    pub(super) period_s: f64,
}

impl Command {
    /// Zero velocity at `q` (NaN: unknown, as before the first state).
    pub(super) fn zero(q: [f64; MAX_JOINTS], period_s: f64) -> Self {
        Self {
            qdot: [0.0; MAX_JOINTS],
            q,
            period_s,
        }
    }
}

/// What the diagnostics and `~/ee_pose` report, copied out of the controller.
#[derive(Debug, Clone, Copy)]
pub(super) struct StatusReport {
    pub(super) status: Status,
    /// The tip pose is known (a valid state has been seen).
    pub(super) started: bool,
    pub(super) tip: Isometry3<f64>,
    pub(super) desired: Isometry3<f64>,
    pub(super) levels: usize,
    pub(super) active: [bool; MAX_LEVELS],
    pub(super) in_band: [bool; MAX_LEVELS],
    pub(super) value: [f64; MAX_LEVELS],
    pub(super) error: [f64; MAX_LEVELS],
    pub(super) manipulability: f64,
    pub(super) scale: f64,
    pub(super) step_us: f64,
    pub(super) lateness_us_max: f64,
    pub(super) overruns: u64,
    /// A safety task past its threshold, forced by an active one above it, while the pass lasts
    /// ([`Controller::forced_pass`]).
    pub(super) forced: Option<crate::solver::ForcedPass>,
    /// The configuration estimate (for `~/markers`).
    pub(super) q: [f64; MAX_JOINTS],
    /// Each distance level's closest pair.
    pub(super) closest: [Option<Closest>; MAX_LEVELS],
    pub(super) drive: Drive,
    pub(super) hold: Hold,
    /// Nothing drives the arm, and what its optimization levels then do.
    pub(super) idle: bool,
    pub(super) idle_null_space: crate::config::IdleNullSpace,
    /// The accepted mode, the modes composed, and the set-based levels in band.
    pub(super) mode: u16,
    pub(super) modes_tried: usize,
    pub(super) in_band_count: usize,
    /// σ_min of the operational level's Jacobian as inverted (NaN while it is off: jogging).
    pub(super) operational_sigma_min: f64,
    /// The largest change of a joint's command in one cycle since the last report [rad/s].
    pub(super) command_change_max: f64,
    /// Cycles since the last report where the braking envelope changed the command
    /// ([`Controller::envelope`] below 1).
    pub(super) envelope_ticks: u64,
    /// A pass forced by braking, while it lasts ([`Controller::braking_pass`]).
    pub(super) braking: Option<crate::controller::BrakingPass>,
}

/// The control thread's timing, handed over at shutdown.
#[derive(Debug, Clone)]
pub(super) struct LoopStats {
    pub(super) lateness: Histogram,
    pub(super) step: Histogram,
    pub(super) overruns: u64,
    pub(super) rate_hz: f64,
    pub(super) wall_s: f64,
    /// The process's CPU [% of a core] over the same `wall_s`.
    pub(super) cpu_percent: f64,
}

/// What the publisher thread shows of a hierarchy: built with it, off the control thread.
#[derive(Debug, Clone)]
pub(super) struct LevelInfo {
    pub(super) names: Vec<String>,
    pub(super) thresholds: Vec<String>,
    /// The distance levels, the bodies and the obstacles.
    pub(super) scene: Scene,
    pub(super) dof: usize,
}

/// The live obstacles as the `~/obstacles` subscription last accepted them, keyed.
pub(super) type LiveObstacles = Arc<Mutex<Vec<(String, i32, Obstacle)>>>;

pub(super) fn level_lists(cfg: &Config) -> LevelInfo {
    let levels = &cfg.hierarchy.levels;
    // The controller's joint-velocity level for jogging and its posture level come last.
    let fits = cfg.model.dof() <= crate::task::MAX_ROWS;
    let own = fits
        .then_some([
            crate::controller::JOG_LEVEL,
            crate::controller::POSTURE_LEVEL,
        ])
        .into_iter()
        .flatten();
    LevelInfo {
        names: levels
            .iter()
            .map(|l| l.name())
            .chain(own.clone())
            .map(str::to_string)
            .collect(),
        thresholds: levels
            .iter()
            .map(|l| l.thresholds().map(|t| t.to_string()).unwrap_or_default())
            .chain(own.map(|_| String::new()))
            .collect(),
        scene: Scene::new(cfg),
        dof: cfg.model.dof(),
    }
}
