"""The condensed real-time iteration as two compiled functions: preparation and feedback.

The split is acados's. **Preparation** needs only the previous plan (shifted) and the reference:
it linearizes the multiple-shooting problem along the plan and condenses it onto the inputs. The
measured state enters the condensed QP only through δx₀ = x̂ − X̄₀, and it enters linearly:

    c_k = c̄_k + Φ_k δx₀               (prediction offset at δu = 0, Φ_k = A_{k−1} ⋯ A_0)
    g   = ḡ + G_d δx₀,  bounds = b̄ − L_d δx₀,  H and the constraint rows do not depend on it.

So the preparation hands the feedback a QP that is complete but for δx₀, and the **feedback**
(what runs after the state arrives) forms g and the bounds, solves the QP, checks the answer's
KKT conditions and updates the plan — one call each.

Condensing costs O(N² n² nu) (the forward pass for Γ) and the Hessian O(N² n nu) more, instead
of the O(N³ n nu²) of forming Γᵀ Q̄ Γ: with the cost-to-go
S_N = P, S_k = Q + A_kᵀ S_{k+1} A_k and the adjoint λ_N = P e_N, λ_k = Q e_k + A_kᵀ λ_{k+1},

    H[:, j] = Γ_{j+1}ᵀ S_{j+1} B_j   (rows of stages i ≤ j; the rest by symmetry)
    g_j     = B_jᵀ λ_{j+1} + R (U_j − u_trim)

(e_k = X̄_k + c_k − x_ref,k, the prediction error at δu = 0), because the inputs of stage j reach
stage k > j only through Φ(k, j+1) B_j.

The QP is the one :mod:`workbench.control.mpc.condensed` documents: variables δu (stage-major)
and the tilt slack s, the soft tilt rows, optional rate and motor-voltage rows, the torque box.
The feedback's status code is 0 (ok) or one of :data:`STATUS_TEXT`, checked exactly as
:func:`kkt_status` (the check of a QP answer both RTI back ends build into their graphs).

The feedback solves the QP with CasADi's DAQP plugin in process; exported C
(:mod:`workbench.export.mpc_c`) calls ``qp_data`` and ``post`` around DAQP's own C sources.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.control.mpc.problem import MpcProblem, drive_rate_linearization, stage_linearization
from workbench.control.mpc.qp import SLACK_CURVATURE
from workbench.numerics.jit import compile_function

__all__ = ["RtiStep", "KktTolerances", "KKT_TOLERANCES", "STATUS_TEXT", "PREPARE_INPUTS", "POST_INPUTS", "QP_ITERATION_LIMIT",
           "build_rti_step", "step_constants", "qp_solver", "kkt_status", "problem_linearization",
           "prepare_symbols"]

# Status codes of the feedback (0 is success).
STATUS_TEXT = {
    1: "qp: non-finite solution",
    2: "qp: infeasible answer",
    3: "qp: not stationary",
    4: "qp: complementarity violated",
    5: "non-finite prediction",
}

PREPARE_INPUTS = ("X", "U", "p", "REF", "XR", "P", "u_prev", "q", "R", "u_trim", "limits",
                  "speed_gain", "bound")

# DAQP active-set iterations per QP at most, in process and in exported C.
QP_ITERATION_LIMIT = 1000


@dataclass(frozen=True)
class KktTolerances:
    """When the RTI step accepts a QP answer (the check after every solve).

    Attributes
    ----------
    bound : float
        A variable may pass its bound by this much [its unit: N m, or the tilt slack].
    row : float
        A constraint row may pass its bound by this much (DAQP's scaled stopping test leaves up
        to ~5e-4 there in double precision).
    stationarity : float
        max |H w + g + Aᵀλ_a + λ_x| at most this times 1 + max |g|.
    complementarity : float
        A bound multiplier above this times 1 + max |g| needs its variable within this [N m]
        of that bound.
    """

    bound: float = 1e-6
    row: float = 1e-3
    stationarity: float = 1e-6
    complementarity: float = 1e-5


# Per arithmetic. Double: the tolerances the Python check used before it was a graph. Float (an exported single-precision controller):
# rounding alone moves a solved QP's answer by about ε_float · cond(H) · |w| (ε ≈ 1.2e-7; the
# condensed Hessian's condition is ~1e4 at a 0.5-s horizon and ~1e6 at 1 s here), which fails
# the double tests on a third of the steps of the export tests' scenarios. Float's accept bounds to 10 mN·m (3e-4 of a 30 N·m
# limit) and stationarity to 1e-3 relative.
KKT_TOLERANCES = {
    "double": KktTolerances(),
    "float32": KktTolerances(bound=1e-2, row=1e-2, stationarity=1e-3, complementarity=1e-2),
}


@dataclass(frozen=True, eq=False)
class RtiStep:
    """The two phases of one condensed RTI step.

    Attributes
    ----------
    prepare : casadi.Function
        Inputs :data:`PREPARE_INPUTS` (plan X (n×N+1), U (nu×N), parameters p, reference samples
        REF, state reference XR, terminal weight P, previous input u_prev [N m], diag(Q) q, R,
        trim input u_trim [N m], ``limits`` = (torque limit [N m], tilt limit [rad], rate step
        [N m], tilt penalty, slack upper bound), the motor's ``speed_gain`` and ``bound`` [N m]);
        outputs the QP (``H``, ``g0``, ``Gd``, ``A``, ``lba0``, ``uba0``, ``Ld``, ``lbx``,
        ``ubx``) and the prediction pieces (``Xc`` = X̄_k + c̄_k; ``Phi`` and ``Gamma``: column
        k − 1 holds vec Φ_k and vec Γ_k, k = 1..N).
    feedback : casadi.Function
        Inputs: the preparation's outputs, then ``X0`` (the plan's first state), ``U`` and the
        measured state ``xhat``; outputs ``U_new``, ``X_new``, ``status`` (0 = ok), ``w``.
    n_con : int
        Number of constraint rows of the QP.
    qp_data, post : casadi.Function
        The feedback's two arithmetic halves around the QP solve (what exported C calls around
        its own QP solver): the QP's δx₀-dependent data, and the answer's check and new plan.
    """

    prepare: ca.Function
    feedback: ca.Function
    n_con: int
    qp_data: ca.Function
    post: ca.Function


_SX_STAGE_MAX = 5_000


# Stages per block of the 3-D forward pass (see _forward): at most eight blocks.
_FORWARD_BLOCKS = 8


def _forward(lin_map_out, N: int, n: int, nu: int, blocked: bool | None = None):
    """c̄_k, Φ_k, Γ_k for k = 0..N (c̄_0 = 0, Φ_0 = I, Γ_0 = 0), by mapaccums of one stage.

    A small problem: one mapaccum of an SX stage (straight-line generated code, twice as fast).
    A large one (3-D: 20 000 multiply-adds a stage) in MX, whose generated loops compile in a
    fraction of the time, in blocks of stages (``blocked``, the default there): Γ_k's columns of
    the inputs of stages ≥ k are zero, so the stages of a block that ends at stage k₁ need only
    Γ's first k₁·nu columns. Eight blocks do 56% of the dense stage's products over the horizon
    (the unrolled minimum is 51%, and one C function of forty stages took the compiler ten times
    as long). Every entry they compute is the dense stage's sum in its order, the rest are the
    zeros it would add up: the same bits (a test compares the two).
    """
    M = N * nu
    small = n * n * M <= _SX_STAGE_MAX
    if blocked is None:
        blocked = not small
    sym = ca.SX.sym if small else ca.MX.sym
    A_all, B_all, d_all = lin_map_out
    size = -(-N // _FORWARD_BLOCKS) if blocked else N  # stages per block
    state = ca.vertcat(ca.DM.zeros(n, 1), ca.vec(ca.DM.eye(n)))  # c̄_0, Φ_0; Γ_0 has no columns
    cols, width = [ca.vertcat(state, ca.DM.zeros(n * M, 1))], 0
    for k0 in range(0, N, size):
        k1 = min(k0 + size, N)
        wide = k1 * nu  # Γ_k's nonzero columns for every k ≤ k1
        start = ca.vertcat(state, ca.DM.zeros(n * (wide - width), 1))  # Γ widened by zeros
        selectors = ca.DM(np.hstack([np.kron(np.eye(k1)[k], np.eye(nu)) for k in range(k0, k1)]))
        out = _forward_stage(sym, n, nu, wide).mapaccum("forward_pass", k1 - k0)(
            start, A_all[:, k0 * n:k1 * n], B_all[:, k0 * nu:k1 * nu], d_all[:, k0:k1], selectors)
        cols.append(ca.vertcat(out, ca.DM.zeros(n * (M - wide), k1 - k0)))
        state, width = out[:, -1], wide
    out = ca.horzcat(*cols)  # column k: stage k = 0..N
    cbar = out[:n, :]
    Phi_cols = out[n:n + n * n, :]  # column k: vec Φ_k
    G_cols = out[n + n * n:, :]  # column k: vec Γ_k
    return cbar, Phi_cols, G_cols


def _forward_stage(sym, n: int, nu: int, width: int) -> ca.Function:
    """One stage on (c, vec Φ, vec Γ's first ``width`` columns): A c + d, A Φ, A Γ + B sel."""
    c = sym("c", n)
    Phi = sym("Phi", n, n)
    G = sym("G", n, width)
    A = sym("A", n, n)
    B = sym("B", n, nu)
    d = sym("d", n)
    sel = sym("sel", nu, width)  # places B_k in the stage's columns
    state = ca.vertcat(c, ca.vec(Phi), ca.vec(G))
    return ca.Function("forward", [state, A, B, d, sel],
                       [ca.vertcat(A @ c + d, ca.vec(A @ Phi), ca.vec(A @ G + B @ sel))])


def _backward(A_all, B_all, ebar, Phi_cols, P, q, N: int, n: int, nu: int):
    """For j = 0..N−1: v_j = S_{j+1} B_j, ḡ_j = B_jᵀ λ̄_{j+1}, G_d,j = B_jᵀ Λ_{j+1} (one mapaccum,
    run backwards over the stages)."""
    S = ca.SX.sym("S", n, n)
    lam = ca.SX.sym("lam", n)
    Lam = ca.SX.sym("Lam", n, n)
    A = ca.SX.sym("A", n, n)
    B = ca.SX.sym("B", n, nu)
    e = ca.SX.sym("e", n)  # ē_j
    Phi_vec = ca.SX.sym("Phi", n * n)  # vec Φ_j
    Phi = ca.reshape(Phi_vec, n, n)
    qd = ca.SX.sym("q", n)
    Qm = ca.diag(qd)
    state = ca.vertcat(ca.vec(S), lam, ca.vec(Lam))
    # The update forms S_j, λ_j, Λ_j from stage j's Q-weighted terms; the outputs use the values
    # of stage j + 1 (the state before the update).
    stage = ca.Function(
        "backward", [state, A, B, e, Phi_vec, qd],
        [ca.vertcat(ca.vec(Qm + A.T @ S @ A), Qm @ e + A.T @ lam, ca.vec(Qm @ Phi + A.T @ Lam)),
         ca.vec(S @ B), B.T @ lam, ca.vec(B.T @ Lam)])
    eN = ebar[:, N]
    PhiN = ca.reshape(Phi_cols[:, N], n, n)
    start = ca.vertcat(ca.vec(P), P @ eN, ca.vec(P @ PhiN))
    rev = list(range(N - 1, -1, -1))

    def cols(M_, width):
        return ca.horzcat(*[M_[:, k * width:(k + 1) * width] for k in rev])

    acc = stage.mapaccum("backward_pass", N)
    _, v, gb, gd = acc(start, cols(A_all, n), cols(B_all, nu), ebar[:, rev], Phi_cols[:, rev],
                       ca.repmat(q, 1, N))
    # Back in stage order j = 0..N−1.
    back = list(range(N - 1, -1, -1))
    return v[:, back], gb[:, back], gd[:, back]


# Inline the four RK4 Jacobians when the expanded expression stays this small: 3× faster for the
# planar model (3 000 operations); the 3-D model's (135 000) would take minutes to compile.
_INLINE_MAX_OPS = 20_000


def problem_linearization(problem: MpcProblem) -> ca.Function:
    """(x, u, p, r) -> (x_next, A, B) of ``problem``'s stage (:func:`stage_linearization`):
    expanded into one SX expression when that stays small, else the compiled-Jacobian form."""
    args = (problem.model, problem.config.dt_s, problem.integral, problem.design.C_int)
    inline = stage_linearization(*args, inline=True)
    return inline if inline.n_instructions() <= _INLINE_MAX_OPS else stage_linearization(*args)


def prepare_symbols(problem: MpcProblem, n_ref: int, names: tuple[str, ...],
                    n_limits: int) -> dict[str, ca.MX]:
    """The symbols of a preparation's inputs ``names`` (of :data:`PREPARE_INPUTS`' kinds), in
    that order: the plan and reference over the horizon, weights, trim and limits."""
    N, n, nu = problem.N, problem.n, problem.nu
    shapes = {"X": (n, N + 1), "U": (nu, N), "p": (len(problem.model.p), 1), "REF": (n_ref, N + 1),
              "XR": (n, N + 1), "P": (n, n), "u_prev": (nu, 1), "q": (n, 1), "R": (nu, nu),
              "u_trim": (nu, 1), "limits": (n_limits, 1), "speed_gain": (nu, 1), "bound": (nu, 1)}
    return {name: ca.MX.sym(name, *shapes[name]) for name in names}


def _prepare(problem: MpcProblem) -> tuple[ca.Function, int]:
    model, N, n, nu = problem.model, problem.N, problem.n, problem.nu
    M = N * nu
    lin = problem_linearization(problem)
    sym = prepare_symbols(problem, lin.size1_in(3), PREPARE_INPUTS, n_limits=5)
    X, U, p, REF, XR, P, u_prev, q, R, u_trim, limits, speed_gain, bound = sym.values()
    lim, tilt_lim, rate_step, penalty, slack_ub = (limits[i] for i in range(5))

    x_next, A_all, B_all = lin.map(N)(X[:, :N], U, ca.repmat(p, 1, N), REF[:, :N])
    defects = x_next - X[:, 1:]
    cbar, Phi_cols, G_cols = _forward((A_all, B_all, defects), N, n, nu)
    ebar = X + cbar - XR  # column k: ē_k
    v, gb, gd = _backward(A_all, B_all, ebar, Phi_cols, P, q, N, n, nu)

    # H's upper block columns (rows of stages > j are zero in Γ_{j+1}), then symmetric.
    Gs = ca.SX.sym("G", n * M)
    vs = ca.SX.sym("v", n * nu)
    column = ca.Function("h_column", [Gs, vs], [ca.vec(ca.reshape(Gs, n, M).T @ ca.reshape(vs, n, nu))])
    Hu = ca.reshape(column.map(N)(G_cols[:, 1:], v), M, M)
    blocks = ca.DM(np.kron(np.eye(N), np.ones((nu, nu))))
    H = Hu + Hu.T - Hu * blocks + ca.kron(ca.DM.eye(N), R)
    u_flat = ca.vec(U)
    g0 = ca.vec(gb) + ca.vec(R @ (U - ca.repmat(u_trim, 1, N)))
    Gd = ca.vertcat(*[ca.reshape(gd[:, j], nu, n) for j in range(N)])  # (M × n)

    # Γ_k and Φ_k (k = 1..N) stay as the forward pass wrote them, one vec per column (stacking
    # them stage-major would cost more than the whole pass: MX builds it from transposes).
    Gamma = G_cols[:, 1:]
    Phi = Phi_cols[:, 1:]
    Xc = X[:, 1:] + cbar[:, 1:]

    A_rows, lo_rows, hi_rows, L_rows = [], [], [], []
    for tilt in problem.tilt_indices:
        psi_rows = Gamma[tilt::n, :].T  # (N × M): row tilt of Γ_1..Γ_N
        psi_nom = Xc[tilt, :].T
        L = Phi[tilt::n, :].T
        A_rows += [ca.horzcat(psi_rows, -ca.DM.ones(N, 1)), ca.horzcat(psi_rows, ca.DM.ones(N, 1))]
        lo_rows += [-ca.inf * ca.DM.ones(N, 1), -tilt_lim - psi_nom]
        hi_rows += [tilt_lim - psi_nom, ca.inf * ca.DM.ones(N, 1)]
        L_rows += [L, L]
    if problem.rate_limited:
        D = ca.DM(np.kron(np.eye(N) - np.eye(N, k=-1), np.eye(nu)))
        du_nom = u_flat - ca.vertcat(u_prev, u_flat[:-nu])
        A_rows.append(ca.horzcat(D, ca.DM.zeros(M, 1)))
        lo_rows.append(-rate_step - du_nom)
        hi_rows.append(rate_step - du_nom)
        L_rows.append(ca.DM.zeros(M, n))
    if problem.envelope is not None:
        omega, Dx = drive_rate_linearization(model, n).map(N)(X[:, :N], ca.repmat(p, 1, N))
        env_rows, levels, L_env = [], [], []
        for k in range(N):
            Dk = Dx[:, k * n:(k + 1) * n]
            Gk = ca.reshape(G_cols[:, k], n, M)
            Phik = ca.reshape(Phi_cols[:, k], n, n)
            sel = np.zeros((nu, M))
            sel[:, k * nu:(k + 1) * nu] = np.eye(nu)
            env_rows.append(ca.diag(speed_gain) @ (Dk @ Gk) + ca.DM(sel))
            levels.append(U[:, k] + speed_gain * (omega[:, k] + Dk @ cbar[:, k]))
            L_env.append(ca.diag(speed_gain) @ (Dk @ Phik))
        level = ca.vertcat(*levels)
        A_rows.append(ca.horzcat(ca.vertcat(*env_rows), ca.DM.zeros(M, 1)))
        lo_rows.append(-ca.repmat(bound, N, 1) - level)
        hi_rows.append(ca.repmat(bound, N, 1) - level)
        L_rows.append(ca.vertcat(*L_env))
    A_qp = ca.vertcat(*A_rows)
    n_con = A_qp.size1()
    H_qp = ca.blockcat([[2 * H, ca.DM.zeros(M, 1)], [ca.DM.zeros(1, M), 2 * SLACK_CURVATURE]])
    g0_qp = ca.vertcat(2 * g0, penalty)
    Gd_qp = ca.vertcat(2 * Gd, ca.DM.zeros(1, n))
    lbx = ca.vertcat(-lim - u_flat, 0)
    ubx = ca.vertcat(lim - u_flat, slack_ub)
    inputs = [X, U, p, REF, XR, P, u_prev, q, R, u_trim, limits, speed_gain, bound]
    outputs = [ca.densify(H_qp), g0_qp, ca.densify(Gd_qp), ca.densify(A_qp), ca.vertcat(*lo_rows),
               ca.vertcat(*hi_rows), ca.densify(ca.vertcat(*L_rows)), lbx, ubx, Xc,
               Phi, Gamma]
    names = ["H", "g0", "Gd", "A", "lba0", "uba0", "Ld", "lbx", "ubx", "Xc", "Phi", "Gamma"]
    return ca.Function("bb_rti_prepare", inputs, outputs, list(PREPARE_INPUTS), names), n_con


def _any_positive(x: ca.MX) -> ca.MX:
    """Whether any entry is positive or NaN. A count of comparisons, not a maximum: C's fmax
    (what mmax generates) is a library call per entry, a fifth of the sparse check's time; and a
    NaN entry (a NaN bound, say) counts, where fmax skipped it."""
    return ca.sum1(ca.logic_not(x <= 0)) > 0


def _qp_data(prepare: ca.Function, n: int) -> ca.Function:
    """(g0, Gd, lba0, uba0, Ld, X0, xhat) -> (g, lba, uba): the QP's δx₀-dependent data."""
    g0 = ca.MX.sym("g0", prepare.sparsity_out("g0"))
    Gd = ca.MX.sym("Gd", prepare.sparsity_out("Gd"))
    lba0 = ca.MX.sym("lba0", prepare.sparsity_out("lba0"))
    uba0 = ca.MX.sym("uba0", prepare.sparsity_out("uba0"))
    Ld = ca.MX.sym("Ld", prepare.sparsity_out("Ld"))
    X0 = ca.MX.sym("X0", n)
    xhat = ca.MX.sym("xhat", n)
    dx0 = xhat - X0
    shift = Ld @ dx0
    return ca.Function("bb_rti_qp_data", [g0, Gd, lba0, uba0, Ld, X0, xhat],
                       [g0 + Gd @ dx0, lba0 - shift, uba0 - shift],
                       ["g0", "Gd", "lba0", "uba0", "Ld", "X0", "xhat"], ["g", "lba", "uba"])


def kkt_status(H, g, A, lba, uba, lbx, ubx, w, lam_a, lam_x, tol: KktTolerances,
               otherwise: ca.MX, Hw: ca.MX | None = None, At_lam: ca.MX | None = None) -> ca.MX:
    """Why (w, λ) is not a KKT point of the QP, as a status code, in the graph: 1 non-finite, 2
    infeasible, 3 not stationary, 4 complementarity violated (checked in that order, to ``tol``);
    ``otherwise`` when it is. CasADi's sign convention: H w + g + Aᵀλ_a + λ_x = 0, λ > 0 on
    active upper bounds, λ < 0 on active lower bounds.

    Buffered calls carry no solver status, so the answer itself is checked. DAQP is a dual
    active-set method: its iterates stay dual feasible and it stops once the primal is feasible,
    so an iterate that stopped early shows up as primal infeasibility here. Complementarity is
    checked on the variable bounds only: on the pair of soft-tilt rows of one stage DAQP may
    return degenerate multipliers that cancel (+ρ on one, −ρ on the other) at an optimal primal.

    ``Hw`` and ``At_lam`` are H w and Aᵀλ_a when the caller has them already (a graph that
    needs them anyway computes each once).
    """
    finite = (ca.sum1(ca.fabs(w)) + ca.sum1(ca.fabs(lam_a)) + ca.sum1(ca.fabs(lam_x))) < ca.inf
    Aw = A @ w
    infeasible = _any_positive(ca.vertcat(lbx - tol.bound - w, w - ubx - tol.bound,
                                          lba - tol.row - Aw, Aw - uba - tol.row))
    scale = 1.0 + ca.mmax(ca.fabs(g))
    Hw = H @ w if Hw is None else Hw
    At_lam = A.T @ lam_a if At_lam is None else At_lam
    not_stationary = _any_positive(ca.fabs(Hw + g + At_lam + lam_x) - tol.stationarity * scale)
    slack = tol.complementarity * scale
    violated = _any_positive(ca.vertcat(
        ca.logic_and(lam_x > slack, w < ubx - tol.complementarity),
        ca.logic_and(lam_x < -slack, w > lbx + tol.complementarity)) - 0.5)
    return ca.if_else(ca.logic_not(finite), 1,
                      ca.if_else(infeasible, 2,
                                 ca.if_else(not_stationary, 3,
                                            ca.if_else(violated, 4, otherwise))))


POST_INPUTS = ("H", "g", "A", "lba", "uba", "lbx", "ubx", "Xc", "Phi", "Gamma", "X0", "U", "xhat",
               "w", "lam_a", "lam_x")


def _post(prepare: ca.Function, N: int, n: int, nu: int,
          tol: KktTolerances = KKT_TOLERANCES["double"]) -> ca.Function:
    """The QP answer's KKT check (:func:`kkt_status`, to ``tol``) and the new plan:
    -> (U_new, X_new, status)."""
    M = N * nu
    sp = {name: prepare.sparsity_out(name) for name in ("H", "A", "lbx", "ubx", "Xc", "Phi", "Gamma")}
    H, A = ca.MX.sym("H", sp["H"]), ca.MX.sym("A", sp["A"])
    nv, n_con = sp["H"].size1(), sp["A"].size1()
    g, lba, uba = ca.MX.sym("g", nv), ca.MX.sym("lba", n_con), ca.MX.sym("uba", n_con)
    lbx, ubx = ca.MX.sym("lbx", nv), ca.MX.sym("ubx", nv)
    Xc, Phi, Gamma = ca.MX.sym("Xc", sp["Xc"]), ca.MX.sym("Phi", sp["Phi"]), ca.MX.sym("Gamma", sp["Gamma"])
    X0, U, xhat = ca.MX.sym("X0", n), ca.MX.sym("U", nu, N), ca.MX.sym("xhat", n)
    w, lam_a, lam_x = ca.MX.sym("w", nv), ca.MX.sym("lam_a", n_con), ca.MX.sym("lam_x", nv)
    du = w[:M]
    U_new = U + ca.reshape(du, nu, N)
    Gs, Ps = ca.SX.sym("G", n * M), ca.SX.sym("Phi", n * n)
    dus, dxs = ca.SX.sym("du", M), ca.SX.sym("dx", n)
    stage = ca.Function("predict", [Gs, Ps, dus, dxs],
                        [ca.reshape(Gs, n, M) @ dus + ca.reshape(Ps, n, n) @ dxs])
    X_pred = Xc + stage.map(N)(Gamma, Phi, du, xhat - X0)
    X_new = ca.horzcat(xhat, X_pred)
    pred_finite = ca.sum1(ca.fabs(ca.vec(X_pred))) < ca.inf
    status = kkt_status(H, g, A, lba, uba, lbx, ubx, w, lam_a, lam_x, tol,
                        otherwise=ca.if_else(pred_finite, 0, 5))
    return ca.Function("bb_rti_post", [H, g, A, lba, uba, lbx, ubx, Xc, Phi, Gamma, X0, U, xhat,
                                    w, lam_a, lam_x], [U_new, X_new, status],
                       list(POST_INPUTS), ["U_new", "X_new", "status"])


def _feedback(prepare: ca.Function, qp_data: ca.Function, qp: ca.Function, post: ca.Function,
              n: int, nu: int, N: int) -> ca.Function:
    """qp_data → QP → post as one Function (evaluated as built: it calls the QP solver)."""
    ins = [ca.MX.sym(prepare.name_out(i), prepare.sparsity_out(i)) for i in range(prepare.n_out())]
    named = dict(zip(prepare.name_out(), ins))
    X0, U, xhat = ca.MX.sym("X0", n), ca.MX.sym("U", nu, N), ca.MX.sym("xhat", n)
    g, lba, uba = qp_data(named["g0"], named["Gd"], named["lba0"], named["uba0"], named["Ld"], X0, xhat)
    sol = qp(h=named["H"], g=g, a=named["A"], lba=lba, uba=uba, lbx=named["lbx"], ubx=named["ubx"])
    U_new, X_new, status = post(named["H"], g, named["A"], lba, uba, named["lbx"], named["ubx"],
                                named["Xc"], named["Phi"], named["Gamma"], X0, U, xhat,
                                sol["x"], sol["lam_a"], sol["lam_x"])
    names = list(prepare.name_out()) + ["X0", "U", "xhat"]
    return ca.Function("bb_rti_feedback", ins + [X0, U, xhat], [U_new, X_new, status, sol["x"]],
                       names, ["U_new", "X_new", "status", "w"])


def qp_solver(nv: int, n_con: int, iteration_cap: int = QP_ITERATION_LIMIT) -> ca.Function:
    """The feedback's dense QP solver: CasADi's DAQP plugin (a dual active-set method).

    Parameters
    ----------
    nv, n_con : int
        Variables and constraint rows.
    iteration_cap : int
        Active-set iterations at most: the step's run time is bounded; a capped solve fails its
        KKT check and the controller falls back.
    """
    structure = {"h": ca.Sparsity.dense(nv, nv), "a": ca.Sparsity.dense(n_con, nv)}
    return ca.conic("mpc_qp", "daqp", structure,
                    {"error_on_fail": False, "daqp": {"iter_limit": iteration_cap}})


def build_rti_step(problem: MpcProblem, iteration_cap: int = QP_ITERATION_LIMIT,
                   compile_mode: str = "none",
                   tolerances: KktTolerances = KKT_TOLERANCES["double"]) -> RtiStep:
    """Build the preparation and feedback functions of ``problem``'s condensed RTI step.

    Parameters
    ----------
    problem : MpcProblem
    iteration_cap : int
        The QP's iteration cap (see :func:`qp_solver`).
    compile_mode : {"auto", "jit", "none"}
        Compile the arithmetic (preparation, QP data, answer check) to C; the feedback, which
        calls the QP solver, is evaluated as built around the compiled pieces.
    tolerances : KktTolerances
        When a QP answer is accepted (:data:`KKT_TOLERANCES`: double's by default; an exported
        float32 controller's are looser).
    """
    prepare, n_con = _prepare(problem)
    qp_data = _qp_data(prepare, problem.n)
    post = _post(prepare, problem.N, problem.n, problem.nu, tolerances)
    solver = qp_solver(problem.N * problem.nu + 1, n_con, iteration_cap)
    fast = [compile_function(f, compile_mode) for f in (prepare, qp_data, post)]
    feedback = _feedback(fast[0], fast[1], solver, fast[2], problem.n, problem.nu, problem.N)
    return RtiStep(fast[0], feedback, n_con, fast[1], fast[2])


def step_constants(problem: MpcProblem) -> dict[str, np.ndarray]:
    """The preparation's inputs that are fixed for one controller (weights, trim, limits)."""
    cfg = problem.config
    nu = problem.nu
    env = problem.envelope
    rate_step = (cfg.torque_rate_limit_Nm_s * cfg.dt_s) if problem.rate_limited else 0.0
    return {
        "q": np.asarray(problem.q_diag, float),
        "R": np.asarray(problem.design.R, float),
        "u_trim": np.asarray(problem.design.trim.u, float),
        "limits": np.array([problem.torque_limit_Nm, problem.tilt_limit_rad, rate_step,
                            cfg.tilt_penalty, np.inf if problem.soft else 0.0]),
        "speed_gain": np.zeros(nu) if env is None else np.asarray(env.speed_gain, float),
        "bound": np.zeros(nu) if env is None else np.asarray(env.bound_Nm, float),
    }
