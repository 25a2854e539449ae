//! YAML configuration: robot, solver parameters and the task hierarchy (order = priority).
//!
//! Two layers, as ripgrep's low-level and high-level arguments: [`schema`] mirrors the YAML with
//! serde (`deny_unknown_fields`), [`validate`] resolves names against the [`Model`] and builds the
//! domain types. This module is the only one that names the YAML crate (serde-saphyr: maintained,
//! pure Rust, panic-free on malformed input, with line/column in its errors; serde_yaml is archived
//! and serde_yml deprecated, RUSTSEC-2025-0068).
//!
//! The reference of every key is `config/README.md`.

pub mod allowed;
pub mod collision;
pub mod error;
mod fields;
pub mod params;
mod schema;
mod tasks;
pub mod tool;
pub mod validate;
pub mod waypoints;

use std::path::{Path, PathBuf};

pub use crate::numeric::SplitMix64;
pub use collision::Collision;
pub(crate) use error::yaml_error;
pub use error::{ConfigError, NotAllowed};
pub use tasks::distance::DEFAULT_SMOOTHING;
pub use tasks::sampled_max_manipulability;
pub use validate::{Timing, JACO2_HOME};

use crate::hierarchy::Hierarchy;
use crate::model::Model;
use crate::solver::{Solver, SolverParams};
use crate::Error;

/// The embedded Jaco² default hierarchy (`config/jaco2_default.yaml`).
pub const DEFAULT_CONFIG_YAML: &str = include_str!("../../config/jaco2_default.yaml");
/// The embedded Jaco² URDF (`urdf/j2s7s300.urdf`).
pub const JACO2_URDF: &str = include_str!("../../urdf/j2s7s300.urdf");

/// A validated configuration.
#[derive(Debug, Clone)]
pub struct Config {
    /// Where it came from (a path, or `<embedded jaco2_default.yaml>`).
    pub source: String,
    /// The resolved URDF path (`None` for the embedded URDF).
    pub urdf_path: Option<PathBuf>,
    /// The chain, with the configuration's limit overrides applied.
    pub model: Model,
    /// The expanded hierarchy (joint limits per joint, twins at the end).
    pub hierarchy: Hierarchy,
    /// Solver parameters.
    pub params: SolverParams,
    /// Rate and watchdog.
    pub timing: Timing,
    /// The ROS 2 node's settings.
    pub node: NodeConfig,
    /// The arm's collision bodies and the fixed obstacles.
    pub collision: Collision,
    /// The home configuration, chain order (`robot.home`; without it the Jaco² Home for a
    /// j2s7s300 chain, else the middle of each joint's limits): where `simulate`, `demo` and
    /// the loopback start when a waypoint file or the command line gives no start.
    pub home: Vec<f64>,
    /// The YAML it was validated from and the URDF chain before the overrides: a parameter
    /// change edits a copy of the YAML and validates it again, whole ([`params`]).
    pub(crate) origin: std::sync::Arc<Origin>,
}

/// What a configuration was validated from.
#[derive(Debug)]
pub(crate) struct Origin {
    pub(crate) raw: schema::RawConfig,
    pub(crate) urdf_model: Model,
    /// The URDF text received on `robot.urdf_topic`, for a configuration that takes it from
    /// there (a switch to another such file at run time uses it too).
    pub(crate) urdf_text: Option<std::sync::Arc<str>>,
}

impl NodeConfig {
    /// The fully-qualified name of `topic` as node `node` in this namespace sees it, after the
    /// remaps (matched on the name as written, then on the resolved name), as rclcpp does:
    /// `~/x` → `<ns>/<node>/x`, `x` → `<ns>/x`, `/x` stays.
    pub fn topic_for(&self, topic: &str, node: &str) -> String {
        let topic = self.remaps.get(topic).map(String::as_str).unwrap_or(topic);
        let ns = self.namespace.trim_end_matches('/');
        let full = match topic.strip_prefix("~/") {
            Some(rest) => format!("{ns}/{node}/{rest}"),
            None if topic.starts_with('/') => topic.to_string(),
            None => format!("{ns}/{topic}"),
        };
        self.remaps.get(&full).cloned().unwrap_or(full)
    }

