//! The set-based multi-task priority solver: [`Solver::new`] allocates everything,
//! [`Solver::step`] allocates nothing.
//!
//! # One step
//! 1. Forward kinematics and the geometric Jacobian, once.
//! 2. Every level's task value σ_k, Jacobian J_k and error σ̃_k, from the task's own evaluation
//!    ([`crate::task::Task::evaluate`]; what tasks share, such as a manipulability gradient, is
//!    computed once per step in [`crate::task::Shared`]). The solver names no task kind: it
//!    sees rows, a value for the set-based thresholds and the role.
//! 3. The set-based levels in their activation band are collected in priority order; the mode
//!    search ([`modes`]) composes the hierarchy for each candidate mode and accepts the first
//!    whose q̇ pushes no left-out in-band task outward (eqs. 10–12).
//! 4. q̇ is saturated so that every |q̇_i| ≤ q̇_max,i, the levels below the safety tasks
//!    scaled first by one factor ([`saturate`]): each level keeps its direction, hence the
//!    priorities are kept.
//!
//! # Composition
//! Both forms walk the levels from the top and keep a projector P (n×n, initially I), the
//! null-space projector of the augmented Jacobian of the levels above (paper eq. 9), updated by
//! the recursion P_k = P_{k−1} − J̃_k# J̃_k with J̃_k = J_k P_{k−1}. With exact pseudo-inverses this
//! equals I − (J_k^A)† J_k^A (Baerlocher & Boulic 2004; Siciliano & Slotine 1991), and it needs
//! only an m_k×m_k inverse per level instead of the inverse of the growing augmented Jacobian.
//! - [`Composition::Nsb`] (the paper's eq. 8, NSB of Antonelli et al.):
//!   q̇ = Σ_k P_{k−1} J_k# ẋ_k, with each level's own velocity q̇_k = J_k# ẋ_k (eq. 4) computed
//!   alone and projected.
//! - [`Composition::Recursive`] (Siciliano–Slotine): q̇ ← q̇ + J̃_k# (ẋ_k − J_k q̇), which also
//!   compensates what the upper levels already do along the lower task.
//!
//! Optimization levels (the twins) take the NSB form P_{k−1} J_k# ẋ_k in both: the gradient
//! projection of Liégeois, q̇_0 projected into the null space above (the paper's §II). In the
//! compensating form a twin below the 6-D pose task has a 1-D null space to act in, and J̃_k's
//! other singular values are what the damped projector leaves of the pose rows, near ε and so
//! hardly damped: on the default hierarchy the joint-limit twin's command reached eleven times
//! the velocity limits, the uniform saturation scaled the pose task down to 0.09, and the tip
//! lagged 17 cm on a free 25 cm path (`tests/distance_tasks.rs`; now 7.6 mm, as NSB).
//!
//! ẋ_k = σ̇_d,k + K_k σ̃_k (eq. 4); a set-based level, while active, has σ_d = its safety
//! threshold and σ̇_d = 0 (eq. 10).
//!
//! # Safety tasks that hold together
//! An active set-based level below another inserted level always takes the compensating form
//! J̃_k# (ẋ_k − J_k q̇), whichever composition is chosen. With NSB's own velocity J_k# ẋ_k it
//! would not see what the levels above it do along it: with the elbow's joint-limit task
//! active above it, driving q₄ to its safety threshold, the manipulability task below let w fall
//! 4 % under its own (w = 0.00480 against 0.005 for 1 s, in a rollout of the default hierarchy;
//! `tests/set_based.rs` replays it). Compensated, ẇ = ẋ_w wherever J̃_w is well conditioned, so a
//! lower safety task passes its threshold only where its Jacobian, projected past the tasks
//! above, is rank-deficient, and then by what those tasks force ([`ForcedPass`]), never by what
//! a task below it adds. A set-based level with nothing inserted above it (P = I) is the same in
//! both forms, so a single active safety task, and every case study, is unchanged. Equality
//! levels keep the chosen composition (eq. 8 for NSB), unless:
//!
//! # The operational task under a safety task
//! With [`SolverParams::compensate_under_safety`] (the Jaco² configurations set it), an equality
//! level below an inserted set-based level takes the compensating form too. NSB's own velocity
//! J_k# ẋ_k knows nothing of the task above it. At the workspace boundary J_pose is near
//! singular, so its damped inverse puts a large velocity along the direction that changes w;
//! the manipulability task's projector takes that direction out only approximately (∇w is not
//! J_pose's singular vector), and what passes moves the tip on: 2.7 cm in the 3 s after a
//! 6 cm/s twist stopped (`tests/servo.rs`). Under a joint-limit
//! task, eq. (8) drops the held joint's share of the pose task's velocity without making it up
//! with the others. Compensated, the pose task solves for what it can still do past the safety
//! tasks: at the boundary the tip goes no faster than the twist (5.2 cm/s) and stops with it
//! (4 mm). The paper's findings are NSB's (a joint-limit task costs tracking because eq. (8) does
//! not compensate), so the case-study configurations keep the option off.
//!
//! # Inverses
//! Every inverse — J_k# for q̇ (NSB), J̃_k# for q̇ (recursive) and J̃_k# in the projector update —
//! is the damped one of [`dls`], J̃ᵀ(J̃J̃ᵀ + Λ)⁻¹ with Λ = Σ λ_i² u_i u_iᵀ damping each singular
//! direction of the block whose σ_i is below ε on its own, so that a direction a lower task
//! shares with one above (σ_i = 0 while both are active) costs the other directions nothing.
//! Using the damped inverse in the projector too keeps P continuous when a lower task becomes
//! dependent on the upper ones (J̃_k → 0), where a thresholded inverse would jump. With
//! `damping.max = 0` every inverse is exact (up to [`dls::LAMBDA2_FLOOR`]) and P is an exact
//! projector; the tests check idempotence and annihilation on that path.

mod error;
pub mod modes;
mod probe;
mod step_error;

use nalgebra::{Const, DMatrix, DVector, Dim, Isometry3, SMatrix, SVector};

