//! Tasks: what a task *is* — a differentiable map σ(q) with Jacobian J(q) = ∂σ/∂q (paper eq. 1) —
//! not how the hierarchy uses it (that is [`crate::hierarchy::Role`]).
//!
//! | task | σ(q) | rows | J(q) |
//! |---|---|---|---|
//! | `Position` | tip position p | 3 | linear rows of the geometric Jacobian |
//! | `Orientation` | tip orientation R | 3 | angular rows (ω = J q̇) |
//! | `Pose` | (p, R) | 6 | the geometric Jacobian |
//! | `JointPosition` | q_i (also the joint-limit task) | 1 | unit row e_iᵀ |
//! | `JointPositions` | (q_i, q_j, …), a joint-limit entry's twin | ≤ 8 | unit rows |
//! | `Manipulability` | w = sqrt(det(J Jᵀ)) of the pose or position Jacobian | 1 | ∂w/∂q |
//!
//! Frame tasks use the **plain geometric Jacobian** (as KDL, k and rapier), with the error
//! e = [p_d − p; log(R_d Rᵀ)] ([`crate::spatial`]). Their finite-difference test therefore checks
//! v = ṗ and ω = vee(Ṙ Rᵀ), not the derivative of the log. This keeps CLIK (eq. 4) exactly
//! the textbook law ẋ = ẋ_d + K e with ẋ = J q̇.

pub mod manipulability;

pub use manipulability::{Gradient, ManipulabilityRows};

use nalgebra::DMatrix;

use crate::model::{Data, Model};

/// A task type. An enum rather than a trait object: the set is closed, validation matches on it
/// exhaustively, and the hot path dispatches without a vtable.
#[derive(Debug, Clone, PartialEq)]
pub enum Task {
    /// End-effector position, 3 rows.
    Position,
    /// End-effector orientation, 3 rows.
    Orientation,
    /// End-effector position and orientation, 6 rows `[linear; angular]`.
    Pose,
    /// Position of joint `joint` (index in the model), 1 row. The joint-limit task is this task
    /// in the set-based role.
    JointPosition {
        /// Joint index.
        joint: usize,
    },
    /// Positions of a group of joints, one row each (at most [`crate::hierarchy::MAX_ROWS`]):
    /// the paper's single "joint optimization" level, the twin of a whole joint-limits entry.
    JointPositions {
        /// Joint indices, chain order.
        joints: Vec<usize>,
    },
    /// Yoshikawa's manipulability measure, 1 row.
    Manipulability {
        /// Which Jacobian the measure is taken of.
        rows: ManipulabilityRows,
        /// How ∂w/∂q is computed.
        gradient: Gradient,
    },
}

impl Task {
    /// Number of rows m: 1, 3 or 6, fixed for life.
    pub fn dim(&self) -> usize {
        match self {
            Task::Position | Task::Orientation => 3,
            Task::Pose => 6,
            Task::JointPosition { .. } | Task::Manipulability { .. } => 1,
            Task::JointPositions { joints } => joints.len(),
        }
    }

    /// True for the 1-row tasks that can be set-based.
    pub fn is_scalar(&self) -> bool {
        self.dim() == 1
    }

    /// Short type name as in the YAML.
    pub fn type_name(&self) -> &'static str {
        match self {
            Task::Position => "position",
            Task::Orientation => "orientation",
            Task::Pose => "pose",
            Task::JointPosition { .. } => "joint_position",
            Task::JointPositions { .. } => "joint_positions",
            Task::Manipulability { .. } => "manipulability",
        }
    }

    /// Write J(q) (dim × n) into `out` for the frame and joint tasks. Requires
    /// [`crate::model::forward_kinematics`] for this q. Manipulability is written by the solver
    /// from its per-step cache (see [`manipulability::Manipulability`]). Allocation-free.
    pub fn frame_jacobian_into(&self, data: &Data, out: &mut DMatrix<f64>) {
        match self {
            Task::Position => out.copy_from(&data.jacobian.fixed_rows::<3>(0)),
            Task::Orientation => out.copy_from(&data.jacobian.fixed_rows::<3>(3)),
            Task::Pose => out.copy_from(&data.jacobian),
            Task::JointPosition { joint } => {
                out.fill(0.0);
                out[(0, *joint)] = 1.0;
            }
            Task::JointPositions { joints } => {
                out.fill(0.0);
                for (row, &j) in joints.iter().enumerate() {
                    out[(row, j)] = 1.0;
                }
            }
            Task::Manipulability { .. } => {}
        }
    }

    /// A human-readable description for `setik check`.
    pub fn describe(&self, model: &Model) -> String {
        match self {
            Task::JointPosition { joint } => {
                format!("joint_position({})", model.joints[*joint].name)
            }
            Task::JointPositions { joints } => format!(
                "joint_positions({})",
                joints
                    .iter()
                    .map(|&j| model.joints[j].name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            Task::Manipulability { rows, gradient } => {
                format!(
                    "manipulability({}, gradient {})",
                    rows.name(),
                    gradient.name()
                )
            }
            other => format!("{}({})", other.type_name(), model.tip),
        }
    }
}
