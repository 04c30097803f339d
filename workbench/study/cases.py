"""Expanding a study into cases: sweep point × controller × scenario, each with a stable id."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

from workbench.models.base import has_friction
from workbench.params import BallbotParams
from workbench.study.loader import apply_overrides
from workbench.study.schema import StudyConfig
from workbench.study.sweep import sweep_points

__all__ = ["Case", "expand", "case_id", "group_key"]


def case_id(resolved: dict) -> str:
    """Stable id: the first 16 hex digits of the SHA-256 of the canonical JSON of the case."""
    text = json.dumps(resolved, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Case:
    """One closed-loop run (or, in a study without scenarios, one linear design check).

    Attributes
    ----------
    case_id : str
    index : int
        Position in the expansion order (the order of ``cases.csv``).
    point : dict
        Swept values by dotted path.
    controller : str
        Controller name in the study.
    scenario_index : int or None
        Index into the study's scenarios (None: linear check only).
    resolved : dict
        Everything that determines the result: model, controller spec, scenario, simulation.
    """

    case_id: str
    index: int
    point: dict
    controller: str
    scenario_index: int | None
    resolved: dict = field(repr=False)


def expand(config: StudyConfig) -> list[Case]:
    """All cases of a study, in a deterministic order (points, then controllers, then scenarios)."""
    cases: list[Case] = []
    nominal_model = config.model_dump(mode="json")["model"]
    for point in sweep_points(config.sweep):
        at_point = apply_overrides(config, point) if point else config
        data = at_point.model_dump(mode="json")
        scenario_indices = list(range(len(at_point.scenarios))) or [None]
        for name in at_point.controllers:
            for s in scenario_indices:
                resolved = {
                    "model": data["model"],
                    "controller": {"name": name, **data["controllers"][name]},
                    "scenario": None if s is None else data["scenarios"][s],
                    "sim": data["execution"]["sim"],
                }
                if data["controllers"][name].get("design_at") == "nominal":
                    resolved["design_model"] = nominal_model  # gain fixed at the study's model
                cases.append(Case(case_id(resolved), len(cases), dict(point), name, s, resolved))
    return cases


_WEIGHT_KEYS = ("name", "bryson", "q_diag", "r_diag", "requirements", "search")


def group_key(case: Case) -> str:
    """Cases with equal keys can share one compiled, vectorized loop."""
    model = case.resolved["model"]
    params = model["params"]
    friction = model["friction"]
    if friction == "auto":
        friction = "stick_slip" if has_friction(BallbotParams(**params)) else "none"
    ctrl = case.resolved["controller"]
    key = {
        "model": [model["kind"], friction, model["coordinates"], model["torque_limit_Nm"]],
        # Everything but the weights fixes a controller's compiled structure.
        "controller": {k: v for k, v in ctrl.items() if k not in _WEIGHT_KEYS},
        "scenario": case.resolved["scenario"],
        "sim": case.resolved["sim"],
    }
    return json.dumps(key, sort_keys=True)