use crate::hierarchy::{Hierarchy, LevelError, Role, MAX_ROWS};
use crate::model::{forward_kinematics, Data, Model};
use crate::numeric::dls;
use crate::set_based::Band;
use crate::task::{Context, Rows, Shared, Target};

/// Call `f::<M>(args)` for the level's row count m ∈ 1..=8 (the m×m inverse lives on the stack).
macro_rules! dispatch_rows {
    ($m:expr, $f:ident($($arg:expr),*)) => {
        match $m {
            1 => $f::<1>($($arg),*),
            2 => $f::<2>($($arg),*),
            3 => $f::<3>($($arg),*),
            4 => $f::<4>($($arg),*),
            5 => $f::<5>($($arg),*),
            6 => $f::<6>($($arg),*),
            7 => $f::<7>($($arg),*),
            // Level::new refuses more than MAX_ROWS rows.
            _ => $f::<8>($($arg),*),
        }
    };
}

/// Re-exported: the solver's parameters name it.
pub use crate::numeric::dls::Damping;
pub use error::SolverError;
pub use step_error::StepError;

/// How the levels are combined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Composition {
    /// The paper's NSB form, eq. (8).
    #[default]
    Nsb,
    /// The recursive Siciliano–Slotine form.
    Recursive,
}

impl Composition {
    /// YAML name.
    pub fn name(self) -> &'static str {
        match self {
            Composition::Nsb => "nsb",
            Composition::Recursive => "recursive",
        }
    }
}

/// Solver parameters (everything but the hierarchy).
#[derive(Debug, Clone, PartialEq)]
pub struct SolverParams {
    /// Composition form.
    pub composition: Composition,
    /// An equality level below an inserted set-based level takes the compensating form
    /// J̃#(ẋ − J q̇) in NSB too (see the module docs, "The operational task under a safety task").
    /// Off: the paper's eq. (8) for every equality level.
    pub compensate_under_safety: bool,
    /// Damped inverse parameters.
    pub damping: Damping,
    /// At most this many in-band set-based tasks take part in the mode search (≤ 2^this modes).
    pub max_in_band: usize,
    /// Per-joint velocity limit [rad/s or m/s]; `inf` for none.
    pub velocity_limits: Vec<f64>,
}

impl SolverParams {
    /// Defaults for `model`: NSB, λ_max = 0.05, ε = 0.05, 3 tasks in the mode search, URDF
    /// velocity limits.
    pub fn defaults_for(model: &Model) -> Self {
        Self {
            composition: Composition::Nsb,
            compensate_under_safety: false,
            damping: Damping {
                max: 0.05,
                threshold: 0.05,
            },
            max_in_band: 3,
            velocity_limits: model.joints.iter().map(|j| j.velocity_limit).collect(),
        }
    }
}

/// What one step produced. Allocate with [`Solver::output`]; [`Solver::step`] overwrites it.
#[derive(Debug, Clone)]
pub struct StepOutput {
    /// Joint velocities [rad/s or m/s], after saturation.
    pub qdot: Vec<f64>,
    /// Per level: σ for scalar tasks; ‖σ̃‖ for frame tasks.
    pub value: Vec<f64>,
    /// Per level: ‖σ̃‖ of the level as it was used (0 for an inactive set-based level).
    pub error: Vec<f64>,
    /// Per level: in the hierarchy this step (always true for equality and optimization levels).
    pub active: Vec<bool>,
    /// Per level: a set-based level in its activation band.
    pub in_band: Vec<bool>,
    /// The accepted mode: bit b set = the b-th in-band level (priority order) was inserted.
    pub mode: u16,
    /// Number of in-band set-based levels.
    pub in_band_count: usize,
    /// How many modes were composed before one was accepted.
    pub modes_tried: usize,
    /// The velocity saturation's scale of the levels below the safety tasks ([`saturate`]): 1
    /// no saturation; when the safety tasks alone reach a velocity limit, the factor that
    /// scales them (and nothing below moves).
    pub scale: f64,
    /// Smallest singular value of any level's projected Jacobian J̃_k in the accepted mode; exact
    /// below the damping threshold ε, reported as ε when every level is above it.
    pub min_singular_value: f64,
    /// Per level: σ_min of the Jacobian it inverted in the accepted mode (its own in NSB, the
    /// projected one in the recursive composition), as `min_singular_value`; NaN when it was
    /// not inserted.
    pub level_min_singular_value: Vec<f64>,
    /// Tip pose in the base frame.
    pub tip: Isometry3<f64>,
    /// The highest-priority active set-based level that is past its safety threshold while
    /// another active set-based level above it forces it there (see the module docs).
    pub forced: Option<ForcedPass>,
}

/// A lower-priority safety task past its safety threshold, forced by one above it: with the
/// compensating composition this happens only where its Jacobian, projected past the levels
/// above, is rank-deficient (the upper tasks' motion along it cannot be undone below them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForcedPass {
    /// The level past its threshold.
    pub level: usize,
    /// The active set-based level above it whose Jacobian is most aligned with its own.
    pub by: usize,
    /// How far past its safety threshold it is [its σ units].
    pub past: f64,
}

/// A set-based level at the last step ([`Solver::safety_rows`]).
#[derive(Debug, Clone, Copy)]
pub struct SafetyRow<'a> {
    /// The level.
    pub level: usize,
    /// σ.
    pub value: f64,
    /// Its thresholds.
    pub thresholds: &'a crate::set_based::Thresholds,
    /// J = ∂σ/∂q (n entries).
    pub jacobian: &'a [f64],
}

