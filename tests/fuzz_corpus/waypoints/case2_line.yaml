# Paper case study 2 path (Di Lillo et al. 2019, §IV-B, its Fig. 8): a straight line followed
# forwards and backwards with constant orientation, through a configuration where the
# manipulability falls very low.
#
# Found by search: from a configuration with joint 2 at π (joints 1 and 3 aligned), the
# minimum-norm motion of the pose task along this 0.24 m vertical line brings the arm close to a
# second degeneracy, where w = sqrt(det(J Jᵀ)) drops to about 4e-4 with the pose task alone
# (50× below its value at Home; the damped inverse keeps it from the paper's 1e-5). A different
# elbow position (the self-motion the twin exploits) keeps w above 0.02 along the same line.
frame: j2s7s300_link_base
initial_q: [5.4274, 2.7650, -1.8189, 0.9986, 3.6486, 4.8485, 4.7801]   # tip at (0.4772, 0.0788, 0.6154)
max_linear_speed: 0.03
max_angular_speed: 0.3
waypoints:
  - position: [0.4772, 0.0716, 0.8553]     # forward, upwards
    hold_s: 1.0
  - position: [0.4772, 0.0788, 0.6154]     # and back to the start
    hold_s: 1.0
