//! The error of the real-time step, [`StepError`]: returned by the allocation-free
//! [`super::Solver::step`] (and the model's `check_q`), so it is `Copy`, holds only numbers, and
//! imports nothing of the crate.

use std::fmt;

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
