"""The thesis-reproduction report: every printed number next to the workbench's, with reasons.

Inputs are saved results only: the study folders written by ``workbench reproduce`` under
``results/thesis/`` and the copy of ``studies/thesis/printed.yaml`` (the numbers the thesis
prints, with their locations). Each row of the discrepancy table is *agrees* (within 2 % or
half a unit of the last printed digit, whichever is larger), *differs*, or *not checkable* (the
thesis prints no input that would determine it). Reasons are derived from the results and from
identities the printed numbers must satisfy — never by tuning a parameter until a number fits.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from workbench.control.lqr import augment_integral
from workbench.params import BallbotParams
from workbench.report.document import Block, Bullets, Heading, Paragraph, Table
from workbench.report.figures import pole_zero_plot, sweep_plot, time_response_plot
from workbench.report.results_data import StudyResults, load_results, truthy
from workbench.report.sections import response_of
from workbench.report.writer import write_report
from workbench.study.results import atomic_write_text

__all__ = ["Row", "discrepancy_rows", "build_thesis_report", "THESIS_STUDIES", "agrees",
           "implied_state_matrix", "plateau_torque_Nm"]

THESIS_STUDIES = ("thesis_linear", "thesis_friction", "thesis_com", "thesis_mass", "thesis_slope",
                  "thesis_velocity")
_REL = 0.02


@dataclass(frozen=True)
class Row:
    """One printed number against the workbench's."""

    id: str
    quantity: str
    location: str
    thesis: str
    workbench: str
    verdict: str  # agrees | differs | not checkable
    reason: str


def agrees(ours: float, printed: float, decimals: int | None = None) -> bool:
    """Within 2 % of the printed value, or half a unit of its last printed digit."""
    slack = _REL * abs(printed)
    if decimals is not None:
        slack = max(slack, 0.5 * 10.0 ** (-decimals))
    return abs(ours - printed) <= max(slack, 1e-12)


def _decimals(value: float) -> int:
    text = repr(float(value))
    return len(text.split(".")[1].rstrip("0")) if "." in text else 0


def _g(v: float, digits: int = 4) -> str:
    return f"{v:.{digits}g}"


def implied_state_matrix(R: np.ndarray) -> np.ndarray:
    """The A a printed controllability matrix R = [B, AB, A²B, A³B] implies.

    With the state (θ, ψ, θ̇, ψ̇) rows 1–2 of A are [0 0 1 0], [0 0 0 1] and the first column
    of rows 3–4 is zero (θ does not appear in the dynamics); the remaining six entries follow
    from A·R[:, :3] = R[:, 1:], three equations per row.
    """
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    for i in (2, 3):
        A[i, 1:] = np.linalg.solve(R[1:, :3].T, R[i, 1:])
    return A


def plateau_torque_Nm(traj: dict, start_s: float, hold_s: float) -> float:
    """Mean commanded torque over the second half of a velocity step's hold [N m]."""
    t = traj["t"][: len(traj["u"])]
    u = traj.get("u_cmd", traj["u"])[:, 0]
    window = (t >= start_s + 0.5 * hold_s) & (t < start_s + hold_s)
    return float(np.mean(u[window]))


def _poles_rows(lin: dict, printed: dict) -> list[Row]:
    ours = np.array([complex(*p) for p in lin["open_loop_poles"]], dtype=complex)
    ours = ours[np.argsort(ours.real)]
    pr = np.sort(np.asarray(printed["open_loop_poles"]["values"], float))
    R = np.asarray(printed["controllability_matrix"]["rows"], float)
    Rc = R.copy()
    Rc[1, 1] = Rc[3, 0]  # the identity R(2,2) = R(4,1); see the controllability rows
    implied = np.sort(np.linalg.eigvals(implied_state_matrix(Rc)).real)
    B3 = float(np.asarray(lin["B"])[2, 0])
    reason = (f"Table 3.2 with the thesis's own E, G and F = 0 gives 0, 0, ±{abs(ours[0].real):.4g}: "
              "an undamped model has its poles in ± pairs, the printed set is not symmetric, so it "
              "needs velocity damping that §4.1.4 (F = 0) excludes. The printed controllability "
              "matrix implies, through A·[B AB A²B] = [AB A²B A³B], a plant with poles "
              + ", ".join(_g(v) for v in implied) + f" (close to the printed ones) and B(3) = "
              f"{R[2, 0]:g} against {B3:.4g} from Table 3.2: poles and matrix come from another "
              "parameter set than Table 3.2.")
    rows = []
    loc = printed["open_loop_poles"]["location"]
    for i, (o, p) in enumerate(zip(ours.real, pr)):
        ok = agrees(o, p, _decimals(p))
        rows.append(Row(f"open_loop_pole_{i + 1}", f"open-loop pole {i + 1} [1/s]", loc, _g(p, 6),
                        _g(o + 0.0, 6), "agrees" if ok else "differs", "" if ok else reason))
    return rows


