"""Re-run every shipped study with ``--fresh`` and compare it with the committed ``results/``.

Usage::

    python -m bench.results_check [--out DIR] [--only NAME ...] [--rtol 1e-9]

``cases.csv`` must be equal apart from the wall-clock columns (per-step solve times): text
exactly, numbers to ``rtol`` relative, and the ``gain`` column (a gain matrix written as text)
entry by entry to ``rtol`` of its largest entry, since entries that are zero in exact arithmetic
come out as ±1e-16 rounding noise that differs between BLAS builds. ``limits.json``,
``linear.json`` and ``robust.json`` must agree to ``rtol`` relative in every number, apart from
wall-clock entries (``wall_s``, ``solve_time_s``; runs now move them to ``manifest.json``, so
they may be present on one side only). ``--against DIR`` compares with another
results tree (e.g. one the previous code wrote on this machine) instead of the committed one.
Exit status 0 when every study agrees, 1 otherwise, with one line per difference. A refactoring
that claims "no behaviour change" is checked with this.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
# Measured times, which differ between any two runs.
WALL_CLOCK_COLUMNS = ("solve_time_median_ms", "solve_time_max_ms")
WALL_CLOCK_KEYS = ("wall_s", "solve_time_s", "wall_time_s")
JSON_FILES = ("limits.json", "linear.json", "robust.json")


def shipped_studies(results: Path = ROOT / "results") -> list[tuple[Path, Path]]:
    """(study file, its results folder under ``results``) of every shipped study."""
    out = [(p, results / p.stem) for p in sorted((ROOT / "studies").glob("*.yaml"))]
    for p in sorted((ROOT / "studies" / "thesis").glob("*.yaml")):
        if p.stem != "printed":
            out.append((p, results / "thesis" / f"thesis_{p.stem}"))
    return out


def compare_tables(new: pd.DataFrame, old: pd.DataFrame, rtol: float) -> list[str]:
    """Differences between two ``cases.csv`` tables, wall-clock columns left out."""
    problems = []
    if list(new.columns) != list(old.columns):
        return [f"columns differ: {sorted(set(new.columns) ^ set(old.columns))} "
                f"(order new {list(new.columns)})"]
    if len(new) != len(old):
        return [f"{len(new)} rows against {len(old)}"]
    for column in new.columns:
        if column in WALL_CLOCK_COLUMNS:
            continue
        a, b = new[column], old[column]
        if pd.api.types.is_numeric_dtype(a) and pd.api.types.is_numeric_dtype(b):
            for i, (x, y) in enumerate(zip(a, b)):
                if not _close(float(x), float(y), rtol):
                    problems.append(f"{column} row {i}: {x!r} against {y!r}")
            continue
        for i, (x, y) in enumerate(zip(a, b)):
            x, y = ("" if pd.isna(v) else str(v) for v in (x, y))
            same = _same_gain(x, y, rtol) if column == "gain" else x == y
            if not same:
                problems.append(f"{column} row {i}: {x!r} against {y!r}")
    return problems


def _same_gain(x: str, y: str, rtol: float) -> bool:
    a, b = x.split(), y.split()
    if len(a) != len(b):
        return False
    if not a:
        return True
    va, vb = [float(v) for v in a], [float(v) for v in b]
    scale = max(max(abs(v) for v in va), max(abs(v) for v in vb), 1e-300)
    return all(s == t or abs(p - q) <= rtol * scale for p, q, s, t in zip(va, vb, a, b))


def _close(x: float, y: float, rtol: float) -> bool:
    if math.isnan(x) or math.isnan(y):
        return math.isnan(x) and math.isnan(y)
    if math.isinf(x) or math.isinf(y):
        return x == y
    return abs(x - y) <= rtol * max(abs(x), abs(y), 1e-300) or x == y


def compare_json(new, old, rtol: float, where: str = "") -> list[str]:
    """Differences between two JSON documents, numbers to ``rtol``, wall-clock keys left out."""
    if isinstance(new, dict) and isinstance(old, dict):
        problems = []
        # Wall-clock entries may be absent on one side: runs now keep them in manifest.json.
        differ = (set(new) ^ set(old)) - set(WALL_CLOCK_KEYS)
        if differ:
            problems.append(f"{where or '(top)'}: keys differ {sorted(differ)}")
        for key in sorted(set(new) & set(old)):
            if key in WALL_CLOCK_KEYS:
                continue
            problems += compare_json(new[key], old[key], rtol, f"{where}.{key}" if where else key)
        return problems
    if isinstance(new, list) and isinstance(old, list):
        if len(new) != len(old):
            return [f"{where}: {len(new)} items against {len(old)}"]
        out = []
        for i, (a, b) in enumerate(zip(new, old)):
            out += compare_json(a, b, rtol, f"{where}[{i}]")
        return out
    numbers = (int, float)
    if isinstance(new, numbers) and isinstance(old, numbers) and not isinstance(new, bool):
        return [] if _close(float(new), float(old), rtol) else [f"{where}: {new!r} against {old!r}"]
    return [] if new == old else [f"{where}: {new!r} against {old!r}"]


def check_study(study: Path, committed: Path, out_root: Path, rtol: float) -> list[str]:
    """Run one study fresh into ``out_root`` and list its differences from ``committed``."""
    from workbench.study.loader import load_study
    from workbench.study.runner import run_study

    config = load_study(study)
    summary = run_study(config, out_root, fresh=True, progress=False)
    problems = []
    new_cases, old_cases = summary.out_dir / "cases.csv", committed / "cases.csv"
    if old_cases.exists() or new_cases.exists():
        if not (old_cases.exists() and new_cases.exists()):
            problems.append("cases.csv exists on one side only")
        else:
            problems += [f"cases.csv {p}" for p in compare_tables(
                pd.read_csv(new_cases, dtype={"case_id": str}),
                pd.read_csv(old_cases, dtype={"case_id": str}), rtol)]
    for name in JSON_FILES:
        a, b = summary.out_dir / name, committed / name
        if not a.exists() and not b.exists():
            continue
        if not (a.exists() and b.exists()):
            problems.append(f"{name} exists on one side only")
            continue
        problems += [f"{name} {p}" for p in compare_json(json.loads(a.read_text()),
                                                        json.loads(b.read_text()), rtol)]
    return problems


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.results_check")
    parser.add_argument("--out", default=None, help="where to run (default: a temporary folder)")
    parser.add_argument("--only", nargs="*", default=None, help="study file stems to check")
    parser.add_argument("--rtol", type=float, default=1e-9)
    parser.add_argument("--against", default=str(ROOT / "results"),
                        help="results tree to compare with (default: the committed results/)")
    args = parser.parse_args(argv)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="results-check-"))
    failed = 0
    for study, committed in shipped_studies(Path(args.against)):
        if args.only and study.stem not in args.only:
            continue
        problems = check_study(study, committed, out / study.parent.name, args.rtol)
        label = study.relative_to(ROOT)
        print(f"{label}: {'same' if not problems else f'{len(problems)} differences'}")
        for line in problems[:20]:
            print(f"    {line}")
        failed += bool(problems)
    print(f"{failed} studies differ" if failed else f"every shipped study gives the results in {args.against}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
