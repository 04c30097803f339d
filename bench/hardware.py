"""The sweep with the robot's hardware in the loop against the ideal loop, per case.

The same 1 000-case Latin-hypercube sweep as ``sweep`` (LQR re-designed per case, 10-s run at
1 kHz, 1 worker) three ways: ideal (exact state, flat torque limit, no delay: the baseline),
with a motor drive + 2 ms delay, and with the motor, the delay, an IMU at 500 Hz with encoders
and a steady-state Kalman filter (designed per case). Target (issue 14): the full hardware loop
within 2× the ideal loop per case. Time per case includes design, simulation, metrics and
writing the table (what a user waits for).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from workbench.study.loader import validate_study_dict
from workbench.study.runner import run_study

_MOTOR = {"torque_constant_Nm_A": 0.07, "resistance_ohm": 0.2, "current_limit_A": 25,
          "rotor_inertia_kgm2": 5e-5, "supply_voltage_V": 24, "gear_ratio": 30}


def _study(n: int, variant: str) -> dict:
    study = {
        "name": f"bench_hardware_{variant}_{n}",
        "model": {"kind": "planar"},
        "controllers": {"lqr": {"kind": "lqr", "integral": True}},
        "scenarios": [{"kind": "initial_tilt", "pitch_deg": 3, "duration_s": 10}],
        "sweep": {"lhs": {"n": n, "seed": 1, "ranges": {
            "model.params.body_mass": [30, 120], "model.params.com_height": [0.3, 1.5],
            "model.slope_deg": [-8, 8]}}},
        "execution": {"workers": 1, "chunk_size": 250, "trajectories": "none"},
    }
    if variant in ("drive", "full"):
        study["model"]["drive"] = dict(_MOTOR)
        study["timing"] = {"computation_delay_s": 0.002}
    if variant == "full":
        study["sensors"] = {"imu": {"rate_hz": 500, "gyro_bias_rad_s": 0.002}}
        study["estimator"] = {"kind": "kalman", "form": "steady_state"}
    return study


def _per_case(n: int, variant: str) -> tuple[float, int]:
    config = validate_study_dict(_study(n, variant))
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        summary = run_study(config, Path(tmp), progress=False)
        wall = time.perf_counter() - start
    return wall / n, summary.failed


def _row(per_case_s: list[float], baseline_s: float) -> dict:
    ms = sorted(1e3 * v for v in per_case_s)
    median = float(ms[len(ms) // 2])
    return {"median_ms": median, "min_ms": ms[0], "max_ms": ms[-1], "repeats": len(ms),
            "ratio_to_baseline": median / (1e3 * baseline_s)}


def run(n_cases: int = 1_000, rounds: int = 3) -> dict:
    """Time per case of the ideal, drive+delay and full hardware sweeps (compile included),
    ``rounds`` times interleaved (the machine's drift then hits every variant alike); ratios of
    the medians."""
    times: dict[str, list[float]] = {"ideal": [], "drive": [], "full": []}
    failed = 0
    for _ in range(rounds):
        for variant in times:
            per_case, failures = _per_case(n_cases, variant)
            times[variant].append(per_case)
            failed = max(failed, failures)
    ideal = sorted(times["ideal"])[rounds // 2]
    return {
        "benchmark": "hardware_loop",
        "baseline": "ideal loop (time per case)",
        "description": f"{n_cases}-case sweep, 1 worker, {rounds} interleaved rounds: ideal loop; "
                       "motor + 2 ms delay; motor + delay + IMU 500 Hz + encoders + steady-state "
                       "Kalman filter",
        "results": {"ideal": _row(times["ideal"], ideal), "drive_delay": _row(times["drive"], ideal),
                    "drive_delay_sensors_kalman": _row(times["full"], ideal)},
        "failed_cases": failed,
        "target_ratio": 2.0,
    }
