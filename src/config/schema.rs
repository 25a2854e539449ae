//! Raw configuration structs, 1:1 with the YAML. `deny_unknown_fields` everywhere: a typo is an
//! error, never a silently ignored key. Units are SI; `_rad`, `_hz`, `_ms` suffixes where a number
//! would be ambiguous. See `config/README.md` for the reference.

use std::collections::BTreeMap;

use serde::Deserialize;
use serde_saphyr::Spanned;

use super::collision::{RawCollision, RawShape};
use super::tasks::RawLevel;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawConfig {
    pub(crate) robot: RawRobot,
    #[serde(default)]
    pub(crate) solver: RawSolver,
    pub(crate) hierarchy: Vec<Spanned<RawLevel>>,
    #[serde(default)]
    pub(crate) node: RawNode,
    /// The arm's collision bodies.
    #[serde(default)]
    pub(crate) collision: RawCollision,
    /// Fixed obstacles in the base frame.
    #[serde(default)]
    pub(crate) obstacles: Vec<Spanned<RawShape>>,
}

/// The ROS 2 node's settings (`setik run` / `setik loopback`).
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawNode {
    pub(crate) joint_states_topic: Option<String>,
    pub(crate) output: Option<String>,
    pub(crate) command_topic: Option<String>,
    pub(crate) command_joints: Option<Vec<String>>,
    pub(crate) extra_zero_entries: Option<usize>,
    pub(crate) predict_state: Option<bool>,
    pub(crate) use_sim_time: Option<bool>,
    pub(crate) max_linear_speed: Option<f64>,
    pub(crate) max_angular_speed: Option<f64>,
    pub(crate) max_linear_acceleration: Option<f64>,
    pub(crate) max_angular_acceleration: Option<f64>,
    pub(crate) status_rate_hz: Option<f64>,
    pub(crate) loopback_rate_hz: Option<f64>,
    pub(crate) goal_position_tolerance: Option<f64>,
    pub(crate) goal_orientation_tolerance: Option<f64>,
    pub(crate) goal_stall_s: Option<f64>,
    pub(crate) goal_time_tolerance: Option<f64>,
    pub(crate) on_goal_failure: Option<String>,
    /// Blend time of a live hierarchy switch [s].
    pub(crate) switch_blend_s: Option<f64>,
    /// A servo command older than this stops driving [s] (default 0.1).
    pub(crate) incoming_command_timeout: Option<f64>,
    /// What the optimization levels do while nothing drives: `hold` (default) or `optimize`.
    pub(crate) idle_null_space: Option<String>,
    /// With `optimize`, the joint speed of an idle arm's null-space motion [rad/s].
    pub(crate) idle_null_space_speed: Option<f64>,
    /// Largest change of each joint's command per second [rad/s² or m/s²], model order (absent:
    /// no limit).
    pub(crate) max_joint_acceleration: Option<Vec<f64>>,
    /// SCHED_FIFO priority of the control and publisher threads (0: normal scheduling).
    pub(crate) thread_priority: Option<i64>,
    /// CPUs the node's threads may run on (empty: any).
    pub(crate) cpu_affinity: Option<Vec<i64>>,
    /// Lock the node's memory (mlockall) so the loop never waits on a page fault.
    pub(crate) lock_memory: Option<bool>,
    /// More directories a `hierarchy` set at run time may read from (relative to this file).
    pub(crate) hierarchy_dirs: Option<Vec<String>>,
    /// `read_write` (default) or `read_only`: whether parameters may be set while running.
    pub(crate) parameters: Option<String>,
    /// Under `read_only`, the parameters that stay writable (`hierarchy` included).
    pub(crate) writable_parameters: Option<Vec<String>>,
    /// Bounds on what the node reads ([`super::WireLimits`]).
    pub(crate) max_path_poses: Option<i64>,
    pub(crate) max_joint_names: Option<i64>,
    pub(crate) max_markers: Option<i64>,
    pub(crate) max_marker_points: Option<i64>,
    pub(crate) max_tf_transforms: Option<i64>,
    pub(crate) max_string_bytes: Option<i64>,
    pub(crate) max_urdf_bytes: Option<i64>,
    pub(crate) max_tf_frames: Option<i64>,
    pub(crate) max_tf_stamps: Option<i64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRobot {
    /// URDF path, relative to the configuration file.
    pub(crate) urdf: Option<String>,
    /// ... or the topic that publishes it (std_msgs/String, transient local), as
    /// robot_state_publisher's `/robot_description`.
    pub(crate) urdf_topic: Option<String>,
    pub(crate) base: String,
    pub(crate) tip: String,
    /// The operational point as an offset from the tip (a TCP).
    pub(crate) tool: Option<super::tool::RawTool>,
    /// ... or as a URDF link fixed below the tip.
    pub(crate) tool_link: Option<String>,
    /// Per-joint velocity limit overrides [rad/s or m/s].
    #[serde(default)]
    pub(crate) velocity_limits: BTreeMap<String, f64>,
    /// Per-joint physical position limit overrides [lower, upper].
    #[serde(default)]
    pub(crate) position_limits: BTreeMap<String, [f64; 2]>,
    /// Where `simulate`, `demo` and the loopback start when told nothing, chain order.
    pub(crate) home: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSolver {
    #[serde(default = "default_rate_hz")]
    pub(crate) rate_hz: f64,
    #[serde(default = "default_composition")]
    pub(crate) composition: String,
    /// Equality levels under an active set-based level compensate (SolverParams).
    #[serde(default)]
    pub(crate) compensate_under_safety: bool,
    /// λ_max of the damped inverse.
    #[serde(default = "default_damping")]
    pub(crate) damping: f64,
    /// ε: damping starts when the smallest singular value falls below it.
    #[serde(default = "default_sv_threshold")]
    pub(crate) singular_value_threshold: f64,
    #[serde(default = "default_max_in_band")]
    pub(crate) max_in_band: usize,
    /// Joint-state watchdog of the node [ms].
    #[serde(default = "default_state_timeout_ms")]
    pub(crate) state_timeout_ms: f64,
}

impl Default for RawSolver {
    fn default() -> Self {
        Self {
            rate_hz: default_rate_hz(),
            composition: default_composition(),
            compensate_under_safety: false,
            damping: default_damping(),
            singular_value_threshold: default_sv_threshold(),
            max_in_band: default_max_in_band(),
            state_timeout_ms: default_state_timeout_ms(),
        }
    }
}

pub(crate) fn default_rate_hz() -> f64 {
    100.0
}
fn default_composition() -> String {
    "nsb".into()
}
fn default_damping() -> f64 {
    0.05
}
fn default_sv_threshold() -> f64 {
    0.05
}
fn default_max_in_band() -> usize {
    3
}
fn default_state_timeout_ms() -> f64 {
    200.0
}
