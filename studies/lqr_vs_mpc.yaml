name: lqr_vs_mpc
description: >
  LQR against nonlinear MPC on the thesis scenarios (3° and 15° tilt, velocity pulses of 1, 3 and
  5 rad/s, trapezoids of 1, 3 and 5 rad/s², the 5 % push), both with the thesis's Bryson weights
  (thesis 5.4) and the 30 N·m motor. The MPC plans with the torque limit (RTI, N = 50, 20 ms);
  the LQR finds out about it when it saturates. The limits give the largest initial tilt each
  recovers from.
model: {kind: planar, torque_limit_Nm: 30}
controllers:
  lqr: {kind: lqr, integral: true}
  mpc: {kind: nmpc, integral: true, horizon_s: 1.0, dt_s: 0.02, backend: rti}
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
  - {parameter: scenarios.1.pitch_deg, range: [1, 45], criterion: upright, scenarios: [1], scan_points: 23, tolerance: 0.1}
