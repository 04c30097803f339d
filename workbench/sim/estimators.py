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
    encoder, its rate by differencing; θ = (θ − ψ) + ψ̂. 3-D: the same filter on roll and pitch
    (ψx_acc = atan2(f_y, f_z), ψy_acc = atan2(−f_x, √(f_y² + f_z²))), the Euler rates from the
    gyro through the exact inverse of their body-rate map at the estimated attitude, yaw by
    integrating its rate, and the ball's rates by least squares from the differenced encoders
    (φ̇ = E(q̂) q̇, three wheels for two ball rates) with its angles integrated: dead reckoning.
``kalman`` (``form: steady_state``)
    Linear Kalman filter on the model linearized at its static trim and discretized (ZOH) at
    the IMU period, with each gyro axis's bias as an extra random-walk state; process noise is a torque
    disturbance of standard deviation ``torque_noise_Nm`` per sample on the input (and the
    gyro's bias walk), measurement noise the sensors' white noise and the encoder's
    quantization q²/12. The gain is the steady-state one (discrete Riccati equation; predictor
    gain Φ M equals python-control's ``dlqe``).
``kalman`` (``form: extended``)
    The same noise model on the nonlinear model: RK4 prediction over the IMU period with its
    exact Jacobian, the nonlinear accelerometer model and its Jacobian, Joseph-form update.

In 3-D both Kalman filters model the encoders by their first-order relation at the trim,
φ = E q (:func:`workbench.sim.sensors.encoder_map`; the wheel angles are not a function of the
state, and the relation is exact to first order about a standstill and along straight
upright rolling), and the loop starts the simulated encoders at E q0 so that the two agree at
the start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np
from scipy.linalg import solve_discrete_are

from workbench.models.base import Model
from workbench.models.spatial import body_kinematics
from workbench.numerics.hold import hold_integrals
from workbench.numerics.memo import Memo
from workbench.numerics.rk4 import rk4_sensitivity
from workbench.numerics.trims import static_trim
from workbench.params import PositiveFloat, check_bounds
from workbench.sim.sensors import (PLANAR_SENSORS, SensorLayout, Sensors, encoder_map,
                                   encoder_quantum_rad, measurement_jacobians, noise_sources,
                                   sensor_layout)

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


def _noise_covariances(model: Model, sensors: Sensors, config: EstimatorConfig,
                       layout: SensorLayout):
    imu = sensors.imu
    q = encoder_quantum_rad(model, sensors.encoder)
    ng, na, ne = len(layout.gyro), len(layout.accel), len(layout.encoders)
    # A floor keeps the bias states' Riccati equation well posed when no walk is specified.
    walk = max(imu.gyro_bias_walk, 1e-7) ** 2 * imu.period_s
    QN = np.diag([config.torque_noise_Nm ** 2] * model.nu + [walk] * ng)
    # A noiseless IMU is floored at 1e-6 rad/s and m/s² per sample (a thousand times below a
    # good MEMS part's): with 1e-9, the measurement covariance spanned 1e-18 to the encoders'
    # 1e-7, and whether the Riccati solver found the stabilizing solution depended on the CPU.
    RN = np.diag([max(imu.gyro_sigma, 1e-6) ** 2] * ng + [max(imu.accel_sigma, 1e-6) ** 2] * na
                 + [q ** 2 / 12] * ne)
    return QN, RN


def kalman_design(model: Model, sensors: Sensors, config: EstimatorConfig) -> KalmanDesign:
    """The steady-state Kalman filter of ``model`` (at its static trim) with these sensors.

    Raises
    ------
    ValueError
        Without a sensor model or a trim, or when the Riccati equation has no stabilizing
        solution.
    """
    layout = sensor_layout(model)
    trim = static_trim(model)
    if not trim.success:
        raise ValueError(f"estimator: no trim to linearize at: {trim.message}")
    h = sensors.imu.period_s
    nx, nu, ng = model.nx, model.nu, len(layout.gyro)
    A, B = model.linearize(trim.x, trim.u)
    Phi_x, Gamma_x = hold_integrals(A, B, h)
    jac = measurement_jacobians(model, sensors.imu)
    Cx, D, y_trim = (np.array(v) for v in jac(trim.x, trim.u, model.p))
    nz = nx + ng
    Phi = np.eye(nz)
    Phi[:nx, :nx] = Phi_x
    Gamma = np.vstack([Gamma_x, np.zeros((ng, nu))])
    G = np.zeros((nz, nu + ng))
    G[:nx, :nu] = Gamma_x
    G[nx:, nu:] = np.eye(ng)
    C = np.hstack([Cx, np.zeros((Cx.shape[0], ng))])
    C[:ng, nx:] = np.eye(ng)  # each gyro axis reads its bias
    QN, RN = _noise_covariances(model, sensors, config, layout)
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
        One encoder count of the measured angle [rad].
    seed : int
        Seed of this run's sensor noise.
    state_names : tuple of str
        The model's state order.
    layout : SensorLayout
        The model's sensor channels.
    noise_sources : tuple of bool
        Which random sources are drawn (:func:`workbench.sim.sensors.noise_sources`).
    encoder_model : numpy.ndarray or None
        E at the trim (integrated encoders only): the simulated encoders start at E q0.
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
    layout: SensorLayout = PLANAR_SENSORS
    noise_sources: tuple[bool, bool, bool, bool] = (True, True, True, True)
    encoder_model: np.ndarray | None = None

    @property
    def structure(self) -> tuple:
        """What fixes the compiled structure (hashable by value)."""
        return (self.kind, self.form, self.samples_per_period, self.imu_period_s, self.state_size,
                self.theta.size, self.sensors.imu.mount_height_m, self.layout.names,
                self.noise_sources)

    def encoder_start(self, x0: np.ndarray) -> np.ndarray:
        """The encoders' reading at the start of a run from the true x0 [rad] (E q0 for integrated
        encoders, none otherwise)."""
        if self.encoder_model is None:
            return np.zeros(0)
        return self.encoder_model @ np.asarray(x0, float)[:self.encoder_model.shape[1]]

    def initial_state(self, x0: np.ndarray) -> np.ndarray:
        """The estimator's state at the start of a run from the true x0."""
        nx, ng = x0.size, len(self.layout.gyro)
        if self.kind == "complementary":
            previous = (self.encoder_start(x0) if self.layout.integrated_encoders
                        else [_relative_angle_value(x0, self.state_names)])
            return np.concatenate([x0, previous])
        if self.form == "steady_state":
            return np.concatenate([x0, np.zeros(ng)])
        nz = nx + ng
        P0 = self.theta[nz * nz + len(self.layout.names):][:nz * nz]  # the steady prior covariance
        return np.concatenate([x0, np.zeros(ng), P0])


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
    layout = sensor_layout(model)  # raises for a model without sensors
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
    nx, ng, ne = model.nx, len(layout.gyro), len(layout.encoders)
    q = encoder_quantum_rad(model, sensors.encoder)
    encoder_model = None
    if layout.integrated_encoders:
        trim = static_trim(model)
        if not trim.success:
            raise ValueError(f"sensors: no trim for the encoders' model: {trim.message}")
        encoder_model = np.array(encoder_map(model)(trim.x, model.p))
    if config.kind == "complementary":
        theta = np.array([complementary_alpha(config.crossover_hz, h), h])
        size = nx + (ne if layout.integrated_encoders else 1)
    elif config.form == "steady_state":
        d = kalman_design(model, sensors, config)
        # One affine update per sample: z⁺ = (I − M C)(Φ z + Γ du) + M (y − y_trim − D du).
        I_MC = np.eye(nx + ng) - d.M @ d.C
        A_f, B_f = I_MC @ d.Phi, I_MC @ d.Gamma - d.M @ d.D
        theta = np.concatenate([m.ravel(order="F") for m in (A_f, B_f, d.M)]
                               + [d.x_trim, d.u_trim, d.y_trim])
        size = nx + ng
    else:
        d = kalman_design(model, sensors, config)
        QN, RN = d.QN, d.RN
        Qz = d.G @ QN @ d.G.T
        parts = [Qz.ravel(order="F"), np.diag(RN), d.P.ravel(order="F")]
        if encoder_model is not None:
            parts.append(encoder_model.ravel(order="F"))
        theta = np.concatenate(parts)
        size = nx + ng + (nx + ng) ** 2
    return SensingPlan(config.kind, config.form, k, h, size, theta, sensors, q, sensing.seed,
                       model.state_names, layout, noise_sources(sensors), encoder_model)


def _euler_rates(model: Model, x_hat, omega, p):
    """Z-Y-X Euler angle rates from body rates ω at the attitude of x̂ (exact inverse)."""
    nq = model.nx // 2
    q, qd = ca.SX.sym("q", nq), ca.SX.sym("qd", nq)
    named = dict(zip(model.param_names, ca.vertsplit(p)))
    _, _, _, body = body_kinematics(q, qd, named["ball_radius"], named["slope"])
    euler = [model.state_names.index(n) for n in ("psi_x", "psi_y", "psi_z")]
    W = ca.substitute(ca.jacobian(body, qd)[:, euler], q, x_hat[:nq])
    return ca.solve(W, omega)


def _spatial_complementary(model: Model, est, y, p, theta):
    """The 3-D complementary filter and dead reckoning (see the module docstring)."""
    nx, nq = model.nx, model.nx // 2
    names = model.state_names
    x_hat = est[:nx]
    alpha, h = theta[0], theta[1]
    gyro, force, angles = y[0:3], y[3:6], y[6:9]
    previous = est[nx:nx + 3]
    tilt_acc = {"psi_x": ca.atan2(force[1], force[2]),
                "psi_y": ca.atan2(-force[0], ca.sqrt(force[1] ** 2 + force[2] ** 2))}
    euler_rate = _euler_rates(model, x_hat, gyro, p)
    new = [None] * nx
    for i, name in enumerate(("psi_x", "psi_y", "psi_z")):
        angle, rate = names.index(name), names.index(f"{name}_dot")
        new[rate] = euler_rate[i]
        if name in tilt_acc:
            new[angle] = complementary_step(x_hat[angle], euler_rate[i], tilt_acc[name], alpha, h)
        else:  # yaw: no absolute reference, the integrated rate
            new[angle] = x_hat[angle] + h * euler_rate[i]
    E = encoder_map(model)(x_hat, p)
    ball = [names.index("theta_x"), names.index("theta_y")]
    euler = [names.index(n) for n in ("psi_x", "psi_y", "psi_z")]
    E_ball, E_euler = E[:, ball], E[:, euler]
    rhs = (angles - previous) / h - E_euler @ euler_rate
    ball_rate = ca.solve(E_ball.T @ E_ball, E_ball.T @ rhs)  # least squares, three wheels
    for i, index in enumerate(ball):
        new[nq + index] = ball_rate[i]
        new[index] = x_hat[index] + h * ball_rate[i]
    return ca.vertcat(*new, angles)


def _prediction(model: Model) -> ca.Function:
    """``(x, u, p, h) -> (x_next, F)``: one RK4 step of the smooth model and its exact Jacobian
    (chain rule through the stages, one compiled continuous Jacobian called four times)."""
    def build():
        xs, us = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu)
        ps = ca.SX.sym("p", len(model.p))
        fs = model.f_smooth_p(xs, us, ps)
        jac = ca.Function("ode_jac", [xs, us, ps], [fs, ca.jacobian(fs, xs), ca.jacobian(fs, us)])
        x, u = ca.MX.sym("x", model.nx), ca.MX.sym("u", model.nu)
        p, h = ca.MX.sym("p", len(model.p)), ca.MX.sym("h")
        x_next, F, _ = rk4_sensitivity(lambda state, tau: jac(state, u, p), x, h)
        return ca.Function("prediction", [x, u, p, h], [x_next, F], ["x", "u", "p", "h"],
                           ["x_next", "F"])

    return _PREDICTIONS.get("prediction", build, anchors=(model.f_smooth_p,))


_PREDICTIONS = Memo("estimator predictions")


def _kalman_update(nz: int, ny: int, ng: int) -> ca.Function:
    """``(z_prior, P, F, Qz, H, y, y_model, R_diag) -> (z_post, P_post)``: the covariance
    prediction and the Joseph-form measurement update (small dense matrices, SX)."""
    z_prior, y, y_model = ca.SX.sym("z", nz), ca.SX.sym("y", ny), ca.SX.sym("y_model", ny)
    P, F, Qz = ca.SX.sym("P", nz, nz), ca.SX.sym("F", nz, nz), ca.SX.sym("Qz", nz, nz)
    H, Rdiag = ca.SX.sym("H", ny, nz), ca.SX.sym("R", ny)
    P_prior = F @ P @ F.T + Qz
    S = H @ P_prior @ H.T + ca.diag(Rdiag)
    K = ca.solve(S, H @ P_prior).T  # P⁻ Hᵀ S⁻¹, S and P⁻ symmetric
    z_post = z_prior + K @ (y - y_model)
    I_KH = ca.SX.eye(nz) - K @ H
    P_post = I_KH @ P_prior @ I_KH.T + K @ ca.diag(Rdiag) @ K.T
    return ca.Function("kalman_update", [z_prior, P, F, Qz, H, y, y_model, Rdiag],
                       [z_post, P_post])


def _extended_kalman(model: Model, plan: SensingPlan) -> ca.Function:
    """The extended Kalman filter's step (see the module docstring) as one MX graph over the
    compiled prediction, measurement Jacobians and update."""
    nx, nu, nq = model.nx, model.nu, model.nx // 2
    layout = plan.layout
    ny, ng, ne = len(layout.names), len(layout.gyro), len(layout.encoders)
    nz = nx + ng
    est = ca.MX.sym("est", plan.state_size)
    y = ca.MX.sym("y", ny)
    u = ca.MX.sym("u", nu)
    p = ca.MX.sym("p", len(model.p))
    theta = ca.MX.sym("theta", plan.theta.size)
    Qz = ca.reshape(theta[:nz * nz], nz, nz)
    Rdiag = theta[nz * nz:nz * nz + ny]
    x_prior, F_x = _prediction(model)(est[:nx], u, p, float(plan.imu_period_s))
    C, _, y_state = measurement_jacobians(model, plan.sensors.imu)(x_prior, u, p)
    rows = layout.n_imu + (0 if layout.integrated_encoders else ne)  # the state functions
    H_x, y_model = C[:rows, :], y_state[:rows]
    if layout.integrated_encoders:
        start = nz * nz + ny + nz * nz
        E = ca.reshape(theta[start:start + ne * nq], ne, nq)  # the first-order model at the trim
        H_x = ca.vertcat(H_x, ca.horzcat(E, ca.MX(ne, nx - nq)))
        y_model = ca.vertcat(y_model, E @ x_prior[:nq])
    bias = est[nx:nz]
    H = ca.horzcat(H_x, ca.vertcat(ca.MX.eye(ng), ca.MX(ny - ng, ng)))  # gyros read biases
    y_model = y_model + ca.vertcat(bias, ca.MX(ny - ng, 1))
    F = ca.diagcat(F_x, ca.MX.eye(ng))
    z_post, P_post = _kalman_update(nz, ny, ng)(ca.vertcat(x_prior, bias),
                                                ca.reshape(est[nz:], nz, nz), F, Qz, H, y,
                                                y_model, Rdiag)
    return ca.Function("estimator_step", [est, y, u, p, theta],
                       [ca.vertcat(z_post, ca.reshape(P_post, nz * nz, 1))],
                       ["est", "y", "u", "p", "theta"], ["est_next"])


def estimator_step(model: Model, plan: SensingPlan) -> ca.Function:
    """``(est, y, u, p, theta) -> est_next``: one estimator update on an IMU sample y
    (:func:`workbench.sim.sensors.sensor_layout` order, encoders already quantized) with the
    known input u."""
    nx, nu = model.nx, model.nu
    layout = plan.layout
    ny, ng = len(layout.names), len(layout.gyro)
    names = model.state_names
    est = ca.SX.sym("est", plan.state_size)
    y = ca.SX.sym("y", ny)
    u = ca.SX.sym("u", nu)
    p = ca.SX.sym("p", len(model.p))
    theta = ca.SX.sym("theta", plan.theta.size)
    x_hat = est[:nx]
    if plan.kind == "complementary" and layout.integrated_encoders:
        out = _spatial_complementary(model, est, y, p, theta)
    elif plan.kind == "complementary":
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
        nz = nx + ng
        mats, at_ = [], 0
        for rows, cols in ((nz, nz), (nz, nu), (nz, ny)):
            mats.append(ca.reshape(theta[at_:at_ + rows * cols], rows, cols))
            at_ += rows * cols
        A_f, B_f, M = mats
        x_trim = theta[at_:at_ + nx]
        u_trim = theta[at_ + nx:at_ + nx + nu]
        y_trim = theta[at_ + nx + nu:at_ + nx + nu + ny]
        z = ca.vertcat(x_hat - x_trim, est[nx:nz])
        z_post = A_f @ z + B_f @ (u - u_trim) + M @ (y - y_trim)
        out = ca.vertcat(z_post[:nx] + x_trim, z_post[nx:])
    else:
        return _extended_kalman(model, plan)
    return ca.Function("estimator_step", [est, y, u, p, theta], [out],
                       ["est", "y", "u", "p", "theta"], ["est_next"])


def quantize(value, quantum):
    """The nearest whole number of counts (CasADi or numpy)."""
    module = ca if isinstance(value, (ca.SX, ca.MX)) else np
    return quantum * module.floor(value / quantum + 0.5)
