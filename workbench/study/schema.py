"""Study file schema (pydantic v2). Unknown keys are rejected everywhere; defaults live here only.

A study says which robot (``model``), which controllers, which scenarios, what to sweep, which
stability limits to find and how to execute. Units are SI unless the key says otherwise
(``slope_deg``). ``workbench schema`` prints the JSON Schema of :class:`StudyConfig`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from typing import Annotated, Any, Literal, Union

from pydantic import (AfterValidator, BaseModel, ConfigDict, Field, create_model, field_validator,
                      model_serializer, model_validator)

from workbench.control.bryson import BrysonMaxima, bryson_field_names
from workbench.control.mpc.config import MpcConfig
from workbench.control.requirements import Requirements
from workbench.control.tuner import SearchSpace
from workbench.models import MODEL_KINDS, ModelLayout, model_layout
from workbench.models.friction import FRICTION_MODES, FrictionModel, resolve_friction
from workbench.params import BallbotParams, Drive, Motor, param_names
from workbench.sim.closed_loop import SimOptions
from workbench.sim.metrics import (DRIVE_METRIC_NAMES, MEASURED_METRIC_NAMES, METRIC_NAMES,
                                   SENSING_METRIC_NAMES)
from workbench.sim.scenarios import SCENARIO_KINDS
from workbench.sim.estimators import EstimatorConfig, Sensing
from workbench.sim.sensors import Encoder, Imu, Sensors
from workbench.sim.timing import LoopTiming
from workbench.study.paths import did_you_mean

__all__ = [
    "StudyConfig",
    "ModelSpec",
    "WeightsSpec",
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
    "MotorSpec",
    "TimingSpec",
    "SensorsSpec",
    "EstimatorSpec",
    "QuantitySpec",
    "ObjectiveSpec",
    "ConstraintSpec",
    "VariableSpec",
    "AlgorithmSpec",
    "OptimizeSpec",
    "DistributionSpec",
    "UncertaintySpec",
    "SensitivitySpec",
    "CRITERIA",
    "POINT_CRITERIA",
    "QUANTITY_METRICS",
    "DERIVED_QUANTITIES",
]

CRITERIA = ("linear_stable", "upright", "settles", "meets_requirements", "recoverable")
# What a design point is judged by in the optimize / uncertainty sections, from its cases' rows
# (see workbench.study.points): the linearization's stability with the controller's gain, no fall
# in any scenario, and no fall, failure or missed requirement in any scenario.
POINT_CRITERIA = ("linear_stable", "upright", "meets_requirements")
# Per-case numbers a quantity can read from a design point's rows (cases.csv columns): results
# only, never the measured solve times (a cached row and a fresh run would differ).
QUANTITY_METRICS = tuple(m for m in (*METRIC_NAMES, *DRIVE_METRIC_NAMES, *SENSING_METRIC_NAMES)
                         if m not in ("fell", "estimator_diverged", *MEASURED_METRIC_NAMES)) + (
                             "cl_max_real_pole", "physical_recovery_scale")
# Quantities of the robot's parameters alone.
DERIVED_QUANTITIES = ("total_mass_kg",)
_NAME_CHARS = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-.")


def _name_problem(name: str, *, dots: bool) -> str | None:
    """Why ``name`` is not a study name (``dots``) or a controller name, or None if it is one:
    ASCII letters, digits, ``_``, ``-`` (and ``.`` for a study, whose name becomes its results
    folder), 1-80 characters, starting with a letter or digit, no ``..``."""
    allowed = _NAME_CHARS if dots else _NAME_CHARS - {"."}
    for char in name:
        if char not in allowed:
            what = "a non-ASCII character" if ord(char) > 127 else "not allowed"
            return f"{char!r} (U+{ord(char):04X}) is {what}"
    if not name:
        return "it is empty"
    if not name[0].isalnum():
        return f"it starts with {name[0]!r}, not a letter or digit"
    if len(name) > 80:
        return f"it is {len(name)} characters long, more than 80"
    if ".." in name:
        return "it contains '..'"
    return None


class Strict(BaseModel):
    """Base: unknown keys are errors, values are validated on assignment too."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class OptionalSections(Strict):
    """A Strict model whose optional sections (``_SECTIONS``) are left out of its dump while
    unset, so that adding such a section to the schema changes no existing case id or stored
    configuration."""

    _SECTIONS: typing.ClassVar[tuple[str, ...]] = ()

    @model_serializer(mode="wrap")
    def _drop_unset_sections(self, handler):
        data = handler(self)
        for name in self._SECTIONS:
            if data.get(name, 0) is None:
                del data[name]
        return data


FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]


def _finite(hint):
    """The pydantic annotation of a dataclass field's type hint: every float finite, inside
    Optional, Annotated (whose bounds pydantic reads) and tuples alike."""
    if hint is float:
        return FiniteFloat
    origin = typing.get_origin(hint)
    if origin is Annotated:
        return Annotated[(_finite(hint.__origin__), *hint.__metadata__)]
    if origin in (Union, types.UnionType):
        return Union[tuple(_finite(a) for a in typing.get_args(hint))]
    if origin is tuple:
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple[_finite(args[0]), ...]
        return tuple[tuple(_finite(a) for a in args)]
    return hint


