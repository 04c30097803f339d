"""What a study found, in sentences generated from its saved numbers: the report's first section.

Each finding is a :class:`~workbench.report.compare.Statement` carrying the numbers it quotes, so
a test can check every sentence against ``cases.csv`` and ``limits.json``. Nothing is said that
the tables do not hold: which designs stay upright and meet every requirement, where the fallen
designs lie in the swept space, the stability limits, the best passing design and, for a
comparison, the winner per criterion.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from workbench.control.requirements import Requirements
from workbench.report.compare import Statement, winners
from workbench.report.design_sections import (optimize_statements, sensitivity_statements,
                                              uncertainty_statements)
from workbench.report.document import Block, Bullets, Heading
from workbench.report.figures import label_for
from workbench.report.results_data import StudyResults
from workbench.report.sections import case_failed
from workbench.study.limits import PHYSICAL

__all__ = ["findings", "findings_section", "passes_requirements", "requirement_checks",
           "fall_region", "name_unit"]


def requirement_checks(res: StudyResults, frame: pd.DataFrame) -> dict[str, np.ndarray]:
    """Per requirement (the report's Requirements table), which cases meet it: upright, linear
    closed loop stable, torque within the drive limit and, on velocity pulses only, pitch
    overshoot and settling inside the thesis bounds (other scenarios pass those two)."""
    req = Requirements()
    limit = res.torque_limit_Nm if math.isfinite(res.torque_limit_Nm) else np.inf
    pulse = (frame["scenario_kind"].astype(str) == "velocity_pulse").to_numpy()
    lo, hi = req.settling_window_s
    stable = ((frame["cl_max_real_pole"] < 0).to_numpy() if "cl_max_real_pole" in frame
              else np.ones(len(frame), bool))
    return {
        "upright": ~case_failed(frame),
        "linear stable": stable,
        f"torque ≤ {limit:g} N·m": (frame["peak_torque_Nm"] <= limit + 1e-9).to_numpy(),
        f"overshoot ≤ {req.max_pitch_overshoot_deg:g}°":
            ~pulse | (frame["pitch_overshoot_deg"] <= req.max_pitch_overshoot_deg).to_numpy(),
        f"settling in {lo:g}–{hi:g} s": ~pulse | frame["settling_time_s"].between(lo, hi).to_numpy(),
    }


def passes_requirements(res: StudyResults, frame: pd.DataFrame) -> np.ndarray:
    """Per case: every requirement of :func:`requirement_checks` met."""
    checks = requirement_checks(res, frame)
    return np.logical_and.reduce(list(checks.values()))


def name_unit(column: str) -> tuple[str, str]:
    """("body mass", " kg") from a column's axis label ("" for a dimensionless unit)."""
    name, unit = label_for(column), ""
    if name.endswith("]") and "[" in name:
        name, unit = name[:name.rindex("[")].strip(), name[name.rindex("[") + 1:-1]
    return name, ("" if unit in ("–", "") else f" {unit}")


def _bound_text(column: str, lo: float, hi: float, values: np.ndarray) -> str | None:
    """"body mass ≥ 90 kg" for the fallen range [lo, hi] of one swept parameter (None: all)."""
    name, unit = name_unit(column)
    if lo <= values.min() and hi >= values.max():
        return None
    if lo <= values.min():
        return f"{name} ≤ {hi:g}{unit}"
    if hi >= values.max():
        return f"{name} ≥ {lo:g}{unit}"
    return f"{name} in {lo:g}–{hi:g}{unit}"


def fall_region(frame: pd.DataFrame, swept: list[str]) -> Statement | None:
    """Where the fallen designs of one (controller, scenario) lie: the smallest box of swept
    values holding all of them, and whether every design in that box fell."""
    failed = case_failed(frame)
    if not failed.any() or failed.all() or not swept:
        return None
    inside = np.ones(len(frame), bool)
    parts = []
    for column in swept:
        values = frame[column].to_numpy(float)
        lo, hi = values[failed].min(), values[failed].max()
        text = _bound_text(column, lo, hi, values)
        if text is not None:
            parts.append(text)
            inside &= (values >= lo) & (values <= hi)
    n_box, n_fell = int(inside.sum()), int(failed.sum())
    fell_in_box = int((failed & inside).sum())
    if not parts:
        return Statement(f"the {n_fell} fallen designs are spread over the whole swept range.",
                         {"fell": n_fell}, "cases.csv")
    where = " and ".join(parts)
    if fell_in_box == n_box:
        text = f"it falls exactly where {where} ({n_fell} designs), and nowhere else."
    else:
        text = (f"every fall lies where {where}; {fell_in_box} of the {n_box} designs there fell, "
                "so the boundary is not a box (see the design maps).")
    return Statement(text, {"fell": n_fell, "designs_in_region": n_box}, "cases.csv")


def _limit_statement(lim: dict) -> Statement | None:
    name, _ = name_unit(lim["parameter"])
    who = ("the physical limit (any torque sequence within the drive's bound)"
           if lim["controller"] == PHYSICAL else f"`{lim['controller']}`")
    criterion = "recovers" if lim["criterion"] == "recoverable" else f"keeps `{lim['criterion']}`"
    lo, hi = lim["range"]
    _, unit = name_unit(lim["parameter"])
    crossings = lim.get("crossings") or []
    gain = "" if lim["controller"] == PHYSICAL else f", gain {lim['gain']}"
    if crossings:
        parts = [f"{c['direction'].replace('holds_', '').replace('_', ' ')} **{c['value']:.4g}{unit}**"
                 for c in crossings]
        return Statement(f"Limit: {who} {criterion} for {name} " + " and ".join(parts)
                         + f" (±{lim['tolerance']:g}{unit}{gain}).",
                         {"limit": float(crossings[0]["value"])}, "limits.json")
    status = str(lim.get("status", "")).replace("_", " ")
    if status in ("holds everywhere", "fails everywhere"):
        return Statement(f"Limit: {who} {criterion} {'nowhere' if status.startswith('fails') else 'everywhere'}"
                         f" in {name} ∈ [{lo:g}, {hi:g}]{unit}{gain}.", {}, "limits.json")
    return None


def _scenario_statements(res: StudyResults, cases: pd.DataFrame) -> list[Statement]:
    """Swept studies: per (controller, scenario), how many designs pass and where they fall."""
    out = []
    for (controller, scenario), group in cases.groupby(["controller", "scenario"], sort=False):
        upright = int((~case_failed(group)).sum())
        passing = int(passes_requirements(res, group).sum())
        region = fall_region(group, res.swept)
        out.append(Statement(
            f"**{controller} · {scenario}**: {upright} of {len(group)} designs stay upright, "
            f"{passing} meet every requirement" + ("; " + region.text if region else "."),
            {"upright": upright, "passing": passing, "cases": len(group)}, "cases.csv"))
    return out


def _controller_statements(res: StudyResults, cases: pd.DataFrame) -> list[Statement]:
    """Unswept studies: per controller, the scenarios it falls in and the requirements it misses."""
    out = []
    for controller, group in cases.groupby("controller", sort=False):
        checks = requirement_checks(res, group)
        scenarios = group["scenario"].astype(str).to_numpy()
        n = len(group)
        fell = [s for s, ok in zip(scenarios, checks["upright"]) if not ok]
        misses = []
        for name, ok in checks.items():
            bad = [s for s, good, up in zip(scenarios, ok, checks["upright"]) if not good and up]
            if name != "upright" and bad:
                misses.append(f"{name} in {', '.join(bad)}")
        passing = int(np.logical_and.reduce(list(checks.values())).sum())
        text = (f"**{controller}**: " + (f"falls in {len(fell)} of {n} scenarios ({', '.join(fell)})"
                                          if fell else f"stays upright in all {n} scenarios")
                + f", meets every requirement in {passing} of {n}"
                + (f"; misses {'; '.join(misses)}." if misses else "."))
        out.append(Statement(text, {"fell": len(fell), "passing": passing, "cases": n}, "cases.csv"))
    return out


def findings(res: StudyResults) -> list[Statement]:
    """The study's findings, the answer first (see module docstring): the design studies' answers
    (optimize, uncertainty, sensitivity), for a comparison the winner per criterion, then the
    limits, then per controller and scenario what passed and where the
    designs fall, then the best passing design."""
    out: list[Statement] = list(winners(res))
    for lim in res.limits:
        statement = _limit_statement(lim)
        if statement is not None:
            out.append(statement)
    cases = res.cases[res.cases["scenario"].notna()] if "scenario" in res.cases else res.cases.iloc[0:0]
    if not cases.empty:
        if res.swept:
            out += _scenario_statements(res, cases)
            out += _best_design(res, cases)
        else:
            out += _controller_statements(res, cases)
    # The design studies answer the study's question (which design, how likely to fall, what
    # matters): their sentences come first.
    design: list[Statement] = []
    for sentences, source in ((optimize_statements(res), "optimize.json"),
                              (uncertainty_statements(res), "uncertainty.json"),
                              (sensitivity_statements(res), "sensitivity.json")):
        design += [Statement(text, {}, source) for text in sentences]
    return design + out


def _best_design(res: StudyResults, cases: pd.DataFrame) -> list[Statement]:
    """Per controller: the design meeting every requirement in every scenario with the lowest
    worst-case peak torque."""
    out = []
    ok = cases.assign(_pass=passes_requirements(res, cases))
    for controller, group in ok.groupby("controller", sort=False):
        per_design = group.groupby(res.swept, dropna=False).agg(
            passed=("_pass", "all"), torque=("peak_torque_Nm", "max"))
        good = per_design[per_design["passed"]]
        if good.empty:
            out.append(Statement(f"No design meets every requirement in every scenario with "
                                 f"`{controller}`.", {"passing_designs": 0}, "cases.csv"))
            continue
        best = good["torque"].idxmin()
        best = best if isinstance(best, tuple) else (best,)
        where = ", ".join(f"{name_unit(c)[0]} {v:g}{name_unit(c)[1]}" for c, v in zip(res.swept, best))
        out.append(Statement(
            f"{len(good)} of {len(per_design)} designs meet every requirement in every scenario "
            f"with `{controller}`; the one needing the least torque: {where} "
            f"(peak {good['torque'].min():.4g} N·m).",
            {"passing_designs": len(good), "best_peak_torque_Nm": float(good["torque"].min())},
            "cases.csv"))
    return out


def findings_section(res: StudyResults) -> list[Block]:
    """The "Findings" section (empty when there is nothing to say)."""
    statements = findings(res)
    return [Heading("Findings"), Bullets(tuple(s.text for s in statements))] if statements else []
