"""Nonlinear MPC with torque limits, a soft tilt bound and velocity-reference preview.

Optimal-control problem (direct multiple shooting, RK4 over each step of ``dt_s``, horizon N):

    min  Σ_k (x_k − x_ref,k)ᵀ Q (x_k − x_ref,k) + (u_k − u_trim)ᵀ R (u_k − u_trim)
         + (x_N − x_ref,N)ᵀ P (x_N − x_ref,N) + ρ s
    s.t. x_0 = x̂,  x_{k+1} = F(x_k, u_k)                       (multiple-shooting continuity)
         |u_k| ≤ torque_limit_Nm,  |u_k − u_{k−1}| ≤ rate · dt    (optional rate limit)
         |ψ_k| ≤ tilt_limit + s,  s ≥ 0                          (soft tilt bound, exact L∞ penalty)

The state is the plant state plus, with integral action, z = ∫(θ − θ_ref) dt (predicted exactly
like the LQR's augmented state). Q and R are the LQR design's; P is the discrete-time Riccati
solution at the MPC step, so with no constraint active the MPC's first move is the discrete LQR's.
The prediction model is the model's smooth-friction form (``f_smooth_p``) with the model's slope,
and the reference trajectory over the horizon comes from the scenario (preview).

Back ends (``backend=``):

``rti`` (fast, default)
    Real-time iteration: one Gauss–Newton SQP step per sample on the multiple-shooting problem,
    linearized along the shifted previous solution, condensed onto the inputs (states eliminated
    by the linear recursion, continuity defects kept) and solved as a dense QP by DAQP (a dual
    active-set solver that ships with CasADi). ``sqp_iterations`` > 1 iterates to convergence.
    Use it in closed loop, sweeps and on the robot.
``rti_sparse`` (long horizons)
    The same real-time iteration, but the QP keeps its stage structure (states and inputs as
    variables, :mod:`workbench.control.ocp_qp`) and is solved by HPIPM's Riccati-based interior
    point method (ships with CasADi): solve time grows linearly with N where the condensed QP
    grows about cubically. Slower than ``rti`` at short horizons; no torque-rate limit.
``ipopt`` (reference)
    The full NLP solved to convergence by IPOPT each sample, warm-started from the shifted
    solution. Use it to check the fast path and when solve time does not matter.

Failure is data: each step reports status, iterations and solve time. When a solve fails, the
controller applies the previous plan shifted by one step (``fallback="shifted_plan"``) while it
has one left, then the discrete LQR (``fallback="lqr"``); either way the torque is clipped to the
limit and the step is counted.
"""

from __future__ import annotations

import functools
import gc
import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.control.feedback import reference_matrix
from workbench.control.lqr import LqrDesign, design_lqr
from workbench.control.ocp_qp import OcpQpLayout, ocp_qp_layout
from workbench.control.protocol import StepInfo
from workbench.models.base import Model, TrimPoint, heading_transform
from workbench.sim.integrate import rk4, rk4_sensitivity
from workbench.sim.jit import function_options, register_cache

__all__ = ["MpcConfig", "MpcController", "build_mpc", "MPC_BACKENDS"]

MPC_BACKENDS = ("rti", "rti_sparse", "ipopt")


