name: thesis_friction
description: >
  Thesis 4.2, Figs. 4.4–4.6: rolling resistance M_R = F_N·R_s·f_v. The thesis prints no friction
  coefficient, only the resulting steady extra torque (“near 2 N·m” at constant speed), so the
  coefficient is swept: at each f_v the plateau torque of a 3 rad/s velocity step is the rolling
  resistance, and the coefficient that makes it 2 N·m follows. First controller (5.4), with and
  without friction, plus the 3° initial disturbance of Fig. 4.4.
model: {kind: planar, torque_limit_Nm: 30}
controllers:
  first: {kind: lqr, integral: true}
scenarios:
  - {kind: velocity_pulse, rate_rad_s: 3, hold_s: 8}
  - {kind: initial_tilt, pitch_deg: 3, duration_s: 10}
sweep:
  grid: {model.params.rolling_resistance_f0: [0.0, 0.01, 0.02, 0.03, 0.04]}
# The discrepancy table reads the plateau torque of every velocity step from its trajectory, at
# the controller rate: keep them all (10 cases).
execution: {trajectories: all, trajectory_rate_Hz: null}
