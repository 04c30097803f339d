"""Software in the loop: a study's scenarios with the Python controller and with its exported C
library, at the study's nominal point.

Both runs go through the same (Python) closed loop — plant, drive, delays and sensing of the
study — so the only difference is the controller: the workbench's law (:class:`LqrController`,
or the ``rti`` MPC in its Python sequence of phases, without preview, as the library sees the
reference) or the built library called through ``ctypes``. In double precision an LQR law's
torques agree to rounding (≈ 1e-13 N·m) and the NMPC's to the agreement of two builds of one
DAQP release (CasADi's and the vendored sources at ``-O2``) solving the same QPs; in
``float32`` (either kind) the report shows the deviation, the fallbacks and what they do to the
metrics.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.control.feedback import LqrController
from workbench.control.mpc.condensed import hessian_condition
from workbench.control.mpc.controller import MpcController, mpc_problem
from workbench.control.mpc.problem import MpcProblem
from workbench.export.library import LibraryController, build_library, write_library
from workbench.export.lqr_c import PRECISIONS, STATUS_BITS, CLibrary, lqr_c_library
from workbench.export.mpc_c import MPC_STATUS_BITS, mpc_c_library
from workbench.models.base import Model
from workbench.sim.closed_loop import simulate
from workbench.sim.protocol import Controller
from workbench.sim.metrics import Metrics, metrics
from workbench.study.build import build_model, design_controller, sim_options, weights
from workbench.study.results import config_hash
from workbench.study.schema import StudyConfig

__all__ = ["export_controller", "software_in_the_loop", "SilReport", "SilRun", "EXPORT_RECORD"]

EXPORT_RECORD = "export.json"


def _nominal_controller(config: StudyConfig, controller_name: str, *, problem_only: bool = False
                        ) -> tuple[Model, LqrController | MpcController | MpcProblem]:
    """The study's controller at its nominal point, if it can be exported (checked before
    anything is built or written); with ``problem_only`` an NMPC's problem, not the controller
    (exporting needs no in-process back end, whose build takes most of the time)."""
    if controller_name not in config.controllers:
        raise ValueError(f"--controller: {controller_name!r} is not one of the study's "
                         f"controllers ({', '.join(config.controllers)})")
    spec = config.controllers[controller_name]
    if spec.kind == "nmpc" and spec.backend != "rti":
        why = (" (its compiled step links the HPIPM and BLASFEO libraries of CasADi's wheel, "
               "whose sources are not shipped)" if spec.backend == "rti_sparse" else "")
        raise ValueError(f"--controller: {controller_name!r} uses the {spec.backend} back end{why}; "
                         "only the condensed real-time iteration (backend: rti) can be exported")
    model = build_model(config.model)
    if spec.kind == "nmpc" and problem_only:
        Q, R = weights(spec, model)
        return model, mpc_problem(model, Q=Q, R=R, integral=spec.integral, config=spec.mpc_config())
    built = design_controller(spec, model)
    if not isinstance(built.controller, (LqrController, MpcController)):
        raise ValueError(f"--controller: {controller_name!r} is a {spec.kind} controller; LQR "
                         "laws (lqr, lqr_tuned, lqr_per_plane) and the nmpc (backend rti) can be "
                         "exported")
    return model, built.controller


# What a float32 factorization resolves: cond(H) · ε below 1 (a QP of larger condition fails its
# Cholesky factorization or its KKT check on every step, and the controller runs its fallback).
_FLOAT32_EPS = float(np.finfo(np.float32).eps)


def _check_single_precision(problem: MpcProblem, controller_name: str) -> float:
    """The condensed Hessian's condition at the trim; raises when float32 cannot solve it."""
    condition = hessian_condition(problem)
    if not condition * _FLOAT32_EPS < 1.0:
        raise ValueError(
            f"--float32: the nmpc controller {controller_name!r} cannot run in single precision: "
            f"its condensed QP's Hessian has condition {condition:.3g} at the trim, and float "
            f"resolves at most 1/eps = {1 / _FLOAT32_EPS:.3g} (every QP would fail and the "
            f"controller run its LQR fallback); export it in double, or shorten horizon_s "
            f"(the condition grows with the unstable model's growth over the horizon)")
    return condition


