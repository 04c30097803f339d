"""Running a chunk of cases (one vectorized closed-loop call). Pure: no I/O, picklable inputs.

This is the unit of work the executors ship to processes or Dask workers.
"""

from __future__ import annotations

import dataclasses
import math
import time
import traceback

import numpy as np

from workbench.control.lqr import spectral_margin
from workbench.sim.closed_loop import simulate_batch
from workbench.sim.metrics import METRIC_NAMES, metrics
from workbench.models.spatial import torque_map
from workbench.sim.scenarios import scenario_from_dict
from workbench.study.build import build_model, design_controller, sim_options

__all__ = ["run_chunk"]


def _nan_metrics() -> dict:
    return {name: (math.nan if name != "fell" else None) for name in METRIC_NAMES}


def run_chunk(cases: list[dict], *, keep_trajectories: bool = True, pad_to: int | None = None,
              threads: int = 2) -> dict:
    """Run cases that share one group key.

    Parameters
    ----------
    cases : list of dict
        ``{"case_id", "index", "point", "controller", "resolved"}`` entries.
    keep_trajectories : bool
        Return sampled trajectories (float32) as well as the metric rows.
    pad_to : int, optional
        Pad the batch to this many cases by repeating the first, so that every chunk of a study
        re-uses one compiled loop size.
    threads : int
        Threads for the batch inside this process (1 when worker processes share the cores).

    Returns
    -------
    dict
        ``{"rows": [...], "trajectories": {case_id: {name: array}}, "wall_s": float}``; a case
        whose design or run fails gets a row with its ``error`` text, never an exception.
    """
    start = time.perf_counter()
    rows, trajectories = [], {}
    runnable = []  # (case, model, build)
    for case in cases:
        resolved = case["resolved"]
        row = {"case_id": case["case_id"], "index": case["index"], **case["point"],
               "controller": case["controller"], "controller_kind": resolved["controller"]["kind"],
               "scenario": "", "scenario_kind": "", "error": ""}
        try:
            model = build_model(resolved["model"])
            # design_at: nominal designs at the study's own model and runs that gain on this one.
            design_model = build_model(resolved["design_model"]) if "design_model" in resolved else model
            build = design_controller(design_model, resolved["controller"], resolved["model"]["torque_limit_Nm"])
            row.update(build.info)
            if design_model is not model and build.design is not None:
                # The fixed gain judged at this plant's own equilibrium.
                row.update(cl_max_real_pole=-spectral_margin(model, build.design))
            if resolved["scenario"] is not None:
                runnable.append((case, model, build, row))
            else:
                row.update(_nan_metrics())
        except Exception as err:  # noqa: BLE001 - failures are data
            row.update(_nan_metrics())
            row.update(cl_max_real_pole=math.nan, gain="", error=_short(err))
        rows.append(row)
    if runnable:
        first = runnable[0][0]["resolved"]
        scenario = scenario_from_dict(first["scenario"])
        options = dataclasses.replace(sim_options(first), batch_threads=threads)
        models = [m for _, m, _, _ in runnable]
        controllers = [b.controller for _, _, b, _ in runnable]
        compiled = all(callable(getattr(c, "compiled_law", None)) for c in controllers)
        # Padding only pays for compiled loops (one loop size per study); Python-loop
        # controllers (MPC) would simply run the copies.
        if compiled and pad_to is not None and len(models) < pad_to:
            extra = pad_to - len(models)
            models += [models[0]] * extra
            controllers += [controllers[0]] * extra
        try:
            trajs = simulate_batch(models, controllers, scenario, options)
        except Exception as err:  # noqa: BLE001 - a failed batch is recorded per case
            for _, _, _, row in runnable:
                row.update(_nan_metrics(), error=_short(err))
        else:
            if first["model"]["kind"] == "spatial" and first["model"]["compare_planar"]:
                _compare_with_planar(runnable, trajs, scenario, options)
            for (case, _, _, row), traj in zip(runnable, trajs):
                row.update(metrics(traj).as_dict(), scenario=traj.scenario, scenario_kind=scenario.kind)
                if keep_trajectories:
                    trajectories[case["case_id"]] = {
                        "t": traj.t.astype(np.float32),
                        "x": traj.x.astype(np.float32),
                        "u": traj.u.astype(np.float32),
                        "u_cmd": traj.u_cmd.astype(np.float32),
                        "theta_dot_ref": traj.theta_dot_ref.astype(np.float32),
                        # Per-step solve times of optimizing controllers, for the reports.
                        **({"solve_time_s": np.array([i.solve_time_s for i in traj.step_info], np.float32)}
                           if traj.step_info else {}),
                    }
    return {"rows": rows, "trajectories": trajectories, "wall_s": time.perf_counter() - start}


def _compare_with_planar(runnable, trajs, scenario, options) -> None:
    """Run each 3-D case's planar twin (same parameters, slope, controller spec, scenario) and
    record how far the planar prediction is from the 3-D robot.

    ``planar_tilt_error_deg``: max over time of √((ψy − ψ_planar)² + ψx²) — the planar model
    predicts the pitch in the direction of travel and no roll. ``planar_torque_error_Nm``: max
    over time of |u_xz − u_planar|, u_xz the 3-D wheel torques' planar-equivalent torque about the
    body's pitch axis (``torque_map``).
    """
    twins, controllers, keep = [], [], []
    for i, (case, _, _, row) in enumerate(runnable):
        spec = dict(case["resolved"]["model"], kind="planar", compare_planar=False)
        try:
            twin = build_model(spec)
            build = design_controller(twin, case["resolved"]["controller"], spec["torque_limit_Nm"])
        except Exception as err:  # noqa: BLE001 - the comparison is data too
            row.update(planar_tilt_error_deg=math.nan, planar_torque_error_Nm=math.nan,
                       error=f"planar twin: {_short(err)}")
            continue
        twins.append(twin)
        controllers.append(build.controller)
        keep.append(i)
    if not twins:
        return
    planar_runs = simulate_batch(twins, controllers, scenario, options)
    for i, planar in zip(keep, planar_runs):
        (case, model, _, row), traj = runnable[i], trajs[i]
        pitch_error = traj.state("psi_y") - planar.state("psi")
        tilt_error = np.sqrt(pitch_error**2 + traj.state("psi_x") ** 2)
        u_xz = traj.u_cmd @ torque_map(model.params)[1]
        row.update(
            planar_tilt_error_deg=float(np.degrees(np.max(tilt_error))),
            planar_torque_error_Nm=float(np.max(np.abs(u_xz - planar.u_cmd[:, 0]))),
            planar_fell=planar.fell,
        )


def _short(err: Exception) -> str:
    text = f"{type(err).__name__}: {err}".splitlines()[0]
    if not str(err):
        text += " " + traceback.format_exc(limit=1).splitlines()[-1]
    return text[:300]
