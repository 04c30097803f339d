"""Report sections of the design studies: ``optimize.json``, ``uncertainty.json``,
``sensitivity.json``. Each opens with the sentence of its answer, then the evidence: the chosen
design and its verification, the optimization history or the Pareto set; the probabilities with
their intervals, their convergence and, over a sweep, the probability-of-falling maps; the
sensitivity indices as bars with their intervals."""

from __future__ import annotations

import numpy as np
import pandas as pd

from workbench.report.document import Block, Heading, Paragraph, Table
from workbench.report.figures import (convergence_plot, label_for, objective_space_plot,
                                      optimization_history_plot, probability_map_plot,
                                      sensitivity_plot)
from workbench.report.results_data import StudyResults

__all__ = ["design_sections", "optimize_section", "uncertainty_section", "sensitivity_section",
           "quantity_name", "point_text", "optimize_statements", "uncertainty_statements",
           "sensitivity_statements"]

_MAX_MAPS = 6


def quantity_name(spec: dict) -> str:
    """Words for a quantity spec (as stored in the resolved configuration)."""
    if spec.get("metric"):
        where = f" of `{spec['controller']}`" if spec.get("controller") else ""
        scen = spec.get("scenarios")
        if scen is not None:
            where += f" in scenario{'s' if len(scen) > 1 else ''} {', '.join(map(str, scen))}"
        aggregate = spec.get("aggregate", "max")
        name = _unitless(label_for(spec["metric"]))
        if not (aggregate == "max" and name.startswith(("max", "peak"))):
            name += f" ({aggregate} over the runs)"
        return f"{name}{where}"
    if spec.get("parameter"):
        return _unitless(label_for(spec["parameter"]))
    if spec.get("limit") is not None:
        return f"limit {spec['limit']}" + (f" of `{spec['controller']}`" if spec.get("controller") else "")
    return _unitless(label_for(str(spec.get("derived"))))


def _value_text(spec: dict, value: float) -> str:
    """``torque limit 13.11 N·m``: a quantity's name, value and unit."""
    unit = _unit_of(spec)
    return f"{quantity_name(spec)} {value:.4g}" + ("" if unit == "–" else f" {unit}")


def _unitless(label: str) -> str:
    return label[:label.rindex("[")].strip() if label.endswith("]") and "[" in label else label


def point_text(point: dict) -> str:
    """``body mass 42.1 kg, torque limit 11.3 N·m`` (labels with units from the paths)."""
    parts = []
    for path, value in point.items():
        label = label_for(path)
        unit = label[label.rindex("[") + 1:-1] if label.endswith("]") and "[" in label else ""
        unit = "" if unit in ("", "–") else f" {unit}"
        parts.append(f"{_unitless(label)} {value:.4g}{unit}")
    return ", ".join(parts)


def _objective_axis(spec: dict) -> str:
    return spec.get("metric") or spec.get("parameter") or str(spec.get("derived") or "objective")


# --- optimize -----------------------------------------------------------------------------------

def optimize_statements(res: StudyResults) -> list[str]:
    """The answer of the optimization in sentences."""
    doc = res.extras.get("optimize.json")
    if not doc:
        return []
    specs = res.config["optimize"]["objectives"]
    names = [f"{s.get('sense', 'minimize')} {quantity_name(s)}" for s in specs]
    n = len(doc["evaluations"])
    if doc["status"] != "found":
        return [f"The optimizer ({doc['algorithm']}, {n} designs) found no design that meets "
                f"every constraint ({'; '.join(doc['constraints']) or 'none'})."]
    chosen = doc["chosen"]
    verification = doc["verification"][0] if doc["verification"] else None
    # Objectives that are design variables are in the design's own text already.
    shown = [(s, v) for s, v in zip(specs, chosen["objectives"])
             if s.get("parameter") not in chosen["point"]]
    values = ", ".join(_value_text(s, v) for s, v in shown)
    values = f" ({values})" if values else ""
    checked = ""
    if verification is not None:
        checked = (" Re-run, it " + ("meets every constraint"
                   if verification["constraints_satisfied"] else "**misses a constraint**")
                   + f" (objectives within {verification['objective_difference']:.2g}).")
    if len(specs) == 1:
        return [f"Best design ({names[0]}, {doc['feasible_evaluations']} of {n} designs "
                f"feasible): **{point_text(chosen['point'])}**{values}.{checked}"]
    return [f"Pareto set ({' and '.join(names)}): {len(doc['pareto'])} designs of {n} "
            f"({doc['feasible_evaluations']} feasible); the chosen compromise: "
            f"**{point_text(chosen['point'])}**{values}.{checked}"]


