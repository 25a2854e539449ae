//! The task hierarchy: an ordered list of levels, index 0 the highest priority, each one task in
//! one role.
//!
//! The paper's recommended shape (§III, its Fig. 2) is: safety tasks as set-based levels on top,
//! the operational task in the middle, and one optimization "twin" per safety task at the bottom.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};

use crate::numeric::dls::Damping;
use crate::set_based::Thresholds;

/// Most rows a level may have (the 6-D pose, or a group of up to 8 joints).
pub const MAX_ROWS: usize = 8;
use crate::task::Task;

/// The desired value of an equality or optimization level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Desired {
    /// Not set yet: the solver takes the current value at the next step (no jump at start).
    HoldCurrent,
    /// Desired tip position [m] (position task).
    Position(Vector3<f64>),
    /// Desired tip orientation (orientation task).
    Orientation(UnitQuaternion<f64>),
    /// Desired tip pose (pose task).
    Pose(Isometry3<f64>),
    /// Desired scalar (joint position [rad or m], manipulability).
    Scalar(f64),
    /// Desired positions of a group of joints (the first `task.dim()` entries) [rad or m].
    Joints([f64; MAX_ROWS]),
}

/// How the hierarchy uses a level's task.
#[derive(Debug, Clone, PartialEq)]
pub enum Role {
    /// CLIK, eq. (4): reference ẋ = σ̇_d + K σ̃, σ̃ = σ_d − σ.
    Equality,
    /// Set-based (§II): out of the hierarchy while σ is between its activation thresholds; in it,
    /// with σ_d the safety threshold (eq. 10), until eqs. (11)–(12) let it go.
    SetBased(Thresholds),
    /// Optimization (§III): an equality task at low priority whose desired value pushes the task
    /// away from its limits. `twin_of` names the set-based level it serves, if any.
    Optimization {
        /// Index of the set-based level this level is the twin of.
        twin_of: Option<usize>,
    },
}

impl Role {
    /// YAML name.
    pub fn name(&self) -> &'static str {
        match self {
            Role::Equality => "equality",
            Role::SetBased(_) => "set_based",
            Role::Optimization { .. } => "optimization",
        }
    }
}

/// One level of the hierarchy.
#[derive(Debug, Clone)]
pub struct Level {
    /// Unique name (the YAML `name`, with `/<joint>` for expanded joint limits and `/twin` for twins).
    pub name: String,
    /// What the task is.
    pub task: Task,
    /// How it is used.
    pub role: Role,
    /// Diagonal gain K per row [1/s]; only the first `task.dim()` entries are used.
    pub gain: [f64; MAX_ROWS],
    /// Desired value σ_d (equality and optimization levels; ignored by set-based ones).
    pub desired: Desired,
    /// Feed-forward σ̇_d per row ([m/s; rad/s] for frame tasks), first `task.dim()` entries used.
    pub feedforward: [f64; MAX_ROWS],
    /// This level's own damping (λ_max, ε), overriding the solver's: a task whose Jacobian is
    /// small by nature (a manipulability gradient of a few 1e-2) needs a smaller ε, or it is
    /// damped, and leaks, all the time.
    pub damping: Option<Damping>,
}

impl Level {
    /// A level with a uniform gain and no feed-forward, holding its current value.
    pub fn new(name: impl Into<String>, task: Task, role: Role, gain: f64) -> Self {
        Self {
            name: name.into(),
            task,
            role,
            gain: [gain; MAX_ROWS],
            desired: Desired::HoldCurrent,
            feedforward: [0.0; MAX_ROWS],
            damping: None,
        }
    }

    /// Builder: set the desired value.
    pub fn with_desired(mut self, desired: Desired) -> Self {
        self.desired = desired;
        self
    }

    /// The set-based thresholds, for set-based levels.
    pub fn thresholds(&self) -> Option<&Thresholds> {
        match &self.role {
            Role::SetBased(t) => Some(t),
            _ => None,
        }
    }
}

/// An ordered list of levels; index 0 is the highest priority.
#[derive(Debug, Clone, Default)]
pub struct Hierarchy {
    /// The levels, highest priority first.
    pub levels: Vec<Level>,
}

impl Hierarchy {
    /// Index of the level named `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.levels.iter().position(|l| l.name == name)
    }

    /// Number of set-based levels.
    pub fn set_based_count(&self) -> usize {
        self.levels
            .iter()
            .filter(|l| matches!(l.role, Role::SetBased(_)))
            .count()
    }
}
