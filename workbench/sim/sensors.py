"""What the robot measures: an IMU on the body and encoders on the drives (planar and 3-D).

IMU, mounted on the body axis ``mount_height_m`` above the ball centre, sampled at ``rate_hz``:

* gyro: the body's angular velocity in body axes (planar: the pitch rate ψ̇; 3-D: three axes)
  + bias + white noise;
* accelerometer: the specific force (acceleration minus gravity) of its mounting point in body
  axes, so it sees gravity *and* the body's acceleration. Planar, with the ball centre at
  R_s θ (cos γ, −sin γ) on a floor of slope γ and the sensor at h (sin ψ, cos ψ) from it,

      f_x = R_s θ̈ cos(ψ − γ) + h ψ̈ − g sin ψ,
      f_z = R_s θ̈ sin(ψ − γ) − h ψ̇² + g cos ψ,

  each + bias + white noise. At rest f_x = −g sin ψ and f_z = g cos ψ, so atan2(−f_x, f_z) = ψ: the
  tilt an accelerometer reads. 3-D: Rᵀ (p̈ + g e_z) of the mount point p = ball + R (0, 0, h)
  (:func:`workbench.models.spatial.body_point_specific_force`), three axes.

White noise of density N [unit/√Hz] sampled at f_s has standard deviation N √f_s per sample; a
bias is a constant plus a random walk of density B [unit/√s] (standard deviation B √Δt per
sample), drawn inside the closed loop from a seeded MRG32k3a generator
(:mod:`workbench.numerics.random`). Every gyro axis has the bias; of the accelerometer, the
channels that read tilt (planar x; 3-D x and y) have it, each with its own walk.

The encoders measure each drive's angle relative to the body, quantized to ``counts_per_rev``
per turn of the motor shaft (of the wheel when the drive has no motor). Planar, that is the
ball's relative rotation θ − ψ, a function of the state. In 3-D the wheel spins are not: the
no-slip constraint is not integrable, so a wheel's angle depends on the path. The loop then
integrates each wheel's spin rate over every plant step (trapezoidal rule, error O(Δt³) per step,
far below one count) and the encoders read that integral. The same seed gives the same run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import annotated_types as at
import casadi as ca
import numpy as np

from workbench.models.base import Model
from workbench.models.spatial import body_kinematics, body_point_specific_force
from workbench.numerics.memo import Memo
from workbench.numerics.random import STATE_SIZE, normals, seed_state
from workbench.params import PositiveFloat, check_bounds, real_number

__all__ = ["Imu", "Encoder", "Sensors", "SensorLayout", "sensor_layout", "PLANAR_SENSORS",
           "SPATIAL_SENSORS", "measurement_function", "measurement_jacobians", "encoder_map",
           "sensor_noise", "sensor_errors", "noise_numbers", "noise_sources", "initial_noise_state",
           "noise_state_size", "encoder_quantum_rad", "MEASUREMENTS"]



@dataclass(frozen=True)
class SensorLayout:
    """Which channels a model's sensors have, in measurement order (gyro, accelerometer, encoders).

    Attributes
    ----------
    gyro, accel, encoders : tuple of str
        Channel names (with units).
    biased_accel : int
        How many leading accelerometer channels carry the bias and its walk (those that read tilt).
    integrated_encoders : bool
        True when a wheel angle is not a function of the state, so the loop integrates the drive
        rates for the encoders (3-D); False when the encoders read a state function (planar).
    """

    gyro: tuple[str, ...]
    accel: tuple[str, ...]
    encoders: tuple[str, ...]
    biased_accel: int
    integrated_encoders: bool

    @property
    def names(self) -> tuple[str, ...]:
        """All channels in measurement order."""
        return self.gyro + self.accel + self.encoders

    @property
    def n_imu(self) -> int:
        """Gyro plus accelerometer channels (those with additive noise)."""
        return len(self.gyro) + len(self.accel)

    @property
    def n_walks(self) -> int:
        """Bias random walks (every gyro axis, the biased accelerometer channels)."""
        return len(self.gyro) + self.biased_accel


PLANAR_SENSORS = SensorLayout(("gyro_rad_s",), ("accel_x_m_s2", "accel_z_m_s2"), ("encoder_rad",),
                              biased_accel=1, integrated_encoders=False)
SPATIAL_SENSORS = SensorLayout(
    ("gyro_x_rad_s", "gyro_y_rad_s", "gyro_z_rad_s"),
    ("accel_x_m_s2", "accel_y_m_s2", "accel_z_m_s2"),
    ("encoder_1_rad", "encoder_2_rad", "encoder_3_rad"), biased_accel=2, integrated_encoders=True)
MEASUREMENTS = PLANAR_SENSORS.names
_LAYOUTS = {"planar": PLANAR_SENSORS, "spatial": SPATIAL_SENSORS}


def sensor_layout(model: Model) -> SensorLayout:
    """The sensor channels of ``model``.

    Raises
    ------
    ValueError
        For a model without a sensor model.
    """
    try:
        return _LAYOUTS[model.name]
    except KeyError:
        raise ValueError(f"sensors: the {model.name!r} model has no sensor model (one of "
                         f"{', '.join(_LAYOUTS)})") from None


@dataclass(frozen=True)
class Imu:
    """Gyro and accelerometer (planar: the pitch-rate gyro and the accelerometer's two in-plane
    channels; 3-D: three axes of each).

    Parameters
    ----------
    rate_hz : float
        Sample rate [Hz]; a whole multiple of the controller's rate (the estimator runs at it).
    gyro_noise_density : float
        [rad/s/√Hz]. Default 8.7e-5 (0.005 °/s/√Hz, an MPU-6000-class MEMS gyro).
    gyro_bias_rad_s : float
        Constant bias [rad/s] (of every axis).
    gyro_bias_walk : float
        Bias random walk density [rad/s/√s].
    accel_noise_density : float
        [m/s²/√Hz]. Default 3.9e-3 (400 µg/√Hz).
    accel_bias_m_s2 : float
        Constant bias [m/s²] on the channels that read tilt (body x; 3-D also y).
    accel_bias_walk : float
        Bias random walk density [m/s²/√s].
    mount_height_m : float
        Distance of the IMU from the ball centre along the body axis [m].
    """

    rate_hz: PositiveFloat = 500.0
    gyro_noise_density: Annotated[float, at.Ge(0)] = 8.7e-5
    gyro_bias_rad_s: float = 0.0
    gyro_bias_walk: Annotated[float, at.Ge(0)] = 0.0
    accel_noise_density: Annotated[float, at.Ge(0)] = 3.9e-3
    accel_bias_m_s2: float = 0.0
    accel_bias_walk: Annotated[float, at.Ge(0)] = 0.0
    mount_height_m: Annotated[float, at.Ge(0)] = 0.5

    def __post_init__(self) -> None:
        check_bounds(self, "sensors.imu")
        for name in ("gyro_bias_rad_s", "accel_bias_m_s2"):  # any sign, but a real number
            real_number("sensors.imu", name, getattr(self, name))

    @property
    def period_s(self) -> float:
        """1 / rate [s]."""
        return 1.0 / self.rate_hz

    @property
    def gyro_sigma(self) -> float:
        """Per-sample standard deviation of the gyro's white noise [rad/s]."""
        return self.gyro_noise_density * math.sqrt(self.rate_hz)

    @property
    def accel_sigma(self) -> float:
        """Per-sample standard deviation of the accelerometer's white noise [m/s²]."""
        return self.accel_noise_density * math.sqrt(self.rate_hz)


