//! Timed trajectories: points with a time from the start, passed through rather than stopped
//! at (the FollowCartesianTrajectory action's). Only the last point is waited for.
//!
//! Between two knots the position is a cubic Hermite curve and the orientation is
//! R(s) = exp([φ(s)]×)·R₀ with φ(s) a cubic Hermite curve in ℝ³ from 0 to φ₁ = log(R₁R₀ᵀ),
//! s = (t − t₀)/T. The reference's velocity at each knot is continuous:
//! - at the start (the reference's pose where the goal starts) and at the last point it is 0;
//! - at an intermediate point it is the point's twist if the goal gives a non-zero one (a
//!   feed-forward), else the derivative at the knot of the parabola through it and its two
//!   neighbours, v_k = (h_k·m_{k−1} + h_{k−1}·m_k)/(h_{k−1} + h_k), with m the segments'
//!   mean velocities and h their durations (exact for a point moving at constant
//!   acceleration).
//!
//! The angular velocity in the base frame is ω = J_l(φ)·φ̇ with J_l the left Jacobian of
//! SO(3), so φ̇ at a segment's end is J_l(φ₁)⁻¹·ω_k: the angular velocity is continuous across
//! knots, not only its direction. Accelerations given with the points are not used: a cubic's
//! acceleration follows from its poses, times and velocities.
//!
//! A timed trajectory is checked against the node's speed and acceleration bounds before it
//! runs ([`Cubic::check`]): the linear acceleration of a cubic is affine in s, so its largest
//! norm is at an end; the speeds and the angular acceleration are sampled densely.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

use super::Limits;

/// One point of a timed trajectory, in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedPoint {
    /// Time from the trajectory's start [s]; after the previous point's.
    pub time_s: f64,
    /// The tip's pose there.
    pub pose: Isometry3<f64>,
    /// `[v; ω]` there in the base frame [m/s, rad/s], if the goal gives one (feed-forward);
    /// else the knot velocity is estimated from the neighbours.
    pub twist: Option<[f64; 6]>,
}

/// A bound a segment's times ask more than.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("segment {segment} ({from} → points[{to}]) asks {value:.4} {unit} of {quantity}, above the node's {parameter} = {limit} {unit}", from = if *segment == 0 { "the start".to_string() } else { format!("points[{}]", segment - 1) }, to = segment)]
pub struct Excess {
    /// Segment index: 0 from the start pose to `points[0]`, k from `points[k−1]` to `points[k]`.
    pub segment: usize,
    /// "linear speed", "angular speed", "linear acceleration", "angular acceleration".
    pub quantity: &'static str,
    /// The node's parameter that bounds it.
    pub parameter: &'static str,
    /// Its unit.
    pub unit: &'static str,
    /// The largest value on the segment.
    pub value: f64,
    /// The bound.
    pub limit: f64,
}

/// Per-axis bounds on the error between two poses, in a trajectory's frame (the
/// FollowCartesianTrajectory goal's CartesianTolerance): position x, y, z [m] and the rotation
/// vector's x, y, z [rad]. 0 on an axis means the caller's default for it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance(pub [f64; 6]);

impl Tolerance {
    /// The axes' names, as `~/events` and the action's error strings give them.
    pub const AXES: [&'static str; 6] = [
        "position.x",
        "position.y",
        "position.z",
        "orientation.x",
        "orientation.y",
        "orientation.z",
    ];

    /// The axis of `actual`'s error from `desired` that is most beyond its bound, with the
    /// error and the bound, if any is: the error `[p_d − p; log(R_d·Rᵀ)]` turned into the
    /// frame whose orientation in the base is `frame`; a 0 bound takes `defaults`' entry.
    pub fn worst(
        &self,
        frame: &UnitQuaternion<f64>,
        desired: &Isometry3<f64>,
        actual: &Isometry3<f64>,
        defaults: &[f64; 6],
    ) -> Option<(usize, f64, f64)> {
        let inv = frame.inverse();
        let p = inv * (desired.translation.vector - actual.translation.vector);
        let r = inv * rotation_between(&actual.rotation, &desired.rotation);
        let e = [p.x, p.y, p.z, r.x, r.y, r.z];
        (0..6)
            .map(|i| {
                let bound = if self.0[i] > 0.0 {
                    self.0[i]
                } else {
                    defaults[i]
                };
                (i, e[i].abs(), bound)
            })
            .filter(|(_, e, b)| e > b)
            .max_by(|a, b| (a.1 / a.2).total_cmp(&(b.1 / b.2)))
    }
}

