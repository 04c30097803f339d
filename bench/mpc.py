"""NMPC on one planar OCP: workbench RTI (in process and exported as C) vs workbench IPOPT vs
do-mpc vs TinyMPC, side by side.

OCP: planar ballbot at Table 3.2 with integral action (5 states), N = 50 steps of 20 ms, RK4 per
step, |u| ≤ 30 N m, soft |ψ| ≤ 20°, the same Q, R (soft Bryson design) and discrete-Riccati
terminal cost for all three. Closed loop: 3 s from a 10° tilt on the nonlinear plant (1 kHz RK4,
controller at 50 Hz). do-mpc gets the identical discrete-time model (the workbench's RK4 step as
its ``discrete`` dynamics) and the identical cost, bounds and soft constraint, solved by IPOPT.
Baseline: the workbench's IPOPT back end. The ``rti`` row is one compiled call per step; its
preparation and feedback phases (timed inside the C) and the rest of ``MpcController.step``
(Python, the foreign call, the C outside the phases) are reported separately; the
``rti_phases`` row is the same controller as the Python sequence of its compiled phases (and
likewise ``rti_sparse``, whose whole step with HPIPM is one compiled call too, and
``rti_sparse_phases``); the
exported C row is the same controller through ``workbench export`` (``-O2``, its time measured
inside the library).
TinyMPC solves the OCP linearized at upright with box bounds and one cached Riccati
factorization (less work per step; its tilt box is hard). Also: solve time of both fast back
ends (condensed ``rti``, sparse ``rti_sparse``) against the horizon N, with the steps that failed
their check.
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from workbench import planar_model
from workbench.control.bryson import BrysonMaxima, bryson_weights
from workbench.control.mpc import MpcConfig, build_mpc
from workbench.control.mpc.problem import stage_function, stage_linearization
from workbench.sim.protocol import Controller, StepInfo
from workbench.sim.closed_loop import simulate
from workbench.sim.scenarios import InitialTilt

MAXIMA = BrysonMaxima(theta_rad=10, pitch_deg=30, theta_dot_rad_s=50, pitch_rate_deg_s=60,
                      theta_int_rad_times_s=30)
SCENARIO = InitialTilt(pitch_deg=10, duration_s=3)
REPEATS = 3


def _closed_loop_cost(traj, design) -> float:
    x = traj.x[:-1]
    theta = traj.state("theta")[:-1]
    z = np.concatenate([[0.0], np.cumsum(theta[:-1]) * traj.dt_control_s])
    xa = np.column_stack([x, z])
    return float(np.sum(np.einsum("ki,ij,kj->k", xa, design.Q, xa) + design.R[0, 0] * traj.u[:, 0] ** 2))


class _DoMpcController(Controller):
    """do-mpc's MPC behind the workbench controller protocol (same integral state as ours)."""

    def __init__(self, model, reference_mpc):
        import do_mpc

        d = reference_mpc.design
        F = stage_function(model, reference_mpc.dt_s, d.integral, d.C_int)
        self.dt_s = reference_mpc.dt_s
        self.design = d
        self.trim = d.trim
        m = do_mpc.model.Model("discrete")
        x = m.set_variable("_x", "x", (5, 1))
        u = m.set_variable("_u", "u", (1, 1))
        m.set_rhs("x", F(x, u, model.p, np.zeros(2)))
        m.setup()
        psi = x[model.index("psi")]
        mpc = do_mpc.controller.MPC(m)
        mpc.settings.n_horizon = reference_mpc.config.steps
        mpc.settings.t_step = reference_mpc.dt_s
        mpc.settings.state_discretization = "discrete"
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes",
                                    "ipopt.tol": 1e-9}
        lterm = x.T @ d.Q @ x + d.R[0, 0] * u**2
        mpc.set_objective(lterm=lterm, mterm=x.T @ d.S @ x)
        mpc.set_rterm(u=0.0)
        mpc.bounds["lower", "_u", "u"] = -reference_mpc.problem.torque_limit_Nm
        mpc.bounds["upper", "_u", "u"] = reference_mpc.problem.torque_limit_Nm
        lim = math.radians(reference_mpc.config.tilt_limit_deg)
        mpc.set_nl_cons("tilt_up", psi, ub=lim, soft_constraint=True, penalty_term_cons=1e4)
        mpc.set_nl_cons("tilt_down", -psi, ub=lim, soft_constraint=True, penalty_term_cons=1e4)
        mpc.setup()
        self._mpc = mpc
        self._C = d.C_int

    def reset(self, x0):
        self._z = np.zeros(1)
        self._mpc.reset_history()
        self._mpc.x0 = np.concatenate([x0, self._z])
        self._mpc.set_initial_guess()

    def step(self, t, x, ref):
        start = time.perf_counter()
        u = np.array(self._mpc.make_step(np.concatenate([x, self._z]).reshape(-1, 1))).ravel()
        self._z = self._z + self.dt_s * (self._C @ x)
        solved = self._mpc.solver_stats.get("success", True)
        return u, StepInfo(bool(solved), str(self._mpc.solver_stats.get("return_status")),
                           time.perf_counter() - start, int(self._mpc.solver_stats.get("iter_count", 0)))


