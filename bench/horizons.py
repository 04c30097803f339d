"""The NMPC's largest recoverable initial tilt against its horizon, per back end, and the
physical limit (issue 18): a longer horizon must never recover less.

Planar Table 3.2 robot, thesis weights, 30 N m, 20 ms steps; the limit is the largest initial tilt
at rest from which a 5-s run stays upright, by bisection to 0.1°. The baseline row is the
physical recovery limit (`workbench.control.recoverable`), so every ratio is the share of it.
"""

from __future__ import annotations

import math
import time

from workbench import planar_model
from workbench.control.bryson import bryson_weights
from workbench.control.mpc import MpcConfig, build_mpc
from workbench.control.recoverable import recovery_margin
from workbench.sim.closed_loop import simulate
from workbench.sim.scenarios import InitialTilt

HORIZONS = {"rti": (0.5, 1.0, 1.5, 2.0, 3.0), "rti_sparse": (0.5, 1.0, 1.5, 2.0, 3.0),
            "ipopt": (1.0, 2.0)}
TOLERANCE_DEG = 0.1


def _limit(model, controller, lo=15.0, hi=30.0) -> float:
    def upright(tilt):
        return not simulate(model, controller, InitialTilt(pitch_deg=tilt, duration_s=5.0)).fell

    while hi - lo > TOLERANCE_DEG:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if upright(mid) else (lo, mid)
    return 0.5 * (lo + hi)


def run() -> dict:
    """Limits per back end and horizon, as shares of the physical limit."""
    model = planar_model()
    Q, R = bryson_weights(model, integral=True)
    start = time.perf_counter()
    physical = recovery_margin(model, model.state(psi=math.radians(20.0)), check_horizon=True)
    physical_deg = physical.scale * 20.0
    results = {"physical_limit": {"median_ms": physical_deg, "min_ms": physical_deg,
                                  "max_ms": physical_deg, "repeats": 1, "ratio_to_baseline": 1.0}}
    extras = {"physical_limit_deg": physical_deg,
              "physical_limit_double_horizon_deg": physical.scale_double_horizon * 20.0,
              "physical_solve_s": time.perf_counter() - start}
    for backend, horizons in HORIZONS.items():
        for horizon in horizons:
            mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend=backend, horizon_s=horizon))
            value = _limit(model, mpc)
            results[f"{backend}_{horizon:g}s"] = {
                "median_ms": value, "min_ms": value, "max_ms": value, "repeats": 1,
                "ratio_to_baseline": value / physical_deg}
    return {
        "benchmark": "nmpc_recoverable_tilt",
        "baseline": "physical_limit",
        "description": "largest recoverable initial tilt [deg, in the time columns] of the planar "
                       "NMPC per back end and horizon (thesis weights, 30 N m, 20 ms, bisection to "
                       "0.1°); ratio = share of the physical recovery limit",
        "results": results,
        **extras,
    }
