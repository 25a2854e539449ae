//! Serde mirrors of the ROS 2 messages the node uses. Field order *is* the CDR wire format, so
//! each struct follows its `.msg` definition exactly (linked).

use serde::{Deserialize, Serialize};

/// builtin_interfaces/msg/Time
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}

impl Time {
    /// From seconds since the epoch (wall clock).
    pub fn from_secs_f64(s: f64) -> Self {
        let sec = s.floor();
        Self {
            sec: sec as i32,
            nanosec: ((s - sec) * 1e9) as u32,
        }
    }
    /// Now, wall clock.
    pub fn now() -> Self {
        let d = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        Self {
            sec: d.as_secs() as i32,
            nanosec: d.subsec_nanos(),
        }
    }
}

/// [std_msgs/msg/Header](https://github.com/ros2/common_interfaces/blob/rolling/std_msgs/msg/Header.msg)
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Stamp.
    pub stamp: Time,
    /// Frame.
    #[serde(deserialize_with = "super::bounded::field::frame_id")]
    pub frame_id: String,
}

/// [sensor_msgs/msg/JointState](https://github.com/ros2/common_interfaces/blob/rolling/sensor_msgs/msg/JointState.msg)
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// Header.
    pub header: Header,
    /// Joint names.
    #[serde(deserialize_with = "super::bounded::field::names")]
    pub name: Vec<String>,
    /// Positions [rad or m].
    #[serde(deserialize_with = "super::bounded::field::positions")]
    pub position: Vec<f64>,
    /// Velocities [rad/s or m/s].
    #[serde(deserialize_with = "super::bounded::field::velocities")]
    pub velocity: Vec<f64>,
    /// Efforts.
    #[serde(deserialize_with = "super::bounded::field::efforts")]
    pub effort: Vec<f64>,
}
impl ros2_client::Message for JointState {}

/// geometry_msgs/msg/Point
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// x [m]
    pub x: f64,
    /// y [m]
    pub y: f64,
    /// z [m]
    pub z: f64,
}

/// geometry_msgs/msg/Quaternion
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x
    pub x: f64,
    /// y
    pub y: f64,
    /// z
    pub z: f64,
    /// w
    pub w: f64,
}

/// [geometry_msgs/msg/Pose](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/Pose.msg)
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// The message of a pose (position, unit quaternion).
    pub fn from_isometry(t: &nalgebra::Isometry3<f64>) -> Self {
        let p = t.translation.vector;
        let r = t.rotation;
        Pose {
            position: Point {
                x: p.x,
                y: p.y,
                z: p.z,
            },
            orientation: Quaternion {
                x: r.i,
                y: r.j,
                z: r.k,
                w: r.w,
            },
        }
    }
}

/// [geometry_msgs/msg/PoseStamped](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/PoseStamped.msg)
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Header.
    pub header: Header,
    /// Pose.
    pub pose: Pose,
}
impl ros2_client::Message for PoseStamped {}

/// [geometry_msgs/msg/PoseArray](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/PoseArray.msg)
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseArray {
    /// Header.
    pub header: Header,
    /// Poses.
    #[serde(deserialize_with = "super::bounded::field::poses")]
    pub poses: Vec<Pose>,
}
impl ros2_client::Message for PoseArray {}

/// std_msgs/msg/MultiArrayDimension
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiArrayDimension {
    /// Label.
    pub label: String,
    /// Size.
    pub size: u32,
    /// Stride.
    pub stride: u32,
}

/// std_msgs/msg/MultiArrayLayout
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiArrayLayout {
    /// Dimensions.
    pub dim: Vec<MultiArrayDimension>,
    /// Offset.
    pub data_offset: u32,
}

/// [std_msgs/msg/Float64MultiArray](https://github.com/ros2/common_interfaces/blob/rolling/std_msgs/msg/Float64MultiArray.msg):
/// the command of ros2_control's JointGroupVelocityController.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Float64MultiArray {
    /// Layout (empty for a flat vector, as ros2_control expects).
    pub layout: MultiArrayLayout,
    /// Values [rad/s].
    pub data: Vec<f64>,
}
impl ros2_client::Message for Float64MultiArray {}

/// [kinova_msgs/msg/JointVelocity](https://github.com/Kinovarobotics/kinova-ros/blob/master/kinova_msgs/msg/JointVelocity.msg):
/// the kinova driver's joint velocity command, in **deg/s**.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct KinovaJointVelocity {
    /// [deg/s]
    pub joint1: f32,
    /// [deg/s]
    pub joint2: f32,
    /// [deg/s]
    pub joint3: f32,
    /// [deg/s]
    pub joint4: f32,
    /// [deg/s]
    pub joint5: f32,
    /// [deg/s]
    pub joint6: f32,
    /// [deg/s]
    pub joint7: f32,
}
impl ros2_client::Message for KinovaJointVelocity {}

/// [builtin_interfaces/msg/Duration](https://github.com/ros2/rcl_interfaces/blob/rolling/builtin_interfaces/msg/Duration.msg).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RosDuration {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, 0..1e9.
    pub nanosec: u32,
}

impl RosDuration {
    /// From seconds (≥ 0).
    pub fn from_secs_f64(s: f64) -> Self {
        let s = s.max(0.0);
        let sec = s.floor();
        Self {
            sec: sec as i32,
            nanosec: ((s - sec) * 1e9).round().min(999_999_999.0) as u32,
        }
    }