def dataclass_fields(cls: type, *, exclude: tuple[str, ...] = ()) -> dict[str, Any]:
    """pydantic field definitions mirroring a dataclass: same names, types, bounds and defaults.

    The dataclass is the one place where a setting, its bounds (``annotated_types`` metadata) and
    its default are declared; the schema reads them from there.
    """
    hints = typing.get_type_hints(cls, include_extras=True)
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.name in exclude or not f.init:
            continue
        default = ... if f.default is dataclasses.MISSING else f.default  # ...: required
        fields[f.name] = (_finite(hints[f.name]), default)
    return fields


def _dataclass_spec(cls: type, name: str, *, base: type[BaseModel] = None,
                    kind: str | None = None, exclude: tuple[str, ...] = ()) -> type[BaseModel]:
    """A Strict pydantic model of a dataclass's fields whose ``build()`` returns the dataclass.

    Its validator builds the dataclass, so checks that span fields (and their messages, which
    name the field) are the dataclass's own.
    """
    fields = dataclass_fields(cls, exclude=exclude)
    own = [k for k in fields]
    if kind is not None:
        fields = {"kind": (Literal[kind], ...), **fields}  # type: ignore[valid-type]

    def build(self, **extra):
        return cls(**{k: getattr(self, k) for k in own}, **extra)

    def check(self):
        self.build()
        return self

    parent = type(f"_{name}Base", (base or Strict,), {"build": build, "__doc__": cls.__doc__})
    return create_model(name, __base__=parent,
                        __validators__={"check": model_validator(mode="after")(check)}, **fields)


MotorSpec = _dataclass_spec(Motor, "MotorSpec")
MotorSpec.__doc__ = ("A DC motor, gearbox and supply per drive (workbench.params.Motor): the motor "
                     "constants, current limit, gear ratio and supply voltage are required.")

TimingSpec = _dataclass_spec(LoopTiming, "TimingSpec")
TimingSpec.__doc__ = ("Delays between sampling the state and the torque it leads to "
                      "(workbench.sim.timing.LoopTiming) [s].")


ImuSpec = _dataclass_spec(Imu, "ImuSpec")
ImuSpec.__doc__ = "IMU: rate, noise densities, biases and bias walks, mounting height (SI units)."
EncoderSpec = _dataclass_spec(Encoder, "EncoderSpec")
EncoderSpec.__doc__ = "Drive encoders: counts per turn of the motor shaft (of the wheel without a motor)."


class SensorsSpec(Strict):
    """What the robot measures (planar or 3-D): an IMU and the drive encoders; ``seed`` of the
    noise (every controller at one sweep point and scenario sees the same noise)."""

    imu: ImuSpec = Field(default_factory=ImuSpec)  # type: ignore[valid-type]
    encoder: EncoderSpec = Field(default_factory=EncoderSpec)  # type: ignore[valid-type]
    seed: Annotated[int, Field(ge=0)] = 0

    def build(self) -> Sensors:
        """The Sensors record."""
        return Sensors(self.imu.build(), self.encoder.build(), self.seed)


def build_sensing(sensors: "SensorsSpec | None", estimator, seed: int | None = None
                  ) -> Sensing | None:
    """The Sensing of a sensors and an estimator section (None with no estimator or
    ``kind: none``: the controllers see the true state); ``seed`` None: the sensors' own."""
    if estimator is None or estimator.kind == "none":
        return None
    built = sensors.build() if sensors is not None else Sensors()
    return Sensing(built, estimator.build(), built.seed if seed is None else seed)


EstimatorSpec = _dataclass_spec(EstimatorConfig, "EstimatorSpec")
EstimatorSpec.__doc__ = ("The estimator the controllers act through: none (the true state), "
                         "complementary (tilt filter) or kalman (steady_state or extended).")


class ModelSpec(OptionalSections):
    """The robot: model family, parameter overrides (BallbotParams field names), floor, motor.

    ``torque_limit_Nm`` is the flat drive limit; with ``drive`` (a motor per input) the loop
    saturates on the motor's torque–speed envelope instead and the flat limit is not used.
    """

    _SECTIONS = ("drive",)

    kind: Literal[MODEL_KINDS] = "planar"  # type: ignore[valid-type]
    params: dict[str, FiniteFloat] = Field(default_factory=dict)
    slope_deg: Annotated[float, Field(gt=-90, lt=90, allow_inf_nan=False)] = 0.0
    friction: Literal[FRICTION_MODES] = "auto"  # type: ignore[valid-type]
    coordinates: Literal["absolute", "relative"] = "absolute"
    torque_limit_Nm: PositiveFloat = Drive.torque_limit_Nm
    compare_planar: bool = False
    drive: MotorSpec | None = None  # type: ignore[valid-type]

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
            named = ", ".join(f"{name}{did_you_mean(name, param_names())}" for name in unknown)
            raise ValueError(f"unknown parameter {named}; valid names: {', '.join(param_names())}")
        _ballbot_params(_params_key(value))  # raises ValueError naming the field
        return value

    def ballbot_params(self) -> BallbotParams:
        """The BallbotParams these overrides describe."""
        return self.resolved_params

    @functools.cached_property
    def resolved_params(self) -> BallbotParams:
        """:meth:`ballbot_params`, made once per spec (a frozen record; a sweep asks for it
        several times per case: grouping, building, checking)."""
        return _ballbot_params(_params_key(self.params))

    def flat_drive(self) -> Drive:
        """The flat torque limit of the drives (without the motor; see ``build_model``)."""
        return Drive(torque_limit_Nm=self.torque_limit_Nm)

    def motor(self) -> Motor | None:
        """The motor of every drive, or None."""
        return None if self.drive is None else self.drive.build()

    def friction_model(self) -> FrictionModel:
        """The concrete friction form (``auto`` resolved; the 3-D model has none)."""
        if self.kind == "spatial":
            return FrictionModel("none")
        return resolve_friction(self.friction, self.ballbot_params())

    def layout(self) -> ModelLayout:
        """State, input and integral names of this model (its sizes)."""
        return model_layout(self.kind, self.coordinates)


