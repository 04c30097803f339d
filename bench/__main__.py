"""Run the benchmarks and write ``bench/results/latest.json`` and ``latest.md``.

Usage: ``python -m bench [--repeats N]``. Figures are ratios against a baseline measured in the
same run, since absolute times on shared machines are noise.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from datetime import datetime, timezone
from pathlib import Path

from bench import (closed_loop, design, disk, embedded, hardware, horizons, mpc, spatial, studies,
                   sweep)


def _machine() -> dict:
    import casadi
    import control
    import numpy
    import scipy

    return {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "casadi": casadi.__version__,
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "control": control.__version__,
    }


def _markdown(report: dict) -> str:
    lines = [
        "# Benchmarks",
        "",
        f"Run {report['date']} on {report['machine']['processor']} ({report['machine']['cpus']} CPUs), "
        f"Python {report['machine']['python']}, CasADi {report['machine']['casadi']}.",
        "",
    ]
    for bench in report["benchmarks"]:
        lines += [f"## {bench['benchmark']}", "", bench["description"], "",
                  f"Baseline: {bench['baseline']}.", "",
                  "| implementation | median [ms] | min–max [ms] | runs | ratio to baseline |",
                  "|---|---|---|---|---|"]
        for name, row in bench["results"].items():
            extra = (f" (closed-loop cost ratio {row['closed_loop_cost_ratio']:.6f})"
                     if "closed_loop_cost_ratio" in row else "")
            lines.append(f"| {name} | {row['median_ms']:.3f} | {row['min_ms']:.3f}–{row['max_ms']:.3f} | "
                         f"{row['repeats']} | {row['ratio_to_baseline']:.3f}{extra} |")
        extras = {k: v for k, v in bench.items()
                  if k not in ("benchmark", "baseline", "description", "results")}
        lines += [""] + [f"- {k}: {v:.3g}" if isinstance(v, (int, float)) else f"- {k}: {v}"
                         for k, v in extras.items()] + [""]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench")
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--only", choices=["closed_loop", "mpc", "horizons", "spatial", "sweep",
                                           "sweep_dask", "studies", "disk", "hardware", "embedded",
                                           "design"],
                        default=None)
    parser.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = parser.parse_args(argv)
    report = {
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "machine": _machine(),
        "benchmarks": [],
    }
    suites = {"closed_loop": lambda: closed_loop.run(args.repeats), "mpc": mpc.run,
              "horizons": horizons.run,
              "spatial": spatial.run, "sweep": sweep.run, "sweep_dask": sweep.run_dask,
              "studies": studies.run, "disk": disk.run, "hardware": hardware.run,
              "embedded": embedded.run, "design": design.run}
    for name, suite in suites.items():
        if args.only in (None, name):
            report["benchmarks"].append(suite())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "latest.json").write_text(json.dumps(report, indent=2) + "\n")
    text = _markdown(report)
    (out / "latest.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
