//! SO(3)/SE(3) helpers. Twists and errors are `[linear; angular]`, in the base frame.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};

/// Orientation error e_o = log(R_d Rᵀ) as a rotation vector in the base frame [rad]: the
/// angular velocity that, held for one second, turns `current` into `desired`.
///
/// Well defined for every pair of rotations: the quaternion of R_d Rᵀ is taken with w ≥ 0, so the
/// error is the shortest rotation (angle in [0, π]); at exactly π either axis sign is a valid
/// minimiser and the result stays finite. Near zero the map is the identity to first order, so
/// CLIK with ω = ω_d + K e_o converges exponentially (Siciliano et al., *Robotics*, §3.7.3).
pub fn orientation_error(
    desired: &UnitQuaternion<f64>,
    current: &UnitQuaternion<f64>,
) -> Vector3<f64> {
    let mut rel = desired * current.inverse();
    if rel.w < 0.0 {
        rel = UnitQuaternion::new_unchecked(-rel.into_inner());
    }
    rel.scaled_axis()
}

/// Position error p_d − p [m].
pub fn position_error(desired: &Isometry3<f64>, current: &Isometry3<f64>) -> Vector3<f64> {
    desired.translation.vector - current.translation.vector
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orientation_error_is_shortest_rotation() {
        let a = UnitQuaternion::from_euler_angles(0.1, -0.4, 2.0);
        let d = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.3)) * a;
        let e = orientation_error(&d, &a);
        assert!((e - Vector3::new(0.0, 0.0, 0.3)).norm() < 1e-12);
        // Sign of the quaternion does not matter.
        let d_neg = UnitQuaternion::new_unchecked(-d.into_inner());
        assert!((orientation_error(&d_neg, &a) - e).norm() < 1e-12);
    }

    #[test]
    fn orientation_error_finite_at_half_turn() {
        let a = UnitQuaternion::identity();
        let d = UnitQuaternion::from_scaled_axis(Vector3::new(std::f64::consts::PI, 0.0, 0.0));
        let e = orientation_error(&d, &a);
        assert!(e.iter().all(|v| v.is_finite()));
        assert!((e.norm() - std::f64::consts::PI).abs() < 1e-9);
    }
}
