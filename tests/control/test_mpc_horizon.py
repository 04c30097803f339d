"""Issue 18: the NMPC gets better with foresight, not worse, and a cold start is sound.

The controller is the planar NMPC with the thesis's weights, 30 N m and 20 ms steps. Limits are
the largest initial tilt (at rest) from which a 5-s run stays upright, found by bisection to
0.1° (a run from beyond the limit falls within 2 s). Before the fix the first guess — the saturated LQR rolled out on the linear model, 3000° of
pitch over 2 s from 18° — made every QP of a long horizon nonsense: the MPC fell from 18° at 2 s
and recovered from at most 16.8°, against 22.5° at 1 s.
"""

import math

import numpy as np
import pytest

from workbench.control.mpc import MpcConfig, build_mpc
from workbench.control.mpc.condensed import hessian_condition
from workbench.control.recoverable import recovery_margin
from workbench.sim.closed_loop import simulate
from workbench.sim.metrics import metrics
from workbench.sim.scenarios import InitialTilt

TOLERANCE_DEG = 0.1


def upright(model, controller, tilt_deg: float, duration_s: float = 5.0) -> bool:
    return not simulate(model, controller, InitialTilt(pitch_deg=tilt_deg, duration_s=duration_s)).fell


def largest_recoverable(model, controller, lo=15.0, hi=30.0) -> float:
    assert upright(model, controller, lo) and not upright(model, controller, hi)
    while hi - lo > TOLERANCE_DEG:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if upright(model, controller, mid) else (lo, mid)
    return 0.5 * (lo + hi)


@pytest.fixture(scope="module")
def limits(model, weights):
    Q, R = weights
    out = {}
    for backend, horizons in (("rti", (0.5, 1.0, 1.5, 2.0, 3.0)), ("rti_sparse", (1.0, 2.0))):
        for horizon in horizons:
            mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend=backend, horizon_s=horizon))
            out[backend, horizon] = largest_recoverable(model, mpc)
    return out


@pytest.fixture(scope="module")
def physical(model):
    return recovery_margin(model, model.state(psi=math.radians(20.0))).scale * 20.0


@pytest.mark.slow
def test_the_recoverable_tilt_never_decreases_with_the_horizon(limits):
    horizons = (0.5, 1.0, 1.5, 2.0, 3.0)
    values = [limits["rti", h] for h in horizons]
    assert all(b >= a - TOLERANCE_DEG for a, b in zip(values, values[1:])), values
    assert values[-1] > values[1] + 2.0  # foresight pays: 3 s gains degrees over 1 s


@pytest.mark.slow
def test_no_controller_beats_the_physical_limit(limits, physical):
    assert max(limits.values()) < physical


@pytest.mark.slow
@pytest.mark.parametrize("horizon", [1.0, 2.0])
def test_the_back_ends_agree(model, weights, limits, horizon):
    assert abs(limits["rti", horizon] - limits["rti_sparse", horizon]) <= 0.5
    # IPOPT, the reference, brackets the RTI limit within 0.5°: it recovers just below and
    # falls just above (3-s runs: the fall from beyond the limit comes within 2 s).
    Q, R = weights
    ipopt = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="ipopt", horizon_s=horizon))
    assert upright(model, ipopt, limits["rti", horizon] - 0.5, duration_s=3.0)
    assert not upright(model, ipopt, limits["rti", horizon] + 0.5, duration_s=3.0)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["rti", "rti_sparse", "ipopt"])
def test_a_cold_start_from_18_degrees_with_a_2_s_horizon_never_fails(model, weights, backend):
    Q, R = weights
    mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend=backend, horizon_s=2.0))
    traj = simulate(model, mpc, InitialTilt(pitch_deg=18.0, duration_s=3.0))
    m = metrics(traj)
    assert not traj.fell and m.failed_steps == 0 and m.fallback_steps == 0
    assert all(info.success for info in traj.step_info)  # IPOPT converged at every step
    # The cold start iterated to convergence on the first sample; then one SQP step a sample.
    if backend != "ipopt":
        assert traj.step_info[0].iterations > 1
        assert all(info.iterations == 1 for info in traj.step_info[1:])


@pytest.mark.slow
def test_the_default_nmpc_comes_within_1_5_degrees_of_the_physical_limit(model, physical):
    from workbench.study.build import build_model, design_controller
    from workbench.study.schema import ModelSpec, NmpcSpec

    robot = build_model(ModelSpec())  # Table 3.2, 30 N m
    default = design_controller(NmpcSpec(kind="nmpc"), robot).controller
    assert physical - largest_recoverable(robot, default) <= 1.5


def test_the_first_guess_is_bounded(model, weights):
    """Whatever the tilt and horizon, the cold start begins at the reference trajectory."""
    Q, R = weights
    mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(horizon_s=3.0))
    x = model.state(psi=math.radians(25.0))
    XR = mpc._x_ref(mpc._preview(0.0, np.zeros(2)))
    guess = mpc._reference_guess(np.concatenate([x, [0.0]]), XR)
    assert np.max(np.abs(guess.X[model.index("psi"), 1:])) == 0.0
    np.testing.assert_array_equal(guess.U, 0.0)


def test_the_condensed_hessian_condition_grows_with_the_horizon(model, weights):
    """Γ holds the unstable model's growth over the horizon, so cond(H) grows with it; at the
    thesis robot (Table 3.2) 1 s stays below float's 1/ε ≈ 8.4e6 and 1.5 s does not (this
    session measured 1.3e6 and 1.5e8)."""
    Q, R = weights
    conditions = []
    for horizon in (0.5, 1.0, 1.5):
        config = MpcConfig(horizon_s=horizon, dt_s=0.02, backend="rti")
        controller = build_mpc(model, Q=Q, R=R, integral=True, config=config, compile_mode="none")
        conditions.append(hessian_condition(controller.problem))
    assert conditions[0] < conditions[1] < conditions[2]
    inverse_eps = 1.0 / np.finfo(np.float32).eps
    assert conditions[1] < inverse_eps < conditions[2]
