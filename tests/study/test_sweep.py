import numpy as np
import pytest

from workbench.study.paths import PathError, assign_path, get_path, set_path
from workbench.study.schema import SweepSpec
from workbench.study.sweep import sweep_points


def test_grid_zip_product():
    spec = SweepSpec(grid={"a": [1, 2, 3], "b": [10, 20]}, zip={"c": [5, 6], "d": [7, 8]})
    points = sweep_points(spec)
    assert len(points) == 3 * 2 * 2
    assert points[0] == {"a": 1, "b": 10, "c": 5, "d": 7}
    assert {(p["c"], p["d"]) for p in points} == {(5, 7), (6, 8)}


def test_random_and_lhs_are_seeded_and_in_range():
    spec = {"n": 50, "seed": 3, "ranges": {"x": [2.0, 4.0], "y": [-1.0, 1.0]}}
    for kind in ("random", "lhs"):
        a = sweep_points(SweepSpec(**{kind: spec}))
        b = sweep_points(SweepSpec(**{kind: spec}))
        assert a == b and len(a) == 50
        xs = np.array([p["x"] for p in a])
        assert np.all((xs >= 2) & (xs <= 4))
    other = sweep_points(SweepSpec(lhs={**spec, "seed": 4}))
    assert other != sweep_points(SweepSpec(lhs=spec))


def test_lhs_stratifies_each_dimension():
    points = sweep_points(SweepSpec(lhs={"n": 20, "seed": 1, "ranges": {"x": [0, 1], "y": [0, 1]}}))
    for name in ("x", "y"):
        strata = np.floor(np.array([p[name] for p in points]) * 20).astype(int)
        assert sorted(strata) == list(range(20))  # exactly one sample per stratum


def test_no_sweep_is_one_nominal_point():
    assert sweep_points(None) == [{}]


def test_overlapping_components_are_an_error():
    with pytest.raises(ValueError, match="two sweep components"):
        sweep_points(SweepSpec(grid={"a": [1]}, zip={"a": [2]}))


def test_paths():
    config = {"model": {"params": {}}, "scenarios": [{"kind": "push", "push_s": 1}, {"kind": "slope"}]}
    assert set_path(config, "model.params.body_mass", 3)["model"]["params"]["body_mass"] == 3
    assert config["model"]["params"] == {}  # original untouched
    assert set_path(config, "scenarios.push.push_s", 2)["scenarios"][0]["push_s"] == 2
    assert set_path(config, "scenarios.1.slope_deg", 4)["scenarios"][1]["slope_deg"] == 4
    assert get_path(config, "scenarios.0.push_s") == 1
    with pytest.raises(PathError, match="out of range"):
        set_path(config, "scenarios.5.x", 1)
    with pytest.raises(PathError, match="exactly once"):
        set_path(config, "scenarios.trapezoid.x", 1)


def test_set_path_copies_only_along_the_path_and_never_changes_its_input():
    import copy

    config = {"model": {"params": {"ball_mass": 2}}, "controllers": {"lqr": {"kind": "lqr"}},
              "scenarios": [{"kind": "push", "push_s": 1}, {"kind": "slope"}]}
    before = copy.deepcopy(config)
    out = set_path(config, "controllers.lqr.bryson.pitch_deg", 5)  # creates "bryson"
    assert out["controllers"]["lqr"] == {"kind": "lqr", "bryson": {"pitch_deg": 5}}
    assert config == before
    assert out["model"] is config["model"] and out["scenarios"] is config["scenarios"]
    out = set_path(config, "scenarios.push.push_s", 2)
    assert out["scenarios"][1] is config["scenarios"][1]  # the other scenario: shared
    assert config == before
    with pytest.raises(PathError, match="out of range"):
        set_path(config, "scenarios.5.x", 1)
    with pytest.raises(PathError, match="cannot set"):
        set_path(config, "model.params.ball_mass.x", 1)
    assert config == before