class _TinyMpcController(Controller):
    """TinyMPC (ADMM with one cached Riccati factorization) on the OCP linearized at upright:
    the discrete model of the workbench's RK4 step at the MPC period, the same Q, R, N, box
    torque bounds and the tilt box as hard state bounds (TinyMPC has no soft constraints)."""

    def __init__(self, model, reference_mpc):
        import tinympc

        pb = reference_mpc.problem
        d = reference_mpc.design
        lin = stage_linearization(model, reference_mpc.dt_s, d.integral, d.C_int)
        x_next, A, B = lin(np.concatenate([d.trim.x, [0.0]]), d.trim.u, model.p, np.zeros(2))
        self.dt_s = reference_mpc.dt_s
        self.design = d
        self.trim = d.trim
        self._C = d.C_int
        self._solver = tinympc.TinyMPC()
        n = A.shape[0]
        tilt = math.radians(pb.config.tilt_limit_deg)
        x_max = np.full((n, pb.N), 1e3)
        x_max[model.index("psi")] = tilt
        self._solver.setup(np.array(A), np.array(B), d.Q, d.R, pb.N, rho=1.0, verbose=False,
                           u_min=np.full((1, pb.N - 1), -pb.torque_limit_Nm),
                           u_max=np.full((1, pb.N - 1), pb.torque_limit_Nm),
                           x_min=-x_max, x_max=x_max, max_iter=100)

    def reset(self, x0):
        self._z = np.zeros(1)

    def step(self, t, x, ref):
        start = time.perf_counter()
        self._solver.set_x0(np.concatenate([x, self._z]))
        solution = self._solver.solve()
        u = np.asarray(solution["controls"], float).ravel()[:1]
        self._z = self._z + self.dt_s * (self._C @ x)
        return u, StepInfo(True, "ok", time.perf_counter() - start, 0)


def _row(times_ms: list[float], base_median: float, cost: float, base_cost: float) -> dict:
    return {
        "median_ms": statistics.median(times_ms), "min_ms": min(times_ms), "max_ms": max(times_ms),
        "repeats": len(times_ms), "ratio_to_baseline": statistics.median(times_ms) / base_median,
        "closed_loop_cost_ratio": cost / base_cost,
    }


