"""Solving the LMIs: solver order, tolerances, and what a solve reports.

Every semidefinite program of :mod:`workbench.robust` goes through :func:`solve_lmi`: Clarabel
(interior point, accurate) first, SCS (first order) as the fallback.

A solver's "optimal" is not a certificate. Each caller passes a numerical check that re-examines
the returned matrices in floating point (positive definiteness and conditioning of the Lyapunov
matrix, the decay rate it proves at every vertex, torque bounds); a strictness margin
(:attr:`LmiSettings.decay_margin_rad_s`) is built into every LMI so that the check has room to pass
despite the solver's tolerance. The search stops at the first solution that passes the check (an
``optimal_inaccurate`` one included: the check, not the status, is the authority) or at a report
of infeasibility; a solver error, an iteration limit or a solution failing the check moves on to
the next solver. Which solver answered, its status, its tolerance and the check's verdict are
recorded in :class:`SolveInfo`.

Outcome statuses used by every record: ``certified`` (solved and verified), ``infeasible``
(the solver proved the LMI infeasible: no certificate of this form exists), ``check_failed``
(a solution came back but fails the numerical check), ``solver_failed`` (no usable answer: every
solver errored, hit a limit or was inaccurate without a solution), ``model_error`` (the LMI could
not be set up: a vertex without equilibrium, invalid parameters), ``coverage_failed`` (the LMI
holds on the vertices, but the interior check of a parameter box found a point where it does not:
the hull of the vertex matrices is certified, the box is not).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from workbench.robust.records import record_dict

__all__ = ["LmiSettings", "SolveInfo", "solve_lmi", "outcome", "OUTCOMES"]

OUTCOMES = ("certified", "infeasible", "check_failed", "solver_failed", "model_error",
            "coverage_failed")

_FINAL_NEGATIVE = ("infeasible", "unbounded")
_WITH_SOLUTION = ("optimal", "optimal_inaccurate")
_INFEASIBLE = ("infeasible", "infeasible_inaccurate")


@dataclass(frozen=True)
class LmiSettings:
    """Numerical settings of the LMI solves and of their verification.

    Parameters
    ----------
    solvers : tuple of str
        cvxpy solver names, tried in order (default Clarabel, then SCS).
    decay_margin_rad_s : float
        Strictness margin ε [rad/s]: an LMI asked to prove decay rate α is solved for α + ε, and
        the numerical check accepts the result if it proves at least α + ε/2. Scale-invariant
        (it multiplies the Lyapunov matrix, not the identity), so it means the same for any
        normalization of P.
    max_condition : float
        Largest accepted condition number of the (scaled) Lyapunov or shape matrix.
    max_scaled_size : float
        Upper bound on ellipsoid shape matrices in scaled units (keeps the directions the
        objective does not care about — ball angle, integral — from growing without bound).
    clarabel_tolerance : float
        Clarabel's feasibility and relative/absolute gap tolerances.
    scs_tolerance : float
        SCS's eps_abs and eps_rel.
    scs_max_iters : int
        SCS iteration limit.
    """

    solvers: tuple[str, ...] = ("CLARABEL", "SCS")
    decay_margin_rad_s: float = 1e-3
    max_condition: float = 1e9
    max_scaled_size: float = 1e4
    clarabel_tolerance: float = 1e-8
    scs_tolerance: float = 1e-6
    scs_max_iters: int = 20_000

    def __post_init__(self) -> None:
        if not self.solvers:
            raise ValueError("lmi.solvers: need at least one solver")
        object.__setattr__(self, "solvers", tuple(s.upper() for s in self.solvers))
        for name in ("decay_margin_rad_s", "max_condition", "max_scaled_size",
                     "clarabel_tolerance", "scs_tolerance"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"lmi.{name}: must be finite and > 0, got {value!r}")
        if not (isinstance(self.scs_max_iters, int) and self.scs_max_iters >= 1):
            raise ValueError(f"lmi.scs_max_iters: must be an integer >= 1, got {self.scs_max_iters!r}")

    def options(self, solver: str) -> tuple[dict, float]:
        """(cvxpy solve keyword arguments, tolerance) for one solver."""
        if solver == "CLARABEL":
            tol = self.clarabel_tolerance
            return {"tol_feas": tol, "tol_gap_abs": tol, "tol_gap_rel": tol}, tol
        if solver == "SCS":
            tol = self.scs_tolerance
            return {"eps_abs": tol, "eps_rel": tol, "max_iters": self.scs_max_iters}, tol
        return {}, float("nan")

    def to_dict(self) -> dict:
        """JSON-able dict of the fields."""
        return record_dict(self)


@dataclass(frozen=True)
class SolveInfo:
    """What the LMI solve reported.

    Attributes
    ----------
    solver : str
        Solver whose answer is used ("" if none gave one).
    status : str
        cvxpy status of that answer (``optimal``, ``optimal_inaccurate``, ``infeasible``, ...)
        or ``solver_error``.
    tolerance : float
        Feasibility/gap tolerance that solver ran with (NaN if unknown).
    objective : float or None
        Optimal value (scaled units of the problem), None without a solution.
    solve_time_s : float
        Wall time of all attempts [s].
    iterations : int or None
        Iterations of the answering solver, if it reports them.
    attempts : tuple of str
        ``"SOLVER: status"`` for each attempt, in order (error messages shortened), with the
        outcome of the numerical check for solutions.
    check_passed : bool
        The caller's numerical check accepted the reported solution.
    check_message : str
        What the check found.
    """

    solver: str
    status: str
    tolerance: float
    objective: float | None
    solve_time_s: float
    iterations: int | None
    attempts: tuple[str, ...]
    check_passed: bool = False
    check_message: str = ""

    @property
    def has_solution(self) -> bool:
        """The solver returned values (optimal or optimal_inaccurate)."""
        return self.status in _WITH_SOLUTION

    @property
    def infeasible(self) -> bool:
        """The solver reported infeasibility (possibly inaccurately)."""
        return self.status in _INFEASIBLE

    def to_dict(self) -> dict:
        """JSON-able dict of the fields."""
        return record_dict(self)


def solve_lmi(
    problem: cp.Problem,
    settings: LmiSettings | None = None,
    check: Callable[[], tuple[bool, str]] | None = None,
) -> SolveInfo:
    """Solve a cvxpy problem with the solver order of ``settings`` (see the module docstring).

    Parameters
    ----------
    problem : cvxpy.Problem
    settings : LmiSettings, optional
    check : callable, optional
        ``check() -> (passed, message)``, the caller's numerical verification of the variables'
        current values. A solution that fails it sends the search on to the next solver.

    Returns
    -------
    SolveInfo
        Never raises for solver trouble: errors are recorded in ``attempts``. The problem's
        variables hold the values of the reported answer (None if there is none).
    """
    settings = LmiSettings() if settings is None else settings
    start = time.perf_counter()
    attempts: list[str] = []
    entries = []  # (solver, status, tol, objective, iterations, values, passed, message)
    for solver in settings.solvers:
        options, tol = settings.options(solver)
        try:
            with warnings.catch_warnings():  # "may be inaccurate": the status records it
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=solver, **options)
            status = str(problem.status)
        except (cp.error.SolverError, ValueError, ArithmeticError, RuntimeError) as err:
            message = " ".join(str(err).split())[:160]
            attempts.append(f"{solver}: solver_error ({type(err).__name__}: {message})")
            entries.append((solver, "solver_error", tol, None, None, None, False, ""))
            continue
        stats = problem.solver_stats
        iterations = None if stats is None or stats.num_iters is None else int(stats.num_iters)
        values = [v.value for v in problem.variables()]
        passed, message = False, ""
        if status in _WITH_SOLUTION:
            passed, message = (True, "no check") if check is None else check()
            attempts.append(f"{solver}: {status}, check {'passed' if passed else 'failed'}")
        else:
            attempts.append(f"{solver}: {status}")
        objective = problem.value if status in _WITH_SOLUTION else None
        entries.append((solver, status, tol, objective, iterations, values, passed, message))
        if passed or status in _FINAL_NEGATIVE:
            break
    # A verified solution, else a proof of infeasibility, else the first (unverified) solution,
    # else the first non-error report, else the last error.
    chosen = next((e for e in entries if e[6]), None)
    chosen = chosen or next((e for e in entries if e[1] in _FINAL_NEGATIVE), None)
    chosen = chosen or next((e for e in entries if e[1] in _WITH_SOLUTION), None)
    chosen = chosen or next((e for e in entries if e[1] != "solver_error"), entries[-1])
    solver, status, tol, objective, iterations, values, passed, message = chosen
    for variable, value in zip(problem.variables(), values or [None] * len(problem.variables())):
        variable.value = value if status in _WITH_SOLUTION else None
    objective = None if objective is None or not np.isfinite(objective) else float(objective)
    return SolveInfo(solver=solver if status != "solver_error" else "", status=status,
                     tolerance=float(tol), objective=objective,
                     solve_time_s=time.perf_counter() - start, iterations=iterations,
                     attempts=tuple(attempts), check_passed=bool(passed), check_message=message)


def outcome(info: SolveInfo) -> tuple[bool, str, str]:
    """(certified, status, message) of a solve and its numerical check."""
    if info.has_solution:
        if info.check_passed:
            return True, "certified", f"verified numerically: {info.check_message}"
        return False, "check_failed", f"solver said {info.status}, but {info.check_message}"
    if info.infeasible:
        return False, "infeasible", f"{info.solver} reports {info.status}: no certificate of this form"
    return False, "solver_failed", "no usable solution: " + "; ".join(info.attempts)
