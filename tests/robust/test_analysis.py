"""The single entry point: one record, JSON-able, internally consistent."""

import json

import numpy as np
import pytest

from workbench import BallbotParams
from workbench.control.bryson import bryson_weights
from workbench.control.lqr import design_lqr
from workbench.robust import ParameterBox, RobustAnalysis, robust_analysis, thesis_design


@pytest.fixture(scope="module")
def analysis(model):
    return robust_analysis(model, {"com_height": 0.5, "body_mass": 10.0}, coverage_samples=8,
                           recovery_samples=4)


def test_thesis_design_is_the_study_lqr(model, design):
    # The "{kind: lqr, integral: true}" study controller: Bryson defaults, integral action;
    # its gain on the integral state is −√(Q_zz/R) = −30 exactly (docs/control.md).
    assert design.integral and design.dt_s is None
    assert design.K_integral.item() == pytest.approx(-30.0, rel=1e-9)
    np.testing.assert_allclose(thesis_design(model).K, design.K)


def test_record_is_json_and_consistent(analysis):
    assert isinstance(analysis, RobustAnalysis)
    text = json.dumps(analysis.to_dict(), allow_nan=False)
    assert json.loads(text)["summary"] == analysis.summary
    s = analysis.summary
    # L in [0.1, 1.1] m with every vertex stable, yet no common quadratic Lyapunov function at
    # scale 1: the certificate is conservative; the largest certified scale is below 1.
    assert analysis.certificate.max_vertex_abscissa_rad_s < 0
    assert not s["certified_at_scale_1"]
    assert 0.5 < s["largest_certified_scale"] < 1.0
    assert analysis.box_search.certificate.certified
    assert s["robust_gain_status"] == "certified"
    assert s["vertex_abscissa_robust_rad_s"] < -0.2
    assert s["certified_tilt_deg"] <= s["simulated_tilt_deg"]
    assert s["certified_tilt_rate_deg_s"] <= s["simulated_tilt_rate_deg_s"]
    assert s["sampled_all_recovered"] is True


def test_parameters_and_boxes_are_accepted(analysis):
    params = BallbotParams()
    box = ParameterBox.about(params, {"body_mass": 2.0})
    small = robust_analysis(params, box, simulate=False, coverage_samples=0)
    assert small.certificate.certified
    assert small.box_search.status == "certified_at_upper_bound"
    assert small.simulated_tilt is None and small.summary["simulated_tilt_deg"] is None
    json.dumps(small.to_dict(), allow_nan=False)


def test_design_without_integral_action_is_refused(model):
    Q, R = bryson_weights(model, integral=False)
    with pytest.raises(ValueError, match="integral"):
        robust_analysis(model, {"body_mass": 1.0}, design_lqr(model, Q=Q, R=R))
