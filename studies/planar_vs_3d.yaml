name: planar_vs_3d
description: >
  When is the planar model good enough? The same planar LQR design (thesis weights relaxed to the
  soft Bryson maxima), applied in each tilt plane of the 3-D robot with a yaw loop, runs a turn at
  speed on the 3-D model and, as its planar twin, on the planar model. Across ball speed and turn
  rate the table reports the planar prediction's error in tilt (pitch and roll) and in torque.
model: {kind: spatial, compare_planar: true}
controllers:
  planar_lqr: {kind: lqr_per_plane, bryson: {pitch_deg: 30, theta_rad: 10, theta_dot_rad_s: 50, pitch_rate_deg_s: 60, theta_int_rad_times_s: 30}}
scenarios:
  - {kind: turn, rate_rad_s: 3, yaw_rate_deg_s: 45, straight_s: 3, turn_s: 4, after_s: 3}
sweep:
  grid:
    scenarios.turn.rate_rad_s: [1, 2, 3, 4, 5]
    scenarios.turn.yaw_rate_deg_s: [0, 30, 60, 90]
