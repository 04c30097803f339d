"""Ballbot optimal-control design workbench.

The names below are imported when first used (PEP 562), so that ``import workbench`` — and the
command line's ``--help`` — does not load CasADi until a model is built.
"""

from __future__ import annotations

import importlib
from importlib import metadata

__all__ = [
    "BallbotParams",
    "FrictionModel",
    "Model",
    "TrimPoint",
    "motor_torque",
    "planar_model",
    "spatial_model",
]
try:  # pyproject.toml is the one place the version is written
    __version__ = metadata.version("ballbot-workbench")
except metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"

_HOME = {"BallbotParams": "workbench.params", "FrictionModel": "workbench.models",
         "Model": "workbench.models", "TrimPoint": "workbench.models",
         "motor_torque": "workbench.models", "planar_model": "workbench.models",
         "spatial_model": "workbench.models"}


def __getattr__(name: str):
    if name in _HOME:
        value = getattr(importlib.import_module(_HOME[name]), name)
        globals()[name] = value  # the next access is an ordinary attribute
        return value
    raise AttributeError(f"module 'workbench' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
