"""Running studies: results folder, resume, executors, kill safety, failures as data."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from tests.study.conftest import SMALL_STUDY
from workbench.cli import main
from workbench.sim.metrics import METRIC_NAMES
from workbench.study.loader import load_study
from workbench.study.results import ResultsConflict, ResultStore
from workbench.study.runner import run_study

REPO = Path(__file__).resolve().parents[2]


def test_run_writes_the_results_folder(write_study, tmp_path, capsys):
    path = write_study(SMALL_STUDY)
    assert main(["run", str(path), "--out", str(tmp_path / "res"), "--quiet"]) == 0
    out = tmp_path / "res" / "small"
    for name in ("config.resolved.yaml", "manifest.json", "cases.csv", "limits.json", "trajectories.csv"):
        assert (out / name).exists(), name
    table = pd.read_csv(out / "cases.csv", dtype={"case_id": str})
    assert len(table) == 3 * 2 * 2 * 2  # mass × com (zipped) × controllers × scenarios
    assert table["case_id"].is_unique
    for column in ("model.params.body_mass", "model.params.com_height", "controller", "scenario",
                   *METRIC_NAMES):
        assert column in table.columns, column
    assert not table["fell"].any()
    store = ResultStore(tmp_path / "res", "small")
    traj = store.trajectory(table["case_id"][0])
    assert traj["x"].shape[1] == 4 and traj["t"].size == traj["x"].shape[0]


def _times_add_up(summary) -> None:
    """The parts of a run's wall time (RunTimes) are its whole, each one non-negative."""
    parts = [summary.times.workers_up_s, summary.times.cases_s, summary.times.workers_stop_s,
             summary.times.tables_s, summary.times.rest_s]
    assert min(parts) >= 0.0
    assert sum(parts) == pytest.approx(summary.wall_s, rel=1e-12, abs=1e-12)


def test_resume_skips_finished_cases_and_fresh_reruns(write_study, tmp_path):
    config = load_study(write_study(SMALL_STUDY))
    first = run_study(config, tmp_path, progress=False)
    second = run_study(config, tmp_path, progress=False)
    assert first.ran == 24 and second.ran == 0 and second.resumed == 24
    third = run_study(config, tmp_path, progress=False, fresh=True)
    assert third.ran == 24
    for summary in (first, second, third):
        _times_add_up(summary)


def test_case_ids_are_stable_and_content_addressed(write_study):
    from workbench.study.cases import expand

    config = load_study(write_study(SMALL_STUDY))
    ids = [c.case_id for c in expand(config)]
    assert ids == [c.case_id for c in expand(load_study(write_study(SMALL_STUDY, "again.yaml")))]
    changed = load_study(write_study(SMALL_STUDY.replace("pitch_deg: 3,", "pitch_deg: 4,"), "c.yaml"))
    assert len(set(ids) & {c.case_id for c in expand(changed)}) == 12  # only the push cases remain


def _cases(path):
    return pd.read_csv(path, dtype={"case_id": str})


def test_process_pool_and_dask_give_the_same_table(write_study, tmp_path):
    config = load_study(write_study(SMALL_STUDY))
    run_study(config, tmp_path / "serial", progress=False)
    run_study(config, tmp_path / "pool", progress=False, workers=2)
    on_dask = run_study(config, tmp_path / "dask", progress=False, workers=2, executor="dask")
    _times_add_up(on_dask)
    # A LocalCluster's start is timed apart from the cases: its processes import the workbench.
    assert on_dask.times.workers_up_s > 0.05
    serial = _cases(tmp_path / "serial" / "small" / "cases.csv")
    pd.testing.assert_frame_equal(serial, _cases(tmp_path / "pool" / "small" / "cases.csv"))
    pd.testing.assert_frame_equal(serial, _cases(tmp_path / "dask" / "small" / "cases.csv"))


def test_a_fresh_pool_run_starts_its_workers_before_the_survey(write_study, tmp_path,
                                                              monkeypatch):
    """Both workers are spawned (and import) while the main process surveys the cases; a run
    with nothing left to do starts none; the table is the in-process one."""
    from workbench.study import executors, runner

    config = load_study(write_study(SMALL_STUDY))
    events = []
    real_start = executors.ExecutorSession.start_workers
    real_survey = runner.CaseSurvey.add_all

    def start(self):
        real_start(self)
        events.append(("started", len(self._pool._processes)))

    def survey(self, cases):
        events.append(("survey", None))
        return real_survey(self, cases)

    monkeypatch.setattr(executors.ExecutorSession, "start_workers", start)
    monkeypatch.setattr(runner.CaseSurvey, "add_all", survey)
    run_study(config, tmp_path / "pool", progress=False, workers=2)
    assert events == [("started", 2), ("survey", None)]
    run_study(config, tmp_path / "pool", progress=False, workers=2)  # all finished: resumed
    assert events[2:] == [("survey", None)]
    run_study(config, tmp_path / "serial", progress=False)
    pd.testing.assert_frame_equal(_cases(tmp_path / "serial" / "small" / "cases.csv"),
                                  _cases(tmp_path / "pool" / "small" / "cases.csv"))


