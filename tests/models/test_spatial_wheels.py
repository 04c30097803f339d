"""The 3-D model with omniwheel inertia, against an independent formulation.

The wheel spins φ̇_i = H_i(q) q̇ are not integrable in 3-D. The reference here keeps the three
wheel angles as coordinates of their own and imposes the rolling constraint with Lagrange
multipliers — M(s) s̈ + n(s, ṡ) = Q + Aᵀλ, A(s) ṡ = 0 with s = (q, φ) — instead of the model's
elimination (Euler–Lagrange on the substituted energy plus the Lagrange–d'Alembert term). It
writes its own kinematics: the body's angular velocity from Ṙ = R[ω]× by differentiating the
rotation matrix, not from the Euler-angle rate formula the model uses.
"""

import math

import casadi as ca
import numpy as np
import pytest

from workbench import BallbotParams, spatial_model

TORQUE_FREE = np.zeros(3)


def _rot(axis: str, a):
    c, s = ca.cos(a), ca.sin(a)
    rows = {"x": [[1, 0, 0], [0, c, -s], [0, s, c]], "y": [[c, 0, s], [0, 1, 0], [-s, 0, c]],
            "z": [[c, -s, 0], [s, c, 0], [0, 0, 1]]}[axis]
    return ca.vertcat(*[ca.horzcat(*row) for row in rows])


def reference_accelerations(params: BallbotParams, slope: float):
    """A function (x, τ) -> q̈ of the constrained (q, φ) formulation."""
    P = params
    q, qd = ca.SX.sym("q", 5), ca.SX.sym("qd", 5)
    phi, phid = ca.SX.sym("phi", 3), ca.SX.sym("phid", 3)
    tau = ca.SX.sym("tau", 3)
    s, sd = ca.vertcat(q, phi), ca.vertcat(qd, phid)
    Rs, rw, g = P.ball_radius, P.wheel_radius, P.gravity
    down, ey = ca.DM([math.cos(slope), 0, -math.sin(slope)]), ca.DM([0, 1, 0])
    centre = Rs * (q[1] * down - q[0] * ey)
    w_ball = qd[0] * down + qd[1] * ey
    R = _rot("z", q[4]) @ _rot("y", q[3]) @ _rot("x", q[2])
    S = R.T @ ca.reshape(ca.jtimes(ca.vec(R), q, qd), 3, 3)  # = [ω_body]×
    w_body = ca.vertcat(S[2, 1], S[0, 2], S[1, 0])
    com = centre + R @ ca.DM([0, 0, P.com_height])

    def v2(p):
        v = ca.jtimes(p, q, qd)
        return ca.dot(v, v)

    J = ca.diag(ca.DM([P.body_roll_inertia, P.body_pitch_inertia, P.body_yaw_inertia]))
    T = (0.5 * P.ball_mass * v2(centre) + 0.5 * P.ball_inertia * ca.dot(w_ball, w_ball)
         + 0.5 * P.body_mass * v2(com) + 0.5 * ca.bilin(J, w_body, w_body))
    U = g * (P.ball_mass * centre[2] + P.body_mass * com[2])
    beta = math.radians(P.wheel_zenith_deg)
    rows = []
    for i in range(3):
        alpha = math.radians(P.wheel_azimuth_deg) + 2 * math.pi * i / 3
        c = np.array([math.sin(beta) * math.cos(alpha), math.sin(beta) * math.sin(alpha),
                      math.cos(beta)])
        a = ca.DM(np.cross([-math.sin(alpha), math.cos(alpha), 0.0], c))
        wheel = centre + R @ ca.DM((Rs + rw) * c)
        T += 0.5 * P.wheel_mass * v2(wheel) + 0.5 * P.wheel_inertia * (phid[i] + ca.dot(a, w_body)) ** 2
        U += g * P.wheel_mass * wheel[2]
        # The rim moves with the ball's surface along the drive direction (rollers slip along a).
        rows.append(ca.gradient(-(Rs / rw) * ca.dot(a, R.T @ w_ball - w_body), qd).T)
    H = ca.vertcat(*rows)
    A = ca.horzcat(-H, ca.DM.eye(3))  # A ṡ = 0  ⇔  φ̇ = H q̇
    M = ca.hessian(T, sd)[0]
    n = ca.jtimes(ca.gradient(T, sd), s, sd) - ca.gradient(T, s) + ca.gradient(U, s)
    Q = ca.vertcat(ca.DM.zeros(5), tau)  # the motors turn the wheels against the body
    K = ca.blockcat([[M, -A.T], [A, ca.DM.zeros(3, 3)]])
    sol = ca.solve(K, ca.vertcat(Q - n, -ca.jtimes(A @ sd, s, sd)))
    qdd = ca.Function("qdd", [s, sd, tau], [sol[:5]])
    spin = ca.Function("spin", [q, qd], [H @ qd])

    def accel(x, torques):
        xq, xv = np.asarray(x[:5], float), np.asarray(x[5:], float)
        wheels = np.array(spin(xq, xv)).ravel()
        return np.array(qdd(np.concatenate([xq, np.zeros(3)]), np.concatenate([xv, wheels]),
                            torques)).ravel()

    return accel


