"""Reports: built from saved results only, self-contained HTML, verdict numbers from cases.csv."""

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from workbench.cli import main
from workbench.report.compare import comparison_pairs, verdict
from workbench.report.figures import label_for, pareto_front
from workbench.report.results_data import load_results
from workbench.report.sections import requirements_matrix

STUDY = """
name: cmp
description: LQR against MPC on two scenarios over two masses.
model: {kind: planar, torque_limit_Nm: 30}
controllers:
  lqr: {kind: lqr, integral: true}
  mpc: {kind: nmpc, integral: true, horizon_s: 0.5, dt_s: 0.02}
scenarios:
  - {kind: initial_tilt, pitch_deg: 12, duration_s: 2}
  - {kind: velocity_pulse, rate_rad_s: 3, hold_s: 1, after_s: 1}
sweep: {grid: {model.params.body_mass: [40, 60, 80]}}
limits:
  - {parameter: scenarios.0.pitch_deg, range: [5, 30], criterion: upright, scenarios: [0], scan_points: 6, tolerance: 0.5}
analysis: {linear: true}
"""


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    root = tmp_path_factory.mktemp("report")
    study = root / "cmp.yaml"
    study.write_text(STUDY)
    assert main(["run", str(study), "--out", str(root / "results"), "--quiet"]) == 0
    return root / "results" / "cmp"


def test_run_builds_markdown_html_and_figures(results):
    md, html = results / "report.md", results / "report.html"
    assert md.exists() and html.exists()
    text = md.read_text()
    for section in ("## Stability limits", "## LQR against MPC", "## Requirements", "## Sweeps",
                    "## Time responses", "## Linear analysis (nominal point)", "## Cases"):
        assert section in text
    figures = sorted(p.name for p in (results / "figures").glob("*.png"))
    assert "mpc_solve_times.png" in figures and "pole_zero_map.png" in figures
    assert all(f"figures/{name}" in text for name in figures)
    # Every figure is embedded in the HTML, none referenced as a file.
    page = html.read_text()
    assert page.count("<img ") == len(figures) == page.count('src="data:image/png;base64,')


def test_html_references_no_external_resource(results):
    page = (results / "report.html").read_text()
    assert "<script" not in page.lower()
    assert not re.search(r"(?:src|href)\s*=\s*[\"']?(?!data:)[a-z]+:", page, re.I)
    assert not re.search(r"https?://", page)
    assert not re.search(r"@import|url\(", page)


def test_verdict_numbers_are_the_ones_in_cases_csv(results):
    res = load_results(results)
    cases = pd.read_csv(results / "cases.csv")
    assert comparison_pairs(res) == [("lqr", "mpc")]
    statements = verdict(res, "lqr", "mpc")
    checked = 0
    for s in statements:
        if not s.source.startswith("cases.csv · "):
            continue
        scenario = s.source.split(" · ", 1)[1]
        for controller in ("lqr", "mpc"):
            rows = cases[(cases["scenario"] == scenario) & (cases["controller"] == controller)]
            assert s.numbers[f"{controller}_peak_torque_Nm"] == rows["peak_torque_Nm"].max()
            assert s.numbers[f"{controller}_max_pitch_deg"] == rows["max_pitch_deg"].max()
            assert f"{rows['peak_torque_Nm'].max():.4g}" in s.text
            checked += 1
    assert checked == 4
    mpc = cases[cases["controller"] == "mpc"]
    timing = next(s for s in statements if "solve time" in s.text)
    assert timing.numbers["solve_time_max_ms"] == mpc["solve_time_max_ms"].max()
    assert timing.numbers["failed_steps"] == mpc["failed_steps"].sum()
    limits = next(s for s in statements if s.source == "limits.json")
    by_controller = {lim["controller"]: lim["value"] for lim in res.limits}
    assert limits.numbers == {"lqr_limit": by_controller["lqr"], "mpc_limit": by_controller["mpc"]}
    # The verdict is in both renderings.
    assert limits.text in (results / "report.md").read_text()


def test_report_rebuild_does_not_simulate(results, monkeypatch):
    import workbench.sim.closed_loop as closed_loop

    def forbidden(*args, **kwargs):
        raise AssertionError("the report must not simulate")

    monkeypatch.setattr(closed_loop, "simulate", forbidden)
    monkeypatch.setattr(closed_loop, "simulate_batch", forbidden)
    before = (results / "report.md").read_text()
    assert main(["report", str(results)]) == 0
    assert (results / "report.md").read_text() == before


def test_requirements_matrix_counts(results):
    res = load_results(results)
    matrix = requirements_matrix(res).set_index(["controller", "scenario"])
    cases = res.cases
    for (controller, scenario), row in matrix.iterrows():
        group = cases[(cases["controller"] == controller) & (cases["scenario"] == scenario)]
        upright = int((~group["fell"].astype(str).str.lower().eq("true")).sum())
        assert row["upright"] == f"{upright}/{len(group)}"
        passed = int((group["peak_torque_Nm"] <= 30 + 1e-9).sum())
        assert row["torque ≤ 30 N·m"] == f"{passed}/{len(group)}"


