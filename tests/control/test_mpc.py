"""Nonlinear MPC: LQR equivalence, hard torque limit, recovery beyond LQR, failures as data."""

import math

import numpy as np
import pytest

from workbench import planar_model
from workbench.control.bryson import BrysonMaxima, bryson_weights
from workbench.control.feedback import LqrController
from workbench.control.lqr import design_lqr
from workbench.control.mpc import MpcConfig, SolveResult, build_mpc
from workbench.sim.closed_loop import simulate
from workbench.sim.metrics import metrics
from workbench.sim.scenarios import InitialTilt, VelocityPulse
from tests.conftest import as_the_studies_build_it

SOFT = BrysonMaxima(theta_rad=10, pitch_deg=30, theta_dot_rad_s=50, pitch_rate_deg_s=60,
                    theta_int_rad_times_s=30)


@pytest.fixture(scope="module")
def weights(model):
    return bryson_weights(model, SOFT, integral=True)


@pytest.mark.parametrize("backend", ["rti", "rti_sparse", "ipopt"])
def test_unconstrained_first_move_equals_discrete_lqr(model, weights, backend):
    Q, R = weights
    mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend=backend))
    x = model.state(psi=math.radians(0.1))
    u, info = mpc.step(0.0, x, np.zeros(2))
    assert info.success and not info.fallback
    lqr = design_lqr(model, Q=Q, R=R, integral=True, discrete_hz=1 / 0.02)
    expected = lqr.trim.u - lqr.K @ np.concatenate([x, [0.0]])
    assert u[0] == pytest.approx(expected[0], rel=1e-4)


def test_torque_never_exceeds_the_limit(model, weights):
    """The plan itself respects the bound (the final clip is only a safety net): every accepted
    QP answer is checked for feasibility, and the plan the controller keeps is inside it."""
    Q, R = weights
    mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(torque_limit_Nm=20.0))
    for scenario, reaches in ((InitialTilt(pitch_deg=12, duration_s=4), True),
                              (VelocityPulse(rate_rad_s=5, hold_s=3, after_s=2), False)):
        traj = simulate(model, mpc, scenario)
        assert np.max(np.abs(traj.u_cmd)) <= 20.0 + 1e-9
        if reaches:
            assert np.max(np.abs(traj.u_cmd)) > 19.9  # the limit is really reached
        assert metrics(traj).failed_steps == 0
        assert np.max(np.abs(mpc.plan.U)) <= 20.0 + 1e-6


def test_torque_rate_limit_is_respected(model, weights):
    Q, R = weights
    rate = 200.0  # N m/s: at 20 ms steps, at most 4 N m change per step
    mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(torque_rate_limit_Nm_s=rate))
    traj = simulate(model, mpc, InitialTilt(pitch_deg=8, duration_s=3))
    assert metrics(traj).failed_steps == 0 and not traj.fell
    du = np.diff(np.concatenate([[0.0], traj.u[:, 0]]))
    assert np.max(np.abs(du)) <= rate * 0.02 + 1e-6
    free = simulate(model, build_mpc(model, Q=Q, R=R), InitialTilt(pitch_deg=8, duration_s=3))
    assert np.max(np.abs(np.diff(free.u[:, 0]))) > rate * 0.02  # the bound is active


def test_more_sqp_iterations_do_not_change_the_converged_answer(model, weights):
    Q, R = weights
    scenario = InitialTilt(pitch_deg=10, duration_s=1)
    one = simulate(model, build_mpc(model, Q=Q, R=R), scenario)
    three = simulate(model, build_mpc(model, Q=Q, R=R, config=MpcConfig(sqp_iterations=3)), scenario)
    # The cold start iterates to convergence (a multiple of the per-sample count), then 3 a sample.
    assert three.step_info[0].iterations % 3 == 0 and three.step_info[0].iterations > 3
    assert all(i.iterations == 3 for i in three.step_info[1:])
    assert one.step_info[0].iterations > 1 and all(i.iterations == 1 for i in one.step_info[1:])
    np.testing.assert_allclose(one.u, three.u, atol=0.05)


