"""Metric definitions on signals with known answers."""

import dataclasses
import math

import numpy as np
import pytest

from workbench.sim.closed_loop import Trajectory
from workbench.sim.metrics import METRIC_NAMES, metrics, overshoot, settling_time


def make_traj(t, psi, theta_dot, u_cmd, limit=30.0, theta_dot_ref=None, window=None, psi_dot=None):
    n = t.size
    x = np.zeros((n, 4))
    x[:, 1] = psi
    x[:, 2] = theta_dot
    if psi_dot is not None:
        x[:, 3] = psi_dot
    u_cmd = np.asarray(u_cmd, float).reshape(n - 1, 1)
    rate_ref = np.zeros(n) if theta_dot_ref is None else theta_dot_ref
    return Trajectory(
        t=t, x=x, u=np.clip(u_cmd, -limit, limit), u_cmd=u_cmd,
        reference=np.column_stack([np.zeros(n), rate_ref]), reference_names=("theta", "theta_dot"),
        push=np.zeros((n - 1, 1)), drive_rate=(x[:, 2] - x[:, 3])[:, None], tilt_names=("psi",),
        fell=False, fall_time_s=float("nan"),
        state_names=("theta", "psi", "theta_dot", "psi_dot"), dt_control_s=float(t[1] - t[0]),
        torque_limit_Nm=limit, window=(0.0, float(t[-1])) if window is None else window,
        scenario="synthetic",
    )


def test_settling_time_of_a_decaying_exponential():
    # y = A e^(−t/τ): leaves the 2 % band for good at τ ln 50.
    tau, A = 0.8, math.radians(3)
    t = np.arange(0, 20.0001, 0.001)
    settle, peak = settling_time(t, A * np.exp(-t / tau), (0.0, 20.0))
    assert settle == pytest.approx(tau * math.log(50), abs=2e-3)
    assert peak == pytest.approx(A, rel=1e-6)


def test_settling_window_and_unsettled_response():
    t = np.arange(0, 10.0001, 0.01)
    y = np.where(t < 2, 0.0, math.radians(5) * np.exp(-(t - 2)) * np.cos(5 * (t - 2)))
    settle, _ = settling_time(t, y, (2.0, 10.0))
    assert 0 < settle < 8
    still_swinging = math.radians(5) * np.sin(3 * t)
    assert math.isinf(settling_time(t, still_swinging, (0.0, 10.0))[0])
    assert settling_time(t, np.zeros_like(t), (0.0, 10.0))[0] == 0.0


def test_metric_values_on_synthetic_run():
    t = np.arange(0, 2.0001, 0.01)
    psi = math.radians(4) * np.exp(-t)
    u = np.where(t[:-1] < 0.5, 40.0, 10.0)
    theta_dot = np.full(t.size, 2.0)
    traj = make_traj(t, psi, theta_dot, u, theta_dot_ref=np.full(t.size, 1.0))
    m = metrics(traj)
    assert set(m.as_dict()) == set(METRIC_NAMES)
    assert m.max_pitch_deg == pytest.approx(4.0)
    assert m.peak_torque_Nm == 40.0
    assert m.saturated_fraction == pytest.approx(50 / 200)
    assert m.tracking_rms_rad_s == pytest.approx(1.0)
    # ∫|u (θ̇ − ψ̇)| dt with ψ̇ = 0: 30 N m · 2 rad/s · 0.5 s + 10 · 2 · 1.5.
    assert m.control_energy_J == pytest.approx(30 * 2 * 0.5 + 10 * 2 * 1.5, rel=1e-9)
    assert not m.fell


# Pitch overshoot (issue 16, item 19): the excursion beyond the range between the tilt at the
# window's start and end. Each signal is built from sin² bumps, exactly zero outside their span
# and exactly 1 at its sampled midpoint, so every peak and end value is known.

def _bump(t, start, end):
    """sin²(π (t − start)/(end − start)) on [start, end], 0 elsewhere; 1 at the midpoint."""
    inside = (t >= start) & (t <= end)
    return np.where(inside, np.sin(np.pi * (t - start) / (end - start)) ** 2, 0.0)


def _deg(x):
    return math.degrees(float(x))


