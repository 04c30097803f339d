"""Sweep points from a sweep spec: grid, zipped lists, random and Latin-hypercube sampling.

Points are produced lazily (:func:`iter_sweep_points`): a sampled component keeps its values
as one array and makes each point's dict when it is reached, so a sweep of a million points
never holds a million dicts.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from workbench.study.schema import RangeSpec, SweepSpec

__all__ = ["sweep_points", "iter_sweep_points", "count_sweep_points"]


def _grid(grid: dict[str, list[float]]) -> list[dict[str, float]]:
    names = list(grid)
    return [dict(zip(names, combo)) for combo in itertools.product(*(grid[n] for n in names))]


def _zip(zipped: dict[str, list[float]]) -> list[dict[str, float]]:
    names = list(zipped)
    return [dict(zip(names, values)) for values in zip(*(zipped[n] for n in names))]


class _Rows:
    """A re-iterable sequence of points made from the rows of a values array when reached."""

    def __init__(self, names: list[str], values: np.ndarray):
        self._names, self._values = names, values

    def __len__(self) -> int:
        return self._values.shape[0]

    def __iter__(self):
        names = self._names
        for row in self._values:
            yield {n: float(v) for n, v in zip(names, row)}


def _sampled(spec: RangeSpec, latin: bool) -> _Rows:
    names = list(spec.ranges)
    lo = np.array([spec.ranges[n][0] for n in names])
    hi = np.array([spec.ranges[n][1] for n in names])
    if latin:
        from scipy.stats import qmc  # here, not at import: scipy.stats takes half a second

        unit = qmc.LatinHypercube(d=len(names), seed=np.random.default_rng(spec.seed)).random(spec.n)
    else:
        unit = np.random.default_rng(spec.seed).random((spec.n, len(names)))
    values = lo + unit * (hi - lo)
    return _Rows(names, values)


def _parts(sweep: SweepSpec) -> list:
    parts = []
    if sweep.grid:
        parts.append(_grid(sweep.grid))
    if sweep.zip:
        parts.append(_zip(sweep.zip))
    if sweep.random:
        parts.append(_sampled(sweep.random, latin=False))
    if sweep.lhs:
        parts.append(_sampled(sweep.lhs, latin=True))
    return parts


def _product(parts: list, prefix: tuple = ()):
    # itertools.product's order (the last component varies fastest) without materializing the
    # components: each is iterated again for every combination of those before it.
    if not parts:
        yield prefix
        return
    for piece in parts[0]:
        yield from _product(parts[1:], prefix + (piece,))


def iter_sweep_points(sweep: SweepSpec | None):
    """The sweep points one at a time, as {dotted path: value}, in a deterministic order.

    Components (grid, zip, random, lhs) combine as a product; with no sweep there is one point,
    the nominal study. Random and LHS draws depend only on their seed.

    Raises
    ------
    ValueError
        When one path appears in two components.
    """
    if sweep is None:
        yield {}
        return
    for combo in _product(_parts(sweep)):
        point: dict[str, float] = {}
        for piece in combo:
            overlap = set(point) & set(piece)
            if overlap:
                raise ValueError(f"sweep: {', '.join(sorted(overlap))} appears in two sweep components")
            point.update(piece)
        yield point


def count_sweep_points(sweep: SweepSpec | None) -> int:
    """How many points :func:`iter_sweep_points` yields (without making them)."""
    if sweep is None:
        return 1
    return math.prod(len(part) for part in _parts(sweep))


def sweep_points(sweep: SweepSpec | None) -> list[dict[str, float]]:
    """All sweep points as a list (:func:`iter_sweep_points`)."""
    return list(iter_sweep_points(sweep))