def test_prediction_model_knows_the_slope():
    """On a 5° slope the MPC (designed and predicting on the slope) holds the leaning trim:
    u = −(M_s + M_b) g R_s sin γ (hand derivation, as for the planar trim)."""
    # The same model as planar_model(slope=5°) (checked), on the shared compiled structure.
    sloped = as_the_studies_build_it(planar_model(slope=math.radians(5)), slope_deg=5)
    Q, R = bryson_weights(sloped, SOFT, integral=True)
    traj = simulate(sloped, build_mpc(sloped, Q=Q, R=R), InitialTilt(pitch_deg=2, duration_s=15))
    assert not traj.fell
    # The soft design's integral settles over tens of seconds; 0.2 % is its residue at 15 s.
    assert traj.u[-1, 0] == pytest.approx(-52.5 * 9.81 * 0.16 * math.sin(math.radians(5)), rel=2e-3)


def test_mpc_recovers_where_saturated_lqr_falls(model):
    """Documented case (thesis 5.4 weights, 30 N m): from an 18° tilt the saturated LQR falls,
    the MPC, planning with the limit, recovers. (Largest recoverable tilts: `lqr_vs_mpc` study.)"""
    Q, R = bryson_weights(model, BrysonMaxima(), integral=True)
    scenario = InitialTilt(pitch_deg=18, duration_s=6)
    lqr = simulate(model, LqrController(model, design_lqr(model, Q=Q, R=R, integral=True)), scenario)
    mpc = simulate(model, build_mpc(model, Q=Q, R=R), scenario)
    assert lqr.fell
    assert not mpc.fell and abs(mpc.state("psi")[-1]) < math.radians(0.5)


def test_rti_closed_loop_cost_matches_ipopt(model, weights):
    Q, R = weights
    scenario = InitialTilt(pitch_deg=10, duration_s=2)

    def cost(traj, design):
        x = traj.x[:-1]
        theta = traj.state("theta")[:-1]
        z = np.concatenate([[0.0], np.cumsum(theta[:-1]) * traj.dt_control_s])
        xa = np.column_stack([x, z])
        return float(np.sum(np.einsum("ki,ij,kj->k", xa, design.Q, xa) + design.R[0, 0] * traj.u[:, 0] ** 2))

    rti = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti"))
    ipopt = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="ipopt"))
    c_rti = cost(simulate(model, rti, scenario), rti.design)
    c_ipopt = cost(simulate(model, ipopt, scenario), ipopt.design)
    assert c_rti == pytest.approx(c_ipopt, rel=0.01)


def test_infeasible_problem_is_reported_and_falls_back(model, weights):
    """A hard 5° tilt bound from an 8° start is infeasible at first: the steps are reported as
    failed, the LQR fallback is applied and clipped, and the run goes on."""
    Q, R = weights
    for backend in ("rti", "rti_sparse", "ipopt"):
        mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend=backend, tilt_constraint="hard",
                                                         tilt_limit_deg=5.0, horizon_s=1.0))
        traj = simulate(model, mpc, InitialTilt(pitch_deg=8, duration_s=2))
        m = metrics(traj)
        assert m.failed_steps > 0 and m.fallback_steps == m.failed_steps
        assert {i.fallback for i in traj.step_info if not i.success} == {"lqr"}
        assert np.max(np.abs(traj.u)) <= 30 + 1e-9 and not traj.fell


