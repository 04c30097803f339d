"""Shared pieces of the reliability tests: small studies, the console script, table comparison."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
from pathlib import Path

import pandas as pd

REPO = Path(__file__).resolve().parents[2]

# Columns that hold wall-clock measurements, not results: the MPC's per-step solve times
# (time.perf_counter around each solve; NaN for compiled LQR loops, which time no single step).
# Every other column of cases.csv is a function of the case's resolved configuration.
WALL_CLOCK_COLUMNS = ("solve_time_median_ms", "solve_time_max_ms")


def sweep_study(name: str, masses: int, *, duration_s: float = 3.0, chunk_size: int = 2,
                extra: str = "") -> str:
    """An LQR study of ``masses`` body masses × 2 controllers × 2 scenarios (compiled loops)."""
    values = ", ".join(f"{40 + 40 * i / max(masses - 1, 1):.6g}" for i in range(masses))
    return f"""
name: {name}
model: {{kind: planar}}
controllers:
  soft: {{kind: lqr, integral: true, bryson: {{pitch_deg: 30, theta_rad: 10, theta_dot_rad_s: 50, pitch_rate_deg_s: 60, theta_int_rad_times_s: 30}}}}
  stiff: {{kind: lqr, integral: true}}
scenarios:
  - {{kind: initial_tilt, pitch_deg: 3, duration_s: {duration_s}}}
  - {{kind: push, duration_s: {duration_s}, push_s: 0.3}}
sweep:
  grid: {{model.params.body_mass: [{values}]}}
execution: {{chunk_size: {chunk_size}}}
{extra}"""


def console() -> list[str]:
    """The installed ``workbench`` script (or ``python -m workbench.cli``)."""
    script = Path(sys.executable).with_name("workbench")
    return [str(script)] if script.exists() else [sys.executable, "-m", "workbench.cli"]


def environment(tmp: Path) -> dict:
    """Subprocess environment: JIT build folders of killed runs land under ``tmp``, and the
    compiled-code cache is a fresh one there (so that the run compiles: an interrupt or a kill
    during a build is what these tests are about)."""
    tmp.mkdir(parents=True, exist_ok=True)
    return {**os.environ, "TMPDIR": str(tmp), "WORKBENCH_JIT_CACHE": str(tmp / "jit-cache")}


def start_run(study: Path, out: Path, tmp: Path, *extra: str, log: Path | None = None) -> subprocess.Popen:
    """``workbench run STUDY --out OUT --quiet`` in its own process group."""
    handle = open(log, "w") if log is not None else subprocess.DEVNULL
    try:
        return subprocess.Popen(console() + ["run", str(study), "--out", str(out), "--quiet", *extra],
                                cwd=REPO, stdout=handle, stderr=subprocess.STDOUT,
                                env=environment(tmp), start_new_session=True)
    finally:
        if log is not None:
            handle.close()


def kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL a run and anything it started (pool workers), then reap it."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


def deterministic_csv(path: Path) -> str:
    """``cases.csv`` as text without the wall-clock columns (byte-exact otherwise)."""
    text = Path(path).read_text()
    table = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False)
    present = [c for c in WALL_CLOCK_COLUMNS if c in table.columns]
    if not present:
        return text
    return table.drop(columns=present).to_csv(index=False)