@dataclass(frozen=True)
class MpcConfig:
    """MPC settings.

    Parameters
    ----------
    horizon_s : float
        Prediction horizon [s]; N = round(horizon_s / dt_s).
    dt_s : float
        Prediction step and controller period [s].
    torque_limit_Nm : float
        Hard torque bound [N m].
    tilt_limit_deg : float
        Soft bound on |ψ| [deg].
    tilt_penalty : float
        Exact-penalty weight ρ on the tilt slack [cost per rad]; large enough to be exact.
    tilt_constraint : {"soft", "hard"}
        ``hard`` drops the slack: the problem becomes infeasible when the tilt cannot be kept
        inside the bound, and the step falls back (useful to see the failure handling work).
    torque_rate_limit_Nm_s : float or None
        Optional bound on |u_k − u_{k−1}| / dt [N m/s].
    backend : {"rti", "rti_sparse", "ipopt"}
    sqp_iterations : int
        SQP iterations per sample for ``rti`` (1 = real-time iteration).
    """

    horizon_s: float = 1.0
    dt_s: float = 0.02
    torque_limit_Nm: float = 30.0
    tilt_limit_deg: float = 20.0
    tilt_penalty: float = 1e4
    tilt_constraint: str = "soft"
    torque_rate_limit_Nm_s: float | None = None
    backend: str = "rti"
    sqp_iterations: int = 1

    def __post_init__(self) -> None:
        for name in ("horizon_s", "dt_s", "torque_limit_Nm", "tilt_limit_deg", "tilt_penalty"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"mpc.{name}: must be > 0, got {value!r}")
        if self.torque_rate_limit_Nm_s is not None and not self.torque_rate_limit_Nm_s > 0:
            raise ValueError(f"mpc.torque_rate_limit_Nm_s: must be > 0, got {self.torque_rate_limit_Nm_s!r}")
        if self.tilt_constraint not in ("soft", "hard"):
            raise ValueError(f"mpc.tilt_constraint: {self.tilt_constraint!r} is not one of soft, hard")
        if self.backend not in MPC_BACKENDS:
            raise ValueError(f"mpc.backend: {self.backend!r} is not one of {', '.join(MPC_BACKENDS)}")
        if not (isinstance(self.sqp_iterations, int) and self.sqp_iterations >= 1):
            raise ValueError(f"mpc.sqp_iterations: must be an integer >= 1, got {self.sqp_iterations!r}")
        if self.backend == "rti_sparse" and self.torque_rate_limit_Nm_s is not None:
            raise ValueError("mpc.torque_rate_limit_Nm_s: not supported by backend rti_sparse "
                             "(use rti or ipopt)")
        if self.steps < 2:
            raise ValueError("mpc.horizon_s: must cover at least two steps of dt_s")

    @property
    def steps(self) -> int:
        """Horizon length N in steps."""
        return int(round(self.horizon_s / self.dt_s))


# ----------------------------------------------------------------------------------------------
# Compiled pieces, built once per model structure and horizon (parameters are inputs).

_CACHE: dict = register_cache({})
# A small quadratic term on the tilt slack keeps the QP strictly convex; 1 per rad² is negligible
# next to the exact penalty ρ = 1e4 per rad, and (unlike 1e-6) leaves DAQP well conditioned.
_SLACK_CURVATURE = 1.0


def _jit_options() -> dict:
    return function_options("auto")


def _stage_function(model: Model, dt: float, integral: bool, C_int: np.ndarray) -> ca.Function:
    """F(x, u, p, r) -> x_next: RK4 on the (augmented) smooth-friction model over one step.

    r is the reference at the step start (positions, then rates, in the model's
    ``reference_states`` order); the positions ramp linearly inside the step.
    """
    nx = model.nx
    n_ref = len(model.reference_states)
    half = n_ref // 2
    n = nx + (C_int.shape[0] if integral else 0)
    x = ca.SX.sym("x", n)
    u = ca.SX.sym("u", model.nu)
    p = ca.SX.sym("p", len(model.p))
    r = ca.SX.sym("r", n_ref)
    C = ca.DM(C_int)

    def ode(state, tau):
        xdot = model.f_smooth_p(state[:nx], u, p)
        if not integral:
            return xdot
        return ca.vertcat(xdot, C @ state[:nx] - (r[:half] + r[half:] * tau))

    return ca.Function("F", [x, u, p, r], [rk4(ode, x, dt)],
                       ["x", "u", "p", "r"], ["x_next"])


def _stage_linearization(model: Model, dt: float, integral: bool, C_int: np.ndarray) -> ca.Function:
    """(x, u, p, r) -> (x_next, A, B): the step of :func:`_stage_function` and its exact Jacobians.

    The continuous Jacobian is one compiled SX function called at the four RK4 stages from an MX
    graph (:func:`workbench.sim.integrate.rk4_sensitivity`), so the generated code holds it once.
    """
    nx, nu = model.nx, model.nu
    n_ref = len(model.reference_states)
    half = n_ref // 2
    n_int = C_int.shape[0] if integral else 0
    xs = ca.SX.sym("x", nx)
    us = ca.SX.sym("u", nu)
    ps = ca.SX.sym("p", len(model.p))
    fs = model.f_smooth_p(xs, us, ps)
    jac = ca.Function("ode_jac", [xs, us, ps], [fs, ca.jacobian(fs, xs), ca.jacobian(fs, us)])
    x = ca.MX.sym("x", nx + n_int)
    u = ca.MX.sym("u", nu)
    p = ca.MX.sym("p", len(model.p))
    r = ca.MX.sym("r", n_ref)
    C = ca.DM(C_int)

    def ode_jac(state, tau):
        f, fx, fu = jac(state[:nx], u, p)
        if not integral:
            return f, fx, fu
        z_dot = C @ state[:nx] - (r[:half] + r[half:] * tau)
        return (ca.vertcat(f, z_dot),
                ca.blockcat([[fx, ca.DM.zeros(nx, n_int)], [C, ca.DM.zeros(n_int, n_int)]]),
                ca.vertcat(fu, ca.DM.zeros(n_int, nu)))

    x_next, A, B = rk4_sensitivity(ode_jac, x, dt)
    return ca.Function("F_lin", [x, u, p, r], [x_next, A, B], ["x", "u", "p", "r"], ["x_next", "A", "B"])