@dataclass(frozen=True)
class Encoder:
    """Drive encoders.

    Parameters
    ----------
    counts_per_rev : float
        Counts per turn of the motor shaft (of the wheel without a motor) [-], ≥ 1.
    """

    counts_per_rev: Annotated[float, at.Ge(1)] = 4096.0

    def __post_init__(self) -> None:
        check_bounds(self, "sensors.encoder")


@dataclass(frozen=True)
class Sensors:
    """The robot's sensors and the seed of their noise.

    Parameters
    ----------
    imu : Imu
    encoder : Encoder
    seed : int
        Base seed; each case draws from its own stream derived from it.
    """

    imu: Imu = Imu()
    encoder: Encoder = Encoder()
    seed: int = 0


def _planar_kinematics(model: Model, x, xdot):
    """(θ, ψ, θ̇, ψ̇, θ̈, ψ̈) from a planar state in either coordinates."""
    names = model.state_names
    psi, psi_dot = x[names.index("psi")], x[names.index("psi_dot")]
    psi_dd = xdot[names.index("psi_dot")]
    if "theta" in names:
        theta, theta_dot = x[names.index("theta")], x[names.index("theta_dot")]
        theta_dd = xdot[names.index("theta_dot")]
    else:  # relative coordinates: θ = φ + ψ
        theta = x[names.index("phi")] + psi
        theta_dot = x[names.index("phi_dot")] + psi_dot
        theta_dd = xdot[names.index("phi_dot")] + psi_dd
    return theta, psi, theta_dot, psi_dot, theta_dd, psi_dd