def _ctrb_rows(lin: dict, printed: dict) -> list[Row]:
    ours = np.asarray(lin["controllability_matrix"], float)
    R = np.asarray(printed["controllability_matrix"]["rows"], float)
    loc = printed["controllability_matrix"]["location"]
    B3 = ours[2, 0]
    rows = []
    for i in range(4):
        for j in range(4):
            p, o = R[i, j], ours[i, j]
            ok = agrees(o, p, _decimals(p))
            reason = "" if ok else (f"The printed matrix is built on B(3) = {R[2, 0]:g} (ours {B3:.4g} "
                                    "from Table 3.2): another parameter set, as for the poles.")
            if (i, j) == (1, 1):
                reason = (f"Violates an identity of the printed matrix itself: rows 1–2 of A are "
                          f"[0 0 1 0], [0 0 0 1], so R(2,2) = (AB)(2) = B(4) = R(4,1) = {R[3, 0]:g}; "
                          f"the printed {p:g} is a copy of R(1,4). " + reason)
            if (i, j) == (3, 0) and not ok:
                reason += (f" Its sign (negative) agrees with ours ({o:.4g}) and contradicts the "
                           "printed formula B(4) = [E(1,1) + E(1,2)]/det E > 0 (§4.1.5).")
            rows.append(Row(f"ctrb_R{i + 1}{j + 1}", f"controllability matrix R({i + 1},{j + 1})", loc,
                            _g(p, 6), _g(o, 6), "agrees" if ok else "differs", reason.strip()))
    rank = printed["controllability_rank"]
    rows.append(Row("ctrb_rank", "rank of the controllability matrix", rank["location"], str(rank["value"]),
                    str(lin["controllability_rank"]),
                    "agrees" if lin["controllability_rank"] == rank["value"] else "differs", ""))
    return rows


def _weights_rows(lin: dict, printed: dict) -> list[Row]:
    rows = []
    for name, key in (("first", "bryson_first"), ("improved", "bryson_improved")):
        c = lin["controllers"][name]
        q = np.diag(np.asarray(c["Q"]))
        entry = printed[key]
        for i, p in enumerate(entry["Q_diag"]):
            ok = agrees(q[i], p, 4)
            rows.append(Row(f"Q_{name}_{i + 1}{i + 1}", f"{name} design: Q({i + 1},{i + 1})", entry["location"],
                            _g(p, 6), _g(q[i], 6), "agrees" if ok else "differs", ""))
        r = float(np.asarray(c["R"])[0, 0])
        rows.append(Row(f"R_{name}", f"{name} design: R", entry["location"], _g(entry["R"], 6), _g(r, 6),
                        "agrees" if agrees(r, entry["R"]) else "differs", ""))
    return rows