def export_controller(config: StudyConfig, controller_name: str, out_dir: Path, *,
                      precision: str = "double", build: bool = True) -> CLibrary:
    """Write (and, with ``build``, make) the C library of a study's controller at its nominal
    point, with an ``export.json`` record of what it is.

    Raises
    ------
    ValueError
        For an unknown controller, one that cannot be exported (not an LQR law or an ``rti``
        NMPC), an unknown precision, or ``float32`` for an NMPC whose condensed QP is too
        ill-conditioned for single precision (condition × ε_float ≥ 1 at the trim; the
        condition is recorded in ``export.json``); nothing is written then.
    workbench.export.library.BuildError
        When ``build`` and the compiler fails.
    """
    if precision not in PRECISIONS:
        raise ValueError(f"precision: {precision!r} is not one of {', '.join(PRECISIONS)}")
    model, controller = _nominal_controller(config, controller_name, problem_only=True)
    condition = None
    if isinstance(controller, MpcProblem) and precision == "float32":
        condition = _check_single_precision(controller, controller_name)
    source = (f"Study `{config.name}` (config {config_hash(config.model_dump(mode='json'))}), "
              f"controller `{controller_name}`, at the study's nominal point.")
    if isinstance(controller, MpcProblem):
        library = mpc_c_library(model, controller, precision=precision, name=controller_name,
                                source=source)
    else:
        library = lqr_c_library(model, controller, precision=precision, name=controller_name,
                                source=source)
    folder = write_library(library, Path(out_dir))
    record = {"study": config.name, "controller": controller_name, "precision": precision,
              "kind": "nmpc" if isinstance(controller, MpcProblem) else "lqr",
              "config_hash": config_hash(config.model_dump(mode="json")),
              "dt_s": library.dt_s, "nx": library.nx, "nu": library.nu, "nr": library.nr}
    if condition is not None:
        record["qp_hessian_condition"] = condition
    (folder / EXPORT_RECORD).write_text(json.dumps(record, indent=2) + "\n")
    if build:
        build_library(folder)
    return library


@dataclass(frozen=True)
class SilRun:
    """One scenario, both ways.

    Attributes
    ----------
    scenario : str
    max_torque_difference_Nm : float
        max over the run of |torque of the library − torque of the Python law|, both after the
        drive's flat limit (the commands the plant receives) [N m].
    python, library : Metrics
        Closed-loop metrics of the two runs.
    steps : int
    saturated_steps : int
        Library steps that clipped a torque.
    fallback_steps : int
        Library steps that fell back (the NMPC's shifted plan or LQR; 0 for an LQR law).
    """

    scenario: str
    max_torque_difference_Nm: float
    python: Metrics
    library: Metrics
    steps: int
    saturated_steps: int
    fallback_steps: int = 0


@dataclass(frozen=True)
class SilReport:
    """Software-in-the-loop result of one exported controller.

    Attributes
    ----------
    controller, precision : str
    max_torque_difference_Nm : float
        Over every scenario [N m].
    step_time_median_us, step_time_max_us : float
        The library's own step time, measured inside it with the monotonic clock [µs].
    fallback_steps : int
        Library steps that fell back to another law, over every scenario (0 for an LQR law).
    runs : tuple of SilRun
    """

    controller: str
    precision: str
    max_torque_difference_Nm: float
    step_time_median_us: float
    step_time_max_us: float
    fallback_steps: int
    runs: tuple[SilRun, ...]

    def as_dict(self) -> dict:
        """JSON-ready (metrics as dicts; non-finite numbers as strings)."""
        def clean(value):
            if isinstance(value, float) and not math.isfinite(value):
                return str(value)
            if isinstance(value, dict):
                return {k: clean(v) for k, v in value.items()}
            if isinstance(value, (list, tuple)):
                return [clean(v) for v in value]
            return value
        return clean(dataclasses.asdict(self))


