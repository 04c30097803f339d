"""Design optimization (workbench.study.optimize): a problem whose answer the limit search also
finds, the verification re-run, Pareto sets, choice variables and an infeasible problem."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.study.executors import executor_session
from workbench.study.limits import find_limit
from workbench.study.loader import validate_study_dict
from workbench.study.optimize import DesignSpace, compromise, pareto_mask, run_optimize
from workbench.study.points import PointEvaluator

SOFT = {"kind": "lqr", "integral": True,
        "bryson": {"pitch_deg": 30, "theta_rad": 10, "theta_dot_rad_s": 50,
                   "pitch_rate_deg_s": 60, "theta_int_rad_times_s": 30}}
TILT = {"kind": "initial_tilt", "pitch_deg": 10, "duration_s": 3}


def _optimize(config):
    with executor_session() as session:
        return run_optimize(config, PointEvaluator(config, session), PointEvaluator(config, session))


def test_smallest_torque_that_recovers_a_tilt_agrees_with_the_limit_search():
    config = validate_study_dict({
        "name": "known", "model": {"kind": "planar", "torque_limit_Nm": 30},
        "controllers": {"soft": SOFT}, "scenarios": [TILT],
        "limits": [{"parameter": "model.torque_limit_Nm", "range": [1, 30],
                    "criterion": "upright", "scan_points": 11}],
        "optimize": {"variables": {"model.torque_limit_Nm": {"range": [1, 30]}},
                     "objectives": [{"sense": "minimize", "parameter": "model.torque_limit_Nm"}],
                     "constraints": [{"criterion": "upright"}],
                     "algorithm": {"population": 12, "generations": 25}}})
    limit = find_limit(config, config.limits[0], "soft")
    assert limit["status"] == "found"
    (crossing,) = limit["crossings"]
    assert crossing["direction"] == "holds_above"
    document = _optimize(config)
    assert document["status"] == "found" and document["algorithm"] == "differential_evolution"
    best = document["best"]["point"]["model.torque_limit_Nm"]
    # Both bracket one boundary; they agree to the limit search's tolerance.
    assert best == pytest.approx(crossing["value"], abs=limit["tolerance"])
    # Every evaluation is recorded once, with its verdict; the best is the least feasible one.
    evaluations = document["evaluations"]
    assert [e["index"] for e in evaluations] == list(range(len(evaluations)))
    assert len({tuple(e["point"].values()) for e in evaluations}) == len(evaluations)
    feasible = [e["objectives"][0] for e in evaluations if e["feasible"]]
    assert best == min(feasible)
    # One boundary, to the search's tolerance (right at it the fall verdict flickers over a
    # band of ~0.01 N·m, which a bisection cannot see): infeasible below, feasible above.
    low, high = crossing["bracket"]
    tol = limit["tolerance"]
    assert all(e["objectives"][0] < high + tol for e in evaluations if not e["feasible"])
    assert all(e["objectives"][0] > low - tol for e in evaluations if e["feasible"])
    (verified,) = document["verification"]
    assert verified["constraints_satisfied"] and verified["objective_difference"] == 0.0


def test_pareto_set_of_two_objectives_is_feasible_nondominated_and_reverified():
    # Lighter or weaker: the body mass and the torque limit that still recover a 10° tilt,
    # with a gain redesigned for each design.
    config = validate_study_dict({
        "name": "pareto", "model": {"kind": "planar", "torque_limit_Nm": 30},
        "controllers": {"soft": SOFT}, "scenarios": [TILT],
        "optimize": {
            "variables": {"model.params.body_mass": {"range": [20, 80]},
                          "model.torque_limit_Nm": {"range": [2, 40]},
                          "controllers.soft.bryson.pitch_deg": {"choices": [10, 30, 60]}},
            "objectives": [{"sense": "maximize", "parameter": "model.params.body_mass"},
                           {"sense": "minimize", "parameter": "model.torque_limit_Nm"}],
            "constraints": [{"criterion": "upright"},
                            {"metric": "max_pitch_deg", "max": 12}],
            "algorithm": {"population": 16, "generations": 6}, "seed": 4}})
    document = _optimize(config)
    assert document["algorithm"] == "nsga2" and document["status"] == "found"
    pareto = document["pareto"]
    assert len(pareto) >= 2
    f = np.array([[-e["objectives"][0], e["objectives"][1]] for e in pareto])
    assert pareto_mask(f).all()  # no member dominates another
    feasible = [e for e in document["evaluations"] if e["feasible"]]
    all_f = np.array([[-e["objectives"][0], e["objectives"][1]] for e in feasible])
    for member in f:  # and no feasible evaluation dominates a member
        assert not np.any(np.all(all_f <= member, axis=1) & np.any(all_f < member, axis=1))
    for e in document["evaluations"]:
        assert e["point"]["controllers.soft.bryson.pitch_deg"] in (10, 30, 60)
    assert document["chosen"]["index"] in {e["index"] for e in pareto}
    assert document["verification"][0]["index"] == document["chosen"]["index"]
    for v in document["verification"]:
        assert v["constraints_satisfied"] and v["objective_difference"] == 0.0
    # The heavier the body the more torque it needs: the front is a real trade.
    assert np.all(np.diff(f[np.argsort(f[:, 0]), 1]) <= 0)


def test_an_impossible_constraint_reports_infeasible_with_the_least_violation():
    config = validate_study_dict({
        "name": "none", "model": {"kind": "planar", "torque_limit_Nm": 30},
        "controllers": {"soft": SOFT}, "scenarios": [TILT],
        "optimize": {"variables": {"model.torque_limit_Nm": {"range": [1, 30]}},
                     "objectives": [{"parameter": "model.torque_limit_Nm"}],
                     "constraints": [{"metric": "max_pitch_deg", "max": 5}],
                     "algorithm": {"population": 6, "generations": 2}}})
    document = _optimize(config)
    assert document["status"] == "infeasible" and document["chosen"] is None
    assert document["feasible_evaluations"] == 0
    assert document["least_violation"]["violations"][0] > 0


def test_design_space_decodes_ranges_clipped_and_choices_by_nearest_index():
    config = validate_study_dict({
        "name": "space", "controllers": {"lqr": {"kind": "lqr"}},
        "optimize": {"variables": {"model.params.body_mass": {"range": [20, 80]},
                                   "controllers.lqr.bryson.pitch_deg": {"choices": [5, 15, 25]}},
                     "objectives": [{"parameter": "model.params.body_mass"}]}})
    space = DesignSpace.of(config.optimize)
    assert space.integrality.tolist() == [False, True]
    assert space.point(np.array([10.0, 1.4])) == {"model.params.body_mass": 20.0,
                                                  "controllers.lqr.bryson.pitch_deg": 15.0}
    assert space.point(np.array([50.0, 7.0]))["controllers.lqr.bryson.pitch_deg"] == 25.0


def test_pareto_mask_and_compromise_by_hand():
    f = np.array([[1.0, 5.0], [2.0, 2.0], [3.0, 3.0], [5.0, 1.0], [2.0, 2.0]])
    assert pareto_mask(f).tolist() == [True, True, False, True, False]
    front = f[pareto_mask(f)]
    # Scaled to [0, 1]: (0, 1), (0.25, 0.25), (1, 0): the middle one is nearest the ideal.
    assert compromise(front) == 1
    assert math.isclose(compromise(np.array([[1.0, 1.0]])), 0)
