"""The motor drive in the loop: envelope, current loop, energy, reflected inertia — each against
its formula, and the compiled and Python loops against each other."""

import math

import numpy as np
import pytest

from workbench.control.feedback import LqrController
from workbench.models import spatial_model
from workbench.params import Drive, Motor
from workbench.sim.closed_loop import SimOptions, simulate
from workbench.sim.drive import (DriveKind, current_update, drive_vector, input_torque_bounds,
                                 plant_period, with_motor)
from workbench.sim.metrics import drive_metrics
from workbench.sim.scenarios import InitialTilt, VelocityPulse
from workbench.sim.timing import LoopTiming

# A 24 V motor with a 15:1 gear (numbers of a typical 200 W brushed DC motor class).
MOTOR = dict(torque_constant_Nm_A=0.1, resistance_ohm=0.3, current_limit_A=30.0,
             supply_voltage_V=24.0, gear_ratio=15.0, gear_efficiency=0.9)


def test_stall_torque_and_no_load_speed_at_the_output_follow_their_formulas():
    m = Motor(**{**MOTOR, "current_limit_A": 1e6})
    n, eta, k_t, V, R = 15.0, 0.9, 0.1, 24.0, 0.3
    assert m.stall_torque_Nm == pytest.approx(n * eta * k_t * V / R, rel=1e-12)
    assert m.no_load_speed_rad_s == pytest.approx(V / (k_t * n), rel=1e-12)
    lo, hi = m.wheel_torque_bounds(0.0)
    assert hi == pytest.approx(n * eta * k_t * V / R) and lo == pytest.approx(-hi)
    # At no-load speed the supply cannot push any more torque forward.
    _, hi = m.wheel_torque_bounds(m.no_load_speed_rad_s)
    assert abs(hi) < 1e-9
    # In between: τ ≤ n η k_t (V − k_t n ω)/R.
    omega = 0.4 * m.no_load_speed_rad_s
    _, hi = m.wheel_torque_bounds(omega)
    assert hi == pytest.approx(n * eta * k_t * (V - k_t * n * omega) / R, rel=1e-12)


def test_the_current_limit_caps_the_torque_until_back_emf_takes_over():
    m = Motor(**MOTOR)
    assert m.wheel_torque_bounds(0.0) == pytest.approx((-15 * 0.9 * 0.1 * 30, 15 * 0.9 * 0.1 * 30))
    # The corner speed where (V − k_t n ω)/R = i_max.
    corner = (24.0 - 0.3 * 30.0) / (0.1 * 15.0)
    for omega in (0.5 * corner, 0.99 * corner):
        assert m.wheel_torque_bounds(omega)[1] == pytest.approx(15 * 0.9 * 0.1 * 30)
    assert m.wheel_torque_bounds(1.2 * corner)[1] < 15 * 0.9 * 0.1 * 30 - 1e-6
    omegas = np.linspace(-20, 20, 41)
    lo, hi = m.wheel_torque_bounds(omegas)
    assert np.all(lo <= hi + 1e-12)


@pytest.mark.parametrize("field,value", [("resistance_ohm", -0.5), ("gear_ratio", 0.0),
                                         ("gear_efficiency", 1.5), ("inductance_H", -1e-3)])
def test_bad_motor_numbers_are_refused_naming_the_field(field, value):
    with pytest.raises(ValueError, match=f"drive.{field}"):
        Motor(**{**MOTOR, field: value})


def _step_response(values, h, steps, i_cmd, speed=0.0):
    i, out = 0.0, []
    for _ in range(steps):
        i, _, _, _ = current_update(values, i, i_cmd, speed, h, module=np)
        out.append(float(i))
    return np.array(out)


def test_the_electrical_step_response_has_the_time_constant_L_over_R():
    # Blocked rotor, a current command far above V/R: the current loop asks for more than the
    # supply can give, so the drive sits at full voltage and i(t) = V/R (1 − e^{−tR/L}).
    L, R, V = 2e-3, 0.5, 24.0
    m = Motor(**{**MOTOR, "resistance_ohm": R, "inductance_H": L, "current_limit_A": 1e4,
                 "current_loop_bandwidth_Hz": 1e5})
    h = 1e-6
    i = _step_response(m.vector(), h, 20000, 1e4)
    t = h * np.arange(1, i.size + 1)
    reached = t[np.argmax(i >= (1 - math.exp(-1)) * V / R)]
    assert reached == pytest.approx(m.electrical_time_constant_s, abs=2 * h)
    assert L / R == pytest.approx(m.electrical_time_constant_s)
    np.testing.assert_allclose(i, V / R * (1 - np.exp(-t * R / L)), rtol=1e-9, atol=1e-9)