class _PythonLoop(LqrController):
    """The workbench's law, called from the Python loop like the library."""

    def compiled_law(self):
        return None


class _WithoutPreview(Controller):
    """The workbench's MPC as the exported ``bb_step`` sees the reference: the value now, its
    rates held over the horizon (the library has no preview; ``bb_step_preview`` would)."""

    def __init__(self, mpc: MpcController):
        self._mpc = mpc
        self.dt_s = mpc.dt_s

    @property
    def trim(self):
        return self._mpc.trim

    def reset(self, x0: np.ndarray) -> None:
        self._mpc.reset(x0)

    def step(self, t: float, x: np.ndarray, ref: np.ndarray):
        return self._mpc.step(t, x, ref)


def software_in_the_loop(config: StudyConfig, controller_name: str, folder: Path) -> SilReport:
    """Run the study's scenarios at its nominal point with the Python law and with the library
    exported in ``folder`` (see the module docstring).

    Raises
    ------
    ValueError
        If ``folder`` holds no export of this study's controller (or of another configuration).
    """
    folder = Path(folder)
    record_path = folder / EXPORT_RECORD
    if not record_path.exists():
        raise ValueError(f"--export: {folder} holds no exported controller (no {EXPORT_RECORD}); "
                         "make one with `workbench export`")
    record = json.loads(record_path.read_text())
    expected = config_hash(config.model_dump(mode="json"))
    if record.get("controller") != controller_name or record.get("config_hash") != expected:
        raise ValueError(f"--export: {folder} holds controller {record.get('controller')!r} of "
                         f"study {record.get('study')!r} (config {str(record.get('config_hash'))[:12]}), "
                         f"not {controller_name!r} of this study (config {expected[:12]}); export it "
                         "again")
    model, controller = _nominal_controller(config, controller_name, problem_only=True)
    if not (folder / "libcontroller.so").exists():
        build_library(folder)
    mpc = isinstance(controller, MpcProblem)
    if mpc:
        # The NMPC's reference is its Python sequence of phases (CasADi's DAQP plugin): the
        # in-process whole step is the library's own C and would only be compared with itself.
        controller = MpcController(controller, whole_step=False)
    bits = MPC_STATUS_BITS if mpc else STATUS_BITS
    python = (_WithoutPreview(controller) if mpc
              else _PythonLoop(model, controller.design, 1.0 / controller.dt_s))
    failure = bits["nonfinite_input"] | bits.get("qp_failed", 0)
    library = LibraryController(folder, controller.dt_s, controller.trim, failure_bits=failure)
    options = sim_options(config.execution.sim)
    timing, sensing = config.loop_timing(), config.sensing()
    limit = model.drive.torque_limit_Nm
    fallback_bits = bits.get("fallback_shifted_plan", 0) | bits.get("fallback_lqr", 0)
    runs, times = [], []
    for spec in config.scenarios:
        scenario = spec.build()
        ours = simulate(model, python, scenario, options, timing, sensing)
        theirs = simulate(model, library, scenario, options, timing, sensing)
        n = min(len(ours.u_cmd), len(theirs.u_cmd))
        difference = np.abs(np.clip(ours.u_cmd[:n], -limit, limit) - theirs.u_cmd[:n])
        runs.append(SilRun(theirs.scenario, float(np.max(difference)) if n else 0.0,
                           metrics(ours), metrics(theirs), len(library.statuses),
                           sum(1 for s in library.statuses if s & bits["saturated"]),
                           sum(1 for s in library.statuses if s & fallback_bits)))
        times += library.step_times_s
    micro = np.array(times) * 1e6
    return SilReport(controller_name, record["precision"],
                     max((r.max_torque_difference_Nm for r in runs), default=0.0),
                     float(np.median(micro)) if micro.size else math.nan,
                     float(np.max(micro)) if micro.size else math.nan,
                     sum(r.fallback_steps for r in runs), tuple(runs))
