name: codesign
description: "Which is the lightest body and the smallest motor torque that still\
  \ recovers from a 10\xB0 tilt and a push of 5 % of the payload weight (0.5 s) on\
  \ a 5\xB0 slope, with the thesis requirements met (Table 7.1: no fall, a stable\
  \ closed loop, the commanded torque within the motor's limit, and on the 3 rad/s\
  \ velocity step a pitch overshoot below 10\xB0 and settling within 5-6 s)? The design\
  \ variables are the body mass, the motor's torque limit and two of the LQR's Bryson\
  \ maxima (the gain is redesigned for every design); NSGA-II finds the trade between\
  \ the two objectives. How likely is the chosen design to fall, or to miss a requirement,\
  \ when its body mass, centre-of-mass height, ball mass and body inertia are each\
  \ only known to \xB110 %? And which of those matters most (\xB110 % around Table\
  \ 3.2's robot) for the peak torque and the largest tilt under the push?\n"
model:
  kind: planar
  params: {}
  slope_deg: 5.0
  friction: auto
  coordinates: absolute
  torque_limit_Nm: 40.0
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
  pitch_deg: 10.0
  duration_s: 6.0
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
sweep: null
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
optimize:
  variables:
    model.params.body_mass:
      range:
      - 15.0
      - 80.0
      choices: null
    model.torque_limit_Nm:
      range:
      - 20.0
      - 80.0
      choices: null
    controllers.lqr.bryson.pitch_deg:
      range:
      - 10.0
      - 60.0
      choices: null
    controllers.lqr.bryson.theta_dot_rad_s:
      range:
      - 5.0
      - 100.0
      choices: null
  objectives:
  - metric: null
    parameter: model.params.body_mass
    limit: null
    derived: null
    controller: null
    scenarios: null
    aggregate: max
    sense: minimize
  - metric: null
    parameter: model.torque_limit_Nm
    limit: null
    derived: null
    controller: null
    scenarios: null
    aggregate: max
    sense: minimize
  constraints:
  - metric: null
    parameter: null
    limit: null
    derived: null
    controller: null
    scenarios: null
    aggregate: max
    criterion: meets_requirements
    max: null
    min: null
  algorithm:
    kind: nsga2
    population: 32
    generations: 15
  seed: 1
  choose: compromise
uncertainty:
  parameters:
    model.params.body_mass:
      relative: true
      low: 0.9
      high: 1.1
      distribution: uniform
    model.params.com_height:
      relative: true
      low: 0.9
      high: 1.1
      distribution: uniform
    model.params.ball_mass:
      relative: true
      low: 0.9
      high: 1.1
      distribution: uniform
    model.params.body_pitch_inertia:
      relative: true
      low: 0.9
      high: 1.1
      distribution: uniform
  samples: 1000
  seed: 2
  at: optimum
  metrics:
  - max_pitch_deg
  - peak_torque_Nm
  - settling_time_s
sensitivity:
  ranges:
    model.params.body_mass:
    - 45.0
    - 55.0
    model.params.com_height:
    - 0.54
    - 0.66
    model.params.ball_mass:
    - 2.25
    - 2.75
    model.params.body_pitch_inertia:
    - 11.232
    - 13.728
  metrics:
  - metric: peak_torque_Nm
    parameter: null
    limit: null
    derived: null
    controller: null
    scenarios: null
    aggregate: max
  - metric: max_pitch_deg
    parameter: null
    limit: null
    derived: null
    controller: null
    scenarios:
    - 1
    aggregate: max
  methods:
  - sobol
  - morris
  samples: 256
  seed: 3
  resamples: 500
  confidence: 0.95
  morris_levels: 4
