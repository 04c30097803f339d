"""Disk per case and peak resident memory of large sweeps with the default trajectory policy.

The sweep is the 10 000-case benchmark's (re-designed LQR + 10-s nonlinear run per case,
Latin hypercube over mass, COM height and slope), run with the default ``execution`` settings
(``trajectories: report``, ``tables: auto``) for 10 000 and 100 000 cases, each in a fresh
process on one worker (the batch uses both cores through threads), so the process's own peak
resident set is the run's. Disk is everything under the study's results folder after the run,
resume data included. Baseline: the 10 000-case run; the ratio is the 100 000-case run's
against it (1.0 = no growth with the case count).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

from bench.sweep import _study

_CHILD = """
import json, resource, sys, time


def peak_MB():
    # VmHWM: this process's own peak. ru_maxrss would keep the peak of the process it was
    # forked from (the bench), which Linux carries across exec.
    try:
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


from pathlib import Path
from workbench.study.loader import validate_study_dict
from workbench.study.runner import run_study
study = json.loads(sys.argv[1])
start = time.perf_counter()
summary = run_study(validate_study_dict(study), Path(sys.argv[2]), progress=False)
wall = time.perf_counter() - start
files = [f for f in summary.out_dir.rglob("*") if f.is_file()]
print(json.dumps({"wall_s": wall, "cases": summary.cases, "failed": summary.failed,
                  "bytes": sum(f.stat().st_size for f in files),
                  "trajectories_bytes": sum(f.stat().st_size for f in files
                                            if f.name == "trajectories.npz"),
                  "peak_rss_MB": peak_MB()}))
"""


def measure(n_cases: int) -> dict:
    """One run of ``n_cases`` in a fresh process: wall time, bytes written, peak RSS."""
    study = _study(n_cases, 1)
    study["name"] = f"bench_disk_{n_cases}"
    del study["execution"]["trajectories"]  # the default policy
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(study), tmp],
                              capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run(sizes: tuple[int, ...] = (10_000, 100_000)) -> dict:
    """Disk per case and peak memory per sweep size."""
    runs = {n: measure(n) for n in sizes}
    base = runs[sizes[0]]
    results = {}
    extras = {}
    for n, r in runs.items():
        per_case = r["bytes"] / r["cases"]
        results[f"cases_{n}"] = {"median_ms": 1e3 * r["wall_s"] / r["cases"],
                                 "min_ms": 1e3 * r["wall_s"] / r["cases"],
                                 "max_ms": 1e3 * r["wall_s"] / r["cases"], "repeats": 1,
                                 "ratio_to_baseline": r["peak_rss_MB"] / base["peak_rss_MB"]}
        extras[f"bytes_per_case_{n}"] = per_case
        extras[f"peak_rss_MB_{n}"] = r["peak_rss_MB"]
        extras[f"trajectories_MB_{n}"] = r["trajectories_bytes"] / 1e6
        extras[f"failed_{n}"] = r["failed"]
    return {
        "benchmark": "results_scale",
        "baseline": f"cases_{sizes[0]} (peak resident memory)",
        "description": "default trajectory policy on the 10-s LQR sweep, one process: time per "
                       "case in the time columns; ratio = peak resident memory against the "
                       "smallest sweep; bytes per case = everything written, resume data included",
        "results": results,
        **extras,
    }


if __name__ == "__main__":
    print(json.dumps(run(tuple(int(a) for a in sys.argv[1:]) or (10_000, 100_000)), indent=2))
