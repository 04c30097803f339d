name: thesis_mass
description: "Thesis 6.1 and 6.2.1, Figs. 6.1\u20136.3: unit velocity step at body\
  \ masses 30\u2013120 kg with the first controller \u2014 its gain designed once\
  \ at Table 3.2 and kept (`first`, as the thesis's results, 7.3) and redesigned at\
  \ each mass (`first_retuned`) \u2014 on level floor and on a 3\xB0 slope. The thesis\
  \ prints no masses, only that more mass gives a longer settling time and a larger\
  \ overshoot; that claim is checked on the sweep.\n"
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
sweep:
  grid:
    model.params.body_mass:
    - 30.0
    - 50.0
    - 70.0
    - 90.0
    - 120.0
    model.slope_deg:
    - 0.0
    - 3.0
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
