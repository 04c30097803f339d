"""A 10 000-case sweep: re-designed LQR + 10-s nonlinear closed-loop run per case, 2 workers.

Latin-hypercube over body mass, centre-of-mass height and slope; each case designs its own LQR
at its own trim (linearization + Riccati) and simulates a 3° initial tilt for 10 s at 1 kHz.
Baseline in the same run: the same kind of cases in one process (``workers: 1``, which spreads
each batch over both cores with threads), on a 2 000-case sample, compared per case; and that
sample again with each case's trim solved on its own instead of per chunk
(:func:`~workbench.numerics.trims.prime_static_trims` switched off), and with SciPy's Riccati
solver in place of :func:`~workbench.numerics.riccati.solve_care`: the costs before them.
The 2-worker run loads its compiled loop from the compiled-code cache (warmed by a short run
first, as every run after a study's first finds it), and runs again with the cache switched off
(``workers_2_cache_off``: each worker compiles, as on a machine's first run).

``run_dask``: the same sweep through the study executor ``dask`` on a LocalCluster of 1 and of 2
worker processes (one thread each), LocalCluster start-up included — the cost a user pays for
``execution: {executor: dask}`` without a scheduler address. Baseline: the 1-worker cluster.
Each run also reports the CPU of the main process and of the workers (on 2 cores the 2-worker
run cannot take less than half their sum: ``speedup_2_over_1_cpu_bound``), where its wall time
went (:class:`~workbench.study.runner.RunTimes`), and the chunks alone on a cluster already up:
with them, the ratio a main process that cost nothing would give (``..._main_free``).
"""

from __future__ import annotations

import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

from workbench.numerics.jit import CACHE_ENV, cache_folder

from workbench.study.cases import expand, plan_tasks
from workbench.study.evaluate import KEEP_NONE
from workbench.study.executors import executor_session
from workbench.study.loader import validate_study_dict
from workbench.study.runner import run_study


def _study(n: int, workers: int, executor: str = "local") -> dict:
    return {
        "name": f"bench_sweep_{n}_{workers}_{executor}",
        "model": {"kind": "planar"},
        "controllers": {"lqr": {"kind": "lqr", "integral": True, "bryson": {
            "pitch_deg": 30, "theta_rad": 10, "theta_dot_rad_s": 50, "pitch_rate_deg_s": 60,
            "theta_int_rad_times_s": 30}}},
        "scenarios": [{"kind": "initial_tilt", "pitch_deg": 3, "duration_s": 10}],
        "sweep": {"lhs": {"n": n, "seed": 1, "ranges": {
            "model.params.body_mass": [30, 120], "model.params.com_height": [0.3, 1.5],
            "model.slope_deg": [-8, 8]}}},
        "execution": {"executor": executor, "workers": workers, "chunk_size": 250,
                      "trajectories": "none"},
    }


def _run(n: int, workers: int, executor: str = "local") -> tuple[float, int]:
    wall, failed, _, _ = _run_timed(n, workers, executor)
    return wall, failed


