"""The back-end table: back-end name -> class, as ``scipy.integrate.solve_ivp`` maps methods.

Every back end is built from an :class:`~workbench.control.mpc.problem.MpcProblem` (its compiled
pieces are memoized per problem structure, its buffers are its own) and offers
``solve(guess: Plan, data: StepData) -> SolveResult``.
"""

from __future__ import annotations

from typing import Protocol

from workbench.control.mpc.condensed import CondensedRti
from workbench.control.mpc.config import MPC_BACKENDS
from workbench.control.mpc.ipopt import IpoptNlp
from workbench.control.mpc.problem import MpcProblem, Plan, SolveResult, StepData
from workbench.control.mpc.sparse import SparseRti

__all__ = ["BACKENDS", "MpcBackend"]


class MpcBackend(Protocol):
    """What the controller needs of a back end."""

    converges: bool  # True when one solve is the converged answer (no cold-start iterations)

    def __init__(self, problem: MpcProblem) -> None: ...

    def solve(self, guess: Plan, data: StepData) -> SolveResult:
        """Improve ``guess`` for this sample; the answer is checked, failure is data."""


BACKENDS: dict[str, type[MpcBackend]] = {
    "rti": CondensedRti,
    "rti_sparse": SparseRti,
    "ipopt": IpoptNlp,
}
assert tuple(BACKENDS) == MPC_BACKENDS, "the config's back-end names and the table must agree"
