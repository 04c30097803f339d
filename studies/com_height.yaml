name: com_height
description: >
  Thesis 6.2: influence of the distance L from the ball centre to the body's centre of mass, and
  the L at which the robot stops being stabilizable: with the gain designed once at L = 0.6 m
  (the thesis's "L = 0.9 m limit" is of this kind) and with the gain redesigned at each L.
model: {kind: planar}
controllers:
  lqr: {kind: lqr, integral: true, bryson: {pitch_deg: 30, theta_rad: 10, theta_dot_rad_s: 50, pitch_rate_deg_s: 60, theta_int_rad_times_s: 30}}
scenarios:
  - {kind: initial_tilt, pitch_deg: 3, duration_s: 10}
  - {kind: velocity_pulse, rate_rad_s: 1, hold_s: 8}
sweep: {grid: {model.params.com_height: [0.3, 0.45, 0.6, 0.75, 0.9, 1.05, 1.2]}}
limits:
  - {parameter: model.params.com_height, range: [0.1, 4.0], criterion: linear_stable, gain: fixed}
  - {parameter: model.params.com_height, range: [0.1, 4.0], criterion: upright, gain: fixed}
  - {parameter: model.params.com_height, range: [0.1, 4.0], criterion: upright, gain: retuned, scan_points: 21}
