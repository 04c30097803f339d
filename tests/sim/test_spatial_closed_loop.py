"""3-D closed loop: LQR (and one MPC run) on diagonal moves, turns and pushes."""

import math

import numpy as np
import pytest

from workbench.control.bryson import bryson_weights
from workbench.control.feedback import LqrController
from workbench.control.lqr import riccati_residual
from workbench.control.mpc import MpcConfig, build_mpc
from workbench.sim.closed_loop import SimOptions, simulate
from workbench.sim.metrics import metrics
from workbench.sim.scenarios import Push, TurnAtSpeed, VelocityPulse
from tests.conftest import SPATIAL_SOFT as SOFT

@pytest.fixture(scope="module")
def model(spatial):
    return spatial[0]


@pytest.fixture(scope="module")
def lqr(spatial):
    model, design = spatial
    assert riccati_residual(design) < 1e-9 and design.stable
    assert design.state_names[-3:] == ("theta_x_int", "theta_y_int", "psi_z_int")
    return LqrController(model, design)


def test_diagonal_pulse_moves_along_the_diagonal(model, lqr):
    traj = simulate(model, lqr, VelocityPulse(rate_rad_s=3, direction_deg=45, hold_s=6, after_s=4),
                    SimOptions())
    m = metrics(traj)
    assert not traj.fell and m.failed_steps == 0
    k = np.searchsorted(traj.t, 6.5)
    # Ball centre velocity (R_s θ̇y, −R_s θ̇x) points along 45°: θ̇y = −θ̇x = 3 cos 45°.
    assert traj.state("theta_y_dot")[k] == pytest.approx(3 * math.cos(math.pi / 4), rel=0.05)
    assert traj.state("theta_x_dot")[k] == pytest.approx(-3 * math.sin(math.pi / 4), rel=0.05)
    assert np.max(np.abs(traj.u)) <= 30 + 1e-9


def test_turn_at_speed_stays_upright_and_follows_the_heading(model, lqr):
    scenario = TurnAtSpeed(rate_rad_s=3, yaw_rate_deg_s=45)
    traj = simulate(model, lqr, scenario)
    assert not traj.fell
    assert math.degrees(traj.state("psi_z")[-1]) == pytest.approx(180.0, abs=1.0)
    # Half a turn later the ball runs along −x, at the commanded speed.
    vx, vy = traj.state("theta_y_dot")[-1], -traj.state("theta_x_dot")[-1]
    assert abs(math.degrees(math.atan2(vy, vx))) == pytest.approx(180.0, abs=5.0)
    assert math.hypot(vx, vy) == pytest.approx(3.0, rel=0.1)
    assert metrics(traj).max_pitch_deg < 10


def _angle_diff(a, b):
    return (a - b + 180) % 360 - 180


def test_push_from_any_direction_is_resisted_along_that_direction(model, lqr):
    """During a push along heading h the controller leans the body against it (toward h + 180°:
    pitch ψy ~ cos, roll −ψx ~ sin) while the ball gives way along h — the same in every
    direction, as the symmetric robot must."""
    for direction in (0.0, 90.0, 210.0):
        traj = simulate(model, lqr, Push(direction_deg=direction))
        assert not traj.fell
        k = np.searchsorted(traj.t, 1.3)  # during the push
        lean = math.degrees(math.atan2(-traj.state("psi_x")[k], traj.state("psi_y")[k]))
        ball = math.degrees(math.atan2(-traj.state("theta_x_dot")[k], traj.state("theta_y_dot")[k]))
        assert _angle_diff(lean, direction + 180) == pytest.approx(0.0, abs=5.0)
        assert _angle_diff(ball, direction) == pytest.approx(0.0, abs=5.0)


@pytest.mark.slow
def test_mpc_turn_at_speed_with_per_wheel_limits(model):
    """The NMPC on the 3-D model (10 states + 3 integrals, 3 wheel torques, N = 40) keeps every
    wheel within its limit through a turn at speed. (Its build compiles for ~30 s.)"""
    Q, R = bryson_weights(model, SOFT, integral=True)
    mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(horizon_s=0.8, dt_s=0.02, torque_limit_Nm=10))
    traj = simulate(model, mpc, TurnAtSpeed(rate_rad_s=3, yaw_rate_deg_s=45))
    m = metrics(traj)
    assert not traj.fell and m.failed_steps == 0
    assert np.max(np.abs(traj.u_cmd)) <= 10 + 1e-9
    assert math.degrees(traj.state("psi_z")[-1]) == pytest.approx(180.0, abs=1.0)


def test_three_motor_drives_on_the_3d_robot(model, lqr):
    # Each wheel torque goes through its own motor (c = 1: the inputs are wheel torques); a
    # diagonal pulse loads all three. With a small current limit the motors cap it, and the run
    # with a generous motor matches the flat-limit run where nothing saturates.
    from workbench.params import Motor
    from workbench.sim.drive import with_motor
    from workbench.sim.metrics import drive_metrics

    scenario = VelocityPulse(rate_rad_s=1, direction_deg=30, start_s=0.2, hold_s=1, after_s=0.5)
    big = with_motor(model, Motor(torque_constant_Nm_A=0.1, resistance_ohm=0.05,
                                  current_limit_A=1000, supply_voltage_V=1000, gear_ratio=10))
    flat = simulate(model, lqr, scenario, SimOptions())
    geared = simulate(big, LqrController(big, lqr.design), scenario, SimOptions())
    assert np.max(np.abs(geared.x - flat.x)) < 1e-9  # no reflected inertia, nothing binds
    small = with_motor(model, Motor(torque_constant_Nm_A=0.05, resistance_ohm=0.3,
                                    current_limit_A=4, supply_voltage_V=24, gear_ratio=20))
    run = simulate(small, LqrController(small, lqr.design), scenario, SimOptions())
    d = drive_metrics(run)
    assert run.drive_log.current_peak_A.shape[1] == 3
    assert d.peak_motor_current_A == pytest.approx(4.0, rel=1e-9) and d.supply_energy_J > 0
