//! End-effector trajectories through waypoints: σ_d(t) and σ̇_d(t) for the operational task.
//!
//! Each segment goes from the previous waypoint's pose (or the start pose) to the next in a
//! straight line, with the orientation interpolated by slerp about one fixed axis, both along
//! one shared time scaling s(t) ∈ [0, 1]. s(t) is a trapezoidal velocity profile whose peak rate
//! and acceleration are the largest that keep |ṗ| ≤ v_max, |ω| ≤ ω_max, |p̈| ≤ a_max and
//! |ω̇| ≤ α_max: v_s = min(v_max/d, ω_max/θ), a_s = min(a_max/d, α_max/θ) for a segment of length
//! d and angle θ. After the last waypoint the trajectory holds it with zero feed-forward.
//!
//! Segments are stored in a vector reserved at construction; [`Trajectory::sample`] does not
//! allocate, so the node can call it in its control loop. [`Trajectory::push`] appends a waypoint
//! after the last one (the node's `~/waypoint`), [`Trajectory::replace`] starts a new path from a
//! given pose (its `~/path`).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

pub mod timed;

use timed::Cubic;
pub use timed::{Excess, TimedOptions, TimedPoint, Tolerance};

/// One waypoint.
#[derive(Debug, Clone, PartialEq)]
pub struct Waypoint {
    /// Tip position in the base frame [m].
    pub position: Vector3<f64>,
    /// Tip orientation; `None` keeps the orientation the path has when it gets there.
    pub orientation: Option<UnitQuaternion<f64>>,
    /// Time to stay at the waypoint after reaching it [s].
    pub hold_s: f64,
}

/// Speed and acceleration bounds of the generated trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// [m/s]
    pub linear_speed: f64,
    /// [rad/s]
    pub angular_speed: f64,
    /// [m/s²]
    pub linear_acceleration: f64,
    /// [rad/s²]
    pub angular_acceleration: f64,
}

/// A trapezoidal time scaling of s from 0 to 1 with peak rate `v` and acceleration `a`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Scaling {
    /// Peak ṡ [1/s].
    v: f64,
    /// s̈ [1/s²].
    a: f64,
    /// Acceleration phase duration [s].
    t_acc: f64,
    /// Total duration [s].
    duration: f64,
}

impl Scaling {
    fn new(v: f64, a: f64) -> Self {
        // Triangular if the peak rate cannot be reached within s = 1.
        let (v, t_acc) = if v * v / a >= 1.0 {
            let v = a.sqrt();
            (v, v / a)
        } else {
            (v, v / a)
        };
        let cruise = (1.0 - v * t_acc) / v;
        Self {
            v,
            a,
            t_acc,
            duration: 2.0 * t_acc + cruise.max(0.0),
        }
    }

    /// (s, ṡ) at time t since the segment start.
    fn at(&self, t: f64) -> (f64, f64) {
        let (v, a, ta, tf) = (self.v, self.a, self.t_acc, self.duration);
        if t <= 0.0 {
            (0.0, 0.0)
        } else if t < ta {
            (0.5 * a * t * t, a * t)
        } else if t < tf - ta {
            (0.5 * a * ta * ta + v * (t - ta), v)
        } else if t < tf {
            let r = tf - t;
            (1.0 - 0.5 * a * r * r, a * r)
        } else {
            (1.0, 0.0)
        }
    }
}

/// How a segment goes from its start to its end.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    /// A waypoint's: a straight line and one rotation axis along a trapezoidal s(t), at rest
    /// at both ends.
    Straight {
        /// Unit rotation axis of `to.rotation * from.rotation⁻¹` (base frame) times its angle.
        rotation: Vector3<f64>,
        scaling: Scaling,
    },
    /// A timed point's: passed through ([`timed`]).
    Cubic(Cubic),
}

/// One segment, then a hold.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    /// Absolute start time [s].
    t0: f64,
    from: Isometry3<f64>,
    to: Isometry3<f64>,
    shape: Shape,
    /// Hold at `to` after arrival [s].
    hold_s: f64,
    /// The waypoint gave an orientation (else only its position is a goal).
    oriented: bool,
}

impl Segment {
    fn duration(&self) -> f64 {
        match &self.shape {
            Shape::Straight { scaling, .. } => scaling.duration,
            Shape::Cubic(c) => c.duration,
        }
    }

    fn end(&self) -> f64 {
        self.t0 + self.duration() + self.hold_s
    }

