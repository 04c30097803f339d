"""Study validation: every bad file exits 2 with file:line and the key path."""

import json

import pytest

from tests.study.conftest import SMALL_STUDY
from workbench.cli import main
from workbench.study.loader import StudyError, load_study

GOOD = """
name: ok
controllers:
  lqr: {kind: lqr, bryson: {pitch_deg: 10}}
scenarios:
  - {kind: initial_tilt}
"""

BAD = [
    # (file text, expected line, expected key path, expected message part)
    ("name: ok\ncontrolers:\n  lqr: {kind: lqr}\n", 2, "controlers", "unknown key 'controlers' (did you mean 'controllers'?)"),
    ("name: ok\ncontrollers:\n  lqr: {kind: lqr, integral: maybe}\n", 3, "controllers.lqr.integral", "valid boolean"),
    ("name: ok\nmodel:\n  params: {body_mass: -5}\ncontrollers:\n  lqr: {kind: lqr}\n", 3, "model.params", "body_mass: must be > 0"),
    ("name: ok\ncontrollers:\n  lqr: {kind: lqr}\nsweep: {}\n", 4, "sweep", "empty sweep"),
    ("name: ok\ncontrollers:\n  lqr: {kind: lqr}\nsweep: {grid: {model.params.body_mass: []}}\n", 4, "sweep", "empty list"),
    ("name: ok\ncontrollers:\n  lqr: {kind: mpc}\n", 3, "controllers.lqr", "unknown kind 'mpc'"),
    ("name: ../../etc\ncontrollers:\n  lqr: {kind: lqr}\n", 1, "name", "results folder"),
    ("name: ok\ncontrollers:\n  lqr: {kind: lqr}\nscenarios:\n  - {kind: velocity_pulse, hold_s: -1}\n", 5, "scenarios.0", "hold_s: must be > 0"),
    ("name: ok\ncontrollers:\n  lqr: {kind: lqr}\nscenarios:\n  - {kind: velocity_pulse, rate: 3}\n", 5, "scenarios.0.rate", "unknown key 'rate' (did you mean 'rate_rad_s'?)"),
    ("name: ok\nmodel: {slope_deg: 95}\ncontrollers:\n  lqr: {kind: lqr}\n", 2, "model.slope_deg", "less than 90"),
    # A bisection cannot halve a bracket below the float spacing: it would never end.
    ("name: ok\ncontrollers:\n  lqr: {kind: lqr}\nlimits:\n  - {parameter: model.params.ball_radius, range: [0.25, 0.5], criterion: linear_stable, tolerance: 5.0e-324}\n", 5, "limits.0", "below the resolution of the range"),
    ("name: ok\ncontrollers:\n  lqr: {kind: lqr, q_diag: [1, 1, 1, 1, 1]}\n", 3, "controllers.lqr", "go together"),
    ("name: ok\ncontrollers:\n  lqr: {kind: lqr}\nsweep: {grid: {model.params.bodymass: [1, 2]}}\n", 4, "sweep.grid.model.params.bodymass", "unknown parameter bodymass"),
    ("name: ok\ncontrollers:\n  lqr: {kind: lqr}\nlimits:\n  - {parameter: model.params.com_height, range: [3, 1], criterion: upright}\n", 5, "limits.0", "min < max"),
    ("name: ok\ncontrollers:\n  lqr: {kind: lqr}\nlimits:\n  - {parameter: model.params.com_height, range: [1, 3], criterion: upright}\n", 5, "limits.0.criterion", "needs scenarios"),
    ("name: ok\ncontrollers:\n  lqr: {kind: lqr}\nsweep: {grid: {model.params.body_mass: [50, -5]}}\n", 4, "sweep.grid.model.params.body_mass", "must be > 0, got -5.0"),
    ("name: ok\ncontrollers:\n  lqr: {kind: lqr}\nsweep: {lhs: {n: 4, ranges: {model.params.body_mass: [-10, 50]}}}\n", 4, "sweep.lhs.ranges.model.params.body_mass", "must be > 0"),
    ("name: ok\ncontrollers:\n  lqr: {kind: lqr}\nsweep: {grid: {model.slope_deg: [0, 95]}}\n", 4, "sweep.grid.model.slope_deg", "less than 90"),
    ("name: ok\ncontrollers:\n  lqr: {kind: lqr, q_diag: [1, 1, 1], r_diag: [1]}\n", 3, "controllers.lqr.q_diag", "needs 5 entries"),
    ("name: ok\ncontrollers:\n  m: {kind: nmpc, q_diag: [1, 1, 1, 1, 1], r_diag: [1, 2]}\n", 3, "controllers.m.r_diag", "needs 1 entries"),
    ("name: ok\ncontrollers:\n  lqr: {kind: lqr}\nscenarios:\n  - {kind: initial_tilt, pitch_deg: .nan}\n", 5, "scenarios.0.pitch_deg", "finite"),
    ("name: ok\ncontrollers: {}\n", 2, "controllers", "at least one controller"),
    ("name: ok\ncontrollers:\n  mpc: {kind: nmpc, horizon_s: -1}\n", 3, "controllers.mpc.horizon_s", "greater than 0"),
    ("name: ok\nmodel: {kind: spatial, params: {rolling_resistance_f0: 0.01}}\ncontrollers:\n  l: {kind: lqr}\n", 2, "model", "not modelled in the spatial"),
    ("name: ok\nmodel: {kind: planar, compare_planar: true}\ncontrollers:\n  l: {kind: lqr}\n", 2, "model", "only for kind: spatial"),
    ("name: ok\nmodel: {kind: spatial}\ncontrollers:\n  l: {kind: lqr, q_diag: [1, 1, 1, 1, 1], r_diag: [1]}\n", 4, "controllers.l.q_diag", "needs 13 entries"),
    ("name: ok\ncontrollers:\n  mpc: {kind: nmpc, backend: acados}\n", 3, "controllers.mpc.backend", "'rti', 'rti_sparse' or 'ipopt'"),
    ("name: ok\ncontrollers:\n  lqr: {kind: lqr\n", 4, "(yaml)", ""),
    ("- just\n- a list\n", 1, "(top level)", "mapping"),
]


