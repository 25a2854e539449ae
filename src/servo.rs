//! Live driving: the references a twist or a joint jog integrates, and the acceleration limit of
//! the joint command. Pure and allocation-free per tick; the [`crate::controller::Controller`]
//! owns them.
//!
//! **Twist** (`~/delta_twist_cmds`): the commanded twist is the operational task's σ̇_d, the
//! feed-forward of eq. (4). The reference pose σ_d is integrated from it, so the closed-loop term
//! K(σ_d − σ) holds the drift that the feed-forward alone would leave. The twist that drives the
//! reference moves towards the commanded one within the Cartesian acceleration limits and is
//! clamped to the speed limits, so a command that starts, stops or times out never steps σ̇_d.
//!
//! **Joint jog** (`~/delta_joint_cmds`): a joint-velocity task takes the operational task's
//! place; its σ_d is a joint reference integrated from the jog velocities within
//! `max_joint_acceleration`, and its σ̇_d those velocities. Joints not named in a jog are held.
//!
//! **Lead.** When a safety task holds the arm, the tip stops while the reference would go on.
//! A reference step that would take it farther than the lead from where the arm is
//! ([`MAX_LEAD_M`], [`MAX_LEAD_RAD`], [`MAX_JOG_LEAD_RAD`]) loses its part along the lead, and
//! so does the feed-forward: along a blocked direction the arm waits at the safety threshold
//! while the rest of the command goes on, and when the block clears it does not jump to a
//! reference that ran away. The reference is never dragged towards the arm: a tip pushed off it
//! (by an obstacle, or the spurious motion a null-space projection gives the lower task) is
//! pulled back by the closed-loop term, not followed. In free motion the feed-forward keeps the
//! error far below the lead, which never acts.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Largest distance of the twist reference from the tip [m].
pub const MAX_LEAD_M: f64 = 0.01;
/// Largest angle of the twist reference from the tip's orientation [rad].
pub const MAX_LEAD_RAD: f64 = 0.05;
/// Largest distance of a jogged joint's reference from the joint [rad or m].
pub const MAX_JOG_LEAD_RAD: f64 = 0.05;

/// The frame a twist is given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TwistFrame {
    /// The chain's base link (also an empty frame_id): v and ω in the base frame.
    Base,
    /// The tip link: v and ω along the tip's axes, turning with it.
    Tip,
}

/// What bounds a twist reference: the node's `max_linear_speed` / `max_angular_speed` and
/// `max_linear_acceleration` / `max_angular_acceleration` (those of waypoint trajectories).
pub use crate::trajectory::Limits as TwistLimits;

/// Move `current` towards `target` by at most `max_step` in norm (the direction of the change is
/// kept).
pub fn ramp(current: &mut [f64], target: &[f64], max_step: f64) {
    let d2: f64 = current
        .iter()
        .zip(target)
        .map(|(c, t)| (t - c) * (t - c))
        .sum();
    let d = d2.sqrt();
    let s = if d > max_step { max_step / d } else { 1.0 };
    for (c, t) in current.iter_mut().zip(target) {
        *c += s * (t - *c);
    }
}

/// Scale `v` so that its norm is at most `max` (its direction kept even where the squares of
/// huge finite entries would overflow).
fn clamp_norm(v: &mut [f64], max: f64) {
    let m = v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    if m == 0.0 {
        return;
    }
    let n = m * v.iter().map(|x| (x / m) * (x / m)).sum::<f64>().sqrt();
    if n > max {
        let s = max / n;
        v.iter_mut().for_each(|x| *x *= s);
    }
}