def _params_key(params: dict[str, float]) -> tuple:
    # The type too: 1 and True are equal keys, and only one of them is a valid number.
    return tuple(sorted((name, type(value), value) for name, value in params.items()))


@functools.lru_cache(maxsize=16_384)
def _ballbot_params(key: tuple) -> BallbotParams:
    """BallbotParams of a spec's overrides, made once for the validator and the spec's
    ``resolved_params`` (a sweep validates every point's model in the main process when the
    study is loaded, again when its cases are made, and where its case runs; a frozen record,
    so shared). An invalid one raises (never cached). The cache holds the points of a sweep
    of the size the run keeps in memory (10 000 cases), so that making the cases finds the
    records the loading made; the kept cases hold them anyway."""
    return BallbotParams(**{name: value for name, _, value in key})


BrysonSpec = create_model(
    "BrysonSpec", __base__=Strict, __doc__="Bryson maxima; missing entries take the thesis "
    "defaults (see BrysonMaxima).",
    **{name: (PositiveFloat | None, None) for name in bryson_field_names()},
)


def _bryson_maxima(self) -> BrysonMaxima:
    """The BrysonMaxima with defaults filled in."""
    return _maxima_of(tuple((name, value) for name in bryson_field_names()
                            if (value := getattr(self, name)) is not None))


@functools.lru_cache(maxsize=256)
def _maxima_of(given: tuple[tuple[str, float], ...]) -> BrysonMaxima:
    # A frozen record, made once per set of values: a sweep designs every case's controller
    # from the same spec.
    return BrysonMaxima().replace(**dict(given))


BrysonSpec.maxima = _bryson_maxima


class WeightsSpec(Strict):
    """LQR-type weights: Bryson maxima (``bryson``) or explicit diagonals (``q_diag`` +
    ``r_diag``), with or without integral action. Shared by ``lqr`` and ``nmpc``."""

    kind: str  # each controller kind narrows it to its own literal (and keeps it first)
    integral: bool = True
    bryson: BrysonSpec | None = None  # type: ignore[valid-type]
    q_diag: list[Annotated[float, Field(ge=0, allow_inf_nan=False)]] | None = None
    r_diag: list[PositiveFloat] | None = None

    @model_validator(mode="after")
    def _one_weighting(self) -> "WeightsSpec":
        if (self.q_diag is None) != (self.r_diag is None):
            raise ValueError("q_diag and r_diag go together")
        if self.q_diag is not None and self.bryson is not None:
            raise ValueError("give either bryson or q_diag/r_diag, not both")
        return self

    def check_sizes(self, layout: ModelLayout) -> None:
        """Explicit diagonals against the model's sizes.

        Raises
        ------
        ValueError
            ``q_diag: needs N entries ...`` or ``r_diag: ...``.
        """
        if self.q_diag is None:
            return
        n = layout.nx + (len(layout.integral_names) if self.integral else 0)
        if len(self.q_diag) != n:
            raise ValueError(
                f"q_diag: needs {n} entries for this model ({'with' if self.integral else 'without'} "
                f"integral action: {', '.join(layout.state_names + (layout.integral_names if self.integral else ()))}), "
                f"got {len(self.q_diag)}")
        if len(self.r_diag) != layout.nu:
            raise ValueError(f"r_diag: needs {layout.nu} entries, got {len(self.r_diag)}")


class LqrSpec(WeightsSpec):
    """LQR from Bryson maxima (``bryson``) or explicit diagonal weights (``q_diag`` + ``r_diag``)."""

    kind: Literal["lqr"]
    discrete_hz: PositiveFloat | None = None
    sample_hz: PositiveFloat = 100.0
    # "nominal": the gain is designed once at the study's own model section (before sweep
    # overrides) and kept at every sweep point — the gain a built robot carries; "case":
    # redesigned at each point.
    design_at: Literal["case", "nominal"] = "case"


RequirementsSpec = _dataclass_spec(Requirements, "RequirementsSpec")
RequirementsSpec.__doc__ = "Requirement bounds (defaults: thesis 3.1.2, Table 7.1)."


class SearchSpec(Strict):
    """Tuner search effort (ranges keep their defaults; see SearchSpace)."""

    levels: Annotated[int, Field(ge=1, le=9)] = 3
    refine_rounds: Annotated[int, Field(ge=0, le=50)] = 8


