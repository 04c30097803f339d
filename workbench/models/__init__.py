"""Ballbot models built on one Euler–Lagrange core."""

from workbench.models.base import Model, TrimPoint, model_param_names, param_vector
from workbench.models.friction import FRICTION_MODES, FrictionModel
from workbench.models.planar import PLANAR_COORDINATES, motor_torque, planar_model
from workbench.models.spatial import (
    SPATIAL_STATE_NAMES,
    equivalent_torques,
    spatial_model,
    torque_map,
    wheel_torques,
)

__all__ = [
    "FRICTION_MODES",
    "FrictionModel",
    "Model",
    "PLANAR_COORDINATES",
    "TrimPoint",
    "model_param_names",
    "motor_torque",
    "param_vector",
    "planar_model",
    "SPATIAL_STATE_NAMES",
    "equivalent_torques",
    "spatial_model",
    "torque_map",
    "wheel_torques",
]