/// The acceleration limit of the command: `cmd` becomes `prev + s·(cmd − prev)` with the largest
/// s ∈ [0, 1] that keeps every joint's change within `a_max[i]·dt`. One scale for all joints
/// keeps the direction of the change, as the velocity saturation keeps the direction of q̇. It
/// comes after that saturation, and a convex combination of two saturated commands is within
/// the velocity limits too.
///
/// Joints in `braking` (bit i: joint i; those whose joint-limit task is active) are left out of
/// the shared scale and limited one by one: each brakes at its own a_i, as the configuration's
/// braking envelope allows for (v²/2a_i), and not slower because another joint's change is larger.
/// Returns the largest change of a joint after the limit [rad/s].
pub fn limit_acceleration(
    cmd: &mut [f64],
    prev: &[f64],
    a_max: &[f64],
    dt: f64,
    braking: u64,
) -> f64 {
    let own = |i: usize| i < 64 && braking & (1 << i) != 0;
    let mut s: f64 = 1.0;
    for (i, ((c, p), a)) in cmd.iter().zip(prev).zip(a_max).enumerate() {
        let change = (c - p).abs();
        let allowed = a * dt;
        if !own(i) && change > allowed {
            s = s.min(allowed / change);
        }
    }
    let mut largest = 0.0f64;
    for (i, ((c, p), a)) in cmd.iter_mut().zip(prev).zip(a_max).enumerate() {
        *c = if own(i) {
            p + (*c - p).clamp(-a * dt, a * dt)
        } else {
            p + s * (*c - p)
        };
        largest = largest.max((*c - p).abs());
    }
    largest
}

/// The largest change of a joint between two commands [rad/s].
pub fn largest_change(cmd: &[f64], prev: &[f64]) -> f64 {
    cmd.iter()
        .zip(prev)
        .map(|(c, p)| (c - p).abs())
        .fold(0.0, f64::max)
}

/// The reference a twist drives: σ_d and σ̇_d of the operational task.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwistReference {
    /// σ_d, in the base frame.
    pub pose: Isometry3<f64>,
    /// `[v; ω]` in the base frame, as it ramps towards the command.
    pub twist: [f64; 6],
    /// σ̇_d: what of `twist` moved σ_d at the last step (its part along a full lead removed).
    pub feedforward: [f64; 6],
    /// The last command, in its frame.
    command: [f64; 6],
    frame: TwistFrame,
}

impl TwistReference {
    /// At rest at `pose`, or moving on from a path's sample with `twist` (so that a twist that
    /// takes over from a path does not step σ̇_d).
    pub fn new(pose: Isometry3<f64>, twist: [f64; 6]) -> Self {
        Self {
            pose,
            twist,
            feedforward: twist,
            command: [0.0; 6],
            frame: TwistFrame::Base,
        }
    }

    /// A new command (finite, checked by the caller).
    pub fn command(&mut self, twist: [f64; 6], frame: TwistFrame) {
        self.command = twist;
        self.frame = frame;
    }

    /// Drop the command: the reference decelerates to rest at the next steps.
    pub fn stop(&mut self) {
        self.command = [0.0; 6];
    }

    /// Aim at a pose target (`~/pose_target_cmds`): command the twist, in the base frame, that
    /// takes σ_d to `target` and brings it to rest there within `limits` — along the line to
    /// it at min(speed limit, the stopping speed at the distance left), and likewise about the
    /// axis of the rotation left. [`TwistReference::step`] then ramps σ̇_d to it within the
    /// acceleration limits, as for any twist.
    ///
    /// The stopping speed is the discrete one of a step `dt` at deceleration a:
    /// v(d) = a·dt·(√(1/4 + 2d/(a·dt²)) − 1/2), the largest speed from which braking at a per
    /// step ends at d = 0 (√(2ad) for dt → 0), and never more than d/dt, so the reference
    /// stops on the target, not past it.
    pub fn aim(&mut self, target: &Isometry3<f64>, limits: &TwistLimits, dt: f64) {
        let stopping = |d: f64, v_max: f64, a: f64| {
            if dt <= 0.0 || a <= 0.0 {
                return 0.0;
            }
            let adt = a * dt;
            // Nor more than the distance in one step (the formula's 2d/dt as d → 0).
            (adt * ((0.25 + 2.0 * d / (adt * dt)).sqrt() - 0.5))
                .min(d / dt)
                .min(v_max)
        };
        let e = target.translation.vector - self.pose.translation.vector;
        let d = e.norm();
        let v = if d > 0.0 {
            e * (stopping(d, limits.linear_speed, limits.linear_acceleration) / d)
        } else {
            Vector3::zeros()
        };
        let turn = (target.rotation * self.pose.rotation.inverse()).scaled_axis();
        let theta = turn.norm();
        let w = if theta > 0.0 {
            turn * (stopping(theta, limits.angular_speed, limits.angular_acceleration) / theta)
        } else {
            Vector3::zeros()
        };
        self.command = [v.x, v.y, v.z, w.x, w.y, w.z];
        self.frame = TwistFrame::Base;
    }