/// Per-level workspace, sized m×n at setup.
#[derive(Debug, Clone)]
struct LevelWs {
    m: usize,
    /// J_k (m×n).
    jac: DMatrix<f64>,
    /// J̃_k = J_k P_{k−1} (m×n).
    jt: DMatrix<f64>,
    /// W = R J̃ (m×n), with Rᵀ R = (J̃J̃ᵀ + Λ)⁻¹ ([`dls::GramInverse`]).
    w: DMatrix<f64>,
    /// σ̃ (first m entries).
    err: [f64; MAX_ROWS],
    /// σ̇_d (first m entries).
    rate: [f64; MAX_ROWS],
    /// ẋ = σ̇_d + K σ̃ (eq. 4; first m entries).
    xdot: [f64; MAX_ROWS],
    /// NSB: this level's own velocity q̇_k = J_k# ẋ_k (n).
    own: DVector<f64>,
    /// A set-based level's J at the previous step (1×n), for its curvature over a step
    /// ([`curvature_drift`]); NaN until there is one.
    prev_jac: DVector<f64>,
    /// NSB: the damped Gram matrix of J_k found with q̇_k this step (its first m×m entries,
    /// column-major, floor included) and its σ_min, reused when J̃_k = J_k (P = I above it), so
    /// that a level near a singularity does not search its directions twice a step.
    own_damped: [f64; MAX_ROWS * MAX_ROWS],
    own_sigma_min: f64,
    /// tr(J_k J_kᵀ) this step: the scale of the exact path's truncation.
    scale: f64,
    /// This level's damping: its own, or the solver's.
    damping: Damping,
    /// σ_min of the Jacobian this level inverted in the last composed candidate (as
    /// [`StepOutput::min_singular_value`]).
    sigma_min: f64,
    /// σ (scalar tasks).
    value: f64,
    band: Band,
    /// The level's role, without its data: it decides the level's form in [`compose`].
    kind: Kind,
    /// An equality or optimization level whose rows are all zero this step (a one-sided twin
    /// beyond its range): it would add nothing and take nothing from the levels below, so it
    /// is left out, at no cost.
    idle: bool,
}

/// A level's [`Role`] as the composition sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Equality,
    SetBased,
    Optimization,
}

impl Kind {
    fn of(role: &Role) -> Self {
        match role {
            Role::Equality => Kind::Equality,
            Role::SetBased(_) => Kind::SetBased,
            Role::Optimization { .. } => Kind::Optimization,
        }
    }

    /// The damped Gram matrix of this level's block `a`: per singular direction for an
    /// equality level, which must keep tracking in every direction the levels above leave it;
    /// one λ² on all for the others ([`dls`], "Where").
    #[inline]
    fn damped<const M: usize>(self, a: &SMatrix<f64, M, M>, d: Damping) -> dls::Damped<M>
    where
        SMatrix<f64, M, M>: dls::SmallSymmetric,
    {
        if self == Kind::Equality {
            dls::Damped::new(a, d)
        } else {
            dls::Damped::uniform(a, d)
        }
    }

    /// The form this level is composed in (see the module docs): a set-based level below
    /// another inserted level, and with `compensate_under_safety` an equality level below an
    /// inserted set-based level, compensate; an optimization level is always projected (NSB).
    fn form(
        self,
        p_is_identity: bool,
        set_based_above: bool,
        params: &SolverParams,
    ) -> Composition {
        match self {
            Kind::SetBased if !p_is_identity => Composition::Recursive,
            Kind::Equality if set_based_above && params.compensate_under_safety => {
                Composition::Recursive
            }
            Kind::Optimization => Composition::Nsb,
            _ => params.composition,
        }
    }
}

/// The solver: a model, a hierarchy, parameters and all the workspace a step needs.
#[derive(Debug, Clone)]
pub struct Solver {
    model: Model,
    hierarchy: Hierarchy,
    params: SolverParams,
    data: Data,
    /// What the tasks share within a step.
    shared: Shared,
    levels: Vec<LevelWs>,
    /// P (n×n).
    p: DMatrix<f64>,
    /// Candidate q̇.
    qdot: DVector<f64>,
    /// The q̇ of the last step (for [`curvature_drift`]).
    last_qdot: DVector<f64>,
    /// The part of the candidate q̇ down to the lowest inserted set-based level: what the
    /// saturation keeps whole ([`saturate`]).
    qdot_safety: DVector<f64>,
    /// Levels in band, priority order (capacity = number of set-based levels).
    band_list: Vec<usize>,
    /// Level is inserted in the candidate being composed.
    inserted: Vec<bool>,
    /// Level was active at the previous step (for the strictness of eqs. 11–12).
    was_active: Vec<bool>,
    /// ordered_modes(k) for k = 0..=max_in_band.
    mode_lists: Vec<Vec<u16>>,
    /// Smallest σ_min seen while composing the current candidate.
    sigma_min: f64,
    /// Equality and optimization levels switched on ([`Solver::set_enabled`]); a level switched
    /// off is neither evaluated nor inserted.
    enabled: Vec<bool>,
    /// A joint-speed bound on the levels below the safety tasks ([`Solver::cap_below_safety`]);
    /// infinite for none.
    below_safety_cap: f64,
    /// The curved safety levels' look-ahead ([`Solver::probe_ahead`]).
    probe: probe::Probe,
}

