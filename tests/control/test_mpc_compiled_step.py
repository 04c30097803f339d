"""The ``rti`` step as one compiled call equals the Python sequence of its phases, bit for bit.

Both run the same CasADi graphs compiled to C and the same DAQP release (the in-process
reference calls CasADi's ``daqp`` plugin, built on DAQP 0.5.1; the compiled step calls the
vendored 0.5.1 sources, posed as the plugin poses the QP, from an empty working set as its fresh
workspace per solve starts). No floating-point operation differs, so no tolerance is needed:
torques, states, fallbacks and iteration counts are equal, also where the QP fails and the
controller falls back, and over the 3-s horizon whose condensed QP is near breaking down.
"""

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

from workbench.control.mpc import MpcConfig, build_mpc
from workbench.control.mpc.controller import MpcController
from workbench.control.mpc.rti_c import _FAST_MTIMES, _SLOW_MTIMES, _generated
from workbench.numerics.jit import have_compiler
from workbench.sim.scenarios import InitialTilt, VelocityPulse
from tests.control.whole_step_pairs import (same_runs, same_runs_with_motor_envelope,
                                            same_steps_at_random_states, whole_and_phases)

pytestmark = pytest.mark.skipif(not have_compiler(), reason="the compiled step needs a C compiler")


def _pair(model, weights, **config):
    return whole_and_phases(model, weights, "rti", **config)


def test_random_states_references_and_cold_starts_give_the_same_bits(model, weights):
    """300 steps at random states and references, each on the plan the step before left, a
    reset (and so a cold start, iterated to convergence) every 25th."""
    whole, phases = _pair(model, weights, horizon_s=0.5)
    ia, planned = same_steps_at_random_states(whole, phases, 300, seed=3)
    assert planned == 300  # every step solved: no fallback hides a difference
    assert ia.preparation_time_s > 0 and ia.feedback_time_s > 0  # the phases timed in C


def test_failed_qps_fall_back_exactly_as_the_python_sequence(model, weights):
    """A hard 10° tilt bound from 18°: the QPs are infeasible, the LQR then the shifted plan
    take over, in the same steps with the same torques."""
    whole, phases = _pair(model, weights, horizon_s=0.5, tilt_constraint="hard",
                          tilt_limit_deg=10)
    run = same_runs(model, whole, phases, InitialTilt(pitch_deg=18, duration_s=2.0))
    fallbacks = {info.fallback for info in run.step_info}
    assert "lqr" in fallbacks and any(not info.success for info in run.step_info)


@pytest.mark.parametrize("config", [{"horizon_s": 3.0}, {"horizon_s": 1.0,
                                                         "torque_rate_limit_Nm_s": 300.0}],
                         ids=["3-s horizon", "rate limit"])
def test_closed_loops_are_equal_bit_for_bit(model, weights, config):
    """The saturating 18° tilt and a velocity step with preview; the long horizon's condensed
    QP spans ~1e8 (see test_mpc.py), where two different QP solver builds part ways."""
    whole, phases = _pair(model, weights, **config)
    for scenario in (InitialTilt(pitch_deg=18, duration_s=2.0),
                     VelocityPulse(rate_rad_s=3, hold_s=1.0, after_s=0.5)):
        run = same_runs(model, whole, phases, scenario)
        assert not run.fell


def test_the_motor_envelope_rows_are_the_same_in_c():
    same_runs_with_motor_envelope("rti")


def test_controllers_of_one_structure_share_a_library_but_not_their_state(model, weights):
    """Two designs (other weights, so other gains and terminal weight) in one process, stepped
    interleaved: each equals its own Python sequence."""
    Q, R = weights
    first = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti", horizon_s=0.5))
    second = build_mpc(model, Q=4.0 * Q, R=R, config=MpcConfig(backend="rti", horizon_s=0.5))
    assert first._compiled._library is second._compiled._library
    references = [MpcController(c.problem, whole_step=False) for c in (first, second)]
    x = model.state(psi=math.radians(2.0))
    for controller in (first, second, *references):
        controller.reset(x)
    differ = 0
    for _ in range(20):
        outs = [c.step(0.0, x, np.zeros(2))[0] for c in (first, second, *references)]
        assert np.array_equal(outs[0], outs[2]) and np.array_equal(outs[1], outs[3])
        differ += not np.array_equal(outs[0], outs[1])
        x = x * 0.9
    assert differ >= 15  # two designs, two torques (both may round to the same one at rest)


def test_without_a_compiler_the_python_sequence_runs(model, weights):
    Q, R = weights
    mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti", horizon_s=0.5),
                    compile_mode="none")
    assert not mpc.whole_step
    u, info = mpc.step(0.0, model.state(psi=0.05), np.zeros(2))
    assert info.success and np.all(np.isfinite(u))
    assert MpcController(dataclasses.replace(mpc.problem, compile_mode="auto")).whole_step


