name: com_height
description: 'Thesis 6.2: influence of the distance L from the ball centre to the
  body''s centre of mass, and the L at which the robot stops being stabilizable: with
  the gain designed once at L = 0.6 m (the thesis''s "L = 0.9 m limit" is of this
  kind) and with the gain redesigned at each L.

  '
model:
  kind: planar
  params: {}
  slope_deg: 0.0
  friction: auto
  coordinates: absolute
  torque_limit_Nm: 30.0
  compare_planar: false
controllers:
  lqr:
    kind: lqr
    integral: true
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
    q_diag: null
    r_diag: null
    discrete_hz: null
    sample_hz: 100.0
    design_at: case
scenarios:
- kind: initial_tilt
  pitch_deg: 3.0
  duration_s: 10.0
- kind: velocity_pulse
  rate_rad_s: 1.0
  hold_s: 8.0
  start_s: 1.0
  after_s: 8.0
  direction_deg: 0.0
sweep:
  grid:
    model.params.com_height:
    - 0.3
    - 0.45
    - 0.6
    - 0.75
    - 0.9
    - 1.05
    - 1.2
  zip: null
  random: null
  lhs: null
limits:
- parameter: model.params.com_height
  range:
  - 0.1
  - 4.0
  criterion: linear_stable
  gain: fixed
  controller: null
  tolerance: null
  scan_points: 41
  scenarios: null
  recovery_horizon_s: 3.0
- parameter: model.params.com_height
  range:
  - 0.1
  - 4.0
  criterion: upright
  gain: fixed
  controller: null
  tolerance: null
  scan_points: 41
  scenarios: null
  recovery_horizon_s: 3.0
- parameter: model.params.com_height
  range:
  - 0.1
  - 4.0
  criterion: upright
  gain: retuned
  controller: null
  tolerance: null
  scan_points: 21
  scenarios: null
  recovery_horizon_s: 3.0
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