def run() -> dict:
    """Per-step solve times of the three back ends and RTI scaling with the horizon."""
    model = planar_model()
    Q, R = bryson_weights(model, MAXIMA, integral=True)
    results, costs, times = {}, {}, {}
    controllers = {
        "workbench_rti": build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti", horizon_s=1.0)),
        # The same rti controller as the Python sequence of its compiled phases (the fast path
        # before the whole step was one compiled call; the reference it is tested against).
        "workbench_rti_phases": build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti", horizon_s=1.0),
                                          whole_step=False),
        "workbench_rti_sparse": build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti_sparse", horizon_s=1.0)),
        # Likewise for rti_sparse: its Python sequence of two compiled phases around HPIPM.
        "workbench_rti_sparse_phases": build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti_sparse", horizon_s=1.0),
                                                 whole_step=False),
        "workbench_ipopt": build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="ipopt", horizon_s=1.0)),
    }
    try:
        controllers["do_mpc"] = _DoMpcController(model, controllers["workbench_ipopt"])
    except ImportError:
        pass  # do-mpc is a bench extra; without it the row is missing, and says so below
    try:
        controllers["tinympc_linear"] = _TinyMpcController(model, controllers["workbench_rti"])
    except ImportError:
        pass  # likewise (pip install --no-deps tinympc: its wheel's resolver pins numpy < 2)
    exported = _exported_rti(controllers["workbench_rti"])
    if exported is not None:
        controllers["workbench_rti_exported_c"] = exported
    phases = {}
    for name, controller in controllers.items():
        # The shared 2-core machines are noisy for seconds at a time: each row is the run with
        # the smallest median of REPEATS (the runs are deterministic: the same numbers each time).
        runs = [simulate(model, controller, SCENARIO) for _ in range(REPEATS)]
        traj = min(runs, key=lambda run: statistics.median(i.solve_time_s for i in run.step_info))
        times[name] = [1e3 * i.solve_time_s for i in traj.step_info]
        costs[name] = _closed_loop_cost(traj, controllers["workbench_ipopt"].design)
        if name == "workbench_rti_sparse":
            phases["rti_sparse_preparation_median_ms"] = statistics.median(
                1e3 * i.preparation_time_s for i in traj.step_info)
            phases["rti_sparse_feedback_median_ms"] = statistics.median(
                1e3 * i.feedback_time_s for i in traj.step_info)
            phases["rti_sparse_python_overhead_median_us"] = 1e3 * statistics.median(
                1e3 * (i.solve_time_s - i.preparation_time_s - i.feedback_time_s)
                for i in traj.step_info)
            phases["rti_sparse_max_over_median"] = max(times[name]) / statistics.median(times[name])
        if name == "workbench_rti":
            prep = [1e3 * i.preparation_time_s for i in traj.step_info]
            feedback = [1e3 * i.feedback_time_s for i in traj.step_info]
            python = [1e3 * (i.solve_time_s - i.preparation_time_s - i.feedback_time_s)
                      for i in traj.step_info]
            phases |= {"rti_preparation_median_ms": statistics.median(prep),
                       "rti_feedback_median_ms": statistics.median(feedback),
                       # Python, the foreign call and the C outside the two timed phases.
                       "rti_python_overhead_median_us": 1e3 * statistics.median(python),
                       "rti_max_over_median": max(times[name]) / statistics.median(times[name]),
                       # The cold start, done when the run starts (the first step's
                       # initialization; the step itself only applies it).
                       "rti_first_step_prepared_ms": 1e3 * traj.step_info[0].initialization_time_s}
    base = statistics.median(times["workbench_ipopt"])
    for name in controllers:
        results[name] = _row(times[name], base, costs[name], costs["workbench_ipopt"])
    if "do_mpc" in times:
        for name in ("workbench_rti", "workbench_rti_phases", "workbench_rti_exported_c"):
            if name in times:
                phases[f"do_mpc_over_{name}"] = (statistics.median(times["do_mpc"])
                                                 / statistics.median(times[name]))
    scaling = {}
    for backend in ("rti", "rti_sparse"):
        for n in (25, 50, 100, 200):
            mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(horizon_s=n * 0.02, backend=backend))
            runs = [simulate(model, mpc, InitialTilt(pitch_deg=10, duration_s=2))
                    for _ in range(REPEATS)]
            medians = [statistics.median(1e3 * i.solve_time_s for i in run.step_info) for run in runs]
            traj = runs[int(np.argmin(medians))]
            scaling[f"{backend}_N{n}_median_ms"] = min(medians)
            # A fast step that failed its KKT check and fell back is no result: count them.
            scaling[f"{backend}_N{n}_failed_steps"] = sum(not i.success for i in traj.step_info)
        scaling[f"{backend}_N200_over_N25"] = (scaling[f"{backend}_N200_median_ms"]
                                               / scaling[f"{backend}_N25_median_ms"])
    return {
        "benchmark": "nmpc_planar_N50",
        "baseline": "workbench_ipopt",
        "description": "NMPC step time, planar OCP N = 50, dt = 20 ms, |u| <= 30 N m, 3 s closed loop from 10°"
                       + ("" if "do_mpc" in controllers else " (do-mpc not installed: pip install '.[bench]')"),
        "results": results,
        **phases,
        **scaling,
    }


def _exported_rti(mpc):
    """The same rti controller exported as C, built and called through its timing shim (the
    step time is measured inside the library); None without a C compiler."""
    import shutil
    import tempfile
    from pathlib import Path

    from workbench.export.library import BuildError, LibraryController, build_library, write_library
    from workbench.export.mpc_c import MPC_STATUS_BITS, mpc_c_library

    if shutil.which("cc") is None or shutil.which("make") is None:
        return None
    folder = Path(tempfile.mkdtemp(prefix="bench-rti-c-"))
    try:
        write_library(mpc_c_library(mpc.model, mpc.problem, name="bench"), folder)
        build_library(folder)
    except BuildError:
        return None
    # Its StepInfo carries the step's own time, measured inside the library.
    return LibraryController(folder, mpc.dt_s, mpc.trim, failure_bits=MPC_STATUS_BITS["qp_failed"])
