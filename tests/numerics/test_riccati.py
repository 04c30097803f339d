"""solve_care is SciPy's CARE solver without its overhead: the same answers, bit for bit, and the
same errors, on random systems (stabilizable or not, with imaginary-axis eigenvalues, non-finite
entries) and on the LQR designs of a sweep."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
import scipy.linalg as sla

from workbench import planar_model, spatial_model
from workbench.control.bryson import BrysonMaxima, bryson_weights
from workbench.control.lqr import augment_integral, riccati_residual, design_lqr
from workbench.control.analysis import ball_angle_output
from workbench.numerics.riccati import solve_care


def _outcome(solver, *args):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return "ok", solver(*args)
    except (ValueError, np.linalg.LinAlgError) as err:
        return f"{type(err).__name__}: {err}", None


def _random_problem(rng, k):
    n, m = int(rng.integers(1, 14)), int(rng.integers(1, 4))
    A = rng.normal(size=(n, n)) * 10 ** rng.uniform(-2, 2)
    B = rng.normal(size=(n, m)) * 10 ** rng.uniform(-3, 3)
    Q = np.diag(10 ** rng.uniform(-3, 3, n))
    R = np.diag(10 ** rng.uniform(-3, 3, m))
    if k % 7 == 0:
        B[:, 0] = 0  # sometimes not stabilizable
    if k % 11 == 0:
        A = A - A.T  # eigenvalues on the imaginary axis
    if k % 5 == 0:
        Q[0, 0] = 0
    if k % 13 == 0:
        A[0, 0] = np.nan
    if k % 17 == 0:
        R = R + rng.normal(size=R.shape) * 1e-3  # not symmetric (unless m = 1)
    return A, B, Q, R


def test_random_problems_give_scipys_answer_bit_for_bit_and_its_errors():
    rng = np.random.default_rng(7)
    solved = failed = 0
    for k in range(1500):
        problem = _random_problem(rng, k)
        ours, theirs = _outcome(solve_care, *problem), _outcome(sla.solve_continuous_are, *problem)
        assert ours[0] == theirs[0], (k, ours[0], theirs[0])
        if theirs[1] is None:
            failed += 1
        else:
            solved += 1
            assert np.array_equal(ours[1], theirs[1]), k
    # Both kinds occur, so both comparisons were made.
    assert solved > 1000 and failed > 100


@pytest.mark.parametrize("make", [planar_model, spatial_model])
def test_the_lqr_designs_of_a_mass_sweep_are_scipys_bit_for_bit(make):
    base = make()
    maxima = BrysonMaxima(theta_rad=10, pitch_deg=30, theta_dot_rad_s=50, pitch_rate_deg_s=60,
                          theta_int_rad_times_s=30)
    for mass in np.linspace(20, 150, 12):
        model = base.with_values(dataclasses.replace(base.params, body_mass=float(mass)))
        trim = model.trim()
        A, B = model.linearize(trim.x, trim.u)
        A, B = augment_integral(A, B, ball_angle_output(model))
        Q, R = bryson_weights(model, maxima, integral=True)
        assert np.array_equal(solve_care(A, B, Q, R), sla.solve_continuous_are(A, B, Q, R))
    design = design_lqr(model, Q=Q, R=R, integral=True)
    assert riccati_residual(design) < 1e-9


def test_hand_solution_of_a_scalar_equation():
    # ẋ = a x + b u: 2 a X − X² b² / r + q = 0, stabilizing root X = r (a + √(a² + b² q / r)) / b².
    a, b, q, r = 1.5, 2.0, 3.0, 0.5
    X = solve_care(np.array([[a]]), np.array([[b]]), np.array([[q]]), np.array([[r]]))
    assert X[0, 0] == pytest.approx(r * (a + np.sqrt(a * a + b * b * q / r)) / b ** 2, rel=1e-14)


def test_complex_data_is_handed_to_scipy():
    A = np.array([[1.0 + 1.0j]])
    B = np.array([[1.0]])
    X = solve_care(A, B, np.eye(1), np.eye(1))
    assert np.array_equal(X, sla.solve_continuous_are(A, B, np.eye(1), np.eye(1)))


def test_the_lu_and_singular_values_are_scipys_and_numpys_bit_for_bit():
    # solve_care calls dgetrf and dgesdd itself (riccati._lu, riccati._condition): P, L and U
    # as scipy.linalg.lu returns them, signed zeros included, on C- and Fortran-ordered and
    # sliced matrices like the stable subspace's upper block; the condition number as numpy's.
    from workbench.numerics.riccati import _condition, _lu

    rng = np.random.default_rng(11)
    for trial in range(2000):
        n = int(rng.integers(1, 14))
        a = rng.normal(size=(n + 3, n + 2)) * 10.0 ** rng.integers(-6, 6)
        if trial % 5 == 0:
            a[rng.integers(0, n), :] = 0.0  # a zero row: ties in the pivoting
        if trial % 7 == 0:
            a = -np.abs(a)
        a = np.asfortranarray(a) if trial % 2 else a
        block = a[1:n + 1, :n]
        ours = _lu(block)
        for mine, theirs in zip(ours, sla.lu(block, check_finite=False)):
            assert np.array_equal(mine, theirs)
            assert np.array_equal(np.signbit(mine), np.signbit(theirs))
        if np.all(np.diagonal(ours[2])):
            assert _condition(ours[2]) == np.linalg.cond(ours[2])