def _cpu_s() -> tuple[float, float]:
    """CPU seconds so far of this process and of its finished children."""
    me, children = (resource.getrusage(who) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return me.ru_utime + me.ru_stime, children.ru_utime + children.ru_stime


def _run_trims_alone(n: int) -> float:
    """The 1-worker run with each case's trim solved on its own (ten root-finder calls from
    Python, as before trims were solved per chunk): the same rows, the old cost."""
    from workbench.study import evaluate

    saved = evaluate.prime_static_trims
    evaluate.prime_static_trims = lambda models: None
    try:
        return _run(n, 1)[0]
    finally:
        evaluate.prime_static_trims = saved


def _run_scipy_care(n: int) -> float:
    """The 1-worker run with the Riccati equations solved by
    ``scipy.linalg.solve_continuous_are`` itself (what :func:`~workbench.numerics.riccati.
    solve_care` replaces, bit for bit): the same rows, the old cost."""
    import scipy.linalg as sla

    from workbench.control import lqr

    saved = lqr.solve_care
    lqr.solve_care = sla.solve_continuous_are
    try:
        return _run(n, 1)[0]
    finally:
        lqr.solve_care = saved


def _run_cache_off(n: int, workers: int) -> float:
    """The run with the compiled-code cache switched off: every worker compiles its loop, as on
    a machine's first run of a study."""
    saved = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = "off"  # read by this process and inherited by the workers
    try:
        return _run(n, workers)[0]
    finally:
        if saved is None:
            os.environ.pop(CACHE_ENV, None)
        else:
            os.environ[CACHE_ENV] = saved


def run(n_cases: int = 10_000, baseline_cases: int = 2_000) -> dict:
    """Wall time of the full sweep on 2 workers (the compiled-code cache warm, as on every run
    after a study's first, and switched off), and a 1-worker baseline per case (also with the
    trims solved one case at a time, and with SciPy's own Riccati solver)."""
    cache_on = cache_folder() is not None
    if cache_on:
        _run(500, 2)  # files the loop in the cache (the timed runs then load it)
    wall_2, failed = _run(n_cases, 2)
    wall_2_cold = _run_cache_off(n_cases, 2)
    wall_1, _ = _run(baseline_cases, 1)
    wall_1_alone = _run_trims_alone(baseline_cases)
    wall_1_scipy = _run_scipy_care(baseline_cases)
    per_case_1 = wall_1 / baseline_cases
    per_case_2 = wall_2 / n_cases
    return {
        "benchmark": "sweep_10k",
        "baseline": "workers_1 (time per case)",
        "description": f"{n_cases} cases (LQR re-designed per case + 10-s nonlinear run), 2 workers; "
                       f"baseline: {baseline_cases} cases on 1 worker",
        "results": {
            "workers_2": {"median_ms": 1e3 * per_case_2, "min_ms": 1e3 * per_case_2,
                          "max_ms": 1e3 * per_case_2, "repeats": 1,
                          "ratio_to_baseline": per_case_2 / per_case_1},
            "workers_2_cache_off": _row(wall_2_cold / n_cases, per_case_1),
            "workers_1": {"median_ms": 1e3 * per_case_1, "min_ms": 1e3 * per_case_1,
                          "max_ms": 1e3 * per_case_1, "repeats": 1, "ratio_to_baseline": 1.0},
            "workers_1_trims_one_by_one": _row(wall_1_alone / baseline_cases, per_case_1),
            "workers_1_scipy_care": _row(wall_1_scipy / baseline_cases, per_case_1),
        },
        "wall_s_10k_2_workers": wall_2,
        "failed_cases": failed,
        "cases_per_s_2_workers": n_cases / wall_2,
        "compiled_code_cache": "warm" if cache_on else "off (WORKBENCH_JIT_CACHE)",
        "cases_per_s_2_workers_cache_off": n_cases / wall_2_cold,
        "target_wall_s": 60.0,
    }


def _row(per_case_s: float, baseline_s: float) -> dict:
    ms = 1e3 * per_case_s
    return {"median_ms": ms, "min_ms": ms, "max_ms": ms, "repeats": 1,
            "ratio_to_baseline": per_case_s / baseline_s}


def _run_timed(n: int, workers: int, executor: str = "local"):
    """(wall [s], failed cases, (main CPU, worker CPU) [s], RunTimes) of one timed run."""
    config = validate_study_dict(_study(n, workers, executor))
    with tempfile.TemporaryDirectory() as tmp:
        before = _cpu_s()
        start = time.perf_counter()
        summary = run_study(config, Path(tmp), progress=False)
        wall = time.perf_counter() - start
        after = _cpu_s()
    return wall, summary.failed, (after[0] - before[0], after[1] - before[1]), summary.times


def _chunks_alone(n: int, workers: int) -> float:
    """Wall time [s] of the sweep's chunks alone on a LocalCluster of ``workers`` that is up
    before the timer starts: the cases made and planned beforehand, this process only sending
    them and taking the results (no survey, no rows written, no tables). How the work itself
    scales."""
    config = validate_study_dict(_study(n, workers, "dask"))
    tasks = list(plan_tasks(expand(config), config.execution.chunk_size))
    with executor_session("dask", workers) as session:
        start = time.perf_counter()
        session.run(iter(tasks), trajectories=KEEP_NONE, pad_to=config.execution.chunk_size,
                    on_result=lambda result: None)
        return time.perf_counter() - start


def run_dask(n_cases: int = 10_000, rounds: int = 4) -> dict:
    """Dask LocalCluster scaling: the sweep on 1 and 2 Dask workers (time per case).

    The issue's size (the 10 000-case sweep); the compiled loop is in the cache first, as for
    :func:`run`, so that neither cluster's workers compile it inside the timed run. ``rounds``
    rounds, each: the whole run (``workbench run`` as a user runs it, cluster start-up included)
    on 1 and on 2 workers, then the chunks alone on each (:func:`_chunks_alone`), the order
    turned round from one round to the next. The medians are reported, and each round's own
    ratios (its two runs against each other).

    What bounds the ratio: the run's fixed parts (starting and closing the cluster, assembling
    the tables; ``RunTimes``) take as long on 2 workers as on 1. ``speedup_2_over_1_main_free``
    is the 1-worker run against a 2-worker run whose main process would cost nothing while the
    workers compute: that run's own fixed parts plus the chunks alone on 2 workers. No change to
    what the main process does during the cases can bring the ratio above it.
    """
    if cache_folder() is not None:
        _run(500, 2)
    per_round = []
    failed = 0
    for k in range(rounds):
        # Each round in the other order, and the chunks alone in the reverse of the runs: the
        # machine's speed drifts over minutes, and a drift then favours neither side.
        order = (1, 2) if k % 2 == 0 else (2, 1)
        this_round = {1: {}, 2: {}}
        for workers in order:
            # CPU (main process, worker processes): the workers are this process's children,
            # counted once the cluster has closed and waited for them.
            wall, f, cpu, times = _run_timed(n_cases, workers, executor="dask")
            failed += f
            this_round[workers].update(wall=wall, cpu=cpu, times=times)
        for workers in reversed(order):
            this_round[workers]["chunks"] = _chunks_alone(n_cases, workers)
        per_round.append(this_round)

    def median(values):
        return float(statistics.median(values))

    def med(workers, get):
        return median([get(r[workers]) for r in per_round])

    def fixed(entry) -> float:
        t = entry["times"]
        return t.workers_up_s + t.workers_stop_s + t.tables_s + t.rest_s

    walls = {w: med(w, lambda e: e["wall"]) for w in (1, 2)}
    per_case = {w: wall / n_cases for w, wall in walls.items()}
    ratios = [r[1]["wall"] / r[2]["wall"] for r in per_round]
    chunk_ratios = [r[1]["chunks"] / r[2]["chunks"] for r in per_round]
    free = [r[1]["wall"] / (fixed(r[2]) + r[2]["chunks"]) for r in per_round]
    cpu_bound = [r[1]["wall"] / (0.5 * sum(r[2]["cpu"])) for r in per_round]

    def per_case_row(walls_s):
        ms = [1e3 * wall / n_cases for wall in walls_s]
        return {"median_ms": median(ms), "min_ms": min(ms), "max_ms": max(ms),
                "repeats": len(ms), "ratio_to_baseline": median(ms) / (1e3 * per_case[1])}

    results = {name: per_case_row([r[workers][what] for r in per_round])
               for name, workers, what in (("dask_2", 2, "wall"), ("dask_1", 1, "wall"),
                                           ("dask_2_chunks_alone", 2, "chunks"),
                                           ("dask_1_chunks_alone", 1, "chunks"))}
    rounded = lambda values: ", ".join(f"{v:.2f}" for v in values)  # noqa: E731
    return {
        "benchmark": f"sweep_dask_{n_cases}",
        "baseline": "dask_1 (time per case, median of the rounds)",
        "description": f"{n_cases} cases (LQR re-designed per case + 10-s nonlinear run) through "
                       "executor dask on a LocalCluster of 1 and 2 workers, cluster start-up "
                       f"included; {rounds} rounds, in turn 1-2 and 2-1. The chunks alone: the "
                       "same cases made beforehand, on a cluster already up",
        "results": results,
        "cases_per_s_dask_1": n_cases / walls[1],
        "cases_per_s_dask_2": n_cases / walls[2],
        "speedup_2_over_1": median(ratios),
        "speedup_2_over_1_rounds": rounded(ratios),
        "speedup_2_over_1_chunks_alone": median(chunk_ratios),
        "speedup_2_over_1_chunks_alone_rounds": rounded(chunk_ratios),
        "speedup_2_over_1_main_free": median(free),
        "speedup_2_over_1_main_free_rounds": rounded(free),
        "speedup_2_over_1_cpu_bound": median(cpu_bound),
        **{f"{part}_s_dask_{w}": med(w, lambda e, part=part: getattr(e["times"], f"{part}_s"))
           for w in (1, 2) for part in ("workers_up", "cases", "workers_stop", "tables", "rest")},
        **{f"main_cpu_s_dask_{w}": med(w, lambda e: e["cpu"][0]) for w in (1, 2)},
        **{f"worker_cpu_s_dask_{w}": med(w, lambda e: e["cpu"][1]) for w in (1, 2)},
        "failed_cases": failed,
    }
