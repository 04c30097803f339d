"""Study file schema (pydantic v2). Unknown keys are rejected everywhere; defaults live here only.

A study says which robot (``model``), which controllers, which scenarios, what to sweep, which
stability limits to find and how to execute. Units are SI unless the key says otherwise
(``slope_deg``). ``workbench schema`` prints the JSON Schema of :class:`StudyConfig`.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, create_model, field_validator, model_validator

from workbench.control.bryson import BrysonMaxima, bryson_field_names
from workbench.control.requirements import Requirements
from workbench.control.tuner import SearchSpace
from workbench.models.friction import FRICTION_MODES
from workbench.params import BallbotParams, param_names
from workbench.sim.closed_loop import COMPILE_MODES
from workbench.sim.scenarios import SCENARIO_KINDS

__all__ = [
    "StudyConfig",
    "ModelSpec",
    "LqrSpec",
    "TunedLqrSpec",
    "NmpcSpec",
    "PerPlaneLqrSpec",
    "ControllerSpec",
    "ScenarioSpec",
    "SweepSpec",
    "LimitSpec",
    "ExecutionSpec",
    "SimSpec",
    "CRITERIA",
]

CRITERIA = ("linear_stable", "upright", "settles", "meets_requirements")
# Sizes of each model kind, for checking explicit weights.
_DIMENSIONS = {"planar": (4, 1, 1), "spatial": (10, 3, 3)}  # (states, inputs, integral states)
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,79}$")


class Strict(BaseModel):
    """Base: unknown keys are errors, values are validated on assignment too."""

    model_config = ConfigDict(extra="forbid", frozen=True)


FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]


class ModelSpec(Strict):
    """The robot: model family, parameter overrides (BallbotParams field names), floor, motor."""

    kind: Literal["planar", "spatial"] = "planar"
    params: dict[str, FiniteFloat] = Field(default_factory=dict)
    slope_deg: Annotated[float, Field(gt=-90, lt=90, allow_inf_nan=False)] = 0.0
    friction: Literal[FRICTION_MODES] = "auto"  # type: ignore[valid-type]
    coordinates: Literal["absolute", "relative"] = "absolute"
    torque_limit_Nm: PositiveFloat = 30.0
    compare_planar: bool = False

    @model_validator(mode="after")
    def _spatial_limits(self) -> "ModelSpec":
        if self.kind == "spatial":
            frictional = [k for k in ("ball_body_damping", "rolling_resistance_f0",
                                      "rolling_resistance_f2", "static_friction_torque")
                          if self.params.get(k, 0.0) != 0.0]
            if frictional:
                raise ValueError(f"params: {', '.join(frictional)} are not modelled in the spatial "
                                 "model yet (must be 0)")
        elif self.compare_planar:
            raise ValueError("compare_planar: only for kind: spatial (it runs the planar twin)")
        return self

    @field_validator("params")
    @classmethod
    def _known_and_valid(cls, value: dict[str, float]) -> dict[str, float]:
        unknown = sorted(set(value) - set(param_names()))
        if unknown:
            raise ValueError(
                f"unknown parameter {', '.join(unknown)}; valid names: {', '.join(param_names())}"
            )
        BallbotParams(**value)  # raises ValueError naming the field
        return value

    def ballbot_params(self) -> BallbotParams:
        """The BallbotParams these overrides describe."""
        return BallbotParams(**self.params)


class BrysonSpec(Strict):
    """Bryson maxima; missing entries take the thesis defaults (see BrysonMaxima)."""

    theta_rad: PositiveFloat | None = None
    pitch_deg: PositiveFloat | None = None
    theta_dot_rad_s: PositiveFloat | None = None
    pitch_rate_deg_s: PositiveFloat | None = None
    theta_int_rad_times_s: PositiveFloat | None = None
    torque_Nm: PositiveFloat | None = None
    yaw_deg: PositiveFloat | None = None
    yaw_rate_deg_s: PositiveFloat | None = None
    yaw_int_deg_times_s: PositiveFloat | None = None

    def maxima(self) -> BrysonMaxima:
        """The BrysonMaxima with defaults filled in."""
        return BrysonMaxima().replace(**{k: v for k, v in self.model_dump().items() if v is not None})


assert set(BrysonSpec.model_fields) == set(bryson_field_names())


class LqrSpec(Strict):
    """LQR from Bryson maxima (``bryson``) or explicit diagonal weights (``q_diag`` + ``r_diag``)."""

    kind: Literal["lqr"]
    integral: bool = True
    bryson: BrysonSpec | None = None
    q_diag: list[Annotated[float, Field(ge=0, allow_inf_nan=False)]] | None = None
    r_diag: list[PositiveFloat] | None = None
    discrete_hz: PositiveFloat | None = None
    sample_hz: PositiveFloat = 100.0
    # "nominal": the gain is designed once at the study's own model section (before sweep
    # overrides) and kept at every sweep point — the gain a built robot carries; "case":
    # redesigned at each point.
    design_at: Literal["case", "nominal"] = "case"

    @model_validator(mode="after")
    def _one_weighting(self) -> "LqrSpec":
        if (self.q_diag is None) != (self.r_diag is None):
            raise ValueError("q_diag and r_diag go together")
        if self.q_diag is not None and self.bryson is not None:
            raise ValueError("give either bryson or q_diag/r_diag, not both")
        return self


class RequirementsSpec(Strict):
    """Requirement bounds (defaults: thesis 3.1.2, Table 7.1)."""

    max_pitch_overshoot_deg: PositiveFloat = Requirements.max_pitch_overshoot_deg
    settling_window_s: tuple[FiniteFloat, FiniteFloat] = Requirements.settling_window_s
    noise_frequency_hz: PositiveFloat = Requirements.noise_frequency_hz
    noise_attenuation: Annotated[float, Field(ge=0, lt=1)] = Requirements.noise_attenuation
    step_rates_rad_s: tuple[FiniteFloat, ...] = Requirements.step_rates_rad_s
    step_hold_s: PositiveFloat = Requirements.step_hold_s
    min_decay_rate_rad_s: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.0

    @model_validator(mode="after")
    def _check(self) -> "RequirementsSpec":
        Requirements(**self.model_dump())
        return self

    def requirements(self, torque_limit_Nm: float) -> Requirements:
        """Requirements with the motor limit of the model."""
        return Requirements(torque_limit_Nm=torque_limit_Nm, **self.model_dump())


class SearchSpec(Strict):
    """Tuner search effort (ranges keep their defaults; see SearchSpace)."""

    levels: Annotated[int, Field(ge=1, le=9)] = 3
    refine_rounds: Annotated[int, Field(ge=0, le=50)] = 8


class TunedLqrSpec(Strict):
    """Integral LQR whose weights the requirement-driven tuner picks at each design point."""

    kind: Literal["lqr_tuned"]
    requirements: RequirementsSpec = Field(default_factory=RequirementsSpec)
    search: SearchSpec = Field(default_factory=SearchSpec)
    discrete_hz: PositiveFloat | None = None
    sample_hz: PositiveFloat = 100.0

    def search_space(self, torque_limit_Nm: float) -> SearchSpace:
        """The tuner's search space."""
        return SearchSpace(levels=self.search.levels, refine_rounds=self.search.refine_rounds,
                           torque_Nm=torque_limit_Nm)


