"""The sparse real-time iteration as two CasADi functions: preparation and feedback.

The same split as the condensed step (:mod:`workbench.control.mpc.rti_step`), for the
stage-wise QP of :mod:`workbench.control.mpc.ocp_qp`. **Preparation** linearizes the
multiple-shooting problem along the plan and fills the whole QP (Hessian, gradient, constraint
matrix, the bounds) but for the initial-state bounds δx₀ = x̂ − X̄₀, which is all the measured
state changes. **Feedback** sets them and first solves the QP without its inequalities by one
Riccati recursion (:mod:`workbench.control.mpc.riccati_c`; with a compiler): when no bound is
active that answer is the QP's, and its check accepts it. Otherwise it solves the QP with HPIPM,
recovers the multipliers HPIPM does not return (one backward recursion, below), checks the
answer's KKT conditions (:func:`~workbench.control.mpc.rti_step.kkt_status`), solves again in
HPIPM's careful mode when the check fails, and updates the plan. Each phase is one call; the
arithmetic of both (everything but the HPIPM solves) is compiled C. The compiled whole step
(:mod:`workbench.control.mpc.sparse_c`) runs the preparation as its two parts, the stage
linearization (on threads) and the fill.

The feedback's status code is 0 (ok) or one of :data:`~workbench.control.mpc.rti_step.STATUS_TEXT`.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.control.mpc.ocp_qp import OcpQpLayout, ocp_qp_layout
from workbench.control.mpc.problem import MpcProblem, drive_rate_linearization
from workbench.control.mpc.qp import SLACK_CURVATURE
from workbench.control.mpc.riccati_c import riccati_function
from workbench.control.mpc.rti_step import (KKT_TOLERANCES, KktTolerances, kkt_status,
                                            prepare_symbols, problem_linearization)
from workbench.numerics.jit import compile_function, will_compile

__all__ = ["SparseStep", "SPARSE_PREPARE_INPUTS", "QP_DATA", "LINEARIZATION", "FAST_ITERATIONS",
           "CAREFUL_ITERATIONS", "build_sparse_step", "sparse_step_constants", "hpipm_solver"]

SPARSE_PREPARE_INPUTS = ("X", "U", "p", "REF", "XR", "P", "q", "R", "u_trim", "limits",
                         "speed_gain", "bound")
# Interior-point iterations at most per HPIPM solve: the fast solve, and the careful re-solve
# after a failed check. HPIPM's balance mode rarely meets its own tolerances on these QPs and ran
# to any cap (200 iterations: 20 ms at planar N = 25, 80 ms at N = 100), while its iterate passed
# the KKT check after 20 (N = 25) to 50 (N = 100) on every start tried, 5-35° from the trim plan,
# the rescued ones included (where the fast answer fails its check): 3 ms and 13 ms at 50.
FAST_ITERATIONS = 50
CAREFUL_ITERATIONS = 50

# The QP data the preparation hands the feedback (CasADi's conic names), in this order.
QP_DATA = ("h", "g", "a", "lba", "uba", "lbx", "ubx")
# The stages' linearizations the fill takes (x_next n×N, A n×nN, B n×nu N: stage k's blocks side
# by side, each of the stage linearization's sparsity), before the preparation's inputs.
LINEARIZATION = ("x_next", "A", "B")


@dataclass(frozen=True, eq=False)
class SparseStep:
    """The two phases of one sparse RTI step.

    Attributes
    ----------
    prepare : casadi.Function
        Inputs :data:`SPARSE_PREPARE_INPUTS` (plan X (n×N+1), U (nu×N) [N m], parameters p,
        reference samples REF, state reference XR, terminal weight P, diag(Q) q, R, trim input
        u_trim [N m], ``limits`` = (torque limit [N m], tilt limit [rad], tilt penalty, slack
        upper bound), the motor's ``speed_gain`` and ``bound`` [N m]); outputs the QP
        :data:`QP_DATA` with the initial-state bounds left at 0.
    feedback : casadi.Function or None
        Inputs: the preparation's outputs, then the plan ``X``, ``U`` and the measured state
        ``xhat``; outputs ``X_new``, ``U_new`` and ``status`` (0 = ok). Evaluated as built: it
        calls HPIPM (twice when the first answer fails its check) around compiled arithmetic.
        None when built without it (the compiled whole step calls HPIPM itself).
    post : casadi.Function
        The feedback's arithmetic after a QP solve: (QP data with the initial-state bounds, X,
        U, w, lam_a, lam_x) -> (X_new, U_new, status, lam_a, lam_x), the last two with the
        recovered multipliers.
    layout : OcpQpLayout
    stage, fill : casadi.Function
        The preparation in two parts, for the compiled step (which runs the stages on threads):
        ``stage`` (x, u, p, r) -> (x_next, A, B) linearizes one stage, ``fill`` takes all the
        stages' (:data:`LINEARIZATION`, stage k's blocks side by side) and the preparation's
        inputs to the QP data. ``prepare`` is ``fill`` after the stages mapped over the
        horizon, so both routes compute the same bits. Not compiled.
    """

    prepare: ca.Function
    feedback: ca.Function | None
    post: ca.Function
    layout: OcpQpLayout
    stage: ca.Function
    fill: ca.Function


def _scatter(base: np.ndarray, *assignments) -> ca.MX:
    """A vector that is ``base`` but for (positions, values) pairs, values given in the
    positions' flattened order."""
    out = ca.MX(ca.DM(base))
    for positions, values in assignments:
        out[np.asarray(positions).ravel().tolist()] = values
    return out


