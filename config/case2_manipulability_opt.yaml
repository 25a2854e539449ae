# Paper case study 2 (Di Lillo et al. 2019, §IV-B), with the optimization task:
#   (1) manipulability (set-based, minimum threshold), (2) end-effector position and orientation,
#   (3) manipulability (optimization twin) with desired value 1.2, above the arm's maximum, as the paper.
# Identical to case2_manipulability.yaml but for `twin: true`.
# w = sqrt(det(J Jᵀ)) of the 6×7 Jacobian; the Jaco²'s largest w is about 0.13. The line of
# config/case2_line.yaml (issue 3) passes a configuration where w falls to ~1e-5 without the
# set-based task; with it, w never goes below the safety threshold 0.01.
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
    gain: 5.0
    safety_min: 0.01
    activation_min: 0.015
    twin: true
    twin_gain: 1.0
    twin_desired: 1.2

  - name: ee_pose
    task: pose
    role: equality
    gain: [4.0, 4.0, 4.0, 2.0, 2.0, 2.0]
