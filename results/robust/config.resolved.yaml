name: robust
description: "For which robots does the thesis's first design (5.4 weights, gain designed\
  \ once at Table 3.2 and kept) certainly stay stable, and from which tilts does it\
  \ certainly recover with a 30 N\xB7m motor? An LMI certificate over a box of COM\
  \ heights and body masses, the largest certified box, a robust gain synthesized\
  \ on the box, and the certified region of attraction under saturation, drawn over\
  \ the nonlinear fixed-gain stability map of the sweep and compared with the limit\
  \ search's largest recoverable tilt.\n"
model:
  kind: planar
  params: {}
  slope_deg: 0.0
  friction: auto
  coordinates: absolute
  torque_limit_Nm: 30.0
  compare_planar: false
controllers:
  thesis:
    kind: lqr
    integral: true
    bryson: null
    q_diag: null
    r_diag: null
    discrete_hz: null
    sample_hz: 100.0
    design_at: nominal
scenarios:
- kind: initial_tilt
  pitch_deg: 3.0
  duration_s: 8.0
sweep:
  grid:
    model.params.com_height:
    - 0.2
    - 0.4
    - 0.6
    - 0.8
    - 1.0
    - 1.1
    - 1.2
    - 1.4
    model.params.body_mass:
    - 30.0
    - 45.0
    - 60.0
    - 75.0
    - 90.0
  zip: null
  random: null
  lhs: null
limits:
- parameter: scenarios.0.pitch_deg
  range:
  - 1.0
  - 40.0
  criterion: upright
  gain: fixed
  controller: null
  tolerance: 0.1
  scan_points: 14
  scenarios: null
  recovery_horizon_s: 3.0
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
  robust:
    box:
      com_height:
      - 0.3
      - 1.1
      body_mass:
      - 40.0
      - 90.0
    controller: null
    alpha_rad_s: 0.0
    synthesis_alpha_rad_s: 0.2
    grid_points: 2
    simulate: true
    trust_tilt_deg: 10.0
    trust_tilt_rate_deg_s: 120.0
  recoverable: false
