"""Report sections for the analyses a study asked for (``linear.json``, ``robust.json``)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from workbench.report.document import Block, Heading, Paragraph, Table
from workbench.report.figures import pole_zero_plot
from workbench.report.results_data import StudyResults

__all__ = ["analysis_sections", "linear_section"]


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


def analysis_sections(res: StudyResults) -> list[Block]:
    """All analysis sections present in the results."""
    return [*linear_section(res)]
