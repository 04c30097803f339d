"""The ``workbench model planar`` command."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests import problems as ref
from workbench.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_json_output_keys_and_values(capsys):
    code, out, _ = run(capsys, "model", "planar", "--json")
    assert code == 0
    data = json.loads(out)
    for key in ("state_names", "input_names", "A", "B", "eigenvalues", "controllable", "trim", "E",
                "transmission_zeros"):
        assert key in data
    assert data["state_names"] == ["theta", "psi", "theta_dot", "psi_dot"]
    assert data["input_names"] == ["torque"]
    assert data["A"][2][1] == pytest.approx(ref.REF_A_ABSOLUTE[2, 1], rel=ref.REF_RTOL)
    assert sorted(re for re, _ in data["eigenvalues"])[-1] == pytest.approx(4.662348, rel=ref.REF_RTOL)
    assert data["controllable"] is True
    assert data["trim"]["x"] == [0.0, 0.0, 0.0, 0.0] and data["trim"]["u"] == [0.0]


def test_slope_and_set(capsys):
    code, out, _ = run(capsys, "model", "planar", "--slope-deg", "10", "--json")
    assert code == 0
    trim = json.loads(out)["trim"]
    assert trim["lean_deg"] == pytest.approx(-ref.REF_SLOPE_TRIM[10][0], rel=ref.REF_RTOL)
    assert trim["u"][0] == pytest.approx(-ref.REF_SLOPE_TRIM[10][1], rel=ref.REF_RTOL)
    code, out, _ = run(capsys, "model", "planar", "--set", "body_mass=80", "--set", "com_height=0.9",
                       "--json")
    data = json.loads(out)
    assert data["params"]["body_mass"] == 80 and data["params"]["com_height"] == 0.9
    # A(4,2) = M_b g L E11 / det E at the new values (thesis 4.1.5, which is right for this entry).
    e11, e12, e22 = 82.5 * 0.16**2 + 0.016, 80 * 0.9 * 0.16, 80 * 0.81 + 12.48
    assert data["A"][3][1] == pytest.approx(80 * 9.81 * 0.9 * e11 / (e11 * e22 - e12**2), rel=1e-12)


def test_text_output(capsys):
    code, out, _ = run(capsys, "model", "planar")
    assert code == 0
    assert "transmission zeros" in out and "2.888224" in out and "controllable: True" in out


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--set", "bodymass=3"], "valid names: body_mass"),
        (["--set", "body_mass"], "NAME=VALUE"),
        (["--set", "body_mass=heavy"], "not a number"),
        (["--set", "com_height=-1"], "com_height"),
        (["--slope-deg", "95"], "--slope-deg"),
        (["--set", "com_height=0.1", "--slope-deg", "60"], "trim"),
        (["--rolling-speed", "nan"], "--rolling-speed"),
        (["--set", "static_friction_torque=1", "--friction", "none"], "mode 'none'"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv, needle):
    code, out, err = run(capsys, "model", "planar", *argv)
    assert code == 2
    assert needle in err
    assert len(err.strip().splitlines()) == 1
    assert out == ""


def test_out_writes_report(tmp_path, capsys):
    code, _, _ = run(capsys, "model", "planar", "--out", str(tmp_path / "m"))
    assert code == 0
    data = json.loads((tmp_path / "m" / "model.json").read_text())
    assert data["controllable"]
    assert "Planar ballbot model report" in (tmp_path / "m" / "report.md").read_text()


def test_console_script_entry_point():
    # Runs the installed package as a user would (module form, so no PATH assumptions).
    proc = subprocess.run(
        [sys.executable, "-m", "workbench.cli", "model", "planar", "--set", "nope=1"],
        capture_output=True, text=True, check=False,
    )
    assert proc.returncode == 2
    assert "valid names" in proc.stderr and "Traceback" not in proc.stderr


def test_lqr_json(capsys):
    code, out, _ = run(capsys, "lqr", "planar", "--integral", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["state_names"][-1] == "theta_int"
    assert len(data["K"]) == 1 and len(data["K"][0]) == 5
    assert all(re < 0 for re, _ in data["closed_loop_poles"])
    assert abs(data["K"][0][-1]) == pytest.approx(30.0, rel=1e-9)  # sqrt(Q_zz/R) = sqrt(900)
    assert {r["name"] for r in data["requirements"]} >= {"pitch_overshoot", "peak_torque"}


def test_lqr_explicit_weights_and_discrete(capsys):
    code, out, _ = run(capsys, "lqr", "planar", "--q-diag", "1", "30", "1", "10", "--r-diag", "0.01",
                       "--discrete-hz", "100", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["discrete_hz"] == 100 and len(data["K"][0]) == 4


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--bryson", "pitch=3"], "valid names: theta_rad"),
        (["--bryson", "pitch_deg=-3"], "pitch_deg"),
        (["--q-diag", "1", "1", "1", "1"], "--r-diag"),
        (["--q-diag", "1", "1", "--r-diag", "1"], "Q: expected shape"),
        (["--bryson", "pitch_deg=3", "--r-diag", "1"], "--r-diag goes with --q-diag"),
        (["--tune", "--r-diag", "1"], "--r-diag goes with --q-diag"),
    ],
)
def test_lqr_bad_input(capsys, argv, needle):
    code, out, err = run(capsys, "lqr", "planar", *argv)
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1


def test_lqr_spatial_prints_the_mimo_gain_and_poles(capsys):
    code, out, _ = run(capsys, "lqr", "spatial", "--integral", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["model"] == "spatial" and len(data["input_names"]) == 3
    assert len(data["K"]) == 3 and len(data["K"][0]) == 13  # 10 states + 3 integrals
    assert len(data["closed_loop_poles"]) == 13 and all(re < 0 for re, _ in data["closed_loop_poles"])
    assert data["riccati_residual"] < 1e-9
    # The same design a study's `kind: lqr` controller gets on the 3-D model.
    from workbench.study.build import build_model, design_controller
    from workbench.study.schema import LqrSpec, ModelSpec

    model = build_model(ModelSpec(kind="spatial"))
    expected = design_controller(LqrSpec(kind="lqr", integral=True), model).design.K
    import numpy as np

    np.testing.assert_allclose(np.array(data["K"]), expected, rtol=1e-12, atol=1e-9)


def test_out_pointing_at_a_file_is_refused_before_anything_runs(tmp_path, capsys):
    study = Path(__file__).resolve().parents[1] / "studies" / "slope.yaml"
    blocker = tmp_path / "results.txt"
    blocker.write_text("not a folder")
    for out in (blocker, blocker / "deeper"):
        for extra in ([], ["--dry-run"]):
            assert main(["run", str(study), "--out", str(out), "--quiet", *extra]) == 2
            assert "is a file, not a folder" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(blocker)]) == 2
    assert blocker.read_text() == "not a folder"


_COUNTED = """
name: counted
controllers:
  lqr: {kind: lqr}
  mpc: {kind: nmpc, horizon_s: 0.5}
