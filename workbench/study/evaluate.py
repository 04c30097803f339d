"""Running a chunk of cases (one vectorized closed-loop call). Pure: no I/O.

This is the unit of work the executors ship to processes or Dask workers: :func:`run_chunk` on
typed cases in this process, :func:`run_wire_chunk` on cases received as JSON.
"""

from __future__ import annotations

import dataclasses
import math
import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from workbench.control.lqr import spectral_margin
from workbench.models.spatial import torque_map
from workbench.sim.closed_loop import Trajectory, simulate_batch
from workbench.sim.metrics import (DRIVE_METRIC_NAMES, METRIC_NAMES, SENSING_METRIC_NAMES,
                                   DriveMetrics, Metrics, SensingMetrics, drive_metrics,
                                   metrics_batch, sensing_metrics)
from workbench.numerics.blas import one_blas_thread
from workbench.numerics.memo import Memo
from workbench.numerics.trims import prime_static_trims
from workbench.study.build import DesignedController, build_model, design_controller, sim_options
from workbench.study.cases import Case
from workbench.study.physical import scenario_recovery

__all__ = ["CaseRow", "ChunkResult", "PlanarComparison", "StoredTrajectory", "TrajectoryKeep",
           "KEEP_ALL", "KEEP_NONE", "run_chunk", "run_wire_chunk"]


@dataclass(frozen=True)
class PlanarComparison:
    """How far a 3-D case's planar twin (same parameters, controller spec, scenario) is from it.

    Attributes
    ----------
    tilt_error_deg : float
        max over time of √((ψy − ψ_planar)² + ψx²) [deg]: the planar model predicts the pitch in
        the direction of travel and no roll.
    torque_error_Nm : float
        max over time of |u_xz − u_planar| [N m], u_xz the 3-D wheel torques' planar-equivalent
        torque about the body's pitch axis (``torque_map``).
    fell : bool or None
        Whether the planar twin fell (None when it could not be run).
    """

    tilt_error_deg: float = math.nan
    torque_error_Nm: float = math.nan
    fell: bool | None = None


@dataclass(frozen=True)
class CaseRow:
    """One row of ``cases.csv``: what a case was and how it went. Failures are rows too.

    Attributes
    ----------
    case_id, index, point, controller, controller_kind
        From the case.
    scenario, scenario_kind : str
        The scenario's label and kind ("" without a scenario or when the run failed).
    error : str
        Why the design or the run failed ("" when it did not).
    cl_max_real_pole : float
        See :class:`workbench.study.build.DesignedController` [rad/s].
    gain : str
        The gain as text ("" for the MPC).
    planar : PlanarComparison or None
        Only for 3-D studies with ``compare_planar``.
    metrics : Metrics or None
        None without a run (no scenario, or a failure).
    physical_recovery_scale : float or None
        Only with ``analysis.recoverable``: s*, the largest multiple of the scenario's initial
        offset from balance that any torque sequence within the drive's limits recovers from
        (≥ 1: recoverable; NaN when it could not be computed).
    drive : DriveMetrics or None
        Only for a robot with a motor (``model.drive``): what the motors did (NaN without a run).
    sensing : SensingMetrics or None
        Only with an estimator: how well it tracked the state.
    """

    case_id: str
    index: int
    point: dict[str, float]
    controller: str
    controller_kind: str
    scenario: str = ""
    scenario_kind: str = ""
    error: str = ""
    cl_max_real_pole: float = math.nan
    gain: str = ""
    planar: PlanarComparison | None = None
    metrics: Metrics | None = None
    physical_recovery_scale: float | None = None
    drive: DriveMetrics | None = None
    sensing: SensingMetrics | None = None

    def table_row(self) -> dict:
        """The row as ``cases.csv`` columns, in their fixed order."""
        row = {"case_id": self.case_id, "index": self.index, **self.point,
               "controller": self.controller, "controller_kind": self.controller_kind,
               "scenario": self.scenario, "scenario_kind": self.scenario_kind,
               "error": self.error, "cl_max_real_pole": self.cl_max_real_pole, "gain": self.gain}
        if self.planar is not None:
            row.update(planar_tilt_error_deg=self.planar.tilt_error_deg,
                       planar_torque_error_Nm=self.planar.torque_error_Nm,
                       planar_fell=self.planar.fell)
        if self.metrics is None:
            row.update({name: (math.nan if name != "fell" else None) for name in METRIC_NAMES})
        else:
            row.update(self.metrics.as_dict())
        if self.drive is not None:
            row.update({name: getattr(self.drive, name) for name in DRIVE_METRIC_NAMES})
        if self.sensing is not None:
            row.update({name: getattr(self.sensing, name) for name in SENSING_METRIC_NAMES})
        if self.physical_recovery_scale is not None:
            scale = self.physical_recovery_scale
            row.update(physical_recovery_scale=scale,
                       physically_recoverable=None if math.isnan(scale) else bool(scale >= 1.0))
        return row


