# Paper case study 1 (Di Lillo et al. 2019, §IV-A), with optimization tasks:
#   (1) joint limits on six joints (set-based), (2) end-effector position (equality),
#   (3) the joint optimization: the twin of the joint limits, one level pulling each joint to the
#       mid-point of its safety thresholds (§III). Identical to case1_joint_limits.yaml but for
#       `twin: true`.
# Path: config/case1_square.yaml (a square at constant x from the Home configuration).
#
# The paper gives no numbers. The safety thresholds below are deliberately tight around Home
# [4.71, 2.84, 0.0, 0.75, 4.62, 4.48, 4.88] so that the square drives joints into them: the
# minimum-norm motion of the position task drifts joints 1, 2, 4, 5 and 6 to a threshold
# (5 joints; the paper saw joints 1, 3, 4, 5, 6); with the twin, none get there. They were chosen by a seeded search that kept
# the findings on four nearby squares (0.12-0.17 m sides), not only this one; see
# tests/paper_findings.rs. Joint 7 is left out, as in the paper: it does not move the tip.
# Joints 1, 3, 5 are continuous on the Jaco², so every safety threshold is explicit;
# activation thresholds sit ε = 0.05 rad inside them. release_rate: hysteresis against
# chattering at a threshold (see config/README.md).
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
    gain: 2.0
    activation_margin_rad: 0.05
    release_rate: 0.02
    twin: true
    twin_gain: 0.5
    joints:
      j2s7s300_joint_1: { safety: [4.285, 4.737] }
      j2s7s300_joint_2: { safety: [2.413, 2.904] }
      j2s7s300_joint_3: { safety: [-0.108, 0.232] }
      j2s7s300_joint_4: { safety: [0.630, 1.224] }
      j2s7s300_joint_5: { safety: [4.516, 4.998] }
      j2s7s300_joint_6: { safety: [4.300, 4.726] }

  - name: ee_position
    task: position
    role: equality
    gain: 4.0
