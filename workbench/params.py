"""Physical parameters of a ballbot.

The defaults are the preliminary design of the source thesis (Table 3.2); the fields the thesis
does not have (actuating wheel, damping, rolling resistance) default to values that make the
models reduce exactly to the thesis model.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from dataclasses import dataclass
from typing import Annotated

import annotated_types as at
import numpy as np

__all__ = ["BallbotParams", "Drive", "MOTOR_VECTOR", "Motor", "current_bounds", "PositiveFloat", "check_bounds", "param_names", "real_number",
           "replace_known"]

# A float that must be finite and > 0. Bounds are declared on dataclass fields with
# ``annotated_types`` so that the dataclass (``check_bounds``) and the study schema (pydantic reads
# the same metadata) enforce one declaration.
PositiveFloat = Annotated[float, at.Gt(0)]


def replace_known(record, label: str, changes: dict):
    """``dataclasses.replace`` that names unknown fields and lists the valid ones."""
    valid = [f.name for f in dataclasses.fields(record)]
    unknown = sorted(set(changes) - set(valid))
    if unknown:
        raise ValueError(f"unknown {label} {', '.join(unknown)}; valid names: {', '.join(valid)}")
    return dataclasses.replace(record, **changes)


def real_number(owner: str, name: str, value) -> float:
    """``value`` as a float, or a ValueError naming ``owner.name`` if it is not a finite real."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{owner}.{name}: expected a real number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{owner}.{name}: must be finite, got {value!r}")
    return float(value)

_BOUND_TEXT = {at.Gt: ">", at.Ge: ">=", at.Lt: "<", at.Le: "<="}
_BOUND_TEST = {at.Gt: lambda v, b: v > b, at.Ge: lambda v, b: v >= b,
               at.Lt: lambda v, b: v < b, at.Le: lambda v, b: v <= b}


def _bounds(hint) -> tuple[bool, list]:
    """(value may be None, annotated_types bounds) of a field's type hint."""
    optional = False
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        optional = len(args) < len(typing.get_args(hint))
        hint = args[0] if len(args) == 1 else hint
    if typing.get_origin(hint) is not Annotated:
        return optional, []
    bounds = []
    for item in hint.__metadata__:
        if isinstance(item, at.Interval):
            bounds += [cls(v) for cls, v in ((at.Gt, item.gt), (at.Ge, item.ge), (at.Lt, item.lt),
                                             (at.Le, item.le)) if v is not None]
        elif type(item) in _BOUND_TEST:
            bounds.append(item)
    return optional, bounds


def check_bounds(record, owner: str) -> None:
    """Check the ``annotated_types`` bounds (Gt, Ge, Lt, Le) declared on a dataclass's fields.

    Bounded fields must hold finite real numbers (or None where the type allows it) inside their
    bounds. Call it from ``__post_init__``.

    Raises
    ------
    ValueError
        Naming ``owner.field``, the bound and the value, e.g. ``mpc.dt_s: must be > 0, got -1``.
    """
    for name, optional, bounds in _declared_bounds(type(record)):
        value = getattr(record, name)
        if value is None and optional:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            first, limit = bounds[0]
            raise ValueError(f"{owner}.{name}: must be a finite number "
                             f"{_BOUND_TEXT[type(first)]} {limit}, got {value!r}")
        for bound, limit in bounds:
            if not _BOUND_TEST[type(bound)](value, limit):
                raise ValueError(f"{owner}.{name}: must be {_BOUND_TEXT[type(bound)]} "
                                 f"{limit:g}, got {value!r}")


@functools.lru_cache(maxsize=None)
def _declared_bounds(cls: type) -> tuple:
    """(field, may be None, ((bound, its value), ...)) of every bounded field of a dataclass;
    resolving the type hints costs ~0.3 ms, far more than checking them, so it happens once per
    class."""
    hints = typing.get_type_hints(cls, include_extras=True)
    out = []
    for field in dataclasses.fields(cls):
        optional, bounds = _bounds(hints[field.name])
        if bounds:
            out.append((field.name, optional, tuple((b, _bound_value(b)) for b in bounds)))
    return tuple(out)


def _bound_value(bound) -> float:
    # Gt(gt=0), Ge(ge=0), ...: each bound is a one-field dataclass.
    return getattr(bound, dataclasses.fields(bound)[0].name)


# Fields that must be strictly positive (a zero makes the mass matrix singular or the geometry void).
_POSITIVE = frozenset((
    "body_mass",
    "ball_mass",
    "ball_radius",
    "ball_inertia",
    "body_pitch_inertia",
    "body_roll_inertia",
    "com_height",
    "gravity",
    "wheel_radius",
    "body_yaw_inertia",
    "wheel_zenith_deg",
))


