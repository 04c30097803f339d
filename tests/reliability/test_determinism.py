"""Determinism: the same study gives the same ``cases.csv`` however and however often it runs.

A study with compiled LQR loops and a Python-loop MPC runs twice on one worker, once on a
2-process pool and once on a 2-worker Dask LocalCluster. The tables must be identical byte for
byte except the MPC's wall-clock columns (``solve_time_median_ms``, ``solve_time_max_ms``: timed
with ``perf_counter`` around each solve), which must be the only columns that differ.
"""

from __future__ import annotations

import io

import pandas as pd
import pytest

from tests.reliability.helpers import WALL_CLOCK_COLUMNS, deterministic_csv
from workbench.study.loader import load_study
from workbench.study.runner import run_study

STUDY = """
name: det
model: {kind: planar}
controllers:
  lqr: {kind: lqr, integral: true}
  mpc: {kind: nmpc, horizon_s: 0.4, dt_s: 0.02}
scenarios:
  - {kind: initial_tilt, pitch_deg: 3, duration_s: 1.5}
  - {kind: push, duration_s: 1.5, push_s: 0.2, start_s: 0.2}
sweep:
  grid: {model.params.body_mass: [40, 60, 80]}
  lhs: {n: 2, seed: 7, ranges: {model.params.com_height: [0.4, 0.9]}}
execution: {chunk_size: 2}
"""


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    root = tmp_path_factory.mktemp("det")
    path = root / "det.yaml"
    path.write_text(STUDY)
    config = load_study(path)
    runs = {"serial": {}, "serial_again": {}, "pool_2": {"workers": 2},
            "dask_2": {"workers": 2, "executor": "dask"}}
    out = {}
    for name, options in runs.items():
        run_study(config, root / name, progress=False, **options)
        out[name] = root / name / "det" / "cases.csv"
    return out


def test_same_study_twice_gives_identical_cases(tables):
    assert deterministic_csv(tables["serial"]) == deterministic_csv(tables["serial_again"])


@pytest.mark.parametrize("run", ["pool_2", "dask_2"])
def test_one_or_two_workers_give_identical_cases(tables, run):
    assert deterministic_csv(tables["serial"]) == deterministic_csv(tables[run])


def test_only_wall_clock_columns_may_differ(tables):
    frames = {k: pd.read_csv(io.StringIO(p.read_text()), dtype=str, keep_default_na=False)
              for k, p in tables.items()}
    base = frames["serial"]
    assert len(base) == 3 * 2 * 2 * 2 and base["case_id"].is_unique
    for name, frame in frames.items():
        differing = {c for c in base.columns if not base[c].equals(frame[c])}
        assert differing <= set(WALL_CLOCK_COLUMNS), (name, differing)
    # The wall-clock columns are filled for the MPC and empty for the compiled LQR loops.
    lqr = base[base["controller"] == "lqr"]
    mpc = base[base["controller"] == "mpc"]
    assert (lqr[list(WALL_CLOCK_COLUMNS)] == "").all().all()
    assert (mpc[list(WALL_CLOCK_COLUMNS)] != "").all().all()
