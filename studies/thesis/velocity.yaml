name: thesis_velocity
description: >
  Thesis 7.1–7.5, Table 7.1, Figs. 7.1–7.7: velocity steps of 1, 3 and 5 rad/s held 8 s and
  trapezoids with 1, 3 and 5 rad/s² ramps, with the first (5.4) and the improved (7.3) controller,
  and with the diagnosis design `first_R_implied` (see thesis_linear). Table 7.1 reports settling
  time, pitch overshoot and maximum torque of the steps with the first controller.
model: {kind: planar, torque_limit_Nm: 30}
controllers:
  first: {kind: lqr, integral: true}
  improved: {kind: lqr, integral: true, q_diag: [1, 3.6475626, 1, 0.9118906, 6000], r_diag: [0.0011111111]}
  first_R_implied: {kind: lqr, integral: true, bryson: {torque_Nm: 3.16227766}}
scenarios:
  - {kind: velocity_pulse, rate_rad_s: 1, hold_s: 8}
  - {kind: velocity_pulse, rate_rad_s: 3, hold_s: 8}
  - {kind: velocity_pulse, rate_rad_s: 5, hold_s: 8}
  - {kind: trapezoid, accel_rad_s2: 1}
  - {kind: trapezoid, accel_rad_s2: 3}
  - {kind: trapezoid, accel_rad_s2: 5}