    /// Advance by `dt` towards the command (`driving` false: towards rest), within `limits`;
    /// the step keeps σ_d within the lead of `tip` (see the module docs).
    pub fn step(&mut self, dt: f64, driving: bool, limits: &TwistLimits, tip: &Isometry3<f64>) {
        let mut target = [0.0; 6];
        if driving {
            target = self.command;
            if self.frame == TwistFrame::Tip {
                // Along the tip's axes as they are now (the reference's: it is the tip's within
                // the tracking error, and does not carry the measurement's noise).
                let r = self.pose.rotation;
                let v = r * Vector3::new(target[0], target[1], target[2]);
                let w = r * Vector3::new(target[3], target[4], target[5]);
                target = [v.x, v.y, v.z, w.x, w.y, w.z];
            }
            clamp_norm(&mut target[..3], limits.linear_speed);
            clamp_norm(&mut target[3..], limits.angular_speed);
        }
        let (lin, ang) = self.twist.split_at_mut(3);
        ramp(lin, &target[..3], limits.linear_acceleration * dt);
        ramp(ang, &target[3..], limits.angular_acceleration * dt);
        let lead = self.pose.translation.vector - tip.translation.vector;
        let v = within_lead(
            Vector3::new(self.twist[0], self.twist[1], self.twist[2]),
            lead,
            dt,
            MAX_LEAD_M,
        );
        let turn = (self.pose.rotation * tip.rotation.inverse()).scaled_axis();
        let w = within_lead(
            Vector3::new(self.twist[3], self.twist[4], self.twist[5]),
            turn,
            dt,
            MAX_LEAD_RAD,
        );
        self.feedforward = [v.x, v.y, v.z, w.x, w.y, w.z];
        let p = self.pose.translation.vector + v * dt;
        let r = UnitQuaternion::from_scaled_axis(w * dt) * self.pose.rotation;
        self.pose = Isometry3::from_parts(Translation3::from(p), r);
    }
}

/// The rate `v` without its part along `lead` (the reference's offset from the arm) where a
/// step of `dt` would take the lead past `max`: the reference slides along the lead's sphere
/// instead of going farther out, and a sideways step that would still lengthen the lead (by its
/// square) is brought back onto the sphere of radius max(|lead|, `max`), so the lead never
/// creeps.
fn within_lead(v: Vector3<f64>, lead: Vector3<f64>, dt: f64, max: f64) -> Vector3<f64> {
    if (lead + v * dt).norm() <= max {
        return v;
    }
    let n = lead.norm();
    if n < 1e-12 {
        // Farther than the lead in one step from the arm itself: only the lead's worth.
        return v * (max / (v.norm() * dt));
    }
    let u = lead / n;
    let sideways = v - u * v.dot(&u).max(0.0);
    let reach = n.max(max);
    let next = lead + sideways * dt;
    let m = next.norm();
    if m <= reach {
        return sideways;
    }
    (next * (reach / m) - lead) / dt
}

/// The reference a joint jog drives: σ_d and σ̇_d of the joint-velocity task. Sized at setup.
#[derive(Debug, Clone, PartialEq)]
pub struct JogReference {
    /// σ_d: the joint reference.
    pub q: Vec<f64>,
    /// σ̇_d: the joint velocities, as they ramp towards the command.
    pub qdot: Vec<f64>,
    /// The last command (0 for joints it does not name).
    command: Vec<f64>,
    /// A zero vector, the target when nothing drives.
    rest: Vec<f64>,
}

impl JogReference {
    /// For `n` joints (allocates: at setup).
    pub fn new(n: usize) -> Self {
        Self {
            q: vec![0.0; n],
            qdot: vec![0.0; n],
            command: vec![0.0; n],
            rest: vec![0.0; n],
        }
    }

    /// Start at `q` moving at `qdot` (the command the arm has now: no step).
    pub fn start(&mut self, q: &[f64], qdot: &[f64]) {
        self.q.copy_from_slice(q);
        self.qdot.copy_from_slice(qdot);
        self.command.fill(0.0);
    }

    /// A new command: one velocity per model joint (0 for joints not named).
    pub fn command(&mut self, velocities: &[f64]) {
        self.command.copy_from_slice(velocities);
    }

    /// Drop the command: the reference decelerates to rest.
    pub fn stop(&mut self) {
        self.command.fill(0.0);
    }

