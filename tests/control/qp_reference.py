"""NumPy references of what the sparse RTI's feedback computes in its compiled graph
(workbench.control.mpc.sparse_step): the KKT check of a QP answer and the multipliers CasADi's
HPIPM interface does not return. Written plainly, the way the step did them in Python before,
so that the tests can hold the graph to them."""

import casadi as ca
import numpy as np
import scipy.sparse as sp


def csc(nonzeros: np.ndarray, sparsity: ca.Sparsity) -> sp.csc_matrix:
    """A scipy matrix from nonzeros in CasADi's (column-compressed) order."""
    return sp.csc_matrix((nonzeros, np.asarray(sparsity.row()), np.asarray(sparsity.colind())),
                         shape=(sparsity.size1(), sparsity.size2()))


def kkt_problem(H, g, A, lba, uba, lbx, ubx, w, lam_a, lam_x, tol: float = 1e-6) -> str:
    """Why (w, λ) is not a KKT point of the QP, or "" if it is (CasADi's sign convention:
    H w + g + Aᵀλ_a + λ_x = 0, λ > 0 on active upper bounds, λ < 0 on active lower bounds).

    Buffered calls carry no solver status, so the answer itself is checked. DAQP is a dual
    active-set method: its iterates stay dual feasible and it stops once the primal is feasible,
    so an iterate that stopped early shows up as primal infeasibility here. Complementarity is
    checked on the variable bounds only: on the pair of soft-tilt rows of one stage DAQP may
    return degenerate multipliers that cancel (+ρ on one, −ρ on the other) at an optimal primal.
    """
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(lam_a)) and np.all(np.isfinite(lam_x))):
        return "non-finite solution"
    Aw = A @ w
    # Rows (soft-tilt bounds in rad, rate bounds in N m) are accepted to 1e-3: DAQP's own
    # stopping test is scaled and leaves up to ~5e-4 there; the torque bounds are exact.
    row_tol = 1e-3
    if (np.any(w < lbx - tol) or np.any(w > ubx + tol) or np.any(Aw < lba - row_tol)
            or np.any(Aw > uba + row_tol)):
        return "infeasible answer"
    scale = 1.0 + np.max(np.abs(g))
    if np.max(np.abs(H @ w + g + A.T @ lam_a + lam_x)) > tol * scale:
        return "not stationary"
    slack = 1e-5 * scale
    if np.any((lam_x > slack) & (w < ubx - 1e-5)) or np.any((lam_x < -slack) & (w > lbx + 1e-5)):
        return "complementarity violated"
    return ""


def completed_multipliers(layout, A_blocks: np.ndarray, H: sp.csc_matrix, g: np.ndarray,
                          A: sp.csc_matrix, w: np.ndarray, lam_a: np.ndarray,
                          lam_x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(lam_a, lam_x)`` with the multipliers HPIPM does not return recovered.

    CasADi's HPIPM interface returns the inequality and bound multipliers but zeros for the
    equality (dynamics) rows, and only approximate ones for the fixed initial state. The
    bound multiplier of a fixed variable is free (any sign), so it is the one value that
    makes stationarity in x_0 hold. Stationarity in x_{k+1} reads r_{k+1} − π_k +
    Ã_{k+1}ᵀ π_{k+1} = 0 (r: gradient plus the known multiplier terms, Ã_k = blockdiag(A_k,
    1) on (δx, σ)), so π follows by one backward recursion. The caller's KKT check then tests
    what this does not use: stationarity in u and σ_0, feasibility, complementarity.

    Parameters
    ----------
    layout : OcpQpLayout
    A_blocks : numpy.ndarray, shape (N, n, n)
    H, A : scipy.sparse.csc_matrix
        Hessian and constraint matrix (:func:`csc`).
    g : numpy.ndarray
        Gradient.
    w, lam_a, lam_x : numpy.ndarray
        Primal solution and multipliers as returned (CasADi sign convention).
    """
    N, n = layout.N, layout.n
    rows = np.concatenate([layout.dyn_rows, layout.dyn_rows[:, -1:] + 1], axis=1)
    cols = np.concatenate([layout.x_cols, layout.slack_cols[:, None]], axis=1)
    lam = lam_a.copy()
    lam[rows] = 0.0
    # A diverged answer (non-finite numbers) is reported by the caller's KKT check; the
    # recursion just carries its NaNs there without a warning.
    with np.errstate(invalid="ignore", over="ignore"):
        base = H @ w + g
        r = base + A.T @ lam + lam_x
        rx = r[cols]  # (N+1, n+1)
        pi = np.zeros((N, n + 1))
        pi[N - 1] = rx[N]
        for k in range(N - 2, -1, -1):
            pi[k, :n] = rx[k + 1, :n] + A_blocks[k + 1].T @ pi[k + 1, :n]
            pi[k, n] = rx[k + 1, n] + pi[k + 1, n]
    lam[rows] = pi
    lam_x = lam_x.copy()
    first = layout.x_cols[0]
    lam_x[first] = -(base[first] + (A.T @ lam)[first])
    return lam, lam_x
