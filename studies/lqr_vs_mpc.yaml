name: lqr_vs_mpc
description: >
  LQR against nonlinear MPC on the thesis scenarios (3° and 15° tilt, velocity pulses of 1, 3 and
  5 rad/s, trapezoids of 1, 3 and 5 rad/s², the 5 % push), all with the thesis's Bryson weights
  (thesis 5.4) and the 30 N·m motor. The MPC plans with the torque limit (RTI, 20 ms steps) over
  horizons of 1, 1.5 and 2 s; the LQR finds out about the limit when it saturates. The limits give
  the largest initial tilt each recovers from, and the physical limit: the largest from which any
  torque sequence within ±30 N·m returns the robot to balance.
model: {kind: planar, torque_limit_Nm: 30}
controllers:
  lqr: {kind: lqr, integral: true}
  mpc_1s: {kind: nmpc, integral: true, horizon_s: 1.0, dt_s: 0.02, backend: rti}
  mpc_1_5s: {kind: nmpc, integral: true, horizon_s: 1.5, dt_s: 0.02, backend: rti}
  mpc_2s: {kind: nmpc, integral: true, horizon_s: 2.0, dt_s: 0.02, backend: rti}
scenarios:
  - {kind: initial_tilt, pitch_deg: 3, duration_s: 10}
  - {kind: initial_tilt, pitch_deg: 15, duration_s: 10}
  - {kind: velocity_pulse, rate_rad_s: 1, hold_s: 8}
  - {kind: velocity_pulse, rate_rad_s: 3, hold_s: 8}
  - {kind: velocity_pulse, rate_rad_s: 5, hold_s: 8}
  - {kind: trapezoid, accel_rad_s2: 1}
  - {kind: trapezoid, accel_rad_s2: 3}
  - {kind: trapezoid, accel_rad_s2: 5}
  - {kind: push, weight_fraction: 0.05, push_s: 0.5, duration_s: 8}
limits:
  - {parameter: scenarios.1.pitch_deg, range: [5, 35], criterion: upright, scenarios: [1], scan_points: 13, tolerance: 0.1}
  - {parameter: scenarios.1.pitch_deg, range: [5, 35], criterion: recoverable, scenarios: [1], scan_points: 7, tolerance: 0.02}