    /// Pose and twist at absolute time `t`.
    fn at(&self, t: f64) -> (Isometry3<f64>, [f64; 6]) {
        match &self.shape {
            Shape::Straight { rotation, scaling } => {
                let (s, sdot) = scaling.at(t - self.t0);
                let dp = self.to.translation.vector - self.from.translation.vector;
                let p = self.from.translation.vector + dp * s;
                let r = UnitQuaternion::from_scaled_axis(rotation * s) * self.from.rotation;
                let v = dp * sdot;
                let w = rotation * sdot;
                (
                    Isometry3::from_parts(Translation3::from(p), r),
                    [v.x, v.y, v.z, w.x, w.y, w.z],
                )
            }
            Shape::Cubic(c) => c.at(&self.from, t - self.t0),
        }
    }
}

/// A desired end-effector pose and twist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// σ_d: desired tip pose in the base frame.
    pub pose: Isometry3<f64>,
    /// σ̇_d: desired `[v; ω]` in the base frame.
    pub twist: [f64; 6],
    /// Index of the waypoint being approached (or held); `None` before any segment.
    pub waypoint: Option<usize>,
    /// True once the last waypoint has been reached (its hold may still be running).
    pub done: bool,
}

/// What makes a waypoint reached, and what happens when it cannot be (the node's `goal_*`
/// parameters and `on_goal_failure`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalOptions {
    /// Reached: the tip within this distance of the waypoint [m].
    pub position_tolerance: f64,
    /// ... and within this angle of its orientation, if it gave one [rad].
    pub orientation_tolerance: f64,
    /// Blocked: a set-based task is active and the error has not decreased by more than
    /// [`GoalOptions::STALL_PROGRESS_M`] over this time [s].
    pub stall_s: f64,
    /// Timed out: the reference arrived this long ago and the tip has not [s].
    pub time_tolerance: f64,
    /// What a blocked or timed-out waypoint leads to.
    pub on_failure: OnGoalFailure,
}

impl GoalOptions {
    /// Less progress than this over `stall_s` is a stall [m].
    pub const STALL_PROGRESS_M: f64 = 0.0005;
}

impl Default for GoalOptions {
    fn default() -> Self {
        Self {
            position_tolerance: 0.002,
            orientation_tolerance: 0.02,
            stall_s: 1.0,
            time_tolerance: 5.0,
            on_failure: OnGoalFailure::Hold,
        }
    }
}

/// What a waypoint that is blocked or timed out leads to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnGoalFailure {
    /// Keep the pose and the queue: the reference waits at the waypoint.
    Hold,
    /// Give the waypoint up and go on to the next.
    Skip,
    /// Drop the queue and hold where the tip is.
    Clear,
}

impl OnGoalFailure {
    /// Every value, for errors and parameter descriptions.
    pub const ALL: [OnGoalFailure; 3] = [Self::Hold, Self::Skip, Self::Clear];

    /// YAML / parameter name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Hold => "hold",
            Self::Skip => "skip",
            Self::Clear => "clear",
        }
    }

    /// From its name.
    ///
    /// # Errors
    /// The allowed names.
    pub fn from_name(name: &str) -> Result<Self, crate::config::error::NotAllowed> {
        Self::ALL
            .into_iter()
            .find(|v| v.name() == name)
            .ok_or_else(|| crate::config::error::NotAllowed {
                given: name.to_string(),
                allowed: "hold, skip, clear".into(),
            })
    }
}

/// When and where the reference arrives at a waypoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arrival {
    /// Trajectory time of the arrival (before the waypoint's hold) [s].
    pub time: f64,
    /// The waypoint's pose.
    pub pose: Isometry3<f64>,
    /// Whether the waypoint gave an orientation.
    pub oriented: bool,
    /// Whether it is the last waypoint of the path.
    pub last: bool,
}

/// A path through waypoints with bounded speed and acceleration.
#[derive(Debug, Clone)]
pub struct Trajectory {
    limits: Limits,
    segments: Vec<Segment>,
    /// Pose held when there is no segment.
    rest: Isometry3<f64>,
    /// Segment index where the last sample was found (samples move forward in time).
    cursor: usize,
    /// Waypoints ever added (for the index in [`Sample::waypoint`]).
    first_index: usize,
}

impl Trajectory {
    /// A trajectory at rest at `start`, with room for `capacity` segments without reallocating.
    pub fn new(start: Isometry3<f64>, limits: Limits, capacity: usize) -> Self {
        Self {
            limits,
            segments: Vec::with_capacity(capacity),
            rest: start,
            cursor: 0,
            first_index: 0,
        }
    }

    /// Bounds for the segments pushed from now on (those queued keep theirs).
    pub fn set_limits(&mut self, limits: Limits) {
        self.limits = limits;
    }

    /// A trajectory from `start` at t = 0 through `waypoints`.
    pub fn through(start: Isometry3<f64>, limits: Limits, waypoints: &[Waypoint]) -> Self {
        let mut t = Self::new(start, limits, waypoints.len().max(16));
        for w in waypoints {
            t.push(w, 0.0);
        }
        t
    }

