"""A box of uncertain parameters about a nominal point: nominal ± scale · half width.

The axes are any :class:`~workbench.params.BallbotParams` fields (SI units, as in the record)
and ``slope_deg``, the floor slope [deg] (the model stores radians; the box, like the study
files, speaks degrees). ``scale`` shrinks or grows the whole box about its nominal point, which is
what the bisections of :mod:`workbench.robust.certificate` vary.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from workbench.models.base import Model
from workbench.params import BallbotParams, param_names, real_number
from workbench.robust.records import jsonable

__all__ = ["ParameterBox", "SLOPE_AXIS", "box_axis_names", "model_at"]

SLOPE_AXIS = "slope_deg"


def box_axis_names() -> tuple[str, ...]:
    """Names a box axis may take: every ``BallbotParams`` field, then ``slope_deg``."""
    return param_names() + (SLOPE_AXIS,)


@dataclass(frozen=True)
class ParameterBox:
    """Axis-aligned box of parameter values.

    Parameters
    ----------
    names : tuple of str
        Axis names (``BallbotParams`` fields and/or ``slope_deg``), no repeats.
    nominal : tuple of float
        Centre of the box, per axis (SI units; the slope in degrees).
    half_width : tuple of float
        Half width of the box at ``scale = 1``, per axis (same units), ≥ 0.

    Raises
    ------
    ValueError
        For an unknown or repeated axis name, mismatched lengths, a non-finite value or a
        negative half width; the message names the axis.

    Examples
    --------
    >>> box = ParameterBox.about(BallbotParams(), {"com_height": 0.1, "body_mass": 10.0})
    >>> box.bounds(0.5)["body_mass"]
    (45.0, 55.0)
    """

    names: tuple[str, ...]
    nominal: tuple[float, ...]
    half_width: tuple[float, ...]

    def __post_init__(self) -> None:
        names = tuple(self.names)
        valid = box_axis_names()
        if not names:
            raise ValueError("box: needs at least one axis")
        for name in names:
            if name not in valid:
                raise ValueError(f"box axis {name!r}: unknown; valid names: {', '.join(valid)}")
        if len(set(names)) != len(names):
            raise ValueError(f"box: repeated axis in {names}")
        if not (len(self.nominal) == len(self.half_width) == len(names)):
            raise ValueError("box: names, nominal and half_width must have the same length")
        nominal = tuple(real_number("box.nominal", n, v) for n, v in zip(names, self.nominal))
        half = tuple(real_number("box.half_width", n, v) for n, v in zip(names, self.half_width))
        for name, h in zip(names, half):
            if h < 0:
                raise ValueError(f"box.half_width.{name}: must be >= 0, got {h!r}")
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "nominal", nominal)
        object.__setattr__(self, "half_width", half)

    @classmethod
    def about(cls, nominal: Model | BallbotParams, half_widths: dict[str, float]) -> "ParameterBox":
        """Box centred on a model's (or a parameter record's) values.

        Parameters
        ----------
        nominal : Model or BallbotParams
            Where the centre is read from (a parameter record has slope 0).
        half_widths : dict of str to float
            Half width per axis at scale 1 (SI; ``slope_deg`` in degrees).
        """
        params = nominal.params if isinstance(nominal, Model) else nominal
        slope_deg = math.degrees(nominal.slope_rad) if isinstance(nominal, Model) else 0.0
        names = tuple(half_widths)
        for name in names:
            if name not in box_axis_names():
                raise ValueError(
                    f"box axis {name!r}: unknown; valid names: {', '.join(box_axis_names())}"
                )
        centre = tuple(slope_deg if n == SLOPE_AXIS else getattr(params, n) for n in names)
        return cls(names, centre, tuple(half_widths[n] for n in names))

    @classmethod
    def from_bounds(cls, bounds: dict[str, tuple[float, float]]) -> "ParameterBox":
        """Box with the given (low, high) bounds per axis at scale 1, centred between them."""
        names = tuple(bounds)
        for name in names:
            lo, hi = bounds[name]
            if not hi >= lo:
                raise ValueError(f"box.bounds.{name}: need low <= high, got ({lo!r}, {hi!r})")
        return cls(
            names,
            tuple(0.5 * (bounds[n][0] + bounds[n][1]) for n in names),
            tuple(0.5 * (bounds[n][1] - bounds[n][0]) for n in names),
        )

    @property
    def dimension(self) -> int:
        """Number of axes."""
        return len(self.names)

    def lower(self, scale: float = 1.0) -> np.ndarray:
        """Lower corner nominal − scale · half_width."""
        return np.asarray(self.nominal) - scale * np.asarray(self.half_width)

    def upper(self, scale: float = 1.0) -> np.ndarray:
        """Upper corner nominal + scale · half_width."""
        return np.asarray(self.nominal) + scale * np.asarray(self.half_width)

    def bounds(self, scale: float = 1.0) -> dict[str, tuple[float, float]]:
        """(low, high) per axis at this scale."""
        lo, hi = self.lower(scale), self.upper(scale)
        return {n: (float(a), float(b)) for n, a, b in zip(self.names, lo, hi)}

    def grid(self, scale: float = 1.0, points_per_axis: int = 2) -> np.ndarray:
        """Tensor grid of the box: ``points_per_axis`` evenly spaced values per axis.

        Parameters
        ----------
        scale : float
            Box scale (≥ 0).
        points_per_axis : int
            2 gives the 2^k corners; 3 adds the mid-points of edges, faces and the centre; ...

        Returns
        -------
        numpy.ndarray, shape (points_per_axis^k, k)
            Rows are points; axes of zero width give one value, so repeated rows are removed.
        """
        if not (isinstance(points_per_axis, int) and points_per_axis >= 2):
            raise ValueError(f"grid_points: must be an integer >= 2, got {points_per_axis!r}")
        if not (math.isfinite(scale) and scale >= 0):
            raise ValueError(f"scale: must be finite and >= 0, got {scale!r}")
        axes = []
        for lo, hi in zip(self.lower(scale), self.upper(scale)):
            axes.append(np.array([lo]) if hi == lo else np.linspace(lo, hi, points_per_axis))
        return np.array(list(itertools.product(*axes)), dtype=float)

    def sample(self, scale: float, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` points drawn uniformly in the box, shape (n, k)."""
        lo, hi = self.lower(scale), self.upper(scale)
        return lo + (hi - lo) * rng.random((n, self.dimension))

    def to_dict(self) -> dict:
        """JSON-able description (names, nominal, half widths)."""
        return jsonable({"names": self.names, "nominal": self.nominal,
                         "half_width": self.half_width})


def model_at(model: Model, box: ParameterBox, point) -> Model:
    """The model re-valued at one point of the box (other parameters unchanged).

    Raises
    ------
    ValueError
        If the point gives invalid parameters (e.g. a mass ≤ 0); the message names the field.
    """
    values = dict(zip(box.names, (float(v) for v in point)))
    slope = values.pop(SLOPE_AXIS, None)
    params = model.params.replace(**values) if values else model.params
    return model.with_values(params, slope=None if slope is None else math.radians(slope))
