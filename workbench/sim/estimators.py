"""State estimators that turn IMU and encoder samples into the state a controller acts on.

All run at the IMU rate on every sample (:mod:`workbench.sim.sensors`); the controller reads the
latest estimate at its own, slower or equal, rate. The estimator knows the command it sent (the
delayed command, within the flat torque limit), not what the drive actually delivered. Each
estimator's first ``nx`` state entries are the estimate x̂ in the model's state order. At the
start of a run the estimate is the true initial state (the filter has converged while the robot
stood still before the scenario), biases are estimated as zero.

``complementary``
    Tilt ψ̂_k = α (ψ̂_{k−1} + h ω_gyro) + (1 − α) ψ_acc with ψ_acc = atan2(−f_x, f_z) and
    α = τ/(τ + h), τ = 1/(2π f_c): low-pass on the accelerometer's tilt, high-pass on the
    integrated gyro, crossing over at f_c. Pitch rate = gyro; the relative ball angle from the
    encoder, its rate by differencing; θ = (θ − ψ) + ψ̂.
``kalman`` (``form: steady_state``)
    Linear Kalman filter on the model linearized at its static trim and discretized (ZOH) at
    the IMU period, with the gyro bias as an extra random-walk state; process noise is a torque
    disturbance of standard deviation ``torque_noise_Nm`` per sample on the input (and the
    gyro's bias walk), measurement noise the sensors' white noise and the encoder's
    quantization q²/12. The gain is the steady-state one (discrete Riccati equation; predictor
    gain Φ M equals python-control's ``dlqe``).
``kalman`` (``form: extended``)
    The same noise model on the nonlinear model: RK4 prediction over the IMU period with its
    exact Jacobian, the nonlinear accelerometer model and its Jacobian, Joseph-form update.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal

import annotated_types as at
import casadi as ca
import numpy as np
from scipy.linalg import solve_discrete_are

from workbench.models.base import Model
from workbench.numerics.hold import hold_integrals
from workbench.numerics.rk4 import rk4
from workbench.params import PositiveFloat, check_bounds
from workbench.sim.sensors import (Sensors, encoder_quantum_rad, measurement_function,
                                   measurement_jacobians)

__all__ = ["EstimatorConfig", "ESTIMATOR_KINDS", "KALMAN_FORMS", "KalmanDesign", "kalman_design",
           "complementary_step", "complementary_alpha", "Sensing", "SensingPlan", "sensing_plan",
           "estimator_step", "quantize"]

ESTIMATOR_KINDS = ("none", "complementary", "kalman")
KALMAN_FORMS = ("steady_state", "extended")
EstimatorKind = Literal["none", "complementary", "kalman"]
KalmanForm = Literal["steady_state", "extended"]


@dataclass(frozen=True)
class EstimatorConfig:
    """Which estimator and its tuning.

    Parameters
    ----------
    kind : {"none", "complementary", "kalman"}
    form : {"steady_state", "extended"}
        Kalman filter only.
    crossover_hz : float
        Complementary filter's crossover f_c [Hz].
    torque_noise_Nm : float
        Kalman filter's process noise: standard deviation of an unknown input torque per IMU
        sample [N m].
    """

    kind: EstimatorKind = "none"
    form: KalmanForm = "steady_state"
    crossover_hz: PositiveFloat = 0.5
    torque_noise_Nm: PositiveFloat = 2.0

    def __post_init__(self) -> None:
        check_bounds(self, "estimator")
        if self.kind not in ESTIMATOR_KINDS:
            raise ValueError(f"estimator.kind: {self.kind!r} is not one of {', '.join(ESTIMATOR_KINDS)}")
        if self.form not in KALMAN_FORMS:
            raise ValueError(f"estimator.form: {self.form!r} is not one of {', '.join(KALMAN_FORMS)}")


@dataclass(frozen=True)
class Sensing:
    """Sensors, the estimator over them, and the seed of this run's noise."""

    sensors: Sensors
    estimator: EstimatorConfig
    seed: int = 0


def complementary_step(psi_prev, gyro, psi_acc, alpha, h):
    """One complementary-filter update ψ̂ = α (ψ̂_prev + h·gyro) + (1 − α) ψ_acc (numbers, numpy
    or CasADi)."""
    return alpha * (psi_prev + h * gyro) + (1 - alpha) * psi_acc


