//! `cartesian_control_msgs/action/FollowCartesianTrajectory` (UniversalRobots'
//! Universal_Robots_ROS_cartesian_control_msgs, branch ros2-main @
//! 6fc8eff412413647e379091aa389804b7a48edf7; the same definitions as `tests/interfaces/`):
//! its messages as serde mirrors (field order is the CDR wire format), and what each field of a
//! goal means to setik:
//! - `trajectory.header.stamp`: when to start; zero now. A stamp more than [`STAMP_GRACE_S`] in
//!   the past is refused with `OLD_HEADER_TIMESTAMP` (the grace covers a stamp of "now" that
//!   took a few milliseconds to arrive). The frame is placed at that stamp, or at the latest
//!   transform for a stamp in the future.
//! - `trajectory.header.frame_id`: any TF frame connected to the base (empty: the base); the
//!   tolerances' axes are its axes.
//! - `trajectory.controlled_frame`: empty, or the operational frame (the tip, or the tool
//!   when the configuration has one); anything else is `INVALID_GOAL`.
//! - `points[].time_from_start`: after the previous point's, the first after 0 (the trajectory
//!   starts at the reference's pose, at rest). Intermediate points are passed through
//!   ([`crate::trajectory::timed`]); only the last is waited for, by the node's arrival rule.
//! - `points[].twist`: a non-zero twist at an intermediate point is the reference's velocity
//!   there (feed-forward, in the trajectory's frame); zero lets setik choose it. The last point's
//!   must be zero: the arm stops there. `acceleration` and `jerk` are not used.
//! - `points[].posture`: joint names must be the chain's, one finite value each
//!   (`INVALID_POSTURE` otherwise). The last point that gives one sets the posture for the
//!   whole trajectory: a joint-position task at the bottom of the hierarchy, in the null space
//!   of every task above, towards those values (the joints it does not name are held where the
//!   tasks above put them); the hierarchy's own optimization levels (the twins) are off
//!   meanwhile, so that the posture has that null space to itself. The safety tasks stay above
//!   it: a posture beyond a threshold is not reached.
//! - `path_tolerance` / `goal_tolerance`: per axis of the trajectory's frame (position [m],
//!   orientation as the rotation vector's components [rad]); 0 on an axis: unchecked on the
//!   path, the node's goal tolerance at the goal. Their `twist_error` and `acceleration_error`
//!   are not checked by setik and must be 0.
//! - `goal_time_tolerance`: 0 is the node's `goal_time_tolerance`.
//! - A trajectory whose times ask more than the node's speed or acceleration bounds is refused
//!   (`INVALID_GOAL`, naming the segment).

use std::collections::HashMap;

use nalgebra::{Isometry3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use super::msg::{Header, Pose, RosDuration, Time, Twist, Vector3Msg};
use crate::trajectory::{Limits, TimedOptions, TimedPoint, Tolerance, Trajectory};

/// The action's package and type.
pub const ACTION_TYPE: (&str, &str) = ("cartesian_control_msgs", "FollowCartesianTrajectory");

/// How far in the past a start stamp may be and still mean "now" [s].
pub const STAMP_GRACE_S: f64 = 0.1;

/// Result codes (FollowCartesianTrajectory.action).
pub mod code {
    /// The last point was reached.
    pub const SUCCESSFUL: i32 = 0;
    /// A bad goal, or one ended by another command.
    pub const INVALID_GOAL: i32 = -1;
    /// A start stamp in the past.
    pub const OLD_HEADER_TIMESTAMP: i32 = -3;
    /// The tracking left the path tolerance.
    pub const PATH_TOLERANCE_VIOLATED: i32 = -4;
    /// The last point was not reached (blocked or timed out).
    pub const GOAL_TOLERANCE_VIOLATED: i32 = -5;
    /// A posture with an unknown joint or a bad value.
    pub const INVALID_POSTURE: i32 = -6;
}

/// geometry_msgs/Accel (the layout of a Twist).
pub type Accel = Twist;

/// cartesian_control_msgs/CartesianPosture.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CartesianPosture {
    /// Joint names.
    #[serde(deserialize_with = "super::bounded::field::names")]
    pub posture_joint_names: Vec<String>,
    /// One value each [rad or m].
    #[serde(deserialize_with = "super::bounded::field::posture_values")]
    pub posture_joint_values: Vec<f64>,
}