def test_the_first_step_is_prepared_when_the_run_starts(model, weights, monkeypatch):
    """The cold start for the initial state is iterated at reset + reference, before the loop;
    the first step applies it (equal to computing it there), and reports that work as its
    initialization. A first step at another state cold-starts in the step, as before."""
    from workbench.control.mpc import controller as mpc_module

    whole, phases = _pair(model, weights, horizon_s=0.5)
    x0 = model.state(psi=math.radians(12.0))
    t = np.arange(26) * whole.dt_s
    reference = np.zeros((t.size, 2))
    for controller in (whole, phases):
        controller.reset(x0)
        controller.set_reference(t, reference)
    assert whole._first is not None
    (ua, ia), (ub, ib) = whole.step(0.0, x0, reference[0]), phases.step(0.0, x0, reference[0])
    assert np.array_equal(ua, ub) and ia.iterations == ib.iterations > 1
    assert ia.initialization_time_s > 0 and ib.initialization_time_s == 0.0
    assert ia.preparation_time_s == ia.feedback_time_s == 0.0  # the step ran no phase
    assert np.array_equal(whole.plan.U, phases.plan.U) and whole._first is None
    # Not the initial state: the prepared answer does not apply.
    other = x0 + np.array([0.0, 1e-12, 0.0, 0.0])
    for controller in (whole, phases):
        controller.reset(x0)
        controller.set_reference(t, reference)
    (ua, ia), (ub, ib) = whole.step(0.0, other, reference[0]), phases.step(0.0, other, reference[0])
    assert np.array_equal(ua, ub) and ia.feedback_time_s > 0.0 and ia.initialization_time_s == 0
    assert np.array_equal(whole.plan.X, phases.plan.X)
    # -0.0 is not the initial state's 0.0 either (bit for bit).
    whole.reset(x0)
    whole.set_reference(t, reference)
    assert not whole._first.applies(0.0, np.where(x0 == 0.0, -0.0, x0))
    # A new reference forgets what was prepared for the old one, also when it is too long to
    # tabulate (and so prepares nothing).
    monkeypatch.setattr(mpc_module._Horizons, "LIMIT", 0)
    whole.set_reference(t, reference + 1.0)
    assert whole._first is None


def test_a_whole_step_that_cannot_be_built_leaves_the_python_sequence_in_auto(model, weights,
                                                                               monkeypatch):
    """``auto`` warns and runs the phases (another linker, a compiler warning); ``jit`` says why
    it cannot."""
    from workbench.control.mpc import controller as mpc_module

    def refuse(problem):
        raise RuntimeError("compiling 'rti_step' failed (cc exit status 1): ld: unknown option")

    Q, R = weights
    problem = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti", horizon_s=0.5)).problem
    monkeypatch.setattr(mpc_module, "CompiledRti", refuse)
    with pytest.warns(RuntimeWarning, match="could not be compiled whole.*unknown option"):
        fallback = MpcController(problem)
    assert not fallback.whole_step
    assert fallback.step(0.0, model.state(psi=0.05), np.zeros(2))[1].success
    with pytest.raises(RuntimeError, match="unknown option"):
        MpcController(dataclasses.replace(problem, compile_mode="jit"))


def test_the_step_library_has_the_faster_dense_product():
    """The generated C's dense product runs its loops in the contiguous order (rti_c's
    _FAST_MTIMES); its bits are checked by the tests above, whose Python sequence runs CasADi's
    own loops. A CasADi whose product text differs would leave the slower loop: this says so."""
    x, y = ca.MX.sym("x", 13, 13), ca.MX.sym("y", 13, 120)
    _, text = _generated([ca.Function("f", [x, y], [x @ y])])
    assert _FAST_MTIMES in text and _SLOW_MTIMES not in text


@pytest.mark.parametrize("compiled", [False, True], ids=["virtual machine", "compiled"])
def test_the_blocked_forward_pass_gives_the_dense_passes_bits(compiled):
    """The condensing's forward pass in blocks that skip Γ_k's zero columns (what the 3-D
    problem's preparation runs) equals the dense mapaccum over the whole horizon, entry for
    entry, on random stage data of the 3-D problem's sizes (13 states, 3 inputs, 40 stages)."""
    from workbench.control.mpc.rti_step import _forward
    from workbench.numerics.jit import compile_function

    N, n, nu = 40, 13, 3
    A, B, d = ca.MX.sym("A", n, n * N), ca.MX.sym("B", n, nu * N), ca.MX.sym("d", n, N)
    passes = []
    for blocked in (False, True):
        fn = ca.Function(f"forward_{blocked}", [A, B, d], list(_forward((A, B, d), N, n, nu, blocked)))
        passes.append(compile_function(fn, "jit") if compiled else fn)
    rng = np.random.default_rng(3)
    for _ in range(3):
        args = [np.tile(np.eye(n), N) + 0.1 * rng.standard_normal((n, n * N)),
                rng.standard_normal((n, nu * N)), 1e-3 * rng.standard_normal((n, N))]
        dense, blocked = ([np.array(v) for v in f(*args)] for f in passes)
        assert all(np.array_equal(a, b) for a, b in zip(dense, blocked))
        assert np.count_nonzero(dense[2][:, 1]) == n * nu  # Γ_1 = [B_0, 0, ...]: the zeros are there
