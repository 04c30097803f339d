"""The MPC as a controller: preview, first guess, the back end's solve, shifting and fallbacks.

Q and R are the LQR design's; P is the discrete-time Riccati solution at the MPC step, so with no
constraint active the MPC's first move is the discrete LQR's. The reference trajectory over the
horizon comes from the scenario (preview).

Cold start. A sample without a plan (the first, or after the LQR fallback) starts from the
reference trajectory — the measured state, then the reference states, the trim input — and the
RTI back ends iterate the SQP to convergence on it (``cold_start_iterations``). The earlier first
guess, the saturated LQR rolled out on the linear model, diverges over a long horizon from a
large tilt (3000° of pitch over 2 s from 18°): linearized along it, every QP was nonsense and the
MPC fell where a short horizon recovered (issue 18).

Failure is data: each step reports status, iterations and solve time. When a solve fails, the
controller applies the previous plan shifted by one step (``fallback="shifted_plan"``) while it
has one left, then the discrete LQR (``fallback="lqr"``); either way the torque is clipped to the
limit and the step is counted.
"""

from __future__ import annotations

import gc
import time
import warnings

import numpy as np

from workbench.control.feedback import reference_matrix
from workbench.control.lqr import design_lqr
from workbench.control.mpc.backends import BACKENDS
from workbench.control.mpc.compiled_step import CompiledRti
from workbench.control.mpc.config import MpcConfig
from workbench.control.mpc.problem import MpcProblem, Plan, SolveResult, StepData, drive_envelope
from workbench.control.mpc.qp import warm_up
from workbench.control.mpc.rti_c import ERROR_CODE, FALLBACKS, FLAG_INDEX
from workbench.control.mpc.rti_step import STATUS_TEXT
from workbench.models.base import Model, TrimPoint, heading_transform
from workbench.numerics.jit import will_compile
from workbench.numerics.ordered import ordered_matvec
from workbench.sim.protocol import Controller, StepInfo

__all__ = ["MpcController", "build_mpc", "mpc_problem"]

# The back ends whose whole step is one compiled call.
COMPILED_BACKENDS = ("rti", "rti_sparse")
_STATUS = {0: "ok", **STATUS_TEXT, ERROR_CODE: "error: a compiled function reported an error"}


def _compiled_info(flags: np.ndarray, step_s: float, preparation_s: float = 0.0,
                   feedback_s: float = 0.0, initialization_s: float = 0.0) -> StepInfo:
    """The report of a compiled step from the flags it left (times in s)."""
    flags = flags.tolist()
    code = flags[FLAG_INDEX["qp_status"]]
    return StepInfo(code == 0, _STATUS[code], step_s, flags[FLAG_INDEX["iterations"]],
                    FALLBACKS[flags[FLAG_INDEX["fallback"]]], preparation_s, feedback_s,
                    initialization_s, flags[FLAG_INDEX["riccati_answers"]])


