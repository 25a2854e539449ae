//! The node's parameters, as `ros2 param` and `--ros-args -p` see them. Pure: no ROS.
//!
//! Every parameter is a view of the configuration: its value is read from the validated
//! [`Config`], and setting it edits a copy of the YAML the configuration came from and validates
//! that copy whole, with the same checks and messages as loading a file. So a parameter can never
//! produce a hierarchy a file could not, and a refused change leaves nothing half-applied.
//!
//! A global parameter is named once, in [`GLOBALS`]: its descriptor, how it is read and where
//! it is written. A task entry's are generic over the kinds: the gain, the damping and the
//! thresholds every set-based kind has, written through the kind's own raw entry
//! ([`super::tasks::Entry::number`]).
//!
//! - Solver and node: `rate_hz`, `composition`, `compensate_under_safety`, `damping`,
//!   `singular_value_threshold`,
//!   `max_in_band`, `state_timeout_ms`, `switch_blend_s`, `incoming_command_timeout`,
//!   `max_joint_acceleration` (one per joint; empty for none), the waypoint speed and acceleration
//!   bounds `max_linear_speed`, …, and `velocity_limits.<joint>` (at most the URDF's limit).
//! - `hierarchy`: a configuration file whose `solver:` and `hierarchy:` replace the running ones.
//!   While running, its chain must be the running one (same base, tip and joints).
//! - Per task entry `tasks.<entry>.<field>`: `gain`, `damping`, `singular_value_threshold`, and
//!   as the task has them `desired`, the thresholds (`physical_min`, `safety_min`,
//!   `activation_min`, and `_max`), `safety_margin_rad`, `activation_margin_rad`,
//!   `release_rate`, `twin_gain`, `twin_desired`.
//! - Read-only while running: `use_sim_time`, `thread_priority`, `lock_memory` and the topics
//!   (they act at start). `cpu_affinity` is the YAML's only: a parameter of it would need the
//!   integer-array type, which no other parameter has.
//!
//! Integers are accepted for floating-point parameters (`ros2 param set /ik_controller rate_hz
//! 200` sends an integer; rclcpp would refuse it for a double, which surprises everyone).

use std::fmt;
use std::path::PathBuf;

use super::fields::RawGain;
use super::schema::RawConfig;
use super::tasks::RawLevel;
use super::{from_raw, Config};
use crate::hierarchy::{Level, Role};
use crate::task::Target;

/// A parameter value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// `bool`
    Bool(bool),
    /// `integer` (i64)
    Integer(i64),
    /// `double`
    Double(f64),
    /// `string`
    String(String),
    /// `double[]`
    DoubleArray(Vec<f64>),
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Bool(b) => write!(f, "{b}"),
            Self::Integer(i) => write!(f, "{i}"),
            Self::Double(d) => write!(f, "{d}"),
            Self::String(s) => write!(f, "{s:?}"),
            Self::DoubleArray(v) => write!(f, "{v:?}"),
        }
    }
}

impl Value {
    /// Parse as the ROS 2 command line does (YAML scalars, and `[a, b]` number lists).
    pub fn parse(s: &str) -> Self {
        let t = s.trim();
        match t {
            "true" | "True" => return Self::Bool(true),
            "false" | "False" => return Self::Bool(false),
            _ => {}
        }
        if let Ok(i) = t.parse::<i64>() {
            return Self::Integer(i);
        }
        if let Ok(f) = t.parse::<f64>() {
            return Self::Double(f);
        }
        if let Some(inner) = t.strip_prefix('[').and_then(|r| r.strip_suffix(']')) {
            let parsed: Option<Vec<f64>> = inner
                .split(',')
                .filter(|p| !p.trim().is_empty())
                .map(|p| p.trim().parse::<f64>().ok())
                .collect();
            if let Some(v) = parsed {
                return Self::DoubleArray(v);
            }
        }
        Self::String(t.trim_matches(|c| c == '"' || c == '\'').to_string())
    }

    /// Its kind.
    pub fn kind(&self) -> Kind {
        match self {
            Self::Bool(_) => Kind::Bool,
            Self::Integer(_) => Kind::Integer,
            Self::Double(_) => Kind::Double,
            Self::String(_) => Kind::String,
            Self::DoubleArray(_) => Kind::DoubleArray,
        }
    }

    /// As a number (integer or double).
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Self::Integer(i) => Some(*i as f64),
            Self::Double(d) => Some(*d),
            _ => None,
        }
    }
}

/// A parameter's type (rcl_interfaces/ParameterType numbering in [`Kind::ros_type`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// bool
    Bool,
    /// integer
    Integer,
    /// double
    Double,
    /// string
    String,
    /// double[]
    DoubleArray,
}

impl Kind {
    /// rcl_interfaces/msg/ParameterType.
    pub fn ros_type(self) -> u8 {
        match self {
            Kind::Bool => 1,
            Kind::Integer => 2,
            Kind::Double => 3,
            Kind::String => 4,
            Kind::DoubleArray => 8,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Kind::Bool => "bool",
            Kind::Integer => "integer",
            Kind::Double => "double",
            Kind::String => "string",
            Kind::DoubleArray => "double array",
        }
    }

