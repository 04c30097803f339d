"""Summaries of one model or one design: JSON-ready records and report blocks.

``workbench model`` and ``workbench lqr`` print these (as JSON, or the blocks as text) and
``workbench model --out`` writes them as a report; the CLI only parses and prints.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import control as ct
import numpy as np
import pandas as pd

from workbench.control.analysis import LinearAnalysis, analyze_linear, complex_pairs
from workbench.control.lqr import riccati_residual
from workbench.models.coupling import coupling_report
from workbench.models.planar import planar_model
from workbench.models.spatial import spatial_model, torque_map
from workbench.params import BallbotParams, param_names
from workbench.report.document import Block, Heading, Paragraph, Preformatted, Table, render_markdown
from workbench.study.design_check import DesignCheck
from workbench.study.results import atomic_write_text

__all__ = [
    "lqr_blocks",
    "lqr_summary",
    "model_blocks",
    "planar_model_summary",
    "spatial_model_summary",
    "write_model_report",
]


def planar_model_summary(
    params: BallbotParams,
    *,
    slope_deg: float = 0.0,
    friction: str = "auto",
    coordinates: str = "absolute",
    rolling_speed: float = 0.0,
) -> dict:
    """Build the planar model and collect its linear analysis as a JSON-ready dict.

    Parameters
    ----------
    params : BallbotParams
    slope_deg : float
        Floor slope [deg].
    friction : str
        Friction mode (see :class:`workbench.FrictionModel`).
    coordinates : str
        ``absolute`` or ``relative``.
    rolling_speed : float
        Rolling rate of the trim point [rad/s] (0: static equilibrium).

    Raises
    ------
    ValueError
        If the model has no trim point at these settings.
    """
    model = planar_model(
        params, slope=math.radians(slope_deg), friction=friction, coordinates=coordinates
    )
    trim = model.trim(rolling_speed=rolling_speed)
    analysis: LinearAnalysis = analyze_linear(model, trim)
    return {
        "model": model.name,
        "coordinates": coordinates,
        "friction": model.friction.mode,
        "state_names": list(model.state_names),
        "input_names": list(model.input_names),
        "params": {name: getattr(params, name) for name in param_names()},
        "slope_deg": slope_deg,
        "E": analysis.E.tolist(),
        "A": analysis.A.tolist(),
        "B": analysis.B.tolist(),
        "eigenvalues": complex_pairs(analysis.eigenvalues),
        "transmission_zeros": complex_pairs(analysis.zeros),
        "controllable": analysis.controllable,
        "controllability_rank": analysis.controllability_rank,
        "pbh_margin": analysis.pbh_margin,
        "observability": {
            name: {"outputs": list(o.outputs), "rank": o.rank, "observable": o.observable,
                   "pbh_margin": o.pbh_margin}
            for name, o in analysis.observability.items()
        },
        "trim": {
            "x": trim.x.tolist(),
            "u": trim.u.tolist(),
            "rolling_speed_rad_s": trim.rolling_speed_rad_s,
            "lean_deg": math.degrees(float(trim.x[model.index("psi")])),
            "friction_torque_Nm": trim.friction_torque_Nm,
        },
    }


def spatial_model_summary(params: BallbotParams, *, slope_deg: float = 0.0,
                          at: dict[str, float] | None = None) -> dict:
    """Linear analysis of the 3-D model at its trim or at an operating point, with coupling.

    Parameters
    ----------
    at : dict, optional
        State and input values by name for the operating point (others at the trim).

    Raises
    ------
    ValueError
        If there is no trim point, or ``at`` names no state or input of the model.
    """
    model = spatial_model(params, slope=math.radians(slope_deg))
    trim = model.trim()
    if not trim.success:
        raise ValueError(f"no trim point: {trim.message}")
    x, u = trim.x.copy(), trim.u.copy()
    valid = ", ".join(model.state_names + model.input_names)
    for name, value in (at or {}).items():
        if name in model.state_names:
            x[model.index(name)] = value
        elif name in model.input_names:
            u[model.input_names.index(name)] = value
        else:
            raise ValueError(f"--at: unknown name {name!r}; valid names: {valid}")
    A, B = model.linearize(x, u)
    rank = int(np.linalg.matrix_rank(ct.ctrb(A, B)))
    return {
        "model": model.name,
        "state_names": list(model.state_names),
        "input_names": list(model.input_names),
        "params": {name: getattr(params, name) for name in param_names()},
        "slope_deg": slope_deg,
        "operating_point": {"x": x.tolist(), "u": u.tolist()},
        "E": model.mass_matrix(x).tolist(),
        "A": A.tolist(),
        "B": B.tolist(),
        "eigenvalues": complex_pairs(np.sort_complex(np.linalg.eigvals(A))),
        "transmission_zeros": [],  # multi-input: see the planar command for torque -> theta zeros
        "controllable": rank == model.nx,
        "controllability_rank": rank,
        "torque_map": torque_map(params).tolist(),
        "trim": {"x": trim.x.tolist(), "u": trim.u.tolist()},
        "coupling": coupling_report(model, A, B),
    }


def _matrix_text(matrix: list[list[float]]) -> str:
    return "\n".join("  [" + ", ".join(f"{v:12.6f}" for v in row) + "]" for row in matrix)


def _pairs(values, digits: int = 6) -> str:
    return ", ".join(f"{re:.{digits}f}" if abs(im) < 1e-12 else f"{re:.{digits}f}{im:+.{digits}f}j"
                     for re, im in values)


def model_blocks(summary: dict) -> list[Block]:
    """The model summary of :func:`planar_model_summary` or :func:`spatial_model_summary`."""
    if summary["model"] == "spatial":
        return _spatial_blocks(summary)
    trim = summary["trim"]
    title = (f"planar ballbot ({summary['coordinates']} coordinates, friction: {summary['friction']}, "
             f"slope {summary['slope_deg']} deg)")
    lines = [
        f"states: {', '.join(summary['state_names'])}   input: {', '.join(summary['input_names'])} [N m]",
        "E (mass matrix at trim):",
        _matrix_text(summary["E"]),
        "A:",
        _matrix_text(summary["A"]),
        "B:",
        _matrix_text(summary["B"]),
        f"open-loop eigenvalues [rad/s]: {_pairs(summary['eigenvalues'])}",
        f"transmission zeros torque -> theta [rad/s]: {_pairs(summary['transmission_zeros'])}",
        f"controllable: {summary['controllable']} (rank {summary['controllability_rank']}, "
        f"PBH margin {summary['pbh_margin']:.3g})",
        "observable from: " + ", ".join(
            f"{name} {'yes' if o['observable'] else 'no'} (rank {o['rank']})"
            for name, o in summary["observability"].items()),
        f"trim: x = {trim['x']}, u = {trim['u']} N m (lean {trim['lean_deg']:.6f} deg, "
        f"rolling {trim['rolling_speed_rad_s']} rad/s, friction {trim['friction_torque_Nm']:.6g} N m)",
    ]
    return [Heading(title, 2), Preformatted("\n".join(lines))]


def _spatial_blocks(summary: dict) -> list[Block]:
    coupling = summary["coupling"]
    title = (f"3-D ballbot (slope {summary['slope_deg']} deg), operating point x = "
             f"{np.round(summary['operating_point']['x'], 6).tolist()}, "
             f"u = {summary['operating_point']['u']}")
    lines = [
        f"states: {', '.join(summary['state_names'])}   inputs: {', '.join(summary['input_names'])} [N m]",
        "A:", _matrix_text(summary["A"]), "B:", _matrix_text(summary["B"]),
        "eigenvalues [rad/s]: " + _pairs(summary["eigenvalues"]),
        f"controllable: {summary['controllable']} (rank {summary['controllability_rank']})",
        "coupling (off-diagonal / diagonal block norms, A then B in planar-equivalent inputs):",
        "  A: " + ", ".join(f"{k} {v:.3g}" for k, v in coupling["A"].items()),
        "  B: " + ", ".join(f"{k} {v:.3g}" for k, v in coupling["B"].items()),
    ]
    return [Heading(title, 2), Preformatted("\n".join(lines))]


def write_model_report(out_dir: Path, summary: dict) -> None:
    """Write ``model.json`` and ``report.md`` (parameters and the model summary) to ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out_dir / "model.json", json.dumps(summary, indent=2) + "\n")
    params = Table(pd.DataFrame({"parameter": [f"`{k}`" for k in summary["params"]],
                           "value": [f"{v:g}" for v in summary["params"].values()]}))
    kind = "Planar" if summary["model"] == "planar" else "3-D"
    blocks: list[Block] = [
        Heading(f"{kind} ballbot model report", 1),
        Paragraph(f"Generated by `workbench model {summary['model']}`. Parameters (SI units):"),
        params,
        *model_blocks(summary),
    ]
    atomic_write_text(out_dir / "report.md", render_markdown(blocks))