    /// Append a waypoint after the last one; if the path is already finished at time `now`, the
    /// new segment starts at `now` from the pose held.
    pub fn push(&mut self, w: &Waypoint, now: f64) {
        let (from, t0) = match self.segments.last() {
            Some(s) => (s.to, s.end().max(now)),
            None => (self.rest, now),
        };
        let rotation_to = w.orientation.unwrap_or(from.rotation);
        let to = Isometry3::from_parts(Translation3::from(w.position), rotation_to);
        let d = (to.translation.vector - from.translation.vector).norm();
        let rotation = timed::rotation_between(&from.rotation, &to.rotation);
        let theta = rotation.norm();
        let l = &self.limits;
        let ratio = |limit: f64, amount: f64| {
            if amount > 1e-12 {
                limit / amount
            } else {
                f64::INFINITY
            }
        };
        let mut v = ratio(l.linear_speed, d).min(ratio(l.angular_speed, theta));
        let mut a = ratio(l.linear_acceleration, d).min(ratio(l.angular_acceleration, theta));
        if !v.is_finite() {
            // A zero-length segment: a hold only.
            v = 1e9;
            a = 1e18;
        }
        self.segments.push(Segment {
            t0,
            from,
            to,
            shape: Shape::Straight {
                rotation,
                scaling: Scaling::new(v, a),
            },
            hold_s: w.hold_s,
            oriented: w.orientation.is_some(),
        });
    }

    /// Drop every segment and rest at `pose` (then [`Trajectory::push`] the new path).
    pub fn replace(&mut self, pose: Isometry3<f64>) {
        self.first_index += self.segments.len();
        self.segments.clear();
        self.rest = pose;
        self.cursor = 0;
    }

    /// Where and when the reference arrives at waypoint `index` (counted as
    /// [`Sample::waypoint`]), if it is in the path.
    pub fn arrival(&self, index: usize) -> Option<Arrival> {
        let k = index.checked_sub(self.first_index)?;
        let seg = self.segments.get(k)?;
        Some(Arrival {
            time: seg.t0 + seg.duration(),
            pose: seg.to,
            oriented: seg.oriented,
            last: k + 1 == self.segments.len(),
        })
    }

    /// The index the next waypoint pushed will have.
    pub fn next_index(&self) -> usize {
        self.first_index + self.segments.len()
    }

    /// The index of the first waypoint of the current path.
    pub fn first_index(&self) -> usize {
        self.first_index
    }

    /// Time at which the last waypoint's hold ends.
    pub fn end_time(&self) -> f64 {
        self.segments.last().map_or(0.0, Segment::end)
    }

    /// The final pose of the path.
    pub fn final_pose(&self) -> Isometry3<f64> {
        self.segments.last().map_or(self.rest, |s| s.to)
    }

    /// Segments it holds without reallocating.
    pub fn capacity(&self) -> usize {
        self.segments.capacity()
    }

    /// Number of segments.
    pub fn len(&self) -> usize {
        self.segments.len()
    }

    /// True if there is no segment.
    pub fn is_empty(&self) -> bool {
        self.segments.is_empty()
    }

    /// σ_d(t), σ̇_d(t). Allocation-free; fastest when t increases between calls.
    pub fn sample(&mut self, t: f64) -> Sample {
        if self.segments.is_empty() {
            return Sample {
                pose: self.rest,
                twist: [0.0; 6],
                waypoint: None,
                done: true,
            };
        }
        if self.cursor >= self.segments.len() || t < self.segments[self.cursor].t0 {
            self.cursor = 0;
        }
        while self.cursor + 1 < self.segments.len() && t >= self.segments[self.cursor + 1].t0 {
            self.cursor += 1;
        }
        let k = self.cursor;
        let seg = &self.segments[k];
        let (pose, twist) = seg.at(t);
        let last = k + 1 == self.segments.len();
        Sample {
            pose,
            twist,
            waypoint: Some(self.first_index + k),
            done: last && t >= seg.t0 + seg.duration(),
        }
    }

    /// Append the timed points after `from` (the path's current end, which the caller has
    /// made the reference's pose with [`Trajectory::replace`]), the first segment starting at
    /// `t0`: cubic segments through them ([`timed`]), only the last stopped at. At most the
    /// capacity given at construction is kept without reallocating.
    pub fn push_timed(&mut self, points: &[TimedPoint], t0: f64) {
        let from = self.final_pose();
        let mut start = from;
        let mut prev_t = 0.0;
        // A knot's velocity ends one segment and starts the next: found once.
        let mut v0 = timed::knot_velocity(&from, points, 0);
        for (i, p) in points.iter().enumerate() {
            let v1 = timed::knot_velocity(&from, points, i + 1);
            self.segments.push(Segment {
                t0: t0 + prev_t,
                from: start,
                to: p.pose,
                shape: Shape::Cubic(Cubic::new(&start, &p.pose, &v0, &v1, p.time_s - prev_t)),
                hold_s: 0.0,
                oriented: true,
            });
            start = p.pose;
            prev_t = p.time_s;
            v0 = v1;
        }
    }

