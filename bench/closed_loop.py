"""One 10-s closed-loop run: workbench vs scipy solve_ivp vs python-control vs generated C.

All four simulate the same thing: the nonlinear planar ballbot (Table 3.2) under the integral
LQR, torque saturation at 30 N m, a 3 rad/s velocity step held 8 s, 10 s in all.

- ``workbench``: ``simulate()`` end to end (scenario sampling, compiled loop, Trajectory), with its
  loop JIT-compiled once (the build is timed separately and excluded, as a sweep amortizes it).
- ``c_reference``: the same loop function generated as C by CasADi, compiled with ``gcc -O3`` into
  a shared library and called through ``casadi.external`` — the floor for this loop.
- ``scipy_solve_ivp``: what a SciPy user writes: the controller sampled at 100 Hz in Python, the
  plant integrated over each period by ``solve_ivp`` (RK45, rtol 1e-8) calling the CasADi dynamics.
- ``python_control``: ``control.input_output_response`` on a ``NonlinearIOSystem`` holding plant
  and integrator states, with the saturated law evaluated continuously (python-control cannot mix
  a continuous plant with a sampled controller in one system), output at 1 kHz.
"""

from __future__ import annotations

import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca
import control as ct
import numpy as np
from scipy.integrate import solve_ivp

from workbench import planar_model
from workbench.control.bryson import BrysonMaxima, bryson_weights
from workbench.control.feedback import LqrController, reference_matrix
from workbench.control.lqr import design_lqr
from workbench.sim.closed_loop import SimOptions, compiled_loop, simulate
from workbench.sim.scenarios import VelocityPulse

SCENARIO = VelocityPulse(rate_rad_s=3.0, start_s=1.0, hold_s=8.0, after_s=1.0)
LIMIT = 30.0


def _setup():
    model = planar_model()
    maxima = BrysonMaxima(theta_rad=10, pitch_deg=30, theta_dot_rad_s=50, pitch_rate_deg_s=60,
                          theta_int_rad_times_s=30)
    Q, R = bryson_weights(model, maxima, integral=True)
    design = design_lqr(model, Q=Q, R=R, integral=True)
    return model, LqrController(model, design)


def _time(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        out.append(time.perf_counter() - start)
    return out


def _c_reference(model, controller, workdir: Path):
    law = controller.compiled_law()
    sig = SCENARIO.signals(model, controller.dt_s, controller.design.trim.x)
    n = sig.t.size - 1
    loop = compiled_loop(model, law, n, 10, SimOptions(compile="none"), 1)
    name = "loop_ref"
    args_sym = [ca.MX.sym(loop.name_in(i), loop.sparsity_in(i)) for i in range(loop.n_in())]
    ref = ca.Function(name, args_sym, loop(*args_sym))
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    cg.add(ref)
    cg.generate(str(workdir) + "/")
    so = workdir / f"{name}.so"
    subprocess.run(["gcc", "-O3", "-fPIC", "-shared", str(workdir / f"{name}.c"), "-o", str(so), "-lm"],
                   check=True)
    fn = ca.external(name, str(so))
    s0 = np.concatenate([sig.x0, law.c0, [0.0]])
    refs = sig.reference[:-1].T
    args = [s0, refs, sig.push.T, model.p, law.theta, np.array([LIMIT, np.radians(45.0)])]
    return lambda: fn(*args), fn, args


def _scipy(model, controller):
    d = controller.design
    E = reference_matrix(model)
    sig = SCENARIO.signals(model, controller.dt_s, d.trim.x)
    f = model.f

    def run():
        x = sig.x0.copy()
        z = 0.0
        xs = [x]
        for k in range(sig.t.size - 1):
            r = sig.reference[k]
            err = x - (d.trim.x + E @ r)
            u = float(np.clip(d.trim.u[0] - d.K_state[0] @ err - d.K_integral[0, 0] * z, -LIMIT, LIMIT))
            z += controller.dt_s * (d.C_int[0] @ err)
            sol = solve_ivp(lambda t, y: np.array(f(y, u)).ravel(), (0, controller.dt_s), x,
                            rtol=1e-8, atol=1e-10)
            x = sol.y[:, -1]
            xs.append(x)
        return np.array(xs)

    return run


def _python_control(model, controller):
    d = controller.design
    E = reference_matrix(model)
    f = model.f
    rate = SCENARIO.rate_rad_s
    t_on, t_off = SCENARIO.start_s, SCENARIO.start_s + SCENARIO.hold_s

    def reference(t):
        theta_dot = rate if t_on <= t < t_off else 0.0
        theta = rate * (min(max(t, t_on), t_off) - t_on)
        return np.array([theta, theta_dot])

    nx = model.nx

    def updfcn(t, s, u, params):
        x, z = s[:nx], s[nx]
        err = x - (d.trim.x + E @ reference(t))
        torque = float(np.clip(d.trim.u[0] - d.K_state[0] @ err - d.K_integral[0, 0] * z, -LIMIT, LIMIT))
        return np.concatenate([np.array(f(x, torque)).ravel(), [d.C_int[0] @ err]])

    sys = ct.nlsys(updfcn, None, states=nx + 1, inputs=0, outputs=nx + 1, name="ballbot")
    t = np.arange(0, SCENARIO.duration_s + 1e-9, 1e-3)
    x0 = np.zeros(nx + 1)

    def run():
        return ct.input_output_response(sys, t, 0, x0, solve_ivp_kwargs={"rtol": 1e-8, "atol": 1e-10})

    return run


def run(repeats: int = 20) -> dict:
    """Time the four implementations; medians and ratios against the C reference."""
    model, controller = _setup()
    build_start = time.perf_counter()
    reference_traj = simulate(model, controller, SCENARIO)
    build_s = time.perf_counter() - build_start
    with tempfile.TemporaryDirectory() as tmp:
        c_call, fn, args = _c_reference(model, controller, Path(tmp))
        S_ref = np.array(fn(*args)[0])
        agreement = float(np.max(np.abs(S_ref[: model.nx].T - reference_traj.x[1:])))
        timings = {
            "workbench": _time(lambda: simulate(model, controller, SCENARIO), repeats),
            "c_reference": _time(c_call, repeats),
        }
    slow_repeats = max(3, repeats // 10)
    scipy_run = _scipy(model, controller)
    timings["scipy_solve_ivp"] = _time(scipy_run, slow_repeats)
    scipy_x = scipy_run()
    pc_run = _python_control(model, controller)
    timings["python_control"] = _time(pc_run, slow_repeats)
    base = statistics.median(timings["c_reference"])
    rows = {}
    for name, values in timings.items():
        med = statistics.median(values)
        rows[name] = {
            "median_ms": 1e3 * med,
            "min_ms": 1e3 * min(values),
            "max_ms": 1e3 * max(values),
            "repeats": len(values),
            "ratio_to_baseline": med / base,
        }
    return {
        "benchmark": "closed_loop_10s",
        "baseline": "c_reference",
        "description": "one 10-s closed-loop run (planar, integral LQR, 3 rad/s step, 1 kHz RK4, 100 Hz ZOH)",
        "results": rows,
        "workbench_jit_build_s": build_s,
        "max_state_difference_workbench_vs_c": agreement,
        "max_state_difference_workbench_vs_scipy": float(np.max(np.abs(scipy_x - reference_traj.x))),
    }
