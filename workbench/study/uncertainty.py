"""Probability of falling: Monte Carlo over uncertain parameters (``uncertainty.json``).

Each uncertain parameter has an independent distribution (uniform, normal, truncated normal,
lognormal; ``relative`` ones draw a factor on the design's own value). One seeded matrix of
uniform numbers is drawn and mapped through each distribution's inverse CDF, and the same matrix
serves every base point (the nominal design, each sweep point, or the design ``optimize``
chose): the points differ only in the design, not in the luck of the draw. Every sample is an
ordinary design point (:mod:`workbench.study.points`), so its cases run in the sweep's compiled
chunks and a killed run resumes. A sample is the robot built to its base design: the
controllers are designed at the base point and run on the sample's plant.

Per base point, controller and criterion (``linear_stable``, ``upright``,
``meets_requirements``) the estimate is k / n with a Wilson score interval (scipy's
``binomtest(...).proportion_ci(method="wilson")``); samples a criterion cannot judge (an MPC's
``linear_stable``; values that make the study invalid) are counted apart. The convergence record gives the estimate and interval after the first
2, 4, 8, ... samples (and all of them).
"""

from __future__ import annotations

import numpy as np

from workbench.study.loader import apply_overrides, design_value
from workbench.study.points import PointEvaluator, PointResult
from workbench.study.schema import POINT_CRITERIA, StudyConfig, UncertaintySpec

__all__ = ["wilson_interval", "frozen_distribution", "draw", "sample_points", "summarize",
           "run_uncertainty", "QUANTILES"]

