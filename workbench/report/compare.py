"""LQR against MPC on the same cases: side-by-side metrics, overlays, solve times, a verdict.

The verdict is generated from the saved numbers only (``cases.csv`` and ``limits.json``): each
statement carries the values it quotes, so a test can check them against the tables, and no
sentence is written unless the numbers behind it exist.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from workbench.report.document import Block, Bullets, Heading, Paragraph, Table
from workbench.report.figures import label_for, solve_time_plot
from workbench.report.results_data import StudyResults, truthy
from workbench.study.limits import PHYSICAL

__all__ = ["Statement", "comparison_pairs", "compared_controllers", "verdict", "winners",
           "comparison_section", "physical_statements", "TIE_MARGIN"]

# Two controllers tie on a case metric when their values differ by less than this share of the
# larger (2 %: below the spread the same controller shows between neighbouring design points).
TIE_MARGIN = 0.02

_LQR_KINDS = ("lqr", "lqr_tuned", "lqr_per_plane")
_METRICS = ("fell", "max_pitch_deg", "peak_torque_Nm", "saturated_fraction", "settling_time_s",
            "tracking_rms_rad_s", "control_energy_J", "solve_time_median_ms", "solve_time_max_ms",
            "failed_steps", "fallback_steps")


@dataclass(frozen=True)
class Statement:
    """One sentence of the verdict and the numbers it quotes (name -> value)."""

    text: str
    numbers: dict[str, float] = field(default_factory=dict)
    source: str = ""


def comparison_pairs(res: StudyResults) -> list[tuple[str, str]]:
    """(LQR-family controller, MPC controller) pairs present in the study."""
    kinds = {name: spec["kind"] for name, spec in res.config["controllers"].items()}
    lqrs = [n for n, k in kinds.items() if k in _LQR_KINDS]
    mpcs = [n for n, k in kinds.items() if k == "nmpc"]
    return [(a, b) for a in lqrs for b in mpcs]


def compared_controllers(res: StudyResults) -> list[str]:
    """Every controller of a comparison study, in the file's order."""
    pairs = comparison_pairs(res)
    return sorted({c for pair in pairs for c in pair}, key=list(res.config["controllers"]).index)


def _best(values: dict[str, float], higher_is_better: bool, margin: float) -> tuple[list[str], float]:
    """Controllers within ``margin`` (absolute) of the best value, and the best value (an
    infinite best, e.g. nobody settles, ties only with itself)."""
    best = max(values.values()) if higher_is_better else min(values.values())
    return [c for c, v in values.items() if v == best or abs(v - best) <= margin], best


