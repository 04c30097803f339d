"""3-D model: cost of one compiled dynamics evaluation, and the 3-D NMPC step time.

- dynamics: ``f(x, u)`` of the 3-D model mapped over 10 000 random states in one call, CasADi's
  virtual machine against the same map JIT-compiled to C; per evaluation.
- NMPC: the RTI back ends (condensed and sparse) on the 3-D model (10 states + 3 integrals, 3 wheel torques ≤ 30 N m,
  N = 40, dt = 20 ms) through a turn at speed; per step, and the one-off build (compilation) time;
  each also as the Python sequence of its compiled phases (``rti_phases``, ``rti_sparse_phases``);
  the sparse step also with its stages linearized on two threads (``rti_sparse_2threads``), and
  the share of its QPs that the Riccati shortcut answered (no bound active). The three compiled
  steps run in three alternating rounds; each row is the fastest round's, and every round's
  medians and in-round ratios are listed.
  Baseline for the NMPC row: the planar RTI at N = 50 in the same run.
"""

from __future__ import annotations

import statistics
import time

import casadi as ca
import numpy as np

from workbench import planar_model, spatial_model
from workbench.control.bryson import BrysonMaxima, bryson_weights
from workbench.control.mpc import MpcConfig, build_mpc
from workbench.control.mpc.controller import MpcController
from workbench.sim.closed_loop import simulate
from workbench.numerics.jit import compile_function
from workbench.sim.scenarios import InitialTilt, TurnAtSpeed

SOFT = BrysonMaxima(theta_rad=10, pitch_deg=30, theta_dot_rad_s=50, pitch_rate_deg_s=60,
                    theta_int_rad_times_s=30)


def _per_eval_us(fn: ca.Function, args, n: int, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - start)
    return 1e6 * statistics.median(times) / n