/// cartesian_control_msgs/CartesianTrajectoryPoint.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CartesianTrajectoryPoint {
    /// From the trajectory's start.
    pub time_from_start: RosDuration,
    /// Pose of the controlled frame.
    pub pose: Pose,
    /// Its twist there.
    pub twist: Twist,
    /// Not used.
    pub acceleration: Accel,
    /// Not used.
    pub jerk: Accel,
    /// Joint values for the null space.
    pub posture: CartesianPosture,
}

/// cartesian_control_msgs/CartesianTrajectory.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CartesianTrajectory {
    /// Start stamp and frame.
    pub header: Header,
    /// The points.
    #[serde(deserialize_with = "super::bounded::field::points")]
    pub points: Vec<CartesianTrajectoryPoint>,
    /// The frame the poses are of.
    #[serde(deserialize_with = "super::bounded::field::controlled_frame")]
    pub controlled_frame: String,
}

/// cartesian_control_msgs/CartesianTolerance.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct CartesianTolerance {
    /// Per axis [m].
    pub position_error: Vector3Msg,
    /// Per axis [rad].
    pub orientation_error: Vector3Msg,
    /// Not checked: must be 0.
    pub twist_error: Twist,
    /// Not checked: must be 0.
    pub acceleration_error: Accel,
}

/// FollowCartesianTrajectory_Goal.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    /// The trajectory.
    pub trajectory: CartesianTrajectory,
    /// Along the path.
    pub path_tolerance: CartesianTolerance,
    /// At the last point.
    pub goal_tolerance: CartesianTolerance,
    /// After the last point's time.
    pub goal_time_tolerance: RosDuration,
}

/// FollowCartesianTrajectory_Result.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GoalResult {
    /// [`code`].
    pub error_code: i32,
    /// Why, for a person.
    pub error_string: String,
}

/// FollowCartesianTrajectory_Feedback.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Feedback {
    /// Stamp and the base frame.
    pub header: Header,
    /// The operational frame.
    pub controlled_frame: String,
    /// The reference.
    pub desired: CartesianTrajectoryPoint,
    /// The tip (tool).
    pub actual: CartesianTrajectoryPoint,
    /// desired − actual: the position difference and the rotation R_d·Rᵀ.
    pub error: CartesianTrajectoryPoint,
}

/// A goal refused: its result code and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    /// [`code`].
    pub code: i32,
    /// Names the point and the field.
    pub why: String,
}

impl Refusal {
    fn invalid(why: impl Into<String>) -> Self {
        Self {
            code: code::INVALID_GOAL,
            why: why.into(),
        }
    }
}

/// What a goal is checked against.
#[derive(Debug)]
pub struct GoalContext<'a> {
    /// TF, with the arm's own links.
    pub frames: &'a super::tf::Resolver,
    /// The operational frame's name.
    pub controlled: &'a str,
    /// The chain's joints by name.
    pub joints: &'a HashMap<String, usize>,
    /// The node's speed and acceleration bounds.
    pub limits: Limits,
    /// Where the reference is (the last status report's desired pose); `None` before the
    /// first state.
    pub start: Option<Isometry3<f64>>,
    /// Now, on the node's clock [s].
    pub now_s: f64,
    /// Most points a trajectory may have.
    pub max_points: usize,
}

/// A goal as the controller takes it.
#[derive(Debug, Clone, PartialEq)]
pub struct Checked {
    /// Base frame, times from the start.
    pub points: Vec<TimedPoint>,
    /// From now to the start [s].
    pub delay_s: f64,
    /// The tolerances and the posture.
    pub options: TimedOptions,
}

fn secs(t: &Time) -> f64 {
    f64::from(t.sec) + f64::from(t.nanosec) * 1e-9
}

