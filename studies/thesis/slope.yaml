name: thesis_slope
description: >
  Thesis 6.3, Figs. 6.6–6.7: recovery from a 3° initial disturbance on slopes of 0°, ±3° and ±6°
  (positive: the floor descends in +x) with the first controller designed at each slope's trim,
  and the steepest slope each way on which it still recovers (the thesis gives none).
model: {kind: planar, torque_limit_Nm: 30}
controllers:
  first: {kind: lqr, integral: true}
scenarios:
  - {kind: initial_tilt, pitch_deg: 3, duration_s: 10}
  - {kind: initial_tilt, pitch_deg: -3, duration_s: 10}
sweep:
  grid: {model.slope_deg: [-6, -3, 0, 3, 6]}
limits:
  - {parameter: model.slope_deg, range: [0, 40], criterion: upright, gain: retuned, scan_points: 21, tolerance: 0.05}
  - {parameter: model.slope_deg, range: [-40, 0], criterion: upright, gain: retuned, scan_points: 21, tolerance: 0.05}
