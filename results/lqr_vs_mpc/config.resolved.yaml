name: lqr_vs_mpc
description: "LQR against nonlinear MPC on the thesis scenarios (3\xB0 and 15\xB0\
  \ tilt, velocity pulses of 1, 3 and 5 rad/s, trapezoids of 1, 3 and 5 rad/s\xB2\
  , the 5 % push), all with the thesis's Bryson weights (thesis 5.4) and the 30 N\xB7\
  m motor. The MPC plans with the torque limit (RTI, 20 ms steps) over horizons of\
  \ 1, 1.5 and 2 s; the LQR finds out about the limit when it saturates. The limits\
  \ give the largest initial tilt each recovers from, and the physical limit: the\
  \ largest from which any torque sequence within \xB130 N\xB7m returns the robot\
  \ to balance.\n"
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
    bryson: null
    q_diag: null
    r_diag: null
    discrete_hz: null
    sample_hz: 100.0
    design_at: case
  mpc_1s:
    kind: nmpc
    integral: true
    bryson: null
    q_diag: null
    r_diag: null
    horizon_s: 1.0
    dt_s: 0.02
    torque_limit_Nm: null
    tilt_limit_deg: 20.0
    tilt_penalty: 10000.0
    tilt_constraint: soft
    torque_rate_limit_Nm_s: null
    backend: rti
    sqp_iterations: 1
    cold_start_iterations: 20
  mpc_1_5s:
    kind: nmpc
    integral: true
    bryson: null
    q_diag: null
    r_diag: null
    horizon_s: 1.5
    dt_s: 0.02
    torque_limit_Nm: null
    tilt_limit_deg: 20.0
    tilt_penalty: 10000.0
    tilt_constraint: soft
    torque_rate_limit_Nm_s: null
    backend: rti
    sqp_iterations: 1
    cold_start_iterations: 20
  mpc_2s:
    kind: nmpc
    integral: true
    bryson: null
    q_diag: null
    r_diag: null
    horizon_s: 2.0
    dt_s: 0.02
    torque_limit_Nm: null
    tilt_limit_deg: 20.0
    tilt_penalty: 10000.0
    tilt_constraint: soft
    torque_rate_limit_Nm_s: null
    backend: rti
    sqp_iterations: 1
    cold_start_iterations: 20
scenarios:
- kind: initial_tilt
  pitch_deg: 3.0
  duration_s: 10.0
- kind: initial_tilt
  pitch_deg: 15.0
  duration_s: 10.0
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
- kind: push
  weight_fraction: 0.05
  force_N: null
  push_s: 0.5
  start_s: 1.0
  duration_s: 8.0
  direction_deg: 0.0
sweep: null
limits:
- parameter: scenarios.1.pitch_deg
  range:
  - 5.0
  - 35.0
  criterion: upright
  gain: retuned
  controller: null
  tolerance: 0.1
  scan_points: 13
  scenarios:
  - 1
  recovery_horizon_s: 3.0
- parameter: scenarios.1.pitch_deg
  range:
  - 5.0
  - 35.0
  criterion: recoverable
  gain: retuned
  controller: null
  tolerance: 0.02
  scan_points: 7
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