    /// "of type …", as a refusal says what a value must be.
    fn of_type(self) -> &'static str {
        match self {
            Kind::Bool => "of type bool",
            Kind::Integer => "of type integer",
            Kind::Double => "of type double",
            Kind::String => "of type string",
            Kind::DoubleArray => "of type double array",
        }
    }
}

/// An inclusive range (rcl_interfaces FloatingPointRange / IntegerRange, step 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Range {
    /// For doubles (and each entry of a double array).
    Double(f64, f64),
    /// For integers.
    Integer(i64, i64),
}

/// What `ros2 param describe` shows.
#[derive(Debug, Clone, PartialEq)]
pub struct Descriptor {
    /// Full name.
    pub name: String,
    /// Type.
    pub kind: Kind,
    /// What it is, with its unit.
    pub description: String,
    /// Constraints beyond the range, in words.
    pub constraints: String,
    /// Allowed values.
    pub range: Option<Range>,
    /// Cannot change while the node runs.
    pub read_only: bool,
}

/// A refused parameter: its name, the value and why.
#[derive(Debug, thiserror::Error)]
#[error("parameter {name} = {value}: {reason}")]
pub struct ParamError {
    /// The parameter.
    pub name: String,
    /// The value asked for.
    pub value: String,
    /// What is wrong and what is allowed.
    pub reason: Refusal,
}

/// Why a parameter change is refused: what is wrong and what is allowed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Refusal {
    /// No parameter of that name.
    #[error("unknown parameter; the parameters are: {}, velocity_limits.<joint>, tasks.<entry>.<field>", .known.join(", "))]
    Unknown {
        /// The global parameters.
        known: Vec<String>,
    },
    /// `tasks.<entry>.…` for an entry the hierarchy does not have.
    #[error("no task entry {entry:?}; the entries are: {}", .entries.join(", "))]
    UnknownEntry {
        /// The entry named.
        entry: String,
        /// The hierarchy's entries.
        entries: Vec<String>,
    },
    /// `tasks.<entry>.<field>` for a field the entry does not have.
    #[error("task entry {entry:?} has the fields: {}", .fields.join(", "))]
    UnknownField {
        /// The entry.
        entry: String,
        /// Its fields.
        fields: Vec<String>,
    },
    /// A field the entry's kind does not have.
    #[error("{field:?} is not a field of task entry {entry:?}")]
    NotAField {
        /// The entry.
        entry: String,
        /// The field named.
        field: String,
    },
    /// A file outside the directories a run-time switch may read.
    #[error(transparent)]
    Outside(#[from] super::allowed::Outside),
    /// A read-only parameter set while the node runs.
    #[error("is read-only while the node runs: set it at start (--ros-args -p)")]
    ReadOnly,
    /// Any parameter set while the node runs under `node.parameters: read_only`.
    #[error("cannot be set because it is read-only (node.parameters: read_only; node.writable_parameters lists the exceptions)")]
    Locked,
    /// A parameter the configuration file's `node:` section fixes.
    #[error("is fixed by the configuration file's node: section")]
    FixedByFile,
    /// A value of the wrong type.
    #[error("must be {want}, not {got}")]
    Type {
        /// What it must be ("of type double", "a string", ...).
        want: &'static str,
        /// The type given.
        got: &'static str,
    },
    /// A NaN or infinite number.
    #[error("{0} is not a finite number")]
    NonFinite(f64),
    /// A number out of the parameter's range.
    #[error("must be in [{0}, {1}]")]
    Range(f64, f64),
    /// An integer out of the parameter's range.
    #[error("must be an integer in [{0}, {1}]")]
    IntegerRange(i64, i64),
    /// A name none of the allowed ones.
    #[error(transparent)]
    NotAllowed(#[from] super::NotAllowed),
    /// The Kinova adapter for a chain of another number of joints.
    #[error("kinova_joint_velocity carries exactly 7 joints; the configuration commands {0}")]
    KinovaJoints(usize),
    /// Another chain while the node runs.
    #[error("its chain {next} is not the running one {running}: the robot cannot change while the node runs")]
    ChainChanged {
        /// The new file's chain, `base -> tip (joints)`.
        next: String,
        /// The running chain.
        running: String,
    },
    /// The changed configuration (or the file switched to) does not validate.
    #[error(transparent)]
    Config(Box<crate::Error>),
}

/// When a change is made: read-only parameters and a different robot are allowed only at start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// `--ros-args` before the node starts.
    Start,
    /// `set_parameters` on the running node.
    Running,
}

/// One parameter: its descriptor and current value.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    /// Descriptor.
    pub descriptor: Descriptor,
    /// Current value.
    pub value: Value,
}

fn param(
    name: impl Into<String>,
    value: Value,
    description: impl Into<String>,
    range: Option<Range>,
) -> Parameter {
    Parameter {
        descriptor: Descriptor {
            name: name.into(),
            kind: value.kind(),
            description: description.into(),
            constraints: String::new(),
            range,
            read_only: false,
        },
        value,
    }
}

fn with_constraints(mut p: Parameter, c: &str) -> Parameter {
    p.descriptor.constraints = c.to_string();
    p
}

