//! Tasks: what a task *is* — a differentiable map σ(q) with Jacobian J(q) = ∂σ/∂q (paper eq. 1)
//! and its target σ_d, σ̇_d — not how the hierarchy uses it (that is [`crate::hierarchy::Role`]).
//!
//! | task | file | σ(q) | rows | J(q) | target |
//! |---|---|---|---|---|---|
//! | [`Position`] | `position.rs` | tip position p | 3 | linear rows of the geometric Jacobian | p_d, v_d |
//! | [`Orientation`] | `orientation.rs` | tip orientation R | 3 | angular rows (ω = J q̇) | R_d, ω_d |
//! | [`Pose`] | `pose.rs` | (p, R) | 6 | the geometric Jacobian | (p_d, R_d), [v_d; ω_d] |
//! | [`JointPosition`] | `joint.rs` | q_i (also the joint-limit task) | 1 | unit row e_iᵀ | q_d |
//! | [`JointPositions`] | `joint.rs` | (q_i, q_j, …), a joint-limit entry's twin | ≤ 8 | unit rows | (q_d,i, …) |
//! | [`Manipulability`] | `manipulability.rs` | w = sqrt(det(J Jᵀ)) | 1 | ∂w/∂q | w_d |
//! | [`Distance`] | `distance.rs` | the clearance of bodies from a plane, obstacles or each other | 1 | n̂ᵀ J_p at the witness points | d_d |
//! | [`OrientationCone`] | `cone.rs` | θ, the angle of a tool axis from a base direction | 1 | −ûᵀ J_ω | θ_d |
//!
//! Frame tasks use the **plain geometric Jacobian** (as KDL, k and rapier), with the error
//! e = [p_d − p; log(R_d Rᵀ)] ([`crate::spatial`]). Their finite-difference test therefore checks
//! v = ṗ and ω = vee(Ṙ Rᵀ), not the derivative of the log. This keeps CLIK (eq. 4) exactly
//! the textbook law ẋ = ẋ_d + K e with ẋ = J q̇.
//!
//! # The task interface
//! Each kind is a struct in its own file implementing [`Kind`]. It owns its target (set with
//! `set_target`, as mink's `FrameTask.set_target`; until then it holds the value it has at the
//! next step, so a start has no jump) and has **one** evaluation, [`Kind::evaluate`], that writes
//! σ, the error σ̃ = σ_d − σ, the feed-forward σ̇_d and the Jacobian rows into buffers the solver
//! allocated once ([`Rows`]). [`Task`] is the closed enum of the kinds, so the hot path
//! dispatches without a vtable, and `each_kind!` below is its only `match`. The solver calls
//! [`Task`]'s methods and names no kind: a new kind is its file, its variant in `each_kind!` and
//! [`Task`], and its configuration entry.
//!
//! What several tasks compute alike in one step (the manipulability gradient, shared by a
//! set-based task and its twin) lives in [`Shared`]: the solver owns one, sized at setup through
//! [`Kind::reserve`], resets it once per step ([`Shared::begin_step`]) and lends it to every
//! evaluation in [`Context`]. A kind that needs more of the model than the tip — link frames,
//! point Jacobians at witness points — reads them from [`Context::data`] and caches them there.
//!
//! A distance task fits the same mould: σ = the distance, one row J = n̂ᵀ J_p at the witness
//! point(s), `check` for its link indices, `reserve` for its witness scratch. An obstacle set that
//! several tasks read lives in [`Shared`] and is swapped between steps through
//! [`crate::Solver::shared_mut`]; the set-based role, the mode search and the composition take
//! it as they take the joint limits, as a 1-row task with a value and thresholds.

pub mod cone;
pub mod distance;
pub mod joint;
pub mod manipulability;
pub mod orientation;
pub mod pose;
pub mod position;

pub use cone::OrientationCone;
pub use distance::Distance;
pub use joint::{JointPosition, JointPositions};
pub use manipulability::{Gradient, Manipulability, ManipulabilityRows};
pub use orientation::Orientation;
pub use pose::Pose;
pub use position::Position;

use nalgebra::{DMatrix, Isometry3, UnitQuaternion, Vector3};

use crate::model::{Data, Model};

/// Most rows a task may have (the 6-D pose, or a group of up to 8 joints).
pub const MAX_ROWS: usize = 8;

