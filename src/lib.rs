//! # setik — set-based multi-task priority inverse kinematics
//!
//! A velocity-level IK controller after Di Lillo, Chiaverini and Antonelli, *Handling robot
//! constraints within a Set-Based Multi-Task Priority Inverse Kinematics Framework* (2019): equality
//! tasks tracked by CLIK, set-based safety tasks (joint limits, manipulability) that enter the
//! hierarchy only at their activation thresholds, and one low-priority optimization *twin* per
//! safety task that keeps it away from its limits so that it activates less and the operational
//! task tracks better.
//!
//! ## Architecture
//! A pure core, no clock, logging or ROS:
//! - [`model`]: the serial chain from a URDF ([`Model`], immutable) and its scratch ([`Data`]);
//!   forward kinematics, geometric Jacobian and its derivative.
//! - [`task`]: what a task is: σ(q), J(q) and its target σ_d, σ̇_d ([`Task`], [`Target`]). Each
//!   kind is a struct in its own file that owns its target and has one evaluation writing σ,
//!   σ̃ and the Jacobian rows into the solver's buffers ([`task::Kind`]).
//! - [`set_based`]: thresholds and the activation logic of eqs. (10)–(12).
//! - [`hierarchy`]: ordered levels, each a task in a [`Role`]; a [`Level`] is valid by
//!   construction ([`Level::new`]).
//! - [`solver`]: [`Solver::new`] allocates, [`Solver::step`] does not. It keeps band → mode
//!   search → composition → saturation and names no task kind.
//! - [`numeric`]: the damped inverse ([`numeric::dls`]), a leaf that `task`, `hierarchy` and
//!   `solver` use without importing each other.
//! - [`config`]: YAML → validated [`config::Config`] (model, hierarchy, parameters), and the
//!   waypoint file format ([`config::waypoints`]).
//! - [`trajectory`]: waypoints and speed limits → σ_d(t), σ̇_d(t) for the operational task.
//! - [`frames`]: a tf2-like transform buffer, for goals and obstacles given in other frames.
//!
//! ## Glossary (the paper's vocabulary)
//! - **σ, σ_d, σ̃ = σ_d − σ**: task value, desired value, error. **J** = ∂σ/∂q (eq. 1).
//! - **level**: one entry of the hierarchy; index 0 has the highest priority.
//! - **equality task**: driven to σ_d by CLIK, q̇ = J#(σ̇_d + K σ̃) (eq. 4).
//! - **set-based task**: a scalar task to be kept in a valid set, with physical thresholds
//!   σ_m, σ_M, safety thresholds σ_s,l, σ_s,u and activation thresholds σ_a = σ_s ± ε.
//! - **activation band**: σ ≤ σ_a,l or σ ≥ σ_a,u; only there can a set-based task be **active**
//!   (inserted as an equality task with σ_d = σ_s, eq. 10); it is deactivated by eqs. (11)–(12).
//! - **mode**: which of the in-band set-based tasks are inserted (Moe et al. 2016).
//! - **optimization task / twin**: an equality task at the lowest priorities; the twin of a
//!   safety task has the desired value of §III (mid-point, or beyond the range).
//! - **N, P**: null-space projector of the augmented Jacobian of the levels above (eq. 9).
//! - **NSB**: the composition q̇ = q̇_1 + N_1^A q̇_2 + … (eq. 8).
//!
//! Equation numbers follow the paper's numbered equations in order: (1) differential kinematics,
//! (4) redundant CLIK, (5) pseudo-inverse, (8) NSB, (9) augmented Jacobian, (10) set-based desired
//! value, (11)–(12) deactivation conditions.

pub mod collision;
pub mod config;
pub mod controller;
pub mod error;
pub mod frames;
pub mod hierarchy;
pub mod init;
pub mod model;
pub mod numeric;
pub mod ros;
pub mod servo;
pub mod set_based;
pub mod sim;
pub mod simulation;
pub mod solver;
pub mod spatial;
pub mod task;
pub mod trajectory;

pub use config::ConfigError;
pub use error::{Error, Result};
pub use hierarchy::{Hierarchy, Level, LevelError, Role};
pub use model::ModelError;
pub use model::{Data, Model};
pub use solver::{Composition, Solver, SolverParams, StepOutput};
pub use solver::{SolverError, StepError};
pub use task::{Target, Task, TaskError};