class TunedLqrSpec(Strict):
    """Integral LQR whose weights the requirement-driven tuner picks at each design point."""

    kind: Literal["lqr_tuned"]
    requirements: RequirementsSpec = Field(default_factory=RequirementsSpec)  # type: ignore[valid-type]
    search: SearchSpec = Field(default_factory=SearchSpec)
    discrete_hz: PositiveFloat | None = None
    sample_hz: PositiveFloat = 100.0

    def search_space(self) -> SearchSpace:
        """The tuner's search space (its torque maximum is the model's drive limit)."""
        return SearchSpace(levels=self.search.levels, refine_rounds=self.search.refine_rounds)


NmpcSpec = _dataclass_spec(MpcConfig, "NmpcSpec", base=WeightsSpec, kind="nmpc")
NmpcSpec.__doc__ = ("Nonlinear MPC (see workbench.control.mpc); weights as for ``lqr`` (Bryson "
                    "or explicit); the MPC settings, their bounds and defaults are MpcConfig's "
                    "(a missing ``torque_limit_Nm`` is the model's).")


def _mpc_config(self) -> MpcConfig:
    """The MpcConfig of this spec."""
    return self.build()


NmpcSpec.mpc_config = _mpc_config


class PerPlaneLqrSpec(Strict):
    """The planar integral LQR (Bryson maxima) in each tilt plane plus a yaw loop, mapped to the
    wheels (3-D); on a planar model, the planar LQR itself."""

    kind: Literal["lqr_per_plane"]
    bryson: BrysonSpec | None = None  # type: ignore[valid-type]
    sample_hz: PositiveFloat = 100.0


def _controller_name(name: str) -> str:
    problem = _name_problem(name, dots=False)
    if problem is not None:
        raise ValueError(f"{name!r} is not a controller name: {problem}; a controller name is 1-80 "
                         "ASCII letters, digits, '_' or '-', starting with a letter or digit")
    return name


# Checked as a key, so that an error names ``controllers.<the name>`` and its line.
ControllerName = Annotated[str, AfterValidator(_controller_name)]

# New controller kinds join this union (discriminated by ``kind``).
ControllerSpec = Annotated[Union[LqrSpec, TunedLqrSpec, NmpcSpec, PerPlaneLqrSpec],  # type: ignore[valid-type]
                           Field(discriminator="kind")]

_SCENARIO_SPECS = {kind: _dataclass_spec(cls, f"{cls.__name__}Spec", kind=kind)
                   for kind, cls in SCENARIO_KINDS.items()}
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
    # ``recoverable`` only: horizon of the recovery OCP (checked against twice it at the limit).
    recovery_horizon_s: PositiveFloat = 3.0

    @model_validator(mode="after")
    def _check(self) -> "LimitSpec":
        lo, hi = self.range
        if not lo < hi:
            raise ValueError(f"range: needs min < max, got [{lo}, {hi}]")
        if self.gain == "fixed" and self.parameter.startswith("controllers."):
            raise ValueError("gain: fixed cannot be combined with a controller parameter")
        if not math.isfinite(hi - lo):
            raise ValueError(f"range: [{lo:g}, {hi:g}] is wider than a float can hold")
        if self.tolerance is not None and self.tolerance < 1e-12 * max(hi - lo, abs(lo), abs(hi)):
            # Below the spacing of floats across the range a bisection cannot halve the bracket
            # any more and would never reach the tolerance.
            raise ValueError(f"tolerance: {self.tolerance:g} is below the resolution of the range "
                             f"[{lo:g}, {hi:g}]; give at least "
                             f"{1e-12 * max(hi - lo, abs(lo), abs(hi)):.3g}")
        if self.criterion == "recoverable" and self.controller is not None:
            raise ValueError("controller: the recoverable criterion is the robot's (any torque "
                             "sequence within the drive's limits), not a controller's; leave it out")
        return self

    @property
    def abs_tolerance(self) -> float:
        """Bracket width at which the search stops (default 1e-3 of the range)."""
        lo, hi = self.range
        return self.tolerance if self.tolerance is not None else 1e-3 * (hi - lo)


SimSpec = _dataclass_spec(SimOptions, "SimSpec", exclude=("batch_threads",))
SimSpec.__doc__ = ("Closed-loop simulation settings: SimOptions's fields, bounds and defaults "
                   "(the torque limit is the model's drive; threads are the executor's).")


class ExecutionSpec(Strict):
    """How to run the cases, and what of them is kept on disk.

    ``trajectories``: ``report`` (default) keeps the sampled trajectories the report draws — every
    case at the first design point, the cases at each swept axis's extremes, and up to
    ``failure_trajectories`` falls or missed requirements, first in expansion order — at
    ``trajectory_rate_Hz``; ``all`` keeps every case's; ``none`` keeps none. Summary metrics of
    every case are always kept. ``disk_budget_MB`` refuses a run whose estimated output is
    larger, before any case runs. ``tables``: ``auto`` writes ``cases.csv`` and, from 10 000
    cases on, also ``cases.parquet`` (which the report then reads).
    """

    executor: Literal["local", "dask"] = "local"
    workers: Annotated[int, Field(ge=1, le=256)] = 1
    scheduler: str | None = None
    chunk_size: Annotated[int, Field(ge=1, le=10_000)] = 64
    trajectories: Literal["report", "all", "none"] = "report"
    trajectory_rate_Hz: PositiveFloat | None = 50.0
    failure_trajectories: Annotated[int, Field(ge=0, le=100_000)] = 10
    disk_budget_MB: PositiveFloat = 2000.0
    tables: Literal["auto", "csv", "parquet", "csv+parquet"] = "auto"
    sim: SimSpec = Field(default_factory=SimSpec)  # type: ignore[valid-type]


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
                raise ValueError(f"box.{name}: not one of {', '.join(allowed)}"
                                 f"{did_you_mean(name, allowed)}")
            if not lo < hi:
                raise ValueError(f"box.{name}: needs low < high, got [{lo}, {hi}]")
        return value