def _prepare(problem: MpcProblem,
             layout: OcpQpLayout) -> tuple[ca.Function, ca.Function, ca.Function]:
    """(prepare, stage, fill): the preparation, and its two parts for the compiled step (the
    stage linearization, and the QP filled from all the stages' linearizations)."""
    N, n, nu = problem.N, problem.n, problem.nu
    lin = problem_linearization(problem)
    sym = prepare_symbols(problem, lin.size1_in(3), SPARSE_PREPARE_INPUTS, n_limits=4)
    X, U, p, REF = sym["X"], sym["U"], sym["p"], sym["REF"]
    # Each stage's blocks as the stage linearization's sparsity has them (its structural zeros
    # not stored), the stages side by side: stage k's nonzeros follow stage k − 1's.
    lins = [ca.MX.sym(name, ca.repmat(lin.sparsity_out(i), 1, N))
            for i, name in enumerate(LINEARIZATION)]
    fill = ca.Function("bb_sparse_fill", lins + list(sym.values()),
                       _fill(problem, layout, *lins, sym),
                       list(LINEARIZATION) + list(SPARSE_PREPARE_INPUTS), list(QP_DATA))
    mapped = lin.map(N)(X[:, :N], U, ca.repmat(p, 1, N), REF[:, :N])
    prepare = ca.Function("bb_sparse_prepare", list(sym.values()), fill(*mapped, *sym.values()),
                          list(SPARSE_PREPARE_INPUTS), list(QP_DATA))
    x, u, ps, r = (ca.MX.sym(name, lin.sparsity_in(i)) for i, name in enumerate(lin.name_in()))
    stage = ca.Function("bb_sparse_stage", [x, u, ps, r], lin(x, u, ps, r),
                        lin.name_in(), lin.name_out())
    return prepare, stage, fill


