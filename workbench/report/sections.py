"""The sections of a study report, each a pure function of :class:`StudyResults` to blocks."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from workbench.control.requirements import Requirements
from workbench.report.document import Block, Bullets, Heading, Paragraph, Table
from workbench.params import BallbotParams
from workbench.report.figures import (MapPanel, Response, design_map_plot, label_for, pareto_front,
                                      pareto_plot, sweep_plot, time_response_plot)
from workbench.study.paths import PathError, get_path
from workbench.report.results_data import StudyResults, truthy

__all__ = ["title_section", "controller_table", "summary_section", "limits_section", "requirements_matrix", "requirements_section",
           "sweep_section", "responses_section", "pareto_section", "cases_section",
           "response_of", "nominal_cases", "design_map_section", "nominal_value", "case_failed"]

_CASE_COLUMNS = ["fell", "max_pitch_deg", "pitch_overshoot_deg", "settling_time_s", "peak_torque_Nm",
                 "saturated_fraction", "failed_steps"]
_MAX_ROWS = 60
_SWEEP_METRICS = ("max_pitch_deg", "peak_torque_Nm", "settling_time_s")


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in str(text)).strip("_").lower()[:60]


def title_section(res: StudyResults) -> list[Block]:
    """Title and the study's own description (what question it asks)."""
    return [Heading(f"Study `{res.name}`", 1),
            Paragraph((res.config.get("description") or "").strip() or "(no description)")]


