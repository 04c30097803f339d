"""The CasADi planar model against an independent closed-form derivation written here.

Hand derivation (absolute coordinates θ, ψ; k = R_s/r_w, a = R_s + r_w, m_t = M_s + M_b + m_w,
ML = M_b L + m_w a, δ = ψ − γ):

    M11 = m_t R_s² + J_s + J_w k²
    M12 = ML R_s cos δ − J_w k (1 + k)
    M22 = M_b L² + m_w a² + J_ψ + J_w (1 + k)²
    M11 θ̈ + M12 ψ̈ − ML R_s sin δ ψ̇² − m_t g R_s sin γ = u − c (θ̇ − ψ̇) + F
    M12 θ̈ + M22 ψ̈ − ML g sin ψ                   = −u + c (θ̇ − ψ̇)

with rolling resistance F = −sgn(θ̇) m_t g cos γ R_s (f_v0 + f_v2 θ̇²) while rolling.
"""

import dataclasses

import numpy as np
import pytest

from workbench import BallbotParams, planar_model


def reference_accelerations(p: BallbotParams, gamma, theta_dot, psi, psi_dot, u, friction=True):
    k = p.ball_radius / p.wheel_radius
    a = p.ball_radius + p.wheel_radius
    m_t = p.ball_mass + p.body_mass + p.wheel_mass
    ml = p.body_mass * p.com_height + p.wheel_mass * a
    delta = psi - gamma
    rs, g = p.ball_radius, p.gravity
    m11 = m_t * rs**2 + p.ball_inertia + p.wheel_inertia * k**2
    m12 = ml * rs * np.cos(delta) - p.wheel_inertia * k * (1 + k)
    m22 = (
        p.body_mass * p.com_height**2
        + p.wheel_mass * a**2
        + p.body_pitch_inertia
        + p.wheel_inertia * (1 + k) ** 2
    )
    damping = p.ball_body_damping * (theta_dot - psi_dot)
    fric = 0.0
    if friction:
        fric = -np.sign(theta_dot) * m_t * g * np.cos(gamma) * rs * (
            p.rolling_resistance_f0 + p.rolling_resistance_f2 * theta_dot**2
        )
    rhs1 = u - damping + fric + ml * rs * np.sin(delta) * psi_dot**2 + m_t * g * rs * np.sin(gamma)
    rhs2 = -u + damping + ml * g * np.sin(psi)
    return np.linalg.solve(np.array([[m11, m12], [m12, m22]]), [rhs1, rhs2])


def random_params(rng) -> BallbotParams:
    return BallbotParams(
        body_mass=rng.uniform(20, 100),
        ball_mass=rng.uniform(1, 5),
        ball_radius=rng.uniform(0.08, 0.3),
        ball_inertia=rng.uniform(0.005, 0.05),
        body_pitch_inertia=rng.uniform(2, 20),
        com_height=rng.uniform(0.2, 1.5),
        wheel_radius=rng.uniform(0.03, 0.1),
        wheel_mass=rng.uniform(0, 3),
        wheel_inertia=rng.uniform(0, 0.01),
        ball_body_damping=rng.uniform(0, 2),
        rolling_resistance_f0=rng.uniform(0, 0.03),
        rolling_resistance_f2=rng.uniform(0, 1e-3),
        static_friction_torque=rng.uniform(0, 5),
    )


