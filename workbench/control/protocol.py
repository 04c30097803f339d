"""The controller protocol shared by LQR and MPC."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import casadi as ca
import numpy as np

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
    """

    success: bool = True
    status: str = "ok"
    solve_time_s: float = 0.0
    iterations: int = 0
    fallback: str = ""


@dataclass(frozen=True)
class CompiledLaw:
    """A controller expressed as a CasADi function, so the whole loop can be compiled.

    ``function(x, c, r, theta) -> (u_cmd, c_next)``: plant state x, controller state c (e.g. the
    integral of the ball-angle error), reference r = (θ_ref, θ̇_ref), parameter vector theta
    (gains, trim). One compiled loop serves every controller with the same ``structure`` key.
    """

    function: ca.Function
    theta: np.ndarray
    c0: np.ndarray
    structure: tuple


@runtime_checkable
class Controller(Protocol):
    """Sampled controller: called every ``dt_s`` with the measured state and the reference."""

    dt_s: float

    def reset(self, x0: np.ndarray) -> None:
        """Clear internal state before a run starting at x0."""

    def step(self, t: float, x: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, StepInfo]:
        """Input [N m] for time t [s], state x and reference ref = (θ_ref, θ̇_ref)."""