def test_sparse_and_condensed_qps_give_the_same_closed_loop(model, weights):
    """Two formulations of one QP (states eliminated vs kept, DAQP vs HPIPM) agree in closed
    loop from an 18° tilt, where the torque bound is active for the first steps."""
    Q, R = weights
    scenario = InitialTilt(pitch_deg=18, duration_s=2)
    dense = simulate(model, build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti")), scenario)
    sparse = simulate(model, build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti_sparse")),
                      scenario)
    assert np.max(np.abs(dense.u)) == pytest.approx(30.0)
    assert metrics(dense).failed_steps == 0 and metrics(sparse).failed_steps == 0
    # Both QPs are KKT-checked to 1e-6 relative; the torques agree far inside 1e-3 N m.
    assert np.max(np.abs(dense.u - sparse.u)) < 1e-3


def test_long_horizon_condensing_breaks_down_where_the_sparse_qp_does_not(model, weights):
    """Condensing an open-loop unstable model (pole 4.66 rad/s) over 4 s builds a QP whose
    matrices span ~e^(4.66·4) ≈ 1e8; DAQP's answers then fail the KKT check and every step
    falls back. The sparse QP keeps the dynamics as equality rows and solves all steps."""
    Q, R = weights
    scenario = InitialTilt(pitch_deg=10, duration_s=1)
    cfg = {"horizon_s": 4.0, "dt_s": 0.02}
    sparse = simulate(model, build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti_sparse", **cfg)),
                      scenario)
    dense = simulate(model, build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti", **cfg)),
                     scenario)
    assert metrics(sparse).failed_steps == 0 and not sparse.fell
    assert metrics(dense).failed_steps > 0


def test_shifted_plan_fallback_after_a_failed_solve(model, weights, monkeypatch):
    Q, R = weights
    # The Python sequence of phases, whose solve a test can replace (the compiled step's
    # fallbacks are checked against it in test_mpc_compiled_step.py).
    mpc = build_mpc(model, Q=Q, R=R, whole_step=False)
    original_solve, original_step = mpc._backend.solve, mpc.step
    sample = {"k": -1}

    def counting_step(*args):
        sample["k"] += 1
        return original_step(*args)

    def flaky(*args):
        if 19 <= sample["k"] < 22:
            return SolveResult(False, "injected failure", 0)
        return original_solve(*args)

    monkeypatch.setattr(mpc, "step", counting_step)
    monkeypatch.setattr(mpc._backend, "solve", flaky)
    traj = simulate(model, mpc, InitialTilt(pitch_deg=5, duration_s=2))
    fallbacks = [i.fallback for i in traj.step_info]
    assert fallbacks[19:22] == ["shifted_plan"] * 3
    assert metrics(traj).fallback_steps == 3 and not traj.fell


def test_preview_anticipates_a_velocity_step(model, weights):
    Q, R = weights
    scenario = VelocityPulse(rate_rad_s=2, start_s=1.0, hold_s=2, after_s=1)
    mpc = simulate(model, build_mpc(model, Q=Q, R=R), scenario)
    lqr = simulate(model, LqrController(model, design_lqr(model, Q=Q, R=R, integral=True)), scenario)
    before = mpc.t[:-1] < 0.98
    assert np.max(np.abs(mpc.u[before])) > 0.1  # the MPC leans into the coming step
    assert np.max(np.abs(lqr.u[lqr.t[:-1] < 0.98])) < 1e-12  # the LQR cannot know it


def test_config_validation():
    with pytest.raises(ValueError, match="mpc.backend"):
        MpcConfig(backend="acados")
    with pytest.raises(ValueError, match="mpc.torque_rate_limit_Nm_s.*rti_sparse"):
        MpcConfig(backend="rti_sparse", torque_rate_limit_Nm_s=100.0)
    with pytest.raises(ValueError, match="mpc.dt_s"):
        MpcConfig(dt_s=0)
    with pytest.raises(ValueError, match="two steps"):
        MpcConfig(horizon_s=0.02, dt_s=0.02)


@pytest.mark.parametrize("backend", ["rti", "rti_sparse"])
def test_tabulated_horizons_change_no_number_of_the_run(model, weights, backend, monkeypatch):
    """The previews and state references tabulated when the reference arrives are exactly the
    ones each step formed before: the same run without the table is equal bit for bit (a
    velocity step inside the run, and a horizon reaching past its end)."""
    from workbench.control.mpc import controller as mpc_module

    Q, R = weights
    mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend=backend, horizon_s=1.0))
    scenario = VelocityPulse(rate_rad_s=3, hold_s=1.0, after_s=0.5)
    tabulated = simulate(model, mpc, scenario)
    assert mpc._horizons is not None and len(mpc._horizons.index) == tabulated.t.size
    monkeypatch.setattr(mpc_module._Horizons, "LIMIT", 0)
    formed = simulate(model, mpc, scenario)
    assert mpc._horizons is None
    assert np.array_equal(tabulated.x, formed.x) and np.array_equal(tabulated.u, formed.u)
    # A reference still moving at its end: past it, positions integrate the last rate.
    t = np.arange(60) * mpc.dt_s
    rate = np.where(t > 0.3, 2.0, 0.0)
    monkeypatch.undo()
    mpc.set_reference(t, np.column_stack([np.cumsum(rate) * mpc.dt_s, rate]))
    table = mpc._horizons
    for k, time_s in enumerate(t):
        REF = mpc._preview(float(time_s), np.zeros(2))  # as a step forms it
        assert np.array_equal(table.REF[k], REF) and np.array_equal(table.XR[k], mpc._x_ref(REF))
    assert table.REF[-1][0, -1] > table.REF[-1][0, 0] + 1.0  # 1 s past the end at 2 rad/s