/// The levels an entry expanded to (its twins excluded), and its twin levels.
fn entry_levels<'a>(cfg: &'a Config, entry: &str) -> (Vec<&'a Level>, Vec<&'a Level>) {
    let prefix = format!("{entry}/");
    let mut own = Vec::new();
    let mut twins = Vec::new();
    for l in &cfg.hierarchy.levels {
        if l.name() == entry || l.name().starts_with(&prefix) {
            if matches!(l.role(), Role::Optimization { twin_of: Some(_) }) {
                twins.push(l);
            } else {
                own.push(l);
            }
        }
    }
    (own, twins)
}

/// One parameter of the solver or the node (not of a task entry): its descriptor, how its value
/// is read from a validated [`Config`], and how a checked value is written into the YAML copy
/// (or the node settings that have no YAML key). The one place a global parameter is named.
struct Global {
    name: &'static str,
    description: &'static str,
    range: Option<Range>,
    /// Allowed values beyond the range, as `ros2 param describe` shows them.
    constraints: &'static str,
    /// Acts at start only (threads, memory, topics, the clock).
    read_only: bool,
    get: fn(&Config) -> Value,
    set: Setter,
}

/// Writes a checked value into the YAML copy, or into the node settings that have no YAML key.
type Setter = fn(&mut RawConfig, &mut super::NodeConfig, &Value) -> Result<(), Refusal>;

/// A checked number (integers were made doubles by [`coerce`]).
fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// A checked string.
fn text(v: &Value) -> Result<String, Refusal> {
    match v {
        Value::String(s) => Ok(s.clone()),
        other => Err(Refusal::Type {
            want: "a string",
            got: other.kind().name(),
        }),
    }
}

/// A checked bool.
fn flag(v: &Value) -> Result<bool, Refusal> {
    match v {
        Value::Bool(b) => Ok(*b),
        other => Err(Refusal::Type {
            want: "a bool",
            got: other.kind().name(),
        }),
    }
}

/// Fixed by the configuration file: refused while running (read-only), and at start too.
fn fixed_by_file(_: &mut RawConfig, _: &mut super::NodeConfig, _: &Value) -> Result<(), Refusal> {
    Err(Refusal::FixedByFile)
}

const fn global(
    name: &'static str,
    description: &'static str,
    range: Option<Range>,
    get: fn(&Config) -> Value,
    set: Setter,
) -> Global {
    Global {
        name,
        description,
        range,
        constraints: "",
        read_only: false,
        get,
        set,
    }
}

impl Global {
    const fn constrained(mut self, constraints: &'static str) -> Self {
        self.constraints = constraints;
        self
    }

    const fn read_only(mut self) -> Self {
        self.read_only = true;
        self
    }

    fn parameter(&self, cfg: &Config) -> Parameter {
        let mut p = param(self.name, (self.get)(cfg), self.description, self.range);
        p.descriptor.constraints = self.constraints.to_string();
        p.descriptor.read_only = self.read_only;
        p
    }
}

