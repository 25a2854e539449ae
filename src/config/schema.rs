//! Raw configuration structs, 1:1 with the YAML. `deny_unknown_fields` everywhere: a typo is an
//! error, never a silently ignored key. Units are SI; `_rad`, `_hz`, `_ms` suffixes where a number
//! would be ambiguous. See `config/README.md` for the reference.

use std::collections::BTreeMap;

use serde::Deserialize;
use serde_saphyr::Spanned;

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

/// The `collision:` section: bodies on links, and the live obstacle slots.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawCollision {
    /// Added to every body's radius [m] (default 0.01).
    pub(crate) padding: Option<f64>,
    /// Slots for live obstacles on `~/obstacles` (default 32).
    pub(crate) max_obstacles: Option<usize>,
    /// Link name → its bodies, in the link's frame.
    #[serde(default)]
    pub(crate) links: BTreeMap<String, Vec<RawShape>>,
}

/// A shape: a body of the arm (sphere, capsule) or an obstacle (also cylinder, box, plane).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawShape {
    /// An obstacle's name, for reports.
    pub(crate) name: Option<String>,
    pub(crate) shape: String,
    /// sphere, box [m].
    pub(crate) center: Option<[f64; 3]>,
    /// capsule, cylinder: the axis ends [m].
    pub(crate) from: Option<[f64; 3]>,
    pub(crate) to: Option<[f64; 3]>,
    /// sphere, capsule, cylinder [m].
    pub(crate) radius: Option<f64>,
    /// box: full sizes along its axes [m].
    pub(crate) size: Option<[f64; 3]>,
    /// box: orientation, fixed-axis roll-pitch-yaw as URDF [rad].
    pub(crate) rpy: Option<[f64; 3]>,
    /// plane: outward normal (free side), and a point of the plane [m].
    pub(crate) normal: Option<[f64; 3]>,
    pub(crate) point: Option<[f64; 3]>,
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
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRobot {
    /// URDF path, relative to the configuration file.
    pub(crate) urdf: String,
    pub(crate) base: String,
    pub(crate) tip: String,
    /// Per-joint velocity limit overrides [rad/s or m/s].
    #[serde(default)]
    pub(crate) velocity_limits: BTreeMap<String, f64>,
    /// Per-joint physical position limit overrides [lower, upper].
    #[serde(default)]
    pub(crate) position_limits: BTreeMap<String, [f64; 2]>,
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

/// Per-row gains: one number for every row, or one per row.
#[derive(Debug, Clone)]
pub(crate) enum RawGain {
    Uniform(f64),
    Rows(Vec<f64>),
}

// Hand-written rather than `#[serde(untagged)]`, whose error ("data did not match any variant")
// names neither the value nor what is allowed.
impl<'de> Deserialize<'de> for RawGain {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = RawGain;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a gain: a number [1/s], or a list of one number per task row")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<RawGain, E> {
                Ok(RawGain::Uniform(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<RawGain, E> {
                Ok(RawGain::Uniform(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<RawGain, E> {
                Ok(RawGain::Uniform(v as f64))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<RawGain, A::Error> {
                let mut rows = Vec::new();
                while let Some(v) = seq.next_element::<f64>()? {
                    rows.push(v);
                }
                Ok(RawGain::Rows(rows))
            }
        }
        d.deserialize_any(V)
    }
}

/// One joint of a `joint_limits` entry.
#[derive(Debug, Deserialize, Default, Clone)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawJointLimit {
    /// Explicit safety thresholds [σ_s,l, σ_s,u] [rad]; default: physical limits ∓ safety margin.
    pub(crate) safety: Option<[f64; 2]>,
    /// ε for this joint [rad].
    pub(crate) activation_margin_rad: Option<f64>,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawLevel {
    pub(crate) name: String,
    pub(crate) task: String,
    pub(crate) role: String,
    pub(crate) gain: Option<RawGain>,

    // joint_position
    pub(crate) joint: Option<String>,
    // joint_position / manipulability (equality, optimization)
    pub(crate) desired: Option<f64>,

    // joint_limits
    pub(crate) joints: Option<BTreeMap<String, RawJointLimit>>,
    pub(crate) safety_margin_rad: Option<f64>,
    pub(crate) activation_margin_rad: Option<f64>,
    /// Hysteresis on deactivation [σ units/s]; see `Thresholds::with_release_rate`.
    pub(crate) release_rate: Option<f64>,
    /// This entry's own λ_max and ε (its levels, not its twins).
    pub(crate) damping: Option<f64>,
    pub(crate) singular_value_threshold: Option<f64>,

    // set-based scalar tasks (manipulability, joint_position)
    pub(crate) physical_min: Option<f64>,
    pub(crate) physical_max: Option<f64>,
    pub(crate) safety_min: Option<f64>,
    pub(crate) safety_max: Option<f64>,
    pub(crate) activation_min: Option<f64>,
    pub(crate) activation_max: Option<f64>,

    // manipulability
    pub(crate) jacobian: Option<String>,
    pub(crate) gradient: Option<String>,
    pub(crate) finite_difference_step: Option<f64>,

    // distance tasks (plane, obstacle_distance, self_collision)
    /// The links whose bodies keep away (plane, obstacle_distance).
    pub(crate) links: Option<Vec<String>>,
    /// Pairs of links (self_collision).
    pub(crate) pairs: Option<Vec<[String; 2]>>,
    /// plane: outward normal and a point of the plane.
    pub(crate) normal: Option<[f64; 3]>,
    pub(crate) point: Option<[f64; 3]>,
    /// Soft-minimum length over the pairs [m].
    pub(crate) smoothing: Option<f64>,
    /// obstacle_distance: whether the live obstacles count (default true).
    pub(crate) live: Option<bool>,

    // optimization twin of a set-based entry
    #[serde(default)]
    pub(crate) twin: bool,
    pub(crate) twin_gain: Option<f64>,
    pub(crate) twin_desired: Option<f64>,
}
