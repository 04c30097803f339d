"""What the QP-based back ends share: the answer check, zero-copy calls, one BLAS thread."""

from __future__ import annotations

import casadi as ca
import numpy as np

from workbench.numerics.blas import one_blas_thread, warm_up

__all__ = ["BufferedCall", "SLACK_CURVATURE", "kkt_problem", "one_blas_thread", "warm_up"]

# A small quadratic term on the tilt slack keeps the QP strictly convex; 1 per rad² is negligible
# next to the exact penalty ρ = 1e4 per rad, and (unlike 1e-6) leaves DAQP well conditioned.
SLACK_CURVATURE = 1.0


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


class BufferedCall:
    """Zero-copy evaluation of a CasADi Function on preallocated numpy arrays.

    Converting a 250×50 result through ``DM`` costs more than computing it; CasADi's buffer API
    lets the function read and write numpy memory directly. One per controller: controllers in
    one process may run interleaved.
    """

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self.buffer, self._eval = fn.buffer()
        self.args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, a in enumerate(self.args):
            self.buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self.buffer.set_res(i, memoryview(r))

    def __call__(self, *values) -> list[np.ndarray]:
        for target, value in zip(self.args, values):
            target[:] = np.ravel(value, order="F")
        self._eval()
        return self.res

    def eval(self) -> None:
        """Evaluate on the arguments as they are in :attr:`args` (results in :attr:`res`)."""
        self._eval()