class NmpcSpec(Strict):
    """Nonlinear MPC (see workbench.control.mpc); weights as for ``lqr`` (Bryson or explicit)."""

    kind: Literal["nmpc"]
    integral: bool = True
    bryson: BrysonSpec | None = None
    q_diag: list[Annotated[float, Field(ge=0, allow_inf_nan=False)]] | None = None
    r_diag: list[PositiveFloat] | None = None
    horizon_s: PositiveFloat = 1.0
    dt_s: PositiveFloat = 0.02
    torque_limit_Nm: PositiveFloat | None = None
    tilt_limit_deg: Annotated[float, Field(gt=0, lt=90)] = 20.0
    tilt_penalty: PositiveFloat = 1e4
    tilt_constraint: Literal["soft", "hard"] = "soft"
    torque_rate_limit_Nm_s: PositiveFloat | None = None
    backend: Literal["rti", "rti_sparse", "ipopt"] = "rti"
    sqp_iterations: Annotated[int, Field(ge=1, le=20)] = 1

    @model_validator(mode="after")
    def _check(self) -> "NmpcSpec":
        if (self.q_diag is None) != (self.r_diag is None):
            raise ValueError("q_diag and r_diag go together")
        if self.q_diag is not None and self.bryson is not None:
            raise ValueError("give either bryson or q_diag/r_diag, not both")
        if not math.isfinite(self.horizon_s / self.dt_s):
            raise ValueError(f"horizon_s: {self.horizon_s:g} s in steps of dt_s = {self.dt_s:g} s "
                             "is not a finite number of steps")
        self.mpc_config(30.0)  # horizon covers >= 2 steps, ...
        return self

    def mpc_config(self, model_torque_limit_Nm: float):
        """The MpcConfig (torque limit defaults to the model's motor)."""
        from workbench.control.mpc import MpcConfig

        limit = self.torque_limit_Nm if self.torque_limit_Nm is not None else model_torque_limit_Nm
        return MpcConfig(
            horizon_s=self.horizon_s, dt_s=self.dt_s, torque_limit_Nm=limit,
            tilt_limit_deg=self.tilt_limit_deg, tilt_penalty=self.tilt_penalty,
            tilt_constraint=self.tilt_constraint, torque_rate_limit_Nm_s=self.torque_rate_limit_Nm_s,
            backend=self.backend, sqp_iterations=self.sqp_iterations,
        )


