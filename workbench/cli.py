"""The workbench command line: design ballbot controllers, run studies, read their reports.

Exit codes: 0 success, 2 bad user input (one-line message on stderr), 1 unexpected failure,
130 interrupted by Ctrl-C (one line on stderr: what was saved and how to go on).
Heavy modules (CasADi, python-control, the report) are imported by the command that needs
them, so ``workbench --help`` and ``--version`` answer at once.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from typing import TYPE_CHECKING

from importlib import metadata

if TYPE_CHECKING:
    from workbench.params import BallbotParams

__all__ = ["main"]

# Every command and its one-line description: the full parser and the fast top-level help
# both read this table.
COMMANDS = {
    "model": "build a model and print its linear analysis",
    "lqr": "design an LQR and check it against the requirements (a study's `kind: lqr` design)",
    "run": "run a study: cases, limits, results folder and report",
    "limits": "find a study's stability limits only (and rebuild its report)",
    "report": "build report.md and report.html from saved results",
    "compare": "run a study with LQR and MPC controllers and print the side-by-side verdict",
    "reproduce": "run the thesis-reproduction studies and build the discrepancy report",
    "export": "write a study controller as a standalone C library (LQR laws, the rti NMPC) and build it",
    "sil": "software in the loop: a study's scenarios with the Python controller and its library",
    "validate": "check a study file (cases and limits, without running them)",
    "schema": "print the study JSON Schema",
}


class UsageError(Exception):
    """Bad user input; reported on one line with exit status 2."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C where the command knows what it has kept; the message is the line printed."""


def parse_assignments(items: Sequence[str], *, option: str, valid: Sequence[str],
                      what: str = "name") -> dict[str, float]:
    """``NAME=VALUE`` items as numbers, each name checked against ``valid``.

    Raises
    ------
    UsageError
        Naming the option and the item, and listing the valid names.
    """
    names = ", ".join(valid)
    values: dict[str, float] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep:
            raise UsageError(f"{option} {item!r}: expected NAME=VALUE; valid names: {names}")
        if name not in valid:
            raise UsageError(f"{option}: unknown {what} {name!r}; valid names: {names}")
        try:
            values[name] = float(text)
        except ValueError:
            raise UsageError(f"{option} {name}: {text!r} is not a number") from None
    return values


def _comma_items(text: str | None) -> list[str]:
    return [part.strip() for part in (text or "").split(",") if part.strip()]


def _params_and_slope(args: argparse.Namespace) -> BallbotParams:
    from workbench.params import BallbotParams, param_names

    overrides = parse_assignments(args.set or [], option="--set", valid=param_names(),
                                  what="parameter")
    try:
        params = BallbotParams().replace(**overrides)
    except ValueError as err:
        raise UsageError(str(err)) from None
    if not math.isfinite(args.slope_deg) or abs(args.slope_deg) >= 90:
        raise UsageError(f"--slope-deg: must be within (-90, 90), got {args.slope_deg}")
    return params


def _cmd_model(args: argparse.Namespace) -> int:
    from workbench.report.document import render_text
    from workbench.models import SPATIAL_LAYOUT
    from workbench.report.summaries import (model_blocks, planar_model_summary,
                                            spatial_model_summary, write_model_report)

    params = _params_and_slope(args)
    if not math.isfinite(args.rolling_speed):
        raise UsageError(f"--rolling-speed: must be finite, got {args.rolling_speed}")
    try:
        if args.kind == "spatial":
            at = parse_assignments(_comma_items(args.at), option="--at",
                                   valid=SPATIAL_LAYOUT.state_names + SPATIAL_LAYOUT.input_names)
            summary = spatial_model_summary(params, slope_deg=args.slope_deg, at=at)
        else:
            if args.at:
                raise UsageError("--at: only for the spatial model")
            summary = planar_model_summary(params, slope_deg=args.slope_deg, friction=args.friction,
                                           coordinates=args.coordinates,
                                           rolling_speed=args.rolling_speed)
    except ValueError as err:
        raise UsageError(str(err)) from None
    if args.out is not None:
        write_model_report(Path(args.out), summary)
    print(json.dumps(summary, indent=2) if args.json else render_text(model_blocks(summary)))
    return 0


def _validated(cls, data: dict, label: str):
    from pydantic import ValidationError

    """A schema record from CLI values; a validation error names the option."""
    try:
        return cls.model_validate(data)
    except ValidationError as err:
        first = err.errors()[0]
        where = ".".join(str(k) for k in first["loc"])
        message = first["msg"].removeprefix("Value error, ")
        raise UsageError(f"{label}: {where + ': ' if where else ''}{message}") from None