def test_reproduces_the_reported_case():
    """Issue 19: Table 3.2 defaults with J_w = 0.003 kg m², upright, ψ̇y = ψ̇z = 2 rad/s, no torque.
    The expected q̈ is the two independent derivations' (printed to 6 significant digits); the
    model before the fix gave (1.89991, 0, 7.48969, 0, 0)."""
    params = BallbotParams(wheel_inertia=0.003)
    model = spatial_model(params)
    x = model.state(psi_y_dot=2.0, psi_z_dot=2.0)
    qdd = np.array(model.f(x, TORQUE_FREE)).ravel()[5:]
    np.testing.assert_allclose(qdd, [1.73777, 0, 7.51796, 0, 0], rtol=5e-6, atol=1e-9)
    np.testing.assert_allclose(reference_accelerations(params, 0.0)(x, TORQUE_FREE), qdd,
                               rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("values, slope_deg", [
    ({"wheel_inertia": 0.003}, 0.0),
    ({"wheel_inertia": 0.012, "wheel_mass": 1.5}, 5.0),  # a 26:1 gear's reflected rotor
    ({"wheel_inertia": 0.02, "com_height": 0.9, "wheel_zenith_deg": 55.0,
      "wheel_azimuth_deg": 17.0, "body_yaw_inertia": 3.0}, -8.0),
    ({}, 3.0),  # without wheel inertia both formulations were already the same
])
def test_agrees_with_the_multiplier_formulation_at_random_states(values, slope_deg):
    params = BallbotParams(**values)
    slope = math.radians(slope_deg)
    model = spatial_model(params, slope=slope)
    reference = reference_accelerations(params, slope)
    rng = np.random.default_rng(19)
    for _ in range(40):
        x = np.concatenate([rng.normal(0, 1.0, 2), rng.normal(0, 0.3, 2), rng.normal(0, 2.0, 1),
                            rng.normal(0, 3.0, 5)])  # tilts, yaw and every rate, yaw rate included
        tau = rng.normal(0, 10.0, 3)
        got = np.array(model.f(x, tau)).ravel()[5:]
        want = reference(x, tau)
        assert np.max(np.abs(got - want)) <= 1e-10 * (1 + np.max(np.abs(want))), (x, got, want)


def test_the_missing_term_does_no_work():
    """The Lagrange–d'Alembert term is skew in the rates: energy is still conserved without
    torques (why an energy test alone could not catch the defect)."""
    from workbench.sim.integrate import open_loop

    model = spatial_model(BallbotParams(wheel_inertia=0.012))
    x0 = model.state(psi_x=0.05, psi_y=-0.04, theta_x_dot=1.0, psi_y_dot=0.6, psi_z_dot=2.0)
    states = open_loop(model, x0, np.zeros((2000, 3)), 5e-4)
    energies = [model.energy(x) for x in states[::200]]
    assert max(energies) - min(energies) <= 1e-8 * abs(energies[0])
