"""The hardware sections of a report: the verdict counts the table's rows, the drive section
has the motor's formulas, the estimation and noise sections appear with their analyses."""

import pandas as pd

from workbench.cli import main
from workbench.report.hardware import by_choice_table, verdict_table
from workbench.report.results_data import load_results

STUDY = """
name: hw
model: {drive: {torque_constant_Nm_A: 0.07, resistance_ohm: 0.2, current_limit_A: 25,
                supply_voltage_V: 24, gear_ratio: 30}}
controllers: {lqr: {kind: lqr, integral: true}}
scenarios:
  - {kind: initial_tilt, pitch_deg: 4, duration_s: 2}
  - {kind: push, weight_fraction: 0.05, push_s: 0.5, duration_s: 3}
timing: {computation_delay_s: 0.002}
estimator: {kind: kalman}
sweep: {grid: {model.drive.supply_voltage_V: [3, 24]}}
analysis: {noise: {duration_s: 5}}
"""


def test_a_hardware_study_reports_what_keeps_it_upright(tmp_path):
    path = tmp_path / "hw.yaml"
    path.write_text(STUDY)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    folder = tmp_path / "out" / "hw"
    res = load_results(folder)
    cases = pd.read_csv(folder / "cases.csv")
    table = verdict_table(res)
    assert len(table) == 2  # two voltages × one controller
    for row in table.itertuples():
        voltage = row._1
        group = cases[cases["model.drive.supply_voltage_V"] == voltage]
        assert row.upright == bool((~group["fell"]).all())
    choices = by_choice_table(res, table)
    assert set(choices["value"]) == {3.0, 24.0}
    assert table.iloc[0]["upright"] or not table["upright"].any()  # upright designs first
    text = (folder / "report.md").read_text()
    for heading in ("## Which hardware keeps it upright", "## Drive", "## Estimation",
                    "## Noise attenuation, measured"):
        assert heading in text
    # The motor's numbers, from its formulas: stall n η k_t V/R = 30·0.07·24/0.2 = 252 N·m,
    # no-load V/(k_t n) = 24/(0.07·30) = 11.4 rad/s.
    assert "stall torque n η k_t V/R = 252 N·m" in text and "11.4 rad/s" in text
    assert (folder / "figures" / "drive_envelope.png").exists()
    assert (folder / "noise.json").exists()
