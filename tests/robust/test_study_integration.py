"""analysis: robust in a study: robust.json, the report section, and its validation errors."""

import json

import pytest

from workbench.cli import main

STUDY = """
name: rob
model: {kind: planar, torque_limit_Nm: 30}
controllers:
  thesis: {kind: lqr, integral: true, design_at: nominal}
scenarios:
  - {kind: initial_tilt, pitch_deg: 3, duration_s: 6}
sweep: {grid: {model.params.com_height: [0.4, 0.8, 1.3], model.params.body_mass: [40, 80]}}
limits:
  - {parameter: scenarios.0.pitch_deg, range: [1, 40], criterion: upright, gain: fixed, scan_points: 8, tolerance: 0.2}
analysis:
  robust: {box: {com_height: [0.4, 0.8], body_mass: [45, 55]}}
"""


def test_robust_json_and_report_section(tmp_path):
    path = tmp_path / "rob.yaml"
    path.write_text(STUDY)
    assert main(["run", str(path), "--out", str(tmp_path), "--quiet"]) == 0
    folder = tmp_path / "rob"
    record = json.loads((folder / "robust.json").read_text())
    summary = record["summary"]
    assert record["controller"] == "thesis" and "error" not in record
    assert summary["certified_at_scale_1"] is True
    # The certificate never claims more than the nonlinear limit search finds.
    limit = json.loads((folder / "limits.json").read_text())[0]["value"]
    assert 0 < summary["certified_tilt_deg"] <= limit
    report = (folder / "report.md").read_text()
    assert "## Robust analysis (LMI certificates)" in report
    assert "figures/robust_certified_box.png" in report


@pytest.mark.parametrize("robust, message", [
    ("{box: {wheel_count: [1, 2]}}", "box.wheel_count: not one of"),
    ("{box: {com_height: [0.9, 0.5]}}", "needs low < high"),
    ("{box: {com_height: [0.5, 0.9]}, controller: nope}", "analysis.robust.controller"),
])
def test_bad_robust_sections_exit_2_naming_the_key(tmp_path, capsys, robust, message):
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\ncontrollers: {a: {kind: lqr}}\nanalysis:\n  robust: " + robust + "\n")
    assert main(["validate", str(path)]) == 2
    assert message in capsys.readouterr().err


def test_robust_needs_the_planar_model(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\nmodel: {kind: spatial}\ncontrollers: {a: {kind: lqr}}\n"
                    "analysis: {robust: {box: {com_height: [0.5, 0.7]}}}\n")
    assert main(["validate", str(path)]) == 2
    assert "needs model.kind planar" in capsys.readouterr().err