/// The solver's and the node's parameters, in the order `list_parameters` gives them.
const GLOBALS: &[Global] = &[
    global(
        "rate_hz",
        "control loop rate [Hz]; the Jaco² driver needs 100",
        Some(Range::Double(1.0, 10_000.0)),
        |c| Value::Double(c.timing.rate_hz),
        |r, _, v| {
            r.solver.rate_hz = num(v);
            Ok(())
        },
    )
    .constrained("at least the largest gain"),
    global(
        "composition",
        "how levels are composed: nsb (the paper's eq. 8) or recursive",
        None,
        |c| Value::String(c.params.composition.name().into()),
        |r, _, v| {
            r.solver.composition = text(v)?;
            Ok(())
        },
    )
    .constrained("one of: nsb, recursive"),
    global(
        "compensate_under_safety",
        "an equality task under an active safety task compensates what it does along it (NSB); false: the paper's eq. 8",
        None,
        |c| Value::Bool(c.params.compensate_under_safety),
        |r, _, v| {
            r.solver.compensate_under_safety = flag(v)?;
            Ok(())
        },
    ),
    global(
        "damping",
        "λ_max of the damped inverse",
        Some(Range::Double(0.0, 1.0)),
        |c| Value::Double(c.params.damping.max),
        |r, _, v| {
            r.solver.damping = num(v);
            Ok(())
        },
    ),
    global(
        "singular_value_threshold",
        "ε: damping starts when the smallest singular value falls below it",
        Some(Range::Double(0.0, 1.0)),
        |c| Value::Double(c.params.damping.threshold),
        |r, _, v| {
            r.solver.singular_value_threshold = num(v);
            Ok(())
        },
    ),
    global(
        "max_in_band",
        "set-based tasks in their activation band searched per step (2^k modes)",
        Some(Range::Integer(0, 8)),
        |c| Value::Integer(c.params.max_in_band as i64),
        |r, _, v| {
            r.solver.max_in_band = num(v) as usize;
            Ok(())
        },
    ),
    global(
        "state_timeout_ms",
        "joint-state watchdog [ms]: older states give zero commands",
        Some(Range::Double(1.0, 60_000.0)),
        |c| Value::Double(c.timing.state_timeout_ms),
        |r, _, v| {
            r.solver.state_timeout_ms = num(v);
            Ok(())
        },
    ),
    global(
        "switch_blend_s",
        "a live hierarchy change blends the old and new commands over this time [s]",
        Some(Range::Double(0.0, 10.0)),
        |c| Value::Double(c.node.switch_blend_s),
        |r, _, v| {
            r.node.switch_blend_s = Some(num(v));
            Ok(())
        },
    ),
    global(
        "incoming_command_timeout",
        "a twist or joint jog older than this stops driving: the reference decelerates to rest and holds [s]",
        Some(Range::Double(0.001, 60.0)),
        |c| Value::Double(c.node.incoming_command_timeout_s),
        |r, _, v| {
            r.node.incoming_command_timeout = Some(num(v));
            Ok(())
        },
    ),
    global(
        "idle_null_space",
        "what the twins do while nothing drives: hold (come to rest and stay) or optimize (move in the null space at up to idle_null_space_speed)",
        None,
        |c| Value::String(c.node.idle_null_space.name().into()),
        |r, _, v| {
            r.node.idle_null_space = Some(text(v)?);
            Ok(())
        },
    )
    .constrained("one of: hold, optimize"),
    global(
        "idle_null_space_speed",
        "with idle_null_space optimize: the largest joint speed of an idle arm's null-space motion [rad/s]",
        Some(Range::Double(1e-3, 10.0)),
        |c| Value::Double(c.node.idle_null_space.speed()),
        |r, _, v| {
            r.node.idle_null_space_speed = Some(num(v));
            Ok(())
        },
    ),
    global(
        "max_joint_acceleration",
        "largest change of each joint's command per second, chain order [rad/s²]; empty: no limit",
        Some(Range::Double(1e-3, 1e4)),
        |c| Value::DoubleArray(c.node.max_joint_acceleration.clone().unwrap_or_default()),
        |r, _, v| match v {
            Value::DoubleArray(a) => {
                r.node.max_joint_acceleration = (!a.is_empty()).then(|| a.clone());
                Ok(())
            }
            other => Err(Refusal::Type {
                want: "a double array",
                got: other.kind().name(),
            }),
        },
    ),
    global(
        "goal_position_tolerance",
        "a waypoint is reached when the tip is this close to it [m]",
        Some(Range::Double(0.0, 1.0)),
        |c| Value::Double(c.node.goal.position_tolerance),
        |r, _, v| {
            r.node.goal_position_tolerance = Some(num(v));
            Ok(())
        },
    ),
    global(
        "goal_orientation_tolerance",
        "... and this close to its orientation, if it gave one [rad]",
        Some(Range::Double(0.0, 3.2)),
        |c| Value::Double(c.node.goal.orientation_tolerance),
        |r, _, v| {
            r.node.goal_orientation_tolerance = Some(num(v));
            Ok(())
        },
    ),
    global(
        "goal_stall_s",
        "goal_blocked: a set-based task active and no progress over this time [s]",
        Some(Range::Double(0.0, 600.0)),
        |c| Value::Double(c.node.goal.stall_s),
        |r, _, v| {
            r.node.goal_stall_s = Some(num(v));
            Ok(())
        },
    ),
    global(
        "goal_time_tolerance",
        "goal_timeout: the tip not there this long after the reference arrived [s]",
        Some(Range::Double(0.0, 3600.0)),
        |c| Value::Double(c.node.goal.time_tolerance),
        |r, _, v| {
            r.node.goal_time_tolerance = Some(num(v));
            Ok(())
        },
    ),
    global(
        "on_goal_failure",
        "after goal_blocked or goal_timeout: hold (keep the pose and the queue), skip (next waypoint), clear (drop the queue)",
        None,
        |c| Value::String(c.node.goal.on_failure.name().into()),
        |r, _, v| {
            r.node.on_goal_failure = Some(text(v)?);
            Ok(())
        },
    )
    .constrained("one of: hold, skip, clear"),
    global(
        "max_linear_speed",
        "waypoint trajectories: largest tip speed [m/s]",
        Some(Range::Double(0.0, 10.0)),
        |c| Value::Double(c.node.limits.linear_speed),
        |r, _, v| {
            r.node.max_linear_speed = Some(num(v));
            Ok(())
        },
    ),
    global(
        "max_angular_speed",
        "waypoint trajectories: largest tip angular speed [rad/s]",
        Some(Range::Double(0.0, 10.0)),
        |c| Value::Double(c.node.limits.angular_speed),
        |r, _, v| {
            r.node.max_angular_speed = Some(num(v));
            Ok(())
        },
    ),
    global(
        "max_linear_acceleration",
        "waypoint trajectories: largest tip acceleration [m/s²]",
        Some(Range::Double(0.0, 100.0)),
        |c| Value::Double(c.node.limits.linear_acceleration),
        |r, _, v| {
            r.node.max_linear_acceleration = Some(num(v));
            Ok(())
        },
    ),
    global(
        "max_angular_acceleration",
        "waypoint trajectories: largest tip angular acceleration [rad/s²]",
        Some(Range::Double(0.0, 100.0)),
        |c| Value::Double(c.node.limits.angular_acceleration),
        |r, _, v| {
            r.node.max_angular_acceleration = Some(num(v));
            Ok(())
        },
    ),
    // Applied first, by `with_parameters` itself: the other changes go on top of the new file.
    global(
        "hierarchy",
        "the configuration file in use; setting it switches to that file's solver: and hierarchy:",
        None,
        |c| Value::String(c.source.clone()),
        |_, _, _| Ok(()),
    )
    .constrained("a readable configuration file for the same chain (base, tip and joints)"),
    global(
        "home",
        "robot.home: the configuration simulate, demo and the loopback start from, chain order [rad or m]",
        None,
        |c| Value::DoubleArray(c.home.clone()),
        fixed_by_file,
    )
    .read_only(),
    global(
        "use_sim_time",
        "follow /clock (rosgraph_msgs/Clock) instead of the wall clock",
        None,
        |c| Value::Bool(c.node.use_sim_time),
        |_, n, v| {
            n.use_sim_time = flag(v)?;
            Ok(())
        },
    )
    .read_only(),
    global(
        "thread_priority",
        "SCHED_FIFO priority of the control and publisher threads; 0: normal scheduling",
        Some(Range::Integer(0, 99)),
        |c| Value::Integer(c.node.thread_priority.into()),
        |r, _, v| {
            r.node.thread_priority = Some(num(v) as i64);
            Ok(())
        },
    )
    .read_only(),
    global(
        "lock_memory",
        "lock the node's memory (mlockall) at start",
        None,
        |c| Value::Bool(c.node.lock_memory),
        |r, _, v| {
            r.node.lock_memory = Some(flag(v)?);
            Ok(())
        },
    )
    .read_only(),
    global(
        "joint_states_topic",
        "where joint states are read",
        None,
        |c| Value::String(c.node.topic(&c.node.joint_states_topic)),
        fixed_by_file,
    )
    .read_only(),
    global(
        "command_topic",
        "where commands are published",
        None,
        |c| Value::String(c.node.topic(&c.node.command_topic)),
        fixed_by_file,
    )
    .read_only(),
    global(
        "output",
        "the command's message type",
        None,
        |c| Value::String(c.node.output.name().into()),
        set_output,
    )
    .read_only(),
];