def _and(names: list[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def _winner_text(criterion: str, values: dict[str, float], leaders: list[str], unit: str,
                 margin_text: str, fmt: str = "{:.4g}") -> str:
    listing = ", ".join(f"{c} {fmt.format(v)}{unit}" if np.isfinite(v) else f"{c} never"
                        for c, v in values.items())
    if len(set(values.values())) == 1:
        value = next(iter(values.values()))
        return (f"**{criterion}: tie** (all {fmt.format(value)}{unit})." if np.isfinite(value)
                else f"**{criterion}: tie** (none).")
    if len(leaders) == len(values):
        return f"**{criterion}: tie** — all within {margin_text} ({listing})."
    if len(leaders) > 1:
        return (f"**{criterion}: {_and(leaders)} tie for best** within {margin_text} "
                f"({listing}).")
    return f"**{criterion}: {leaders[0]} wins** ({listing}; ties are within {margin_text})."


def winners(res: StudyResults, controllers: list[str] | None = None) -> list[Statement]:
    """The winner per criterion among the compared controllers, or a tie within a stated margin.

    Criteria: the largest limit of each parameter searched with ``upright`` for every controller
    (e.g. the recoverable initial tilt; tie within twice the search tolerance); fewest falls; the
    lowest peak torque and the shortest settling time, worst over every case (tie within
    :data:`TIE_MARGIN`); the lowest median solve time (a static gain needs no online solve).
    """
    controllers = compared_controllers(res) if controllers is None else controllers
    if len(controllers) < 2:
        return []
    out: list[Statement] = []
    searched: dict[tuple[str, str], dict[str, dict]] = {}
    for lim in res.limits:
        if lim["criterion"] == "upright" and lim.get("value") is not None:
            searched.setdefault((lim["parameter"], lim["gain"]), {})[lim["controller"]] = lim
    for (parameter, gain), entries in searched.items():
        if not all(c in entries for c in controllers):
            continue
        # One crossing each, in the same direction: "holds below" a larger value is better,
        # "holds above" a smaller one; anything else has no single best.
        directions = {tuple(x["direction"] for x in entries[c]["crossings"]) for c in controllers}
        if len(directions) != 1 or len(next(iter(directions))) != 1:
            continue
        higher = next(iter(directions))[0] == "holds_below"
        values = {c: float(entries[c]["value"]) for c in controllers}
        tol = max(float(entries[c]["tolerance"]) for c in controllers)
        leaders, _ = _best(values, higher, 2 * tol)
        name = label_for(parameter)
        unit = ""
        if name.endswith("]") and "[" in name:
            name, unit = name[:name.rindex("[")].strip(), " " + name[name.rindex("[") + 1:-1]
        what = f"{'largest' if higher else 'smallest'} {name} kept upright"
        if len({e["gain"] for e in entries.values()}) == 1 and gain == "fixed":
            what += " (fixed gain)"
        out.append(Statement(_winner_text(what, values, leaders, unit,
                                          f"±{2 * tol:g}{unit} (twice the search tolerance)"),
                             {f"{c}_limit": v for c, v in values.items()}, "limits.json"))
    cases = _scenario_rows(res)
    by = {c: cases[cases["controller"] == c] for c in controllers}
    if any(g.empty for g in by.values()):
        return out
    falls = {c: float(truthy(g["fell"]).sum()) for c, g in by.items()}
    leaders, _ = _best(falls, False, 0.0)
    out.append(Statement(_winner_text("fewest falls", falls, leaders, "", "0 cases", "{:.0f}"),
                         {f"{c}_falls": v for c, v in falls.items()}, "cases.csv"))
    for metric, criterion, unit in (("peak_torque_Nm", "lowest peak torque", " N·m"),
                                    ("settling_time_s", "shortest settling", " s")):
        # Worst over the cases where the metric is defined (a response that never settles, or a
        # scenario without a settling criterion, has none).
        values = {c: float(g[metric].max()) for c, g in by.items()}
        if any(np.isnan(v) for v in values.values()):
            continue
        finite = [abs(v) for v in values.values() if np.isfinite(v)]
        leaders, best = _best(values, False, TIE_MARGIN * max(finite, default=0.0))
        out.append(Statement(_winner_text(f"{criterion} (worst case)", values, leaders, unit,
                                          f"{100 * TIE_MARGIN:g} %"),
                             {f"{c}_{metric}": v for c, v in values.items()}, "cases.csv"))
    solve = {c: (float(g["solve_time_median_ms"].median()) if g["solve_time_median_ms"].notna().any()
                 else 0.0) for c, g in by.items()}
    static = [c for c, g in by.items() if not g["solve_time_median_ms"].notna().any()]
    leaders, _ = _best(solve, False, TIE_MARGIN * max(solve.values()))
    listing = ", ".join(f"{c} {'no solve (static gain)' if c in static else f'{v:.3g} ms median'}"
                        for c, v in solve.items())
    text = (f"**solve time: {_and(leaders)} {'win' if len(leaders) > 1 else 'wins'}** "
            f"({listing}).")
    out.append(Statement(text, {f"{c}_solve_time_median_ms": v for c, v in solve.items()}, "cases.csv"))
    return out


def _scenario_rows(res: StudyResults) -> pd.DataFrame:
    cases = res.cases
    return cases[cases["scenario"].notna()] if "scenario" in cases else cases.iloc[0:0]


def _side_by_side(res: StudyResults, controllers: list[str]) -> pd.DataFrame:
    """Metrics per scenario, one column per (metric, controller): the worst over design points."""
    cases = _scenario_rows(res)
    rows = []
    for scenario, group in cases.groupby("scenario", sort=False):
        row = {"scenario": scenario}
        for ctrl in controllers:
            g = group[group["controller"] == ctrl]
            if g.empty:
                continue
            row[f"fell · {ctrl}"] = f"{int(truthy(g['fell']).sum())}/{len(g)}"
            for metric in ("max_pitch_deg", "peak_torque_Nm", "saturated_fraction", "settling_time_s"):
                row[f"{metric} · {ctrl}"] = g[metric].max()
            if g["solve_time_median_ms"].notna().any():
                row[f"solve median ms · {ctrl}"] = g["solve_time_median_ms"].median()
                row[f"failed steps · {ctrl}"] = int(g["failed_steps"].fillna(0).sum())
        rows.append(row)
    return pd.DataFrame(rows)


def verdict(res: StudyResults, lqr: str, mpc: str) -> list[Statement]:
    """Measured differences between the two controllers, as numbered statements."""
    out: list[Statement] = []
    # Limits: the same parameter and criterion searched for both controllers.
    by_key: dict[tuple, dict[str, dict]] = {}
    for lim in res.limits:
        by_key.setdefault((lim["parameter"], lim["criterion"], lim["gain"]), {})[lim["controller"]] = lim
    for (parameter, criterion, gain), entries in by_key.items():
        if lqr in entries and mpc in entries:
            a, b = entries[lqr], entries[mpc]
            va, vb = a.get("value"), b.get("value")
            if va is None or vb is None:
                continue
            better = mpc if vb > va else lqr
            out.append(Statement(
                f"Largest {label_for(parameter)} with `{criterion}` holding: **{lqr} {va:.4g}**, "
                f"**{mpc} {vb:.4g}** ({better} {'+' if better == mpc else ''}"
                f"{abs(vb - va):.3g}; limit search to ±{a['tolerance']:g}).",
                {f"{lqr}_limit": va, f"{mpc}_limit": vb}, "limits.json"))
    cases = _scenario_rows(res)
    falls = []
    for scenario, group in cases.groupby("scenario", sort=False):
        a = group[group["controller"] == lqr]
        b = group[group["controller"] == mpc]
        if a.empty or b.empty:
            continue
        fa, fb = int(truthy(a["fell"]).sum()), int(truthy(b["fell"]).sum())
        pa, pb = float(a["peak_torque_Nm"].max()), float(b["peak_torque_Nm"].max())
        ma, mb = float(a["max_pitch_deg"].max()), float(b["max_pitch_deg"].max())
        if fa != fb:
            falls.append(Statement(
                f"{scenario}: {lqr} fell in {fa} of {len(a)} case(s), {mpc} in {fb} of {len(b)}.",
                {f"{lqr}_fell": fa, f"{mpc}_fell": fb}, "cases.csv"))
        out.append(Statement(
            f"{scenario}: peak commanded torque {lqr} {pa:.4g} N·m vs {mpc} {pb:.4g} N·m; "
            f"max |pitch| {ma:.3g}° vs {mb:.3g}°.",
            {f"{lqr}_peak_torque_Nm": pa, f"{mpc}_peak_torque_Nm": pb,
             f"{lqr}_max_pitch_deg": ma, f"{mpc}_max_pitch_deg": mb}, f"cases.csv · {scenario}"))
    out = falls + out
    b = cases[cases["controller"] == mpc]
    if not b.empty and b["solve_time_median_ms"].notna().any():
        med = float(b["solve_time_median_ms"].median())
        worst = float(b["solve_time_max_ms"].max())
        failed = int(b["failed_steps"].fillna(0).sum())
        fallback = int(b["fallback_steps"].fillna(0).sum())
        period = 1e3 * float(res.config["controllers"][mpc].get("dt_s", float("nan")))
        out.append(Statement(
            f"{mpc} solve time: median over cases {med:.3g} ms, worst step {worst:.3g} ms against a "
            f"{period:g} ms period; {failed} failed step(s), {fallback} fallback step(s) in total.",
            {"solve_time_median_ms": med, "solve_time_max_ms": worst, "failed_steps": failed,
             "fallback_steps": fallback}, "cases.csv"))
    return out


def physical_statements(res: StudyResults) -> list[Statement]:
    """Every controller's limit as a fraction of the physical one on the same parameter.

    The physical limit (criterion ``recoverable``) is the best any controller can do with this
    drive; a controller's ``upright`` limit on the same parameter is how much of it it uses.
    """
    out: list[Statement] = []
    for physical in res.limits:
        if physical.get("controller") != PHYSICAL or physical.get("value") is None:
            continue
        parameter, v_phys = physical["parameter"], float(physical["value"])
        parts, numbers = [], {"physical_limit": v_phys}
        for lim in res.limits:
            if (lim.get("controller") == PHYSICAL or lim["parameter"] != parameter
                    or lim["criterion"] != "upright" or lim.get("value") is None):
                continue
            value = float(lim["value"])
            parts.append(f"**{lim['controller']} {100 * value / v_phys:.1f} %** ({value:.4g})")
            numbers[f"{lim['controller']}_fraction"] = value / v_phys
        if parts:
            check = physical.get("horizon_check", {})
            horizon = (f"; the same with a {check['checked_with_s']:g}-s horizon"
                       if check.get("unchanged") else "")
            out.append(Statement(
                f"Physical limit of {label_for(parameter)}: **{v_phys:.4g}** — the largest from "
                f"which any torque sequence within ±{res.torque_limit_Nm:g} N·m returns the robot to "
                f"balance (recovery OCP{horizon}). Share of it each controller recovers from: "
                + ", ".join(parts) + ".", numbers, "limits.json"))
    return out


def comparison_section(res: StudyResults) -> list[Block]:
    """The LQR-vs-MPC section (empty when the study lacks either kind)."""
    pairs = comparison_pairs(res)
    if not pairs:
        return []
    controllers = compared_controllers(res)
    blocks: list[Block] = [Heading("LQR against MPC"),
                           Paragraph("Same cases, same plant, same scenarios. Per scenario the worst "
                                     "value over the design points is shown; overlays of the responses "
                                     "are in the section *Time responses*.")]
    best = winners(res, controllers)
    if best:
        blocks += [Heading("Winner per criterion", 3), Bullets(tuple(s.text for s in best))]
    physical = physical_statements(res)
    if physical:
        blocks += [Heading("Against the physical limit", 3), Bullets(tuple(s.text for s in physical))]
    for lqr, mpc in pairs:
        statements = verdict(res, lqr, mpc)
        if statements:
            blocks += [Heading(f"Verdict: {lqr} vs {mpc}", 3), Bullets(tuple(s.text for s in statements))]
    table = _side_by_side(res, controllers)
    if not table.empty:
        blocks.append(Table(table, caption="Metrics per scenario and controller (worst over design points)"))
    samples = {}
    for ctrl in controllers:
        if res.controller_kind(ctrl) != "nmpc":
            continue
        steps = []
        for cid in res.cases.loc[res.cases["controller"] == ctrl, "case_id"]:
            times = res.solve_times_s(cid)
            if times is not None:
                steps.append(1e3 * times)
        if steps:
            samples[f"{ctrl} (every step)"] = np.concatenate(steps)
        else:
            samples[f"{ctrl} (per-case medians)"] = res.cases.loc[
                res.cases["controller"] == ctrl, "solve_time_median_ms"].to_numpy(float)
    if samples:
        period = min(1e3 * float(res.config["controllers"][c].get("dt_s") or np.inf) for c in controllers
                     if res.controller_kind(c) == "nmpc")
        blocks.append(solve_time_plot(samples, name="mpc_solve_times.png", period_ms=period,
                                      caption="MPC solve time per step over all cases of the study"))
    return blocks