    /// Check the timed segment `k` of the current path (counted from [`Trajectory::first_index`])
    /// against the speed and acceleration bounds. A straight segment is timed by the bounds
    /// and always passes. Allocation-free.
    ///
    /// # Errors
    /// The first bound it asks more than.
    pub fn check_segment(&self, k: usize) -> Result<(), Excess> {
        match self.segments.get(k) {
            Some(Segment {
                from,
                shape: Shape::Cubic(c),
                ..
            }) => c.check(from, &self.limits, k),
            _ => Ok(()),
        }
    }

    /// A timed trajectory from `start` through `points` at t = 0, checked segment by segment
    /// against `limits` (off the control thread: it allocates).
    ///
    /// # Errors
    /// The first segment that asks more than a bound.
    pub fn timed(
        start: Isometry3<f64>,
        limits: Limits,
        points: &[TimedPoint],
    ) -> Result<Self, Excess> {
        let mut t = Self::new(start, limits, points.len());
        t.push_timed(points, 0.0);
        (0..t.len()).try_for_each(|k| t.check_segment(k))?;
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const L: Limits = Limits {
        linear_speed: 0.05,
        angular_speed: 0.3,
        linear_acceleration: 0.1,
        angular_acceleration: 0.6,
    };

    fn wp(x: f64, y: f64, z: f64) -> Waypoint {
        Waypoint {
            position: Vector3::new(x, y, z),
            orientation: None,
            hold_s: 0.0,
        }
    }

    #[test]
    fn reaches_waypoints_within_speed_and_acceleration_bounds() {
        let start = Isometry3::translation(0.3, 0.0, 0.5);
        let mut rot = wp(0.3, 0.2, 0.5);
        rot.orientation = Some(UnitQuaternion::from_euler_angles(0.0, 0.0, 0.8));
        rot.hold_s = 0.5;
        let mut t = Trajectory::through(start, L, &[rot, wp(0.3, 0.2, 0.3), wp(0.3, 0.2, 0.3)]);
        let dt = 1e-3;
        let (mut last_v, mut last_w) = (Vector3::zeros(), Vector3::zeros());
        let mut time = 0.0;
        let end = t.end_time();
        while time <= end + 1.0 {
            let s = t.sample(time);
            let v = Vector3::new(s.twist[0], s.twist[1], s.twist[2]);
            let w = Vector3::new(s.twist[3], s.twist[4], s.twist[5]);
            assert!(
                v.norm() <= L.linear_speed + 1e-9,
                "speed {} at t={time}",
                v.norm()
            );
            assert!(w.norm() <= L.angular_speed + 1e-9);
            assert!((v - last_v).norm() / dt <= L.linear_acceleration * 1.001 + 1e-6);
            assert!((w - last_w).norm() / dt <= L.angular_acceleration * 1.001 + 1e-6);
            // The feed-forward is the derivative of the pose.
            let s2 = t.sample(time + 1e-6);
            let num = (s2.pose.translation.vector - s.pose.translation.vector) / 1e-6;
            assert!((num - v).norm() < 1e-4, "ṗ {num} vs v {v} at t={time}");
            let _ = t.sample(time);
            last_v = v;
            last_w = w;
            time += dt;
        }
        let end_sample = t.sample(end + 1.0);
        assert!(end_sample.done);
        assert!((end_sample.pose.translation.vector - Vector3::new(0.3, 0.2, 0.3)).norm() < 1e-12);
        assert!(end_sample.twist.iter().all(|v| *v == 0.0));
        let angle = end_sample
            .pose
            .rotation
            .angle_to(&UnitQuaternion::from_euler_angles(0.0, 0.0, 0.8));
        assert!(angle < 1e-9);
    }

    #[test]
    fn push_after_the_end_starts_now() {
        let mut t = Trajectory::new(Isometry3::identity(), L, 4);
        assert!(t.sample(3.0).done);
        t.push(&wp(0.01, 0.0, 0.0), 10.0);
        assert_eq!(t.sample(10.0).pose.translation.vector, Vector3::zeros());
        assert!(t.sample(10.0 + t.end_time()).done);
        t.replace(Isometry3::translation(1.0, 0.0, 0.0));
        assert!(t.is_empty());
        assert_eq!(t.sample(0.0).pose.translation.vector.x, 1.0);
    }
}