_MEASUREMENTS = Memo("measurement functions")


def measurement_function(model: Model, imu: Imu) -> ca.Function:
    """``(x, u, w, p) -> y``: the noise-free readings that are functions of the state — the IMU's
    (gyro, then accelerometer) and, where the encoders read a state function (planar), the
    encoders — at state x with input u and push w applied (the accelerometer needs the
    accelerations). Order: :func:`sensor_layout`'s ``names``, without integrated encoders.
    Memoized per model structure and mounting height.

    Raises
    ------
    ValueError
        For a model without a sensor model.
    """
    layout = sensor_layout(model)
    build = _planar_measurements if layout is PLANAR_SENSORS else _spatial_measurements
    return _MEASUREMENTS.get(("y", imu.mount_height_m), lambda: build(model, imu),
                             anchors=(model.f_w_p,))


def encoder_map(model: Model) -> ca.Function:
    """``(x, p) -> E``: the drive angles' rates per configuration rate, φ̇ = E(q) q̇ (n_drives × nq),
    the map the 3-D encoders integrate (memoized). Its value at the trim is the encoders'
    first-order model, φ ≈ E q, exact to first order about a standstill."""
    def build():
        x = ca.SX.sym("x", model.nx)
        p = ca.SX.sym("p", len(model.p))
        nq = model.nx // 2
        rates = model.drive_rate_p(x, p)
        return ca.Function("encoder_map", [x, p], [ca.jacobian(rates, x)[:, nq:]], ["x", "p"], ["E"])

    return _MEASUREMENTS.get("encoder_map", build, anchors=(model.drive_rate_p,))


def measurement_jacobians(model: Model, imu: Imu) -> ca.Function:
    """``(x, u, p) -> (∂y/∂x, ∂y/∂u, y)`` without a push, over every channel of
    :func:`sensor_layout` (memoized like :func:`measurement_function`). Integrated encoders
    (3-D) enter through their first-order model φ = E(x) q at x (:func:`encoder_map`)."""
    layout = sensor_layout(model)

    def build():
        measure = measurement_function(model, imu)
        x, u = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu)
        p = ca.SX.sym("p", len(model.p))
        y = measure(x, u, ca.SX.zeros(model.nw), p)
        C, D = ca.jacobian(y, x), ca.jacobian(y, u)
        if layout.integrated_encoders:
            nq = model.nx // 2
            E = encoder_map(model)(x, p)
            C = ca.vertcat(C, ca.horzcat(E, ca.SX.zeros(E.shape[0], model.nx - nq)))
            D = ca.vertcat(D, ca.SX.zeros(E.shape[0], model.nu))
            y = ca.vertcat(y, E @ x[:nq])
        return ca.Function("measurement_jacobians", [x, u, p], [C, D, y])

    measurement_function(model, imu)  # the same checks
    return _MEASUREMENTS.get(("jacobians", imu.mount_height_m), build, anchors=(model.f_w_p,))


