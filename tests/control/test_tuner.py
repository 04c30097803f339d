"""The requirement-driven tuner on the thesis robot."""

import numpy as np
import pytest

from workbench import planar_model
from workbench.control.bryson import BrysonMaxima
from workbench.control.feedback import LqrController
from workbench.control.requirements import Requirements
from workbench.control.tuner import SearchSpace, evaluate_designs, tune_lqr
from workbench.params import Drive
from workbench.sim.closed_loop import SimOptions, simulate
from workbench.sim.metrics import metrics
from workbench.sim.scenarios import VelocityPulse

SMALL = SearchSpace(levels=3, refine_rounds=8)


@pytest.fixture(scope="module")
def model():
    return planar_model()


@pytest.fixture(scope="module")
def tuned(model):
    return tune_lqr(model, search=SMALL)


def test_tuner_meets_thesis_requirements(tuned):
    assert tuned.met, tuned.message
    by_name = {r.name: r for r in tuned.best.results}
    assert set(by_name) == {"stable_linear", "noise_attenuation", "stable_nonlinear",
                            "pitch_overshoot", "settling_time", "peak_torque"}
    assert by_name["pitch_overshoot"].value <= 10
    assert by_name["peak_torque"].value <= 30
    for rate, m in tuned.best.step_metrics:
        assert 5.0 <= m.settling_time_s <= 6.0, rate


def test_reported_metrics_are_reproduced_by_an_independent_run(model, tuned):
    controller = LqrController(model, tuned.best.design)
    for rate, m in tuned.best.step_metrics:
        traj = simulate(model, controller, VelocityPulse(rate_rad_s=rate), SimOptions(compile="none"))
        assert metrics(traj).pitch_overshoot_deg == pytest.approx(m.pitch_overshoot_deg, rel=1e-9)


def test_tuner_is_deterministic(model, tuned):
    again = tune_lqr(model, search=SMALL)
    assert again.best.maxima == tuned.best.maxima
    np.testing.assert_array_equal(again.best.design.K, tuned.best.design.K)


def test_thesis_first_design_fails_where_the_thesis_says(model):
    """Thesis Table 7.1: the first design overshoots at 5 rad/s. With Table 3.2 and the thesis's
    own Q and R, it overshoots and exceeds the torque limit."""
    (ev,) = evaluate_designs(model, [BrysonMaxima()])
    by_name = {r.name: r for r in ev.results}
    assert not by_name["pitch_overshoot"].passed
    assert not by_name["peak_torque"].passed


def test_impossible_requirements_are_reported_plainly(model):
    req = Requirements(step_rates_rad_s=(5.0,))
    weak = model.with_values(drive=Drive(torque_limit_Nm=0.5))
    result = tune_lqr(weak, req, SearchSpace(levels=2, refine_rounds=2))
    assert not result.met
    assert result.message.startswith("no weights within the search range")
    assert "peak_torque" in result.message or "stable_nonlinear" in result.message


def test_decay_rate_requirement_is_enforced(model):
    result = tune_lqr(model, Requirements(min_decay_rate_rad_s=0.2), SMALL)
    assert result.met, result.message
    assert np.max(result.best.design.poles_s.real) < -0.2
