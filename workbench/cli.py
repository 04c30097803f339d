"""Command-line interface: ``workbench run | validate | limits | schema | model | lqr``.

Exit codes: 0 success, 2 bad user input (one-line message on stderr), 1 unexpected failure.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from workbench.control.analysis import LinearAnalysis, analyze_linear, complex_pairs
from workbench.control.bryson import BrysonMaxima, bryson_field_names, bryson_weights
from workbench.control.lqr import design_lqr, riccati_residual
from workbench.control.requirements import Requirements
from workbench.control.tuner import SearchSpace, assess_designs, tune_lqr
from workbench.models import FRICTION_MODES, PLANAR_COORDINATES, planar_model
from workbench.params import BallbotParams, param_names

__all__ = ["main", "planar_model_summary"]


class UsageError(Exception):
    """Bad user input; reported on one line with exit status 2."""


def _parse_assignments(items: Sequence[str]) -> dict[str, float]:
    valid = ", ".join(param_names())
    values: dict[str, float] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep:
            raise UsageError(f"--set {item!r}: expected NAME=VALUE; valid names: {valid}")
        if name not in param_names():
            raise UsageError(f"--set: unknown parameter {name!r}; valid names: {valid}")
        try:
            values[name] = float(text)
        except ValueError:
            raise UsageError(f"--set {name}: {text!r} is not a number") from None
    return values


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


def _matrix_text(matrix: list[list[float]]) -> str:
    return "\n".join("  [" + ", ".join(f"{v:12.6f}" for v in row) + "]" for row in matrix)


def _summary_text(summary: dict) -> str:
    def pairs(values):
        return ", ".join(
            f"{re:.6f}" if abs(im) < 1e-12 else f"{re:.6f}{im:+.6f}j" for re, im in values
        )

    trim = summary["trim"]
    lines = [
        f"planar ballbot ({summary['coordinates']} coordinates, friction: {summary['friction']}, "
        f"slope {summary['slope_deg']} deg)",
        f"states: {', '.join(summary['state_names'])}   input: {', '.join(summary['input_names'])} [N m]",
        "E (mass matrix at trim):",
        _matrix_text(summary["E"]),
        "A:",
        _matrix_text(summary["A"]),
        "B:",
        _matrix_text(summary["B"]),
        f"open-loop eigenvalues [rad/s]: {pairs(summary['eigenvalues'])}",
        f"transmission zeros torque -> theta [rad/s]: {pairs(summary['transmission_zeros'])}",
        f"controllable: {summary['controllable']} (rank {summary['controllability_rank']}, "
        f"PBH margin {summary['pbh_margin']:.3g})",
        "observable from: " + ", ".join(
            f"{name} {'yes' if o['observable'] else 'no'} (rank {o['rank']})"
            for name, o in summary["observability"].items()),
        f"trim: x = {trim['x']}, u = {trim['u']} N m (lean {trim['lean_deg']:.6f} deg, "
        f"rolling {trim['rolling_speed_rad_s']} rad/s, friction {trim['friction_torque_Nm']:.6g} N m)",
    ]
    return "\n".join(lines)


def _write_model_report(out_dir: Path, summary: dict) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "model.json").write_text(json.dumps(summary, indent=2) + "\n")
    params = "\n".join(f"| `{k}` | {v:g} |" for k, v in summary["params"].items())
    (out_dir / "report.md").write_text(
        "# Planar ballbot model report\n\n"
        "Generated by `workbench model planar`. Parameters (SI units):\n\n"
        "| parameter | value |\n|---|---|\n"
        f"{params}\n\n```\n{_summary_text(summary)}\n```\n"
    )


def _params_and_slope(args: argparse.Namespace) -> BallbotParams:
    overrides = _parse_assignments(args.set or [])
    try:
        params = BallbotParams().replace(**overrides)
    except ValueError as err:
        raise UsageError(str(err)) from None
    if not math.isfinite(args.slope_deg) or abs(args.slope_deg) >= 90:
        raise UsageError(f"--slope-deg: must be within (-90, 90), got {args.slope_deg}")
    return params


def _parse_at(text: str, model) -> tuple[np.ndarray, np.ndarray]:
    valid = ", ".join(model.state_names + model.input_names)
    x, u = model.trim().x.copy(), model.trim().u.copy()
    for item in filter(None, (part.strip() for part in text.split(","))):
        name, sep, value = item.partition("=")
        if not sep:
            raise UsageError(f"--at {item!r}: expected NAME=VALUE; valid names: {valid}")
        try:
            number = float(value)
        except ValueError:
            raise UsageError(f"--at {name}: {value!r} is not a number") from None
        if name in model.state_names:
            x[model.index(name)] = number
        elif name in model.input_names:
            u[model.input_names.index(name)] = number
        else:
            raise UsageError(f"--at: unknown name {name!r}; valid names: {valid}")
    return x, u


def spatial_model_summary(params: BallbotParams, *, slope_deg: float = 0.0, at: str = "") -> dict:
    """Linear analysis of the 3-D model at its trim or at an operating point, with coupling."""
    import control as ct

    from workbench.models.coupling import coupling_report
    from workbench.models.spatial import spatial_model, torque_map

    model = spatial_model(params, slope=math.radians(slope_deg))
    trim = model.trim()
    if not trim.success:
        raise ValueError(f"no trim point: {trim.message}")
    x, u = _parse_at(at, model) if at else (trim.x, trim.u)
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


def _spatial_text(summary: dict) -> str:
    coupling = summary["coupling"]
    lines = [
        f"3-D ballbot (slope {summary['slope_deg']} deg), operating point x = "
        f"{np.round(summary['operating_point']['x'], 6).tolist()}, u = {summary['operating_point']['u']}",
        f"states: {', '.join(summary['state_names'])}   inputs: {', '.join(summary['input_names'])} [N m]",
        "A:", _matrix_text(summary["A"]), "B:", _matrix_text(summary["B"]),
        "eigenvalues [rad/s]: " + ", ".join(
            f"{re:.6f}" if abs(im) < 1e-12 else f"{re:.6f}{im:+.6f}j" for re, im in summary["eigenvalues"]),
        f"controllable: {summary['controllable']} (rank {summary['controllability_rank']})",
        "coupling (off-diagonal / diagonal block norms, A then B in planar-equivalent inputs):",
        "  A: " + ", ".join(f"{k} {v:.3g}" for k, v in coupling["A"].items()),
        "  B: " + ", ".join(f"{k} {v:.3g}" for k, v in coupling["B"].items()),
    ]
    return "\n".join(lines)


def _cmd_model(args: argparse.Namespace) -> int:
    params = _params_and_slope(args)
    if not math.isfinite(args.rolling_speed):
        raise UsageError(f"--rolling-speed: must be finite, got {args.rolling_speed}")
    if args.kind == "spatial":
        try:
            summary = spatial_model_summary(params, slope_deg=args.slope_deg, at=args.at or "")
        except ValueError as err:
            raise UsageError(str(err)) from None
        print(json.dumps(summary, indent=2) if args.json else _spatial_text(summary))
        return 0
    if args.at:
        raise UsageError("--at: only for the spatial model")
    try:
        summary = planar_model_summary(
            params,
            slope_deg=args.slope_deg,
            friction=args.friction,
            coordinates=args.coordinates,
            rolling_speed=args.rolling_speed,
        )
    except ValueError as err:
        raise UsageError(str(err)) from None
    if args.out is not None:
        _write_model_report(Path(args.out), summary)
    print(json.dumps(summary, indent=2) if args.json else _summary_text(summary))
    return 0


def _parse_bryson(text: str) -> BrysonMaxima:
    valid = ", ".join(bryson_field_names())
    changes: dict[str, float] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        name, sep, value = item.partition("=")
        if not sep:
            raise UsageError(f"--bryson {item!r}: expected NAME=VALUE; valid names: {valid}")
        if name not in bryson_field_names():
            raise UsageError(f"--bryson: unknown maximum {name!r}; valid names: {valid}")
        try:
            changes[name] = float(value)
        except ValueError:
            raise UsageError(f"--bryson {name}: {value!r} is not a number") from None
    try:
        return BrysonMaxima().replace(**changes)
    except ValueError as err:
        raise UsageError(str(err)) from None


def lqr_summary(model, design, results, steps, *, tuned_message: str | None = None) -> dict:
    """JSON-ready summary of an LQR design and its requirement table."""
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
            {"name": r.name, "value": r.value if math.isfinite(r.value) else str(r.value),
             "bound": r.bound, "passed": r.passed, "unit": r.unit, "detail": r.detail}
            for r in results
        ],
        "all_requirements_met": bool(results) and all(r.passed for r in results),
        "velocity_steps": [{"rate_rad_s": rate, **{k: (v if not isinstance(v, float) or math.isfinite(v) else str(v)) for k, v in m.as_dict().items()}} for rate, m in steps],
        "tuner": tuned_message,
    }


def _lqr_text(summary: dict) -> str:
    lines = [
        f"LQR on the {summary['model']} model ({'discrete %g Hz' % summary['discrete_hz'] if summary['discrete_hz'] else 'continuous'})",
        f"states: {', '.join(summary['state_names'])}",
        "K = " + "  ".join(f"{v:.6g}" for v in summary["K"][0]),
        "closed-loop poles [rad/s]: " + ", ".join(
            f"{re:.4f}" if abs(im) < 1e-9 else f"{re:.4f}{im:+.4f}j" for re, im in summary["closed_loop_poles"]),
        f"Riccati residual: {summary['riccati_residual']:.2e}",
        "",
        f"{'requirement':<20} {'value':>12} {'bound':<28} {'pass':<5} detail",
    ]
    for r in summary["requirements"]:
        value = r["value"] if isinstance(r["value"], str) else f"{r['value']:.4g}"
        lines.append(f"{r['name']:<20} {value:>12} {r['bound']:<28} {'yes' if r['passed'] else 'NO':<5} {r['detail']}")
    if summary["tuner"]:
        lines.append("")
        lines.append(f"tuner: {summary['tuner']}")
    return "\n".join(lines)


def _cmd_lqr(args: argparse.Namespace) -> int:
    params = _params_and_slope(args)
    model = planar_model(params, slope=math.radians(args.slope_deg), friction=args.friction)
    try:
        requirements = Requirements(torque_limit_Nm=args.torque_limit,
                                    min_decay_rate_rad_s=args.min_decay_rate)
        if not math.isfinite(args.torque_limit):
            raise ValueError(f"--torque-limit: must be finite, got {args.torque_limit}")
    except ValueError as err:
        raise UsageError(str(err)) from None
    tuned = None
    if args.r_diag is not None and args.q_diag is None:
        raise UsageError("--r-diag goes with --q-diag (not with --bryson or --tune)")
    try:
        if args.tune:
            result = tune_lqr(model, requirements, SearchSpace(torque_Nm=args.torque_limit),
                              discrete_hz=args.discrete_hz)
            design, tuned = result.best.design, result.message
            results, steps = result.best.results, result.best.step_metrics
        else:
            if args.q_diag is not None or args.r_diag is not None:
                if args.q_diag is None or args.r_diag is None:
                    raise UsageError("--q-diag and --r-diag go together")
                Q, R = np.diag(args.q_diag), np.diag(args.r_diag)
            else:
                maxima = _parse_bryson(args.bryson or "")
                Q, R = bryson_weights(model, maxima, integral=args.integral)
            design = design_lqr(model, Q=Q, R=R, integral=args.integral, discrete_hz=args.discrete_hz)
            ((results, steps),) = assess_designs(model, [design], requirements)
    except ValueError as err:
        raise UsageError(str(err)) from None
    summary = lqr_summary(model, design, results, steps, tuned_message=tuned)
    print(json.dumps(summary, indent=2) if args.json else _lqr_text(summary))
    return 0


def _load(path: str):
    from workbench.study.loader import StudyError, load_study

    try:
        return load_study(path)
    except StudyError as err:
        raise UsageError(str(err)) from None


def _cmd_validate(args: argparse.Namespace) -> int:
    from workbench.study.cases import expand

    config = _load(args.study)
    try:
        cases = expand(config)
    except ValueError as err:
        raise UsageError(f"{args.study}: {str(err).splitlines()[0]}") from None
    print(f"{args.study}: valid study {config.name!r} with {len(cases)} cases, "
          f"{len(config.limits)} limits")
    return 0


def _cmd_schema(args: argparse.Namespace) -> int:
    from workbench.study.schema import StudyConfig

    print(json.dumps(StudyConfig.model_json_schema(), indent=2))
    return 0


def _cmd_run(args: argparse.Namespace, *, run_cases: bool = True) -> int:
    from workbench.study.cases import expand
    from workbench.study.runner import estimate_seconds, run_study

    config = _load(args.study)
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers: must be >= 1, got {args.workers}")
    workers = args.workers if args.workers is not None else config.execution.workers
    if args.dry_run:
        cases = expand(config) if run_cases else []
        print(f"{config.name}: {len(cases)} cases, {len(config.limits)} limits; "
              f"estimated {estimate_seconds(cases, workers):.0f} s for the cases on {workers} worker(s) "
              "(limits not included)")
        return 0
    try:
        summary = run_study(config, Path(args.out), workers=args.workers, executor=args.executor,
                            scheduler=args.scheduler, fresh=args.fresh, progress=not args.quiet,
                            run_cases=run_cases)
    except ValueError as err:
        raise UsageError(str(err)) from None
    print(f"{config.name}: {summary.cases} cases ({summary.ran} run, {summary.resumed} resumed, "
          f"{summary.failed} with errors), {summary.limits} limits, {summary.wall_s:.1f} s -> {summary.out_dir}")
    if run_cases and not getattr(args, "no_report", False):
        md = _build_report(summary.out_dir)
        print(f"report: {md} and {md.with_suffix('.html')}")
        if getattr(args, "open", False):
            _open_in_browser(md.with_suffix(".html"))
    return 0


def _open_in_browser(html: Path) -> None:
    """Open a report in the desktop's browser; on a machine without a display just say where."""
    import os
    import webbrowser

    has_display = sys.platform in ("darwin", "win32") or os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    if not has_display or not webbrowser.open(html.resolve().as_uri()):
        print(f"(no desktop browser here: open {html} in any browser; it is one self-contained file)")