def _gain_rows(lin: dict, printed: dict) -> list[Row]:
    rows = []
    A, B = np.asarray(lin["A"]), np.asarray(lin["B"])
    Aa, Ba = augment_integral(A, B, np.eye(len(A))[[lin["state_names"].index("theta")]])
    names = ["θ", "ψ", "θ̇", "ψ̇", "z = ∫(θ − θ_ref)"]
    # First design.
    first = np.asarray(lin["controllers"]["first"]["K"]).ravel()
    implied = np.asarray(lin["controllers"]["first_R_implied"]["K"]).ravel()
    Kp = np.asarray(printed["K_first"]["values"], float)
    q55 = printed["bryson_first"]["Q_diag"][4]
    ratio = Kp[:4] / implied[:4]
    reason1 = (f"For this LQR structure |K_z| = √(Q_zz/R) exactly (ours: {abs(first[4]):.6g} = √(1·900)). "
               f"The printed |K_z| = {abs(Kp[4]):g} implies Q_zz/R = {Kp[4] ** 2:.4g}, i.e. R = "
               f"{q55 / Kp[4] ** 2:.3g} with the printed Q_zz = {q55:g} (a {abs(Kp[4]) * np.sqrt(1 / q55):.3g} N·m "
               f"torque maximum in Bryson's rule), not 1/30². At R = 0.1 the workbench gives K = ["
               + ", ".join(_g(v) for v in implied) + "]: K_z agrees and the other entries are "
               f"{ratio.min():.2f}–{ratio.max():.2f} × the printed ones, consistent with the printed "
               "gain being computed on the other (damped) plant of the poles.")
    for i in range(5):
        ok = agrees(first[i], Kp[i], _decimals(Kp[i]))
        rows.append(Row(f"K_first_{i + 1}", f"first gain K({i + 1}) on {names[i]}", printed["K_first"]["location"],
                        _g(Kp[i], 6), _g(first[i], 6), "agrees" if ok else "differs", "" if ok else reason1))
    # Improved design.
    imp = np.asarray(lin["controllers"]["improved"]["K"]).ravel()
    K2 = np.asarray(printed["K_improved"]["values"], float)
    minus = np.max(np.linalg.eigvals(Aa - Ba @ K2[None, :]).real)
    plus = np.max(np.linalg.eigvals(Aa + Ba @ K2[None, :]).real)
    qz, r2 = printed["bryson_improved"]["Q_diag"][4], printed["bryson_improved"]["R"]
    reason2 = (f"The printed gain is not an LQR gain of the printed weights: |K_z| = {abs(K2[4]):g} implies "
               f"Q_zz/R = {K2[4] ** 2:.3g}, the printed weights give {qz / r2:.3g}; K(4) = {K2[3]:g} has the "
               "opposite sign of every other entry. On the Table 3.2 plant it destabilizes the loop "
               f"under either sign convention (largest closed-loop Re = {minus:.3g} 1/s for u = −Kx, "
               f"{plus:.3g} 1/s for u = +Kx).")
    for i in range(5):
        ok = agrees(imp[i], K2[i], _decimals(K2[i]))
        rows.append(Row(f"K_improved_{i + 1}", f"improved gain K({i + 1}) on {names[i]}",
                        printed["K_improved"]["location"], _g(K2[i], 6), _g(imp[i], 6),
                        "agrees" if ok else "differs", "" if ok else reason2))
    return rows


def _limit_value(res: StudyResults, criterion: str, gain: str) -> dict | None:
    for lim in res.limits:
        if lim["criterion"] == criterion and lim["gain"] == gain:
            return lim
    return None


def _com_rows(com: StudyResults, printed: dict) -> list[Row]:
    p = printed["com_limit_m"]
    lin = _limit_value(com, "linear_stable", "fixed")  # controller `first`
    up = _limit_value(com, "upright", "fixed")
    ret = _limit_value(com, "upright", "retuned")

    def text(lim):
        if lim is None:
            return "not searched"
        if lim["value"] is not None:
            return f"{lim['value']:.4g} m"
        return f"none in [{lim['range'][0]:g}, {lim['range'][1]:g}] m ({lim['status'].replace('_', ' ')})"

    ours = lin["value"] if lin and lin["value"] is not None else float("nan")
    ok = agrees(ours, p["value"], 1)
    reason = (f"With the 5.4 weights at Table 3.2 and the gain designed once at L = 0.6 m and kept fixed, "
              f"the linear loop stays stable up to L = {text(lin)} and the 3° disturbance is recovered "
              f"up to {text(up)}; redesigning the gain at each L: {text(ret)}. The printed limit comes "
              "with the printed (not LQR-consistent, see K_first) gain and the other plant, and the "
              "thesis states neither the gain policy nor the criterion (\"becomes unstable\").")
    return [Row("com_limit", "COM-height stability limit L [m]", p["location"], f"{p['value']:g}",
                text(lin), "agrees" if ok else "differs", "" if ok else reason)]


