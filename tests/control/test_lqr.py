"""LQR design: Riccati identities, agreement with python-control, integral-action identity."""

import math

import control as ct
import numpy as np
import pytest

from workbench import BallbotParams, planar_model
from workbench.control.bryson import BrysonMaxima, bryson_weights
from workbench.control.lqr import augment_integral, design_lqr, riccati_residual, zoh


@pytest.fixture(scope="module")
def model():
    return planar_model()


@pytest.mark.parametrize("integral", [False, True])
@pytest.mark.parametrize("discrete_hz", [None, 100.0])
def test_riccati_residual_and_stability(model, integral, discrete_hz):
    Q, R = bryson_weights(model, integral=integral)
    d = design_lqr(model, Q=Q, R=R, integral=integral, discrete_hz=discrete_hz)
    assert riccati_residual(d) < 1e-9
    assert d.stable
    if discrete_hz is None:
        assert np.all(d.poles.real < 0)
    else:
        assert np.all(np.abs(d.poles) < 1)
    np.testing.assert_allclose(d.S, d.S.T, rtol=1e-9, atol=1e-9 * np.abs(d.S).max())
    assert np.all(np.linalg.eigvalsh(0.5 * (d.S + d.S.T)) > 0)


@pytest.mark.parametrize("integral", [False, True])
def test_gain_equals_python_control(model, integral):
    Q, R = bryson_weights(model, BrysonMaxima(pitch_deg=5, theta_dot_rad_s=3), integral=integral)
    d = design_lqr(model, Q=Q, R=R, integral=integral)
    K_ct, S_ct, E_ct = ct.lqr(d.A, d.B, Q, R)
    np.testing.assert_allclose(d.K, K_ct, rtol=1e-8)
    np.testing.assert_allclose(np.sort_complex(d.poles), np.sort_complex(E_ct), rtol=1e-8)
    dd = design_lqr(model, Q=Q, R=R, integral=integral, discrete_hz=100)
    Kd_ct, _, _ = ct.dlqr(dd.Ad, dd.Bd, Q, R)
    np.testing.assert_allclose(dd.K, Kd_ct, rtol=1e-8)


@pytest.mark.parametrize("seed", range(5))
def test_integral_gain_identity(seed):
    """|K_z| = sqrt(Q_zz / R): the zz entry of the CARE has no A-terms, since the augmented A has a
    zero column for z, so (SB)_z² / R = Q_zz exactly."""
    rng = np.random.default_rng(seed)
    p = BallbotParams(body_mass=rng.uniform(30, 90), com_height=rng.uniform(0.3, 1.2))
    model = planar_model(p)
    q = 10 ** rng.uniform(-2, 3, 5)
    r = 10 ** rng.uniform(-4, 0)
    d = design_lqr(model, Q=np.diag(q), R=np.array([[r]]), integral=True)
    assert abs(d.K_integral[0, 0]) == pytest.approx(math.sqrt(q[-1] / r), rel=1e-9)


def test_discrete_design_converges_to_continuous(model):
    Q, R = bryson_weights(model, integral=True)
    Kc = design_lqr(model, Q=Q, R=R, integral=True).K
    errors = []
    for hz in (50, 200, 1000, 10000):
        # The discrete cost is a sum: Q dt, R dt approximate the continuous integral.
        Kd = design_lqr(model, Q=Q / hz, R=R / hz, integral=True, discrete_hz=hz).K
        errors.append(np.linalg.norm(Kd - Kc) / np.linalg.norm(Kc))
    assert all(b < a for a, b in zip(errors, errors[1:]))
    # First-order convergence in the sample time (the fastest closed-loop pole is ~64 rad/s, so
    # at 10 kHz the relative gap is of order 64/10000/2).
    assert errors[2] / errors[3] > 5
    assert errors[-1] < 5e-3


def test_augmentation_structure():
    A = np.arange(16.0).reshape(4, 4)
    B = np.ones((4, 1))
    C = np.array([[1.0, 0, 0, 0]])
    Aa, Ba = augment_integral(A, B, C)
    np.testing.assert_array_equal(Aa[:4, :4], A)
    np.testing.assert_array_equal(Aa[4], [1, 0, 0, 0, 0])
    np.testing.assert_array_equal(Aa[:, 4], 0)
    np.testing.assert_array_equal(Ba[:, 0], [1, 1, 1, 1, 0])


def test_zoh_matches_matrix_exponential():
    from scipy.linalg import expm
    A = np.array([[0, 1.0], [3.0, -0.5]])
    B = np.array([[0.0], [2.0]])
    Ad, Bd = zoh(A, B, 0.01)
    M = expm(np.block([[A, B], [np.zeros((1, 3))]]) * 0.01)
    np.testing.assert_allclose(Ad, M[:2, :2], rtol=1e-12)
    np.testing.assert_allclose(Bd, M[:2, 2:], rtol=1e-12)


def test_thesis_bryson_matrix():
    """Thesis 5.4: Q = diag(1, 180²/(10π)², 1, 180²/(20π)², 1), R = 1/30²."""
    model = planar_model()
    Q, R = bryson_weights(model, integral=True)
    expected = [1, 180**2 / (10 * math.pi) ** 2, 1, 180**2 / (20 * math.pi) ** 2, 1]
    np.testing.assert_allclose(np.diag(Q), expected, rtol=1e-12)
    assert R[0, 0] == pytest.approx(1 / 900)
    # In relative coordinates the encoder angle takes the ball-angle maximum.
    Qr, _ = bryson_weights(planar_model(coordinates="relative"), integral=False)
    np.testing.assert_allclose(np.diag(Qr), expected[:4], rtol=1e-12)


@pytest.mark.parametrize(
    "Q, R, match",
    [
        (np.eye(3), np.eye(1), "Q: expected shape"),
        (np.eye(4), np.eye(2), "R: expected shape"),
        (-np.eye(4), np.eye(1), "positive semi-definite"),
        (np.eye(4), np.zeros((1, 1)), "positive definite"),
        (np.eye(4) * np.nan, np.eye(1), "finite"),
    ],
)
def test_bad_weights(model, Q, R, match):
    with pytest.raises(ValueError, match=match):
        design_lqr(model, Q=Q, R=R)


def test_bad_bryson():
    with pytest.raises(ValueError, match="bryson.pitch_deg"):
        BrysonMaxima(pitch_deg=0)
    with pytest.raises(ValueError, match="valid names"):
        BrysonMaxima().replace(pitch=3)
    with pytest.raises(ValueError, match="discrete_hz"):
        design_lqr(planar_model(), Q=np.eye(4), R=np.eye(1), discrete_hz=-1)
