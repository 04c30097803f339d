"""The planar model against the independent reference derivation (planar_table32.md)."""

import math

import numpy as np
import pytest

from tests import problems as ref
from workbench import BallbotParams, planar_model
from workbench.control.analysis import analyze_linear


def test_absolute_form_matches_reference():
    analysis = analyze_linear(planar_model())
    np.testing.assert_allclose(analysis.E, ref.REF_E0, rtol=1e-12)
    assert np.linalg.det(analysis.E) == pytest.approx(ref.REF_DET_E0, rel=1e-12)
    np.testing.assert_allclose(analysis.A, ref.REF_A_ABSOLUTE, rtol=ref.REF_RTOL, atol=1e-12)
    np.testing.assert_allclose(analysis.B.ravel(), ref.REF_B_ABSOLUTE, rtol=ref.REF_RTOL)
    np.testing.assert_allclose(
        np.sort(analysis.eigenvalues.real), ref.REF_EIGENVALUES, rtol=ref.REF_RTOL, atol=1e-9
    )
    assert np.max(np.abs(analysis.eigenvalues.imag)) < 1e-9
    np.testing.assert_allclose(np.sort(analysis.zeros.real), ref.REF_ZEROS, rtol=ref.REF_RTOL)
    assert analysis.controllable and analysis.controllability_rank == 4


def test_relative_form_matches_reference():
    model = planar_model(coordinates="relative")
    assert model.state_names == ("phi", "psi", "phi_dot", "psi_dot")
    analysis = analyze_linear(model)
    assert analysis.A[2, 1] == pytest.approx(ref.REF_A32_RELATIVE, rel=ref.REF_RTOL)
    assert analysis.A[3, 1] == pytest.approx(ref.REF_A_ABSOLUTE[3, 1], rel=ref.REF_RTOL)
    np.testing.assert_allclose(analysis.B.ravel(), ref.REF_B_RELATIVE, rtol=ref.REF_RTOL)
    np.testing.assert_allclose(
        np.sort(analysis.eigenvalues.real), ref.REF_EIGENVALUES, rtol=ref.REF_RTOL, atol=1e-9
    )
    # Zeros of torque -> absolute ball angle θ = φ + ψ do not depend on the coordinates.
    np.testing.assert_allclose(np.sort(analysis.zeros.real), ref.REF_ZEROS, rtol=ref.REF_RTOL)


def test_relative_is_a_change_of_coordinates():
    """A_rel = T A_abs T⁻¹ with x_rel = T x_abs, T mapping (θ, ψ) -> (θ − ψ, ψ)."""
    A_abs, B_abs = planar_model().linearize()
    A_rel, B_rel = planar_model(coordinates="relative").linearize()
    t = np.array([[1.0, -1.0], [0.0, 1.0]])
    T = np.block([[t, np.zeros((2, 2))], [np.zeros((2, 2)), t]])
    np.testing.assert_allclose(A_rel, T @ A_abs @ np.linalg.inv(T), atol=1e-10)
    np.testing.assert_allclose(B_rel, T @ B_abs, atol=1e-12)


@pytest.mark.parametrize("gamma_deg", sorted(ref.REF_SLOPE_TRIM))
@pytest.mark.parametrize("coordinates", ["absolute", "relative"])
def test_slope_trim_matches_reference(gamma_deg, coordinates):
    psi_deg, torque = ref.REF_SLOPE_TRIM[gamma_deg]
    model = planar_model(slope=math.radians(gamma_deg), coordinates=coordinates)
    trim = model.trim()
    assert trim.success, trim.message
    # Floor descends in +x, the body leans uphill (negative ψ); holding torque pushes uphill.
    assert math.degrees(trim.x[model.index("psi")]) == pytest.approx(-psi_deg, rel=ref.REF_RTOL)
    assert trim.u[0] == pytest.approx(-torque, rel=ref.REF_RTOL)
    # The trim is a true equilibrium of the full nonlinear dynamics.
    np.testing.assert_allclose(np.array(model.f(trim.x, trim.u)).ravel(), 0, atol=1e-10)


def test_slope_trim_closed_form_any_parameters():
    """sin ψ_eq = −(M_s+M_b) R_s sin γ / (M_b L), u_eq = −(M_s+M_b) g R_s sin γ (hand derivation)."""
    p = BallbotParams(body_mass=80, com_height=0.9, ball_radius=0.2)
    gamma = math.radians(7)
    trim = planar_model(p, slope=gamma).trim()
    m = p.ball_mass + p.body_mass
    assert math.sin(trim.x[1]) == pytest.approx(
        -m * p.ball_radius * math.sin(gamma) / (p.body_mass * p.com_height), rel=1e-10
    )
    assert trim.u[0] == pytest.approx(-m * p.gravity * p.ball_radius * math.sin(gamma), rel=1e-10)


def test_linearize_defaults_to_slope_trim():
    model = planar_model(slope=math.radians(5))
    trim = model.trim()
    A, B = model.linearize()
    A2, B2 = model.linearize(trim.x, trim.u)
    np.testing.assert_array_equal(A, A2)
    np.testing.assert_array_equal(B, B2)
    A_flat, _ = planar_model().linearize()
    assert not np.allclose(A, A_flat)


def test_unholdable_slope_is_reported_not_raised():
    # L = 0.1 m: sin ψ = 52.5·0.16·sin γ / 5 exceeds 1 beyond γ ≈ 36.5°.
    model = planar_model(BallbotParams(com_height=0.1), slope=math.radians(50))
    trim = model.trim()
    assert not trim.success
    assert "cannot lean" in trim.message
    with pytest.raises(ValueError, match="trim"):
        model.linearize()


def test_steep_but_holdable_slope_found_on_upright_branch():
    trim = planar_model(slope=math.radians(80)).trim()
    assert trim.success
    expected = -math.asin(52.5 * 0.16 * math.sin(math.radians(80)) / 30.0)
    assert trim.x[1] == pytest.approx(expected, rel=1e-10)


def test_damping_enters_linearization_as_minus_c_times_b():
    """Damping torque −c(θ̇ − ψ̇) on the ball: A[2:, 2] = −c B[2:], A[2:, 3] = +c B[2:]."""
    c = 1.7
    A, B = planar_model(BallbotParams(ball_body_damping=c)).linearize()
    np.testing.assert_allclose(A[2:, 2], -c * B[2:, 0], rtol=1e-12)
    np.testing.assert_allclose(A[2:, 3], c * B[2:, 0], rtol=1e-12)
    A0, B0 = planar_model().linearize()
    np.testing.assert_allclose(A[:, :2], A0[:, :2], rtol=1e-12)
    np.testing.assert_allclose(B, B0, rtol=1e-12)


def test_observability_by_sensor_set():
    """θ and θ̇ do not enter the linearized pitch dynamics (columns 1 and 3 of A are zero below
    the kinematic rows), so the IMU alone sees only ψ, ψ̇ (rank 2); the encoders' θ − ψ carries
    both, and makes the whole state observable."""
    analysis = analyze_linear(planar_model())
    obs = analysis.observability
    assert obs["imu"].rank == 2 and not obs["imu"].observable and obs["imu"].pbh_margin < 1e-12
    assert obs["encoders"].observable and obs["encoders+imu"].observable
    assert obs["encoders+imu"].pbh_margin > 0
