"""Stability limits by boundary search: scan a parameter range, then refine every crossing.

For a dotted parameter, a range and a criterion, the criterion is evaluated at ``scan_points``
evenly spaced values; wherever it changes between neighbours the bracket is refined to the stated
tolerance — by Brent's method on a continuous margin where the criterion has one
(``linear_stable``: the closed-loop spectral abscissa), by bisection otherwise. Every crossing is
reported, so a parameter with a stable window between two limits yields both.

Criteria
--------
``linear_stable``
    Closed-loop eigenvalues of the linearization at the point with the controller's gain. With
    ``gain: fixed`` the gain is designed once at the nominal study point (the thesis's L = 0.9 m
    is such a limit); with ``gain: retuned`` it is redesigned at every point. In a study with a
    ``timing`` section (or a limit over a ``timing.*`` parameter) the loop is judged as what
    it is, sampled at the controller's rate with its delays and the motor's current loop: the
    exact period map of :mod:`workbench.control.sampled` (margin −ln ρ / T), so the largest
    tolerable delay and the lowest loop rate are limits of this criterion. The estimator is not
    part of it yet (the record's message says so when the study has one).
``upright``
    No run of the study's scenarios (or of the limit's ``scenarios``, by index) falls
    (nonlinear model, saturation).
``settles``
    Upright, and every run's pitch settles inside its scenario window.
``meets_requirements``
    The controller's design passes the requirement table (:mod:`workbench.control.requirements`).
``recoverable``
    The robot's, not a controller's: from every chosen scenario's initial state some torque
    sequence within the drive's limits returns the robot to balance without a tilt leaving the
    fall bound (:mod:`workbench.control.recoverable`). Its margin s* − 1 is continuous, so the
    crossing is refined by Brent's method; the record's controller is ``physical``, and at the
    limit the bracket is checked again with twice the horizon (``horizon_check``).

The nonlinear criteria only need the controller protocol, so any controller kind works; the
linear one needs a linear gain and reports ``not_applicable`` for controllers without one.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from workbench.control.lqr import spectral_margin
from workbench.control.sampled import sampled_closed_loop
from workbench.control.tuner import assess_designs
from workbench.sim.closed_loop import simulate_batch
from workbench.sim.metrics import metrics
from workbench.study.build import (DesignedController, build_model, design_controller,
                                   requirements_for, sim_options)
from workbench.study.loader import apply_overrides
from workbench.study.physical import scenario_recovery
from workbench.study.schema import LimitSpec, StudyConfig

__all__ = ["limit_searches", "find_limits", "find_limit", "evaluate_criterion", "CriterionNotApplicable"]


class CriterionNotApplicable(ValueError):
    """The criterion cannot judge this controller (e.g. eigenvalues of an MPC)."""


PHYSICAL = "physical"  # the controller name of a ``recoverable`` limit


@dataclass
class _Context:
    config: StudyConfig
    limit: LimitSpec
    controller: str
    nominal: DesignedController | None  # the fixed gain's design at the nominal point
    evaluations: int = 0
    horizon_s: float | None = None  # recoverable: the OCP horizon of this evaluation


def _chosen(ctx: _Context, config: StudyConfig):
    indices = ctx.limit.scenarios if ctx.limit.scenarios is not None else range(len(config.scenarios))
    return [config.scenarios[i] for i in indices]


def _recovery_margin(ctx: _Context, config: StudyConfig, model) -> float:
    """min over the chosen scenarios of s* − 1 (see the recoverable criterion)."""
    fall = config.execution.sim.fall_pitch_deg
    horizon = ctx.horizon_s or ctx.limit.recovery_horizon_s
    margins = [scenario_recovery(model, spec, fall, horizon).margin for spec in _chosen(ctx, config)]
    return min(margins)


def _build(ctx: _Context, config: StudyConfig, model) -> DesignedController:
    if ctx.limit.gain == "fixed":
        return ctx.nominal
    return design_controller(config.controllers[ctx.controller], model)


def evaluate_criterion(ctx: _Context, value: float) -> tuple[bool, float | None]:
    """(criterion holds, continuous margin or None) at a parameter value."""
    ctx.evaluations += 1
    config = apply_overrides(ctx.config, {ctx.limit.parameter: float(value)})
    criterion = ctx.limit.criterion
    try:
        model = build_model(config.model)
    except ValueError:
        return False, (-math.inf if criterion in ("linear_stable", "recoverable") else None)
    if criterion == "recoverable":
        try:
            margin = _recovery_margin(ctx, config, model)
        except ValueError:  # no balance to return to (a slope the robot cannot stand on)
            return False, -math.inf
        return margin >= 0, margin
    spec = config.controllers[ctx.controller]
    try:
        built = _build(ctx, config, model)
    except ValueError:
        return False, (-math.inf if criterion == "linear_stable" else None)
    if criterion == "linear_stable":
        if built.design is None:
            raise CriterionNotApplicable("linear_stable needs a controller with a linear gain")
        timing = config.loop_timing()
        if timing is None:
            margin = spectral_margin(model, built.design)
        else:
            try:
                margin = sampled_closed_loop(model, built.controller, timing).margin_per_s
            except ValueError:
                return False, -math.inf
        return margin > 0, margin
    options = sim_options(config.execution.sim)
    timing = config.loop_timing()
    sensing = config.sensing()
    if criterion == "meets_requirements":
        if built.design is None:
            raise CriterionNotApplicable("meets_requirements judges LQR designs (the tuner's table)")
        ((results, _),) = assess_designs(model, [built.design], requirements_for(spec),
                                         sample_hz=spec.sample_hz, options=options)
        return bool(results) and all(r.passed for r in results), None
    for scenario_spec in _chosen(ctx, config):
        (traj,) = simulate_batch([model], [built.controller], scenario_spec.build(), options,
                                 timing, sensing)
        m = metrics(traj)
        if m.fell or (criterion == "settles" and not math.isfinite(m.settling_time_s)):
            return False, None
    return True, None


def find_limit(config: StudyConfig, limit: LimitSpec, controller: str) -> dict:
    """Boundary search for one limit and one controller (see module docstring)."""
    start = time.perf_counter()
    record = {
        "parameter": limit.parameter, "controller": controller, "criterion": limit.criterion,
        "gain": limit.gain, "range": list(limit.range), "tolerance": limit.abs_tolerance,
        "crossings": [], "value": None, "status": "", "evaluations": 0, "scan": [], "message": "",
    }
    try:
        nominal = (design_controller(config.controllers[controller], build_model(config.model))
                   if limit.gain == "fixed" and limit.criterion != "recoverable" else None)
    except ValueError as err:
        record.update(status="error", message=f"nominal design failed: {err}")
        return record
    ctx = _Context(config, limit, controller, nominal)
    lo, hi = limit.range
    grid = np.linspace(lo, hi, limit.scan_points)
    try:
        scan = [evaluate_criterion(ctx, v) for v in grid]
    except CriterionNotApplicable as err:
        record.update(status="not_applicable", message=str(err))
        return record
    flags = [ok for ok, _ in scan]
    record["scan"] = [[float(v), bool(ok)] for v, ok in zip(grid, flags)]
    tol = limit.abs_tolerance
    for i in range(len(grid) - 1):
        if flags[i] == flags[i + 1]:
            continue
        a, b = float(grid[i]), float(grid[i + 1])
        if limit.criterion in ("linear_stable", "recoverable") and all(
            m is not None and math.isfinite(m) for m in (scan[i][1], scan[i + 1][1])
        ):
            value = brentq(lambda v: evaluate_criterion(ctx, v)[1], a, b, xtol=tol)
            half = tol / 2
            bracket = [max(a, value - half), min(b, value + half)]
        else:
            fa = flags[i]
            while b - a > tol:
                mid = 0.5 * (a + b)
                if evaluate_criterion(ctx, mid)[0] == fa:
                    a = mid
                else:
                    b = mid
            value, bracket = 0.5 * (a + b), [a, b]
        record["crossings"].append({
            "value": value, "bracket": bracket,
            "direction": "holds_below" if flags[i] else "holds_above",
        })
    if record["crossings"]:
        record["status"] = "found"
        record["value"] = record["crossings"][0]["value"]
        if limit.criterion == "recoverable":
            record["horizon_check"] = _horizon_check(ctx, record["crossings"])
    else:
        record["status"] = "holds_everywhere" if flags[0] else "fails_everywhere"
        record["message"] = (f"{limit.criterion} {'holds' if flags[0] else 'fails'} over the whole range "
                             f"[{lo:g}, {hi:g}] at {limit.scan_points} scan points")
    if limit.criterion == "linear_stable" and config.sensing() is not None:
        record["message"] = ((record["message"] + " ") if record["message"] else "") + (
            "The linear criterion judges the loop on the true state: the estimator is not part "
            "of it yet (the nonlinear criteria run through it).")
    record["evaluations"] = ctx.evaluations
    record["wall_s"] = time.perf_counter() - start
    return record


def _horizon_check(ctx: _Context, crossings: list[dict]) -> dict:
    """Each crossing judged again with twice the OCP horizon, one tolerance either side of it:
    the same answers mean the horizon was long enough."""
    base = ctx.limit.recovery_horizon_s
    tol = ctx.limit.abs_tolerance
    ctx.horizon_s = 2 * base
    try:
        same = []
        for crossing in crossings:
            lo, hi = crossing["value"] - tol, crossing["value"] + tol
            holds_lo, holds_hi = evaluate_criterion(ctx, lo)[0], evaluate_criterion(ctx, hi)[0]
            expected_lo = crossing["direction"] == "holds_below"
            same.append(holds_lo == expected_lo and holds_hi != expected_lo)
    finally:
        ctx.horizon_s = None
    return {"horizon_s": base, "checked_with_s": 2 * base, "unchanged": all(same)}


def limit_searches(config: StudyConfig) -> list[tuple[LimitSpec, str]]:
    """Every boundary search a study's ``limits`` make, as (limit, controller name): each limit
    for its named controller or for every controller; a ``recoverable`` limit once, as the
    ``physical`` one. One row of ``limits.json`` each (applicable or not)."""
    out = []
    for limit in config.limits:
        if limit.criterion == "recoverable":
            out.append((limit, PHYSICAL))
            continue
        names = [limit.controller] if limit.controller else list(config.controllers)
        out += [(limit, name) for name in names]
    return out


def find_limits(config: StudyConfig) -> list[dict]:
    """All limits of a study (:func:`limit_searches`), one record each."""
    return [find_limit(config, limit, name) for limit, name in limit_searches(config)]