    /// True when σ̇_d is zero and no command drives it.
    pub fn at_rest(&self) -> bool {
        self.qdot.iter().all(|v| *v == 0.0) && self.command.iter().all(|v| *v == 0.0)
    }

    /// Advance by `dt` towards the command (`driving` false: towards rest), each joint within
    /// `v_max` and the change within `a_max` (direction-preserving, as the command's limit), and
    /// keep σ_d within [`MAX_JOG_LEAD_RAD`] of `q` (see the module docs).
    pub fn step(
        &mut self,
        dt: f64,
        driving: bool,
        v_max: &[f64],
        a_max: Option<&[f64]>,
        q: &[f64],
    ) {
        // `command` is reused as the clamped target: it is the command again at the next one.
        let target = if driving {
            for (c, v) in self.command.iter_mut().zip(v_max) {
                *c = c.clamp(-v, *v);
            }
            &self.command
        } else {
            &self.rest
        };
        match a_max {
            Some(a) => {
                let mut s: f64 = 1.0;
                for ((c, t), a) in self.qdot.iter().zip(target).zip(a) {
                    let change = (t - c).abs();
                    if change > a * dt {
                        s = s.min(a * dt / change);
                    }
                }
                for (c, t) in self.qdot.iter_mut().zip(target) {
                    *c += s * (t - *c);
                }
            }
            None => self.qdot.copy_from_slice(target),
        }
        // A joint whose reference is a full lead from it, and would go farther, waits (its
        // feed-forward too); one pushed off its reference is pulled back, not followed.
        for ((r, v), q) in self.q.iter_mut().zip(self.qdot.iter_mut()).zip(q) {
            // The reference is within a lead of the joint, so more than π between them is a
            // driver that wraps a continuous joint: follow the wrap, not a turn back.
            let gap = *r - q;
            if gap.abs() > std::f64::consts::PI {
                *r -= (gap / std::f64::consts::TAU).round() * std::f64::consts::TAU;
            }
            let next = *r + *v * dt;
            if (next - q).abs() > MAX_JOG_LEAD_RAD && (next - q).abs() > (*r - q).abs() {
                *v = 0.0;
            } else {
                *r = next;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const L: TwistLimits = TwistLimits {
        linear_speed: 0.1,
        angular_speed: 0.5,
        linear_acceleration: 0.2,
        angular_acceleration: 1.0,
    };

    #[test]
    fn the_acceleration_limit_keeps_the_direction_of_the_change() {
        let prev = [0.1, -0.2, 0.0];
        let mut cmd = [0.5, -0.2, -0.4];
        let largest = limit_acceleration(&mut cmd, &prev, &[1.0, 1.0, 2.0], 0.01, 0);
        // Joint 0 wants 0.4 of change, allowed 0.01: s = 0.025; joint 2 then changes 0.01 (≤ 0.02).
        assert!((cmd[0] - 0.11).abs() < 1e-12);
        assert!((cmd[1] + 0.2).abs() < 1e-12);
        assert!((cmd[2] + 0.01).abs() < 1e-12);
        assert!((largest - 0.01).abs() < 1e-12);
        // Within the limit: unchanged.
        let mut small = [0.105, -0.2, 0.0];
        limit_acceleration(&mut small, &prev, &[1.0, 1.0, 2.0], 0.01, 0);
        // Joint 0 braking on its own: it changes by its a·dt, the others keep their whole change
        // (joint 2 within its limit).
        let mut braking = [0.5, -0.2, -0.015];
        limit_acceleration(&mut braking, &prev, &[1.0, 1.0, 2.0], 0.01, 0b1);
        assert!(
            (braking[0] - 0.11).abs() < 1e-12 && (braking[2] + 0.015).abs() < 1e-12,
            "{braking:?}"
        );
        assert_eq!(small, [0.105, -0.2, 0.0]);
    }

    #[test]
    fn aimed_at_a_pose_target_the_reference_comes_to_rest_on_it_within_the_limits() {
        let mut r = TwistReference::new(Isometry3::identity(), [0.0; 6]);
        let target = Isometry3::from_parts(
            Translation3::new(0.10, -0.04, 0.02),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.3, 0.6)),
        );
        let dt = 0.01;
        let (mut last, mut left, mut turn_left) = ([0.0; 6], f64::INFINITY, f64::INFINITY);
        for _ in 0..400 {
            r.aim(&target, &L, dt);
            let tip = r.pose;
            r.step(dt, true, &L, &tip);
            let dv = Vector3::new(
                r.twist[0] - last[0],
                r.twist[1] - last[1],
                r.twist[2] - last[2],
            );
            let dw = Vector3::new(
                r.twist[3] - last[3],
                r.twist[4] - last[4],
                r.twist[5] - last[5],
            );
            assert!(dv.norm() <= L.linear_acceleration * dt + 1e-12, "{dv}");
            assert!(dw.norm() <= L.angular_acceleration * dt + 1e-12, "{dw}");
            let v = Vector3::new(r.twist[0], r.twist[1], r.twist[2]);
            let w = Vector3::new(r.twist[3], r.twist[4], r.twist[5]);
            assert!(v.norm() <= L.linear_speed + 1e-12 && w.norm() <= L.angular_speed + 1e-12);
            // Never past the target: what is left only shrinks.
            let d = (target.translation.vector - r.pose.translation.vector).norm();
            let theta = target.rotation.angle_to(&r.pose.rotation);
            assert!(
                d <= left + 1e-12 && theta <= turn_left + 1e-12,
                "{d} after {left}"
            );
            (last, left, turn_left) = (r.twist, d, theta);
        }
        assert!(
            left < 1e-9 && turn_left < 1e-9,
            "{left} m, {turn_left} rad left"
        );
        assert!(r.twist.iter().all(|v| v.abs() < 1e-9), "{:?}", r.twist);
    }

    #[test]
    fn aimed_at_a_moving_target_the_reference_follows_it_at_its_speed() {
        // A target moving at 3 cm/s along x: the reference catches up and follows at the
        // target's speed, a stopping distance v²/2a (+ a step) behind.
        let mut r = TwistReference::new(Isometry3::identity(), [0.0; 6]);
        let dt = 0.01;
        let v = 0.03;
        for k in 1..=300 {
            let target = Isometry3::translation(v * k as f64 * dt, 0.0, 0.0);
            r.aim(&target, &L, dt);
            let tip = r.pose;
            r.step(dt, true, &L, &tip);
        }
        let lag = v * 3.0 - r.pose.translation.vector.x;
        let expected = v * v / (2.0 * L.linear_acceleration);
        assert!((r.twist[0] - v).abs() < 2e-3, "{}", r.twist[0]);
        assert!(
            lag > 0.0 && lag < expected + 2.0 * v * dt,
            "lag {lag}, v²/2a {expected}"
        );
    }

    #[test]
    fn a_twist_ramps_within_the_acceleration_limit_and_stops_the_same_way() {
        let mut r = TwistReference::new(Isometry3::identity(), [0.0; 6]);
        r.command([0.0, 0.05, 0.0, 0.0, 0.0, 0.0], TwistFrame::Base);
        let dt = 0.01;
        let mut last = 0.0;
        for k in 0..200 {
            let tip = r.pose;
            r.step(dt, k < 100, &L, &tip);
            let v = r.twist[1];
            assert!((v - last).abs() <= L.linear_acceleration * dt + 1e-12);
            last = v;
        }
        assert!(r.twist.iter().all(|v| *v == 0.0));
        // 1 s at 5 cm/s with 0.25 s ramps either side: 5 cm.
        let y = r.pose.translation.vector.y;
        assert!((y - 0.05).abs() < 1e-3, "moved {y}");
    }

    #[test]
    fn a_twist_beyond_the_speed_limit_is_clamped_and_the_lead_is_kept() {
        let mut r = TwistReference::new(Isometry3::identity(), [0.0; 6]);
        r.command([1.0, 0.0, 0.0, 0.0, 0.0, 3.0], TwistFrame::Base);
        let tip = Isometry3::identity();
        for _ in 0..300 {
            r.step(0.01, true, &L, &tip);
        }
        assert!((r.twist[0] - L.linear_speed).abs() < 1e-12);
        assert!((r.twist[5] - L.angular_speed).abs() < 1e-12);
        // The tip never moved: the reference waits within the lead, and its feed-forward along
        // it is gone.
        let lead = r.pose.translation.vector.norm();
        assert!(
            lead <= MAX_LEAD_M + 1e-12 && lead > MAX_LEAD_M - 0.1 * 0.01,
            "{lead}"
        );
        let angle = r.pose.rotation.angle();
        assert!(
            angle <= MAX_LEAD_RAD + 1e-9 && angle > MAX_LEAD_RAD - 0.5 * 0.01,
            "{angle}"
        );
        assert!(r.feedforward[0].abs() < 1e-12 && r.feedforward[5].abs() < 1e-12);
        // A component across the lead goes on.
        r.command([1.0, 0.05, 0.0, 0.0, 0.0, 0.0], TwistFrame::Base);
        r.step(0.01, true, &L, &tip);
        assert!(
            r.feedforward[1] > 0.0 && r.feedforward[0].abs() < 1e-12,
            "{:?}",
            r.feedforward
        );
    }

    #[test]
    fn a_sideways_twist_against_a_full_lead_does_not_creep() {
        let mut r = TwistReference::new(Isometry3::identity(), [0.0; 6]);
        let tip = Isometry3::identity();
        r.command([0.1, 0.0, 0.0, 0.0, 0.0, 0.0], TwistFrame::Base);
        for _ in 0..100 {
            r.step(0.01, true, &L, &tip);
        }
        r.command([0.0, 0.1, 0.0, 0.0, 0.0, 0.0], TwistFrame::Base);
        for _ in 0..6000 {
            r.step(0.01, true, &L, &tip);
        }
        let lead = r.pose.translation.vector.norm();
        assert!(lead <= MAX_LEAD_M + 1e-12, "the lead crept to {lead}");
    }

    #[test]
    fn a_jog_follows_a_driver_that_wraps_a_continuous_joint() {
        let mut j = JogReference::new(1);
        let near_pi = 3.1;
        j.start(&[near_pi], &[0.0]);
        j.command(&[0.3]);
        // The joint went past π and the driver reports it wrapped.
        let wrapped = near_pi + 0.003 - std::f64::consts::TAU;
        j.step(0.01, true, &[0.6], None, &[wrapped]);
        assert!((j.q[0] - wrapped).abs() < 0.01, "{}", j.q[0]);
    }

    #[test]
    fn a_huge_finite_twist_is_clamped_along_its_direction() {
        let mut v = [1e300, 1e300, 0.0];
        clamp_norm(&mut v, 0.1);
        assert!(
            (v[0] - 0.1 / 2f64.sqrt()).abs() < 1e-15 && v[0] == v[1],
            "{v:?}"
        );
    }

    #[test]
    fn a_tip_frame_twist_moves_along_the_tip_axes() {
        let start = Isometry3::from_parts(
            Translation3::new(0.3, 0.0, 0.5),
            UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        let mut r = TwistReference::new(start, [0.0; 6]);
        r.command([0.05, 0.0, 0.0, 0.0, 0.0, 0.0], TwistFrame::Tip);
        for _ in 0..100 {
            let tip = r.pose;
            r.step(0.01, true, &L, &tip);
        }
        // The tip's x is the base's y.
        let d = r.pose.translation.vector - start.translation.vector;
        assert!(d.y > 0.03 && d.x.abs() < 1e-9 && d.z.abs() < 1e-9, "{d}");
    }

    #[test]
    fn a_jog_holds_the_joints_it_does_not_name_and_ramps_the_others() {
        let mut j = JogReference::new(3);
        j.start(&[0.0, 1.0, 2.0], &[0.0; 3]);
        j.command(&[0.0, 0.4, 0.0]);
        let v = [0.6; 3];
        let a = [2.0; 3];
        let mut q = [0.0, 1.0, 2.0];
        for _ in 0..50 {
            j.step(0.01, true, &v, Some(&a), &q);
            q.copy_from_slice(&j.q);
        }
        assert_eq!(j.q[0], 0.0);
        assert_eq!(j.q[2], 2.0);
        // 0.2 s ramp to 0.4 rad/s, then 0.3 s at it: 0.04 + 0.12 (0.042 in 10 ms steps).
        assert!((j.q[1] - 1.162).abs() < 1e-9, "{}", j.q[1]);
        for _ in 0..50 {
            j.step(0.01, false, &v, Some(&a), &q);
            q.copy_from_slice(&j.q);
        }
        assert!(j.qdot.iter().all(|v| *v == 0.0));
        j.stop();
        assert!(j.at_rest());
    }
}
