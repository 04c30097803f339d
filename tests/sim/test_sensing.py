"""Sensors and estimators: the accelerometer against the mount point's own motion, the
Kalman gain against python-control, the complementary filter against its transfer function,
seeded noise, and the compiled and Python loops against each other."""

import math

import control as ct
import numpy as np
import pytest

from workbench.control.feedback import LqrController
from workbench.models import planar_model
from workbench.sim.closed_loop import SimOptions, simulate
from workbench.sim.estimators import (EstimatorConfig, Sensing, complementary_alpha,
                                      complementary_step, kalman_design)
from workbench.sim.metrics import sensing_metrics
from workbench.sim.scenarios import InitialTilt, VelocityPulse
from workbench.sim.sensors import Imu, Sensors, measurement_function, sensor_noise

PULSE = VelocityPulse(rate_rad_s=1.0, hold_s=1.5, start_s=0.5, after_s=1.5)


def test_the_accelerometer_reads_the_mount_points_acceleration_minus_gravity():
    # Independent of the sensor model's formula: the mount point's position along an
    # open-loop fall on a 5° slope, differentiated twice, minus gravity, in body axes.
    model = planar_model().with_values(slope=math.radians(5.0))
    imu = Imu(mount_height_m=0.7)
    measure = measurement_function(model, imu)
    Rs, g, gamma, h = 0.16, 9.81, math.radians(5.0), 0.7
    x0 = model.state(psi=0.1, theta_dot=0.5, psi_dot=-0.2)
    u = np.array([4.0])
    dt = 1e-4
    xs = [x0]
    for _ in range(4):
        k1 = np.array(model.f_p(xs[-1], u, model.p)).ravel()
        k2 = np.array(model.f_p(xs[-1] + dt / 2 * k1, u, model.p)).ravel()
        k3 = np.array(model.f_p(xs[-1] + dt / 2 * k2, u, model.p)).ravel()
        k4 = np.array(model.f_p(xs[-1] + dt * k3, u, model.p)).ravel()
        xs.append(xs[-1] + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))

    def point(x):
        theta, psi = x[0], x[1]
        return np.array([Rs * theta * math.cos(gamma) + h * math.sin(psi),
                         -Rs * theta * math.sin(gamma) + h * math.cos(psi)])

    accel = (point(xs[0]) - 2 * point(xs[1]) + point(xs[2])) / dt ** 2
    x1 = xs[1]
    specific = accel + np.array([0.0, g])
    psi = x1[1]
    body = np.array([specific @ [math.cos(psi), -math.sin(psi)],
                     specific @ [math.sin(psi), math.cos(psi)]])
    y = np.array(measure(x1, u, 0.0, model.p)).ravel()
    np.testing.assert_allclose(y[1:3], body, atol=2e-5)
    assert y[0] == pytest.approx(x1[3]) and y[3] == pytest.approx(x1[0] - x1[1])
    # At rest, tilted: the accelerometer reads gravity only, −g sin ψ and g cos ψ.
    flat = planar_model()
    y = np.array(measure(flat.state(psi=0.2), np.zeros(1), 0.0, flat.p)).ravel()
    assert y[1] != pytest.approx(-9.81 * math.sin(0.2))  # ... not with zero torque: it falls
    # (ψ̈ ≠ 0 the moment it is released); the static reading holds with the holding torque:
    trim = model.trim()
    y = np.array(measure(trim.x, trim.u, 0.0, model.p)).ravel()
    psi = trim.x[1]
    assert y[1] == pytest.approx(-9.81 * math.sin(psi), abs=1e-9)
    assert y[2] == pytest.approx(9.81 * math.cos(psi), abs=1e-9)