@pytest.mark.parametrize("text, line, key, message", BAD, ids=[b[2] + str(i) for i, b in enumerate(BAD)])
def test_bad_study_exits_2_naming_file_line_and_key(write_study, capsys, text, line, key, message):
    path = write_study(text)
    code = main(["validate", str(path)])
    err = capsys.readouterr().err
    assert code == 2
    assert f"{path}:{line} {key}" in err, err
    assert message in err


def test_bad_study_also_refused_by_run(write_study, capsys, tmp_path):
    path = write_study("name: ok\ncontrollers:\n  lqr: {kind: lqr, integral: maybe}\n")
    assert main(["run", str(path), "--out", str(tmp_path / "r")]) == 2
    assert not (tmp_path / "r").exists()


def test_good_study_validates(write_study, capsys):
    assert main(["validate", str(write_study(GOOD))]) == 0
    assert "1 cases" in capsys.readouterr().out
    config = load_study(write_study(SMALL_STUDY))
    assert config.execution.chunk_size == 2


def test_missing_file_is_a_study_error(tmp_path):
    with pytest.raises(StudyError, match="cannot read"):
        load_study(tmp_path / "nope.yaml")


def test_schema_command_prints_json_schema(capsys):
    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["title"] == "StudyConfig"
    assert "controllers" in schema["properties"]
    assert schema["additionalProperties"] is False


def test_settings_defaults_and_bounds_come_from_their_dataclasses():
    import dataclasses

    from workbench.control.mpc import MpcConfig
    from workbench.control.requirements import Requirements
    from workbench.sim.closed_loop import SimOptions
    from workbench.study.schema import NmpcSpec, RequirementsSpec, SimSpec

    for spec, cls, skip in ((NmpcSpec(kind="nmpc"), MpcConfig, ()),
                            (SimSpec(), SimOptions, ("batch_threads",)),
                            (RequirementsSpec(), Requirements, ())):
        for field in dataclasses.fields(cls):
            if field.name not in skip:
                assert getattr(spec, field.name) == field.default, (cls.__name__, field.name)
    assert NmpcSpec(kind="nmpc").mpc_config() == MpcConfig()
    assert SimSpec().build() == SimOptions()
    # The bounds declared on the dataclass are the schema's: the same value fails in both.
    for bad in ({"tilt_limit_deg": 95.0}, {"sqp_iterations": 0}, {"dt_s": -0.01}):
        with pytest.raises(ValueError):
            MpcConfig(**bad)
        with pytest.raises(ValueError):
            NmpcSpec(kind="nmpc", **bad)
    with pytest.raises(ValueError, match="fall_pitch_deg"):
        SimSpec(fall_pitch_deg=200.0)


def test_weights_are_checked_against_the_models_own_sizes():
    from workbench.study.loader import StudyError, validate_study_dict

    ok = {"name": "w", "model": {"kind": "spatial"},
          "controllers": {"m": {"kind": "nmpc", "q_diag": [1.0] * 13, "r_diag": [1.0] * 3}}}
    validate_study_dict(ok)
    ok["controllers"]["m"]["q_diag"] = [1.0] * 10
    with pytest.raises(StudyError, match="q_diag: needs 13 entries"):
        validate_study_dict(ok)