fn vector(v: &Vector3Msg) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// A tolerance's per-axis bounds; `None` if every axis is 0.
fn tolerance(t: &CartesianTolerance, name: &str) -> Result<Option<Tolerance>, Refusal> {
    let unused = [t.twist_error, t.acceleration_error];
    for (field, tw) in ["twist_error", "acceleration_error"].iter().zip(unused) {
        let v = [tw.linear, tw.angular].map(|v| vector(&v));
        if v.iter().flatten().any(|x| *x != 0.0) {
            return Err(Refusal::invalid(format!(
                "{name}.{field} is {v:?}: setik does not check it; leave it 0"
            )));
        }
    }
    let p = vector(&t.position_error);
    let o = vector(&t.orientation_error);
    let all = [p[0], p[1], p[2], o[0], o[1], o[2]];
    if let Some((i, v)) = all
        .iter()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
    {
        return Err(Refusal::invalid(format!(
            "{name}.{} is {v}: must be ≥ 0 (0: the node's default)",
            [
                "position_error.x",
                "position_error.y",
                "position_error.z",
                "orientation_error.x",
                "orientation_error.y",
                "orientation_error.z"
            ][i]
        )));
    }
    Ok(all.iter().any(|v| *v > 0.0).then_some(Tolerance(all)))
}

/// The posture of a point in model order (NaN where it names no joint).
fn posture(
    p: &CartesianPosture,
    index: usize,
    joints: &HashMap<String, usize>,
) -> Result<Option<Vec<f64>>, Refusal> {
    let refuse = |why: String| Refusal {
        code: code::INVALID_POSTURE,
        why: format!("points[{index}].posture: {why}"),
    };
    let (names, values) = (&p.posture_joint_names, &p.posture_joint_values);
    if names.is_empty() && values.is_empty() {
        return Ok(None);
    }
    if names.len() != values.len() {
        return Err(refuse(format!(
            "{} posture_joint_names and {} posture_joint_values: give one value per name",
            names.len(),
            values.len()
        )));
    }
    let mut out = vec![f64::NAN; joints.len()];
    for (name, v) in names.iter().zip(values) {
        let Some(&j) = joints.get(name) else {
            return Err(refuse(format!(
                "unknown joint {name:?}; the chain's joints are {}",
                super::inputs::joint_list(joints)
            )));
        };
        if !v.is_finite() {
            return Err(refuse(format!(
                "the value of {name:?} is {v}: must be finite"
            )));
        }
        if !out[j].is_nan() {
            return Err(refuse(format!("joint {name:?} is named twice")));
        }
        out[j] = *v;
    }
    Ok(Some(out))
}

/// A point's twist in the base frame, `None` if zero.
fn twist(
    tw: &Twist,
    index: usize,
    frame: &UnitQuaternion<f64>,
) -> Result<Option<[f64; 6]>, Refusal> {
    let (l, a) = (vector(&tw.linear), vector(&tw.angular));
    let all = [l[0], l[1], l[2], a[0], a[1], a[2]];
    if let Some((i, v)) = all.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Refusal::invalid(format!(
            "points[{index}].twist.{} is {v}: every entry must be finite",
            super::inputs::TWIST_FIELDS[i]
        )));
    }
    if all.iter().all(|v| *v == 0.0) {
        return Ok(None);
    }
    Ok(Some(super::inputs::turned(frame, &all)))
}