def _finite_or_text(value):
    return value if not isinstance(value, float) or math.isfinite(value) else str(value)


def lqr_summary(check: DesignCheck) -> dict:
    """JSON-ready summary of a checked LQR design: gain, poles, weights and requirement table."""
    model, design = check.model, check.design
    return {
        "model": model.name,
        "state_names": list(design.state_names),
        "input_names": list(model.input_names),
        "K": design.K.tolist(),
        "closed_loop_poles": complex_pairs(design.poles_s),
        "discrete_hz": None if design.dt_s is None else 1.0 / design.dt_s,
        "Q_diag": np.diag(design.Q).tolist(),
        "R_diag": np.diag(design.R).tolist(),
        "riccati_residual": riccati_residual(design),
        "requirements": [
            {"name": r.name, "value": _finite_or_text(r.value), "bound": r.bound,
             "passed": r.passed, "unit": r.unit, "detail": r.detail}
            for r in check.results
        ],
        "all_requirements_met": check.met,
        "velocity_steps": [{"rate_rad_s": rate, **{k: _finite_or_text(v) for k, v in m.as_dict().items()}}
                           for rate, m in check.steps],
        "tuner": check.tuner_message,
    }


def lqr_blocks(summary: dict) -> list[Block]:
    """The design summary of :func:`lqr_summary` as blocks (gain per input row, poles, table)."""
    kind = f"discrete {summary['discrete_hz']:g} Hz" if summary["discrete_hz"] else "continuous"
    gain_rows = [f"K[{name}] = " + "  ".join(f"{v:.6g}" for v in row)
                 for name, row in zip(summary["input_names"], summary["K"])]
    lines = [
        f"states: {', '.join(summary['state_names'])}",
        *gain_rows,
        "closed-loop poles [rad/s]: " + _pairs(summary["closed_loop_poles"], 4),
        f"Riccati residual: {summary['riccati_residual']:.2e}",
    ]
    table = pd.DataFrame({
        "requirement": [r["name"] for r in summary["requirements"]],
        "value": [r["value"] if isinstance(r["value"], str) else f"{r['value']:.4g}"
                  for r in summary["requirements"]],
        "bound": [r["bound"] for r in summary["requirements"]],
        "pass": ["yes" if r["passed"] else "NO" for r in summary["requirements"]],
        "detail": [r["detail"] for r in summary["requirements"]],
    })
    blocks: list[Block] = [Heading(f"LQR on the {summary['model']} model ({kind})", 2),
                           Preformatted("\n".join(lines)), Table(table)]
    if summary["tuner"]:
        blocks.append(Paragraph(f"tuner: {summary['tuner']}"))
    return blocks
