"""A study with optimize, uncertainty and sensitivity sections, end to end: its documents are
the same for the same seeds, a SIGKILL in the middle loses and duplicates nothing, its report
answers first, and bad sections are refused naming the key."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pandas as pd
import pytest

from tests.reliability.helpers import kill_group, start_run
from workbench.report.build import build_report
from workbench.study.design_studies import DESIGN_DOCUMENTS, POINTS_FOLDER
from workbench.study.loader import StudyError, load_study
from workbench.study.runner import run_study

STUDY = """
name: design
model: {kind: planar, torque_limit_Nm: 30}
controllers:
  soft: {kind: lqr, integral: true, bryson: {pitch_deg: 30, theta_rad: 10, theta_dot_rad_s: 50, pitch_rate_deg_s: 60, theta_int_rad_times_s: 30}}
scenarios:
  - {kind: initial_tilt, pitch_deg: 8, duration_s: 2}
  - {kind: push, weight_fraction: 0.05, push_s: 0.3, duration_s: 2}
execution: {chunk_size: 16}
optimize:
  variables:
    model.torque_limit_Nm: {range: [5, 30]}
    model.params.body_mass: {range: [30, 70]}
  objectives:
    - {sense: minimize, parameter: model.torque_limit_Nm}
    - {sense: maximize, parameter: model.params.body_mass}
  constraints: [{criterion: upright}]
  algorithm: {population: 8, generations: 3}
  seed: 2
uncertainty:
  at: optimum
  parameters:
    model.params.body_mass: {distribution: uniform, low: 0.9, high: 1.1, relative: true}
    model.params.com_height: {distribution: truncated_normal, mean: 1.0, std: 0.05, low: 0.85, high: 1.15, relative: true}
  samples: 400
  seed: 3
sensitivity:
  ranges: {model.params.body_mass: [40, 60], model.params.com_height: [0.5, 0.7]}
  metrics: [{metric: max_pitch_deg, scenarios: [1]}, {metric: peak_torque_Nm}]
  methods: [sobol, morris]
  samples: 32
  resamples: 100
