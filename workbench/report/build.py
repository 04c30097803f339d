"""``report.md`` from a results folder: study summary, limits table, per-case metric tables.

Built from ``config.resolved.yaml``, ``cases.csv``, ``limits.json`` and ``manifest.json`` alone.
(Plots, the HTML report and the LQR/MPC comparison arrive with the reports issue.)
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import yaml

from workbench.study.results import atomic_write_text

__all__ = ["build_report"]

_COLUMNS = ["fell", "max_pitch_deg", "pitch_overshoot_deg", "settling_time_s", "peak_torque_Nm",
            "saturated_fraction"]
_MAX_ROWS = 60


def _fmt(value) -> str:
    if isinstance(value, (bool,)) or (isinstance(value, str)):
        return str(value)
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    if math.isnan(v):
        return "–"
    if math.isinf(v):
        return "∞"
    return f"{v:.4g}"


def _table(frame: pd.DataFrame) -> str:
    head = "| " + " | ".join(frame.columns) + " |"
    rule = "|" + "---|" * len(frame.columns)
    rows = ["| " + " | ".join(_fmt(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join([head, rule, *rows])


def _limits_section(limits: list[dict]) -> list[str]:
    if not limits:
        return []
    rows = []
    for lim in limits:
        values = ", ".join(f"{c['value']:.4g} ({c['direction'].replace('_', ' ')})" for c in lim["crossings"])
        rows.append({
            "parameter": lim["parameter"], "controller": lim["controller"],
            "criterion": lim["criterion"], "gain": lim["gain"],
            "range": f"[{lim['range'][0]:g}, {lim['range'][1]:g}]",
            "limit(s)": values or lim["status"].replace("_", " "),
            "tolerance": lim["tolerance"], "evaluations": lim["evaluations"],
        })
    return ["## Stability limits", "",
            "Found by scanning the range and refining every change of the criterion to the "
            "tolerance (`holds below` = the criterion holds for smaller values).", "",
            _table(pd.DataFrame(rows)), ""]


def build_report(results_dir: Path) -> Path:
    """Write ``report.md`` into a study's results folder and return its path."""
    results_dir = Path(results_dir)
    config = yaml.safe_load((results_dir / "config.resolved.yaml").read_text())
    manifest = json.loads((results_dir / "manifest.json").read_text())
    limits_path = results_dir / "limits.json"
    limits = json.loads(limits_path.read_text()) if limits_path.exists() else []
    cases_path = results_dir / "cases.csv"
    cases = pd.read_csv(cases_path) if cases_path.exists() else pd.DataFrame()
    lines = [f"# Study `{config['name']}`", "", (config.get("description") or "").strip(), "",
             f"{manifest['cases']} cases, {len(limits)} limits, {manifest['wall_time_s']:.1f} s "
             f"({manifest['executor']} executor, {manifest['workers']} worker(s)); config hash "
             f"`{manifest['config_hash'][:12]}`, git `{(manifest['git_sha'] or 'unknown')[:12]}`.", ""]
    lines += _limits_section(limits)
    if not cases.empty:
        swept = [c for c in cases.columns if c.startswith(("model.", "controllers.", "scenarios."))]
        errors = cases[cases["error"].notna() & (cases["error"] != "")] if "error" in cases else []
        lines += ["## Cases", ""]
        if len(errors):
            lines += [f"{len(errors)} case(s) could not be designed or run; see the `error` column "
                      "of `cases.csv`.", ""]
        for (controller, scenario), group in cases.groupby(["controller", "scenario"], sort=False, dropna=False):
            lines += [f"### {controller} · {scenario if isinstance(scenario, str) else 'linear only'}", ""]
            fell = group["fell"].astype(str).str.lower() == "true"
            lines += [f"{int(fell.sum())} of {len(group)} fell.", ""]
            shown = group[swept + [c for c in _COLUMNS if c in group]].head(_MAX_ROWS)
            lines += [_table(shown), ""]
            if len(group) > _MAX_ROWS:
                lines += [f"(first {_MAX_ROWS} of {len(group)} rows; all are in `cases.csv`)", ""]
    path = results_dir / "report.md"
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path
