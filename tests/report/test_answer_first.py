"""Reports answer first: findings from the data, design maps, winners, tables that fit the page."""

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from workbench.report.build import build_report
from workbench.report.compare import winners
from workbench.report.document import Figure, Paragraph, column_groups, render_html, render_text
from workbench.report.figures import Response, _torque_axis, time_response_plot
from workbench.report.findings import fall_region, findings, passes_requirements
from workbench.report.results_data import StudyResults, load_results
from workbench.report.sections import controller_table, nominal_value

REPO = Path(__file__).resolve().parents[2]
RESULTS = REPO / "results"


def _cases(rows):
    base = {"scenario": "push", "scenario_kind": "push", "controller": "a", "error": "",
            "cl_max_real_pole": -1.0, "peak_torque_Nm": 10.0, "pitch_overshoot_deg": 0.0,
            "settling_time_s": 5.5, "max_pitch_deg": 2.0, "fell": False}
    return pd.DataFrame([{**base, **r} for r in rows])


def _res(cases, limits=(), controllers=None):
    config = {"name": "t", "model": {"kind": "planar", "torque_limit_Nm": 30},
              "controllers": controllers or {"a": {"kind": "lqr"}}}
    return StudyResults(Path("."), config, {}, cases, list(limits))


def test_fall_region_is_the_box_of_fallen_designs_and_says_whether_it_is_exact():
    grid = [(m, s) for m in (30, 60, 90, 120) for s in (0, 5, 10)]
    fell = [m >= 90 and s >= 5 for m, s in grid]
    cases = _cases([{"model.params.body_mass": m, "model.slope_deg": s, "fell": f}
                    for (m, s), f in zip(grid, fell)])
    region = fall_region(cases, ["model.params.body_mass", "model.slope_deg"])
    assert region.numbers == {"fell": 4, "designs_in_region": 4}
    assert "exactly where body mass ≥ 90 kg and floor slope ≥ 5 deg" in region.text
    # One fallen design off the corner: the box grows and is no longer all fallen.
    fell[grid.index((60, 10))] = True
    cases["fell"] = fell
    region = fall_region(cases, ["model.params.body_mass", "model.slope_deg"])
    assert "body mass ≥ 60 kg and floor slope ≥ 5 deg" in region.text
    assert region.numbers == {"fell": 5, "designs_in_region": 6} and "not a box" in region.text


def test_requirements_count_torque_and_the_pulse_only_criteria():
    cases = _cases([{"peak_torque_Nm": 31.0}, {"scenario_kind": "velocity_pulse", "settling_time_s": 7.0},
                    {"scenario_kind": "push", "settling_time_s": 7.0}, {"fell": True}, {}])
    assert passes_requirements(_res(cases), cases).tolist() == [False, False, True, False, True]


def test_findings_quote_the_limit_and_the_best_design():
    cases = _cases([{"model.params.body_mass": m, "peak_torque_Nm": t, "fell": f}
                    for m, t, f in ((30, 12.0, False), (60, 9.0, False), (90, 40.0, True))])
    limit = {"parameter": "scenarios.0.weight_fraction", "controller": "a", "criterion": "upright",
             "gain": "retuned", "range": [0.01, 1.0], "tolerance": 0.002, "status": "found",
             "value": 0.4114, "crossings": [{"value": 0.4114, "direction": "holds_below"}]}
    res = _res(cases, [limit])
    texts = [s.text for s in findings(res)]
    assert any("below **0.4114**" in t and "±0.002" in t for t in texts)
    assert any("2 of 3 designs stay upright, 2 meet every requirement" in t for t in texts)
    assert any("least torque: body mass 60 kg (peak 9 N·m)" in t for t in texts)


def test_winners_name_the_best_or_a_tie_within_the_margin():
    cases = pd.concat([
        _cases([{"controller": "lqr", "peak_torque_Nm": 100.0, "settling_time_s": 4.0,
                 "solve_time_median_ms": np.nan}]),
        _cases([{"controller": "mpc", "peak_torque_Nm": 30.0, "settling_time_s": 4.05,
                 "solve_time_median_ms": 0.8}]),
    ], ignore_index=True)
    def limit(parameter, controller, value, direction):
        return {"parameter": parameter, "controller": controller, "criterion": "upright",
                "gain": "retuned", "value": value, "tolerance": 0.1,
                "crossings": [{"value": value, "direction": direction}]}

    limits = [limit("scenarios.1.pitch_deg", "lqr", 15.0, "holds_below"),
              limit("scenarios.1.pitch_deg", "mpc", 24.0, "holds_below"),
              # upright above a value: the smaller limit is the better one
              limit("model.torque_limit_Nm", "lqr", 22.0, "holds_above"),
              limit("model.torque_limit_Nm", "mpc", 12.0, "holds_above")]
    res = _res(cases, limits, {"lqr": {"kind": "lqr"}, "mpc": {"kind": "nmpc", "dt_s": 0.02}})
    texts = [s.text for s in winners(res)]
    assert texts[0].startswith("**largest initial tilt kept upright: mpc wins**")
    assert texts[1].startswith("**smallest torque limit kept upright: mpc wins**")
    assert any(t.startswith("**lowest peak torque (worst case): mpc wins**") for t in texts)
    # 4.0 s against 4.05 s is within 2 %: a tie, not a winner.
    assert any(t.startswith("**shortest settling (worst case): tie**") for t in texts)
    assert any(t.startswith("**solve time: lqr wins**") and "static gain" in t for t in texts)