    /// [`NodeConfig::topic_for`] this node.
    pub fn topic(&self, topic: &str) -> String {
        self.topic_for(topic, &self.name)
    }
}

/// How the node sends its joint velocity command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputAdapter {
    /// std_msgs/Float64MultiArray [rad/s] for ros2_control's JointGroupVelocityController.
    Float64MultiArray,
    /// kinova_msgs/JointVelocity [deg/s] for the kinova driver (7 joints).
    KinovaJointVelocity,
    /// sensor_msgs/JointState with the velocities [rad/s].
    JointState,
    /// trajectory_msgs/JointTrajectory for ros2_control's joint_trajectory_controller: each
    /// message the next point and one at rest a little later, so the arm stops by itself when
    /// messages stop (docs/ros-interface.md, "When setik dies").
    JointTrajectory,
}

impl OutputAdapter {
    /// Every adapter, with what it is for (the allowed values in errors).
    pub const ALL: [(OutputAdapter, &'static str); 4] = [
        (
            OutputAdapter::Float64MultiArray,
            "ros2_control forward velocity controller, rad/s",
        ),
        (OutputAdapter::KinovaJointVelocity, "kinova driver, deg/s"),
        (
            OutputAdapter::JointState,
            "sensor_msgs/JointState velocities",
        ),
        (
            OutputAdapter::JointTrajectory,
            "ros2_control joint_trajectory_controller",
        ),
    ];

    /// The adapter of a YAML name.
    ///
    /// # Errors
    /// The allowed values, naming the one given.
    pub fn from_name(name: &str) -> Result<Self, NotAllowed> {
        Self::ALL
            .iter()
            .find(|(a, _)| a.name() == name)
            .map(|(a, _)| *a)
            .ok_or_else(|| {
                let allowed: Vec<String> = Self::ALL
                    .iter()
                    .map(|(a, what)| format!("{} ({what})", a.name()))
                    .collect();
                NotAllowed {
                    given: name.to_string(),
                    allowed: allowed.join(", "),
                }
            })
    }

    /// YAML name.
    pub fn name(self) -> &'static str {
        match self {
            OutputAdapter::Float64MultiArray => "float64_multi_array",
            OutputAdapter::KinovaJointVelocity => "kinova_joint_velocity",
            OutputAdapter::JointState => "joint_state",
            OutputAdapter::JointTrajectory => "joint_trajectory",
        }
    }
    /// The topic a driver listens on for this adapter.
    pub fn default_topic(self) -> &'static str {
        match self {
            OutputAdapter::Float64MultiArray => "/forward_velocity_controller/commands",
            OutputAdapter::KinovaJointVelocity => "/j2s7s300_driver/in/joint_velocity",
            OutputAdapter::JointState => "/ik_controller/joint_velocity",
            OutputAdapter::JointTrajectory => "/joint_trajectory_controller/joint_trajectory",
        }
    }
}