def test_the_steady_state_kalman_gain_is_python_controls_dlqe(planar):
    model, _ = planar
    sensors = Sensors(Imu(rate_hz=500.0, gyro_bias_walk=1e-4))
    design = kalman_design(model, sensors, EstimatorConfig(kind="kalman"))
    L, P, _ = ct.dlqe(design.Phi, design.G, design.C, design.QN, design.RN)
    np.testing.assert_allclose(design.predictor_gain, L, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(design.P, P, rtol=1e-9, atol=1e-15)
    # The filter is stable: the error dynamics (I − M C) Φ inside the unit circle.
    nz = design.Phi.shape[0]
    assert np.max(np.abs(np.linalg.eigvals((np.eye(nz) - design.M @ design.C) @ design.Phi))) < 1


@pytest.mark.parametrize("frequency_hz", [0.05, 0.5, 5.0, 50.0])
def test_the_complementary_filter_has_its_analytic_frequency_response(frequency_hz):
    # ψ̂_k = α (ψ̂_{k−1} + h ω_k) + (1 − α) a_k  ⇒  Ψ = [α h Ω + (1 − α) A] / (1 − α z⁻¹).
    h, fc = 1 / 500, 0.5
    alpha = complementary_alpha(fc, h)
    w = 2 * math.pi * frequency_hz
    n = int(40 / (frequency_hz * h)) + 20000
    k = np.arange(n)
    z = np.exp(1j * w * h)
    for source in ("accelerometer", "gyro"):
        drive = np.sin(w * h * k)
        gyro, acc = (drive, 0 * drive) if source == "gyro" else (0 * drive, drive)
        psi = np.zeros(n)
        for i in range(1, n):
            psi[i] = complementary_step(psi[i - 1], gyro[i], acc[i], alpha, h)
        numerator = alpha * h if source == "gyro" else 1 - alpha
        H = numerator / (1 - alpha / z)
        tail = slice(n // 2, n)
        basis = np.column_stack([np.sin(w * h * k[tail]), np.cos(w * h * k[tail])])
        a, b = np.linalg.lstsq(basis, psi[tail], rcond=None)[0]
        assert complex(a, b) * 1 == pytest.approx(complex(H.real, H.imag), rel=1e-6, abs=1e-9)


def test_the_noise_is_seeded_and_has_its_density(planar):
    sensors = Sensors(Imu(rate_hz=1000.0, gyro_noise_density=1e-3, gyro_bias_rad_s=0.02))
    n = 8_000
    a, b = (sensor_noise(sensors, n, 1) for _ in range(2))
    assert np.array_equal(a, b) and not np.array_equal(a[:50], sensor_noise(sensors, 50, 2))
    # Mean: the bias, within 4 standard errors; deviation: N √f_s within 4 standard errors of
    # a standard deviation (≈ σ/√(2n) each); no lag-1 correlation beyond 4/√n (white).
    sigma = 1e-3 * math.sqrt(1000.0)
    assert np.mean(a[:, 0]) == pytest.approx(0.02, abs=4 * sigma / math.sqrt(n))
    assert np.std(a[:, 0]) == pytest.approx(sigma, abs=4 * sigma / math.sqrt(2 * n))
    assert abs(np.corrcoef(a[1:, 0], a[:-1, 0])[0, 1]) < 4 / math.sqrt(n)


def test_the_generator_is_mrg32k3a_in_numpy_and_in_casadi_alike():
    # Reference: the Rosetta Code task "Pseudo-random numbers/Combined recursive generator
    # MRG32k3a" — seed 1234567 in both components' newest entry gives these integers
    # ((p1 − p2) mod m1 + 1).
    import casadi as ca

    from workbench.numerics.random import mrg32k3a_step

    m1 = 4294967087.0
    state = np.array([0.0, 0.0, 1234567.0, 0.0, 0.0, 1234567.0])
    got = []
    for _ in range(5):
        state, _ = mrg32k3a_step(state)
        got.append(int((state[2] - state[5]) % m1) + 1)
    assert got == [1459213977, 2827710106, 4245671317, 3877608661, 2595287583]
    sym = ca.SX.sym("s", 6)
    new, u = mrg32k3a_step(sym)
    step = ca.Function("step", [sym], [new, u])
    state_np = state_ca = np.array([12345.0] * 6)
    for _ in range(1000):
        state_np, u_np = mrg32k3a_step(state_np)
        out = step(state_ca)
        state_ca, u_ca = np.array(out[0]).ravel(), float(out[1])
        assert u_ca == u_np and 0 < u_np < 1
    assert np.array_equal(state_np, state_ca)


class _PythonLoop(LqrController):
    def compiled_law(self):
        return None


@pytest.mark.parametrize("form", ["steady_state", "extended"])
def test_compiled_and_python_loops_agree_through_a_kalman_filter(planar, form):
    model, design = planar
    sensing = Sensing(Sensors(Imu(rate_hz=500.0, gyro_bias_rad_s=0.01)),
                      EstimatorConfig(kind="kalman", form=form), seed=7)
    options = SimOptions(compile="none")
    fast = simulate(model, LqrController(model, design, 100.0), PULSE, options, sensing=sensing)
    slow = simulate(model, _PythonLoop(model, design, 100.0), PULSE, options, sensing=sensing)
    np.testing.assert_allclose(fast.x, slow.x, atol=1e-9)
    np.testing.assert_allclose(fast.x_estimate, slow.x_estimate, atol=1e-9)
    metrics = sensing_metrics(fast)
    assert not fast.fell and not metrics.estimator_diverged
    assert metrics.estimation_rms_pitch_deg < 0.5


def test_the_kalman_filter_beats_the_complementary_filter_while_the_robot_accelerates(planar):
    # The accelerometer's tilt is corrupted by the body's own acceleration (R_s θ̈ + h ψ̈): the
    # complementary filter trusts it, the Kalman filter models it through the torque.
    model, design = planar
    controller = LqrController(model, design, 100.0)
    errors = {}
    for kind in ("complementary", "kalman"):
        sensing = Sensing(Sensors(), EstimatorConfig(kind=kind, crossover_hz=0.2), seed=1)
        run = simulate(model, controller, PULSE, SimOptions(), sensing=sensing)
        errors[kind] = sensing_metrics(run).estimation_rms_pitch_deg
    assert errors["kalman"] < errors["complementary"] / 3


def test_the_complementary_filter_reads_a_still_tilt(planar):
    # With no motion but the recovery, and a quiet IMU, the filtered tilt follows the truth.
    model, design = planar
    sensing = Sensing(Sensors(Imu(gyro_noise_density=0.0, accel_noise_density=0.0)),
                      EstimatorConfig(kind="complementary", crossover_hz=0.1), seed=0)
    run = simulate(model, LqrController(model, design, 100.0), InitialTilt(pitch_deg=0.5),
                   SimOptions(), sensing=sensing)
    assert not run.fell and sensing_metrics(run).estimation_rms_pitch_deg < 0.5
    # ... and only the gyro's rate reaches the pitch-rate estimate: exactly the truth here.
    np.testing.assert_allclose(run.x_estimate[1:, 3], run.x[1:, 3], atol=1e-12)


def test_sensing_refuses_rates_it_cannot_run(planar):
    model, design = planar
    sensing = Sensing(Sensors(Imu(rate_hz=250.0)), EstimatorConfig(kind="kalman"))
    with pytest.raises(ValueError, match="sensors.imu.rate_hz.*whole multiple"):
        simulate(model, LqrController(model, design, 100.0), PULSE, sensing=sensing)
    with pytest.raises(ValueError, match="sensors.imu.rate_hz"):
        Imu(rate_hz=0.0)


def test_a_quiet_source_draws_nothing_and_leaves_only_its_bias():
    from workbench.sim.sensors import noise_sources
    quiet = Sensors(Imu(gyro_noise_density=0.0, accel_noise_density=0.0, gyro_bias_rad_s=0.01,
                        accel_bias_m_s2=-0.2))
    assert noise_sources(quiet) == (False, False, False, False)
    errors = sensor_noise(quiet, 20, 5)
    np.testing.assert_array_equal(errors, np.tile([0.01, -0.2, 0.0], (20, 1)))
    # A bias walk alone: the gyro error wanders from its constant, the white channels stay 0.
    walking = Sensors(Imu(gyro_noise_density=0.0, accel_noise_density=0.0, gyro_bias_walk=1e-3))
    assert noise_sources(walking) == (False, False, True, False)
    walk = sensor_noise(walking, 200, 5)
    assert np.all(walk[:, 1:] == 0) and np.std(np.diff(walk[:, 0])) > 0
    # Its steps have the density's standard deviation B √Δt (Δt = 1/500 s), within 4 s.e.
    step = 1e-3 * math.sqrt(1 / 500)
    assert np.std(np.diff(walk[:, 0])) == pytest.approx(step, rel=4 / math.sqrt(2 * 199))
