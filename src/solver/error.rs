//! Why a solver cannot be built: [`SolverError`], from [`super::Solver::new`] at setup, which
//! may allocate and names the thing, its value and what is allowed. The real-time step's
//! [`super::StepError`] is apart (`step_error.rs`), for the reason mini-redis keeps boxed
//! errors off its hot path, and because the model's `check_q` returns it: it imports nothing.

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