/// Check a goal and turn it into the controller's terms.
///
/// # Errors
/// [`Refusal`] with the result code and a reason naming the point and the field.
pub fn check(goal: &Goal, ctx: &GoalContext<'_>) -> Result<Checked, Refusal> {
    let tr = &goal.trajectory;
    let cf = tr.controlled_frame.trim_start_matches('/');
    if !(cf.is_empty() || cf == ctx.controlled) {
        return Err(Refusal::invalid(format!(
            "trajectory.controlled_frame {:?} is not the operational frame {:?} (or empty): setik moves that frame (robot.tip, or robot.tool)",
            tr.controlled_frame, ctx.controlled
        )));
    }
    if tr.points.is_empty() {
        return Err(Refusal::invalid(
            "trajectory.points is empty: give at least one point",
        ));
    }
    if tr.points.len() > ctx.max_points {
        return Err(Refusal::invalid(format!(
            "trajectory.points has {} points; at most {}",
            tr.points.len(),
            ctx.max_points
        )));
    }
    let stamp = secs(&tr.header.stamp);
    let delay_s = if stamp == 0.0 { 0.0 } else { stamp - ctx.now_s };
    if delay_s < -STAMP_GRACE_S {
        return Err(Refusal {
            code: code::OLD_HEADER_TIMESTAMP,
            why: format!(
                "trajectory.header.stamp {stamp:.3} is {:.3} s in the past (more than {STAMP_GRACE_S} s): zero starts now",
                -delay_s
            ),
        });
    }
    // The frame where the trajectory starts: at its stamp, or the latest for one to come.
    let at = if delay_s > 0.0 {
        Time::default()
    } else {
        tr.header.stamp
    };
    let base_from = ctx
        .frames
        .base_from(&tr.header.frame_id, &at)
        .map_err(|e| Refusal::invalid(format!("trajectory.header.frame_id: {e}")))?
        .unwrap_or_else(Isometry3::identity);
    let mut points = Vec::with_capacity(tr.points.len());
    let mut last_posture = None;
    let mut prev = 0.0;
    for (i, p) in tr.points.iter().enumerate() {
        let t = p.time_from_start.as_secs_f64();
        if t <= prev || p.time_from_start.nanosec >= 1_000_000_000 {
            return Err(Refusal::invalid(format!(
                "points[{i}].time_from_start {t} s is not after {}: times must increase, the first after 0 (the trajectory starts where the reference is)",
                if i == 0 { "0".to_string() } else { format!("points[{}]'s {prev} s", i - 1) }
            )));
        }
        prev = t;
        let w = super::inputs::goal_pose("", &p.pose, ctx.frames.base())
            .map_err(|e| Refusal::invalid(format!("points[{i}].pose: {e}")))?;
        let pose = base_from
            * Isometry3::from_parts(
                w.position.into(),
                w.orientation.unwrap_or_else(UnitQuaternion::identity),
            );
        let twist = twist(&p.twist, i, &base_from.rotation)?;
        if i + 1 == tr.points.len() && twist.is_some() {
            return Err(Refusal::invalid(format!(
                "points[{i}].twist is not zero: the last point is where the arm stops"
            )));
        }
        if let Some(q) = posture(&p.posture, i, ctx.joints)? {
            last_posture = Some(q);
        }
        points.push(TimedPoint {
            time_s: t,
            pose,
            twist,
        });
    }
    let gt = goal.goal_time_tolerance.as_secs_f64();
    let posture = match last_posture {
        None => None,
        Some(q) if q.len() <= crate::task::MAX_ROWS => {
            let mut p = [f64::NAN; crate::task::MAX_ROWS];
            p[..q.len()].copy_from_slice(&q);
            Some(p)
        }
        Some(q) => {
            return Err(Refusal {
                code: code::INVALID_POSTURE,
                why: format!(
                    "a posture for {} joints: setik's posture task holds at most {}",
                    q.len(),
                    crate::task::MAX_ROWS
                ),
            })
        }
    };
    let options = TimedOptions {
        posture,
        frame: base_from.rotation,
        path: tolerance(&goal.path_tolerance, "path_tolerance")?,
        goal: tolerance(&goal.goal_tolerance, "goal_tolerance")?,
        time_tolerance_s: (gt > 0.0).then_some(gt),
    };
    let Some(start) = ctx.start else {
        return Err(Refusal::invalid(
            "no joint state received yet: the start pose is unknown",
        ));
    };
    Trajectory::timed(start, ctx.limits, &points).map_err(|e| Refusal::invalid(e.to_string()))?;
    Ok(Checked {
        points,
        delay_s: delay_s.max(0.0),
        options,
    })
}

/// A point of the feedback at `pose`.
fn at(pose: &Isometry3<f64>) -> CartesianTrajectoryPoint {
    CartesianTrajectoryPoint {
        pose: Pose::from_isometry(pose),
        ..Default::default()
    }
}

/// The feedback for a reference `desired` and the tip at `actual`.
pub fn feedback(
    header: Header,
    controlled_frame: &str,
    desired: &Isometry3<f64>,
    actual: &Isometry3<f64>,
) -> Feedback {
    let error = Isometry3::from_parts(
        (desired.translation.vector - actual.translation.vector).into(),
        desired.rotation * actual.rotation.inverse(),
    );
    Feedback {
        header,
        controlled_frame: controlled_frame.to_string(),
        desired: at(desired),
        actual: at(actual),
        error: at(&error),
    }
}
