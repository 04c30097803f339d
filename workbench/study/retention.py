"""What a study keeps on disk: which trajectories, and how much space the run will take.

The policy ``execution.trajectories: report`` (the default) keeps the sampled trajectories the
report draws and nothing reproducible in bulk:

* every case at the first design point (the report's time responses are drawn there);
* per swept axis, and per controller and scenario, the cases at that axis's smallest and largest
  value (first in expansion order among ties);
* up to ``execution.failure_trajectories`` cases that fell, failed, or missed a requirement the
  report judges (peak commanded torque above the drive's limit; for velocity pulses the pitch
  overshoot and settling window), first in expansion order. Which cases those are is known only
  after the run, so the runner simulates them once more at the end; runs are deterministic, so
  it is the same trajectory.

Limit searches keep no trajectories (the report draws none of their runs). Per-step solve times
of optimizing controllers are kept for every case, since the report's solve-time distribution is
over all of them.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from workbench.control.requirements import Requirements
from workbench.models import model_layout
from workbench.study.cases import Case, KeptByIdentity
from workbench.study.evaluate import KEEP_ALL, KEEP_NONE, TrajectoryKeep
from workbench.study.schema import ExecutionSpec, NmpcSpec, StudyConfig

__all__ = ["DiskBudgetExceeded", "DiskEstimate", "CaseSurvey", "drawn_case_ids", "trajectory_keep",
           "misses_requirements", "failure_case_ids", "estimate_disk", "check_disk_budget",
           "writes_parquet", "writes_csv"]

# Measured on the shipped studies and the 10 000-case benchmark: one row of cases.csv (≈ 40
# columns of numbers, a gain as text) and its copy in the chunk CSV, with ~30 % to spare.
ROW_BYTES = 1_000
PARQUET_ROW_BYTES = 300
# From this many cases on, ``tables: auto`` also writes the Parquet table.
PARQUET_FROM_CASES = 10_000


class DiskBudgetExceeded(ValueError):
    """A run's estimated output exceeds ``execution.disk_budget_MB`` (refused before it runs)."""


@dataclass(frozen=True)
class DiskEstimate:
    """Expected output of a run [bytes], an upper bound (trajectories uncompressed).

    Attributes
    ----------
    tables_bytes : float
        ``cases.csv`` / ``cases.parquet`` and the chunk tables.
    trajectories_bytes : float
        The kept sampled trajectories.
    kept_trajectories : int
        How many cases keep a trajectory (at most).
    cases : int
    """

    tables_bytes: float
    trajectories_bytes: float
    kept_trajectories: int
    cases: int

    @property
    def total_bytes(self) -> float:
        return self.tables_bytes + self.trajectories_bytes

    @property
    def total_MB(self) -> float:
        return self.total_bytes / 1e6


def writes_parquet(execution: ExecutionSpec, n_cases: int) -> bool:
    """Whether the run writes ``cases.parquet``."""
    if execution.tables == "auto":
        return n_cases >= PARQUET_FROM_CASES
    return "parquet" in execution.tables


def writes_csv(execution: ExecutionSpec) -> bool:
    """Whether the run writes ``cases.csv``."""
    return execution.tables != "parquet"


def _key(case: Case) -> tuple[str, int | None]:
    return case.controller_name, case.scenario_index


