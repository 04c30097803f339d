name: design_trade
description: "Which designs (body mass \xD7 centre-of-mass height \xD7 floor slope)\
  \ stay upright under a push of 5 % of the payload weight (requirement 3.1.1) with\
  \ a 30 N\xB7m motor? Each design gets its own LQR (same Bryson maxima, redesigned\
  \ at its own parameters and slope trim); the push lasts 0.5 s at the body's centre\
  \ of mass. The limits give, at the nominal robot, the largest push it survives.\n"
model:
  kind: planar
  params: {}
  slope_deg: 0.0
  friction: auto
  coordinates: absolute
  torque_limit_Nm: 30.0
  compare_planar: false
controllers:
  soft:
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
- kind: push
  weight_fraction: 0.05
  force_N: null
  push_s: 0.5
  start_s: 1.0
  duration_s: 8.0
  direction_deg: 0.0
- kind: velocity_pulse
  rate_rad_s: 3.0
  hold_s: 8.0
  start_s: 1.0
  after_s: 8.0
  direction_deg: 0.0
sweep:
  grid:
    model.params.body_mass:
    - 30.0
    - 50.0
    - 70.0
    - 90.0
    - 120.0
    model.params.com_height:
    - 0.3
    - 0.6
    - 0.9
    - 1.2
    - 1.5
    model.slope_deg:
    - 0.0
    - 5.0
    - 10.0
  zip: null
  random: null
  lhs: null
limits:
- parameter: scenarios.push.weight_fraction
  range:
  - 0.01
  - 1.0
  criterion: upright
  gain: retuned
  controller: null
  tolerance: 0.002
  scan_points: 21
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