def _friction_rows(fr: StudyResults, printed: dict) -> list[Row]:
    p = printed["friction_torque_Nm"]
    cases = fr.cases[fr.cases["scenario_kind"] == "velocity_pulse"]
    scen = next(s for s in fr.config["scenarios"] if s["kind"] == "velocity_pulse")
    f0, torque = [], []
    for case_id, coefficient in zip(cases["case_id"], cases["model.params.rolling_resistance_f0"]):
        traj = fr.trajectory(case_id)
        if traj is None:
            continue
        f0.append(float(coefficient))
        torque.append(plateau_torque_Nm(traj, scen["start_s"], scen["hold_s"]))
    order = np.argsort(f0)
    f0, torque = np.asarray(f0)[order], np.asarray(torque)[order]
    extra = torque - torque[0]
    slope = np.polyfit(f0, extra, 1)[0] if len(f0) > 1 else float("nan")
    needed = p["value"] / slope if slope else float("nan")
    prm = BallbotParams()
    FN_Rs = (prm.body_mass + prm.ball_mass) * prm.gravity * prm.ball_radius
    reason = (f"The thesis prints no friction coefficient, so its 2 N·m cannot be checked, only converted: "
              f"the workbench's plateau torque at constant speed rises by {slope:.4g} N·m per unit f_v "
              + f"(F_N·R_s = {FN_Rs:.4g} N·m: the identity M_R = F_N·R_s·f_v) "
              + f"so 2 N·m corresponds to f_v ≈ {needed:.3g} (a rolling-resistance arm of "
              f"{1e3 * needed * prm.ball_radius:.2g} mm on the {prm.ball_radius:g} m ball).")
    return [Row("friction_torque", "steady friction torque at constant speed [N·m]", p["location"],
                f"≈ {p['value']:g}", f"{slope:.4g}·f_v (2 N·m at f_v = {needed:.3g})", "not checkable", reason)]


def _table71_rows(vel: StudyResults, printed: dict) -> list[Row]:
    t = printed["table_7_1"]
    rows = []
    c = vel.cases
    labels = {"settling_time_s": "settling time [s]", "pitch_overshoot_deg": "pitch overshoot [deg]",
              "peak_torque_Nm": "maximum torque [N·m]"}
    for rate, entry in t["rows"].items():
        scen = f"velocity_pulse_{rate}rad_s"
        ours = c[(c["controller"] == "first") & (c["scenario"] == scen)]
        implied = c[(c["controller"] == "first_R_implied") & (c["scenario"] == scen)]
        if ours.empty:
            continue
        for metric, p in entry.items():
            o = float(ours[metric].iloc[0])
            i = float(implied[metric].iloc[0]) if not implied.empty else float("nan")
            ok = agrees(o, p, _decimals(p))
            reason = (f"The workbench's first design is the LQR of the printed weights, a much stiffer gain "
                      f"than the printed one (see K_first). With the weight the printed gain implies "
                      f"(R = 0.1, `first_R_implied`) the value is {i:.3g}"
                      + (" — within 2 %/last digit of the printed one." if agrees(i, p, _decimals(p)) else ".")
                      + (" Torque is the commanded peak, including the braking at the end of the step."
                         if metric == "peak_torque_Nm" else ""))
            rows.append(Row(f"table71_{rate}_{metric}", f"Table 7.1, {rate} rad/s step: {labels[metric]}",
                            t["location"], _g(p), _g(o), "agrees" if ok else "differs", "" if ok else reason))
    # The thesis's own table against its own requirements.
    five = t["rows"]["5"]
    mx = t["maxima"]
    broken = [m for m in ("pitch_overshoot_deg", "peak_torque_Nm") if five[m] > mx[m]]
    if broken:
        rows.append(Row("table71_5_requirements", "Table 7.1, 5 rad/s step meets the printed maxima",
                        t["location"], "requirements met (§7.1 text)",
                        ", ".join(f"{m}: {five[m]:g} > {mx[m]:g}" for m in broken), "differs",
                        "Identity check on printed numbers only: the table's own 5 rad/s row exceeds "
                        "its own maxima."))
    return rows


def _trend(frame: pd.DataFrame, x: str, y: str) -> float:
    """Spearman rank correlation of y with x (ties averaged)."""
    if len(frame) < 3:
        return float("nan")
    return float(frame[[x, y]].rank().corr().iloc[0, 1])


