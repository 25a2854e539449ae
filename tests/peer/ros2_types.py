"""ROS 2 message types as Cyclone DDS IDL structs, with their ROS 2 DDS type names, so that a
plain Cyclone DDS participant talks to ROS 2 nodes (rmw_cyclonedds does exactly this)."""

from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float32, float64, int32, sequence, uint8, uint32


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class Duration(IdlStruct, typename="builtin_interfaces::msg::dds_::Duration_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class JointTrajectoryPoint(IdlStruct, typename="trajectory_msgs::msg::dds_::JointTrajectoryPoint_"):
    positions: sequence[float64] = field(default_factory=list)
    velocities: sequence[float64] = field(default_factory=list)
    accelerations: sequence[float64] = field(default_factory=list)
    effort: sequence[float64] = field(default_factory=list)
    time_from_start: Duration = field(default_factory=Duration)


@dataclass
class JointTrajectory(IdlStruct, typename="trajectory_msgs::msg::dds_::JointTrajectory_"):
    header: Header = field(default_factory=Header)
    joint_names: sequence[str] = field(default_factory=list)
    points: sequence[JointTrajectoryPoint] = field(default_factory=list)


@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header = field(default_factory=Header)
    name: sequence[str] = field(default_factory=list)
    position: sequence[float64] = field(default_factory=list)
    velocity: sequence[float64] = field(default_factory=list)
    effort: sequence[float64] = field(default_factory=list)


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
class PoseArray(IdlStruct, typename="geometry_msgs::msg::dds_::PoseArray_"):
    header: Header = field(default_factory=Header)
    poses: sequence[Pose] = field(default_factory=list)


@dataclass
class MultiArrayDimension(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayDimension_"):
    label: str = ""
    size: uint32 = 0
    stride: uint32 = 0


@dataclass
class MultiArrayLayout(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayLayout_"):
    dim: sequence[MultiArrayDimension] = field(default_factory=list)
    data_offset: uint32 = 0


@dataclass
class Float64MultiArray(IdlStruct, typename="std_msgs::msg::dds_::Float64MultiArray_"):
    layout: MultiArrayLayout = field(default_factory=MultiArrayLayout)
    data: sequence[float64] = field(default_factory=list)


@dataclass
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    clock: Time = field(default_factory=Time)


@dataclass
class String(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str = ""


@dataclass
class KinovaJointVelocity(IdlStruct, typename="kinova_msgs::msg::dds_::JointVelocity_"):
    joint1: float32 = 0.0
    joint2: float32 = 0.0
    joint3: float32 = 0.0
    joint4: float32 = 0.0
    joint5: float32 = 0.0
    joint6: float32 = 0.0
    joint7: float32 = 0.0


@dataclass
class KeyValue(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    key: str = ""
    value: str = ""


@dataclass
class DiagnosticStatus(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    level: uint8 = 0
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: sequence[KeyValue] = field(default_factory=list)


@dataclass
class DiagnosticArray(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    header: Header = field(default_factory=Header)
    status: sequence[DiagnosticStatus] = field(default_factory=list)


# rmw_dds_common: what `ros2 node list` reads (Jazzy: 16-byte GIDs).
from cyclonedds.idl.types import array  # noqa: E402


@dataclass
class Gid(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    data: array[uint8, 16] = field(default_factory=lambda: [0] * 16)


@dataclass
class NodeEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    node_namespace: str = ""
    node_name: str = ""
    reader_gid_seq: sequence[Gid] = field(default_factory=list)
    writer_gid_seq: sequence[Gid] = field(default_factory=list)


@dataclass
class ParticipantEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"):
    gid: Gid = field(default_factory=Gid)
    node_entities_info_seq: sequence[NodeEntitiesInfo] = field(default_factory=list)


# rcl_interfaces: parameters and rosout.
from cyclonedds.idl.types import int64, uint64  # noqa: E402


@dataclass
class ParameterValue(IdlStruct, typename="rcl_interfaces::msg::dds_::ParameterValue_"):
    type: uint8 = 0
    bool_value: bool = False
    integer_value: int64 = 0
    double_value: float64 = 0.0
    string_value: str = ""
    byte_array_value: sequence[uint8] = field(default_factory=list)
    bool_array_value: sequence[bool] = field(default_factory=list)
    integer_array_value: sequence[int64] = field(default_factory=list)
    double_array_value: sequence[float64] = field(default_factory=list)
    string_array_value: sequence[str] = field(default_factory=list)


@dataclass
class Parameter(IdlStruct, typename="rcl_interfaces::msg::dds_::Parameter_"):
    name: str = ""
    value: ParameterValue = field(default_factory=ParameterValue)


@dataclass
class SetParametersResult(IdlStruct, typename="rcl_interfaces::msg::dds_::SetParametersResult_"):
    successful: bool = False
    reason: str = ""


@dataclass
class FloatingPointRange(IdlStruct, typename="rcl_interfaces::msg::dds_::FloatingPointRange_"):
    from_value: float64 = 0.0
    to_value: float64 = 0.0
    step: float64 = 0.0


@dataclass
class IntegerRange(IdlStruct, typename="rcl_interfaces::msg::dds_::IntegerRange_"):
    from_value: int64 = 0
    to_value: int64 = 0
    step: uint64 = 0


@dataclass
class ParameterDescriptor(IdlStruct, typename="rcl_interfaces::msg::dds_::ParameterDescriptor_"):
    name: str = ""
    type: uint8 = 0
    description: str = ""
    additional_constraints: str = ""
    read_only: bool = False
    dynamic_typing: bool = False
    floating_point_range: sequence[FloatingPointRange, 1] = field(default_factory=list)
    integer_range: sequence[IntegerRange, 1] = field(default_factory=list)


@dataclass
class ListParametersResult(IdlStruct, typename="rcl_interfaces::msg::dds_::ListParametersResult_"):
    names: sequence[str] = field(default_factory=list)
    prefixes: sequence[str] = field(default_factory=list)


@dataclass
class Log(IdlStruct, typename="rcl_interfaces::msg::dds_::Log_"):
    stamp: Time = field(default_factory=Time)
    level: uint8 = 0
    name: str = ""
    msg: str = ""
    file: str = ""
    function: str = ""
    line: uint32 = 0


# The six parameter services: request and response fields in .srv order.
PARAMETER_SERVICES = {
    "list_parameters": ("ListParameters", [("prefixes", sequence[str]), ("depth", uint64)],
                        [("result", ListParametersResult)]),
    "get_parameters": ("GetParameters", [("names", sequence[str])], [("values", sequence[ParameterValue])]),
    "get_parameter_types": ("GetParameterTypes", [("names", sequence[str])], [("types", sequence[uint8])]),
    "describe_parameters": ("DescribeParameters", [("names", sequence[str])],
                            [("descriptors", sequence[ParameterDescriptor])]),
    "set_parameters": ("SetParameters", [("parameters", sequence[Parameter])],
                       [("results", sequence[SetParametersResult])]),
    "set_parameters_atomically": ("SetParametersAtomically", [("parameters", sequence[Parameter])],
                                  [("result", SetParametersResult)]),
}

# rmw_cyclonedds puts this before every request and reply: {uint64 client guid; int64 seq}.
CYCLONE_HEADER = [("client_guid", uint64), ("sequence_number", int64)]


def _struct(name, typename, fields):
    import types
    from dataclasses import dataclass as _dc

    def body(ns):
        ns["__annotations__"] = dict(fields)
    cls = types.new_class(name, (IdlStruct,), {"typename": typename}, body)
    return _dc(cls)


# The node's std_srvs/Trigger services: rosidl gives an empty request its placeholder member.
TRIGGER = ("Trigger", [("structure_needs_at_least_one_member", uint8)], [("success", bool), ("message", str)])
SERVICES = {
    **{name: ("rcl_interfaces",) + spec for name, spec in PARAMETER_SERVICES.items()},
    "pause": ("std_srvs",) + TRIGGER,
    "resume": ("std_srvs",) + TRIGGER,
    "cancel": ("std_srvs",) + TRIGGER,
}


def service_types(service, cyclone):
    """(Request, Response) IDL structs of one of the node's services, bare (Fast DDS: the id is
    in the sample identity) or with the Cyclone header first."""
    pkg, srv, req, resp = SERVICES[service]
    scope = pkg if "::" in pkg else f"{pkg}::srv"
    head = CYCLONE_HEADER if cyclone else []
    suffix = "Cyclone" if cyclone else ""
    return (
        _struct(f"{srv}Request{suffix}", f"{scope}::dds_::{srv}_Request_", head + req),
        _struct(f"{srv}Response{suffix}", f"{scope}::dds_::{srv}_Response_", head + resp),
    )


# visualization_msgs/Marker (Jazzy), for ~/obstacles and ~/markers.
@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class ColorRGBA(IdlStruct, typename="std_msgs::msg::dds_::ColorRGBA_"):
    r: float32 = 0.0
    g: float32 = 0.0
    b: float32 = 0.0
    a: float32 = 0.0


@dataclass
class CompressedImage(IdlStruct, typename="sensor_msgs::msg::dds_::CompressedImage_"):
    header: Header = field(default_factory=Header)
    format: str = ""
    data: sequence[uint8] = field(default_factory=list)


@dataclass
class UVCoordinate(IdlStruct, typename="visualization_msgs::msg::dds_::UVCoordinate_"):
    u: float32 = 0.0
    v: float32 = 0.0


@dataclass
class MeshFile(IdlStruct, typename="visualization_msgs::msg::dds_::MeshFile_"):
    filename: str = ""
    data: sequence[uint8] = field(default_factory=list)


@dataclass
class Marker(IdlStruct, typename="visualization_msgs::msg::dds_::Marker_"):
    header: Header = field(default_factory=Header)
    ns: str = ""
    id: int32 = 0
    type: int32 = 0
    action: int32 = 0
    pose: Pose = field(default_factory=Pose)
    scale: Vector3 = field(default_factory=Vector3)
    color: ColorRGBA = field(default_factory=ColorRGBA)
    lifetime: Duration = field(default_factory=Duration)
    frame_locked: bool = False
    points: sequence[Point] = field(default_factory=list)
    colors: sequence[ColorRGBA] = field(default_factory=list)
    texture_resource: str = ""
    texture: CompressedImage = field(default_factory=CompressedImage)
    uv_coordinates: sequence[UVCoordinate] = field(default_factory=list)
    text: str = ""
    mesh_resource: str = ""
    mesh_file: MeshFile = field(default_factory=MeshFile)
    mesh_use_embedded_materials: bool = False


@dataclass
class MarkerArray(IdlStruct, typename="visualization_msgs::msg::dds_::MarkerArray_"):
    markers: sequence[Marker] = field(default_factory=list)


# Servo commands: geometry_msgs/TwistStamped, and control_msgs/JointJog (no control_msgs wheel
# exists for rclpy, so this IDL, from control_msgs' JointJog.msg, is the only peer of it).
@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class TwistStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TwistStamped_"):
    header: Header = field(default_factory=Header)
    twist: Twist = field(default_factory=Twist)


@dataclass
class JointJog(IdlStruct, typename="control_msgs::msg::dds_::JointJog_"):
    header: Header = field(default_factory=Header)
    joint_names: sequence[str] = field(default_factory=list)
    displacements: sequence[float64] = field(default_factory=list)
    velocities: sequence[float64] = field(default_factory=list)
    duration: float64 = 0.0


# The node's action ~/follow_cartesian_trajectory (cartesian_control_msgs/action/
# FollowCartesianTrajectory, tests/interfaces/cartesian_control_msgs/) and action_msgs: fields in
# .msg/.action order (the CDR layout), DDS type names as src/ros/action.rs makes them.
from cyclonedds.idl.types import int8  # noqa: E402


@dataclass
class Accel(IdlStruct, typename="geometry_msgs::msg::dds_::Accel_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class UUID(IdlStruct, typename="unique_identifier_msgs::msg::dds_::UUID_"):
    uuid: array[uint8, 16] = field(default_factory=lambda: [0] * 16)


@dataclass
class GoalInfo(IdlStruct, typename="action_msgs::msg::dds_::GoalInfo_"):
    goal_id: UUID = field(default_factory=UUID)
    stamp: Time = field(default_factory=Time)


@dataclass
class GoalStatus(IdlStruct, typename="action_msgs::msg::dds_::GoalStatus_"):
    goal_info: GoalInfo = field(default_factory=GoalInfo)
    status: int8 = 0


@dataclass
class GoalStatusArray(IdlStruct, typename="action_msgs::msg::dds_::GoalStatusArray_"):
    status_list: sequence[GoalStatus] = field(default_factory=list)


# action_msgs/GoalStatus values.
STATUS_UNKNOWN, STATUS_ACCEPTED, STATUS_EXECUTING, STATUS_CANCELING = 0, 1, 2, 3
STATUS_SUCCEEDED, STATUS_CANCELED, STATUS_ABORTED = 4, 5, 6


@dataclass
class CartesianPosture(IdlStruct, typename="cartesian_control_msgs::msg::dds_::CartesianPosture_"):
    posture_joint_names: sequence[str] = field(default_factory=list)
    posture_joint_values: sequence[float64] = field(default_factory=list)


@dataclass
class CartesianTrajectoryPoint(IdlStruct, typename="cartesian_control_msgs::msg::dds_::CartesianTrajectoryPoint_"):
    time_from_start: Duration = field(default_factory=Duration)
    pose: Pose = field(default_factory=Pose)
    twist: Twist = field(default_factory=Twist)
    acceleration: Accel = field(default_factory=Accel)
    jerk: Accel = field(default_factory=Accel)
    posture: CartesianPosture = field(default_factory=CartesianPosture)


@dataclass
class CartesianTrajectory(IdlStruct, typename="cartesian_control_msgs::msg::dds_::CartesianTrajectory_"):
    header: Header = field(default_factory=Header)
    points: sequence[CartesianTrajectoryPoint] = field(default_factory=list)
    controlled_frame: str = ""


@dataclass
class CartesianTolerance(IdlStruct, typename="cartesian_control_msgs::msg::dds_::CartesianTolerance_"):
    position_error: Vector3 = field(default_factory=Vector3)
    orientation_error: Vector3 = field(default_factory=Vector3)
    twist_error: Twist = field(default_factory=Twist)
    acceleration_error: Accel = field(default_factory=Accel)


@dataclass
class FollowCartesianTrajectoryGoal(
        IdlStruct, typename="cartesian_control_msgs::action::dds_::FollowCartesianTrajectory_Goal_"):
    trajectory: CartesianTrajectory = field(default_factory=CartesianTrajectory)
    path_tolerance: CartesianTolerance = field(default_factory=CartesianTolerance)
    goal_tolerance: CartesianTolerance = field(default_factory=CartesianTolerance)
    goal_time_tolerance: Duration = field(default_factory=Duration)


@dataclass
class FollowCartesianTrajectoryResult(
        IdlStruct, typename="cartesian_control_msgs::action::dds_::FollowCartesianTrajectory_Result_"):
    error_code: int32 = 0
    error_string: str = ""


@dataclass
class FollowCartesianTrajectoryFeedback(
        IdlStruct, typename="cartesian_control_msgs::action::dds_::FollowCartesianTrajectory_Feedback_"):
    header: Header = field(default_factory=Header)
    controlled_frame: str = ""
    desired: CartesianTrajectoryPoint = field(default_factory=CartesianTrajectoryPoint)
    actual: CartesianTrajectoryPoint = field(default_factory=CartesianTrajectoryPoint)
    error: CartesianTrajectoryPoint = field(default_factory=CartesianTrajectoryPoint)


@dataclass
class FollowCartesianTrajectoryFeedbackMessage(
        IdlStruct, typename="cartesian_control_msgs::action::dds_::FollowCartesianTrajectory_FeedbackMessage_"):
    goal_id: UUID = field(default_factory=UUID)
    feedback: FollowCartesianTrajectoryFeedback = field(default_factory=FollowCartesianTrajectoryFeedback)


# The action's three services, under the node as rcl_action names them
# ("<node>/<action>/_action/send_goal": topics rq<node>/<action>/_action/send_goalRequest and
# rr…Reply); a package with "::" is the whole scope of the type name (an action's services are
# "<pkg>::action::dds_::<Action>_SendGoal_Request_", CancelGoal is action_msgs::srv's).
ACTION = "follow_cartesian_trajectory"
ACTION_SERVICES = {
    f"{ACTION}/_action/send_goal": (
        "cartesian_control_msgs::action", "FollowCartesianTrajectory_SendGoal",
        [("goal_id", UUID), ("goal", FollowCartesianTrajectoryGoal)],
        [("accepted", bool), ("stamp", Time)]),
    f"{ACTION}/_action/get_result": (
        "cartesian_control_msgs::action", "FollowCartesianTrajectory_GetResult",
        [("goal_id", UUID)],
        [("status", int8), ("result", FollowCartesianTrajectoryResult)]),
    f"{ACTION}/_action/cancel_goal": (
        "action_msgs", "CancelGoal",
        [("goal_info", GoalInfo)],
        [("return_code", int8), ("goals_canceling", sequence[GoalInfo])]),
}
SERVICES.update(ACTION_SERVICES)

# The bare forms (Fast DDS's), by name; service_types(name, cyclone=True) gives the headed ones.
FollowCartesianTrajectorySendGoalRequest, FollowCartesianTrajectorySendGoalResponse = \
    service_types(f"{ACTION}/_action/send_goal", False)
FollowCartesianTrajectoryGetResultRequest, FollowCartesianTrajectoryGetResultResponse = \
    service_types(f"{ACTION}/_action/get_result", False)
CancelGoalRequest, CancelGoalResponse = service_types(f"{ACTION}/_action/cancel_goal", False)