def _condenser(lin: ca.Function, N: int, n: int, nu: int) -> ca.Function:
    """Linearize along (X̄, Ū) and condense: x_k = X̄_k + c_k + Γ_k δu for k = 1..N.

    Inputs (x0, X̄ (n×N+1), Ū (nu×N), p, REF (2×N+1)); outputs c (n×N) and Γ (nN × N·nu),
    stage-major. The recursion c_{k+1} = A_k c_k + d_k, Γ_{k+1} = A_k Γ_k + B_k E_k runs as a
    ``mapaccum`` over one compiled stage, so the generated code stays small for any N.
    ``lin`` is :func:`_stage_linearization`.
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
                       ["x0", "Xb", "Ub", "p", "REF"], ["c", "Gamma"], _jit_options())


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
    return ca.Function("linearize", [X, U, p, REF], [A, B, x_next - X[:, 1:]],
                       ["X", "U", "p", "REF"], ["A", "B", "d"], _jit_options())


def _ipopt_solver(F: ca.Function, N: int, n: int, nu: int, cfg: MpcConfig,
                  tilt_indices: list[int], rate: bool):
    """The full NLP for IPOPT; weights, references and model parameters are NLP parameters."""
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
    lim = math.radians(cfg.tilt_limit_deg)
    J = cfg.tilt_penalty * s + _SLACK_CURVATURE * s**2
    g, lbg, ubg = [X[:, 0] - x0], [0.0] * n, [0.0] * n
    for k in range(N):
        e = X[:, k] - XR[:, k]
        du = U[:, k] - UR
        J += ca.bilin(Q, e, e) + ca.bilin(R, du, du)
        g.append(F(X[:, k], U[:, k], p, REF[:, k]) - X[:, k + 1])
        lbg += [0.0] * n
        ubg += [0.0] * n
        for tilt_index in tilt_indices:
            g.append(ca.vertcat(X[tilt_index, k + 1] - s, X[tilt_index, k + 1] + s))
            lbg += [-ca.inf, -lim]
            ubg += [lim, ca.inf]
        if rate:
            prev = u_prev if k == 0 else U[:, k - 1]
            g.append(U[:, k] - prev)
            step = cfg.torque_rate_limit_Nm_s * cfg.dt_s
            lbg += [-step] * nu
            ubg += [step] * nu
    eN = X[:, N] - XR[:, N]
    J += ca.bilin(P, eN, eN)
    w = ca.vertcat(ca.vec(X), ca.vec(U), s)
    params = ca.vertcat(x0, ca.vec(XR), UR, ca.vec(REF), p, u_prev, ca.vec(Q), ca.vec(R), ca.vec(P))
    nlp = {"x": w, "f": J, "g": ca.vertcat(*g), "p": params}
    solver = ca.nlpsol("mpc_ipopt", "ipopt", nlp, {
        "ipopt.print_level": 0, "print_time": 0, "ipopt.tol": 1e-9,
        "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-4, "ipopt.max_iter": 200,
        "ipopt.sb": "yes", "error_on_fail": False,
    })
    return solver, np.array(lbg), np.array(ubg)


@functools.lru_cache(maxsize=1)
def _blas_controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def _kkt_problem(H, g, A, lba, uba, lbx, ubx, w, lam_a, lam_x, tol: float = 1e-6) -> str:
    """Why (w, λ) is not a KKT point of the QP, or "" if it is (CasADi's sign convention:
    H w + g + Aᵀλ_a + λ_x = 0, λ > 0 on active upper bounds, λ < 0 on active lower bounds).

    Buffered calls carry no solver status, so the answer itself is checked. DAQP is a dual
    active-set method: its iterates stay dual feasible and it stops once the primal is feasible,
    so an iterate that stopped early shows up as primal infeasibility here. Complementarity is
    checked on the variable bounds only: on the pair of soft-tilt rows of one stage DAQP may
    return degenerate multipliers that cancel (+ρ on one, −ρ on the other) at an optimal primal.
    """
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(lam_a)) and np.all(np.isfinite(lam_x))):
        return "non-finite solution"
    Aw = A @ w
    # Rows (soft-tilt bounds in rad, rate bounds in N m) are accepted to 1e-3: DAQP's own
    # stopping test is scaled and leaves up to ~5e-4 there; the torque bounds are exact.
    row_tol = 1e-3
    if (np.any(w < lbx - tol) or np.any(w > ubx + tol) or np.any(Aw < lba - row_tol)
            or np.any(Aw > uba + row_tol)):
        return "infeasible answer"
    scale = 1.0 + np.max(np.abs(g))
    if np.max(np.abs(H @ w + g + A.T @ lam_a + lam_x)) > tol * scale:
        return "not stationary"
    slack = 1e-5 * scale
    if np.any((lam_x > slack) & (w < ubx - 1e-5)) or np.any((lam_x < -slack) & (w > lbx + 1e-5)):
        return "complementarity violated"
    return ""


class _BufferedCall:
    """Zero-copy evaluation of a CasADi Function on preallocated numpy arrays.

    Converting a 250×50 result through ``DM`` costs more than computing it; CasADi's buffer API
    lets the function read and write numpy memory directly.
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


