"""design_at: nominal keeps the gain of the study's own model at every sweep point."""

import pandas as pd

from workbench.cli import main

STUDY = """
name: fixed
model: {kind: planar}
controllers:
  fixed: {kind: lqr, integral: true, design_at: nominal}
  retuned: {kind: lqr, integral: true}
scenarios:
  - {kind: initial_tilt, pitch_deg: 3, duration_s: 6}
sweep: {grid: {model.params.com_height: [0.6, 1.1, 1.2]}}
"""


def test_fixed_gain_sweep_matches_the_fixed_gain_limit(tmp_path):
    path = tmp_path / "fixed.yaml"
    path.write_text(STUDY)
    assert main(["run", str(path), "--out", str(tmp_path), "--quiet", "--no-report"]) == 0
    cases = pd.read_csv(tmp_path / "fixed" / "cases.csv").set_index(["controller", "model.params.com_height"])
    fixed = cases.loc["fixed"]
    # One gain, designed at L = 0.6 m, everywhere.
    assert fixed["gain"].nunique() == 1
    assert fixed.loc[0.6, "gain"] == cases.loc[("retuned", 0.6), "gain"]
    # The fixed-gain linear limit of the thesis weights is L ≈ 1.176 m (tests/study/test_limits.py):
    # stable at 1.1 m, unstable at 1.2 m; a redesigned gain stays stable at both.
    assert fixed.loc[1.1, "cl_max_real_pole"] < 0 < fixed.loc[1.2, "cl_max_real_pole"]
    assert (cases.loc["retuned", "cl_max_real_pole"] < 0).all()
    assert str(fixed.loc[1.2, "fell"]) == "True" and str(cases.loc[("retuned", 1.2), "fell"]) == "False"