/// A target value σ_d, as [`Task::set_target`] takes it. Which targets a kind accepts is decided
/// in its own file: a frame task takes a [`Target::Pose`] (keeping the part it tracks) or its own
/// part; a joint or manipulability task takes a [`Target::Scalar`]; a joint group takes
/// [`Target::Joints`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// A tip pose [m, unit quaternion].
    Pose(Isometry3<f64>),
    /// A tip position [m].
    Position(Vector3<f64>),
    /// A tip orientation.
    Orientation(UnitQuaternion<f64>),
    /// One value (joint position [rad or m], manipulability).
    Scalar(f64),
    /// One value per row of a joint group (the first `dim()` entries) [rad or m].
    Joints([f64; MAX_ROWS]),
}

impl Target {
    /// What the target is, for errors.
    pub fn name(&self) -> &'static str {
        match self {
            Target::Pose(_) => "a pose",
            Target::Position(_) => "a position",
            Target::Orientation(_) => "an orientation",
            Target::Scalar(_) => "a scalar",
            Target::Joints(_) => "joint values",
        }
    }
}

/// A task refused a target, a feed-forward or a model. `Copy` and allocation-free: the control
/// loop sets targets every cycle.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TaskError {
    /// The target is of another kind than the task tracks.
    #[error("a {task} task takes {takes} as its target, not {got}")]
    TargetKind {
        /// The task's YAML name.
        task: &'static str,
        /// What it takes.
        takes: &'static str,
        /// What was given.
        got: &'static str,
    },
    /// The target has a NaN or infinite entry.
    #[error("a {task} task: desired value {target:?} is not finite")]
    NonFiniteTarget {
        /// The task's YAML name.
        task: &'static str,
        /// The target given.
        target: Target,
    },
    /// The feed-forward has the wrong length.
    #[error("a {task} task has {rows} rows; its feed-forward has {got} entries")]
    RateLen {
        /// The task's YAML name.
        task: &'static str,
        /// The task's rows.
        rows: usize,
        /// Entries given.
        got: usize,
    },
    /// A feed-forward entry is NaN or infinite.
    #[error("feed-forward entry {value} is not finite")]
    NonFiniteRate {
        /// The entry.
        value: f64,
    },
    /// A joint index beyond the model's joints.
    #[error("joint index {joint} out of range (n = {dof})")]
    JointOutOfRange {
        /// The index.
        joint: usize,
        /// The model's joints.
        dof: usize,
    },
    /// A task with no row, or more than [`MAX_ROWS`].
    #[error("a {task} task with {rows} rows; a task has 1 to {MAX_ROWS}")]
    Rows {
        /// The task's YAML name.
        task: &'static str,
        /// Its rows.
        rows: usize,
    },
    /// The same joint twice in a group (two equal rows: the group's J Jᵀ is singular).
    #[error("joint index {joint} appears twice in the group")]
    RepeatedJoint {
        /// The index.
        joint: usize,
    },
}

/// What an evaluation reads.
#[derive(Debug)]
pub struct Context<'a> {
    /// The chain.
    pub model: &'a Model,
    /// Its kinematics at `q` ([`crate::model::forward_kinematics`] has run): tip pose, geometric
    /// Jacobian, joint origins and axes in the base frame.
    pub data: &'a Data,
    /// The configuration.
    pub q: &'a [f64],
    /// What tasks share within this step.
    pub shared: &'a mut Shared,
}

/// Where an evaluation writes: the level's buffers, allocated by the solver at setup. Every entry
/// is written on every evaluation.
#[derive(Debug)]
pub struct Rows<'a> {
    /// σ of a 1-row task (what set-based thresholds compare); 0 for a task of more rows, whose
    /// value the solver reports as ‖σ̃‖.
    pub value: &'a mut f64,
    /// σ̃ = σ_d − σ, `dim()` entries (frame tasks: [p_d − p; log(R_d Rᵀ)]).
    pub error: &'a mut [f64],
    /// σ̇_d, `dim()` entries: the feed-forward of CLIK, eq. (4).
    pub rate: &'a mut [f64],
    /// J = ∂σ/∂q, `dim()` × n (frame tasks: ẋ = J q̇).
    pub jacobian: &'a mut DMatrix<f64>,
}

