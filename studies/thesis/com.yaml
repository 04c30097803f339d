name: thesis_com
description: >
  Thesis 6.2, Figs. 6.4–6.5 and the printed limit L = 0.9 m: unit velocity step at COM heights
  0.3–1.2 m with the first controller, its gain kept from L = 0.6 m (`first`) and redesigned at each
  height (`first_retuned`), and the height at
  which the robot stops being stabilizable with the 5.4 gain kept fixed (the thesis's results all
  use that gain, 7.3) — linear stability and recovery from a 3° disturbance — and with the gain
  redesigned at each height.
model: {kind: planar, torque_limit_Nm: 30}
controllers:
  first: {kind: lqr, integral: true, design_at: nominal}
  first_retuned: {kind: lqr, integral: true}
scenarios:
  - {kind: velocity_pulse, rate_rad_s: 1, hold_s: 8}
  - {kind: initial_tilt, pitch_deg: 3, duration_s: 10}
sweep: {grid: {model.params.com_height: [0.3, 0.45, 0.6, 0.75, 0.9, 1.05, 1.2]}}
limits:
  - {parameter: model.params.com_height, range: [0.1, 4.0], criterion: linear_stable, gain: fixed, controller: first}
  - {parameter: model.params.com_height, range: [0.1, 4.0], criterion: upright, gain: fixed, controller: first, scenarios: [1]}
  - {parameter: model.params.com_height, range: [0.1, 4.0], criterion: upright, gain: retuned, controller: first_retuned, scenarios: [1], scan_points: 21}
