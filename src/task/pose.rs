//! End-effector pose: σ = (p, R) (6 rows `[linear; angular]`), J = the geometric Jacobian,
//! σ̃ = [p_d − p; log(R_d Rᵀ)]: the position and orientation tasks stacked, so its error is
//! theirs ([`super::position`], [`super::orientation`]).

use nalgebra::Isometry3;

use super::orientation::{self, orientation_part};
use super::position::{self, position_part};
use super::{check_rate_len, Context, Kind, Rows, Target, TaskError};

/// The pose task. Its target is a tip pose and a twist `[v; ω]` [m/s; rad/s].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Pose {
    target: Option<Isometry3<f64>>,
    velocity: [f64; 3],
    angular_velocity: [f64; 3],
}

const NAME: &str = "pose";

impl Pose {
    /// The desired tip pose, `None` while the task holds the pose of the next step.
    pub fn target_pose(&self) -> Option<Isometry3<f64>> {
        self.target
    }
}

impl Kind for Pose {
    fn type_name(&self) -> &'static str {
        NAME
    }

    fn dim(&self) -> usize {
        6
    }

    fn set_target(&mut self, target: Target, rate: &[f64]) -> Result<(), TaskError> {
        let Target::Pose(t) = target else {
            return Err(super::wrong_target(NAME, "a pose", &target));
        };
        check_rate_len(NAME, rate, 6)?;
        let (_, v) = position_part(NAME, &target, rate)?;
        let (_, w) = orientation_part(NAME, &target, rate)?;
        self.target = Some(t);
        self.velocity = v;
        self.angular_velocity = w;
        Ok(())
    }

    fn target(&self) -> Option<Target> {
        self.target.map(Target::Pose)
    }

    fn hold_current(&mut self) {
        *self = Self::default();
    }

    #[inline]
    fn evaluate(&mut self, ctx: &mut Context<'_>, out: &mut Rows<'_>) {
        let data = ctx.data;
        let target = *self.target.get_or_insert(data.tip);
        let (e_p, e_o) = out.error.split_at_mut(3);
        let (r_p, r_o) = out.rate.split_at_mut(3);
        position::write_rows(data, &target.translation.vector, &self.velocity, e_p, r_p);
        orientation::write_rows(data, &target.rotation, &self.angular_velocity, e_o, r_o);
        out.jacobian.copy_from(&data.jacobian);
        *out.value = 0.0;
    }
}