def test_every_metric_axis_has_a_unit():
    from pathlib import Path

    from workbench.sim.metrics import DRIVE_METRIC_NAMES
    from workbench.study.loader import _swept_paths, load_study

    swept = set()
    for path in (Path(__file__).resolve().parents[2] / "studies").glob("*.yaml"):
        swept |= set(_swept_paths(load_study(path).sweep))
    for name in ("max_pitch_deg", "pitch_overshoot_deg", "settling_time_s", "peak_torque_Nm",
                 "tracking_rms_rad_s", "solve_time_median_ms", "model.params.body_mass",
                 "model.params.com_height", "model.slope_deg", "scenarios.0.pitch_deg",
                 "scenarios.push.weight_fraction", "estimation_rms_pitch_deg",
                 *DRIVE_METRIC_NAMES, *sorted(swept)):
        assert re.search(r"\[[^\]]+\]$", label_for(name)), name


def test_pareto_front_is_the_non_dominated_set():
    x = np.array([1.0, 2.0, 3.0, 2.5, np.nan])
    y = np.array([3.0, 1.0, 0.5, 2.0, 0.1])
    # (2.5, 2.0) is dominated by (2.0, 1.0); NaN is never on the front.
    assert pareto_front(x, y).tolist() == [True, True, True, False, False]


def test_cli_report_errors_are_usage_errors(tmp_path, capsys):
    assert main(["report", str(tmp_path / "missing")]) == 2
    assert "is not a folder" in capsys.readouterr().err
    assert main(["report", str(tmp_path)]) == 2  # neither a study nor a reproduction folder
    assert "no manifest.json" in capsys.readouterr().err


def test_compare_needs_both_controller_kinds(tmp_path, capsys):
    study = tmp_path / "s.yaml"
    study.write_text("name: s\ncontrollers: {a: {kind: lqr}}\nscenarios: [{kind: initial_tilt}]\n")
    assert main(["compare", str(study), "--out", str(tmp_path)]) == 2
    assert "nmpc" in capsys.readouterr().err


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(_chromium() is None,
                    reason="needs Debian's chromium (.ci/run installs it; `apt-get install chromium`)")
def test_html_renders_in_headless_chromium_with_every_figure_decoded(results, tmp_path):
    # A copy of the report with a probe script appended: it records how many images decoded.
    page = (results / "report.html").read_text()
    probe = ("<script>window.addEventListener('load',()=>{const i=[...document.images];"
             "document.body.setAttribute('data-probe',i.filter(x=>x.complete&&x.naturalWidth>0).length"
             "+'/'+i.length);});</script>")
    copy = tmp_path / "probe.html"
    copy.write_text(page.replace("</body>", probe + "</body>"))
    with tempfile.TemporaryDirectory() as profile:
        proc = subprocess.run(
            [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0",
             "--virtual-time-budget=5000", "--dump-dom", copy.as_uri()],
            capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    n = page.count("<img ")
    assert f'data-probe="{n}/{n}"' in proc.stdout
    problems = [line for line in proc.stderr.splitlines()
                if "net::ERR" in line or "Uncaught" in line or ("CONSOLE" in line and "error" in line.lower())]
    assert not problems, problems


def test_the_physical_limit_statement_quotes_the_limits():
    """Each controller's limit as a share of the physical one, numbers straight from limits.json."""
    import pandas as pd

    from workbench.report.compare import physical_statements
    from workbench.report.results_data import StudyResults

    limits = [
        {"parameter": "scenarios.1.pitch_deg", "controller": "lqr", "criterion": "upright",
         "gain": "retuned", "value": 15.0, "tolerance": 0.1},
        {"parameter": "scenarios.1.pitch_deg", "controller": "mpc", "criterion": "upright",
         "gain": "retuned", "value": 24.0, "tolerance": 0.1},
        {"parameter": "model.params.body_mass", "controller": "mpc", "criterion": "upright",
         "gain": "retuned", "value": 90.0, "tolerance": 0.1},
        {"parameter": "scenarios.1.pitch_deg", "controller": "physical", "criterion": "recoverable",
         "gain": "retuned", "value": 25.0, "tolerance": 0.02,
         "horizon_check": {"horizon_s": 3.0, "checked_with_s": 6.0, "unchanged": True}},
    ]
    res = StudyResults(Path("."), {"name": "x", "model": {"torque_limit_Nm": 30}, "controllers": {}},
                       {}, pd.DataFrame(), limits)
    (statement,) = physical_statements(res)
    assert statement.numbers == {"physical_limit": 25.0, "lqr_fraction": 0.6, "mpc_fraction": 0.96}
    assert "lqr 60.0 %" in statement.text and "mpc 96.0 %" in statement.text
    assert "6-s horizon" in statement.text and "±30 N·m" in statement.text
    assert "90" not in statement.text  # a limit on another parameter is not compared
