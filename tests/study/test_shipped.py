"""Every shipped study validates and runs."""

from pathlib import Path

import pandas as pd
import pytest

from workbench.cli import main

STUDIES = sorted((Path(__file__).resolve().parents[2] / "studies").glob("*.yaml"))


def test_there_are_shipped_studies():
    names = {p.stem for p in STUDIES}
    assert {"mass", "com_height", "slope", "design_trade"} <= names


@pytest.mark.parametrize("path", STUDIES, ids=lambda p: p.stem)
def test_shipped_study_validates_and_runs(path, tmp_path, capsys):
    assert main(["validate", str(path)]) == 0
    assert main(["run", str(path), "--out", str(tmp_path), "--quiet"]) == 0
    folder = next(tmp_path.iterdir())
    table = pd.read_csv(folder / "cases.csv")
    assert len(table) > 0 and (table["error"].isna()).all()
    assert (folder / "report.md").exists()


def test_lqr_vs_mpc_finds_each_controllers_largest_recoverable_tilt(tmp_path, capsys):
    import json

    path = next(p for p in STUDIES if p.stem == "lqr_vs_mpc")
    assert main(["limits", str(path), "--out", str(tmp_path), "--quiet"]) == 0
    limits = {d["controller"]: d for d in json.loads((tmp_path / "lqr_vs_mpc" / "limits.json").read_text())}
    assert limits["lqr"]["status"] == limits["mpc"]["status"] == "found"
    # Planning with the 30 N m limit buys several degrees of recoverable tilt over clipping.
    assert limits["mpc"]["value"] > limits["lqr"]["value"] + 3.0


def test_planar_vs_3d_quantifies_the_planar_error(tmp_path, capsys):
    path = next(p for p in STUDIES if p.stem == "planar_vs_3d")
    assert main(["run", str(path), "--out", str(tmp_path), "--quiet"]) == 0
    table = pd.read_csv(tmp_path / "planar_vs_3d" / "cases.csv")
    err = table.pivot(index="scenarios.turn.rate_rad_s", columns="scenarios.turn.yaw_rate_deg_s",
                      values="planar_tilt_error_deg")
    # Straight runs: the per-plane design on the 3-D robot is exactly the planar prediction.
    assert (err[0.0] < 1e-6).all()
    # Turning: the error grows with speed and with turn rate (centripetal lean).
    turning = err.loc[:, err.columns > 0]
    assert (turning.diff(axis=0).iloc[1:] > 0).all().all() and (err.diff(axis=1).iloc[:, 1:] > 0).all().all()
    assert not table["fell"].any()
