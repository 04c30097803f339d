"""The MPC's quadratic subproblem in optimal-control (stage-wise sparse) form, for HPIPM.

The real-time iteration linearizes the multiple-shooting NLP along the previous plan (X̄, Ū):

    min  Σ_{k<N} ½‖δx_k + x̄_k − x_ref,k‖²_{2Q} + ½‖δu_k + ū_k − u_trim‖²_{2R}
         + ½‖δx_N + x̄_N − x_ref,N‖²_{2P} + ρ σ + σ²
    s.t. δx_0 = x̂ − x̄_0
         δx_{k+1} = A_k δx_k + B_k δu_k + d_k,        d_k = F(x̄_k, ū_k) − x̄_{k+1}
         −lim ≤ ū_k + δu_k ≤ lim
         |ψ̄_k + δψ_k| ≤ tilt_lim + σ,  σ ≥ 0          (k = 1..N, every tilt state)
         |ū_k + δu_k + s ⊙ (ω(x̄_k) + D_k δx_k)| ≤ b     (k < N, with a motor: its voltage rows)

The single exact-penalty slack σ (the same L∞ slack as the condensed back end and IPOPT's NLP)
would couple all stages, so it is carried as one more state with σ_{k+1} = σ_k: the problem
keeps the stage structure x_{k+1} = A x_k + B u_k that Riccati-based solvers need, and the
solve time grows linearly with N. Variables are ordered [x_0, u_0, x_1, u_1, ..., x_N] with
x_k = (δx_k, σ_k), constraint rows stage by stage (dynamics of k+1, then the tilt rows of k,
then the voltage rows of k), which is the layout CasADi's HPIPM interface reads. The voltage rows
are the motor's drive rate ω linearized at the planned state (D_k = ∂ω/∂x): with δx_k a
variable of the stage, they are stage-wise rows, not the condensed back end's rows in δu.

:class:`OcpQpLayout` holds the sparsity and, for every block, where its entries sit among the
matrix nonzeros, so filling the QP at run time is a handful of scatters (in the compiled
preparation of :mod:`workbench.control.mpc.sparse_step`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sp


__all__ = ["OcpQpLayout", "ocp_qp_layout"]


@dataclass(frozen=True)
class OcpQpLayout:
    """Sparsity and nonzero positions of the stage-structured QP (see module docstring).

    Attributes
    ----------
    N, n, nu : int
        Horizon, (augmented) state dimension without the slack, inputs.
    tilt_indices : tuple of int
        Rows of δx holding the tilt angles that carry the soft bound.
    h_sparsity, a_sparsity : casadi.Sparsity
        Patterns of the Hessian and of the constraint matrix.
    nx, nu_stage, ng : list of int
        Per-stage sizes for the HPIPM interface (``N + 1`` entries each).
    h_Q, h_R, h_P : numpy.ndarray of int
        Nonzero positions of the Q blocks (N, n, n), R blocks (N, nu, nu) and terminal P (n, n).
    h_slack : int
        Nonzero position of the slack curvature (stage 0).
    a_A, a_B : numpy.ndarray of int
        Nonzero positions of A_k (N, n, n) and B_k (N, n, nu).
    a_constant : numpy.ndarray
        The constraint matrix nonzeros that never change (−I, slack propagation, tilt rows).
    x_cols, u_cols : numpy.ndarray of int
        Variable indices of δx_k (N+1, n) and δu_k (N, nu); ``slack_cols`` (N+1,) of σ_k.
    dyn_rows : numpy.ndarray of int
        Constraint rows of the state part of each dynamics block (N, n).
    tilt_rows : numpy.ndarray of int
        Constraint rows of the tilt bounds (N, n_tilt, 2): [ψ − σ ≤ ·, ψ + σ ≥ ·] at stages 1..N.
    env_rows : numpy.ndarray of int
        Constraint rows of the voltage bounds (N, nu) at stages 0..N−1 (empty without them).
    a_env : numpy.ndarray of int
        Nonzero positions of their δx coefficients s ⊙ D_k (N, nu, n); their δu entries are 1.
    """

    N: int
    n: int
    nu: int
    tilt_indices: tuple[int, ...]
    h_sparsity: ca.Sparsity
    a_sparsity: ca.Sparsity
    nx: list[int]
    nu_stage: list[int]
    ng: list[int]
    h_Q: np.ndarray
    h_R: np.ndarray
    h_P: np.ndarray
    h_slack: int
    a_A: np.ndarray
    a_B: np.ndarray
    a_constant: np.ndarray
    x_cols: np.ndarray
    u_cols: np.ndarray
    slack_cols: np.ndarray
    dyn_rows: np.ndarray
    tilt_rows: np.ndarray
    env_rows: np.ndarray
    a_env: np.ndarray

    @property
    def n_var(self) -> int:
        """Number of QP variables."""
        return self.h_sparsity.size1()

    @property
    def n_con(self) -> int:
        """Number of constraint rows."""
        return self.a_sparsity.size1()


def _positions(rows: list[int], cols: list[int], shape: tuple[int, int]):
    """CasADi sparsity of the given entries and, per entry, its index among the nonzeros."""
    codes = np.arange(1, len(rows) + 1, dtype=float)
    pattern = sp.csc_matrix((codes, (rows, cols)), shape=shape)
    pattern.sort_indices()
    sparsity = ca.Sparsity(shape[0], shape[1], pattern.indptr.tolist(), pattern.indices.tolist())
    order = np.empty(len(rows), dtype=int)
    order[pattern.data.astype(int) - 1] = np.arange(len(rows))
    return sparsity, order


def ocp_qp_layout(N: int, n: int, nu: int, tilt_indices: list[int],
                  voltage_rows: bool = False) -> OcpQpLayout:
    """Build the layout for horizon N, state size n (without slack), nu inputs, given tilt rows,
    and (``voltage_rows``) one voltage row per input at each stage k < N.

    Raises
    ------
    ValueError
        If the sizes are not positive or a tilt index is outside the state.
    """
    if N < 1 or n < 1 or nu < 1:
        raise ValueError(f"ocp_qp_layout: sizes must be positive, got N={N}, n={n}, nu={nu}")
    if any(not 0 <= t < n for t in tilt_indices):
        raise ValueError(f"ocp_qp_layout: tilt indices {tilt_indices} outside 0..{n - 1}")
    nt = len(tilt_indices)
    ns = n + 1  # stage state: (δx, σ)
    x_cols = np.zeros((N + 1, n), dtype=int)
    u_cols = np.zeros((N, nu), dtype=int)
    slack_cols = np.zeros(N + 1, dtype=int)
    col = 0
    for k in range(N + 1):
        x_cols[k] = np.arange(col, col + n)
        slack_cols[k] = col + n
        col += ns
        if k < N:
            u_cols[k] = np.arange(col, col + nu)
            col += nu
    n_var = col

    # Hessian: Q_k on δx_k (k < N), R_k on δu_k, P on δx_N, slack curvature on σ_0.
    h_rows: list[int] = []
    h_cols: list[int] = []

    def add_block(rows_idx, cols_idx):
        start = len(h_rows)
        r, c = np.meshgrid(rows_idx, cols_idx, indexing="ij")
        h_rows.extend(r.ravel().tolist())
        h_cols.extend(c.ravel().tolist())
        return np.arange(start, len(h_rows)).reshape(len(rows_idx), len(cols_idx))

    hq = np.stack([add_block(x_cols[k], x_cols[k]) for k in range(N)])
    hr = np.stack([add_block(u_cols[k], u_cols[k]) for k in range(N)])
    hp = add_block(x_cols[N], x_cols[N])
    hs = add_block([slack_cols[0]], [slack_cols[0]])[0, 0]
    h_sparsity, h_order = _positions(h_rows, h_cols, (n_var, n_var))

    # Constraint rows: for each k, the dynamics of stage k+1 (n state rows, one slack row), then
    # the tilt rows of stage k (none at k = 0: its state is the measurement).
    a_rows: list[int] = []
    a_cols: list[int] = []
    a_vals: list[float] = []
    dyn_rows = np.zeros((N, n), dtype=int)
    tilt_rows = np.zeros((N, max(nt, 1), 2), dtype=int)[:, :nt]
    blocks_A, blocks_B = [], []
    env_rows = np.zeros((N, nu if voltage_rows else 0), dtype=int)
    blocks_env = []
    row = 0

    def add_entries(rows_idx, cols_idx, value=np.nan):
        start = len(a_rows)
        r, c = np.meshgrid(rows_idx, cols_idx, indexing="ij")
        a_rows.extend(r.ravel().tolist())
        a_cols.extend(c.ravel().tolist())
        a_vals.extend([value] * r.size)
        return np.arange(start, len(a_rows)).reshape(len(rows_idx), len(cols_idx))

    def add_tilt_rows(k, row):
        for j, t in enumerate(tilt_indices):
            for side, sign in enumerate((-1.0, 1.0)):  # ψ − σ ≤ ub ; ψ + σ ≥ lb
                add_entries([row], [x_cols[k][t]], 1.0)
                add_entries([row], [slack_cols[k]], sign)
                tilt_rows[k - 1, j, side] = row
                row += 1
        return row

    for k in range(N):
        rows_k = np.arange(row, row + n)
        dyn_rows[k] = rows_k
        blocks_A.append(add_entries(rows_k, x_cols[k]))
        blocks_B.append(add_entries(rows_k, u_cols[k]))
        for i in range(n):
            add_entries([rows_k[i]], [x_cols[k + 1][i]], -1.0)
        add_entries([row + n], [slack_cols[k]], 1.0)
        add_entries([row + n], [slack_cols[k + 1]], -1.0)
        row += ns
        if k > 0:
            row = add_tilt_rows(k, row)
        if voltage_rows:
            rows_env = np.arange(row, row + nu)
            env_rows[k] = rows_env
            blocks_env.append(add_entries(rows_env, x_cols[k]))
            for i in range(nu):
                add_entries([rows_env[i]], [u_cols[k][i]], 1.0)
            row += nu
    row = add_tilt_rows(N, row)
    n_con = row
    nv = nu if voltage_rows else 0
    a_sparsity, a_order = _positions(a_rows, a_cols, (n_con, n_var))
    a_constant = np.zeros(len(a_rows))
    a_constant[a_order] = np.nan_to_num(np.asarray(a_vals), nan=0.0)
    return OcpQpLayout(
        N=N, n=n, nu=nu, tilt_indices=tuple(tilt_indices),
        h_sparsity=h_sparsity, a_sparsity=a_sparsity,
        nx=[ns] * (N + 1), nu_stage=[nu] * N + [0],
        ng=[nv] + [2 * nt + nv] * (N - 1) + [2 * nt],
        h_Q=h_order[hq], h_R=h_order[hr], h_P=h_order[hp], h_slack=int(h_order[hs]),
        a_A=a_order[np.stack(blocks_A)], a_B=a_order[np.stack(blocks_B)], a_constant=a_constant,
        x_cols=x_cols, u_cols=u_cols, slack_cols=slack_cols, dyn_rows=dyn_rows, tilt_rows=tilt_rows,
        env_rows=env_rows,
        a_env=(a_order[np.stack(blocks_env)] if blocks_env else np.zeros((N, 0, n), dtype=int)),
    )