class NoiseSpec(Strict):
    """The pitch-sensor noise requirement measured on the nonlinear loop (``noise.json``; see
    ``workbench.control.noise_response``): the loop at ``sample_hz`` with white pitch noise of
    ``noise_deg_rms`` for ``duration_s``."""

    sample_hz: PositiveFloat = 1000.0
    noise_deg_rms: PositiveFloat = 0.05
    duration_s: Annotated[float, Field(gt=1, le=600, allow_inf_nan=False)] = 40.0
    seed: Annotated[int, Field(ge=0)] = 0


class AnalysisSpec(OptionalSections):
    """Extra analyses written next to ``cases.csv`` (``linear.json``, ``robust.json``,
    ``noise.json``), and ``recoverable``: per case, whether any torque sequence within the
    drive's limits brings the robot from the scenario's initial state back to balance (columns
    ``physical_recovery_scale``, ``physically_recoverable``; see
    ``workbench.control.recoverable``)."""

    _SECTIONS = ("noise",)

    linear: bool = False
    robust: RobustSpec | None = None
    recoverable: bool = False
    noise: NoiseSpec | None = None


def _at_least_one(field: str, what: str):
    """A field validator refusing an empty ``field`` with "needs at least one <what>"."""
    def check(cls, value):
        if not value:
            raise ValueError(f"needs at least one {what}")
        return value

    return field_validator(field)(classmethod(check))


class QuantitySpec(Strict):
    """A number per design point: exactly one of

    ``metric``
        a per-case metric (a ``cases.csv`` column, e.g. ``peak_torque_Nm``) of ``controller``'s
        runs in ``scenarios`` (indices; default all), combined by ``aggregate``;
    ``parameter``
        the value of a dotted path at the point (e.g. ``model.params.body_mass``);
    ``limit``
        the stability limit ``limits[limit]`` searched again at the point (its first crossing;
        for ``controller``'s gain);
    ``derived``
        a quantity of the robot's parameters: ``total_mass_kg`` (body + ball + wheels).
    """

    metric: str | None = None
    parameter: str | None = None
    limit: Annotated[int, Field(ge=0)] | None = None
    derived: Literal[DERIVED_QUANTITIES] | None = None  # type: ignore[valid-type]
    controller: str | None = None
    scenarios: list[Annotated[int, Field(ge=0)]] | None = None
    aggregate: Literal["max", "min", "mean"] = "max"

    @model_validator(mode="after")
    def _one_source(self) -> "QuantitySpec":
        given = [k for k in ("metric", "parameter", "limit", "derived") if getattr(self, k) is not None]
        if len(given) != 1 and not self._may_be_empty():
            raise ValueError("give exactly one of metric, parameter, limit or derived"
                             + (f" (got {', '.join(given)})" if given else ""))
        if self.metric is not None and self.metric not in QUANTITY_METRICS:
            raise ValueError(f"metric: {self.metric!r} is not one of {', '.join(QUANTITY_METRICS)}"
                             f"{did_you_mean(self.metric, QUANTITY_METRICS)}")
        return self

    def _may_be_empty(self) -> bool:
        return False

    @property
    def has_quantity(self) -> bool:
        """Whether a quantity is named (a constraint may name a criterion instead)."""
        return any(getattr(self, k) is not None for k in ("metric", "parameter", "limit", "derived"))

    @property
    def label(self) -> str:
        """A short human name, e.g. ``max peak_torque_Nm (lqr)`` or ``model.params.body_mass``."""
        if self.metric is not None:
            where = self.controller or ""
            if self.scenarios is not None:
                where += f"{', ' if where else ''}scenarios {', '.join(map(str, self.scenarios))}"
            return f"{self.aggregate} {self.metric}" + (f" ({where})" if where else "")
        if self.parameter is not None:
            return self.parameter
        if self.limit is not None:
            return f"limit {self.limit}" + (f" ({self.controller})" if self.controller else "")
        return str(self.derived)


class ObjectiveSpec(QuantitySpec):
    """A quantity to ``minimize`` or ``maximize``."""

    sense: Literal["minimize", "maximize"] = "minimize"


