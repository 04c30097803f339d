"""Report sections for the analyses a study asked for (``linear.json``, ``robust.json``)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from workbench.report.document import Block, Heading, Paragraph, Table
from workbench.report.figures import label_for, pole_zero_plot, stability_map_plot, sweep_plot
from workbench.report.results_data import StudyResults

__all__ = ["analysis_sections", "linear_section", "robust_section"]


def _cplx(pairs) -> np.ndarray:
    return np.array([complex(re, im) for re, im in pairs], complex)


def _fmt_complex(z: complex) -> str:
    if abs(z.imag) < 1e-9 * max(1.0, abs(z.real)):
        return f"{z.real:.6g}"
    return f"{z.real:.6g} {'+' if z.imag >= 0 else '−'} {abs(z.imag):.6g}j"


def linear_section(res: StudyResults) -> list[Block]:
    """Open-loop poles and zeros, controllability, and each controller's gain and poles."""
    data = res.extras.get("linear.json")
    if not data:
        return []
    names = data["state_names"]
    poles = _cplx(data["open_loop_poles"])
    zeros = _cplx(data.get("zeros_torque_to_theta", []))
    blocks: list[Block] = [
        Heading("Linear analysis (nominal point)"),
        Paragraph(f"States ({', '.join(f'`{n}`' for n in names)}); linearized at the static trim. "
                  f"Controllability rank {data['controllability_rank']} of {len(names)}; singular values "
                  "of the controllability matrix " + ", ".join(f"{v:.3g}" for v in
                                                               data["controllability_singular_values"]) + "."),
        Table(pd.DataFrame({"open-loop pole [1/s]": [_fmt_complex(p) for p in poles]})),
    ]
    for key, label in (("zeros_torque_to_theta", "torque → ball angle θ"), ("zeros_torque_to_psi", "torque → pitch ψ")):
        if key in data:
            z = _cplx(data[key])
            blocks.append(Paragraph(f"Transmission zeros {label}: "
                                    + (", ".join(_fmt_complex(v) for v in z) or "none") + " [1/s]."))
    extra = {f"closed loop: {name}": _cplx(c["closed_loop_poles"])
             for name, c in data["controllers"].items() if "closed_loop_poles" in c}
    blocks.append(pole_zero_plot(poles, zeros, name="pole_zero_map.png", extra=extra,
                                 caption="Open-loop poles, zeros torque → θ, and closed-loop poles"))
    rows = []
    for name, c in data["controllers"].items():
        if "error" in c:
            rows.append({"controller": name, "K": c["error"]})
            continue
        K = np.asarray(c["K"])
        rows.append({"controller": name, "integral": c["integral"],
                     "K": " ".join(f"{v:.5g}" for v in K.ravel()),
                     "diag Q": " ".join(f"{v:.4g}" for v in np.diag(np.asarray(c["Q"]))),
                     "R": " ".join(f"{v:.4g}" for v in np.diag(np.asarray(c["R"]))),
                     "slowest pole [1/s]": c["slowest_pole_s"], "min damping": c["damping_min"]})
    if rows:
        blocks.append(Table(pd.DataFrame(rows), caption="LQR designs at the nominal point (u = −K x)"))
    return blocks


def _axis_column(res: StudyResults, axis: str) -> str | None:
    column = "model.slope_deg" if axis == "slope_deg" else f"model.params.{axis}"
    return column if column in res.swept else None


