"""What the tests of the compiled whole steps share: a controller and its Python sequence of
phases, and the comparisons that find them equal bit for bit."""

import numpy as np

from workbench import planar_model
from workbench.control.bryson import bryson_weights
from workbench.control.mpc import MpcConfig, build_mpc
from workbench.control.mpc.controller import MpcController
from workbench.params import Motor
from workbench.sim.closed_loop import simulate
from workbench.sim.drive import with_motor
from workbench.sim.scenarios import VelocityPulse


def whole_and_phases(model, weights, backend: str, **config):
    """A compiled-step controller and the same controller as its Python sequence of phases."""
    Q, R = weights
    whole = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend=backend, **config))
    phases = MpcController(whole.problem, whole_step=False)
    assert whole.whole_step and not phases.whole_step
    return whole, phases


def same_runs(model, a, b, scenario):
    """Both controllers' closed loops of ``scenario``: equal torques, states and step reports."""
    ra, rb = simulate(model, a, scenario), simulate(model, b, scenario)
    assert np.array_equal(ra.u, rb.u) and np.array_equal(ra.x, rb.x)
    for ia, ib in zip(ra.step_info, rb.step_info, strict=True):
        assert (ia.success, ia.status, ia.iterations, ia.fallback) == \
            (ib.success, ib.status, ib.iterations, ib.fallback)
    return ra


def same_steps_at_random_states(whole, phases, steps: int, seed: int):
    """``steps`` steps at random planar states and references, each on the plan the step before
    left, a reset (and so a cold start) every 25th: equal torques, reports and plans. Returns
    the last step's report of ``whole`` and how many steps left a plan."""
    rng = np.random.default_rng(seed)
    trim = whole.trim.x
    planned = 0
    for k in range(steps):
        if k % 25 == 0:
            whole.reset(trim)
            phases.reset(trim)
        x = trim + rng.normal(0.0, [0.5, 0.08, 1.0, 0.5])
        ref = rng.normal(0.0, 0.3, 2)
        (ua, ia), (ub, ib) = whole.step(0.0, x, ref), phases.step(0.0, x, ref)
        assert np.array_equal(ua, ub), k
        assert (ia.status, ia.iterations, ia.fallback) == (ib.status, ib.iterations, ib.fallback)
        pa, pb = whole.plan, phases.plan
        assert (pa is None) == (pb is None), k
        if pa is not None:
            assert np.array_equal(pa.X, pb.X) and np.array_equal(pa.U, pb.U), k
            planned += 1
    return ia, planned


def same_runs_with_motor_envelope(backend: str):
    """A geared motor's voltage rows in the QP: a velocity pulse that reaches them, the compiled
    step and its Python sequence equal."""
    motor = Motor(torque_constant_Nm_A=0.07, resistance_ohm=0.2, current_limit_A=25,
                  supply_voltage_V=12, gear_ratio=30)
    driven = with_motor(planar_model(), motor)
    whole, phases = whole_and_phases(driven, bryson_weights(driven, None, integral=True), backend,
                                     horizon_s=0.5)
    assert whole.problem.envelope is not None
    same_runs(driven, whole, phases, VelocityPulse(rate_rad_s=1.9, hold_s=1.0, start_s=0.2,
                                                    after_s=0.5))
