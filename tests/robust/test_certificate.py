"""Quadratic-stability certificates of the thesis gain: what must and must not be certified."""

import json

import numpy as np
import pytest

from workbench.robust import (
    OUTCOMES,
    LmiSettings,
    ParameterBox,
    certify,
    certify_box,
    interior_systems,
    largest_certified_box,
    linear_polytope,
    spectral_abscissa,
    verify_lyapunov,
)

# tests/study/test_limits.py: the thesis gain, designed at L = 0.6 m, is linearly unstable for
# L > 1.177 m (dense eigenvalue scan).
FIXED_GAIN_COM_LIMIT_M = 1.177


def small_box(model):
    return ParameterBox.about(model, {"com_height": 0.05, "body_mass": 5.0, "slope_deg": 2.0})


def recheck_in_si(poly, K, P, alpha):
    """Independent re-check in SI units: P ≻ 0 and (A−BK)ᵀP + P(A−BK) + 2αP ≺ 0 at vertices."""
    assert np.min(np.linalg.eigvalsh(P)) > 0
    worst = -np.inf
    for A_cl in poly.closed_loops(K):
        L = A_cl.T @ P + P @ A_cl + 2 * alpha * P
        # Normalized by P's size: eigenvalues of a congruent matrix have the same signs.
        Linv = np.linalg.inv(np.linalg.cholesky(P))
        worst = max(worst, np.max(np.linalg.eigvalsh(Linv @ L @ Linv.T)))
    return worst


@pytest.mark.parametrize("alpha", [0.0, 0.5])
def test_small_box_is_certified_and_holds_inside(model, design, scaling, alpha):
    result = certify_box(model, small_box(model), design.K, scaling=scaling, alpha=alpha,
                         coverage_samples=16, seed=1)
    assert result.certified and result.status == "certified", result.message
    assert result.solve.solver == "CLARABEL" and result.solve.check_passed
    assert result.min_vertex_decay_rad_s >= alpha + 0.5 * LmiSettings().decay_margin_rad_s
    poly = linear_polytope(model, small_box(model))
    assert recheck_in_si(poly, design.K, result.P, alpha) < 0
    # Interior points: every closed-loop eigenvalue left of −α, and the same P proves decay α.
    _, A, B = interior_systems(model, poly, 16, seed=1)
    assert np.all(spectral_abscissa(A - B @ design.K) < -alpha)
    assert result.coverage.holds and result.coverage.min_decay_rad_s >= alpha
    json.dumps(result.to_dict(), allow_nan=False)


def test_decay_rate_beyond_the_slowest_pole_is_not_certified(model, design, scaling):
    # The nominal slowest closed-loop pole is at −0.868 rad/s (design.poles_s); no P can prove
    # a faster decay, even on the nominal point alone.
    slowest = -np.max(design.poles_s.real)
    result = certify_box(model, small_box(model), design.K, scaling=scaling, alpha=slowest + 0.01)
    assert not result.certified and result.status == "infeasible"


@pytest.mark.parametrize("bounds", [
    {"com_height": (0.6, 1.6)},          # reaches far above the fixed-gain limit 1.177 m
    {"body_mass": (5.0, 500.0)},         # a huge mass range
])
def test_box_with_an_unstable_vertex_is_not_certified(model, design, scaling, bounds):
    result = certify_box(model, ParameterBox.from_bounds(bounds), design.K, scaling=scaling)
    assert result.max_vertex_abscissa_rad_s > 0  # some vertex closed loop is unstable
    assert not result.certified
    assert result.status == "infeasible" and result.solve.status == "infeasible"
    assert result.P is None