/// `output` at start (read-only while running): the adapter, and its own topic unless the
/// file chose another.
fn set_output(_: &mut RawConfig, node: &mut super::NodeConfig, v: &Value) -> Result<(), Refusal> {
    let next = super::OutputAdapter::from_name(&text(v)?)?;
    if next == super::OutputAdapter::KinovaJointVelocity && node.command_joints.len() != 7 {
        return Err(Refusal::KinovaJoints(node.command_joints.len()));
    }
    if node.command_topic == node.output.default_topic() {
        node.command_topic = next.default_topic().into();
    }
    node.output = next;
    Ok(())
}

impl Config {
    /// Every parameter with its descriptor and current value, in a stable order.
    pub fn parameters(&self) -> Vec<Parameter> {
        let mut out: Vec<Parameter> = GLOBALS.iter().map(|g| g.parameter(self)).collect();
        for (j, joint) in self.model.joints.iter().enumerate() {
            let urdf = self.origin.urdf_model.joints[j].velocity_limit;
            out.push(param(
                format!("velocity_limits.{}", joint.name),
                Value::Double(self.params.velocity_limits[j]),
                format!("joint {} velocity limit [rad/s or m/s]", joint.name),
                urdf.is_finite().then_some(Range::Double(0.0, urdf)),
            ));
        }
        for spanned in &self.origin.raw.hierarchy {
            self.task_parameters(&spanned.value, &mut out);
        }
        let lock = &self.node.parameter_lock;
        for p in out.iter_mut().filter(|p| !lock.allows(&p.descriptor.name)) {
            p.descriptor.read_only = true;
        }
        out
    }