def test_inside_the_voltage_bound_the_current_loop_is_a_first_order_lag_of_its_bandwidth():
    m = Motor(**{**MOTOR, "inductance_H": 3e-4, "current_loop_bandwidth_Hz": 200.0})
    h = 1e-4
    i = _step_response(m.vector(), h, 100, 5.0)
    t = h * np.arange(1, 101)
    np.testing.assert_allclose(i, 5.0 * (1 - np.exp(-2 * math.pi * 200.0 * t)), atol=1e-12)
    # ... and it never passes the current limit, even when the voltage would allow more.
    assert np.max(_step_response(m.vector(), h, 500, 1e3)) <= 30.0 + 1e-9


def test_the_plant_applies_the_envelope_at_the_motor_speed(planar):
    model, _ = planar
    driven = with_motor(model, Motor(**MOTOR))
    kind = DriveKind(motor=True, inductive=False)
    period = plant_period(driven, 1, 1e-6, 0.0, kind)
    x = driven.state(theta_dot=5.0, psi_dot=1.0)  # the drive turns at θ̇ − ψ̇ = 4 rad/s
    lo, hi = input_torque_bounds(driven, x)
    for command, expected in ((1e4, hi), (-1e4, lo), (0.3 * hi, 0.3 * hi)):
        _, _, u, _ = period(x, np.zeros(0), command, command, 0.0, driven.p,
                            drive_vector(driven.drive))
        assert float(u) == pytest.approx(float(expected[0]), rel=1e-9)
    # The bounds are the motor's wheel bounds mapped through the input gearing c = −R_s/r_w.
    c = driven.input_gearing()[0]
    wheel = Motor(**MOTOR).wheel_torque_bounds(c * 4.0)
    assert wheel[0] < wheel[1]  # inside the envelope, not beyond no-load speed
    assert sorted([c * wheel[0], c * wheel[1]]) == pytest.approx([lo[0], hi[0]])


def test_the_supply_energy_of_a_stalled_step_is_the_copper_loss(planar):
    model, _ = planar
    driven = with_motor(model, Motor(**MOTOR))
    period = plant_period(driven, 1, 1e-3, 0.0, DriveKind(True, False))
    u = 20.0
    _, _, _, log = period(driven.trim().x, np.zeros(0), u, u, 0.0, driven.p,
                          drive_vector(driven.drive))
    log = np.array(log).ravel()
    current = u / (driven.input_gearing()[0] * Motor(**MOTOR).torque_per_amp_Nm_A)
    assert log[0] == pytest.approx(abs(current), rel=1e-12)
    assert log[3] == pytest.approx(0.3 * current ** 2 * 1e-3, rel=1e-12)


def test_the_rotor_inertia_reaches_the_model_through_the_gear_squared(planar):
    model, _ = planar
    rotor = Motor(**{**MOTOR, "rotor_inertia_kgm2": 2e-5})
    driven = with_motor(model, rotor)
    assert driven.params.wheel_inertia == pytest.approx(15.0 ** 2 * 2e-5)
    assert driven.drive.torque_limit_Nm == pytest.approx(
        abs(driven.input_gearing()[0]) * rotor.peak_torque_Nm)
    with pytest.raises(ValueError, match="already has a motor"):
        with_motor(driven, rotor)


class _PythonLoop(LqrController):
    """The same LQR, but run through the Python loop (the path the MPC takes)."""

    def compiled_law(self):
        return None