@dataclass(frozen=True)
class BallbotParams:
    """Ballbot parameters, SI units.

    Parameters
    ----------
    body_mass : float
        Body mass M_b [kg]. Thesis Table 3.2: 50.
    ball_mass : float
        Ball mass M_s [kg]. Table 3.2: 2.5.
    ball_radius : float
        Ball radius R_s [m]. Table 3.2: 0.16.
    ball_inertia : float
        Ball moment of inertia about a diameter J_s [kg m^2]. Table 3.2: 0.016.
    body_pitch_inertia : float
        Body pitch inertia about its centre of mass J_psi [kg m^2]. Table 3.2: 12.48.
    body_roll_inertia : float
        Body roll inertia about its centre of mass J_phi [kg m^2]. Table 3.2: 12.48.
    com_height : float
        Distance L from the ball centre to the body's centre of mass [m]. Table 3.2: 0.6.
    gravity : float
        Gravitational acceleration g [m/s^2].
    wheel_radius : float
        Radius r_w of the actuating wheel that drives the ball [m]. Not in the thesis; 0.06 m is a
        typical omniwheel for a ball of this size. Irrelevant while wheel mass and inertia are zero.
    wheel_mass : float
        Mass of the actuating wheel and its motor [kg], carried by the body at distance
        ``ball_radius + wheel_radius`` from the ball centre along the body axis. Default 0
        (thesis model: the wheel is part of the body).
    wheel_inertia : float
        Inertia of wheel plus motor rotor about the wheel axle [kg m^2]. Default 0.
    ball_body_damping : float
        Viscous torque coefficient between ball and body (motor back-EMF, bearings)
        [N m s/rad]: the torque on the ball is ``-ball_body_damping * (theta_dot - psi_dot)``.
    rolling_resistance_f0 : float
        Constant part f_v0 of the rolling-resistance coefficient (thesis eq. 4.5) [-].
    rolling_resistance_f2 : float
        Quadratic part f_v2 of the rolling-resistance coefficient [s^2/rad^2]; the resisting
        torque is ``M_R = F_N * R_s * (f_v0 + f_v2 * omega**2)``.
    static_friction_torque : float
        Breakaway torque C_S [N m]: at rest, friction balances the active torque up to this value.
        If it is below the rolling resistance at zero speed, that value is the limit instead.
    body_yaw_inertia : float
        Body inertia about its own vertical axis [kg m^2] (3-D model only). Not in Table 3.2: the
        default is a uniform 50 kg cylinder of radius 0.25 m, ½·50·0.25² = 1.5625.
    wheel_zenith_deg : float
        Angle between the body axis and the line from the ball centre to each omniwheel's contact
        point [deg] (3-D model; 45° is the common choice of Rezero and Fankhauser's ballbot).
    wheel_azimuth_deg : float
        Azimuth of wheel 1 in the body frame, measured from the body x axis [deg]; wheels 2 and 3
        follow at +120° and +240° (3-D model).

    Raises
    ------
    ValueError
        If a field is not a finite real number, a mass/radius/inertia/com_height/gravity is not
        positive, or a wheel, damping or friction value is negative. The message names the field.

    Examples
    --------
    >>> heavy = dataclasses.replace(BallbotParams(), body_mass=75.0)
    """

    body_mass: float = 50.0
    ball_mass: float = 2.5
    ball_radius: float = 0.16
    ball_inertia: float = 0.016
    body_pitch_inertia: float = 12.48
    body_roll_inertia: float = 12.48
    com_height: float = 0.6
    gravity: float = 9.81
    wheel_radius: float = 0.06
    wheel_mass: float = 0.0
    wheel_inertia: float = 0.0
    ball_body_damping: float = 0.0
    rolling_resistance_f0: float = 0.0
    rolling_resistance_f2: float = 0.0
    static_friction_torque: float = 0.0
    body_yaw_inertia: float = 1.5625
    wheel_zenith_deg: float = 45.0
    wheel_azimuth_deg: float = 0.0

    def __post_init__(self) -> None:
        for name in param_names():
            value = getattr(self, name)
            if type(value) is not float or not math.isfinite(value):
                value = real_number("BallbotParams", name, value)  # raises unless a real
                # Store floats so that the parameter vector and any hash of it are type-stable.
                object.__setattr__(self, name, value)
            if name in _POSITIVE and value <= 0.0:
                raise ValueError(f"BallbotParams.{name}: must be > 0, got {value!r}")
            if name == "wheel_zenith_deg" and not value < 90.0:
                raise ValueError(f"BallbotParams.{name}: must be in (0, 90), got {value!r}")
            if value < 0.0 and name != "wheel_azimuth_deg":
                raise ValueError(f"BallbotParams.{name}: must be >= 0, got {value!r}")

    def replace(self, **changes: float) -> "BallbotParams":
        """Return a copy with some fields changed.

        Raises
        ------
        ValueError
            If a name is not a field (the message lists the valid names) or a value is invalid.
        """
        return replace_known(self, "BallbotParams field", changes)

    @property
    def total_mass(self) -> float:
        """Body + ball + wheel mass [kg]."""
        return self.body_mass + self.ball_mass + self.wheel_mass


