name: thesis_slope
description: "Thesis 6.3, Figs. 6.6\u20136.7: recovery from a 3\xB0 initial disturbance\
  \ on slopes of 0\xB0, \xB13\xB0 and \xB16\xB0 (positive: the floor descends in +x)\
  \ with the first controller designed at each slope's trim, and the steepest slope\
  \ each way on which it still recovers (the thesis gives none).\n"
model:
  kind: planar
  params: {}
  slope_deg: 0.0
  friction: auto
  coordinates: absolute
  torque_limit_Nm: 30.0
  compare_planar: false
controllers:
  first:
    kind: lqr
    integral: true
    bryson: null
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
  - 40.0
  criterion: upright
  gain: retuned
  controller: null
  tolerance: 0.05
  scan_points: 21
  scenarios: null
  recovery_horizon_s: 3.0
- parameter: model.slope_deg
  range:
  - -40.0
  - 0.0
  criterion: upright
  gain: retuned
  controller: null
  tolerance: 0.05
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