AHEAD_STUDY = SMALL_STUDY.replace("execution: {chunk_size: 2}",
                                  "execution: {chunk_size: 2, trajectories: none}")


@pytest.mark.parametrize("executor", ["local", "dask"])
def test_a_fresh_run_on_workers_starts_its_first_chunks_while_it_surveys(
        write_study, tmp_path, monkeypatch, executor):
    """With trajectories known before the survey (none, all), the first chunks start on the
    workers (up to two per worker at a time) while the survey is still making cases; the
    chunks are plan_tasks's and the table is the in-process one."""
    from workbench.study import executors, runner
    from workbench.study.cases import iter_cases, plan_tasks

    config = load_study(write_study(AHEAD_STUDY))
    surveyed, events = [0], []
    real_add, real_start = runner.CaseSurvey.add, executors.ExecutorSession.start
    real_run = executors.ExecutorSession.run

    def add(self, case):
        surveyed[0] += 1
        real_add(self, case)

    def start(self, task, **options):
        events.append(("start", surveyed[0], [c.index for c in task]))
        real_start(self, task, **options)

    def run(self, tasks, **options):
        def listed():
            for task in tasks:
                events.append(("run", surveyed[0], [c.index for c in task]))
                yield task
        real_run(self, listed(), **options)

    monkeypatch.setattr(runner.CaseSurvey, "add", add)
    monkeypatch.setattr(executors.ExecutorSession, "start", start)
    monkeypatch.setattr(executors.ExecutorSession, "run", run)
    run_study(config, tmp_path / "ahead", progress=False, workers=2, executor=executor)
    started = [e for e in events if e[0] == "start"]
    # At least the window (two per worker), all before the survey had made its 24 cases.
    assert len(started) >= 4
    assert all(n < 24 for _, n, _ in started) and all(n == 24 for k, n, _ in events if k == "run")
    planned = [[c.index for c in task] for task in plan_tasks(iter_cases(config), 2)]
    assert [task for _, _, task in events] == planned
    run_study(config, tmp_path / "serial", progress=False)
    pd.testing.assert_frame_equal(_cases(tmp_path / "serial" / "small" / "cases.csv"),
                                  _cases(tmp_path / "ahead" / "small" / "cases.csv"))


def test_a_refused_run_writes_nothing_though_its_first_chunks_ran(write_study, tmp_path):
    from workbench.study.retention import DiskBudgetExceeded

    text = SMALL_STUDY.replace("execution: {chunk_size: 2}",
                               "execution: {chunk_size: 2, trajectories: all, disk_budget_MB: 0.01}")
    with pytest.raises(DiskBudgetExceeded):
        run_study(load_study(write_study(text)), tmp_path, progress=False, workers=2)
    assert not (tmp_path / "small").exists() or not any((tmp_path / "small").rglob("chunk-*"))
    assert not (tmp_path / "small" / "cases.csv").exists()