@dataclass(frozen=True)
class Motor:
    """One drive train: a DC motor behind a gearbox, fed from a supply through a current loop.

    The motor turns ``gear_ratio`` times per turn of its wheel. Electrical equation
    V_a = R i + L di/dt + k_t ω_m (SI units: the back-EMF constant equals k_t), torque at the wheel
    τ_w = n η k_t i, motor speed ω_m = n ω_w. The drive electronics run a current loop that
    tracks the commanded current within ±``current_limit_A`` and a terminal voltage
    |V_a| ≤ ``supply_voltage_V``. Without inductance the current follows its command at once
    (inside the voltage bound); with inductance it follows it as a first-order lag of
    ``current_loop_bandwidth_Hz`` (a PI loop tuned to cancel the L/R pole), with di/dt itself
    bounded by the voltage left after R i and the back-EMF.

    The torque envelope at the wheel for a wheel speed ω_w (see :meth:`wheel_torque_bounds`):
    τ_w ≤ n η k_t min(i_max, (V − k_t n ω_w)/R) and τ_w ≥ n η k_t max(−i_max, (−V − k_t n ω_w)/R).
    The efficiency η scales the torque in both directions (a lossy gear that also brakes less).

    Parameters
    ----------
    torque_constant_Nm_A : float
        Motor torque constant k_t [N m/A] (= back-EMF constant [V s/rad]).
    resistance_ohm : float
        Terminal resistance R [Ω].
    current_limit_A : float
        Largest current the drive lets through, |i| ≤ this [A].
    supply_voltage_V : float
        Supply (bus) voltage V: the terminal voltage stays within ±V [V].
    gear_ratio : float
        n, motor turns per wheel turn [-].
    gear_efficiency : float
        η in (0, 1] [-]. Default 1.
    inductance_H : float
        Terminal inductance L [H]; 0 (default) leaves out the electrical dynamics.
    rotor_inertia_kgm2 : float
        Rotor inertia about its shaft [kg m^2]; it adds n² J_r to the wheel inertia the model
        sees (the rotor's own share of the body's rotation, O(1/n) of it, is left out).
    current_loop_bandwidth_Hz : float
        Bandwidth of the current loop [Hz]; used only with inductance. Default 1 kHz.

    Raises
    ------
    ValueError
        Naming ``drive.<field>`` for a value outside its bounds (e.g. a negative resistance or a
        zero gear ratio).

    Examples
    --------
    >>> m = Motor(torque_constant_Nm_A=0.1, resistance_ohm=0.5, current_limit_A=20.0,
    ...           supply_voltage_V=24.0, gear_ratio=15.0)
    >>> round(m.stall_torque_Nm, 6)   # n η k_t V / R at the wheel
    72.0
    """

    torque_constant_Nm_A: PositiveFloat
    resistance_ohm: PositiveFloat
    current_limit_A: PositiveFloat
    supply_voltage_V: PositiveFloat
    gear_ratio: PositiveFloat
    gear_efficiency: Annotated[float, at.Gt(0), at.Le(1)] = 1.0
    inductance_H: Annotated[float, at.Ge(0)] = 0.0
    rotor_inertia_kgm2: Annotated[float, at.Ge(0)] = 0.0
    current_loop_bandwidth_Hz: PositiveFloat = 1000.0

    def __post_init__(self) -> None:
        check_bounds(self, "drive")
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, float(getattr(self, f.name)))

    @property
    def torque_per_amp_Nm_A(self) -> float:
        """n η k_t: wheel torque per ampere [N m/A]."""
        return self.gear_ratio * self.gear_efficiency * self.torque_constant_Nm_A

    @property
    def stall_torque_Nm(self) -> float:
        """Wheel torque at standstill with the full supply voltage and no current limit,
        n η k_t V / R [N m]."""
        return self.torque_per_amp_Nm_A * self.supply_voltage_V / self.resistance_ohm

    @property
    def peak_torque_Nm(self) -> float:
        """Largest wheel torque at standstill, n η k_t min(i_max, V/R) [N m]."""
        return self.torque_per_amp_Nm_A * min(self.current_limit_A,
                                              self.supply_voltage_V / self.resistance_ohm)

    @property
    def no_load_speed_rad_s(self) -> float:
        """Wheel speed at which the back-EMF reaches the supply voltage, V / (k_t n) [rad/s]."""
        return self.supply_voltage_V / (self.torque_constant_Nm_A * self.gear_ratio)

    @property
    def electrical_time_constant_s(self) -> float:
        """L / R [s] (0 without inductance)."""
        return self.inductance_H / self.resistance_ohm

    @property
    def reflected_inertia_kgm2(self) -> float:
        """n² J_r: the rotor's inertia as seen at the wheel axle [kg m^2]."""
        return self.gear_ratio ** 2 * self.rotor_inertia_kgm2

    def vector(self) -> tuple[float, ...]:
        """The numbers a compiled loop takes, in :data:`MOTOR_VECTOR` order."""
        return tuple(getattr(self, name) for name in MOTOR_VECTOR)

    def wheel_torque_bounds(self, wheel_speed_rad_s):
        """(lower, upper) wheel torque the drive can apply at a wheel speed [N m].

        Works on floats, numpy arrays and CasADi expressions. Where back-EMF alone drives more
        than the current limit (beyond no-load speed), the bound is the voltage-limited value
        nearest to the allowed range.
        """
        return _torque_bounds(self.vector(), wheel_speed_rad_s)


