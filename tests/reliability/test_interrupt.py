"""Ctrl-C a ``workbench run``: exit 130, one line saying what was saved, and a clean machine.

Two moments, each in a console-script subprocess with its own TMPDIR (where the JIT build
folders go):

* while a 2-process pool writes chunks, SIGINT to the whole process group (what a terminal's
  Ctrl-C does: the workers get it too); the same command then resumes and completes;
* while the C compiler builds the first compiled loop, SIGINT to the command alone. CasADi's
  shell compiler runs it under ``system()``, which ignores SIGINT in the caller: this SIGINT was
  lost and the run went on to the end.

Facts checked each time: exit status 130; stderr is exactly one ``workbench: interrupted; …``
line naming the saved cases and the way to resume, with no traceback and no CasADi warning; no
``workbench-jit-*`` folder is left in TMPDIR; the folder's lock is released; and no process the
run started outlives it (the pool's workers, the compiler).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from pydantic import BaseModel, model_serializer

from tests.reliability.helpers import REPO, console, environment, kill_group, sweep_study
from workbench import cli
from workbench.numerics.interrupts import held_interrupts, interrupted, noting_interrupts
from workbench.numerics.jit import have_compiler
from workbench.study.lock import LOCK_NAME

needs_compiler = pytest.mark.skipif(not have_compiler(), reason="needs a C compiler (compiled loops)")


@pytest.fixture
def python_sigint():
    """Python's own SIGINT handler (KeyboardInterrupt) while the test runs: the in-process tests
    send SIGINT to this process, and pytest-xdist's worker processes ignore it."""
    try:
        saved = signal.signal(signal.SIGINT, signal.default_int_handler)
    except ValueError:  # only the main thread may set a handler
        pytest.skip("the tests run outside the main thread: no SIGINT handler can be set")
    yield
    signal.signal(signal.SIGINT, saved)


needs_sigint = pytest.mark.usefixtures("python_sigint")


