name: thesis_linear
description: >
  Thesis 4.1, 5.1–5.5 and 7.3 at Table 3.2: the linear model (open-loop poles, zeros, the
  controllability matrix), the first LQR design (Bryson's rule of 5.4: Q = diag(1, (180/10π)², 1,
  (180/20π)², 1), R = 1/30²), the improved design of 7.3 (Q = diag(1, (180/30π)², 1, (180/60π)²,
  6000), same R), and the response to a 3° initial disturbance (Fig. 5.4). `first_R_implied` is a
  diagnosis, not a design: Bryson's rule with the torque maximum (√10 ≈ 3.162 N·m, R = 0.1) that
  the printed integral gain |K_z| = 3.16 implies through the identity |K_z| = √(Q_zz/R).
model: {kind: planar, torque_limit_Nm: 30}
controllers:
  first: {kind: lqr, integral: true}
  improved: {kind: lqr, integral: true, q_diag: [1, 3.6475626, 1, 0.9118906, 6000], r_diag: [0.0011111111]}
  first_R_implied: {kind: lqr, integral: true, bryson: {torque_Nm: 3.16227766}}
scenarios:
  - {kind: initial_tilt, pitch_deg: 3, duration_s: 10}
analysis: {linear: true}
