# Paper case study 1 path (Di Lillo et al. 2019, §IV-A, its Fig. 4): a square of four waypoints
# at constant x in the base frame: a 0.15 m square in the y–z plane above and beside Home,
# starting and ending at the Home pose of the Jaco². (Downwards from Home the elbow, joint 4,
# meets its mechanical stop at 30°, so the square goes up.)
frame: j2s7s300_link_base
initial_q: [4.71, 2.84, 0.0, 0.75, 4.62, 4.48, 4.88]     # Home; tip at (0.2659, -0.2121, 0.5031)
max_linear_speed: 0.05
max_angular_speed: 0.3
max_linear_acceleration: 0.1
waypoints:
  - position: [0.2659, -0.0621, 0.5031]
    hold_s: 0.5
  - position: [0.2659, -0.0621, 0.6531]
    hold_s: 0.5
  - position: [0.2659, -0.2121, 0.6531]
    hold_s: 0.5
  - position: [0.2659, -0.2121, 0.5031]
    hold_s: 0.5