impl Solver {
    /// Build a solver. This is the only place that allocates.
    ///
    /// The levels were validated when built ([`crate::Level::new`]); what is left to check is
    /// what needs the model (a task's joint indices) and the parameters.
    ///
    /// # Errors
    /// [`SolverError`] if the hierarchy is empty, a level's task does not fit the model, a
    /// velocity limit is not positive, the damping is negative, or `max_in_band` exceeds
    /// [`modes::MAX_IN_BAND_LIMIT`].
    pub fn new(
        model: Model,
        hierarchy: Hierarchy,
        params: SolverParams,
    ) -> Result<Self, SolverError> {
        let n = model.dof();
        if hierarchy.levels.is_empty() {
            return Err(SolverError::NoLevels);
        }
        if params.velocity_limits.len() != n {
            return Err(SolverError::VelocityLimitCount {
                given: params.velocity_limits.len(),
                joints: n,
            });
        }
        for (j, v) in params.velocity_limits.iter().enumerate() {
            if v.is_nan() || *v <= 0.0 {
                return Err(SolverError::VelocityLimit {
                    joint: model.joints[j].name.clone(),
                    value: *v,
                });
            }
        }
        if params.max_in_band > modes::MAX_IN_BAND_LIMIT {
            return Err(SolverError::MaxInBand {
                given: params.max_in_band,
                max: modes::MAX_IN_BAND_LIMIT,
            });
        }
        let d = params.damping;
        if !(d.max >= 0.0 && d.max.is_finite() && d.threshold >= 0.0 && d.threshold.is_finite()) {
            return Err(SolverError::Damping {
                max: d.max,
                threshold: d.threshold,
            });
        }
        let mut levels = Vec::with_capacity(hierarchy.levels.len());
        for level in &hierarchy.levels {
            level
                .task()
                .check(&model)
                .map_err(|source| LevelError::Task {
                    level: level.name().to_string(),
                    source,
                })?;
            let m = level.task().dim();
            levels.push(LevelWs {
                m,
                jac: DMatrix::zeros(m, n),
                jt: DMatrix::zeros(m, n),
                w: DMatrix::zeros(m, n),
                err: [0.0; MAX_ROWS],
                rate: [0.0; MAX_ROWS],
                xdot: [0.0; MAX_ROWS],
                own: DVector::zeros(n),
                prev_jac: DVector::from_element(n, f64::NAN),
                own_damped: [0.0; MAX_ROWS * MAX_ROWS],
                own_sigma_min: f64::NAN,
                scale: 0.0,
                damping: level.damping().unwrap_or(params.damping),
                sigma_min: f64::NAN,
                value: 0.0,
                band: Band::Free,
                kind: Kind::of(level.role()),
                idle: false,
            });
        }
        let nsb = hierarchy.set_based_count();
        let nl = hierarchy.levels.len();
        let mode_lists = (0..=params.max_in_band).map(modes::ordered_modes).collect();
        Ok(Self {
            data: model.data(),
            shared: Shared::for_tasks(&model, hierarchy.levels.iter().map(|l| l.task())),
            levels,
            p: DMatrix::identity(n, n),
            qdot: DVector::zeros(n),
            last_qdot: DVector::zeros(n),
            qdot_safety: DVector::zeros(n),
            band_list: Vec::with_capacity(nsb),
            inserted: vec![false; nl],
            was_active: vec![false; nl],
            mode_lists,
            sigma_min: f64::INFINITY,
            enabled: vec![true; nl],
            below_safety_cap: f64::INFINITY,
            probe: probe::Probe::new(&model, &hierarchy),
            model,
            hierarchy,
            params,
        })
    }

