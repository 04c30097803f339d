"""The sparse step's Riccati shortcut (workbench.control.mpc.riccati_c).

Facts: its answer is the minimizer of the stage-wise QP with only its equalities (the dynamics,
the initial state, the slack held at 0), found here by a dense KKT solve in NumPy; where no bound
is active that minimizer solves the whole QP, so the answer check accepts it and it equals
HPIPM's interior-point answer; where a bound is active the check rejects it and the feedback's
answer is HPIPM's, as without the shortcut; a Riccati matrix that is not positive definite gives
a NaN answer, which the check rejects.
"""

import math

import casadi as ca
import numpy as np
import pytest

from workbench import planar_model, spatial_model
from workbench.control.bryson import BrysonMaxima, bryson_weights
from workbench.control.mpc import MpcConfig, build_mpc
from workbench.control.mpc.riccati_c import riccati_function
from workbench.control.mpc.sparse_step import (FAST_ITERATIONS, QP_DATA, SPARSE_PREPARE_INPUTS,
                                               build_sparse_step, hpipm_solver,
                                               sparse_step_constants)
from workbench.numerics.jit import have_compiler

pytestmark = pytest.mark.skipif(not have_compiler(),
                                reason="the shortcut is C: it needs a compiler")

SOFT = BrysonMaxima(theta_rad=10, pitch_deg=30, theta_dot_rad_s=50, pitch_rate_deg_s=60,
                    theta_int_rad_times_s=30)


def _setup(model, horizon_s):
    Q, R = bryson_weights(model, SOFT, integral=True)
    mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti_sparse", horizon_s=horizon_s),
                    compile_mode="none")
    problem = mpc.problem
    return problem, build_sparse_step(problem, "jit")


@pytest.fixture(scope="module", params=["planar", "spatial"])
def setup(request):
    if request.param == "planar":
        return _setup(planar_model(), 0.5)
    return _setup(spatial_model(), 0.4)


def _vec(value) -> np.ndarray:
    return np.array(value, dtype=float).ravel()


def _trim_state(problem):
    x = problem.design.trim.x
    return np.concatenate([x, np.zeros(problem.n - x.size)])


def _qp(problem, step, seed, spread=0.02, xhat_spread=0.01):
    """The prepared QP at a plan near the trim, with the initial state's bounds set."""
    rng = np.random.default_rng(seed)
    N, n, nu = problem.N, problem.n, problem.nu
    X = _trim_state(problem)[:, None] + spread * rng.standard_normal((n, N + 1))
    U = problem.design.trim.u[:, None] + 0.3 * rng.standard_normal((nu, N))
    n_ref = step.prepare.size1_in(SPARSE_PREPARE_INPUTS.index("REF"))
    values = {"X": X, "U": U, "p": problem.model.p, "REF": np.zeros((n_ref, N + 1)),
              "XR": np.repeat(_trim_state(problem)[:, None], N + 1, axis=1), "P": problem.design.S,
              **sparse_step_constants(problem)}
    qp = dict(zip(QP_DATA, step.prepare(*[values[name] for name in SPARSE_PREPARE_INPUTS])))
    xhat = X[:, 0] + xhat_spread * rng.standard_normal(n)
    L = step.layout
    for key in ("lbx", "ubx"):
        qp[key] = _vec(qp[key])
        qp[key][L.x_cols[0]] = xhat - X[:, 0]
    return qp, X, U, xhat


def _equality_minimizer(layout, qp):
    """The QP's minimizer under its equalities only, by a dense KKT solve: the dynamics rows, the
    fixed δx₀ and every slack at 0."""
    L = layout
    H, A = np.array(ca.densify(qp["h"])), np.array(ca.densify(qp["a"]))
    g, lba = _vec(qp["g"]), _vec(qp["lba"])
    rows = L.dyn_rows.ravel()  # the slack's rows σ_{k+1} = σ_k follow from fixing every σ_k
    fixed = np.concatenate([L.x_cols[0], L.slack_cols])
    E = np.vstack([A[rows], np.eye(L.n_var)[fixed]])
    e = np.concatenate([lba[rows], qp["lbx"][L.x_cols[0]], np.zeros(L.slack_cols.size)])
    kkt = np.block([[H, E.T], [E, np.zeros((E.shape[0], E.shape[0]))]])
    return np.linalg.solve(kkt, np.concatenate([-g, e]))[:L.n_var]