scenarios: [{kind: initial_tilt, pitch_deg: 3, duration_s: 1}]
limits:
  - {parameter: model.params.body_mass, range: [20, 200], criterion: linear_stable, scan_points: 5}
"""


def test_validate_dry_run_and_run_count_limits_alike_and_estimate_mpc_and_limits(tmp_path, capsys):
    # One limit for two controllers: two searches (the MPC's "not applicable"), counted as
    # two by validate, dry-run and run alike; the dry run prices the MPC cases and the limits.
    study = tmp_path / "counted.yaml"
    study.write_text(_COUNTED)
    code, out, _ = run(capsys, "validate", str(study))
    assert code == 0 and "2 cases, 2 limits" in out
    code, out, _ = run(capsys, "run", str(study), "--dry-run")
    assert code == 0 and "2 cases, 2 limits" in out
    cases_s = float(out.split("estimated ")[1].split(" s")[0])
    limits_s = float(out.split(" and ")[1].split(" s for the limits")[0])
    assert cases_s >= 3 and limits_s > 0  # the MPC's build and steps are not "0 s"
    code, out, _ = run(capsys, "limits", str(study), "--out", str(tmp_path / "o"), "--quiet",
                       "--open")
    assert code == 0 and "counted: 2 limits" in out and "0 cases" not in out
    assert "no report" in out  # --open without cases says why nothing opens
    code, out, _ = run(capsys, "run", str(study), "--out", str(tmp_path / "o"), "--quiet",
                       "--no-report")
    assert code == 0 and "2 limits" in out
    code, out, _ = run(capsys, "limits", str(study), "--out", str(tmp_path / "o"), "--quiet")
    assert code == 0 and "report:" in out  # with cases there, the report is rebuilt


def test_the_top_level_help_lists_every_command_and_loads_nothing_heavy():
    # `workbench --help` and `--version` answer without importing CasADi, python-control or
    # the report (the fast path), and the help lists every command with its description.
    from workbench.cli import COMMANDS, _parser
    script = ("import sys, contextlib, io\n"
              "from workbench.cli import main\n"
              "out = io.StringIO()\n"
              "with contextlib.redirect_stdout(out):\n"
              "    try:\n"
              "        main(['--help'])\n"
              "    except SystemExit:\n"
              "        pass\n"
              "print(out.getvalue())\n"
              "print('HEAVY', sorted(m for m in ('casadi', 'control', 'scipy', 'matplotlib', "
              "'workbench.models') if m in sys.modules))\n")
    import os
    wide = dict(os.environ, COLUMNS="250")  # one line per command: nothing wrapped at a hyphen
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          check=True, env=wide)
    assert "HEAVY []" in done.stdout
    text = " ".join(done.stdout.split())
    for name, description in COMMANDS.items():
        assert name in done.stdout and " ".join(description.split()) in text, name
    assert "``" not in done.stdout
    # The full parser has the same commands, and every option and argument says what it is.
    import argparse
    parser = _parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) == set(COMMANDS)
    for name, command in sub.choices.items():
        for action in command._actions:
            if not isinstance(action, argparse._HelpAction):
                assert action.help, f"{name} {action.option_strings or action.dest}"


def test_version(capsys):
    from importlib import metadata
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"workbench {metadata.version('ballbot-workbench')}"


def test_every_line_of_a_report_of_several_errors_has_the_prefix(tmp_path, capsys):
    study = tmp_path / "bad.yaml"
    study.write_text("name: bad\ncontrollers: {lqr: {kind: lqr, sample_hz: -1}, "
                     "b: {kind: lqr, integral: 3}}\nscenarios: [{kind: initial_tilt, pitch_dg: 9}]\n")
    code, _, err = run(capsys, "validate", str(study))
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) >= 2
    assert all(line.startswith("workbench: error: ") for line in lines)