@dataclass(frozen=True)
class TrajectoryKeep:
    """Which sampled trajectories a chunk returns, and at what rate.

    Attributes
    ----------
    case_ids : frozenset of str or None
        The cases whose trajectories are kept (None: every case).
    rate_Hz : float or None
        Keep every k-th sample, k the largest whole number with k·Δt ≤ 1/rate (None: every
        sample, the controller rate).
    solve_times : bool
        For cases not kept, still keep the per-step solve times of optimizing controllers (a few
        bytes a step: the report's solve-time distribution is over every case).
    """

    case_ids: frozenset[str] | None = None
    rate_Hz: float | None = None
    solve_times: bool = True

    def keeps(self, case_id: str) -> bool:
        """Whether the whole trajectory of this case is kept."""
        return self.case_ids is None or case_id in self.case_ids


KEEP_ALL = TrajectoryKeep()
KEEP_NONE = TrajectoryKeep(case_ids=frozenset(), solve_times=False)


@dataclass(frozen=True)
class StoredTrajectory:
    """The sampled trajectory kept for a case (float32, for the reports).

    ``solve_time_s`` holds per-step solve times of optimizing controllers (None for compiled
    loops, which time no step on its own). A record of solve times only has ``t`` None.
    ``x_estimate`` is the estimate the controller acted on (None without an estimator).
    """

    t: np.ndarray | None
    x: np.ndarray | None
    u: np.ndarray | None
    u_cmd: np.ndarray | None
    theta_dot_ref: np.ndarray | None
    solve_time_s: np.ndarray | None = None
    x_estimate: np.ndarray | None = None

    @classmethod
    def of(cls, traj: Trajectory, rate_Hz: float | None = None) -> "StoredTrajectory":
        """Down-cast a simulated trajectory, down-sampled to about ``rate_Hz`` (None: every
        sample); the per-step solve times are never down-sampled."""
        times = cls._solve_times(traj)
        every = 1
        if rate_Hz is not None and len(traj.t) > 1:
            dt = float(traj.t[1] - traj.t[0])
            every = max(1, int(math.floor(1.0 / (rate_Hz * dt) + 1e-9)))
        pick = slice(None, None, every)
        estimate = None if traj.x_estimate is None else traj.x_estimate[pick].astype(np.float32)
        return cls(traj.t[pick].astype(np.float32), traj.x[pick].astype(np.float32),
                   traj.u[pick].astype(np.float32), traj.u_cmd[pick].astype(np.float32),
                   traj.theta_dot_ref[pick].astype(np.float32), times, estimate)

    @classmethod
    def solve_times_of(cls, traj: Trajectory) -> "StoredTrajectory | None":
        """Only the per-step solve times (None for a loop that times no step)."""
        times = cls._solve_times(traj)
        return None if times is None else cls(None, None, None, None, None, times)

    @staticmethod
    def _solve_times(traj: Trajectory) -> np.ndarray | None:
        return (np.array([i.solve_time_s for i in traj.step_info], np.float32)
                if traj.step_info else None)

    def arrays(self) -> dict[str, np.ndarray]:
        """Name -> array, as stored in the chunk files."""
        out = {} if self.t is None else {"t": self.t, "x": self.x, "u": self.u,
                                         "u_cmd": self.u_cmd, "theta_dot_ref": self.theta_dot_ref}
        if self.solve_time_s is not None:
            out["solve_time_s"] = self.solve_time_s
        if self.x_estimate is not None:
            out["x_estimate"] = self.x_estimate
        return out


@dataclass(frozen=True)
class ChunkResult:
    """What one chunk produced: its rows (in case order), the kept trajectories, its wall time."""

    rows: list[CaseRow]
    trajectories: dict[str, StoredTrajectory] = field(default_factory=dict)
    wall_s: float = 0.0


