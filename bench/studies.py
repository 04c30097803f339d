"""Wall time of every shipped study (``studies/*.yaml``), as a user runs it.

Each study runs as ``workbench run STUDY --out TMP --fresh --quiet`` in its own process, into a
temporary folder (the committed ``results/`` are never touched): the time from process start to
exit, so imports, cases, limits and the report are all included. The run's own figure (its
manifest's ``wall_time_s``: cases and limits, without start-up and report) is kept too.

Baseline: the wall time in the committed ``results/<study>/manifest.json`` (the same figure as the
run's own), so the ratio says whether a study got slower than when its results were committed; on
a different machine it is only indicative. A study that fails or times out is recorded with its
exit status and the last line of its output; the others still run.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
_SUMMARY = re.compile(r"^(?P<name>\S+): (?P<cases>\d+) cases .*?, (?P<limits>\d+) limits, "
                      r"(?P<wall>[0-9.]+) s -> ", re.M)


def _command() -> list[str]:
    script = Path(sys.executable).with_name("workbench")
    return [str(script)] if script.exists() else [sys.executable, "-m", "workbench.cli"]


def _committed_wall(name: str) -> float | None:
    try:
        manifest = json.loads((REPO / "results" / name / "manifest.json").read_text())
        return float(manifest["wall_time_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def time_study(path: Path, out: Path, timeout_s: float) -> dict:
    """Run one study in a subprocess; its wall times and outcome (never raises)."""
    start = time.perf_counter()
    try:
        proc = subprocess.run(_command() + ["run", str(path), "--out", str(out), "--fresh", "--quiet"],
                              cwd=REPO, capture_output=True, text=True, timeout=timeout_s)
        code, text = proc.returncode, proc.stdout + proc.stderr
    except subprocess.TimeoutExpired as err:
        code, text = None, f"timed out after {timeout_s:g} s " + str(err.stdout or "")
    except OSError as err:
        code, text = None, f"could not start: {err}"
    wall = time.perf_counter() - start
    match = _SUMMARY.search(text or "")
    lines = (text or "").strip().splitlines()
    run_wall = float(match["wall"]) if match else None
    if match:
        try:  # the manifest has the full precision of the summary line's figure
            run_wall = float(json.loads((out / match["name"] / "manifest.json").read_text())["wall_time_s"])
        except (OSError, ValueError, KeyError, TypeError):
            pass
    return {
        "study": path.stem,
        "exit_code": code,
        "wall_s": wall,
        "run_wall_s": run_wall,
        "cases": int(match["cases"]) if match else None,
        "limits": int(match["limits"]) if match else None,
        "name": match["name"] if match else None,
        "message": lines[-1][:300] if lines else "",
    }


def run(names: list[str] | None = None, timeout_s: float = 1800.0) -> dict:
    """Time every study in ``studies/*.yaml`` (or those whose file stem is in ``names``)."""
    paths = sorted((REPO / "studies").glob("*.yaml"))
    if names is not None:
        paths = [p for p in paths if p.stem in names]
    records = []
    with tempfile.TemporaryDirectory(prefix="bench-studies-") as tmp:
        for path in paths:
            records.append(time_study(path, Path(tmp), timeout_s))
    results = {}
    for r in records:
        ok = r["exit_code"] == 0
        committed = _committed_wall(r["name"] or r["study"])
        ms = 1e3 * r["wall_s"]
        ratio = (r["run_wall_s"] / committed) if ok and committed and r["run_wall_s"] else float("nan")
        results[r["study"] if ok else f"{r['study']} (FAILED: exit {r['exit_code']})"] = {
            "median_ms": ms, "min_ms": ms, "max_ms": ms, "repeats": 1, "ratio_to_baseline": ratio,
            "run_ms": 1e3 * r["run_wall_s"] if r["run_wall_s"] is not None else None,
            "committed_run_ms": 1e3 * committed if committed else None,
            "cases": r["cases"], "limits": r["limits"], "exit_code": r["exit_code"],
            **({} if ok else {"message": r["message"]}),
        }
    done = [r for r in records if r["exit_code"] == 0]
    return {
        "benchmark": "shipped_studies",
        "baseline": "the run's wall time recorded in the committed results/<study>/manifest.json "
                    "(ratio = this run's own wall time / committed; the table's time is the whole "
                    "process: start-up, cases, limits and report)",
        "description": f"every study in studies/*.yaml run once with --fresh into a temporary "
                       f"folder, one process each ({len(records)} studies)",
        "results": results,
        "total_wall_s": sum(r["wall_s"] for r in records),
        "studies_run": len(records),
        "studies_failed": len(records) - len(done),
    }
