"""The controller protocol: every capability the closed loop uses, declared in one place.

The loop (:mod:`workbench.sim.closed_loop`) talks to a controller only through
:class:`Controller`: its period, its operating point, ``reset``, ``set_reference`` (preview of
the whole reference, for controllers that plan ahead), ``step`` and ``compiled_law`` (a CasADi
form of the law, which lets the loop compile the whole run). LQR and MPC both implement it; a
new controller subclasses :class:`Controller` to get the defaults of the optional capabilities.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from workbench.models.base import TrimPoint

__all__ = ["StepInfo", "Controller", "CompiledLaw"]


@dataclass(frozen=True)
class StepInfo:
    """What one controller step reports; failure is data, not an exception.

    Attributes
    ----------
    success : bool
        The controller produced its intended input (an MPC solve converged, ...).
    status : str
        Solver or controller status text.
    solve_time_s : float
        Wall time of the step [s].
    iterations : int
        Solver iterations (0 for a static law).
    fallback : str
        Which fallback produced the input, if any ("" when none).
    preparation_time_s, feedback_time_s : float
        Of an RTI step: the time in its preparation phase (linearize and condense along the plan,
        possible before the state arrives) and in its feedback phase (the QP for the measured
        state) [s]; 0 when the controller has no such phases.
    initialization_time_s : float
        Work done for this step before the loop started [s]: the compiled RTI controller's
        first step, a cold start prepared when the run started for its initial state (the step
        itself, ``solve_time_s``, only applies it); 0 otherwise.
    qp_shortcuts : int
        Of the step's QPs (one per SQP iteration), how many an answer without the QP solver
        settled: the compiled ``rti_sparse`` step's Riccati shortcut, taken when no bound is
        active; 0 for every other controller.
    """

    success: bool = True
    status: str = "ok"
    solve_time_s: float = 0.0
    iterations: int = 0
    fallback: str = ""
    preparation_time_s: float = 0.0
    feedback_time_s: float = 0.0
    initialization_time_s: float = 0.0
    qp_shortcuts: int = 0


@dataclass(frozen=True)
class CompiledLaw:
    """A controller expressed as a CasADi function, so the whole loop can be compiled.

    ``function(x, c, r, theta) -> (u_cmd, c_next)``: plant state x, controller state c (e.g. the
    integral of the ball-angle error), reference r (the model's ``reference_states`` order),
    parameter vector theta (gains, trim). One compiled loop serves every controller with the same
    ``structure`` key, which must be hashable by value (no object ids).
    """

    function: ca.Function
    theta: np.ndarray
    c0: np.ndarray
    structure: tuple


@runtime_checkable
class Controller(Protocol):
    """Sampled controller: called every ``dt_s`` with the measured state and the reference.

    Attributes
    ----------
    dt_s : float
        Controller period [s]; a whole multiple of the plant step.
    trim : TrimPoint or None
        Operating point the controller was designed at; scenarios start from its state (an
        initial tilt is applied on top of it). None: the model's own static trim.
    """

    dt_s: float
    trim: ClassVar[TrimPoint | None] = None

    def reset(self, x0: np.ndarray) -> None:
        """Clear internal state before a run starting at x0."""

    def step(self, t: float, x: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, StepInfo]:
        """Input [N m] for time t [s], state x and reference ref (``reference_states`` order)."""

    def set_reference(self, t: np.ndarray, reference: np.ndarray) -> None:
        """The whole reference of the run, (len(t), n_ref), before the first step (preview).

        Controllers that do not plan ahead ignore it (the default).
        """
        return None

    def compiled_law(self) -> CompiledLaw | None:
        """The law as a CasADi function for a compiled loop, or None (the default): the loop
        then calls :meth:`step` from Python every period."""
        return None
