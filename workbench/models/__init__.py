"""Ballbot models built on one Euler–Lagrange core."""

from workbench.models.base import (
    FrictionForms,
    Model,
    ModelLayout,
    TrimPoint,
    model_param_names,
    param_vector,
)
from workbench.models.friction import FRICTION_MODES, FrictionModel, has_friction, resolve_friction
from workbench.models.planar import PLANAR_COORDINATES, motor_torque, planar_layout, planar_model
from workbench.models.spatial import (
    SPATIAL_LAYOUT,
    SPATIAL_STATE_NAMES,
    equivalent_torques,
    spatial_model,
    torque_map,
    wheel_torques,
)

__all__ = [
    "FRICTION_MODES",
    "FrictionForms",
    "FrictionModel",
    "MODEL_KINDS",
    "Model",
    "ModelLayout",
    "PLANAR_COORDINATES",
    "SPATIAL_LAYOUT",
    "SPATIAL_STATE_NAMES",
    "TrimPoint",
    "equivalent_torques",
    "has_friction",
    "model_layout",
    "model_param_names",
    "motor_torque",
    "param_vector",
    "planar_layout",
    "planar_model",
    "resolve_friction",
    "spatial_model",
    "torque_map",
    "wheel_torques",
]

MODEL_KINDS = ("planar", "spatial")


def model_layout(kind: str, coordinates: str = "absolute") -> ModelLayout:
    """State, input and integral names of a model family, without deriving the model.

    Parameters
    ----------
    kind : {"planar", "spatial"}
    coordinates : {"absolute", "relative"}
        Planar only.

    Raises
    ------
    ValueError
        For an unknown kind or coordinates.
    """
    if kind == "planar":
        return planar_layout(coordinates)
    if kind == "spatial":
        return SPATIAL_LAYOUT
    raise ValueError(f"model.kind: {kind!r} is not one of {', '.join(MODEL_KINDS)}")