def run() -> dict:
    model = spatial_model()
    n = 10_000
    rng = np.random.default_rng(0)
    X = rng.normal(size=(model.nx, n)) * 0.2
    U = rng.normal(size=(model.nu, n))
    x = ca.MX.sym("x", model.nx, n)
    u = ca.MX.sym("u", model.nu, n)
    mapped = model.f_p.map(n)
    vm = ca.Function("f_vm", [x, u], [mapped(x, u, ca.DM(model.p))])
    jit = compile_function(ca.Function("f_jit", [x, u], [mapped(x, u, ca.DM(model.p))]), "jit")
    vm_us = _per_eval_us(vm, (X, U), n)
    jit_us = _per_eval_us(jit, (X, U), n)

    Q, R = bryson_weights(model, SOFT, integral=True)
    start = time.perf_counter()
    mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(horizon_s=0.8, dt_s=0.02))
    build_s = time.perf_counter() - start
    turn = TurnAtSpeed(rate_rad_s=3, yaw_rate_deg_s=45)
    # The same controller as the Python sequence of its compiled phases (what rti was before its
    # step became one compiled call): the reference the whole step's speed-up is measured on.
    phases = MpcController(mpc.problem, whole_step=False)
    traj_phases = simulate(model, phases, turn)
    phase_steps = [1e3 * i.solve_time_s for i in traj_phases.step_info]
    sparse = build_mpc(model, Q=Q, R=R, config=MpcConfig(horizon_s=0.8, dt_s=0.02, backend="rti_sparse"))
    # The same step with the stages linearized on both cores (OpenMP).
    threaded = build_mpc(model, Q=Q, R=R, config=MpcConfig(horizon_s=0.8, dt_s=0.02, backend="rti_sparse"),
                         threads=2)
    # Three rounds of the three compiled steps side by side: the shared machine is noisy for
    # seconds at a time, and the second core, which the threads need, is not always free. Each
    # row is the fastest round's run by median; every round's medians are reported too.
    rounds = []
    for _ in range(3):
        rounds.append({name: simulate(model, controller, turn)
                       for name, controller in (("rti", mpc), ("sparse", sparse), ("threaded", threaded))})

    def fastest(name):
        return min((r[name] for r in rounds),
                   key=lambda traj: statistics.median(i.solve_time_s for i in traj.step_info))

    def medians(name):
        return [1e3 * statistics.median(i.solve_time_s for i in r[name].step_info) for r in rounds]

    def rounded(values):
        return [float(f"{v:.3g}") for v in values]

    traj, traj_sparse, traj_threaded = fastest("rti"), fastest("sparse"), fastest("threaded")
    steps = [1e3 * i.solve_time_s for i in traj.step_info]
    sparse_steps = [1e3 * i.solve_time_s for i in traj_sparse.step_info]
    threaded_steps = [1e3 * i.solve_time_s for i in traj_threaded.step_info]
    sparse_phases = MpcController(sparse.problem, whole_step=False)
    traj_sparse_phases = simulate(model, sparse_phases, turn)
    sparse_phase_steps = [1e3 * i.solve_time_s for i in traj_sparse_phases.step_info]
    planar = planar_model()
    Qp, Rp = bryson_weights(planar, SOFT, integral=True)
    base = simulate(planar, build_mpc(planar, Q=Qp, R=Rp), InitialTilt(pitch_deg=10, duration_s=3))
    base_steps = [1e3 * i.solve_time_s for i in base.step_info]
    b = statistics.median(base_steps)
    return {
        "benchmark": "spatial",
        "baseline": "planar RTI N = 50 (per step)",
        "description": "3-D dynamics evaluation and 3-D NMPC (RTI, N = 40, 13 states, 3 inputs), turn at speed",
        "results": {
            "nmpc_3d_rti_N40": {"median_ms": statistics.median(steps), "min_ms": min(steps),
                                "max_ms": max(steps), "repeats": len(steps),
                                "ratio_to_baseline": statistics.median(steps) / b},
            "nmpc_3d_rti_phases_N40": {"median_ms": statistics.median(phase_steps),
                                       "min_ms": min(phase_steps), "max_ms": max(phase_steps),
                                       "repeats": len(phase_steps),
                                       "ratio_to_baseline": statistics.median(phase_steps) / b},
            "nmpc_3d_rti_sparse_N40": {"median_ms": statistics.median(sparse_steps),
                                       "min_ms": min(sparse_steps), "max_ms": max(sparse_steps),
                                       "repeats": len(sparse_steps),
                                       "ratio_to_baseline": statistics.median(sparse_steps) / b},
            "nmpc_3d_rti_sparse_2threads_N40": {
                "median_ms": statistics.median(threaded_steps), "min_ms": min(threaded_steps),
                "max_ms": max(threaded_steps), "repeats": len(threaded_steps),
                "ratio_to_baseline": statistics.median(threaded_steps) / b},
            "nmpc_3d_rti_sparse_phases_N40": {
                "median_ms": statistics.median(sparse_phase_steps), "min_ms": min(sparse_phase_steps),
                "max_ms": max(sparse_phase_steps), "repeats": len(sparse_phase_steps),
                "ratio_to_baseline": statistics.median(sparse_phase_steps) / b},
            "nmpc_planar_rti_N50": {"median_ms": b, "min_ms": min(base_steps), "max_ms": max(base_steps),
                                    "repeats": len(base_steps), "ratio_to_baseline": 1.0},
        },
        "dynamics_eval_vm_us": vm_us,
        "dynamics_eval_jit_us": jit_us,
        "nmpc_3d_build_s": build_s,
        "nmpc_3d_whole_step_over_phases": statistics.median(steps) / statistics.median(phase_steps),
        "nmpc_3d_preparation_median_ms": statistics.median(1e3 * i.preparation_time_s
                                                           for i in traj.step_info),
        "nmpc_3d_feedback_median_ms": statistics.median(1e3 * i.feedback_time_s
                                                        for i in traj.step_info),
        "nmpc_3d_whole_step_equals_phases": float(np.array_equal(traj.u, traj_phases.u)),
        "nmpc_3d_fell": float(traj.fell),
        "nmpc_3d_failed_steps": float(sum(not i.success for i in traj.step_info)),
        "nmpc_3d_sparse_preparation_median_ms": statistics.median(
            1e3 * i.preparation_time_s for i in traj_sparse.step_info),
        "nmpc_3d_sparse_feedback_median_ms": statistics.median(
            1e3 * i.feedback_time_s for i in traj_sparse.step_info),
        "nmpc_3d_sparse_failed_steps": float(sum(not i.success for i in traj_sparse.step_info)),
        "nmpc_3d_sparse_whole_step_over_phases": (statistics.median(sparse_steps)
                                                  / statistics.median(sparse_phase_steps)),
        # The heading frame's product rounds differently in C and NumPy (about 1e-14 N m).
        "nmpc_3d_sparse_whole_step_minus_phases_Nm": float(
            np.max(np.abs(traj_sparse.u - traj_sparse_phases.u))),
        "nmpc_3d_max_torque_difference_Nm": float(np.max(np.abs(traj.u - traj_sparse.u))),
        # QPs the Riccati shortcut answered, of all the sparse run's QPs (one per SQP iteration).
        "nmpc_3d_sparse_shortcut_share": sum(i.qp_shortcuts for i in traj_sparse.step_info) / sum(
            i.iterations for i in traj_sparse.step_info),
        "nmpc_3d_sparse_2threads_preparation_median_ms": statistics.median(
            1e3 * i.preparation_time_s for i in traj_threaded.step_info),
        "nmpc_3d_sparse_2threads_feedback_median_ms": statistics.median(
            1e3 * i.feedback_time_s for i in traj_threaded.step_info),
        "nmpc_3d_sparse_2threads_equals_one": float(np.array_equal(traj_sparse.u, traj_threaded.u)),
        "nmpc_3d_sparse_2threads_over_rti": statistics.median(threaded_steps) / statistics.median(steps),
        "nmpc_3d_sparse_over_rti": statistics.median(sparse_steps) / statistics.median(steps),
        "nmpc_3d_rti_round_medians_ms": rounded(medians("rti")),
        "nmpc_3d_sparse_round_medians_ms": rounded(medians("sparse")),
        "nmpc_3d_sparse_2threads_round_medians_ms": rounded(medians("threaded")),
        # each round's ratios, within the round
        "nmpc_3d_sparse_2threads_over_rti_rounds": rounded(
            t / r for t, r in zip(medians("threaded"), medians("rti"))),
        "nmpc_3d_sparse_over_rti_rounds": rounded(
            t / r for t, r in zip(medians("sparse"), medians("rti"))),
    }