def test_controller_settings_are_a_table_not_a_dict_repr():
    table = controller_table({"controllers": {
        "soft": {"kind": "lqr", "bryson": {"pitch_deg": 30.0, "torque_Nm": None}},
        "mpc": {"kind": "nmpc", "horizon_s": 2.0}}})
    assert list(table.columns) == ["setting", "soft", "mpc"]
    assert table.set_index("setting").loc["bryson.pitch_deg", "soft"] == 30.0
    assert "bryson.torque_Nm" not in set(table["setting"])  # unset settings are left out


def test_italic_markup_does_not_leak_and_arithmetic_stars_stay():
    page = render_html("t", [Paragraph("see *Time responses*; 2 * 3 * 4")])
    assert "<em>Time responses</em>" in page and "2 * 3 * 4" in page
    assert "*" not in render_text([Paragraph("*agrees*")])


def test_wide_tables_are_split_into_column_groups_that_repeat_the_row_name():
    wide = pd.DataFrame([{"scenario": "velocity_pulse_5rad_s",
                          **{f"metric {i} · controller_{i}": 123.456 + i for i in range(16)}}])
    groups = column_groups(wide)
    assert len(groups) > 1 and all(g[0] == 0 for g in groups)
    assert sorted({i for g in groups for i in g}) == list(range(17))
    assert column_groups(wide.iloc[:, :3]) == [[0, 1, 2]]


def test_torque_axis_shows_the_limit_when_the_command_is_far_beyond_it():
    t = np.linspace(0, 1, 11)
    big = Response("lqr", t, t, t, None, t, 15_000 * np.sin(t))
    fig = time_response_plot([big], name="r.png", torque_limit_Nm=30.0, caption="c")
    assert isinstance(fig, Figure) and fig.png.startswith(b"\x89PNG")
    assert _torque_axis([big], 30.0) == (60.0, pytest.approx(15_000 * np.sin(1.0)))
    small = Response("mpc", t, t, t, None, t, 30 * np.sin(t))
    assert _torque_axis([small], 30.0) is None


@pytest.fixture(scope="module")
def design_trade(tmp_path_factory):
    """The shipped design_trade results, its report rebuilt by this code."""
    folder = tmp_path_factory.mktemp("dt") / "design_trade"
    shutil.copytree(RESULTS / "design_trade", folder, ignore=shutil.ignore_patterns("figures", "report.*"))
    build_report(folder)
    return folder


def test_design_trade_answers_its_headline_first_and_maps_it(design_trade):
    text = (design_trade / "report.md").read_text()
    headings = [line for line in text.splitlines() if line.startswith("## ")]
    assert headings[0] == "## Findings"
    res = load_results(design_trade)
    cases = res.cases[(res.cases["scenario"] == "push_0.05W")]
    heavy_steep = cases[(cases["model.params.body_mass"] >= 90) & (cases["model.slope_deg"] >= 10)]
    # The sentence is what the table says: the push fells exactly the heavy designs on 10°.
    fell = cases["fell"].astype(str).str.lower() == "true"
    assert fell.sum() == len(heavy_steep) and fell[heavy_steep.index].all()
    assert "exactly where body mass ≥ 90 kg and floor slope ≥ 10 deg" in text
    maps = sorted(p.name for p in (design_trade / "figures").glob("map_*.png"))
    assert len(maps) == 6  # 3 pairs × 2 scenarios, the third parameter as facets
    assert "map_soft_push_0_05w_body_mass_slope_deg.png" in maps


def test_nominal_design_comes_from_the_study_or_table_3_2(design_trade):
    res = load_results(design_trade)
    assert nominal_value(res, "model.slope_deg") == 0.0
    assert nominal_value(res, "model.params.body_mass") > 0  # Table 3.2's, not in the file
    assert nominal_value(res, "scenarios.9.pitch_deg") is None


def _chromium():
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(_chromium() is None,
                    reason="needs Debian's chromium (.ci/run installs it; `apt-get install chromium`)")
def test_no_table_needs_side_scrolling_at_1400_px(design_trade, tmp_path):
    """Measured in a real browser: every table ends inside the page at a 1400-px window, for the
    widest shipped tables (the LQR-vs-MPC comparison, the thesis discrepancy table)."""
    lqr = tmp_path / "lqr_vs_mpc"
    shutil.copytree(RESULTS / "lqr_vs_mpc", lqr, ignore=shutil.ignore_patterns("figures", "report.*"))
    build_report(lqr)
    thesis = tmp_path / "thesis"
    shutil.copytree(RESULTS / "thesis", thesis, ignore=shutil.ignore_patterns("figures", "report.*"))
    build_report(thesis)
    probe = ("<script>window.addEventListener('load',()=>{const w=document.body.clientWidth;"
             "const bad=[...document.querySelectorAll('table')].filter(t=>"
             "t.getBoundingClientRect().right>document.body.getBoundingClientRect().right+1||"
             "t.scrollWidth>t.clientWidth+1).length;"
             "document.body.setAttribute('data-probe',bad+'/'+document.querySelectorAll('table').length"
             "+'/'+(document.documentElement.scrollWidth>window.innerWidth?1:0));});</script>")
    for folder in (lqr, thesis, design_trade):
        page = (folder / "report.html").read_text().replace("</body>", probe + "</body>")
        copy = tmp_path / f"{folder.name}_probe.html"
        copy.write_text(page)
        with tempfile.TemporaryDirectory() as profile:
            proc = subprocess.run(
                [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                 "--window-size=1400,1000", f"--user-data-dir={profile}", "--disable-sync",
                 "--disable-background-networking", "--disable-component-update",
                 "--virtual-time-budget=3000", "--dump-dom", copy.as_uri()],
                capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr[-2000:]
        match = re.search(r'data-probe="(\d+)/(\d+)/(\d)"', proc.stdout)
        assert match, proc.stdout[-500:]
        bad, total, page_scrolls = map(int, match.groups())
        assert total > 0 and bad == 0 and page_scrolls == 0, (folder.name, bad, total)
