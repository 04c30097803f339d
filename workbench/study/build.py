"""Building models and controllers from resolved case configurations."""

from __future__ import annotations

import functools
import math

import numpy as np

from workbench.control.bryson import bryson_weights
from workbench.control.feedback import LqrController
from workbench.control.lqr import LqrDesign, design_lqr
from workbench.control.mpc import build_mpc
from workbench.control.per_plane import design_per_plane
from workbench.control.tuner import tune_lqr
from workbench.models.base import Model, has_friction
from workbench.models.planar import planar_model
from workbench.models.spatial import spatial_model
from workbench.params import BallbotParams
from workbench.sim.closed_loop import SimOptions
from workbench.study.schema import BrysonSpec, NmpcSpec, RequirementsSpec, TunedLqrSpec

__all__ = [
    "weights",
    "ControllerBuild",
    "build_model",
    "design_controller",
    "lqr_design",
    "requirements_for",
    "sim_options",
]


@functools.lru_cache(maxsize=16)
def _structure(kind: str, friction: str, coordinates: str) -> Model:
    # One compiled structure per process and (kind, friction, coordinates); parameter values
    # are swapped in with Model.with_values, so sweeps never re-derive the model.
    if kind == "spatial":
        return spatial_model()
    if kind != "planar":
        raise ValueError(f"model.kind: {kind!r} is not one of planar, spatial")
    return planar_model(friction=friction, coordinates=coordinates)


def build_model(model_spec: dict) -> Model:
    """The model of a resolved ``model`` section (compiled structure shared per process)."""
    params = BallbotParams(**model_spec["params"])
    friction = model_spec["friction"]
    if model_spec["kind"] == "spatial":
        friction = "none"  # not modelled in 3-D (the schema refuses friction parameters)
    elif friction == "auto":
        friction = "stick_slip" if has_friction(params) else "none"
    base = _structure(model_spec["kind"], friction, model_spec["coordinates"])
    return base.with_values(params, slope=math.radians(model_spec["slope_deg"]))


def sim_options(resolved: dict) -> SimOptions:
    """Simulation options of a case (the torque limit is the model's)."""
    sim = resolved["sim"]
    return SimOptions(dt_s=sim["dt_s"], torque_limit_Nm=resolved["model"]["torque_limit_Nm"],
                      fall_pitch_deg=sim["fall_pitch_deg"], compile=sim["compile"])


class ControllerBuild:
    """A designed controller with what the tables report about its design."""

    def __init__(self, controller, design: LqrDesign | None, info: dict):
        self.controller = controller
        self.design = design
        self.info = info


def weights(model: Model, spec: dict) -> tuple[np.ndarray, np.ndarray]:
    """Q, R of an ``lqr`` or ``nmpc`` spec: explicit diagonals or Bryson maxima."""
    if spec["q_diag"] is not None:
        return np.diag(spec["q_diag"]), np.diag(spec["r_diag"])
    bryson = BrysonSpec(**(spec["bryson"] or {})).maxima()
    return bryson_weights(model, bryson, integral=spec["integral"])


def lqr_design(model: Model, spec: dict, torque_limit_Nm: float) -> LqrDesign:
    """The LQR design a ``kind: lqr`` or ``kind: lqr_tuned`` spec describes at this model."""
    kind = spec["kind"]
    if kind == "lqr":
        Q, R = weights(model, spec)
        return design_lqr(model, Q=Q, R=R, integral=spec["integral"], discrete_hz=spec["discrete_hz"])
    if kind == "lqr_tuned":
        tuned = TunedLqrSpec(**{k: v for k, v in spec.items() if k != "name"})
        limit = torque_limit_Nm
        result = tune_lqr(model, tuned.requirements.requirements(limit), tuned.search_space(limit),
                          discrete_hz=tuned.discrete_hz, sample_hz=tuned.sample_hz)
        if result.best.design is None:
            raise ValueError(result.message)
        return result.best.design
    raise ValueError(f"controller kind {kind!r} has no LQR design")


def design_controller(model: Model, spec: dict, torque_limit_Nm: float = 30.0) -> ControllerBuild:
    """Design the controller of a resolved controller spec at this model.

    Raises
    ------
    ValueError
        If the design is impossible here (no trim, no stabilizing Riccati solution, ...).
    """
    if spec["kind"] == "lqr_per_plane":
        maxima = BrysonSpec(**(spec["bryson"] or {})).maxima()
        if model.name == "spatial":
            design = design_per_plane(model, maxima)
        else:
            Q, R = bryson_weights(model, maxima, integral=True)
            design = design_lqr(model, Q=Q, R=R, integral=True)
        info = {"cl_max_real_pole": float(np.max(design.poles_s.real)),
                "gain": " ".join(f"{v:.6g}" for v in design.K.ravel())}
        return ControllerBuild(LqrController(model, design, spec["sample_hz"]), design, info)
    if spec["kind"] == "nmpc":
        nmpc = NmpcSpec(**{k: v for k, v in spec.items() if k != "name"})
        Q, R = weights(model, spec)
        mpc = build_mpc(model, Q=Q, R=R, integral=nmpc.integral, config=nmpc.mpc_config(torque_limit_Nm))
        # No linear gain to judge by eigenvalues: linear criteria report "not applicable".
        info = {"cl_max_real_pole": float(np.max(mpc.design.poles_s.real)), "gain": ""}
        return ControllerBuild(mpc, None, info)
    design = lqr_design(model, spec, torque_limit_Nm)
    controller = LqrController(model, design, spec["sample_hz"])
    info = {
        "cl_max_real_pole": float(np.max(design.poles_s.real)),
        "gain": " ".join(f"{v:.6g}" for v in design.K.ravel()),
    }
    return ControllerBuild(controller, design, info)


def requirements_for(spec: dict, torque_limit_Nm: float):
    """The requirement set a controller is judged by (its own for lqr_tuned, else the defaults)."""
    # Only a tuned LQR carries its own requirements; others are judged by the thesis's.
    own = spec["requirements"] if spec["kind"] == "lqr_tuned" else {}
    return RequirementsSpec(**own).requirements(torque_limit_Nm)