class PerPlaneLqrSpec(Strict):
    """The planar integral LQR (Bryson maxima) in each tilt plane plus a yaw loop, mapped to the
    wheels (3-D); on a planar model, the planar LQR itself."""

    kind: Literal["lqr_per_plane"]
    bryson: BrysonSpec | None = None
    sample_hz: PositiveFloat = 100.0


# New controller kinds join this union (discriminated by ``kind``).
ControllerSpec = Annotated[Union[LqrSpec, TunedLqrSpec, NmpcSpec, PerPlaneLqrSpec],
                           Field(discriminator="kind")]


def _scenario_spec(kind: str, cls: type) -> type[BaseModel]:
    """A pydantic model mirroring a scenario dataclass (same fields and defaults)."""
    fields: dict[str, Any] = {"kind": (Literal[kind], ...)}  # type: ignore[valid-type]
    for f in dataclasses.fields(cls):
        if f.name != "kind":
            annotation = FiniteFloat | None if f.default is None else FiniteFloat
            fields[f.name] = (annotation, f.default)

    def build(self):
        return cls(**{k: v for k, v in self.model_dump().items() if k != "kind"})

    def check(self):
        self.build()  # the dataclass validates its own values and names the field
        return self

    base = type(f"_{cls.__name__}Base", (Strict,), {"build": build, "__doc__": cls.__doc__})
    return create_model(
        f"{cls.__name__}Spec",
        __base__=base,
        __validators__={"check": model_validator(mode="after")(check)},
        **fields,
    )


_SCENARIO_SPECS = {kind: _scenario_spec(kind, cls) for kind, cls in SCENARIO_KINDS.items()}
ScenarioSpec = Annotated[Union[tuple(_SCENARIO_SPECS.values())], Field(discriminator="kind")]  # type: ignore[misc]


