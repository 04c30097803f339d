"""Scenario library: what happens to the robot during a closed-loop run.

Each scenario is a frozen dataclass with sensible defaults and SI parameters (angles in degrees
where the name says so). :meth:`signals` turns it into sampled signals at the controller rate:
initial state, reference (in the model's ``reference_states`` order: positions, then rates),
external push force, an optional slope override, and the time window in which settling and
overshoot are judged.

A scenario describes motion in the world: a ball speed along a heading, and a yaw rate. The 3-D
model follows all of it (θ̇y = speed·cos(heading), θ̇x = −speed·sin(heading), ψ̇z = yaw rate); a
planar model, which has one axis, follows the speed along that axis (the planar view of the same
motion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from workbench.models.base import Model
from workbench.numerics.memo import Memo

__all__ = [
    "Scenario",
    "ScenarioSignals",
    "InitialTilt",
    "VelocityPulse",
    "Trapezoid",
    "Push",
    "StartOnSlope",
    "TurnAtSpeed",
    "reference_samples",
    "SCENARIO_KINDS",
    "scenario_from_dict",
    "tilted",
]


class ReferenceColumns:
    """Named views on a ``reference`` array (positions, then rates)."""

    reference: np.ndarray

    @property
    def theta_ref(self) -> np.ndarray:
        """First reference position (the planar θ_ref) [rad]."""
        return self.reference[:, 0]

    @property
    def theta_dot_ref(self) -> np.ndarray:
        """First reference rate (the planar θ̇_ref) [rad/s]."""
        return self.reference[:, self.reference.shape[1] // 2]


@dataclass(frozen=True)
class ScenarioSignals(ReferenceColumns):
    """Sampled scenario at controller rate (N periods of ``dt_control_s``).

    Attributes
    ----------
    t : numpy.ndarray, shape (N + 1,)
        Sample times [s].
    x0 : numpy.ndarray, shape (nx,)
        Initial state.
    reference : numpy.ndarray, shape (N + 1, n_ref)
        Reference samples in the model's ``reference_states`` order; positions are the
        integrals of the rates.
    push : numpy.ndarray, shape (N, nw)
        External force held over each period [N].
    slope_rad : float or None
        Floor slope during the run (overrides the model's), None to keep it.
    window : tuple of float
        (start, end) [s] in which settling time and overshoot are measured.
    """

    name: str
    t: np.ndarray
    x0: np.ndarray
    reference: np.ndarray
    push: np.ndarray
    slope_rad: float | None
    window: tuple[float, float]


def _check_positive(scenario, *names: str) -> None:
    for name in names:
        value = getattr(scenario, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"scenario {scenario.kind}.{name}: must be > 0, got {value!r}")


def _samples(duration_s: float, dt_control_s: float) -> tuple[int, np.ndarray]:
    n = int(round(duration_s / dt_control_s))
    return n, np.arange(n + 1) * dt_control_s


def _integrate_rate(rate: np.ndarray, dt: float) -> np.ndarray:
    # Trapezoidal integral: exact for the piecewise-linear references below between samples.
    return np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)])


def reference_samples(model: Model, t: np.ndarray, speed: np.ndarray, heading: np.ndarray,
                      yaw_rate: np.ndarray) -> np.ndarray:
    """Reference matrix (len(t), n_ref) for a ball speed [rad/s] along a heading [rad] and a yaw
    rate [rad/s], in the model's ``reference_states`` order (see the module docstring)."""
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    rates = {
        "theta": speed, "phi": speed,  # planar: the speed along its one axis
        "theta_y": speed * np.cos(heading), "theta_x": -speed * np.sin(heading), "psi_z": yaw_rate,
    }
    half = len(model.reference_states) // 2
    columns = [rates[name] for name in model.reference_states[:half]]
    return np.column_stack([_integrate_rate(c, dt) for c in columns] + columns)


def _signals(scenario, model, dt, duration, rate=None, x0=None, push=None, slope=None, window=None,
             heading=None, yaw_rate=None):
    # The samples and references follow from the scenario's fields, the model's reference
    # states and the period alone (the rate, heading and yaw callables are made from the
    # fields): a batch of one scenario on hundreds of robots shares them, read-only, and only
    # the initial state (and a push scaled to the body's weight) is made per robot.
    key = (scenario, model.reference_states, model.nw, dt, duration)
    t, reference, no_push = _SAMPLES.get(
        key, lambda: _shared_samples(model, dt, duration, rate, heading, yaw_rate))
    return ScenarioSignals(
        name=scenario.label,
        t=t,
        x0=model.state() if x0 is None else x0,
        reference=reference,
        push=no_push if push is None else push(t[:-1]),
        slope_rad=slope,
        window=(0.0, duration) if window is None else window,
    )


_SAMPLES = Memo("scenario samples", max_entries=32)


def _shared_samples(model, dt, duration, rate, heading, yaw_rate):
    n, t = _samples(duration, dt)
    speed = np.zeros(n + 1) if rate is None else rate(t)
    heading = np.zeros(n + 1) if heading is None else heading(t)
    yaw = np.zeros(n + 1) if yaw_rate is None else yaw_rate(t)
    arrays = (t, reference_samples(model, t, speed, heading, yaw), np.zeros((n, model.nw)))
    for array in arrays:
        array.flags.writeable = False
    return arrays


def tilted(model: Model, x: np.ndarray, tilt_rad: float) -> np.ndarray:
    """The state with the body tilted by ``tilt_rad`` (first tilt state: the pitch) and the ball
    where it was.

    In relative coordinates (φ = θ − ψ) tilting the body alone changes φ too: every tracked
    output (``integral_outputs``: the absolute ball angles) is kept by adjusting its reference
    coordinate.
    """
    out = np.array(x, dtype=float)
    tilt = model.index(model.tilt_states[0])
    out[tilt] += tilt_rad
    for row, name in zip(model.integral_outputs, model.reference_states):
        j = model.index(name)
        if row[tilt] != 0 and row[j] != 0:
            out[j] -= row[tilt] * tilt_rad / row[j]
    return out


@dataclass(frozen=True)
class InitialTilt:
    """Recover from an initial body tilt, no reference motion (thesis 4.2.4, 5.4: 3°).

    The settling window is the whole run.
    """

    pitch_deg: float = 3.0
    duration_s: float = 10.0
    kind: str = field(default="initial_tilt", init=False)

    def __post_init__(self) -> None:
        _check_positive(self, "duration_s")

    @property
    def label(self) -> str:
        return f"initial_tilt_{self.pitch_deg:g}deg"

    def signals(self, model: Model, dt_control_s: float, x_trim: np.ndarray) -> ScenarioSignals:
        return _signals(self, model, dt_control_s, self.duration_s,
                        x0=tilted(model, x_trim, math.radians(self.pitch_deg)))


@dataclass(frozen=True)
class VelocityPulse:
    """Ball-rate step held for ``hold_s`` then back to zero (thesis 7.1: 1/3/5 rad/s, 8 s).

    Settling and overshoot are measured from the step to its end (the thesis's Table 7.1).
    ``direction_deg`` is the heading of the motion (0: +x; 45: the diagonal) for the 3-D model.
    """

    rate_rad_s: float = 3.0
    hold_s: float = 8.0
    start_s: float = 1.0
    after_s: float = 8.0
    direction_deg: float = 0.0
    kind: str = field(default="velocity_pulse", init=False)

    def __post_init__(self) -> None:
        _check_positive(self, "hold_s", "after_s")

    @property
    def label(self) -> str:
        return f"velocity_pulse_{self.rate_rad_s:g}rad_s"

    @property
    def duration_s(self) -> float:
        return self.start_s + self.hold_s + self.after_s

    def signals(self, model: Model, dt_control_s: float, x_trim: np.ndarray) -> ScenarioSignals:
        t_on, t_off = self.start_s, self.start_s + self.hold_s

        def rate(t):
            return np.where((t >= t_on - 1e-12) & (t < t_off - 1e-12), self.rate_rad_s, 0.0)

        heading = math.radians(self.direction_deg)
        return _signals(
            self, model, dt_control_s, self.duration_s, rate=rate, x0=np.array(x_trim, float),
            window=(t_on, t_off), heading=lambda t: np.full(t.size, heading),
        )


@dataclass(frozen=True)
class Trapezoid:
    """Ramp the ball rate up at ``accel_rad_s2`` to ``rate_rad_s``, hold, ramp down (thesis 7.2).

    The settling window runs from the start of the ramp to the end of the run.
    """

    accel_rad_s2: float = 3.0
    rate_rad_s: float = 3.0
    hold_s: float = 4.0
    start_s: float = 1.0
    after_s: float = 6.0
    kind: str = field(default="trapezoid", init=False)

    def __post_init__(self) -> None:
        _check_positive(self, "accel_rad_s2", "hold_s", "after_s")

    @property
    def label(self) -> str:
        return f"trapezoid_{self.accel_rad_s2:g}rad_s2"

    @property
    def ramp_s(self) -> float:
        return abs(self.rate_rad_s) / self.accel_rad_s2

    @property
    def duration_s(self) -> float:
        return self.start_s + 2 * self.ramp_s + self.hold_s + self.after_s

    def signals(self, model: Model, dt_control_s: float, x_trim: np.ndarray) -> ScenarioSignals:
        t0, ramp, hold = self.start_s, self.ramp_s, self.hold_s
        sign = math.copysign(1.0, self.rate_rad_s)

        def rate(t):
            up = np.clip((t - t0) * self.accel_rad_s2, 0, abs(self.rate_rad_s))
            down = np.clip((t0 + 2 * ramp + hold - t) * self.accel_rad_s2, 0, abs(self.rate_rad_s))
            return sign * np.minimum(up, down)

        return _signals(
            self, model, dt_control_s, self.duration_s, rate=rate, x0=np.array(x_trim, float),
            window=(t0, self.duration_s),
        )


@dataclass(frozen=True)
class Push:
    """Horizontal push on the body's centre of mass (requirement 3.1.1).

    ``force_N`` defaults to ``weight_fraction`` (5 %) of the payload weight, the payload being
    the body mass: 0.05 · 50 kg · 9.81 m/s² = 24.5 N at Table 3.2 values. ``direction_deg`` is
    the push's heading (0: +x); a planar model feels its x component.
    """

    weight_fraction: float = 0.05
    force_N: float | None = None
    push_s: float = 0.5
    start_s: float = 1.0
    duration_s: float = 8.0
    direction_deg: float = 0.0
    kind: str = field(default="push", init=False)

    def __post_init__(self) -> None:
        _check_positive(self, "push_s", "duration_s")

    @property
    def label(self) -> str:
        force = f"{self.force_N:g}N" if self.force_N is not None else f"{self.weight_fraction:g}W"
        return f"push_{force}"

    def force(self, model: Model) -> float:
        """Push force [N] for this model's parameters."""
        if self.force_N is not None:
            return float(self.force_N)
        return self.weight_fraction * model.params.body_mass * model.params.gravity

    def signals(self, model: Model, dt_control_s: float, x_trim: np.ndarray) -> ScenarioSignals:
        force = self.force(model)
        heading = math.radians(self.direction_deg)
        components = {"push_force": force * math.cos(heading), "push_force_y": force * math.sin(heading)}

        def push(t):
            out = np.zeros((t.size, model.nw))
            active = (t >= self.start_s - 1e-12) & (t < self.start_s + self.push_s - 1e-12)
            for index, name in enumerate(model.disturbance_names):
                out[active, index] = components[name]
            return out

        return _signals(
            self, model, dt_control_s, self.duration_s, push=push, x0=np.array(x_trim, float),
            window=(self.start_s, self.duration_s),
        )


@dataclass(frozen=True)
class TurnAtSpeed:
    """Accelerate to a ball rate, then turn at a yaw rate while keeping the speed (3-D).

    The ball rate ramps up at ``accel_rad_s2`` to ``rate_rad_s`` along +x; after ``straight_s``
    the heading (and the body's yaw reference) turns at ``yaw_rate_deg_s`` for ``turn_s``, then
    the robot runs straight again for ``after_s``. A planar model sees only the speed.
    """

    rate_rad_s: float = 3.0
    yaw_rate_deg_s: float = 45.0
    accel_rad_s2: float = 3.0
    straight_s: float = 3.0
    turn_s: float = 4.0
    after_s: float = 3.0
    kind: str = field(default="turn", init=False)

    def __post_init__(self) -> None:
        _check_positive(self, "accel_rad_s2", "straight_s", "turn_s", "after_s")

    @property
    def label(self) -> str:
        return f"turn_{self.rate_rad_s:g}rad_s_{self.yaw_rate_deg_s:g}deg_s"

    @property
    def duration_s(self) -> float:
        return self.straight_s + self.turn_s + self.after_s

    def signals(self, model: Model, dt_control_s: float, x_trim: np.ndarray) -> ScenarioSignals:
        t_turn, t_end = self.straight_s, self.straight_s + self.turn_s
        yaw = math.radians(self.yaw_rate_deg_s)

        def speed(t):
            return np.minimum(t * self.accel_rad_s2, abs(self.rate_rad_s)) * math.copysign(1.0, self.rate_rad_s)

        def yaw_rate(t):
            return np.where((t >= t_turn - 1e-12) & (t < t_end - 1e-12), yaw, 0.0)

        def heading(t):
            return yaw * np.clip(t - t_turn, 0.0, self.turn_s)

        return _signals(self, model, dt_control_s, self.duration_s, rate=speed,
                        x0=np.array(x_trim, float), window=(t_turn, self.duration_s),
                        heading=heading, yaw_rate=yaw_rate)


@dataclass(frozen=True)
class StartOnSlope:
    """Start upright and at rest on a slope the controller was not designed for (thesis 6.3).

    The floor slope of the run is ``slope_deg`` whatever the model's; integral action must find
    the leaning equilibrium and the holding torque.
    """

    slope_deg: float = 5.0
    duration_s: float = 10.0
    kind: str = field(default="slope", init=False)

    def __post_init__(self) -> None:
        _check_positive(self, "duration_s")
        if not abs(self.slope_deg) < 90:
            raise ValueError(f"scenario slope.slope_deg: must be within (-90, 90), got {self.slope_deg!r}")

    @property
    def label(self) -> str:
        return f"slope_{self.slope_deg:g}deg"

    def signals(self, model: Model, dt_control_s: float, x_trim: np.ndarray) -> ScenarioSignals:
        return _signals(
            self, model, dt_control_s, self.duration_s, slope=math.radians(self.slope_deg)
        )


Scenario = InitialTilt | VelocityPulse | Trapezoid | Push | TurnAtSpeed | StartOnSlope

SCENARIO_KINDS: dict[str, type] = {
    "initial_tilt": InitialTilt,
    "velocity_pulse": VelocityPulse,
    "trapezoid": Trapezoid,
    "push": Push,
    "turn": TurnAtSpeed,
    "slope": StartOnSlope,
}


def scenario_from_dict(spec: dict) -> Scenario:
    """Build a scenario from ``{"kind": ..., **parameters}``.

    Raises
    ------
    ValueError
        Naming the unknown kind or parameter and listing the valid ones.
    """
    spec = dict(spec)
    kind = spec.pop("kind", None)
    if kind not in SCENARIO_KINDS:
        raise ValueError(f"scenario kind {kind!r} is not one of {', '.join(SCENARIO_KINDS)}")
    cls = SCENARIO_KINDS[kind]
    valid = [f for f in cls.__dataclass_fields__ if f != "kind"]
    unknown = sorted(set(spec) - set(valid))
    if unknown:
        raise ValueError(
            f"scenario {kind}: unknown parameter {', '.join(unknown)}; valid: {', '.join(valid)}"
        )
    return cls(**spec)
