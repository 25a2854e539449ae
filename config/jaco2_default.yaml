# setik: the default hierarchy for the Kinova Jaco² 7-DOF (j2s7s300), embedded in the binary.
#
# The paper's recommended shape (Di Lillo et al. 2019, §III, Fig. 2):
#   safety tasks (set-based)  ->  operational task  ->  one optimization twin per safety task.
# Thresholds: see config/README.md for every key.
robot:
  urdf: ../urdf/j2s7s300.urdf        # relative to this file
  base: j2s7s300_link_base
  tip: j2s7s300_end_effector
  home: [4.71, 2.84, 0.0, 0.75, 4.62, 4.48, 4.88]   # Kinova's Home (JACO2.md): where simulate, demo and the loopback start

solver:
  rate_hz: 100                       # the kinova driver consumes one 10 ms point per message
  composition: nsb                   # the paper's eq. (8)
  # The operational task under an active safety task compensates what that task does along it,
  # instead of NSB's own velocity projected (eq. 8). At the workspace boundary NSB let the tip
  # run on 2.7 cm after a 6 cm/s twist had stopped (docs/how-it-works.md, \"The operational
  # task under a safety task"). The case-study configurations keep the paper's eq. (8).
  compensate_under_safety: true
  damping: 0.05                      # λ_max of the damped inverse
  singular_value_threshold: 0.05     # ε: damping starts below this singular value
  max_in_band: 4                     # the first four set-based tasks in band take part in the mode search
                                     # (more in band: those below are held in the hierarchy)
  state_timeout_ms: 200