def complementary_alpha(crossover_hz: float, h: float) -> float:
    """α = τ/(τ + h) with τ = 1/(2π f_c)."""
    tau = 1.0 / (2 * math.pi * crossover_hz)
    return tau / (tau + h)


@dataclass(frozen=True)
class KalmanDesign:
    """The linear Kalman filter of a model and its sensors at one IMU period.

    z = (x − x_trim, gyro bias); z⁺ = Φ z + Γ (u − u_trim) + G v, y − y_trim = C z + D (u − u_trim)
    + n, cov(v) = QN, cov(n) = RN. ``M`` is the filter (measurement-update) gain, ``P`` the
    steady prior covariance; the predictor gain is Φ M.
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    G: np.ndarray
    C: np.ndarray
    D: np.ndarray
    QN: np.ndarray
    RN: np.ndarray
    M: np.ndarray
    P: np.ndarray
    x_trim: np.ndarray
    u_trim: np.ndarray
    y_trim: np.ndarray

    @property
    def predictor_gain(self) -> np.ndarray:
        """Φ M: the gain of x̂_{k+1|k} = Φ x̂_{k|k−1} + Γ u + L (y − C x̂ − D u) (``dlqe``'s L)."""
        return self.Phi @ self.M


def _noise_covariances(model: Model, sensors: Sensors, config: EstimatorConfig):
    imu = sensors.imu
    q = encoder_quantum_rad(model, sensors.encoder)
    # A floor keeps the bias state's Riccati equation well posed when no walk is specified.
    walk = max(imu.gyro_bias_walk, 1e-7) ** 2 * imu.period_s
    QN = np.diag([config.torque_noise_Nm ** 2] * model.nu + [walk])
    RN = np.diag([max(imu.gyro_sigma, 1e-9) ** 2, max(imu.accel_sigma, 1e-9) ** 2,
                  max(imu.accel_sigma, 1e-9) ** 2, q ** 2 / 12])
    return QN, RN


def kalman_design(model: Model, sensors: Sensors, config: EstimatorConfig) -> KalmanDesign:
    """The steady-state Kalman filter of ``model`` (at its static trim) with these sensors.

    Raises
    ------
    ValueError
        Without a trim, or when the Riccati equation has no stabilizing solution.
    """
    trim = model.trim()
    if not trim.success:
        raise ValueError(f"estimator: no trim to linearize at: {trim.message}")
    h = sensors.imu.period_s
    nx, nu = model.nx, model.nu
    A, B = model.linearize(trim.x, trim.u)
    Phi_x, Gamma_x = hold_integrals(A, B, h)
    jac = measurement_jacobians(model, sensors.imu)
    Cx, D, y_trim = (np.array(v) for v in jac(trim.x, trim.u, model.p))
    nz = nx + 1
    Phi = np.eye(nz)
    Phi[:nx, :nx] = Phi_x
    Gamma = np.vstack([Gamma_x, np.zeros((1, nu))])
    G = np.zeros((nz, nu + 1))
    G[:nx, :nu] = Gamma_x
    G[nx, nu] = 1.0
    C = np.hstack([Cx, np.zeros((Cx.shape[0], 1))])
    C[0, nx] = 1.0  # the gyro reads its bias
    QN, RN = _noise_covariances(model, sensors, config)
    try:
        P = solve_discrete_are(Phi.T, C.T, G @ QN @ G.T, RN)
    except (np.linalg.LinAlgError, ValueError) as err:
        raise ValueError(f"estimator: no steady-state Kalman gain ({err})") from None
    M = P @ C.T @ np.linalg.inv(C @ P @ C.T + RN)
    return KalmanDesign(Phi, Gamma, G, C, D, QN, RN, M, P, np.asarray(trim.x, float),
                        np.asarray(trim.u, float), y_trim.ravel())


@dataclass(frozen=True)
class SensingPlan:
    """How a run senses and estimates: its estimator's structure and per-case numbers.

    Attributes
    ----------
    kind, form : str
        The estimator.
    samples_per_period : int
        IMU samples per controller period (the estimator steps at each).
    imu_period_s : float
    state_size : int
        Length of the estimator's state (x̂ first).
    theta : numpy.ndarray
        The estimator's numbers for this case (gains, trims, covariances).
    sensors : Sensors
    quantum_rad : float
        One encoder count of the relative ball angle [rad].
    seed : int
        Seed of this run's sensor noise.
    state_names : tuple of str
        The model's state order.
    """

    kind: str
    form: str
    samples_per_period: int
    imu_period_s: float
    state_size: int
    theta: np.ndarray
    sensors: Sensors
    quantum_rad: float
    seed: int
    state_names: tuple[str, ...]

    @property
    def structure(self) -> tuple:
        """What fixes the compiled structure (hashable by value)."""
        return (self.kind, self.form, self.samples_per_period, self.imu_period_s, self.state_size,
                self.theta.size, self.sensors.imu.mount_height_m)

    def initial_state(self, x0: np.ndarray) -> np.ndarray:
        """The estimator's state at the start of a run from the true x0."""
        nx = x0.size
        if self.kind == "complementary":
            return np.concatenate([x0, [_relative_angle_value(x0, self.state_names)]])
        if self.form == "steady_state":
            return np.concatenate([x0, [0.0]])
        P0 = self.theta[-(nx + 1) ** 2:]  # the steady prior covariance
        return np.concatenate([x0, [0.0], P0])


def _relative_angle_value(x0: np.ndarray, names: tuple) -> float:
    if "theta" in names:
        return float(x0[names.index("theta")] - x0[names.index("psi")])
    return float(x0[names.index("phi")])


def sensing_plan(model: Model, sensing: Sensing, controller_dt_s: float, sim_dt_s: float) -> SensingPlan:
    """The plan of one case: checks the rates and designs the estimator at this model.

    Raises
    ------
    ValueError
        For a model without a sensor model, an IMU rate that is not a whole multiple of the
        controller's, an IMU period that is not a whole number of plant steps, or an
        estimator that cannot be designed (these become the case's error, not a crash).
    """
    sensors, config = sensing.sensors, sensing.estimator
    if config.kind == "none":
        raise ValueError("estimator.kind: none has no plan (the controller sees the true state)")
    measurement_function(model, sensors.imu)  # raises for a model without sensors
    ratio = sensors.imu.rate_hz * controller_dt_s
    k = round(ratio)
    if k < 1 or abs(k - ratio) > 1e-9 * max(1.0, ratio):
        raise ValueError(f"sensors.imu.rate_hz: {sensors.imu.rate_hz:g} Hz is not a whole multiple "
                         f"of the controller's {1 / controller_dt_s:g} Hz")
    h = sensors.imu.period_s
    steps = h / sim_dt_s
    if abs(round(steps) - steps) > 1e-9 * steps:
        raise ValueError(f"sensors.imu.rate_hz: its period {h:g} s is not a whole number of plant "
                         f"steps (sim.dt_s {sim_dt_s:g} s)")
    nx = model.nx
    q = encoder_quantum_rad(model, sensors.encoder)
    if config.kind == "complementary":
        theta = np.array([complementary_alpha(config.crossover_hz, h), h])
        size = nx + 1
    elif config.form == "steady_state":
        d = kalman_design(model, sensors, config)
        # One affine update per sample: z⁺ = (I − M C)(Φ z + Γ du) + M (y − y_trim − D du).
        I_MC = np.eye(nx + 1) - d.M @ d.C
        A_f, B_f = I_MC @ d.Phi, I_MC @ d.Gamma - d.M @ d.D
        theta = np.concatenate([m.ravel(order="F") for m in (A_f, B_f, d.M)]
                               + [d.x_trim, d.u_trim, d.y_trim])
        size = nx + 1
    else:
        d = kalman_design(model, sensors, config)
        QN, RN = d.QN, d.RN
        Qz = d.G @ QN @ d.G.T
        theta = np.concatenate([Qz.ravel(order="F"), np.diag(RN), d.P.ravel(order="F")])
        size = nx + 1 + (nx + 1) ** 2
    return SensingPlan(config.kind, config.form, k, h, size, theta, sensors, q, sensing.seed,
                       model.state_names)


def estimator_step(model: Model, plan: SensingPlan) -> ca.Function:
    """``(est, y, u, p, theta) -> est_next``: one estimator update on an IMU sample y
    (:data:`workbench.sim.sensors.MEASUREMENTS` order, encoder already quantized) with the
    known input u."""
    nx, nu = model.nx, model.nu
    names = model.state_names
    est = ca.SX.sym("est", plan.state_size)
    y = ca.SX.sym("y", 4)
    u = ca.SX.sym("u", nu)
    p = ca.SX.sym("p", len(model.p))
    theta = ca.SX.sym("theta", plan.theta.size)
    x_hat = est[:nx]
    if plan.kind == "complementary":
        alpha, h = theta[0], theta[1]
        psi_acc = ca.atan2(-y[1], y[2])
        psi = complementary_step(x_hat[names.index("psi")], y[0], psi_acc, alpha, h)
        relative, previous = y[3], est[nx]
        relative_rate = (relative - previous) / h
        new = [None] * nx
        new[names.index("psi")] = psi
        new[names.index("psi_dot")] = y[0]
        if "theta" in names:
            new[names.index("theta")] = relative + psi
            new[names.index("theta_dot")] = relative_rate + y[0]
        else:
            new[names.index("phi")] = relative
            new[names.index("phi_dot")] = relative_rate
        out = ca.vertcat(*new, relative)
    elif plan.form == "steady_state":
        nz, ny = nx + 1, 4
        mats, at_ = [], 0
        for rows, cols in ((nz, nz), (nz, nu), (nz, ny)):
            mats.append(ca.reshape(theta[at_:at_ + rows * cols], rows, cols))
            at_ += rows * cols
        A_f, B_f, M = mats
        x_trim = theta[at_:at_ + nx]
        u_trim = theta[at_ + nx:at_ + nx + nu]
        y_trim = theta[at_ + nx + nu:at_ + nx + nu + ny]
        z = ca.vertcat(x_hat - x_trim, est[nx])
        z_post = A_f @ z + B_f @ (u - u_trim) + M @ (y - y_trim)
        out = ca.vertcat(z_post[:nx] + x_trim, z_post[nx])
    else:
        nz = nx + 1
        Qz = ca.reshape(theta[:nz * nz], nz, nz)
        Rdiag = theta[nz * nz:nz * nz + 4]
        h = float(plan.imu_period_s)
        P = ca.reshape(est[nz:], nz, nz)
        xs = ca.SX.sym("xs", nx)
        x_next = rk4(lambda state, tau: model.f_smooth_p(state, u, p), xs, h)
        F_x = ca.substitute(ca.jacobian(x_next, xs), xs, x_hat)
        x_prior = ca.substitute(x_next, xs, x_hat)
        F = ca.diagcat(F_x, ca.SX.eye(1))
        P_prior = F @ P @ F.T + Qz
        meas = measurement_function(model, plan.sensors.imu)
        y_model = meas(xs, u, ca.SX.zeros(model.nw), p)
        H_x = ca.substitute(ca.jacobian(y_model, xs), xs, x_prior)
        H = ca.horzcat(H_x, ca.vertcat(1, 0, 0, 0))
        y_pred = ca.substitute(y_model, xs, x_prior) + ca.vertcat(est[nx], 0, 0, 0)
        S = H @ P_prior @ H.T + ca.diag(Rdiag)
        K = P_prior @ H.T @ ca.inv(S)
        z_post = ca.vertcat(x_prior, est[nx]) + K @ (y - y_pred)
        I_KH = ca.SX.eye(nz) - K @ H
        P_post = I_KH @ P_prior @ I_KH.T + K @ ca.diag(Rdiag) @ K.T
        out = ca.vertcat(z_post, ca.reshape(P_post, nz * nz, 1))
    return ca.Function("estimator_step", [est, y, u, p, theta], [out],
                       ["est", "y", "u", "p", "theta"], ["est_next"])


def quantize(value, quantum):
    """The nearest whole number of counts (CasADi or numpy)."""
    module = ca if isinstance(value, (ca.SX, ca.MX)) else np
    return quantum * module.floor(value / quantum + 0.5)
