"""3-D sensors and estimators: the IMU against the body's own motion, the encoders against the
wheel rates they integrate, the Kalman gain against python-control, and the estimators in the
closed loop (compiled and Python alike)."""

import math

import control as ct
import numpy as np
import pytest

from workbench import spatial_model
from workbench.control.feedback import LqrController
from workbench.sim.closed_loop import SimOptions, simulate
from workbench.sim.estimators import EstimatorConfig, Sensing, kalman_design, sensing_plan
from workbench.sim.metrics import sensing_metrics
from workbench.sim.scenarios import InitialTilt, Push, VelocityPulse
from workbench.sim.sensors import (SPATIAL_SENSORS, Imu, Sensors, encoder_map,
                                   measurement_function, sensor_layout, sensor_noise)

PULSE = VelocityPulse(rate_rad_s=1.0, direction_deg=30, hold_s=1.0, after_s=1.0)
QUIET = Imu(gyro_noise_density=0.0, accel_noise_density=0.0)
# The CasADi virtual machine: these runs are short, and JIT-compiling the 3-D loop with an
# estimator costs more than running it.
VM = SimOptions(compile="none")


@pytest.fixture(scope="module")
def model(spatial):
    return spatial[0]


@pytest.fixture(scope="module")
def lqr(spatial):
    return LqrController(*spatial)