/// Computations that several tasks of one hierarchy share within a step, computed by the first
/// task that needs them and reused by the others. Allocated at setup ([`Shared::new`] and each
/// task's [`Kind::reserve`]); [`Shared::begin_step`] marks everything stale.
#[derive(Debug, Clone)]
pub struct Shared {
    /// w and ∂w/∂q, once per distinct manipulability task.
    pub(crate) manipulability: manipulability::Cache,
    /// σ and J of each distance task, computed once for the task and its twin.
    pub(crate) distance: Vec<distance::Slot>,
    /// The live obstacles (`~/obstacles`), replaced between steps.
    pub obstacles: crate::collision::ObstacleSet,
}

impl Shared {
    /// Empty scratch for `model`, before any task reserved its part.
    pub fn new(model: &Model) -> Self {
        Self {
            manipulability: manipulability::Cache::new(model),
            distance: Vec::new(),
            obstacles: crate::collision::ObstacleSet::default(),
        }
    }

    /// Scratch sized for `tasks`: [`Shared::new`], then every task's [`Kind::reserve`].
    pub fn for_tasks<'t>(model: &Model, tasks: impl IntoIterator<Item = &'t Task>) -> Self {
        let mut shared = Self::new(model);
        for t in tasks {
            t.reserve(model, &mut shared);
        }
        shared
    }

    /// A new step: what was computed for the last configuration is stale. Allocation-free.
    pub fn begin_step(&mut self) {
        self.manipulability.begin_step();
        distance::begin_step(&mut self.distance);
    }
}

/// What every task kind provides. Implemented by each kind's struct in its own file; [`Task`]
/// forwards to it.
pub trait Kind {
    /// The YAML name (`pose`, `joint_position`, ...).
    fn type_name(&self) -> &'static str;

    /// Number of rows m, fixed for life.
    fn dim(&self) -> usize;

    /// A human-readable description for `setik check`. Default: the type name and the tip link,
    /// for the end-effector tasks.
    fn describe(&self, model: &Model) -> String {
        format!("{}({})", self.type_name(), model.tip)
    }

    /// Whether the task can be evaluated on `model` (its joint or link indices exist) and has 1
    /// to [`MAX_ROWS`] rows. Default: yes, for tasks of the tip alone and a fixed row count;
    /// a task that names parts of the model overrides it.
    ///
    /// # Errors
    /// What does not fit.
    fn check(&self, _model: &Model) -> Result<(), TaskError> {
        Ok(())
    }

    /// The joint whose position σ is, for a task of one joint (so that, set-based, it is that
    /// joint's limit task). Default: none.
    fn joint(&self) -> Option<usize> {
        None
    }

    /// Reserve this task's part of `shared` (setup time; may allocate). Default: nothing.
    fn reserve(&self, _model: &Model, _shared: &mut Shared) {}

    /// Set σ_d and σ̇_d. Called only after [`Task::set_target`] checked that every entry of
    /// `rate` is finite. Allocation-free.
    ///
    /// # Errors
    /// A target of another kind, a non-finite target or a `rate` of the wrong length; the target
    /// is then unchanged.
    fn set_target(&mut self, target: Target, rate: &[f64]) -> Result<(), TaskError>;

    /// The current σ_d, `None` while it holds the value of the next step.
    fn target(&self) -> Option<Target>;

    /// Hold the value the task has at the next step, with zero feed-forward.
    fn hold_current(&mut self);

    /// Write σ, σ̃, σ̇_d and J for `ctx.q` into `out`. A task holding its current value takes it
    /// as its target now (σ̃ = 0). Allocation-free.
    fn evaluate(&mut self, ctx: &mut Context<'_>, out: &mut Rows<'_>);
}

/// A task: one of the kinds. An enum rather than a trait object: the set is closed, and the hot
/// path dispatches without a vtable.
#[derive(Debug, Clone, PartialEq)]
pub enum Task {
    /// End-effector position, 3 rows.
    Position(Position),
    /// End-effector orientation, 3 rows.
    Orientation(Orientation),
    /// End-effector position and orientation, 6 rows `[linear; angular]`.
    Pose(Pose),
    /// Position of one joint, 1 row. The joint-limit task is this task in the set-based role.
    JointPosition(JointPosition),
    /// Positions of a group of joints, one row each: the paper's single "joint optimization"
    /// level, the twin of a whole joint-limits entry.
    JointPositions(JointPositions),
    /// Yoshikawa's manipulability measure, 1 row.
    Manipulability(Manipulability),
    /// The clearance of bodies of the arm from a plane, obstacles or each other, 1 row.
    Distance(Distance),
    /// The angle between a tool axis and a direction in the base frame, 1 row.
    OrientationCone(OrientationCone),
}

