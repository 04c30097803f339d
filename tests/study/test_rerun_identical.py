"""Re-running a study writes the same bytes (issue 16, item 17).

A tiny study with every kind of table the runner writes (cases, limits, linear and robust
analyses, kept trajectories) runs twice with ``--fresh`` into two folders; every file except
the run record ``manifest.json`` must be byte-identical, the measured times must sit in the
manifest and not in the documents, and every number in ``cases.csv`` must carry at most
:data:`~workbench.study.results.SIGNIFICANT_DIGITS` significant digits.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from workbench.cli import main
from workbench.sim.metrics import Metrics
from workbench.study.evaluate import CaseRow, ChunkResult
from workbench.study.results import (MEASURED_COLUMNS, MEASURED_DIGITS, SIGNIFICANT_DIGITS,
                                     ResultStore, split_wall_clock, stable_number)

# LHS com heights give 16–17-digit floats in the table's point columns, the limit search
# bisects to arbitrary values, and the robust analysis times its LMI solves: each a place where
# unrounded or measured numbers would show up.
TINY = """
name: tiny
model: {kind: planar, torque_limit_Nm: 30}
controllers:
  lqr: {kind: lqr, integral: true, design_at: nominal}
scenarios:
  - {kind: initial_tilt, pitch_deg: 3, duration_s: 2}
  - {kind: velocity_pulse, rate_rad_s: 2, start_s: 0.5, hold_s: 1.5, after_s: 1}
sweep:
  grid: {model.params.body_mass: [40, 70]}
  lhs: {n: 2, seed: 3, ranges: {model.params.com_height: [0.4, 0.9]}}
limits:
  - {parameter: model.params.com_height, range: [0.2, 3.0], criterion: linear_stable, gain: fixed, scan_points: 5}
analysis:
  linear: true
  robust: {box: {com_height: [0.5, 0.8]}, simulate: false}
