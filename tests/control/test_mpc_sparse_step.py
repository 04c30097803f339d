"""The sparse RTI step's two compiled phases (workbench.control.mpc.sparse_step).

Facts: the QP the preparation fills is the linearized multiple-shooting problem (block by block,
from the stage linearization itself); the feedback's multipliers are those of the NumPy
recursion and its verdict is kkt_problem's (the NumPy references in qp_reference); the careful
HPIPM solve is taken exactly when the fast answer fails its check.
"""

import math

import casadi as ca
import numpy as np
import pytest

from workbench import planar_model
from workbench.control.bryson import BrysonMaxima, bryson_weights
from workbench.control.mpc import MpcConfig, build_mpc
from workbench.control.mpc.qp import SLACK_CURVATURE
from workbench.control.mpc.rti_step import STATUS_TEXT, problem_linearization
from tests.control.qp_reference import completed_multipliers, csc, kkt_problem
from workbench.control.mpc.sparse_step import (CAREFUL_ITERATIONS, FAST_ITERATIONS, QP_DATA,
                                               SPARSE_PREPARE_INPUTS, build_sparse_step,
                                               hpipm_solver, sparse_step_constants)

SOFT = BrysonMaxima(theta_rad=10, pitch_deg=30, theta_dot_rad_s=50, pitch_rate_deg_s=60,
                    theta_int_rad_times_s=30)


@pytest.fixture(scope="module")
def setup():
    model = planar_model()
    Q, R = bryson_weights(model, SOFT, integral=True)
    mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti_sparse", horizon_s=0.5))
    problem = mpc.problem
    return model, problem, build_sparse_step(problem, "none")


def _vec(value) -> np.ndarray:
    return np.array(value, dtype=float).ravel()


def _trim_state(problem):
    """The trim in the MPC's state: the plant's, then the integral states at 0."""
    x = problem.design.trim.x
    return np.concatenate([x, np.zeros(problem.n - x.size)])


def _plan(problem, seed: int):
    """A plan near the trim with some motion in it, and a moving reference."""
    rng = np.random.default_rng(seed)
    N, n, nu = problem.N, problem.n, problem.nu
    X = _trim_state(problem)[:, None] + 0.05 * rng.standard_normal((n, N + 1))
    U = problem.design.trim.u[:, None] + 2.0 * rng.standard_normal((nu, N))
    REF = np.vstack([np.linspace(0.0, 0.3, N + 1), np.full(N + 1, 0.6)])
    XR = _trim_state(problem)[:, None] + 0.01 * rng.standard_normal((n, N + 1))
    return X, U, REF, XR


def _prepared(problem, step, X, U, REF, XR):
    values = {"X": X, "U": U, "p": problem.model.p, "REF": REF, "XR": XR, "P": problem.design.S,
              **sparse_step_constants(problem)}
    out = step.prepare(*[values[name] for name in SPARSE_PREPARE_INPUTS])
    return dict(zip(QP_DATA, out))


