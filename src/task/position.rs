//! End-effector position: σ = p (3 rows), J = the linear rows of the geometric Jacobian
//! (ṗ = J q̇), σ̃ = p_d − p, so that CLIK (eq. 4) is ṗ_ref = v_d + K (p_d − p).

use nalgebra::Vector3;

use super::{check_rate_len, wrong_target, Context, Kind, Rows, Target, TaskError};
use crate::model::Data;

/// The position task. Its target is p_d [m] and v_d [m/s].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Position {
    target: Option<Vector3<f64>>,
    velocity: [f64; 3],
}

const NAME: &str = "position";

impl Position {
    /// p_d, `None` while the task holds the position of the next step.
    pub fn target_position(&self) -> Option<Vector3<f64>> {
        self.target
    }
}

/// The position part of a target and of its rate (a 3-entry v, or the v of a 6-entry twist
/// given with a pose): shared with [`super::Pose`].
pub(super) fn position_part(
    task: &'static str,
    target: &Target,
    rate: &[f64],
) -> Result<(Vector3<f64>, [f64; 3]), TaskError> {
    let p = match target {
        Target::Pose(t) => t.translation.vector,
        Target::Position(p) => *p,
        other => return Err(wrong_target(task, "a pose or a position", other)),
    };
    if !p.iter().all(|v| v.is_finite()) {
        return Err(TaskError::NonFiniteTarget {
            task,
            target: *target,
        });
    }
    let v = match (target, rate.len()) {
        (Target::Pose(_), 6) => &rate[..3],
        _ => {
            check_rate_len(task, rate, 3)?;
            rate
        }
    };
    Ok((p, [v[0], v[1], v[2]]))
}

/// Write σ̃ = p_d − p and v_d into the first 3 entries (of this task's rows, or of the pose
/// task's). Allocation-free.
#[inline]
pub(super) fn write_rows(
    data: &Data,
    target: &Vector3<f64>,
    velocity: &[f64; 3],
    error: &mut [f64],
    rate: &mut [f64],
) {
    let e = target - data.tip.translation.vector;
    error[..3].copy_from_slice(e.as_slice());
    rate[..3].copy_from_slice(velocity);
}

impl Kind for Position {
    fn type_name(&self) -> &'static str {
        NAME
    }

    fn dim(&self) -> usize {
        3
    }

    fn set_target(&mut self, target: Target, rate: &[f64]) -> Result<(), TaskError> {
        let (p, v) = position_part(NAME, &target, rate)?;
        self.target = Some(p);
        self.velocity = v;
        Ok(())
    }

    fn target(&self) -> Option<Target> {
        self.target.map(Target::Position)
    }

    fn hold_current(&mut self) {
        *self = Self::default();
    }

    #[inline]
    fn evaluate(&mut self, ctx: &mut Context<'_>, out: &mut Rows<'_>) {
        let data = ctx.data;
        let target = *self.target.get_or_insert(data.tip.translation.vector);
        write_rows(data, &target, &self.velocity, out.error, out.rate);
        out.jacobian.copy_from(&data.jacobian.fixed_rows::<3>(0));
        *out.value = 0.0;
    }
}