@dataclass
class _Runnable:
    case: Case
    model: object
    controller: object
    row: CaseRow


def run_chunk(cases: list[Case], *, trajectories: TrajectoryKeep = KEEP_ALL,
              pad_to: int | None = None, threads: int = 2) -> ChunkResult:
    """Run cases that share one group key (:func:`workbench.study.cases.group_key`).

    Parameters
    ----------
    cases : list of Case
    trajectories : TrajectoryKeep
        Which sampled trajectories (float32) to return as well as the rows.
    pad_to : int, optional
        Pad the batch to this many cases by repeating the first, so that every chunk of a study
        re-uses one compiled loop size.
    threads : int
        Threads for the batch inside this process (1 when worker processes share the cores).

    Returns
    -------
    ChunkResult
        A case whose design or run fails gets a row with its ``error`` text, never an exception.
    """
    start = time.perf_counter()
    rows: list[CaseRow] = []
    runnable: list[_Runnable] = []
    with one_blas_thread():  # the designs' small matrices (see workbench.numerics.blas)
        _design_all(cases, rows, runnable)
    kept: dict[str, StoredTrajectory] = {}
    if runnable:
        first = runnable[0].case
        scenario = first.scenario.build()
        options = dataclasses.replace(sim_options(first.sim), batch_threads=threads)
        models = [r.model for r in runnable]
        controllers = [r.controller for r in runnable]
        # Padding only pays for compiled loops (one loop size per study); Python-loop
        # controllers (MPC) would simply run the copies.
        compiled = all(c.compiled_law() is not None for c in controllers)
        if compiled and pad_to is not None and len(models) < pad_to:
            extra = pad_to - len(models)
            models += [models[0]] * extra
            controllers += [controllers[0]] * extra
        try:
            timing = None if first.timing is None else first.timing.build()
            sensing = [r.case.sensing() for r in runnable]
            sensing += [sensing[0]] * (len(models) - len(sensing))  # the padding's
            trajs = simulate_batch(models, controllers, scenario, options, timing, sensing)
        except Exception as err:  # noqa: BLE001 - a failed batch is recorded per case
            rows += [dataclasses.replace(r.row, error=_short(err)) for r in runnable]
        else:
            planar = (_compare_with_planar(runnable, trajs, scenario, options)
                      if first.model.kind == "spatial" and first.model.compare_planar
                      else [(r.row.planar, "") for r in runnable])
            # (The padding's runs are not measured.)
            measured = metrics_batch(trajs[:len(runnable)])
            for r, traj, (comparison, problem), run_metrics in zip(runnable, trajs, planar,
                                                                   measured):
                rows.append(dataclasses.replace(
                    r.row, metrics=run_metrics, scenario=traj.scenario,
                    drive=drive_metrics(traj) or r.row.drive,
                    sensing=sensing_metrics(traj) or r.row.sensing,
                    scenario_kind=scenario.kind, planar=comparison,
                    error=r.row.error or problem))
                if trajectories.keeps(r.case.case_id):
                    kept[r.case.case_id] = StoredTrajectory.of(traj, trajectories.rate_Hz)
                elif trajectories.solve_times:
                    times = StoredTrajectory.solve_times_of(traj)
                    if times is not None:
                        kept[r.case.case_id] = times
    rows.sort(key=lambda row: row.index)
    return ChunkResult(rows, kept, time.perf_counter() - start)


# Linear designs by (model, controller, design model): the scenarios of one design point are
# different chunks (the scenario is loop structure) but one design. An LQR controller holds no
# state across runs (each run resets it); an MPC holds compiled solvers and is built per case.
_DESIGNS = Memo("linear designs", max_entries=1024)
_LINEAR_KINDS = ("lqr", "lqr_tuned", "lqr_per_plane")


def _design(case: Case, model) -> DesignedController:
    """The case's controller designed at ``model`` (memoized for the linear kinds)."""
    if case.controller.kind not in _LINEAR_KINDS:
        return design_controller(case.controller, model)
    where = case.model if case.design_model is None else case.design_model  # what ``model`` is
    key = (where.model_dump_json(), case.controller.model_dump_json())
    return _DESIGNS.get(key, lambda: design_controller(case.controller, model))