execution: {chunk_size: 3}
"""


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("rerun")
    study = root / "tiny.yaml"
    study.write_text(TINY)
    folders = []
    for name in ("first", "second"):
        assert main(["run", str(study), "--out", str(root / name), "--fresh", "--quiet",
                     "--no-report"]) == 0
        folders.append(root / name / "tiny")
    return folders


def test_every_table_is_byte_identical_between_fresh_runs(two_runs):
    first, second = two_runs
    names = sorted(p.name for p in first.iterdir() if p.is_file())
    assert names == sorted(p.name for p in second.iterdir() if p.is_file())
    for expected in ("cases.csv", "limits.json", "linear.json", "robust.json", "trajectories.npz",
                     "trajectories.csv", "config.resolved.yaml", "manifest.json"):
        assert expected in names
    different = [n for n in names if (first / n).read_bytes() != (second / n).read_bytes()]
    # Only the run record may differ (it holds the wall times).
    assert set(different) <= {"manifest.json"}, different


def test_measured_times_are_in_the_manifest_not_in_the_documents(two_runs):
    first, _ = two_runs
    limits = json.loads((first / "limits.json").read_text())
    robust = json.loads((first / "robust.json").read_text())
    for document in (limits, robust):
        assert not split_wall_clock(document)[1], "a wall-clock entry was left in a document"
    timings = json.loads((first / "manifest.json").read_text())["timings_s"]
    assert set(timings) == {"limits.json", "robust.json"}
    assert list(timings["limits.json"]) == ["[0].wall_s"]
    assert "wall_s" in timings["robust.json"]
    assert any(key.endswith("solve_time_s") for key in timings["robust.json"])
    assert all(value >= 0 for times in timings.values() for value in times.values())


def _significant_digits(text: str) -> int:
    mantissa = text.lstrip("-").split("e")[0].replace(".", "").lstrip("0")
    return len(mantissa.rstrip("0")) if mantissa else 0


def test_numbers_in_cases_csv_carry_fixed_digits(two_runs):
    first, _ = two_runs
    with open(first / "cases.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 4 * 2  # 2 masses × 2 LHS heights, 2 scenarios
    floats = 0
    for row in rows:
        for column, text in row.items():
            if column in ("case_id", "gain") or text in ("", "inf", "-inf", "True", "False"):
                continue
            try:
                float(text)
            except ValueError:
                continue
            floats += 1
            assert _significant_digits(text) <= SIGNIFICANT_DIGITS, (column, text)
    assert floats > 8 * 8
    # The LHS values themselves have more digits than are written: the rounding did something.
    heights = {float(r["model.params.com_height"]) for r in rows}
    assert all(h == stable_number(h) for h in heights) and len(heights) == 2


@pytest.mark.parametrize("value, text", [
    (1 / 3, "0.33333333333"),
    (2 / 3 * 1e-7, "6.6666666667e-08"),
    (123456789.987654321, "123456789.99"),
    (30.0, "30.0"),
    (-0.1 - 0.2, "-0.3"),
])
def test_stable_number_keeps_the_significant_digits(value, text):
    assert repr(stable_number(value)) == text


def test_stable_number_leaves_special_values_and_is_within_half_a_unit():
    assert math.isnan(stable_number(math.nan))
    assert stable_number(math.inf) == math.inf and stable_number(-math.inf) == -math.inf
    assert stable_number(0.0) == 0.0
    rng = np.random.default_rng(1)
    values = rng.uniform(1.0, 10.0, 5000) * 10.0 ** rng.integers(-12, 12, 5000)
    rounded = np.array([stable_number(v) for v in values])
    # Half a unit in the 11th digit, relative to a mantissa >= 1: at most 5e-11, twenty times
    # inside the 1e-9 relative tolerance of bench.results_check.
    relative = np.abs(rounded - values) / values
    assert np.max(relative) <= 5e-11 * (1 + 1e-9)
    assert np.max(relative) > 1e-11  # and it does round (17-digit floats come in)


def test_last_bit_noise_rarely_changes_the_text():
    """A relative difference of 1e-13 (what BLAS builds produce) changes the written text of
    about 0.4 % of the values at 11 digits (e · m · 1e10 for mantissa m); unrounded, of all."""
    rng = np.random.default_rng(2)
    values = rng.uniform(1.0, 10.0, 20000) * 10.0 ** rng.integers(-6, 6, 20000)
    noisy = values * (1 + 1e-13)
    changed = np.mean([repr(stable_number(a)) != repr(stable_number(b)) for a, b in zip(values, noisy)])
    assert changed < 0.01
    assert np.mean([repr(float(a)) != repr(float(b)) for a, b in zip(values, noisy)]) > 0.99


def test_chunk_text_does_not_depend_on_its_other_rows(tmp_path):
    """An int column stays ``0`` in a chunk with a failed case (pandas would write ``0.0`` for
    the whole column), and measured solve times keep two significant digits."""
    metrics = Metrics(settling_time_s=1.5, pitch_overshoot_deg=2.0 / 3.0, max_pitch_deg=3.0,
                      peak_torque_Nm=10.0, saturated_fraction=0.0, tracking_rms_rad_s=0.1,
                      control_energy_J=1.0, fell=False, fall_time_s=math.nan,
                      solve_time_median_ms=0.41234567, solve_time_max_ms=1.98765)
    good = CaseRow("a" * 16, 0, {"model.params.body_mass": 50.0}, "mpc", "nmpc", "s", "push",
                   metrics=metrics)
    failed = CaseRow("b" * 16, 1, {"model.params.body_mass": 60.0}, "mpc", "nmpc",
                     error="design failed")
    texts = []
    for rows in ([good], [good, failed]):
        store = ResultStore(tmp_path / str(len(rows)), "s")
        store.write_config({"name": "s"})
        store.write_chunk(ChunkResult(rows=rows))
        (chunk,) = store.chunks.glob("chunk-*.csv")
        with open(chunk, newline="") as handle:
            texts.append(list(csv.DictReader(handle)))
    alone, mixed = texts[0][0], texts[1][0]
    assert alone == mixed
    assert alone["failed_steps"] == "0" and alone["fell"] == "False"
    assert alone["pitch_overshoot_deg"] == "0.66666666667"
    assert [alone[c] for c in MEASURED_COLUMNS] == ["0.41", "2.0"]
    assert MEASURED_DIGITS == 2
    assert texts[1][1]["failed_steps"] == "" and texts[1][1]["error"] == "design failed"


def test_a_rows_numbers_are_rounded_as_stable_values_rounds_them():
    # _stable_row rounds most float cells inline: each cell must be what stable_values makes
    # of it, measured columns (2 digits) and special values included.
    from workbench.study.results import MEASURED_COLUMNS, _csv_cell, _stable_row, stable_values

    rng = np.random.default_rng(3)
    values = [*(rng.standard_normal(200) * 10.0 ** rng.integers(-300, 300, 200)).tolist(),
              0.0, -0.0, math.nan, math.inf, -math.inf, 5e-324, 1.7976931348623157e308,
              np.float64(1.234567890123456), np.float32(0.1), 3, np.int64(4), True, None, "x",
              [1.23456789012345, 2.0]]
    measured = MEASURED_COLUMNS[0]
    for value in values:
        row = {"a": value, measured: value}
        got = _stable_row(row)
        want = {"a": stable_values(value), measured: stable_values(value, 2)}
        assert repr(got) == repr(want), value
        assert [_csv_cell(v) for v in got.values()] == [_csv_cell(v) for v in want.values()]
