"""Executors: run chunks of cases in this process, a local process pool, or on Dask.

All three call the same pure :func:`workbench.study.evaluate.run_chunk`, so they give identical
rows; they differ only in where the work happens. Cases cross to other processes as JSON
(:meth:`~workbench.study.cases.Case.to_wire`) and are validated once where they arrive; results
come back as typed :class:`~workbench.study.evaluate.ChunkResult` records.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, as_completed, wait

from workbench.study.cases import Case
from workbench.study.evaluate import KEEP_ALL, ChunkResult, TrajectoryKeep, run_chunk, run_wire_chunk

__all__ = ["execute", "EXECUTORS"]

EXECUTORS = ("local", "dask")
_SINGLE_THREADED = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _one_blas_thread_per_worker() -> Iterator[None]:
    """Worker processes inherit this environment at start.

    Tiny LAPACK calls (Riccati equations of 5x5 matrices) in several processes, each with a BLAS
    thread pool the size of the machine, slow down four-fold from oversubscription on 2 cores.
    """
    saved = {name: os.environ.get(name) for name in _SINGLE_THREADED}
    os.environ.update({name: "1" for name in _SINGLE_THREADED})
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def execute(
    tasks: Iterable[list[Case]],
    *,
    executor: str = "local",
    workers: int = 1,
    scheduler: str | None = None,
    trajectories: TrajectoryKeep = KEEP_ALL,
    pad_to: int | None = None,
    on_result: Callable[[ChunkResult], None],
) -> None:
    """Run every task (a chunk of cases) and hand each result to ``on_result`` as it finishes.

    ``tasks`` may be a generator: it is consumed as workers free up (at most two tasks per
    worker in flight), so a large sweep is never expanded, serialized or queued whole.

    Parameters
    ----------
    executor : {"local", "dask"}
        ``local`` with one worker runs in this process; with more, a process pool ("spawn"
        start method: CasADi's threads and fork do not mix). ``dask`` submits to the scheduler at
        ``scheduler`` or, without one, to a LocalCluster of ``workers`` processes.
    trajectories : TrajectoryKeep
        Which sampled trajectories the chunks return (see :mod:`workbench.study.retention`).
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor: {executor!r} is not one of {', '.join(EXECUTORS)}")
    # One process uses both cores through the batch's threads; several processes get one each.
    threads = 2 if executor == "local" and workers <= 1 else 1
    kwargs = {"trajectories": trajectories, "pad_to": pad_to, "threads": threads}
    if executor == "local" and workers <= 1:
        for task in tasks:
            on_result(run_chunk(task, **kwargs))
        return
    wire = ([case.to_wire() for case in task] for task in tasks)
    if executor == "local":
        context = multiprocessing.get_context("spawn")
        with _one_blas_thread_per_worker(), ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            _bounded(lambda task: pool.submit(run_wire_chunk, task, **kwargs), wire, 2 * workers,
                     on_result)
        return
    _execute_dask(wire, workers, scheduler, kwargs, on_result)


def _bounded(submit: Callable, tasks: Iterable, window: int,
             on_result: Callable[[ChunkResult], None]) -> None:
    """Submit tasks keeping at most ``window`` unfinished; hand results on as they finish."""
    pending: set = set()
    for task in tasks:
        pending.add(submit(task))
        if len(pending) >= window:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                on_result(future.result())
    for future in as_completed(pending):
        on_result(future.result())


def _execute_dask(tasks: Iterable[list[str]], workers: int, scheduler: str | None, kwargs: dict,
                  on_result: Callable[[ChunkResult], None]) -> None:
    from distributed import Client, LocalCluster, as_completed as dask_completed

    cluster = None
    if scheduler is None:
        with _one_blas_thread_per_worker():
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        window = 2 * max(workers, len(client.nthreads()) if scheduler is not None else workers)
        pending = dask_completed()
        in_flight = 0
        for task in tasks:
            pending.add(client.submit(run_wire_chunk, task, pure=False, **kwargs))
            in_flight += 1
            if in_flight >= window:
                on_result(next(pending).result())
                in_flight -= 1
        for future in pending:
            on_result(future.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
