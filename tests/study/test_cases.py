"""Typed cases: ids, the wire form, type dispatch, and rows whose columns do not depend on luck."""

import dataclasses
import json
import math
from pathlib import Path

import pytest
from pydantic import ValidationError

from workbench.control.lqr import LqrDesign
from workbench.control.mpc import MpcController
from workbench.control.per_plane import PerPlaneDesign
from workbench.study.build import build_model, design_controller
from workbench.study.cases import Case, expand
from workbench.study.evaluate import KEEP_NONE, run_chunk, run_wire_chunk
from workbench.study.loader import load_study, validate_study_dict
from workbench.study.schema import LqrSpec, NmpcSpec, PerPlaneLqrSpec

STUDIES = Path(__file__).resolve().parents[2] / "studies"

# Ids of the first three cases of studies/design_trade.yaml, as the code before the typed-case
# redesign computed them (results/design_trade/cases.csv, committed in ffc9bbd): the id is the
# hash of the same specs, so earlier results stay resumable.
DESIGN_TRADE_IDS = ["8acc6f13c7e85f8b", "43f81d5cc1c3dbdc", "61299af1b38fd862"]


def test_case_ids_are_the_hash_of_the_same_specs_as_before():
    cases = expand(load_study(STUDIES / "design_trade.yaml"))
    assert [c.case_id for c in cases[:3]] == DESIGN_TRADE_IDS
    from workbench.study.cases import case_id

    assert all(case_id(c.hash_payload()) == c.case_id for c in cases)


def test_cases_carry_typed_specs():
    config = load_study(STUDIES / "lqr_vs_mpc.yaml")
    cases = expand(config)
    kinds = {type(c.controller) for c in cases}
    assert kinds == {LqrSpec, NmpcSpec}
    for case in cases:
        assert case.controller is config.controllers[case.controller_name]
        assert case.scenario is config.scenarios[case.scenario_index]
        assert case.sim is config.execution.sim


def test_cases_made_of_validated_specs_equal_validated_cases():
    # point_cases makes each case of the study's validated records without validating the case
    # again: what a validation would make must be the same case, on every shipped study.
    import itertools

    from workbench.study.cases import iter_cases

    studies = [p for p in sorted(STUDIES.glob("**/*.yaml")) if p.name != "printed.yaml"]
    checked = 0
    for path in studies:
        for case in itertools.islice(iter_cases(load_study(path)), 0, 60, 7):
            validated = Case.model_validate(case.model_dump())
            assert validated == case, path.name
            assert validated.model_dump(mode="json") == case.model_dump(mode="json")
            assert all(type(v) is float for v in case.point.values()), path.name
            checked += 1
    assert checked > 50


def test_wire_round_trip_is_exact_and_validates():
    cases = expand(load_study(STUDIES / "design_trade.yaml"))
    for case in cases[::37]:
        back = Case.from_wire(case.to_wire())
        assert back == case and back.case_id == case.case_id
        assert back.hash_payload() == case.hash_payload()
    broken = json.loads(cases[0].to_wire())
    broken["model"]["params"]["body_mass"] = -1.0
    with pytest.raises(ValidationError, match="body_mass"):
        Case.from_wire(json.dumps(broken))


def test_a_chunk_over_the_wire_gives_the_same_rows():
    config = validate_study_dict({
        "name": "wire", "controllers": {"lqr": {"kind": "lqr"}},
        "scenarios": [{"kind": "initial_tilt", "pitch_deg": 2, "duration_s": 1}],
        "sweep": {"grid": {"model.params.body_mass": [45, 55]}},
    })
    cases = expand(config)
    here = run_chunk(cases, trajectories=KEEP_NONE)
    there = run_wire_chunk([c.to_wire() for c in cases], trajectories=KEEP_NONE)
    assert json.dumps([r.table_row() for r in here.rows]) == json.dumps([r.table_row() for r in there.rows])


def test_design_dispatches_on_the_spec_type():
    planar = build_model(load_study(STUDIES / "lqr_vs_mpc.yaml").model)
    assert isinstance(design_controller(LqrSpec(kind="lqr"), planar).design, LqrDesign)
    mpc = design_controller(NmpcSpec(kind="nmpc", horizon_s=0.2), planar)
    assert isinstance(mpc.controller, MpcController) and mpc.design is None and mpc.gain == ""
    spatial = build_model(load_study(STUDIES / "planar_vs_3d.yaml").model)
    per_plane = design_controller(PerPlaneLqrSpec(kind="lqr_per_plane"), spatial).design
    # A gain assembled plane by plane is not the optimum of one Riccati equation: its record has
    # no Riccati solution or weights to fake.
    assert isinstance(per_plane, PerPlaneDesign) and not isinstance(per_plane, LqrDesign)
    assert per_plane.K.shape == (3, 13) and per_plane.stable
    with pytest.raises(TypeError, match="no design"):
        design_controller(object(), planar)


def test_row_columns_are_fixed_whatever_fails_first():
    config = validate_study_dict({
        "name": "rows", "controllers": {"lqr": {"kind": "lqr"}},
        "scenarios": [{"kind": "initial_tilt", "pitch_deg": 2, "duration_s": 1}],
        # A 0.1 m body cannot lean far enough to stand on 60°: no trim, so no design (the
        # reference check of the CLI uses the same robot).
        "sweep": {"zip": {"model.params.com_height": [0.1, 0.6], "model.slope_deg": [60.0, 0.0]}},
    })
    result = run_chunk(expand(config), trajectories=KEEP_NONE)
    failed, ok = result.rows
    assert failed.error and not ok.error and ok.metrics is not None
    assert list(failed.table_row()) == list(ok.table_row())
    assert math.isnan(failed.table_row()["settling_time_s"])


def test_case_rows_are_frozen():
    config = validate_study_dict({"name": "f", "controllers": {"lqr": {"kind": "lqr"}}})
    (row,) = run_chunk(expand(config)).rows
    with pytest.raises(dataclasses.FrozenInstanceError):
        row.error = "changed"