class RangeSpec(Strict):
    """Sampling ranges: dotted path -> [min, max]."""

    n: Annotated[int, Field(ge=1, le=1_000_000)]
    seed: Annotated[int, Field(ge=0)] = 0
    ranges: dict[str, tuple[FiniteFloat, FiniteFloat]]

    @field_validator("ranges")
    @classmethod
    def _ordered(cls, value):
        if not value:
            raise ValueError("needs at least one parameter")
        for path, (lo, hi) in value.items():
            if not lo <= hi:
                raise ValueError(f"{path}: range needs min <= max, got [{lo}, {hi}]")
        return value


class SweepSpec(Strict):
    """What to vary. The components combine as a product (grid × zip × random × lhs)."""

    grid: dict[str, list[FiniteFloat]] | None = None
    zip: dict[str, list[FiniteFloat]] | None = None
    random: RangeSpec | None = None
    lhs: RangeSpec | None = None

    @model_validator(mode="after")
    def _not_empty(self) -> "SweepSpec":
        parts = [self.grid, self.zip, self.random, self.lhs]
        if all(p is None for p in parts):
            raise ValueError("empty sweep: give grid, zip, random or lhs (or leave sweep out)")
        for name in ("grid", "zip"):
            values = getattr(self, name)
            if values is None:
                continue
            if not values:
                raise ValueError(f"{name}: needs at least one parameter")
            for path, points in values.items():
                if not points:
                    raise ValueError(f"{name}.{path}: empty list of values")
        if self.zip:
            lengths = {len(v) for v in self.zip.values()}
            if len(lengths) > 1:
                raise ValueError(f"zip: all lists need the same length, got {sorted(lengths)}")
        return self


class LimitSpec(Strict):
    """A stability limit to find by boundary search over one dotted parameter."""

    parameter: str
    range: tuple[FiniteFloat, FiniteFloat]
    criterion: Literal[CRITERIA]  # type: ignore[valid-type]
    gain: Literal["fixed", "retuned"] = "retuned"
    controller: str | None = None
    tolerance: PositiveFloat | None = None
    scan_points: Annotated[int, Field(ge=3, le=2001)] = 41
    scenarios: list[Annotated[int, Field(ge=0)]] | None = None  # indices; default: all

    @model_validator(mode="after")
    def _check(self) -> "LimitSpec":
        lo, hi = self.range
        if not lo < hi:
            raise ValueError(f"range: needs min < max, got [{lo}, {hi}]")
        if self.gain == "fixed" and self.parameter.startswith("controllers."):
            raise ValueError("gain: fixed cannot be combined with a controller parameter")
        return self

    @property
    def abs_tolerance(self) -> float:
        """Bracket width at which the search stops (default 1e-3 of the range)."""
        lo, hi = self.range
        return self.tolerance if self.tolerance is not None else 1e-3 * (hi - lo)


class SimSpec(Strict):
    """Closed-loop simulation settings (SimOptions, less the torque limit, which is the model's)."""

    dt_s: PositiveFloat = 1e-3
    fall_pitch_deg: Annotated[float, Field(gt=0, lt=180)] = 45.0
    compile: Literal[COMPILE_MODES] = "auto"  # type: ignore[valid-type]


class ExecutionSpec(Strict):
    """How to run the cases."""

    executor: Literal["local", "dask"] = "local"
    workers: Annotated[int, Field(ge=1, le=256)] = 1
    scheduler: str | None = None
    chunk_size: Annotated[int, Field(ge=1, le=10_000)] = 64
    trajectories: Literal["all", "none"] = "all"
    sim: SimSpec = Field(default_factory=SimSpec)


class RobustSpec(Strict):
    """LMI robust analysis of one LQR design over a parameter box (``robust.json``).

    ``box`` maps BallbotParams fields (or ``slope_deg``) to [low, high] bounds; the design is the
    named controller's at the study's own model section.
    """

    box: dict[str, tuple[FiniteFloat, FiniteFloat]]
    controller: str | None = None
    alpha_rad_s: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.0
    synthesis_alpha_rad_s: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.2
    grid_points: Annotated[int, Field(ge=2, le=5)] = 2
    simulate: bool = True
    trust_tilt_deg: PositiveFloat = 10.0
    trust_tilt_rate_deg_s: PositiveFloat = 120.0

    @field_validator("box")
    @classmethod
    def _axes(cls, value):
        allowed = (*param_names(), "slope_deg")
        if not value:
            raise ValueError("needs at least one axis")
        for name, (lo, hi) in value.items():
            if name not in allowed:
                raise ValueError(f"box.{name}: not one of {', '.join(allowed)}")
            if not lo < hi:
                raise ValueError(f"box.{name}: needs low < high, got [{lo}, {hi}]")
        return value


