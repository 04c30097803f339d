"""The physical recovery limit, against a second transcription and the facts it must obey."""

import math

import casadi as ca
import numpy as np
import pytest

from workbench import BallbotParams, planar_model
from workbench.control.recoverable import recovery_margin
from workbench.params import Drive


def collocation_limit(model, tilt_deg: float, *, horizon_s=3.0, interval_s=0.05, limit=30.0,
                      fall_deg=45.0) -> float:
    """The largest recoverable multiple of an initial tilt by direct collocation (Radau IIA,
    degree 3: the states between the knots are polynomials) — a transcription that shares no
    code with the workbench's multiple shooting (no RK4, other interval, its own constraints)."""
    tau = [0.0] + ca.collocation_points(3, "radau")
    n, d = model.nx, 3
    C = np.zeros((d + 1, d + 1))  # derivative of the Lagrange basis at the collocation points
    D = np.zeros(d + 1)  # the basis at the interval end
    for j in range(d + 1):
        coeff = np.poly1d([1.0])
        for r in range(d + 1):
            if r != j:
                coeff *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
        D[j] = coeff(1.0)
        derivative = np.polyder(coeff)
        for r in range(d + 1):
            C[j, r] = derivative(tau[r])
    steps = int(round(horizon_s / interval_s))
    s = ca.MX.sym("s")
    psi, rate = model.index("psi"), model.index("psi_dot")
    x0 = model.state(psi=math.radians(tilt_deg))
    w, lbw, ubw, g, lbg, ubg = [s], [0.0], [10.0], [], [], []
    xk = ca.MX.sym("x0", n)
    w += [xk]; lbw += [-np.inf] * n; ubw += [np.inf] * n
    g += [xk - s * ca.DM(x0)]; lbg += [0.0] * n; ubg += [0.0] * n
    fall = math.radians(fall_deg)
    for _ in range(steps):
        uk = ca.MX.sym("u", 1)
        w += [uk]; lbw += [-limit]; ubw += [limit]
        xc = [ca.MX.sym("xc", n) for _ in range(d)]
        for x in xc:
            w += [x]; lbw += [-np.inf] * n; ubw += [np.inf] * n
            g += [x[psi]]; lbg += [-fall]; ubg += [fall]
        points = [xk] + xc
        for j in range(1, d + 1):
            slope = sum(C[r, j] * points[r] for r in range(d + 1))
            g += [interval_s * model.f_p(points[j], uk, model.p) - slope]
            lbg += [0.0] * n; ubg += [0.0] * n
        end = sum(D[r] * points[r] for r in range(d + 1))
        xk = ca.MX.sym("x", n)
        w += [xk]; lbw += [-np.inf] * n; ubw += [np.inf] * n
        g += [end - xk, xk[psi]]; lbg += [0.0] * n + [-fall]; ubg += [0.0] * n + [fall]
    g += [xk[psi], xk[rate]]; lbg += [0.0, 0.0]; ubg += [0.0, 0.0]
    solver = ca.nlpsol("colloc", "ipopt", {"x": ca.vertcat(*w), "f": -s, "g": ca.vertcat(*g)},
                       {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-9})
    sol = solver(x0=np.zeros(ca.vertcat(*w).shape[0]), lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    assert solver.stats()["success"], solver.stats()["return_status"]
    return float(sol["x"][0]) * tilt_deg


@pytest.fixture(scope="module")
def model():
    return planar_model()


def test_the_physical_limit_agrees_with_a_second_transcription(model):
    ours = recovery_margin(model, model.state(psi=math.radians(20.0)))
    assert ours.recoverable and ours.status == "Solve_Succeeded"
    limit = ours.scale * 20.0
    # 25.29° at Table 3.2 and 30 N m (multiple shooting, 20 ms, RK4).
    assert limit == pytest.approx(collocation_limit(model, 20.0), abs=0.05)
    assert limit == pytest.approx(25.29, abs=0.01)
    # The recovering sequence keeps to the drive and ends balanced.
    assert np.max(np.abs(ours.torques)) <= 30.0 * (1 + 1e-6)
    final = ours.states[-1]
    assert abs(final[model.index("psi")]) < 1e-8 and abs(final[model.index("psi_dot")]) < 1e-8


def test_a_longer_horizon_does_not_change_it(model):
    result = recovery_margin(model, model.state(psi=math.radians(20.0)), check_horizon=True)
    assert result.scale_double_horizon == pytest.approx(result.scale, abs=1e-4)


def test_it_grows_with_the_torque_limit_and_shrinks_with_the_body(model):
    x0 = model.state(psi=math.radians(15.0))
    by_torque = [recovery_margin(model.with_values(drive=Drive(t)), x0).scale for t in (15, 30, 45)]
    assert by_torque[0] < by_torque[1] < by_torque[2]
    heavy = model.with_values(model.params.replace(body_mass=80.0))
    assert recovery_margin(heavy, x0).scale < by_torque[1]
    # Judged at the drive's own limit unless told otherwise.
    assert recovery_margin(model, x0, torque_limit_Nm=45.0).scale == pytest.approx(by_torque[2])


def test_beyond_the_limit_and_at_balance(model):
    beyond = recovery_margin(model, model.state(psi=math.radians(30.0)))
    assert not beyond.recoverable and 0 < beyond.scale < 1
    at_rest = recovery_margin(model, model.trim().x)
    assert at_rest.recoverable and math.isinf(at_rest.scale) and at_rest.status == "at balance"
    with pytest.raises(ValueError, match="no balance"):
        steep = planar_model(BallbotParams(com_height=0.1), slope=math.radians(60))
        recovery_margin(steep, steep.state())


def test_the_criterion_in_a_study(tmp_path):
    from workbench.study.limits import find_limits
    from workbench.study.loader import validate_study_dict

    config = validate_study_dict({
        "name": "phys", "controllers": {"lqr": {"kind": "lqr"}},
        "scenarios": [{"kind": "initial_tilt", "pitch_deg": 15, "duration_s": 6}],
        "limits": [{"parameter": "scenarios.0.pitch_deg", "range": [10, 40],
                    "criterion": "recoverable", "scan_points": 4, "tolerance": 0.01}],
        "analysis": {"recoverable": True},
    })
    (record,) = find_limits(config)
    assert record["controller"] == "physical" and record["status"] == "found"
    assert record["value"] == pytest.approx(25.29, abs=0.01)
    assert record["horizon_check"]["unchanged"]
    from workbench.study.cases import expand
    from workbench.study.evaluate import KEEP_NONE, run_chunk

    (row,) = run_chunk(expand(config), trajectories=KEEP_NONE).rows
    columns = row.table_row()
    assert columns["physical_recovery_scale"] == pytest.approx(25.29 / 15, abs=1e-3)
    assert columns["physically_recoverable"] is True


# 400 W class motor at 30:1 (the MPC envelope tests' motor): on 12 V its back-EMF, not the
# current limit, bounds the torque once the wheel turns.
def _motor(volts: float):
    from workbench.params import Motor

    return Motor(torque_constant_Nm_A=0.07, resistance_ohm=0.2, current_limit_A=25,
                 supply_voltage_V=volts, gear_ratio=30)


def _replay_through_the_drive(model, x0, torques, dt_s=0.02, substeps=20):
    """The plant under a held torque sequence, each torque clipped at every 1-ms step to what
    the drive can give at that state (the simulation's drive without inductance)."""
    from workbench.numerics.rk4 import rk4
    from workbench.sim.drive import input_torque_bounds

    x, h, clipped = np.asarray(x0, float), dt_s / substeps, 0.0
    for u in torques:
        for _ in range(substeps):
            lo, hi = input_torque_bounds(model, x)
            applied = np.clip(u, lo, hi)
            clipped = max(clipped, float(np.max(np.abs(applied - u))))
            x = np.array(rk4(lambda s, t: np.array(model.f_smooth_p(s, applied, model.p)).ravel(),
                             x, h)).ravel()
    return x, clipped


def test_with_a_motor_the_back_emf_bounds_the_recovery(model):
    from workbench.sim.drive import input_torque_bounds, with_motor

    driven = with_motor(model, _motor(12.0))
    flat = driven.with_values(drive=Drive(driven.drive.torque_limit_Nm))  # same robot, no EMF
    x0 = driven.state(psi=math.radians(10.0))
    aware, optimistic = recovery_margin(driven, x0), recovery_margin(flat, x0)
    # The flat limit recovers from the fall bound itself; 12 V does not recover from 10°.
    assert optimistic.recoverable and optimistic.scale == pytest.approx(4.5, abs=1e-6)
    assert aware.status == "Solve_Succeeded" and not aware.recoverable
    assert 0.3 < aware.scale < 0.9
    # Its sequence fits the drive at both ends of every interval (IPOPT's tolerance)...
    for k, u in enumerate(aware.torques):
        for x in aware.states[k:k + 2]:
            lo, hi = input_torque_bounds(driven, x)
            assert np.all(u >= lo - 1e-4) and np.all(u <= hi + 1e-4)
    # ...so the motor gives it: replayed through the drive from the recoverable offset it
    # returns to balance, where the flat answer's sequence is clipped and does not.
    start = driven.trim().x + aware.scale * (x0 - driven.trim().x)
    end, clipped = _replay_through_the_drive(driven, start, aware.torques)
    assert clipped < 0.05 and abs(end[driven.index("psi")]) < 2e-3
    start = driven.trim().x + optimistic.scale * (x0 - driven.trim().x)
    end, clipped = _replay_through_the_drive(driven, start, optimistic.torques)
    assert clipped > 10.0 and abs(end[driven.index("psi")]) > 0.1


def test_a_motor_with_voltage_to_spare_recovers_as_its_flat_limit(model):
    from workbench.sim.drive import with_motor

    driven = with_motor(model, _motor(400.0))
    flat = driven.with_values(drive=Drive(driven.drive.torque_limit_Nm))
    x0 = driven.state(psi=math.radians(20.0))
    assert recovery_margin(driven, x0).scale == pytest.approx(recovery_margin(flat, x0).scale,
                                                              rel=1e-6)


def test_a_studys_recoverable_column_sees_the_motor():
    from workbench.study.cases import expand
    from workbench.study.evaluate import KEEP_NONE, run_chunk
    from workbench.study.loader import validate_study_dict

    def scale(volts):
        config = validate_study_dict({
            "name": "emf", "controllers": {"lqr": {"kind": "lqr"}},
            "model": {"drive": {"torque_constant_Nm_A": 0.07, "resistance_ohm": 0.2,
                                "current_limit_A": 25, "supply_voltage_V": volts,
                                "gear_ratio": 30}},
            "scenarios": [{"kind": "initial_tilt", "pitch_deg": 10, "duration_s": 2}],
            "analysis": {"recoverable": True},
        })
        (row,) = run_chunk(expand(config), trajectories=KEEP_NONE).rows
        return row.table_row()["physical_recovery_scale"]

    low, high = scale(12.0), scale(48.0)
    assert low < 1.0 < high < 4.5