/// Validated `node:` section.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeConfig {
    /// Node name (`ik_controller`; `--ros-args -r __node:=…`).
    pub name: String,
    /// Namespace (`""` for the root; `-r __ns:=…`).
    pub namespace: String,
    /// Topic remaps (`-r from:=to`), as written → target.
    pub remaps: std::collections::BTreeMap<String, String>,
    /// Joint state input topic.
    pub joint_states_topic: String,
    /// Output adapter.
    pub output: OutputAdapter,
    /// Command topic.
    pub command_topic: String,
    /// Model joint index for each command entry (chain order by default).
    pub command_joints: Vec<usize>,
    /// Zero entries appended to a Float64MultiArray command (fingers).
    pub extra_zero_entries: usize,
    /// Predict the state from the commands between measurements.
    pub predict_state: bool,
    /// Trajectory bounds of incoming waypoints.
    pub limits: crate::trajectory::Limits,
    /// When a waypoint is reached, blocked or timed out.
    pub goal: crate::trajectory::GoalOptions,
    /// Follow `/clock` (rosgraph_msgs/Clock) instead of the wall clock for the controller's time
    /// (trajectories, watchdog); the loop still ticks at `rate_hz` of wall time.
    pub use_sim_time: bool,
    /// `~/ee_pose` and `/diagnostics` rate [Hz].
    pub status_rate_hz: f64,
    /// The loopback's joint-state rate [Hz].
    pub loopback_rate_hz: f64,
    /// A live hierarchy switch blends the old and the new command over this time [s].
    pub switch_blend_s: f64,
    /// A twist or jog command older than this stops driving: the reference decelerates to rest
    /// within the acceleration limits and holds [s] (MoveIt Servo's `incoming_command_timeout`).
    pub incoming_command_timeout_s: f64,
    /// Largest change of each joint's command per second, model order [rad/s² or m/s²]; `None`:
    /// no limit (the paper's case studies). The braking envelope keeps every safety threshold
    /// within it ([`crate::controller::limits`]).
    pub max_joint_acceleration: Option<Vec<f64>>,
    /// What the optimization levels (the twins) do while nothing drives the arm.
    pub idle_null_space: IdleNullSpace,
    /// Least severe message logged (stderr and /rosout): debug, info, warn, error or fatal
    /// (`--ros-args --log-level`).
    pub log_level: String,
    /// SCHED_FIFO priority of the control and publisher threads, 1–99; 0 leaves them to the
    /// normal scheduler. As ros2_control's `thread_priority`: if the OS refuses it, the node
    /// says so and runs with normal scheduling.
    pub thread_priority: u8,
    /// CPUs all of the node's threads may run on (empty: any), as `taskset` would pin them.
    /// Keeping the control thread, the publisher thread and RustDDS's threads on one CPU spares
    /// the cross-CPU wake-ups of each cycle (docs/performance.md, "The node").
    pub cpu_affinity: Vec<usize>,
    /// Lock the node's memory (mlockall) at start, so the loop never waits on a page fault.
    pub lock_memory: bool,
    /// The directories a `hierarchy` set while the node runs may read a configuration from
    /// ([`allowed`]): the start configuration's own, then its `node.hierarchy_dirs`. Kept from
    /// the start configuration at every run-time switch.
    pub hierarchy_dirs: Vec<PathBuf>,
    /// `node.parameters: read_only`: which parameters, if any, may be set while running. Kept
    /// from the start configuration at every run-time switch.
    pub parameter_lock: ParameterLock,
    /// Bounds on what the node reads (`node.max_*`); kept from the start configuration.
    pub wire: WireLimits,
}

/// Bounds on what the node reads from the wire, each a `node.max_*` key: a message past one
/// is refused while it is decoded, naming the field, its size and the key
/// ([`crate::ros::bounded`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WireLimits {
    /// Poses of a `~/path`, points of a trajectory goal, waypoints queued (`max_path_poses`):
    /// also the controller's queue, allocated at start.
    pub path_poses: usize,
    /// Joint names and values of a joint state, a jog or a posture (`max_joint_names`).
    pub joint_names: usize,
    /// Markers of one `~/obstacles` message (`max_markers`).
    pub markers: usize,
    /// Points, colours and bytes of one marker (`max_marker_points`).
    pub marker_points: usize,
    /// Transforms of one `/tf` or `/tf_static` message (`max_tf_transforms`).
    pub tf_transforms: usize,
    /// Bytes of a name, a frame id or a resource (`max_string_bytes`).
    pub string_bytes: usize,
    /// Bytes of a URDF on `robot.urdf_topic` (`max_urdf_bytes`).
    pub urdf_bytes: usize,
    /// Frames the TF buffer holds (`max_tf_frames`).
    pub tf_frames: usize,
    /// Stamped transforms it keeps per frame (`max_tf_stamps`).
    pub tf_stamps: usize,
}

impl WireLimits {
    /// Room for real use: a planned path of 10 000 poses, a perception pipeline's few hundred
    /// boxes, a URDF of a few MB (the Jaco²'s is 40 KB); the TF buffer's are
    /// [`crate::frames::MAX_FRAMES`] and [`crate::frames::MAX_STAMPS`].
    pub const DEFAULT: Self = Self {
        path_poses: 10_000,
        joint_names: 64,
        markers: 512,
        marker_points: 4096,
        tf_transforms: 1000,
        string_bytes: 256,
        urdf_bytes: 8 << 20,
        tf_frames: crate::frames::MAX_FRAMES,
        tf_stamps: crate::frames::MAX_STAMPS,
    };
}