def _start(study: Path, out: Path, tmp: Path, *extra: str) -> subprocess.Popen:
    """``workbench run`` in its own process group, SIGINT at its default (even when this test
    runs with SIGINT ignored, as a background job does)."""
    return subprocess.Popen(
        console() + ["run", str(study), "--out", str(out), "--quiet", "--no-report", *extra],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=environment(tmp), start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _wait_for(condition, proc: subprocess.Popen, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if proc.poll() is not None or time.monotonic() > deadline:
            kill_group(proc)
            out, err = proc.communicate()
            pytest.fail(f"never saw {what} (exit {proc.returncode}): {out}{err}")
        time.sleep(0.002)


def _saved_rows(folder: Path) -> int:
    return sum(len(pd.read_csv(f, usecols=["case_id"])) for f in folder.glob("chunks/chunk-*.csv"))


def _group_gone(pgid: int, timeout_s: float = 10.0) -> bool:
    """Whether every process of the group has exited (the pool's resource tracker leaves
    shortly after the run)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


def _check_interrupted(proc: subprocess.Popen, tmp: Path, folder: Path, total: int) -> int:
    """The facts common to every interrupt; returns the cases the message says were saved."""
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (out, err)
    lines = err.splitlines()
    assert len(lines) == 1, err
    match = re.fullmatch(rf"workbench: interrupted; (\d+) of {total} cases saved in (.+); run the "
                         r"same command again to resume", lines[0])
    assert match, lines[0]
    assert Path(match.group(2)) == folder.resolve()
    for text in (out, err):
        assert "Traceback" not in text and "WARNING" not in text, text
    assert not list(tmp.glob("workbench-jit-*")), list(tmp.iterdir())
    assert not (folder / LOCK_NAME).exists()
    assert _group_gone(proc.pid), "a process of the run is still alive"
    saved = int(match.group(1))
    assert saved == _saved_rows(folder)
    return saved


@needs_compiler
@pytest.mark.slow
def test_ctrl_c_of_a_pool_run_says_what_was_saved_and_the_same_command_resumes(tmp_path):
    name, total = "ctrlc", 20 * 2 * 2
    study = tmp_path / "study.yaml"
    study.write_text(sweep_study(name, 20, duration_s=10.0, chunk_size=2))
    out, tmp = tmp_path / "results", tmp_path / "tmp"
    folder = out / name

    proc = _start(study, out, tmp, "--workers", "2")
    _wait_for(lambda: any(folder.glob("chunks/chunk-*.csv")), proc, 120, "a chunk")
    os.killpg(proc.pid, signal.SIGINT)  # the terminal's Ctrl-C: the workers get it too
    saved = _check_interrupted(proc, tmp, folder, total)
    assert 0 < saved < total  # interrupted mid-run, not before or after

    again = _start(study, out, tmp)
    stdout, stderr = again.communicate(timeout=300)
    assert again.returncode == 0, (stdout, stderr)
    # (Unless someone edits the checkout during the test: other code starts fresh by design.)
    if "the workbench code changed" not in stdout:
        assert f"{name}: {total} cases ({total - saved} run, {saved} resumed, 0 with errors)" in stdout
    assert len(pd.read_csv(folder / "cases.csv")) == total
    assert not list(tmp.glob("workbench-jit-*"))


@needs_compiler
@pytest.mark.slow
def test_ctrl_c_during_the_jit_build_is_not_lost(tmp_path):
    # A 3-D compiled loop: its C takes the compiler seconds, a wide window to interrupt.
    study = tmp_path / "study.yaml"
    study.write_text("name: build\nmodel: {kind: spatial}\ncontrollers: {lqr: {kind: lqr_per_plane}}\n"
                     "scenarios: [{kind: initial_tilt, pitch_deg: 3, duration_s: 2}]\n")
    out, tmp = tmp_path / "results", tmp_path / "tmp"
    proc = _start(study, out, tmp)
    _wait_for(lambda: list(tmp.glob("workbench-jit-*/closed_loop_*.c")), proc, 60, "the generated C")
    children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
    compiler = None
    if children.exists():  # the compiler, started just after the C is written
        _wait_for(lambda: children.read_text().split(), proc, 10, "the compiler process")
        compiler = int(children.read_text().split()[0])
    os.kill(proc.pid, signal.SIGINT)  # to the run alone, as `kill -INT` does
    start = time.monotonic()
    built = False
    while proc.poll() is None and time.monotonic() - start < 30:
        built = built or bool(list(tmp.glob("workbench-jit-*/closed_loop_*.so")))
        time.sleep(0.002)
    assert not built, "the build finished: the interrupt waited for it"
    assert _check_interrupted(proc, tmp, out / "build", 1) == 0
    if compiler is not None:
        assert not Path(f"/proc/{compiler}").exists(), "the compiler outlived the run"


class _Serialized(BaseModel):
    """A model whose serializer gets a Ctrl-C, as a study's does when one comes mid-dump."""

    x: int = 0

    @model_serializer(mode="wrap")
    def _interrupted_here(self, handler):
        os.kill(os.getpid(), signal.SIGINT)
        return handler(self)


@needs_sigint
def test_an_interrupt_that_pydantic_turns_into_an_error_still_exits_130(monkeypatch, capsys):
    # pydantic reports a KeyboardInterrupt inside a serializer as a ValueError: without the
    # record of the SIGINT this was "workbench: error: ..." with exit status 2.
    with pytest.raises(ValueError, match="KeyboardInterrupt"):
        _Serialized().model_dump()

    def validate(args):
        _Serialized().model_dump()
        return 0

    monkeypatch.setattr(cli, "_cmd_validate", validate)
    assert cli.main(["validate", "study.yaml"]) == 130
    assert capsys.readouterr().err == "workbench: interrupted; nothing was saved\n"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # put back


@needs_sigint
def test_held_interrupts_let_the_block_finish_then_raise():
    finished = []
    with noting_interrupts():
        with pytest.raises(KeyboardInterrupt):
            with held_interrupts():
                os.kill(os.getpid(), signal.SIGINT)
                finished.append(True)  # a solver that polls for signals would have stopped here
        assert finished == [True]
        assert interrupted()
    assert not interrupted()  # the record ends with its block


def test_dask_workers_drop_only_the_cancellation_warnings_of_a_ctrl_c():
    """A Ctrl-C under Dask cancels the chunks in flight; each worker would log one warning per
    cancelled task. The preload's filter drops exactly those records."""
    import logging

    from workbench.study.executors import _NotACancellation

    def record(message):
        return logging.LogRecord("distributed.worker.state_machine", logging.WARNING, __file__, 1,
                                 message, None, None)

    keep = _NotACancellation()
    assert not keep.filter(record("Async instruction for <Task cancelled name=\"execute('x')\"> "
                                  "ended with CancelledError"))
    assert keep.filter(record("Compute Failed: run_wire_chunk raised ValueError"))


def test_a_process_started_while_workers_start_begins_deaf_to_ctrl_c():
    """A worker the pool starts is deaf to SIGINT from its first instruction: a Ctrl-C that
    reached it before the pool's initializer ran printed a half-started worker's traceback."""
    from workbench.study.executors import _deaf_children

    probe = "import signal; print(int(signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, [])))"
    with _deaf_children():
        inside = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    outside = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert (inside.stdout.strip(), outside.stdout.strip()) == ("1", "0")


@needs_sigint
def test_a_ctrl_c_while_workers_start_is_deferred_not_lost():
    from workbench.study.executors import _deaf_children

    finished_inside = False
    with pytest.raises(KeyboardInterrupt):
        with noting_interrupts(), _deaf_children():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            # Not raised inside: there it could separate a started worker from the pool's record.
            finished_inside = True
        time.sleep(1.0)  # reached only if the Ctrl-C was lost
    assert finished_inside


@needs_sigint
def test_a_ctrl_c_just_after_a_chunk_is_written_is_counted_in_the_message(tmp_path, monkeypatch,
                                                                         capsys):
    # The pool-run test above found this by chance: the SIGINT came after a chunk's CSV was
    # written and before the run counted it, and the message said 0 of 80 cases were saved
    # while the folder held 2. Here the SIGINT comes at exactly that point.
    from workbench.study.results import ResultStore

    name = "counted"
    study = tmp_path / "study.yaml"
    study.write_text(sweep_study(name, 3, duration_s=0.5, chunk_size=2))
    write_chunk = ResultStore.write_chunk

    def write_then_interrupt(self, result):
        write_chunk(self, result)
        os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(ResultStore, "write_chunk", write_then_interrupt)
    out = tmp_path / "results"
    assert cli.main(["run", str(study), "--out", str(out), "--quiet", "--no-report"]) == 130
    err = capsys.readouterr().err
    match = re.fullmatch(r"workbench: interrupted; (\d+) of 12 cases saved in .+; run the same "
                         r"command again to resume\n", err)
    assert match, err
    assert int(match.group(1)) == _saved_rows(out / name) == 2