def test_sigkill_then_resume_gives_the_uninterrupted_table(write_study, tmp_path):
    text = SMALL_STUDY.replace("[40, 60, 80]", "[40, 45, 50, 55, 60, 65, 70, 75, 80]").replace(
        "duration_s: 2}", "duration_s: 6}")
    path = write_study(text)
    reference = tmp_path / "reference"
    assert main(["run", str(path), "--out", str(reference), "--quiet"]) == 0
    killed = tmp_path / "killed"
    chunks = killed / "small" / "chunks"
    kills = 0
    for attempt in range(3):  # kill at a different moment each time
        proc = subprocess.Popen([sys.executable, "-m", "workbench.cli", "run", str(path), "--out",
                                 str(killed), "--quiet"], cwd=REPO, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        deadline = time.time() + 60
        target = 2 + 3 * attempt
        while time.time() < deadline and proc.poll() is None:
            if chunks.exists() and len(list(chunks.glob("chunk-*.csv"))) >= target:
                break
            time.sleep(0.01)
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        kills += proc.returncode == -signal.SIGKILL
    assert kills >= 1  # the test is about killed runs: at least one must really have been killed
    assert main(["run", str(path), "--out", str(killed), "--quiet"]) == 0
    pd.testing.assert_frame_equal(_cases(reference / "small" / "cases.csv"), _cases(killed / "small" / "cases.csv"))
    assert not list(chunks.glob(".*.tmp")) and not list(chunks.glob(".traj.*"))


def test_design_failures_are_rows_not_crashes(write_study, tmp_path):
    # L = 0.1 m cannot stand on 50°: no trim, so no design; the other point runs normally.
    text = """
    name: failing
    model: {slope_deg: 50}
    controllers:
      lqr: {kind: lqr}
    scenarios:
      - {kind: initial_tilt, duration_s: 1}
    sweep: {grid: {model.params.com_height: [0.1, 0.6]}}
    """
    summary = run_study(load_study(write_study(text)), tmp_path, progress=False)
    table = _cases(tmp_path / "failing" / "cases.csv")
    assert summary.failed == 1
    assert "trim" in table.loc[0, "error"] and pd.isna(table.loc[1, "error"])


def test_dry_run_prints_count_and_estimate(write_study, capsys, tmp_path):
    assert main(["run", str(write_study(SMALL_STUDY)), "--dry-run", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "24 cases" in out and "estimated" in out
    assert not (tmp_path / "small").exists()


def test_store_refuses_names_outside_results(tmp_path):
    with pytest.raises(ValueError, match="outside"):
        ResultStore(tmp_path, "../escape")


def test_changed_study_is_not_resumed_into_a_mixed_table(write_study, tmp_path):
    first = load_study(write_study(SMALL_STUDY))
    run_study(first, tmp_path / "a", progress=False)
    changed_text = SMALL_STUDY.replace("grid: {model.params.body_mass: [40, 60, 80]}", "grid: {model.params.body_pitch_inertia: [10, 14]}")
    changed = load_study(write_study(changed_text, "changed.yaml"))
    with pytest.raises(ResultsConflict, match="model.params.body_mass"):  # never replaced unasked
        run_study(changed, tmp_path / "a", progress=False)
    summary = run_study(changed, tmp_path / "a", progress=False, fresh=True)
    assert summary.resumed == 0
    run_study(changed, tmp_path / "b", progress=False)
    pd.testing.assert_frame_equal(_cases(tmp_path / "a" / "small" / "cases.csv"),
                                  _cases(tmp_path / "b" / "small" / "cases.csv"))


def test_limits_command_keeps_the_case_record(write_study, tmp_path, capsys):
    import json

    text = SMALL_STUDY + "limits:\n  - {parameter: model.params.com_height, range: [0.3, 3.0], criterion: linear_stable, gain: fixed, scan_points: 5}\n"
    path = write_study(text)
    assert main(["run", str(path), "--out", str(tmp_path), "--quiet"]) == 0
    assert main(["limits", str(path), "--out", str(tmp_path), "--quiet"]) == 0
    manifest = json.loads((tmp_path / "small" / "manifest.json").read_text())
    assert manifest["cases"] == 24 and "limits_run" in manifest
    assert len(json.loads((tmp_path / "small" / "limits.json").read_text())) == 2


def test_results_have_the_usual_file_mode(write_study, tmp_path):
    # Temporary files are 0600; what a run leaves is 0666 less the umask (0644 under 022).
    old = os.umask(0o022)
    try:
        from workbench.study import results as results_module

        results_module._umask.cache_clear()
        path = write_study(SMALL_STUDY)
        assert main(["run", str(path), "--out", str(tmp_path), "--quiet"]) == 0
    finally:
        os.umask(old)
        results_module._umask.cache_clear()
    folder = tmp_path / "small"
    for name in ("cases.csv", "manifest.json", "report.html", "report.md", "trajectories.npz"):
        assert (folder / name).stat().st_mode & 0o777 == 0o644, name
    assert all(f.stat().st_mode & 0o777 == 0o644 for f in (folder / "figures").iterdir())
    assert all(f.stat().st_mode & 0o777 == 0o644 for f in (folder / "chunks").iterdir())


def test_a_worker_process_leaves_its_objects_out_of_the_collector_at_exit():
    """What a pool worker's initializer and a LocalCluster worker's preload set up
    (``_quick_exit``): at exit, before the interpreter's final collections, the objects alive
    are frozen, so that those passes (a quarter of a second with Dask loaded) skip them."""
    # Exit hooks run last-registered first: the one registered before the preload's set-up
    # runs after its hook, and sees what it did.
    code = ("import atexit, gc\n"
            "atexit.register(lambda: print('at exit', gc.get_freeze_count() > 0))\n"
            "from workbench.study.executors import dask_setup\n"
            "dask_setup(None)\n"
            "print('before', gc.get_freeze_count() > 0)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO,
                         check=True).stdout.splitlines()
    assert out == ["before False", "at exit True"]