def _fill(problem: MpcProblem, layout: OcpQpLayout, x_next: ca.MX, A_all: ca.MX, B_all: ca.MX,
          sym: dict[str, ca.MX]) -> list[ca.MX]:
    """The QP data :data:`QP_DATA` from the stages' linearizations and the preparation's
    inputs."""
    model, N, n, nu = problem.model, problem.N, problem.n, problem.nu
    L = layout
    X, U, p, REF, XR, P, q, R, u_trim, limits, speed_gain, bound = sym.values()
    lim, tilt_lim, penalty, slack_ub = (limits[i] for i in range(4))
    # Hessian: the weights' blocks (entries in each block's row-major order, as the layout's
    # position arrays are flattened).
    h_base = np.zeros(L.h_sparsity.nnz())
    h_base[L.h_slack] = 2 * SLACK_CURVATURE
    h = _scatter(h_base,
                 (L.h_R, ca.repmat(ca.vec((2 * R).T), N, 1)),
                 (L.h_Q, ca.repmat(ca.vec(ca.densify(2 * ca.diag(q)).T), N, 1)),
                 (L.h_P, ca.vec((2 * P).T)))
    # Constraint matrix: A_k and B_k as the mapped call lays them side by side (column-major),
    # so their positions are the layout's read in that order.
    a_parts = [(L.a_A.transpose(0, 2, 1), ca.vec(A_all)), (L.a_B.transpose(0, 2, 1), ca.vec(B_all))]
    E = X - XR
    g_base = np.zeros(L.n_var)
    g = _scatter(g_base,
                 (L.x_cols[:N], ca.vec(ca.repmat(2 * q, 1, N) * E[:, :N])),
                 (L.x_cols[N], ca.mtimes(2 * P, E[:, N])),
                 (L.u_cols, ca.vec(ca.mtimes(2 * R, U - ca.repmat(u_trim, 1, N)))),
                 ([L.slack_cols[0]], penalty))
    lbx_base = np.full(L.n_var, -np.inf)
    ubx_base = np.full(L.n_var, np.inf)
    lbx_base[L.x_cols[0]] = ubx_base[L.x_cols[0]] = 0.0  # set by the feedback
    lbx = _scatter(lbx_base, (L.u_cols, ca.vec(-lim - U)), ([L.slack_cols[0]], 0.0))
    ubx = _scatter(ubx_base, (L.u_cols, ca.vec(lim - U)), ([L.slack_cols[0]], slack_ub))
    d = ca.vec(-(x_next - X[:, 1:]))
    lba_base, uba_base = np.zeros(L.n_con), np.zeros(L.n_con)
    lba_rows, uba_rows = [(L.dyn_rows, d)], [(L.dyn_rows, d)]
    for j, tilt in enumerate(problem.tilt_indices):
        psi = X[tilt, 1:].T
        lba_base[L.tilt_rows[:, j, 0]] = -np.inf
        uba_base[L.tilt_rows[:, j, 1]] = np.inf
        uba_rows.append((L.tilt_rows[:, j, 0], tilt_lim - psi))
        lba_rows.append((L.tilt_rows[:, j, 1], -tilt_lim - psi))
    if problem.envelope is not None:
        omega, D = drive_rate_linearization(model, n).map(N)(X[:, :N], ca.repmat(p, 1, N))
        a_parts.append((L.a_env.transpose(0, 2, 1), ca.vec(ca.repmat(speed_gain, 1, n * N) * D)))
        level = ca.vec(U + ca.repmat(speed_gain, 1, N) * omega)
        lba_rows.append((L.env_rows, -ca.repmat(bound, N, 1) - level))
        uba_rows.append((L.env_rows, ca.repmat(bound, N, 1) - level))
    a = _scatter(L.a_constant, *a_parts)
    lba = _scatter(lba_base, *lba_rows)
    uba = _scatter(uba_base, *uba_rows)
    return [ca.MX(L.h_sparsity, h), g, ca.MX(L.a_sparsity, a), lba, uba, lbx, ubx]


def _qp_symbols(layout: OcpQpLayout) -> list[ca.MX]:
    return [ca.MX.sym("h", layout.h_sparsity), ca.MX.sym("g", layout.n_var),
            ca.MX.sym("a", layout.a_sparsity), ca.MX.sym("lba", layout.n_con),
            ca.MX.sym("uba", layout.n_con), ca.MX.sym("lbx", layout.n_var),
            ca.MX.sym("ubx", layout.n_var)]