"""


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> tuple[Path, Path]:
    """The study file and its results, run once undisturbed."""
    root = tmp_path_factory.mktemp("design")
    study = root / "design.yaml"
    study.write_text(STUDY)
    run_study(load_study(study), root / "a", progress=False)
    return study, root / "a" / "design"


def _documents(folder: Path) -> dict[str, bytes]:
    return {name: (folder / name).read_bytes() for name in DESIGN_DOCUMENTS.values()}


def test_the_sections_write_their_documents(finished):
    _, folder = finished
    optimize = json.loads((folder / "optimize.json").read_text())
    uncertainty = json.loads((folder / "uncertainty.json").read_text())
    sensitivity = json.loads((folder / "sensitivity.json").read_text())
    assert optimize["status"] == "found" and optimize["pareto"]
    assert all(v["constraints_satisfied"] for v in optimize["verification"])
    (point,) = uncertainty["points"]
    assert point["point"] == optimize["chosen"]["point"]  # at the chosen design
    criteria = {(r["controller"], r["criterion"]) for r in point["probabilities"]}
    assert criteria == {("soft", c) for c in ("linear_stable", "upright", "meets_requirements")}
    assert [m["metric"] for m in sensitivity["metrics"]] == ["max max_pitch_deg (scenarios 1)",
                                                             "max peak_torque_Nm"]
    # The evaluated points are a cache next to the documents, never the results themselves.
    assert (folder / POINTS_FOLDER / "chunks").is_dir()


def test_same_seeds_give_the_same_documents_byte_for_byte(finished, tmp_path):
    study, folder = finished
    run_study(load_study(study), tmp_path, progress=False)
    assert _documents(tmp_path / "design") == _documents(folder)


def test_sigkill_in_the_middle_then_resume_loses_and_duplicates_nothing(finished, tmp_path):
    study, folder = finished
    out = tmp_path / "out"
    chunks = out / "design" / POINTS_FOLDER / "chunks"
    proc = start_run(study, out, tmp_path / "tmp")
    deadline = time.monotonic() + 240
    try:
        # Killed once some designs are stored: inside the design sections.
        while time.monotonic() < deadline and proc.poll() is None:
            if chunks.exists() and len(list(chunks.glob("chunk-*.csv"))) >= 6:
                break
            time.sleep(0.01)
        assert proc.poll() is None, "the run ended before it could be killed"
    finally:
        kill_group(proc)
    stored = len(list(chunks.glob("chunk-*.csv")))
    assert stored >= 6
    assert not any((out / "design" / name).exists() for name in DESIGN_DOCUMENTS.values()
                   if name == "sensitivity.json")
    run_study(load_study(study), out, progress=False)
    assert _documents(out / "design") == _documents(folder)
    ids = pd.concat([pd.read_csv(f, usecols=["case_id"], dtype=str)
                     for f in sorted(chunks.glob("chunk-*.csv"))])["case_id"]
    assert not ids.duplicated().any()  # no case ran twice
    assert len(list(chunks.glob("chunk-*.csv"))) > stored  # and the rest ran after the kill


def test_report_answers_with_the_design_studies_first(finished):
    _, folder = finished
    build_report(folder)
    text = (folder / "report.md").read_text()
    findings = text.split("## Findings", 1)[1].split("\n## ", 1)[0]
    bullets = [line for line in findings.splitlines() if line.startswith("- ")]
    assert bullets[0].startswith("- Pareto set (minimize torque limit and maximize body mass)")
    uncertainty = json.loads((folder / "uncertainty.json").read_text())
    upright = next(r for r in uncertainty["points"][0]["probabilities"]
                   if r["criterion"] == "upright")
    fall = 1 - upright["probability"]
    assert f"`soft` falls with probability {fall:.3f}" in bullets[1]
    low, high = 1 - upright["interval"][1], 1 - upright["interval"][0]
    assert f"95 % interval {low:.3f}–{high:.3f}" in bullets[1]
    assert "depends most on" in bullets[2]
    for heading in ("## Design optimization", "## Probability of falling", "## Global sensitivity"):
        assert heading in text
    for figure in ("optimize_pareto_1.png", "uncertainty_convergence.png", "sobol_0.png",
                   "morris_1.png"):
        assert (folder / "figures" / figure).stat().st_size > 1000


def test_a_study_without_the_sections_removes_their_old_documents(finished, tmp_path):
    study, _ = finished
    text = study.read_text().split("optimize:", 1)[0]
    plain = tmp_path / "plain.yaml"
    plain.write_text(text)
    out = tmp_path / "out"
    for name in DESIGN_DOCUMENTS.values():
        (out / "design").mkdir(parents=True, exist_ok=True)
        (out / "design" / name).write_text("{}")
    run_study(load_study(plain), out, progress=False, fresh=True)
    assert not any((out / "design" / name).exists() for name in DESIGN_DOCUMENTS.values())


@pytest.mark.parametrize("section, expected", [
    ("optimize: {variables: {model.torque_limit_Nm: {range: [5, 5]}}, objectives: [{parameter: model.torque_limit_Nm}]}",
     "optimize.variables.model.torque_limit_Nm: range: needs min < max"),
    ("optimize: {variables: {model.params.bogus: {range: [5, 6]}}, objectives: [{parameter: model.torque_limit_Nm}]}",
     "optimize.variables.model.params.bogus: setting it to 5.0 makes the study invalid: unknown parameter bogus"),
    ("optimize: {variables: {controllers.fast.bryson.pitch_deg: {range: [5, 6]}}, objectives: [{parameter: model.torque_limit_Nm}]}",
     "optimize.variables.controllers.fast.bryson.pitch_deg: unknown controller 'fast'"),
    ("optimize: {variables: {model.torque_limit_Nm: {range: [5, 6]}}, objectives: [{metric: peak_torq}]}",
     "optimize.objectives.0: metric: 'peak_torq' is not one of"),
    ("optimize: {variables: {model.torque_limit_Nm: {range: [5, 6]}}, objectives: []}",
     "optimize.objectives: needs at least one objective"),
    ("optimize: {variables: {model.torque_limit_Nm: {range: [5, 6]}}, objectives: [{parameter: model.torque_limit_Nm}, {parameter: model.params.body_mass}], algorithm: {kind: differential_evolution}}",
     "differential_evolution takes one objective, got 2"),
    ("uncertainty: {samples: -5, parameters: {model.params.body_mass: {distribution: uniform, low: 1, high: 2}}}",
     "uncertainty.samples: Input should be greater than or equal to 1"),
    ("uncertainty: {parameters: {model.params.body_mass: {distribution: uniform, low: 2, high: 1}}}",
     "uncertainty.parameters.model.params.body_mass: no support: needs low < high"),
    ("uncertainty: {parameters: {model.params.body_mass: {distribution: truncated_normal, mean: 1, std: 1, low: 3, high: 3}}}",
     "uncertainty.parameters.model.params.body_mass: no support: needs low < high"),
    ("uncertainty: {parameters: {model.params.body_mass: {distribution: lognormal, median: 2, sigma: 0}}}",
     "uncertainty.parameters.model.params.body_mass.sigma: Input should be greater than 0"),
    ("uncertainty: {parameters: {model.params.body_mass: {distribution: gamma, low: 2}}}",
     "unknown kind 'gamma'; the kinds are uniform, normal, truncated_normal, lognormal"),
    ("uncertainty: {parameters: {model.params.bogus: {distribution: uniform, low: 1, high: 2}}}",
     "uncertainty.parameters.model.params.bogus: setting it to 1.0 makes the study invalid"),
    ("uncertainty: {at: optimum, parameters: {model.params.body_mass: {distribution: uniform, low: 2, high: 3}}}",
     "uncertainty.at: optimum needs an optimize section"),
    ("sensitivity: {ranges: {model.params.body_mass: [3, 3]}, metrics: [{metric: max_pitch_deg}]}",
     "sensitivity.ranges: model.params.body_mass: empty range"),
    ("sensitivity: {ranges: {model.params.body_mass: [3, 4]}, metrics: [{metric: max_pitch_deg}], samples: 100}",
     "samples: Saltelli's sequence needs a power of two, got 100"),
    ("sensitivity: {ranges: {model.params.body_mass: [3, 4]}, metrics: [{metric: max_pitch_deg, scenarios: [4]}]}",
     "sensitivity.metrics.0.scenarios: index 4 out of range"),
])
def test_bad_sections_are_refused_naming_the_key(tmp_path, section, expected):
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\nmodel: {kind: planar}\ncontrollers: {lqr: {kind: lqr}}\n"
                    "scenarios: [{kind: initial_tilt}]\n" + section + "\n")
    with pytest.raises(StudyError) as err:
        load_study(path)
    assert expected in str(err.value)


@pytest.mark.parametrize("executor", ["local", "dask"])
def test_two_workers_give_the_same_documents(finished, tmp_path, executor):
    # The sections run on the study's executor: a process pool or a Dask cluster of 2 workers
    # evaluates the same designs, samples and points as one process.
    study, folder = finished
    run_study(load_study(study), tmp_path, progress=False, executor=executor, workers=2)
    assert _documents(tmp_path / "design") == _documents(folder)


def test_probability_of_falling_over_a_sweep_is_mapped(tmp_path):
    study = tmp_path / "map.yaml"
    study.write_text("""
