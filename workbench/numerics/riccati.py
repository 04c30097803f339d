"""The continuous algebraic Riccati equation, solved as SciPy solves it, without its overhead.

A sweep designs one LQR per case: a Riccati equation of 5 or 13 states, whose LAPACK work takes
tens of microseconds. :func:`scipy.linalg.solve_continuous_are` spends about 0.8 ms on it,
most of it in Python (argument validation, array conversion, work-size queries repeated on
every call, the wrappers of ``qr``, ``ordqz`` and ``lu``). :func:`solve_care` runs the same
algorithm with the same LAPACK calls in the same order and on the same data, so its answer is
bit for bit SciPy's (a test checks this on random systems and on the designs of a sweep); it
only does less around them: the work sizes are queried once per problem size, and the inputs
are checked once.

The algorithm (SciPy's, after Arnold & Laub 1984 and Benner 1998): the extended Hamiltonian
pencil ``[[A, 0, B], [−Q, −Aᵀ, 0], [0, Bᵀ, R]] − λ diag(I, I, 0)``, balanced with powers of two
that keep its symplectic structure, deflated by a QR factorization of its last columns to a
2n × 2n pencil, reduced to generalized Schur form with the stable eigenvalues ordered first
(QZ, ``dgges`` + ``dtgsen``); the solution is ``X = U₁₀ U₀₀⁻¹`` from the stable deflating
subspace, symmetrized.
"""

from __future__ import annotations

import functools
import warnings

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack

__all__ = ["solve_care"]

# LAPACK's optimal work sizes by (routine, sizes): they depend on the sizes alone, and SciPy
# queries them on every call.
_WORK_SIZES: dict[tuple, int] = {}
_SPACING_1000 = float(np.spacing(1000.))


def _work_size(key: tuple, query) -> int:
    size = _WORK_SIZES.get(key)
    if size is None:
        size = _WORK_SIZES[key] = int(query())
    return size


def _norm1(mat: np.ndarray) -> float:
    """numpy.linalg.norm(mat, 1) (the largest column sum of |mat|), without its dispatch."""
    return np.add.reduce(np.abs(mat), axis=0).max()


def _condition(mat: np.ndarray) -> float:
    """numpy.linalg.cond(mat) (2-norm; inf for a singular matrix) of a finite matrix.

    The singular values come from SciPy's ``gesdd`` (:func:`_singular_values`) rather than
    NumPy's: half the call's cost, the same values on the random systems of the tests, and the
    same error when they do not converge. Only a threshold is decided from the ratio.
    """
    singular_values = _singular_values(mat)
    with np.errstate(all="ignore"):
        ratio = singular_values[0] / singular_values[-1]
    return np.inf if np.isnan(ratio) else ratio


