"""``rti_sparse``: the real-time iteration with the QP in stage-wise form, solved by HPIPM.

The same SQP step as :mod:`workbench.control.mpc.condensed`, but the QP keeps its stage structure
(states and inputs as variables, :mod:`workbench.control.mpc.ocp_qp`) and is solved by HPIPM's
Riccati-based interior point method (ships with CasADi): solve time grows linearly with N where
the condensed QP grows about cubically, and the unstable model's growth over a long horizon never
enters one dense matrix. Slower than ``rti`` at short horizons; no torque-rate limit. With a motor drive the voltage rows
are stage-wise rows in (δx_k, δu_k), the drive rate linearized at each stage's planned state.

Each SQP iteration is two calls, timed as acados times its phases: the compiled preparation
(linearization and the whole QP but its initial-state bounds) and the feedback (HPIPM, the
multipliers it does not return, the KKT check, a careful re-solve when the check fails, the new
plan), both built in :mod:`workbench.control.mpc.sparse_step`.
"""

from __future__ import annotations

import time

import numpy as np

from workbench.control.mpc.problem import MpcProblem, Plan, SolveResult, StepData
from workbench.control.mpc.qp import BufferedCall
from workbench.control.mpc.rti_step import STATUS_TEXT
from workbench.control.mpc.sparse_step import (QP_DATA, SPARSE_PREPARE_INPUTS, SparseStep,
                                               build_sparse_step, sparse_step_constants)
from workbench.numerics.memo import Memo

__all__ = ["SparseRti"]

_STEPS = Memo("sparse RTI steps")


class SparseRti:
    """The ``rti_sparse`` back end (see module docstring) for one controller's problem: per SQP
    iteration one call of the compiled preparation and one of the feedback
    (:mod:`workbench.control.mpc.sparse_step`), each timed."""

    converges = False  # one solve is one SQP step: a cold start iterates it

    def __init__(self, problem: MpcProblem):
        step: SparseStep = _STEPS.get(
            ("rti_sparse", problem.compile_mode) + problem.structure
            + (problem.tilt_indices, problem.envelope is not None),
            lambda: build_sparse_step(problem, problem.compile_mode),
            anchors=(problem.model.f_smooth_p,))
        self._problem = problem
        self._prepare = BufferedCall(step.prepare)
        self._feedback = BufferedCall(step.feedback)
        # The feedback reads the QP where the preparation writes it.
        for i in range(len(QP_DATA)):
            self._feedback.args[i] = self._prepare.res[i]
            self._feedback.buffer.set_arg(i, memoryview(self._prepare.res[i]))
        constants = sparse_step_constants(problem)
        named = dict(zip(SPARSE_PREPARE_INPUTS, self._prepare.args))
        for name, value in constants.items():
            named[name][:] = np.ravel(value, order="F")
        named["p"][:] = np.ravel(problem.model.p)
        self._prepare_args = [named[k] for k in ("X", "U", "REF", "XR", "P")]
        self._feedback_args = self._feedback.args[len(QP_DATA):]  # X, U, xhat

    def solve(self, guess: Plan, data: StepData) -> SolveResult:
        """``sqp_iterations`` sparse SQP steps from ``guess``; each QP answer is KKT-checked
        inside the feedback (with the multipliers HPIPM does not return recovered).

        No BLAS thread limit around it (the condensed back end has one): the phases are
        generated C and HPIPM, which computes with BLASFEO's own kernels, so no BLAS pool is
        woken, and setting the limit cost 7 % of the step.
        """
        pb = self._problem
        X, U = guess.X, guess.U
        prep_args, fb_args = self._prepare_args, self._feedback_args
        fb_res = self._feedback.res
        prepare_s = feedback_s = 0.0
        for _ in range(pb.config.sqp_iterations):
            start = time.perf_counter()
            for target, value in zip(prep_args, (X, U, data.REF, data.XR, data.P)):
                target[:] = np.ravel(value, order="F")
            self._prepare.eval()
            prepared = time.perf_counter()
            fb_args[0][:] = prep_args[0]
            fb_args[1][:] = prep_args[1]
            fb_args[2][:] = data.xhat
            self._feedback.eval()
            done = time.perf_counter()
            prepare_s += prepared - start
            feedback_s += done - prepared
            status = int(fb_res[2][0])
            if status:
                return SolveResult(False, STATUS_TEXT[status], 0, None, prepare_s, feedback_s)
            X = fb_res[0].reshape(pb.n, pb.N + 1, order="F").copy()
            U = fb_res[1].reshape(pb.nu, pb.N, order="F").copy()
        return SolveResult(True, "ok", pb.config.sqp_iterations, Plan(X, U), prepare_s, feedback_s)
