"""Turning result records into JSON-able dictionaries.

Every result record of :mod:`workbench.robust` has a ``to_dict()`` built on :func:`jsonable`: numpy
arrays become nested lists, complex numbers ``[re, im]`` pairs, non-finite floats ``None`` (strict
JSON has no NaN or infinity), nested records their own dictionaries. The output passes
``json.dumps(..., allow_nan=False)``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["jsonable", "record_dict"]


def jsonable(value):
    """A JSON-able copy of ``value`` (see the module docstring)."""
    if hasattr(value, "to_dict") and callable(value.to_dict):
        return value.to_dict()
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (complex, np.complexfloating)):
        return [jsonable(float(value.real)), jsonable(float(value.imag))]
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, str):
        return value
    raise TypeError(f"cannot convert {type(value).__name__} to JSON")


def record_dict(record, exclude: tuple[str, ...] = ()) -> dict:
    """The fields of a dataclass record as a JSON-able dict, leaving out ``exclude``."""
    return {
        f.name: jsonable(getattr(record, f.name))
        for f in dataclasses.fields(record)
        if f.name not in exclude
    }