def _qualitative_rows(mass: StudyResults, com: StudyResults, slope: StudyResults, vel: StudyResults,
                      printed: dict) -> list[Row]:
    q = printed["qualitative"]
    rows = []
    level = mass.cases[np.isclose(mass.cases["model.slope_deg"], 0.0) & (mass.cases["controller"] == "first")]
    s = _trend(level, "model.params.body_mass", "settling_time_s")
    o = _trend(level, "model.params.body_mass", "pitch_overshoot_deg")
    ok = s > 0 and o > 0
    rows.append(Row("mass_trend", "more mass → longer settling and larger overshoot", q["mass"]["location"],
                    "yes", f"rank correlation with mass: settling {s:+.2f}, overshoot {o:+.2f}",
                    "agrees" if ok else "differs",
                    "" if ok else "Measured with the first gain kept fixed, as the thesis's results: "
                                  + ("settling time falls" if s <= 0 else "settling time grows")
                                  + (" and overshoot grows" if o > 0 else " and overshoot falls")
                                  + " with mass (the thesis prints no masses or values to compare)."))
    steps = com.cases[(com.cases["scenario_kind"] == "velocity_pulse") & (com.cases["controller"] == "first")
                      & ~truthy(com.cases["fell"])]
    o = _trend(steps, "model.params.com_height", "pitch_overshoot_deg")
    rows.append(Row("com_trend", "higher COM → higher overshoot in velocity tracking", q["com"]["location"],
                    "yes", f"rank correlation with L: overshoot {o:+.2f}", "agrees" if o > 0 else "differs",
                    "" if o > 0 else "Measured with the first gain kept fixed, over the heights where it "
                                     "stays upright."))
    tilt = slope.cases[slope.cases["scenario"] == slope.cases["scenario"].iloc[0]].copy()
    tilt["abs_slope"] = tilt["model.slope_deg"].abs()
    o = _trend(tilt, "abs_slope", "max_pitch_deg")
    rows.append(Row("slope_trend", "steeper slope → harder to stabilize", q["slope"]["location"], "yes",
                    f"rank correlation of max |pitch| with |slope|: {o:+.2f}", "agrees" if o > 0 else "differs", ""))
    trap = vel.cases[(vel.cases["controller"] == "first") & (vel.cases["scenario_kind"] == "trapezoid")]
    worst_o, worst_t = trap["pitch_overshoot_deg"].max(), trap["peak_torque_Nm"].max()
    ok = worst_o <= 10 and worst_t <= 30 and not truthy(trap["fell"]).any()
    rows.append(Row("trapezoid_requirements", "trapezoids meet the requirements (first controller)",
                    q["trapezoids"]["location"], "yes",
                    f"worst overshoot {worst_o:.3g}°, worst torque {worst_t:.3g} N·m", "agrees" if ok else "differs",
                    "" if ok else "The workbench's first design (LQR of the printed weights) commands more "
                                  "torque than the motor has on the steeper ramps."))
    return rows


def discrepancy_rows(results: dict[str, StudyResults], printed: dict) -> list[Row]:
    """All rows of the discrepancy table (see module docstring)."""
    lin = results["thesis_linear"].extras["linear.json"]
    return [
        *_poles_rows(lin, printed),
        *_ctrb_rows(lin, printed),
        *_weights_rows(lin, printed),
        *_gain_rows(lin, printed),
        *_friction_rows(results["thesis_friction"], printed),
        *_com_rows(results["thesis_com"], printed),
        *_table71_rows(results["thesis_velocity"], printed),
        *_qualitative_rows(results["thesis_mass"], results["thesis_com"], results["thesis_slope"],
                           results["thesis_velocity"], printed),
    ]


