//! End-effector orientation: σ = R (3 rows), J = the angular rows of the geometric Jacobian
//! (ω = J q̇), σ̃ = log(R_d Rᵀ) as a rotation vector ([`crate::spatial::orientation_error`]), so
//! that CLIK (eq. 4) is ω_ref = ω_d + K log(R_d Rᵀ).

use nalgebra::UnitQuaternion;

use super::{check_rate_len, wrong_target, Context, Kind, Rows, Target, TaskError};
use crate::model::Data;
use crate::spatial::orientation_error;

/// The orientation task. Its target is R_d and ω_d [rad/s].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Orientation {
    target: Option<UnitQuaternion<f64>>,
    angular_velocity: [f64; 3],
}

const NAME: &str = "orientation";

impl Orientation {
    /// R_d, `None` while the task holds the orientation of the next step.
    pub fn target_orientation(&self) -> Option<UnitQuaternion<f64>> {
        self.target
    }
}

/// The orientation part of a target and of its rate (a 3-entry ω, or the ω of a 6-entry twist
/// given with a pose): shared with [`super::Pose`].
pub(super) fn orientation_part(
    task: &'static str,
    target: &Target,
    rate: &[f64],
) -> Result<(UnitQuaternion<f64>, [f64; 3]), TaskError> {
    let r = match target {
        Target::Pose(t) => t.rotation,
        Target::Orientation(r) => *r,
        other => return Err(wrong_target(task, "a pose or an orientation", other)),
    };
    if !r.coords.iter().all(|v| v.is_finite()) {
        return Err(TaskError::NonFiniteTarget {
            task,
            target: *target,
        });
    }
    let w = match (target, rate.len()) {
        (Target::Pose(_), 6) => &rate[3..],
        _ => {
            check_rate_len(task, rate, 3)?;
            rate
        }
    };
    Ok((r, [w[0], w[1], w[2]]))
}

/// Write σ̃ = log(R_d Rᵀ) and ω_d into the first 3 entries (of this task's rows, or of the last
/// 3 of the pose task's). Allocation-free.
#[inline]
pub(super) fn write_rows(
    data: &Data,
    target: &UnitQuaternion<f64>,
    angular_velocity: &[f64; 3],
    error: &mut [f64],
    rate: &mut [f64],
) {
    let e = orientation_error(target, &data.tip.rotation);
    error[..3].copy_from_slice(e.as_slice());
    rate[..3].copy_from_slice(angular_velocity);
}

impl Kind for Orientation {
    fn type_name(&self) -> &'static str {
        NAME
    }

    fn dim(&self) -> usize {
        3
    }

    fn set_target(&mut self, target: Target, rate: &[f64]) -> Result<(), TaskError> {
        let (r, w) = orientation_part(NAME, &target, rate)?;
        self.target = Some(r);
        self.angular_velocity = w;
        Ok(())
    }

    fn target(&self) -> Option<Target> {
        self.target.map(Target::Orientation)
    }

    fn hold_current(&mut self) {
        *self = Self::default();
    }

    #[inline]
    fn evaluate(&mut self, ctx: &mut Context<'_>, out: &mut Rows<'_>) {
        let data = ctx.data;
        let target = *self.target.get_or_insert(data.tip.rotation);
        write_rows(data, &target, &self.angular_velocity, out.error, out.rate);
        out.jacobian.copy_from(&data.jacobian.fixed_rows::<3>(3));
        *out.value = 0.0;
    }
}
