ik_controller:
  ros__parameters:
    rate_hz: 250.0
    state_timeout_ms: 150
    use_sim_time: false
    tasks:
      ee_pose:
        gain: [3.0, 3.0, 3.0, 2.0, 2.0, 2.0]
      joint_limits:
        twin_gain: 0.5
