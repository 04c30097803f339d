"""SIGKILL a ``workbench run`` at random moments, resume, and get the uninterrupted table.

A study of 324 compiled-LQR cases in 162 chunks runs once undisturbed (the reference), then into a
second folder three times, each killed with SIGKILL at a random moment after it took the folder's
lock — once while it prepares, twice while it writes chunks, at seeded random offsets into
each phase — then once to the end.
Between attempts the work left shrinks, and one attempt runs on a 2-process pool, so the resumed
table is assembled from chunks of different compositions and executors.

Facts checked:

* the resumed ``cases.csv`` is byte-identical to the reference (this study has no wall-clock
  columns: its ``solve_time_*`` columns are empty, see ``helpers.WALL_CLOCK_COLUMNS``);
* every stored trajectory equals the reference's;
* each run after a kill recovers the dead run's lock with a notice, and the folder ends with no
  lock, no temporary file and no trajectory file without its rows;
* the resume really resumed (unless the code changed between attempts, which makes it start
  fresh by design — possible only when someone edits the checkout during the test).
"""

from __future__ import annotations

import random
import re
import time
from pathlib import Path

import numpy as np
import pytest

from tests.reliability.helpers import kill_group, start_run, sweep_study
from workbench.study.lock import LOCK_NAME, read_holder
from workbench.study.results import ResultStore

NAME = "killme"
MASSES, DURATION_S, CHUNK = 81, 10.0, 2
CASES = MASSES * 2 * 2
CHUNKS = CASES // CHUNK


def _chunks(folder: Path) -> int:
    chunks = folder / NAME / "chunks"
    return len(list(chunks.glob("chunk-*.csv"))) if chunks.exists() else 0


def _wait_for_lock(folder: Path, pid: int, proc, timeout_s: float = 60.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        holder = read_holder(folder / NAME / LOCK_NAME)
        if holder is not None and holder.pid == pid:
            return True
        time.sleep(0.005)
    return False


@pytest.mark.slow
def test_sigkill_at_random_moments_then_resume_gives_the_uninterrupted_table(tmp_path):
    study = tmp_path / "study.yaml"
    study.write_text(sweep_study(NAME, MASSES, duration_s=DURATION_S, chunk_size=CHUNK))
    tmp = tmp_path / "tmp"

    # The reference, timed: lock taken -> first chunk -> last chunk.
    reference = tmp_path / "reference"
    proc = start_run(study, reference, tmp)
    start = time.monotonic()
    assert _wait_for_lock(reference, proc.pid, proc)
    t_lock = time.monotonic() - start
    t_first = t_last = None
    while proc.poll() is None:
        n = _chunks(reference)
        if n and t_first is None:
            t_first = time.monotonic() - start
        if n == CHUNKS and t_last is None:
            t_last = time.monotonic() - start
        time.sleep(0.005)
    assert proc.returncode == 0
    t_first = t_first or t_lock
    t_last = t_last or time.monotonic() - start
    startup, sweep = max(t_first - t_lock, 0.0), max(t_last - t_first, 0.1)

    killed = tmp_path / "killed"
    rng = random.Random(20240613)
    log: list[dict] = []
    for attempt in range(3):
        before = _chunks(killed)
        stale = (killed / NAME / LOCK_NAME).exists()
        workers = ["--workers", "2"] if attempt == 1 else []
        out = tmp_path / f"attempt-{attempt}.log"
        proc = start_run(study, killed, tmp, *workers, log=out)
        if not _wait_for_lock(killed, proc.pid, proc):
            kill_group(proc)
            pytest.fail(f"attempt {attempt} never took the lock: {out.read_text()}")
        # One kill while the run prepares (clearing, expanding, compiling), two while chunks
        # are being written; the moment within each phase is random.
        remaining = (CHUNKS - before) / CHUNKS
        if attempt == 1:
            delay = rng.uniform(0.0, 1.0) * startup
        else:
            delay = startup + rng.uniform(0.05, 0.95) * remaining * sweep
        time.sleep(delay)
        was_running = proc.poll() is None
        kill_group(proc)
        after = _chunks(killed)
        log.append({"attempt": attempt, "delay_s": delay, "killed": was_running,
                    "chunks_before": before, "chunks_after": after})
        if stale:
            assert "recovered a stale lock" in out.read_text(), out.read_text()
    print("kills:", log)
    mid_sweep = [e for e in log if e["killed"] and e["chunks_after"] < CHUNKS]
    assert mid_sweep, f"no attempt was killed before the sweep ended: {log}"

    final_log = tmp_path / "final.log"
    proc = start_run(study, killed, tmp, log=final_log)
    assert proc.wait(timeout=300) == 0, final_log.read_text()
    text = final_log.read_text()
    assert "recovered a stale lock" in text, text
    resumed = int(re.search(r"(\d+) resumed", text).group(1))
    if "the workbench code changed" not in text:
        assert resumed == CHUNK * log[-1]["chunks_after"], (text, log)

    ref_dir, got_dir = reference / NAME, killed / NAME
    assert (ref_dir / "cases.csv").read_bytes() == (got_dir / "cases.csv").read_bytes()
    ref_store, got_store = ResultStore(reference, NAME), ResultStore(killed, NAME)
    # The same trajectories are kept (the report's runs and the first failures), equal.
    ids = sorted(ref_store.stored_trajectory_ids())
    assert ids and set(ids) == got_store.stored_trajectory_ids()
    assert (ref_dir / "trajectories.csv").read_bytes() == (got_dir / "trajectories.csv").read_bytes()
    for cid in ids[:: max(len(ids) // 12, 1)]:
        a, b = ref_store.trajectory(cid), got_store.trajectory(cid)
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])

    chunks = got_dir / "chunks"
    assert not (got_dir / LOCK_NAME).exists()
    assert not list(got_dir.glob(".*.tmp")) and not list(chunks.glob(".*"))
    assert all(f.with_suffix(".csv").exists() for f in chunks.glob("chunk-*.npz"))
    assert (chunks / "origin.json").exists()
