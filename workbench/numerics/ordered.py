"""Sums in the order a C loop adds them, so that compiled code and its Python twin agree bit for bit.

numpy's ``M @ v`` goes to the BLAS, whose kernels are chosen per CPU (on a CPU with AVX-512
OpenBLAS adds a row's products in another order than on one without), and ``sum`` adds
pairwise. The compiled controller step adds them one by one from zero
(``acc = 0; acc += M[i][j] * v[j]``); where Python computes the same quantity for the same step,
it must add in that order too, or the two differ in the last bits on some CPUs.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ordered_matvec"]


def ordered_matvec(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``M @ v`` with each row's products added left to right, starting from 0.0.

    Parameters
    ----------
    M : numpy.ndarray, shape (m, n)
    v : numpy.ndarray, shape (n,)

    Returns
    -------
    numpy.ndarray, shape (m,)
        Row i is ((0 + M[i,0] v[0]) + M[i,1] v[1]) + ..., in IEEE double: the bits of the C loop.
    """
    M = np.asarray(M, float)
    products = np.zeros((M.shape[0], M.shape[1] + 1))
    products[:, 1:] = M * np.asarray(v, float)[None, :]
    return np.cumsum(products, axis=1)[:, -1]  # accumulate: one addition after the other
