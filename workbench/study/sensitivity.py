"""Global sensitivity of study metrics to parameter ranges (``sensitivity.json``), through SALib.

Sobol indices: first-order S1 (the share of the metric's variance a parameter explains alone)
and total ST (alone and with every interaction), from Saltelli's extension of a scrambled Sobol
sequence (N (d + 2) runs for N base points and d parameters) and SALib's estimators, with
bootstrap confidence intervals. Morris screening: per parameter the mean absolute elementary
effect μ* (with its bootstrap interval) and the spread σ of the effects (non-linearity or
interaction), from N one-at-a-time trajectories on a grid of ``levels`` levels (N (d + 1) runs).

:func:`sobol_indices` and :func:`morris_screening` take any function of a samples × parameters
matrix, so the estimators are checked on the Ishigami function's known indices; the study path
(:func:`run_sensitivity`) hands them the study's design points through the case pipeline.
A metric that is not finite at some sample (a run that fell has no settling time) has no
indices: its record says how many samples lacked it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from workbench.study.points import PointEvaluator
from workbench.study.schema import StudyConfig

__all__ = ["sobol_indices", "morris_screening", "run_sensitivity"]

_BATCH_POINTS = 256


def _problem(names: list[str], bounds: list[tuple[float, float]]) -> dict:
    return {"num_vars": len(names), "names": list(names), "bounds": [list(b) for b in bounds]}


def _columns(values: np.ndarray) -> np.ndarray:
    values = np.asarray(values, float)
    return values[:, None] if values.ndim == 1 else values


def _undefined(y: np.ndarray) -> dict | None:
    bad = int(np.count_nonzero(~np.isfinite(y)))
    if bad:
        return {"status": "undefined", "message": f"{bad} of {y.size} samples give no finite "
                "value (a fall or a failed case); narrow the ranges or choose a metric defined "
                "there"}
    if np.ptp(y) == 0:
        return {"status": "constant", "message": "the metric is the same at every sample: "
                "no parameter in these ranges changes it"}
    return None


def _floats(values) -> list[float]:
    return [float(v) for v in np.asarray(values, float)]


def sobol_indices(names: list[str], bounds: list[tuple[float, float]],
                  function: Callable[[np.ndarray], np.ndarray], samples: int, *, seed: int = 0,
                  resamples: int = 1000, confidence: float = 0.95) -> list[dict]:
    """Sobol first-order and total indices of each output of ``function``.

    Parameters
    ----------
    names, bounds
        The parameters and their [min, max] ranges (uniform).
    function : callable
        Maps a samples × parameters matrix to a vector (one output) or a samples × outputs
        matrix.
    samples : int
        Base points N of the Saltelli sequence (a power of two); N (d + 2) evaluations.
    seed, resamples, confidence
        Of the scrambled sequence and of the bootstrap intervals.

    Returns
    -------
    list of dict
        Per output: ``S1``, ``S1_conf``, ``ST``, ``ST_conf`` (half-widths at ``confidence``),
        ``status`` ``ok`` — or ``undefined`` / ``constant`` with a ``message``.
    """
    problem = _problem(names, bounds)
    # SALib here, not at import: it brings scipy.stats, half a second other runs need not pay.
    from SALib.analyze import sobol as sobol_analyze
    from SALib.sample import sobol as sobol_sample

    x = sobol_sample.sample(problem, samples, calc_second_order=False, scramble=True, seed=seed)

    def analyze(column: np.ndarray) -> dict:
        # A Generator, not the int: SALib's Sobol analysis seeds its bootstrap only when
        # ``if seed:`` holds, so a seed of 0 would draw from the global state.
        result = sobol_analyze.analyze(problem, column, calc_second_order=False,
                                       num_resamples=resamples, conf_level=confidence,
                                       seed=np.random.default_rng(seed))
        return {key: _floats(result[key]) for key in ("S1", "S1_conf", "ST", "ST_conf")}

    return _per_output(x, function, analyze)


def morris_screening(names: list[str], bounds: list[tuple[float, float]],
                     function: Callable[[np.ndarray], np.ndarray], trajectories: int, *,
                     levels: int = 4, seed: int = 0, resamples: int = 1000,
                     confidence: float = 0.95) -> list[dict]:
    """Morris elementary effects of each output of ``function`` (see :func:`sobol_indices` for
    the arguments): per parameter ``mu``, ``mu_star``, ``mu_star_conf`` (half-width), ``sigma``."""
    problem = _problem(names, bounds)
    from SALib.analyze import morris as morris_analyze
    from SALib.sample import morris as morris_sample

    x = morris_sample.sample(problem, trajectories, num_levels=levels, seed=seed)

    def analyze(column: np.ndarray) -> dict:
        result = morris_analyze.analyze(problem, x, column, num_resamples=resamples,
                                        conf_level=confidence, num_levels=levels, seed=seed)
        return {key: _floats(result[key]) for key in ("mu", "mu_star", "mu_star_conf", "sigma")}

    return _per_output(x, function, analyze)


def _per_output(x: np.ndarray, function: Callable[[np.ndarray], np.ndarray],
                analyze: Callable[[np.ndarray], dict]) -> list[dict]:
    """``function`` at the samples ``x``, then per output the analysis, or why there is none."""
    y = _columns(function(x))
    out = []
    for j in range(y.shape[1]):
        problem = _undefined(y[:, j])
        record = problem if problem is not None else {"status": "ok", **analyze(y[:, j])}
        out.append({**record, "evaluations": int(x.shape[0])})
    return out


def run_sensitivity(config: StudyConfig, evaluator: PointEvaluator, progress=None) -> dict:
    """The ``sensitivity.json`` document of the study's ``sensitivity`` section."""
    spec = config.sensitivity
    names = list(spec.ranges)
    bounds = [tuple(spec.ranges[n]) for n in names]

    def function(x: np.ndarray) -> np.ndarray:
        y = np.full((x.shape[0], len(spec.metrics)), math.nan)
        for start in range(0, x.shape[0], _BATCH_POINTS):
            rows = x[start:start + _BATCH_POINTS]
            points = [{n: float(v) for n, v in zip(names, row)} for row in rows]
            for i, result in enumerate(evaluator.evaluate(points)):
                y[start + i] = [result.value(q) for q in spec.metrics]
            if progress is not None:
                progress(len(points))
        return y

    methods = {}
    if "sobol" in spec.methods:
        methods["sobol"] = sobol_indices(names, bounds, function, spec.samples, seed=spec.seed,
                                         resamples=spec.resamples, confidence=spec.confidence)
    if "morris" in spec.methods:
        methods["morris"] = morris_screening(names, bounds, function, spec.samples,
                                             levels=spec.morris_levels, seed=spec.seed,
                                             resamples=spec.resamples,
                                             confidence=spec.confidence)
    metrics = []
    for i, quantity in enumerate(spec.metrics):
        metrics.append({"metric": quantity.label, "spec": quantity.model_dump(mode="json"),
                        **{method: records[i] for method, records in methods.items()}})
    return {"parameters": names, "ranges": {n: list(b) for n, b in zip(names, bounds)},
            "samples": spec.samples, "seed": spec.seed, "confidence": spec.confidence,
            "resamples": spec.resamples, "methods": list(methods), "metrics": metrics}
