"""Nonlinear MPC with torque limits, a soft tilt bound and velocity-reference preview.

The problem (:mod:`~workbench.control.mpc.problem`) is declared once per controller and solved by
one of the back ends of :data:`BACKENDS` (``backend=`` in :class:`MpcConfig`):

``rti`` (fast, default) — :mod:`~workbench.control.mpc.condensed`
    Real-time iteration, QP condensed onto the inputs, DAQP. Use it in closed loop, sweeps and on
    the robot, up to ~100 steps of horizon.
``rti_sparse`` (long horizons) — :mod:`~workbench.control.mpc.sparse`
    The same iteration with the QP in stage-wise form, HPIPM; linear in N; no torque-rate limit.
``ipopt`` (reference) — :mod:`~workbench.control.mpc.ipopt`
    The full NLP to convergence each sample.

The controller (:mod:`~workbench.control.mpc.controller`) adds the preview, the first guess, the
shift and the fallbacks, and implements the closed loop's controller protocol.
"""

from workbench.control.mpc.backends import BACKENDS, MpcBackend
from workbench.control.mpc.config import MPC_BACKENDS, MpcConfig
from workbench.control.mpc.controller import MpcController, build_mpc, mpc_problem
from workbench.control.mpc.problem import MpcProblem, Plan, SolveResult, StepData

__all__ = ["BACKENDS", "MPC_BACKENDS", "MpcBackend", "MpcConfig", "MpcController", "MpcProblem",
           "Plan", "SolveResult", "StepData", "build_mpc", "mpc_problem"]
