name: thesis_velocity
description: "Thesis 7.1\u20137.5, Table 7.1, Figs. 7.1\u20137.7: velocity steps of\
  \ 1, 3 and 5 rad/s held 8 s and trapezoids with 1, 3 and 5 rad/s\xB2 ramps, with\
  \ the first (5.4) and the improved (7.3) controller, and with the diagnosis design\
  \ `first_R_implied` (see thesis_linear). Table 7.1 reports settling time, pitch\
  \ overshoot and maximum torque of the steps with the first controller.\n"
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
  improved:
    kind: lqr
    integral: true
    bryson: null
    q_diag:
    - 1.0
    - 3.6475626
    - 1.0
    - 0.9118906
    - 6000.0
    r_diag:
    - 0.0011111111
    discrete_hz: null
    sample_hz: 100.0
    design_at: case
  first_R_implied:
    kind: lqr
    integral: true
    bryson:
      theta_rad: null
      pitch_deg: null
      theta_dot_rad_s: null
      pitch_rate_deg_s: null
      theta_int_rad_times_s: null
      torque_Nm: 3.16227766
      yaw_deg: null
      yaw_rate_deg_s: null
      yaw_int_deg_times_s: null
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
- kind: velocity_pulse
  rate_rad_s: 3.0
  hold_s: 8.0
  start_s: 1.0
  after_s: 8.0
  direction_deg: 0.0
- kind: velocity_pulse
  rate_rad_s: 5.0
  hold_s: 8.0
  start_s: 1.0
  after_s: 8.0
  direction_deg: 0.0
- kind: trapezoid
  accel_rad_s2: 1.0
  rate_rad_s: 3.0
  hold_s: 4.0
  start_s: 1.0
  after_s: 6.0
- kind: trapezoid
  accel_rad_s2: 3.0
  rate_rad_s: 3.0
  hold_s: 4.0
  start_s: 1.0
  after_s: 6.0
- kind: trapezoid
  accel_rad_s2: 5.0
  rate_rad_s: 3.0
  hold_s: 4.0
  start_s: 1.0
  after_s: 6.0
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
