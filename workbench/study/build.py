"""Building models and controllers from the typed spec records of a case or a study.

``build_model`` reads a :class:`~workbench.study.schema.ModelSpec`; ``design_controller``
dispatches on the controller spec's type (one function per controller kind), never on dict keys.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from workbench.control.bryson import bryson_weights
from workbench.control.feedback import LqrController
from workbench.control.lqr import LqrDesign, StateFeedback, design_lqr
from workbench.control.mpc import build_mpc
from workbench.control.per_plane import design_per_plane
from workbench.control.requirements import Requirements
from workbench.control.tuner import TuneResult, tune_lqr
from workbench.models.base import Model
from workbench.models.planar import planar_model
from workbench.models.spatial import spatial_model
from workbench.numerics.memo import Memo
from workbench.sim.closed_loop import SimOptions
from workbench.sim.drive import with_motor
from workbench.sim.protocol import Controller
from workbench.study.schema import (LqrSpec, ModelSpec, NmpcSpec, PerPlaneLqrSpec, TunedLqrSpec,
                                    WeightsSpec)

__all__ = [
    "DesignedController",
    "build_model",
    "design_controller",
    "lqr_design",
    "requirements_for",
    "sim_options",
    "tune",
    "weights",
]

_STRUCTURES = Memo("model structures", max_entries=16)
_BUILDERS = {
    "planar": lambda friction, coordinates: planar_model(friction=friction, coordinates=coordinates),
    "spatial": lambda friction, coordinates: spatial_model(),
}


def build_model(spec: ModelSpec) -> Model:
    """The model of a model spec (compiled structure shared per process).

    One compiled structure per process and (kind, friction, coordinates); parameter values, slope
    and drive are swapped in with ``Model.with_values``, so sweeps never re-derive the model.
    With a ``drive`` (motor) section the rotor's reflected inertia n² J_r joins the wheel
    inertia and the drives are the motor's (:func:`workbench.sim.drive.with_motor`).
    """
    friction = spec.friction_model()
    key = (spec.kind, friction, spec.coordinates)
    base = _STRUCTURES.get(key, lambda: _BUILDERS[spec.kind](friction, spec.coordinates))
    model = base.with_values(spec.ballbot_params(), slope=math.radians(spec.slope_deg),
                             drive=spec.flat_drive())
    motor = spec.motor()
    return model if motor is None else with_motor(model, motor)


def sim_options(spec) -> SimOptions:
    """The SimOptions of a ``SimSpec`` (the torque limit is the model's drive)."""
    return spec.build()


@dataclass(frozen=True)
class DesignedController:
    """A designed controller with what the tables report about its design.

    Attributes
    ----------
    controller : Controller
    design : StateFeedback or None
        The linear gain, for controllers that are one (None for the MPC).
    cl_max_real_pole : float
        Largest real part of the closed-loop poles of the linear design [rad/s] (the MPC: of its
        terminal/fallback discrete LQR).
    gain : str
        The gain matrix as text (row-major, 6 significant digits); "" for the MPC.
    """

    controller: Controller
    design: StateFeedback | None
    cl_max_real_pole: float
    gain: str


def _gain_text(design: StateFeedback) -> str:
    return " ".join(f"{v:.6g}" for v in design.K.ravel())


def weights(spec: WeightsSpec, model: Model) -> tuple[np.ndarray, np.ndarray]:
    """Q, R of an ``lqr`` or ``nmpc`` spec: explicit diagonals or Bryson maxima."""
    if spec.q_diag is not None:
        return np.diag(spec.q_diag), np.diag(spec.r_diag)
    maxima = spec.bryson.maxima() if spec.bryson is not None else None
    # Bryson's Q and R depend on the maxima and the model's state names alone: a sweep's cases
    # share one pair (read-only, as the designs that hold them never change them).
    key = (maxima, model.state_names, model.integral_names, model.nu, spec.integral)
    return _BRYSON.get(key, lambda: _read_only(*bryson_weights(model, maxima,
                                                               integral=spec.integral)))


_BRYSON = Memo("Bryson weights", max_entries=64)


def _read_only(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    for array in arrays:
        array.flags.writeable = False
    return arrays


@functools.singledispatch
def lqr_design(spec, model: Model) -> LqrDesign:
    """The LQR design a ``kind: lqr`` or ``kind: lqr_tuned`` spec describes at this model.

    Raises
    ------
    ValueError
        For a spec without an LQR design, or a design that is impossible here.
    """
    raise ValueError(f"controller kind {spec.kind!r} has no LQR design")


@lqr_design.register
def _(spec: LqrSpec, model: Model) -> LqrDesign:
    Q, R = weights(spec, model)
    return design_lqr(model, Q=Q, R=R, integral=spec.integral, discrete_hz=spec.discrete_hz)


def tune(spec: TunedLqrSpec, model: Model) -> TuneResult:
    """Run the requirement-driven tuner a ``kind: lqr_tuned`` spec describes at this model."""
    return tune_lqr(model, spec.requirements.build(), spec.search_space(),
                    discrete_hz=spec.discrete_hz, sample_hz=spec.sample_hz)


@lqr_design.register
def _(spec: TunedLqrSpec, model: Model) -> LqrDesign:
    result = tune(spec, model)
    if result.best.design is None:
        raise ValueError(result.message)
    return result.best.design


def _linear(controller: LqrController) -> DesignedController:
    design = controller.design
    return DesignedController(controller, design, float(np.max(design.poles_s.real)),
                              _gain_text(design))


@functools.singledispatch
def design_controller(spec, model: Model) -> DesignedController:
    """Design the controller a controller spec describes at this model.

    Raises
    ------
    ValueError
        If the design is impossible here (no trim, no stabilizing Riccati solution, ...).
    """
    raise TypeError(f"no design for controller spec {type(spec).__name__}")


@design_controller.register(LqrSpec)
@design_controller.register(TunedLqrSpec)
def _(spec, model: Model) -> DesignedController:
    return _linear(LqrController(model, lqr_design(spec, model), spec.sample_hz))


@design_controller.register
def _(spec: PerPlaneLqrSpec, model: Model) -> DesignedController:
    maxima = spec.bryson.maxima() if spec.bryson is not None else None
    if model.name == "spatial":
        design = design_per_plane(model, maxima)
    else:
        Q, R = bryson_weights(model, maxima, integral=True)
        design = design_lqr(model, Q=Q, R=R, integral=True)
    return _linear(LqrController(model, design, spec.sample_hz))


@design_controller.register
def _(spec: NmpcSpec, model: Model) -> DesignedController:  # type: ignore[valid-type]
    Q, R = weights(spec, model)
    mpc = build_mpc(model, Q=Q, R=R, integral=spec.integral, config=spec.mpc_config())
    # No linear gain to judge by eigenvalues: linear criteria report "not applicable".
    return DesignedController(mpc, None, float(np.max(mpc.design.poles_s.real)), "")


def requirements_for(spec) -> Requirements:
    """The requirement set a controller is judged by (its own for lqr_tuned, else the thesis's)."""
    return spec.requirements.build() if isinstance(spec, TunedLqrSpec) else Requirements()
