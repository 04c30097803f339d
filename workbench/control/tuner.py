"""Requirement-driven LQR tuning: search Bryson maxima until the requirements are met.

The search is deterministic: a log-spaced grid over the Bryson maxima of the ball angle, pitch,
ball rate and ball-angle integral (the pitch-rate maximum is tied to the pitch maximum by a fixed
ratio, as in the thesis; the torque maximum fixes the scale of R, which is all it can do since
only the ratio of Q to R matters), followed by a compass (pattern) search in log space around the
best point. Each candidate is designed, checked linearly (stability, noise) and simulated on the
nonlinear model with torque saturation for every velocity step of the requirements, all
candidates of a round in one vectorized call.

Candidates are ranked lexicographically by (total normalized violation, worst saturated fraction,
worst velocity-tracking RMS): first meet the requirements, then saturate least, then track the
reference best. (Without the last criterion the search drifts to ever softer designs whose pitch
passes every bound while the ball barely follows the command.)
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from workbench.control.bryson import BrysonMaxima, bryson_weights
from workbench.control.feedback import LqrController
from workbench.control.lqr import LqrDesign, design_lqr
from workbench.control.requirements import RequirementResult, Requirements, linear_checks
from workbench.models.base import Model
from workbench.sim.closed_loop import SimOptions, simulate_batch
from workbench.sim.metrics import Metrics, metrics
from workbench.sim.scenarios import VelocityPulse

__all__ = [
    "SearchSpace",
    "TuneResult",
    "Evaluation",
    "assess_designs",
    "evaluate_designs",
    "tune_lqr",
]

_SEARCHED = ("theta_rad", "pitch_deg", "theta_dot_rad_s", "theta_int_rad_times_s")


@dataclass(frozen=True)
class SearchSpace:
    """Ranges (min, max) of the searched Bryson maxima, and search effort.

    Parameters
    ----------
    theta_rad, pitch_deg, theta_dot_rad_s, theta_int_rad_times_s : tuple of float
        Log-scaled search ranges, units as in :class:`BrysonMaxima`.
    pitch_rate_ratio : float
        pitch_rate_deg_s = ratio × pitch_deg (thesis: 2).
    torque_Nm : float or None
        Torque maximum, fixing the scale of R; None (default): the model's drive limit.
    levels : int
        Grid points per searched maximum.
    refine_rounds : int
        Compass-search rounds after the grid.
    """

    theta_rad: tuple[float, float] = (0.1, 100.0)
    pitch_deg: tuple[float, float] = (1.0, 60.0)
    theta_dot_rad_s: tuple[float, float] = (0.3, 100.0)
    theta_int_rad_times_s: tuple[float, float] = (0.1, 1000.0)
    pitch_rate_ratio: float = 2.0
    torque_Nm: float | None = None
    levels: int = 5
    refine_rounds: int = 12

    def __post_init__(self) -> None:
        for name in _SEARCHED:
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ValueError(f"search.{name}: need 0 < min <= max, got {(lo, hi)}")
        if self.levels < 1 or self.refine_rounds < 0:
            raise ValueError("search.levels must be >= 1 and search.refine_rounds >= 0")

    def maxima(self, log_point: np.ndarray, torque_limit_Nm: float) -> BrysonMaxima:
        """Bryson maxima at a point given as log10 of the searched maxima (the torque maximum is
        ``torque_Nm``, or the drive limit ``torque_limit_Nm`` [N m] when that is None)."""
        values = {name: float(10**v) for name, v in zip(_SEARCHED, log_point)}
        return BrysonMaxima(
            pitch_rate_deg_s=self.pitch_rate_ratio * values["pitch_deg"],
            torque_Nm=self.torque_Nm if self.torque_Nm is not None else torque_limit_Nm,
            **values,
        )

    def bounds(self) -> np.ndarray:
        """log10 bounds, shape (4, 2)."""
        return np.log10(np.array([getattr(self, name) for name in _SEARCHED], dtype=float))


@dataclass(frozen=True)
class Evaluation:
    """A candidate design and how it fares against the requirements."""

    maxima: BrysonMaxima
    design: LqrDesign | None
    results: tuple[RequirementResult, ...]
    step_metrics: tuple[tuple[float, Metrics], ...]

    @property
    def met(self) -> bool:
        """All requirements pass."""
        return bool(self.results) and all(r.passed for r in self.results)

    @property
    def score(self) -> tuple[float, float, float]:
        """Ranking key (lower is better)."""
        violation = sum(r.violation for r in self.results) if self.results else math.inf
        if not self.step_metrics:
            return (violation, math.inf, math.inf)
        sat = max(m.saturated_fraction for _, m in self.step_metrics)
        tracking = max(m.tracking_rms_rad_s for _, m in self.step_metrics)
        return (violation, sat, tracking)


@dataclass(frozen=True)
class TuneResult:
    """Outcome of :func:`tune_lqr`.

    Attributes
    ----------
    best : Evaluation
        The best candidate found (meeting all requirements if ``met``).
    met : bool
        Whether it meets every requirement.
    message : str
        Plain statement of the outcome, naming unmet requirements and by how much.
    evaluated : int
        Number of candidate designs simulated.
    requirements : Requirements
    """

    best: Evaluation
    met: bool
    message: str
    evaluated: int
    requirements: Requirements = field(default_factory=Requirements)


def _log_excess(value: float, bound: float) -> float:
    # log ratio, so that a torque 100x over the limit does not drown every other requirement
    return max(0.0, math.log(value / bound)) if math.isfinite(value) else 5.0


def _step_results(req: Requirements, step_metrics, torque_limit_Nm: float) -> list[RequirementResult]:
    fell = any(m.fell for _, m in step_metrics)
    overshoot = max(m.pitch_overshoot_deg for _, m in step_metrics)
    settles = [m.settling_time_s for _, m in step_metrics]
    lo, hi = req.settling_window_s
    width = max(hi - lo, 1.0)

    def outside(s: float) -> float:
        return (lo - s) if s < lo else (s - hi) if s > hi else 0.0

    worst = max(settles, key=outside)
    distance = outside(worst)
    peak = max(m.peak_torque_Nm for _, m in step_metrics)
    sat = max(m.saturated_fraction for _, m in step_metrics)
    finite = [s for s in settles if math.isfinite(s)]
    settle_range = f"{min(finite):.2f}-{max(finite):.2f} s" if finite else "never settles"
    steps = ", ".join(f"{r:g}" for r, _ in step_metrics)
    return [
        RequirementResult("stable_nonlinear", float(fell), "no velocity step falls", not fell,
                          5.0 if fell else 0.0, "", f"steps {steps} rad/s with saturation"),
        RequirementResult("pitch_overshoot", overshoot, f"<= {req.max_pitch_overshoot_deg:g} deg",
                          overshoot <= req.max_pitch_overshoot_deg,
                          _log_excess(overshoot, req.max_pitch_overshoot_deg), "deg",
                          "worst velocity step"),
        RequirementResult("settling_time", worst, f"in [{lo:g}, {hi:g}] s", distance <= 0,
                          2.0 if math.isinf(distance) else max(0.0, distance) / width, "s",
                          f"worst step; settling times {settle_range}"),
        RequirementResult("peak_torque", peak, f"<= {torque_limit_Nm:g} N m",
                          peak <= torque_limit_Nm * (1 + 1e-9),
                          _log_excess(peak, torque_limit_Nm), "N m",
                          f"worst saturated fraction {sat:.3f}"),
    ]


def assess_designs(
    model: Model,
    designs: list[LqrDesign | None],
    requirements: Requirements | None = None,
    *,
    sample_hz: float = 100.0,
    options: SimOptions | None = None,
) -> list[tuple[tuple[RequirementResult, ...], tuple[tuple[float, Metrics], ...]]]:
    """Check given designs against the requirements (linear checks and nonlinear velocity steps).

    All designs are simulated per velocity step in one vectorized call, saturated at the model's
    drive limit, which is also the peak-torque bound; ``None`` entries (designs that could not be
    computed) get empty results.
    """
    req = Requirements() if requirements is None else requirements
    options = SimOptions() if options is None else options
    ok = [i for i, d in enumerate(designs) if d is not None]
    per_step: dict[int, list[tuple[float, Metrics]]] = {i: [] for i in ok}
    controllers = [LqrController(model, designs[i], sample_hz) for i in ok]
    if controllers:
        for rate in req.step_rates_rad_s:
            scenario = VelocityPulse(rate_rad_s=rate, hold_s=req.step_hold_s)
            for i, traj in zip(ok, simulate_batch(model, controllers, scenario, options)):
                per_step[i].append((rate, metrics(traj)))
    out = []
    for i, design in enumerate(designs):
        if design is None:
            out.append(((), ()))
            continue
        results = (linear_checks(model, design, req)
                   + _step_results(req, per_step[i], model.drive.torque_limit_Nm))
        out.append((tuple(results), tuple(per_step[i])))
    return out


def evaluate_designs(
    model: Model,
    candidates: list[BrysonMaxima],
    requirements: Requirements | None = None,
    *,
    discrete_hz: float | None = None,
    sample_hz: float = 100.0,
    options: SimOptions | None = None,
) -> list[Evaluation]:
    """Design (integral-action LQR by Bryson's rule), check and simulate candidate maxima."""
    designs: list[LqrDesign | None] = []
    for maxima in candidates:
        Q, R = bryson_weights(model, maxima, integral=True)
        try:
            designs.append(design_lqr(model, Q=Q, R=R, integral=True, discrete_hz=discrete_hz))
        except ValueError:
            designs.append(None)
    assessed = assess_designs(model, designs, requirements, sample_hz=sample_hz, options=options)
    return [
        Evaluation(maxima, design, results, steps)
        for maxima, design, (results, steps) in zip(candidates, designs, assessed)
    ]


def tune_lqr(
    model: Model,
    requirements: Requirements | None = None,
    search: SearchSpace | None = None,
    *,
    discrete_hz: float | None = None,
    sample_hz: float = 100.0,
    options: SimOptions | None = None,
) -> TuneResult:
    """Search Bryson maxima for an integral-action LQR that meets the requirements.

    Parameters
    ----------
    model : Model
    requirements : Requirements, optional
        Default: the thesis's (3.1.2, Table 7.1).
    search : SearchSpace, optional
    discrete_hz : float, optional
        Discrete (ZOH) design at this rate; continuous design if omitted.
    sample_hz : float
        Rate at which the controller runs in simulation [Hz].
    options : SimOptions, optional
        Simulation settings (the torque limit is the model's drive).

    Returns
    -------
    TuneResult
        Deterministic for given inputs. ``met`` is False — with a message naming each unmet
        requirement and by how much — when no weights in the search range meet them all.
    """
    req = Requirements() if requirements is None else requirements
    space = SearchSpace() if search is None else search
    bounds = space.bounds()
    axes = [np.linspace(lo, hi, space.levels) if space.levels > 1 else np.array([(lo + hi) / 2])
            for lo, hi in bounds]
    points = [np.array(p) for p in itertools.product(*axes)]

    limit = model.drive.torque_limit_Nm

    def run(pts):
        return evaluate_designs(model, [space.maxima(p, limit) for p in pts], req,
                                discrete_hz=discrete_hz, sample_hz=sample_hz, options=options)

    evaluations = run(points)
    evaluated = len(points)
    best_index = min(range(len(points)), key=lambda i: evaluations[i].score)
    best_point, best = points[best_index], evaluations[best_index]
    step = (bounds[:, 1] - bounds[:, 0]) / max(space.levels - 1, 1) / 2
    for _ in range(space.refine_rounds):
        trial = []
        for d in range(len(_SEARCHED)):
            for sign in (-1.0, 1.0):
                p = best_point.copy()
                p[d] = np.clip(p[d] + sign * step[d], bounds[d, 0], bounds[d, 1])
                if not np.allclose(p, best_point):
                    trial.append(p)
        if not trial:
            break
        trial_evals = run(trial)
        evaluated += len(trial)
        j = min(range(len(trial)), key=lambda i: trial_evals[i].score)
        if trial_evals[j].score < best.score:
            best_point, best = trial[j], trial_evals[j]
        else:
            step = step / 2
    met = best.met
    if met:
        message = "all requirements met"
    else:
        failing = [r for r in best.results if not r.passed]
        if not failing:
            message = "no candidate design could be computed in the search range"
        else:
            message = "no weights within the search range meet every requirement; best design misses: " + "; ".join(
                f"{r.name} = {r.value:.4g} {r.unit} (need {r.bound}; {r.detail})" for r in failing
            )
    return TuneResult(best=best, met=met, message=message, evaluated=evaluated, requirements=req)