T = np.round(np.arange(0, 8.0001, 0.01), 10)  # 10 ms samples; the bumps' midpoints are on it


def test_overshoot_of_a_second_order_step_is_the_classical_one():
    # y = 1 − e^(−ζωt)(cos ω_d t + ζ/√(1−ζ²) sin ω_d t): peak 1 + exp(−πζ/√(1−ζ²)) at π/ω_d.
    zeta, omega = 0.3, 4.0
    wd = omega * math.sqrt(1 - zeta**2)
    t = np.arange(0, 20.0001, 1e-4)
    y = 1 - np.exp(-zeta * omega * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    expected = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert overshoot(t, y, (0.0, 20.0)) == pytest.approx(expected, rel=1e-6)
    # A first-order response never passes its final value: no overshoot.
    assert overshoot(t, 1 - np.exp(-t), (0.0, 20.0)) == 0.0


RUN = np.round(np.arange(0, 17.0001, 0.01), 10)  # a velocity pulse: step at 1 s, stop at 9 s
STEP = (1.0, 9.0)


def test_velocity_step_overshoot_is_the_peak_lean_not_the_peak_plus_the_residual():
    """The README's case: in the step the lean peaks at 6.6°, swings back to −0.5° and is still
    −0.04° when the step ends; after it the body leans back 6.64° to stop. Measured from the
    window's last sample alone the overshoot would be 6.64°, as much as the run's largest
    |pitch|; it is the peak lean, 6.6°."""
    psi = np.radians(6.6 * _bump(RUN, 1.1, 2.9) - 0.5 * _bump(RUN, 3.0, 8.5)
                     - 0.04 * _bump(RUN, 8.5, 9.5) - 6.64 * _bump(RUN, 9.5, 11.5))
    assert _deg(psi[RUN == 9.0][0]) == pytest.approx(-0.04, rel=1e-12)
    assert _deg(overshoot(RUN, psi, STEP)) == pytest.approx(6.6, rel=1e-12)
    m = metrics(make_traj(RUN, psi, np.zeros(RUN.size), np.zeros(RUN.size - 1), window=STEP))
    assert m.pitch_overshoot_deg == pytest.approx(6.6, rel=1e-12)
    assert m.max_pitch_deg == pytest.approx(6.64, rel=1e-12)  # the stop, outside the step
    inside = (RUN >= 1.0) & (RUN <= 9.0)
    assert _deg(np.max(np.abs(psi[inside] - psi[inside][-1]))) == pytest.approx(6.64)  # the old value


def test_overshoot_of_a_previewing_controller_is_its_lean_not_twice_it():
    """An MPC that sees the reference ahead leans 4.5° forward by the time the step begins and
    4.5° back by the time it ends. From rest, that is a 4.5° lean: not the 9° between the
    window's two edges, nor the 0° of a range spanned by them."""
    psi = np.radians(4.5 * _bump(RUN, 0.2, 1.8) - 4.5 * _bump(RUN, 8.2, 9.8))
    assert _deg(psi[RUN == 1.0][0]) == pytest.approx(4.5) and _deg(psi[RUN == 9.0][0]) == pytest.approx(-4.5)
    assert _deg(overshoot(RUN, psi, STEP)) == pytest.approx(4.5, rel=1e-12)


def test_overshoot_beyond_a_non_zero_steady_lean():
    """With rolling resistance the body holds a steady lean (here 1°) at speed: a peak of 5° is
    an overshoot of 4° beyond it, not 5°."""
    rise = np.where(T < 0.5, np.sin(np.pi * T) ** 2, 1.0)  # 0 → 1 by t = 0.5 s, then held
    psi = np.radians(1.0 * rise + 4.0 * _bump(T, 1.0, 3.0))
    assert _deg(np.max(psi)) == pytest.approx(5.0, rel=1e-12) and _deg(psi[-1]) == pytest.approx(1.0)
    assert _deg(overshoot(T, psi, (0.0, 8.0))) == pytest.approx(4.0, rel=1e-12)


def test_overshoot_about_a_leaning_trim_can_exceed_the_max_pitch():
    """On a slope the equilibrium leans at −2°. A swing to +3° is 5° of overshoot while the
    largest |pitch| is 3°; a swing to −6° (the trim's side) is 4° while the largest |pitch| is 6°."""
    up = np.radians(-2.0 + 5.0 * _bump(T, 1.0, 3.0))
    assert _deg(np.max(np.abs(up))) == pytest.approx(3.0, rel=1e-12)
    assert _deg(overshoot(T, up, (0.0, 8.0))) == pytest.approx(5.0, rel=1e-12)
    down = np.radians(-2.0 - 4.0 * _bump(T, 1.0, 3.0))
    assert _deg(np.max(np.abs(down))) == pytest.approx(6.0, rel=1e-12)
    assert _deg(overshoot(T, down, (0.0, 8.0))) == pytest.approx(4.0, rel=1e-12)


def test_overshoot_of_a_step_between_equilibria_is_past_the_final_value():
    """Started upright on a slope whose trim is −2°: the body swings to −2.7° and settles at −2°
    — 0.7° of overshoot, not the 2° step; a tilt recovery from 3° that swings to −0.5° before
    settling upright overshoots by 0.5°, not 3°."""
    to_trim = np.where(T < 2.0, -2.0 * np.sin(np.pi * T / 4) ** 2, -2.0) - 0.7 * _bump(T, 1.0, 3.0)
    assert _deg(overshoot(T, np.radians(to_trim), (0.0, 8.0))) == pytest.approx(0.7, rel=1e-9)
    recovery = np.where(T < 1.0, 3.0 * np.cos(np.pi * T / 2) ** 2, 0.0) - 0.5 * _bump(T, 1.0, 3.0)
    assert _deg(overshoot(T, np.radians(recovery), (0.0, 8.0))) == pytest.approx(0.5, rel=1e-12)
    assert _deg(overshoot(T, np.radians(recovery), (0.0, 8.0))) < _deg(np.max(np.abs(np.radians(recovery))))


def test_overshoot_counts_only_the_window_and_is_nan_without_samples():
    psi = np.radians(20.0 * _bump(T, 0.1, 0.9) + 2.0 * _bump(T, 2.0, 4.0))
    assert _deg(overshoot(T, psi, (1.0, 8.0))) == pytest.approx(2.0, rel=1e-12)
    assert _deg(overshoot(T, psi, (0.0, 8.0))) == pytest.approx(20.0, rel=1e-12)
    # Started at 20° and settled at 0°: the 2° bump lies inside the range between them.
    stepped = np.radians(np.where(T < 1.0, 20.0, 0.0) + 2.0 * _bump(T, 2.0, 4.0))
    assert overshoot(T, stepped, (0.0, 8.0)) == 0.0
    assert math.isnan(overshoot(T, psi, (9.0, 10.0)))
    broken = psi.copy()
    broken[300] = math.nan
    assert math.isnan(overshoot(T, broken, (1.0, 8.0)))


def test_metrics_report_the_overshoot_definition_and_a_fall_its_whole_swing():
    psi = np.radians(-2.0 + 5.0 * _bump(T, 1.0, 3.0))
    zeros = np.zeros(T.size)
    m = metrics(make_traj(T, psi, zeros, np.zeros(T.size - 1), window=(0.0, 8.0)))
    assert m.pitch_overshoot_deg == pytest.approx(5.0, rel=1e-12)
    assert m.max_pitch_deg == pytest.approx(3.0, rel=1e-12)
    # A fall: the swing from the start, whatever the frozen, fallen last sample.
    fallen = np.radians(np.minimum(15.0 * T, 46.0))
    traj = dataclasses.replace(make_traj(T, fallen, zeros, np.zeros(T.size - 1)), fell=True,
                               fall_time_s=3.07)
    assert metrics(traj).pitch_overshoot_deg == pytest.approx(46.0, rel=1e-12)


def _same_metrics(a, b):
    """Field by field, bit for bit (NaN equal to NaN)."""
    for name, x in dataclasses.asdict(a).items():
        y = getattr(b, name)
        if isinstance(x, float):
            assert (math.isnan(x) and math.isnan(y)) or (x == y and math.copysign(1, x) ==
                                                          math.copysign(1, y)), (name, x, y)
        else:
            assert x == y, (name, x, y)


def test_batched_metrics_equal_each_runs_own_on_a_planar_batch_with_falls(planar, monkeypatch):
    # A sweep's chunk: runs of one scenario on heavier and lighter robots with gains of
    # different aggressiveness, some of which fall; metrics_batch shares the reductions.
    from workbench.control.bryson import BrysonMaxima, bryson_weights
    from workbench.control.feedback import LqrController
    from workbench.control.lqr import design_lqr
    from workbench.sim.closed_loop import SimOptions, simulate_batch
    from workbench.sim.metrics import metrics_batch
    from workbench.sim.scenarios import InitialTilt, VelocityPulse

    model, _ = planar
    rng = np.random.default_rng(7)
    models, controllers = [], []
    for _ in range(12):
        variant = model.with_values(model.params.replace(
            body_mass=float(rng.uniform(30, 120)), com_height=float(rng.uniform(0.3, 1.5))))
        Q, R = bryson_weights(variant, BrysonMaxima(pitch_deg=float(rng.uniform(5, 40))))
        models.append(variant)
        controllers.append(LqrController(variant, design_lqr(variant, Q=Q, R=R)))
    for scenario in (InitialTilt(pitch_deg=12, duration_s=3),
                     VelocityPulse(rate_rad_s=4, hold_s=1.5, after_s=1.5)):
        trajs = simulate_batch(models, controllers, scenario, SimOptions())
        assert 0 < sum(t.fell for t in trajs) < len(trajs) or scenario.kind != "initial_tilt"
        alone = []  # the runs metrics_batch hands to metrics one by one: only those that fell
        with monkeypatch.context() as patch:
            patch.setattr("workbench.sim.metrics.metrics",
                          lambda traj: alone.append(traj) or metrics(traj))
            batched = metrics_batch(trajs)
        assert len(alone) == sum(t.fell for t in trajs)
        for value, traj in zip(batched, trajs):
            _same_metrics(value, metrics(traj))


def test_batched_metrics_equal_each_runs_own_on_odd_batches():
    # Three inputs (the 3-D drive's shape), relative ball coordinates, a non-finite sample,
    # a window that leaves out the first second, runs that never leave the band, a run of
    # another length (its own metrics), and one that fell.
    from workbench.sim.metrics import metrics_batch

    rng = np.random.default_rng(3)
    t = np.arange(0, 3.0001, 0.01)
    n = t.size

    def run(psi, window=(1.0, 3.0), nu=3, relative=False, fell=False, times=t):
        k = times.size
        x = np.column_stack([np.zeros(k), psi[:k], rng.normal(size=k), rng.normal(size=k)])
        u_cmd = rng.normal(scale=20, size=(k - 1, nu))
        names = ("phi", "psi", "phi_dot", "psi_dot") if relative else \
            ("theta", "psi", "theta_dot", "psi_dot")
        refs = ("phi", "phi_dot") if relative else ("theta", "theta_dot")
        return Trajectory(
            t=times, x=x, u=np.clip(u_cmd, -25, 25), u_cmd=u_cmd,
            reference=rng.normal(size=(k, 2)), reference_names=refs, push=np.zeros((k - 1, 1)),
            drive_rate=rng.normal(size=(k, nu)), tilt_names=("psi",), fell=fell,
            fall_time_s=1.0 if fell else math.nan, state_names=names,
            dt_control_s=0.01, torque_limit_Nm=25.0, window=window, scenario="synthetic")

    decaying = [math.radians(4) * np.exp(-t / rng.uniform(0.1, 2)) * np.cos(rng.uniform(0, 9) * t)
                for _ in range(6)]
    broken = decaying[0].copy()
    broken[200] = np.nan
    for batch in (
        [run(p) for p in decaying] + [run(broken), run(np.zeros(n)), run(np.full(n, 1e-5))],
        [run(p, relative=True, nu=1, window=(0.0, 3.0)) for p in decaying],
        [run(decaying[1], fell=True), run(decaying[2]), run(decaying[3], times=t[:200]),
         run(decaying[4]), run(decaying[5], window=(0.5, 2.0))],
        [run(decaying[0])],
    ):
        for batched, traj in zip(metrics_batch(batch), batch):
            _same_metrics(batched, metrics(traj))