class MpcController(Controller):
    """Nonlinear MPC implementing the controller protocol (see module docstring).

    Build with :func:`build_mpc`. ``design`` is the discrete LQR at the MPC step that supplies
    the terminal cost, the initial guess and the fallback.

    With the ``rti`` or ``rti_sparse`` back end and a C compiler (``compile_mode`` ``auto`` or
    ``jit``), a step is one compiled call (:mod:`workbench.control.mpc.compiled_step`): the same
    arithmetic as the Python sequence of phases below, in C. ``whole_step=False`` keeps that sequence (the
    reference the compiled step is tested against).
    """

    def __init__(self, problem: MpcProblem, whole_step: bool = True):
        design = problem.design
        if not np.allclose(design.Q, np.diag(np.diag(design.Q))):
            raise ValueError("mpc: Q must be diagonal")
        self.problem = problem
        self.model = problem.model
        self.design = design
        self.config = problem.config
        self.dt_s = problem.config.dt_s
        self._compiled: CompiledRti | None = None
        if (whole_step and problem.config.backend in COMPILED_BACKENDS
                and will_compile(problem.compile_mode)):
            try:
                self._compiled = CompiledRti(problem)
            except RuntimeError as err:
                if problem.compile_mode == "jit":
                    raise
                # auto: a compiler that cannot build the whole step (another linker, a warning
                # this one treats as an error, no HPIPM libraries for rti_sparse) leaves the
                # Python sequence, which needs less.
                warnings.warn(f"mpc: the {problem.config.backend} step could not be compiled "
                              f"whole; using its Python sequence of phases "
                              f"({str(err).splitlines()[0][:200]})",
                              RuntimeWarning, stacklevel=2)
        if self._compiled is not None:
            self._backend = None
            self._x_in = np.zeros(self.model.nx)
            self._u_out = np.zeros(self.model.nu)
            self._preview_one = np.zeros((problem.N + 1, len(self.model.reference_states)))
            self._addresses = (self._x_in.ctypes.data, self._u_out.ctypes.data,
                               self._preview_one.ctypes.data)
            self._previews: np.ndarray | None = None
            self._first: _PreparedFirst | None = None
            self._x0: np.ndarray | None = None
        else:
            self._backend = BACKENDS[problem.config.backend](problem)
        self._E = reference_matrix(problem.model)
        self._heading = None if self.model.heading is None else self.model.index(self.model.heading[0])
        self._ref_t: np.ndarray | None = None
        self._ref = np.zeros((0, 0))
        self._horizons: _Horizons | None = None
        self._trim_x = self.design.trim.x[:, None]
        self.reset(design.trim.x)

    @property
    def trim(self) -> TrimPoint:
        """The operating point of the LQR design behind the terminal cost."""
        return self.design.trim

    @property
    def plan(self) -> Plan | None:
        """The plan the controller holds (shifted after every step), None when it has none."""
        if self._compiled is not None:
            return self._compiled.plan()
        return self._plan

    @property
    def whole_step(self) -> bool:
        """Whether a step is one compiled call."""
        return self._compiled is not None

    # -- protocol -------------------------------------------------------------------------------
    def reset(self, x0: np.ndarray) -> None:
        """Forget the plan, the integral state and any preview."""
        # A full collection now, so that the one building the solver left due does not land in
        # the middle of a timed solve (it shows as 4 ms spikes in the first run otherwise).
        gc.collect()
        if self._compiled is not None:
            self._compiled.reset()
            self._x0 = np.array(x0, float)
            self._first = None
        self._z = np.zeros(self.design.C_int.shape[0])
        self._plan = None
        self._plan_left = 0
        self._u_prev = np.array(self.design.trim.u, dtype=float)

    def set_reference(self, t: np.ndarray, reference: np.ndarray) -> None:
        """Reference samples (len(t), n_ref) for preview over the horizon (``simulate`` calls it).

        The previews and state references of the steps at the sample times ``t`` are formed here,
        all at once (see :class:`_Horizons`); a step at another time forms its own.
        """
        self._ref_t = np.asarray(t, float)
        self._ref = np.asarray(reference, float).T
        self._horizons = _Horizons.tabulate(self)
        if self._compiled is not None:
            self._first = None  # prepared for another reference
            # The compiled step reads a preview stage-major ((N+1) × n_ref per step).
            self._previews = None if self._horizons is None else np.ascontiguousarray(
                self._horizons.REF.transpose(0, 2, 1))
            if self._previews is not None:
                self._previews_at = (self._previews.ctypes.data, self._previews[0].nbytes)
                self._first = _PreparedFirst.prepare(self)

    def step(self, t: float, x: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, StepInfo]:
        """Solve (or fall back) and return the torque to apply now."""
        if self._compiled is not None:
            return self._whole_step(t, x, ref)
        start = time.perf_counter()
        P, K = self.design.S, self.design.K
        if self._heading is not None:
            # The terminal cost and the LQR guess/fallback were made at yaw 0: use them in the
            # heading frame (the stage cost weighs both ball axes alike, so it needs no turning).
            T = heading_transform(self.model, float(x[self._heading]), self.problem.n)
            P, K = T.T @ self.design.S @ T, self.design.K @ T
        REF, XR = self._horizon(t, ref)
        xhat = np.concatenate([np.asarray(x, float), self._z])
        cold = self._plan is None
        if cold:
            self._plan = self._reference_guess(xhat, XR)
        data = StepData(xhat=xhat, XR=XR, REF=REF, u_prev=self._u_prev, P=P, cold=cold)
        try:
            result = self._solve(data, self.config.cold_start_iterations if cold else 1)
        except (RuntimeError, np.linalg.LinAlgError, ValueError) as err:
            result = SolveResult(False, f"error: {str(err).splitlines()[0][:120]}", 0)
        fallback = ""
        if result.success and result.plan is not None:
            u = result.plan.U[:, 0].copy()
            self._plan = self._shift(result.plan, XR, K)
            self._plan_left = self.problem.N - 1
        elif self._plan_left > 0:
            # The previous plan, shifted once per failed step, is still a feasible torque sequence.
            u = self._plan.U[:, 0].copy()
            self._plan = self._shift(self._plan, XR, K)
            self._plan_left -= 1
            fallback = "shifted_plan"
        else:
            u = self.design.trim.u - ordered_matvec(K, xhat - XR[:, 0])
            self._plan = None
            fallback = "lqr"
        limit = self.problem.torque_limit_Nm
        # ±inf clip to the limit (np.minimum/maximum: np.clip's dispatch costs more than this).
        u = np.minimum(np.maximum(np.where(np.isnan(u), 0.0, u), -limit), limit)
        self._u_prev = u
        if self.design.integral:
            self._z = self._z + self.dt_s * ordered_matvec(
                self.design.C_int, np.asarray(x, float) - XR[: self.model.nx, 0])
        return u, StepInfo(result.success, result.status, time.perf_counter() - start,
                           result.iterations, fallback, result.preparation_s, result.feedback_s)

    def _whole_step(self, t: float, x: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, StepInfo]:
        """The step as one compiled call (see the class docstring)."""
        start = time.perf_counter()
        compiled = self._compiled
        first, self._first = self._first, None
        if first is not None and first.applies(t, x):
            return first.apply(compiled, self._u_out), first.info(time.perf_counter() - start)
        x_address, u_address, one_address = self._addresses
        k = None if self._previews is None else self._horizons.index.get(t)
        if k is None:
            self._preview_one[...] = self._preview(t, ref).T
            preview_address = one_address
        else:
            base, stride = self._previews_at
            preview_address = base + k * stride
        self._x_in[:] = x
        compiled.step(x_address, preview_address, u_address)
        prepare_s, feedback_s = compiled.times.tolist()
        return self._u_out.copy(), _compiled_info(compiled.flags, time.perf_counter() - start,
                                                  prepare_s, feedback_s)

    # -- pieces ---------------------------------------------------------------------------------
    def _solve(self, data: StepData, rounds: int) -> SolveResult:
        """The back end's solve, repeated up to ``rounds`` times until the inputs settle (a cold
        start); one round is the real-time iteration. IPOPT converges in one."""
        plan, iterations = self._plan, 0
        prepare_s = feedback_s = 0.0
        settled = 1e-6 * self.problem.torque_limit_Nm
        for _ in range(1 if self._backend.converges else rounds):
            result = self._backend.solve(plan, data)
            iterations += result.iterations
            prepare_s += result.preparation_s
            feedback_s += result.feedback_s
            if not result.success:
                return SolveResult(False, result.status, iterations, None, prepare_s, feedback_s)
            if rounds == 1:  # the real-time iteration: nothing to compare
                plan = result.plan
                break
            change = float(np.max(np.abs(result.plan.U - plan.U)))
            plan = result.plan
            if change <= settled:
                break
        return SolveResult(True, result.status, iterations, plan, prepare_s, feedback_s)

    def _horizon(self, t: float, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(REF, XR): the reference over the horizon and the state reference, tabulated or formed."""
        if self._horizons is not None:
            k = self._horizons.index.get(t)
            if k is not None:
                return self._horizons.REF[k], self._horizons.XR[k]
        REF = self._preview(t, ref)
        return REF, self._x_ref(REF)

    def _preview(self, t: float, ref: np.ndarray) -> np.ndarray:
        """Reference over the horizon, (n_ref, N+1): positions then rates."""
        N, dt = self.problem.N, self.dt_s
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
        XR = np.zeros((self.problem.n, self.problem.N + 1))
        XR[:nx] = self._trim_x + self._E @ REF
        return XR

    def _reference_guess(self, xhat: np.ndarray, XR: np.ndarray) -> Plan:
        # Bounded by construction: the measurement, then the reference, at the trim input.
        # Multiple shooting carries the mismatch as continuity defects, which the cold-start
        # iterations remove (a roll-out of any law can diverge over a long horizon).
        X = XR.copy()
        X[:, 0] = xhat
        return Plan(X, np.tile(self.design.trim.u[:, None], (1, self.problem.N)))

    def _shift(self, plan: Plan, XR: np.ndarray, K: np.ndarray) -> Plan:
        # The appended stage repeats the last state and applies the terminal LQR input; the next
        # iteration's continuity defect corrects it (that is what multiple shooting is for).
        lim = self.problem.torque_limit_Nm
        X, U = plan.X, plan.U
        X_next, U_next = np.empty_like(X), np.empty_like(U)
        X_next[:, :-1] = X[:, 1:]
        X_next[:, -1] = X[:, -1]
        U_next[:, :-1] = U[:, 1:]
        U_next[:, -1] = np.minimum(np.maximum(
            self.design.trim.u - ordered_matvec(K, X[:, -1] - XR[:, -1]), -lim), lim)
        return Plan(X_next, U_next)


class _PreparedFirst:
    """A run's first step, computed when the run starts (``reset``, then ``set_reference``).

    The first sample has no plan: the SQP is iterated to convergence from the reference
    trajectory (a cold start, several times a real-time iteration's work). For the state the run
    starts from it is done before the loop, as an RTI controller is initialized on a robot before
    its loop is closed, and the first step applies the result. It applies only to exactly those
    inputs — the initial state, bit for bit, at the reference's first sample time — so its
    numbers are the step's own; any other first step (a sensed or estimated state) cold-starts
    in the step as before.
    """

    def __init__(self, t0: float, x0: np.ndarray, state: np.ndarray, flags: np.ndarray,
                 u: np.ndarray, seconds: float):
        self._t0, self._x0 = t0, x0.tobytes()
        self._state, self._flags, self._u, self._seconds = state, flags, u, seconds

    @classmethod
    def prepare(cls, mpc: MpcController) -> _PreparedFirst | None:
        """Step ``mpc``'s compiled controller once at its initial state and first sample time,
        keep what that step leaves, and put the controller back as it was."""
        compiled, x0 = mpc._compiled, mpc._x0
        if x0 is None or x0.shape != mpc._x_in.shape or not np.all(np.isfinite(x0)):
            return None
        t0 = float(mpc._ref_t[0])
        before, flags_before = compiled.state.copy(), compiled.flags.copy()
        x_address, u_address, _ = mpc._addresses
        base, _ = mpc._previews_at
        mpc._x_in[:] = x0
        start = time.perf_counter()
        compiled.step(x_address, base, u_address)
        seconds = time.perf_counter() - start
        prepared = cls(t0, x0.copy(), compiled.state.copy(), compiled.flags.copy(),
                       mpc._u_out.copy(), seconds)
        compiled.state[...] = before
        compiled.flags[...] = flags_before
        return prepared

    def applies(self, t: float, x: np.ndarray) -> bool:
        """Whether a step at ``t`` for state ``x`` is the prepared one (bit for bit: -0.0 is
        not 0.0)."""
        x = np.asarray(x, float)
        return t == self._t0 and x.shape == (len(self._x0) // 8,) and x.tobytes() == self._x0

    def apply(self, compiled: CompiledRti, u_out: np.ndarray) -> np.ndarray:
        """Leave the controller as the prepared step left it; its torque."""
        compiled.state[...] = self._state
        compiled.flags[...] = self._flags
        u_out[...] = self._u
        return self._u.copy()

    def info(self, step_s: float) -> StepInfo:
        """The step's report: its own time in the loop (applying the result), no phases in it,
        and the cold start done before the run as its ``initialization_time_s``."""
        return _compiled_info(self._flags, step_s, initialization_s=self._seconds)


class _Horizons:
    """The previews and state references of the steps at the reference's own sample times.

    A step at one of them reads its two arrays here: forming them per step (interpolation,
    stacking, the state reference) was a third of the step's Python time. Every element is the
    per-step formula's own arithmetic, elementwise (E selects: its products are exact), so a
    tabulated step sees exactly the numbers a formed one would.

    Attributes
    ----------
    index : dict
        Sample time [s] -> row.
    REF : numpy.ndarray, shape (K, n_ref, N+1)
    XR : numpy.ndarray, shape (K, n, N+1)
    """

    # Elements at most (32 MB); a longer run forms its horizons per step.
    LIMIT = 4_000_000

    def __init__(self, index: dict, REF: np.ndarray, XR: np.ndarray):
        self.index, self.REF, self.XR = index, REF, XR

    @classmethod
    def tabulate(cls, mpc: MpcController) -> _Horizons | None:
        """The table of ``mpc``'s reference (as :meth:`MpcController._preview` and ``_x_ref``
        form each), None when it would be too large."""
        t_ref, ref = mpc._ref_t, mpc._ref
        N, n, nx = mpc.problem.N, mpc.problem.n, mpc.model.nx
        K, n_ref = t_ref.size, ref.shape[0]
        if K == 0 or K * (N + 1) * (n + n_ref) > cls.LIMIT:
            return None
        half = n_ref // 2
        times = t_ref[:, None] + np.arange(N + 1) * mpc.dt_s  # row k: t_k + tau
        REF = np.stack([np.interp(times, t_ref, row) for row in ref], axis=1)
        beyond = times > t_ref[-1]
        if np.any(beyond):
            late = (times - t_ref[-1])[:, None, :]
            past = beyond[:, None, :]
            REF[:, :half] = np.where(past, ref[:half, -1, None] + ref[half:, -1, None] * late,
                                     REF[:, :half])
            REF[:, half:] = np.where(past, ref[half:, -1, None], REF[:, half:])
        XR = np.zeros((K, n, N + 1))
        XR[:, :nx] = mpc._trim_x + np.matmul(mpc._E, REF)
        REF.flags.writeable = XR.flags.writeable = False  # steps share them
        index: dict[float, int] = {}
        for k, time_s in enumerate(t_ref.tolist()):
            index.setdefault(time_s, k)
        return cls(index, REF, XR)


def mpc_problem(
    model: Model,
    *,
    Q: np.ndarray,
    R: np.ndarray,
    integral: bool = True,
    config: MpcConfig | None = None,
    trim: TrimPoint | None = None,
    compile_mode: str = "auto",
    threads: int = 1,
) -> MpcProblem:
    """The MPC's problem (its discrete LQR design included), without building a back end.

    Parameters are those of :func:`build_mpc`. Exporting the controller as C needs this only.
    """
    cfg = MpcConfig() if config is None else config
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads: must be an integer >= 1, got {threads!r}")
    if threads > 1 and cfg.backend != "rti_sparse":
        raise ValueError(f"threads: {threads} threads need the rti_sparse back end (its compiled "
                         f"step linearizes the stages on them); mpc.backend is {cfg.backend!r}")
    design = design_lqr(model, Q=Q, R=R, integral=integral, discrete_hz=1.0 / cfg.dt_s, trim=trim)
    return MpcProblem(
        model=model, design=design, config=cfg,
        torque_limit_Nm=cfg.torque_limit(model.drive.torque_limit_Nm),
        tilt_indices=tuple(model.index(name) for name in model.tilt_states),
        envelope=drive_envelope(model), compile_mode=compile_mode, threads=threads,
    )


def build_mpc(
    model: Model,
    *,
    Q: np.ndarray,
    R: np.ndarray,
    integral: bool = True,
    config: MpcConfig | None = None,
    trim: TrimPoint | None = None,
    compile_mode: str = "auto",
    whole_step: bool = True,
    threads: int = 1,
) -> MpcController:
    """Build an MPC controller ready to use (compiled pieces are memoized per structure).

    Parameters
    ----------
    model : Model
        Prediction model (its smooth-friction form, parameter values and drive limit).
    Q, R : numpy.ndarray
        Weights, as for :func:`workbench.control.lqr.design_lqr` (integral state last).
    integral : bool
        Integral action on the ball angle, as the LQR.
    config : MpcConfig, optional
    trim : TrimPoint, optional
        Operating point (default: the model's static equilibrium).
    compile_mode : {"auto", "jit", "none"}
        Compile the ``rti`` back end's arithmetic to C (``auto``: when a compiler exists);
        ``none`` evaluates it in CasADi's virtual machine — slower steps, no build time.
    whole_step : bool
        With ``rti`` and compilation: each step one compiled call (default), or (False) the
        Python sequence of compiled phases — the same arithmetic, the reference it is tested
        against.
    threads : int
        With ``rti_sparse`` and its compiled step: threads the horizon's stages are linearized
        on (OpenMP). The same answers, bit for bit; faster where cores are free (2 threads:
        about 0.16 ms less per 3-D step on a 2-core machine, ``docs/mpc.md``), slower where
        they are not — keep 1 in a sweep whose workers use every core.

    Raises
    ------
    ValueError
        For bad weights or settings, or no trim point.
    """
    warm_up()
    return MpcController(mpc_problem(model, Q=Q, R=R, integral=integral, config=config, trim=trim,
                                     compile_mode=compile_mode, threads=threads),
                         whole_step=whole_step)
