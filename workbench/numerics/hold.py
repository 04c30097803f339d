"""Exact zero-order-hold integrals of a linear system, by one matrix exponential."""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

__all__ = ["hold_integrals"]


def hold_integrals(A: np.ndarray, B: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """(e^{At}, ∫_0^t e^{As} ds B) from the exponential of [[A, B], [0, 0]] t (Van Loan)."""
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    full = expm(block * t)
    return full[:n, :n], full[:n, n:]
