# Paper case study 1 (Di Lillo et al. 2019, §IV-A), with optimization tasks:
#   (1) joint limits on six joints (set-based), (2) end-effector position (equality),
#   (3) one optimization twin per joint limit, desired value the mid-point of its safety thresholds.
# Identical to case1_joint_limits.yaml but for `twin: true`.
# The limits are intentionally tight around the Home configuration
# [4.71, 2.84, 0.0, 0.75, 4.62, 4.48, 4.88] so that they get active while the tip follows a
# square at constant x (config/case1_square.yaml, with `setik simulate`, issue 3). Joint 7 is left
# out, as in the paper: it does not move the tip position.
# Safety thresholds are explicit (joints 1, 3, 5 are continuous on the Jaco²); activation
# thresholds sit ε = 0.05 rad inside them.
robot:
  urdf: ../urdf/j2s7s300.urdf
  base: j2s7s300_link_base
  tip: j2s7s300_end_effector

solver:
  rate_hz: 100
  composition: nsb
  damping: 0.05
  singular_value_threshold: 0.02
  max_in_band: 6

hierarchy:
  - name: joint_limits
    task: joint_limits
    role: set_based
    gain: 5.0
    activation_margin_rad: 0.05
    twin: true
    twin_gain: 1.0
    joints:
      j2s7s300_joint_1: { safety: [4.45, 4.95] }
      j2s7s300_joint_2: { safety: [2.60, 3.10] }
      j2s7s300_joint_3: { safety: [-0.25, 0.25] }
      j2s7s300_joint_4: { safety: [0.62, 1.10] }
      j2s7s300_joint_5: { safety: [4.35, 4.90] }
      j2s7s300_joint_6: { safety: [4.20, 4.75] }

  - name: ee_position
    task: position
    role: equality
    gain: 4.0