def _symbols(model: Model):
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    w = ca.SX.sym("w", model.nw)
    p = ca.SX.sym("p", len(model.p))
    return x, u, w, p, dict(zip(model.param_names, ca.vertsplit(p)))


def _planar_measurements(model: Model, imu: Imu) -> ca.Function:
    x, u, w, p, named = _symbols(model)
    xdot = model.f_w_p(x, u, w, p)
    theta, psi, _, psi_dot, theta_dd, psi_dd = _planar_kinematics(model, x, xdot)
    Rs, g, gamma, h = named["ball_radius"], named["gravity"], named["slope"], imu.mount_height_m
    f_x = Rs * theta_dd * ca.cos(psi - gamma) + h * psi_dd - g * ca.sin(psi)
    f_z = Rs * theta_dd * ca.sin(psi - gamma) - h * psi_dot ** 2 + g * ca.cos(psi)
    y = ca.vertcat(psi_dot, f_x, f_z, theta - psi)
    return ca.Function("measurements", [x, u, w, p], [y], ["x", "u", "w", "p"], ["y"])


def _spatial_measurements(model: Model, imu: Imu) -> ca.Function:
    x, u, w, p, named = _symbols(model)
    nq = model.nx // 2
    q, qd = ca.SX.sym("q", nq), ca.SX.sym("qd", nq)
    qdd = model.f_w_p(ca.vertcat(q, qd), u, w, p)[nq:]
    _, _, _, omega = body_kinematics(q, qd, named["ball_radius"], named["slope"])
    force = body_point_specific_force(q, qd, qdd, named["ball_radius"], named["slope"],
                                      named["gravity"], imu.mount_height_m)
    y = ca.substitute(ca.vertcat(omega, force), ca.vertcat(q, qd), x)
    return ca.Function("measurements", [x, u, w, p], [y], ["x", "u", "w", "p"], ["y"])


def encoder_quantum_rad(model: Model, encoder: Encoder) -> float:
    """One encoder count as an angle of the measured rotation [rad]: planar the relative ball
    angle θ − ψ, 3-D the wheel's angle relative to the body."""
    gear = 1.0 if model.drive.motor is None else model.drive.motor.gear_ratio
    gearing = abs(float(model.input_gearing()[0]))  # wheel turns per measured turn
    return 2 * math.pi / (encoder.counts_per_rev * gear * gearing)


def noise_state_size(layout: SensorLayout) -> int:
    """Length of the loop's sensor state: the generator's, the bias walks and, for integrated
    encoders, the wheel angles and the wheel rates of the last plant step."""
    extra = 2 * len(layout.encoders) if layout.integrated_encoders else 0
    return STATE_SIZE + layout.n_walks + extra


def noise_numbers(sensors: Sensors) -> np.ndarray:
    """(gyro σ, accelerometer σ, gyro bias, accelerometer bias, gyro walk step, accelerometer
    walk step) per sample, the numbers :func:`sensor_errors` takes."""
    imu = sensors.imu
    root = math.sqrt(imu.period_s)
    return np.array([imu.gyro_sigma, imu.accel_sigma, imu.gyro_bias_rad_s, imu.accel_bias_m_s2,
                     imu.gyro_bias_walk * root, imu.accel_bias_walk * root])