    fn task_parameters(&self, raw: &RawLevel, out: &mut Vec<Parameter>) {
        let name = raw.name();
        let (own, twins) = entry_levels(self, name);
        let Some(first) = own.first() else { return };
        let p = |field: &str| format!("tasks.{name}.{field}");
        let gain_range = Some(Range::Double(0.0, self.timing.rate_hz));
        // One number per row for a multi-row task (a single number is accepted when setting).
        let gain = if first.task().dim() > 1 {
            Value::DoubleArray(first.gain()[..first.task().dim()].to_vec())
        } else {
            Value::Double(first.gain()[0])
        };
        out.push(with_constraints(
            param(
                p("gain"),
                gain,
                format!("{}: CLIK gain K [1/s] (one number, or one per row)", name),
                gain_range,
            ),
            AT_MOST_RATE,
        ));
        let d = first.damping().unwrap_or(self.params.damping);
        out.push(param(
            p("damping"),
            Value::Double(d.max),
            format!("{}: λ_max of this entry's levels", name),
            Some(Range::Double(0.0, 1.0)),
        ));
        out.push(param(
            p("singular_value_threshold"),
            Value::Double(d.threshold),
            format!("{}: ε of this entry's levels", name),
            Some(Range::Double(0.0, 1.0)),
        ));
        if let Some(Target::Scalar(v)) = first.target() {
            if !matches!(first.role(), Role::SetBased(_)) {
                out.push(param(
                    p("desired"),
                    Value::Double(v),
                    format!("{}: desired value σ_d", name),
                    None,
                ));
            }
        }
        let set_based = |field: &str, v: f64, what: &str| {
            with_constraints(
                param(p(field), Value::Double(v), format!("{}: {what}", name), None),
                "physical_min ≤ safety_min < activation_min, activation_max < safety_max ≤ physical_max",
            )
        };
        if let Some((safety_margin, activation_margin)) = raw.joint_margins() {
            out.push(param(
                p("safety_margin_rad"),
                Value::Double(safety_margin),
                format!(
                    "{}: safety thresholds inside the physical limits [rad]",
                    name
                ),
                Some(Range::Double(0.0, 1.0)),
            ));
            out.push(param(
                p("activation_margin_rad"),
                Value::Double(activation_margin),
                format!(
                    "{}: activation thresholds inside the safety thresholds [rad]",
                    name
                ),
                Some(Range::Double(0.0, 1.0)),
            ));
        } else if let Role::SetBased(t) = &first.role() {
            out.push(set_based(
                "physical_min",
                t.physical_min(),
                "physical lower limit",
            ));
            out.push(set_based(
                "physical_max",
                t.physical_max(),
                "physical upper limit",
            ));
            if let Some(s) = t.lower() {
                out.push(set_based("safety_min", s.safety, "lower safety threshold"));
                out.push(set_based(
                    "activation_min",
                    s.activation,
                    "lower activation threshold",
                ));
            }
            if let Some(s) = t.upper() {
                out.push(set_based("safety_max", s.safety, "upper safety threshold"));
                out.push(set_based(
                    "activation_max",
                    s.activation,
                    "upper activation threshold",
                ));
            }
        }
        if let Role::SetBased(t) = &first.role() {
            out.push(param(
                p("release_rate"),
                Value::Double(t.release_rate()),
                format!(
                    "{}: release hysteresis [σ units/s]; 0 = the paper's rule",
                    name
                ),
                Some(Range::Double(0.0, 100.0)),
            ));
        }
        if let Some(tw) = twins.first() {
            out.push(with_constraints(
                param(
                    p("twin_gain"),
                    Value::Double(tw.gain()[0]),
                    format!("{}: gain of its optimization twin [1/s]", name),
                    gain_range,
                ),
                AT_MOST_RATE,
            ));
            if let Some(Target::Scalar(v)) = tw.target() {
                out.push(param(
                    p("twin_desired"),
                    Value::Double(v),
                    format!("{}: desired value of its optimization twin", name),
                    None,
                ));
            }
        }
    }

    /// One parameter, if it exists.
    pub fn parameter(&self, name: &str) -> Option<Parameter> {
        self.parameters()
            .into_iter()
            .find(|p| p.descriptor.name == name)
    }