# ----------------------------------------------------------------------------------------------


class MpcController:
    """Nonlinear MPC implementing the controller protocol (see module docstring).

    Build with :func:`build_mpc`. ``design`` is the discrete LQR at the MPC step that supplies
    the terminal cost, the initial guess and the fallback.
    """

    def __init__(self, model: Model, design: LqrDesign, cfg: MpcConfig, pieces: dict):
        self.model = model
        self.design = design
        self.config = cfg
        self.dt_s = cfg.dt_s
        self._pieces = pieces
        self._N = cfg.steps
        self._n = design.A.shape[0]
        self._E = reference_matrix(model)
        self._C = design.C_int
        self._integral = design.integral
        self._tilts = [model.index(name) for name in model.tilt_states]
        self._ref_t = None
        if not np.allclose(design.Q, np.diag(np.diag(design.Q))):
            raise ValueError("mpc: Q must be diagonal")
        self._q_diag = np.diag(design.Q).copy()
        self._P = design.S
        self._K = design.K
        self._heading = None if model.heading is None else model.index(model.heading[0])
        self._soft = cfg.tilt_constraint == "soft"
        self._Rbar = np.kron(np.eye(self._N), design.R)
        if cfg.backend == "rti":
            # Per-controller buffers: controllers in one process may run interleaved.
            self._condense = _BufferedCall(pieces["condense"])
            self._qp = _BufferedCall(pieces["qp"])
        elif cfg.backend == "rti_sparse":
            self._linearize = _BufferedCall(pieces["linearize"])
            self._qp = _BufferedCall(pieces["qp"])
            layout: OcpQpLayout = pieces["layout"]
            self._h = np.zeros(layout.h_sparsity.nnz())
            self._h[layout.h_R] = 2 * design.R
            self._h[layout.h_slack] = 2 * _SLACK_CURVATURE
            self._h[layout.h_Q] = 2 * design.Q
            self._lbx = np.full(layout.n_var, -np.inf)
            self._ubx = np.full(layout.n_var, np.inf)
            self._lba = np.zeros(layout.n_con)
            self._uba = np.zeros(layout.n_con)
            self._g = np.zeros(layout.n_var)
        self.reset(design.trim.x)

    # -- protocol -------------------------------------------------------------------------------
    def reset(self, x0: np.ndarray) -> None:
        """Forget the plan, the integral state and any preview."""
        # A full collection now, so that the one building the solver left due does not land in
        # the middle of a timed solve (it shows as 4 ms spikes in the first run otherwise).
        gc.collect()
        self._z = np.zeros(self._C.shape[0])
        self._X = None
        self._U = None
        self._plan_left = 0
        self._u_prev = np.array(self.design.trim.u, dtype=float)

    def set_reference(self, t: np.ndarray, reference: np.ndarray) -> None:
        """Reference samples (len(t), n_ref) for preview over the horizon (``simulate`` calls it)."""
        self._ref_t = np.asarray(t, float)
        self._ref = np.asarray(reference, float).T

    def step(self, t: float, x: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, StepInfo]:
        """Solve (or fall back) and return the torque to apply now."""
        start = time.perf_counter()
        if self._heading is not None:
            # The terminal cost and the LQR guess/fallback were made at yaw 0: use them in the
            # heading frame (the stage cost weighs both ball axes alike, so it needs no turning).
            T = heading_transform(self.model, float(x[self._heading]), self._n)
            self._P = T.T @ self.design.S @ T
            self._K = self.design.K @ T
        REF = self._preview(t, ref)
        xhat = np.concatenate([np.asarray(x, float), self._z])
        XR = self._x_ref(REF)
        if self._X is None:
            self._X, self._U = self._lqr_guess(xhat, XR, REF)
        try:
            if self.config.backend in ("rti", "rti_sparse"):
                solve = self._solve_rti if self.config.backend == "rti" else self._solve_rti_sparse
                # One BLAS thread: waking OpenBLAS's pool for 250×50 products costs 4–16 ms
                # spikes, far more than the products themselves.
                with _blas_controller().limit(limits=1, user_api="blas"):
                    ok, status, iters, X, U = solve(xhat, XR, REF)
            else:
                ok, status, iters, X, U = self._solve_ipopt(xhat, XR, REF)
        except (RuntimeError, np.linalg.LinAlgError, ValueError) as err:
            ok, status, iters, X, U = False, f"error: {str(err).splitlines()[0][:120]}", 0, None, None
        fallback = ""
        if ok:
            u = U[:, 0].copy()
            self._X, self._U = self._shift(X, U, REF)
            self._plan_left = self._N - 1
        elif self._plan_left > 0 and self._U is not None:
            # The previous plan, shifted once per failed step, is still a feasible torque sequence.
            u = self._U[:, 0].copy()
            self._X, self._U = self._shift(self._X, self._U, REF)
            self._plan_left -= 1
            fallback = "shifted_plan"
        else:
            err = xhat - XR[:, 0]
            u = self.design.trim.u - self._K @ err
            self._X = self._U = None
            fallback = "lqr"
        u = np.clip(np.nan_to_num(u, nan=0.0), -self.config.torque_limit_Nm, self.config.torque_limit_Nm)
        self._u_prev = u
        if self._integral:
            self._z = self._z + self.dt_s * (self._C @ (np.asarray(x, float) - XR[: self.model.nx, 0]))
        return u, StepInfo(ok, status, time.perf_counter() - start, iters, fallback)

    # -- pieces ---------------------------------------------------------------------------------
    def _preview(self, t: float, ref: np.ndarray) -> np.ndarray:
        """Reference over the horizon, (n_ref, N+1): positions then rates."""
        N, dt = self._N, self.dt_s
        half = len(ref) // 2
        tau = np.arange(N + 1) * dt
        if self._ref_t is None:
            # No preview given: hold the current rates, integrate the positions.
            ref = np.asarray(ref, float)
            rates = np.repeat(ref[half:, None], N + 1, axis=1)
            return np.vstack([ref[:half, None] + rates * tau, rates])
        times = t + tau
        out = np.vstack([np.interp(times, self._ref_t, row) for row in self._ref])
        beyond = times > self._ref_t[-1]
        if np.any(beyond):
            late = times[beyond] - self._ref_t[-1]
            out[:half, beyond] = self._ref[:half, -1:] + self._ref[half:, -1:] * late
            out[half:, beyond] = self._ref[half:, -1:]
        return out

    def _x_ref(self, REF: np.ndarray) -> np.ndarray:
        nx = self.model.nx
        XR = np.zeros((self._n, self._N + 1))
        XR[:nx] = self.design.trim.x[:, None] + self._E @ REF
        return XR

    def _lqr_guess(self, xhat, XR, REF):
        # First guess: the saturated discrete LQR rolled out on the linear model (no solver
        # calls); multiple shooting absorbs its mismatch with the nonlinear model.
        d = self.design
        X = np.zeros((self._n, self._N + 1))
        U = np.zeros((self.model.nu, self._N))
        X[:, 0] = xhat
        lim = self.config.torque_limit_Nm
        base = np.concatenate([d.trim.x, np.zeros(self._n - self.model.nx)])
        for k in range(self._N):
            U[:, k] = np.clip(d.trim.u - self._K @ (X[:, k] - XR[:, k]), -lim, lim)
            X[:, k + 1] = base + d.Ad @ (X[:, k] - base) + d.Bd @ (U[:, k] - d.trim.u)
        return X, U

    def _shift(self, X, U, REF):
        # The appended stage repeats the last state and applies the terminal LQR input; the next
        # iteration's continuity defect corrects it (that is what multiple shooting is for).
        lim = self.config.torque_limit_Nm
        XR_end = self._x_ref(REF)[:, -1]
        u_last = np.clip(self.design.trim.u - self._K @ (X[:, -1] - XR_end), -lim, lim)
        return np.column_stack([X[:, 1:], X[:, -1]]), np.column_stack([U[:, 1:], u_last])

    def _solve_rti(self, xhat, XR, REF):
        pc = self._pieces
        N, n, nu = self._N, self._n, self.model.nu
        X, U = self._X, self._U
        lim = self.config.torque_limit_Nm
        tilt_lim = math.radians(self.config.tilt_limit_deg)
        ok, status = True, "ok"
        for _ in range(self.config.sqp_iterations):
            c_flat, G_flat = self._condense(xhat, X, U, self.model.p, REF)
            c = c_flat.reshape(n, N, order="F")
            G = G_flat.reshape(n * N, N * nu, order="F")
            H, g = self._condensed_cost(c, G, X, U, XR)
            # Variables: δu (N·nu, stage-major) and one tilt slack s (exact L∞ penalty).
            M = N * nu
            Hs = np.zeros((M + 1, M + 1))
            Hs[:M, :M] = 2 * H
            Hs[M, M] = 2 * _SLACK_CURVATURE
            gs = np.concatenate([2 * g, [self.config.tilt_penalty]])
            A = np.zeros((pc["n_con"], M + 1))
            lba_parts, uba_parts = [], []
            for j, tilt in enumerate(self._tilts):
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
            rows = 2 * N * len(self._tilts)
            u_flat = U.ravel(order="F")
            if pc["rate"]:
                A[rows:, :-1] = np.kron(np.eye(N) - np.eye(N, k=-1), np.eye(nu))
                step = self.config.torque_rate_limit_Nm_s * self.dt_s
                prev = np.concatenate([self._u_prev, u_flat[:-nu]])
                du_nom = u_flat - prev
                lba = np.concatenate([lba, -step - du_nom])
                uba = np.concatenate([uba, step - du_nom])
            lbx = np.concatenate([-lim - u_flat, [0.0]])
            ubx = np.concatenate([lim - u_flat, [np.inf if self._soft else 0.0]])
            w, _, lam_a, lam_x = (r.copy() for r in self._qp(Hs, gs, A, lba, uba, lbx, ubx))
            problem = _kkt_problem(Hs, gs, A, lba, uba, lbx, ubx, w, lam_a, lam_x)
            if problem:
                return False, f"qp: {problem}", 0, None, None
            du = w[:-1].reshape(nu, N, order="F")
            U = U + du
            dX = c + (G @ w[:-1]).reshape(n, N, order="F")
            X = np.column_stack([xhat, X[:, 1:] + dX])
            if not np.all(np.isfinite(X)):
                return False, "non-finite prediction", 0, None, None
        return ok, status, self.config.sqp_iterations, X, U

    def _solve_rti_sparse(self, xhat, XR, REF):
        L: OcpQpLayout = self._pieces["layout"]
        N, n, nu = self._N, self._n, self.model.nu
        X, U = self._X, self._U
        lim = self.config.torque_limit_Nm
        tilt_lim = math.radians(self.config.tilt_limit_deg)
        h = self._h
        h[L.h_P] = 2 * self._P  # the terminal cost turns with the heading
        a = L.a_constant.copy()
        g, lbx, ubx, lba, uba = self._g, self._lbx, self._ubx, self._lba, self._uba
        g[L.slack_cols[0]] = self.config.tilt_penalty
        lbx[L.slack_cols[0]] = 0.0
        ubx[L.slack_cols[0]] = np.inf if self._soft else 0.0
        for _ in range(self.config.sqp_iterations):
            A_flat, B_flat, d_flat = self._linearize(X, U, self.model.p, REF)
            a[L.a_A] = A_flat.reshape(n, n, N, order="F").transpose(2, 0, 1)
            a[L.a_B] = B_flat.reshape(n, nu, N, order="F").transpose(2, 0, 1)
            E = X - XR
            g[L.x_cols[:N]] = (2 * self._q_diag[:, None] * E[:, :N]).T
            g[L.x_cols[N]] = 2 * self._P @ E[:, N]
            g[L.u_cols] = (2 * self.design.R @ (U - self.design.trim.u[:, None])).T
            lbx[L.x_cols[0]] = ubx[L.x_cols[0]] = xhat - X[:, 0]
            lbx[L.u_cols] = (-lim - U).T
            ubx[L.u_cols] = (lim - U).T
            d = -d_flat.reshape(n, N, order="F").T
            lba[L.dyn_rows] = d
            uba[L.dyn_rows] = d
            for j, tilt in enumerate(self._tilts):
                psi = X[tilt, 1:]
                lba[L.tilt_rows[:, j, 0]] = -np.inf
                uba[L.tilt_rows[:, j, 0]] = tilt_lim - psi
                lba[L.tilt_rows[:, j, 1]] = -tilt_lim - psi
                uba[L.tilt_rows[:, j, 1]] = np.inf
            w, _, lam_a, lam_x = (r.copy() for r in self._qp(h, g, a, lba, uba, lbx, ubx))
            Hm, Am = L.csc(h, L.h_sparsity), L.csc(a, L.a_sparsity)
            lam_a, lam_x = L.completed_multipliers(a[L.a_A], Hm, g, Am, w, lam_a, lam_x)
            problem = _kkt_problem(Hm, g, Am, lba, uba, lbx, ubx, w, lam_a, lam_x)
            if problem:
                return False, f"qp: {problem}", 0, None, None
            U = U + w[L.u_cols].T
            X = X + w[L.x_cols].T
            if not np.all(np.isfinite(X)):
                return False, "non-finite prediction", 0, None, None
        return True, "ok", self.config.sqp_iterations, X, U

    def _condensed_cost(self, c, G, X, U, XR):
        """H, g of Σ_{k=1}^{N-1} ‖e_k‖²_Q + ‖e_N‖²_P + Σ ‖u_k − u_trim‖²_R in δu (halved)."""
        N, n = self._N, self._n
        G3 = G.reshape(N, n, -1)
        E = (X[:, 1:] + c - XR[:, 1:]).T  # (N, n) prediction errors at δu = 0
        q = self._q_diag
        head = G3[:-1] * q[None, :, None]
        H = head.reshape(-1, G.shape[1]).T @ G3[:-1].reshape(-1, G.shape[1])
        H += G3[-1].T @ self._P @ G3[-1]
        g = np.einsum("kim,ki->m", head, E[:-1]) + G3[-1].T @ (self._P @ E[-1])
        H += self._Rbar
        g += self._Rbar @ (U.ravel(order="F") - np.tile(self.design.trim.u, N))
        return H, g

    def _solve_ipopt(self, xhat, XR, REF):
        pc = self._pieces
        N, n, nu = self._N, self._n, self.model.nu
        solver, lbg, ubg = pc["ipopt"]
        lim = self.config.torque_limit_Nm
        w0 = np.concatenate([self._X.ravel(order="F"), self._U.ravel(order="F"), [0.0]])
        lbx = np.concatenate([np.full(n * (N + 1), -np.inf), np.full(nu * N, -lim), [0.0]])
        ubx = np.concatenate([np.full(n * (N + 1), np.inf), np.full(nu * N, lim),
                              [np.inf if self._soft else 0.0]])
        d = self.design
        params = np.concatenate([xhat, XR.ravel(order="F"), d.trim.u, REF.ravel(order="F"),
                                 self.model.p, self._u_prev, d.Q.ravel(order="F"),
                                 d.R.ravel(order="F"), d.S.ravel(order="F")])
        sol = solver(x0=w0, p=params, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = solver.stats()
        ok = bool(stats.get("success", False))
        w = np.array(sol["x"]).ravel()
        X = w[: n * (N + 1)].reshape(n, N + 1, order="F")
        U = w[n * (N + 1) : n * (N + 1) + nu * N].reshape(nu, N, order="F")
        return ok, str(stats.get("return_status")), int(stats.get("iter_count", 0)), X, U


def build_mpc(
    model: Model,
    *,
    Q: np.ndarray,
    R: np.ndarray,
    integral: bool = True,
    config: MpcConfig | None = None,
    trim: TrimPoint | None = None,
) -> MpcController:
    """Build an MPC controller ready to use (compiled pieces are cached per structure).

    Parameters
    ----------
    model : Model
        Prediction model (its smooth-friction form and parameter values).
    Q, R : numpy.ndarray
        Weights, as for :func:`workbench.control.lqr.design_lqr` (integral state last).
    integral : bool
        Integral action on the ball angle, as the LQR.
    config : MpcConfig, optional
    trim : TrimPoint, optional
        Operating point (default: the model's static equilibrium).

    Raises
    ------
    ValueError
        For bad weights or settings, or no trim point.
    """
    cfg = MpcConfig() if config is None else config
    _blas_controller()  # scanning the loaded libraries takes milliseconds: not in the first solve
    design = design_lqr(model, Q=Q, R=R, integral=integral, discrete_hz=1.0 / cfg.dt_s, trim=trim)
    N, n, nu = cfg.steps, design.A.shape[0], model.nu
    rate = cfg.torque_rate_limit_Nm_s is not None
    # Compiled pieces depend on the structure only; weights, gains and parameters are inputs.
    key = (id(model.f_smooth_p), cfg.dt_s, N, integral, design.C_int.tobytes(), cfg.backend, rate)
    if cfg.backend == "ipopt":
        # IPOPT's NLP has the bounds and the penalty built in; the RTI QP takes them at run time.
        key += (cfg.tilt_limit_deg, cfg.tilt_penalty, cfg.torque_rate_limit_Nm_s)
    entry = _CACHE.get(key)
    if entry is None or entry[0] is not model.f_smooth_p:
        F = _stage_function(model, cfg.dt_s, integral, design.C_int)
        pieces = {"F": F, "rate": rate}
        if cfg.backend == "rti":
            lin = _stage_linearization(model, cfg.dt_s, integral, design.C_int)
            pieces["condense"] = _condenser(lin, N, n, nu)
            n_con = 2 * N * len(model.tilt_states) + (N * nu if rate else 0)
            pieces["n_con"] = n_con
            pieces["qp"] = ca.conic("mpc_qp", "daqp", {
                "h": ca.Sparsity.dense(N * nu + 1, N * nu + 1),
                "a": ca.Sparsity.dense(n_con, N * nu + 1),
            }, {"error_on_fail": False})
        elif cfg.backend == "rti_sparse":
            lin = _stage_linearization(model, cfg.dt_s, integral, design.C_int)
            pieces["linearize"] = _linearizer(lin, N)
            layout = ocp_qp_layout(N, n, nu, [model.index(t) for t in model.tilt_states])
            pieces["layout"] = layout
            hpipm = ca.conic("mpc_ocp_qp", "hpipm", {
                "h": layout.h_sparsity, "a": layout.a_sparsity,
            }, {"N": N, "nx": layout.nx, "nu": layout.nu_stage, "ng": layout.ng,
                # speed_abs: stop on the absolute complementarity gap without computing
                # residuals each iteration; the answer is KKT-checked afterwards anyway.
                "hpipm": {"mode": "speed_abs", "iter_max": 50, "warm_start": 0},
                "error_on_fail": False})
            # Only the seven data inputs: given (zero) x0 / lam_x0 / lam_a0 buffers, the HPIPM
            # interface starts from them and returns wrong answers on most problems after the
            # first; called through a wrapper they are left unset, as in a plain call.
            names = hpipm.name_in()[:7]
            ins = [ca.MX.sym(name, hpipm.sparsity_in(i)) for i, name in enumerate(names)]
            outs = hpipm.call(dict(zip(names, ins)))
            pieces["qp"] = ca.Function("mpc_ocp_qp_data", ins, [outs[k] for k in hpipm.name_out()],
                                       names, hpipm.name_out())
        else:
            pieces["ipopt"] = _ipopt_solver(F, N, n, nu, cfg, [model.index(t) for t in model.tilt_states], rate)
        entry = (model.f_smooth_p, pieces)
        _CACHE[key] = entry
    return MpcController(model, design, cfg, entry[1])

