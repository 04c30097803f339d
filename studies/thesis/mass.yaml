name: thesis_mass
description: >
  Thesis 6.1 and 6.2.1, Figs. 6.1–6.3: unit velocity step at body masses 30–120 kg with the first
  controller — its gain designed once at Table 3.2 and kept (`first`, as the thesis's results, 7.3)
  and redesigned at each mass (`first_retuned`) — on level floor and on a 3° slope. The thesis prints no masses, only that more mass
  gives a longer settling time and a larger overshoot; that claim is checked on the sweep.
model: {kind: planar, torque_limit_Nm: 30}
controllers:
  first: {kind: lqr, integral: true, design_at: nominal}
  first_retuned: {kind: lqr, integral: true}
scenarios:
  - {kind: velocity_pulse, rate_rad_s: 1, hold_s: 8}
sweep:
  grid: {model.params.body_mass: [30, 50, 70, 90, 120], model.slope_deg: [0, 3]}