def _build_report(out_dir: Path) -> Path:
    from workbench.report.build import build_report

    return build_report(out_dir)


def _cmd_report(args: argparse.Namespace) -> int:
    folder = Path(args.results_dir)
    if not folder.is_dir():
        raise UsageError(f"results_dir: {folder} is not a folder")
    try:
        md = _build_report(folder)
    except FileNotFoundError as err:
        raise UsageError(str(err)) from None
    print(f"report: {md} and {md.with_suffix('.html')}")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    import json
    import shutil

    from workbench.report.thesis import THESIS_STUDIES
    from workbench.study.results import atomic_write_text
    from workbench.study.runner import run_study

    studies = Path(args.studies)
    out = Path(args.out)
    missing = [n for n in THESIS_STUDIES if not (studies / f"{n.removeprefix('thesis_')}.yaml").exists()]
    if missing or not (studies / "printed.yaml").exists():
        raise UsageError(f"--studies: {studies} must hold printed.yaml and "
                         + ", ".join(f"{n.removeprefix('thesis_')}.yaml" for n in THESIS_STUDIES))
    out.mkdir(parents=True, exist_ok=True)
    for name in THESIS_STUDIES:
        config = _load(str(studies / f"{name.removeprefix('thesis_')}.yaml"))
        try:
            summary = run_study(config, out, fresh=args.fresh, progress=not args.quiet)
        except ValueError as err:  # a locked folder, a bad override: the user's to fix
            raise UsageError(str(err)) from None
        _build_report(summary.out_dir)
        print(f"{config.name}: {summary.cases} cases, {summary.limits} limits, {summary.wall_s:.1f} s")
    shutil.copyfile(studies / "printed.yaml", out / "printed.yaml")
    atomic_write_text(out / "reproduction.json", json.dumps({"studies": list(THESIS_STUDIES)}, indent=2) + "\n")
    md = _build_report(out)
    print(f"report: {md} and {md.with_suffix('.html')}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from workbench.report.compare import comparison_pairs, verdict
    from workbench.report.results_data import load_results

    config = _load(args.study)
    kinds = {name: spec.kind for name, spec in config.controllers.items()}
    if "nmpc" not in kinds.values() or not any(k.startswith("lqr") for k in kinds.values()):
        raise UsageError("compare: the study needs an LQR-family controller (lqr, lqr_tuned, "
                         f"lqr_per_plane) and an nmpc controller; it has {kinds}")
    args.dry_run = False
    args.no_report = False
    code = _cmd_run(args)  # resumes: finished cases are not run again
    if code:
        return code
    res = load_results(Path(args.out) / config.name)
    for lqr, mpc in comparison_pairs(res):
        print(f"\n{lqr} vs {mpc}:")
        for statement in verdict(res, lqr, mpc):
            print(f"  - {statement.text.replace('**', '')}")
    return 0


def _add_run_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("study", help="study YAML file")
    parser.add_argument("--out", default="results", help="results base folder (default: results)")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--executor", choices=["local", "dask"], default=None)
    parser.add_argument("--scheduler", default=None, help="dask scheduler address")
    parser.add_argument("--fresh", action="store_true", help="discard earlier results of the study")
    parser.add_argument("--dry-run", action="store_true", help="print the case count and an estimate")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--no-report", action="store_true", help="do not build report.md / report.html")
    parser.add_argument("--open", action="store_true", help="open report.html in the browser afterwards")


def _add_model_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help=f"override a parameter (SI units); names: {', '.join(param_names())}",
    )
    parser.add_argument("--slope-deg", type=float, default=0.0, help="floor slope [deg]")
    parser.add_argument("--friction", choices=FRICTION_MODES, default="auto")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="workbench", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    model = commands.add_parser("model", help="build a model and print its linear analysis")
    model.add_argument("kind", choices=["planar", "spatial"], help="model family")
    _add_model_options(model)
    model.add_argument("--at", metavar="NAME=VALUE,...",
                       help="spatial: linearize at this state/input (others at the trim)")
    model.add_argument("--coordinates", choices=PLANAR_COORDINATES, default="absolute")
    model.add_argument(
        "--rolling-speed", type=float, default=0.0, help="trim at this ball rate [rad/s]"
    )
    model.add_argument("--json", action="store_true", help="print one JSON object")
    model.add_argument("--out", metavar="DIR", help="also write model.json and report.md here")
    model.set_defaults(handler=_cmd_model)

    lqr = commands.add_parser("lqr", help="design an LQR and check it against the requirements")
    lqr.add_argument("kind", choices=["planar"], help="model family")
    _add_model_options(lqr)
    weights = lqr.add_mutually_exclusive_group()
    weights.add_argument(
        "--bryson", metavar="NAME=VALUE,...", nargs="?", const="",
        help=f"Bryson maxima (default: the thesis's); names: {', '.join(bryson_field_names())}",
    )
    weights.add_argument("--q-diag", type=float, nargs="+", metavar="Q", help="diagonal of Q")
    weights.add_argument("--tune", action="store_true", help="search weights meeting the requirements")
    lqr.add_argument("--r-diag", type=float, nargs="+", metavar="R", help="diagonal of R")
    lqr.add_argument("--integral", action="store_true", help="integral action on the ball angle")
    lqr.add_argument("--discrete-hz", type=float, default=None, help="discrete design at this rate")
    lqr.add_argument("--torque-limit", type=float, default=30.0, help="motor limit [N m]")
    lqr.add_argument("--min-decay-rate", type=float, default=0.0,
                     help="require every closed-loop pole to have Re <= -this [rad/s]")
    lqr.add_argument("--json", action="store_true", help="print one JSON object")
    lqr.set_defaults(handler=_cmd_lqr)

    run = commands.add_parser("run", help="run a study: cases, limits, results folder")
    _add_run_options(run)
    run.set_defaults(handler=_cmd_run)
    limits = commands.add_parser("limits", help="find a study's stability limits only")
    _add_run_options(limits)
    limits.set_defaults(handler=lambda a: _cmd_run(a, run_cases=False))
    report = commands.add_parser("report", help="build report.md and report.html from saved results")
    report.add_argument("results_dir", help="a study's results folder (e.g. results/mass)")
    report.set_defaults(handler=_cmd_report)
    compare = commands.add_parser("compare", help="run a study with LQR and MPC controllers and "
                                  "print the side-by-side verdict (report included)")
    _add_run_options(compare)
    compare.set_defaults(handler=_cmd_compare)
    reproduce = commands.add_parser("reproduce", help="run the thesis-reproduction studies and build "
                                    "the discrepancy report")
    reproduce.add_argument("--studies", default="studies/thesis", help="folder of the thesis studies")
    reproduce.add_argument("--out", default="results/thesis", help="output folder")
    reproduce.add_argument("--fresh", action="store_true", help="discard earlier results")
    reproduce.add_argument("--quiet", action="store_true", help="no progress bar")
    reproduce.set_defaults(handler=_cmd_reproduce)
    validate = commands.add_parser("validate", help="check a study file")
    validate.add_argument("study")
    validate.set_defaults(handler=_cmd_validate)
    schema = commands.add_parser("schema", help="print the study JSON Schema")
    schema.set_defaults(handler=_cmd_schema)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``workbench`` console script."""
    args = _parser().parse_args(argv)
    try:
        return args.handler(args)
    except UsageError as err:
        print(f"workbench: error: {err}" if "\n" not in str(err) else str(err), file=sys.stderr)
        return 2
    except Exception as err:  # noqa: BLE001 - a run failure is exit 1 with its reason
        print(f"workbench: run failed: {type(err).__name__}: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
