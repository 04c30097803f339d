"""What the robot measures: an IMU on the body and encoders on the drives (planar model).

IMU, mounted on the body axis ``mount_height_m`` above the ball centre, sampled at ``rate_hz``:

* gyro: the body pitch rate ψ̇ + bias + white noise;
* accelerometer: the specific force (acceleration minus gravity) of its mounting point in body
  axes, so it sees gravity *and* the body's acceleration. With the ball centre at
  R_s θ (cos γ, −sin γ) on a floor of slope γ and the sensor at h (sin ψ, cos ψ) from it,

      f_x = R_s θ̈ cos(ψ − γ) + h ψ̈ − g sin ψ,
      f_z = R_s θ̈ sin(ψ − γ) − h ψ̇² + g cos ψ,

  each + bias + white noise. At rest f_x = −g sin ψ and f_z = g cos ψ, so atan2(−f_x, f_z) = ψ: the tilt an
  accelerometer reads.

White noise of density N [unit/√Hz] sampled at f_s has standard deviation N √f_s per sample; a
bias is a constant plus a random walk of density B [unit/√s] (standard deviation B √Δt per
sample), drawn inside the closed loop from a seeded MRG32k3a generator
(:mod:`workbench.numerics.random`). The encoders measure each drive's angle relative to the body (the ball's relative
rotation θ − ψ planar), quantized to ``counts_per_rev`` per turn of the motor shaft (of the
wheel when the drive has no motor). The same seed gives the same run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import annotated_types as at
import casadi as ca
import numpy as np

from workbench.models.base import Model
from workbench.numerics.memo import Memo
from workbench.numerics.random import STATE_SIZE, normals, seed_state
from workbench.params import PositiveFloat, check_bounds, real_number

__all__ = ["Imu", "Encoder", "Sensors", "measurement_function", "measurement_jacobians",
           "sensor_noise", "sensor_errors", "noise_numbers", "initial_noise_state",
           "NOISE_STATE_SIZE",
           "encoder_quantum_rad", "MEASUREMENTS"]

MEASUREMENTS = ("gyro_rad_s", "accel_x_m_s2", "accel_z_m_s2", "encoder_rad")


@dataclass(frozen=True)
class Imu:
    """Gyro and accelerometer (one axis of each in the plane of motion, plus the accelerometer's
    body-axis channel).

    Parameters
    ----------
    rate_hz : float
        Sample rate [Hz]; a whole multiple of the controller's rate (the estimator runs at it).
    gyro_noise_density : float
        [rad/s/√Hz]. Default 8.7e-5 (0.005 °/s/√Hz, an MPU-6000-class MEMS gyro).
    gyro_bias_rad_s : float
        Constant bias [rad/s].
    gyro_bias_walk : float
        Bias random walk density [rad/s/√s].
    accel_noise_density : float
        [m/s²/√Hz]. Default 3.9e-3 (400 µg/√Hz).
    accel_bias_m_s2 : float
        Constant bias [m/s²] (on the body x channel, the one that reads tilt).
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
    """``(x, u, w, p) -> y``: the noise-free measurements (:data:`MEASUREMENTS` order) at state x
    with input u and push w applied (the accelerometer needs the accelerations). Memoized per
    model structure and mounting height.

    Raises
    ------
    ValueError
        For a model other than the planar one (the 3-D sensor geometry is not built yet).
    """
    if model.name != "planar":
        raise ValueError("sensors: only the planar model has a sensor model so far")
    return _MEASUREMENTS.get(("y", imu.mount_height_m), lambda: _measurements(model, imu),
                             anchors=(model.f_w_p,))


def measurement_jacobians(model: Model, imu: Imu) -> ca.Function:
    """``(x, u, p) -> (∂y/∂x, ∂y/∂u, y)`` without a push (memoized like
    :func:`measurement_function`)."""
    def build():
        measure = measurement_function(model, imu)
        x, u = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu)
        p = ca.SX.sym("p", len(model.p))
        y = measure(x, u, ca.SX.zeros(model.nw), p)
        return ca.Function("measurement_jacobians", [x, u, p],
                           [ca.jacobian(y, x), ca.jacobian(y, u), y])

    measurement_function(model, imu)  # the same checks
    return _MEASUREMENTS.get(("jacobians", imu.mount_height_m), build, anchors=(model.f_w_p,))