class ConstraintSpec(QuantitySpec):
    """What a design must satisfy: a ``criterion`` of ``POINT_CRITERIA`` for ``controller`` (every
    controller when left out) in every scenario, or a quantity with ``max`` and/or ``min``."""

    criterion: Literal[POINT_CRITERIA] | None = None  # type: ignore[valid-type]
    max: FiniteFloat | None = None
    min: FiniteFloat | None = None

    def _may_be_empty(self) -> bool:
        return self.criterion is not None and not self.has_quantity

    @model_validator(mode="after")
    def _criterion_or_bound(self) -> "ConstraintSpec":
        if self.criterion is not None:
            if self.has_quantity or self.max is not None or self.min is not None:
                raise ValueError("give either a criterion or a quantity with max/min, not both")
            return self
        if self.max is None and self.min is None:
            raise ValueError("a quantity constraint needs max, min or both")
        if self.max is not None and self.min is not None and not self.min <= self.max:
            raise ValueError(f"needs min <= max, got min {self.min} and max {self.max}")
        return self

    @property
    def label(self) -> str:
        if self.criterion is not None:
            return self.criterion + (f" ({self.controller})" if self.controller else "")
        bounds = []
        if self.min is not None:
            bounds.append(f">= {self.min:g}")
        if self.max is not None:
            bounds.append(f"<= {self.max:g}")
        return f"{QuantitySpec.label.fget(self)} {' and '.join(bounds)}"


class VariableSpec(Strict):
    """A design variable: a continuous ``range`` [min, max] or a list of ``choices``."""

    range: tuple[FiniteFloat, FiniteFloat] | None = None
    choices: list[FiniteFloat] | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> "VariableSpec":
        if (self.range is None) == (self.choices is None):
            raise ValueError("give either range: [min, max] or choices: [...]")
        if self.range is not None and not self.range[0] < self.range[1]:
            raise ValueError(f"range: needs min < max, got [{self.range[0]}, {self.range[1]}] "
                             "(an empty range; use choices for a fixed value)")
        if self.choices is not None:
            if not self.choices:
                raise ValueError("choices: needs at least one value")
            if len(set(self.choices)) != len(self.choices):
                raise ValueError("choices: values must differ")
        return self

    def values_to_check(self) -> list[float]:
        """The values whose validity decides every value of the variable (a range's ends)."""
        return list(self.range) if self.range is not None else list(self.choices)


class AlgorithmSpec(Strict):
    """The optimizer: ``differential_evolution`` (scipy; one objective) or ``nsga2`` (pymoo;
    one or more objectives, a Pareto set). Default: the first for one objective, else the second.
    At most ``population`` × (``generations`` + 1) designs are evaluated."""

    kind: Literal["differential_evolution", "nsga2"] | None = None
    population: Annotated[int, Field(ge=5, le=2000)] = 16  # scipy's DE needs at least 5
    generations: Annotated[int, Field(ge=1, le=10_000)] = 20


class OptimizeSpec(Strict):
    """Design optimization over study parameters (``optimize.json``).

    Each design is the study at the variables' values; its cases (every controller × scenario)
    run through the ordinary case pipeline. The best design (one objective) or the Pareto set
    (several) is re-run at the end (``verification``). ``choose`` picks the design the rest of the
    study (``uncertainty.at: optimum``) and the report use from a Pareto set: the member nearest
    the ideal point with each objective scaled to [0, 1] over the set.
    """

    variables: dict[str, VariableSpec]
    objectives: list[ObjectiveSpec]
    constraints: list[ConstraintSpec] = Field(default_factory=list)
    algorithm: AlgorithmSpec = Field(default_factory=AlgorithmSpec)
    seed: Annotated[int, Field(ge=0)] = 0
    choose: Literal["compromise"] = "compromise"

    _some_variables = _at_least_one("variables", "design variable")
    _some_objectives = _at_least_one("objectives", "objective")

    @model_validator(mode="after")
    def _algorithm_fits(self) -> "OptimizeSpec":
        if self.algorithm.kind == "differential_evolution" and len(self.objectives) > 1:
            raise ValueError(f"algorithm.kind: differential_evolution takes one objective, got "
                             f"{len(self.objectives)}; use nsga2 for a Pareto front")
        return self

    @property
    def algorithm_kind(self) -> str:
        """The algorithm, default resolved."""
        if self.algorithm.kind is not None:
            return self.algorithm.kind
        return "differential_evolution" if len(self.objectives) == 1 else "nsga2"


class _Distribution(Strict):
    """Base of the distributions: ``relative`` draws a factor on the design's own value."""

    relative: bool = False


class _Bounded(_Distribution):
    """A distribution on [low, high], which must hold some support."""

    low: FiniteFloat
    high: FiniteFloat

    @model_validator(mode="after")
    def _support(self) -> "_Bounded":
        if not self.low < self.high:
            raise ValueError(f"no support: needs low < high, got [{self.low}, {self.high}]")
        return self


class UniformSpec(_Bounded):
    """Uniform on [low, high]."""

    distribution: Literal["uniform"]


class NormalSpec(_Distribution):
    """Normal with ``mean`` and standard deviation ``std`` > 0."""

    distribution: Literal["normal"]
    mean: FiniteFloat
    std: Annotated[float, Field(gt=0, allow_inf_nan=False)]


class TruncatedNormalSpec(_Bounded):
    """A normal (``mean``, ``std``) restricted to [low, high]."""

    distribution: Literal["truncated_normal"]
    mean: FiniteFloat
    std: Annotated[float, Field(gt=0, allow_inf_nan=False)]


