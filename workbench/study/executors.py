"""Executors: run chunks of cases in this process, a local process pool, or on Dask.

All three call the same pure :func:`workbench.study.evaluate.run_chunk`, so they give identical
rows; they differ only in where the work happens. Cases cross to other processes as JSON
(:meth:`~workbench.study.cases.Case.to_wire`) and are validated once where they arrive; results
come back as typed :class:`~workbench.study.evaluate.ChunkResult` records.
"""

from __future__ import annotations

import atexit
import contextlib
import gc
import logging
import multiprocessing
import os
import signal
import threading
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from workbench.numerics.interrupts import held_interrupts
from workbench.numerics.jit import PARENT_FOLDER_ENV, build_folder, stop_compilers
from workbench.study.cases import Case
from workbench.study.evaluate import KEEP_ALL, ChunkResult, TrajectoryKeep, run_chunk, run_wire_chunk

__all__ = ["execute", "executor_session", "ExecutorSession", "EXECUTORS", "dask_setup"]

EXECUTORS = ("local", "dask")
_SINGLE_THREADED = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _worker_environment() -> Iterator[None]:
    """Worker processes inherit this environment at start.

    One BLAS thread each: tiny LAPACK calls (Riccati equations of 5x5 matrices) in several
    processes, each with a BLAS thread pool the size of the machine, slow down four-fold from
    oversubscription on 2 cores. And their JIT build folders inside this process's, which this
    process removes at exit even when a worker was stopped before it could remove its own.
    """
    names = (*_SINGLE_THREADED, PARENT_FOLDER_ENV)
    saved = {name: os.environ.get(name) for name in names}
    os.environ.update({name: "1" for name in _SINGLE_THREADED})
    os.environ[PARENT_FOLDER_ENV] = build_folder()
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
    session: "ExecutorSession | None" = None,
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
    session : ExecutorSession, optional
        Workers the caller started already (:func:`executor_session`, e.g. to let them start
        while it prepares the run); ``executor``, ``workers`` and ``scheduler`` are then theirs.
    """
    if session is not None:
        session.run(tasks, trajectories=trajectories, pad_to=pad_to, on_result=on_result)
        return
    with executor_session(executor, workers, scheduler) as started:
        started.run(tasks, trajectories=trajectories, pad_to=pad_to, on_result=on_result)


class ExecutorSession:
    """Workers that stay up between batches of chunks (see :func:`executor_session`): an
    optimizer's generations, one batch each, pay for starting processes and compiling their
    loops once."""

    def __init__(self, executor: str, workers: int, pool=None, client=None):
        self.executor, self.workers = executor, workers
        self._pool, self._client = pool, client
        self._started: list[tuple[object, dict]] = []  # (future, options) of started chunks
        self._room_window: int | None = None

    def run(self, tasks: Iterable[list[Case]], *, trajectories: TrajectoryKeep = KEEP_ALL,
            pad_to: int | None = None, on_result: Callable[[ChunkResult], None]) -> None:
        """Run the tasks on the session's workers (as :func:`execute`); the chunks started
        with :meth:`start` come first."""
        # One process uses both cores through the batch's threads; several processes get one each.
        threads = 2 if self._pool is None and self._client is None else 1
        kwargs = {"trajectories": trajectories, "pad_to": pad_to, "threads": threads}
        if self._pool is None and self._client is None:
            for task in tasks:
                on_result(run_chunk(task, **kwargs))
            return
        started, self._started = self._started, []
        if any(options != kwargs for _, options in started):
            raise ValueError("chunks started with other options than the run's")
        wire = ([case.to_wire() for case in task] for task in tasks)
        if self._pool is not None:
            _bounded(lambda task: self._submit(task, kwargs), wire, self._window, on_result,
                     [future for future, _ in started])
            return
        _run_dask(self._client, wire, self._window, kwargs, on_result,
                  [future for future, _ in started])

    def start(self, task: list[Case], *, trajectories: TrajectoryKeep = KEEP_ALL,
              pad_to: int | None = None) -> None:
        """Start one chunk now, before the run that takes its result (:meth:`run`, which must
        be given the same options): a study starts its first chunks while it still surveys
        the cases. Only on worker processes (pool or Dask)."""
        if self._pool is None and self._client is None:
            raise ValueError("chunks can be started ahead only on worker processes")
        kwargs = {"trajectories": trajectories, "pad_to": pad_to, "threads": 1}
        self._started.append((self._submit([case.to_wire() for case in task], kwargs), kwargs))

    def room(self, held: int) -> int:
        """How many more chunks :meth:`start` may start now: the window (two per worker) less
        the started chunks still running, and at most ``held`` started chunks in all (their
        results wait for the run in this process's memory); 0 in this process."""
        if self._pool is None and self._client is None:
            return 0
        if self._room_window is None:  # (on Dask, asking the scheduler is a round trip)
            self._room_window = self._window
        running = sum(1 for future, _ in self._started if not future.done())
        return max(min(self._room_window - running, held - len(self._started)), 0)

    @property
    def window(self) -> int:
        """Chunks in flight at most (0 in this process)."""
        return 0 if self._pool is None and self._client is None else self._window

    def _submit(self, wire: list[str], kwargs: dict):
        if self._pool is not None:
            # The pool starts a worker inside submit when none is idle.
            with _deaf_children():
                return self._pool.submit(run_wire_chunk, wire, **kwargs)
        return self._client.submit(run_wire_chunk, wire, pure=False, **kwargs)

    def start_workers(self) -> None:
        """Have a process pool start its workers now (they spawn on demand): each imports the
        workbench and its numerical libraries (about half a second of CPU here) while the caller
        goes on (a study surveys its cases meanwhile). A no-op in-process, and on Dask, whose
        workers are up once the client is."""
        if self._pool is None:
            return
        with _deaf_children():
            for _ in range(self.workers):
                self._pool.submit(_ready)

    @property
    def _window(self) -> int:
        """Chunks in flight at most: two per worker."""
        if self._client is None:
            return 2 * self.workers
        return 2 * max(self.workers, len(self._client.nthreads()))


@contextlib.contextmanager
def executor_session(executor: str = "local", workers: int = 1,
                     scheduler: str | None = None) -> Iterator[ExecutorSession]:
    """Start the workers of ``executor`` (as :func:`execute`), yield a session that runs batches
    of chunks on them, stop them at the end (at once on Ctrl-C or an error)."""
    if executor not in EXECUTORS:
        raise ValueError(f"executor: {executor!r} is not one of {', '.join(EXECUTORS)}")
    if executor == "local" and workers <= 1:
        yield ExecutorSession(executor, workers)
        return
    if executor == "local":
        context = multiprocessing.get_context("spawn")
        # The environment holds while the pool runs: it starts workers as chunks arrive.
        with _worker_environment():
            pool = ProcessPoolExecutor(max_workers=workers, mp_context=context,
                                       initializer=_start_worker)
            try:
                yield ExecutorSession(executor, workers, pool=pool)
            except BaseException:
                # Ctrl-C (or a failure here): stop the workers now instead of letting shutdown
                # finish every queued chunk first, which looks like an ignored Ctrl-C.
                _stop_pool(pool)
                raise
            pool.shutdown(wait=True)
        return
    with _dask_client(workers, scheduler) as client:
        yield ExecutorSession(executor, workers, client=client)


def _ready() -> None:
    """A pool worker's first task (:meth:`ExecutorSession.start_workers`): receiving it imports
    this module, and with it everything a chunk needs."""


@contextlib.contextmanager
def _deaf_children() -> Iterator[None]:
    """Processes started inside begin with SIGINT blocked; this process loses no Ctrl-C.

    A Ctrl-C at the terminal reaches the whole process group, workers that are still starting
    too: before the pool's initializer runs, Python would turn it into a KeyboardInterrupt and
    print the traceback of a half-started worker. The blocked mask is inherited through fork
    and exec; here the calling thread only defers the signal (another thread, or this one on
    leaving, handles it), and a KeyboardInterrupt comes after the block.
    """
    # The mask alone does not keep a KeyboardInterrupt out of this thread: another thread takes
    # the signal and Python raises it here, in the middle of the pool's bookkeeping of the
    # worker it is starting (a run then hung after printing its last line). So the interrupt
    # is also held until submit has returned.
    with held_interrupts():
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


def _start_worker() -> None:
    """Initializer of a pool worker: this process decides what an interrupt does.

    A Ctrl-C at the terminal reaches the whole process group; a worker that raised
    KeyboardInterrupt in the middle of a chunk would print its traceback and break the pool.
    The parent stops the workers with SIGTERM instead (:func:`_stop_pool`). The worker started
    with SIGINT blocked (:func:`_deaf_children`): ignored now, a pending one is discarded.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    signal.signal(signal.SIGTERM, _stop_worker)
    _quick_exit()


def _quick_exit() -> None:
    """Let a worker process exit without the garbage collector's final passes over everything
    it loaded: with Dask or the numerical libraries imported, those took a quarter of a second
    of each worker's exit, which a pool's shutdown and a LocalCluster's close wait for (0.55 s
    to close a cluster, 0.08 s without). At exit, the objects alive then are frozen (left out
    of those passes); the operating system frees them with the process. (A worker writes no
    file that a finalizer would have to flush: its results go back to this process.)"""
    atexit.register(gc.freeze)


def _stop_worker(signum: int, frame) -> None:
    # Exit at once, without unwinding (a chunk has nothing to save), but not before the C
    # compiler this worker may be waiting on, which would outlive it and write into a removed
    # build folder.
    stop_compilers()
    os._exit(128 + signum)


@contextlib.contextmanager
def _shielded() -> Iterator[None]:
    """No second KeyboardInterrupt while the workers are being stopped (only the main thread
    can change a signal's handler)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        # None: a handler set outside Python, which cannot be put back from here.
        signal.signal(signal.SIGINT, signal.default_int_handler if previous is None else previous)


def _stop_pool(pool: ProcessPoolExecutor, grace_s: float = 2.0) -> None:
    """Stop a pool's workers without running the chunks still queued, and wait for them."""
    with _shielded():
        # The executor keeps its worker processes only in this private field (Python 3.14 adds
        # terminate_workers(), doing the same).
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            if process.exitcode is None:
                process.terminate()
        for process in processes:
            process.join(grace_s)
            if process.exitcode is None:  # still inside a long C call: SIGTERM waits for it
                process.kill()
                process.join()
        pool.shutdown(wait=True)


def _first_done(pending: set, poll_s: float = 0.2) -> tuple[set, set]:
    """``wait(pending, return_when=FIRST_COMPLETED)`` in short steps.

    A SIGINT may be delivered to any thread of this process (the pool's, BLAS's); a main thread
    blocked in one long wait would raise the KeyboardInterrupt only when a chunk finished. Each
    step's return lets Python run the signal handler.
    """
    while True:
        done, rest = wait(pending, timeout=poll_s, return_when=FIRST_COMPLETED)
        if done:
            return done, rest


def _bounded(submit: Callable, tasks: Iterable, window: int,
             on_result: Callable[[ChunkResult], None], started: Iterable = ()) -> None:
    """Submit tasks keeping at most ``window`` unfinished (counting the ``started`` futures);
    hand results on as they finish."""
    pending: set = set(started)
    for task in tasks:
        while len(pending) >= window:
            done, pending = _first_done(pending)
            for future in done:
                on_result(future.result())
        pending.add(submit(task))
    while pending:
        done, pending = _first_done(pending)
        for future in done:
            on_result(future.result())


@contextlib.contextmanager
def _dask_client(workers: int, scheduler: str | None) -> Iterator:
    """A Dask client: of the scheduler at ``scheduler``, or of a LocalCluster of ``workers``
    single-threaded processes; closed at the end (quietly after Ctrl-C)."""
    from distributed import Client, LocalCluster

    cluster = None
    if scheduler is None:
        with _worker_environment():
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, preload=[__name__])
        client = Client(cluster)
    else:
        client = Client(scheduler)
    stopped = False
    try:
        yield client
    except BaseException:
        stopped = True
        raise
    finally:
        # Stopped half-way (Ctrl-C), the cluster's shutdown logs how it stopped busy workers:
        # not news to someone who pressed Ctrl-C.
        with _shielded(), _quiet("distributed") if stopped else contextlib.nullcontext():
            client.close()
            if cluster is not None:
                cluster.close()


