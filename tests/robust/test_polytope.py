"""Polytopic models: vertex linearizations against the reference model, and coverage."""

import numpy as np
import pytest

from tests.problems import REF_A_ABSOLUTE, REF_B_ABSOLUTE, REF_RTOL
from workbench.robust import (
    ParameterBox,
    TrustRegion,
    coverage,
    jacobian_states,
    linear_polytope,
    lyapunov_decay,
    nominal_box,
)


def test_nominal_vertex_is_the_reference_linearization_augmented(model, design):
    # tests/problems.py: the independent derivation of the planar model at Table 3.2.
    poly = linear_polytope(model, nominal_box(model))
    assert poly.n_vertices == 1
    A, B = poly.A[0], poly.B[0]
    np.testing.assert_allclose(A[:4, :4], REF_A_ABSOLUTE, rtol=REF_RTOL, atol=1e-12)
    np.testing.assert_allclose(B[:4, 0], REF_B_ABSOLUTE, rtol=REF_RTOL, atol=1e-12)
    # Integral row ż = θ, zero column for z; exactly design_lqr's augmented matrices.
    np.testing.assert_array_equal(A[4], [1, 0, 0, 0, 0])
    np.testing.assert_array_equal(A[:, 4], 0)
    np.testing.assert_allclose(A, design.A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(B, design.B, rtol=1e-12, atol=1e-12)


def test_vertices_are_the_models_at_the_box_corners(model):
    box = ParameterBox.from_bounds({"com_height": (0.5, 0.8), "slope_deg": (-3.0, 3.0)})
    poly = linear_polytope(model, box, integral=False)
    assert poly.n_vertices == 4
    for point, A, B, x_trim in zip(poly.points, poly.A, poly.B, poly.x_trim):
        variant = model.with_values(model.params.replace(com_height=point[0]),
                                    slope=np.radians(point[1]))
        trim = variant.trim()
        np.testing.assert_allclose(x_trim, trim.x, atol=1e-12)
        A_ref, B_ref = variant.linearize(trim.x, trim.u)
        np.testing.assert_allclose(A, A_ref, atol=1e-12)
        np.testing.assert_allclose(B, B_ref, atol=1e-12)
    # On a slope the equilibrium leans uphill (nonzero ψ), on the flat floor it is upright.
    assert np.all(np.abs(poly.x_trim[poly.points[:, 1] != 0, 1]) > 1e-3)


def test_hull_distance_zero_for_affine_dependence_and_shrinks_with_the_grid(model, design, scaling):
    # A depends on g linearly (U ∝ g, M independent of g), B not at all: the two end vertices
    # span every interior (A, B) exactly. In L the dependence is rational: the gap is positive
    # and shrinks as the grid is refined.
    affine = linear_polytope(model, ParameterBox.from_bounds({"gravity": (5.0, 15.0)}))
    c = coverage(model, affine, design.K, scaling=scaling, n_samples=6)
    assert c.max_hull_distance < 1e-6
    gaps = []
    for points in (2, 3, 5):
        poly = linear_polytope(model, ParameterBox.from_bounds({"com_height": (0.3, 1.0)}),
                               grid_points=points)
        gaps.append(coverage(model, poly, design.K, scaling=scaling, n_samples=6).max_hull_distance)
    assert gaps[0] > 1e-3
    assert gaps[0] > gaps[1] > gaps[2]


def test_trust_region_adds_operating_point_vertices(model):
    poly = linear_polytope(model, nominal_box(model), trust=TrustRegion(10.0, 120.0, 3),
                           torque_limit_Nm=30.0)
    assert poly.n_vertices == 27  # 3 tilts × 3 tilt rates × 3 torques
    assert np.max(np.abs(poly.dx[:, model.index("psi")])) == pytest.approx(np.radians(10.0))
    assert np.max(np.abs(poly.du)) == pytest.approx(30.0)
    # At the equilibrium offset the vertex is the plain linearization.
    centre = np.flatnonzero((np.abs(poly.dx).sum(axis=1) == 0) & (poly.du[:, 0] == 0))[0]
    np.testing.assert_allclose(poly.A[centre][:4, :4], REF_A_ABSOLUTE, rtol=REF_RTOL, atol=1e-12)


def test_trust_region_refuses_jacobians_it_does_not_bound(model):
    assert jacobian_states(model) == ("psi", "psi_dot")
    damped = model.with_values(model.params.replace(ball_body_damping=2.0))
    assert "theta_dot" in jacobian_states(damped)
    with pytest.raises(ValueError, match="theta_dot"):
        linear_polytope(damped, nominal_box(damped), trust=TrustRegion(), torque_limit_Nm=30.0)


def test_polytope_errors_name_the_vertex(model):
    with pytest.raises(ValueError, match="body_mass"):
        linear_polytope(model, ParameterBox.from_bounds({"body_mass": (-5.0, 50.0)}))
    # On 30° the equilibrium needs 41 N m (measured by Model.trim), above a 30 N m limit.
    steep = ParameterBox.from_bounds({"slope_deg": (0.0, 30.0)})
    with pytest.raises(ValueError, match="slope_deg=30.*torque limit"):
        linear_polytope(model, steep, trust=TrustRegion(), torque_limit_Nm=30.0)


def test_lyapunov_decay_of_a_diagonal_system():
    # ẋ = −diag(1, 3) x with P = I: V̇ = −2x₁² − 6x₂² ≤ −2V, decay rate exactly 1.
    A = -np.diag([1.0, 3.0])
    assert lyapunov_decay(A, np.eye(2))[0] == pytest.approx(1.0)
    assert lyapunov_decay(A, -np.eye(2))[0] == -np.inf
