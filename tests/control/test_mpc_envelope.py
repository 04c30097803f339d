"""The NMPC plans within a motor's torque–speed envelope (its voltage rows)."""

import dataclasses

import numpy as np
import pytest

from workbench.control.bryson import bryson_weights
from workbench.control.mpc import build_mpc
from workbench.control.mpc.config import MpcConfig
from workbench.control.mpc.controller import MpcController
from workbench.control.mpc.problem import drive_envelope
from workbench.models import planar_model
from workbench.params import Motor
from workbench.sim.closed_loop import SimOptions, simulate
from workbench.sim.drive import input_torque_bounds, with_motor
from workbench.sim.metrics import metrics
from workbench.sim.scenarios import VelocityPulse

# 400 W class motor, 30:1, on a 12 V supply: no-load drive rate V/(k_t n |c|) ≈ 2.1 rad/s.
MOTOR = Motor(torque_constant_Nm_A=0.07, resistance_ohm=0.2, current_limit_A=25,
              supply_voltage_V=12, gear_ratio=30)


@pytest.fixture(scope="module")
def driven():
    model = with_motor(planar_model(), MOTOR)
    Q, R = bryson_weights(model, None, integral=True)
    return model, Q, R


def test_the_voltage_rows_are_the_envelope_the_plant_saturates_on(driven):
    model, _, _ = driven
    env = drive_envelope(model)
    for rate in (-3.0, -1.0, 0.0, 1.0, 2.5):
        x = model.state(theta_dot=rate)
        omega = float(model.drive_rate_p(x, model.p))
        lo, hi = input_torque_bounds(model, x)
        flat = model.drive.torque_limit_Nm
        assert max(-env.bound_Nm[0] - env.speed_gain[0] * omega, -flat) == pytest.approx(lo[0])
        assert min(env.bound_Nm[0] - env.speed_gain[0] * omega, flat) == pytest.approx(hi[0])


def _excess(model, env, traj):
    n = len(traj.u_cmd) if not traj.fell else int(np.searchsorted(traj.t, traj.fall_time_s)) - 1
    omega = np.array(model.drive_rate_p.map(n)(traj.x[:n].T, model.p)).ravel()
    return float(np.max(np.abs(traj.u_cmd[:n, 0] + env.speed_gain[0] * omega) - env.bound_Nm[0]))


@pytest.mark.parametrize("backend", ["rti", "rti_sparse"])
def test_planning_within_the_envelope_keeps_it_upright_where_the_flat_plan_falls(driven, backend):
    # A 1.9 rad/s step near the 12 V motor's no-load rate: the flat plan asks for torque the
    # back-EMF leaves no voltage for, and falls; the envelope plan keeps its commands on the
    # voltage bound and stays upright (condensed rows in δu, or stage-wise rows in δx and δu).
    model, Q, R = driven
    aware = build_mpc(model, Q=Q, R=R, integral=True, config=MpcConfig(backend=backend))
    flat = MpcController(dataclasses.replace(aware.problem, envelope=None))
    scenario = VelocityPulse(rate_rad_s=1.9, hold_s=2.0, start_s=0.5, after_s=2.0)
    env = aware.problem.envelope
    runs = {name: simulate(model, c, scenario, SimOptions()) for name, c in
            (("aware", aware), ("flat", flat))}
    assert not runs["aware"].fell and runs["flat"].fell
    assert _excess(model, env, runs["aware"]) <= 1e-6
    assert _excess(model, env, runs["flat"]) > 50.0
    assert metrics(runs["aware"]).failed_steps == 0


def test_the_two_rti_back_ends_plan_the_same_steps_within_the_envelope(driven):
    # The same SQP step, condensed or stage-wise: the same commands, also on the voltage bound,
    # to the tolerance the two QP solvers (DAQP's active set, HPIPM's interior point) agree on
    # without a motor (test_mpc: 1e-3 N·m).
    model, Q, R = driven
    scenario = VelocityPulse(rate_rad_s=1.9, hold_s=1.0, start_s=0.2, after_s=0.5)
    runs = [simulate(model, build_mpc(model, Q=Q, R=R, integral=True,
                                      config=MpcConfig(backend=b)), scenario, SimOptions())
            for b in ("rti", "rti_sparse")]
    np.testing.assert_allclose(runs[0].u_cmd, runs[1].u_cmd, atol=1e-3)
    assert np.max(np.abs(runs[0].u_cmd - runs[1].u_cmd)) > 0  # two solvers, not one twice


def test_ipopt_keeps_the_voltage_row_exactly(driven):
    model, Q, R = driven
    mpc = build_mpc(model, Q=Q, R=R, integral=True,
                    config=MpcConfig(backend="ipopt", horizon_s=0.5))
    env = mpc.problem.envelope
    x = model.state(theta_dot=1.8)
    mpc.reset(x)
    t = np.array([0.0, 10.0])
    mpc.set_reference(t, np.array([[0.0, 2.1], [20.0, 2.1]]))
    u, info = mpc.step(0.0, x, np.array([0.0, 2.1]))
    omega = float(model.drive_rate_p(x, model.p))
    assert info.success
    assert abs(u[0] + env.speed_gain[0] * omega) <= env.bound_Nm[0] + 1e-5
