"""Rolling resistance and stick–slip (thesis 4.2), checked against hand derivations."""

import math

import casadi as ca
import numpy as np
import pytest

from workbench import BallbotParams, FrictionModel, planar_model
from workbench.models.friction import (
    dynamic_friction_torque,
    smooth_friction_error_bound,
    smooth_friction_torque,
)
from workbench.sim import open_loop

DT = 1e-3  # the closed-loop simulator's default RK4 step


def breakaway_input(p: BallbotParams) -> float:
    """Input torque at which a resting upright robot's ball breaks away.

    With θ̈ = 0 and ψ = ψ̇ = 0: row ψ gives ψ̈ = −u/M22, row θ then needs the floor to supply
    F = M12 ψ̈ − u = −u (1 + M12/M22); it sticks while |F| ≤ C_S.
    """
    m12 = p.body_mass * p.com_height * p.ball_radius
    m22 = p.body_mass * p.com_height**2 + p.body_pitch_inertia
    return p.static_friction_torque / (1 + m12 / m22)


PARAMS = BallbotParams(static_friction_torque=5.0, rolling_resistance_f0=0.01)


def test_resting_ball_sticks_below_and_slips_above_breakaway():
    model = planar_model(PARAMS)
    assert model.friction.mode == "stick_slip"
    u_crit = breakaway_input(PARAMS)
    x0 = model.state()
    below = np.array(model.f(x0, 0.95 * u_crit)).ravel()
    above = np.array(model.f(x0, 1.05 * u_crit)).ravel()
    assert below[model.index("theta_dot")] == pytest.approx(0.0, abs=1e-12)
    assert above[model.index("theta_dot")] > 1e-3
    assert model.friction_torque(x0, [1.05 * u_crit]) == pytest.approx(-5.0)


def test_simulated_ball_stays_or_breaks_away():
    model = planar_model(PARAMS)
    u_crit = breakaway_input(PARAMS)
    steps = 200  # 0.2 s: the body tilts by well under a degree, so u_crit barely changes
    stay = open_loop(model, model.state(), np.full((steps, 1), 0.9 * u_crit), DT)
    go = open_loop(model, model.state(), np.full((steps, 1), 1.1 * u_crit), DT)
    assert np.max(np.abs(stay[:, model.index("theta")])) < 1e-9
    assert np.max(np.abs(stay[:, model.index("theta_dot")])) < 1e-9
    assert go[-1, model.index("theta_dot")] > model.friction.stick_velocity_rad_s


def _rolling_only(f0, f2, static=0.0):
    # A body so heavy in pitch and so low that it barely moves: the ball alone decelerates.
    return BallbotParams(
        com_height=1e-3, body_pitch_inertia=1e7, rolling_resistance_f0=f0,
        rolling_resistance_f2=f2, static_friction_torque=static,
    )


@pytest.mark.parametrize("f0, f2", [(0.024, 0.0), (0.01, 2e-3)])
def test_rolling_ball_stops_at_analytic_time_without_chatter(f0, f2):
    p = _rolling_only(f0, f2)
    model = planar_model(p)
    omega0 = 3.0
    x = open_loop(model, model.state(theta_dot=omega0), np.zeros((4000, 1)), DT)
    omega = x[:, model.index("theta_dot")]
    # dω/dt = −(c0 + c2 ω²)/J with c = F_N R_s f, J = M11 − M12²/M22 (hand derivation).
    fn_rs = p.total_mass * p.gravity * p.ball_radius
    c0, c2 = fn_rs * f0, fn_rs * f2
    m11 = p.total_mass * p.ball_radius**2 + p.ball_inertia
    m12 = p.body_mass * p.com_height * p.ball_radius
    m22 = p.body_mass * p.com_height**2 + p.body_pitch_inertia
    J = m11 - m12**2 / m22
    eps = model.friction.stick_velocity_rad_s
    if c2 == 0:
        t_band = J * (omega0 - eps) / c0
    else:
        r = math.sqrt(c2 / c0)
        t_band = J / math.sqrt(c0 * c2) * (math.atan(omega0 * r) - math.atan(eps * r))
    first_in_band = np.argmax(np.abs(omega) < eps) * DT
    assert first_in_band == pytest.approx(t_band, abs=2 * DT)
    # After stopping it stays stopped: no sign flips, no creeping (this is what "no chatter" means).
    settled = omega[int((t_band + 0.2) / DT):]
    assert np.max(np.abs(settled)) < 1e-8
    assert np.all(omega[: int(t_band / DT)] > 0)