@pytest.mark.parametrize("coordinates", ["absolute", "relative"])
@pytest.mark.parametrize("friction", ["stick_slip", "smooth", "none"])
def test_dynamics_match_hand_derivation(coordinates, friction):
    rng = np.random.default_rng(20261213)
    model = planar_model(friction=friction, coordinates=coordinates)
    checked = 0
    for _ in range(120):
        p = random_params(rng)
        if friction == "none":
            p = dataclasses.replace(
                p, rolling_resistance_f0=0, rolling_resistance_f2=0, static_friction_torque=0
            )
        gamma = rng.uniform(-0.3, 0.3)
        m = model.with_values(p, slope=gamma)
        psi, psi_dot, u = rng.uniform(-1.2, 1.2), rng.uniform(-4, 4), rng.uniform(-40, 40)
        # Rolling well outside the stick band, so stick-slip is on its dynamic branch.
        theta_dot = rng.choice([-1, 1]) * rng.uniform(0.05, 20)
        theta = rng.uniform(-10, 10)
        if friction == "smooth":
            # Far above ω_s the smooth form equals the dynamic one to < 1e-15 relative.
            theta_dot = np.sign(theta_dot) * max(abs(theta_dot), 3.0)
        expected_theta_dd, expected_psi_dd = reference_accelerations(
            p, gamma, theta_dot, psi, psi_dot, u, friction=friction != "none"
        )
        if coordinates == "absolute":
            x = [theta, psi, theta_dot, psi_dot]
            expected = [theta_dot, psi_dot, expected_theta_dd, expected_psi_dd]
        else:
            x = [theta - psi, psi, theta_dot - psi_dot, psi_dot]
            expected = [theta_dot - psi_dot, psi_dot, expected_theta_dd - expected_psi_dd,
                        expected_psi_dd]
        got = np.array(m.f(x, u)).ravel()
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10 * np.max(np.abs(expected)))
        checked += 1
    assert checked >= 100


def test_parametric_function_equals_bound_function():
    model = planar_model(friction="stick_slip")
    other = BallbotParams(body_mass=70, wheel_mass=1.0, wheel_inertia=0.002)
    moved = model.with_values(other, slope=0.05)
    x, u = [0.1, 0.2, 1.0, -0.5], 3.0
    assert moved.f_p is model.f_p  # same compiled function, new values only
    np.testing.assert_array_equal(
        np.array(moved.f(x, u)), np.array(model.f_p(x, u, moved.p))
    )


def test_reduces_to_thesis_equations_when_extras_are_zero():
    """Thesis eq. (4.1)-(4.2): wheel, damping and friction at zero give exactly the thesis model,
    whatever the wheel radius."""
    rng = np.random.default_rng(7)
    for wheel_radius in (0.03, 0.06, 0.2):
        p = BallbotParams(wheel_radius=wheel_radius)
        model = planar_model(p)
        assert model.friction.mode == "none"
        for _ in range(20):
            theta_dot, psi, psi_dot, u = rng.uniform(-5, 5), rng.uniform(-1, 1), rng.uniform(-3, 3), rng.uniform(-30, 30)
            mb, ms, rs, js, jp, L, g = 50, 2.5, 0.16, 0.016, 12.48, 0.6, 9.81
            E = np.array([[(mb + ms) * rs**2 + js, mb * L * rs * np.cos(psi)],
                          [mb * L * rs * np.cos(psi), mb * L**2 + jp]])
            rhs = np.array([u + mb * L * rs * psi_dot**2 * np.sin(psi), -u + mb * g * L * np.sin(psi)])
            got = np.array(model.f([0, psi, theta_dot, psi_dot], u)).ravel()[2:]
            np.testing.assert_allclose(got, np.linalg.solve(E, rhs), rtol=1e-12, atol=1e-12)


def test_mass_matrix_is_symmetric_on_a_slope():
    # The thesis's printed slope mass matrix (4.3.1) is not symmetric; a mass matrix must be.
    model = planar_model(BallbotParams(wheel_mass=2, wheel_inertia=0.01), slope=0.2)
    for psi in np.linspace(-1, 1, 7):
        M = model.mass_matrix([0, psi, 0, 0])
        np.testing.assert_allclose(M, M.T, atol=0)
        assert np.all(np.linalg.eigvalsh(M) > 0)


def test_with_values_rejects_friction_on_frictionless_structure():
    model = planar_model()
    with pytest.raises(ValueError, match="friction"):
        model.with_values(dataclasses.replace(model.params, rolling_resistance_f0=0.01))


def test_bad_model_options():
    with pytest.raises(ValueError, match="coordinates"):
        planar_model(coordinates="polar")
    with pytest.raises(ValueError, match="friction.mode"):
        planar_model(friction="coulomb")
    with pytest.raises(ValueError, match="slope"):
        planar_model(slope=float("nan"))