def _cmd_lqr(args: argparse.Namespace) -> int:
    from workbench.control.bryson import bryson_field_names
    from workbench.control.requirements import Requirements
    from workbench.params import param_names
    from workbench.report.document import render_text
    from workbench.report.summaries import lqr_blocks, lqr_summary
    from workbench.study.design_check import check_lqr
    from workbench.study.schema import LqrSpec, ModelSpec, TunedLqrSpec

    params = _params_and_slope(args)
    if not math.isfinite(args.torque_limit):
        raise UsageError(f"--torque-limit: must be finite, got {args.torque_limit}")
    if args.r_diag is not None and args.q_diag is None:
        raise UsageError("--r-diag goes with --q-diag (not with --bryson or --tune)")
    model = _validated(ModelSpec, {
        "kind": args.kind, "params": {k: getattr(params, k) for k in param_names()},
        "slope_deg": args.slope_deg, "friction": args.friction,
        "torque_limit_Nm": args.torque_limit}, "model")
    requirements = {"min_decay_rate_rad_s": args.min_decay_rate}
    if args.tune:
        spec = _validated(TunedLqrSpec, {"kind": "lqr_tuned", "discrete_hz": args.discrete_hz,
                                         "requirements": requirements}, "--tune")
    else:
        bryson = parse_assignments(_comma_items(args.bryson), option="--bryson",
                                   valid=bryson_field_names(), what="maximum")
        explicit = args.q_diag is not None
        weights = {"q_diag": args.q_diag, "r_diag": args.r_diag} if explicit else {"bryson": bryson}
        spec = _validated(LqrSpec, {"kind": "lqr", "integral": args.integral,
                                    "discrete_hz": args.discrete_hz, **weights},
                          "--q-diag/--r-diag" if explicit else "--bryson")
    try:
        check = check_lqr(model, spec, None if args.tune else Requirements(**requirements))
    except ValueError as err:
        raise UsageError(str(err).splitlines()[0]) from None
    summary = lqr_summary(check)
    print(json.dumps(summary, indent=2) if args.json else render_text(lqr_blocks(summary)))
    return 0


def _out_folder(value: str) -> Path:
    """``--out``: a folder (created by the run) or nothing yet; never an existing file."""
    path = Path(value)
    for part in (path, *path.parents):
        if part.exists():
            if not part.is_dir():
                raise UsageError(f"--out: {part} is a file, not a folder; give a folder for the results")
            break
    return path


def _load(path: str):
    from workbench.study.loader import StudyError, load_study

    try:
        return load_study(path)
    except StudyError as err:
        raise UsageError(str(err)) from None


def _cmd_validate(args: argparse.Namespace) -> int:
    from workbench.study.cases import iter_cases
    from workbench.study.limits import limit_searches

    config = _load(args.study)
    try:
        n_cases = sum(1 for _ in iter_cases(config))  # every case made once, none kept
    except ValueError as err:
        raise UsageError(f"{args.study}: {str(err).splitlines()[0]}") from None
    # Counted as `run` counts them: one per limit and controller it applies to.
    print(f"{args.study}: valid study {config.name!r} with {n_cases} cases, "
          f"{len(limit_searches(config))} limits")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from workbench.export.library import BuildError
    from workbench.export.sil import export_controller

    config = _load(args.study)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out: {out} is a file, not a folder")
    try:
        library = export_controller(config, args.controller, out,
                                    precision="float32" if args.float32 else "double",
                                    build=not args.no_build)
    except ValueError as err:
        raise UsageError(str(err)) from None
    except BuildError as err:
        print(f"workbench: the sources are in {out}, but the build failed: {err}", file=sys.stderr)
        return 1
    built = "" if args.no_build else ", built libcontroller.so and libcontroller.a"
    print(f"{config.name}/{args.controller}: C controller ({library.precision}; {library.nx} "
          f"states, {library.nr} references, {library.nu} torques, every "
          f"{library.dt_s:g} s) -> {out}{built}")
    return 0