def _measurements(model: Model, imu: Imu) -> ca.Function:
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    w = ca.SX.sym("w", model.nw)
    p = ca.SX.sym("p", len(model.p))
    named = dict(zip(model.param_names, ca.vertsplit(p)))
    xdot = model.f_w_p(x, u, w, p)
    theta, psi, _, psi_dot, theta_dd, psi_dd = _planar_kinematics(model, x, xdot)
    Rs, g, gamma, h = named["ball_radius"], named["gravity"], named["slope"], imu.mount_height_m
    f_x = Rs * theta_dd * ca.cos(psi - gamma) + h * psi_dd - g * ca.sin(psi)
    f_z = Rs * theta_dd * ca.sin(psi - gamma) - h * psi_dot ** 2 + g * ca.cos(psi)
    y = ca.vertcat(psi_dot, f_x, f_z, theta - psi)
    return ca.Function("measurements", [x, u, w, p], [y], ["x", "u", "w", "p"], ["y"])


def encoder_quantum_rad(model: Model, encoder: Encoder) -> float:
    """One encoder count as an angle of the measured relative rotation (θ − ψ) [rad]."""
    gear = 1.0 if model.drive.motor is None else model.drive.motor.gear_ratio
    gearing = abs(float(model.input_gearing()[0]))  # wheel turns per relative ball turn
    return 2 * math.pi / (encoder.counts_per_rev * gear * gearing)


NOISE_STATE_SIZE = STATE_SIZE + 2  # the generator's state and the two bias walks


def noise_numbers(sensors: Sensors) -> np.ndarray:
    """(gyro σ, accelerometer σ, gyro bias, accelerometer bias, gyro walk step, accelerometer
    walk step) per sample, the numbers :func:`sensor_errors` takes."""
    imu = sensors.imu
    root = math.sqrt(imu.period_s)
    return np.array([imu.gyro_sigma, imu.accel_sigma, imu.gyro_bias_rad_s, imu.accel_bias_m_s2,
                     imu.gyro_bias_walk * root, imu.accel_bias_walk * root])


def initial_noise_state(seed: int) -> np.ndarray:
    """The noise state at the start of a run: the seeded generator, bias walks at zero."""
    return np.concatenate([seed_state(seed), [0.0, 0.0]])


def sensor_errors(noise_state, numbers):
    """One IMU sample's additive errors (gyro [rad/s], accelerometer x and z [m/s²]) and the new
    noise state, from the in-loop generator (:mod:`workbench.numerics.random`); NumPy or CasADi.

    The bias is the constant plus a random walk; the white noise is drawn after the walk's
    step (five normal deviates per sample).
    """
    rng, walk = noise_state[:STATE_SIZE], noise_state[STATE_SIZE:]
    rng, (n1, n2, n3, n4, n5) = normals(rng, 5)
    walk_g = walk[0] + numbers[4] * n4
    walk_a = walk[1] + numbers[5] * n5
    errors = [numbers[2] + walk_g + numbers[0] * n1, numbers[3] + walk_a + numbers[1] * n2,
              numbers[1] * n3]
    if isinstance(noise_state, (ca.SX, ca.MX)):
        return ca.vertcat(*errors), ca.vertcat(rng, walk_g, walk_a)
    return np.array(errors, float), np.concatenate([rng, [walk_g, walk_a]])


def sensor_noise(sensors: Sensors, n_samples: int, seed: int) -> np.ndarray:
    """The additive errors of ``n_samples`` IMU samples, shape (n, 3), exactly as the closed
    loop draws them from this seed (for tests and plots; the loop draws its own)."""
    state = initial_noise_state(seed)
    numbers = noise_numbers(sensors)
    out = np.empty((n_samples, 3))
    for k in range(n_samples):
        out[k], state = sensor_errors(state, numbers)
    return out