def _run_dask(client, tasks: Iterable[list[str]], window: int, kwargs: dict,
              on_result: Callable[[ChunkResult], None], started: list = ()) -> None:
    from distributed import as_completed as dask_completed

    pending = dask_completed(list(started))
    in_flight = len(started)
    for task in tasks:
        while in_flight >= window:
            on_result(next(pending).result())
            in_flight -= 1
        pending.add(client.submit(run_wire_chunk, task, pure=False, **kwargs))
        in_flight += 1
    for future in pending:
        on_result(future.result())


@contextlib.contextmanager
def _quiet(logger: str) -> Iterator[None]:
    log = logging.getLogger(logger)
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        log.setLevel(level)


def dask_setup(worker) -> None:
    """Preload of the LocalCluster's workers (``preload=[this module]``): as the pool's workers,
    they leave SIGINT to the command, which closes the cluster (a Ctrl-C at the terminal
    reaches them too, and each would print a traceback), and exit quickly
    (:func:`_quick_exit`)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    _quick_exit()
    # Closing the cluster after Ctrl-C cancels the chunks in flight; each worker then logs a
    # warning per cancelled task. Only that message is dropped: any other warning still shows.
    logging.getLogger("distributed.worker.state_machine").addFilter(_NotACancellation())


class _NotACancellation(logging.Filter):
    """Drops a worker's "... ended with CancelledError" records (the chunks Ctrl-C cancelled)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "ended with CancelledError" not in record.getMessage()
