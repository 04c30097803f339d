"""What the QP-based back ends share: the slack curvature, zero-copy calls, one BLAS thread."""

from __future__ import annotations

import casadi as ca
import numpy as np

from workbench.numerics.blas import one_blas_thread, warm_up

__all__ = ["BufferedCall", "SLACK_CURVATURE", "one_blas_thread", "warm_up"]

# A small quadratic term on the tilt slack keeps the QP strictly convex; 1 per rad² is negligible
# next to the exact penalty ρ = 1e4 per rad, and (unlike 1e-6) leaves DAQP well conditioned.
SLACK_CURVATURE = 1.0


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
