name: slope
description: >
  Thesis 6.3: recovery from a 3° initial disturbance on slopes of ±3° and ±6° (positive: the floor
  descends in +x), designed at each slope's leaning trim; and the steepest slope, up and down, on
  which the robot still recovers (a limit on the slope itself).
model: {kind: planar}
controllers:
  soft: {kind: lqr, integral: true, bryson: {pitch_deg: 30, theta_rad: 10, theta_dot_rad_s: 50, pitch_rate_deg_s: 60, theta_int_rad_times_s: 30}}
scenarios:
  - {kind: initial_tilt, pitch_deg: 3, duration_s: 10}
  - {kind: initial_tilt, pitch_deg: -3, duration_s: 10}
sweep:
  grid: {model.slope_deg: [-6, -3, 0, 3, 6]}
limits:
  - {parameter: model.slope_deg, range: [0, 60], criterion: upright, gain: retuned, scan_points: 25, tolerance: 0.05}
  - {parameter: model.slope_deg, range: [-60, 0], criterion: upright, gain: retuned, scan_points: 25, tolerance: 0.05}
  - {parameter: model.slope_deg, range: [0, 60], criterion: linear_stable, gain: fixed}