@pytest.mark.parametrize("omega", [-12.0, -2.0, 0.5, 4.0, 25.0])
def test_friction_torque_at_constant_rolling_speed(omega):
    p = BallbotParams(rolling_resistance_f0=0.02, rolling_resistance_f2=5e-4, static_friction_torque=3)
    normal = p.total_mass * p.gravity
    expected = -math.copysign(1, omega) * normal * p.ball_radius * (0.02 + 5e-4 * omega**2)
    for friction in ("stick_slip", "smooth"):
        model = planar_model(p, friction=friction)
        got = model.friction_torque(model.state(theta_dot=omega), [0.0])
        tol = 1e-12 if friction == "stick_slip" else 2e-6 * abs(expected)
        assert got == pytest.approx(expected, abs=tol)


def test_steady_rolling_trim_torque():
    """On a flat floor at constant ω: u = F_N R_s f_v(ω) + c ω, and the body leans so that gravity
    balances the floor's resistance only (damping is internal): M_b g L sin ψ = u − c ω."""
    p = BallbotParams(rolling_resistance_f0=0.024, rolling_resistance_f2=1e-4, ball_body_damping=0.5)
    model = planar_model(p)
    omega = 5.0
    trim = model.trim(rolling_speed=omega)
    assert trim.success
    resistance = p.total_mass * p.gravity * p.ball_radius * (0.024 + 1e-4 * omega**2)
    assert trim.friction_torque_Nm == pytest.approx(-resistance, rel=1e-12)
    assert trim.u[0] == pytest.approx(resistance + 0.5 * omega, rel=1e-12)
    assert math.sin(trim.x[1]) == pytest.approx(
        resistance / (p.body_mass * p.gravity * p.com_height), rel=1e-10
    )


def test_smooth_friction_error_bound_holds():
    omega = ca.DM(np.linspace(-2, 2, 4001))
    magnitude = 3.0 + 0.5 * omega**2
    vs = 0.05
    error = np.abs(np.array(smooth_friction_torque(omega, magnitude, vs) - dynamic_friction_torque(omega, magnitude)))
    bound = np.array(smooth_friction_error_bound(omega, magnitude, vs))
    assert np.all(error <= bound + 1e-15)
    # The bound is not vacuous: near ω = 0 the smooth form really is far from the dynamic one.
    assert np.max(error) > 1.0
    # Beyond 3.8 ω_s it is below 0.1 % of the resistance, as documented.
    far = np.abs(np.array(omega)) > 3.8 * vs
    assert np.all(error[far] <= 1e-3 * np.array(magnitude)[far])


def test_stick_slip_with_zero_coefficients_is_frictionless():
    rng = np.random.default_rng(3)
    with_logic = planar_model(friction="stick_slip")
    without = planar_model(friction="none")
    for _ in range(50):
        x = rng.uniform(-1, 1, 4) * [1, 1, 0.02, 1]  # some inside the stick band
        u = rng.uniform(-30, 30)
        np.testing.assert_allclose(np.array(with_logic.f(x, u)), np.array(without.f(x, u)), atol=1e-12)


def test_static_friction_below_rolling_resistance_uses_rolling_value():
    p = BallbotParams(rolling_resistance_f0=0.02)  # no explicit breakaway torque
    model = planar_model(p)
    limit = p.total_mass * p.gravity * p.ball_radius * 0.02
    u_hold = 0.9 * limit / 1.1575  # 1 + M12/M22 at Table 3.2 values is 1.1575
    assert np.array(model.f(model.state(), u_hold)).ravel()[2] == pytest.approx(0, abs=1e-12)


def test_friction_model_validation():
    with pytest.raises(ValueError, match="stick_velocity_rad_s"):
        FrictionModel("stick_slip", stick_velocity_rad_s=0)