name: map
model: {kind: planar, torque_limit_Nm: 12}
controllers:
  soft: {kind: lqr, integral: true, bryson: {pitch_deg: 30, theta_rad: 10, theta_dot_rad_s: 50, pitch_rate_deg_s: 60, theta_int_rad_times_s: 30}}
scenarios: [{kind: initial_tilt, pitch_deg: 9, duration_s: 2}]
execution: {chunk_size: 16}
sweep:
  grid: {model.params.body_mass: [30, 60], model.params.com_height: [0.4, 0.8]}
uncertainty:
  at: sweep
  parameters:
    model.params.body_mass: {distribution: uniform, low: 0.8, high: 1.2, relative: true}
  samples: 24
""")
    run_study(load_study(study), tmp_path / "out", progress=False)
    folder = tmp_path / "out" / "map"
    document = json.loads((folder / "uncertainty.json").read_text())
    assert len(document["points"]) == 4
    falls = {}
    for point in document["points"]:
        upright = next(r for r in point["probabilities"] if r["criterion"] == "upright")
        falls[tuple(point["point"].values())] = 1 - upright["probability"]
    build_report(folder)
    assert (folder / "figures" / "fall_probability_soft.png").stat().st_size > 1000
    text = (folder / "report.md").read_text()
    worst = max(falls.values())
    assert f"Over the sweep, `soft` falls with probability up to {worst:.3f}" in text


def test_a_limit_as_objective_is_the_limit_searched_at_the_design(tmp_path):
    # Maximize the fixed-gain COM-height limit over a Bryson maximum: the best design's
    # objective is exactly that limit searched again at the design.
    from workbench.study.executors import executor_session
    from workbench.study.limits import find_limit
    from workbench.study.loader import apply_overrides, validate_study_dict
    from workbench.study.optimize import run_optimize
    from workbench.study.points import PointEvaluator

    config = validate_study_dict({
        "name": "lim", "model": {"kind": "planar"},
        "controllers": {"lqr": {"kind": "lqr", "integral": True, "design_at": "nominal"}},
        "limits": [{"parameter": "model.params.com_height", "range": [0.2, 4.0],
                    "criterion": "linear_stable", "gain": "fixed", "scan_points": 11}],
        "optimize": {"variables": {"controllers.lqr.bryson.pitch_deg": {"range": [5, 40]}},
                     "objectives": [{"sense": "maximize", "limit": 0}],
                     "algorithm": {"population": 5, "generations": 2}}})
    with executor_session() as session:
        document = run_optimize(config, PointEvaluator(config, session),
                                PointEvaluator(config, session))
    best = document["best"]
    at_best = apply_overrides(config, best["point"])
    again = find_limit(at_best, at_best.limits[0], "lqr")
    assert best["objectives"][0] == pytest.approx(again["value"], rel=1e-12)
    values = [e["objectives"][0] for e in document["evaluations"] if e["feasible"]]
    assert best["objectives"][0] == max(values) and len(set(values)) > 1