/// A timed trajectory's own tolerances (the node's goal options fill what it leaves out).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedOptions {
    /// The orientation of the trajectory's frame in the base: the per-axis tolerances are
    /// along its axes.
    pub frame: UnitQuaternion<f64>,
    /// Checked at every tick between the reference and the tip; 0 on an axis: not checked.
    pub path: Option<Tolerance>,
    /// Reached at the last point; 0 on an axis: the node's goal tolerance. `None`: the node's
    /// rule (the distance and the angle).
    pub goal: Option<Tolerance>,
    /// How long after the last point's time the tip may take to get there [s]; `None`: the
    /// node's `goal_time_tolerance`.
    pub time_tolerance_s: Option<f64>,
    /// Joint values for the null space while it runs, in model order (NaN: a joint not
    /// named); `None`: the hierarchy's own optimization levels.
    pub posture: Option<[f64; crate::task::MAX_ROWS]>,
}

/// Samples per segment for the speed and angular-acceleration checks.
const CHECK_SAMPLES: usize = 64;

/// One cubic segment, in the power basis: p(s) = p₀ + c₁s + c₂s² + c₃s³ and
/// φ(s) = d₁s + d₂s² + d₃s³.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Cubic {
    /// T [s] (> 0).
    pub(super) duration: f64,
    c: [Vector3<f64>; 3],
    d: [Vector3<f64>; 3],
}

