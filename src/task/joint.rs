//! Joint tasks: σ = q_i (one joint, 1 row: the joint-limit task in the set-based role) or
//! σ = (q_i, q_j, …) (a group, one row each: the paper's "joint optimization" twin of a whole
//! joint-limits entry). J is made of unit rows e_iᵀ, σ̃ = q_d − q.

use super::{
    check_joint, check_rate_len, scalar_target_methods, wrong_target, Context, Kind, Rows,
    ScalarTarget, Target, TaskError, MAX_ROWS,
};
use crate::model::Model;

/// The position of one joint.
#[derive(Debug, Clone, PartialEq)]
pub struct JointPosition {
    joint: usize,
    target: ScalarTarget,
}

impl JointPosition {
    /// The position of joint `joint` (index in the model), holding its current value.
    pub fn new(joint: usize) -> Self {
        Self {
            joint,
            target: ScalarTarget::default(),
        }
    }

    /// The joint's index in the model.
    pub fn joint(&self) -> usize {
        self.joint
    }
}

/// q_j, or NaN for an index the model does not have (a task [`Kind::check`] refused); NaN makes
/// the solver's output check report it instead of indexing out of bounds.
fn q_of(ctx: &Context<'_>, joint: usize) -> f64 {
    ctx.q.get(joint).copied().unwrap_or(f64::NAN)
}

/// J = unit rows: row r is e_{joints[r]}ᵀ.
#[inline]
fn unit_rows(joints: impl Iterator<Item = usize>, rows: &mut Rows<'_>) {
    rows.jacobian.fill(0.0);
    let n = rows.jacobian.ncols();
    for (r, j) in joints.enumerate() {
        if j < n {
            rows.jacobian[(r, j)] = 1.0;
        }
    }
}

impl Kind for JointPosition {
    fn type_name(&self) -> &'static str {
        "joint_position"
    }

    fn dim(&self) -> usize {
        1
    }

    fn joint(&self) -> Option<usize> {
        Some(self.joint)
    }

    fn describe(&self, model: &Model) -> String {
        let name = model
            .joints
            .get(self.joint)
            .map_or("?", |j| j.name.as_str());
        format!("joint_position({name})")
    }

    fn check(&self, model: &Model) -> Result<(), TaskError> {
        check_joint(self.joint, model)
    }

    scalar_target_methods!();

    #[inline]
    fn evaluate(&mut self, ctx: &mut Context<'_>, out: &mut Rows<'_>) {
        self.target.write(q_of(ctx, self.joint), out);
        unit_rows(std::iter::once(self.joint), out);
    }
}

/// The positions of a group of joints, one row each.
#[derive(Debug, Clone, PartialEq)]
pub struct JointPositions {
    joints: Vec<usize>,
    target: Option<[f64; MAX_ROWS]>,
    rate: [f64; MAX_ROWS],
}

impl JointPositions {
    /// The positions of `joints` (indices in the model, 1 to [`MAX_ROWS`] of them, each once),
    /// holding their current values.
    pub fn new(joints: Vec<usize>) -> Self {
        Self {
            joints,
            target: None,
            rate: [0.0; MAX_ROWS],
        }
    }

    /// The joints' indices in the model, one per row.
    pub fn joints(&self) -> &[usize] {
        &self.joints
    }
}

impl Kind for JointPositions {
    fn type_name(&self) -> &'static str {
        "joint_positions"
    }

    fn dim(&self) -> usize {
        self.joints.len()
    }

    fn describe(&self, model: &Model) -> String {
        let names: Vec<&str> = self
            .joints
            .iter()
            .map(|&j| model.joints.get(j).map_or("?", |j| j.name.as_str()))
            .collect();
        format!("joint_positions({})", names.join(", "))
    }

    fn check(&self, model: &Model) -> Result<(), TaskError> {
        let rows = self.joints.len();
        if rows == 0 || rows > MAX_ROWS {
            return Err(TaskError::Rows {
                task: self.type_name(),
                rows,
            });
        }
        for (r, &j) in self.joints.iter().enumerate() {
            check_joint(j, model)?;
            if self.joints[..r].contains(&j) {
                return Err(TaskError::RepeatedJoint { joint: j });
            }
        }
        Ok(())
    }

    fn set_target(&mut self, target: Target, rate: &[f64]) -> Result<(), TaskError> {
        let m = self.dim().min(MAX_ROWS);
        let Target::Joints(v) = target else {
            return Err(wrong_target(self.type_name(), "joint values", &target));
        };
        if !v[..m].iter().all(|x| x.is_finite()) {
            return Err(TaskError::NonFiniteTarget {
                task: self.type_name(),
                target,
            });
        }
        check_rate_len(self.type_name(), rate, m)?;
        let mut d = [0.0; MAX_ROWS];
        d[..m].copy_from_slice(&v[..m]);
        self.target = Some(d);
        self.rate = [0.0; MAX_ROWS];
        self.rate[..m].copy_from_slice(rate);
        Ok(())
    }

    fn target(&self) -> Option<Target> {
        self.target.map(Target::Joints)
    }

    fn hold_current(&mut self) {
        self.target = None;
        self.rate = [0.0; MAX_ROWS];
    }

    #[inline]
    fn evaluate(&mut self, ctx: &mut Context<'_>, out: &mut Rows<'_>) {
        let target = self.target.get_or_insert_with(|| {
            let mut d = [0.0; MAX_ROWS];
            for (d, &j) in d.iter_mut().zip(&self.joints) {
                *d = q_of(ctx, j);
            }
            d
        });
        for (r, &j) in self.joints.iter().enumerate().take(MAX_ROWS) {
            out.error[r] = target[r] - q_of(ctx, j);
            out.rate[r] = self.rate[r];
        }
        // σ of a 1-row group is its joint's position; a larger group reports ‖σ̃‖.
        *out.value = match self.joints.as_slice() {
            [j] => q_of(ctx, *j),
            _ => 0.0,
        };
        unit_rows(self.joints.iter().copied(), out);
    }
}
