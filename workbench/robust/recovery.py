"""Nonlinear closed-loop checks of the saturation certificate: does the robot recover?

The LMIs of :mod:`workbench.robust.saturation` are about (a convex hull of) linearizations in
continuous time. Here the same gain runs on the nonlinear model in
:func:`~workbench.sim.closed_loop.simulate` — RK4 plant, controller sampled with zero-order hold,
torque saturated at the same limit — and two things are measured:

* the largest initial tilt (or tilt rate) from which the robot recovers, by bisection;
* whether sampled initial states inside the certified ellipsoid recover.

"Recovers" means: the run does not fall (|tilt| < ``fall_pitch_deg`` throughout) and at the end
of the run the tilt is back within ``settle_deg`` of upright. The integral state starts at zero,
as the controller's does.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from workbench.control.feedback import LqrController
from workbench.control.lqr import LqrDesign
from workbench.models.base import Model
from workbench.robust.records import record_dict
from workbench.params import Drive
from workbench.sim.closed_loop import SimOptions, simulate
from workbench.sim.scenarios import InitialTilt, ScenarioSignals, reference_samples

__all__ = [
    "InitialState",
    "RecoveryLimit",
    "SampledRecovery",
    "ellipsoid_samples",
    "largest_recoverable",
    "recovers",
    "sampled_recovery",
    "with_gain",
]


@dataclass(frozen=True)
class InitialState:
    """Scenario: start at the trim state plus an offset, no reference motion.

    Parameters
    ----------
    offset : tuple of float
        Plant-state offset from the trim (model state order, SI).
    duration_s : float
        Run length [s].
    """

    offset: tuple[float, ...]
    duration_s: float = 8.0
    kind: str = field(default="initial_state", init=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"scenario initial_state.duration_s: must be > 0, got {self.duration_s!r}")
        object.__setattr__(self, "offset", tuple(float(v) for v in self.offset))

    @property
    def label(self) -> str:
        return "initial_state"

    def signals(self, model: Model, dt_control_s: float, x_trim: np.ndarray) -> ScenarioSignals:
        """Sampled signals (see :class:`~workbench.sim.scenarios.ScenarioSignals`)."""
        if len(self.offset) != model.nx:
            raise ValueError(f"initial_state.offset: expected {model.nx} entries, got {len(self.offset)}")
        n = int(round(self.duration_s / dt_control_s))
        t = np.arange(n + 1) * dt_control_s
        zeros = np.zeros(n + 1)
        return ScenarioSignals(
            name=self.label, t=t, x0=np.asarray(x_trim, float) + np.asarray(self.offset),
            reference=reference_samples(model, t, zeros, zeros, zeros),
            push=np.zeros((n, model.nw)), slope_rad=None, window=(0.0, self.duration_s),
        )


def with_gain(design: LqrDesign, K: np.ndarray) -> LqrDesign:
    """The design record with another gain (same trim, integral rows, sample time) and the
    closed-loop poles recomputed for it (z-plane and s-plane for a discrete design)."""
    K = np.atleast_2d(np.asarray(K, float))
    if K.shape != design.K.shape:
        raise ValueError(f"K: expected shape {design.K.shape}, got {K.shape}")
    if design.dt_s is None:
        poles = poles_s = np.linalg.eigvals(design.A - design.B @ K)
    else:
        poles = np.linalg.eigvals(design.Ad - design.Bd @ K)
        poles_s = np.log(poles.astype(complex)) / design.dt_s
    order = np.argsort(poles_s.real)
    return dataclasses.replace(design, K=K, poles=poles[order], poles_s=poles_s[order])


def _with_limit(model: Model, torque_limit_Nm: float | None) -> Model:
    """The model with its drive limited to ``torque_limit_Nm`` [N m] (None: unchanged)."""
    return model if torque_limit_Nm is None else model.with_values(drive=Drive(torque_limit_Nm))


def recovers(model: Model, controller, scenario, options: SimOptions, settle_deg: float) -> bool:
    """Whether a nonlinear run does not fall and ends with |tilt| ≤ ``settle_deg``."""
    traj = simulate(model, controller, scenario, options)
    if traj.fell:
        return False
    final = max(abs(traj.state(name)[-1]) for name in model.tilt_states)
    return bool(np.isfinite(final) and final <= math.radians(settle_deg))


@dataclass(frozen=True)
class RecoveryLimit:
    """Largest initial value of one state from which the nonlinear closed loop recovers.

    Attributes
    ----------
    state : str
        The state offset from its trim value (others at trim, integral zero).
    status : str
        ``found`` (a bracket), ``recovers_at_upper_bound``, ``fails_at_lower_bound``.
    value : float
        Largest value found to recover (SI: rad or rad/s); 0 for ``fails_at_lower_bound``.
    value_deg : float
        The same in degrees (or deg/s).
    bracket : tuple of float
        (recovers, does not recover) [SI].
    tolerance : float
        Bisection tolerance [SI].
    evaluations : int
        Simulations run.
    torque_limit_Nm, sample_hz, duration_s, settle_deg, fall_pitch_deg : float
        What the simulations used.

    Notes
    -----
    Bisection assumes recovery for every value below the limit; it reports one crossing.
    """

    state: str
    status: str
    value: float
    value_deg: float
    bracket: tuple[float, float]
    tolerance: float
    evaluations: int
    torque_limit_Nm: float
    sample_hz: float
    duration_s: float
    settle_deg: float
    fall_pitch_deg: float

    def to_dict(self) -> dict:
        """JSON-able dict of the fields."""
        return record_dict(self)


def largest_recoverable(
    model: Model,
    design: LqrDesign,
    *,
    state: str = "psi",
    upper: float = math.radians(45.0),
    tolerance: float = math.radians(0.05),
    torque_limit_Nm: float | None = None,
    sample_hz: float = 100.0,
    duration_s: float = 8.0,
    settle_deg: float = 1.0,
    options: SimOptions | None = None,
) -> RecoveryLimit:
    """Bisection on the initial value of one state for the largest that recovers.

    Parameters
    ----------
    model : Model
        Nonlinear plant (its own parameter values).
    design : LqrDesign
        Gain and trim; run as :class:`~workbench.control.feedback.LqrController` at
        ``sample_hz`` with saturation at ``torque_limit_Nm``.
    state : str
        State to offset. The tilt uses the :class:`~workbench.sim.scenarios.InitialTilt`
        scenario; other states :class:`InitialState`.
    upper : float
        Upper end of the search (SI).
    tolerance : float
        Final bracket width (SI).
    torque_limit_Nm, sample_hz, duration_s, settle_deg
        Simulation settings (see the module docstring); the torque limit defaults to the model's
        drive.
    options : SimOptions, optional
        Other simulation settings.

    Returns
    -------
    RecoveryLimit
    """
    options = SimOptions() if options is None else options
    model = _with_limit(model, torque_limit_Nm)
    controller = LqrController(model, design, sample_hz)
    index = model.index(state)
    evaluations = 0

    def ok(value: float) -> bool:
        nonlocal evaluations
        evaluations += 1
        if state == model.tilt_states[0]:
            scenario = InitialTilt(pitch_deg=math.degrees(value), duration_s=duration_s)
        else:
            offset = np.zeros(model.nx)
            offset[index] = value
            scenario = InitialState(tuple(offset), duration_s)
        return recovers(model, controller, scenario, options, settle_deg)

    def record(status, value, bracket):
        return RecoveryLimit(
            state=state, status=status, value=float(value), value_deg=math.degrees(value),
            bracket=tuple(map(float, bracket)), tolerance=float(tolerance),
            evaluations=evaluations, torque_limit_Nm=model.drive.torque_limit_Nm,
            sample_hz=float(sample_hz), duration_s=float(duration_s),
            settle_deg=float(settle_deg), fall_pitch_deg=float(options.fall_pitch_deg),
        )

    if ok(upper):
        return record("recovers_at_upper_bound", upper, (upper, upper))
    lo, hi = 0.0, float(upper)
    if not ok(tolerance):
        return record("fails_at_lower_bound", 0.0, (0.0, tolerance))
    lo = tolerance
    while hi - lo > tolerance:
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return record("found", lo, (lo, hi))


def ellipsoid_samples(
    P: np.ndarray, nx: int, n_samples: int, *, seed: int = 0, radius: float = 0.99
) -> np.ndarray:
    """Plant states on the shrunk boundary of the slice z = 0 of E = {xᵀPx ≤ 1}.

    Returns ``n_samples`` offsets x (shape (n_samples, nx)) with [x; 0]ᵀ P [x; 0] = radius²:
    directions uniform on the sphere after whitening by the plant block of P.
    """
    block = 0.5 * (P[:nx, :nx] + P[:nx, :nx].T)
    L = np.linalg.cholesky(block)
    rng = np.random.default_rng(seed)
    v = rng.standard_normal((n_samples, nx))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return radius * np.linalg.solve(L.T, v.T).T


@dataclass(frozen=True)
class SampledRecovery:
    """Nonlinear runs from sampled states of a certified ellipsoid.

    Attributes
    ----------
    offsets : numpy.ndarray, shape (n, nx)
        Initial plant-state offsets from the trim (SI).
    recovered : tuple of bool
        Per sample.
    all_recovered : bool
    radius : float
        Level of the samples, xᵀPx = radius² (1 is the ellipsoid's boundary).
    seed : int
    """

    offsets: np.ndarray
    recovered: tuple[bool, ...]
    all_recovered: bool
    radius: float
    seed: int

    def to_dict(self) -> dict:
        """JSON-able dict of the fields."""
        return record_dict(self)


def sampled_recovery(
    model: Model,
    design: LqrDesign,
    P: np.ndarray,
    *,
    n_samples: int = 8,
    seed: int = 0,
    radius: float = 0.99,
    torque_limit_Nm: float | None = None,
    sample_hz: float = 100.0,
    duration_s: float = 8.0,
    settle_deg: float = 1.0,
    options: SimOptions | None = None,
) -> SampledRecovery:
    """Simulate from states sampled on (a shrunk copy of) the ellipsoid's z = 0 slice.

    Parameters as :func:`largest_recoverable`; ``P`` is the ellipsoid in SI (augmented state).
    """
    options = SimOptions() if options is None else options
    model = _with_limit(model, torque_limit_Nm)
    controller = LqrController(model, design, sample_hz)
    offsets = ellipsoid_samples(P, model.nx, n_samples, seed=seed, radius=radius)
    flags = tuple(
        recovers(model, controller, InitialState(tuple(x), duration_s), options, settle_deg)
        for x in offsets
    )
    return SampledRecovery(offsets=offsets, recovered=flags, all_recovered=all(flags),
                           radius=float(radius), seed=seed)
