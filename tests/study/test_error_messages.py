"""Messages for bad study files that say what to write instead.

Each case writes a small study, runs ``workbench validate`` through ``workbench.cli.main`` and
checks exit status 2 and the exact phrase: the key path, what is wrong, the closest allowed key
or kind ("did you mean …") at every nesting level, and the allowed values.
"""

from __future__ import annotations

import pytest

from workbench.cli import main

HEAD = "name: ok\n"
LQR = "controllers:\n  lqr: {kind: lqr, integral: true}\n"
TILT = "scenarios:\n  - {kind: initial_tilt, pitch_deg: 3}\n"


def _validate(tmp_path, capsys, text: str) -> tuple[int, str]:
    path = tmp_path / "study.yaml"
    path.write_text(text, encoding="utf-8")
    code = main(["validate", str(path)])
    err = capsys.readouterr().err
    return code, err.replace(f"{path}:", "study.yaml:")


MISSPELLED = {
    "top level": (
        "name: ok\nmodle: {kind: planar}\n" + LQR,
        "study.yaml:2 modle: unknown key 'modle' (did you mean 'model'?); the keys here are name, "
        "description, model, controllers, scenarios, sweep, limits, execution, analysis"),
    "controller field": (
        HEAD + "controllers:\n  lqr: {kind: lqr, brysn: {pitch_deg: 3}}\n",
        "study.yaml:3 controllers.lqr.brysn: unknown key 'brysn' (did you mean 'bryson'?); the "
        "keys here are kind, integral, bryson, q_diag, r_diag"),
    "field of a controller's field": (
        HEAD + "controllers:\n  lqr: {kind: lqr, bryson: {pitch_dg: 3}}\n",
        "controllers.lqr.bryson.pitch_dg: unknown key 'pitch_dg' (did you mean 'pitch_deg'?)"),
    "MPC field": (
        HEAD + "controllers:\n  mpc: {kind: nmpc, horizon: 1.0}\n",
        "controllers.mpc.horizon: unknown key 'horizon' (did you mean 'horizon_s'?)"),
    "scenario field": (
        HEAD + LQR + "scenarios:\n  - {kind: initial_tilt, duraton_s: 2}\n",
        "study.yaml:5 scenarios.0.duraton_s: unknown key 'duraton_s' (did you mean 'duration_s'?); "
        "the keys here are kind, pitch_deg, duration_s"),
    "scenario field without its unit": (
        HEAD + LQR + "scenarios:\n  - {kind: velocity_pulse, rate: 3}\n",
        "scenarios.0.rate: unknown key 'rate' (did you mean 'rate_rad_s'?)"),
    "sweep field": (
        HEAD + LQR + "sweep: {grd: {model.params.body_mass: [50, 60]}}\n",
        "study.yaml:4 sweep.grd: unknown key 'grd' (did you mean 'grid'?); the keys here are grid, "
        "zip, random, lhs"),
    "sampled sweep field": (
        HEAD + LQR + "sweep: {random: {n: 2, sed: 1, ranges: {model.slope_deg: [0, 1]}}}\n",
        "sweep.random.sed: unknown key 'sed' (did you mean 'seed'?); the keys here are n, seed, "
        "ranges"),
    "limit field": (
        HEAD + LQR + TILT
        + "limits:\n  - {parameter: model.params.com_height, range: [0.5, 1], criterion: upright, "
          "scan_ponts: 5}\n",
        "study.yaml:7 limits.0.scan_ponts: unknown key 'scan_ponts' (did you mean 'scan_points'?)"),
    "model field": (
        HEAD + "model: {kind: planar, slope: 3}\n" + LQR,
        "study.yaml:2 model.slope: unknown key 'slope' (did you mean 'slope_deg'?); the keys here "
        "are kind, params, slope_deg"),
    "model parameter": (
        HEAD + "model: {params: {body_mas: 60}}\n" + LQR,
        "model.params: unknown parameter body_mas (did you mean 'body_mass'?); valid names: "
        "body_mass, ball_mass"),
    "simulation setting": (
        HEAD + LQR + "execution: {sim: {dt: 0.001}}\n",
        "execution.sim.dt: unknown key 'dt' (did you mean 'dt_s'?)"),
    "controller kind": (
        HEAD + "controllers:\n  lqr: {kind: lqr_tunned}\n",
        "study.yaml:3 controllers.lqr: unknown kind 'lqr_tunned' (did you mean 'lqr_tuned'?); the "
        "kinds are lqr, lqr_tuned, nmpc, lqr_per_plane"),
    "scenario kind": (
        HEAD + LQR + "scenarios:\n  - {kind: initial_tlt}\n",
        "scenarios.0: unknown kind 'initial_tlt' (did you mean 'initial_tilt'?); the kinds are "
        "initial_tilt, velocity_pulse"),
    "choice of values": (
        HEAD + "controllers:\n  mpc: {kind: nmpc, backend: ipot}\n",
        "controllers.mpc.backend: Input should be 'rti', 'rti_sparse' or 'ipopt' (did you mean "
        "'ipopt'?)"),
    "limit controller": (
        HEAD + LQR + TILT
        + "limits:\n  - {parameter: model.params.com_height, range: [0.5, 1], criterion: upright, "
          "controller: lqq}\n",
        "limits.0.controller: unknown controller 'lqq' (did you mean 'lqr'?); the study's "
        "controllers are lqr"),
}