def _cmd_sil(args: argparse.Namespace) -> int:
    from workbench.export.library import BuildError
    from workbench.export.sil import software_in_the_loop

    config = _load(args.study)
    try:
        report = software_in_the_loop(config, args.controller, Path(args.export))
    except ValueError as err:
        raise UsageError(str(err)) from None
    except BuildError as err:
        print(f"workbench: could not build the library: {err}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(report.as_dict(), indent=2))
        return 0
    print(f"{config.name}/{args.controller} ({report.precision}): max_torque_difference_Nm = "
          f"{report.max_torque_difference_Nm:.3g}, step_time_median_us = "
          f"{report.step_time_median_us:.3g}, step_time_max_us = {report.step_time_max_us:.3g}, "
          f"fallback_steps = {report.fallback_steps}")
    for run in report.runs:
        print(f"  {run.scenario}: torque difference {run.max_torque_difference_Nm:.3g} N·m over "
              f"{run.steps} steps ({run.saturated_steps} saturated); max pitch "
              f"{run.python.max_pitch_deg:.6g}° (Python) / {run.library.max_pitch_deg:.6g}° "
              f"(library), settling {run.python.settling_time_s:.6g} s / "
              f"{run.library.settling_time_s:.6g} s, fell {run.python.fell} / {run.library.fell}")
    return 0


def _cmd_schema(args: argparse.Namespace) -> int:
    from workbench.study.schema import StudyConfig

    print(json.dumps(StudyConfig.model_json_schema(), indent=2))
    return 0


def _cmd_run(args: argparse.Namespace, *, run_cases: bool = True) -> int:
    from workbench.study.cases import count_cases, iter_cases
    from workbench.study.limits import limit_searches
    from workbench.study.retention import estimate_disk
    from workbench.study.runner import estimate_limit_seconds, estimate_seconds, run_study

    config = _load(args.study)
    out = _out_folder(args.out)
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers: must be >= 1, got {args.workers}")
    workers = args.workers if args.workers is not None else config.execution.workers
    if args.dry_run:
        n_cases = count_cases(config) if run_cases else 0
        n_limits = len(limit_searches(config))
        seconds = estimate_seconds(iter_cases(config), workers) if n_cases else 0.0
        limit_s = estimate_limit_seconds(config)
        def rough(x: float) -> str:
            return f"{x:.0f}" if x >= 10 else f"{x:.1f}"

        print(f"{config.name}: {n_cases} cases, {n_limits} limits; estimated {rough(seconds)} s "
              f"for the cases on {workers} worker(s) and {rough(limit_s)} s for the limits "
              f"(rough: per case kind, on a 2-core machine)")
        if n_cases:
            disk = estimate_disk(config, iter_cases(config))
            print(f"disk: at most {disk.total_MB:.3g} MB ({disk.tables_bytes / 1e6:.3g} MB tables, "
                  f"{disk.kept_trajectories} trajectories, {disk.trajectories_bytes / 1e6:.3g} MB; "
                  f"execution.trajectories: {config.execution.trajectories}); budget "
                  f"execution.disk_budget_MB = {config.execution.disk_budget_MB:g}"
                  + (" — the run would be refused" if disk.total_MB > config.execution.disk_budget_MB
                     else ""))
        return 0
    try:
        summary = run_study(config, out, workers=args.workers, executor=args.executor,
                            scheduler=args.scheduler, fresh=args.fresh, progress=not args.quiet,
                            run_cases=run_cases)
    except ValueError as err:
        raise UsageError(str(err)) from None
    if run_cases:
        print(f"{config.name}: {summary.cases} cases ({summary.ran} run, {summary.resumed} "
              f"resumed, {summary.failed} with errors), {summary.limits} limits, "
              f"{summary.wall_s:.1f} s -> {summary.out_dir}")
    else:
        print(f"{config.name}: {summary.limits} limits, {summary.wall_s:.1f} s -> "
              f"{summary.out_dir / 'limits.json'}")
    # `limits` rebuilds the report when the folder has the cases it is drawn from.
    has_cases = any((summary.out_dir / name).exists() for name in ("cases.csv", "cases.parquet"))
    if has_cases and not getattr(args, "no_report", False):
        try:
            md = _build_report(summary.out_dir)
        except BaseException as err:
            from workbench.numerics.interrupts import interrupted

            if not (isinstance(err, KeyboardInterrupt) or interrupted()):
                raise
            raise Interrupted(f"interrupted while building the report; the results in "
                              f"{summary.out_dir} are complete; `workbench report "
                              f"{summary.out_dir}` builds it") from None
        print(f"report: {md} and {md.with_suffix('.html')}")
        if getattr(args, "open", False):
            _open_in_browser(md.with_suffix(".html"))
    elif not run_cases and (getattr(args, "open", False) or getattr(args, "no_report", False)):
        print(f"(no report: {summary.out_dir} has no cases yet; `workbench run` makes them)")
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
    from workbench.study.lock import active_run

    folder = Path(args.results_dir)
    if not folder.is_dir():
        raise UsageError(f"results_dir: {folder} is not a folder")
    writer = active_run(folder)
    if writer is not None:
        raise UsageError(f"results_dir: {folder} is being written by a run in progress "
                         f"({writer.describe()}); build its report when that run has finished "
                         "(it builds one itself unless run with --no-report)")
    try:
        md = _build_report(folder)
    except FileNotFoundError as err:
        raise UsageError(str(err)) from None
    print(f"report: {md} and {md.with_suffix('.html')}")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from workbench.report.reproduce import reproduce_thesis
    from workbench.study.loader import StudyError

    def done(summary) -> None:
        print(f"{summary.out_dir.name}: {summary.cases} cases, {summary.limits} limits, "
              f"{summary.wall_s:.1f} s")

    try:
        md = reproduce_thesis(Path(args.studies), _out_folder(args.out), fresh=args.fresh,
                              progress=not args.quiet, on_study=done)
    except (FileNotFoundError, StudyError, ValueError) as err:  # the user's to fix
        raise UsageError(str(err)) from None
    print(f"report: {md} and {md.with_suffix('.html')}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from workbench.report.compare import comparison_pairs, physical_statements, verdict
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
    for statement in physical_statements(res):
        print(f"\n{statement.text.replace('**', '')}")
    for lqr, mpc in comparison_pairs(res):
        print(f"\n{lqr} vs {mpc}:")
        for statement in verdict(res, lqr, mpc):
            print(f"  - {statement.text.replace('**', '')}")
    return 0


def _add_run_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("study", help="study YAML file")
    parser.add_argument("--out", default="results", help="results base folder (default: results)")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default: the study's execution.workers)")
    parser.add_argument("--executor", choices=["local", "dask"], default=None,
                        help="where the cases run (default: the study's execution.executor)")
    parser.add_argument("--scheduler", default=None, help="dask scheduler address")
    parser.add_argument("--fresh", action="store_true", help="discard earlier results of the study")
    parser.add_argument("--dry-run", action="store_true", help="print the case count and an estimate")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--no-report", action="store_true", help="do not build report.md / report.html")
    parser.add_argument("--open", action="store_true", help="open report.html in the browser afterwards")


def _add_model_options(parser: argparse.ArgumentParser) -> None:
    from workbench.models import FRICTION_MODES
    from workbench.params import param_names

    parser.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help=f"override a parameter (SI units); names: {', '.join(param_names())}",
    )
    parser.add_argument("--slope-deg", type=float, default=0.0, help="floor slope [deg]")
    parser.add_argument("--friction", choices=FRICTION_MODES, default="auto",
                        help="friction form of the model (default: auto, from the parameters)")


def _add_controller_target(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("study", help="study YAML file")
    parser.add_argument("--controller", required=True, help="controller name in the study")


def _top_parser() -> tuple[argparse.ArgumentParser, argparse._SubParsersAction]:
    parser = argparse.ArgumentParser(prog="workbench", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version",
                        version=f"workbench {metadata.version('ballbot-workbench')}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    return parser, commands


def _help_parser() -> argparse.ArgumentParser:
    """The top level alone (commands and their descriptions), without importing any of them."""
    parser, commands = _top_parser()
    for name, text in COMMANDS.items():
        commands.add_parser(name, help=text)
    return parser


def _parser() -> argparse.ArgumentParser:
    from workbench.control.bryson import bryson_field_names
    from workbench.models import PLANAR_COORDINATES

    parser, commands = _top_parser()
    model = commands.add_parser("model", help=COMMANDS["model"])
    model.add_argument("kind", choices=["planar", "spatial"], help="model family")
    _add_model_options(model)
    model.add_argument("--at", metavar="NAME=VALUE,...",
                       help="spatial: linearize at this state/input (others at the trim)")
    model.add_argument("--coordinates", choices=PLANAR_COORDINATES, default="absolute",
                       help="planar: absolute ball angle θ, or relative to the body (φ = θ − ψ)")
    model.add_argument(
        "--rolling-speed", type=float, default=0.0, help="trim at this ball rate [rad/s]"
    )
    model.add_argument("--json", action="store_true", help="print one JSON object")
    model.add_argument("--out", metavar="DIR", help="also write model.json and report.md here")
    model.set_defaults(handler=_cmd_model)

    lqr = commands.add_parser("lqr", help=COMMANDS["lqr"])
    lqr.add_argument("kind", choices=["planar", "spatial"], help="model family")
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

    run = commands.add_parser("run", help=COMMANDS["run"])
    _add_run_options(run)
    run.set_defaults(handler=_cmd_run)
    limits = commands.add_parser("limits", help=COMMANDS["limits"])
    _add_run_options(limits)
    limits.set_defaults(handler=lambda a: _cmd_run(a, run_cases=False))
    report = commands.add_parser("report", help=COMMANDS["report"])
    report.add_argument("results_dir", help="a study's results folder (e.g. results/mass)")
    report.set_defaults(handler=_cmd_report)
    compare = commands.add_parser("compare", help=COMMANDS["compare"])
    _add_run_options(compare)
    compare.set_defaults(handler=_cmd_compare,
                         interrupted="interrupted; the results in {out} are kept; run the same "
                                     "command again to resume")
    reproduce = commands.add_parser("reproduce", help=COMMANDS["reproduce"])
    reproduce.add_argument("--studies", default="studies/thesis", help="folder of the thesis studies")
    reproduce.add_argument("--out", default="results/thesis", help="output folder")
    reproduce.add_argument("--fresh", action="store_true", help="discard earlier results")
    reproduce.add_argument("--quiet", action="store_true", help="no progress bar")
    reproduce.set_defaults(handler=_cmd_reproduce,
                           interrupted="interrupted; the studies finished so far are saved in "
                                       "{out}; run the same command again to resume")
    export = commands.add_parser("export", help=COMMANDS["export"])
    _add_controller_target(export)
    export.add_argument("--out", required=True, metavar="DIR", help="folder for the C sources")
    export.add_argument("--float32", action="store_true",
                        help="single precision (float) throughout; an NMPC whose condensed QP "
                             "is too ill-conditioned for float is refused")
    export.add_argument("--no-build", action="store_true", help="write the sources only")
    export.set_defaults(handler=_cmd_export,
                        interrupted="interrupted; the C sources in {out} may be incomplete; run "
                                    "the same command again to write them")
    sil = commands.add_parser("sil", help=COMMANDS["sil"])
    _add_controller_target(sil)
    sil.add_argument("--export", required=True, metavar="DIR", help="a `workbench export` folder")
    sil.add_argument("--json", action="store_true", help="print one JSON object")
    sil.set_defaults(handler=_cmd_sil)
    validate = commands.add_parser("validate", help=COMMANDS["validate"])
    validate.add_argument("study", help="study YAML file")
    validate.set_defaults(handler=_cmd_validate)
    schema = commands.add_parser("schema", help=COMMANDS["schema"])
    schema.set_defaults(handler=_cmd_schema)
    return parser


def _interrupted_line(args: argparse.Namespace, err: KeyboardInterrupt) -> str:
    """What an interrupted command kept: the run's account, the command's, or nothing."""
    # A run's account comes from the runner, which is then imported already (importing it here
    # only to check would load the whole study package on the way out).
    runner = sys.modules.get("workbench.study.runner")
    if isinstance(err, Interrupted) or (runner is not None and isinstance(err, runner.RunInterrupted)):
        return str(err)
    # The command's own line names its folders (``{out}``: the option's value).
    return getattr(args, "interrupted", "interrupted; nothing was saved").format_map(vars(args))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``workbench`` console script."""
    words = list(sys.argv[1:] if argv is None else argv)
    if not words or words[0] in ("-h", "--help", "--version"):
        _help_parser().parse_args(words)  # prints the help or version and exits
    try:
        args = _parser().parse_args(words)  # imports CasADi: a moment to press Ctrl-C in
        from workbench.numerics.interrupts import interrupted, noting_interrupts
    except KeyboardInterrupt:
        print("workbench: interrupted; nothing was saved", file=sys.stderr)
        return 130
    with noting_interrupts():
        try:
            return args.handler(args)
        except BaseException as err:
            if not (isinstance(err, KeyboardInterrupt) or interrupted()):
                return _failed(err)
            # Also a Ctrl-C that pydantic or a solver turned into another error.
            line = _interrupted_line(args, err)
    if argv is None:
        # The console script exits next: a second Ctrl-C must not break the clean-up at exit
        # (the JIT build folder).
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Exit as the shell expects of a Ctrl-C, with one line instead of a traceback.
    print(f"workbench: {line}", file=sys.stderr)
    return 130


def _failed(err: BaseException) -> int:
    """Print a command's error; its exit status (re-raises what is not an error: SystemExit)."""
    if isinstance(err, UsageError):
        # Every line of a report of several errors carries the prefix (grep-able, one per line).
        for line in str(err).splitlines() or [""]:
            print(f"workbench: error: {line}", file=sys.stderr)
        return 2
    if isinstance(err, Exception):  # a run failure is exit 1 with its reason
        print(f"workbench: run failed: {type(err).__name__}: {err}", file=sys.stderr)
        return 1
    raise err


if __name__ == "__main__":
    sys.exit(main())
