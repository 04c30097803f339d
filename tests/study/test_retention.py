"""What a run keeps on disk (issue: results that scale): the trajectory policy, the failure cap,
the disk estimate and budget, the Parquet table, and reports from the saved files alone."""

from __future__ import annotations

import json
import shutil
import zipfile

import numpy as np
import pandas as pd
import pytest

from tests.study.conftest import SMALL_STUDY
from workbench.cli import main
from workbench.report.results_data import load_results
from workbench.study.cases import expand
from workbench.study.loader import StudyError, load_study
from workbench.study.retention import (DiskBudgetExceeded, drawn_case_ids, estimate_disk,
                                       misses_requirements)
from workbench.study.runner import run_study

# SMALL_STUDY: grid (3 masses) × zip (2 heights) = 6 points × 2 controllers × 2 scenarios = 24
# cases; FALLING adds a start at 40°, beyond any recovery: 36 cases, 12 of which fall.
FALLING = SMALL_STUDY.replace(
    "  - {kind: initial_tilt, pitch_deg: 3, duration_s: 2}",
    "  - {kind: initial_tilt, pitch_deg: 3, duration_s: 2}\n"
    "  - {kind: initial_tilt, pitch_deg: 40, duration_s: 1}")


def _stored_ids(folder) -> set[str]:
    path = folder / "trajectories.npz"
    if not path.exists():
        return set()
    with zipfile.ZipFile(path) as archive:
        return {n.split("/", 1)[0] for n in archive.namelist() if n.endswith("/x.npy")}


def test_drawn_cases_are_the_first_point_and_each_axis_extremes(write_study):
    cases = expand(load_study(write_study(SMALL_STUDY)))
    drawn = drawn_case_ids(cases)
    first = cases[0].point
    at_first = {c.case_id for c in cases if c.point == first}
    assert at_first <= drawn and len(at_first) == 4  # 2 controllers × 2 scenarios
    for axis in first:
        for pick in (min, max):
            value = pick(c.point[axis] for c in cases)
            for controller in ("soft", "stiff"):
                for scenario in (0, 1):
                    group = [c for c in cases if c.controller_name == controller
                             and c.scenario_index == scenario and c.point[axis] == value]
                    assert min(group, key=lambda c: c.index).case_id in drawn
    # first point (4) + per axis 2 extremes × 4 groups, some of them the first point itself
    assert len(drawn) < len(cases) and len(drawn) <= 4 + 2 * 2 * 4


def test_default_policy_keeps_the_drawn_runs_and_the_first_failures(write_study, tmp_path):
    text = FALLING.replace("execution: {chunk_size: 2}",
                           "execution: {chunk_size: 2, failure_trajectories: 3}")
    config = load_study(write_study(text))
    cases = expand(config)
    run_study(config, tmp_path, progress=False)
    folder = tmp_path / "small"
    table = pd.read_csv(folder / "cases.csv", dtype={"case_id": str})
    assert int(table["fell"].sum()) == 12  # every 40° start falls, none of the others
    failing = table.loc[misses_requirements(table, np.full(len(table), 30.0)), "case_id"].tolist()
    drawn = drawn_case_ids(cases)
    expected = drawn | set(failing[:3])  # the table is in expansion order
    assert _stored_ids(folder) == expected, "drawn runs plus the first 3 failures"
    assert set(failing) - expected  # the cap is what leaves the others out
    # chunk trajectories moved into trajectories.npz; only resume tables stay in chunks/
    assert not list((folder / "chunks").glob("*.npz"))
    # the stored runs are at the plotting rate (50 Hz) from the 100-Hz loop
    stored = load_results(folder).trajectory(table["case_id"][0])
    assert np.allclose(np.diff(stored["t"]), 0.02, atol=1e-6)


def test_all_and_none_policies(write_study, tmp_path):
    for policy, expect in (("all", 24), ("none", 0)):
        text = SMALL_STUDY.replace("execution: {chunk_size: 2}",
                                   f"execution: {{chunk_size: 2, trajectories: {policy}, "
                                   "trajectory_rate_Hz: null}")
        run_study(load_study(write_study(text)), tmp_path / policy, progress=False)
        folder = tmp_path / policy / "small"
        assert len(_stored_ids(folder)) == expect
        if expect:
            stored = load_results(folder).trajectory(
                pd.read_csv(folder / "cases.csv", dtype={"case_id": str})["case_id"][5])
            assert np.allclose(np.diff(stored["t"]), 0.01, atol=1e-6)  # every sample


def test_failure_flags_follow_the_report_requirements():
    table = pd.DataFrame({
        "error": ["", "boom", "", "", "", ""],
        "fell": [False, False, True, False, False, False],
        "peak_torque_Nm": [10.0, np.nan, 10.0, 31.0, 10.0, 10.0],
        "scenario_kind": ["push", "push", "push", "push", "velocity_pulse", "velocity_pulse"],
        "pitch_overshoot_deg": [np.nan, np.nan, np.nan, np.nan, 12.0, 5.0],
        "settling_time_s": [np.nan, np.nan, np.nan, np.nan, 5.5, 5.5],
    })
    got = misses_requirements(table, np.full(6, 30.0))
    assert got.tolist() == [False, True, True, True, True, False]