def optimize_section(res: StudyResults) -> list[Block]:
    """The optimization: answer, chosen design(s), verification, history or Pareto plot."""
    doc = res.extras.get("optimize.json")
    if not doc:
        return []
    spec = res.config["optimize"]
    objectives = spec["objectives"]
    blocks: list[Block] = [Heading("Design optimization"),
                           Paragraph(" ".join(optimize_statements(res)))]
    variables = ", ".join(f"`{p}` " + (f"in [{v['range'][0]:g}, {v['range'][1]:g}]" if v.get("range")
                                       else f"one of {', '.join(f'{c:g}' for c in v['choices'])}")
                          for p, v in spec["variables"].items())
    blocks.append(Paragraph(
        f"Variables: {variables}. Constraints: {'; '.join(doc['constraints']) or 'none'} "
        f"(and every objective defined). Algorithm {doc['algorithm']}, population "
        f"{doc['population']}, {doc['generations']} generations, seed {doc['seed']}: "
        f"{len(doc['evaluations'])} distinct designs evaluated through the case pipeline."))
    evaluations = doc["evaluations"]
    if not evaluations:
        return blocks
    feasible = np.array([e["feasible"] for e in evaluations])
    index = np.array([e["index"] for e in evaluations], float)
    chosen = doc.get("chosen")
    chosen_at = None if chosen is None else int(chosen["index"])
    if doc["verification"]:
        rows = []
        for v in doc["verification"]:
            row = {"design": point_text(v["point"])}
            row.update({f"{quantity_name(s)} [{_unit_of(s)}]": value
                        for s, value in zip(objectives, v["objectives"])})
            row["constraints met on re-run"] = v["constraints_satisfied"]
            rows.append(row)
        blocks.append(Table(pd.DataFrame(rows), caption="Chosen design first; each re-run "
                                                        "through the case pipeline"))
    if len(objectives) == 1:
        values = np.array([e["objectives"][0] for e in evaluations], float)
        blocks.append(optimization_history_plot(
            index, values, feasible, label=_objective_axis(objectives[0]),
            maximize=objectives[0].get("sense") == "maximize", chosen=chosen_at,
            name="optimize_history.png",
            caption=f"{quantity_name(objectives[0])} of every evaluated design, in the order the "
                    "optimizer asked for them"))
    else:
        f = np.array([e["objectives"] for e in evaluations], float)
        pareto = {int(m["index"]) for m in doc.get("pareto", [])}
        front = np.array([int(e["index"]) in pareto for e in evaluations])
        for j in range(1, min(len(objectives), 3)):
            blocks.append(objective_space_plot(
                f[:, 0], f[:, j], feasible, front, x_label=_objective_axis(objectives[0]),
                y_label=_objective_axis(objectives[j]), chosen=chosen_at,
                name=f"optimize_pareto_{j}.png",
                caption=f"Every evaluated design: {quantity_name(objectives[j])} against "
                        f"{quantity_name(objectives[0])}; the Pareto set of the feasible ones"))
    return blocks


# --- uncertainty --------------------------------------------------------------------------------

def _probability_text(record: dict) -> str:
    low, high = record["interval"]
    return f"{record['probability']:.3f} (95 % interval {low:.3f}–{high:.3f}, {record['judged']} samples)"


