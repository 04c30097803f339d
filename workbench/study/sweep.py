"""Sweep points from a sweep spec: grid, zipped lists, random and Latin-hypercube sampling."""

from __future__ import annotations

import itertools

import numpy as np
from scipy.stats import qmc

from workbench.study.schema import RangeSpec, SweepSpec

__all__ = ["sweep_points"]


def _grid(grid: dict[str, list[float]]) -> list[dict[str, float]]:
    names = list(grid)
    return [dict(zip(names, combo)) for combo in itertools.product(*(grid[n] for n in names))]


def _zip(zipped: dict[str, list[float]]) -> list[dict[str, float]]:
    names = list(zipped)
    return [dict(zip(names, values)) for values in zip(*(zipped[n] for n in names))]


def _sampled(spec: RangeSpec, latin: bool) -> list[dict[str, float]]:
    names = list(spec.ranges)
    lo = np.array([spec.ranges[n][0] for n in names])
    hi = np.array([spec.ranges[n][1] for n in names])
    if latin:
        unit = qmc.LatinHypercube(d=len(names), seed=np.random.default_rng(spec.seed)).random(spec.n)
    else:
        unit = np.random.default_rng(spec.seed).random((spec.n, len(names)))
    values = lo + unit * (hi - lo)
    return [{n: float(v) for n, v in zip(names, row)} for row in values]


def sweep_points(sweep: SweepSpec | None) -> list[dict[str, float]]:
    """All sweep points as {dotted path: value}, in a deterministic order.

    Components (grid, zip, random, lhs) combine as a product; with no sweep there is one point,
    the nominal study. Random and LHS draws depend only on their seed.
    """
    if sweep is None:
        return [{}]
    parts = []
    if sweep.grid:
        parts.append(_grid(sweep.grid))
    if sweep.zip:
        parts.append(_zip(sweep.zip))
    if sweep.random:
        parts.append(_sampled(sweep.random, latin=False))
    if sweep.lhs:
        parts.append(_sampled(sweep.lhs, latin=True))
    points = []
    for combo in itertools.product(*parts):
        point: dict[str, float] = {}
        for piece in combo:
            overlap = set(point) & set(piece)
            if overlap:
                raise ValueError(f"sweep: {', '.join(sorted(overlap))} appears in two sweep components")
            point.update(piece)
        points.append(point)
    return points
