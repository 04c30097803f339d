name: thesis_friction
description: "Thesis 4.2, Figs. 4.4\u20134.6: rolling resistance M_R = F_N\xB7R_s\xB7\
  f_v. The thesis prints no friction coefficient, only the resulting steady extra\
  \ torque (\u201Cnear 2 N\xB7m\u201D at constant speed), so the coefficient is swept:\
  \ at each f_v the plateau torque of a 3 rad/s velocity step is the rolling resistance,\
  \ and the coefficient that makes it 2 N\xB7m follows. First controller (5.4), with\
  \ and without friction, plus the 3\xB0 initial disturbance of Fig. 4.4.\n"
model:
  kind: planar
  params: {}
  slope_deg: 0.0
  friction: auto
  coordinates: absolute
  torque_limit_Nm: 30.0
  compare_planar: false
controllers:
  first:
    kind: lqr
    integral: true
    bryson: null
    q_diag: null
    r_diag: null
    discrete_hz: null
    sample_hz: 100.0
    design_at: case
scenarios:
- kind: velocity_pulse
  rate_rad_s: 3.0
  hold_s: 8.0
  start_s: 1.0
  after_s: 8.0
  direction_deg: 0.0
- kind: initial_tilt
  pitch_deg: 3.0
  duration_s: 10.0
sweep:
  grid:
    model.params.rolling_resistance_f0:
    - 0.0
    - 0.01
    - 0.02
    - 0.03
    - 0.04
  zip: null
  random: null
  lhs: null
limits: []
execution:
  executor: local
  workers: 1
  scheduler: null
  chunk_size: 64
  trajectories: all
  trajectory_rate_Hz: null
  failure_trajectories: 10
  disk_budget_MB: 2000.0
  tables: auto
  sim:
    dt_s: 0.001
    fall_pitch_deg: 45.0
    compile: auto
analysis:
  linear: false
  robust: null
  recoverable: false
