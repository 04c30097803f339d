"""One LQR design checked against its requirements, through the same path as a study's cases.

``workbench lqr`` is this: a model spec and a controller spec (validated like a study's), the
design ``design_controller`` would make, then the requirement table (linear checks and the
nonlinear velocity steps).
"""

from __future__ import annotations

from dataclasses import dataclass

from workbench.control.lqr import LqrDesign
from workbench.control.requirements import RequirementResult, Requirements
from workbench.control.tuner import assess_designs
from workbench.models.base import Model
from workbench.sim.metrics import Metrics
from workbench.study.build import build_model, lqr_design, requirements_for, tune
from workbench.study.schema import LqrSpec, ModelSpec, TunedLqrSpec

__all__ = ["DesignCheck", "check_lqr"]


@dataclass(frozen=True)
class DesignCheck:
    """An LQR design and its requirement table.

    Attributes
    ----------
    model : Model
    design : LqrDesign
    results : tuple of RequirementResult
    steps : tuple of (float, Metrics)
        Metrics of each velocity step [rad/s] of the requirements.
    tuner_message : str or None
        The tuner's statement of its outcome (``lqr_tuned`` only).
    """

    model: Model
    design: LqrDesign
    results: tuple[RequirementResult, ...]
    steps: tuple[tuple[float, Metrics], ...]
    tuner_message: str | None = None

    @property
    def met(self) -> bool:
        """Every requirement passes."""
        return bool(self.results) and all(r.passed for r in self.results)


def check_lqr(model_spec: ModelSpec, spec: LqrSpec | TunedLqrSpec,
              requirements: Requirements | None = None) -> DesignCheck:
    """Design ``spec`` on ``model_spec``'s robot and check it.

    Parameters
    ----------
    requirements : Requirements, optional
        Default: the controller's own (``lqr_tuned``) or the thesis's.

    Raises
    ------
    ValueError
        If the design is impossible (bad weights, no trim, no stabilizing solution).
    """
    model = build_model(model_spec)
    if isinstance(spec, TunedLqrSpec):
        result = tune(spec, model)
        if result.best.design is None:
            raise ValueError(result.message)
        return DesignCheck(model, result.best.design, result.best.results,
                           result.best.step_metrics, result.message)
    design = lqr_design(spec, model)
    req = requirements_for(spec) if requirements is None else requirements
    ((results, steps),) = assess_designs(model, [design], req, sample_hz=spec.sample_hz)
    return DesignCheck(model, design, results, steps)
