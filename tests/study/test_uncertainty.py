"""Probability of falling (workbench.study.uncertainty): the distributions, the Wilson interval,
and the estimate against a probability known from a stability limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.study.executors import executor_session
from workbench.study.limits import find_limit
from workbench.study.loader import validate_study_dict
from workbench.study.points import PointEvaluator
from workbench.study.schema import UncertaintySpec
from workbench.study.uncertainty import draw, run_uncertainty, sample_points, wilson_interval


def test_wilson_interval_is_the_score_interval_by_hand():
    # Wilson (1927): (p̂ + z²/2n ± z √(p̂(1−p̂)/n + z²/4n²)) / (1 + z²/n), z = Φ⁻¹(0.975).
    k, n, z = 37, 120, 1.959963984540054
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert wilson_interval(k, n) == pytest.approx((centre - half, centre + half), abs=1e-12)
    low, high = wilson_interval(0, 50)
    assert low == pytest.approx(0.0, abs=1e-15) and 0 < high < 0.08


def test_draws_follow_their_distributions_and_repeat_for_a_seed():
    spec = UncertaintySpec.model_validate({"samples": 20000, "seed": 5, "parameters": {
        "a": {"distribution": "uniform", "low": 2, "high": 4},
        "b": {"distribution": "normal", "mean": 1, "std": 0.5},
        "c": {"distribution": "truncated_normal", "mean": 0, "std": 1, "low": -0.5, "high": 2},
        "d": {"distribution": "lognormal", "median": 3, "sigma": 0.2}}})
    x = draw(spec)
    assert np.array_equal(x, draw(spec))
    assert x.shape == (20000, 4)
    assert x[:, 0].min() >= 2 and x[:, 0].max() <= 4
    assert x[:, 0].mean() == pytest.approx(3.0, abs=0.02)
    assert x[:, 1].std() == pytest.approx(0.5, rel=0.03)
    assert x[:, 2].min() >= -0.5 and x[:, 2].max() <= 2
    assert np.median(x[:, 3]) == pytest.approx(3.0, rel=0.01)
    assert np.log(x[:, 3]).std() == pytest.approx(0.2, rel=0.03)


def test_relative_samples_scale_the_design_value_at_each_base_point():
    config = validate_study_dict({
        "name": "rel", "model": {"kind": "planar", "params": {"body_mass": 40}},
        "controllers": {"lqr": {"kind": "lqr"}},
        "uncertainty": {"samples": 3, "parameters": {
            "model.params.body_mass": {"distribution": "uniform", "low": 0.9, "high": 1.1,
                                       "relative": True},
            "model.params.com_height": {"distribution": "uniform", "low": 0.9, "high": 1.1,
                                        "relative": True}}}})
    drawn = draw(config.uncertainty)
    nominal = sample_points(config, config.uncertainty, {}, drawn)
    assert [p["model.params.body_mass"] for p in nominal] == pytest.approx(40 * drawn[:, 0])
    assert [p["model.params.com_height"] for p in nominal] == pytest.approx(0.6 * drawn[:, 1])
    swept = sample_points(config, config.uncertainty, {"model.params.body_mass": 70.0}, drawn)
    assert [p["model.params.body_mass"] for p in swept] == pytest.approx(70 * drawn[:, 0])


def test_probability_of_linear_stability_covers_the_fraction_beyond_a_fixed_gain_limit():
    # A gain designed once at 50 kg keeps the linearization stable only above a body mass the
    # limit search finds (~21.8 kg): a mass uniform on [10, 40] is stable with probability
    # (40 − m*) / 30, which the Monte Carlo estimate's 95 % interval must cover.
    config = validate_study_dict({
        "name": "fixed", "model": {"kind": "planar"},
        "controllers": {"fixed": {"kind": "lqr", "integral": True, "design_at": "nominal"}},
        "limits": [{"parameter": "model.params.body_mass", "range": [5, 60],
                    "criterion": "linear_stable", "gain": "fixed", "tolerance": 1e-4}],
        "uncertainty": {"samples": 500, "seed": 11, "parameters": {
            "model.params.body_mass": {"distribution": "uniform", "low": 10, "high": 40}}}})
    record = find_limit(config, config.limits[0], "fixed")
    assert record["status"] == "found" and len(record["crossings"]) == 1
    crossing = record["crossings"][0]
    assert crossing["direction"] == "holds_above" and 10 < crossing["value"] < 40
    exact = (40 - crossing["value"]) / 30
    with executor_session() as session:
        document = run_uncertainty(config, PointEvaluator(config, session), [{}])
    (point,) = document["points"]
    stable = next(r for r in point["probabilities"] if r["criterion"] == "linear_stable")
    assert stable["judged"] == 500
    low, high = stable["interval"]
    assert low <= exact <= high, (exact, stable)
    # Without scenarios a run criterion has nothing to judge: said, not guessed.
    upright = next(r for r in point["probabilities"] if r["criterion"] == "upright")
    assert upright["probability"] is None and "no runs" in upright["message"]
    convergence = next(c for c in point["convergence"] if c["criterion"] == "linear_stable")
    assert convergence["n"][-1] == 500 and convergence["n"][:3] == [2, 4, 8]
    assert convergence["probability"][-1] == stable["probability"]


def test_upright_probability_and_quantiles_at_every_sweep_point():
    config = validate_study_dict({
        "name": "sweep", "model": {"kind": "planar", "torque_limit_Nm": 30},
        "controllers": {"lqr": {"kind": "lqr", "integral": True}},
        "scenarios": [{"kind": "initial_tilt", "pitch_deg": 5, "duration_s": 2}],
        "sweep": {"grid": {"model.params.com_height": [0.4, 0.8]}},
        "uncertainty": {"samples": 16, "at": "sweep", "metrics": ["max_pitch_deg"],
                        "parameters": {"model.params.com_height": {
                            "distribution": "normal", "mean": 1.0, "std": 0.05,
                            "relative": True}}}})
    with executor_session() as session:
        evaluator = PointEvaluator(config, session)
        document = run_uncertainty(config, evaluator,
                                   [{"model.params.com_height": 0.4},
                                    {"model.params.com_height": 0.8}])
    assert [p["point"] for p in document["points"]] == [{"model.params.com_height": 0.4},
                                                        {"model.params.com_height": 0.8}]
    for point in document["points"]:
        upright = next(r for r in point["probabilities"] if r["criterion"] == "upright")
        assert upright["judged"] == 16 and 0 <= upright["probability"] <= 1
        (q,) = point["quantiles"]
        assert q["metric"] == "max_pitch_deg" and q["finite"] == 16
        values = list(q["quantiles"].values())
        assert values == sorted(values) and values[0] >= 5.0 - 1e-9  # the initial tilt
    assert evaluator.cases_run == 32
