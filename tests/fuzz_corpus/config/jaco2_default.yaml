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
  # σ_s = limit ∓ 0.05 rad, σ_a = σ_s ∓ 0.03 rad. Once active, a task is driven to σ_s (eq. 10),
  # i.e. up to ε further out, so ε is kept small: a large ε drags an active joint towards its
  # limit and against the tasks below it. ε = 0.03 rad still exceeds one step at full speed
  # (0.63 rad/s · 10 ms), so no step jumps the band. release_rate: hysteresis against chattering.
  # The twin is one level ("joint optimization") pulling the three joints to their mid-points.
  - name: joint_limits
    task: joint_limits
    role: set_based
    gain: 2.0
    safety_margin_rad: 0.05
    activation_margin_rad: 0.03
    release_rate: 0.01
    twin: true
    twin_gain: 0.5

  # Keep away from singularities: w = sqrt(det(J Jᵀ)) of the 6×7 Jacobian never below 0.005.
  # (The arm's largest w is about 0.1; at Home it is 0.023.) Its gradient is only a few 1e-2
  # long, below the solver's ε = 0.05, so this level has its own ε: otherwise it would be damped
  # all the time and, active, let the pose task push w through its threshold.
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
    twin_desired: 1.2                # beyond the arm's maximum, as in the paper

  # The operational task: end-effector position and orientation.
  - name: ee_pose
    task: pose
    role: equality
    gain: [2.0, 2.0, 2.0, 1.5, 1.5, 1.5]