def _flatten(spec: dict, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for key, value in spec.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        elif value is not None:
            out[f"{prefix}{key}"] = " ".join(map(str, value)) if isinstance(value, list) else value
    return out


def controller_table(config: dict) -> pd.DataFrame:
    """Controller settings as a table: one row per setting (nested ones dotted), one column per
    controller; settings a controller leaves unset are blank."""
    flat = {name: _flatten(spec) for name, spec in config["controllers"].items()}
    keys: list[str] = []
    for values in flat.values():
        keys += [k for k in values if k not in keys]
    return pd.DataFrame([{"setting": k, **{name: values.get(k, "") for name, values in flat.items()}}
                         for k in keys])


def summary_section(res: StudyResults) -> list[Block]:
    """Run record, the model and the controller settings, the swept parameters."""
    m = res.manifest
    model = res.config["model"]
    params = model.get("params") or {}
    blocks: list[Block] = [
        Heading("Run and settings"),
        Paragraph(f"{m['cases']} cases, {len(res.limits)} limits, {m['wall_time_s']:.1f} s "
                  f"({m['executor']} executor, {m['workers']} worker(s)); config hash "
                  f"`{m['config_hash'][:12]}`, git `{(m.get('git_sha') or 'unknown')[:12]}`"
                  + (" (uncommitted changes)" if m.get("git_dirty") else "") + "."),
        Bullets(tuple(
            [f"model: **{model['kind']}**, slope {model.get('slope_deg', 0)}°, friction "
             f"`{model.get('friction', 'auto')}`, "
             + (f"motor drive (peak {res.torque_limit_Nm:.3g} N·m at the input, see Drive); "
                if model.get("drive") else f"torque limit {model.get('torque_limit_Nm')} N·m; ")
             + ("parameters: Table 3.2 defaults" if not params else
                "parameters changed from Table 3.2: " + ", ".join(f"`{k}` = {v}" for k, v in params.items()))]
            + _loop_lines(res.config)
        )),
        Table(controller_table(res.config), caption="Controllers"),
    ]
    if res.swept:
        values = {c: sorted(res.cases[c].dropna().unique()) for c in res.swept}
        blocks.append(Paragraph("Swept: " + "; ".join(
            f"`{c}` ({len(v)} values, {v[0]:g} … {v[-1]:g})" for c, v in values.items()) + "."))
    return blocks


def _loop_lines(config: dict) -> list[str]:
    """What stands between the robot and the controller: delays, sensors, estimator."""
    lines = []
    timing = config.get("timing")
    if timing:
        lines.append("loop timing: computation delay "
                     f"{1e3 * timing.get('computation_delay_s', 0.0):g} ms, transport delay "
                     f"{1e3 * timing.get('transport_delay_s', 0.0):g} ms")
    estimator = config.get("estimator")
    if estimator and estimator.get("kind", "none") != "none":
        imu = (config.get("sensors") or {}).get("imu") or {}
        lines.append(f"estimator: {estimator['kind']}"
                     + (f" ({estimator.get('form', 'steady_state')})" if estimator["kind"] == "kalman" else "")
                     + f" on an IMU at {imu.get('rate_hz', 500):g} Hz and the drive encoders")
    return lines


def limits_section(res: StudyResults) -> list[Block]:
    """The stability-limits table."""
    if not res.limits:
        return []
    rows = []
    for lim in res.limits:
        values = ", ".join(f"{c['value']:.4g} ({c['direction'].replace('_', ' ')})" for c in lim["crossings"])
        rows.append({
            "parameter": lim["parameter"], "controller": lim["controller"],
            "criterion": lim["criterion"], "gain": lim["gain"],
            "range": f"[{lim['range'][0]:g}, {lim['range'][1]:g}]",
            "limit(s)": values or lim["status"].replace("_", " "),
            "tolerance": lim["tolerance"], "evaluations": lim["evaluations"],
        })
    return [Heading("Stability limits"),
            Paragraph("Found by scanning the range and refining every change of the criterion to the "
                      "tolerance (`holds below` = the criterion holds for smaller values; `gain: fixed` "
                      "keeps the nominal design, `retuned` redesigns at every value)."),
            Table(pd.DataFrame(rows))]


def _torque_bound(res: StudyResults) -> float:
    """The study's drive limit [N m] (no bound for old folders without one)."""
    return res.torque_limit_Nm if math.isfinite(res.torque_limit_Nm) else 1e9


def requirements_matrix(res: StudyResults) -> pd.DataFrame:
    """Pass counts per (controller, scenario) for each requirement the case metrics can judge.

    Requirements are the thesis's (3.1.2, Table 7.1) with the study's motor limit: upright,
    linear closed loop stable, peak commanded torque within the limit; for velocity pulses also
    pitch overshoot ≤ 10° and pitch settling time inside 5–6 s. Cells read "passed/judged".
    """
    req = Requirements()
    cases = res.cases
    if cases.empty or "scenario" not in cases:
        return pd.DataFrame()
    rows = []
    lo, hi = req.settling_window_s
    for (controller, scenario), group in cases.groupby(["controller", "scenario"], sort=False, dropna=False):
        if not isinstance(scenario, str):
            continue
        ok = group["error"].isna() | (group["error"].astype(str) == "")
        kind = str(group["scenario_kind"].iloc[0])
        row = {"controller": controller, "scenario": scenario}
        row["upright"] = f"{int((~truthy(group['fell']) & ok).sum())}/{len(group)}"
        row["linear stable"] = f"{int((group['cl_max_real_pole'] < 0).sum())}/{len(group)}"
        limit = _torque_bound(res)
        row[f"torque ≤ {limit:g} N·m"] = (
            f"{int((group['peak_torque_Nm'] <= limit + 1e-9).sum())}/{len(group)}")
        if kind == "velocity_pulse":
            row[f"overshoot ≤ {req.max_pitch_overshoot_deg:g}°"] = (
                f"{int((group['pitch_overshoot_deg'] <= req.max_pitch_overshoot_deg).sum())}/{len(group)}")
            inside = group["settling_time_s"].between(lo, hi)
            row[f"settling in {lo:g}–{hi:g} s"] = f"{int(inside.sum())}/{len(group)}"
        else:
            row[f"overshoot ≤ {req.max_pitch_overshoot_deg:g}°"] = "n/a"
            row[f"settling in {lo:g}–{hi:g} s"] = "n/a"
        rows.append(row)
    return pd.DataFrame(rows)


def requirements_section(res: StudyResults) -> list[Block]:
    """Requirements pass/fail matrix."""
    matrix = requirements_matrix(res)
    if matrix.empty:
        return []
    return [Heading("Requirements"),
            Paragraph("Cases passing each requirement (thesis 3.1.2 / Table 7.1, with this study's "
                      "motor limit); overshoot and settling are judged on velocity steps only, as in "
                      "the thesis; `n/a` where a requirement does not apply to the scenario."),
            Table(matrix)]


def _slice(frame: pd.DataFrame, parameter: str, others: list[str]) -> tuple[pd.DataFrame, str]:
    """Rows where the other swept parameters sit at their middle value (for line plots)."""
    note = []
    for other in others:
        values = np.sort(frame[other].dropna().unique())
        if len(values) > 12:
            return frame, " (other parameters vary: points, not a slice)"
        middle = values[len(values) // 2]
        frame = frame[np.isclose(frame[other], middle)]
        note.append(f"`{other}` = {middle:g}")
    return frame, (" at " + ", ".join(note)) if note else ""


def sweep_section(res: StudyResults) -> list[Block]:
    """Metric-vs-parameter plots with limit markers and requirement bounds."""
    if not res.swept or res.cases.empty or "scenario" not in res.cases:
        return []
    req = Requirements()
    blocks: list[Block] = [Heading("Sweeps")]
    cases = res.cases[res.cases["scenario"].notna()]
    for parameter in res.swept:
        others = [c for c in res.swept if c != parameter]
        sliced, note = _slice(cases, parameter, others)
        lims = [(f"{lim['controller']} · {lim['criterion']}", c["value"]) for lim in res.limits
                if lim["parameter"] == parameter for c in lim["crossings"]]
        for metric in _SWEEP_METRICS:
            if metric not in sliced or sliced[metric].isna().all():
                continue
            limit = _torque_bound(res)
            bound = {"peak_torque_Nm": (f"torque limit {limit:g} N·m", limit)}.get(metric)
            if metric == "settling_time_s":
                bound = (f"settling ≤ {req.settling_window_s[1]:g} s (velocity steps)", req.settling_window_s[1])
            blocks.append(sweep_plot(
                sliced, parameter, metric, group=["controller", "scenario"],
                name=f"sweep_{_slug(parameter)}_{metric}.png", limits=lims, bound=bound,
                caption=f"{label_for(metric)} against {label_for(parameter)}{note}; crosses: fell"))
    return blocks


_MAP_METRIC = "max_pitch_deg"
_MAX_MAPS = 12
_MAX_FACETS = 6


def nominal_value(res: StudyResults, path: str) -> float | None:
    """The study's own value of a swept parameter (the design it sweeps around), or None.

    The resolved configuration holds every value the file gave or the schema defaulted; the
    robot's parameters left out of ``model.params`` are Table 3.2's.
    """
    try:
        value = get_path(res.config, path)
    except (PathError, KeyError, IndexError, TypeError):
        value = None
    if value is None and path.startswith("model.params."):
        value = getattr(BallbotParams(), path.rsplit(".", 1)[-1], None)
    try:
        return float(value) if value is not None else None
    except (TypeError, ValueError):
        return None


def case_failed(frame: pd.DataFrame) -> np.ndarray:
    """Cases that fell or could not be designed or run."""
    fell = truthy(frame["fell"]).to_numpy() if "fell" in frame else np.zeros(len(frame), bool)
    if "error" in frame:
        fell = fell | (frame["error"].notna() & (frame["error"].astype(str) != "")).to_numpy()
    return fell


def _grid(frame: pd.DataFrame, column: str) -> np.ndarray:
    return np.sort(frame[column].dropna().unique().astype(float))


def _panel(frame: pd.DataFrame, x: str, y: str, title: str, xs: np.ndarray, ys: np.ndarray,
           nominal_here: bool = True) -> MapPanel:
    metric = np.full((len(ys), len(xs)), np.nan)
    fell = np.zeros((len(ys), len(xs)), bool)
    failed = case_failed(frame)
    for (xv, yv, value, bad) in zip(frame[x].to_numpy(float), frame[y].to_numpy(float),
                                    frame[_MAP_METRIC].to_numpy(float), failed):
        i, j = int(np.argmin(np.abs(ys - yv))), int(np.argmin(np.abs(xs - xv)))
        # Several cases in one cell (a parameter held out of the map): the worst one counts.
        metric[i, j] = value if np.isnan(metric[i, j]) else max(metric[i, j], value)
        fell[i, j] |= bool(bad)
    return MapPanel(title, xs, ys, metric, fell, nominal_here)


def design_map_section(res: StudyResults) -> list[Block]:
    """2-D maps over every pair of swept parameters (issue: answers a sweep's headline at a glance).

    For each (controller, scenario) and pair (x, y): max |pitch| as a heat map, fallen designs
    shaded, their boundary drawn, limits on x or y as lines, the nominal design marked; one panel
    per value of a third swept parameter; further parameters held at their middle value. Of
    zipped parameters (which move together) only the first is an axis; at most 12 maps.
    """
    # Zipped parameters move together (one axis: e.g. a motor choice): only the first of each zip
    # group gets a map axis.
    zipped = list(((res.config.get("sweep") or {}).get("zip") or {}))
    grid_params = [c for c in res.swept if 2 <= res.cases[c].nunique() <= 12
                   and (c not in zipped or c == zipped[0])]
    if len(grid_params) < 2 or res.cases.empty or "scenario" not in res.cases \
            or _MAP_METRIC not in res.cases:
        return []
    cases = res.cases[res.cases["scenario"].notna()]
    blocks: list[Block] = []
    pairs = [(a, b) for i, a in enumerate(grid_params) for b in grid_params[i + 1:]]
    for (controller, scenario), group in cases.groupby(["controller", "scenario"], sort=False):
        for x, y in pairs:
            if len(blocks) >= _MAX_MAPS:
                break
            rest = [c for c in grid_params if c not in (x, y)]
            facet = rest[0] if rest else None
            held = rest[1:]
            frame, note = _slice(group, x, held) if held else (group, "")
            xs, ys = _grid(frame, x), _grid(frame, y)
            if facet is None:
                panels = [_panel(frame, x, y, f"{controller} · {scenario}", xs, ys)]
            else:
                values = _grid(frame, facet)
                if len(values) > _MAX_FACETS:
                    values = values[np.linspace(0, len(values) - 1, _MAX_FACETS).round().astype(int)]
                home = nominal_value(res, facet)
                panels = [_panel(frame[np.isclose(frame[facet], v)], x, y,
                                 f"{label_for(facet)} = {v:g}", xs, ys,
                                 home is None or bool(np.isclose(v, home))) for v in values]
            lims = [("x" if lim["parameter"] == x else "y", f"{lim['controller']} · {lim['criterion']}",
                     c["value"]) for lim in res.limits if lim["parameter"] in (x, y)
                    and lim["controller"] == controller for c in lim["crossings"]]
            n_fell = int(sum(p.fell.sum() for p in panels))
            n_all = int(sum((np.isfinite(p.metric) | p.fell).sum() for p in panels))
            blocks.append(design_map_plot(
                panels, x=x, y=y, metric=_MAP_METRIC, limits=lims,
                nominal=(nominal_value(res, x), nominal_value(res, y)),
                name=f"map_{_slug(controller)}_{_slug(scenario)}_{_slug(x.rsplit('.', 1)[-1])}"
                     f"_{_slug(y.rsplit('.', 1)[-1])}.png",
                caption=f"{controller} · {scenario}: {label_for(_MAP_METRIC)} over "
                        f"{label_for(x)} × {label_for(y)}"
                        + (f", one panel per {label_for(facet)}" if facet else "") + note
                        + f"; hatched: fell ({n_fell} of {n_all} designs); star: nominal design"))
    return [Heading("Design maps"), *blocks] if blocks else []


def response_of(res: StudyResults, case_id: str, label: str) -> Response | None:
    """Pitch, ball rate and torque of a stored trajectory (None when not stored)."""
    data = res.trajectory(case_id)
    if data is None:
        return None
    names = res.state_names
    x = data["x"]
    if "psi" in names:
        pitch = np.degrees(x[:, names.index("psi")])
        rate = x[:, names.index("theta_dot" if "theta_dot" in names else "phi_dot")]
    else:  # 3-D: tilt magnitude and ball speed along the reference direction
        pitch = np.degrees(np.hypot(x[:, names.index("psi_x")], x[:, names.index("psi_y")]))
        rate = np.hypot(x[:, names.index("theta_x_dot")], x[:, names.index("theta_y_dot")])
    t = data["t"]
    u = data.get("u_cmd", data["u"])
    return Response(label, t, pitch, rate, data.get("theta_dot_ref"), t[: len(u)], u)


def nominal_cases(res: StudyResults) -> pd.DataFrame:
    """One case per (controller, scenario): the first design point in expansion order."""
    cases = res.cases[res.cases["scenario"].notna()] if "scenario" in res.cases else res.cases
    if cases.empty:
        return cases
    first_point = cases.iloc[0][res.swept] if res.swept else None
    if first_point is not None:
        mask = np.ones(len(cases), bool)
        for column in res.swept:
            mask &= np.isclose(cases[column].to_numpy(float), float(first_point[column]))
        cases = cases[mask]
    return cases.drop_duplicates(["controller", "scenario"])


def responses_section(res: StudyResults, max_scenarios: int = 10) -> list[Block]:
    """Time responses per scenario at the nominal design point, controllers overlaid."""
    chosen = nominal_cases(res)
    if chosen.empty:
        return []
    blocks: list[Block] = []
    for scenario, group in list(chosen.groupby("scenario", sort=False))[:max_scenarios]:
        responses = [r for r in (response_of(res, row.case_id, row.controller)
                                 for row in group.itertuples()) if r is not None]
        if not responses:
            continue
        where = ""
        if res.swept:
            where = " at " + ", ".join(f"`{c}` = {group.iloc[0][c]:g}" for c in res.swept)
        fell = [row.controller for row in group.itertuples() if str(row.fell).lower() == "true"]
        blocks.append(time_response_plot(
            responses, name=f"response_{_slug(scenario)}.png", torque_limit_Nm=res.torque_limit_Nm,
            caption=f"{scenario}{where}: pitch, ball rate (dotted: reference) and commanded torque"
                    + (f"; fell: {', '.join(fell)}" if fell else "")))
    return [Heading("Time responses"), *blocks] if blocks else []


def pareto_section(res: StudyResults) -> list[Block]:
    """Peak torque against settling time over the design points (two-objective trade)."""
    if not res.swept or res.cases.empty:
        return []
    cases = res.cases[res.cases["scenario"].notna() & ~truthy(res.cases["fell"])]
    blocks: list[Block] = []
    for scenario, group in cases.groupby("scenario", sort=False):
        group = group.dropna(subset=["peak_torque_Nm", "settling_time_s"])
        if len(group) < 3:
            continue
        front = group[pareto_front(group["peak_torque_Nm"].to_numpy(), group["settling_time_s"].to_numpy())]
        blocks.append(pareto_plot(group, "peak_torque_Nm", "settling_time_s", group="controller",
                                  name=f"pareto_{_slug(scenario)}.png",
                                  bounds={"peak_torque_Nm": res.torque_limit_Nm},
                                  caption=f"{scenario}: peak torque against settling time of every "
                                          f"upright design; {len(front)} on the Pareto front"))
        blocks.append(Table(front[res.swept + ["controller", "peak_torque_Nm", "settling_time_s"]]
                            .sort_values("peak_torque_Nm").head(15),
                            caption=f"Pareto-optimal designs for {scenario} (up to 15)"))
        if len(blocks) >= 6:
            break
    return [Heading("Trade-off (Pareto)"), *blocks] if blocks else []


def cases_section(res: StudyResults) -> list[Block]:
    """Per (controller, scenario) tables of the main metrics."""
    cases = res.cases
    if cases.empty:
        return []
    blocks: list[Block] = [Heading("Cases")]
    errors = cases[cases["error"].notna() & (cases["error"].astype(str) != "")] if "error" in cases else []
    if len(errors):
        blocks.append(Paragraph(f"{len(errors)} case(s) could not be designed or run; see the `error` "
                                "column of `cases.csv`."))
    for (controller, scenario), group in cases.groupby(["controller", "scenario"], sort=False, dropna=False):
        blocks.append(Heading(f"{controller} · {scenario if isinstance(scenario, str) else 'linear only'}", 3))
        blocks.append(Paragraph(f"{int(truthy(group['fell']).sum())} of {len(group)} fell."))
        shown = group[res.swept + [c for c in _CASE_COLUMNS if c in group]].head(_MAX_ROWS)
        blocks.append(Table(shown))
        if len(group) > _MAX_ROWS:
            blocks.append(Paragraph(f"(first {_MAX_ROWS} of {len(group)} rows; all are in `cases.csv`)"))
    return blocks

