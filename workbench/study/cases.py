"""Expanding a study into cases: sweep point × controller × scenario, each one typed record.

A :class:`Case` carries everything that determines its result as the validated, frozen spec
records of the study (model, controller, scenario, simulation settings, and for a gain fixed at
the nominal design the model it was designed at). It flows unchanged through the runner, the
executors and the evaluation; JSON exists only on the wire to other processes (:meth:`Case.to_wire`,
validated once where a worker receives it with :meth:`Case.from_wire`) and for the case id.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Iterable, Iterator

from workbench.sim.estimators import Sensing
from workbench.study.loader import apply_overrides
from workbench.study.schema import (ControllerSpec, EstimatorSpec, LqrSpec, ModelSpec,
                                    ScenarioSpec, SensorsSpec, SimSpec, Strict, StudyConfig,
                                    TimingSpec, build_sensing)
from workbench.study.sweep import count_sweep_points, iter_sweep_points

__all__ = ["Case", "KeptByIdentity", "SurveyedCases", "KEPT_CASES", "cases_per_point", "expand", "iter_cases", "point_cases", "plan_tasks", "ChunkPlanner", "count_cases", "case_id", "group_key"]


def case_id(payload: dict) -> str:
    """Stable id: the first 16 hex digits of the SHA-256 of the canonical JSON of a case."""
    return _id_of(_canonical(payload))


def _id_of(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class Case(Strict):
    """One closed-loop run (or, in a study without scenarios, one linear design check).

    Attributes
    ----------
    case_id : str
        :func:`case_id` of :meth:`hash_payload`.
    index : int
        Position in the expansion order (the order of ``cases.csv``).
    point : dict of str to float
        Swept values by dotted path.
    controller_name : str
        Controller name in the study.
    scenario_index : int or None
        Index into the study's scenarios (None: linear check only).
    model : ModelSpec
        The robot at this sweep point.
    controller : ControllerSpec
        The controller's spec at this point.
    scenario : ScenarioSpec or None
    sim : SimSpec
        Closed-loop simulation settings.
    design_model : ModelSpec or None
        The model the controller is designed at when it is not ``model``: for a gain fixed at
        the nominal design (``design_at: nominal``) the study's own model; for an uncertainty
        sample the base design's; None: designed at ``model``.
    physical_recovery : bool
        Also judge whether the robot could return to balance from the scenario's initial state
        with any torque sequence (``analysis.recoverable``).
    timing : TimingSpec or None
        Delays between sample and torque (the study's ``timing``); None: none.
    sensors : SensorsSpec or None
    estimator : EstimatorSpec or None
        The study's sensors and estimator (None: the controller sees the true state).
    noise_seed : int
        Seed of this case's sensor noise: of the sensors' seed, the sweep point and the
        scenario, so that every controller at one point and scenario sees the same noise.
    """

    case_id: str
    index: int
    point: dict[str, float]
    controller_name: str
    scenario_index: int | None
    model: ModelSpec
    controller: ControllerSpec  # type: ignore[valid-type]
    scenario: ScenarioSpec | None  # type: ignore[valid-type]
    sim: SimSpec  # type: ignore[valid-type]
    design_model: ModelSpec | None = None
    physical_recovery: bool = False
    timing: TimingSpec | None = None  # type: ignore[valid-type]
    sensors: SensorsSpec | None = None
    estimator: EstimatorSpec | None = None  # type: ignore[valid-type]
    noise_seed: int = 0

    def sensing(self) -> Sensing | None:
        """The case's sensors, estimator and noise seed (None: the true state)."""
        return build_sensing(self.sensors, self.estimator, self.noise_seed)

    def hash_payload(self) -> dict:
        """What the case id is the hash of: every spec that determines the result, as JSON."""
        return _payload(
            self.model.model_dump(mode="json"),
            {"name": self.controller_name, **self.controller.model_dump(mode="json")},
            None if self.scenario is None else self.scenario.model_dump(mode="json"),
            self.sim.model_dump(mode="json"),
            None if self.design_model is None else self.design_model.model_dump(mode="json"),
            self.physical_recovery,
            None if self.timing is None else self.timing.model_dump(mode="json"),
            _sensing_dump(self.sensors, self.estimator))

    def to_wire(self) -> str:
        """The case as JSON, for another process (the process pool, Dask)."""
        return self.model_dump_json()

    @classmethod
    def from_wire(cls, text: str) -> "Case":
        """Validate a case received from another process (raises ``pydantic.ValidationError``)."""
        return cls.model_validate_json(text)


def _payload(model: dict, controller: dict, scenario: dict | None, sim: dict,
             design_model: dict | None, physical_recovery: bool, timing: dict | None,
             sensing: dict | None = None) -> dict:
    # Optional parts only when present, so that the ids of cases without them never change.
    payload = {"model": model, "controller": controller, "scenario": scenario, "sim": sim}
    if design_model is not None:
        payload["design_model"] = design_model
    if physical_recovery:
        payload["physical_recovery"] = True
    if timing is not None:
        payload["timing"] = timing
    if sensing is not None:
        payload["sensing"] = sensing
    return payload


def _sensing_dump(sensors, estimator) -> dict | None:
    if estimator is None and sensors is None:
        return None
    return {"sensors": None if sensors is None else sensors.model_dump(mode="json"),
            "estimator": None if estimator is None else estimator.model_dump(mode="json")}


def _canonical(value) -> str:
    """The JSON text :func:`case_id` hashes a value as."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def _payload_text(model: str, controller: str, scenario: str, sim: str, design_model: str | None,
                  physical_recovery: bool, timing: str | None, sensing: str | None) -> str:
    """``_canonical(_payload(...))`` from the canonical texts of its parts: the encoder writes a
    dict's entries in key order as ``"key":value``, each value as it writes it alone, so the
    text is the same (a test compares the ids of every shipped study's cases)."""
    parts = {"model": model, "controller": controller, "scenario": scenario, "sim": sim}
    if design_model is not None:
        parts["design_model"] = design_model
    if physical_recovery:
        parts["physical_recovery"] = "true"
    if timing is not None:
        parts["timing"] = timing
    if sensing is not None:
        parts["sensing"] = sensing
    return "{" + ",".join(f"{json.dumps(key)}:{parts[key]}" for key in sorted(parts)) + "}"


class KeptByIdentity:
    """Values made of records, kept by the records' identity.

    A sweep point re-validates only the sections its paths reach; the records of the others
    are the same objects at every point, so what is made of them (texts, keys, durations) is
    made once. The records are held with their values, so that no other object can take
    their ids; at most ``limit`` values are kept (all are dropped when the limit is reached).
    """

    def __init__(self, limit: int):
        self._limit = limit
        self._kept: dict[tuple, tuple[tuple, object]] = {}

    def get(self, key: tuple, records: tuple, make):
        """The value for ``key`` and these records, made by ``make()`` the first time."""
        ident = key + tuple(map(id, records))
        kept = self._kept.get(ident)
        if kept is not None and all(a is b for a, b in zip(kept[0], records)):
            return kept[1]
        if len(self._kept) >= self._limit:
            self._kept.clear()
        value = make()
        self._kept[ident] = (records, value)
        return value


class SpecDumps:
    """Canonical JSON texts of spec records, kept by the records' identity
    (:class:`KeptByIdentity`).

    A sweep point re-validates only the sections its paths reach; the controllers, scenarios
    and simulation settings it does not reach are the same records at every point, and their
    texts are made once. At most ``limit`` are kept.
    """

    def __init__(self, limit: int = 256):
        self._kept = KeptByIdentity(limit).get

    def text(self, record) -> str:
        """The canonical text of ``record.model_dump(mode="json")``."""
        return self._kept(("spec",), (record,), lambda: _canonical(record.model_dump(mode="json")))

    def text_of(self, dump: dict) -> str:
        """The canonical text of a dump the caller made (and keeps unchanged)."""
        return self._kept(("dump",), (dump,), lambda: _canonical(dump))

    def controller_text(self, name: str, spec) -> str:
        """The payload's controller entry: the spec's dump with its name."""
        return self._kept(("controller", name), (spec,),
                          lambda: _canonical({"name": name, **spec.model_dump(mode="json")}))

    def sensing_text(self, sensors, estimator) -> str | None:
        """The payload's sensing entry (None without sensors and estimator)."""
        if sensors is None and estimator is None:
            return None
        return self._kept(("sensing",), (sensors, estimator),
                          lambda: _canonical(_sensing_dump(sensors, estimator)))


def _noise_seed(sensors, point: dict, scenario_index: int | None) -> int:
    text = json.dumps([0 if sensors is None else sensors.seed, point, scenario_index],
                      sort_keys=True)
    return int(hashlib.sha256(text.encode()).hexdigest()[:8], 16)


def expand(config: StudyConfig) -> list[Case]:
    """All cases of a study, in a deterministic order (points, then controllers, then scenarios)."""
    return list(iter_cases(config))


def count_cases(config: StudyConfig) -> int:
    """How many cases :func:`iter_cases` yields, without making them."""
    return count_sweep_points(config.sweep) * cases_per_point(config)


# About 3 kB of memory per case (10 000 cases of a planar LQR sweep measured 31 MB).
KEPT_CASES = 10_000


class SurveyedCases:
    """A study's cases expanded twice, for the survey and then for the run, made once for up to
    ``limit`` cases (the first sweep points, kept whole) and again only beyond them.

    Expanding a case (the study at its sweep point, re-validated, and the case's id) costs about
    as much as a tenth of its 10-s simulation; the run's second expansion repeated the survey's.

    Parameters
    ----------
    config : StudyConfig
    limit : int
        Cases kept in memory between the two passes.
    """

    def __init__(self, config: StudyConfig, limit: int = KEPT_CASES):
        self._config = config
        per_point = cases_per_point(config)
        self._limit = (limit // per_point) * per_point
        self._per_point = per_point
        self._kept: list[Case] = []
        self._surveyed = False

    @property
    def kept_limit(self) -> int:
        """How many of the first cases the survey keeps for the run."""
        return self._limit

    def survey(self) -> Iterator[Case]:
        """Every case in expansion order (the first pass), keeping the first ones."""
        for case in iter_cases(self._config):
            if len(self._kept) < self._limit:
                self._kept.append(case)
            yield case
        self._surveyed = True

    def again(self) -> Iterator[Case]:
        """Every case again (the second pass): the kept ones, then the rest made anew."""
        if not self._surveyed:
            raise RuntimeError("SurveyedCases.again before the survey finished")
        kept, self._kept = self._kept, []
        yield from kept
        yield from iter_cases(self._config, first_point=len(kept) // self._per_point)


def cases_per_point(config: StudyConfig) -> int:
    """Cases at each sweep point: controllers × scenarios (one linear check without scenarios)."""
    return len(config.controllers) * max(len(config.scenarios), 1)


def iter_cases(config: StudyConfig, first_point: int = 0):
    """The cases of :func:`expand` one at a time (a large sweep is never held in memory: each
    point's study is built when the point is reached); from the sweep point ``first_point`` on
    (the earlier points are skipped without being built)."""
    index = first_point * cases_per_point(config)
    nominal_dump = config.model.model_dump(mode="json")
    dumps = SpecDumps()
    for point in itertools.islice(iter_sweep_points(config.sweep), first_point, None):
        at_point = apply_overrides(config, point) if point else config
        cases = point_cases(config, at_point, point, index, nominal_dump, dumps=dumps)
        index += len(cases)
        yield from cases


def point_cases(config: StudyConfig, at_point: StudyConfig, point: dict[str, float],
                start_index: int = 0, nominal_dump: dict | None = None,
                designed_at: ModelSpec | None = None, *,
                dumps: "SpecDumps | None" = None) -> list[Case]:
    """The cases of one design point: every controller × scenario of ``at_point`` (the study
    with ``point`` applied), indexed from ``start_index``. A gain fixed at the nominal design
    (``design_at: nominal``) is designed at ``config``'s own model; with ``designed_at`` every
    other controller is designed at that model and run on this point's (an uncertainty
    sample: the robot built to its base design, on a plant that differs from it)."""
    dumps = SpecDumps() if dumps is None else dumps
    # The canonical JSON of each spec in the hash payload: the specs a sweep point does not
    # reach are the same records at every point (see SpecDumps), made into text once.
    nominal_text = (dumps.text(config.model) if nominal_dump is None
                    else dumps.text_of(nominal_dump))
    designed_text = None if designed_at is None else dumps.text(designed_at)
    scenario_indices: list[int | None] = list(range(len(at_point.scenarios))) or [None]
    model_text = dumps.text(at_point.model)
    sim_text = dumps.text(at_point.execution.sim)
    scenario_texts = [dumps.text(s) for s in at_point.scenarios]
    timing_text = None if at_point.timing is None else dumps.text(at_point.timing)
    sensing_text = dumps.sensing_text(at_point.sensors, at_point.estimator)
    out: list[Case] = []
    index = start_index
    values = {str(path): float(value) for path, value in point.items()}
    for name, spec in at_point.controllers.items():
        nominal = isinstance(spec, LqrSpec) and spec.design_at == "nominal"
        design_model = config.model if nominal else designed_at  # None: at this point's model
        design_text = nominal_text if nominal else designed_text
        controller_text = dumps.controller_text(name, spec)
        for s in scenario_indices:
            scenario = None if s is None else at_point.scenarios[s]
            recovery = config.analysis.recoverable and scenario is not None
            text = _payload_text(model_text, controller_text,
                                 "null" if s is None else scenario_texts[s], sim_text,
                                 design_text, recovery, timing_text, sensing_text)
            # Every spec is a validated record of the study at this point: the case is made
            # of them as they are (validating the case again would re-run every section's
            # checks, a third of the expansion's cost).
            out.append(Case.model_construct(
                case_id=_id_of(text), index=index, point=dict(values),
                controller_name=name, scenario_index=s, model=at_point.model,
                controller=spec, scenario=scenario, sim=at_point.execution.sim,
                design_model=design_model, physical_recovery=recovery,
                timing=at_point.timing, sensors=at_point.sensors,
                estimator=at_point.estimator,
                noise_seed=_noise_seed(at_point.sensors, point, s),
            ))
            index += 1
    return out


# Fields of a controller spec that only change its weights: cases differing in these alone
# share one compiled loop.
_WEIGHT_FIELDS = ("bryson", "q_diag", "r_diag", "requirements", "search")


def _model_key(model: ModelSpec) -> tuple:
    """The model's part of :func:`group_key`."""
    # The torque limit is a loop input per case, like the parameters and the slope.
    return ((model.kind, model.friction_model().mode, model.coordinates)
            # A motor's numbers are loop inputs; only whether it has electrical dynamics is
            # structure.
            + (() if model.drive is None else ("motor", model.drive.inductance_H > 0)))


def group_key(case: Case) -> str:
    """Cases with equal keys can share one compiled, vectorized loop."""
    key = {
        "model": list(_model_key(case.model)),
        # Everything but the weights fixes a controller's compiled structure.
        "controller": case.controller.model_dump(mode="json", exclude=set(_WEIGHT_FIELDS)),
        "scenario": None if case.scenario is None else case.scenario.model_dump(mode="json"),
        "sim": case.sim.model_dump(mode="json"),
    }
    if case.timing is not None:  # the delay line and the split period are loop structure
        key["timing"] = case.timing.model_dump(mode="json")
    if case.estimator is not None:  # rates and estimator kind are structure
        key["sensing"] = _sensing_dump(case.sensors, case.estimator)
    return json.dumps(key, sort_keys=True)


class _GroupKeys:
    """:func:`group_key` of case after case, each distinct set of specs serialized once.

    A sweep point re-validates only the sections its paths reach (:func:`~workbench.study.
    loader.apply_overrides`); the others — controllers, scenarios, simulation settings — are
    the same records at every point. So the key's parts from them are kept by the records'
    identity (held here, so that no other object can take their ids), and only the model's
    part is made per case. At most ``limit`` sets are kept: a sweep over controller weights
    makes new records at every point.
    """

    def __init__(self, limit: int = 64):
        self._keys = KeptByIdentity(limit)

    def __call__(self, case: Case) -> str:
        parts = (case.controller, case.scenario, case.sim, case.timing, case.sensors,
                 case.estimator)
        return self._keys.get(_model_key(case.model), parts, lambda: group_key(case))


def plan_tasks(cases: Iterable[Case], chunk_size: int) -> Iterator[list[Case]]:
    """Chunks of cases that share a compiled loop, in expansion order within each group; a
    chunk is handed on as soon as it is full (the rest when the cases run out), so the cases are
    never all held at once."""
    planner = ChunkPlanner(chunk_size)
    for case in cases:
        full = planner.add(case)
        if full is not None:
            yield full
    yield from planner.rest()


class ChunkPlanner:
    """:func:`plan_tasks` one case at a time, for a caller that interleaves the planning with
    other work (the runner starts chunks while it surveys the cases).

    Parameters
    ----------
    chunk_size : int
        Cases per chunk.
    """

    def __init__(self, chunk_size: int):
        self._size = chunk_size
        self._groups: dict[str, list[Case]] = {}
        self._keys = _GroupKeys()

    def add(self, case: Case) -> list[Case] | None:
        """Take the next case (in expansion order); the chunk it fills, if it fills one."""
        key = self._keys(case)
        members = self._groups.setdefault(key, [])
        members.append(case)
        if len(members) < self._size:
            return None
        self._groups[key] = []
        return members

    def rest(self) -> list[list[Case]]:
        """The chunks not yet full, once the cases have run out."""
        return [members for members in self._groups.values() if members]
