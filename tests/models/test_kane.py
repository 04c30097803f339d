"""Kane's method (workbench.models.kane) against hand derivations and the energy route.

The 3-D model is built with Kane's equations; the reference here is the energy route it replaced
(Euler–Lagrange on the kinetic energy with the Lagrange–d'Alembert term for the wheel spins,
workbench.models.lagrange), written out in the test from the same kinematics. The two agree to
rounding wherever the Euler angles are away from their singularity (pitch ±90°).
"""

import math

import casadi as ca
import numpy as np
import pytest

from workbench import BallbotParams, spatial_model
from workbench.models.base import model_symbols
from workbench.models.kane import (kane_system, point_mass, rigid_body, rigid_rotation, rotor,
                                   rotors)
from workbench.models.lagrange import euler_lagrange, power_force
from workbench.models.spatial import SPATIAL_LAYOUT, body_kinematics, wheel_geometry


def _energy_route_accelerations(params: BallbotParams, slope: float) -> ca.Function:
    """(x, u, w) -> q̈ of the 3-D ballbot by Euler–Lagrange + Lagrange–d'Alembert."""
    p, P, q, qd, u, w = model_symbols(SPATIAL_LAYOUT)
    Rs, L, g, rw = P["ball_radius"], P["com_height"], P["gravity"], P["wheel_radius"]
    ball, R, omega_ball, omega_body = body_kinematics(q, qd, Rs, P["slope"])
    body = ball + R @ ca.vertcat(0, 0, L)
    omega_rel = R.T @ omega_ball - omega_body
    contacts, _, axles = wheel_geometry(P["wheel_zenith_deg"] * math.pi / 180,
                                        P["wheel_azimuth_deg"] * math.pi / 180)

    def v2(position):
        v = ca.jtimes(position, q, qd)
        return ca.dot(v, v)

    inertia = ca.diag(ca.vertcat(P["body_roll_inertia"], P["body_pitch_inertia"],
                                 P["body_yaw_inertia"]))
    T = (0.5 * P["ball_mass"] * v2(ball) + 0.5 * P["ball_inertia"] * ca.dot(omega_ball, omega_ball)
         + 0.5 * P["body_mass"] * v2(body) + 0.5 * ca.bilin(inertia, omega_body, omega_body))
    U = g * (P["ball_mass"] * ball[2] + P["body_mass"] * body[2])
    r = ca.SX.sym("r", 3)
    forces, spins = [], []
    for i in range(3):
        c, a = ca.vertcat(*contacts[i]), ca.vertcat(*axles[i])
        spin = -(Rs / rw) * ca.dot(a, omega_rel)
        wheel = ball + R @ ((Rs + rw) * c)
        T += 0.5 * P["wheel_mass"] * v2(wheel) + 0.5 * P["wheel_inertia"] * (r[i] + ca.dot(a, omega_body)) ** 2
        U += g * P["wheel_mass"] * wheel[2]
        forces.append((u[i], spin))
        spins.append(spin)
    Q = power_force(qd, forces) + w[0] * ca.jacobian(body[0], q).T + w[1] * ca.jacobian(body[1], q).T
    system = euler_lagrange(q, qd, T, U, Q, constrained_rates=(r, ca.vertcat(*spins)))
    qdd = ca.Function("qdd", [ca.vertcat(q, qd), u, w, p], [system.accelerations()])
    numbers = spatial_model(params, slope=slope).p
    return lambda x, torque, push: np.array(qdd(x, torque, push, numbers)).ravel()


def _states(rng, n):
    """Random states with the tilts within ±0.6 rad (the Euler angles' singularity is at
    pitch ±π/2, where both routes lose accuracy)."""
    for _ in range(n):
        yield np.concatenate([rng.normal(size=2) * 3, rng.uniform(-0.6, 0.6, 2),
                              rng.normal(size=1) * 3, rng.normal(size=5) * 2])


@pytest.mark.parametrize("params, slope", [
    (BallbotParams(), 0.0),
    (BallbotParams(), 0.07),
    (BallbotParams(wheel_mass=1.2, wheel_inertia=0.004), -0.05),
    (BallbotParams(wheel_mass=2.0, wheel_inertia=0.02, wheel_zenith_deg=50.0,
                   wheel_azimuth_deg=17.0, body_roll_inertia=9.0, body_yaw_inertia=2.5), 0.1),
])
def test_the_3d_model_equals_the_energy_route(params, slope):
    model = spatial_model(params, slope=slope)
    reference = _energy_route_accelerations(params, slope)
    rng = np.random.default_rng(7)
    for x in _states(rng, 200):
        u, w = rng.normal(size=3) * 10, rng.normal(size=2) * 20
        qdd = np.array(model.f_w_p(x, u, w, model.p)).ravel()[5:]
        expected = reference(x, u, w)
        # Rounding only: both are exact; they differ in the order of their operations.
        assert np.max(np.abs(qdd - expected)) <= 1e-11 * (1 + np.max(np.abs(expected)))


