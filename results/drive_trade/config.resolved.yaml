name: drive_trade
description: "Which motor, gear ratio, supply voltage, IMU rate and loop rate keep\
  \ the robot upright on a flat floor and on a 10\xB0 slope under a push of 5 % of\
  \ the payload weight (requirement 3.1.1)? Two motor classes (a 150 W and a 400 W\
  \ brushed DC motor, each with its current limit and rotor inertia) drive the ball\
  \ through gear ratios 15, 30 and 50 from 12, 24 or 48 V. The controller is an integral\
  \ LQR (Bryson maxima of the thesis, redesigned at every design and slope) acting\
  \ on a steady-state Kalman estimate from a MEMS IMU (200 or 1000 Hz, with a gyro\
  \ bias) and 1024-count motor encoders, at 100 or 200 Hz with 2 ms of computation\
  \ delay. The table answers which combinations stay upright and with what current\
  \ margin; the limits give the largest tolerable delay, the lowest loop rate and\
  \ the lowest supply voltage on the slope.\n"
model:
  kind: planar
  params: {}
  slope_deg: 10.0
  friction: auto
  coordinates: absolute
  torque_limit_Nm: 30.0
  compare_planar: false
  drive:
    torque_constant_Nm_A: 0.07
    resistance_ohm: 0.2
    current_limit_A: 25.0
    supply_voltage_V: 24.0
    gear_ratio: 30.0
    gear_efficiency: 0.9
    inductance_H: 0.0
    rotor_inertia_kgm2: 5.0e-05
    current_loop_bandwidth_Hz: 1000.0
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
scenarios:
- kind: push
  weight_fraction: 0.05
  force_N: null
  push_s: 0.5
  start_s: 1.0
  duration_s: 8.0
  direction_deg: 0.0
sweep:
  grid:
    model.drive.gear_ratio:
    - 15.0
    - 30.0
    - 50.0
    model.drive.supply_voltage_V:
    - 12.0
    - 24.0
    - 48.0
    sensors.imu.rate_hz:
    - 200.0
    - 1000.0
    controllers.lqr.sample_hz:
    - 100.0
    - 200.0
    model.slope_deg:
    - 0.0
    - 10.0
  zip:
    model.drive.torque_constant_Nm_A:
    - 0.03
    - 0.07
    model.drive.resistance_ohm:
    - 0.3
    - 0.2
    model.drive.current_limit_A:
    - 10.0
    - 25.0
    model.drive.rotor_inertia_kgm2:
    - 1.0e-05
    - 5.0e-05
  random: null
  lhs: null
limits:
- parameter: timing.computation_delay_s
  range:
  - 0.0
  - 0.05
  criterion: linear_stable
  gain: retuned
  controller: null
  tolerance: 0.0001
  scan_points: 41
  scenarios: null
  recovery_horizon_s: 3.0
- parameter: controllers.lqr.sample_hz
  range:
  - 10.0
  - 200.0
  criterion: linear_stable
  gain: retuned
  controller: null
  tolerance: 0.5
  scan_points: 41
  scenarios: null
  recovery_horizon_s: 3.0
- parameter: model.drive.supply_voltage_V
  range:
  - 2.0
  - 48.0
  criterion: settles
  gain: retuned
  controller: null
  tolerance: 0.1
  scan_points: 24
  scenarios: null
  recovery_horizon_s: 3.0
execution:
  executor: local
  workers: 1
  scheduler: null
  chunk_size: 32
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
timing:
  computation_delay_s: 0.002
  transport_delay_s: 0.0
sensors:
  imu:
    rate_hz: 1000.0
    gyro_noise_density: 8.7e-05
    gyro_bias_rad_s: 0.002
    gyro_bias_walk: 0.0
    accel_noise_density: 0.0039
    accel_bias_m_s2: 0.0
    accel_bias_walk: 0.0
    mount_height_m: 0.5
  encoder:
    counts_per_rev: 1024.0
  seed: 0
estimator:
  kind: kalman
  form: steady_state
  crossover_hz: 0.5
  torque_noise_Nm: 2.0