def _design_all(cases: list[Case], rows: list[CaseRow], runnable: list[_Runnable]) -> None:
    """Design every case's controller: a case with a scenario joins ``runnable``, one without
    (or whose design failed) gets its row in ``rows``."""
    models = _built_models(cases)
    for case in cases:
        base = CaseRow(case.case_id, case.index, dict(case.point), case.controller_name,
                       case.controller.kind,
                       planar=PlanarComparison() if case.model.compare_planar else None,
                       physical_recovery_scale=math.nan if case.physical_recovery else None,
                       drive=DriveMetrics() if case.model.drive is not None else None,
                       sensing=SensingMetrics() if case.sensing() is not None else None)
        try:
            model = models.get(case.case_id) or build_model(case.model)  # (raises what failed)
            # design_at: nominal designs at the study's own model and runs that gain on this one.
            design_model = model if case.design_model is None else build_model(case.design_model)
            built = _design(case, design_model)
            pole = built.cl_max_real_pole
            if design_model is not model and built.design is not None:
                pole = -spectral_margin(model, built.design)  # the fixed gain at this plant
            row = dataclasses.replace(base, cl_max_real_pole=pole, gain=built.gain)
            if case.physical_recovery:
                row = dataclasses.replace(row, physical_recovery_scale=_recovery_scale(case, model))
            if case.scenario is not None:
                runnable.append(_Runnable(case, model, built.controller, row))
                continue
        except Exception as err:  # noqa: BLE001 - failures are data
            row = dataclasses.replace(base, error=_short(err))
        rows.append(row)


def _built_models(cases: list[Case]) -> dict[str, object]:
    """Each case's model (those that build), their static trims solved together
    (:func:`prime_static_trims`: one mapped call instead of ten root-finder calls per case)."""
    models = {}
    for case in cases:
        try:
            models[case.case_id] = build_model(case.model)
        except Exception:  # noqa: BLE001 - the case's row records it when it is designed
            continue
    prime_static_trims(list(models.values()))
    return models


def _recovery_scale(case: Case, model) -> float:
    try:
        return scenario_recovery(model, case.scenario, case.sim.fall_pitch_deg).scale
    except ValueError:  # no balance to return to
        return 0.0


def run_wire_chunk(cases: list[str], **options) -> ChunkResult:
    """:func:`run_chunk` on cases received as JSON (:meth:`Case.to_wire`), validated here once."""
    return run_chunk([Case.from_wire(text) for text in cases], **options)


def _compare_with_planar(runnable: list[_Runnable], trajs, scenario, options):
    """Run each 3-D case's planar twin and compare (see :class:`PlanarComparison`).

    Returns one ``(comparison, error text)`` per case.
    """
    out: list[tuple[PlanarComparison, str]] = [(PlanarComparison(), "")] * len(runnable)
    twins, controllers, keep = [], [], []
    for i, r in enumerate(runnable):
        spec = r.case.model.model_copy(update={"kind": "planar", "compare_planar": False})
        try:
            twin = build_model(spec)
            built = design_controller(r.case.controller, twin)
        except Exception as err:  # noqa: BLE001 - the comparison is data too
            out[i] = (PlanarComparison(), f"planar twin: {_short(err)}")
            continue
        twins.append(twin)
        controllers.append(built.controller)
        keep.append(i)
    if not twins:
        return out
    first = runnable[0].case
    timing = None if first.timing is None else first.timing.build()
    planar_runs = simulate_batch(twins, controllers, scenario, options, timing)
    for i, planar in zip(keep, planar_runs):
        traj, model = trajs[i], runnable[i].model
        pitch_error = traj.state("psi_y") - planar.state("psi")
        tilt_error = np.sqrt(pitch_error**2 + traj.state("psi_x") ** 2)
        u_xz = traj.u_cmd @ torque_map(model.params)[1]
        out[i] = (PlanarComparison(
            tilt_error_deg=float(np.degrees(np.max(tilt_error))),
            torque_error_Nm=float(np.max(np.abs(u_xz - planar.u_cmd[:, 0]))),
            fell=planar.fell,
        ), "")
    return out


def _short(err: Exception) -> str:
    text = f"{type(err).__name__}: {err}".splitlines()[0]
    if not str(err):
        text += " " + traceback.format_exc(limit=1).splitlines()[-1]
    return text[:300]