class LognormalSpec(_Distribution):
    """Lognormal: ln X normal with median ``median`` > 0 and standard deviation ``sigma`` > 0."""

    distribution: Literal["lognormal"]
    median: Annotated[float, Field(gt=0, allow_inf_nan=False)]
    sigma: Annotated[float, Field(gt=0, allow_inf_nan=False)]


DistributionSpec = Annotated[Union[UniformSpec, NormalSpec, TruncatedNormalSpec, LognormalSpec],
                             Field(discriminator="distribution")]


class UncertaintySpec(Strict):
    """Monte Carlo over uncertain parameters (``uncertainty.json``): independent distributions,
    ``samples`` draws (seeded), at the nominal design, at every sweep point, or at the design
    ``optimize`` chose. Per controller and criterion the probability with a Wilson 95 % interval,
    quantiles of ``metrics`` and a convergence record."""

    parameters: dict[str, DistributionSpec]  # type: ignore[valid-type]
    samples: Annotated[int, Field(ge=1, le=1_000_000)] = 1000
    seed: Annotated[int, Field(ge=0)] = 0
    at: Literal["nominal", "sweep", "optimum"] = "nominal"
    metrics: list[Literal[QUANTITY_METRICS]] = Field(  # type: ignore[valid-type]
        default_factory=lambda: ["max_pitch_deg", "peak_torque_Nm"])

    _some_parameters = _at_least_one("parameters", "uncertain parameter")


class SensitivitySpec(Strict):
    """Global sensitivity of ``metrics`` to parameter ``ranges`` (``sensitivity.json``), through
    SALib: Sobol first-order and total indices from Saltelli sampling (``samples`` base points,
    a power of two; samples × (parameters + 2) runs) and/or Morris screening (``samples``
    trajectories of parameters + 1 runs), with bootstrap intervals at ``confidence``."""

    ranges: dict[str, tuple[FiniteFloat, FiniteFloat]]
    metrics: list[QuantitySpec]
    methods: list[Literal["sobol", "morris"]] = Field(default_factory=lambda: ["sobol"])
    samples: Annotated[int, Field(ge=2, le=1_048_576)] = 256
    seed: Annotated[int, Field(ge=0)] = 0
    resamples: Annotated[int, Field(ge=10, le=100_000)] = 1000
    confidence: Annotated[float, Field(gt=0.5, lt=1.0)] = 0.95
    morris_levels: Annotated[int, Field(ge=2, le=20)] = 4

    @field_validator("ranges")
    @classmethod
    def _ordered(cls, value):
        if not value:
            raise ValueError("needs at least one parameter")
        for path, (lo, hi) in value.items():
            if not lo < hi:
                raise ValueError(f"{path}: empty range, needs min < max, got [{lo}, {hi}]")
        return value

    @field_validator("metrics")
    @classmethod
    def _some_metrics(cls, value):
        if not value:
            raise ValueError("needs at least one metric")
        for i, quantity in enumerate(value):
            if quantity.limit is not None:
                raise ValueError(f"{i}: a limit is not a sensitivity metric (searching it at "
                                 "every sample is too costly); use metric, parameter or derived")
        return value

    @field_validator("methods")
    @classmethod
    def _some_methods(cls, value):
        if not value:
            raise ValueError("needs at least one method (sobol, morris)")
        if len(set(value)) != len(value):
            raise ValueError("each method once")
        return value

    @model_validator(mode="after")
    def _power_of_two(self) -> "SensitivitySpec":
        n = self.samples
        if "sobol" in self.methods and n & (n - 1):
            raise ValueError(f"samples: Saltelli's sequence needs a power of two, got {n} "
                             f"(e.g. {1 << (n.bit_length() - 1)} or {1 << n.bit_length()})")
        return self