def _post(layout: OcpQpLayout, tol: KktTolerances) -> ca.Function:
    """Multipliers recovered, the answer's KKT check, the new plan (see :class:`SparseStep`)."""
    L = layout
    N, n, nu = L.N, L.n, L.nu
    data = _qp_symbols(L)
    H, g, A, lba, uba, lbx, ubx = data
    X, U = ca.MX.sym("X", n, N + 1), ca.MX.sym("U", nu, N)
    w, lam_a_in, lam_x_in = (ca.MX.sym("w", L.n_var), ca.MX.sym("lam_a", L.n_con),
                             ca.MX.sym("lam_x", L.n_var))
    # CasADi's HPIPM interface returns zeros for the dynamics rows' multipliers and only
    # approximate ones for the fixed x_0. Stationarity in x_{k+1} reads r_{k+1} − π_k +
    # Ã_{k+1}ᵀ π_{k+1} = 0 (r: gradient plus the known multiplier terms, Ã_k = blockdiag(A_k, 1)
    # on (δx, σ)), so π follows by one backward recursion; the bound multiplier of the fixed x_0
    # is free, so it is the value that makes stationarity in x_0 hold. The check then tests what
    # this does not use: stationarity in u and σ_0, feasibility, complementarity.
    rows = np.concatenate([L.dyn_rows, L.dyn_rows[:, -1:] + 1], axis=1)
    cols = np.concatenate([L.x_cols, L.slack_cols[:, None]], axis=1)
    # Aᵀλ as (λᵀA)ᵀ: a row times the sparse matrix, which needs no transpose of A (each
    # transpose of a sparse MX matrix is a pass over its nonzeros with index work).
    def At(lam):
        return ca.mtimes(lam.T, A).T

    lam_a = ca.MX(lam_a_in)
    lam_a[rows.ravel().tolist()] = ca.DM.zeros(rows.size)
    Hw = ca.mtimes(H, w)
    base = Hw + g
    r = base + At(lam_a) + lam_x_in
    rx = [r[cols[k].tolist()] for k in range(N + 1)]
    pi = [None] * N
    pi[N - 1] = rx[N]
    for k in range(N - 2, -1, -1):
        A_next = ca.reshape(A.nz[L.a_A[k + 1].T.ravel().tolist()], n, n)
        pi[k] = ca.vertcat(rx[k + 1][:n] + ca.mtimes(A_next.T, pi[k + 1][:n]),
                           rx[k + 1][n] + pi[k + 1][n])
    lam_a[rows.ravel().tolist()] = ca.vertcat(*pi)
    At_lam = At(lam_a)
    lam_x = ca.MX(lam_x_in)
    first = L.x_cols[0].tolist()
    lam_x[first] = -(base[first] + At_lam[first])

    U_new = U + ca.reshape(w[L.u_cols.ravel().tolist()], nu, N)
    X_new = X + ca.reshape(w[L.x_cols.ravel().tolist()], n, N + 1)
    pred_finite = ca.sum1(ca.fabs(ca.vec(X_new))) < ca.inf
    status = kkt_status(H, g, A, lba, uba, lbx, ubx, w, lam_a, lam_x, tol,
                        otherwise=ca.if_else(pred_finite, 0, 5), Hw=Hw, At_lam=At_lam)
    return ca.Function("bb_sparse_post", data + [X, U, w, lam_a_in, lam_x_in],
                       [X_new, U_new, status, lam_a, lam_x],
                       list(QP_DATA) + ["X", "U", "w", "lam_a", "lam_x"],
                       ["X_new", "U_new", "status", "lam_a_full", "lam_x_full"])