/// The one `match` over the kinds: `each_kind!(task, t => expr)` evaluates `expr` with `t` bound
/// to the kind's struct.
macro_rules! each_kind {
    ($task:expr, $t:ident => $body:expr) => {
        match $task {
            Task::Position($t) => $body,
            Task::Orientation($t) => $body,
            Task::Pose($t) => $body,
            Task::JointPosition($t) => $body,
            Task::JointPositions($t) => $body,
            Task::Manipulability($t) => $body,
            Task::Distance($t) => $body,
            Task::OrientationCone($t) => $body,
        }
    };
}

impl Task {
    /// The end-effector position task, holding its current value.
    pub fn position() -> Self {
        Task::Position(Position::default())
    }

    /// The end-effector orientation task, holding its current value.
    pub fn orientation() -> Self {
        Task::Orientation(Orientation::default())
    }

    /// The end-effector pose task, holding its current value.
    pub fn pose() -> Self {
        Task::Pose(Pose::default())
    }

    /// The position of joint `joint` (index in the model), holding its current value.
    pub fn joint_position(joint: usize) -> Self {
        Task::JointPosition(JointPosition::new(joint))
    }

    /// The positions of `joints` (indices in the model), holding their current values.
    pub fn joint_positions(joints: Vec<usize>) -> Self {
        Task::JointPositions(JointPositions::new(joints))
    }

    /// Manipulability of the `rows` of the geometric Jacobian, its gradient computed by
    /// `gradient`, holding its current value.
    pub fn manipulability(rows: ManipulabilityRows, gradient: Gradient) -> Self {
        Task::Manipulability(Manipulability::new(rows, gradient))
    }

    /// Builder: the task with target `target` and zero feed-forward.
    ///
    /// # Errors
    /// As [`Task::set_target`].
    pub fn with_target(mut self, target: Target) -> Result<Self, TaskError> {
        let zero = [0.0; MAX_ROWS];
        let m = self.dim().min(MAX_ROWS);
        self.set_target(target, &zero[..m])?;
        Ok(self)
    }

    /// Number of rows m: 1 to [`MAX_ROWS`], fixed for life.
    pub fn dim(&self) -> usize {
        each_kind!(self, t => t.dim())
    }

    /// True for the 1-row tasks that can be set-based.
    pub fn is_scalar(&self) -> bool {
        self.dim() == 1
    }

    /// Short type name as in the YAML.
    pub fn type_name(&self) -> &'static str {
        each_kind!(self, t => t.type_name())
    }

    /// A human-readable description for `setik check`.
    pub fn describe(&self, model: &Model) -> String {
        each_kind!(self, t => t.describe(model))
    }

    /// See [`Kind::check`].
    ///
    /// # Errors
    /// What does not fit.
    pub fn check(&self, model: &Model) -> Result<(), TaskError> {
        each_kind!(self, t => t.check(model))
    }

    /// The distance task, if it is one: its bodies, what it keeps them from, its closest pair.
    pub fn as_distance(&self) -> Option<&Distance> {
        match self {
            Task::Distance(d) => Some(d),
            _ => None,
        }
    }

    /// The manipulability task, if it is one.
    pub fn as_manipulability(&self) -> Option<&Manipulability> {
        match self {
            Task::Manipulability(m) => Some(m),
            _ => None,
        }
    }

    /// True for a manipulability task.
    pub fn is_manipulability(&self) -> bool {
        matches!(self, Task::Manipulability(_))
    }

    /// True for a distance task that counts the live obstacles (`~/obstacles`).
    pub fn takes_live_obstacles(&self) -> bool {
        self.as_distance()
            .is_some_and(|d| matches!(d.against(), distance::Against::Obstacles { live: true, .. }))
    }

    /// See [`Kind::joint`].
    pub fn joint(&self) -> Option<usize> {
        each_kind!(self, t => Kind::joint(t))
    }

    /// See [`Kind::reserve`].
    pub fn reserve(&self, model: &Model, shared: &mut Shared) {
        each_kind!(self, t => t.reserve(model, shared))
    }

    /// Set the desired value σ_d and the feed-forward σ̇_d (eq. 4). A frame task given a
    /// [`Target::Pose`] takes its part of it, and of a 6-entry twist `[v; ω]` if `rate` is one.
    /// Allocation-free, on error too.
    ///
    /// # Errors
    /// [`TaskError`] if the target does not fit the task or any number is not finite; the task
    /// then keeps its previous target.
    pub fn set_target(&mut self, target: Target, rate: &[f64]) -> Result<(), TaskError> {
        if let Some(&value) = rate.iter().find(|v| !v.is_finite()) {
            return Err(TaskError::NonFiniteRate { value });
        }
        each_kind!(self, t => t.set_target(target, rate))
    }

    /// The current σ_d; `None` while the task holds the value it will have at the next step.
    pub fn target(&self) -> Option<Target> {
        each_kind!(self, t => t.target())
    }

    /// Hold the value the task has at the next step, with zero feed-forward.
    pub fn hold_current(&mut self) {
        each_kind!(self, t => t.hold_current())
    }

    /// See [`Kind::evaluate`].
    #[inline]
    pub fn evaluate(&mut self, ctx: &mut Context<'_>, out: &mut Rows<'_>) {
        each_kind!(self, t => t.evaluate(ctx, out))
    }
}

