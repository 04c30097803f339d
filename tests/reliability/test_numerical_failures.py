"""Numerically bad input: each bad case ends with a recorded reason, and the sweep goes on.

Absurd values the schema cannot refuse (it checks signs and finiteness, not physics) reach the
case pipeline: they must end that case with an ``error`` text (design impossible, scenario
impossible) or a ``fell`` run (diverged, non-finite state), leave the good cases of the same chunk
untouched, and let the whole run finish with exit status 0. Values the schema can refuse (zero
masses and inertias, slopes of 90° or more, NaN) are refused at load time, naming the key.
"""

from __future__ import annotations

import contextlib
import io
import math
import textwrap

import pandas as pd
import pytest

from workbench.cli import main

ABSURD = """
name: absurd
model: {kind: planar}
controllers:
  lqr: {kind: lqr, integral: true}
  slow: {kind: lqr, integral: true, sample_hz: 2}   # designed continuous, applied at 2 Hz
  mpc: {kind: nmpc, horizon_s: 0.2, dt_s: 0.02, tilt_constraint: hard, tilt_limit_deg: 1}
scenarios:
  - {kind: initial_tilt, pitch_deg: 3, duration_s: 2}
  - {kind: push, force_N: 1e300, push_s: 0.05, start_s: 0.1, duration_s: 1}
  - {kind: trapezoid, rate_rad_s: 1e308, accel_rad_s2: 1e-308}   # ramps for ever: no duration
sweep:
  zip:
    model.params.body_mass:          [50,    1e12,  1e-12, 50,    50,    50]
    model.params.com_height:         [0.6,   0.6,   0.6,   1e-9,  1e6,   0.6]
    model.params.body_pitch_inertia: [12.48, 12.48, 1e-12, 12.48, 12.48, 12.48]
    model.slope_deg:                 [0,     0,     0,     0,     0,     89.99]
execution: {chunk_size: 64, trajectories: none}
"""
POINTS, CONTROLLERS, SCENARIOS = 6, 3, 3
METRICS = ("settling_time_s", "pitch_overshoot_deg", "max_pitch_deg", "peak_torque_Nm",
           "saturated_fraction", "control_energy_J")


@pytest.fixture(scope="module")
def absurd(tmp_path_factory):
    folder = tmp_path_factory.mktemp("absurd")
    study = folder / "absurd.yaml"
    study.write_text(ABSURD)
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = main(["run", str(study), "--out", str(folder / "results"), "--quiet"])
    table = pd.read_csv(folder / "results" / "absurd" / "cases.csv", dtype={"case_id": str})
    table["error"] = table["error"].fillna("")
    return code, out.getvalue(), table


def _rows(table, *, point: int, controller: str | None = None, scenario: str | None = None):
    """Rows of a sweep point (expansion order: controllers, then scenarios), optionally one cell."""
    names, kinds = ["lqr", "slow", "mpc"], ["initial_tilt", "push", "trapezoid"]
    start = point * CONTROLLERS * SCENARIOS
    keep = [start + c * SCENARIOS + s for c in range(CONTROLLERS) for s in range(SCENARIOS)
            if controller in (None, names[c]) and scenario in (None, kinds[s])]
    return table.iloc[keep]


def test_the_run_finishes_with_every_case_recorded(absurd):
    code, out, table = absurd
    assert code == 0
    assert len(table) == POINTS * CONTROLLERS * SCENARIOS and table["case_id"].is_unique
    errors = int((table["error"] != "").sum())
    assert f"{errors} with errors" in out


def test_every_case_has_a_reason_or_finite_metrics(absurd):
    _, _, table = absurd
    for _, row in table.iterrows():
        if row["error"]:
            # One line, the exception type first, bounded length.
            assert "\n" not in row["error"] and len(row["error"]) <= 300
            assert row["error"].split(":")[0].endswith("Error"), row["error"]
        else:
            assert row["fell"] in (True, False)
            for name in METRICS:
                assert not math.isnan(row[name]), (name, row.to_dict())
            if row["fell"]:
                assert row["fall_time_s"] > 0