def _never_or_always(record: dict, verb: str) -> str | None:
    """``falls in none of 1000 samples (at most 0.004 at 95 %)`` when the estimate is 0 or 1."""
    n, low, high = record["judged"], *record["interval"]
    if record["probability"] == 0.0:
        return f"{verb} in none of {n} samples (probability at most {high:.3f} at 95 %)"
    if record["probability"] == 1.0:
        return f"{verb} in all {n} samples (probability at least {low:.3f} at 95 %)"
    return None


def _spread(res: StudyResults) -> str:
    parts = []
    for path, d in res.extras["uncertainty.json"]["parameters"].items():
        kind = d["distribution"]
        numbers = {"uniform": f"uniform on [{d.get('low')}, {d.get('high')}]",
                   "normal": f"normal, mean {d.get('mean')}, std {d.get('std')}",
                   "truncated_normal": f"normal (mean {d.get('mean')}, std {d.get('std')}) within "
                                       f"[{d.get('low')}, {d.get('high')}]",
                   "lognormal": f"lognormal, median {d.get('median')}, σ {d.get('sigma')}"}[kind]
        parts.append(f"`{path}` {numbers}" + (" × the design's value" if d.get("relative") else ""))
    return "; ".join(parts)


def uncertainty_statements(res: StudyResults) -> list[str]:
    """The probability of falling (and of missing requirements) in sentences."""
    doc = res.extras.get("uncertainty.json")
    if not doc:
        return []
    if not doc["points"]:
        return [f"Uncertainty: {doc.get('message', 'no design to judge')}."]
    where = {"nominal": "at the nominal design", "optimum": "at the chosen design",
             "sweep": "over the sweep"}[doc["at"]]
    out = []
    if doc["at"] != "sweep":
        (point,) = doc["points"]
        for record in point["probabilities"]:
            if record["criterion"] != "upright" or record["probability"] is None:
                continue
            fall = dict(record, probability=1 - record["probability"],
                        interval=[1 - record["interval"][1], 1 - record["interval"][0]])
            passing = next((r for r in point["probabilities"]
                            if r["controller"] == record["controller"]
                            and r["criterion"] == "meets_requirements"
                            and r["probability"] is not None), None)
            falls = (_never_or_always(fall, "falls")
                     or f"falls with probability {_probability_text(fall)}")
            text = f"Under the parameter uncertainty {where}, `{record['controller']}` {falls}"
            if passing is not None:
                low, high = passing["interval"]
                text += (f"; it meets every requirement with probability "
                         f"{passing['probability']:.3f} ({low:.3f}–{high:.3f})")
            out.append(text + ".")
        return out
    for controller in res.config["controllers"]:
        worst = None
        for point in doc["points"]:
            for record in point["probabilities"]:
                if (record["controller"] == controller and record["criterion"] == "upright"
                        and record["probability"] is not None):
                    fall = 1 - record["probability"]
                    if worst is None or fall > worst[0]:
                        worst = (fall, point["point"])
        if worst is not None:
            out.append(f"Over the sweep, `{controller}` falls with probability up to "
                       f"{worst[0]:.3f} under the parameter uncertainty (at {point_text(worst[1])}).")
    return out


def _probability_table(doc: dict) -> pd.DataFrame:
    rows = []
    for point in doc["points"]:
        for record in point["probabilities"]:
            row = {"design": point_text(point["point"]) or "nominal",
                   "controller": record["controller"], "criterion": record["criterion"]}
            if record["probability"] is None:
                row.update(probability="not applicable", interval="")
            else:
                row.update(probability=record["probability"],
                           interval=f"{record['interval'][0]:.3f}–{record['interval'][1]:.3f}")
            row["samples"] = record["judged"]
            rows.append(row)
    return pd.DataFrame(rows)