impl Default for WireLimits {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// `node.parameters` and `node.writable_parameters`: a deployed robot's "these do not change
/// at run time". Under `read_only` every parameter is read-only in its descriptor and a set is
/// refused, but for those listed as writable (`hierarchy` too: without it, no switch).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ParameterLock {
    /// `read_only`.
    pub read_only: bool,
    /// The exceptions.
    pub writable: Vec<String>,
}

impl ParameterLock {
    /// Whether `name` may be set while the node runs, by the lock (its own descriptor may still
    /// say read-only).
    pub fn allows(&self, name: &str) -> bool {
        !self.read_only || self.writable.iter().any(|w| w == name)
    }
}

/// What the optimization levels do while nothing drives the arm (`idle_null_space`). Driving
/// are a running path (its `hold_s` included) and a servo command within its timeout; idle are
/// no goal, a pause, a path held after `goal_blocked` or `goal_timeout`, and a servo command
/// that timed out (`servo_stopped`). The set-based safety tasks act either way.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IdleNullSpace {
    /// The optimization levels are switched off, so the arm comes to rest within the
    /// acceleration limits and stays (MoveIt Servo halts too): an arm that has arrived does
    /// not swing its elbow next to a person.
    Hold,
    /// The optimization levels go on moving the arm in the null space, what is below the
    /// safety tasks bounded to `speed` per joint [rad/s or m/s].
    Optimize {
        /// `idle_null_space_speed`.
        speed: f64,
    },
}

impl IdleNullSpace {
    /// The default null-space speed of `optimize` [rad/s]: a tenth of the Jaco²'s slowest
    /// joint limit, so a drifting elbow is slow enough to see coming.
    pub const DEFAULT_SPEED: f64 = 0.1;

    /// As in the YAML and the parameter.
    pub fn name(self) -> &'static str {
        match self {
            IdleNullSpace::Hold => "hold",
            IdleNullSpace::Optimize { .. } => "optimize",
        }
    }

    /// Parse `name` with `speed` for `optimize`.
    ///
    /// # Errors
    /// The allowed names.
    pub fn from_name(name: &str, speed: f64) -> Result<Self, NotAllowed> {
        match name {
            "hold" => Ok(IdleNullSpace::Hold),
            "optimize" => Ok(IdleNullSpace::Optimize { speed }),
            _ => Err(NotAllowed {
                given: name.to_string(),
                allowed: "hold, optimize".into(),
            }),
        }
    }

    /// The optimize speed (the default while holding, for the parameter's value).
    pub fn speed(self) -> f64 {
        match self {
            IdleNullSpace::Hold => Self::DEFAULT_SPEED,
            IdleNullSpace::Optimize { speed } => speed,
        }
    }
}

impl Config {
    /// Build the solver for this configuration.
    ///
    /// # Errors
    /// As [`Solver::new`] (cannot fail for a validated configuration in practice).
    pub fn solver(&self) -> Result<Solver, Error> {
        Ok(Solver::new(
            self.model.clone(),
            self.hierarchy.clone(),
            self.params.clone(),
        )?)
    }
}

/// Where the URDF of a configuration comes from.
enum UrdfSource<'a> {
    /// `robot.urdf`, a path relative to this directory; or, for a configuration with
    /// `robot.urdf_topic`, the text received there, if it has been.
    RelativeTo(&'a Path, Option<&'a str>),
    /// Given text (the embedded default).
    Text(&'a str),
}