def test_prepared_qp_is_the_linearized_multiple_shooting_problem(setup):
    model, problem, step = setup
    L, N, n, nu = step.layout, problem.N, problem.n, problem.nu
    X, U, REF, XR = _plan(problem, 0)
    qp = _prepared(problem, step, X, U, REF, XR)
    H, A = np.array(ca.densify(qp["h"])), np.array(ca.densify(qp["a"]))
    g, lba, uba = (_vec(qp[k]) for k in ("g", "lba", "uba"))
    lbx, ubx = _vec(qp["lbx"]), _vec(qp["ubx"])
    lin = problem_linearization(problem)
    Q, R, S = problem.design.Q, problem.design.R, problem.design.S
    lim = problem.torque_limit_Nm
    for k in range(N):
        x_next, A_k, B_k = (np.array(v) for v in lin(X[:, k], U[:, k], model.p, REF[:, k]))
        rows, xs, us = L.dyn_rows[k], L.x_cols[k], L.u_cols[k]
        np.testing.assert_allclose(A[np.ix_(rows, xs)], A_k, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(A[np.ix_(rows, us)], B_k, rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(A[np.ix_(rows, L.x_cols[k + 1])], -np.eye(n))
        defect = x_next.ravel() - X[:, k + 1]
        np.testing.assert_allclose(lba[rows], -defect, rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(lba[rows], uba[rows])
        np.testing.assert_array_equal(H[np.ix_(xs, xs)], 2 * Q)
        np.testing.assert_array_equal(H[np.ix_(us, us)], 2 * R)
        np.testing.assert_allclose(g[xs], 2 * np.diag(Q) * (X[:, k] - XR[:, k]), rtol=1e-14)
        np.testing.assert_allclose(g[us], 2 * R @ (U[:, k] - problem.design.trim.u), rtol=1e-13)
        np.testing.assert_array_equal(lbx[us], -lim - U[:, k])
        np.testing.assert_array_equal(ubx[us], lim - U[:, k])
    np.testing.assert_array_equal(H[np.ix_(L.x_cols[N], L.x_cols[N])], 2 * S)
    assert H[L.slack_cols[0], L.slack_cols[0]] == 2 * SLACK_CURVATURE
    np.testing.assert_allclose(g[L.x_cols[N]], 2 * S @ (X[:, N] - XR[:, N]), rtol=1e-12)
    assert g[L.slack_cols[0]] == problem.config.tilt_penalty
    tilt_lim = problem.tilt_limit_rad
    for j, tilt in enumerate(problem.tilt_indices):  # |ψ̄_k + δψ_k| ≤ tilt_lim + σ, k = 1..N
        np.testing.assert_allclose(uba[L.tilt_rows[:, j, 0]], tilt_lim - X[tilt, 1:], rtol=1e-15)
        np.testing.assert_allclose(lba[L.tilt_rows[:, j, 1]], -tilt_lim - X[tilt, 1:], rtol=1e-15)
        assert np.all(np.isneginf(lba[L.tilt_rows[:, j, 0]]))
        assert np.all(np.isposinf(uba[L.tilt_rows[:, j, 1]]))


def _reference_feedback(problem, step, qp, X, U, xhat, solver):
    """One HPIPM solve on the QP with the x₀ bounds set, its multipliers completed in NumPy and
    its answer checked by kkt_problem: what the feedback does in the graph."""
    L = step.layout
    data = {k: np.array(ca.densify(v)) if k in ("h", "a") else _vec(v) for k, v in qp.items()}
    lbx, ubx = data["lbx"].copy(), data["ubx"].copy()
    lbx[L.x_cols[0]] = ubx[L.x_cols[0]] = xhat - X[:, 0]
    sol = solver(qp["h"], data["g"], qp["a"], data["lba"], data["uba"], lbx, ubx)
    w, lam_a, lam_x = (_vec(sol[i]) for i in (0, 2, 3))
    Hm, Am = csc(np.ravel(qp["h"].nonzeros()), L.h_sparsity), csc(np.ravel(qp["a"].nonzeros()), L.a_sparsity)
    a_nz = np.ravel(qp["a"].nonzeros())
    lam_a, lam_x = completed_multipliers(L, a_nz[L.a_A], Hm, data["g"], Am, w, lam_a, lam_x)
    problem_text = kkt_problem(Hm, data["g"], Am, data["lba"], data["uba"], lbx, ubx, w, lam_a, lam_x)
    return w, lam_a, lam_x, problem_text, lbx, ubx


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_feedback_multipliers_and_verdict_are_the_numpy_ones(setup, seed):
    model, problem, step = setup
    L = step.layout
    X, U, REF, XR = _plan(problem, seed)
    qp = _prepared(problem, step, X, U, REF, XR)
    xhat = X[:, 0] + 0.02 * np.random.default_rng(seed + 10).standard_normal(problem.n)
    fast = hpipm_solver(L, "speed_abs", FAST_ITERATIONS)
    w, lam_a, lam_x, text, lbx, ubx = _reference_feedback(problem, step, qp, X, U, xhat, fast)
    sol = fast(qp["h"], qp["g"], qp["a"], qp["lba"], qp["uba"], lbx, ubx)
    X_new, U_new, status, lam_a_full, lam_x_full = step.post(
        qp["h"], qp["g"], qp["a"], qp["lba"], qp["uba"], lbx, ubx, X, U, sol[0], sol[2], sol[3])
    scale = 1.0 + np.max(np.abs(lam_a))
    np.testing.assert_allclose(_vec(lam_a_full), lam_a, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(_vec(lam_x_full), lam_x, rtol=0, atol=1e-9 * scale)
    assert text == ""  # a regular QP near the trim: the answer is a KKT point
    assert int(status) == 0
    np.testing.assert_array_equal(np.array(X_new), X + w[L.x_cols].T)
    np.testing.assert_array_equal(np.array(U_new), U + w[L.u_cols].T)
    # The whole feedback gives the same plan.
    X_fb, U_fb, status_fb = step.feedback(*[qp[k] for k in QP_DATA], X, U, xhat)
    assert int(status_fb) == 0
    np.testing.assert_array_equal(np.array(X_fb), np.array(X_new))
    np.testing.assert_array_equal(np.array(U_fb), np.array(U_new))


def _status_of(problem, step, qp, X, U, xhat, solver) -> int:
    L = step.layout
    lbx, ubx = _vec(qp["lbx"]).copy(), _vec(qp["ubx"]).copy()
    lbx[L.x_cols[0]] = ubx[L.x_cols[0]] = xhat - X[:, 0]
    sol = solver(qp["h"], qp["g"], qp["a"], qp["lba"], qp["uba"], lbx, ubx)
    return int(step.post(qp["h"], qp["g"], qp["a"], qp["lba"], qp["uba"], lbx, ubx, X, U,
                         sol[0], sol[2], sol[3])[2])


def test_careful_solve_is_taken_exactly_when_the_fast_answer_fails(setup):
    """Starts beyond the soft tilt bound (from the trim plan): the feedback's status is the fast
    solve's when that passes its check, else the careful solve's — and at least one start
    needs the careful solve and passes with it."""
    model, problem, step = setup
    L, N = step.layout, problem.N
    fast = hpipm_solver(L, "speed_abs", FAST_ITERATIONS)
    careful = hpipm_solver(L, "balance", CAREFUL_ITERATIONS)
    X = np.repeat(_trim_state(problem)[:, None], N + 1, axis=1)
    U = np.repeat(problem.design.trim.u[:, None], N, axis=1)
    REF = np.zeros((2, N + 1))
    qp = _prepared(problem, step, X, U, REF, X.copy())
    rescued = 0
    for deg in (5, 18, 21, 23, 25, 27, 29, 31, 35):
        xhat = np.concatenate([model.state(psi=math.radians(deg)), [0.0]])
        first = _status_of(problem, step, qp, X, U, xhat, fast)
        second = _status_of(problem, step, qp, X, U, xhat, careful)
        status = int(step.feedback(*[qp[k] for k in QP_DATA], X, U, xhat)[2])
        assert status == (first if first in (0, 5) else second), deg
        rescued += first in (1, 2, 3, 4) and second == 0
    assert rescued >= 1


def test_a_hard_infeasible_start_fails_with_the_checks_words(setup):
    """A hard tilt bound the start already breaks: no QP answer passes, the step fails with
    kkt_problem's text and the controller falls back to its LQR."""
    model = setup[0]
    Q, R = bryson_weights(model, SOFT, integral=True)
    mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti_sparse", horizon_s=0.5,
                                                      tilt_constraint="hard"))
    u, info = mpc.step(0.0, model.state(psi=math.radians(25)), np.zeros(2))
    assert not info.success and info.fallback == "lqr"
    assert info.status in STATUS_TEXT.values()
    assert np.all(np.isfinite(u))


def test_hpipm_wrapper_takes_a_graph_that_uses_only_the_primal(setup):
    """A graph that reads only x from the wrapper: the solver still gets every output buffer
    (CasADi's HPIPM interface writes lam_a unconditionally; called directly with lam_a unused,
    this process crashed)."""
    model, problem, step = setup
    L = step.layout
    X, U, REF, XR = _plan(problem, 0)
    qp = _prepared(problem, step, X, U, REF, XR)
    lbx, ubx = _vec(qp["lbx"]).copy(), _vec(qp["ubx"]).copy()
    lbx[L.x_cols[0]] = ubx[L.x_cols[0]] = 0.0
    wrapper = hpipm_solver(L, "speed_abs", FAST_ITERATIONS)
    ins = [ca.MX.sym(name, wrapper.sparsity_in(i)) for i, name in enumerate(wrapper.name_in())]
    primal = ca.Function("primal", ins, [wrapper(*ins)[0]])
    data = [qp["h"], qp["g"], qp["a"], qp["lba"], qp["uba"], lbx, ubx]
    w = _vec(primal(*data))
    np.testing.assert_array_equal(w, _vec(wrapper(*data)[0]))
    assert np.all(np.isfinite(w)) and np.max(np.abs(w[L.x_cols[0]])) < 1e-9  # δx₀ fixed at 0
