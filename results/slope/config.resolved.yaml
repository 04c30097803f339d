name: slope
description: "Thesis 6.3: recovery from a 3\xB0 initial disturbance on slopes of \xB1\
  3\xB0 and \xB16\xB0 (positive: the floor descends in +x), designed at each slope's\
  \ leaning trim; and the steepest slope, up and down, on which the robot still recovers\
  \ (a limit on the slope itself).\n"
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
- kind: initial_tilt
  pitch_deg: 3.0
  duration_s: 10.0
- kind: initial_tilt
  pitch_deg: -3.0
  duration_s: 10.0
sweep:
  grid:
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
- parameter: model.slope_deg
  range:
  - 0.0
  - 60.0
  criterion: upright
  gain: retuned
  controller: null
  tolerance: 0.05
  scan_points: 25
  scenarios: null
  recovery_horizon_s: 3.0
- parameter: model.slope_deg
  range:
  - -60.0
  - 0.0
  criterion: upright
  gain: retuned
  controller: null
  tolerance: 0.05
  scan_points: 25
  scenarios: null
  recovery_horizon_s: 3.0
- parameter: model.slope_deg
  range:
  - 0.0
  - 60.0
  criterion: linear_stable
  gain: fixed
  controller: null
  tolerance: null
  scan_points: 41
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