/// A configuration file's text.
fn read(path: &Path) -> Result<String, Error> {
    std::fs::read_to_string(path).map_err(|e| Error::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// Load and validate a configuration file.
///
/// # Errors
/// [`Error::Io`] for an unreadable file; [`Error::Config`] with the file, the YAML path or
/// line/column, the value and what is allowed.
pub fn load_path(path: &Path) -> Result<Config, Error> {
    let text = read(path)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    load(
        &text,
        &path.display().to_string(),
        UrdfSource::RelativeTo(dir, None),
    )
}

/// [`load_path`] for a configuration that may take its URDF from `robot.urdf_topic`: `urdf` is
/// the text received there (a file's `robot.urdf` is read as by [`load_path`]).
///
/// # Errors
/// As [`load_path`].
pub fn load_path_with_urdf(path: &Path, urdf: &str) -> Result<Config, Error> {
    let text = read(path)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    load(
        &text,
        &path.display().to_string(),
        UrdfSource::RelativeTo(dir, Some(urdf)),
    )
}

/// The `robot.urdf_topic` of a configuration file, if it takes its URDF from a topic (the
/// file is parsed, not validated against a URDF).
///
/// # Errors
/// As [`load_path`], for what parsing finds.
pub fn urdf_topic(path: &Path) -> Result<Option<String>, Error> {
    Ok(raw_robot(path)?.urdf_topic)
}

/// The `robot:` section of a configuration file, parsed but not validated.
fn raw_robot(path: &Path) -> Result<schema::RawRobot, Error> {
    let text = read(path)?;
    let raw: schema::RawConfig = tasks::parse(&text, &path.display().to_string())?;
    Ok(raw.robot)
}

/// The URDF file a configuration file names (`robot.urdf`, relative to it), if it names one.
///
/// # Errors
/// As [`urdf_topic`].
pub(crate) fn urdf_file(path: &Path) -> Result<Option<PathBuf>, Error> {
    let dir = path.parent().unwrap_or(Path::new("."));
    Ok(raw_robot(path)?.urdf.map(|u| dir.join(u)))
}

/// Load a configuration from YAML text; the URDF path is relative to `dir`.
///
/// # Errors
/// As [`load_path`].
pub fn load_str(text: &str, source: &str, dir: &Path) -> Result<Config, Error> {
    load(text, source, UrdfSource::RelativeTo(dir, None))
}

/// The embedded Jaco² default: needs no file.
///
/// # Errors
/// Only if the embedded files are broken (a test guards against it).
pub fn load_default() -> Result<Config, Error> {
    load(
        DEFAULT_CONFIG_YAML,
        "<embedded jaco2_default.yaml>",
        UrdfSource::Text(JACO2_URDF),
    )
}

/// A configuration from YAML text whose URDF is given as text too (the `robot.urdf` path is then
/// only a name): how the binary loads the files it embeds.
///
/// # Errors
/// As [`load_path`].
pub fn load_with_urdf_text(text: &str, source: &str, urdf: &str) -> Result<Config, Error> {
    load(text, source, UrdfSource::Text(urdf))
}

/// Parse YAML text with a configuration schema, line/column in the error.
pub(crate) fn parse_yaml<T: for<'de> serde::Deserialize<'de>>(
    text: &str,
    source: &str,
) -> Result<T, ConfigError> {
    serde_saphyr::from_str(text).map_err(|e| yaml_error(&e, source))
}

fn load(text: &str, source: &str, urdf: UrdfSource<'_>) -> Result<Config, Error> {
    let raw: schema::RawConfig = tasks::parse(text, source)?;
    let dir = match urdf {
        UrdfSource::RelativeTo(d, _) => Some(d),
        UrdfSource::Text(_) => None,
    };
    let in_file = |e: ConfigError| Error::Config(e.in_file(source));
    let r = &raw.robot;
    let (urdf, urdf_path) = urdf_of(r, urdf).map_err(in_file)?;
    // The chain from the base to `tip` (and, for a tool link, to that link).
    let chain_to = |tip: &str| match &urdf {
        Urdf::File(p) => Model::from_urdf_file(p, &r.base, tip),
        Urdf::Text(name, t) => Model::from_urdf_str(t, name, &r.base, tip),
    };
    let urdf_model = chain_to(&r.tip).map_err(|e| in_file(model_error_path(e)))?;
    let urdf_model = tool::attach(
        urdf_model,
        r.tool.as_ref(),
        r.tool_link.as_deref(),
        chain_to,
    )
    .map_err(in_file)?;
    let urdf_text = match urdf {
        Urdf::Text(_, t) if raw.robot.urdf_topic.is_some() => Some(std::sync::Arc::from(t)),
        _ => None,
    };
    let mut cfg = from_raw(raw, (urdf_model, urdf_text), source, urdf_path).map_err(in_file)?;
    // The start configuration's directory and its URDF's; for the embedded default the
    // package's config/ and urdf/ ([`allowed`]).
    let (own, listed_from) = match dir {
        Some(d) => {
            let urdf_dir = cfg.urdf_path.as_ref().and_then(|p| p.parent());
            let own = std::iter::once(d)
                .chain(urdf_dir)
                .map(Path::to_path_buf)
                .collect();
            (own, d.to_path_buf())
        }
        None => (allowed::default_dirs(), PathBuf::from(".")),
    };
    let listed = std::mem::take(&mut cfg.node.hierarchy_dirs);
    cfg.node.hierarchy_dirs = own
        .into_iter()
        .chain(listed.into_iter().map(|d| listed_from.join(d)))
        .collect();
    Ok(cfg)
}

/// A configuration's URDF, resolved: a file, or text with the name its errors give it.
enum Urdf<'a> {
    File(PathBuf),
    Text(&'a str, &'a str),
}

/// Where `robot` says the URDF is, given what `source` has: exactly one of `urdf` and
/// `urdf_topic`; a topic's text only once it has been received. The resolved file path too.
fn urdf_of<'a>(
    r: &'a schema::RawRobot,
    source: UrdfSource<'a>,
) -> Result<(Urdf<'a>, Option<PathBuf>), ConfigError> {
    match (source, &r.urdf, &r.urdf_topic) {
        (_, Some(_), Some(_)) => Err(ConfigError::at(
            "robot",
            "both urdf and urdf_topic are given: give one (urdf: a file; urdf_topic: the topic that publishes it)",
        )),
        (_, None, None) => Err(ConfigError::at(
            "robot",
            "no URDF: give urdf (a file, relative to this one) or urdf_topic (e.g. /robot_description)",
        )),
        (UrdfSource::RelativeTo(_, None), None, Some(topic)) => Err(ConfigError::at(
            "robot.urdf_topic",
            format!("this configuration takes its URDF from the topic {topic:?}: `setik run` waits for it there; the other commands need robot.urdf (a file)"),
        )),
        (UrdfSource::RelativeTo(_, Some(text)), None, Some(topic)) => {
            Ok((Urdf::Text(topic, text), None))
        }
        (UrdfSource::RelativeTo(dir, _), Some(f), None) => {
            let p = dir.join(f);
            Ok((Urdf::File(p.clone()), Some(p)))
        }
        (UrdfSource::Text(t), Some(name), None) | (UrdfSource::Text(t), None, Some(name)) => {
            Ok((Urdf::Text(name, t), None))
        }
    }
}