# The motor fields a compiled loop takes as numbers, in this order.
MOTOR_VECTOR = ("torque_constant_Nm_A", "resistance_ohm", "current_limit_A", "supply_voltage_V",
                "gear_ratio", "gear_efficiency", "inductance_H", "current_loop_bandwidth_Hz")


def current_bounds(values, motor_speed_rad_s, fmin=None, fmax=None):
    """(lower, upper) current [A] within the current limit and the voltage left after the
    back-EMF at a motor speed, for the numbers of :meth:`Motor.vector` (floats, numpy or
    CasADi; pass ``casadi.fmin``/``fmax`` for symbolic use). Beyond the speed where back-EMF
    alone drives more than the limit, both bounds are the voltage-limited value nearest to it.
    """
    fmin = fmin or np.minimum
    fmax = fmax or np.maximum
    k_t, R, i_max, V = values[0], values[1], values[2], values[3]
    v_lo = (-V - k_t * motor_speed_rad_s) / R
    v_hi = (V - k_t * motor_speed_rad_s) / R
    lo = fmax(-i_max, v_lo)
    hi = fmin(i_max, v_hi)
    return fmin(lo, v_hi), fmax(hi, v_lo)


def _torque_bounds(values, wheel_speed):
    n = values[4]
    scale = values[4] * values[5] * values[0]
    lo, hi = current_bounds(values, n * wheel_speed)
    return scale * lo, scale * hi


@dataclass(frozen=True)
class Drive:
    """The robot's drives as the closed loop and the controllers see them, one per model input.

    A flat torque bound per input (the thesis's motor: |τ| ≤ 30 N m) the loop saturates every
    input on and the MPC plans within; with a ``motor``, the loop saturates on the motor's
    speed-dependent envelope instead (and the flat bound is the envelope's standstill peak at
    the input, which the MPC and the tuner keep).

    Parameters
    ----------
    torque_limit_Nm : float
        |u_i| ≤ this for every input i [N m] (planar: the ball-equivalent torque; 3-D: each
        wheel's motor torque).
    motor : Motor or None
        The drive train of every input (all alike); None: the flat bound only.

    Raises
    ------
    ValueError
        If the limit is not a finite number > 0.
    """

    torque_limit_Nm: PositiveFloat = 30.0
    motor: Motor | None = None

    def __post_init__(self) -> None:
        check_bounds(self, "drive")
        object.__setattr__(self, "torque_limit_Nm", float(self.torque_limit_Nm))


@functools.lru_cache(maxsize=None)
def param_names() -> tuple[str, ...]:
    """Names of the ``BallbotParams`` fields, in declaration order (made once: a sweep checks
    every point's parameters)."""
    return tuple(f.name for f in dataclasses.fields(BallbotParams))
