"""The runner streams: cases are made as they are reached, chunks are handed on when full, and
the table is merged from the chunk files in expansion order without holding it whole."""


import itertools

import numpy as np
import pandas as pd
import pytest

from workbench.study.cases import count_cases, expand, iter_cases
from workbench.study.loader import validate_study_dict
from workbench.study.results import ResultStore
from workbench.study.runner import plan_tasks
from workbench.study.sweep import count_sweep_points, iter_sweep_points, sweep_points

STUDY = {
    "name": "streamed",
    "controllers": {"a": {"kind": "lqr", "integral": False}, "b": {"kind": "lqr", "integral": True}},
    "scenarios": [{"kind": "initial_tilt", "pitch_deg": 2, "duration_s": 1}],
    "sweep": {"grid": {"model.slope_deg": [0, 2]},
              "lhs": {"n": 5, "seed": 3, "ranges": {"model.params.body_mass": [40, 60]}}},
}


def test_cases_are_made_lazily_and_in_the_same_order_as_the_list():
    config = validate_study_dict(STUDY)
    listed = expand(config)
    assert count_cases(config) == len(listed) == 2 * 5 * 2
    assert [c.case_id for c in iter_cases(config)] == [c.case_id for c in listed]
    assert [c.index for c in listed] == list(range(len(listed)))
    # The sweep's product keeps itertools.product's order (the last component fastest).
    points = sweep_points(config.sweep)
    assert count_sweep_points(config.sweep) == len(points) == 10
    assert [p["model.slope_deg"] for p in points] == [0.0] * 5 + [2.0] * 5
    first = next(iter_sweep_points(config.sweep))
    assert first == points[0]


def test_chunks_are_handed_on_as_soon_as_they_are_full():
    config = validate_study_dict(STUDY)
    consumed = []

    def source():
        for case in iter_cases(config):
            consumed.append(case.index)
            yield case

    tasks = plan_tasks(source(), chunk_size=3)
    first = next(tasks)
    # Two controllers are two loop structures: the first chunk of three of one of them is
    # ready after at most five cases, long before the twenty are made.
    assert len(first) == 3 and len(consumed) <= 6
    rest = list(tasks)
    everything = sorted(c.index for task in [first] + rest for c in task)
    assert everything == list(range(20))
    for task in [first] + rest:
        assert len({c.controller_name for c in task}) == 1
        assert [c.index for c in task] == sorted(c.index for c in task)


def test_the_table_is_merged_in_expansion_order_like_a_concatenation(tmp_path):
    # Two interleaved groups (even and odd cases), a column only some chunks have, and a case
    # written twice (the later file wins): the same table pandas' concat would make.
    store = ResultStore(tmp_path, "s")
    store.chunks.mkdir(parents=True)
    n = 40
    rows = pd.DataFrame({"case_id": [f"{i:016x}" for i in range(n)], "index": np.arange(n),
                         "x": np.arange(n) * 0.5, "fell": [i % 3 == 0 for i in range(n)]})
    groups = [rows[rows["index"] % 2 == 0], rows[rows["index"] % 2 == 1]]
    written = []
    for g, group in enumerate(groups):
        for k in range(0, len(group), 7):
            part = group.iloc[k:k + 7].copy()
            if g == 1:
                part["extra"] = "e"
            name = f"chunk-{g}{k:03d}.csv"
            part.to_csv(store.chunks / name, index=False)
            written.append(part)
    again = rows.iloc[[4]].copy()
    again["x"] = 99.0
    again.to_csv(store.chunks / "chunk-z.csv", index=False)
    written.append(again)
    store.assemble_cases(n, csv=True, parquet=True)
    table = pd.read_csv(tmp_path / "s" / "cases.csv", dtype={"case_id": str})
    expected = (pd.concat(written, ignore_index=True).drop_duplicates("case_id", keep="last")
                .sort_values("index").drop(columns=["index"]).reset_index(drop=True))
    pd.testing.assert_frame_equal(table, expected)
    assert table.loc[4, "x"] == 99.0
    parquet = pd.read_parquet(tmp_path / "s" / "cases.parquet")
    pd.testing.assert_frame_equal(parquet, table, check_dtype=False)
    assert list(parquet.columns) == ["case_id", "x", "fell", "extra"]


