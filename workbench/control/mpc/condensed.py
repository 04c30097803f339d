"""``rti``: real-time iteration with the QP condensed onto the inputs, solved by DAQP.

One Gauss–Newton SQP step per sample on the multiple-shooting problem, linearized along the
shifted previous plan, condensed onto the inputs (states eliminated by the linear recursion,
continuity defects kept) and solved as a dense QP by DAQP (a dual active-set solver that ships
with CasADi). ``sqp_iterations`` > 1 iterates to convergence. Fast for short horizons; the
condensed Hessian grows with N² and its conditioning with the unstable model's growth over the
horizon, so long horizons want ``rti_sparse``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.control.mpc.problem import (MpcProblem, Plan, SolveResult, StepData,
                                          drive_rate_linearization, stage_linearization)
from workbench.control.mpc.qp import SLACK_CURVATURE, BufferedCall, kkt_problem, one_blas_thread
from workbench.numerics.jit import function_options
from workbench.numerics.memo import Memo

__all__ = ["CondensedRti"]


@dataclass(frozen=True, eq=False)
class _Pieces:
    condense: ca.Function
    qp: ca.Function
    n_con: int
    drive_rate: ca.Function | None = None  # the drive rates and their Jacobian, per stage


_PIECES = Memo("condensed RTI pieces")


def _condenser(lin: ca.Function, N: int, n: int, nu: int) -> ca.Function:
    """Linearize along (X̄, Ū) and condense: x_k = X̄_k + c_k + Γ_k δu for k = 1..N.

    Inputs (x0, X̄ (n×N+1), Ū (nu×N), p, REF (2×N+1)); outputs c (n×N) and Γ (nN × N·nu),
    stage-major. The recursion c_{k+1} = A_k c_k + d_k, Γ_{k+1} = A_k Γ_k + B_k E_k runs as a
    ``mapaccum`` over one compiled stage, so the generated code stays small for any N.
    ``lin`` is :func:`workbench.control.mpc.problem.stage_linearization`.
    """
    M = N * nu
    G = ca.MX.sym("G", n, M)
    c = ca.MX.sym("c", n)
    xk = ca.MX.sym("xk", n)
    uk = ca.MX.sym("uk", nu)
    xk1 = ca.MX.sym("xk1", n)
    p = ca.MX.sym("p", lin.size1_in(2))
    r = ca.MX.sym("r", lin.size1_in(3))
    sel = ca.MX.sym("sel", nu, M)  # places B_k in the stage's columns
    x_next, A, B = lin(xk, uk, p, r)
    state = ca.vertcat(ca.vec(G), c)
    stage = ca.Function(
        "stage", [state, xk, uk, xk1, p, r, sel],
        [ca.vertcat(ca.vec(A @ G + B @ sel), A @ c + x_next - xk1)],
    )
    acc = stage.mapaccum("recursion", N)
    x0 = ca.MX.sym("x0", n)
    Xb = ca.MX.sym("Xb", n, N + 1)
    Ub = ca.MX.sym("Ub", nu, N)
    pm = ca.MX.sym("p", lin.size1_in(2))
    REF = ca.MX.sym("REF", lin.size1_in(3), N + 1)
    selectors = ca.DM(np.hstack([np.kron(np.eye(N)[k], np.eye(nu)) for k in range(N)]))
    start = ca.vertcat(ca.DM.zeros(n * M, 1), x0 - Xb[:, 0])
    out = acc(start, Xb[:, :N], Ub, Xb[:, 1:], ca.repmat(pm, 1, N), REF[:, :N], selectors)
    Gs = out[: n * M, :]  # column k: vec(Γ_{k+1})
    cs = out[n * M :, :]
    # Stage-major Γ: rows k*n..(k+1)*n-1 hold Γ_{k+1}.
    Gamma = ca.vertcat(*[ca.reshape(Gs[:, k], n, M) for k in range(N)])
    return ca.Function("condense", [x0, Xb, Ub, pm, REF], [cs, Gamma],
                       ["x0", "Xb", "Ub", "p", "REF"], ["c", "Gamma"], function_options("auto"))


def _build(problem: MpcProblem) -> _Pieces:
    model, N, n, nu = problem.model, problem.N, problem.n, problem.nu
    lin = stage_linearization(model, problem.config.dt_s, problem.integral, problem.design.C_int)
    n_con = 2 * N * len(problem.tilt_indices) + (N * nu if problem.rate_limited else 0) \
        + (N * nu if problem.envelope is not None else 0)
    qp = ca.conic("mpc_qp", "daqp", {
        "h": ca.Sparsity.dense(N * nu + 1, N * nu + 1),
        "a": ca.Sparsity.dense(n_con, N * nu + 1),
    }, {"error_on_fail": False})
    rate = (drive_rate_linearization(model, n).map(N) if problem.envelope is not None else None)
    return _Pieces(condense=_condenser(lin, N, n, nu), qp=qp, n_con=n_con, drive_rate=rate)


class CondensedRti:
    """The ``rti`` back end (see module docstring) for one controller's problem."""

    converges = False  # one solve is one SQP step: a cold start iterates it

    def __init__(self, problem: MpcProblem):
        pieces = _PIECES.get(("rti",) + problem.structure + (len(problem.tilt_indices),),
                             lambda: _build(problem), anchors=(problem.model.f_smooth_p,))
        self._problem = problem
        self._n_con = pieces.n_con
        self._condense = BufferedCall(pieces.condense)
        self._drive_rate = pieces.drive_rate
        self._qp = BufferedCall(pieces.qp)
        self._Rbar = np.kron(np.eye(problem.N), problem.design.R)
        self._q_diag = problem.q_diag

    def solve(self, guess: Plan, data: StepData) -> SolveResult:
        """One real-time iteration (see :meth:`_solve`) with one BLAS thread.

        A plan of a falling robot overflows the condensed matrices; the answer is then non-finite
        and the KKT check reports it, so numpy need not warn.
        """
        with one_blas_thread(), np.errstate(over="ignore", invalid="ignore"):
            return self._solve(guess, data)

    def _solve(self, guess: Plan, data: StepData) -> SolveResult:
        """``sqp_iterations`` condensed SQP steps from ``guess``; each QP answer is KKT-checked."""
        pb = self._problem
        cfg = pb.config
        N, n, nu = pb.N, pb.n, pb.nu
        X, U = guess.X, guess.U
        lim = pb.torque_limit_Nm
        tilt_lim = pb.tilt_limit_rad
        M = N * nu
        for _ in range(cfg.sqp_iterations):
            c_flat, G_flat = self._condense(data.xhat, X, U, pb.model.p, data.REF)
            c = c_flat.reshape(n, N, order="F")
            G = G_flat.reshape(n * N, N * nu, order="F")
            H, g = self._cost(c, G, X, U, data)
            # Variables: δu (N·nu, stage-major) and one tilt slack s (exact L∞ penalty).
            Hs = np.zeros((M + 1, M + 1))
            Hs[:M, :M] = 2 * H
            Hs[M, M] = 2 * SLACK_CURVATURE
            gs = np.concatenate([2 * g, [cfg.tilt_penalty]])
            A = np.zeros((self._n_con, M + 1))
            lba_parts, uba_parts = [], []
            for j, tilt in enumerate(pb.tilt_indices):
                psi_rows = G[tilt::n]
                psi_nom = X[tilt, 1:] + c[tilt]
                top = 2 * N * j
                A[top : top + N, :-1] = psi_rows
                A[top : top + N, -1] = -1.0
                A[top + N : top + 2 * N, :-1] = psi_rows
                A[top + N : top + 2 * N, -1] = 1.0
                lba_parts += [np.full(N, -np.inf), -tilt_lim - psi_nom]
                uba_parts += [tilt_lim - psi_nom, np.full(N, np.inf)]
            lba = np.concatenate(lba_parts)
            uba = np.concatenate(uba_parts)
            rows = 2 * N * len(pb.tilt_indices)
            u_flat = U.ravel(order="F")
            if pb.rate_limited:
                A[rows:rows + N * nu, :-1] = np.kron(np.eye(N) - np.eye(N, k=-1), np.eye(nu))
                step = cfg.torque_rate_limit_Nm_s * cfg.dt_s
                prev = np.concatenate([data.u_prev, u_flat[:-nu]])
                du_nom = u_flat - prev
                lba = np.concatenate([lba, -step - du_nom])
                uba = np.concatenate([uba, step - du_nom])
            if pb.envelope is not None:
                A_env, lo, hi = self._envelope_rows(X, U, c, G, data)
                top = A.shape[0] - N * nu
                A[top:, :-1] = A_env
                lba = np.concatenate([lba, lo])
                uba = np.concatenate([uba, hi])
            lbx = np.concatenate([-lim - u_flat, [0.0]])
            ubx = np.concatenate([lim - u_flat, [np.inf if pb.soft else 0.0]])
            w, _, lam_a, lam_x = (r.copy() for r in self._qp(Hs, gs, A, lba, uba, lbx, ubx))
            problem = kkt_problem(Hs, gs, A, lba, uba, lbx, ubx, w, lam_a, lam_x)
            if problem:
                return SolveResult(False, f"qp: {problem}", 0)
            du = w[:-1].reshape(nu, N, order="F")
            U = U + du
            dX = c + (G @ w[:-1]).reshape(n, N, order="F")
            X = np.column_stack([data.xhat, X[:, 1:] + dX])
            if not np.all(np.isfinite(X)):
                return SolveResult(False, "non-finite prediction", 0)
        return SolveResult(True, "ok", cfg.sqp_iterations, Plan(X, U))

    def _envelope_rows(self, X, U, c, G, data: StepData):
        """The motor's voltage rows in δu, the drive rate linearized at each stage's planned
        state: |U + δu + s (ω(X_k) + D_k d_k)| ≤ b with d_0 = x̂ − X_0 and
        d_k = c_{k−1} + Γ_k δu for k ≥ 1."""
        pb = self._problem
        N, n, nu = pb.N, pb.n, pb.nu
        env = pb.envelope
        omega, D = self._drive_rate(X[:, :N], pb.model.p)
        omega = np.array(omega).reshape(nu, N)
        D = np.array(D).reshape(nu, N, n)  # D[:, k] is ∂ω/∂x at stage k (mapped: side by side)
        A = np.zeros((N * nu, N * nu))
        nominal = omega.copy()
        nominal[:, 0] += D[:, 0] @ (data.xhat - X[:, 0])
        for k in range(1, N):
            Gk = G[(k - 1) * n:k * n]
            A[k * nu:(k + 1) * nu] = env.speed_gain[:, None] * (D[:, k] @ Gk)
            nominal[:, k] += D[:, k] @ c[:, k - 1]
        A += np.eye(N * nu)
        level = (U + env.speed_gain[:, None] * nominal).ravel(order="F")
        bound = np.tile(env.bound_Nm, N)
        return A, -bound - level, bound - level

    def _cost(self, c, G, X, U, data: StepData):
        """H, g of Σ_{k=1}^{N-1} ‖e_k‖²_Q + ‖e_N‖²_P + Σ ‖u_k − u_trim‖²_R in δu (halved)."""
        pb = self._problem
        N, n = pb.N, pb.n
        G3 = G.reshape(N, n, -1)
        E = (X[:, 1:] + c - data.XR[:, 1:]).T  # (N, n) prediction errors at δu = 0
        q = self._q_diag
        head = G3[:-1] * q[None, :, None]
        H = head.reshape(-1, G.shape[1]).T @ G3[:-1].reshape(-1, G.shape[1])
        H += G3[-1].T @ data.P @ G3[-1]
        g = np.einsum("kim,ki->m", head, E[:-1]) + G3[-1].T @ (data.P @ E[-1])
        H += self._Rbar
        g += self._Rbar @ (U.ravel(order="F") - np.tile(pb.design.trim.u, N))
        return H, g
