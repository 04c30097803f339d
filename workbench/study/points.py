"""Design points evaluated through the ordinary case pipeline, with a resumable store.

The optimize, uncertainty and sensitivity sections ask the same question many times: how does
the study go at *this* point (a dict of dotted path → value)? :class:`PointEvaluator` answers a
batch of points at once: it makes each point's cases (every controller × scenario, exactly as a
sweep point's, :func:`workbench.study.cases.point_cases`), runs the ones it has not seen in
chunks on the study's executor (the same vectorized compiled loops as a sweep, padded to one loop
size), and returns one :class:`PointResult` per point.

Rows are keyed by case id, which hashes everything that decides a case's result, so a row is
valid for any study that makes the same case. With a folder the finished chunks are kept there
(``chunks/chunk-*.csv``, as a study's): a killed run resumes from them, and an optimizer replayed
from its seed meets its earlier evaluations again instead of running them twice. Every row is
read through the text of its chunk file, so a row from a run and a row from the folder are the
same numbers.
"""

from __future__ import annotations

import functools
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from workbench.study.build import build_model
from workbench.study.cases import Case, plan_tasks, point_cases
from workbench.study.evaluate import KEEP_NONE, ChunkResult
from workbench.study.executors import ExecutorSession
from workbench.study.loader import apply_overrides, design_value
from workbench.study.results import ResultStore, chunk_text
from workbench.study.retention import misses_requirements
from workbench.study.schema import (POINT_CRITERIA, QUANTITY_METRICS, QuantitySpec,
                                    StudyConfig)

__all__ = ["PointResult", "PointEvaluator", "point_key"]

# The stamp of a points folder: rows are valid for any configuration that makes the same case
# ids, so only the code that made them decides whether they are resumed.
_CACHE_STAMP = {"points": "case rows by case id"}
_NUMERIC = (*QUANTITY_METRICS, "cl_max_real_pole", "physical_recovery_scale")


def point_key(point: dict[str, float]) -> str:
    """A canonical text of a point (its paths sorted), to recognise it again."""
    return json.dumps({k: float(v) for k, v in point.items()}, sort_keys=True)