def _figures(results: dict[str, StudyResults]) -> list[Block]:
    blocks: list[Block] = []
    lin_res = results["thesis_linear"]
    lin = lin_res.extras["linear.json"]
    poles = [complex(*p) for p in lin["open_loop_poles"]]
    zeros = [complex(*p) for p in lin.get("zeros_torque_to_theta", [])]
    blocks.append(pole_zero_plot(poles, zeros, name="thesis_pole_zero.png",
                                 extra={"thesis's printed poles": [0, -16.5687, 3.1737, -2.0665]},
                                 caption="Fig. 5.1 at Table 3.2: open-loop poles and zeros torque → θ, "
                                         "with the thesis's printed poles"))
    for res, scen_kind, title in ((lin_res, "initial_tilt", "Fig. 5.4: 3° initial disturbance"),
                                  (results["thesis_velocity"], "velocity_pulse", "Figs. 7.1–7.3, 7.6: velocity steps")):
        cases = res.cases[res.cases["scenario_kind"] == scen_kind]
        for scenario, group in list(cases.groupby("scenario", sort=False))[:3]:
            resp = [r for r in (response_of(res, row.case_id, row.controller) for row in group.itertuples())
                    if r is not None]
            if resp:
                blocks.append(time_response_plot(resp, name=f"{res.name}_{scenario}".replace(".", "_") + ".png",
                                                 torque_limit_Nm=res.torque_limit_Nm,
                                                 caption=f"{title} — {scenario}"))
    for res, param, metric in ((results["thesis_com"], "model.params.com_height", "pitch_overshoot_deg"),
                               (results["thesis_mass"], "model.params.body_mass", "settling_time_s"),
                               (results["thesis_slope"], "model.slope_deg", "max_pitch_deg")):
        frame = res.cases
        if "model.slope_deg" in frame and param != "model.slope_deg":
            frame = frame[np.isclose(frame["model.slope_deg"], 0.0)]
        lims = [(f"{lim['criterion']} ({lim['gain']} gain)", lim["value"]) for lim in res.limits
                if lim["parameter"] == param and lim["value"] is not None]
        blocks.append(sweep_plot(frame, param, metric, group=["controller", "scenario"],
                                 name=f"{res.name}_{metric}.png", limits=lims,
                                 caption=f"{res.name}: {metric} against {param}"))
    return blocks


def build_thesis_report(folder: Path) -> Path:
    """Write ``report.md`` / ``report.html`` of a ``results/thesis`` folder; return report.md.

    Raises
    ------
    FileNotFoundError
        If a study folder or ``printed.yaml`` is missing (run ``workbench reproduce`` first).
    """
    folder = Path(folder)
    printed_path = folder / "printed.yaml"
    if not printed_path.exists():
        raise FileNotFoundError(f"{folder}: no printed.yaml (run `workbench reproduce` first)")
    printed = yaml.safe_load(printed_path.read_text())
    results = {name: load_results(folder / name) for name in THESIS_STUDIES}
    rows = discrepancy_rows(results, printed)
    table = pd.DataFrame([r.__dict__ for r in rows])
    counts = table["verdict"].value_counts().to_dict()
    blocks: list[Block] = [
        Heading("Thesis reproduction", 1),
        Paragraph(f"Source: {printed['source']}. Every number the thesis prints for the open-loop "
                  "analysis, the LQR designs, friction, the COM limit and Table 7.1, next to the "
                  "workbench's value at the Table 3.2 parameters, from the saved results of the "
                  f"studies in `studies/thesis/` ({', '.join(f'`{n}`' for n in THESIS_STUDIES)}). "
                  "*agrees*: within 2 % or half a unit of the last printed digit; *not checkable*: "
                  "the thesis prints no input that determines the number."),
        Bullets(tuple(f"{k}: {v}" for k, v in sorted(counts.items()))),
        Heading("Findings"),
        Bullets((
            "The printed open-loop poles and controllability matrix do not belong to the Table 3.2 "
            "robot: they imply a damped plant with B(3) = 10.15 where Table 3.2 gives 1.916.",
            "Neither printed gain is the LQR gain of the printed weights; the first one is consistent "
            "(exactly in K_z) with R = 0.1 instead of 1/30², the improved one destabilizes the "
            "Table 3.2 plant.",
            "Hence Table 7.1 and the L = 0.9 m limit, which use the printed first gain, are not "
            "reproduced with the printed weights; the table below gives the workbench's numbers and, "
            "where it helps, the numbers with the implied weight.",
        )),
        Heading("Discrepancy table"),
        Table(table.rename(columns={"id": "id", "thesis": "thesis prints", "workbench": "workbench"})),
        Heading("Figures"),
        *_figures(results),
        Paragraph("Each study's own report (sweeps, limits, requirements, all responses) is in its "
                  "folder: " + ", ".join(f"`{n}/report.html`" for n in THESIS_STUDIES) + "."),
    ]
    atomic_write_text(folder / "discrepancies.json",
                      json.dumps([r.__dict__ for r in rows], indent=2, ensure_ascii=False) + "\n")
    md, _ = write_report(folder, "Thesis reproduction", blocks)
    return md
