"""Boundary search against dense scans."""

import numpy as np
import pytest

from workbench import planar_model
from workbench.control.bryson import bryson_weights
from workbench.control.lqr import design_lqr
from workbench.study.limits import find_limit, spectral_margin
from workbench.study.loader import validate_study_dict

THESIS_LQR = {"kind": "lqr", "integral": True}  # thesis 5.4 Q and R (Bryson defaults)


def study(limits, scenarios=None, controllers=None):
    return validate_study_dict({
        "name": "limits",
        "controllers": controllers or {"lqr": THESIS_LQR},
        "scenarios": scenarios or [],
        "limits": limits,
    })


def dense_crossings(param, lo, hi, n=4000):
    model = planar_model()
    Q, R = bryson_weights(model, integral=True)
    design = design_lqr(model, Q=Q, R=R, integral=True)
    values = np.linspace(lo, hi, n)
    stable = [spectral_margin(model.with_values(model.params.replace(**{param: v})), design) > 0
              for v in values]
    return [0.5 * (values[i] + values[i + 1]) for i in range(n - 1) if stable[i] != stable[i + 1]], (hi - lo) / (n - 1)


def test_fixed_gain_com_height_limit_matches_dense_eigenvalue_scan():
    tol = 1e-4
    config = study([{"parameter": "model.params.com_height", "range": [0.2, 3.0],
                     "criterion": "linear_stable", "gain": "fixed", "tolerance": tol}])
    record = find_limit(config, config.limits[0], "lqr")
    expected, spacing = dense_crossings("com_height", 0.2, 3.0)
    assert record["status"] == "found" and len(record["crossings"]) == len(expected) == 1
    assert record["value"] == pytest.approx(expected[0], abs=tol + spacing)
    assert record["crossings"][0]["direction"] == "holds_below"
    # Not the thesis's 0.9 m: with Table 3.2 and the thesis's own weights the limit is 1.177 m
    # (dense scan above, 4000 points over [0.2, 3.0]).
    assert record["value"] == pytest.approx(1.177, abs=0.005)


def test_every_crossing_is_reported():
    # With the thesis's gain, a stable window in ball radius between two limits.
    tol = 1e-4
    config = study([{"parameter": "model.params.ball_radius", "range": [0.02, 0.8],
                     "criterion": "linear_stable", "gain": "fixed", "tolerance": tol}])
    record = find_limit(config, config.limits[0], "lqr")
    expected, spacing = dense_crossings("ball_radius", 0.02, 0.8)
    assert len(expected) == 2
    got = [c["value"] for c in record["crossings"]]
    assert got == pytest.approx(expected, abs=tol + spacing)
    assert [c["direction"] for c in record["crossings"]] == ["holds_above", "holds_below"]


def test_retuned_gain_holds_where_fixed_gain_fails():
    config = study([{"parameter": "model.params.com_height", "range": [0.3, 2.0],
                     "criterion": "linear_stable", "gain": "retuned", "scan_points": 9}])
    record = find_limit(config, config.limits[0], "lqr")
    assert record["status"] == "holds_everywhere" and record["crossings"] == []


def test_nonlinear_upright_limit_brackets_the_change():
    config = study(
        [{"parameter": "scenarios.initial_tilt.pitch_deg", "range": [1.0, 40.0],
          "criterion": "upright", "scan_points": 9, "tolerance": 0.05}],
        scenarios=[{"kind": "initial_tilt", "pitch_deg": 3, "duration_s": 5}],
        controllers={"soft": {"kind": "lqr", "bryson": {"pitch_deg": 30, "theta_rad": 10,
                     "theta_dot_rad_s": 50, "pitch_rate_deg_s": 60, "theta_int_rad_times_s": 30}}},
    )
    record = find_limit(config, config.limits[0], "soft")
    assert record["status"] == "found", record
    a, b = record["crossings"][0]["bracket"]
    assert b - a <= 0.05 + 1e-12
    from workbench.study.limits import _Context, evaluate_criterion

    ctx = _Context(config, config.limits[0], "soft", None)
    assert evaluate_criterion(ctx, a)[0] is True
    assert evaluate_criterion(ctx, b)[0] is False


SOFT = {"kind": "lqr", "bryson": {"pitch_deg": 30, "theta_rad": 10, "theta_dot_rad_s": 50,
                                  "pitch_rate_deg_s": 60, "theta_int_rad_times_s": 30}}


def test_settles_and_meets_requirements_criteria():
    config = study(
        [{"parameter": "scenarios.initial_tilt.pitch_deg", "range": [1.0, 40.0],
          "criterion": "settles", "scan_points": 5, "tolerance": 0.5},
         {"parameter": "model.params.body_mass", "range": [30.0, 150.0], "controller": "tuned",
          "criterion": "meets_requirements", "gain": "fixed", "scan_points": 7, "tolerance": 2.0}],
        scenarios=[{"kind": "initial_tilt", "pitch_deg": 3, "duration_s": 8}],
        controllers={"soft": SOFT, "tuned": {"kind": "lqr_tuned", "search": {"levels": 3, "refine_rounds": 8}}},
    )
    settles = find_limit(config, config.limits[0], "soft")
    upright = find_limit(config, config.limits[0].model_copy(update={"criterion": "upright"}), "soft")
    assert settles["status"] == "found"
    # Settling is the stricter property: it cannot hold beyond where the robot stays upright.
    assert settles["value"] <= upright["value"] + 0.5
    # The gain tuned for the 50 kg robot meets the thesis requirements there (tuner test), and
    # stops meeting them somewhere as the mass moves away with the gain held fixed.
    req = find_limit(config, config.limits[1], "tuned")
    assert req["status"] == "found", req
    nominal = [ok for v, ok in req["scan"] if v == 50.0]
    assert nominal == [True]
    for crossing in req["crossings"]:
        a, b = crossing["bracket"]
        assert b - a <= 2.0 + 1e-9


def test_linear_criterion_is_not_applicable_to_mpc():
    config = study([{"parameter": "model.params.com_height", "range": [0.3, 2.0],
                     "criterion": "linear_stable", "gain": "retuned", "scan_points": 3}],
                   controllers={"mpc": {"kind": "nmpc", "horizon_s": 0.4}})
    record = find_limit(config, config.limits[0], "mpc")
    assert record["status"] == "not_applicable" and "linear gain" in record["message"]