/// Validate parsed YAML against its URDF chain: everything after parsing.
pub(crate) fn from_raw(
    raw: schema::RawConfig,
    (urdf_model, urdf_text): (Model, Option<std::sync::Arc<str>>),
    source: &str,
    urdf_path: Option<PathBuf>,
) -> Result<Config, ConfigError> {
    let mut model = urdf_model.clone();
    let r = &raw.robot;
    validate::apply_robot_overrides(&mut model, &r.velocity_limits, &r.position_limits)?;
    let (params, timing) = validate::solver_params(&model, &raw.solver)?;
    let mut links = raw.collision.clone();
    tool::merge_collision(r.tool.as_ref(), &mut links.links)?;
    let collision = collision::collision(&links, &raw.obstacles, &model)?;
    let hierarchy = validate::hierarchy(&raw, &model, &collision, timing.rate_hz)?;
    let node = validate::node(&raw.node, &model)?;
    let home = validate::home(&model, r.home.as_deref())?;
    Ok(Config {
        home,
        node,
        collision,
        source: source.to_string(),
        urdf_path,
        model,
        hierarchy,
        params,
        timing,
        origin: std::sync::Arc::new(Origin {
            raw,
            urdf_model,
            urdf_text,
        }),
    })
}

/// A model error, placed at the YAML key that caused it.
fn model_error_path(e: crate::ModelError) -> ConfigError {
    use crate::ModelError as M;
    let path = match &e {
        M::UnknownLink { role, .. } => format!("robot.{role}"),
        M::NoChain { .. } => "robot.tip".to_string(),
        _ => "robot.urdf".to_string(),
    };
    ConfigError::at(path, e.to_string())
}