def robust_section(res: StudyResults) -> list[Block]:
    """Certificate, largest certified box, robust gain and certified region of attraction."""
    data = res.extras.get("robust.json")
    if not data:
        return []
    blocks: list[Block] = [Heading("Robust analysis (LMI certificates)")]
    box_text = ", ".join(f"`{k}` ∈ [{lo:g}, {hi:g}]" for k, (lo, hi) in data["box_bounds"].items())
    if "error" in data:
        return blocks + [Paragraph(f"Box {box_text}, design `{data['controller']}`: the analysis failed — "
                                   f"{data['error']}. Nothing is certified.")]
    s = data["summary"]
    bounds = s.get("largest_certified_bounds") or {}
    rows = [
        ("box", box_text),
        ("design", f"`{data['controller']}` (gain of the study's nominal model)"),
        ("certificate on the whole box", f"{s['certificate_status']}"
         + (f" (decay ≥ {data['alpha_rad_s']:g} rad/s)" if data.get("alpha_rad_s") else "")),
        ("largest certified box (scale about the box centre)",
         f"{s['largest_certified_scale']:.3g}: " + ", ".join(f"{k} ∈ [{lo:.4g}, {hi:.4g}]"
                                                          for k, (lo, hi) in bounds.items())),
        ("robust gain on the box", f"{s['robust_gain_status']}: K = ["
         + ", ".join(f"{v:.4g}" for v in np.ravel(s.get("robust_K") or [])) + "]"),
        ("design gain", "[" + ", ".join(f"{v:.4g}" for v in np.ravel(data["design_K"])) + "]"),
    ]
    if "gain_norm_robust" in s:
        rows += [
            ("gain size (Bryson units): robust / design", f"{s['gain_norm_robust']:.3g} / {s['gain_norm_design']:.3g}"),
            ("slowest closed-loop pole over vertices: robust / design [1/s]",
             f"{s['vertex_abscissa_robust_rad_s']:.3g} / {s['vertex_abscissa_design_rad_s']:.3g}"),
            ("… over random interior points [1/s]",
             f"{s['interior_abscissa_robust_rad_s']:.3g} / {s['interior_abscissa_design_rad_s']:.3g}"),
        ]

    def deg(v):
        return "not certified" if v is None else f"{v:.3g}"

    rows += [
        ("certified initial tilt under saturation [deg]", deg(s["certified_tilt_deg"])),
        ("simulated largest recoverable tilt (nonlinear, saturated) [deg]", deg(s["simulated_tilt_deg"])),
        ("certified / simulated tilt rate [deg/s]",
         f"{deg(s['certified_tilt_rate_deg_s'])} / {deg(s['simulated_tilt_rate_deg_s'])}"),
        ("runs from the certified ellipsoid's boundary all recover", str(s["sampled_all_recovered"])),
    ]
    tilt_limits = [lim for lim in res.limits if lim["parameter"].endswith("pitch_deg")
                   and lim["controller"] == data["controller"] and lim["value"] is not None]
    for lim in tilt_limits:
        rows.append((f"study limit search: largest initial tilt ({lim['parameter']}) [deg]", f"{lim['value']:.4g}"))
    blocks += [
        Paragraph("Quadratic stability of the design's gain on every vertex linearization of the box "
                  "(one Lyapunov matrix, solved with Clarabel, SCS as fallback, and re-checked in "
                  "floating point: a solve that fails the check is *not certified*); bisection on the "
                  "box scale; a gain synthesized on the box (W = P⁻¹, Y = KW); and the largest "
                  "invariant ellipsoid of the saturated loop, read as initial tilt and tilt rate. "
                  "See `docs/robust.md` for the LMIs and their limits."),
        Table(pd.DataFrame(rows, columns=["quantity", "value"])),
    ]
    axes = [a for a in data["box_bounds"] if _axis_column(res, a)]
    cases = res.cases[res.cases["scenario"].notna()] if "scenario" in res.cases else res.cases
    mine = cases[cases["controller"] == data["controller"]] if not cases.empty else cases
    if len(axes) >= 2 and not mine.empty:
        x, y = axes[0], axes[1]
        scenario = mine["scenario"].iloc[0]
        frame = mine[mine["scenario"] == scenario]
        box = (tuple(bounds[x]), tuple(bounds[y])) if x in bounds and y in bounds else None
        blocks.append(stability_map_plot(
            frame, _axis_column(res, x), _axis_column(res, y), name="robust_certified_box.png", box=box,
            caption=f"Certified box (blue) over the sweep's stability map ({scenario}, controller "
                    f"`{data['controller']}`): every point inside is certified stable with the design's gain"))
    elif len(axes) == 1 and not mine.empty:
        x = axes[0]
        lims = [(f"certified {'low' if i == 0 else 'high'}", v) for i, v in enumerate(bounds.get(x, []))]
        blocks.append(sweep_plot(mine, _axis_column(res, x), "cl_max_real_pole", group=["controller", "scenario"],
                                 name="robust_certified_interval.png", limits=lims, bound=("stability", 0.0),
                                 caption=f"Slowest closed-loop pole against {label_for(x)} with the certified interval"))
    return blocks


def analysis_sections(res: StudyResults) -> list[Block]:
    """All analysis sections present in the results."""
    return [*linear_section(res), *robust_section(res)]