def test_the_3d_dynamics_is_compact():
    """The reason for Kane's route: the energy route's expressions took 5 967 operations for
    q̈ and 32 918 with its Jacobians (CasADi 3.8); these bounds leave room for other CasADi
    versions while failing if the model went back to the energy route."""
    model = spatial_model(BallbotParams(wheel_mass=1.0, wheel_inertia=0.01))
    x, u, p = ca.SX.sym("x", 10), ca.SX.sym("u", 3), ca.SX.sym("p", len(model.p))
    f = model.f_smooth_p(x, u, p)
    assert ca.Function("f", [x, u, p], [f]).n_instructions() < 3000
    jac = ca.Function("j", [x, u, p], [f, ca.jacobian(f, x), ca.jacobian(f, u)])
    assert jac.n_instructions() < 12000


def test_a_pendulum_by_hand():
    """A point mass m on a massless rod of length l: m l² θ̈ = −m g l sin θ."""
    theta, rate = ca.SX.sym("theta"), ca.SX.sym("rate")
    m, l, g = 2.0, 0.7, 9.81
    position = ca.vertcat(l * ca.sin(theta), -l * ca.cos(theta))
    system = kane_system(theta, rate, [point_mass(m, position, theta, rate)],
                         m * g * position[1], ca.SX(0))
    f = ca.Function("f", [theta, rate], [system.mass_matrix, system.bias, system.kinetic])
    for th, om in ((0.3, 0.0), (1.1, -2.0), (-2.5, 4.0)):
        M, bias, T = (float(v) for v in f(th, om))
        assert M == pytest.approx(m * l ** 2, rel=1e-15)
        assert bias == pytest.approx(-m * g * l * math.sin(th), rel=1e-14)
        assert T == pytest.approx(0.5 * m * (l * om) ** 2, rel=1e-14)


def test_a_spinning_top_equals_the_energy_route():
    """A rigid body with Z-Y-X Euler angles and a full inertia tensor: Euler's equations through
    Kane's method give the energy route's equations (gyroscopic terms included)."""
    q, qd = ca.SX.sym("q", 3), ca.SX.sym("qd", 3)
    roll, pitch = q[0], q[1]
    omega = ca.vertcat(qd[0] - ca.sin(pitch) * qd[2],
                       ca.cos(roll) * qd[1] + ca.sin(roll) * ca.cos(pitch) * qd[2],
                       -ca.sin(roll) * qd[1] + ca.cos(roll) * ca.cos(pitch) * qd[2])
    inertia = ca.DM([[2.0, 0.1, -0.2], [0.1, 3.0, 0.05], [-0.2, 0.05, 1.5]])
    torque = ca.DM([0.3, -0.2, 0.1])
    kane = kane_system(q, qd, [rigid_rotation(inertia, omega, q, qd)], ca.SX(0), torque)
    energy = euler_lagrange(q, qd, 0.5 * ca.bilin(inertia, omega, omega), ca.SX(0), torque)
    f = ca.Function("f", [q, qd], [kane.accelerations(), energy.accelerations()])
    rng = np.random.default_rng(3)
    for _ in range(50):
        a, b = (np.array(v).ravel() for v in f(rng.uniform(-0.8, 0.8, 3), rng.normal(size=3)))
        assert np.allclose(a, b, rtol=1e-12, atol=1e-12)


def test_rotors_are_the_sum_of_single_rotors_and_a_rigid_body_its_parts():
    q, qd = ca.SX.sym("q", 2), ca.SX.sym("qd", 2)
    carrier = ca.vertcat(qd[0] * ca.cos(q[1]), qd[0] * ca.sin(q[1]), qd[1])
    v = ca.vertcat(ca.sin(q[0]) * qd[1], qd[0] + qd[1], ca.cos(q[1]) * qd[0])
    axes = [ca.DM([1.0, 0.0, 0.0]), ca.DM([0.0, 0.6, 0.8]), ca.DM([0.0, -0.8, 0.6])]
    together = rotors(0.3, axes, v, carrier, q, qd)
    singles = [rotor(0.3, a, ca.dot(a, v), carrier, q, qd) for a in axes]
    centre = ca.vertcat(ca.cos(q[0]), ca.sin(q[0]), 0.2 * q[1])
    inertia = ca.diag(ca.DM([1.0, 2.0, 3.0]))
    body = rigid_body(4.0, centre, inertia, carrier, q, qd)
    parts = [point_mass(4.0, centre, q, qd), rigid_rotation(inertia, carrier, q, qd)]
    f = ca.Function("f", [q, qd], [
        together.mass_matrix - sum(s.mass_matrix for s in singles),
        together.inertial - sum(s.inertial for s in singles),
        together.kinetic - sum(s.kinetic for s in singles),
        body.mass_matrix - parts[0].mass_matrix - parts[1].mass_matrix,
        body.inertial - parts[0].inertial - parts[1].inertial])
    rng = np.random.default_rng(5)
    for _ in range(20):
        for value in f(rng.normal(size=2), rng.normal(size=2)):
            assert np.max(np.abs(np.array(value))) < 1e-13