    /// This configuration with `changes` applied together (all or none), validated whole.
    ///
    /// # Errors
    /// The first refused change: an unknown name, a read-only parameter while running, a wrong
    /// type, a value out of range, or what validating the changed configuration says.
    pub fn with_parameters(
        &self,
        changes: &[(String, Value)],
        phase: Phase,
    ) -> Result<Config, ParamError> {
        let refuse = |name: &str, value: &Value, reason: Refusal| ParamError {
            name: name.to_string(),
            value: value.to_string(),
            reason,
        };
        locked(&self.node.parameter_lock, changes, phase)?;
        // A new file first: the other changes apply on top of it.
        let mut base = self.clone();
        for (name, value) in changes.iter().filter(|(n, _)| n == "hierarchy") {
            let Value::String(path) = value else {
                return Err(refuse(
                    name,
                    value,
                    Refusal::Type {
                        want: "a string (a configuration file path)",
                        got: value.kind().name(),
                    },
                ));
            };
            // While running, only inside the allowed directories, checked before the file is
            // opened; and the URDF it names likewise, before that is ([`super::allowed`]).
            let path = match phase {
                Phase::Start => PathBuf::from(path),
                Phase::Running => {
                    let dirs = &self.node.hierarchy_dirs;
                    let path = super::allowed::resolve(path, dirs)
                        .map_err(|e| refuse(name, value, e.into()))?;
                    if let Ok(Some(urdf)) = super::urdf_file(&path) {
                        super::allowed::resolve(&urdf.to_string_lossy(), dirs)
                            .map_err(|e| refuse(name, value, e.into()))?;
                    }
                    path
                }
            };
            // A file that takes its URDF from the topic uses the one received there.
            let next = match self.origin.urdf_text.as_deref() {
                Some(urdf) => super::load_path_with_urdf(&path, urdf),
                None => super::load_path(&path),
            }
            .map_err(|e| refuse(name, value, Refusal::Config(Box::new(e))))?;
            if phase == Phase::Running {
                let joints = |c: &Config| {
                    c.model
                        .joints
                        .iter()
                        .map(|j| j.name.clone())
                        .collect::<Vec<_>>()
                };
                if next.model.base != self.model.base
                    || next.model.tip != self.model.tip
                    || joints(&next) != joints(self)
                {
                    let chain = |c: &Config| {
                        format!(
                            "{} -> {} ({})",
                            c.model.base,
                            c.model.tip,
                            joints(c).join(", ")
                        )
                    };
                    let why = Refusal::ChainChanged {
                        next: chain(&next),
                        running: chain(self),
                    };
                    return Err(refuse(name, value, why));
                }
            }
            let mut next = next;
            match phase {
                Phase::Running => keep_wiring(&mut next.node, &self.node, phase),
                // At start the file's node: section applies; the name and remaps were given
                // on the command line.
                Phase::Start => {
                    next.node.name = self.node.name.clone();
                    next.node.namespace = self.node.namespace.clone();
                    next.node.remaps = self.node.remaps.clone();
                    next.node.log_level = self.node.log_level.clone();
                }
            }
            base = next;
        }
        // The parameters of the configuration the other changes apply to (a new file's tasks).
        let table = base.parameters();
        let mut raw: RawConfig = base.origin.raw.clone();
        let mut node = base.node.clone();
        for (name, value) in changes.iter().filter(|(n, _)| n != "hierarchy") {
            let Some(p) = table.iter().find(|p| &p.descriptor.name == name) else {
                let known = table.iter().map(|p| p.descriptor.name.as_str());
                let hint = if let Some(rest) = name.strip_prefix("tasks.") {
                    let entry = rest.split('.').next().unwrap_or("").to_string();
                    let prefix = format!("tasks.{entry}.");
                    let fields: Vec<String> = known
                        .filter_map(|k| k.strip_prefix(&prefix).map(str::to_string))
                        .collect();
                    if fields.is_empty() {
                        let hierarchy = &base.origin.raw.hierarchy;
                        let entries = hierarchy.iter().map(|s| s.value.name().into()).collect();
                        Refusal::UnknownEntry { entry, entries }
                    } else {
                        Refusal::UnknownField { entry, fields }
                    }
                } else {
                    let global =
                        |k: &&str| !k.starts_with("tasks.") && !k.starts_with("velocity_limits.");
                    Refusal::Unknown {
                        known: known.filter(global).map(str::to_string).collect(),
                    }
                };
                return Err(refuse(name, value, hint));
            };
            let d = &p.descriptor;
            if d.read_only && phase == Phase::Running {
                return Err(refuse(name, value, Refusal::ReadOnly));
            }
            let value = coerce(d, value).map_err(|r| refuse(name, value, r))?;
            apply(&mut raw, &mut node, name, &value).map_err(|r| refuse(name, &value, r))?;
        }
        if changes.iter().all(|(n, _)| n == "hierarchy") {
            return Ok(base);
        }
        let mut next = from_raw(
            raw,
            (
                base.origin.urdf_model.clone(),
                base.origin.urdf_text.clone(),
            ),
            &base.source,
            base.urdf_path.clone(),
        )
        .map_err(|e| {
            let (name, value) = changes
                .iter()
                .rfind(|(n, _)| n != "hierarchy")
                .map(|(n, v)| (n.clone(), v.to_string()))
                .unwrap_or_default();
            ParamError {
                name,
                value,
                reason: Refusal::Config(Box::new(e.into())),
            }
        })?;
        // Node settings that are not in the YAML (renames, remaps, sim time) carry over.
        keep_wiring(&mut next.node, &node, phase);
        Ok(next)
    }
}

/// Under `node.parameters: read_only`, the first change the lock refuses while running:
/// checked first, so that a locked node refuses before it reads any file.
fn locked(
    lock: &super::ParameterLock,
    changes: &[(String, Value)],
    phase: Phase,
) -> Result<(), ParamError> {
    match changes.iter().find(|(n, _)| !lock.allows(n)) {
        Some((name, value)) if phase == Phase::Running => Err(ParamError {
            name: name.clone(),
            value: value.to_string(),
            reason: Refusal::Locked,
        }),
        _ => Ok(()),
    }
}

/// What is wired at start (topics, names, remaps, sim time) stays as in `running`; what the
/// YAML's `node:` section may change live (the trajectory bounds, the blend time) is `next`'s.
fn keep_wiring(next: &mut super::NodeConfig, running: &super::NodeConfig, phase: Phase) {
    let (limits, blend, goal) = (next.limits, next.switch_blend_s, next.goal);
    let (timeout, idle) = (next.incoming_command_timeout_s, next.idle_null_space);
    let acceleration = next.max_joint_acceleration.take();
    let real_time = (next.thread_priority, next.lock_memory);
    *next = running.clone();
    next.limits = limits;
    next.switch_blend_s = blend;
    next.goal = goal;
    next.incoming_command_timeout_s = timeout;
    next.idle_null_space = idle;
    next.max_joint_acceleration = acceleration;
    // The real-time settings act once, as the threads are made: from the command line at
    // start, never while running.
    if phase == Phase::Start {
        (next.thread_priority, next.lock_memory) = real_time;
    }
}