@dataclass(frozen=True)
class PointResult:
    """How the study went at one point.

    Attributes
    ----------
    point : dict of str to float
        The values applied (dotted path → value).
    config : StudyConfig or None
        The study at the point; None when the values make it invalid (``error`` says why).
    columns : dict of str to numpy.ndarray
        Its cases' rows as columns (``cases.csv`` names; numbers as floats, ``fell`` as True,
        False or None, text as str), in case order, with ``scenario_index`` (-1: no scenario).
    error : str
        Why the point could not be evaluated at all ("" when it could; a case's own failure is
        in its row's ``error``).
    """

    point: dict[str, float]
    config: StudyConfig | None
    columns: dict[str, np.ndarray] = field(repr=False)
    error: str = ""

    @functools.cached_property
    def torque_limit_Nm(self) -> float:
        """The drive limit the requirements judge the commanded torque by [N m]: the flat
        limit, or with a motor its envelope's standstill peak (as the report's)."""
        if self.config.model.drive is None:
            return float(self.config.model.torque_limit_Nm)
        return float(build_model(self.config.model).drive.torque_limit_Nm)

    @property
    def rows(self) -> pd.DataFrame:
        """The rows as a table."""
        return pd.DataFrame(self.columns)

    def select(self, controller: str | None, runs_only: bool = False) -> dict[str, np.ndarray]:
        """The columns of ``controller``'s cases (every controller when None), of its runs only
        with ``runs_only``."""
        keep = np.ones(len(self.columns["case_id"]), bool)
        if controller is not None:
            keep &= self.columns["controller"] == controller
        if runs_only:
            keep &= self.columns["scenario_index"] >= 0
        return {name: values[keep] for name, values in self.columns.items()}

    def holds(self, criterion: str, controller: str | None = None) -> bool | None:
        """Whether ``criterion`` (:data:`~workbench.study.schema.POINT_CRITERIA`) holds for
        ``controller`` (every controller when None) at this point, or None when it cannot judge
        it (a point whose values make the study invalid; ``linear_stable`` of an MPC, which has
        no linear gain; a run criterion without scenarios).

        ``linear_stable``: every case's closed-loop linearization has its poles in the left
        half-plane (``cl_max_real_pole`` < 0; with a gain fixed at the nominal design, that gain
        at this plant). ``upright``: no run fell or failed. ``meets_requirements``: every run
        meets every requirement the report judges (its Requirements table): upright, linear
        closed loop stable, commanded torque within the limit and, on velocity pulses, pitch
        overshoot and settling inside the thesis bounds
        (:func:`workbench.study.retention.misses_requirements`).
        """
        if criterion not in POINT_CRITERIA:
            raise ValueError(f"criterion: {criterion!r} is not one of {', '.join(POINT_CRITERIA)}")
        if self.error:
            return None  # no robot to judge: the values make the study invalid
        rows = self.select(controller)
        failed = rows["error"] != ""
        if criterion == "linear_stable":
            # An MPC's row carries its terminal LQR's pole, not the loop's: no linear gain to
            # judge (as the limit search's CriterionNotApplicable).
            linear = rows["controller_kind"] != "nmpc"
            if not linear.any():
                return None
            poles, failed = rows["cl_max_real_pole"][linear], failed[linear]
            if (~failed).any() and np.all(np.isnan(poles[~failed])):
                return None
            return bool(np.all(~failed) and np.all(poles < 0))
        missed = self.run_misses(criterion, controller)
        if missed is None:
            return None if not failed.any() else False
        return not bool(np.any(missed))

    def run_misses(self, criterion: str, controller: str | None = None) -> np.ndarray | None:
        """Per run (case with a scenario) of ``controller``: whether it misses ``upright`` or
        ``meets_requirements`` (see :meth:`holds`); None without runs."""
        runs = self.select(controller, runs_only=True)
        if not len(runs["case_id"]):
            return None
        failed = runs["error"] != ""
        if criterion == "upright":
            return failed | np.array([v is not False for v in runs["fell"]], bool)
        limit = np.full(len(runs["case_id"]), self.torque_limit_Nm)
        unstable = ~(runs["cl_max_real_pole"] < 0)
        return np.asarray(misses_requirements(runs, limit), bool) | unstable

    def metric(self, name: str, controller: str, scenario_index: int) -> float:
        """One run's metric (NaN when the point has no such run or the run no such value)."""
        keep = ((self.columns["controller"] == controller)
                & (self.columns["scenario_index"] == scenario_index))
        values = self.columns.get(name)
        if values is None or not keep.any():
            return math.nan
        return float(values[keep][0])

    def value(self, quantity: QuantitySpec) -> float:
        """The quantity at this point (a ``limit`` quantity is not a row's: see
        :func:`workbench.study.optimize`); NaN when it has no value here (a point that makes the
        study invalid, a failed case, a metric a run does not define)."""
        if self.error:
            return math.nan
        if quantity.parameter is not None:
            value = design_value(self.config, quantity.parameter)
            return math.nan if value is None else value
        if quantity.derived == "total_mass_kg":
            return float(self.config.model.ballbot_params().total_mass)
        if quantity.metric is None:
            raise ValueError(f"{quantity.label}: not a quantity of the point's rows")
        rows = self.select(quantity.controller)
        if quantity.scenarios is not None:
            keep = np.isin(rows["scenario_index"], quantity.scenarios)
        elif quantity.metric != "cl_max_real_pole":
            keep = rows["scenario_index"] >= 0
        else:
            keep = np.ones(len(rows["case_id"]), bool)
        values = rows[quantity.metric][keep] if quantity.metric in rows else np.array([])
        if quantity.metric == "cl_max_real_pole" and len(values):
            values = values[:1] if np.all(values == values[0]) else values
        if values.size == 0 or np.any(np.isnan(values)):
            return math.nan
        return float({"max": np.max, "min": np.min, "mean": np.mean}[quantity.aggregate](values))