def hpipm_solver(layout: OcpQpLayout, mode: str, iter_max: int) -> ca.Function:
    """HPIPM on the stage-wise QP, as a Function of the seven data inputs only.

    Given (zero) x0 / lam_x0 / lam_a0 buffers, CasADi's HPIPM interface starts from them and
    returns wrong answers on most problems after the first; called through this wrapper they
    are left unset, as in a plain call. And every output of the wrapper is one of the solver's,
    so the solver always has somewhere to write: CasADi's interface writes ``lam_a`` without
    checking for it, and a graph that called it directly but left ``lam_a`` unused crashed.

    Parameters
    ----------
    mode : {"speed_abs", "balance", ...}
        HPIPM's mode: ``speed_abs`` stops on the absolute complementarity gap without
        computing residuals each iteration; ``balance`` checks them.
    iter_max : int
        Interior-point iterations at most (the solve's run time is bounded).
    """
    hpipm = ca.conic(f"mpc_ocp_qp_{mode}", "hpipm", {
        "h": layout.h_sparsity, "a": layout.a_sparsity,
    }, {"N": layout.N, "nx": layout.nx, "nu": layout.nu_stage, "ng": layout.ng,
        "hpipm": {"mode": mode, "iter_max": iter_max, "warm_start": 0},
        "error_on_fail": False})
    names = hpipm.name_in()[:7]
    ins = [ca.MX.sym(name, hpipm.sparsity_in(i)) for i, name in enumerate(names)]
    outs = hpipm.call(dict(zip(names, ins)))
    return ca.Function(f"mpc_ocp_qp_data_{mode}", ins, [outs[k] for k in hpipm.name_out()],
                       names, hpipm.name_out())


def _feedback(layout: OcpQpLayout, post: ca.Function, fast: ca.Function,
              careful: ca.Function, shortcut: ca.Function | None) -> ca.Function:
    """x₀ bounds → the Riccati shortcut → post; if that answer fails, HPIPM → post, and once
    more in the careful mode if that answer fails too (without ``shortcut``: HPIPM first)."""
    L = layout
    N, n, nu = L.N, L.n, L.nu
    data = _qp_symbols(L)
    h, g, a, lba, uba, lbx, ubx = data
    X, U, xhat = ca.MX.sym("X", n, N + 1), ca.MX.sym("U", nu, N), ca.MX.sym("xhat", n)
    dx0 = xhat - X[:, 0]
    first = L.x_cols[0].tolist()
    lbx0, ubx0 = ca.MX(lbx), ca.MX(ubx)
    lbx0[first] = dx0
    ubx0[first] = dx0
    bounded = [h, g, a, lba, uba, lbx0, ubx0]

    def solved(solver, qp_data, X, U):
        sol = solver.call(dict(zip(QP_DATA, qp_data)))
        return post(*qp_data, X, U, sol["x"], sol["lam_a"], sol["lam_x"])[:3]

    def branch_inputs():
        """A branch's inputs: the QP data, the plan, an answer's new plan and its status."""
        return _qp_symbols(L) + [ca.MX.sym("X", n, N + 1), ca.MX.sym("U", nu, N),
                                 ca.MX.sym("X_answer", n, N + 1), ca.MX.sym("U_answer", nu, N),
                                 ca.MX.sym("status")]

    def interior_point(qp_data, X, U):
        X1, U1, s1 = solved(fast, qp_data, X, U)
        # The careful solve only when the first answer failed its KKT check (codes 1-4): a
        # conditional call, so the usual step pays for one solve.
        branch_in = branch_inputs()
        keep = ca.Function("keep_answer", branch_in, branch_in[9:])
        again = ca.Function("careful_answer", branch_in,
                            solved(careful, branch_in[:7], branch_in[7], branch_in[8]))
        choose = ca.Function.conditional("sparse_retry", [keep, again, again, again, again], keep)
        return choose(s1, *qp_data, X, U, X1, U1, s1)

    if shortcut is None:
        X_new, U_new, status = interior_point(bounded, X, U)
    else:
        # HPIPM only when the shortcut's answer fails its check (a bound active): a conditional
        # call again, so a step with no active bound pays for no interior-point solve.
        w0, lam_a0, lam_x0 = shortcut(h, g, a, lba, lbx0)
        X0, U0, s0 = post(*bounded, X, U, w0, lam_a0, lam_x0)[:3]
        branch_in = branch_inputs()
        keep = ca.Function("keep_shortcut", branch_in, branch_in[9:])
        hpipm = ca.Function("hpipm_answer", branch_in,
                            interior_point(branch_in[:7], branch_in[7], branch_in[8]))
        choose = ca.Function.conditional("sparse_shortcut", [keep], hpipm)
        X_new, U_new, status = choose(s0, *bounded, X, U, X0, U0, s0)
    return ca.Function("bb_sparse_feedback", data + [X, U, xhat], [X_new, U_new, status],
                       list(QP_DATA) + ["X", "U", "xhat"], ["X_new", "U_new", "status"])