def _fall_maps(res: StudyResults, doc: dict) -> list[Block]:
    points = doc["points"]
    if not points or not points[0]["point"]:
        return []
    axes = list(points[0]["point"])
    blocks: list[Block] = []
    for controller in res.config["controllers"]:
        fall = {}
        for point in points:
            record = next((r for r in point["probabilities"] if r["controller"] == controller
                           and r["criterion"] == "upright"), None)
            if record is not None and record["probability"] is not None:
                fall[tuple(point["point"][a] for a in axes)] = 1 - record["probability"]
        if not fall:
            continue
        x, y = axes[0], axes[1] if len(axes) > 1 else None
        others = axes[2:]
        facets = sorted({key[2:] for key in fall}) if others else [()]
        for facet in facets[:_MAX_MAPS]:
            keys = [k for k in fall if k[2:] == facet]
            xs = np.array(sorted({k[0] for k in keys}), float)
            ys = np.array(sorted({k[1] for k in keys}), float) if y else np.array([0.0])
            grid = np.full((len(ys), len(xs)), np.nan)
            for k in keys:
                i = int(np.searchsorted(ys, k[1])) if y else 0
                grid[i, int(np.searchsorted(xs, k[0]))] = fall[k]
            where = ", ".join(f"{label_for(a)} = {v:g}" for a, v in zip(others, facet))
            tag = "_".join(f"{v:g}" for v in facet)
            blocks.append(probability_map_plot(
                xs, ys, grid, x=x, y=y or "", name=f"fall_probability_{controller}{'_' + tag if tag else ''}.png",
                caption=f"Probability of falling of `{controller}` under the parameter uncertainty"
                        + (f" ({where})" if where else "")))
    return blocks


def uncertainty_section(res: StudyResults) -> list[Block]:
    """Probabilities with intervals, quantiles, convergence and the maps over a sweep."""
    doc = res.extras.get("uncertainty.json")
    if not doc:
        return []
    blocks: list[Block] = [Heading("Probability of falling"),
                           Paragraph(" ".join(uncertainty_statements(res)))]
    invalid = sum(p.get("invalid_samples", 0) for p in doc["points"])
    blocks.append(Paragraph(
        f"Uncertain parameters (independent): {_spread(res)}. {doc['samples']} samples (seed "
        f"{doc['seed']}) per design; each sample runs every scenario through the case pipeline "
        "with the controllers designed for the design itself (the robot as built, on a plant "
        "that differs from it). Intervals: Wilson score, 95 %."
        + (f" {invalid} samples make the study invalid (e.g. a negative mass from a normal "
           "tail) and are not counted." if invalid else "")))
    if not doc["points"]:
        return blocks
    blocks.append(Table(_probability_table(doc)))
    rows = []
    for point in doc["points"][:1] if doc["at"] == "sweep" else doc["points"]:
        for q in point["quantiles"]:
            row = {"controller": q["controller"], "scenario": q["scenario"],
                   "metric": label_for(q["metric"])}
            row.update({f"{float(k) * 100:g} %": v for k, v in q["quantiles"].items()})
            rows.append(row)
    if rows:
        blocks.append(Table(pd.DataFrame(rows), caption="Metric quantiles over the samples"
                            + (" (first sweep point)" if doc["at"] == "sweep" else "")))
    if doc["at"] != "sweep":
        curves = {}
        for c in doc["points"][0]["convergence"]:
            interval = np.array(c["interval"], float)
            curves[f"{c['controller']} · {c['criterion']}"] = (
                np.array(c["n"], float), np.array(c["probability"], float), interval[:, 0],
                interval[:, 1])
        if curves:
            blocks.append(convergence_plot(curves, name="uncertainty_convergence.png",
                                           caption="Estimated probabilities and their 95 % "
                                                   "intervals after the first n samples"))
    else:
        blocks += _fall_maps(res, doc)
    return blocks


# --- sensitivity --------------------------------------------------------------------------------

