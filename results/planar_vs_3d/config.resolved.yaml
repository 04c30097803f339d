name: planar_vs_3d
description: 'When is the planar model good enough? The same planar LQR design (thesis
  weights relaxed to the soft Bryson maxima), applied in each tilt plane of the 3-D
  robot with a yaw loop, runs a turn at speed on the 3-D model and, as its planar
  twin, on the planar model. Across ball speed and turn rate the table reports the
  planar prediction''s error in tilt (pitch and roll) and in torque.

  '
model:
  kind: spatial
  params: {}
  slope_deg: 0.0
  friction: auto
  coordinates: absolute
  torque_limit_Nm: 30.0
  compare_planar: true
controllers:
  planar_lqr:
    kind: lqr_per_plane
    bryson:
      theta_rad: 10.0
      pitch_deg: 30.0
      theta_dot_rad_s: 50.0
      pitch_rate_deg_s: 60.0
      theta_int_rad_times_s: 30.0
      torque_Nm: null
      yaw_deg: null
      yaw_rate_deg_s: null
      yaw_int_deg_times_s: null
    sample_hz: 100.0
scenarios:
- kind: turn
  rate_rad_s: 3.0
  yaw_rate_deg_s: 45.0
  accel_rad_s2: 3.0
  straight_s: 3.0
  turn_s: 4.0
  after_s: 3.0
sweep:
  grid:
    scenarios.turn.rate_rad_s:
    - 1.0
    - 2.0
    - 3.0
    - 4.0
    - 5.0
    scenarios.turn.yaw_rate_deg_s:
    - 0.0
    - 30.0
    - 60.0
    - 90.0
  zip: null
  random: null
  lhs: null
limits: []
execution:
  executor: local
  workers: 1
  scheduler: null
  chunk_size: 64
  trajectories: report
  trajectory_rate_Hz: 50.0
  failure_trajectories: 10
  disk_budget_MB: 2000.0
  tables: auto
  sim:
    dt_s: 0.001
    fall_pitch_deg: 45.0
    compile: auto
analysis:
  linear: false
  robust: null
  recoverable: false
