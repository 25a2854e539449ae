//! The orientation cone: σ = θ, the angle between a tool axis fixed to the tip and a direction
//! fixed in the base frame (1 row). Set-based with an upper threshold it keeps the axis inside a
//! cone round the direction: a cup kept upright, a camera kept looking down. Its twin drives θ
//! towards 0, the axis onto the direction (the paper's optimization role, §III).
//!
//! With a = R a_tip the axis in the base frame and d the direction, cos θ = aᵀd, and
//! ȧ = ω × a gives d(cos θ)/dt = (ω × a)ᵀd = ωᵀ(a × d). Since |a × d| = sin θ,
//!
//!   θ̇ = −ûᵀ ω,  û = (a × d)/|a × d|,  so  J = −ûᵀ J_ω
//!
//! (J_ω the angular rows of the geometric Jacobian): the rotation about û tilts the axis away
//! from d, and rotations about a or d leave θ as it is, which is the freedom the operational task
//! keeps while the cone holds it (eq. 10 takes only this row). θ is computed as
//! atan2(|a × d|, aᵀd), accurate at every angle, where acos loses half its digits near 0.
//!
//! At θ = 0 and θ = π the angle is not differentiable (the cone's apex and its opposite): û has
//! no direction. There the row is zero, so the task asks nothing. An upper threshold is far from
//! both; a twin that has brought θ to 0 has nothing left to do, and its error is 0 there too.

use nalgebra::{Unit, Vector3};

use super::{scalar_target_methods, Context, Kind, Rows, ScalarTarget, Target, TaskError};
use crate::model::Model;

/// Below this |a × d| (sin θ) the row is zero: 10⁻¹² rad of θ from the apex or its opposite,
/// where û would be rounding.
const APEX: f64 = 1e-12;

/// The angle [rad] between the tip's `axis` and the base frame's `direction`.
#[derive(Debug, Clone, PartialEq)]
pub struct OrientationCone {
    axis: Unit<Vector3<f64>>,
    direction: Unit<Vector3<f64>>,
    target: ScalarTarget,
}

impl OrientationCone {
    /// The angle between `axis` (in the tip frame) and `direction` (in the base frame), holding
    /// its current value.
    pub fn new(axis: Unit<Vector3<f64>>, direction: Unit<Vector3<f64>>) -> Self {
        Self {
            axis,
            direction,
            target: ScalarTarget::default(),
        }
    }

    /// The tool axis, in the tip frame.
    pub fn axis(&self) -> Unit<Vector3<f64>> {
        self.axis
    }

    /// The cone's direction, in the base frame.
    pub fn direction(&self) -> Unit<Vector3<f64>> {
        self.direction
    }

    /// θ [rad] at a tip rotation `base_from_tip`: the angle the task's σ is.
    pub fn angle(&self, base_from_tip: &nalgebra::UnitQuaternion<f64>) -> f64 {
        let a = base_from_tip * self.axis.into_inner();
        a.cross(&self.direction)
            .norm()
            .atan2(a.dot(&self.direction))
    }
}

impl Kind for OrientationCone {
    fn type_name(&self) -> &'static str {
        "orientation_cone"
    }

    fn dim(&self) -> usize {
        1
    }

    fn describe(&self, model: &Model) -> String {
        let (a, d) = (self.axis, self.direction);
        format!(
            "orientation_cone({} axis [{:.3}, {:.3}, {:.3}] from base direction [{:.3}, {:.3}, {:.3}])",
            model.tip, a.x, a.y, a.z, d.x, d.y, d.z
        )
    }

    scalar_target_methods!();

    #[inline]
    fn evaluate(&mut self, ctx: &mut Context<'_>, out: &mut Rows<'_>) {
        let a = ctx.data.tip.rotation * self.axis.into_inner();
        let c = a.cross(&self.direction);
        let s = c.norm();
        let theta = s.atan2(a.dot(&self.direction));
        let j_omega = ctx.data.jacobian.fixed_rows::<3>(3);
        if s > APEX {
            let u = c / s;
            for (col, out) in j_omega.column_iter().zip(out.jacobian.iter_mut()) {
                *out = -u.dot(&col);
            }
        } else {
            out.jacobian.fill(0.0);
        }
        self.target.write(theta, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    #[test]
    fn the_angle_is_the_one_between_the_rotated_axis_and_the_direction() {
        let cone = OrientationCone::new(Vector3::z_axis(), -Vector3::z_axis());
        // The tip's z axis pointing down: the apex.
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        assert!(cone.angle(&down).abs() < 1e-15);
        // Tilted 0.3 rad from down about any horizontal axis.
        for axis in [Vector3::x_axis(), Vector3::y_axis()] {
            let tilt = UnitQuaternion::from_axis_angle(&axis, 0.3) * down;
            assert!((cone.angle(&tilt) - 0.3).abs() < 1e-14);
        }
        // A turn about the direction itself changes nothing.
        let turned = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.1)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.3)
            * down;
        assert!((cone.angle(&turned) - 0.3).abs() < 1e-14);
        // Upright: the opposite of the apex.
        assert!((cone.angle(&UnitQuaternion::identity()) - std::f64::consts::PI).abs() < 1e-15);
    }
}
