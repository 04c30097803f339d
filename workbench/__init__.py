"""Ballbot optimal-control design workbench."""

from workbench.models import (
    FrictionModel,
    Model,
    TrimPoint,
    motor_torque,
    planar_model,
    spatial_model,
)
from workbench.params import BallbotParams

__all__ = [
    "BallbotParams",
    "FrictionModel",
    "Model",
    "TrimPoint",
    "motor_torque",
    "planar_model",
    "spatial_model",
]
__version__ = "0.1.0"