# Collision model of the Kinova Jaco² 7-DOF spherical wrist with the 3-finger hand (j2s7s300).
collision:
  # Checked by tests/collision_model_check.py (both URDFs; with --meshes also Kinova's meshes).
  # Sources of the numbers:
  #  [U] joint origins: urdf/j2s7s300.urdf (= ../shared/reference/JACO2.md = Kinova's kinova-ros
  #      j2s7s300.xacro). Each capsule's axis is the segment between the link's two joint origins:
  #      the link frame's origin (its parent joint) and its child joint's origin in its frame.
  #  [M] radii: Kinova's own 3-D model of the arm, the meshes of kinova-ros
  #      (github.com/Kinovarobotics/kinova-ros, kinova_description/meshes/*.STL, commit 924781d3,
  #      BSD-3), placed as j2s7s300.xacro places them (identity visual origin; ring_big on links
  #      1-4, ring_small on links 5-7). "mesh R" = the largest distance of any vertex of the link's
  #      meshes from the capsule axis. Measured there: the shells of the large actuators (joints
  #      1-4; Kinova calls them KA-75+, not checked against a datasheet here) are Ø82.6 mm, their
  #      rings Ø89.2 mm; the small ones (joints 5-7, KA-58) Ø63 mm, rings Ø68 mm; where the links
  #      bend round the pitch actuators (joints 2, 4, 6) the shells reach 48-52 mm from the axis.
  #      Kinova's Jaco² user guide / drawings were not available to this work: no number is from them.
  #  [X] fingers: Kinova's kinova_finger_set.xacro (= the reference URDF): finger joint origins on
  #      link_7, 0.044 m proximal phalanx, finger joints 0 (open) .. 1.51, tip joints 0 .. 2.
  #      The hand is on j2s7s300_link_7 (the fingers' parent in Kinova's model; its z axis is the
  #      hand's axis), not on j2s7s300_end_effector (a fixed frame 0.16 m down that axis).
  #  Rule: radius = mesh R + at least 3 mm, rounded up to the next 5 mm (err on the large side).
  #  These are the TRUE enclosing radii; `padding` is added by the software on top.
  #  Always overlapping once padded (exclude from self_collision, like adjacent links):
  #  link_base-link_2, link_4-link_6, link_5-link_7.
  padding: 0.01            # [m] added to every radius (the software's safety margin)
  links:
    j2s7s300_link_base:    # the base tube, mounting face (z = 0) to joint 1
      - {shape: capsule, from: [0, 0, 0], to: [0, 0, 0.15675], radius: 0.055}   # from: frame origin (= root); to: joint_1 origin [U]; r: mesh R 0.0495 (base.STL: Ø82.6 tube, a side bulge at z 0.07-0.12) [M]; the cap reaches 0.055 below the mounting face: keep link_base out of a table `plane` task
    j2s7s300_link_1:       # shoulder tube: joint 1 down to the joint-2 actuator
      - {shape: capsule, from: [0, 0, 0], to: [0, 0.0016, -0.11875], radius: 0.055}  # from: joint_1 origin; to: joint_2 origin [U]; r: mesh R 0.0519 (shoulder.STL + ring_big.STL) [M]
    j2s7s300_link_2:       # upper arm, first half: joint 2 to joint 3
      - {shape: capsule, from: [0, 0, 0], to: [0, -0.205, 0], radius: 0.055}       # from: joint_2 origin; to: joint_3 origin [U]; r: mesh R 0.0516 (arm_half_1.STL + ring_big.STL) [M]
    j2s7s300_link_3:       # upper arm, second half: joint 3 to the elbow (joint 4)
      - {shape: capsule, from: [0, 0, 0], to: [0, 0, -0.205], radius: 0.055}       # from: joint_3 origin; to: joint_4 origin [U]; r: mesh R 0.0517 (arm_half_2.STL + ring_big.STL) [M]
    j2s7s300_link_4:       # forearm: elbow to joint 5 (large actuator at the elbow end)
      - {shape: capsule, from: [0, 0, 0], to: [0, 0.2073, -0.0114], radius: 0.055} # from: joint_4 origin; to: joint_5 origin [U]; r: mesh R 0.0517 (forearm.STL + ring_big.STL) [M]
    j2s7s300_link_5:       # first curved wrist segment: joint 5 to joint 6
      - {shape: capsule, from: [0, 0, 0], to: [0, 0, -0.10375], radius: 0.055}     # from: joint_5 origin; to: joint_6 origin [U]; r: mesh R 0.0484 (wrist_spherical_1.STL + ring_small.STL) [M]
    j2s7s300_link_6:       # second curved wrist segment: joint 6 to joint 7
      - {shape: capsule, from: [0, 0, 0], to: [0, 0.10375, 0], radius: 0.055}      # from: joint_6 origin; to: joint_7 origin [U]; r: mesh R 0.0484 (wrist_spherical_2.STL + ring_small.STL) [M]
    j2s7s300_link_7:       # the hand, in link_7's frame (z: along the hand, towards the fingers)
      # the hand: palm and the closed fingers, joint 7 to the end-effector frame
      - {shape: capsule, from: [0, 0, 0], to: [0, 0, -0.16], radius: 0.065}       # from: joint_7 origin; to: end_effector origin (0 0 -0.16) [U]; r: mesh R 0.0582 (hand_3finger.STL + ring_small.STL) [M]
      # the fingers, open to closed: across the finger bases, finger 1 at +y, fingers 2 and 3 at -y
      - {shape: capsule, from: [0, -0.075, -0.155], to: [0, 0.065, -0.155], radius: 0.065}  # axis: finger joint origins y +0.031 / -0.027 at z -0.115 [X]; the fingers (finger_proximal/distal.STL) over their whole range reach y -0.102 .. +0.107, z -0.098 .. -0.200, x +-0.046 [X]+[M]; r: mesh R 0.0594 (finger_proximal/distal.STL on a 7x7 grid of finger 0..1.51 x tip 0..2, where outside the palm capsule; the phalanges' bounding-box corners 0.0608) [M]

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

  # The table the arm is mounted on: the mounting plane z = 0 of j2s7s300_link_base. Every link
  # beyond the shoulder (links 3-7; the hand's bodies are on link 7) keeps its padded bodies at
  # least 2 cm above it (so the arm itself at least 3 cm). The distance tasks' bands are 1 cm:
  # once active, eq. (10) drives a task to its safety threshold, i.e. up to the band's width
  # towards the obstacle, and a wider band made the arm jump 5-7 mm towards a sphere it was
  # parked next to each time the task re-activated (1 mm with 1 cm); 1 cm is still twice the
  # most a link moves in one 10 ms step. No twin: pushed against the table by
  # an unreachable goal, a twin pushing up makes the table task alternate between left out (the
  # twin lifts the hand) and active (eq. 10 drives it back down to σ_s), and the command jumps
  # (`setik reproduce`'s obstacle_sweep: 39 activations and 100 command jumps > 0.2 rad/s with
  # the table's twin, 2 and 12 without).
  - name: table
    task: plane
    role: set_based
    links: [j2s7s300_link_3, j2s7s300_link_4, j2s7s300_link_5, j2s7s300_link_6, j2s7s300_link_7]
    normal: [0, 0, 1]
    point: [0, 0, 0]
    gain: 2.0
    safety_min: 0.02
    activation_min: 0.03
    release_rate: 0.005

  # The hand (link 7) against the base and the upper arm (links 2, 3), and the forearm
  # (links 4, 5) against the base: the pairs the joint limits do not keep apart. (Adjacent links
  # always touch at their joint and are not pairs. Forearm against upper arm is left to joint
  # 4's stop at 30°, which Kinova placed to keep them apart: this capsule model, padded, has
  # them within 2 cm at Home, so the pair would sit in its band there.)
  - name: self_collision
    task: self_collision
    role: set_based
    pairs:
      - [j2s7s300_link_7, j2s7s300_link_base]
      - [j2s7s300_link_7, j2s7s300_link_1]
      - [j2s7s300_link_7, j2s7s300_link_2]
      - [j2s7s300_link_7, j2s7s300_link_3]
      - [j2s7s300_link_5, j2s7s300_link_base]
      - [j2s7s300_link_5, j2s7s300_link_1]
      - [j2s7s300_link_4, j2s7s300_link_base]
      - [j2s7s300_link_4, j2s7s300_link_1]
    gain: 2.0
    safety_min: 0.02
    activation_min: 0.03
    release_rate: 0.005
    twin: true
    twin_desired: 0.06
    twin_gain: 0.5

  # Live obstacles (~/obstacles: visualization_msgs/MarkerArray, docs/collisions.md "Live obstacles"): the
  # forearm, the wrist and the hand (links 4-7, what reaches into the space around the arm)
  # against whatever is published there, none until something is. As the table and
  # self-collision tasks, and for the same reasons: a 1 cm band, a twin that keeps 6 cm, and a
  # place below the arm's own collisions and above the manipulability (a collision with the
  # world is a safety matter, a low w only one of tracking). Empty, it is never in band and
  # costs a check of the empty set per step. With it there are seven set-based levels;
  # max_in_band stays 4, as in jaco2_table_obstacles.yaml where the same seven are rolled out
  # and timed: more in band than four is a corner where the arm is pressed into one already.
  - name: obstacles
    task: obstacle_distance
    role: set_based
    links: [j2s7s300_link_4, j2s7s300_link_5, j2s7s300_link_6, j2s7s300_link_7]
    gain: 2.0
    safety_min: 0.02
    activation_min: 0.03
    release_rate: 0.005
    twin: true
    twin_desired: 0.06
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

# Servoing and the command's acceleration limit (config/README.md, node:).
node:
  incoming_command_timeout: 0.1      # [s] a twist or jog older than this stops driving (MoveIt Servo's default)
  # [rad/s²] per joint, chain order. Kinova publishes no joint acceleration limit for the Jaco²
  # (its datasheet gives speeds only, 36°/s for joints 1-4 and 48°/s for 5-7; kinova-ros's
  # j2s7s300 MoveIt joint_limits.yaml has has_acceleration_limits: false). These reach the
  # datasheet speed in 0.16 s (1-4) and 0.14 s (5-7), and brake from it within 0.056 rad and
  # 0.067 rad (v²/2a + v·dt at 100 Hz): more than the 0.03 rad joint-limit band, so the braking
  # envelope (src/controller/limits.rs) starts braking a fast joint before its band.
  max_joint_acceleration: [4.0, 4.0, 4.0, 4.0, 6.0, 6.0, 6.0]
