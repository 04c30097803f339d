"""Robust state feedback on a box where the thesis gain fails."""

import json

import numpy as np
import pytest

from workbench.robust import (
    LmiSettings,
    ParameterBox,
    compare_gains,
    interior_systems,
    linear_polytope,
    robust_gain,
    spectral_abscissa,
)

# L up to 1.6 m lies beyond the thesis gain's fixed-gain limit (1.177 m, tests/study/test_limits).
WIDE = {"com_height": (0.4, 1.6), "body_mass": (40.0, 60.0)}


@pytest.fixture(scope="module")
def polytope(model):
    return linear_polytope(model, ParameterBox.from_bounds(WIDE), grid_points=2)


@pytest.fixture(scope="module")
def gain(polytope, scaling, model):
    tilt = model.state(psi=np.radians(3.0))
    return robust_gain(polytope, scaling=scaling, alpha=0.2, torque_limit_Nm=30.0,
                       initial_states=(tilt,))


def test_robust_gain_stabilizes_every_vertex_and_the_interior(model, polytope, gain, design):
    assert gain.certified, gain.message
    assert gain.solve.check_passed
    assert np.all(spectral_abscissa(polytope.closed_loops(gain.K)) < -0.2)
    _, A, B = interior_systems(model, polytope, 24, seed=3)
    assert np.all(spectral_abscissa(A - B @ gain.K) < -0.2)
    # ... where the thesis gain is unstable at the tall vertices.
    assert np.max(spectral_abscissa(polytope.closed_loops(design.K))) > 0


def test_robust_gain_meets_its_torque_bound_and_contains_the_initial_tilt(model, gain, scaling):
    # Re-check in SI: max |Kx| over {xᵀW⁻¹x ≤ 1} is √(K W Kᵀ); the 3° tilt is inside.
    torque = float(np.sqrt(gain.K @ gain.W @ gain.K.T).item())
    assert torque <= 30.0 * (1 + 1e-6)
    assert torque == pytest.approx(gain.max_torque_Nm, rel=1e-9)
    x0 = np.concatenate([model.state(psi=np.radians(3.0)), [0.0]])
    assert x0 @ np.linalg.solve(gain.W, x0) <= 1 + 1e-6
    assert gain.axis_limits["psi"] >= np.radians(3.0) * (1 - 1e-6)
    json.dumps(gain.to_dict(), allow_nan=False)


def test_comparison_with_the_nominal_gain(model, polytope, gain, design, scaling):
    c = compare_gains(model, polytope, gain.K, design.K, scaling=scaling, n_samples=16)
    assert c.unstable_vertices_robust == 0 and c.unstable_interior_robust == 0
    assert c.unstable_vertices_nominal > 0
    assert c.vertex_abscissa_robust < -0.2 < c.vertex_abscissa_nominal
    # The robust gain is an order of magnitude smaller in Bryson units (measured: 0.90 vs 13.9).
    assert c.gain_norm_robust < 0.2 * c.gain_norm_nominal
    # Sampled at 100 Hz the vertices stay stable (the LMIs themselves are continuous-time).
    assert c.sampled_vertex_abscissa_robust < 0
    json.dumps(c.to_dict(), allow_nan=False)


def test_minimum_gain_objective_without_torque_bound(polytope, scaling, gain):
    small = robust_gain(polytope, scaling=scaling, alpha=0.0, torque_limit_Nm=None,
                        objective="gain")
    assert small.certified, small.message
    assert np.all(spectral_abscissa(polytope.closed_loops(small.K)) < 0)
    with pytest.raises(ValueError, match="torque"):
        robust_gain(polytope, scaling=scaling, objective="gain", torque_limit_Nm=30.0)
    with pytest.raises(ValueError, match="torque"):
        robust_gain(polytope, scaling=scaling, objective="ball", torque_limit_Nm=None)


def test_unreachable_decay_rate_is_not_certified(polytope, scaling):
    # With |u| ≤ 30 N m on an ellipsoid containing a 3° tilt, decay 2 rad/s on every vertex is
    # out of reach; whatever the solvers return, nothing is certified.
    result = robust_gain(polytope, scaling=scaling, alpha=2.0, torque_limit_Nm=30.0,
                         initial_states=(np.radians([0, 3.0, 0, 0]),))
    assert not result.certified
    assert result.status in ("infeasible", "check_failed", "solver_failed")


def test_broken_solver_is_reported(polytope, scaling):
    result = robust_gain(polytope, scaling=scaling, settings=LmiSettings(solvers=("NOPE",)))
    assert not result.certified and result.status == "solver_failed" and result.K is None