def initial_noise_state(seed: int, layout: SensorLayout = PLANAR_SENSORS,
                        wheel_angles=None, wheel_rates=None) -> np.ndarray:
    """The sensor state at the start of a run: the seeded generator, bias walks at zero, and
    (integrated encoders) the wheel angles and rates at the start [rad, rad/s]."""
    parts = [seed_state(seed), np.zeros(layout.n_walks)]
    if layout.integrated_encoders:
        parts += [np.asarray(wheel_angles, float).ravel(), np.asarray(wheel_rates, float).ravel()]
    return np.concatenate(parts)


def noise_sources(sensors: Sensors) -> tuple[bool, bool, bool, bool]:
    """Which random sources the sensors have: (gyro white noise, accelerometer white noise,
    gyro bias walk, accelerometer bias walk) — each drawn only when its density is non-zero,
    so a quiet source costs the loop nothing. Part of a loop's compiled structure."""
    imu = sensors.imu
    return (imu.gyro_noise_density > 0, imu.accel_noise_density > 0, imu.gyro_bias_walk > 0,
            imu.accel_bias_walk > 0)


def sensor_errors(noise_state, numbers, layout: SensorLayout = PLANAR_SENSORS,
                  sources: tuple[bool, bool, bool, bool] = (True, True, True, True)):
    """One IMU sample's additive errors (gyro axes [rad/s], then accelerometer channels [m/s²])
    and the new generator-and-walk state, from the in-loop generator
    (:mod:`workbench.numerics.random`); NumPy or CasADi.

    The bias is the constant plus a random walk; the white noise is drawn before the walks'
    steps (gyro axes, accelerometer channels, gyro walks, accelerometer walks), each group only
    when ``sources`` (:func:`noise_sources`) has it: planar up to five normal deviates per
    sample, 3-D up to eleven. Only the generator and walk entries of ``noise_state`` are read
    and returned.
    """
    ng, na, nb = len(layout.gyro), len(layout.accel), layout.biased_accel
    rng, walk = noise_state[:STATE_SIZE], noise_state[STATE_SIZE:STATE_SIZE + layout.n_walks]
    counts = (ng, na, ng, nb)
    wanted = sum(c for c, on in zip(counts, sources) if on)
    rng, draws = normals(rng, wanted) if wanted else (rng, [])
    groups, at = [], 0
    for count, on in zip(counts, sources):
        groups.append(draws[at:at + count] if on else None)
        at += count if on else 0
    white_g, white_a, step_g, step_a = groups
    walks = [walk[i] + numbers[4] * step_g[i] if step_g else walk[i] for i in range(ng)]
    walks += [walk[ng + j] + numbers[5] * step_a[j] if step_a else walk[ng + j] for j in range(nb)]
    errors = [numbers[2] + walks[i] + numbers[0] * white_g[i] if white_g
              else numbers[2] + walks[i] for i in range(ng)]
    for j in range(na):
        bias = [numbers[3] + walks[ng + j]] if j < nb else []
        white = [numbers[1] * white_a[j]] if white_a else []
        terms = bias + white
        errors.append(terms[0] + terms[1] if len(terms) == 2 else terms[0] if terms
                      else 0 * numbers[1])
    if isinstance(noise_state, (ca.SX, ca.MX)):
        return ca.vertcat(*errors), ca.vertcat(rng, *walks)
    return np.array(errors, float), np.concatenate([rng, walks])


def sensor_noise(sensors: Sensors, n_samples: int, seed: int,
                 layout: SensorLayout = PLANAR_SENSORS) -> np.ndarray:
    """The additive errors of ``n_samples`` IMU samples, shape (n, gyro + accelerometer
    channels), exactly as the closed loop draws them from this seed (for tests and plots; the
    loop draws its own)."""
    state = initial_noise_state(seed, layout, np.zeros(len(layout.encoders)),
                                np.zeros(len(layout.encoders)))[:STATE_SIZE + layout.n_walks]
    numbers = noise_numbers(sensors)
    sources = noise_sources(sensors)
    out = np.empty((n_samples, layout.n_imu))
    for k in range(n_samples):
        out[k], state = sensor_errors(state, numbers, layout, sources)
    return out
