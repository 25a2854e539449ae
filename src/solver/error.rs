//! The solver's errors. Two kinds, for the reason mini-redis keeps boxed errors off its hot path:
//! - [`SolverError`], from [`super::Solver::new`] at setup, may allocate and names the thing,
//!   its value and what is allowed;
//! - [`StepError`] is returned by the allocation-free [`super::Solver::step`], so it is `Copy`
//!   and holds only numbers.

use std::fmt;

use crate::hierarchy::LevelError;

/// Why a solver cannot be built from a model, a hierarchy and parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SolverError {
    /// An empty hierarchy.
    #[error("the hierarchy has no level")]
    NoLevels,
    /// Not one velocity limit per joint.
    #[error("{given} velocity limits given for {joints} joints")]
    VelocityLimitCount {
        /// Limits given.
        given: usize,
        /// The model's joints.
        joints: usize,
    },
    /// A velocity limit that is not > 0.
    #[error("velocity limit of joint {joint} is {value}; it must be > 0 (or inf for none)")]
    VelocityLimit {
        /// The joint's name.
        joint: String,
        /// The limit given.
        value: f64,
    },
    /// More set-based tasks in the mode search than the modes' bit set holds.
    #[error("max_in_band = {given}; at most {max} (2^{max} modes per step)")]
    MaxInBand {
        /// The value given.
        given: usize,
        /// The largest allowed.
        max: usize,
    },
    /// The solver's damping negative or not finite.
    #[error("damping max = {max}, threshold = {threshold}: both must be finite and ≥ 0")]
    Damping {
        /// λ_max.
        max: f64,
        /// ε.
        threshold: f64,
    },
    /// A level whose task does not fit the model.
    #[error(transparent)]
    Level(#[from] LevelError),
}

/// Errors of the real-time step. `Copy`, allocation-free; the caller publishes a zero command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum StepError {
    /// The joint position vector has the wrong length.
    InputLen {
        /// The model's number of joints.
        expected: usize,
        /// What was given.
        got: usize,
    },
    /// Joint `joint` (index in the model) is NaN or infinite.
    NonFinite {
        /// Index of the joint in the model.
        joint: usize,
    },
    /// A computed joint velocity was not finite (should not happen; reported rather than used).
    NonFiniteOutput,
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepError::InputLen { expected, got } => write!(
                f,
                "joint position vector has {got} entries; the model has {expected} joints"
            ),
            StepError::NonFinite { joint } => {
                write!(f, "joint position {joint} is NaN or infinite")
            }
            StepError::NonFiniteOutput => write!(f, "solver produced a non-finite joint velocity"),
        }
    }
}

impl std::error::Error for StepError {}