class StudyConfig(OptionalSections):
    """A whole study."""

    _SECTIONS = ("timing", "sensors", "estimator", "optimize", "uncertainty", "sensitivity")

    name: str
    description: str = ""
    model: ModelSpec = Field(default_factory=ModelSpec)
    controllers: dict[ControllerName, ControllerSpec]
    scenarios: list[ScenarioSpec] = Field(default_factory=list)
    sweep: SweepSpec | None = None
    limits: list[LimitSpec] = Field(default_factory=list)
    execution: ExecutionSpec = Field(default_factory=ExecutionSpec)
    analysis: AnalysisSpec = Field(default_factory=AnalysisSpec)
    timing: TimingSpec | None = None  # type: ignore[valid-type]
    sensors: SensorsSpec | None = None
    estimator: EstimatorSpec | None = None  # type: ignore[valid-type]
    optimize: OptimizeSpec | None = None
    uncertainty: UncertaintySpec | None = None
    sensitivity: SensitivitySpec | None = None

    def loop_timing(self) -> LoopTiming | None:
        """The delays of the loop (None: none)."""
        return None if self.timing is None else self.timing.build()

    def sensing(self) -> Sensing | None:
        """The study's sensors and estimator, noise from the sensors' own seed (None: the
        controllers see the true state)."""
        return build_sensing(self.sensors, self.estimator)

    @model_validator(mode="after")
    def _sensing(self) -> "StudyConfig":
        estimating = self.estimator is not None and self.estimator.kind != "none"
        if self.sensors is not None and not estimating:
            raise ValueError("sensors: need an estimator (estimator.kind: complementary or "
                             "kalman); without one the controllers see the true state")
        return self

    @field_validator("name")
    @classmethod
    def _safe_name(cls, value: str) -> str:
        # The name becomes a folder under results/: no separators, no "..", nothing hidden.
        problem = _name_problem(value, dots=True)
        if problem is not None:
            raise ValueError(
                f"{value!r} is not a study name: {problem}; a name is 1-80 ASCII "
                "letters, digits, '_', '-' or '.', starting with a letter or digit, without '..' "
                "(it names the results folder)"
            )
        return value

    @field_validator("controllers")
    @classmethod
    def _some_controllers(cls, value):
        if not value:
            raise ValueError("needs at least one controller")
        return value

    @model_validator(mode="after")
    def _cross_checks(self) -> "StudyConfig":
        layout = self.model.layout()
        for name, spec in self.controllers.items():
            if isinstance(spec, WeightsSpec):
                try:
                    spec.check_sizes(layout)
                except ValueError as err:
                    raise ValueError(f"controllers.{name}.{err}") from None
        robust = self.analysis.robust
        if robust is not None:
            if self.model.kind != "planar":
                raise ValueError("analysis.robust: needs model.kind planar (the 3-D LMIs are not built)")
            lqrs = [n for n, c in self.controllers.items() if isinstance(c, LqrSpec) and c.integral]
            name = robust.controller or (lqrs[0] if lqrs else None)
            if name not in lqrs:
                raise ValueError(
                    f"analysis.robust.controller: {name!r} is not one of the integral `kind: lqr` "
                    f"controllers ({', '.join(lqrs) or 'none'}){did_you_mean(name or '', lqrs)}")
        for i, limit in enumerate(self.limits):
            if limit.controller is not None and limit.controller not in self.controllers:
                raise ValueError(
                    f"limits.{i}.controller: unknown controller {limit.controller!r}"
                    f"{did_you_mean(limit.controller, self.controllers)}; the study's controllers "
                    f"are {', '.join(self.controllers)}"
                )
            if limit.criterion != "linear_stable" and not self.scenarios:
                raise ValueError(f"limits.{i}.criterion: {limit.criterion} needs scenarios")
            for index in limit.scenarios or []:
                if index >= len(self.scenarios):
                    raise ValueError(
                        f"limits.{i}.scenarios: index {index} out of range "
                        f"(the study has {len(self.scenarios)} scenarios)"
                    )
        self._check_design_sections()
        return self

    def _check_design_sections(self) -> None:
        """The optimize / uncertainty / sensitivity sections against the rest of the study."""
        quantities: list[tuple[str, QuantitySpec]] = []
        if self.optimize is not None:
            quantities += [(f"optimize.objectives.{i}", q)
                           for i, q in enumerate(self.optimize.objectives)]
            quantities += [(f"optimize.constraints.{i}", q)
                           for i, q in enumerate(self.optimize.constraints)]
        if self.sensitivity is not None:
            quantities += [(f"sensitivity.metrics.{i}", q)
                           for i, q in enumerate(self.sensitivity.metrics)]
        names = list(self.controllers)
        for where, q in quantities:
            if q.controller is not None and q.controller not in self.controllers:
                raise ValueError(f"{where}.controller: unknown controller {q.controller!r}"
                                 f"{did_you_mean(q.controller, names)}; the study's controllers "
                                 f"are {', '.join(names)}")
            needs_one = q.metric is not None or q.limit is not None
            if needs_one and q.controller is None and len(names) > 1:
                raise ValueError(f"{where}.controller: needed, the study has {len(names)} "
                                 f"controllers ({', '.join(names)})")
            if q.limit is not None:
                if q.limit >= len(self.limits):
                    raise ValueError(f"{where}.limit: index {q.limit} out of range (the study "
                                     f"has {len(self.limits)} limits)")
                if self.limits[q.limit].criterion == "recoverable":
                    raise ValueError(f"{where}.limit: limit {q.limit} is the robot's "
                                     "(recoverable), not a controller's; it cannot be a quantity")
            runs = (q.metric is not None and q.metric != "cl_max_real_pole") or (
                isinstance(q, ConstraintSpec) and q.criterion in ("upright", "meets_requirements"))
            if runs and not self.scenarios:
                raise ValueError(f"{where}: {q.metric or q.criterion} needs scenarios")
            if q.metric == "physical_recovery_scale" and not self.analysis.recoverable:
                raise ValueError(f"{where}.metric: physical_recovery_scale needs "
                                 "analysis.recoverable: true")
            for index in q.scenarios or []:
                if index >= len(self.scenarios):
                    raise ValueError(f"{where}.scenarios: index {index} out of range (the study "
                                     f"has {len(self.scenarios)} scenarios)")
        if self.uncertainty is not None:
            at = self.uncertainty.at
            if at == "optimum" and self.optimize is None:
                raise ValueError("uncertainty.at: optimum needs an optimize section")
            if at == "sweep" and self.sweep is None:
                raise ValueError("uncertainty.at: sweep needs a sweep section")