def _shortcut(step, qp):
    w, lam_a, lam_x = riccati_function(step.layout)(qp["h"], qp["g"], qp["a"], qp["lba"], qp["lbx"])
    return _vec(w), _vec(lam_a), _vec(lam_x)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_answer_is_the_equality_constrained_minimizer(setup, seed):
    problem, step = setup
    L = step.layout
    qp, X, U, xhat = _qp(problem, step, seed)
    w, lam_a, lam_x = _shortcut(step, qp)
    reference = _equality_minimizer(L, qp)
    np.testing.assert_allclose(w, reference, rtol=0, atol=1e-8 * (1 + np.max(np.abs(reference))))
    # the equalities themselves, to rounding
    A = np.array(ca.densify(qp["a"]))
    np.testing.assert_allclose((A @ w)[L.dyn_rows.ravel()], _vec(qp["lba"])[L.dyn_rows.ravel()],
                               rtol=0, atol=1e-12)
    np.testing.assert_array_equal(w[L.x_cols[0]], xhat - X[:, 0])
    np.testing.assert_array_equal(w[L.slack_cols], 0.0)
    # every multiplier 0 (the post completes the dynamics' and δx₀'s) but σ₀'s lower bound's
    assert np.all(lam_a == 0.0)
    assert lam_x[L.slack_cols[0]] == -_vec(qp["g"])[L.slack_cols[0]] < 0
    assert np.count_nonzero(lam_x) == 1


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_with_no_bound_active_it_passes_the_check_and_is_hpipms_answer(setup, seed):
    problem, step = setup
    L = step.layout
    qp, X, U, xhat = _qp(problem, step, seed)
    w, lam_a, lam_x = _shortcut(step, qp)
    data = [qp[k] for k in QP_DATA]
    status = int(step.post(*data, X, U, w, lam_a, lam_x)[2])
    assert status == 0
    sol = hpipm_solver(L, "speed_abs", FAST_ITERATIONS).call(dict(zip(QP_DATA, data)))
    # to HPIPM's accuracy: its speed_abs mode stops on an absolute complementarity gap, which
    # leaves up to ~1e-7 on these torques (exactness is the dense solve's test above)
    np.testing.assert_allclose(w, _vec(sol["x"]), rtol=0, atol=1e-6)
    # and the feedback takes it: its plan is the shortcut's
    X_fb, U_fb, status_fb = step.feedback(*data[:5], *(_vec(v) for v in data[5:]), X, U, xhat)
    assert int(status_fb) == 0
    np.testing.assert_array_equal(np.array(U_fb), U + w[L.u_cols].T)


def test_an_active_bound_fails_the_check_and_the_answer_is_hpipms():
    """Starts beyond the soft tilt bound (planar, from the trim plan): the shortcut's answer
    breaks a bound, the check says so, and the feedback's plan and status are those of the
    feedback without the shortcut (HPIPM, then its careful mode where needed)."""
    problem, step = _setup(planar_model(), 0.5)
    plain = build_sparse_step(problem, "none")
    L, N, model = step.layout, problem.N, problem.model
    X = np.repeat(_trim_state(problem)[:, None], N + 1, axis=1)
    U = np.repeat(problem.design.trim.u[:, None], N, axis=1)
    values = {"X": X, "U": U, "p": model.p, "REF": np.zeros((2, N + 1)), "XR": X.copy(),
              "P": problem.design.S, **sparse_step_constants(problem)}
    data = list(step.prepare(*[values[name] for name in SPARSE_PREPARE_INPUTS]))
    for deg in (18, 25, 31):
        xhat = np.concatenate([model.state(psi=math.radians(deg)), [0.0]])
        lbx = _vec(data[5])
        lbx[L.x_cols[0]] = xhat - X[:, 0]
        w, lam_a, lam_x = (_vec(v) for v in riccati_function(L)(*data[:4], lbx))
        ubx = _vec(data[6])
        ubx[L.x_cols[0]] = xhat - X[:, 0]
        assert int(step.post(*data[:5], lbx, ubx, X, U, w, lam_a, lam_x)[2]) != 0, deg
        X_a, U_a, s_a = step.feedback(*data, X, U, xhat)
        X_b, U_b, s_b = plain.feedback(*data, X, U, xhat)
        assert int(s_a) == int(s_b), deg
        np.testing.assert_allclose(np.array(U_a), np.array(U_b), rtol=0, atol=1e-9)


def test_a_riccati_matrix_that_is_not_positive_definite_gives_nan_and_a_failed_check():
    problem, step = _setup(planar_model(), 0.5)
    L = step.layout
    qp, X, U, xhat = _qp(problem, step, 0)
    h = ca.DM(qp["h"])
    nz = np.array(h.nonzeros())
    nz[L.h_R.ravel()] *= -1e6  # R far from positive: R + BᵀPB is not
    qp["h"] = ca.DM(L.h_sparsity, nz)
    w, lam_a, lam_x = _shortcut(step, qp)
    assert np.all(np.isnan(w))
    assert int(step.post(*[qp[k] for k in QP_DATA], X, U, w, lam_a, lam_x)[2]) != 0


def test_a_nan_among_the_bounds_it_does_not_read_fails_the_check():
    """The shortcut reads no inequality's data: a NaN torque bound or tilt-row bound leaves its
    answer finite, and the check must reject it (a NaN counts as a violation)."""
    problem, step = _setup(planar_model(), 0.5)
    L = step.layout
    for key, at in (("ubx", L.u_cols[3, 0]), ("uba", L.tilt_rows[2, 0, 0])):
        qp, X, U, xhat = _qp(problem, step, 0)
        qp[key] = _vec(qp[key]).copy()
        qp[key][at] = np.nan
        w, lam_a, lam_x = _shortcut(step, qp)
        assert np.all(np.isfinite(w))
        assert int(step.post(*[qp[k] for k in QP_DATA], X, U, w, lam_a, lam_x)[2]) == 2, key
