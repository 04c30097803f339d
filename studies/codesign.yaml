name: codesign
description: >
  Which is the lightest body and the smallest motor torque that still recovers from a 10° tilt and
  a push of 5 % of the payload weight (0.5 s) on a 5° slope, with the thesis requirements met
  (Table 7.1: no fall, a stable closed loop, the commanded torque within the motor's limit, and on
  the 3 rad/s velocity step a pitch overshoot below 10° and settling within 5-6 s)? The design
  variables are the body mass, the motor's torque limit and two of the LQR's Bryson maxima (the
  gain is redesigned for every design); NSGA-II finds the trade between the two objectives. How
  likely is the chosen design to fall, or to miss a requirement, when its body mass, centre-of-mass
  height, ball mass and body inertia are each only known to ±10 %? And which of those matters
  most (±10 % around Table 3.2's robot) for the peak torque and the largest tilt under the push?
model: {kind: planar, slope_deg: 5, torque_limit_Nm: 40}
controllers:
  lqr: {kind: lqr, integral: true, bryson: {pitch_deg: 30, theta_rad: 10, theta_dot_rad_s: 50, pitch_rate_deg_s: 60, theta_int_rad_times_s: 30}}
scenarios:
  - {kind: initial_tilt, pitch_deg: 10, duration_s: 6}
  - {kind: push, weight_fraction: 0.05, push_s: 0.5, duration_s: 8}
  - {kind: velocity_pulse, rate_rad_s: 3, hold_s: 8}
optimize:
  variables:
    model.params.body_mass: {range: [15, 80]}
    model.torque_limit_Nm: {range: [20, 80]}
    controllers.lqr.bryson.pitch_deg: {range: [10, 60]}
    controllers.lqr.bryson.theta_dot_rad_s: {range: [5, 100]}
  objectives:
    - {sense: minimize, parameter: model.params.body_mass}
    - {sense: minimize, parameter: model.torque_limit_Nm}
  constraints:
    - {criterion: meets_requirements}
  algorithm: {kind: nsga2, population: 32, generations: 15}
  seed: 1
uncertainty:
  at: optimum
  parameters:
    model.params.body_mass: {distribution: uniform, low: 0.9, high: 1.1, relative: true}
    model.params.com_height: {distribution: uniform, low: 0.9, high: 1.1, relative: true}
    model.params.ball_mass: {distribution: uniform, low: 0.9, high: 1.1, relative: true}
    model.params.body_pitch_inertia: {distribution: uniform, low: 0.9, high: 1.1, relative: true}
  samples: 1000
  seed: 2
  metrics: [max_pitch_deg, peak_torque_Nm, settling_time_s]
sensitivity:
  ranges:
    model.params.body_mass: [45, 55]
    model.params.com_height: [0.54, 0.66]
    model.params.ball_mass: [2.25, 2.75]
    model.params.body_pitch_inertia: [11.232, 13.728]
  metrics:
    - {metric: peak_torque_Nm}
    - {metric: max_pitch_deg, scenarios: [1]}
  methods: [sobol, morris]
  samples: 256
  seed: 3
  resamples: 500
