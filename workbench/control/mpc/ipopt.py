"""``ipopt``: the full multiple-shooting NLP solved to convergence by IPOPT at every sample.

Warm-started from the shifted previous plan and its multipliers, shifted the same way, with a
small initial barrier parameter (near the recovery limit over 2 s: ~4 iterations a step against
~30 without the multipliers); a cold start from the reference trajectory uses IPOPT's own
initial barrier instead (from 24° over 2 s: 46 iterations against 197). The reference back end: use it to check
the fast path and when solve time does not matter.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.control.mpc.problem import MpcProblem, Plan, SolveResult, StepData, stage_function
from workbench.control.mpc.qp import SLACK_CURVATURE
from workbench.numerics.interrupts import held_interrupts
from workbench.numerics.memo import Memo

__all__ = ["IpoptNlp"]


@dataclass(frozen=True, eq=False)
class _Pieces:
    solver: ca.Function
    cold_solver: ca.Function
    lbg: np.ndarray
    ubg: np.ndarray


_PIECES = Memo("IPOPT NLPs")


def _build(problem: MpcProblem) -> _Pieces:
    """The NLP; weights, references and model parameters are NLP parameters, the bounds and the
    penalty are built in."""
    cfg, N, n, nu = problem.config, problem.N, problem.n, problem.nu
    F = stage_function(problem.model, cfg.dt_s, problem.integral, problem.design.C_int)
    X = ca.SX.sym("X", n, N + 1)
    U = ca.SX.sym("U", nu, N)
    s = ca.SX.sym("s")
    x0 = ca.SX.sym("x0", n)
    XR = ca.SX.sym("XR", n, N + 1)
    UR = ca.SX.sym("UR", nu)
    REF = ca.SX.sym("REF", F.size1_in(3), N + 1)
    p = ca.SX.sym("p", F.size1_in(2))
    u_prev = ca.SX.sym("u_prev", nu)
    Q = ca.SX.sym("Q", n, n)
    R = ca.SX.sym("R", nu, nu)
    P = ca.SX.sym("P", n, n)
    # The motor's voltage rows, scaled by their bound (numbers of the case: NLP parameters).
    envelope = problem.envelope is not None
    gain = ca.SX.sym("speed_gain", nu if envelope else 0)
    bound = ca.SX.sym("bound", nu if envelope else 0)
    lim = problem.tilt_limit_rad
    J = cfg.tilt_penalty * s + SLACK_CURVATURE * s**2
    g, lbg, ubg = [X[:, 0] - x0], [0.0] * n, [0.0] * n
    for k in range(N):
        e = X[:, k] - XR[:, k]
        du = U[:, k] - UR
        J += ca.bilin(Q, e, e) + ca.bilin(R, du, du)
        g.append(F(X[:, k], U[:, k], p, REF[:, k]) - X[:, k + 1])
        lbg += [0.0] * n
        ubg += [0.0] * n
        for tilt_index in problem.tilt_indices:
            g.append(ca.vertcat(X[tilt_index, k + 1] - s, X[tilt_index, k + 1] + s))
            lbg += [-ca.inf, -lim]
            ubg += [lim, ca.inf]
        if problem.rate_limited:
            prev = u_prev if k == 0 else U[:, k - 1]
            g.append(U[:, k] - prev)
            step = cfg.torque_rate_limit_Nm_s * cfg.dt_s
            lbg += [-step] * nu
            ubg += [step] * nu
        if envelope:
            omega = problem.model.drive_rate_p(X[:problem.model.nx, k], p)
            g.append((U[:, k] + gain * omega) / bound)
            lbg += [-1.0] * nu
            ubg += [1.0] * nu
    eN = X[:, N] - XR[:, N]
    J += ca.bilin(P, eN, eN)
    w = ca.vertcat(ca.vec(X), ca.vec(U), s)
    params = ca.vertcat(x0, ca.vec(XR), UR, ca.vec(REF), p, u_prev, ca.vec(Q), ca.vec(R), ca.vec(P),
                        gain, bound)
    nlp = {"x": w, "f": J, "g": ca.vertcat(*g), "p": params}
    common = {"ipopt.print_level": 0, "print_time": 0, "ipopt.tol": 1e-9, "ipopt.max_iter": 200,
              "ipopt.sb": "yes", "error_on_fail": False}
    warm = ca.nlpsol("mpc_ipopt", "ipopt", nlp, {
        **common, "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-4})
    cold = ca.nlpsol("mpc_ipopt_cold", "ipopt", nlp, common)
    return _Pieces(warm, cold, np.array(lbg), np.array(ubg))


class IpoptNlp:
    """The ``ipopt`` back end (see module docstring) for one controller's problem."""

    converges = True  # IPOPT solves the NLP to convergence in one call

    def __init__(self, problem: MpcProblem):
        cfg = problem.config
        key = ("ipopt",) + problem.structure + (problem.tilt_indices, cfg.tilt_limit_deg,
                                                cfg.tilt_penalty, cfg.torque_rate_limit_Nm_s)
        self._pieces = _PIECES.get(key, lambda: _build(problem), anchors=(problem.model.f_smooth_p,))
        self._problem = problem
        n = problem.n
        # Multiplier layout: g = [x0 (n), stage 0, ..., stage N-1], each stage the continuity
        # (n), the tilt rows, the rate rows and the voltage rows; w = [X (n each), U (nu each), s].
        self._stage_g = (len(self._pieces.lbg) - n) // problem.N
        self._multipliers: tuple[np.ndarray, np.ndarray] | None = None

    def _shifted_multipliers(self) -> dict:
        """The last solve's multipliers moved one stage on, as the plan was (empty if none)."""
        if self._multipliers is None:
            return {}
        pb = self._problem
        N, n, nu, m = pb.N, pb.n, pb.nu, self._stage_g
        lam_x, lam_g = self._multipliers
        stages = lam_g[n:].reshape(N, m)
        # The first continuity row's multiplier is the costate of stage 1, which the initial-state
        # row now constrains (opposite sign: x_1 enters the defect with −1, x_0's row with +1).
        lam_g = np.concatenate([-stages[0, :n], stages[1:].ravel(), stages[-1]])
        X = lam_x[: n * (N + 1)].reshape(N + 1, n)
        U = lam_x[n * (N + 1) : -1].reshape(N, nu)
        lam_x = np.concatenate([X[1:].ravel(), X[-1], U[1:].ravel(), U[-1], lam_x[-1:]])
        return {"lam_x0": lam_x, "lam_g0": lam_g}

    def solve(self, guess: Plan, data: StepData) -> SolveResult:
        """Solve the NLP from ``guess``; success is IPOPT's own status."""
        pb, pc = self._problem, self._pieces
        N, n, nu = pb.N, pb.n, pb.nu
        lim = pb.torque_limit_Nm
        w0 = np.concatenate([guess.X.ravel(order="F"), guess.U.ravel(order="F"), [0.0]])
        lbx = np.concatenate([np.full(n * (N + 1), -np.inf), np.full(nu * N, -lim), [0.0]])
        ubx = np.concatenate([np.full(n * (N + 1), np.inf), np.full(nu * N, lim),
                              [np.inf if pb.soft else 0.0]])
        d = pb.design
        params = np.concatenate([data.xhat, data.XR.ravel(order="F"), d.trim.u,
                                 data.REF.ravel(order="F"), pb.model.p, data.u_prev,
                                 d.Q.ravel(order="F"), d.R.ravel(order="F"),
                                 data.P.ravel(order="F")]
                                + ([] if pb.envelope is None else
                                   [pb.envelope.speed_gain, pb.envelope.bound_Nm]))
        if data.cold:
            solver, warm = pc.cold_solver, {}
        else:
            solver, warm = pc.solver, self._shifted_multipliers()
        with held_interrupts():  # IPOPT would end on a Ctrl-C as a failed solve
            sol = solver(x0=w0, p=params, lbx=lbx, ubx=ubx, lbg=pc.lbg, ubg=pc.ubg, **warm)
        stats = solver.stats()
        w = np.array(sol["x"]).ravel()
        X = w[: n * (N + 1)].reshape(n, N + 1, order="F")
        U = w[n * (N + 1) : n * (N + 1) + nu * N].reshape(nu, N, order="F")
        ok = bool(stats.get("success", False))
        self._multipliers = ((np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel())
                             if ok else None)
        return SolveResult(ok, str(stats.get("return_status")), int(stats.get("iter_count", 0)),
                           Plan(X, U) if ok else None)