class AnalysisSpec(Strict):
    """Extra analyses written next to ``cases.csv`` (``linear.json``, ``robust.json``)."""

    linear: bool = False
    robust: RobustSpec | None = None


class StudyConfig(Strict):
    """A whole study."""

    name: str
    description: str = ""
    model: ModelSpec = Field(default_factory=ModelSpec)
    controllers: dict[str, ControllerSpec]
    scenarios: list[ScenarioSpec] = Field(default_factory=list)
    sweep: SweepSpec | None = None
    limits: list[LimitSpec] = Field(default_factory=list)
    execution: ExecutionSpec = Field(default_factory=ExecutionSpec)
    analysis: AnalysisSpec = Field(default_factory=AnalysisSpec)

    @field_validator("name")
    @classmethod
    def _safe_name(cls, value: str) -> str:
        # The name becomes a folder under results/: no separators, no "..", nothing hidden.
        if not _NAME.match(value) or ".." in value:
            raise ValueError(
                "must be 1-80 characters of letters, digits, '_', '-', '.', starting with a letter "
                "or digit, without '..' (it names the results folder)"
            )
        return value

    @field_validator("controllers")
    @classmethod
    def _some_controllers(cls, value):
        if not value:
            raise ValueError("needs at least one controller")
        for name in value:
            if not _NAME.match(name) or "." in name:
                raise ValueError(f"controller name {name!r}: letters, digits, '_' and '-' only")
        return value

    @model_validator(mode="after")
    def _cross_checks(self) -> "StudyConfig":
        nx, nu, n_int = _DIMENSIONS[self.model.kind]
        for name, spec in self.controllers.items():
            if getattr(spec, "q_diag", None) is None:
                continue
            n = nx + (n_int if spec.integral else 0)
            if len(spec.q_diag) != n:
                raise ValueError(
                    f"controllers.{name}.q_diag: needs {n} entries for the {self.model.kind} model "
                    f"({'with' if spec.integral else 'without'} integral action), got {len(spec.q_diag)}"
                )
            if len(spec.r_diag) != nu:
                raise ValueError(f"controllers.{name}.r_diag: needs {nu} entries, got {len(spec.r_diag)}")
        robust = self.analysis.robust
        if robust is not None:
            if self.model.kind != "planar":
                raise ValueError("analysis.robust: needs model.kind planar (the 3-D LMIs are not built)")
            lqrs = [n for n, c in self.controllers.items() if c.kind == "lqr" and c.integral]
            name = robust.controller or (lqrs[0] if lqrs else None)
            if name not in lqrs:
                raise ValueError(
                    f"analysis.robust.controller: {name!r} is not one of the integral `kind: lqr` "
                    f"controllers ({', '.join(lqrs) or 'none'})")
        for i, limit in enumerate(self.limits):
            if limit.controller is not None and limit.controller not in self.controllers:
                raise ValueError(
                    f"limits.{i}.controller: {limit.controller!r} is not one of "
                    f"{', '.join(self.controllers)}"
                )
            if limit.criterion != "linear_stable" and not self.scenarios:
                raise ValueError(f"limits.{i}.criterion: {limit.criterion} needs scenarios")
            for index in limit.scenarios or []:
                if index >= len(self.scenarios):
                    raise ValueError(
                        f"limits.{i}.scenarios: index {index} out of range "
                        f"(the study has {len(self.scenarios)} scenarios)"
                    )
        return self
