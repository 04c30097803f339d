"""Closed-loop simulation: compiled = Python loop, scenarios end to end, failures as data."""

import math

import numpy as np
import pytest

from tests.problems import ZeroTorque, lqr_controller
from workbench import BallbotParams, planar_model
from workbench.sim.protocol import Controller, StepInfo
from workbench.sim.closed_loop import SimOptions, simulate, simulate_batch
from workbench.sim.metrics import metrics
from workbench.sim.scenarios import (
    InitialTilt,
    Push,
    StartOnSlope,
    Trapezoid,
    VelocityPulse,
    scenario_from_dict,
)


class PythonOnly(Controller):
    """Wraps a controller hiding its compiled law, to force the Python loop."""

    def __init__(self, inner):
        self.inner = inner
        self.dt_s = inner.dt_s
        self.trim = inner.trim

    def reset(self, x0):
        self.inner.reset(x0)

    def step(self, t, x, ref):
        return self.inner.step(t, x, ref)


@pytest.fixture(scope="module")
def model():
    return planar_model()


@pytest.fixture(scope="module")
def controller(model):
    return lqr_controller(model)


@pytest.mark.parametrize("compile_mode", ["jit", "none"])
def test_compiled_loop_equals_python_loop(model, controller, compile_mode):
    scenario = VelocityPulse(rate_rad_s=3.0)
    compiled = simulate(model, controller, scenario, SimOptions(compile=compile_mode))
    python = simulate(model, PythonOnly(controller), scenario)
    assert not compiled.step_info and len(python.step_info) == python.u.shape[0]
    np.testing.assert_allclose(compiled.x, python.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(compiled.u_cmd, python.u_cmd, rtol=1e-12, atol=1e-12)


def test_batch_equals_individual_runs(model):
    controllers = [lqr_controller(model, pitch_deg=p) for p in (10.0, 30.0, 60.0)]
    scenario = VelocityPulse(rate_rad_s=1.0)
    batch = simulate_batch(model, controllers, scenario)
    for c, b in zip(controllers, batch):
        single = simulate(model, c, scenario)
        np.testing.assert_array_equal(single.x, b.x)
    assert not np.allclose(batch[0].x, batch[2].x)  # different designs really differ


def test_batch_with_model_variants(model):
    heavy = model.with_values(BallbotParams(body_mass=80))
    c = lqr_controller(model)
    runs = simulate_batch([model, heavy], [c, c], Push())
    np.testing.assert_array_equal(runs[0].x, simulate(model, c, Push()).x)
    np.testing.assert_array_equal(runs[1].x, simulate(heavy, c, Push()).x)
    # The default push is 5 % of each variant's own payload weight.
    assert runs[1].push.max() == pytest.approx(0.05 * 80 * 9.81)
    with pytest.raises(ValueError, match="one compiled structure"):
        simulate_batch([model, planar_model()], [c, c], Push())


def test_initial_tilt_recovers(model, controller):
    traj = simulate(model, controller, InitialTilt(pitch_deg=3.0))
    m = metrics(traj)
    assert not m.fell and math.isnan(m.fall_time_s)
    assert abs(traj.state("psi")[-1]) < math.radians(0.05)
    # The overshoot of a recovery is the swing past upright (≈ 1.2° for this design), not the
    # 3° it starts from: measured from the final pitch, the edge of the range [ψ_f, 3°].
    psi = np.degrees(traj.state("psi"))
    assert m.pitch_overshoot_deg == pytest.approx(psi[-1] - psi.min(), rel=1e-12)
    assert 0.5 < m.pitch_overshoot_deg < 3.0
    assert 0 < m.settling_time_s < 10


@pytest.mark.parametrize("scenario", [VelocityPulse(rate_rad_s=r) for r in (1, 3, 5)]
                         + [Trapezoid(accel_rad_s2=a) for a in (1, 3, 5)], ids=str)
def test_thesis_velocity_scenarios_produce_metrics(model, controller, scenario):
    traj = simulate(model, controller, scenario)
    m = metrics(traj)
    assert not m.fell
    for name, value in m.as_dict().items():
        # Compiled loops time no individual step, so their solve-time metrics are NaN.
        if name not in ("fall_time_s", "solve_time_median_ms", "solve_time_max_ms"):
            assert value is not None and not (isinstance(value, float) and math.isnan(value)), name
    assert m.peak_torque_Nm > 0 and m.control_energy_J > 0 and m.tracking_rms_rad_s > 0
    # The ball follows the commanded rate by the end of the plateau.
    plateau_end = np.searchsorted(traj.t, traj.window[0] + 7.5) if scenario.kind == "velocity_pulse" else None
    if plateau_end is not None:
        assert traj.state("theta_dot")[plateau_end] == pytest.approx(scenario.rate_rad_s, rel=0.05)


def test_unstable_design_is_reported_as_fell(model, controller):
    traj = simulate(model, ZeroTorque(), InitialTilt(pitch_deg=3.0))
    assert traj.fell and 0 < traj.fall_time_s < 3
    m = metrics(traj)
    assert m.fell and math.isinf(m.settling_time_s)
    # Positive feedback through the compiled path: also a recorded fall, not an exception.
    bad = lqr_controller(model)
    object.__setattr__(bad.design, "K", -bad.design.K)
    traj = simulate(model, bad, InitialTilt())
    assert traj.fell and traj.fall_time_s < 5
    assert np.all(np.isfinite(traj.x))


def test_crashing_and_nan_controllers_are_data(model):
    class Crash(Controller):
        dt_s = 0.01

        def reset(self, x0):
            pass

        def step(self, t, x, ref):
            if t > 0.5:
                raise RuntimeError("solver exploded")
            return np.zeros(1), StepInfo()

    class NaN(Crash):
        def step(self, t, x, ref):
            return np.array([np.nan]), StepInfo(success=False, status="nan")

    traj = simulate(model, Crash(), InitialTilt(pitch_deg=0.0, duration_s=1.0))
    assert any("solver exploded" in i.status for i in traj.step_info)
    assert not traj.step_info[-1].success
    traj = simulate(model, NaN(), InitialTilt(pitch_deg=1.0, duration_s=2.0))
    assert np.all(traj.u == 0) and traj.fell


def test_saturation_is_applied_and_counted(model):
    stiff = lqr_controller(model, theta_dot_rad_s=0.5, pitch_deg=3.0, pitch_rate_deg_s=6.0)
    traj = simulate(model, stiff, VelocityPulse(rate_rad_s=3.0), SimOptions())
    assert np.max(np.abs(traj.u)) <= 30 + 1e-12
    m = metrics(traj)
    assert m.peak_torque_Nm > 30 and m.saturated_fraction > 0


def test_push_of_five_percent_payload_recovers(model, controller):
    scenario = Push()
    assert scenario.force(model) == pytest.approx(0.05 * 50 * 9.81)
    traj = simulate(model, controller, scenario)
    m = metrics(traj)
    assert not m.fell and m.max_pitch_deg > 0.2  # the push really tilted it
    assert abs(traj.state("psi")[-1]) < math.radians(0.1)
    huge = simulate(model, controller, Push(force_N=2000.0, push_s=0.5))
    assert huge.fell


def test_slope_start_finds_the_trim_by_integral_action(model, controller):
    """Designed on a flat floor, run on 5°: the integral drives the robot to the slope trim
    (sin ψ = −(M_s+M_b) R_s sin γ /(M_b L), u = −(M_s+M_b) g R_s sin γ, hand derivation)."""
    traj = simulate(model, controller, StartOnSlope(slope_deg=5.0, duration_s=30.0))
    assert not traj.fell
    gamma = math.radians(5.0)
    psi_eq = -math.asin(52.5 * 0.16 * math.sin(gamma) / 30.0)
    u_eq = -52.5 * 9.81 * 0.16 * math.sin(gamma)
    assert traj.state("psi")[-1] == pytest.approx(psi_eq, abs=math.radians(0.02))
    assert traj.u[-1, 0] == pytest.approx(u_eq, rel=1e-3)
    assert abs(traj.state("theta_dot")[-1]) < 1e-3


def test_friction_adds_the_rolling_resistance_to_the_plateau_torque():
    """Thesis 4.2.4: at constant speed the motor delivers the friction torque F_N R_s f_v(ω) more
    than without friction (≈ 2 N m in the thesis's figure 4.5)."""
    f0 = 0.024
    rough = planar_model(BallbotParams(rolling_resistance_f0=f0))
    smooth_floor = planar_model()
    c_rough = lqr_controller(rough)
    c_smooth = lqr_controller(smooth_floor)
    scenario = VelocityPulse(rate_rad_s=3.0, hold_s=30.0)
    t_rough = simulate(rough, c_rough, scenario)
    t_free = simulate(smooth_floor, c_smooth, scenario)
    k = np.searchsorted(t_rough.t, 30.0)
    expected = 52.5 * 9.81 * 0.16 * f0
    assert t_rough.u[k, 0] - t_free.u[k, 0] == pytest.approx(expected, rel=1e-3)


def test_static_friction_with_integral_action_hunts_in_a_bounded_limit_cycle():
    """Stiction plus an integrator is the textbook recipe for hunting: the ball sticks, the
    integral winds up until the torque breaks it loose, it overshoots and sticks again. The robot
    must stay up with a small bounded oscillation and really stick in between."""
    model = planar_model(BallbotParams(static_friction_torque=3.0, rolling_resistance_f0=0.01))
    traj = simulate(model, lqr_controller(model), InitialTilt(pitch_deg=1.0, duration_s=40.0))
    assert not traj.fell
    late = traj.t > 10
    assert np.max(np.abs(traj.state("psi")[late])) < math.radians(1.0)
    assert np.max(np.abs(traj.state("theta")[late])) < 0.2
    stuck = np.abs(traj.state("theta_dot")[late]) < 1e-9
    assert 0.2 < np.mean(stuck) < 0.99  # sticks for part of the time, slips for the rest


def test_rk4_step_refinement_converges(model, controller):
    coarse = simulate(model, controller, InitialTilt(duration_s=3.0), SimOptions(dt_s=2e-3))
    fine = simulate(model, controller, InitialTilt(duration_s=3.0), SimOptions(dt_s=1e-3))
    finer = simulate(model, controller, InitialTilt(duration_s=3.0), SimOptions(dt_s=5e-4))
    e1 = np.max(np.abs(coarse.x - finer.x))
    e2 = np.max(np.abs(fine.x - finer.x))
    assert e2 < e1 / 8  # fourth order: 16x in theory, allow for the ZOH sampling


def test_scenario_from_dict_errors():
    assert scenario_from_dict({"kind": "velocity_pulse", "rate_rad_s": 3}).rate_rad_s == 3
    with pytest.raises(ValueError, match="initial_tilt, velocity_pulse"):
        scenario_from_dict({"kind": "jump"})
    with pytest.raises(ValueError, match="valid: rate_rad_s"):
        scenario_from_dict({"kind": "velocity_pulse", "rate": 3})
    with pytest.raises(ValueError, match="hold_s"):
        VelocityPulse(hold_s=0)


def test_bad_sim_options():
    with pytest.raises(ValueError, match="sim.compile"):
        SimOptions(compile="gpu")
    with pytest.raises(ValueError, match="whole multiple"):
        simulate(planar_model(), lqr_controller(planar_model()), InitialTilt(), SimOptions(dt_s=3e-3))


def test_initial_tilt_is_the_same_physical_start_in_both_coordinates():
    absolute = planar_model()
    relative = planar_model(coordinates="relative")
    scenario = InitialTilt(pitch_deg=3.0, duration_s=0.5)
    a = simulate(absolute, ZeroTorque(), scenario)
    r = simulate(relative, ZeroTorque(), scenario)
    np.testing.assert_allclose(r.state("psi"), a.state("psi"), atol=1e-10)
    np.testing.assert_allclose(r.state("phi") + r.state("psi"), a.state("theta"), atol=1e-10)
    assert a.state("theta")[0] == 0.0


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_the_loop_saturates_at_the_models_drive(model, controller, compiled):
    from workbench.params import Drive

    weak = model.with_values(drive=Drive(torque_limit_Nm=12.0))
    run = controller if compiled else PythonOnly(controller)
    traj = simulate(weak, run, InitialTilt(pitch_deg=8.0, duration_s=2.0))
    assert traj.torque_limit_Nm == 12.0
    assert np.max(np.abs(traj.u)) == pytest.approx(12.0)  # reached, and never beyond
    assert np.max(np.abs(traj.u_cmd)) > 12.0
