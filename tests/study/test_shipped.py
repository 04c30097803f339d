"""Every shipped study validates and runs."""

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pandas as pd
import pytest

STUDIES = sorted((Path(__file__).resolve().parents[2] / "studies").glob("*.yaml"))


def test_there_are_shipped_studies():
    names = {p.stem for p in STUDIES}
    assert {"mass", "com_height", "slope", "design_trade"} <= names


# The studies are independent (separate output folders), so they run side by side in a pool of
# worker processes, one per core, the longest first; each test waits for its own study. A worker
# makes exactly the calls this module used to make in-process — ``main(["validate", path])``
# then ``main(["run", path, "--out", out, "--quiet"])`` — and returns both exit codes, which are
# asserted to be 0 as before. Nothing about the run changes: the same CLI entry point, arguments
# and results folder, only which process makes the calls. (Fresh interpreters, "spawn": a fork
# of this process would copy its threads' locks mid-state.)
def _validate_and_run(path: str, out: str) -> tuple[int, int | None]:
    from workbench.cli import main

    validated = main(["validate", path])
    return validated, main(["run", path, "--out", out, "--quiet"]) if validated == 0 else None


# Longest first, so that the short ones fill the other core meanwhile: lqr_vs_mpc (~75 s), then
# any study not listed here (a new one may be long), then the rest from the longest (measured).
_FIRST, _LAST = ("lqr_vs_mpc",), ("drive_trade", "design_trade", "planar_vs_3d", "mass", "robust",
                                  "com_height", "slope")


def _start_order(path: Path) -> tuple:
    name = path.stem
    if name in _FIRST:
        return (0, 0, name)
    return (2, _LAST.index(name), name) if name in _LAST else (1, 0, name)


@pytest.fixture(scope="module")
def shipped_runs(tmp_path_factory):
    """Each shipped study run once (the slow ones are checked by several tests)."""
    workers = max(1, min(len(STUDIES), os.cpu_count() or 1))
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
    outs = {path.stem: tmp_path_factory.mktemp(path.stem) for path in STUDIES}
    runs = {path.stem: pool.submit(_validate_and_run, str(path), str(outs[path.stem]))
            for path in sorted(STUDIES, key=_start_order)}

    def run(path):
        validated, ran = runs[path.stem].result()
        assert validated == 0, (path.stem, "validate", validated)
        assert ran == 0, (path.stem, "run", ran)
        return next(outs[path.stem].iterdir())

    yield run
    pool.shutdown(wait=True, cancel_futures=True)


@pytest.mark.parametrize("path", STUDIES, ids=lambda p: p.stem)
def test_shipped_study_validates_and_runs(path, shipped_runs):
    folder = shipped_runs(path)
    table = pd.read_csv(folder / "cases.csv")
    assert len(table) > 0 and (table["error"].isna()).all()
    assert (folder / "report.md").exists()


def test_lqr_vs_mpc_finds_each_controllers_largest_recoverable_tilt(shipped_runs):
    import json

    folder = shipped_runs(next(p for p in STUDIES if p.stem == "lqr_vs_mpc"))
    limits = {d["controller"]: d for d in json.loads((folder / "limits.json").read_text())}
    assert all(lim["status"] == "found" for lim in limits.values())
    # Planning with the 30 N m limit buys several degrees of recoverable tilt over clipping, more
    # with a longer horizon, and nothing beats the physical limit.
    lqr, mpc_1s, mpc_2s, physical = (limits[n]["value"] for n in ("lqr", "mpc_1s", "mpc_2s", "physical"))
    assert lqr + 3.0 < mpc_1s <= mpc_2s + 0.1 and mpc_2s < physical
    assert limits["physical"]["horizon_check"]["unchanged"]
    assert physical - mpc_2s <= 1.5


def test_planar_vs_3d_quantifies_the_planar_error(shipped_runs):
    folder = shipped_runs(next(p for p in STUDIES if p.stem == "planar_vs_3d"))
    table = pd.read_csv(folder / "cases.csv")
    err = table.pivot(index="scenarios.turn.rate_rad_s", columns="scenarios.turn.yaw_rate_deg_s",
                      values="planar_tilt_error_deg")
    # Straight runs: the per-plane design on the 3-D robot is exactly the planar prediction.
    assert (err[0.0] < 1e-6).all()
    # Turning: the error grows with speed and with turn rate (centripetal lean).
    turning = err.loc[:, err.columns > 0]
    assert (turning.diff(axis=0).iloc[1:] > 0).all().all() and (err.diff(axis=1).iloc[:, 1:] > 0).all().all()
    assert not table["fell"].any()


def test_drive_trade_finds_the_hardware_limits_the_formulas_predict(shipped_runs):
    # Facts the numbers must show, each from a formula:
    # - holding the 10° slope takes (M_b + M_s) g R_s sin γ ≈ 14.3 N·m at the ball; the 150 W
    #   motor at 15:1 peaks at |c| n η k_t i_max = 2.67 · 15 · 0.9 · 0.03 · 10 ≈ 10.8 N·m: it
    #   cannot hold the slope, so all of those designs fall;
    # - the 400 W motor at 30:1 needs volts for its back-EMF (k_t n |c| ≈ 5.6 V per rad/s of
    #   drive rate): the lowest supply that recovers on the slope lies between 12 and 24 V.
    import json
    import math

    folder = shipped_runs(next(p for p in STUDIES if p.stem == "drive_trade"))
    table = pd.read_csv(folder / "cases.csv")
    hold = (50 + 2.5) * 9.81 * 0.16 * math.sin(math.radians(10))
    peak = (0.16 / 0.06) * 15 * 0.9 * 0.03 * 10
    assert peak < hold
    weak = table[(table["model.drive.torque_constant_Nm_A"] == 0.03)
                 & (table["model.drive.gear_ratio"] == 15) & (table["model.slope_deg"] == 10)]
    assert len(weak) > 0 and weak["fell"].all()
    assert (table["peak_motor_current_A"] <= table["model.drive.current_limit_A"] + 1e-6).all()
    limits = {d["parameter"]: d for d in json.loads((folder / "limits.json").read_text())}
    voltage = limits["model.drive.supply_voltage_V"]
    assert voltage["status"] == "found" and 12 < voltage["value"] < 24
    assert limits["timing.computation_delay_s"]["value"] > 0.002  # the study's own delay is fine