class PointEvaluator:
    """Evaluates batches of points of one study (see the module docstring).

    Parameters
    ----------
    config : StudyConfig
        The study whose points are evaluated (its own model is where a gain fixed at the
        nominal design is designed).
    session : ExecutorSession
        Where the chunks run.
    folder : Path or None
        Keep the finished chunks here (resumable); None: in memory only.
    fresh : bool
        Forget the rows already in ``folder``.
    """

    def __init__(self, config: StudyConfig, session: ExecutorSession, folder: Path | None = None,
                 *, fresh: bool = False):
        self.config = config
        self.session = session
        self.chunk_size = config.execution.chunk_size
        self._nominal_dump = config.model.model_dump(mode="json")
        self._rows: dict[str, dict[str, str]] = {}
        self._at: dict[str, tuple[StudyConfig | None, str]] = {}
        self.cases_run = 0
        self.cases_reused = 0
        self._store: ResultStore | None = None
        if folder is not None:
            folder = Path(folder)
            store = ResultStore(folder.parent, folder.name)
            store.remove_stale_temporaries()
            ok, _ = store.resumable(_CACHE_STAMP)
            if fresh or not ok:
                store.clear()
            store.write_config(_CACHE_STAMP)
            for path in sorted(store.chunks.glob("chunk-*.csv")) if store.chunks.exists() else []:
                self._take(path.read_text())
            self._store = store

    def _take(self, text: str) -> None:
        table = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False)
        for row in table.to_dict("records"):
            self._rows.setdefault(row["case_id"], row)

    def _on_result(self, result: ChunkResult) -> None:
        if self._store is not None:
            self._store.write_chunk(result)
        if result.rows:
            self._take(chunk_text(result.rows))  # the text the chunk file holds
        self.cases_run += len(result.rows)

    def _at_point(self, point: dict[str, float]) -> tuple[StudyConfig | None, str]:
        key = point_key(point)
        if key not in self._at:
            try:
                self._at[key] = (apply_overrides(self.config, point) if point else self.config, "")
            except ValueError as err:  # pydantic's ValidationError is a ValueError
                first = str(err).splitlines()
                self._at[key] = (None, "the point makes the study invalid: "
                                 + " ".join(line.strip() for line in first[:3])[:300])
        return self._at[key]

    def evaluate(self, points: list[dict[str, float]],
                 designed_at: dict[str, float] | None = None) -> list[PointResult]:
        """The results at ``points`` (in their order); cases not seen before run first.

        ``designed_at``: a point whose robot the controllers are designed for, run on each of
        ``points`` (uncertainty samples of that base design; see
        :func:`~workbench.study.cases.point_cases`); None: each point's own.
        """
        design_model = None
        if designed_at is not None:
            at_base, problem = self._at_point(designed_at)
            if at_base is None:
                raise ValueError(f"designed_at: {problem}")
            design_model = at_base.model
        cases_of: list[list[Case]] = []
        todo: dict[str, Case] = {}
        for point in points:
            at_point, error = self._at_point(point)
            cases = [] if at_point is None else point_cases(self.config, at_point, point, 0,
                                                            self._nominal_dump, design_model)
            cases_of.append(cases)
            for case in cases:
                if case.case_id not in self._rows:
                    todo.setdefault(case.case_id, case)
                else:
                    self.cases_reused += 1
        if todo:
            missing = list(todo.values())
            for index, case in enumerate(missing):  # expansion order of this batch
                missing[index] = case.model_copy(update={"index": index})
            self.session.run(plan_tasks(missing, self.chunk_size), trajectories=KEEP_NONE,
                             pad_to=self.chunk_size, on_result=self._on_result)
        # One typed table for the batch, sliced per point (a frame per point costs more than
        # the cases' runs).
        records, spans = [], []
        for cases in cases_of:
            start = len(records)
            for case in cases:
                row = dict(self._rows[case.case_id])
                row["scenario_index"] = -1 if case.scenario_index is None else case.scenario_index
                row["controller"] = case.controller_name
                records.append(row)
            spans.append((start, len(records)))
        table = _typed(records)
        out = []
        for point, (start, stop) in zip(points, spans):
            at_point, error = self._at_point(point)
            columns = {name: values[start:stop] for name, values in table.items()}
            out.append(PointResult(dict(point), at_point, columns, error))
        return out


def _typed(records: list[dict]) -> dict[str, np.ndarray]:
    """Rows read as text, as columns: numbers as floats, ``fell`` as True, False or None, the
    rest as str."""
    names = ["case_id", "controller", "controller_kind", "scenario_index", "error", "fell",
             "cl_max_real_pole"]
    names += [key for record in records for key in record if key not in names]
    columns = {}
    for column in dict.fromkeys(names):
        values = [record.get(column, "") for record in records]
        if column in _NUMERIC:
            columns[column] = np.array([float(v) if v not in ("", None) else np.nan
                                        for v in values], float)
        elif column == "fell":
            columns[column] = np.array([{"True": True, "False": False}.get(v) for v in values],
                                       dtype=object)
        elif column == "scenario_index":
            columns[column] = np.array(values, int)
        else:
            columns[column] = np.array(["" if v is None else str(v) for v in values], dtype=object)
    return columns