impl Config {
    /// The resolved configuration as text: robot, joints, solver, and every level with its role,
    /// rows, gains, thresholds, desired values and twins (what `setik check` prints).
    pub fn describe(&self) -> String {
        use crate::hierarchy::Role;
        use crate::task::Target;
        use std::fmt::Write;
        let m = &self.model;
        let mut s = String::new();
        let _ = writeln!(s, "config: {}", self.source);
        let urdf = match (&self.urdf_path, &self.origin.raw.robot.urdf_topic) {
            (Some(p), _) => p.display().to_string(),
            (None, Some(topic)) => format!("URDF from {topic}"),
            (None, None) => "<embedded j2s7s300.urdf>".to_string(),
        };
        let _ = match &m.tool {
            None => writeln!(
                s,
                "robot: {urdf}, chain {} -> {}, {} joints",
                m.base,
                m.tip,
                m.dof()
            ),
            Some(t) => {
                let o = t.link_from_tool.translation.vector;
                let (r, p, y) = t.link_from_tool.rotation.euler_angles();
                writeln!(
                    s,
                    "robot: {urdf}, chain {} -> {}, {} joints; tool {:?} on {} at xyz [{:.4}, {:.4}, {:.4}] rpy [{r:.4}, {p:.4}, {y:.4}] (the operational point)",
                    m.base,
                    t.link,
                    m.dof(),
                    t.name,
                    t.link,
                    o.x,
                    o.y,
                    o.z
                )
            }
        };
        for (j, joint) in m.joints.iter().enumerate() {
            let _ = writeln!(
                s,
                "  joint {j} {:<28} {:<10} position [{:.4}, {:.4}]  velocity limit {:.4}",
                joint.name,
                format!("{:?}", joint.kind).to_lowercase(),
                joint.lower,
                joint.upper,
                self.params.velocity_limits[j]
            );
        }
        let p = &self.params;
        let _ = writeln!(
            s,
            "solver: rate {} Hz, composition {}{}, damping λ_max {} below σ_min {}, max_in_band {} (≤ {} modes), state timeout {} ms",
            self.timing.rate_hz,
            p.composition.name(),
            if p.compensate_under_safety && p.composition == crate::solver::Composition::Nsb {
                " (compensating under active safety tasks)"
            } else {
                ""
            },
            p.damping.max,
            p.damping.threshold,
            p.max_in_band,
            1u32 << p.max_in_band,
            self.timing.state_timeout_ms
        );
        let nd = &self.node;
        let _ = writeln!(
            s,
            "node: joint states from {}, commands on {} ({}, {} joints{}), state prediction {}, waypoint speed ≤ {} m/s and {} rad/s",
            nd.joint_states_topic,
            nd.command_topic,
            nd.output.name(),
            nd.command_joints.len(),
            if nd.extra_zero_entries > 0 { format!(" + {} zero entries", nd.extra_zero_entries) } else { String::new() },
            if nd.predict_state { "on" } else { "off" },
            nd.limits.linear_speed,
            nd.limits.angular_speed
        );
        let _ = writeln!(
            s,
            "hierarchy ({} levels, highest priority first):",
            self.hierarchy.levels.len()
        );
        for (k, l) in self.hierarchy.levels.iter().enumerate() {
            let dim = l.task().dim();
            let gains: Vec<String> = l.gain()[..dim].iter().map(|g| format!("{g}")).collect();
            let _ = write!(
                s,
                "  [{k}] {:<36} {:<12} {:<40} rows {dim}  gain [{}]",
                l.name(),
                l.role().name(),
                l.task().describe(m),
                gains.join(", ")
            );
            match &l.role() {
                Role::SetBased(t) => {
                    let _ = write!(s, "  {t}");
                }
                Role::Optimization { twin_of } => {
                    if let Some(src) = twin_of {
                        let _ = write!(
                            s,
                            "  twin of [{src}] {}",
                            self.hierarchy.levels[*src].name()
                        );
                    }
                }
                Role::Equality => {}
            }
            match l.target() {
                Some(Target::Scalar(v)) => {
                    let _ = write!(s, "  desired {v:.6}");
                }
                Some(Target::Joints(v)) => {
                    let d: Vec<String> = v[..dim].iter().map(|x| format!("{x:.4}")).collect();
                    let _ = write!(s, "  desired [{}]", d.join(", "));
                }
                None if !matches!(l.role(), Role::SetBased(_)) => {
                    let _ = write!(s, "  desired: current value at start");
                }
                _ => {}
            }
            s.push('\n');
        }
        s
    }
}
