name: thesis_com
description: "Thesis 6.2, Figs. 6.4\u20136.5 and the printed limit L = 0.9 m: unit\
  \ velocity step at COM heights 0.3\u20131.2 m with the first controller, its gain\
  \ kept from L = 0.6 m (`first`) and redesigned at each height (`first_retuned`),\
  \ and the height at which the robot stops being stabilizable with the 5.4 gain kept\
  \ fixed (the thesis's results all use that gain, 7.3) \u2014 linear stability and\
  \ recovery from a 3\xB0 disturbance \u2014 and with the gain redesigned at each\
  \ height.\n"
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
    design_at: nominal
  first_retuned:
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
  controller: first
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
  controller: first
  tolerance: null
  scan_points: 41
  scenarios:
  - 1
  recovery_horizon_s: 3.0
- parameter: model.params.com_height
  range:
  - 0.1
  - 4.0
  criterion: upright
  gain: retuned
  controller: first_retuned
  tolerance: null
  scan_points: 21
  scenarios:
  - 1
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