    /// In seconds.
    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

/// [trajectory_msgs/msg/JointTrajectoryPoint](https://github.com/ros2/common_interfaces/blob/rolling/trajectory_msgs/msg/JointTrajectoryPoint.msg).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectoryPoint {
    /// [rad]
    pub positions: Vec<f64>,
    /// [rad/s]
    pub velocities: Vec<f64>,
    /// [rad/s²] (empty: not given)
    pub accelerations: Vec<f64>,
    /// (empty)
    pub effort: Vec<f64>,
    /// From the trajectory's start (its header stamp; zero: when received).
    pub time_from_start: RosDuration,
}

/// [trajectory_msgs/msg/JointTrajectory](https://github.com/ros2/common_interfaces/blob/rolling/trajectory_msgs/msg/JointTrajectory.msg):
/// what joint_trajectory_controller takes on `~/joint_trajectory`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectory {
    /// Stamp zero: start when received.
    pub header: Header,
    /// The joints, in the points' order.
    pub joint_names: Vec<String>,
    /// The points.
    pub points: Vec<JointTrajectoryPoint>,
}
impl ros2_client::Message for JointTrajectory {}

/// [rosgraph_msgs/msg/Clock](https://github.com/ros2/rcl_interfaces/blob/rolling/rosgraph_msgs/msg/Clock.msg):
/// what simulators and `ros2 bag play --clock` publish on `/clock`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    /// Simulated time.
    pub clock: Time,
}
impl ros2_client::Message for Clock {}

/// [std_msgs/msg/String](https://github.com/ros2/common_interfaces/blob/rolling/std_msgs/msg/String.msg)
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StringMsg {
    /// Text.
    #[serde(deserialize_with = "super::bounded::field::urdf")]
    pub data: String,
}
impl ros2_client::Message for StringMsg {}

/// diagnostic_msgs/msg/KeyValue
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct KeyValue {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// [diagnostic_msgs/msg/DiagnosticStatus](https://github.com/ros2/common_interfaces/blob/rolling/diagnostic_msgs/msg/DiagnosticStatus.msg)
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// OK = 0, WARN = 1, ERROR = 2, STALE = 3.
    pub level: u8,
    /// Name.
    pub name: String,
    /// Message.
    pub message: String,
    /// Hardware id.
    pub hardware_id: String,
    /// Values.
    pub values: Vec<KeyValue>,
}

/// [diagnostic_msgs/msg/DiagnosticArray](https://github.com/ros2/common_interfaces/blob/rolling/diagnostic_msgs/msg/DiagnosticArray.msg)
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticArray {
    /// Header.
    pub header: Header,
    /// Statuses.
    pub status: Vec<DiagnosticStatus>,
}
impl ros2_client::Message for DiagnosticArray {}

/// [geometry_msgs/msg/Vector3](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/Vector3.msg)
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3Msg {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// [geometry_msgs/msg/Twist](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/Twist.msg)
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// [m/s]
    pub linear: Vector3Msg,
    /// [rad/s]
    pub angular: Vector3Msg,
}

/// [geometry_msgs/msg/TwistStamped](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/TwistStamped.msg)
/// (MoveIt Servo's `delta_twist_cmds`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistStamped {
    /// The frame the twist is given in.
    pub header: Header,
    /// The twist.
    pub twist: Twist,
}
impl ros2_client::Message for TwistStamped {}

/// [control_msgs/msg/JointJog](https://github.com/ros-controls/control_msgs/blob/master/control_msgs/msg/JointJog.msg)
/// (MoveIt Servo's `delta_joint_cmds`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointJog {
    /// Header.
    pub header: Header,
    /// Joints jogged.
    #[serde(deserialize_with = "super::bounded::field::names")]
    pub joint_names: Vec<String>,
    /// Position increments (MoveIt Servo ignores them for velocity jogging, and so does setik).
    #[serde(deserialize_with = "super::bounded::field::displacements")]
    pub displacements: Vec<f64>,
    /// Velocities [rad/s or m/s], one per name.
    #[serde(deserialize_with = "super::bounded::field::jog_velocities")]
    pub velocities: Vec<f64>,
    /// Duration [s] (unused, as in MoveIt Servo).
    pub duration: f64,
}
impl ros2_client::Message for JointJog {}

/// std_srvs/srv/Trigger request: no field but the placeholder every empty IDL struct gets.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TriggerRequest {
    /// rosidl's placeholder member of an empty request.
    pub structure_needs_at_least_one_member: u8,
}

/// std_srvs/srv/Trigger response.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TriggerResponse {
    /// Whether the call did what it asked.
    pub success: bool,
    /// What happened.
    pub message: String,
}

/// [geometry_msgs/msg/Transform](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/Transform.msg)
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation [m].
    pub translation: Vector3Msg,
    /// Rotation.
    pub rotation: Quaternion,
}

/// [geometry_msgs/msg/TransformStamped](https://github.com/ros2/common_interfaces/blob/rolling/geometry_msgs/msg/TransformStamped.msg):
/// `child_frame_id` placed in `header.frame_id`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// The parent frame and the stamp.
    pub header: Header,
    /// The child frame.
    #[serde(deserialize_with = "super::bounded::field::child_frame_id")]
    pub child_frame_id: String,
    /// The child in the parent.
    pub transform: Transform,
}

/// [tf2_msgs/msg/TFMessage](https://github.com/ros2/geometry2/blob/rolling/tf2_msgs/msg/TFMessage.msg):
/// what `/tf` and `/tf_static` carry.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    /// Transforms.
    #[serde(deserialize_with = "super::bounded::field::transforms")]
    pub transforms: Vec<TransformStamped>,
}
impl ros2_client::Message for TfMessage {}
