"""The study runner: expand → run chunks (resumably) → cases.csv → limits.json → manifest."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from workbench.numerics.interrupts import held_interrupts, interrupted, noting_interrupts
from workbench.study.cases import (Case, ChunkPlanner, SurveyedCases, count_cases, group_key,
                                   iter_cases, plan_tasks)
from workbench.study.design_studies import (DESIGN_DOCUMENTS, has_design_sections,
                                            run_design_sections)
from workbench.study.evaluate import KEEP_NONE, ChunkResult, TrajectoryKeep
from workbench.study.executors import ExecutorSession, execute, executor_session
from workbench.study.limits import find_limits, limit_searches
from workbench.study.linear_analysis import linear_analysis, noise_analysis
from workbench.study.lock import run_lock
from workbench.study.results import ResultStore
from workbench.study.retention import (CaseSurvey, check_disk_budget, failure_case_ids,
                                       misses_requirements, trajectory_keep, writes_csv,
                                       writes_parquet)
from workbench.study.robust_step import robust_record
from workbench.study.schema import NmpcSpec, StudyConfig, TunedLqrSpec

__all__ = ["RunInterrupted", "RunSummary", "RunTimes", "run_study", "plan_tasks",
           "estimate_seconds", "estimate_limit_seconds", "case_seconds"]


@dataclass(frozen=True)
class RunTimes:
    """Where a run's wall time went [s]; the parts add up to :attr:`RunSummary.wall_s`.

    Attributes
    ----------
    workers_up_s : float
        Starting a LocalCluster, or connecting to a Dask scheduler, before the cases (a process
        pool's workers start in the background, within ``cases_s``); about 0 in this process,
        and for a resumed run, which starts its workers inside ``cases_s`` once it knows that
        cases are left.
    cases_s : float
        From then to the last chunk's result: the survey of the cases and their runs.
    workers_stop_s : float
        Stopping the workers (closing the cluster, or the client of a scheduler's).
    tables_s : float
        Assembling ``cases.csv`` / ``cases.parquet`` and the trajectories (with
        ``trajectories: report``, the failures' second pass too).
    rest_s : float
        The rest: opening the folder before the cases; the limits, analyses and design
        sections after them; the manifest.
    """

    workers_up_s: float
    cases_s: float
    workers_stop_s: float
    tables_s: float
    rest_s: float


@dataclass(frozen=True)
class RunSummary:
    """What a run did."""

    out_dir: Path
    cases: int
    ran: int
    resumed: int
    failed: int
    limits: int
    wall_s: float
    times: RunTimes


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by Ctrl-C (SIGINT), raised after its folder's lock was released.

    A KeyboardInterrupt still, so code between the runner and the command line unwinds as for
    any interrupt; ``str()`` is the one line the command line prints.

    Attributes
    ----------
    out_dir : Path
        The study's results folder.
    saved : int or None
        Cases saved in ``out_dir`` (finished chunks, which a run of the same study resumes);
        None when the run stopped before it had read the folder, which it left as it was.
    total : int
        The study's cases (0 for ``workbench limits``).
    """

    def __init__(self, message: str, *, out_dir: Path, saved: int | None, total: int):
        super().__init__(message)
        self.out_dir, self.saved, self.total = out_dir, saved, total


@dataclass
class _Progress:
    """How far a run got, for the message of an interrupted one."""

    total: int = 0
    saved: int | None = None  # None until the folder's finished chunks are known
    phase: str = "cases"  # then "limits", "analyses", "design"

    def interrupted(self, out_dir: Path, *, run_cases: bool, fresh: bool) -> RunInterrupted:
        again = "run the same command without --fresh" if fresh else "run the same command again"
        if not run_cases:
            text = (f"interrupted while searching the limits; no limits saved in {out_dir} "
                    "(they are written when all are found); run the same command again to "
                    "search them")
        elif self.saved is None:
            text = f"interrupted before any case ran; {out_dir} is as it was; {again} to resume"
        elif self.phase == "cases":
            text = (f"interrupted; {self.saved} of {self.total} cases saved in {out_dir}; "
                    f"{again} to resume")
        elif self.phase == "limits":
            text = (f"interrupted while searching the limits; all {self.total} cases are saved "
                    f"in {out_dir}, the limits are not; {again} to search them")
        elif self.phase == "design":
            text = (f"interrupted in the optimize/uncertainty/sensitivity sections; all "
                    f"{self.total} cases and the limits are saved in {out_dir}, and the designs "
                    f"evaluated so far in its points/ folder; {again} to resume from them")
        else:
            text = (f"interrupted while writing the analyses; all {self.total} cases and the "
                    f"limits are saved in {out_dir}; {again} to finish")
        return RunInterrupted(text, out_dir=out_dir, saved=self.saved, total=self.total)


def _keep_failures(config: StudyConfig, survey: CaseSurvey, store: ResultStore,
                   executor: str, workers: int, scheduler: str | None) -> None:
    """Second pass of ``trajectories: report``: simulate the first failing runs (in expansion
    order, up to ``execution.failure_trajectories``) once more, keeping their trajectories."""
    cap = config.execution.failure_trajectories
    limits, runs = survey.torque_limits_Nm, survey.has_run
    failing: list[tuple[int, str]] = []
    source = store.dir / "cases.csv"
    if not source.exists():
        source = store.dir / "cases.parquet"
    frames = (pd.read_csv(source, dtype={"case_id": str}, chunksize=20_000)
              if source.suffix == ".csv" else [pd.read_parquet(source)])
    start = 0
    for frame in frames:  # rows in expansion order: row i is case i
        bad = misses_requirements(frame, limits[start:start + len(frame)])
        ran = runs[start:start + len(frame)]
        failing += [(start + j, frame["case_id"].iloc[j]) for j in np.flatnonzero(bad & ran)]
        start += len(frame)
        if len(failing) >= cap:
            break
    rows = ((index, cid, True) for index, cid in failing)
    chosen = failure_case_ids(rows, store.stored_trajectory_ids(), cap)
    if not chosen:
        return
    wanted = set(chosen)
    again = []
    for case in iter_cases(config):  # the first failures: usually early in the expansion
        if case.case_id in wanted:
            again.append(case)
            if len(again) == len(wanted):
                break
    keep = TrajectoryKeep(frozenset(chosen), config.execution.trajectory_rate_Hz)
    execute(plan_tasks(again, config.execution.chunk_size), executor=executor, workers=workers,
            scheduler=scheduler, trajectories=keep, pad_to=None, on_result=store.write_trajectories)


# Rough costs on a 2-core CI machine (docs/studies.md): a compiled LQR run ~0.3 ms per simulated
# second (3-D ~3×) plus ~1 ms of design; a tuned design ~2 s; an MPC step per horizon stage
# (planar, N = 50: rti 0.40 ms, rti_sparse 0.65 ms, ipopt ~20 ms a step; 3-D ~8×) plus ~3 s to
# build its compiled pieces once.
_LQR_S_PER_SIM_S = 3e-4
_MPC_S_PER_STAGE = {"rti": 8e-6, "rti_sparse": 1.3e-5, "ipopt": 4e-4}
_MPC_BUILD_S = 3.0
_LOOP_BUILD_S = 2.0  # JIT-compiling one closed loop (one per group of cases sharing it)
_SPATIAL_FACTOR = {"lqr": 3.0, "mpc": 8.0}


def case_seconds(controller, duration_s: float | None, model_kind: str) -> float:
    """Rough wall time of one case [s]: the design and, with a scenario of ``duration_s``, the
    run (see the constants above)."""
    spatial = model_kind == "spatial"
    if isinstance(controller, NmpcSpec):
        if duration_s is None:
            return 1e-3
        stages = max(1, round(controller.horizon_s / controller.dt_s))
        per_step = _MPC_S_PER_STAGE.get(controller.backend, 1e-5) * stages
        steps = duration_s / controller.dt_s
        return steps * per_step * (_SPATIAL_FACTOR["mpc"] if spatial else 1.0)
    design = 2.0 if isinstance(controller, TunedLqrSpec) else 1e-3
    if duration_s is None:
        return design
    return design + _LQR_S_PER_SIM_S * duration_s * (_SPATIAL_FACTOR["lqr"] if spatial else 1.0)


def estimate_seconds(cases: Iterable[Case], workers: int) -> float:
    """Rough wall-time estimate of the cases [s] (:func:`case_seconds` each, plus building each
    MPC controller's compiled pieces and each group's compiled loop once), on ``workers``
    workers."""
    total, built = 0.0, set()
    for case in cases:
        duration = None if case.scenario is None else float(case.scenario.build().duration_s)
        total += case_seconds(case.controller, duration, case.model.kind)
        if isinstance(case.controller, NmpcSpec):
            key, cost = case.controller_name, _MPC_BUILD_S
        else:
            key, cost = (group_key(case) if case.scenario is not None else None), _LOOP_BUILD_S
        if key is not None and key not in built:
            built.add(key)
            total += cost
    return total / max(workers, 1)


def estimate_limit_seconds(config: StudyConfig) -> float:
    """Rough wall-time estimate of the study's limit searches [s]: each evaluates its criterion
    at ``scan_points`` values and then bisects every change to the tolerance; an evaluation of
    ``linear_stable`` is a design, of ``recoverable`` an optimal-control solve (~1 s), of the
    other criteria the scenarios' runs."""
    total = 0.0
    for limit, name in limit_searches(config):
        lo, hi = limit.range
        ratio = (hi - lo) / limit.abs_tolerance
        bisections = math.ceil(math.log2(max(ratio, 2))) if math.isfinite(ratio) else 64
        evaluations = limit.scan_points + bisections
        if limit.criterion == "linear_stable":
            per = 2e-3
        elif limit.criterion == "recoverable":
            per = 1.0
        else:
            controller = config.controllers[name]
            chosen = (limit.scenarios if limit.scenarios is not None
                      else range(len(config.scenarios)))
            per = sum(case_seconds(controller, float(config.scenarios[i].build().duration_s),
                                   config.model.kind) for i in chosen)
        total += evaluations * per
    return total


def run_study(
    config: StudyConfig,
    out_root: Path,
    *,
    workers: int | None = None,
    executor: str | None = None,
    scheduler: str | None = None,
    fresh: bool = False,
    progress: bool = True,
    run_cases: bool = True,
    run_limits: bool = True,
) -> RunSummary:
    """Run a study into ``out_root/<name>/``, resuming from finished chunks unless ``fresh``.

    Parameters
    ----------
    workers, executor, scheduler
        Override the study's ``execution`` section.
    fresh
        Delete earlier results of the study first. Without it, results of the same configuration
        are resumed (or, made by other code, replaced) and results of another configuration are
        refused.
    run_cases, run_limits
        ``workbench limits`` runs only the limits.

    Raises
    ------
    ResultsConflict
        ``out_root/<name>/`` holds results of another configuration and ``fresh`` is false.
    RunInterrupted
        On Ctrl-C (SIGINT): worker processes are stopped, the lock is released, the finished
        chunks stay (a run of the same study resumes from them), and the message says so.
    """
    start = time.perf_counter()
    exe = config.execution
    workers = exe.workers if workers is None else workers
    executor = exe.executor if executor is None else executor
    scheduler = exe.scheduler if scheduler is None else scheduler
    store = ResultStore(out_root, config.name)
    tracker = _Progress()
    with noting_interrupts():
        try:
            with run_lock(store.dir):  # before touching the folder: one run at a time
                return _run_locked(config, store, tracker, start=start, workers=workers,
                                   executor=executor, scheduler=scheduler, fresh=fresh,
                                   progress=progress, run_cases=run_cases, run_limits=run_limits)
        except BaseException as err:
            # Also an interrupt that pydantic or a solver turned into another error. The lock's
            # clean-up has run: what is on disk is what a resume starts from.
            if isinstance(err, KeyboardInterrupt) or interrupted():
                raise tracker.interrupted(store.dir, run_cases=run_cases, fresh=fresh) from None
            raise


def _uninterrupted(value):
    """``value``, unless a SIGINT came while it was computed: on its way up it may have become an
    error that a search or an analysis records as a result (see
    :mod:`workbench.numerics.interrupts`), so it is not written."""
    if interrupted():
        raise KeyboardInterrupt
    return value


class _ChunksAhead:
    """The first chunks of a fresh run, started on the workers while the cases are surveyed.

    The survey makes every case once before the run (the disk estimate, the drawn trajectories);
    a large sweep's survey takes as long as several chunks, and the workers would wait for it.
    So the cases the survey keeps for the run are planned into chunks as they are surveyed,
    and each full chunk starts as soon as a worker's window has room. Their results are taken,
    and written, by the run (after the survey's checks: a refused run still writes nothing);
    until then at most ``held`` of them wait in memory. The run plans the cases after the
    planned ones with the same planner, so the chunks are the ones :func:`plan_tasks` makes.
    """

    def __init__(self, session: ExecutorSession, chunk_size: int, keep: TrajectoryKeep,
                 pad_to: int | None, kept_limit: int):
        self._session = session
        self._planner = ChunkPlanner(chunk_size)
        self._keep, self._pad_to, self._kept_limit = keep, pad_to, kept_limit
        # Rows alone are small; kept trajectories are not: then only the window's worth waits.
        self._held = session.window * (4 if keep == KEEP_NONE else 1)
        self._ready: list[list[Case]] = []  # planned, not yet started
        self.fed = 0  # the cases planned so far (the first ones, all kept by the survey)

    def feed(self, cases: Iterable[Case]) -> Iterator[Case]:
        """Pass the surveyed cases on, planning the kept ones and starting their chunks."""
        for case in cases:
            if self.fed < self._kept_limit:
                self.fed += 1
                full = self._planner.add(case)
                if full is not None:
                    self._ready.append(full)
                # (A worker's room is looked at now and then, not for every case.)
                if self._ready and (full is not None or self.fed % 32 == 0):
                    for _ in range(self._session.room(self._held)):
                        if not self._ready:
                            break
                        self._session.start(self._ready.pop(0), trajectories=self._keep,
                                            pad_to=self._pad_to)
            yield case

    def tasks(self, todo: Iterable[Case]) -> Iterator[list[Case]]:
        """The run's chunks after the started ones: those planned and not started, then
        ``todo`` (every case again, in order) from the first case not yet planned."""
        yield from self._ready
        self._ready = []
        for i, case in enumerate(todo):
            if i >= self.fed:
                full = self._planner.add(case)
                if full is not None:
                    yield full
        yield from self._planner.rest()


def _ahead_keep(config: StudyConfig) -> TrajectoryKeep | None:
    """What the chunks of a run keep when that is known before the survey (``none``, ``all``);
    None when the survey decides it (``report``: the drawn cases)."""
    if config.execution.trajectories == "report":
        return None
    return trajectory_keep(config, ())


def _run_locked(config: StudyConfig, store: ResultStore, tracker: _Progress, *, start: float,
                workers: int, executor: str, scheduler: str | None, fresh: bool, progress: bool,
                run_cases: bool, run_limits: bool) -> RunSummary:
    """The body of :func:`run_study`, with the folder's lock held; ``tracker`` follows it."""
    exe = config.execution
    store.remove_stale_temporaries()
    resolved = config.model_dump(mode="json")
    if not fresh:
        store.check_not_replacing(resolved)  # results of another configuration: refused
    n_cases = count_cases(config) if run_cases else 0
    tracker.total = n_cases
    # One pass over the cases for what the run needs to know before and after them (the
    # disk estimate, the drawn trajectories, each case's torque limit), the next to run
    # them: the cases are made from the sweep as they are reached; the first ones are kept
    # between the passes (SurveyedCases), the rest are never held all at once.
    done = store.finished_case_ids() if n_cases and not fresh else set()
    # A fresh run on worker processes starts them first: they import while the cases are
    # surveyed, and run the first chunks meanwhile (a resumed run may have nothing left to run,
    # and starts them only if it has).
    early = (executor == "dask" or workers > 1) and bool(n_cases) and not done
    # Then: the workers up, the last result, the workers stopped, the tables (RunTimes).
    marks = [time.perf_counter()]
    with (executor_session(executor, workers, scheduler) if early
          else contextlib.nullcontext()) as session:
        marks.append(time.perf_counter())
        if session is not None:
            session.start_workers()
        cases = SurveyedCases(config)
        ahead = (_ChunksAhead(session, exe.chunk_size, _ahead_keep(config),
                              exe.chunk_size if n_cases > exe.chunk_size else None,
                              cases.kept_limit)
                 if session is not None and _ahead_keep(config) is not None else None)
        surveyed = cases.survey() if ahead is None else ahead.feed(cases.survey())
        survey = CaseSurvey(exe, done).add_all(surveyed) if n_cases else None
        if survey is not None:
            # Before anything is cleared or written: a refused run leaves the folder as it was.
            check_disk_budget(config, survey.disk_estimate())
        if not fresh and run_cases:
            ok, why = store.resumable(resolved)
            if not ok:
                # Rows from other code must not mix into this table (the same configuration
                # again, so the run recreates what it replaces).
                print(f"{config.name}: not resuming earlier results ({why}); starting fresh")
                fresh = True
        if fresh:
            tracker.saved = 0  # from here the folder is not as it was
            store.clear()
            done = set()
        store.write_config(resolved)
        n_todo = 0 if survey is None else survey.cases - (survey.finished if done else 0)
        tracker.saved = n_cases - n_todo
        todo = (c for c in cases.again() if c.case_id not in done) if n_todo else iter(())
        tasks = plan_tasks(todo, exe.chunk_size) if ahead is None else ahead.tasks(todo)
        keep = trajectory_keep(config, survey) if survey is not None else KEEP_NONE
        failed = 0
        with tqdm(total=n_todo, desc=config.name, unit="case", disable=not progress or not n_todo) as bar:
            def on_result(result: ChunkResult) -> None:
                nonlocal failed
                if interrupted():
                    # The interrupt may have become a case's error on its way: not a finished chunk.
                    raise KeyboardInterrupt
                # Held so that the count and the folder agree: a SIGINT between the chunk's file
                # and the count made the message report fewer cases than were saved.
                with held_interrupts():
                    store.write_chunk(result)
                    tracker.saved += len(result.rows)
                failed += sum(1 for r in result.rows if r.error)
                bar.update(len(result.rows))

            execute(tasks, executor=executor, workers=workers, scheduler=scheduler,
                    trajectories=keep,
                    pad_to=exe.chunk_size if n_todo > exe.chunk_size else None,
                    on_result=on_result, session=session)
        marks.append(time.perf_counter())
    marks.append(time.perf_counter())
    if n_cases:
        store.assemble_cases(n_cases, csv=writes_csv(exe),
                             parquet=writes_parquet(exe, n_cases))
        if exe.trajectories == "report" and exe.failure_trajectories:
            _keep_failures(config, survey, store, executor, workers, scheduler)
        store.gather_trajectories()
    marks.append(time.perf_counter())
    tracker.phase = "limits"
    limits = _uninterrupted(find_limits(config)) if run_limits and config.limits else []
    if run_limits:
        store.write_limits(limits)
    tracker.phase = "analyses"
    if run_cases and config.analysis.linear:
        store.write_json("linear.json", _uninterrupted(linear_analysis(config)))
    elif run_cases:
        (store.dir / "linear.json").unlink(missing_ok=True)  # from an earlier config of the study
    if run_cases and config.analysis.noise is not None:
        store.write_json("noise.json", _uninterrupted(noise_analysis(config)))
    elif run_cases:
        (store.dir / "noise.json").unlink(missing_ok=True)
    if run_cases and config.analysis.robust is not None:
        store.write_json("robust.json", _uninterrupted(robust_record(config)), allow_nan=False)
    elif run_cases:
        (store.dir / "robust.json").unlink(missing_ok=True)
    if run_cases and has_design_sections(config):
        tracker.phase = "design"

        def write(name: str, document: dict) -> None:
            store.write_json(name, _uninterrupted(document))

        run_design_sections(config, store.dir, write, executor=executor, workers=workers,
                            scheduler=scheduler, fresh=fresh, progress=progress)
    if run_cases:
        for section, name in DESIGN_DOCUMENTS.items():
            if getattr(config, section) is None:
                (store.dir / name).unlink(missing_ok=True)  # from an earlier config of the study
    wall = time.perf_counter() - start
    store.write_manifest(resolved, n_cases=n_cases, wall_s=wall, executor=executor,
                         workers=workers, resumed=n_cases - n_todo, limits_only=not run_cases)
    end = time.perf_counter()
    up, cases_done, stopped, tables = (b - a for a, b in zip(marks, marks[1:]))
    times = RunTimes(workers_up_s=up, cases_s=cases_done, workers_stop_s=stopped,
                     tables_s=tables, rest_s=(end - start) - (marks[-1] - marks[0]))
    return RunSummary(store.dir, n_cases, n_todo, n_cases - n_todo, failed, len(limits),
                      end - start, times)