def test_report_renders_from_the_saved_files_alone(write_study, tmp_path):
    # As in a clone: the chunk folder (resume data, not committed) is gone.
    path = write_study(FALLING)
    assert main(["run", str(path), "--out", str(tmp_path), "--quiet", "--no-report"]) == 0
    shutil.rmtree(tmp_path / "small" / "chunks")
    assert main(["report", str(tmp_path / "small")]) == 0
    md = (tmp_path / "small" / "report.md").read_text()
    assert "## Time responses" in md and "response_" in md


def test_disk_budget_refuses_before_any_case_runs(write_study, tmp_path, capsys):
    text = SMALL_STUDY.replace("execution: {chunk_size: 2}",
                               "execution: {chunk_size: 2, trajectories: all, disk_budget_MB: 0.01}")
    path = write_study(text)
    assert main(["run", str(path), "--out", str(tmp_path), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "disk: at most" in out and "would be refused" in out
    assert main(["run", str(path), "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "execution.disk_budget_MB" in err and "execution.trajectories" in err
    assert not (tmp_path / "small" / "chunks").exists() and not (tmp_path / "small" / "cases.csv").exists()
    with pytest.raises(DiskBudgetExceeded):
        run_study(load_study(path), tmp_path, progress=False)
    # Earlier results of the study survive a refused run, even one asked to start fresh.
    fits = write_study(SMALL_STUDY, "fits.yaml")
    assert main(["run", str(fits), "--out", str(tmp_path), "--quiet", "--no-report"]) == 0
    before = {f.name: f.read_bytes() for f in (tmp_path / "small").iterdir() if f.is_file()}
    assert main(["run", str(path), "--out", str(tmp_path), "--quiet", "--fresh"]) == 2
    assert {f.name: f.read_bytes() for f in (tmp_path / "small").iterdir() if f.is_file()} == before


def test_disk_estimate_bounds_what_is_written(write_study, tmp_path):
    for policy in ("report", "all"):
        text = FALLING.replace("execution: {chunk_size: 2}",
                               f"execution: {{chunk_size: 2, trajectories: {policy}}}")
        config = load_study(write_study(text))
        estimate = estimate_disk(config, expand(config))
        run_study(config, tmp_path / policy, progress=False)
        folder = tmp_path / policy / "small"
        written = sum(f.stat().st_size for f in folder.rglob("*") if f.is_file()
                      and f.name not in ("manifest.json", "config.resolved.yaml", "limits.json"))
        assert written <= estimate.total_bytes, (policy, written, estimate)
        assert written >= 0.2 * estimate.total_bytes, (policy, written, estimate)


@pytest.mark.parametrize("setting, key", [
    ("disk_budget_MB: -5", "execution.disk_budget_MB"),
    ("trajectories: some", "execution.trajectories"),
    ("failure_trajectories: -1", "execution.failure_trajectories"),
    ("trajectory_rate_Hz: 0", "execution.trajectory_rate_Hz"),
    ("tables: xlsx", "execution.tables"),
])
def test_bad_retention_settings_name_the_key(write_study, setting, key):
    text = SMALL_STUDY.replace("execution: {chunk_size: 2}", f"execution: {{chunk_size: 2, {setting}}}")
    with pytest.raises(StudyError, match=key.replace(".", r"\.")) as info:
        load_study(write_study(text))
    if "trajectories: some" in setting:
        assert "report" in str(info.value) and "all" in str(info.value)


def test_parquet_table_is_read_by_the_report_and_equals_the_csv(write_study, tmp_path):
    text = FALLING.replace("execution: {chunk_size: 2}",
                           "execution: {chunk_size: 2, tables: csv+parquet}")
    run_study(load_study(write_study(text)), tmp_path, progress=False)
    folder = tmp_path / "small"
    parquet = pd.read_parquet(folder / "cases.parquet")
    csv = pd.read_csv(folder / "cases.csv", dtype={"case_id": str})
    assert list(parquet.columns) == list(csv.columns)
    for column in csv.columns:
        a, b = parquet[column], csv[column]
        if pd.api.types.is_numeric_dtype(b) and not pd.api.types.is_bool_dtype(b):
            np.testing.assert_allclose(a.to_numpy(float), b.to_numpy(float), rtol=0, atol=0)
        else:
            assert a.fillna("").astype(str).tolist() == b.fillna("").astype(str).tolist(), column
    (folder / "cases.csv").unlink()  # the report reads the Parquet table on its own
    assert len(load_results(folder).cases) == len(csv)
    assert main(["report", str(folder)]) == 0
    only = text.replace("tables: csv+parquet", "tables: parquet")
    run_study(load_study(write_study(only, "only.yaml")), tmp_path / "p", progress=False)
    assert (tmp_path / "p" / "small" / "cases.parquet").exists()
    assert not (tmp_path / "p" / "small" / "cases.csv").exists()
    manifest = json.loads((tmp_path / "p" / "small" / "manifest.json").read_text())
    assert manifest["cases"] == 36