def _rotation(psi_x, psi_y, psi_z):
    cx, sx, cy, sy, cz, sz = (math.cos(psi_x), math.sin(psi_x), math.cos(psi_y), math.sin(psi_y),
                              math.cos(psi_z), math.sin(psi_z))
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _rk4(model, x, u, dt):
    def f(s):
        return np.array(model.f_p(s, u, model.p)).ravel()
    k1 = f(x)
    k2 = f(x + dt / 2 * k1)
    k3 = f(x + dt / 2 * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_the_imu_reads_the_body_rates_and_the_mount_points_specific_force():
    # Independent of the sensor model's formulas: the mount point's position and the body's
    # attitude along an open-loop motion on a 5° slope (tilted, yawing, rolling), differenced.
    gamma, Rs, g, h = math.radians(5.0), 0.16, 9.81, 0.6
    model = spatial_model().with_values(slope=gamma)
    measure = measurement_function(model, Imu(mount_height_m=h))
    x = np.array([0.1, -0.2, 0.05, 0.08, 0.3, 0.4, 0.7, -0.3, 0.2, 0.5])
    u = np.array([1.0, -2.0, 0.5])
    dt = 1e-4
    xs = [x]
    for _ in range(2):
        xs.append(_rk4(model, xs[-1], u, dt))
    e_down = np.array([math.cos(gamma), 0, -math.sin(gamma)])

    def point(s):
        ball = Rs * (s[1] * e_down - s[0] * np.array([0, 1, 0]))
        return ball + _rotation(*s[2:5]) @ np.array([0, 0, h])

    accel = (point(xs[0]) - 2 * point(xs[1]) + point(xs[2])) / dt ** 2
    R = _rotation(*xs[1][2:5])
    specific = R.T @ (accel + np.array([0, 0, g]))
    R_dot = (_rotation(*xs[2][2:5]) - _rotation(*xs[0][2:5])) / (2 * dt)
    skew = R.T @ R_dot  # [ω]× in body axes
    omega = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
    y = np.array(measure(xs[1], u, np.zeros(2), model.p)).ravel()
    assert y.size == SPATIAL_SENSORS.n_imu
    np.testing.assert_allclose(y[:3], omega, atol=1e-6)
    np.testing.assert_allclose(y[3:6], specific, atol=1e-4)
    # At rest in its trim on the slope, the accelerometer reads gravity alone, in body axes.
    trim = model.trim()
    y = np.array(measure(trim.x, trim.u, np.zeros(2), model.p)).ravel()
    np.testing.assert_allclose(y[:3], 0, atol=1e-12)
    np.testing.assert_allclose(y[3:], _rotation(*trim.x[2:5]).T @ [0, 0, g], atol=1e-9)


def test_the_encoder_map_is_the_wheel_rates_per_configuration_rate(model):
    # φ̇ = E(q) q̇ exactly (the wheel rates are linear in the rates), at a tilted, yawed state.
    x = np.array([0.1, -0.2, 0.05, 0.08, 0.3, 0.4, 0.7, -0.3, 0.2, 0.5])
    E = np.array(encoder_map(model)(x, model.p))
    rates = np.array(model.drive_rate_p(x, model.p)).ravel()
    np.testing.assert_allclose(E @ x[5:], rates, rtol=1e-12)
    assert sensor_layout(model) is SPATIAL_SENSORS


def test_the_3d_steady_state_kalman_gain_is_python_controls_dlqe(model):
    sensors = Sensors(Imu(rate_hz=500.0, gyro_bias_walk=1e-4))
    design = kalman_design(model, sensors, EstimatorConfig(kind="kalman"))
    assert design.Phi.shape == (13, 13) and design.C.shape == (9, 13)  # 3 gyro biases, 9 channels
    L, P, _ = ct.dlqe(design.Phi, design.G, design.C, design.QN, design.RN)
    np.testing.assert_allclose(design.predictor_gain, L, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(design.P, P, rtol=1e-9, atol=1e-15)
    nz = design.Phi.shape[0]
    assert np.max(np.abs(np.linalg.eigvals((np.eye(nz) - design.M @ design.C) @ design.Phi))) < 1


def test_the_3d_noise_has_every_axis_biased_and_independent():
    sensors = Sensors(Imu(rate_hz=1000.0, gyro_noise_density=1e-3, gyro_bias_rad_s=0.02,
                          accel_bias_m_s2=0.1))
    n = 6_000
    a = sensor_noise(sensors, n, 4, SPATIAL_SENSORS)
    assert a.shape == (n, 6)
    sigma = 1e-3 * math.sqrt(1000.0)
    np.testing.assert_allclose(a[:, :3].mean(axis=0), 0.02, atol=4 * sigma / math.sqrt(n))
    # Accelerometer: x and y (the tilt channels) carry the bias, z does not.
    accel_sigma = 3.9e-3 * math.sqrt(1000.0)
    np.testing.assert_allclose(a[:, 3:].mean(axis=0), [0.1, 0.1, 0.0],
                               atol=4 * accel_sigma / math.sqrt(n))
    assert abs(np.corrcoef(a[:, 0], a[:, 1])[0, 1]) < 4 / math.sqrt(n)


def test_a_quiet_kalman_filter_tracks_the_3d_robot_through_its_encoders(model, lqr):
    # No IMU noise and fine encoders: what is left is the encoders' first-order model at the
    # trim against the integrated wheel rates, and the filter's own transient. The ball's angles
    # are observable only through the encoders, so a wrong integration would show here.
    sensing = Sensing(Sensors(QUIET), EstimatorConfig(kind="kalman"), seed=0)
    run = simulate(model, lqr, PULSE, VM, sensing=sensing)
    assert not run.fell
    error = run.x_estimate - run.x
    names = run.state_names
    assert np.max(np.abs(error[:, [names.index("theta_x"), names.index("theta_y")]])) < 2e-3
    assert np.max(np.abs(error[:, [names.index("psi_x"), names.index("psi_y")]])) < 1e-3
    assert sensing_metrics(run).estimation_rms_pitch_deg < 0.05
    # The ball did move: 1 rad/s for a second at 30°.
    assert abs(run.state("theta_y")[-1]) > 0.5


@pytest.mark.parametrize("scenario", [InitialTilt(pitch_deg=0.5),
                                      Push(weight_fraction=0.02, direction_deg=110, duration_s=4)],
                         ids=["still_pitch", "roll_and_pitch_push"])
def test_the_3d_complementary_filter_reads_the_tilt_and_the_gyro_rates(model, lqr, scenario):
    sensing = Sensing(Sensors(QUIET), EstimatorConfig(kind="complementary", crossover_hz=0.1))
    run = simulate(model, lqr, scenario, VM, sensing=sensing)
    assert not run.fell and sensing_metrics(run).estimation_rms_pitch_deg < 0.2
    names = run.state_names
    # The push itself reaches the accelerometer (a third of the roll for a moment); a wrong sign
    # or axis would be off by the whole tilt or more.
    for name in ("psi_x", "psi_y"):
        i = names.index(name)
        assert np.max(np.abs(run.x_estimate[:, i] - run.x[:, i])) < 0.5 * np.max(np.abs(run.x[:, i])) + 1e-4
    # The Euler rates come from a noise-free gyro through the exact inverse map at the
    # estimated attitude: close to the truth (the attitude estimate is what differs).
    for name in ("psi_x_dot", "psi_y_dot", "psi_z_dot"):
        i = names.index(name)
        assert np.max(np.abs(run.x_estimate[1:, i] - run.x[1:, i])) < 1e-3


class _PythonLoop(LqrController):
    def compiled_law(self):
        return None


@pytest.mark.parametrize("kind,form", [("kalman", "steady_state"), ("kalman", "extended"),
                                       ("complementary", "steady_state")])
def test_compiled_and_python_3d_loops_agree_through_an_estimator(model, lqr, kind, form):
    sensing = Sensing(Sensors(Imu(rate_hz=500.0, gyro_bias_rad_s=0.01)),
                      EstimatorConfig(kind=kind, form=form), seed=7)
    design = lqr.design
    fast = simulate(model, LqrController(model, design), PULSE, VM, sensing=sensing)
    slow = simulate(model, _PythonLoop(model, design), PULSE, VM, sensing=sensing)
    np.testing.assert_allclose(fast.x, slow.x, atol=1e-9)
    np.testing.assert_allclose(fast.x_estimate, slow.x_estimate, atol=1e-9)
    assert not fast.fell and not sensing_metrics(fast).estimator_diverged


def test_the_3d_encoders_start_at_their_model(model):
    plan = sensing_plan(model, Sensing(Sensors(), EstimatorConfig(kind="kalman")), 0.01, 0.001)
    x0 = np.array([0.3, -0.1, 0.0, 0.0, 0.2, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(plan.encoder_start(x0), plan.encoder_model @ x0[:5])
    assert plan.encoder_model.shape == (3, 5)
