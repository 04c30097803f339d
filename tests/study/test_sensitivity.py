"""Global sensitivity (workbench.study.sensitivity): the estimators on functions with known
indices, and the study path on a quantity whose variance decomposition is exact."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.study.executors import executor_session
from workbench.study.loader import validate_study_dict
from workbench.study.points import PointEvaluator
from workbench.study.sensitivity import morris_screening, run_sensitivity, sobol_indices

A, B = 7.0, 0.1


def ishigami(x: np.ndarray) -> np.ndarray:
    return np.sin(x[:, 0]) + A * np.sin(x[:, 1]) ** 2 + B * x[:, 2] ** 4 * np.sin(x[:, 0])


def ishigami_indices() -> tuple[list[float], list[float]]:
    """Analytic Sobol indices of the Ishigami function on [-π, π]³ (Ishigami & Homma 1990;
    Saltelli et al., Global Sensitivity Analysis: The Primer, 2008, §4.9):
    V = a²/8 + bπ⁴/5 + b²π⁸/18 + 1/2, V1 = (1 + bπ⁴/5)²/2, V2 = a²/8,
    V13 = b²π⁸ (1/18 − 1/50), V3 = V12 = V23 = V123 = 0."""
    pi = math.pi
    v = A**2 / 8 + B * pi**4 / 5 + B**2 * pi**8 / 18 + 0.5
    v1 = 0.5 * (1 + B * pi**4 / 5) ** 2
    v2 = A**2 / 8
    v13 = B**2 * pi**8 * (1 / 18 - 1 / 50)
    return [v1 / v, v2 / v, 0.0], [(v1 + v13) / v, v2 / v, v13 / v]


def test_the_analytic_ishigami_indices_are_the_published_ones():
    s1, st = ishigami_indices()
    assert s1 == pytest.approx([0.314, 0.442, 0.0], abs=1e-3)
    assert st == pytest.approx([0.558, 0.442, 0.244], abs=1e-3)


def test_sobol_reproduces_ishigami_within_its_bootstrap_intervals():
    s1_true, st_true = ishigami_indices()
    (record,) = sobol_indices(["x1", "x2", "x3"], [(-math.pi, math.pi)] * 3, ishigami, 4096,
                              seed=1, resamples=500)
    assert record["status"] == "ok" and record["evaluations"] == 4096 * 5
    for i in range(3):
        assert abs(record["S1"][i] - s1_true[i]) <= record["S1_conf"][i], (i, record)
        assert abs(record["ST"][i] - st_true[i]) <= record["ST_conf"][i], (i, record)
    # The intervals are informative, not arbitrarily wide.
    assert max(record["S1_conf"] + record["ST_conf"]) < 0.06


def test_sobol_intervals_repeat_for_a_seed_of_zero_too():
    runs = [sobol_indices(["x1", "x2", "x3"], [(-math.pi, math.pi)] * 3, ishigami, 128, seed=0,
                          resamples=50)[0] for _ in range(2)]
    assert runs[0] == runs[1]


def test_sobol_takes_several_outputs_and_says_why_it_cannot_judge_one():
    def outputs(x):
        y = ishigami(x)
        bad = y.copy()
        bad[::7] = np.nan  # "fell": no value at some samples
        return np.column_stack([y, np.full(len(y), 3.0), bad])

    ok, constant, undefined = sobol_indices(["x1", "x2", "x3"], [(-math.pi, math.pi)] * 3,
                                            outputs, 256, seed=0, resamples=100)
    assert ok["status"] == "ok"
    assert constant["status"] == "constant" and "same at every sample" in constant["message"]
    assert undefined["status"] == "undefined" and "no finite value" in undefined["message"]


def test_morris_elementary_effects_of_a_linear_function_are_its_slopes_times_the_ranges():
    # y = 2 x1 − 3 x2 + 0 x3 on ranges of widths 1, 2, 5: each effect is slope × width exactly
    # (SALib's effects are per unit of the normalized [0, 1] range).
    bounds = [(0.0, 1.0), (-1.0, 1.0), (0.0, 5.0)]
    (record,) = morris_screening(["a", "b", "c"], bounds,
                                 lambda x: 2 * x[:, 0] - 3 * x[:, 1] + 0 * x[:, 2], 20, seed=4,
                                 resamples=100)
    assert record["mu_star"] == pytest.approx([2.0, 6.0, 0.0], abs=1e-9)
    assert record["mu"] == pytest.approx([2.0, -6.0, 0.0], abs=1e-9)
    assert record["sigma"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    assert record["evaluations"] == 20 * 4


def test_study_path_sobol_of_total_mass_is_the_variance_share_of_each_mass():
    # total mass = body + ball + wheels: additive, so S1 = ST = each range's variance share,
    # (hi − lo)²/12 over their sum.
    config = validate_study_dict({
        "name": "sens", "model": {"kind": "planar"},
        "controllers": {"lqr": {"kind": "lqr", "integral": True}},
        "sensitivity": {"ranges": {"model.params.body_mass": [40, 60],
                                   "model.params.ball_mass": [2, 6]},
                        "metrics": [{"derived": "total_mass_kg"}, {"metric": "cl_max_real_pole"}],
                        "methods": ["sobol", "morris"], "samples": 64, "resamples": 100}})
    with executor_session() as session:
        document = run_sensitivity(config, PointEvaluator(config, session))
    widths = np.array([20.0, 4.0])
    share = widths**2 / np.sum(widths**2)
    mass, pole = document["metrics"]
    assert mass["sobol"]["status"] == "ok"
    for key in ("S1", "ST"):  # the estimators' sampling error, inside their own intervals
        error = np.abs(np.array(mass["sobol"][key]) - share)
        assert np.all(error <= np.array(mass["sobol"][f"{key}_conf"])), (key, mass["sobol"])
    assert mass["morris"]["mu_star"] == pytest.approx(widths, abs=1e-9)
    # The slowest closed-loop pole depends on both masses: a real indices record.
    assert pole["sobol"]["status"] == "ok" and len(pole["sobol"]["ST"]) == 2
    assert document["parameters"] == ["model.params.body_mass", "model.params.ball_mass"]
