"""One run per results folder: concurrent runs are refused, stale locks are recovered.

Also the resume guard for killed runs: chunks are resumed only by the configuration and code
that wrote them, even when the run died before writing its manifest.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time

import pytest

from tests.reliability.helpers import kill_group, start_run, sweep_study
from workbench.cli import main
from workbench.study import results as results_module
from workbench.study.loader import load_study
from workbench.study.lock import LOCK_NAME, RunLockedError, read_holder, run_lock
from workbench.study.results import ResultsConflict, config_differences
from workbench.study.runner import run_study


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _write_lock(folder, **fields) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    record = {"pid": _dead_pid(), "host": socket.gethostname(), "started": "2024-01-01T00:00:00+00:00",
              "proc_start": None, **fields}
    (folder / LOCK_NAME).write_text(json.dumps(record))


@pytest.fixture
def small(tmp_path):
    path = tmp_path / "small.yaml"
    path.write_text(sweep_study("small", 3, duration_s=1.0))
    return load_study(path), path


@pytest.mark.slow
def test_second_run_on_a_busy_folder_exits_2_naming_the_holder(tmp_path, capsys):
    study = tmp_path / "busy.yaml"
    study.write_text(sweep_study("busy", 41, duration_s=10.0))
    out = tmp_path / "results"
    first = start_run(study, out, tmp_path / "tmp", log=tmp_path / "first.log")
    try:
        deadline = time.monotonic() + 60
        holder = None
        while time.monotonic() < deadline and first.poll() is None:
            holder = read_holder(out / "busy" / LOCK_NAME)
            if holder is not None and holder.pid == first.pid:
                break
            time.sleep(0.005)
        assert holder is not None and holder.pid == first.pid, (tmp_path / "first.log").read_text()
        for command in ("run", "limits"):
            assert main([command, str(study), "--out", str(out), "--quiet"]) == 2
            err = capsys.readouterr().err
            assert err.startswith("workbench: error: ") and len(err.strip().splitlines()) == 1, err
            assert "in use by another run" in err and f"pid {first.pid}" in err, err
            assert f"on host {holder.host} since {holder.started}" in err, err
        # The refused runs changed nothing: the first one finishes its whole table.
        assert first.wait(timeout=300) == 0, (tmp_path / "first.log").read_text()
    finally:
        if first.poll() is None:
            kill_group(first)
    table = (out / "busy" / "cases.csv").read_text().splitlines()
    assert len(table) == 1 + 41 * 2 * 2
    assert not (out / "busy" / LOCK_NAME).exists()


def test_stale_lock_of_a_dead_pid_is_recovered_with_a_notice(small, tmp_path, capsys):
    config, _ = small
    pid = _dead_pid()
    _write_lock(tmp_path / "small", pid=pid)
    summary = run_study(config, tmp_path, progress=False)
    assert summary.ran == 12
    err = capsys.readouterr().err
    assert f"recovered a stale lock in {tmp_path / 'small'} left by pid {pid}" in err, err
    assert "no longer running" in err
    assert not (tmp_path / "small" / LOCK_NAME).exists()


def test_re_used_pid_is_not_mistaken_for_the_holder(small, tmp_path, capsys):
    config, _ = small
    # A live process with the recorded pid, but started at another time: not the holder.
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        _write_lock(tmp_path / "small", pid=sleeper.pid, proc_start="1")
        run_study(config, tmp_path, progress=False)
        assert f"left by pid {sleeper.pid}" in capsys.readouterr().err
    finally:
        sleeper.kill()
        sleeper.wait()


def test_recorded_live_holder_is_refused_even_without_its_flock(small, tmp_path):
    # E.g. a file system that does not share flock between clients: the record still protects.
    config, _ = small
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        from workbench.study.lock import _proc_start

        _write_lock(tmp_path / "small", pid=sleeper.pid, proc_start=_proc_start(sleeper.pid))
        with pytest.raises(RunLockedError, match=f"pid {sleeper.pid} .*still alive"):
            run_study(config, tmp_path, progress=False)
        assert not (tmp_path / "small" / "config.resolved.yaml").exists()  # nothing touched
    finally:
        sleeper.kill()
        sleeper.wait()


def test_lock_from_another_host_is_refused(small, tmp_path):
    config, _ = small
    _write_lock(tmp_path / "small", host="elsewhere.example", pid=1)
    with pytest.raises(RunLockedError, match="on host elsewhere.example .*another host"):
        run_study(config, tmp_path, progress=False)


def test_lock_is_exclusive_within_one_process_and_released_after_errors(small, tmp_path, monkeypatch):
    folder = tmp_path / "x"
    with run_lock(folder) as me:
        assert me.pid == os.getpid() and read_holder(folder / LOCK_NAME) == me
        with pytest.raises(RunLockedError, match="its lock is held"):
            with run_lock(folder):
                pass
        with run_lock(tmp_path / "another-study"):  # other folders are not blocked
            pass
    assert not (folder / LOCK_NAME).exists()
    # A run that fails half-way lets go of the folder.
    config, _ = small
    import workbench.study.runner as runner

    def boom(*args, **kwargs):
        raise RuntimeError("worker lost")

    monkeypatch.setattr(runner, "execute", boom)
    with pytest.raises(RuntimeError, match="worker lost"):
        run_study(config, tmp_path, progress=False)
    assert not (tmp_path / "small" / LOCK_NAME).exists()
    monkeypatch.undo()
    assert run_study(config, tmp_path, progress=False).ran == 12


def test_killed_run_is_not_resumed_by_other_code(small, tmp_path, monkeypatch, capsys):
    config, _ = small
    run_study(config, tmp_path, progress=False)
    (tmp_path / "small" / "manifest.json").unlink()  # as if killed before the manifest
    assert run_study(config, tmp_path, progress=False).resumed == 12  # same code: resumed
    (tmp_path / "small" / "manifest.json").unlink()
    monkeypatch.setattr(results_module, "code_fingerprint", lambda: "edited since")
    summary = run_study(config, tmp_path, progress=False)
    assert summary.resumed == 0 and summary.ran == 12
    assert "not resuming earlier results (the workbench code changed)" in capsys.readouterr().out


def test_killed_run_of_another_configuration_is_kept_not_replaced(small, tmp_path):
    config, path = small
    run_study(config, tmp_path, progress=False)
    (tmp_path / "small" / "manifest.json").unlink()  # killed: only the chunks' origin stamp
    before = sorted(p.name for p in (tmp_path / "small" / "chunks").iterdir())
    other = path.with_name("other.yaml")
    other.write_text(path.read_text().replace("pitch_deg: 3,", "pitch_deg: 4,"))
    with pytest.raises(ResultsConflict, match=r"another configuration.*scenarios\.0\.pitch_deg"):
        run_study(load_study(other), tmp_path, progress=False)
    assert sorted(p.name for p in (tmp_path / "small" / "chunks").iterdir()) == before
    summary = run_study(load_study(other), tmp_path, progress=False, fresh=True)
    assert summary.resumed == 0 and summary.ran == 12


def test_finished_run_of_another_configuration_is_refused_with_exit_2(small, tmp_path, capsys):
    config, path = small
    run_study(config, tmp_path, progress=False)
    cases_before = (tmp_path / "small" / "cases.csv").read_text()
    other = path.with_name("other.yaml")
    other.write_text(path.read_text().replace("pitch_deg: 3,", "pitch_deg: 4,"))
    args = ["run", str(other), "--out", str(tmp_path), "--quiet", "--no-report"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "--fresh" in err and "another name" in err and "scenarios.0.pitch_deg" in err
    assert (tmp_path / "small" / "cases.csv").read_text() == cases_before  # untouched
    assert main(["limits", str(other), "--out", str(tmp_path)]) == 2  # limits-only too
    assert (tmp_path / "small" / "cases.csv").read_text() == cases_before
    assert main(args + ["--fresh"]) == 0
    assert (tmp_path / "small" / "cases.csv").read_text() != cases_before


def test_config_differences_name_the_dotted_keys():
    old = {"name": "a", "model": {"params": {"body_mass": 50.0}}, "scenarios": [{"x": 1}, {"x": 2}]}
    new = {"name": "a", "model": {"params": {"body_mass": 60.0}}, "scenarios": [{"x": 1}, {"x": 3}],
           "limits": []}
    assert config_differences(old, new) == ["limits", "model.params.body_mass", "scenarios.1.x"]
    assert config_differences(old, old) == []
    assert config_differences({"s": [1]}, {"s": [1, 2]}) == ["s"]


def test_chunks_of_unknown_origin_are_not_resumed(small, tmp_path, capsys):
    # Chunks with neither an origin stamp nor a manifest (a killed run of older code).
    config, _ = small
    run_study(config, tmp_path, progress=False)
    (tmp_path / "small" / "manifest.json").unlink()
    (tmp_path / "small" / "chunks" / "origin.json").unlink()
    assert run_study(config, tmp_path, progress=False).resumed == 0
    assert "chunks of unknown origin" in capsys.readouterr().out


def test_how_a_study_runs_or_newer_fields_are_not_another_configuration(small, tmp_path):
    import yaml

    config, path = small
    run_study(config, tmp_path, progress=False)
    # More workers and another description: the same study, run again (nothing refused).
    other = path.with_name("other.yaml")
    other.write_text(path.read_text().replace("execution: {chunk_size: 2}",
                                              "description: again\nexecution: {chunk_size: 3, workers: 1}"))
    run_study(load_study(other), tmp_path, progress=False)
    # A field that newer code added is absent from an older run's resolved configuration.
    resolved = tmp_path / "small" / "config.resolved.yaml"
    old = yaml.safe_load(resolved.read_text())
    del old["execution"]["disk_budget_MB"]
    resolved.write_text(yaml.safe_dump(old, sort_keys=False))
    manifest = tmp_path / "small" / "manifest.json"
    manifest.write_text(manifest.read_text().replace('"config_hash": "', '"config_hash": "x'))
    assert run_study(load_study(other), tmp_path, progress=False).ran == 12


def test_a_report_of_a_folder_being_written_is_refused_and_fresh_clears_the_old_report(tmp_path,
                                                                                        capsys):
    from workbench.cli import main
    from workbench.study.results import ResultStore

    folder = tmp_path / "s"
    folder.mkdir()
    (folder / "manifest.json").write_text("{}")
    with run_lock(folder):
        assert main(["report", str(folder)]) == 2
        err = capsys.readouterr().err
        assert "being written by a run in progress" in err and f"pid {os.getpid()}" in err
    # --fresh (ResultStore.clear) takes the report of the removed results with them.
    (folder / "report.html").write_text("<html>old</html>")
    (folder / "report.md").write_text("# old")
    (folder / "figures").mkdir()
    (folder / "figures" / "response_x.png").write_bytes(b"png")
    ResultStore(tmp_path, "s").clear()
    assert not (folder / "report.html").exists() and not (folder / "report.md").exists()
    assert not any((folder / "figures").iterdir())