def sensitivity_statements(res: StudyResults) -> list[str]:
    """Which parameter matters most for each metric, in sentences."""
    doc = res.extras.get("sensitivity.json")
    if not doc:
        return []
    out = []
    names = doc["parameters"]
    for metric in doc["metrics"]:
        label = quantity_name(metric["spec"])
        sobol, morris = metric.get("sobol"), metric.get("morris")
        if sobol is not None and sobol["status"] == "ok":
            order = np.argsort(sobol["ST"])[::-1]
            top = int(order[0])
            text = (f"{label[0].upper() + label[1:]} depends most on `{names[top]}` (total Sobol "
                    f"index {sobol['ST'][top]:.2f} ± {sobol['ST_conf'][top]:.2f}, first-order "
                    f"{sobol['S1'][top]:.2f})")
            small = [names[i] for i in range(len(names))
                     if sobol["ST"][i] + sobol["ST_conf"][i] < 0.05]
            if small:
                verb = "barely matters" if len(small) == 1 else "barely matter"
                text += f"; {', '.join(f'`{s}`' for s in small)} {verb} (ST < 0.05)"
            out.append(text + ".")
        elif morris is not None and morris["status"] == "ok":
            top = int(np.argmax(morris["mu_star"]))
            out.append(f"{label[0].upper() + label[1:]} depends most on `{names[top]}` (Morris "
                       f"μ* {morris['mu_star'][top]:.3g} ± {morris['mu_star_conf'][top]:.2g}).")
        else:
            record = sobol or morris
            out.append(f"{label[0].upper() + label[1:]}: no indices ({record['message']}).")
    return out


def sensitivity_section(res: StudyResults) -> list[Block]:
    """Sobol and Morris indices as bars with intervals, and the table of them."""
    doc = res.extras.get("sensitivity.json")
    if not doc:
        return []
    names = doc["parameters"]
    ranges = ", ".join(f"`{p}` in [{lo:g}, {hi:g}]" for p, (lo, hi) in doc["ranges"].items())
    blocks: list[Block] = [
        Heading("Global sensitivity"),
        Paragraph(" ".join(sensitivity_statements(res))),
        Paragraph(f"Parameters uniform over {ranges}. Methods: {', '.join(doc['methods'])} "
                  f"(SALib), {doc['samples']} base samples, seed {doc['seed']}, intervals "
                  f"{doc['confidence'] * 100:g} % from {doc['resamples']} bootstrap resamples."),
    ]
    rows = []
    for k, metric in enumerate(doc["metrics"]):
        label = quantity_name(metric["spec"])
        sobol, morris = metric.get("sobol"), metric.get("morris")
        if sobol is not None and sobol["status"] == "ok":
            blocks.append(sensitivity_plot(
                names, {"first order S1": (np.array(sobol["S1"]), np.array(sobol["S1_conf"])),
                        "total ST": (np.array(sobol["ST"]), np.array(sobol["ST_conf"]))},
                ylabel="Sobol index [–]", name=f"sobol_{k}.png",
                caption=f"Sobol indices of {label} with {doc['confidence'] * 100:g} % intervals"))
        if morris is not None and morris["status"] == "ok":
            blocks.append(sensitivity_plot(
                names, {"μ*": (np.array(morris["mu_star"]), np.array(morris["mu_star_conf"])),
                        "σ": (np.array(morris["sigma"]), np.zeros(len(names)))},
                ylabel=f"elementary effect [{_unit_of(metric['spec'])}]", name=f"morris_{k}.png",
                caption=f"Morris screening of {label}: mean absolute effect μ* (interval) and "
                        "spread σ"))
        for i, name in enumerate(names):
            row = {"metric": label, "parameter": name}
            if sobol is not None and sobol["status"] == "ok":
                row.update(S1=sobol["S1"][i], S1_conf=sobol["S1_conf"][i], ST=sobol["ST"][i],
                           ST_conf=sobol["ST_conf"][i])
            if morris is not None and morris["status"] == "ok":
                row.update(mu_star=morris["mu_star"][i], mu_star_conf=morris["mu_star_conf"][i],
                           sigma=morris["sigma"][i])
            rows.append(row)
    if rows:
        blocks.append(Table(pd.DataFrame(rows)))
    return blocks


def _unit_of(spec: dict) -> str:
    label = label_for(spec.get("metric") or spec.get("parameter") or str(spec.get("derived")))
    if label.endswith("]") and "[" in label:
        return label[label.rindex("[") + 1:-1]
    return "–"


def design_sections(res: StudyResults) -> list[Block]:
    """The three sections, those the study has, in the order they ran."""
    return [*optimize_section(res), *uncertainty_section(res), *sensitivity_section(res)]