/// The shortest rotation vector of `to · fromᵀ` (base frame).
pub(super) fn rotation_between(
    from: &UnitQuaternion<f64>,
    to: &UnitQuaternion<f64>,
) -> Vector3<f64> {
    let mut rel = to * from.inverse();
    if rel.w < 0.0 {
        rel = UnitQuaternion::new_unchecked(-rel.into_inner());
    }
    rel.scaled_axis()
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// J_l(φ) = I + (1 − cos θ)/θ²·[φ]× + (θ − sin θ)/θ³·[φ]×², θ = |φ| (series near 0).
fn left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = phi.norm_squared();
    let k = skew(phi);
    let (a, b) = if t2 < 1e-8 {
        (0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0)
    } else {
        let t = t2.sqrt();
        ((1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    };
    Matrix3::identity() + k * a + k * k * b
}

/// J_l(φ)⁻¹ = I − ½[φ]× + (1/θ² − (1 + cos θ)/(2θ sin θ))·[φ]×² (series near 0; θ < π here,
/// since φ is a shortest rotation vector).
fn left_jacobian_inverse(phi: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = phi.norm_squared();
    let k = skew(phi);
    let c = if t2 < 1e-8 {
        1.0 / 12.0 + t2 / 720.0
    } else {
        let t = t2.sqrt();
        1.0 / t2 - (1.0 + t.cos()) / (2.0 * t * t.sin())
    };
    Matrix3::identity() - k * 0.5 + k * k * c
}

impl Cubic {
    /// The segment from `from` at velocity `v0` to `to` at `v1` (`[v; ω]`, base frame) over
    /// `duration` [s] (cubic Hermite).
    pub(super) fn new(
        from: &Isometry3<f64>,
        to: &Isometry3<f64>,
        v0: &[f64; 6],
        v1: &[f64; 6],
        duration: f64,
    ) -> Self {
        let t = duration;
        let lin = |v: &[f64; 6]| Vector3::new(v[0], v[1], v[2]) * t;
        let (m0, m1) = (lin(v0), lin(v1));
        let dp = to.translation.vector - from.translation.vector;
        let phi1 = rotation_between(&from.rotation, &to.rotation);
        let w0 = Vector3::new(v0[3], v0[4], v0[5]) * t;
        let w1 = left_jacobian_inverse(&phi1) * Vector3::new(v1[3], v1[4], v1[5]) * t;
        Self {
            duration,
            c: [m0, dp * 3.0 - m0 * 2.0 - m1, -dp * 2.0 + m0 + m1],
            d: [w0, phi1 * 3.0 - w0 * 2.0 - w1, -phi1 * 2.0 + w0 + w1],
        }
    }

    /// Pose and `[v; ω]` at `tau` [s] after the segment's start (held at its ends outside).
    pub(super) fn at(&self, from: &Isometry3<f64>, tau: f64) -> (Isometry3<f64>, [f64; 6]) {
        let raw = tau / self.duration;
        let s = raw.clamp(0.0, 1.0);
        let [c1, c2, c3] = &self.c;
        let [d1, d2, d3] = &self.d;
        let p = from.translation.vector + (c1 + (c2 + c3 * s) * s) * s;
        let phi = (d1 + (d2 + d3 * s) * s) * s;
        let r = UnitQuaternion::from_scaled_axis(phi) * from.rotation;
        let twist = if raw == s {
            let v = (c1 + c2 * (2.0 * s) + c3 * (3.0 * s * s)) / self.duration;
            let dphi = (d1 + d2 * (2.0 * s) + d3 * (3.0 * s * s)) / self.duration;
            let w = left_jacobian(&phi) * dphi;
            [v.x, v.y, v.z, w.x, w.y, w.z]
        } else {
            [0.0; 6]
        };
        (Isometry3::from_parts(Translation3::from(p), r), twist)
    }

    /// The segment's largest speeds and accelerations against `limits`.
    ///
    /// # Errors
    /// The first bound it asks more than ([`Excess`], with `segment`).
    pub(super) fn check(
        &self,
        from: &Isometry3<f64>,
        limits: &Limits,
        segment: usize,
    ) -> Result<(), Excess> {
        let t = self.duration;
        // p̈(s) = (2c₂ + 6c₃s)/T²: affine in s, so its norm is largest at an end.
        let [_, c2, c3] = &self.c;
        let acc = (c2 * 2.0).norm().max((c2 * 2.0 + c3 * 6.0).norm()) / (t * t);
        let (mut v_max, mut w_max, mut alpha_max) = (0.0f64, 0.0f64, 0.0f64);
        let mut last_w: Option<Vector3<f64>> = None;
        let dt = t / CHECK_SAMPLES as f64;
        for i in 0..=CHECK_SAMPLES {
            let (_, tw) = self.at(from, i as f64 * dt);
            let w = Vector3::new(tw[3], tw[4], tw[5]);
            v_max = v_max.max(Vector3::new(tw[0], tw[1], tw[2]).norm());
            w_max = w_max.max(w.norm());
            if let Some(l) = last_w {
                alpha_max = alpha_max.max((w - l).norm() / dt);
            }
            last_w = Some(w);
        }
        // A hair of slack for rounding: a trajectory timed exactly at a bound passes.
        let over = |value: f64, limit: f64| value > limit * (1.0 + 1e-9) + 1e-12;
        let checks = [
            (
                v_max,
                limits.linear_speed,
                "linear speed",
                "max_linear_speed",
                "m/s",
            ),
            (
                w_max,
                limits.angular_speed,
                "angular speed",
                "max_angular_speed",
                "rad/s",
            ),
            (
                acc,
                limits.linear_acceleration,
                "linear acceleration",
                "max_linear_acceleration",
                "m/s²",
            ),
            (
                alpha_max,
                limits.angular_acceleration,
                "angular acceleration",
                "max_angular_acceleration",
                "rad/s²",
            ),
        ];
        match checks.iter().find(|(v, l, ..)| over(*v, *l)) {
            Some(&(value, limit, quantity, parameter, unit)) => Err(Excess {
                segment,
                quantity,
                parameter,
                unit,
                value,
                limit,
            }),
            None => Ok(()),
        }
    }
}

/// The reference's velocity at knot `k` of a timed trajectory from `start` through `points`
/// (knot 0 is the start, knot k ≥ 1 is `points[k − 1]`): 0 at the start and the last point,
/// the point's own twist if it gives a non-zero one, else the three-point estimate (module
/// documentation).
pub(super) fn knot_velocity(start: &Isometry3<f64>, points: &[TimedPoint], k: usize) -> [f64; 6] {
    if k == 0 || k >= points.len() {
        return [0.0; 6];
    }
    let p = &points[k - 1];
    if let Some(tw) = p.twist.filter(|tw| tw.iter().any(|v| *v != 0.0)) {
        return tw;
    }
    let (prev_pose, prev_t) = if k == 1 {
        (*start, 0.0)
    } else {
        (points[k - 2].pose, points[k - 2].time_s)
    };
    let next = &points[k];
    let (h0, h1) = (p.time_s - prev_t, next.time_s - p.time_s);
    let m_lin0 = (p.pose.translation.vector - prev_pose.translation.vector) / h0;
    let m_lin1 = (next.pose.translation.vector - p.pose.translation.vector) / h1;
    let m_ang0 = rotation_between(&prev_pose.rotation, &p.pose.rotation) / h0;
    let m_ang1 = rotation_between(&p.pose.rotation, &next.pose.rotation) / h1;
    let v = (m_lin0 * h1 + m_lin1 * h0) / (h0 + h1);
    let w = (m_ang0 * h1 + m_ang1 * h0) / (h0 + h1);
    [v.x, v.y, v.z, w.x, w.y, w.z]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_left_jacobian_and_its_inverse_agree_and_give_the_angular_velocity() {
        let phi = Vector3::new(0.3, -0.7, 0.4);
        let j = left_jacobian(&phi);
        let ji = left_jacobian_inverse(&phi);
        assert!((j * ji - Matrix3::identity()).norm() < 1e-12);
        // ω from the derivative of exp(φ(t)): Ṙ·Rᵀ = [J_l(φ)·φ̇]×.
        let dphi = Vector3::new(0.1, 0.2, -0.3);
        let h = 1e-6;
        let r0 = UnitQuaternion::from_scaled_axis(phi);
        let r1 = UnitQuaternion::from_scaled_axis(phi + dphi * h);
        let w_num = rotation_between(&r0, &r1) / h;
        assert!((w_num - j * dphi).norm() < 1e-5, "{w_num} vs {}", j * dphi);
    }

    #[test]
    fn a_cubic_meets_its_ends_and_its_twist_is_the_poses_derivative() {
        let from = Isometry3::from_parts(
            Translation3::new(0.3, 0.0, 0.5),
            UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
        );
        let to = Isometry3::from_parts(
            Translation3::new(0.35, 0.05, 0.45),
            UnitQuaternion::from_euler_angles(-0.2, 0.4, 0.9),
        );
        let v0 = [0.01, 0.0, -0.02, 0.1, 0.0, 0.05];
        let v1 = [0.0, 0.03, 0.0, -0.05, 0.2, 0.0];
        let c = Cubic::new(&from, &to, &v0, &v1, 2.0);
        let (p0, t0) = c.at(&from, 0.0);
        let (p1, t1) = c.at(&from, 2.0);
        assert!((p0.translation.vector - from.translation.vector).norm() < 1e-12);
        assert!(p0.rotation.angle_to(&from.rotation) < 1e-12);
        assert!((p1.translation.vector - to.translation.vector).norm() < 1e-12);
        assert!(p1.rotation.angle_to(&to.rotation) < 1e-9);
        for i in 0..6 {
            assert!((t0[i] - v0[i]).abs() < 1e-9, "start {t0:?}");
            assert!((t1[i] - v1[i]).abs() < 1e-9, "end {t1:?}");
        }
        for k in 1..20 {
            let tau = k as f64 * 0.1;
            let h = 1e-6;
            let (a, tw) = c.at(&from, tau);
            let (b, _) = c.at(&from, tau + h);
            let v = (b.translation.vector - a.translation.vector) / h;
            let w = rotation_between(&a.rotation, &b.rotation) / h;
            assert!((v - Vector3::new(tw[0], tw[1], tw[2])).norm() < 1e-5);
            assert!((w - Vector3::new(tw[3], tw[4], tw[5])).norm() < 1e-5);
        }
    }
}
