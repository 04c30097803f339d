"""Sample rate and delay, exactly: the period map against python-control's discretization, the
simulator's own period, the continuous delay margin, and the nonlinear loop."""

import math

import casadi as ca
import control as ct
import numpy as np
import pytest

from workbench.control.analysis import ball_angle_output
from workbench.control.feedback import LqrController
from workbench.control.lqr import augment_integral
from workbench.control.sampled import sampled_closed_loop
from workbench.params import Motor
from workbench.sim.closed_loop import SimOptions, drive_period, simulate
from workbench.sim.drive import drive_kind, drive_vector, with_motor
from workbench.sim.scenarios import InitialTilt
from workbench.sim.timing import LoopTiming, plant_steps


def test_a_delay_splits_into_whole_periods_and_an_exact_remainder():
    split = LoopTiming(computation_delay_s=0.004, transport_delay_s=0.0097).split(0.01, 1e-3)
    assert split.periods == 1 and split.fraction_s == pytest.approx(0.0037)
    assert split.buffered == 2
    steps = plant_steps(10, 1e-3, split.fraction_s)
    assert sum(h for h, _ in steps) == pytest.approx(0.01, abs=1e-15)
    assert sum(h for h, early in steps if early) == pytest.approx(0.0037, abs=1e-15)
    assert LoopTiming(computation_delay_s=0.01).split(0.01).periods == 1  # not 0.999… periods
    with pytest.raises(ValueError, match="timing.transport_delay_s"):
        LoopTiming(transport_delay_s=-1e-3)


def test_one_sample_of_delay_gives_the_poles_of_the_delay_augmented_discrete_system(planar):
    # Reference: python-control's ZOH discretization, with u_{k-1} as an extra state by hand.
    model, design = planar
    T = 0.01
    loop = sampled_closed_loop(model, LqrController(model, design, 1 / T),
                               LoopTiming(computation_delay_s=T))
    trim = model.trim()
    A, B = model.linearize(trim.x, trim.u)
    sysd = ct.sample_system(ct.ss(A, B, np.eye(4), 0), T, "zoh")
    Kx, Kz = design.K[:, :4], design.K[:, 4:]
    C = ball_angle_output(model)
    # ξ = (x, z, u_{k−1}): x⁺ = Ad x + Bd u_{k−1}, z⁺ = z + T C x, u_k = −Kx x − Kz z.
    M = np.block([[sysd.A, np.zeros((4, 1)), sysd.B],
                  [T * C, np.eye(1), np.zeros((1, 1))],
                  [-Kx, -Kz, np.zeros((1, 1))]])
    np.testing.assert_allclose(np.sort_complex(loop.poles), np.sort_complex(np.linalg.eigvals(M)),
                               atol=1e-10)


@pytest.mark.parametrize("delay_s,inductance", [(0.01, 0.0), (0.0137, 0.0), (0.0042, 3e-4)])
def test_the_simulated_loop_linearizes_to_the_period_map(planar, delay_s, inductance):
    # The Jacobian of the simulator's own period (RK4) at the trim equals the exact map (expm):
    # the two implement one delay line and one current loop. RK4's error is O((λh)^5): 1 ms
    # steps for the mechanics (λ ~ 10 rad/s), 0.1 ms with a 100 Hz current loop (ω_c = 628/s).
    model, design = planar
    if inductance:
        model = with_motor(model, Motor(torque_constant_Nm_A=0.1, resistance_ohm=0.3,
                                        current_limit_A=30.0, supply_voltage_V=24.0,
                                        gear_ratio=15.0, inductance_H=inductance,
                                        current_loop_bandwidth_Hz=100.0))
    controller = LqrController(model, design, 100.0)
    timing = LoopTiming(computation_delay_s=delay_s)
    loop = sampled_closed_loop(model, controller, timing)
    law = controller.compiled_law()
    kind = drive_kind(model.drive)
    dt_s = 1e-4 if inductance else 1e-3
    split = timing.split(controller.dt_s, dt_s)
    period = drive_period(model, law, round(controller.dt_s / dt_s), dt_s, split, kind)
    s = ca.MX.sym("s", period.size1_in(0))
    limits = ca.DM(np.concatenate([[math.radians(45)], drive_vector(model.drive)]))
    out = period(s, ca.DM.zeros(2), 0, ca.DM(model.p), ca.DM(law.theta), limits)
    jac = ca.Function("period_jacobian", [s], [ca.jacobian(out[0], s)])
    trim = model.trim()
    currents = (trim.u / (model.input_gearing() * model.drive.motor.torque_per_amp_Nm_A)
                if inductance else [])
    s0 = np.concatenate([trim.x, law.c0, [0.0], currents, np.tile(trim.u, split.buffered)])
    J = np.array(jac(s0))
    nx, nc = model.nx, law.c0.size
    keep = [i for i in range(J.shape[0]) if i != nx + nc]  # drop the fell flag
    J = J[np.ix_(keep, keep)]
    if inductance:  # the loop state holds currents, the map torques: scale that block
        scale = np.ones(J.shape[0])
        scale[nx + nc:nx + nc + 1] = model.input_gearing()[0] * model.drive.motor.torque_per_amp_Nm_A
        J = np.diag(scale) @ J @ np.diag(1 / scale)
        order = list(range(nx)) + [nx + nc] + list(range(nx, nx + nc)) + list(range(nx + nc + 1, J.shape[0]))
        J = J[np.ix_(order, order)]
    np.testing.assert_allclose(J, loop.matrix, atol=1e-8)