    /// A [`StepOutput`] sized for this solver.
    pub fn output(&self) -> StepOutput {
        let nl = self.hierarchy.levels.len();
        StepOutput {
            qdot: vec![0.0; self.model.dof()],
            value: vec![0.0; nl],
            error: vec![0.0; nl],
            active: vec![false; nl],
            in_band: vec![false; nl],
            mode: 0,
            in_band_count: 0,
            modes_tried: 0,
            scale: 1.0,
            min_singular_value: f64::INFINITY,
            level_min_singular_value: vec![f64::NAN; nl],
            tip: Isometry3::identity(),
            forced: None,
        }
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The hierarchy (levels with their current desired values).
    pub fn hierarchy(&self) -> &Hierarchy {
        &self.hierarchy
    }

    /// The parameters.
    pub fn params(&self) -> &SolverParams {
        &self.params
    }

    /// Kinematic data of the last step (tip pose, Jacobian).
    pub fn data(&self) -> &Data {
        &self.data
    }

    /// What the tasks share (see [`crate::task::Shared`]), to update between steps state that
    /// several tasks read, such as an obstacle set. The solver does not look inside.
    pub fn shared_mut(&mut self) -> &mut Shared {
        &mut self.shared
    }

    /// The live obstacles the distance tasks see (see [`Solver::shared_mut`] to replace them).
    pub fn obstacles(&self) -> &crate::collision::ObstacleSet {
        &self.shared.obstacles
    }

    /// Every scalar set-based level's σ, thresholds and Jacobian row at the last step, whether
    /// in its band or not: what the command's limits must keep inside the safety thresholds
    /// (the braking envelope of [`crate::controller`]). A level whose σ is not finite (a live
    /// obstacle task with no obstacle) is left out. Allocation-free.
    pub fn safety_rows(&self) -> impl Iterator<Item = SafetyRow<'_>> + '_ {
        self.levels.iter().enumerate().filter_map(|(k, ws)| {
            let Role::SetBased(t) = self.hierarchy.levels[k].role() else {
                return None;
            };
            (ws.m == 1 && ws.value.is_finite()).then(|| SafetyRow {
                level: k,
                value: ws.value,
                thresholds: t,
                jacobian: ws.jac.as_slice(),
            })
        })
    }

    /// Whether the set-based level `k` is curved (a distance, the manipulability: not a joint's
    /// own position), so that its σ along a path is not its tangent's and
    /// [`Solver::probe_ahead`] evaluates it.
    pub fn is_curved(&self, k: usize) -> bool {
        self.probe.probes(k)
    }

    /// An upper bound on how fast σ of level `k` can fall under joint rates `u`, where its row
    /// may not show it: for a distance task, the fastest any of its pairs can close
    /// ([`crate::task::distance::Distance::closing_speed_bound`]); 0 for every other task
    /// (its row is its rate). The braking envelope's look-ahead trigger. Allocation-free.
    pub fn closing_speed_bound(&self, k: usize, u: &[f64]) -> f64 {
        self.hierarchy
            .levels
            .get(k)
            .and_then(|l| l.task().as_distance())
            .map_or(0.0, |d| d.closing_speed_bound(&self.model, &self.data, u))
    }

    /// Whether any set-based level is curved.
    pub fn has_curved(&self) -> bool {
        !self.probe.is_empty()
    }

    /// Evaluate the curved set-based levels (distances, manipulability) at q + s·u, q the last
    /// step's configuration: the braking envelope's look-ahead along the uniform brake's path
    /// (`solver/probe.rs`). Read with [`Solver::probed`]. The step's own values, witness points
    /// and caches are left untouched. Allocation-free.
    pub fn probe_ahead(&mut self, u: &[f64], s: f64) {
        self.probe.evaluate(
            &self.model,
            &self.data,
            u,
            s,
            &mut self.shared.obstacles,
            &self.enabled,
        );
    }

    /// σ of level `k` at the configuration last probed; NaN if it is not curved or is disabled.
    pub fn probed(&self, k: usize) -> f64 {
        self.probe.value(k)
    }

    /// Index of the level named `name`.
    pub fn level_index(&self, name: &str) -> Option<usize> {
        self.hierarchy.index_of(name)
    }

    /// Set the desired value σ_d and feed-forward σ̇_d of an equality or optimization level: the
    /// level's task takes it ([`crate::task::Task::set_target`]); the solver does not look
    /// inside. Allocation-free on success.
    ///
    /// # Errors
    /// [`LevelError`] if there is no level `level`, or (allocating the level's name) it is
    /// set-based or its task refuses the target, which is then unchanged.
    pub fn set_target(
        &mut self,
        level: usize,
        target: Target,
        feedforward: &[f64],
    ) -> Result<(), LevelError> {
        let Some(l) = self.hierarchy.levels.get_mut(level) else {
            return Err(LevelError::NoLevel { index: level });
        };
        l.set_target(target, feedforward)
    }

    /// Switch an equality or optimization level on or off. Off, it is neither evaluated nor
    /// inserted (as an idle level: it adds nothing and takes nothing from the levels below), its
    /// error reads 0 and its value NaN. The controller uses it to put a joint-velocity task in
    /// the operational task's place while jogging. Set-based levels cannot be switched off:
    /// safety stays. Allocation-free.
    ///
    /// # Errors
    /// [`LevelError::NoLevel`] for no level `level`; [`LevelError::SetBasedOff`] for a
    /// set-based one.
    pub fn set_enabled(&mut self, level: usize, on: bool) -> Result<(), LevelError> {
        let Some(l) = self.hierarchy.levels.get(level) else {
            return Err(LevelError::NoLevel { index: level });
        };
        if matches!(l.role(), Role::SetBased(_)) {
            return Err(LevelError::SetBasedOff { index: level });
        }
        self.enabled[level] = on;
        Ok(())
    }

    /// Bound the joint speed of what the levels below the inserted safety tasks command (the
    /// r of q̇ = q̇_s + α r in [`saturate`]) to `speed` [rad/s or m/s], on top of the velocity
    /// limits; `f64::INFINITY` for no bound. The safety tasks keep the full limits. The node
    /// uses it for an idle arm's null-space motion (`idle_null_space: optimize`).
    pub fn cap_below_safety(&mut self, speed: f64) {
        self.below_safety_cap = if speed.is_nan() {
            f64::INFINITY
        } else {
            speed.abs()
        };
    }

    /// Whether level `level` is switched on ([`Solver::set_enabled`]).
    pub fn enabled(&self, level: usize) -> bool {
        self.enabled.get(level).copied().unwrap_or(false)
    }

    /// Let every equality level take its current value as desired at the next step.
    pub fn hold_current(&mut self) {
        for l in &mut self.hierarchy.levels {
            if matches!(l.role(), Role::Equality) {
                l.task_mut().hold_current();
            }
        }
    }

    /// Forget which set-based levels were active (for a restart from a new state).
    pub fn reset(&mut self) {
        self.was_active.fill(false);
        self.last_qdot.fill(0.0);
        for ws in &mut self.levels {
            ws.band = Band::Free;
            ws.prev_jac.fill(f64::NAN);
        }
    }

    /// One control step at configuration `q`: writes q̇ and diagnostics into `out`.
    /// Allocation-free (`tests/no_alloc.rs`).
    ///
    /// # Errors
    /// [`StepError`] for a q of the wrong length or with NaN/inf (nothing is computed; `out.qdot`
    /// is zeroed so a caller that publishes it anyway sends a safe command), or a non-finite result.
    pub fn step(&mut self, q: &[f64], out: &mut StepOutput) -> Result<(), StepError> {
        if let Err(e) = self.model.check_q(q) {
            out.qdot.fill(0.0);
            return Err(e);
        }
        forward_kinematics(&self.model, &mut self.data, q);
        self.probe.q.copy_from_slice(q);
        self.evaluate_levels(q);

        // Set-based levels in their band, priority order.
        self.band_list.clear();
        for (k, ws) in self.levels.iter().enumerate() {
            if ws.band != Band::Free {
                self.band_list.push(k);
            }
        }
        let k_search = self.band_list.len().min(self.params.max_in_band);

        let mut tried = 0;
        let mut accepted = 0u16;
        let mut scale = 1.0;
        // Disjoint field borrows: the mode list is read while the workspace is written.
        let modes = &self.mode_lists[k_search];
        for &mode in modes {
            tried += 1;
            // Which levels are in the hierarchy for this mode.
            for (k, ws) in self.levels.iter().enumerate() {
                self.inserted[k] = match self.hierarchy.levels[k].role() {
                    Role::SetBased(_) => ws.band != Band::Free,
                    _ => !ws.idle,
                };
            }
            for (b, &k) in self.band_list.iter().enumerate().take(k_search) {
                self.inserted[k] = mode & (1 << b) != 0;
            }
            compose(
                &mut self.levels,
                &self.inserted,
                &self.params,
                &mut self.p,
                &mut self.qdot,
                &mut self.qdot_safety,
                &mut self.sigma_min,
            );
            accepted = mode;
            // Rule 3 on the command as it will go out: saturated (the levels below the safety
            // tasks scaled first, which can turn a left-out task's σ̇ round).
            scale = saturate(
                &mut self.qdot,
                &self.qdot_safety,
                &self.params.velocity_limits,
                self.below_safety_cap,
            );
            if acceptable(
                &self.levels,
                &self.hierarchy,
                &self.band_list[..k_search],
                &self.inserted,
                &self.was_active,
                &self.qdot,
            ) {
                break;
            }
        }

        let mut finite = true;
        for (o, v) in out.qdot.iter_mut().zip(self.qdot.iter()) {
            *o = *v;
            finite &= o.is_finite();
        }
        if !finite {
            out.qdot.fill(0.0);
            return Err(StepError::NonFiniteOutput);
        }

        self.last_qdot.copy_from_slice(&out.qdot);
        out.mode = accepted;
        out.modes_tried = tried;
        out.in_band_count = self.band_list.len();
        out.scale = scale;
        out.min_singular_value = self.sigma_min;
        out.tip = self.data.tip;
        out.forced = self.forced_pass();
        for (k, ws) in self.levels.iter().enumerate() {
            let l = &self.hierarchy.levels[k];
            let active = self.inserted[k];
            out.active[k] = active;
            out.in_band[k] = ws.band != Band::Free;
            out.value[k] = if ws.m == 1 {
                ws.value
            } else {
                norm(&ws.err[..ws.m])
            };
            out.error[k] = if active { norm(&ws.err[..ws.m]) } else { 0.0 };
            out.level_min_singular_value[k] = if active { ws.sigma_min } else { f64::NAN };
            self.was_active[k] = active && matches!(l.role(), Role::SetBased(_));
        }
        Ok(())
    }

    /// The first inserted set-based level (priority order) past its safety threshold by more
    /// than 1 % of its activation band, with an inserted set-based level above it: the one
    /// whose Jacobian row is most aligned with its own forces it. Allocation-free.
    fn forced_pass(&self) -> Option<ForcedPass> {
        let row = |k: usize| self.levels[k].jac.as_slice();
        let cos = |a: &[f64], b: &[f64]| {
            let (ab, aa, bb) = a
                .iter()
                .zip(b)
                .fold((0.0, 0.0, 0.0), |(ab, aa, bb), (x, y)| {
                    (ab + x * y, aa + x * x, bb + y * y)
                });
            (ab / (aa * bb).sqrt()).abs()
        };
        for (k, ws) in self.levels.iter().enumerate() {
            if !(self.inserted[k] && ws.kind == Kind::SetBased && ws.m == 1) {
                continue;
            }
            let Role::SetBased(t) = self.hierarchy.levels[k].role() else {
                continue;
            };
            let side = match ws.band {
                Band::Lower => t.lower(),
                Band::Upper => t.upper(),
                Band::Free => None,
            };
            let Some(side) = side else { continue };
            let past = -t.margin_to_safety(ws.value);
            if past <= 0.01 * (side.activation - side.safety).abs() {
                continue;
            }
            let by = (0..k)
                .filter(|&j| {
                    self.inserted[j]
                        && self.levels[j].kind == Kind::SetBased
                        && self.levels[j].m == 1
                })
                .map(|j| (j, cos(row(j), row(k))))
                .filter(|(_, c)| c.is_finite())
                .max_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((by, _)) = by {
                return Some(ForcedPass { level: k, by, past });
            }
        }
        None
    }

    /// Step 2: values, Jacobians and errors of every level.
    fn evaluate_levels(&mut self, q: &[f64]) {
        self.shared.begin_step();
        let nsb = self.params.composition == Composition::Nsb;
        for ((level, ws), &on) in self
            .hierarchy
            .levels
            .iter_mut()
            .zip(self.levels.iter_mut())
            .zip(&self.enabled)
        {
            let m = ws.m;
            if !on {
                ws.err = [0.0; MAX_ROWS];
                ws.xdot = [0.0; MAX_ROWS];
                ws.value = f64::NAN;
                ws.idle = true;
                continue;
            }
            let mut ctx = Context {
                model: &self.model,
                data: &self.data,
                q,
                shared: &mut self.shared,
            };
            let mut rows = Rows {
                value: &mut ws.value,
                error: &mut ws.err[..m],
                rate: &mut ws.rate[..m],
                jacobian: &mut ws.jac,
            };
            level.task_mut().evaluate(&mut ctx, &mut rows);

            let previous = std::mem::replace(&mut ws.band, Band::Free);
            let set_based = if let Role::SetBased(t) = level.role() {
                ws.band = t.band_after(ws.value, previous);
                // Eq. (10): σ_d = the safety threshold of the band reached, σ̇_d = 0. Out of
                // its band the level is not inserted; its error is reported as 0.
                ws.err[0] = t.desired(ws.band).map_or(0.0, |sd| sd - ws.value);
                ws.rate[0] = curvature_drift(ws, &self.last_qdot, level.gain()[0] * t.band_width());
                ws.prev_jac.copy_from_slice(ws.jac.as_slice());
                true
            } else {
                false
            };
            // ẋ = σ̇_d + K σ̃ (eq. 4).
            ws.xdot = [0.0; MAX_ROWS];
            for (i, k) in level.gain().iter().enumerate() {
                ws.xdot[i] = ws.rate[i] + k * ws.err[i];
            }
            ws.idle = !set_based && ws.jac.iter().all(|v| *v == 0.0);
            let needed = if set_based {
                ws.band != Band::Free
            } else {
                !ws.idle
            };
            if (nsb || ws.kind == Kind::Optimization) && needed {
                dispatch_rows!(ws.m, own_velocity(ws));
            }
        }
    }
}

/// The feed-forward that holds an active set-based level at σ_s over a whole step, not only at
/// its start (its σ̇_d in eq. 10, which is 0 in continuous time).
///
/// A velocity command u held for a period moves σ by J u dt + ½ uᵀ∇²σ u dt². Along a curved σ
/// (a distance to the table while the hand slides along it, manipulability) the second term is
/// a drift eq. (10) alone answers only through its gain: with K = 2 and the Jaco²'s joints at
/// their velocity limits, the table task was held 1.8 mm past its safety threshold (issue 17).
/// With J̇ ≈ (J_k − J_{k−1})/dt and u ≈ q̇_{k−1}, the drift rate is ½ (J_k − J_{k−1}) q̇_{k−1};
/// its part towards the band's threshold is cancelled. Zero for a linear σ (a joint), at the
/// first step and on the side away from the threshold; bounded by `bound` (K times the band,
/// eq. 10's own velocity one band away), so that a jump of q cannot throw the task.
fn curvature_drift(ws: &LevelWs, last_qdot: &DVector<f64>, bound: f64) -> f64 {
    // (J_k − J_{k−1}) q̇_{k−1}; NaN at the first step, when J_{k−1} is not known yet.
    let drift: f64 = 0.5
        * ws.jac
            .iter()
            .zip(ws.prev_jac.iter())
            .zip(last_qdot.iter())
            .map(|((j, p), u)| (j - p) * u)
            .sum::<f64>();
    match ws.band {
        Band::Lower if drift < 0.0 => (-drift).min(bound),
        Band::Upper if drift > 0.0 => (-drift).max(-bound),
        // Free, away from the threshold, or NaN.
        _ => 0.0,
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Rule 3 of [`modes`]: no left-out in-band level is pushed outward by `qdot`.
fn acceptable(
    levels: &[LevelWs],
    hierarchy: &Hierarchy,
    searched: &[usize],
    inserted: &[bool],
    was_active: &[bool],
    qdot: &DVector<f64>,
) -> bool {
    for &k in searched {
        if inserted[k] {
            continue;
        }
        let Role::SetBased(t) = hierarchy.levels[k].role() else {
            continue;
        };
        // σ̇ = J_k q̇ (1 row).
        let jac = &levels[k].jac;
        let sigma_dot: f64 = (0..qdot.len()).map(|j| jac[(0, j)] * qdot[j]).sum();
        if t.pushes_outward(levels[k].band, sigma_dot, was_active[k]) {
            return false;
        }
    }
    true
}

/// Compose the levels marked `inserted` into `qdot` (see the module docs).
#[allow(clippy::too_many_arguments)]
fn compose(
    levels: &mut [LevelWs],
    inserted: &[bool],
    params: &SolverParams,
    p: &mut DMatrix<f64>,
    qdot: &mut DVector<f64>,
    qdot_safety: &mut DVector<f64>,
    sigma_min: &mut f64,
) {
    p.fill_with_identity();
    qdot.fill(0.0);
    qdot_safety.fill(0.0);
    *sigma_min = f64::INFINITY;
    // The projector after the last inserted level is never used: skip computing it.
    let last = inserted.iter().rposition(|&b| b);
    // Until the first projector update P = I, so J̃_k = J_k.
    let mut p_is_identity = true;
    let mut set_based_above = false;
    for (k, ws) in levels.iter_mut().enumerate() {
        if !inserted[k] {
            continue;
        }
        let update_p = Some(k) != last;
        let f = Fresh {
            composition: ws.kind.form(p_is_identity, set_based_above, params),
            update_p,
            p_is_identity,
        };
        let s = dispatch_rows!(ws.m, level_update(ws, f, p, qdot));
        ws.sigma_min = s;
        p_is_identity &= !update_p;
        set_based_above |= ws.kind == Kind::SetBased;
        if ws.kind == Kind::SetBased {
            qdot_safety.copy_from(qdot);
        }
        *sigma_min = sigma_min.min(s);
    }
}

/// Bring every |q̇_i| within its limit, the safety tasks first (step 4 of the module docs).
/// q̇ = q̇_s + r, with q̇_s the part down to the lowest inserted set-based level and r what the
/// levels below add in its null space. The largest α ≤ 1 with |q̇_s + α r| within the limits
/// scales r alone, so the tasks below slow down and the safety tasks keep their whole eq. (10)
/// velocity; only if q̇_s alone exceeds a limit is all of it scaled by one factor. Either way
/// each level's contribution keeps its direction, so the priorities are kept (the simplest form
/// of the saturation in the null space of Flacco, De Luca and Khatib, 2012, with two groups).
/// With no set-based level inserted q̇_s = 0 and this is the uniform scale α q̇.
///
/// Why not one uniform scale: a task whose σ is curved (a distance, manipulability), held at
/// σ_s while the pose task asks for 10 times the velocity limits, drifts past σ_s by the
/// curvature of each step, and a uniform scale of 0.13 took that share of its eq. (10)
/// correction too: the table was held 0.25 mm past its safety threshold (issue 17).
///
/// Returns the scale of the part below the safety tasks (1: no saturation), or, when the safety
/// tasks alone reach a limit, the factor that scales them (nothing below them moves then).
///
/// `cap` bounds the part below the safety tasks further, |α r_i| ≤ cap ([`Solver::cap_below_safety`]:
/// the null-space motion of an idle arm); the safety part keeps the velocity limits.
fn saturate(qdot: &mut DVector<f64>, qdot_safety: &DVector<f64>, limits: &[f64], cap: f64) -> f64 {
    let mut safe_scale: f64 = 1.0;
    for (v, lim) in qdot_safety.iter().zip(limits) {
        if v.abs() > *lim {
            safe_scale = safe_scale.min(lim / v.abs());
        }
    }
    if safe_scale < 1.0 {
        for (q, s) in qdot.iter_mut().zip(qdot_safety.iter()) {
            *q = s * safe_scale;
        }
        return safe_scale;
    }
    let mut alpha: f64 = 1.0;
    for ((q, s), lim) in qdot.iter().zip(qdot_safety.iter()).zip(limits) {
        let r = q - s;
        if q.abs() > *lim && r != 0.0 {
            let bound = if r > 0.0 { lim - s } else { -lim - s };
            alpha = alpha.min((bound / r).max(0.0));
        }
        if r.abs() > cap {
            alpha = alpha.min(cap / r.abs());
        }
    }
    if alpha < 1.0 {
        for (q, s) in qdot.iter_mut().zip(qdot_safety.iter()) {
            *q = s + alpha * (*q - s);
        }
    }
    alpha
}

/// A = B Bᵀ for an M×n column-major block.
#[inline]
fn gram<const M: usize>(b: &[f64]) -> SMatrix<f64, M, M>
where
    Const<M>: Dim,
{
    let mut a = SMatrix::<f64, M, M>::zeros();
    for col in b.chunks_exact(M) {
        for r in 0..M {
            for c in r..M {
                a[(r, c)] += col[r] * col[c];
            }
        }
    }
    for r in 0..M {
        for c in 0..r {
            a[(r, c)] = a[(c, r)];
        }
    }
    a
}

/// NSB, per step: each level's own velocity q̇_k = J_k# ẋ_k (eq. 4), which does not depend on
/// the mode, so the mode search reuses it.
fn own_velocity<const M: usize>(ws: &mut LevelWs)
where
    Const<M>: Dim,
    SMatrix<f64, M, M>: dls::SmallSymmetric,
{
    let damping = ws.damping;
    let jac = ws.jac.as_slice();
    let g = gram::<M>(jac);
    let a = ws.kind.damped(&g, damping);
    ws.own_damped[..M * M].copy_from_slice(a.damped.as_slice());
    ws.own_sigma_min = a.sigma_min;
    ws.scale = g.trace();
    let own = ws.own.as_mut_slice();
    own.fill(0.0);
    if let Some(ch) = dls::GramInverse::new(&g, &a, damping, ws.scale) {
        let mut y = SVector::<f64, M>::from_column_slice(&ws.xdot[..M]);
        ch.solve_mut(&mut y);
        for (o, col) in own.iter_mut().zip(jac.chunks_exact(M)) {
            *o = (0..M).map(|i| col[i] * y[i]).sum();
        }
    }
}

/// Per-level settings of one composition pass.
#[derive(Debug, Clone, Copy)]
struct Fresh {
    /// The form of this level ([`Kind::form`]): the solver's composition, the compensating
    /// (recursive) one, or for a twin NSB's.
    composition: Composition,
    /// Compute P_k (false for the last inserted level).
    update_p: bool,
    /// P_{k−1} = I (no level above was inserted).
    p_is_identity: bool,
}

/// One level of the composition; returns σ_min of J̃_k.
///
/// Matrices are column-major slices: column c of J (M×n) is `jac[c*M..(c+1)*M]`, column c of P
/// is `p[c*n..(c+1)*n]`. Written out rather than through nalgebra's dynamic `gemm`, which
/// allocates packing buffers (matrixmultiply) and costs more than it saves at these sizes.
#[inline]
fn level_update<const M: usize>(
    ws: &mut LevelWs,
    f: Fresh,
    p: &mut DMatrix<f64>,
    qdot: &mut DVector<f64>,
) -> f64
where
    Const<M>: Dim,
    SMatrix<f64, M, M>: dls::SmallSymmetric,
{
    let n = p.ncols();
    let pm = p.as_mut_slice();
    let jac = ws.jac.as_slice();
    let jt = ws.jt.as_mut_slice();
    // J̃ = J P; P is symmetric, so column c of J̃ is J · P[:, c].
    for (c, jt_col) in jt.chunks_exact_mut(M).enumerate() {
        let p_col = &pm[c * n..(c + 1) * n];
        let mut acc = [0.0; M];
        for (r, j_col) in jac.chunks_exact(M).enumerate() {
            let prc = p_col[r];
            for i in 0..M {
                acc[i] += j_col[i] * prc;
            }
        }
        jt_col.copy_from_slice(&acc);
    }
    let damping = ws.damping;
    let g = gram::<M>(jt);
    let a = if f.p_is_identity && f.composition == Composition::Nsb {
        // J̃ = J: computing q̇_k this step found its damping.
        dls::Damped {
            damped: SMatrix::<f64, M, M>::from_column_slice(&ws.own_damped[..M * M]),
            sigma_min: ws.own_sigma_min,
            any: ws.own_sigma_min < damping.threshold,
        }
    } else {
        ws.kind.damped(&g, damping)
    };
    let sigma_min = a.sigma_min;
    if f.composition == Composition::Recursive || ws.scale.is_nan() || ws.scale <= 0.0 {
        // tr(J Jᵀ), the scale of the exact path's truncation (NSB computed it with q̇_k).
        ws.scale = gram::<M>(jac).trace();
    }
    let Some(chol) = dls::GramInverse::new(&g, &a, damping, ws.scale) else {
        // Non-finite Jacobian: contribute nothing (the output check reports it).
        return 0.0;
    };
    let qd = qdot.as_mut_slice();
    // W = R J̃ column by column, with Rᵀ R = (J̃J̃ᵀ + Λ)⁻¹ (for the damped inverse R = L⁻¹, a
    // forward substitution): then J̃ᵀ(J̃J̃ᵀ + Λ)⁻¹ J̃ = Wᵀ W and J̃ᵀ(J̃J̃ᵀ + Λ)⁻¹ y = Wᵀ R y, half
    // the substitutions of solving with the full inverse per column.
    let w = ws.w.as_mut_slice();
    if f.update_p || f.composition == Composition::Recursive {
        for (w_col, jt_col) in w.chunks_exact_mut(M).zip(jt.chunks_exact(M)) {
            let mut col = SVector::<f64, M>::from_column_slice(jt_col);
            chol.whiten_mut(&mut col);
            w_col.copy_from_slice(col.as_slice());
        }
    }

    match f.composition {
        Composition::Recursive => {
            // q̇ += J̃ᵀ (J̃J̃ᵀ + Λ)⁻¹ (ẋ − J q̇) = Wᵀ R (ẋ − J q̇): the recursive form, in which each
            // level corrects what the levels above left of its own task (no numbered equation of
            // the paper; eq. 7 is the two-level NSB sum).
            let mut y = SVector::<f64, M>::from_column_slice(&ws.xdot[..M]);
            for (j_col, q) in jac.chunks_exact(M).zip(qd.iter()) {
                for i in 0..M {
                    y[i] -= j_col[i] * q;
                }
            }
            chol.whiten_mut(&mut y);
            for (q, w_col) in qd.iter_mut().zip(w.chunks_exact(M)) {
                *q += (0..M).map(|i| w_col[i] * y[i]).sum::<f64>();
            }
        }
        Composition::Nsb => {
            // q̇ += P q̇_k (eq. 8), with q̇_k from `own_velocity`.
            for (c, &v) in ws.own.iter().enumerate() {
                if v != 0.0 {
                    for (q, pv) in qd.iter_mut().zip(&pm[c * n..(c + 1) * n]) {
                        *q += pv * v;
                    }
                }
            }
        }
    }

    if f.update_p {
        // P ← P − J̃ᵀ(J̃J̃ᵀ + Λ)⁻¹J̃ = P − WᵀW (symmetric).
        for c in 0..n {
            let wc = &w[c * M..(c + 1) * M];
            for r in 0..=c {
                let wr = &w[r * M..(r + 1) * M];
                let d: f64 = (0..M).map(|i| wr[i] * wc[i]).sum();
                pm[c * n + r] -= d;
                if r != c {
                    pm[r * n + c] -= d;
                }
            }
        }
    }
    sigma_min
}