/// A gain's range follows `rate_hz`, which the same atomic change may set: validating the
/// changed configuration checks it, against the new rate.
const AT_MOST_RATE: &str = "at most rate_hz";

/// Check the type and range; integers become doubles where a double is expected.
fn coerce(d: &Descriptor, v: &Value) -> Result<Value, Refusal> {
    let v = match (d.kind, v) {
        (Kind::Double, Value::Integer(i)) => Value::Double(*i as f64),
        // A gain is one number for every row or one per row, whichever the file had.
        (Kind::DoubleArray | Kind::Double, Value::Double(_) | Value::Integer(_))
            if d.name.ends_with(".gain") =>
        {
            Value::Double(v.as_f64().unwrap_or(f64::NAN))
        }
        (Kind::Double, Value::DoubleArray(_)) if d.name.ends_with(".gain") => v.clone(),
        (Kind::DoubleArray, Value::Double(x)) => Value::DoubleArray(vec![*x]),
        (k, v) if k == v.kind() => v.clone(),
        (k, v) => {
            return Err(Refusal::Type {
                want: k.of_type(),
                got: v.kind().name(),
            })
        }
    };
    let check = |x: f64| -> Result<(), Refusal> {
        if !x.is_finite() {
            return Err(Refusal::NonFinite(x));
        }
        match d.range {
            _ if d.constraints == AT_MOST_RATE => Ok(()),
            Some(Range::Double(a, b)) if !(a..=b).contains(&x) => Err(Refusal::Range(a, b)),
            Some(Range::Integer(a, b)) if !(a as f64..=b as f64).contains(&x) => {
                Err(Refusal::IntegerRange(a, b))
            }
            _ => Ok(()),
        }
    };
    match &v {
        Value::Double(x) => check(*x)?,
        Value::Integer(i) => check(*i as f64)?,
        Value::DoubleArray(xs) => xs.iter().try_for_each(|x| check(*x))?,
        _ => {}
    }
    // Allowed strings (`composition`) are checked by validating the changed configuration.
    Ok(v)
}

/// Write a checked value into the YAML copy (or the node settings). `name` is one of the
/// parameters' (checked against the table before).
fn apply(
    raw: &mut RawConfig,
    node: &mut super::NodeConfig,
    name: &str,
    v: &Value,
) -> Result<(), Refusal> {
    if let Some(g) = GLOBALS.iter().find(|g| g.name == name) {
        return (g.set)(raw, node, v);
    }
    if let Some(joint) = name.strip_prefix("velocity_limits.") {
        // > 0 is checked with the other robot overrides when the YAML is validated.
        raw.robot.velocity_limits.insert(joint.to_string(), num(v));
        return Ok(());
    }
    let unknown = || Refusal::Unknown {
        known: GLOBALS.iter().map(|g| g.name.to_string()).collect(),
    };
    let (entry, field) = name
        .strip_prefix("tasks.")
        .and_then(|rest| rest.rsplit_once('.'))
        .ok_or_else(unknown)?;
    let entries: Vec<String> = raw
        .hierarchy
        .iter()
        .map(|s| s.value.name().into())
        .collect();
    let level = raw
        .hierarchy
        .iter_mut()
        .find(|s| s.value.name() == entry)
        .map(|s| &mut s.value)
        .ok_or_else(|| Refusal::UnknownEntry {
            entry: entry.into(),
            entries,
        })?;
    task_field(level, entry, field, v)
}

fn task_field(l: &mut RawLevel, name: &str, field: &str, v: &Value) -> Result<(), Refusal> {
    let entry = l.entry_mut();
    if field == "gain" {
        *entry.gain_mut() = Some(match v {
            Value::DoubleArray(rows) => RawGain::Rows(rows.clone()),
            _ => RawGain::Uniform(v.as_f64().unwrap_or(f64::NAN)),
        });
        return Ok(());
    }
    let slot = entry.number(field).ok_or_else(|| Refusal::NotAField {
        entry: name.into(),
        field: field.into(),
    })?;
    *slot = v.as_f64();
    Ok(())
}

/// `list_parameters` as rclcpp answers it: names under any of `prefixes` (all when empty), at
/// most `depth` levels of `.` below it (0 = any depth), and the distinct namespaces of those
/// names.
pub fn list<'a>(
    names: impl IntoIterator<Item = &'a str>,
    prefixes: &[String],
    depth: u64,
) -> (Vec<String>, Vec<String>) {
    let within = |rest: &str| depth == 0 || (rest.matches('.').count() as u64) < depth;
    let mut out = Vec::new();
    let mut namespaces: Vec<String> = Vec::new();
    for name in names {
        let all = prefixes.is_empty() && within(name);
        let under = prefixes.iter().any(|p| {
            name == p
                || name
                    .strip_prefix(p.as_str())
                    .and_then(|r| r.strip_prefix('.'))
                    .is_some_and(within)
        });
        if all || under {
            out.push(name.to_string());
            if let Some((ns, _)) = name.rsplit_once('.') {
                if !namespaces.iter().any(|n| n == ns) {
                    namespaces.push(ns.to_string());
                }
            }
        }
    }
    (out, namespaces)
}