@pytest.mark.parametrize("inductance", [0.0, 3e-4])
def test_compiled_and_python_loops_agree_with_a_motor_and_a_delay(planar, inductance):
    model, design = planar
    driven = with_motor(model, Motor(**{**MOTOR, "inductance_H": inductance,
                                        "current_limit_A": 12.0}))
    timing = LoopTiming(computation_delay_s=0.0035, transport_delay_s=0.01)
    scenario = VelocityPulse(hold_s=1.0, start_s=0.5, after_s=1.5)
    options = SimOptions(compile="none")
    fast = simulate(driven, LqrController(driven, design, 100.0), scenario, options, timing)
    slow = simulate(driven, _PythonLoop(driven, design, 100.0), scenario, options, timing)
    np.testing.assert_allclose(fast.x, slow.x, atol=1e-9)
    np.testing.assert_allclose(fast.u, slow.u, atol=1e-9)
    a, b = drive_metrics(fast), drive_metrics(slow)
    assert a.peak_motor_current_A == pytest.approx(b.peak_motor_current_A, abs=1e-9)
    assert a.supply_energy_J == pytest.approx(b.supply_energy_J, rel=1e-9)
    # The 12 A limit binds on this pulse: the current never passes it.
    assert a.peak_motor_current_A <= 12.0 + 1e-9
    assert a.peak_motor_current_A == pytest.approx(12.0, rel=1e-6)


def test_the_applied_torque_stays_in_the_envelope_and_energy_covers_the_work(planar):
    model, design = planar
    driven = with_motor(model, Motor(**{**MOTOR, "supply_voltage_V": 12.0}))
    traj = simulate(driven, LqrController(driven, design, 100.0), InitialTilt(pitch_deg=8.0),
                    SimOptions(compile="none"))
    metrics = drive_metrics(traj)
    assert metrics.voltage_limited_fraction > 0  # 12 V is too little for this recovery
    lo = np.array([input_torque_bounds(driven, x)[0][0] for x in traj.x[:-1]])
    hi = np.array([input_torque_bounds(driven, x)[1][0] for x in traj.x[:-1]])
    # u is a period's mean over plant steps whose speeds move a little: a small slack.
    slack = 0.05 * driven.drive.torque_limit_Nm
    assert np.all(traj.u[:, 0] <= hi + slack) and np.all(traj.u[:, 0] >= lo - slack)
    work = np.sum(np.maximum(0, traj.u[:, 0] * 0.5 * (traj.drive_rate[1:, 0] + traj.drive_rate[:-1, 0]))) \
        * traj.dt_control_s
    # Drawn energy = mechanical work + copper loss (+ what the gear loses): at least the work.
    assert metrics.supply_energy_J > 0.9 * work


def test_a_fast_current_loop_converges_to_the_drive_without_inductance(planar):
    # The loop's lag (1/ω_c) shifts each command's torque by about Δu/(ω_c Δt) in the step it
    # changes: the difference to the instant current falls like 1/bandwidth.
    model, design = planar
    scenario = VelocityPulse(hold_s=1.0, start_s=0.5, after_s=1.5)

    def run(inductance, bandwidth):
        driven = with_motor(model, Motor(**{**MOTOR, "inductance_H": inductance,
                                            "current_loop_bandwidth_Hz": bandwidth}))
        return simulate(driven, LqrController(driven, design, 100.0), scenario,
                        SimOptions(compile="none")).x

    instant = run(0.0, 1000.0)
    slow, fast = (np.max(np.abs(run(1e-6, bw) - instant)) for bw in (5e3, 5e4))
    assert fast < slow / 5 and fast < 1e-2


def test_three_drives_on_the_3d_model():
    model = spatial_model()
    driven = with_motor(model, Motor(**MOTOR))
    assert driven.drive.torque_limit_Nm == pytest.approx(Motor(**MOTOR).peak_torque_Nm)
    x = driven.state(psi_x_dot=0.0)
    lo, hi = input_torque_bounds(driven, x)
    assert lo.shape == (3,) and np.allclose(hi, Motor(**MOTOR).peak_torque_Nm)


def test_without_a_motor_or_delay_the_loop_is_the_ideal_one(planar):
    model, design = planar
    controller = LqrController(model, design, 100.0)
    ideal = simulate(model, controller, VelocityPulse(hold_s=1.0, start_s=0.5, after_s=1.5), SimOptions(compile="none"))
    zero = simulate(model, controller, VelocityPulse(hold_s=1.0, start_s=0.5, after_s=1.5), SimOptions(compile="none"), LoopTiming())
    assert ideal.drive_log is None and np.array_equal(ideal.x, zero.x)
    flat = model.with_values(drive=Drive(30.0))
    assert np.array_equal(simulate(flat, controller, VelocityPulse(hold_s=1.0, start_s=0.5, after_s=1.5),
                                   SimOptions(compile="none")).u, ideal.u)
