"""Cost per sample of the design studies against a sweep case of the same kind.

The same cases three ways, one process each (``workers: 1``), on one LQR re-designed per case
and a 10-s nonlinear run of a 3° tilt: a Latin-hypercube sweep of N points over body mass and
centre-of-mass height (the baseline), an ``uncertainty`` section of N samples over the same two
parameters at the nominal design, and a Sobol ``sensitivity`` section whose Saltelli sequence
makes about N points. Each is timed as a whole ``run_study`` (the study's own single case
included), after a warm-up that compiled the loops, and divided by its number of cases.
Target: uncertainty and sensitivity within 1.2× of the sweep per case.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from workbench.study.loader import validate_study_dict
from workbench.study.runner import run_study

_RANGES = {"model.params.body_mass": [30, 120], "model.params.com_height": [0.3, 1.5]}


def _base(name: str) -> dict:
    return {
        "name": name, "model": {"kind": "planar"},
        "controllers": {"lqr": {"kind": "lqr", "integral": True, "bryson": {
            "pitch_deg": 30, "theta_rad": 10, "theta_dot_rad_s": 50, "pitch_rate_deg_s": 60,
            "theta_int_rad_times_s": 30}}},
        "scenarios": [{"kind": "initial_tilt", "pitch_deg": 3, "duration_s": 10}],
        "execution": {"trajectories": "none"},
    }


def _sweep(n: int) -> dict:
    return {**_base(f"bench_design_sweep_{n}"),
            "sweep": {"lhs": {"n": n, "seed": 1, "ranges": _RANGES}}}


def _uncertainty(n: int) -> dict:
    return {**_base(f"bench_design_uncertainty_{n}"),
            "uncertainty": {"samples": n, "seed": 1, "metrics": ["max_pitch_deg"],
                            "parameters": {p: {"distribution": "uniform", "low": lo, "high": hi}
                                           for p, (lo, hi) in _RANGES.items()}}}


def _sensitivity(base_points: int) -> dict:
    return {**_base(f"bench_design_sensitivity_{base_points}"),
            "sensitivity": {"ranges": _RANGES, "metrics": [{"metric": "max_pitch_deg"}],
                            "samples": base_points, "resamples": 100}}


def _per_case(study: dict, cases: int) -> float:
    config = validate_study_dict(study)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        run_study(config, Path(tmp), progress=False)
        return (time.perf_counter() - start) / cases


def run(n: int = 2048) -> dict:
    """Per-case cost of the three ways (see the module docstring)."""
    base_points = max(2, n // 4)  # Saltelli: base × (2 parameters + 2) points
    _per_case(_sweep(64), 64)  # warm-up: compiles the loop of a chunk
    _per_case(_uncertainty(64), 65)
    sweep = _per_case(_sweep(n), n)
    uncertainty = _per_case(_uncertainty(n), n + 1)
    sensitivity = _per_case(_sensitivity(base_points), base_points * 4 + 1)

    def row(per_case_s: float) -> dict:
        ms = 1e3 * per_case_s
        return {"median_ms": ms, "min_ms": ms, "max_ms": ms, "repeats": 1,
                "ratio_to_baseline": per_case_s / sweep}

    return {
        "benchmark": "design_studies",
        "baseline": "sweep (time per case)",
        "description": f"{n} cases of one LQR re-designed per case + a 10-s run, one process: "
                       f"an LHS sweep, an uncertainty section of {n} samples, a Sobol "
                       f"sensitivity section of {base_points * 4} points",
        "results": {"sweep": row(sweep), "uncertainty": row(uncertainty),
                    "sensitivity": row(sensitivity)},
        "target_ratio": 1.2,
    }
