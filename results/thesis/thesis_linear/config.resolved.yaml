name: thesis_linear
description: "Thesis 4.1, 5.1\u20135.5 and 7.3 at Table 3.2: the linear model (open-loop\
  \ poles, zeros, the controllability matrix), the first LQR design (Bryson's rule\
  \ of 5.4: Q = diag(1, (180/10\u03C0)\xB2, 1, (180/20\u03C0)\xB2, 1), R = 1/30\xB2\
  ), the improved design of 7.3 (Q = diag(1, (180/30\u03C0)\xB2, 1, (180/60\u03C0\
  )\xB2, 6000), same R), and the response to a 3\xB0 initial disturbance (Fig. 5.4).\
  \ `first_R_implied` is a diagnosis, not a design: Bryson's rule with the torque\
  \ maximum (\u221A10 \u2248 3.162 N\xB7m, R = 0.1) that the printed integral gain\
  \ |K_z| = 3.16 implies through the identity |K_z| = \u221A(Q_zz/R).\n"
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
  improved:
    kind: lqr
    integral: true
    bryson: null
    q_diag:
    - 1.0
    - 3.6475626
    - 1.0
    - 0.9118906
    - 6000.0
    r_diag:
    - 0.0011111111
    discrete_hz: null
    sample_hz: 100.0
    design_at: case
  first_R_implied:
    kind: lqr
    integral: true
    bryson:
      theta_rad: null
      pitch_deg: null
      theta_dot_rad_s: null
      pitch_rate_deg_s: null
      theta_int_rad_times_s: null
      torque_Nm: 3.16227766
      yaw_deg: null
      yaw_rate_deg_s: null
      yaw_int_deg_times_s: null
    q_diag: null
    r_diag: null
    discrete_hz: null
    sample_hz: 100.0
    design_at: case
scenarios:
- kind: initial_tilt
  pitch_deg: 3.0
  duration_s: 10.0
sweep: null
limits: []
execution:
  executor: local
  workers: 1
  scheduler: null
  chunk_size: 64
  trajectories: report
  trajectory_rate_Hz: 50.0
  failure_trajectories: 10
  disk_budget_MB: 2000.0
  tables: auto
  sim:
    dt_s: 0.001
    fall_pitch_deg: 45.0
    compile: auto
analysis:
  linear: true
  robust: null
  recoverable: false
