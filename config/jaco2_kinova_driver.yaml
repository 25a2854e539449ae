# setik on a real Kinova Jaco² (j2s7s300) through the kinova-ros driver (ROS 1 kinova-ros, or
# its community ROS 2 ports): the embedded default hierarchy, with the driver's topics.
#
# - State: /j2s7s300_driver/out/joint_state (13 names: 7 arm joints, 3 fingers, 3 finger tips;
#   the finger names are ignored). The driver publishes it at 10 Hz by default
#   (feedback_publish_rate), so the node predicts the state from its own commands in between.
# - Commands: /j2s7s300_driver/in/joint_velocity, kinova_msgs/msg/JointVelocity, deg/s, at
#   100 Hz: the arm consumes one 10 ms point per message from a 2000-point buffer, so faster
#   publishing keeps it moving after you stop and slower publishing cannot reach the speed.
# - The driver has no timeout: motion stops when publishing stops. The node keeps publishing
#   zero while its state is stale (state_timeout_ms) and publishes zero at shutdown.
# - Commands are ignored while the arm is stopped: call the driver's in/start service first.
robot:
  urdf: ../urdf/j2s7s300.urdf
  base: j2s7s300_link_base
  tip: j2s7s300_end_effector

solver:
  rate_hz: 100                       # the driver's requirement
  composition: nsb
  # The operational task under an active safety task compensates what that task does along it,
  # instead of NSB's own velocity projected (eq. 8). At the workspace boundary NSB let the tip
  # run on 2.7 cm after a 6 cm/s twist had stopped (docs/how-it-works.md, \"The operational
  # task under a safety task"). The case-study configurations keep the paper's eq. (8).
  compensate_under_safety: true
  damping: 0.05
  singular_value_threshold: 0.05
  max_in_band: 4
  state_timeout_ms: 300              # 10 Hz feedback: three missed states trip the watchdog

node:
  joint_states_topic: /j2s7s300_driver/out/joint_state
  output: kinova_joint_velocity
  command_topic: /j2s7s300_driver/in/joint_velocity
  predict_state: true
  max_linear_speed: 0.05             # m/s; the driver's own Cartesian limit is 0.1 m/s by default
  max_angular_speed: 0.3
  thread_priority: 50                # SCHED_FIFO for the loop, as ros2_control's default; warns if refused
  incoming_command_timeout: 0.1      # [s] servo commands (config/jaco2_default.yaml)
  max_joint_acceleration: [4.0, 4.0, 4.0, 4.0, 6.0, 6.0, 6.0]   # [rad/s²] as config/jaco2_default.yaml, where the numbers are explained

hierarchy:
  - name: joint_limits
    task: joint_limits
    role: set_based
    gain: 2.0
    safety_margin_rad: 0.05
    activation_margin_rad: 0.03
    release_rate: 0.01
    twin: true
    twin_gain: 0.5

  - name: manipulability
    task: manipulability
    role: set_based
    jacobian: pose
    gain: 2.0
    safety_min: 0.005
    activation_min: 0.006
    release_rate: 0.0005
    singular_value_threshold: 0.005
    twin: true
    twin_gain: 0.2
    twin_desired: 1.2

  - name: ee_pose
    task: pose
    role: equality
    gain: [2.0, 2.0, 2.0, 1.5, 1.5, 1.5]