QUANTILES = (0.05, 0.5, 0.95)
# Points per batch handed to the evaluator: big enough to fill the chunks, small enough to show
# progress and bound what a kill loses to the chunks in flight.
_BATCH_POINTS = 256


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (n ≥ 1)."""
    from scipy import stats  # here, not at import: scipy.stats takes half a second

    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence,
                                                       method="wilson")
    return float(ci.low), float(ci.high)


def frozen_distribution(spec):
    """The scipy.stats frozen distribution of a distribution spec."""
    from scipy import stats  # here, not at import: scipy.stats takes half a second

    kind = spec.distribution
    if kind == "uniform":
        return stats.uniform(loc=spec.low, scale=spec.high - spec.low)
    if kind == "normal":
        return stats.norm(loc=spec.mean, scale=spec.std)
    if kind == "truncated_normal":
        a, b = (spec.low - spec.mean) / spec.std, (spec.high - spec.mean) / spec.std
        return stats.truncnorm(a, b, loc=spec.mean, scale=spec.std)
    if kind == "lognormal":
        return stats.lognorm(s=spec.sigma, scale=spec.median)
    raise ValueError(f"distribution: unknown kind {kind!r}")


def draw(spec: UncertaintySpec) -> np.ndarray:
    """The drawn values (or factors, for ``relative`` parameters), samples × parameters, in the
    order of ``spec.parameters``; the same for the same seed."""
    unit = np.random.default_rng(spec.seed).random((spec.samples, len(spec.parameters)))
    columns = [frozen_distribution(d).ppf(unit[:, j])
               for j, d in enumerate(spec.parameters.values())]
    return np.column_stack(columns)


def sample_points(config: StudyConfig, spec: UncertaintySpec, base: dict[str, float],
                  drawn: np.ndarray) -> list[dict[str, float]]:
    """The sample points around one base point: the base's values with each uncertain
    parameter replaced by its draw (a relative one: the draw times the base design's value)."""
    at_base = None
    scale = {}
    for path, dist in spec.parameters.items():
        if dist.relative:
            if path in base:
                scale[path] = float(base[path])
            else:
                if at_base is None:
                    at_base = apply_overrides(config, base) if base else config
                value = design_value(at_base, path)
                if value is None:
                    raise ValueError(f"uncertainty.parameters.{path}: relative, but the study has "
                                     "no number there to scale")
                scale[path] = value
    paths = list(spec.parameters)
    points = []
    for row in drawn:
        point = dict(base)
        for path, value in zip(paths, row):
            point[path] = float(value) * scale[path] if path in scale else float(value)
        points.append(point)
    return points


def _checkpoints(n: int) -> list[int]:
    marks = [1 << k for k in range(1, max(n.bit_length(), 1)) if (1 << k) < n]
    return marks + [n]


def summarize(results: list[PointResult], controllers: list[str], scenarios: list[str],
              metrics: list[str]) -> dict:
    """Probabilities, quantiles and convergence of one base point's samples (module docstring)."""
    n = len(results)
    invalid = sum(1 for r in results if r.error)
    probabilities, convergence = [], []
    for controller in controllers:
        for criterion in POINT_CRITERIA:
            verdicts = [r.holds(criterion, controller) for r in results]
            judged = np.array([v is not None for v in verdicts])
            held = np.array([bool(v) for v in verdicts])
            m = int(judged.sum())
            k = int(held[judged].sum())
            record = {"controller": controller, "criterion": criterion, "samples": n,
                      "judged": m, "holds": k}
            if m:
                low, high = wilson_interval(k, m)
                record.update(probability=k / m, interval=[low, high])
            else:
                record.update(probability=None, interval=None,
                              message=f"{criterion} cannot judge {controller} (no linear gain)"
                              if criterion == "linear_stable" else f"{criterion}: no runs")
            if invalid:
                record["message"] = (record.get("message", "") + (" " if "message" in record else "")
                                     + f"{invalid} samples make the study invalid and are "
                                     "not counted")
            probabilities.append(record)
            if m:
                steps = {"n": [], "probability": [], "interval": []}
                for mark in _checkpoints(n):
                    j = judged[:mark]
                    mj = int(j.sum())
                    if not mj:
                        continue
                    kj = int(held[:mark][j].sum())
                    steps["n"].append(mark)
                    steps["probability"].append(kj / mj)
                    steps["interval"].append(list(wilson_interval(kj, mj)))
                convergence.append({"controller": controller, "criterion": criterion, **steps})
    quantiles = []
    for controller in controllers:
        for index, label in enumerate(scenarios):
            for metric in metrics:
                values = np.array([r.metric(metric, controller, index) for r in results], float)
                finite = values[np.isfinite(values)]
                quantiles.append({
                    "controller": controller, "scenario_index": index, "scenario": label,
                    "metric": metric, "finite": int(finite.size),
                    "quantiles": {f"{q:g}": (float(np.quantile(finite, q)) if finite.size else None)
                                  for q in QUANTILES},
                })
    return {"probabilities": probabilities, "quantiles": quantiles, "convergence": convergence}


def _scenario_labels(config: StudyConfig) -> list[str]:
    return [f"{i}: {s.kind}" for i, s in enumerate(config.scenarios)]


def run_uncertainty(config: StudyConfig, evaluator: PointEvaluator,
                    bases: list[dict[str, float]], progress=None) -> dict:
    """The ``uncertainty.json`` document of the study's ``uncertainty`` section at ``bases``
    (the base points: ``[{}]`` for the nominal design).

    Parameters
    ----------
    progress : callable, optional
        Called with the number of samples just evaluated.
    """
    spec = config.uncertainty
    drawn = draw(spec)
    controllers = list(config.controllers)
    out_points = []
    for base in bases:
        points = sample_points(config, spec, base, drawn)
        results: list[PointResult] = []
        for start in range(0, len(points), _BATCH_POINTS):
            batch = points[start:start + _BATCH_POINTS]
            # The robot built to the base design, on each sample's plant.
            results += evaluator.evaluate(batch, designed_at=base)
            if progress is not None:
                progress(len(batch))
        invalid = sum(1 for r in results if r.error)
        out_points.append({"point": dict(base), "invalid_samples": invalid,
                           **summarize(results, controllers, _scenario_labels(config),
                                       list(spec.metrics))})
    return {
        "samples": spec.samples, "seed": spec.seed, "at": spec.at,
        "parameters": {path: d.model_dump(mode="json") for path, d in spec.parameters.items()},
        "confidence": 0.95, "method": "Monte Carlo, Wilson score intervals",
        "points": out_points,
    }
