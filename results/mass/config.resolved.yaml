name: mass
description: "Thesis 6.1 and 6.2.1: influence of the body mass on the velocity-step\
  \ response and the torque it needs, on a flat floor and on slopes of \xB13\xB0 and\
  \ \xB16\xB0 (the body settles leaning uphill). The gain is redesigned at each mass\
  \ (same Bryson maxima); the limits give the heaviest body the nominal gain still\
  \ stabilizes and the heaviest one that stays upright in the scenarios.\n"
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
  thesis:
    kind: lqr
    integral: true
    bryson: null
    q_diag: null
    r_diag: null
    discrete_hz: null
    sample_hz: 100.0
    design_at: case
scenarios:
- kind: velocity_pulse
  rate_rad_s: 1.0
  hold_s: 8.0
  start_s: 1.0
  after_s: 8.0
  direction_deg: 0.0
- kind: initial_tilt
  pitch_deg: 3.0
  duration_s: 10.0
sweep:
  grid:
    model.params.body_mass:
    - 30.0
    - 50.0
    - 70.0
    - 90.0
    - 110.0
    model.slope_deg:
    - -6.0
    - -3.0
    - 0.0
    - 3.0
    - 6.0
  zip: null
  random: null
  lhs: null
limits:
- parameter: model.params.body_mass
  range:
  - 5.0
  - 400.0
  criterion: linear_stable
  gain: fixed
  controller: null
  tolerance: null
  scan_points: 41
  scenarios: null
  recovery_horizon_s: 3.0
- parameter: model.params.body_mass
  range:
  - 5.0
  - 400.0
  criterion: upright
  gain: fixed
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
