"""Metric definitions on signals with known answers."""

import math

import numpy as np
import pytest

from workbench.sim.closed_loop import Trajectory
from workbench.sim.metrics import METRIC_NAMES, metrics, settling_time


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