def test_assign_path_sets_in_place_what_set_path_sets_in_a_copy():
    config = {"model": {"params": {}}, "scenarios": [{"kind": "push", "push_s": 1}, {"kind": "slope"}]}
    for path, value in (("model.params.body_mass", 3), ("scenarios.push.push_s", 2),
                        ("scenarios.1.slope_deg", 4)):
        expected = set_path(config, path, value)
        assign_path(config, path, value)
        assert config == expected
    with pytest.raises(PathError, match="not a dotted path"):
        assign_path(config, "model..x", 1)


def test_apply_overrides_leaves_the_study_as_it_was():
    from workbench.study.loader import apply_overrides, validate_study_dict

    study = validate_study_dict({"name": "t", "scenarios": [{"kind": "push"}],
                                 "controllers": {"lqr": {"kind": "lqr"}}})
    before = study.model_dump(mode="json")
    moved = apply_overrides(study, {"model.params.body_mass": 40.0, "model.slope_deg": 3.0})
    assert moved.model.params["body_mass"] == 40.0 and moved.model.slope_deg == 3.0
    assert study.model_dump(mode="json") == before
    # The sections no path reaches are the study's own records (the case ids' texts and the
    # chunk keys are kept by their identity).
    assert moved.controllers is study.controllers and moved.scenarios is study.scenarios
    assert moved.execution is study.execution


def _whole_revalidation(config, values):
    """What apply_overrides did before it re-validated only the sections a path reaches."""
    from workbench.study.paths import assign_path as assign
    from workbench.study.schema import StudyConfig

    data = config.model_dump(mode="json")
    for path, value in values.items():
        assign(data, path, value)
    return StudyConfig.model_validate(data)


def test_apply_overrides_equals_a_revalidation_of_the_whole_study_on_every_shipped_sweep():
    import itertools
    from pathlib import Path

    from workbench.study.loader import apply_overrides, load_study
    from workbench.study.sweep import iter_sweep_points

    root = Path(__file__).resolve().parents[2] / "studies"
    studies = [p for p in sorted(root.glob("**/*.yaml")) if p.name != "printed.yaml"]  # (numbers)
    swept = 0
    for path in studies:
        config = load_study(path)
        if config.sweep is None:
            continue
        for point in itertools.islice(iter_sweep_points(config.sweep), 40):
            fast, whole = apply_overrides(config, point), _whole_revalidation(config, point)
            assert fast == whole, (path.name, point)
            assert fast.model_dump(mode="json") == whole.model_dump(mode="json")
            swept += 1
    assert swept > 100


def test_apply_overrides_creates_an_absent_section_and_rejects_what_the_whole_study_rejects():
    from workbench.study.loader import apply_overrides, validate_study_dict

    study = validate_study_dict({"name": "t", "scenarios": [{"kind": "push"}],
                                 "controllers": {"lqr": {"kind": "lqr"}}})
    assert study.timing is None
    timed = apply_overrides(study, {"timing.computation_delay_s": 0.004})
    assert timed == _whole_revalidation(study, {"timing.computation_delay_s": 0.004})
    assert timed.timing is not None
    for bad in ({"model.params.body_mass": -1.0}, {"nonsense.key": 1.0},
                {"controllers.nobody.r_diag": [1.0]}):
        with pytest.raises(ValueError) as fast:
            apply_overrides(study, bad)
        with pytest.raises(ValueError) as whole:
            _whole_revalidation(study, bad)
        assert str(fast.value) == str(whole.value)


def test_a_sweep_point_whose_values_only_together_are_invalid_is_named():
    # Each value alone is valid; the second point (a 0.04-s horizon in 0.02-s steps) is not.
    from workbench.study.loader import StudyError, validate_study_dict

    with pytest.raises(StudyError) as err:
        validate_study_dict({
            "name": "t", "scenarios": [{"kind": "push"}],
            "controllers": {"mpc": {"kind": "nmpc", "horizon_s": 0.4, "dt_s": 0.02}},
            "sweep": {"zip": {"controllers.mpc.horizon_s": [0.4, 0.04],
                              "controllers.mpc.dt_s": [0.02, 0.04]}},
        })
    text = str(err.value)
    assert "sweep: point 1 (controllers.mpc.horizon_s=0.04, controllers.mpc.dt_s=0.04) makes " \
           "the study invalid: controllers.mpc" in text, text
    assert "must cover at least two steps of dt_s" in text, text