def build_sparse_step(problem: MpcProblem, compile_mode: str = "none",
                      tolerances: KktTolerances = KKT_TOLERANCES["double"], *,
                      feedback: bool = True) -> SparseStep:
    """Build the preparation and feedback functions of ``problem``'s sparse RTI step.

    Parameters
    ----------
    problem : MpcProblem
    compile_mode : {"auto", "jit", "none"}
        Compile the arithmetic (preparation, answer check) to C; the feedback, which calls
        HPIPM, is evaluated as built around the compiled pieces. Compiling also brings the
        feedback's Riccati shortcut (C too); without it every QP goes to HPIPM.
    tolerances : KktTolerances
        When a QP answer is accepted (double's by default).
    feedback : bool
        Build the feedback graph too. Without it CasADi's HPIPM plugin is not loaded: the
        compiled whole step needs only the preparation and the post, and a process that never
        loads the plugin lets HPIPM bind the BLASFEO it is given first (e.g. one built for the
        machine, by ``LD_PRELOAD``).
    """
    layout = ocp_qp_layout(problem.N, problem.n, problem.nu, list(problem.tilt_indices),
                           problem.envelope is not None)
    prepare, stage, fill = _prepare(problem, layout)
    prepare = compile_function(prepare, compile_mode)
    post = compile_function(_post(layout, tolerances), compile_mode)
    # speed_abs is fast and every answer is KKT-checked; where the check fails (a QP whose soft
    # tilt bound is violated from the first stage, e.g. a start beyond the bound), the QP is
    # solved again in HPIPM's balance mode, which checks its residuals.
    if not feedback:
        return SparseStep(prepare, None, post, layout, stage, fill)
    # The Riccati shortcut is C (the compiled whole step's own): without a compiler every QP goes
    # to HPIPM, whose answers agree with the shortcut's to its tolerance, not bit for bit.
    shortcut = riccati_function(layout) if will_compile(compile_mode) else None
    graph = _feedback(layout, post, hpipm_solver(layout, "speed_abs", FAST_ITERATIONS),
                      hpipm_solver(layout, "balance", CAREFUL_ITERATIONS), shortcut)
    return SparseStep(prepare, graph, post, layout, stage, fill)


def sparse_step_constants(problem: MpcProblem) -> dict[str, np.ndarray]:
    """The preparation's inputs that are fixed for one controller (weights, trim, limits)."""
    nu, env = problem.nu, problem.envelope
    return {
        "q": np.asarray(problem.q_diag, float),
        "R": np.asarray(problem.design.R, float),
        "u_trim": np.asarray(problem.design.trim.u, float),
        "limits": np.array([problem.torque_limit_Nm, problem.tilt_limit_rad,
                            problem.config.tilt_penalty, np.inf if problem.soft else 0.0]),
        "speed_gain": np.zeros(nu) if env is None else np.asarray(env.speed_gain, float),
        "bound": np.zeros(nu) if env is None else np.asarray(env.bound_Nm, float),
    }