def _check(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> None:
    """SciPy's checks of the arguments, with its messages (a design's error text quotes them)."""
    for mat in (a, b, q, r):
        if not np.isfinite(mat).all():
            raise ValueError("array must not contain infs or NaNs")
    for name, mat in (("a", a), ("q", q), ("r", r)):
        if mat.shape[0] != mat.shape[1]:
            raise ValueError(f"Matrix {name} should be square.")
    n, m = b.shape
    if n != a.shape[0]:
        raise ValueError("Matrix a and b should have the same number of rows.")
    if n != q.shape[0]:
        raise ValueError("Matrix a and q should have the same shape.")
    if m != r.shape[0]:
        raise ValueError("Matrix b and r should have the same number of cols.")
    for name, mat in (("q", q), ("r", r)):
        # (An exactly symmetric matrix passes: 0 is never above the threshold.)
        if not np.array_equal(mat, mat.T) and _norm1(mat - mat.T) > np.spacing(_norm1(mat)) * 100:
            raise ValueError(f"Matrix {name} should be symmetric/hermitian.")
    min_sv = _singular_values(r)[-1]
    if min_sv == 0. or min_sv < np.spacing(1.) * _norm1(r):
        raise ValueError("Matrix r is numerically singular.")


@functools.lru_cache(maxsize=1)
def _gesdd():
    """SciPy's float64 ``gesdd`` and its work-size query, as ``scipy.linalg.svd`` finds them."""
    return lapack.get_lapack_funcs(("gesdd", "gesdd_lwork"), (np.zeros((1, 1)),),
                                   ilp64="preferred")


def _singular_values(mat: np.ndarray) -> np.ndarray:
    """``scipy.linalg.svd(mat, compute_uv=False)``: its LAPACK call (``dgesdd``, its work size)."""
    m, n = mat.shape
    gesdd, gesdd_lwork = _gesdd()
    lwork = _work_size(("gesdd", m, n), lambda: lapack._compute_lwork(
        gesdd_lwork, m, n, compute_uv=0, full_matrices=1))
    _, s, _, info = gesdd(mat, compute_uv=0, lwork=lwork, full_matrices=1)
    if info > 0:
        raise np.linalg.LinAlgError("SVD did not converge")
    if info < 0:
        raise ValueError("A has a NaN entry" if info == -4 else
                         f"illegal value in {-info}th argument of internal gesdd")
    return s


def _lu(mat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``scipy.linalg.lu(mat, check_finite=False)`` of a square float matrix: its LAPACK call
    (``dgetrf``, whose factors SciPy returns as they are), and P, L, U built as SciPy builds them
    (a test compares the three bit for bit on random matrices), without its Python layers."""
    n = mat.shape[0]
    factors, pivots, info = lapack.dgetrf(mat)
    if info < 0:
        raise ValueError(f"illegal value in {-info}th argument of internal getrf")
    order = np.arange(n)
    for i, j in enumerate(pivots):  # the row interchanges, applied in LAPACK's order
        order[i], order[j] = order[j], order[i]
    permutation = np.zeros((n, n))
    permutation[order, np.arange(n)] = 1.0
    lower = np.tril(factors, -1)
    np.fill_diagonal(lower, 1.0)
    return permutation, lower, np.triu(factors)


def _solve_triangular(a: np.ndarray, b: np.ndarray, lower: bool = False,
                      unit_diagonal: bool = False) -> np.ndarray:
    """``scipy.linalg.solve_triangular(a, b, lower, unit_diagonal=...)`` of real float arrays:
    its LAPACK call (``dtrtrs``, on a or, for a C-ordered a, on its transpose), its errors."""
    if a.flags.f_contiguous:
        x, info = lapack.dtrtrs(a, b, overwrite_b=0, lower=lower, trans=0, unitdiag=unit_diagonal)
    else:  # SciPy solves the transposed system: trtrs wants Fortran order
        x, info = lapack.dtrtrs(a.T, b, overwrite_b=0, lower=not lower, trans=1,
                                unitdiag=unit_diagonal)
    if info > 0:
        raise np.linalg.LinAlgError(f"singular matrix: resolution failed at diagonal {info - 1}")
    if info < 0:
        raise ValueError(f"illegal value in {-info}-th argument of internal trtrs")
    return x


def solve_care(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The stabilizing solution X of AᵀX + XA − XBR⁻¹BᵀX + Q = 0.

    Equal, bit for bit, to ``scipy.linalg.solve_continuous_are(a, b, q, r)`` (balanced, without
    the ``e`` and ``s`` arguments), and raising what it raises; complex data is handed to it.

    Parameters
    ----------
    a : numpy.ndarray, shape (n, n)
    b : numpy.ndarray, shape (n, m)
    q : numpy.ndarray, shape (n, n)
        Symmetric.
    r : numpy.ndarray, shape (m, m)
        Symmetric, nonsingular.

    Returns
    -------
    numpy.ndarray, shape (n, n)

    Raises
    ------
    ValueError
        Non-finite or inconsistent arguments (SciPy's messages).
    numpy.linalg.LinAlgError
        No stabilizing solution: the pencil has eigenvalues on or near the imaginary axis, or
        the stable subspace has no invertible upper block.
    """
    a, b, q, r = (np.atleast_2d(np.asarray(x)) for x in (a, b, q, r))
    if any(np.iscomplexobj(x) for x in (a, b, q, r)):
        return sla.solve_continuous_are(a, b, q, r)
    a, b, q, r = (x.astype(float, copy=False) for x in (a, b, q, r))
    _check(a, b, q, r)
    n, m = b.shape
    size = 2 * n + m
    H = np.zeros((size, size))
    H[:n, :n] = a
    H[:n, 2 * n:] = b
    H[n:2 * n, :n] = -q
    H[n:2 * n, n:2 * n] = -a.T
    H[2 * n:, n:2 * n] = b.T
    H[2 * n:, 2 * n:] = r
    J = np.zeros((size, size))
    J[np.arange(2 * n), np.arange(2 * n)] = 1.0

    # Balancing (xGEBAL, scaling only) of |H| + |J| without its diagonal, then the scaling
    # diag(D, D⁻¹, ·) that keeps the pencil Hamiltonian (SciPy's Ref. 3, Benner).
    M = np.abs(H) + np.abs(J)
    np.fill_diagonal(M, 0.)
    _, lo, hi, scaling, info = lapack.dgebal(M, scale=1, permute=0)
    if info < 0:
        raise ValueError(f"xGEBAL exited with the internal error \"illegal value in argument "
                         f"number {-info}.\"")
    sca = np.ones(size)
    sca[lo:hi + 1] = scaling[lo:hi + 1]
    balanced = not bool(np.all(np.abs(sca - 1.0) <= 1e-8 + 1e-5))  # np.allclose(sca, 1)
    if balanced:
        sca = np.log2(sca)
        half = np.round((sca[n:2 * n] - sca[:n]) / 2)  # round half to even, as SciPy
        sca = 2 ** np.concatenate([half, -half, sca[2 * n:]])
        scale = sca[:, None] * np.reciprocal(sca)
        H *= scale
        J *= scale

    # Deflation to 2n × 2n: the full Q of a QR factorization of H's last m columns.
    last = H[:, -m:]
    lwork = _work_size(("geqrf", size, m), lambda: lapack.dgeqrf(last, lwork=-1)[-2][0])
    packed, tau, _, info = lapack.dgeqrf(last, lwork=lwork)
    if info < 0:
        raise ValueError(f"illegal value in {-info}th argument of internal geqrf")
    full = np.empty((size, size))
    full[:, :m] = packed
    lwork = _work_size(("orgqr", size, m), lambda: lapack.dorgqr(full, tau, lwork=-1)[-2][0])
    Qf, _, info = lapack.dorgqr(full, tau, lwork=lwork, overwrite_a=1)
    if info < 0:
        raise ValueError(f"illegal value in {-info}th argument of internal gorgqr/gungqr")
    H = Qf[:, m:].T.dot(H[:, :2 * n])
    J = Qf[:2 * n, m:].T.dot(J[:2 * n, :2 * n])

    # QZ, then the stable eigenvalues first (scipy.linalg.ordqz(sort="lhp")).
    lwork = _work_size(("gges", 2 * n),
                       lambda: lapack.dgges(lambda x: None, H, J, lwork=-1)[-2][0].real)
    AA, BB, _, alphar, alphai, beta, Qz, Z, _, info = lapack.dgges(
        lambda x: None, H, J, lwork=lwork, overwrite_a=True, overwrite_b=True, sort_t=0)
    if info > 2 * n:
        raise np.linalg.LinAlgError("Something other than QZ iteration failed")
    if info > 0:  # as SciPy: a warning, and the eigenvalues that converged are used
        warnings.warn("The QZ iteration failed. (a,b) are not in Schur form, but ALPHAR(j), "
                      f"ALPHAI(j), and BETA(j) should be correct for J={info - 1},...,N",
                      sla.LinAlgWarning, stacklevel=2)
    alpha = alphar + alphai * 1.j
    select = np.zeros(2 * n, dtype=bool)
    finite = beta != 0
    select[finite] = np.real(alpha[finite] / beta[finite]) < 0.0
    *_, U, _, _, _, _, info = lapack.dtgsen(select, AA, BB, Qz, Z, ijob=0,
                                            lwork=4 * 2 * n + 16, liwork=1)
    if info == 1:
        raise ValueError("Reordering of (A, B) failed because the transformed matrix pair "
                         "(A, B) would be too far from generalized Schur form; the problem is "
                         "very ill-conditioned. (A, B) may have been partially reordered.")
    if info < 0:
        raise ValueError(f"Illegal value in argument {-info} of tgsen")

    u00 = U[:n, :n]
    u10 = U[n:, :n]
    up, ul, uu = _lu(u00)
    if 1 / _condition(uu) < np.spacing(1.):
        raise np.linalg.LinAlgError("Failed to find a finite solution.")
    x = _solve_triangular(ul.T, _solve_triangular(uu.T, u10.T, lower=True),
                          unit_diagonal=True).T.dot(up.T)
    if balanced:
        x *= sca[:n, None] * sca[:n]
    # A stable subspace that is not Lagrangian: eigenvalues too close to the imaginary axis.
    u_sym = u00.T.dot(u10)
    n_u_sym = _norm1(u_sym)
    u_sym = u_sym - u_sym.T
    bound = 0.1 * n_u_sym
    if not bound > _SPACING_1000 and not np.isnan(bound):  # np.max([...]): NaN wins
        bound = _SPACING_1000
    if _norm1(u_sym) > bound:
        raise np.linalg.LinAlgError("The associated Hamiltonian pencil has eigenvalues too "
                                    "close to the imaginary axis")
    return (x + x.T) / 2