class CaseSurvey:
    """One pass over a study's cases (in expansion order) that remembers only what the runner
    needs before and after running them — never the cases themselves: which trajectories the
    report draws, the disk estimate, each case's torque limit (for the requirement check of the
    failure pass) and how many cases earlier runs finished.

    Parameters
    ----------
    execution : ExecutionSpec or None
        The study's ``execution`` (None: only the drawn ids are wanted, no sizes).
    done : set of str, optional
        Ids of cases finished by an earlier run of this configuration.
    """

    def __init__(self, execution: ExecutionSpec | None, done: set[str] | None = None):
        self._execution = execution
        self._done = done or set()
        self.cases = 0
        self.finished = 0
        self.runs = 0
        self._limits: list[float] = []
        self._runs: list[bool] = []
        self._first: dict | None = None
        self._first_point: dict[str, float] = {}  # id -> trajectory bytes at the first point
        self._axes: list[str] = []
        self._best: dict[tuple, tuple[float, int, str, float, float]] = {}
        self._longest = (-1.0, 0.0)  # (duration, bytes) of the longest run
        self._bytes: dict[tuple, float] = {}
        self._nmpc_steps = 0.0
        self._all_runs_bytes = 0.0
        self._candidate_steps: dict[str, float] = {}
        self._durations = KeptByIdentity(64)

    def add(self, case: Case) -> None:
        """Take one case (in expansion order)."""
        self.cases += 1
        self.finished += case.case_id in self._done
        self._limits.append(case.model.torque_limit_Nm)
        self._runs.append(case.scenario is not None)
        if case.scenario is None:
            return
        self.runs += 1
        key = (case.scenario_index, case.controller_name, case.model.kind)
        if key not in self._bytes:
            self._bytes[key] = (0.0 if self._execution is None else
                                _trajectory_bytes(case, self._execution.trajectory_rate_Hz))
        size = self._bytes[key]
        self._all_runs_bytes += size
        duration = self._duration(case.scenario)
        if duration > self._longest[0]:
            self._longest = (duration, size)
        steps = (duration / _control_period_s(case)) if isinstance(case.controller, NmpcSpec) else 0.0
        self._nmpc_steps += steps
        if self._first is None:
            self._first = dict(case.point)
            self._axes = list(self._first)
        if case.point == self._first:
            self._first_point[case.case_id] = size
            self._candidate_steps[case.case_id] = steps
        for axis in self._axes:
            value = float(case.point[axis])
            for sign in (1.0, -1.0):  # smallest, then largest value of the axis
                slot = (axis, sign, *_key(case))
                candidate = (sign * value, case.index, case.case_id, size, steps)
                if slot not in self._best or candidate[:2] < self._best[slot][:2]:
                    self._best[slot] = candidate

    def _duration(self, scenario) -> float:
        """The scenario's duration [s], built once per record (a sweep's cases share their
        scenarios' records unless a path reaches them)."""
        return self._durations.get((), (scenario,), lambda: float(scenario.build().duration_s))

    def add_all(self, cases: Iterable[Case]) -> "CaseSurvey":
        """Take every case; returns the survey."""
        for case in cases:
            self.add(case)
        return self

    @property
    def drawn(self) -> frozenset[str]:
        """Ids of the cases whose trajectories the report draws (module docstring)."""
        return frozenset(self._first_point) | frozenset(b[2] for b in self._best.values())

    @property
    def has_run(self) -> np.ndarray:
        """Whether each case (expansion order) is a closed-loop run (has a scenario)."""
        return np.asarray(self._runs, bool)

    @property
    def torque_limits_Nm(self) -> np.ndarray:
        """Each case's flat torque limit, in expansion order [N m]."""
        return np.asarray(self._limits, float)

    def disk_estimate(self) -> DiskEstimate:
        """Upper bound of the run's output on disk (see :class:`DiskEstimate`)."""
        execution = self._execution
        n = self.cases
        tables = n * (ROW_BYTES + (PARQUET_ROW_BYTES if writes_parquet(execution, n) else 0))
        if execution.trajectories == "none" or not self.runs:
            return DiskEstimate(float(tables), 0.0, 0, n)
        if execution.trajectories == "all":
            return DiskEstimate(float(tables), self._all_runs_bytes, self.runs, n)
        sizes = dict(self._first_point)
        steps = dict(self._candidate_steps)
        for _, _, cid, size, step in self._best.values():
            sizes[cid] = size
            steps[cid] = step
        # Failures are not known in advance: count the cap against the longest run.
        extra = min(execution.failure_trajectories, self.runs - len(sizes))
        bytes_ = sum(sizes.values()) + extra * self._longest[1]
        solve_steps = self._nmpc_steps - sum(steps.values())
        return DiskEstimate(float(tables), bytes_ + 4.0 * solve_steps, len(sizes) + extra, n)


def drawn_case_ids(cases: Iterable[Case]) -> frozenset[str]:
    """Ids of the cases whose trajectories the report draws (see the module docstring)."""
    return CaseSurvey(None).add_all(cases).drawn


def trajectory_keep(config: StudyConfig, cases: Iterable[Case] | CaseSurvey) -> TrajectoryKeep:
    """What the chunks of a run keep, from ``execution.trajectories`` (``cases``: the study's
    cases or a survey of them)."""
    execution = config.execution
    if execution.trajectories == "none":
        return KEEP_NONE
    if execution.trajectories == "all":
        return TrajectoryKeep(None, execution.trajectory_rate_Hz) if execution.trajectory_rate_Hz \
            else KEEP_ALL
    drawn = cases.drawn if isinstance(cases, CaseSurvey) else drawn_case_ids(cases)
    return TrajectoryKeep(drawn, execution.trajectory_rate_Hz)


