name: robust
description: >
  For which robots does the thesis's first design (5.4 weights, gain designed once at Table 3.2
  and kept) certainly stay stable, and from which tilts does it certainly recover with a 30 N·m
  motor? An LMI certificate over a box of COM heights and body masses, the largest certified box,
  a robust gain synthesized on the box, and the certified region of attraction under saturation,
  drawn over the nonlinear fixed-gain stability map of the sweep and compared with the limit
  search's largest recoverable tilt.
model: {kind: planar, torque_limit_Nm: 30}
controllers:
  thesis: {kind: lqr, integral: true, design_at: nominal}
scenarios:
  - {kind: initial_tilt, pitch_deg: 3, duration_s: 8}
sweep:
  grid:
    model.params.com_height: [0.2, 0.4, 0.6, 0.8, 1.0, 1.1, 1.2, 1.4]
    model.params.body_mass: [30, 45, 60, 75, 90]
limits:
  - {parameter: scenarios.0.pitch_deg, range: [1, 40], criterion: upright, gain: fixed, scan_points: 14, tolerance: 0.1}
analysis:
  linear: true
  robust: {box: {com_height: [0.3, 1.1], body_mass: [40, 90]}}