def test_good_cases_are_untouched_by_bad_chunk_mates(absurd):
    _, _, table = absurd
    (nominal,) = _rows(table, point=0, controller="lqr", scenario="initial_tilt").itertuples()
    assert nominal.error == "" and not nominal.fell
    assert nominal.max_pitch_deg == pytest.approx(3.0, abs=1e-9)


def test_impossible_design_is_an_error_row(absurd):
    _, _, table = absurd
    heavy = _rows(table, point=1)  # a 10^12 kg body: no stabilizing Riccati solution
    assert len(heavy) == CONTROLLERS * SCENARIOS
    assert all("no stabilizing LQR solution" in e for e in heavy["error"])


def test_impossible_scenario_fails_alone(absurd):
    _, _, table = absurd
    ramps = table.iloc[2::SCENARIOS]
    assert all(e for e in ramps["error"])
    designed = ramps[~ramps["error"].str.contains("LQR")]
    assert len(designed) > 0 and all("OverflowError" in e for e in designed["error"])
    for controller in ("lqr", "mpc"):
        (row,) = _rows(table, point=0, controller=controller, scenario="initial_tilt").itertuples()
        assert row.error == ""


def test_non_finite_state_ends_the_run_as_fell(absurd):
    _, _, table = absurd
    # 10^300 N on the body: the state overflows in the first controller period of the push.
    (row,) = _rows(table, point=0, controller="lqr", scenario="push").itertuples()
    assert row.error == "" and row.fell
    assert row.fall_time_s == pytest.approx(0.1 + 0.01, abs=1e-9)


def test_destabilizing_controller_falls(absurd):
    _, _, table = absurd
    (row,) = _rows(table, point=0, controller="slow", scenario="initial_tilt").itertuples()
    assert row.error == "" and row.fell and row.max_pitch_deg > 45


def test_failed_solver_steps_are_counted_not_raised(absurd):
    _, _, table = absurd
    # A hard 1° tilt bound cannot hold a 3° initial tilt: the solver fails and falls back.
    (row,) = _rows(table, point=0, controller="mpc", scenario="initial_tilt").itertuples()
    assert row.error == "" and row.failed_steps > 0


REFUSED = [
    # (study body, key path the message names, message part)
    ("model: {params: {body_mass: 0, body_pitch_inertia: 0}}", "model.params", "must be > 0"),
    ("sweep: {zip: {model.params.body_mass: [50, 0], model.params.body_pitch_inertia: [12, 0]}}",
     "sweep.zip.model.params.body_mass", "must be > 0"),
    ("model: {slope_deg: 90}", "model.slope_deg", "less than 90"),
    ("sweep: {grid: {model.slope_deg: [80, 95]}}", "sweep.grid.model.slope_deg", "less than 90"),
    ("sweep: {grid: {model.params.com_height: [0.6, .nan]}}", "sweep.grid.model.params.com_height.1",
     "finite"),
    ("scenarios: [{kind: initial_tilt, pitch_deg: .nan}]", "scenarios.0.pitch_deg", "finite"),
    ("scenarios: [{kind: slope, slope_deg: 90}]", "scenarios.0", "within (-90, 90)"),
]


@pytest.mark.parametrize("body, key, message", REFUSED, ids=[r[1] for r in REFUSED])
def test_physically_void_values_are_refused_at_load(tmp_path, capsys, body, key, message):
    path = tmp_path / "void.yaml"
    path.write_text(textwrap.dedent(f"""
        name: void
        controllers: {{lqr: {{kind: lqr}}}}
        {body}
        """))
    for argv in (["validate", str(path)], ["run", str(path), "--out", str(tmp_path / "r"), "--quiet"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert f" {key}: " in err and message in err, err
    assert not (tmp_path / "r").exists()
