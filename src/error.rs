//! The library's setup error, [`Error`]: one variant per module that can refuse its input, each
//! keeping that module's own error with its data (the thing, its value and what is allowed).
//!
//! Each module owns its errors ([`ModelError`] in `model`, [`ConfigError`] in `config`,
//! [`LevelError`] in `hierarchy`, [`SolverError`] and the allocation-free, `Copy`
//! [`crate::StepError`] of the real-time step in `solver`, [`crate::TaskError`] in `task`), and
//! none of them imports this file: it sits above them all, so that gathering them here makes no
//! import circle.

use crate::config::ConfigError;
use crate::hierarchy::LevelError;
use crate::model::ModelError;
use crate::solver::SolverError;

/// Any setup error of the library.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The URDF does not make the chain.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The configuration is refused.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A level cannot be built or refuses a target.
    #[error(transparent)]
    Level(#[from] LevelError),
    /// The solver cannot be built.
    #[error(transparent)]
    Solver(#[from] SolverError),
    /// The hierarchy has no frame task for the goals and twists to drive.
    #[error("the hierarchy has no equality position/orientation/pose level for the goals")]
    NoOperationalTask,
    /// A recording replayed on a configuration of another chain.
    #[error("the recording is of a {recorded}-joint chain; {config} has {joints} joints")]
    RecordingChain {
        /// The recorded chain's joints.
        recorded: usize,
        /// The configuration's source.
        config: String,
        /// Its chain's joints.
        joints: usize,
    },
    /// A file could not be read.
    #[error("cannot read {path}: {message}")]
    Io {
        /// The path.
        path: String,
        /// The OS error.
        message: String,
    },
}

/// Result alias for setup code.
pub type Result<T, E = Error> = std::result::Result<T, E>;
