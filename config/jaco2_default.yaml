# setik: the default hierarchy for the Kinova Jaco² 7-DOF (j2s7s300), embedded in the binary.
#
# The paper's recommended shape (Di Lillo et al. 2019, §III, Fig. 2):
#   safety tasks (set-based)  ->  operational task  ->  one optimization twin per safety task.
# Thresholds: see config/README.md for every key.
robot:
  urdf: ../urdf/j2s7s300.urdf        # relative to this file
  base: j2s7s300_link_base
  tip: j2s7s300_end_effector

solver:
  rate_hz: 100                       # the kinova driver consumes one 10 ms point per message
  composition: nsb                   # the paper's eq. (8)
  damping: 0.05                      # λ_max of the damped inverse
  singular_value_threshold: 0.05     # ε: damping starts below this singular value
  max_in_band: 4                     # all four set-based tasks take part in the mode search
  state_timeout_ms: 200

hierarchy:                           # order = priority, first is highest
  # Joints 2, 4 and 6 are the Jaco²'s only joints with mechanical limits (JACO2.md);
  # σ_s = limit ∓ 0.05 rad, σ_a = σ_s ∓ 0.1 rad. Twins push each joint towards the mid-point.
  - name: joint_limits
    task: joint_limits
    role: set_based
    gain: 2.0
    safety_margin_rad: 0.05
    activation_margin_rad: 0.1
    twin: true
    twin_gain: 0.5

  # Keep away from singularities: w = sqrt(det(J Jᵀ)) of the 6×7 Jacobian never below 0.01.
  # (The arm's largest w is about 0.13; around Home it is about 0.05-0.08.)
  - name: manipulability
    task: manipulability
    role: set_based
    jacobian: pose
    gain: 2.0
    safety_min: 0.01
    activation_min: 0.015
    twin: true
    twin_gain: 0.5
    twin_desired: 1.2                # beyond the arm's maximum, as in the paper

  # The operational task: end-effector position and orientation.
  - name: ee_pose
    task: pose
    role: equality
    gain: [2.0, 2.0, 2.0, 1.5, 1.5, 1.5]
