"""``rti``: real-time iteration with the QP condensed onto the inputs, solved by DAQP.

One Gauss–Newton SQP step per sample on the multiple-shooting problem, linearized along the
shifted previous plan, condensed onto the inputs (states eliminated by the linear recursion,
continuity defects kept) and solved as a dense QP by DAQP (a dual active-set solver that ships
with CasADi). ``sqp_iterations`` > 1 iterates to convergence. Each iteration is two calls of
compiled code (:mod:`workbench.control.mpc.rti_step`): the preparation, which needs only the plan
and the reference, and the feedback, which takes the measured state; their times are reported
separately (``StepInfo.preparation_time_s``, ``feedback_time_s``), as acados reports them. Fast for short horizons; the
condensed Hessian grows with N² and its conditioning with the unstable model's growth over the
horizon, so long horizons want ``rti_sparse``.
"""

from __future__ import annotations

import time

import numpy as np

from workbench.control.mpc.problem import MpcProblem, Plan, SolveResult, StepData
from workbench.control.mpc.qp import BufferedCall
from workbench.control.mpc.rti_step import PREPARE_INPUTS, STATUS_TEXT, RtiStep, build_rti_step, step_constants
from workbench.numerics.memo import Memo

__all__ = ["CondensedRti", "hessian_condition"]


_PIECES = Memo("condensed RTI steps")


def _shaped(buffer: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A flat input buffer seen as its matrix, column-major (CasADi's layout); a column vector as
    1-D, as callers hold it. Assigning into the view is one copy, without a flat temporary."""
    rows, cols = size
    return buffer if cols == 1 else buffer.reshape((rows, cols), order="F")


class _Chained:
    """The preparation and feedback of one RTI step on preallocated numpy buffers, the
    preparation's outputs bound to the feedback's inputs (no copy between the phases)."""

    def __init__(self, step: RtiStep, fixed: dict[int, np.ndarray]):
        self._prepare = BufferedCall(step.prepare)
        self._out_names = list(step.prepare.name_out())
        # Inputs fixed for the controller (parameters, weights, limits) are written once.
        for index, value in fixed.items():
            self._prepare.args[index][:] = np.ravel(value, order="F")
        self._varying = [i for i in range(step.prepare.n_in()) if i not in fixed]
        # Each varying input's buffer seen in its own shape, column-major (CasADi's layout):
        # one copy into it, no flattened temporary.
        prep = step.prepare
        self._views = [_shaped(self._prepare.args[i], prep.size_in(i)) for i in self._varying]
        fb = step.feedback
        self._buffer, self._eval = fb.buffer()
        n_prep = step.prepare.n_out()
        self._inputs = [np.zeros(fb.nnz_in(i)) for i in range(n_prep, fb.n_in())]
        self.outputs = [np.zeros(fb.nnz_out(i)) for i in range(fb.n_out())]
        self._feedback_views = [_shaped(array, fb.size_in(n_prep + i))
                                for i, array in enumerate(self._inputs)]
        for i, array in enumerate(self._prepare.res):
            self._buffer.set_arg(i, memoryview(array))
        for i, array in enumerate(self._inputs):
            self._buffer.set_arg(n_prep + i, memoryview(array))
        for i, array in enumerate(self.outputs):
            self._buffer.set_res(i, memoryview(array))

    def prepare(self, *values: np.ndarray) -> None:
        """The preparation on the varying inputs (X, U, REF, XR, P, u_prev, in order)."""
        for view, value in zip(self._views, values):
            view[...] = value
        self._prepare.eval()

    def prepared(self, name: str) -> np.ndarray:
        """The last preparation's output ``name`` (its buffer, column-major)."""
        return self._prepare.res[self._out_names.index(name)]

    def feedback(self, X0: np.ndarray, U: np.ndarray, xhat: np.ndarray) -> list[np.ndarray]:
        for view, value in zip(self._feedback_views, (X0, U, xhat)):
            view[...] = value
        self._eval()
        return self.outputs


class CondensedRti:
    """The ``rti`` back end (see module docstring) for one controller's problem."""

    converges = False  # one solve is one SQP step: a cold start iterates it

    def __init__(self, problem: MpcProblem):
        step = _PIECES.get(("rti", problem.compile_mode) + problem.structure
                           + (len(problem.tilt_indices),),
                           lambda: build_rti_step(problem, compile_mode=problem.compile_mode),
                           anchors=(problem.model.f_smooth_p,))
        self._problem = problem
        constants = step_constants(problem)
        fixed = {PREPARE_INPUTS.index(name): value for name, value in constants.items()}
        fixed[PREPARE_INPUTS.index("p")] = np.asarray(problem.model.p, float)
        self._step = _Chained(step, fixed)

    def solve(self, guess: Plan, data: StepData) -> SolveResult:
        """``sqp_iterations`` real-time iterations from ``guess``: each a preparation (linearize
        and condense along the plan) and a feedback (the QP for the measured state, its KKT check
        and the new plan), timed separately. A falling robot's plan may overflow; the check
        reports it, so numpy need not warn."""
        pb = self._problem
        N, n, nu = pb.N, pb.n, pb.nu
        X, U = guess.X, guess.U
        prepare_s = feedback_s = 0.0
        with np.errstate(over="ignore", invalid="ignore"):
            for _ in range(pb.config.sqp_iterations):
                start = time.perf_counter()
                self._step.prepare(X, U, data.REF, data.XR, data.P, data.u_prev)
                middle = time.perf_counter()
                U_new, X_new, status, _ = self._step.feedback(X[:, 0], U, data.xhat)
                end = time.perf_counter()
                prepare_s += middle - start
                feedback_s += end - middle
                code = int(status[0])
                if code:
                    return SolveResult(False, STATUS_TEXT[code], 0, None, prepare_s, feedback_s)
                U = U_new.reshape(nu, N, order="F").copy()
                X = X_new.reshape(n, N + 1, order="F").copy()
        return SolveResult(True, "ok", pb.config.sqp_iterations, Plan(X, U), prepare_s, feedback_s)


def hessian_condition(problem: MpcProblem) -> float:
    """2-norm condition number of the condensed QP's Hessian at the design's trim.

    The preparation is evaluated on the plan that rests at the trim (states at the trim,
    integral states zero, inputs at the trim torque, the reference at rest). The Hessian is
    Γᵀ Q̄ Γ + R̄ with Γ the inputs' effect on the predicted states: for an unstable model it grows
    with the horizon like the open loop's growth e^{λ T}. What a factorization in a given
    precision can resolve is cond ≲ 1/ε (float32: ε ≈ 1.2e-7).

    Returns
    -------
    float
        ``numpy.linalg.cond(H)`` (inf for a singular H).
    """
    rti = CondensedRti(problem)
    N, n = problem.N, problem.n
    trim = problem.design.trim
    x_rest = np.concatenate([trim.x, np.zeros(n - trim.x.size)])
    X = np.tile(x_rest[:, None], (1, N + 1))
    U = np.tile(trim.u[:, None], (1, N))
    REF = np.zeros((len(problem.model.reference_states), N + 1))
    rti._step.prepare(X, U, REF, X, problem.design.S, trim.u)
    H = rti._step.prepared("H")
    nv = int(round(np.sqrt(H.size)))
    return float(np.linalg.cond(H.reshape(nv, nv, order="F")))
