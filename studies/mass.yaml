name: mass
description: >
  Thesis 6.1 and 6.2.1: influence of the body mass on the velocity-step response and the torque it
  needs, on a flat floor and on slopes of ±3° and ±6° (the body settles leaning uphill). The gain is
  redesigned at each mass (same Bryson maxima); the limits give the heaviest body the nominal gain
  still stabilizes and the heaviest one that stays upright in the scenarios.
model: {kind: planar, torque_limit_Nm: 30}
controllers:
  soft: {kind: lqr, integral: true, bryson: {pitch_deg: 30, theta_rad: 10, theta_dot_rad_s: 50, pitch_rate_deg_s: 60, theta_int_rad_times_s: 30}}
  thesis: {kind: lqr, integral: true}
scenarios:
  - {kind: velocity_pulse, rate_rad_s: 1, hold_s: 8}
  - {kind: initial_tilt, pitch_deg: 3, duration_s: 10}
sweep:
  grid:
    model.params.body_mass: [30, 50, 70, 90, 110]
    model.slope_deg: [-6, -3, 0, 3, 6]
limits:
  - {parameter: model.params.body_mass, range: [5, 400], criterion: linear_stable, gain: fixed}
  - {parameter: model.params.body_mass, range: [5, 400], criterion: upright, gain: fixed, scan_points: 21}