def _missing(value) -> bool:
    """None or NaN (an empty cell as pandas reads it)."""
    return value is None or (isinstance(value, float) and math.isnan(value))


def misses_requirements(table, torque_limit_Nm: np.ndarray,
                        requirements: Requirements = Requirements()) -> np.ndarray:
    """Per row of a cases table (a DataFrame, or a mapping of column name to array; one torque
    limit per row): whether the run fell, failed, or missed a requirement the report
    judges from its metrics (the peak commanded torque within ``torque_limit_Nm`` [N m, per
    row]; for velocity pulses the pitch overshoot and the settling window)."""
    n = len(np.asarray(torque_limit_Nm, float))

    def column(name, fill):
        return np.asarray(table[name]) if name in table else np.full(n, fill)

    # Element by element, not through pandas: this runs once per design point of the design
    # studies, where building Series costs more than the point's runs' bookkeeping.
    error = np.array([not _missing(v) and str(v) != "" for v in column("error", "")], bool)
    fell = np.array([str(v).lower() == "true" for v in column("fell", False)], bool)
    with np.errstate(invalid="ignore"):
        torque = np.asarray(column("peak_torque_Nm", np.nan), float)
        over = ~(torque <= np.asarray(torque_limit_Nm, float) + 1e-9)
        lo, hi = requirements.settling_window_s
        pulse = np.asarray(column("scenario_kind", ""), object) == "velocity_pulse"
        overshoot = np.asarray(column("pitch_overshoot_deg", np.nan), float)
        settling = np.asarray(column("settling_time_s", np.nan), float)
        missed = pulse & ~((overshoot <= requirements.max_pitch_overshoot_deg)
                           & (settling >= lo) & (settling <= hi))
    return error | fell | over | missed


def failure_case_ids(rows: Iterable[tuple[int, str, bool]], stored: set[str], cap: int) -> list[str]:
    """Up to ``cap`` ids of failing runs, first in expansion order, that still lack a trajectory.

    Parameters
    ----------
    rows : iterable of (index, case id, misses requirements)
    stored : set of str
        Ids that already have a stored trajectory (counted against the cap).
    """
    failing = sorted((index, cid) for index, cid, bad in rows if bad)
    chosen = [cid for _, cid in failing[:cap]]
    return [cid for cid in chosen if cid not in stored]


def estimate_disk(config: StudyConfig, cases: Iterable[Case] | CaseSurvey) -> DiskEstimate:
    """Upper bound of the run's output on disk (see :class:`DiskEstimate`); ``cases``: the
    study's cases or a survey of them."""
    survey = cases if isinstance(cases, CaseSurvey) else CaseSurvey(config.execution).add_all(cases)
    return survey.disk_estimate()


def _trajectory_bytes(case: Case, rate_Hz: float | None) -> float:
    layout = model_layout(case.model.kind, case.model.coordinates)
    duration = float(case.scenario.build().duration_s)
    dt = _control_period_s(case)
    rate = 1.0 / dt if rate_Hz is None else min(rate_Hz, 1.0 / dt)
    samples = duration * rate + 1
    channels = 2 + len(layout.state_names) + 2 * len(layout.input_names)
    per_step = 4.0 if isinstance(case.controller, NmpcSpec) else 0.0
    return 4.0 * samples * channels + per_step * duration / dt + 600.0  # + zip entry headers


def _control_period_s(case: Case) -> float:
    # Trajectories are sampled at the controller rate: the MPC's step, the LQR's sample rate.
    if isinstance(case.controller, NmpcSpec):
        return float(case.controller.dt_s)
    return 1.0 / float(case.controller.sample_hz)


def check_disk_budget(config: StudyConfig, estimate: DiskEstimate) -> None:
    """Refuse a run whose estimate exceeds ``execution.disk_budget_MB``.

    Raises
    ------
    DiskBudgetExceeded
        Naming the estimate, the budget key and the ways on.
    """
    budget = config.execution.disk_budget_MB
    if estimate.total_MB <= budget:
        return
    raise DiskBudgetExceeded(
        f"{config.name}: the run would write about {estimate.total_MB:,.0f} MB "
        f"({estimate.cases} cases, {estimate.kept_trajectories} trajectories, "
        f"execution.trajectories: {config.execution.trajectories}), more than "
        f"execution.disk_budget_MB = {budget:g}. Keep fewer trajectories (execution.trajectories: "
        "report or none), lower execution.trajectory_rate_Hz, run fewer cases, or raise "
        "execution.disk_budget_MB.")