@pytest.mark.parametrize("text, phrase", MISSPELLED.values(), ids=list(MISSPELLED))
def test_a_misspelled_key_or_kind_gets_the_closest_and_the_allowed_ones(tmp_path, capsys, text,
                                                                      phrase):
    code, err = _validate(tmp_path, capsys, text)
    assert code == 2
    assert phrase in err, err
    assert "Extra inputs are not permitted" not in err


def test_an_unknown_key_with_nothing_close_lists_the_allowed_keys_only(tmp_path, capsys):
    code, err = _validate(tmp_path, capsys, HEAD + LQR + "zzz: 1\n")
    assert code == 2
    assert "study.yaml:4 zzz: unknown key 'zzz'; the keys here are name, description" in err, err
    assert "did you mean" not in err


def test_a_controller_without_a_kind_is_told_the_kinds(tmp_path, capsys):
    code, err = _validate(tmp_path, capsys, HEAD + "controllers:\n  lqr: {integral: true}\n")
    assert code == 2
    assert ("study.yaml:3 controllers.lqr: needs a kind: one of lqr, lqr_tuned, nmpc, "
            "lqr_per_plane") in err, err


SWEEP_NOPE = HEAD + LQR + "  mpc: {kind: nmpc}\n" + TILT


@pytest.mark.parametrize("path, phrase", [
    ("controllers.nope.bryson.pitch_deg",
     "sweep.grid.controllers.nope.bryson.pitch_deg: unknown controller 'nope'; the study's "
     "controllers are lqr, mpc"),
    ("controllers.lqq.bryson.pitch_deg",
     "sweep.grid.controllers.lqq.bryson.pitch_deg: unknown controller 'lqq' (did you mean "
     "'lqr'?); the study's controllers are lqr, mpc"),
])
def test_sweeping_under_an_unknown_controller_names_it_and_the_known_ones(tmp_path, capsys, path,
                                                                         phrase):
    code, err = _validate(tmp_path, capsys, SWEEP_NOPE + f"sweep: {{grid: {{{path}: [1, 2]}}}}\n")
    assert code == 2
    assert f"study.yaml:7 {phrase}" in err, err
    assert "discriminator" not in err


def test_a_limit_under_an_unknown_controller_names_it_and_the_known_ones(tmp_path, capsys):
    text = (SWEEP_NOPE + "limits:\n  - {parameter: controllers.nope.horizon_s, range: [0.5, 2], "
            "criterion: upright}\n")
    code, err = _validate(tmp_path, capsys, text)
    assert code == 2
    assert ("study.yaml:8 limits.0.parameter: unknown controller 'nope'; the study's controllers "
            "are lqr, mpc") in err, err


def test_a_misspelled_key_in_a_swept_path_gets_the_closest(tmp_path, capsys):
    code, err = _validate(tmp_path, capsys,
                          HEAD + LQR + "sweep: {grid: {controllers.lqr.brysn.pitch_deg: [1, 2]}}\n")
    assert code == 2
    assert ("sweep.grid.controllers.lqr.brysn.pitch_deg: setting it to 1.0 makes the study "
            "invalid: unknown key 'brysn' (did you mean 'bryson'?)") in err, err
    assert "(at controllers.lqr.brysn)" in err  # the user's path, without pydantic's kind tag


def test_a_swept_scenario_kind_that_is_not_there_lists_the_scenarios(tmp_path, capsys):
    code, err = _validate(tmp_path, capsys,
                          HEAD + LQR + TILT + "sweep: {grid: {scenarios.initial_tlt.pitch_deg: [1]}}\n")
    assert code == 2
    assert ("sweep.grid.scenarios.initial_tlt.pitch_deg: scenarios.initial_tlt.pitch_deg: "
            "'initial_tlt' must be an index or a kind that occurs exactly once (found 0) (did you "
            "mean 'initial_tilt'?); the list has 0: initial_tilt") in err, err


@pytest.mark.parametrize("text, phrase", [
    ("name: stüdy\n" + LQR,
     "study.yaml:1 name: 'stüdy' is not a study name: 'ü' (U+00FC) is a non-ASCII character; a "
     "name is 1-80 ASCII letters, digits, '_', '-' or '.', starting with a letter or digit"),
    # A Cyrillic 'а' that looks like the Latin one.
    (HEAD + "controllers:\n  other: {kind: lqr}\n  lqr_\u0430: {kind: lqr}\n",
     "study.yaml:4 controllers.lqr_\u0430: 'lqr_\u0430' is not a controller name: '\u0430' "
     "(U+0430) is a non-ASCII character; a controller name is 1-80 ASCII letters, digits, '_' or "
     "'-', starting with a letter or digit"),
    (HEAD + "controllers:\n  lqr.a: {kind: lqr}\n",
     "study.yaml:3 controllers.lqr.a: 'lqr.a' is not a controller name: '.' (U+002E) is not "
     "allowed"),
    (HEAD + "controllers:\n  _lqr: {kind: lqr}\n",
     "controllers._lqr: '_lqr' is not a controller name: it starts with '_', not a letter or digit"),
    ("name: a..b\n" + LQR, "name: 'a..b' is not a study name: it contains '..'"),
])
def test_a_name_outside_the_ascii_set_is_refused_naming_the_character(tmp_path, capsys, text,
                                                                     phrase):
    code, err = _validate(tmp_path, capsys, text)
    assert code == 2
    assert phrase in err, err


def test_ascii_names_of_the_allowed_set_still_validate(tmp_path, capsys):
    code, err = _validate(tmp_path, capsys,
                          "name: Study-1_a.b\ncontrollers:\n  my-LQR_2: {kind: lqr}\n" + TILT)
    assert code == 0, err
