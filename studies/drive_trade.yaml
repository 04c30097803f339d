name: drive_trade
description: >
  Which motor, gear ratio, supply voltage, IMU rate and loop rate keep the robot upright on a
  flat floor and on a 10° slope under a push of 5 % of the payload weight (requirement 3.1.1)?
  Two motor classes (a 150 W and a 400 W brushed DC motor, each with its current limit and rotor
  inertia) drive the ball through gear ratios 15, 30 and 50 from 12, 24 or 48 V. The controller
  is an integral LQR (Bryson maxima of the thesis, redesigned at every design and slope) acting
  on a steady-state Kalman estimate from a MEMS IMU (200 or 1000 Hz, with a gyro bias) and
  1024-count motor encoders, at 100 or 200 Hz with 2 ms of computation delay. The table answers
  which combinations stay upright and with what current margin; the limits give the largest
  tolerable delay, the lowest loop rate and the lowest supply voltage on the slope.
model:
  kind: planar
  slope_deg: 10  # the nominal point of the limits: the harder floor
  # The nominal drive (the limits' point): the 400 W motor, 30:1, 24 V.
  drive: {torque_constant_Nm_A: 0.07, resistance_ohm: 0.2, current_limit_A: 25,
          rotor_inertia_kgm2: 5.0e-5, supply_voltage_V: 24, gear_ratio: 30, gear_efficiency: 0.9}
controllers:
  lqr: {kind: lqr, integral: true, sample_hz: 100}
scenarios:
  - {kind: push, weight_fraction: 0.05, push_s: 0.5, duration_s: 8}
timing: {computation_delay_s: 0.002}
sensors:
  imu: {rate_hz: 1000, gyro_bias_rad_s: 0.002}
  encoder: {counts_per_rev: 1024}
estimator: {kind: kalman, form: steady_state}
sweep:
  zip:
    model.drive.torque_constant_Nm_A: [0.03, 0.07]
    model.drive.resistance_ohm: [0.3, 0.2]
    model.drive.current_limit_A: [10, 25]
    model.drive.rotor_inertia_kgm2: [1.0e-5, 5.0e-5]
  grid:
    model.drive.gear_ratio: [15, 30, 50]
    model.drive.supply_voltage_V: [12, 24, 48]
    sensors.imu.rate_hz: [200, 1000]
    controllers.lqr.sample_hz: [100, 200]
    model.slope_deg: [0, 10]
limits:
  - {parameter: timing.computation_delay_s, range: [0.0, 0.05], criterion: linear_stable, tolerance: 1.0e-4}
  - {parameter: controllers.lqr.sample_hz, range: [10, 200], criterion: linear_stable, tolerance: 0.5}
  - {parameter: model.drive.supply_voltage_V, range: [2, 48], criterion: settles, tolerance: 0.1, scan_points: 24}
execution: {chunk_size: 32}