def test_the_largest_tolerable_delay_is_the_delay_margin_less_half_a_sample(planar, tmp_path):
    # Continuous delay margin PM/ω_c at the plant input (python-control), less the ZOH's T/2.
    from workbench.study.limits import find_limit
    from workbench.study.loader import load_study

    model, design = planar
    trim = model.trim()
    A, B = model.linearize(trim.x, trim.u)
    Aa, Ba = augment_integral(A, B, ball_angle_output(model))
    _, pm, _, _, wc, _ = ct.stability_margins(ct.ss(Aa, Ba, design.K, 0), returnall=True)
    assert len(pm) == 1  # one gain crossover: PM/ω_c is the delay margin
    delay_margin = math.radians(pm[0]) / wc[0]
    path = tmp_path / "delay.yaml"
    path.write_text("""
name: delay
controllers: {lqr: {kind: lqr, integral: true, sample_hz: 1000}}
timing: {computation_delay_s: 0.0}
limits:
  - {parameter: timing.computation_delay_s, range: [0.0, 0.05], criterion: linear_stable,
     tolerance: 1.0e-6, scan_points: 11}
""")
    config = load_study(path)
    record = find_limit(config, config.limits[0], "lqr")
    assert record["status"] == "found" and record["crossings"][0]["direction"] == "holds_below"
    T = 1e-3
    assert record["value"] == pytest.approx(delay_margin - T / 2, abs=0.1 * T)


def test_the_nonlinear_loop_settles_below_the_delay_limit_and_oscillates_above_it(planar):
    # Past the limit the loop's 11 Hz crossover mode grows until the 30 N m limit holds it in a
    # limit cycle (the tilt stays near 1°, the torque chatters); below it the torque dies out.
    model, design = planar
    controller = LqrController(model, design, 1000.0)
    limit = 0.0201  # the linear limit at 1 kHz (previous test: 20.1 ms)
    late = []
    for factor in (0.95, 1.05):
        run = simulate(model, controller, InitialTilt(pitch_deg=1.0, duration_s=4.0),
                       SimOptions(), LoopTiming(computation_delay_s=factor * limit))
        late.append(np.max(np.abs(run.u_cmd[run.t[:-1] > 3.0])))
    assert late[0] < 0.5 and late[1] > model.drive.torque_limit_Nm


def test_a_slower_loop_rate_is_judged_by_its_own_sampling(planar):
    model, design = planar
    margins = [sampled_closed_loop(model, LqrController(model, design, hz)).margin_per_s
               for hz in (1000.0, 100.0, 20.0)]
    continuous = -np.max(design.poles_s.real)
    assert margins[0] == pytest.approx(continuous, rel=0.01)  # fast sampling: the design
    assert margins[2] < margins[1] < margins[0] + 1e-9 or margins[2] < 0
