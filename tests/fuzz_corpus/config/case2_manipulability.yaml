# Paper case study 2 (Di Lillo et al. 2019, §IV-B), without the optimization task:
#   (1) manipulability (set-based, minimum threshold), (2) end-effector position and orientation.
# Path: config/case2_line.yaml. w = sqrt(det(J Jᵀ)) of the 6×7 Jacobian (about 0.023 at Home,
# 0.1 at most). With the pose task alone w falls to ~4e-4 on the line; here it is kept at or
# above the safety threshold 0.004 (activation 0.005): the task activates on the way up and
# again on the way back, and the tip leaves the line meanwhile (the paper: twice).
# release_rate: hysteresis against chattering at the threshold (config/README.md).
robot:
  urdf: ../urdf/j2s7s300.urdf
  base: j2s7s300_link_base
  tip: j2s7s300_end_effector

solver:
  rate_hz: 100
  composition: nsb
  damping: 0.05
  singular_value_threshold: 0.02
  max_in_band: 1

hierarchy:
  - name: manipulability
    task: manipulability
    role: set_based
    jacobian: pose
    gain: 2.0
    safety_min: 0.004
    activation_min: 0.005
    release_rate: 0.0005

  - name: ee_pose
    task: pose
    role: equality
    gain: [4.0, 4.0, 4.0, 2.0, 2.0, 2.0]
