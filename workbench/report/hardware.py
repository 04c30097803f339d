"""Report sections for the robot's hardware: which drives, sensors and loop timings keep it
upright (and with what margin), the motors' torque–speed envelope with every run's operating
points, the estimator against the truth, and the noise requirement measured on the nonlinear
loop."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from workbench.report.document import Block, Bullets, Heading, Paragraph, Table
from workbench.report.figures import envelope_plot, estimate_plot, noise_gain_plot
from workbench.report.results_data import StudyResults, truthy
from workbench.report.sections import nominal_cases
from workbench.study.build import build_model
from workbench.study.schema import ModelSpec

__all__ = ["hardware_sections", "verdict_table", "drive_section", "estimation_section",
           "noise_section"]

_MAX_ROWS = 40


def _has_hardware(res: StudyResults) -> bool:
    config = res.config
    return bool(config["model"].get("drive") or config.get("timing") or config.get("estimator"))


def _current_limit(res: StudyResults) -> pd.Series | None:
    drive = res.config["model"].get("drive")
    if not drive:
        return None
    column = "model.drive.current_limit_A"
    if column in res.cases:
        return res.cases[column].astype(float)
    return pd.Series(float(drive["current_limit_A"]), index=res.cases.index)


def verdict_table(res: StudyResults) -> pd.DataFrame:
    """One row per design (swept values × controller): upright in every scenario, worst tilt,
    current margin (1 − peak current / limit), worst voltage-limited fraction and estimate error;
    upright designs first, the largest margin first."""
    cases = res.cases[res.cases["scenario"].notna()].copy()
    if cases.empty:
        return pd.DataFrame()
    cases["upright"] = ~truthy(cases["fell"]) & cases["error"].isna()
    limit = _current_limit(res)
    keys = [c for c in res.swept if c in cases] + ["controller"]
    aggregations = {"upright": ("upright", "all"), "worst max |pitch| [deg]": ("max_pitch_deg", "max"),
                    "scenarios": ("scenario", "nunique")}
    if limit is not None:
        cases["current margin"] = 1.0 - cases["peak_motor_current_A"] / limit.loc[cases.index]
        aggregations["current margin [–]"] = ("current margin", "min")
        aggregations["max time voltage-limited [–]"] = ("voltage_limited_fraction", "max")
        aggregations["max supply energy [J]"] = ("supply_energy_J", "max")
    if "estimation_rms_pitch_deg" in cases:
        aggregations["max RMS tilt-estimate error [deg]"] = ("estimation_rms_pitch_deg", "max")
    table = cases.groupby(keys, sort=False, dropna=False).agg(**aggregations).reset_index()
    order = ["upright"] + (["current margin [–]"] if limit is not None else []) \
        + ["worst max |pitch| [deg]"]
    ascending = [False] + ([False] if limit is not None else []) + [True]
    return table.sort_values(order, ascending=ascending, kind="stable")


def _short_names(columns: list[str]) -> dict[str, str]:
    """Dotted paths by their last part where that is unambiguous."""
    leaves = [c.rsplit(".", 1)[-1] for c in columns]
    return {c: (leaf if leaves.count(leaf) == 1 else c) for c, leaf in zip(columns, leaves)}


def by_choice_table(res: StudyResults, table: pd.DataFrame) -> pd.DataFrame:
    """For every swept value: how many of the designs with it stay upright."""
    rows = []
    for column in [c for c in res.swept if c in table]:
        for value, group in table.groupby(column, sort=True):
            rows.append({"choice": column, "value": value, "upright": int(group["upright"].sum()),
                         "designs": len(group)})
    return pd.DataFrame(rows)


def _verdict_section(res: StudyResults) -> list[Block]:
    table = verdict_table(res)
    if table.empty:
        return []
    upright = int(table["upright"].sum())
    lines = [f"{upright} of {len(table)} designs (hardware choices × controller) keep the robot "
             f"upright in every scenario."]
    choices = by_choice_table(res, table)
    if not choices.empty:
        never = choices[choices["upright"] == 0]
        always = choices[choices["upright"] == choices["designs"]]
        if not never.empty:
            lines.append("No design stays upright with " + "; ".join(
                f"`{r.choice}` = {r.value:g}" for r in never.itertuples()) + ".")
        if not always.empty and upright < len(table):
            lines.append("Every design stays upright with " + "; ".join(
                f"`{r.choice}` = {r.value:g}" for r in always.itertuples()) + ".")
    if upright and "current margin [–]" in table:
        best = table.iloc[0]
        where = ", ".join(f"`{c}` = {best[c]:g}" for c in res.swept if c in table)
        lines.append(f"The largest current margin among them: {best['current margin [–]']:.0%} "
                     f"({where or 'the nominal design'}, `{best['controller']}`).")
    blocks: list[Block] = [Heading("Which hardware keeps it upright"), Paragraph(" ".join(lines))]
    if not choices.empty:
        blocks.append(Table(choices, caption="Designs that stay upright, by each choice"))
    shown = table.head(_MAX_ROWS).rename(columns=_short_names(list(table.columns)))
    blocks.append(Table(shown, caption="Upright designs first, largest current margin first "
                        "(margin: 1 − peak motor current / current limit, worst scenario)"
                        + (f"; the first {_MAX_ROWS} of {len(table)}" if len(table) > _MAX_ROWS else "")))
    return blocks


def _nominal_model(res: StudyResults):
    return build_model(ModelSpec.model_validate(res.config["model"]))


def drive_section(res: StudyResults) -> list[Block]:
    """The motor, its envelope at the input and the operating points of the nominal runs."""
    drive = res.config["model"].get("drive")
    if not drive:
        return []
    model = _nominal_model(res)
    motor = model.drive.motor
    gearing = float(model.input_gearing()[0])
    blocks: list[Block] = [
        Heading("Drive"),
        Bullets((
            f"motor: k_t = {motor.torque_constant_Nm_A:g} N·m/A, R = {motor.resistance_ohm:g} Ω, "
            f"L = {motor.inductance_H:g} H, current limit {motor.current_limit_A:g} A, rotor "
            f"{motor.rotor_inertia_kgm2:g} kg·m²; gear {motor.gear_ratio:g}:1 at η = "
            f"{motor.gear_efficiency:g}; supply {motor.supply_voltage_V:g} V",
            f"at the wheel: stall torque n η k_t V/R = {motor.stall_torque_Nm:.3g} N·m, peak "
            f"(current-limited) {motor.peak_torque_Nm:.3g} N·m, no-load speed V/(k_t n) = "
            f"{motor.no_load_speed_rad_s:.3g} rad/s",
            f"at the input ({'ball-equivalent, ' if model.name == 'planar' else ''}×{abs(gearing):.3g}): "
            f"peak torque {model.drive.torque_limit_Nm:.3g} N·m — the bound the MPC and tuner keep; "
            "the loop saturates on the speed-dependent envelope",
        )),
    ]
    chosen = nominal_cases(res)
    points = {}
    for row in chosen.itertuples():
        data = res.trajectory(row.case_id)
        if data is None:
            continue
        x = np.asarray(data["x"], float)
        rate = np.array(model.drive_rate_p.map(x.shape[0])(x.T, model.p)).reshape(-1, model.nu)
        n = min(len(data["u"]), len(rate))
        points[f"{row.controller} · {row.scenario}"] = (rate[:n, 0], np.asarray(data["u"], float)[:n, 0])
    reach = max([np.max(np.abs(s)) for s, _ in points.values()], default=1.0)
    limit_speed = motor.no_load_speed_rad_s / abs(gearing)
    speed = np.linspace(-1.2 * max(reach, 0.2 * limit_speed), 1.2 * max(reach, 0.2 * limit_speed), 400)
    lo_w, hi_w = motor.wheel_torque_bounds(gearing * speed)
    lo, hi = np.minimum(gearing * lo_w, gearing * hi_w), np.maximum(gearing * lo_w, gearing * hi_w)
    blocks.append(envelope_plot(speed, lo, hi, points, name="drive_envelope.png",
                                caption="Torque–speed envelope of the nominal drive at the input, "
                                        "with the operating points (period means) of the nominal runs"))
    return blocks


def estimation_section(res: StudyResults) -> list[Block]:
    """The estimator: error statistics and estimate against truth in the nominal runs."""
    estimator = res.config.get("estimator")
    if not estimator or estimator.get("kind", "none") == "none":
        return []
    cases = res.cases[res.cases["scenario"].notna()]
    table = cases.groupby(["controller", "scenario"], sort=False).agg(
        **{"mean RMS tilt error [deg]": ("estimation_rms_pitch_deg", "mean"),
           "max RMS tilt error [deg]": ("estimation_rms_pitch_deg", "max"),
           "diverged": ("estimator_diverged", lambda s: int(truthy(s).sum())),
           "cases": ("case_id", "count")}).reset_index()
    kind = estimator["kind"] + (f" ({estimator.get('form', 'steady_state')})"
                                if estimator["kind"] == "kalman" else "")
    sensors = res.config.get("sensors") or {}
    imu = sensors.get("imu") or {}
    blocks: list[Block] = [
        Heading("Estimation"),
        Paragraph(f"The controllers act on the {kind} estimate from the IMU "
                  f"({imu.get('rate_hz', 500):g} Hz) and the drive encoders, not on the true state."),
        Table(table),
    ]
    chosen = nominal_cases(res)
    names = res.state_names
    # Planar: the pitch; 3-D: pitch (ψy) and roll (ψx), one figure each.
    tilts = ((("psi", "pitch"),) if "psi" in names else (("psi_y", "pitch"), ("psi_x", "roll")))
    for scenario, group in list(chosen.groupby("scenario", sort=False))[:3]:
        for state, label in tilts:
            truth, estimates, t = None, {}, None
            for row in group.itertuples():
                data = res.trajectory(row.case_id)
                if data is None or "x_estimate" not in data:
                    continue
                t = np.asarray(data["t"], float)
                column = names.index(state)
                truth = np.degrees(np.asarray(data["x"], float)[:, column])
                estimates[row.controller] = np.degrees(np.asarray(data["x_estimate"], float)[:, column])
            if truth is not None:
                slug = "".join(ch if ch.isalnum() else "_" for ch in str(scenario)).lower()[:60]
                suffix = "" if state == "psi" else f"_{label}"
                blocks.append(estimate_plot(
                    t, truth, estimates, name=f"estimate_{slug}{suffix}.png", angle=label,
                    caption=f"{scenario}: true {label} and the estimates the controllers acted on "
                            "(first controller's truth)"))
    return blocks


def noise_section(res: StudyResults) -> list[Block]:
    """The noise requirement: the linear figure next to the measured one."""
    data = res.extras.get("noise.json")
    if not data:
        return []
    rows, blocks = [], []
    for name, c in data["controllers"].items():
        if "error" in c:
            rows.append({"controller": name, "error": c["error"]})
            continue
        need = c["required_attenuation"]
        rows.append({
            "controller": name, "band": f"{c['requirement_hz']:g}–{c['sample_hz'] / 2:g} Hz",
            "linear (continuous)": c["continuous_attenuation"],
            "linear (sampled)": c["sampled_attenuation"],
            "measured (nonlinear)": c["simulated_attenuation"], "required": need,
            "meets it": (None if math.isnan(c["simulated_attenuation"])
                         else bool(c["simulated_attenuation"] >= need)),
            "noise torque RMS [N·m]": c["torque_rms_Nm"],
        })
        f = np.asarray(c["frequency_hz"])
        blocks.append(noise_gain_plot(
            {"measured on the nonlinear loop": (f, np.asarray(c["simulated_gain"])),
             "linear, sampled": (f, np.asarray(c["sampled_gain"])),
             "linear, continuous (requirement table)": (f, np.asarray(c["continuous_gain"]))},
            required_gain=1 - need, name=f"noise_{name}.png",
            caption=f"`{name}`: pitch-sensor noise to pitch above {c['requirement_hz']:g} Hz "
                    f"({data['noise_deg_rms']:g}° RMS noise, {data['duration_s']:g} s at "
                    f"{data['sample_hz']:g} Hz)"))
    return [Heading("Noise attenuation, measured"),
            Paragraph("Attenuation 1 − max |T| of pitch-sensor noise over the band, from the "
                      "linear loop (continuous, as the requirement table; and sampled at the "
                      "measurement's rate) and measured on the nonlinear loop (Welch estimate)."),
            Table(pd.DataFrame(rows)), *blocks]


def hardware_sections(res: StudyResults) -> list[Block]:
    """All hardware sections present in the results, verdict first."""
    blocks = _verdict_section(res) if _has_hardware(res) else []
    return [*blocks, *drive_section(res), *estimation_section(res), *noise_section(res)]
