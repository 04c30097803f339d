"""``rti_sparse``: the real-time iteration with the QP in stage-wise form, solved by HPIPM.

The same SQP step as :mod:`workbench.control.mpc.condensed`, but the QP keeps its stage structure
(states and inputs as variables, :mod:`workbench.control.mpc.ocp_qp`) and is solved by HPIPM's
Riccati-based interior point method (ships with CasADi): solve time grows linearly with N where
the condensed QP grows about cubically, and the unstable model's growth over a long horizon never
enters one dense matrix. Slower than ``rti`` at short horizons; no torque-rate limit. With a motor drive the voltage rows
are stage-wise rows in (δx_k, δu_k), the drive rate linearized at each stage's planned state.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.control.mpc.ocp_qp import OcpQpLayout, ocp_qp_layout
from workbench.control.mpc.problem import (MpcProblem, Plan, SolveResult, StepData,
                                           drive_rate_linearization, stage_linearization)
from workbench.control.mpc.qp import SLACK_CURVATURE, BufferedCall, kkt_problem, one_blas_thread
from workbench.numerics.jit import compile_function
from workbench.numerics.memo import Memo

__all__ = ["SparseRti"]


@dataclass(frozen=True, eq=False)
class _Pieces:
    linearize: ca.Function
    qp: ca.Function
    qp_careful: ca.Function
    layout: OcpQpLayout
    drive_rate: ca.Function | None


_PIECES = Memo("sparse RTI pieces")


def _linearizer(lin: ca.Function, N: int) -> ca.Function:
    """(X̄ (n×N+1), Ū (nu×N), p, REF) -> (A_0..A_{N-1} side by side, B_k likewise, defects d).

    d_k = F(x̄_k, ū_k) − x̄_{k+1}: the stage data of the sparse QP, one mapped compiled call.
    """
    n, nu = lin.size1_in(0), lin.size1_in(1)
    X = ca.MX.sym("X", n, N + 1)
    U = ca.MX.sym("U", nu, N)
    p = ca.MX.sym("p", lin.size1_in(2))
    REF = ca.MX.sym("REF", lin.size1_in(3), N + 1)
    x_next, A, B = lin.map(N)(X[:, :N], U, ca.repmat(p, 1, N), REF[:, :N])
    return compile_function(ca.Function("linearize", [X, U, p, REF], [A, B, x_next - X[:, 1:]],
                                        ["X", "U", "p", "REF"], ["A", "B", "d"]), "auto")


def _hpipm(layout: OcpQpLayout, mode: str, iter_max: int) -> ca.Function:
    hpipm = ca.conic(f"mpc_ocp_qp_{mode}", "hpipm", {
        "h": layout.h_sparsity, "a": layout.a_sparsity,
    }, {"N": layout.N, "nx": layout.nx, "nu": layout.nu_stage, "ng": layout.ng,
        "hpipm": {"mode": mode, "iter_max": iter_max, "warm_start": 0},
        "error_on_fail": False})
    # Only the seven data inputs: given (zero) x0 / lam_x0 / lam_a0 buffers, the HPIPM interface
    # starts from them and returns wrong answers on most problems after the first; called
    # through a wrapper they are left unset, as in a plain call.
    names = hpipm.name_in()[:7]
    ins = [ca.MX.sym(name, hpipm.sparsity_in(i)) for i, name in enumerate(names)]
    outs = hpipm.call(dict(zip(names, ins)))
    return ca.Function(f"mpc_ocp_qp_data_{mode}", ins, [outs[k] for k in hpipm.name_out()],
                       names, hpipm.name_out())


def _build(problem: MpcProblem) -> _Pieces:
    N, n, nu = problem.N, problem.n, problem.nu
    lin = stage_linearization(problem.model, problem.config.dt_s, problem.integral,
                              problem.design.C_int)
    layout = ocp_qp_layout(N, n, nu, list(problem.tilt_indices), problem.envelope is not None)
    rate = (drive_rate_linearization(problem.model, n).map(N) if problem.envelope is not None
            else None)
    # speed_abs stops on the absolute complementarity gap without computing residuals each
    # iteration: fast, and every answer is KKT-checked anyway. Where that check fails (a QP whose
    # soft tilt bound is violated from the first stage, e.g. a start beyond the bound), the QP is
    # solved again in HPIPM's balance mode, which checks its residuals.
    return _Pieces(linearize=_linearizer(lin, N), qp=_hpipm(layout, "speed_abs", 50),
                   qp_careful=_hpipm(layout, "balance", 200), layout=layout, drive_rate=rate)


class SparseRti:
    """The ``rti_sparse`` back end (see module docstring) for one controller's problem."""

    converges = False  # one solve is one SQP step: a cold start iterates it

    def __init__(self, problem: MpcProblem):
        pieces = _PIECES.get(("rti_sparse",) + problem.structure
                             + (problem.tilt_indices, problem.envelope is not None),
                             lambda: _build(problem), anchors=(problem.model.f_smooth_p,))
        self._problem = problem
        self._layout = pieces.layout
        self._linearize = BufferedCall(pieces.linearize)
        self._qp = BufferedCall(pieces.qp)
        self._qp_careful = BufferedCall(pieces.qp_careful)
        self._drive_rate = pieces.drive_rate
        layout, design = pieces.layout, problem.design
        self._q_diag = problem.q_diag
        self._h = np.zeros(layout.h_sparsity.nnz())
        self._h[layout.h_R] = 2 * design.R
        self._h[layout.h_slack] = 2 * SLACK_CURVATURE
        self._h[layout.h_Q] = 2 * design.Q
        self._lbx = np.full(layout.n_var, -np.inf)
        self._ubx = np.full(layout.n_var, np.inf)
        self._lba = np.zeros(layout.n_con)
        self._uba = np.zeros(layout.n_con)
        self._g = np.zeros(layout.n_var)

    def solve(self, guess: Plan, data: StepData) -> SolveResult:
        """One real-time iteration (see :meth:`_solve`) with one BLAS thread."""
        with one_blas_thread():
            return self._solve(guess, data)

    def _solve(self, guess: Plan, data: StepData) -> SolveResult:
        """``sqp_iterations`` sparse SQP steps from ``guess``; each QP answer is KKT-checked with
        the multipliers HPIPM does not return recovered (:meth:`OcpQpLayout.completed_multipliers`)."""
        pb, L = self._problem, self._layout
        cfg, design = pb.config, pb.design
        N, n, nu = pb.N, pb.n, pb.nu
        X, U = guess.X, guess.U
        lim = pb.torque_limit_Nm
        tilt_lim = pb.tilt_limit_rad
        h = self._h
        h[L.h_P] = 2 * data.P  # the terminal cost turns with the heading
        a = L.a_constant.copy()
        g, lbx, ubx, lba, uba = self._g, self._lbx, self._ubx, self._lba, self._uba
        g[L.slack_cols[0]] = cfg.tilt_penalty
        lbx[L.slack_cols[0]] = 0.0
        ubx[L.slack_cols[0]] = np.inf if pb.soft else 0.0
        for _ in range(cfg.sqp_iterations):
            A_flat, B_flat, d_flat = self._linearize(X, U, pb.model.p, data.REF)
            a[L.a_A] = A_flat.reshape(n, n, N, order="F").transpose(2, 0, 1)
            a[L.a_B] = B_flat.reshape(n, nu, N, order="F").transpose(2, 0, 1)
            E = X - data.XR
            g[L.x_cols[:N]] = (2 * self._q_diag[:, None] * E[:, :N]).T
            g[L.x_cols[N]] = 2 * data.P @ E[:, N]
            g[L.u_cols] = (2 * design.R @ (U - design.trim.u[:, None])).T
            lbx[L.x_cols[0]] = ubx[L.x_cols[0]] = data.xhat - X[:, 0]
            lbx[L.u_cols] = (-lim - U).T
            ubx[L.u_cols] = (lim - U).T
            d = -d_flat.reshape(n, N, order="F").T
            lba[L.dyn_rows] = d
            uba[L.dyn_rows] = d
            for j, tilt in enumerate(pb.tilt_indices):
                psi = X[tilt, 1:]
                lba[L.tilt_rows[:, j, 0]] = -np.inf
                uba[L.tilt_rows[:, j, 0]] = tilt_lim - psi
                lba[L.tilt_rows[:, j, 1]] = -tilt_lim - psi
                uba[L.tilt_rows[:, j, 1]] = np.inf
            if pb.envelope is not None:
                self._voltage_rows(a, lba, uba, X, U)
            Hm, Am = L.csc(h, L.h_sparsity), L.csc(a, L.a_sparsity)
            for qp in (self._qp, self._qp_careful):
                w, _, lam_a, lam_x = (r.copy() for r in qp(h, g, a, lba, uba, lbx, ubx))
                lam_a, lam_x = L.completed_multipliers(a[L.a_A], Hm, g, Am, w, lam_a, lam_x)
                problem = kkt_problem(Hm, g, Am, lba, uba, lbx, ubx, w, lam_a, lam_x)
                if not problem:
                    break
            if problem:
                return SolveResult(False, f"qp: {problem}", 0)
            U = U + w[L.u_cols].T
            X = X + w[L.x_cols].T
            if not np.all(np.isfinite(X)):
                return SolveResult(False, "non-finite prediction", 0)
        return SolveResult(True, "ok", cfg.sqp_iterations, Plan(X, U))

    def _voltage_rows(self, a, lba, uba, X, U):
        """Fill the motor's voltage rows: s ⊙ D_k δx_k + δu_k within ±b − (ū_k + s ⊙ ω(x̄_k))."""
        pb, L = self._problem, self._layout
        N, n, nu = pb.N, pb.n, pb.nu
        env = pb.envelope
        omega, D = self._drive_rate(X[:, :N], pb.model.p)
        omega = np.array(omega).reshape(nu, N)
        D = np.array(D).reshape(nu, N, n)  # mapped: the stages' (nu × n) blocks side by side
        a[L.a_env] = env.speed_gain[None, :, None] * D.transpose(1, 0, 2)
        level = (U + env.speed_gain[:, None] * omega).T  # (N, nu)
        lba[L.env_rows] = -env.bound_Nm[None, :] - level
        uba[L.env_rows] = env.bound_Nm[None, :] - level