/// For the kinds' `set_target`: `rate` has `rows` entries.
pub(crate) fn check_rate_len(
    task: &'static str,
    rate: &[f64],
    rows: usize,
) -> Result<(), TaskError> {
    if rate.len() == rows {
        Ok(())
    } else {
        Err(TaskError::RateLen {
            task,
            rows,
            got: rate.len(),
        })
    }
}

/// The target of a 1-row task: σ_d (a [`Target::Scalar`]) and σ̇_d, or none while the task
/// holds the value of its next evaluation. Shared by the scalar kinds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct ScalarTarget {
    value: Option<f64>,
    rate: f64,
}

impl ScalarTarget {
    /// [`Kind::set_target`] of a 1-row task named `task`.
    pub(crate) fn set(
        &mut self,
        task: &'static str,
        target: Target,
        rate: &[f64],
    ) -> Result<(), TaskError> {
        let Target::Scalar(v) = target else {
            return Err(wrong_target(task, "a scalar", &target));
        };
        if !v.is_finite() {
            return Err(TaskError::NonFiniteTarget { task, target });
        }
        check_rate_len(task, rate, 1)?;
        *self = Self {
            value: Some(v),
            rate: rate[0],
        };
        Ok(())
    }

    /// [`Kind::target`].
    pub(crate) fn get(&self) -> Option<Target> {
        self.value.map(Target::Scalar)
    }

    /// [`Kind::hold_current`].
    pub(crate) fn hold_current(&mut self) {
        *self = Self::default();
    }

    /// Write σ, σ̃ = σ_d − σ and σ̇_d of a task whose value is `sigma`, taking `sigma` as σ_d if
    /// none is set.
    #[inline]
    pub(crate) fn write(&mut self, sigma: f64, out: &mut Rows<'_>) {
        let target = *self.value.get_or_insert(sigma);
        *out.value = sigma;
        out.error[0] = target - sigma;
        out.rate[0] = self.rate;
    }
}

/// [`Kind`]'s `set_target`, `target` and `hold_current` of a one-row kind whose target is its
/// `target: ScalarTarget` field.
macro_rules! scalar_target_methods {
    () => {
        fn set_target(&mut self, target: Target, rate: &[f64]) -> Result<(), TaskError> {
            self.target.set(self.type_name(), target, rate)
        }

        fn target(&self) -> Option<Target> {
            self.target.get()
        }

        fn hold_current(&mut self) {
            self.target.hold_current();
        }
    };
}
pub(crate) use scalar_target_methods;

/// For the kinds' `set_target`: the error of a target of another kind.
pub(crate) fn wrong_target(task: &'static str, takes: &'static str, got: &Target) -> TaskError {
    TaskError::TargetKind {
        task,
        takes,
        got: got.name(),
    }
}

/// For the kinds' `check`: `joint` is a joint of `model`.
pub(crate) fn check_joint(joint: usize, model: &Model) -> Result<(), TaskError> {
    if joint < model.dof() {
        Ok(())
    } else {
        Err(TaskError::JointOutOfRange {
            joint,
            dof: model.dof(),
        })
    }
}
