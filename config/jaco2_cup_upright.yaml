# setik: a Kinova Jaco² 7-DOF (j2s7s300) carrying a cup, kept upright by an orientation cone.
#
# The cone is a set-based task on θ, the angle between a tool axis and a direction in the base
# frame (config/README.md, orientation_cone): here the tip's y axis, which points up at Home
# (θ = 0.36 rad there), and the base's z. It enters the hierarchy at θ = 0.45 rad and holds
# θ ≤ 0.5 rad (29°) by eqs. (10)–(12): a pose goal or a twist that would tilt the cup further is
# followed as far as the cone allows, turning about the vertical and moving the cup freely, and
# the tilt stops at the cone. Its twin pulls the cup back towards upright in the null space.
# Order: the joints' limits (the hardware's), the cup (the task's), w (tracking), the pose.
robot:
  urdf: ../urdf/j2s7s300.urdf        # relative to this file
  base: j2s7s300_link_base
  tip: j2s7s300_end_effector

solver:
  rate_hz: 100
  composition: nsb
  compensate_under_safety: true      # as the default: the pose task does what it can past the cone
  damping: 0.05
  singular_value_threshold: 0.05

hierarchy:
  - name: joint_limits               # as in jaco2_default.yaml
    task: joint_limits
    role: set_based
    gain: 2.0
    safety_margin_rad: 0.05
    activation_margin_rad: 0.03
    release_rate: 0.01
    twin: true
    twin_gain: 0.5

  - name: cup_upright
    task: orientation_cone
    role: set_based
    axis: [0, 1, 0]                  # the cup's axis, in the tip frame
    direction: [0, 0, 1]             # up, in the base frame
    gain: 2.0
    safety_max: 0.5                  # [rad] the most the cup may tilt
    activation_max: 0.45             # [rad] where the cone enters the hierarchy
    release_rate: 0.01
    twin: true                       # towards θ = 0, the cup upright
    twin_gain: 0.5

  - name: manipulability             # as in jaco2_default.yaml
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

node:
  max_joint_acceleration: [4.0, 4.0, 4.0, 4.0, 6.0, 6.0, 6.0]   # as in jaco2_default.yaml