def test_largest_certified_com_box_stays_below_the_fixed_gain_limit(model, design, scaling):
    box = ParameterBox.about(model, {"com_height": 0.59})  # L in [0.01, 1.19] at scale 1
    search = largest_certified_box(model, box, design.K, scaling=scaling, tolerance=0.01,
                                   coverage_samples=8)
    assert search.status == "found"
    lo, hi = search.bracket
    assert hi - lo <= 0.01 and search.scale == lo
    assert search.certificate.certified and search.certificate.scale == lo
    assert search.bounds["com_height"][1] < FIXED_GAIN_COM_LIMIT_M
    assert search.certificate.coverage.holds
    statuses = dict(search.evaluations)
    assert statuses[0.0] == "certified" and statuses[1.0] != "certified"
    assert statuses[hi] != "certified"
    # Measured with this code (docs/robust.md): scale 0.859, L in [0.093, 1.107] m, so the
    # quadratic certificate gives up ≈ 0.07 m below the eigenvalue limit.
    assert search.bounds["com_height"][1] > 1.0
    json.dumps(search.to_dict(), allow_nan=False)


def test_upper_bound_and_nominal_failure_are_reported(model, design, scaling):
    tiny = ParameterBox.about(model, {"body_mass": 1.0})
    search = largest_certified_box(model, tiny, design.K, scaling=scaling, coverage_samples=0)
    assert search.status == "certified_at_upper_bound" and search.scale == 1.0
    tall = model.with_values(model.params.replace(com_height=1.5))  # beyond 1.177 m
    unstable = ParameterBox.about(tall, {"body_mass": 1.0})
    search = largest_certified_box(tall, unstable, design.K, scaling=scaling, coverage_samples=0)
    assert search.status == "nominal_not_certified" and not search.certificate.certified


def test_invalid_box_is_a_model_error_not_an_exception(model, design, scaling):
    box = ParameterBox.about(model, {"body_mass": 60.0})  # body mass reaches -10 kg
    result = certify_box(model, box, design.K, scaling=scaling)
    assert result.status == "model_error" and not result.certified
    assert "body_mass" in result.message
    assert result.status in OUTCOMES


def test_missing_solver_is_reported_not_certified(model, design, scaling):
    settings = LmiSettings(solvers=("NO_SUCH_SOLVER",))
    result = certify_box(model, small_box(model), design.K, scaling=scaling, settings=settings)
    assert not result.certified and result.status == "solver_failed"
    assert result.solve.status == "solver_error" and result.solve.solver == ""
    assert "NO_SUCH_SOLVER: solver_error" in result.solve.attempts[0]


def test_truncated_solve_is_never_certified(model, design, scaling):
    # SCS stopped after 3 iterations returns at best an inaccurate point; the numerical check
    # (not the status) decides, and it must not pass.
    settings = LmiSettings(solvers=("SCS",), scs_max_iters=3)
    result = certify_box(model, small_box(model), design.K, scaling=scaling, settings=settings)
    assert not result.certified
    assert result.status in ("check_failed", "solver_failed")
    assert result.solve.solver in ("SCS", "")
    assert result.solve.attempts[0].startswith("SCS: ")


def test_fallback_to_scs_when_the_first_solver_errors(model, design, scaling):
    settings = LmiSettings(solvers=("NO_SUCH_SOLVER", "SCS"))
    result = certify_box(model, small_box(model), design.K, scaling=scaling, settings=settings)
    assert len(result.solve.attempts) == 2 and "solver_error" in result.solve.attempts[0]
    if result.certified:  # SCS's answer, accepted only because it passed the check
        assert result.solve.solver == "SCS" and result.solve.check_passed


def test_numerical_check_rejects_a_wrong_matrix(model, design, scaling):
    poly = linear_polytope(model, small_box(model))
    As, Bs = scaling.system(poly.A, poly.B)
    A_cl = As - Bs @ scaling.gain_to_scaled(design.K)
    settings = LmiSettings()
    assert not verify_lyapunov(A_cl, np.eye(5), 0.0, settings)[0]        # I is no Lyapunov matrix
    assert not verify_lyapunov(A_cl, -np.eye(5), 0.0, settings)[0]       # not positive definite
    good = certify(poly, design.K, scaling=scaling)
    P_scaled = scaling.T @ good.P @ scaling.T
    assert verify_lyapunov(A_cl, P_scaled, 0.0, settings)[0]
    ill = LmiSettings(max_condition=10.0)
    assert not verify_lyapunov(A_cl, P_scaled, 0.0, ill)[0]             # condition ≈ 400
