name: design_trade
description: >
  Which designs (body mass × centre-of-mass height × floor slope) stay upright under a push of 5 %
  of the payload weight (requirement 3.1.1) with a 30 N·m motor? Each design gets its own LQR
  (same Bryson maxima, redesigned at its own parameters and slope trim); the push lasts 0.5 s at
  the body's centre of mass. The limits give, at the nominal robot, the largest push it survives.
model: {kind: planar, torque_limit_Nm: 30}
controllers:
  soft: {kind: lqr, integral: true, bryson: {pitch_deg: 30, theta_rad: 10, theta_dot_rad_s: 50, pitch_rate_deg_s: 60, theta_int_rad_times_s: 30}}
scenarios:
  - {kind: push, weight_fraction: 0.05, push_s: 0.5, duration_s: 8}
  - {kind: velocity_pulse, rate_rad_s: 3, hold_s: 8}
sweep:
  grid:
    model.params.body_mass: [30, 50, 70, 90, 120]
    model.params.com_height: [0.3, 0.6, 0.9, 1.2, 1.5]
    model.slope_deg: [0, 5, 10]
limits:
  - {parameter: scenarios.push.weight_fraction, range: [0.01, 1.0], criterion: upright, gain: retuned, scan_points: 21, tolerance: 0.002}
  - {parameter: model.params.com_height, range: [0.1, 4.0], criterion: upright, gain: retuned, scan_points: 21}
