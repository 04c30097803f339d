"""The Euler–Lagrange core on systems with textbook equations of motion."""

import casadi as ca
import numpy as np

from workbench.models.lagrange import euler_lagrange, rayleigh_force, virtual_work_force


def test_cart_pole_matches_textbook():
    # Cart (mass M, position s) with a pendulum (point mass m, length l, angle a from vertical up),
    # force F on the cart. Textbook: (M+m) s̈ + m l cos a ä − m l sin a ȧ² = F,
    #                                m l cos a s̈ + m l² ä − m g l sin a = 0.
    M, m, l, g = 2.0, 0.7, 0.9, 9.81
    q = ca.SX.sym("q", 2)
    qd = ca.SX.sym("qd", 2)
    force = ca.SX.sym("F")
    s, a = q[0], q[1]
    pend = ca.vertcat(s + l * ca.sin(a), l * ca.cos(a))
    v = ca.jtimes(pend, q, qd)
    T = 0.5 * M * qd[0] ** 2 + 0.5 * m * ca.dot(v, v)
    U = m * g * pend[1]
    sys = euler_lagrange(q, qd, T, U, virtual_work_force(q, [(force, s)]))
    f = ca.Function("f", [q, qd, force], [sys.accelerations()])
    rng = np.random.default_rng(1)
    for _ in range(50):
        qv, qdv, F = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2), rng.uniform(-5, 5)
        av, adv = qv[1], qdv[1]
        E = np.array([[M + m, m * l * np.cos(av)], [m * l * np.cos(av), m * l**2]])
        rhs = np.array([F + m * l * np.sin(av) * adv**2, m * g * l * np.sin(av)])
        np.testing.assert_allclose(np.array(f(qv, qdv, F)).ravel(), np.linalg.solve(E, rhs), rtol=1e-12)


def test_rayleigh_and_virtual_work_of_relative_torque():
    q = ca.SX.sym("q", 2)
    qd = ca.SX.sym("qd", 2)
    tau, c = ca.SX.sym("tau"), 0.3
    Q = virtual_work_force(q, [(tau, q[0] - q[1])]) + rayleigh_force(qd, 0.5 * c * (qd[0] - qd[1]) ** 2)
    fn = ca.Function("Q", [qd, tau], [Q])
    np.testing.assert_allclose(np.array(fn([2.0, 0.5], 4.0)).ravel(), [4 - 0.45, -4 + 0.45])