def test_a_missing_case_is_an_error_naming_it(tmp_path):
    store = ResultStore(tmp_path, "s")
    store.chunks.mkdir(parents=True)
    pd.DataFrame({"case_id": ["a", "c"], "index": [0, 2], "x": [1.0, 2.0]}).to_csv(
        store.chunks / "chunk-a.csv", index=False)
    with pytest.raises(RuntimeError, match="1 cases have no result \\(first: case 1\\)"):
        store.assemble_cases(3)


def test_the_run_pass_repeats_the_survey_pass_from_kept_cases_and_made_ones():
    from workbench.study.cases import SurveyedCases, cases_per_point

    config = validate_study_dict(STUDY)
    per_point = cases_per_point(config)
    assert per_point == 2
    whole = [c.model_dump() for c in iter_cases(config)]
    for limit in (0, 1, per_point, 3 * per_point + 1, 10_000):
        cases = SurveyedCases(config, limit=limit)
        with pytest.raises(RuntimeError):
            next(cases.again())
        surveyed = list(cases.survey())
        again = list(cases.again())
        assert [c.model_dump() for c in surveyed] == [c.model_dump() for c in again] == whole
        # Whole points are kept, and the kept cases are the survey's very records (made once);
        # the rest are made anew.
        kept = min(limit // per_point * per_point, len(whole))
        assert all(a is b for a, b in zip(again[:kept], surveyed[:kept]))
        assert not any(a is b for a, b in zip(again[kept:], surveyed[kept:]))
    assert [c.model_dump() for c in iter_cases(config, first_point=3)] == whole[3 * per_point:]


def test_the_chunk_planner_keys_every_shipped_studys_cases_as_group_key_does():
    # The planner keeps the keys' spec parts by identity (_GroupKeys); every case of every
    # shipped study (sweeps of the model, of controller weights, several scenarios, drives,
    # sensing) must get exactly group_key's text.
    from pathlib import Path

    from workbench.study.cases import _GroupKeys, group_key
    from workbench.study.loader import load_study

    root = Path(__file__).resolve().parents[2] / "studies"
    # (thesis/printed.yaml is the thesis's printed numbers, not a study)
    studies = [p for p in sorted(root.rglob("*.yaml")) if p.name != "printed.yaml"]
    assert len(studies) >= 15
    checked = 0
    for path in studies:
        config = load_study(path)
        keys = _GroupKeys(limit=4)  # small: the bound's clearing is exercised too
        for case in itertools.islice(iter_cases(config), 400):
            assert keys(case) == group_key(case), (path.name, case.index)
            checked += 1
    assert checked > 500


def test_the_chunk_planner_does_not_reuse_a_key_for_equal_looking_new_specs():
    config = validate_study_dict({**STUDY, "sweep": {"grid": {
        "controllers.b.bryson.pitch_deg": [10, 20], "model.slope_deg": [0, 2]}}})
    cases = list(iter_cases(config))
    from workbench.study.cases import _GroupKeys, group_key

    keys = _GroupKeys()
    assert [keys(c) for c in cases] == [group_key(c) for c in cases]
    # Weights only: controller b's cases at both weights share one loop structure.
    assert len({keys(c) for c in cases if c.controller_name == "b"}) == 1


def test_case_ids_made_from_kept_spec_texts_are_the_hash_of_the_whole_payload():
    # point_cases composes each id's JSON from the texts of its specs, kept by identity across
    # the sweep's points (SpecDumps); every shipped study's cases must get case_id(payload).
    from pathlib import Path

    from workbench.study.cases import case_id
    from workbench.study.loader import load_study

    root = Path(__file__).resolve().parents[2] / "studies"
    checked = 0
    for path in sorted(root.rglob("*.yaml")):
        if path.name == "printed.yaml":
            continue
        for case in itertools.islice(iter_cases(load_study(path)), 300):
            assert case.case_id == case_id(case.hash_payload()), (path.name, case.index)
            checked += 1
    assert checked > 500
