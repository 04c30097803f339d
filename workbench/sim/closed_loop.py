"""Closed-loop simulation: the only loop that advances time.

The plant is the nonlinear model (simulation friction form, stick–slip where it has friction),
integrated with fixed-step RK4 (default 1 kHz) while the controller's input is held between its
samples (ZOH) and saturated at the model's drive limit (``model.drive``). A run ends early — recorded, not raised — when a
tilt state leaves ±``fall_pitch_deg`` or the state stops being finite: ``fell`` and ``fall_time_s``.

With a motor on the drive (``Drive.motor``) the inputs are limited by its speed-dependent
envelope, and with inductance follow its current loop, at every plant step
(:mod:`workbench.sim.drive`); with a :class:`~workbench.sim.timing.LoopTiming` each command
reaches the robot its delay after the sample it was computed from (:mod:`workbench.sim.timing`).
Without either the loop is the ideal one, unchanged.

Controllers that offer a :class:`~workbench.sim.protocol.CompiledLaw` (LQR) run in one
compiled CasADi loop (``mapaccum`` over controller periods, optionally JIT-compiled to C), and many
cases run in one vectorized call (:func:`simulate_batch`). Any other controller (MPC) runs in a
Python loop over controller periods with the plant periods still compiled.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated

import annotated_types as at
import casadi as ca
import numpy as np

from workbench.models.base import Model
from workbench.numerics.buffers import call_dense
from workbench.numerics.jit import COMPILE_MODES, CompileMode, compile_function
from workbench.numerics.memo import Memo
from workbench.numerics.rk4 import rk4
from workbench.numerics.trims import static_trim
from workbench.params import PositiveFloat, check_bounds
from workbench.sim.drive import (DriveKind, DriveLog, drive_kind, drive_vector, drive_vector_size,
                                 integrate_period, plant_period)
from workbench.sim.estimators import Sensing, SensingPlan, estimator_step, quantize, sensing_plan
from workbench.sim.sensors import (initial_noise_state, measurement_function, noise_numbers,
                                   noise_state_size, sensor_errors)
from workbench.sim.protocol import CompiledLaw, Controller, StepInfo
from workbench.sim.scenarios import ReferenceColumns, Scenario, ScenarioSignals
from workbench.sim.timing import NO_DELAY, DelaySplit, LoopTiming, plant_steps

__all__ = ["SimOptions", "Trajectory", "simulate", "simulate_batch", "COMPILE_MODES"]


@dataclass(frozen=True)
class SimOptions:
    """Numerical settings of a closed-loop run (the torque limit is the model's drive).

    Parameters
    ----------
    dt_s : float
        RK4 step of the plant [s] (default 1 ms). The controller period must be a whole multiple.
    fall_pitch_deg : float
        The run ends as "fell" when a tilt leaves ±this [deg].
    compile : {"auto", "jit", "none"}
        ``jit``: generate C for the loop and compile it with the system C compiler;
        ``none``: CasADi's virtual machine; ``auto``: ``jit`` when a C compiler is found.
    batch_threads : int
        Threads a batch of cases is spread over inside one compiled call (1 when several worker
        processes already share the cores).
    """

    dt_s: PositiveFloat = 1e-3
    fall_pitch_deg: Annotated[float, at.Gt(0), at.Lt(180)] = 45.0
    compile: CompileMode = "auto"
    batch_threads: Annotated[int, at.Ge(1)] = 2

    def __post_init__(self) -> None:
        check_bounds(self, "sim")
        if not isinstance(self.batch_threads, int):
            raise ValueError(f"sim.batch_threads: must be an integer >= 1, got {self.batch_threads!r}")
        if self.compile not in COMPILE_MODES:
            raise ValueError(f"sim.compile: {self.compile!r} is not one of {', '.join(COMPILE_MODES)}")


@dataclass(frozen=True)
class Trajectory(ReferenceColumns):
    """A closed-loop run, sampled at the controller rate.

    Attributes
    ----------
    t : numpy.ndarray, shape (N + 1,)
        Times [s].
    x : numpy.ndarray, shape (N + 1, nx)
        States at the sample times (frozen at the last finite state after a fall).
    u : numpy.ndarray, shape (N, nu)
        Applied (saturated) input over each period [N m]; 0 after a fall.
    u_cmd : numpy.ndarray, shape (N, nu)
        Commanded input before saturation [N m].
    reference : numpy.ndarray, shape (N + 1, n_ref)
        Reference samples in the order of ``reference_names`` (positions, then rates).
    reference_names : tuple of str
        The model's ``reference_states``.
    push : numpy.ndarray, shape (N, nw)
        External force [N].
    drive_rate : numpy.ndarray, shape (N + 1, nu)
        The rate each input works through (power = u·rate) at the samples [rad/s].
    tilt_names : tuple of str
        The model's tilt states.
    fell : bool
    fall_time_s : float
        First sample time at which the fall was detected [s]; NaN if it did not fall.
    state_names : tuple of str
    dt_control_s : float
    torque_limit_Nm : float
        The drive limit the inputs were saturated at [N m].
    window : tuple of float
        Evaluation window of the scenario [s].
    scenario : str
        Scenario label.
    step_info : tuple of StepInfo
        Per-step reports of a non-compiled controller (empty for compiled loops).
    drive_log : DriveLog or None
        What the motors did per period (None without a motor on the drive).
    x_estimate : numpy.ndarray or None, shape (N + 1, nx)
        The estimate the controller acted on at each sample (None: it saw the true state).

    With a delay, ``u`` is the mean torque on the robot over each period (the delayed commands),
    ``u_cmd`` what the controller commanded at its start.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_cmd: np.ndarray
    reference: np.ndarray
    reference_names: tuple[str, ...]
    push: np.ndarray
    drive_rate: np.ndarray
    tilt_names: tuple[str, ...]
    fell: bool
    fall_time_s: float
    state_names: tuple[str, ...]
    dt_control_s: float
    torque_limit_Nm: float
    window: tuple[float, float]
    scenario: str
    step_info: tuple[StepInfo, ...] = field(default=())
    drive_log: DriveLog | None = None
    x_estimate: np.ndarray | None = None

    def __repr__(self) -> str:
        # Arrays of thousands of samples: a summary (the arrays are attributes).
        ending = f"fell at {self.fall_time_s:g} s" if self.fell else "upright"
        tilt = max(float(np.max(np.abs(self.state(n)))) for n in self.tilt_names) if len(self.t) else 0.0
        extra = (", with an estimate" if self.x_estimate is not None else "") + \
            (", with a drive log" if self.drive_log is not None else "")
        return (f"Trajectory({self.scenario!r}, {len(self.t)} samples over "
                f"{float(self.t[-1]) if len(self.t) else 0.0:g} s every {self.dt_control_s:g} s, "
                f"states={self.state_names}, {ending}, max |tilt| {math.degrees(tilt):.3g} deg"
                f"{extra})")

    def state(self, name: str) -> np.ndarray:
        """One state's time series by name."""
        return self.x[:, self.state_names.index(name)]

    def ref(self, name: str) -> np.ndarray:
        """One reference's time series by the state name it refers to."""
        return self.reference[:, self.reference_names.index(name)]


def _substeps(controller_dt: float, dt_s: float) -> int:
    n = int(round(controller_dt / dt_s))
    if n < 1 or abs(n * dt_s - controller_dt) > 1e-9 * controller_dt:
        raise ValueError(
            f"controller period {controller_dt} s is not a whole multiple of sim.dt_s {dt_s} s"
        )
    return n


def _plant_period(model: Model, n_sub: int, dt_s: float) -> ca.Function:
    """(x, u, w, p) -> x after n_sub RK4 steps with u and w held."""
    x = ca.MX.sym("x", model.nx)
    u = ca.MX.sym("u", model.nu)
    w = ca.MX.sym("w", model.nw)
    p = ca.MX.sym("p", len(model.p))
    xs = ca.SX.sym("x", model.nx)
    us = ca.SX.sym("u", model.nu)
    ws = ca.SX.sym("w", model.nw)
    ps = ca.SX.sym("p", len(model.p))
    x_next = rk4(lambda state, tau: model.f_w_p(state, us, ws, ps), xs, dt_s)
    # The parts of the step that depend on the parameters alone (sums of masses, inertias
    # about the wheel axis, the slope's sine and cosine, ...: a fifth of its operations) are
    # computed once per period instead of four times per step. The same operations on the same
    # numbers, so the same bits: only how often they run changes.
    body, symbols, parametric = ca.extract_parametric(x_next, ps)
    derived_sym = ca.vertcat(*symbols) if symbols else ca.SX(0, 1)
    step = ca.Function("rk4", [xs, us, ws, ps, derived_sym], [body])
    derived = ca.Function("rk4_parameters", [ps], [ca.vertcat(*parametric) if parametric
                                                   else ca.SX(0, 1)])(p)
    xk = x
    for _ in range(n_sub):
        xk = step(xk, u, w, p, derived)
    return ca.Function("plant_period", [x, u, w, p], [xk], ["x", "u", "w", "p"], ["x_next"])


def _tilt_indices(model: Model) -> list[int]:
    return [model.index(name) for name in model.tilt_states]


def _finite_and_upright(model: Model, x, fall_bound):
    finite = ca.sum1(ca.fabs(x) < 1e12) == model.nx  # NaN compares false
    upright = 1
    for i in _tilt_indices(model):
        upright = ca.logic_and(upright, ca.fabs(x[i]) < fall_bound)
    return finite, upright


def _loop_period(model: Model, law: CompiledLaw, n_sub: int, dt_s: float) -> ca.Function:
    """One controller period of the compiled loop on s = (x, c, fell)."""
    nx, nc = model.nx, law.c0.size
    s = ca.MX.sym("s", nx + nc + 1)
    r = ca.MX.sym("r", len(model.reference_states))
    w = ca.MX.sym("w", model.nw)
    p = ca.MX.sym("p", len(model.p))
    theta = ca.MX.sym("theta", law.theta.size)
    limits = ca.MX.sym("limits", 2)  # torque limit [N m], fall bound [rad]
    x, c, fell = s[:nx], s[nx : nx + nc], s[nx + nc]
    u_cmd, c_next = law.function(x, c, r, theta)
    u = ca.if_else(fell, 0, ca.fmin(ca.fmax(u_cmd, -limits[0]), limits[0]))
    x_new = _plant_period(model, n_sub, dt_s)(x, u, w, p)
    finite, upright = _finite_and_upright(model, x_new, limits[1])
    keep = ca.logic_or(fell, ca.logic_not(finite))
    x_next = ca.if_else(keep, x, x_new)
    c_next = ca.if_else(fell, c, c_next)
    fell_next = ca.logic_or(fell, ca.logic_not(ca.logic_and(finite, upright)))
    # The drive rates (power = u·rate) at the period's start, computed in the compiled loop: a
    # separate evaluation over the trajectory afterwards costs a third of the run.
    return ca.Function(
        "loop_period",
        [s, r, w, p, theta, limits],
        [ca.vertcat(x_next, c_next, fell_next), ca.if_else(fell, 0, u_cmd), u,
         model.drive_rate_p(x, p)],
        ["s", "r", "w", "p", "theta", "limits"],
        ["s_next", "u_cmd", "u", "drive_rate"],
    )


def _signals_for(model: Model, controller: Controller, scenario: Scenario) -> ScenarioSignals:
    trim = controller.trim
    x_trim = trim.x if trim is not None else static_trim(model).x
    return scenario.signals(model, controller.dt_s, x_trim)


def _run_params(model: Model, signals: ScenarioSignals) -> np.ndarray:
    if signals.slope_rad is None:
        return model.p
    return model.with_values(slope=signals.slope_rad).p


def _first_fall(fell_flags: np.ndarray, t: np.ndarray) -> tuple[bool, float]:
    hits = np.flatnonzero(fell_flags > 0.5)
    if hits.size == 0:
        return False, float("nan")
    return True, float(t[hits[0] + 1])


def simulate(
    model: Model,
    controller: Controller,
    scenario: Scenario,
    options: SimOptions | None = None,
    timing: LoopTiming | None = None,
    sensing: Sensing | None = None,
) -> Trajectory:
    """Run one scenario in closed loop on the nonlinear model.

    Parameters
    ----------
    model : Model
        Plant (its ``f_w_p`` and parameter values; a scenario may override the slope).
    controller : Controller
        See :class:`workbench.sim.protocol.Controller`; when its ``compiled_law()`` is not None
        the whole loop is compiled.
    scenario : Scenario
    options : SimOptions, optional
    timing : LoopTiming, optional
        Delays between the sample and the torque (default: none).
    sensing : Sensing, optional
        Sensors and an estimator (kind other than ``none``): the controller acts on the
        estimate (default: on the true state).

    Returns
    -------
    Trajectory
        A fall or a non-finite state is recorded in ``fell``/``fall_time_s``, never raised.

    Raises
    ------
    ValueError
        For sensing that cannot run on this model or at these rates.
    """
    return simulate_batch([model], [controller], scenario, options, timing, sensing)[0]


def simulate_batch(
    model: Model | Sequence[Model],
    controllers: Sequence[Controller],
    scenario: Scenario,
    options: SimOptions | None = None,
    timing: LoopTiming | None = None,
    sensing: Sensing | Sequence[Sensing | None] | None = None,
) -> list[Trajectory]:
    """Run one scenario for many controllers, optionally on many parameter variants, at once.

    Controllers with compiled laws of the same structure share one compiled loop evaluated for
    all cases in a single vectorized call; the others run one by one.

    Parameters
    ----------
    model : Model or sequence of Model
        One plant for all cases, or one per controller (variants of one compiled model made with
        ``Model.with_values``, e.g. a mass sweep with a re-designed gain per point).
    controllers : sequence of Controller
    scenario : Scenario
    options : SimOptions, optional
    timing : LoopTiming, optional
        Delays between the sample and the torque, the same for every case (default: none).
    sensing : Sensing or sequence of Sensing, optional
        One for all cases, or one per case (each with its own noise seed).
    """
    options = SimOptions() if options is None else options
    models = [model] * len(controllers) if isinstance(model, Model) else list(model)
    if len(models) != len(controllers):
        raise ValueError("model: need one model per controller (or a single model)")
    structure = models[0].f_w_p if models else None
    if any(m.f_w_p is not structure for m in models):
        raise ValueError("model: all models of a batch must share one compiled structure "
                         "(make variants with Model.with_values)")
    sensings = (list(sensing) if isinstance(sensing, Sequence) else [sensing] * len(controllers))
    if len(sensings) != len(controllers):
        raise ValueError("sensing: need one per controller (or a single one)")
    plans = [None if sense is None or sense.estimator.kind == "none"
             else sensing_plan(m, sense, c.dt_s, options.dt_s)
             for m, c, sense in zip(models, controllers, sensings)]
    results: list[Trajectory | None] = [None] * len(controllers)
    groups: dict[tuple, list[int]] = {}
    laws: dict[int, CompiledLaw] = {}
    for i, controller in enumerate(controllers):
        law = controller.compiled_law()
        split = _split(timing, controller.dt_s, options.dt_s)
        kind = drive_kind(models[i].drive)
        if law is None:
            results[i] = _simulate_python(models[i], controller, scenario, options, split,
                                          plans[i])
        else:
            laws[i] = law
            sensed = None if plans[i] is None else plans[i].structure
            groups.setdefault(law.structure + (controller.dt_s, kind, split, sensed),
                              []).append(i)
    for indices in groups.values():
        trajectories = _simulate_compiled(
            [models[i] for i in indices], [controllers[i] for i in indices],
            [laws[i] for i in indices], scenario, options,
            _split(timing, controllers[indices[0]].dt_s, options.dt_s),
            [plans[i] for i in indices],
        )
        for i, traj in zip(indices, trajectories):
            results[i] = traj
    return results  # type: ignore[return-value]


def _split(timing: LoopTiming | None, period_s: float, grid_s: float) -> DelaySplit:
    return NO_DELAY if timing is None else timing.split(period_s, grid_s)


def _ideal(kind: DriveKind, split: DelaySplit, plan: SensingPlan | None = None) -> bool:
    """The ideal loop: a flat torque limit, no delay, the true state (the loop kept exactly as
    it was)."""
    return not kind.motor and split.none and plan is None


def _trim_input(model: Model, controller: Controller) -> np.ndarray:
    """The input held before the run starts (what fills a delay line)."""
    trim = controller.trim if controller.trim is not None else static_trim(model)
    return np.asarray(trim.u, float).reshape(model.nu)


def _initial_drive_state(model: Model, controller: Controller, split: DelaySplit) -> np.ndarray:
    """(motor currents, delay line) at the start: the trim input held, its current flowing."""
    u0 = _trim_input(model, controller)
    parts = []
    if drive_kind(model.drive).inductive:
        motor = model.drive.motor
        parts.append(u0 / (model.input_gearing() * motor.torque_per_amp_Nm_A))
    parts.append(np.tile(u0, split.buffered))
    return np.concatenate(parts)


def _simulate_compiled(models, controllers, laws, scenario, options, split=NO_DELAY, plans=None):
    kind = drive_kind(models[0].drive)
    plans = plans or [None] * len(models)
    if not _ideal(kind, split, plans[0]):
        return _simulate_compiled_drive(models, controllers, laws, scenario, options, split, kind,
                                        plans)
    dt_c = controllers[0].dt_s
    n_sub = _substeps(dt_c, options.dt_s)
    signals = [_signals_for(m, c, scenario) for m, c in zip(models, controllers)]
    n_periods = signals[0].t.size - 1
    n_cases = len(controllers)
    loop = compiled_loop(models[0], laws[0], n_periods, n_sub, options, n_cases)
    p_all = np.column_stack([_run_params(m, sig) for m, sig in zip(models, signals)])
    s0 = np.column_stack([np.concatenate([sig.x0, law.c0, [0.0]]) for sig, law in zip(signals, laws)])
    refs = np.hstack([sig.reference[:-1].T for sig in signals])
    pushes = np.hstack([sig.push.T for sig in signals])
    thetas = np.column_stack([law.theta for law in laws])
    fall_bound = math.radians(options.fall_pitch_deg)
    limits_all = np.array([[m.drive.torque_limit_Nm for m in models], [fall_bound] * n_cases])
    S, U_cmd, U, RATES = call_dense(loop, [s0, refs, pushes, p_all, thetas, limits_all])
    finals = _final_rates(models[0], S[:models[0].nx, n_periods - 1::n_periods], p_all)
    return [_unpacked(models[k], sig, slice(k * n_periods, (k + 1) * n_periods), S, U_cmd, U,
                      RATES, p_all[:, k], dt_c, S.shape[0] - 1, final_rate=finals[k])
            for k, sig in enumerate(signals)]


def _final_rates(model: Model, x_last: np.ndarray, p_all: np.ndarray) -> np.ndarray:
    """The drive rates at each case's last state (columns of ``x_last``), one mapped call for
    a batch (what :func:`_drive_rates` gives per case, bit for bit): (n_cases, nu)."""
    n = x_last.shape[1]
    mapped = _DRIVE.get(("final", n), lambda: model.drive_rate_p.map(n, "serial"),
                        anchors=(model.drive_rate_p,))
    return np.array(mapped(x_last, p_all)).T.reshape(n, 1, model.nu)


def _unpacked(model: Model, sig: ScenarioSignals, cols: slice, S, U_cmd, U, RATES,
              p: np.ndarray, dt_c: float, fell_row: int, final_rate: np.ndarray | None = None,
              **extra) -> Trajectory:
    """One case's Trajectory from the columns ``cols`` of a batch's loop outputs
    (``final_rate``: the drive rates at its last state, if the caller has them, (1, nu))."""
    nx, nu = model.nx, model.nu
    n_periods = cols.stop - cols.start
    states = S[:, cols]
    fell, fall_time = _first_fall(states[fell_row], sig.t)
    x = np.vstack([sig.x0, states[:nx].T])
    return Trajectory(
        t=sig.t, x=x,
        u=U[:, cols].T.reshape(n_periods, nu), u_cmd=U_cmd[:, cols].T.reshape(n_periods, nu),
        reference=sig.reference, reference_names=model.reference_states, push=sig.push,
        drive_rate=np.vstack([RATES[:, cols].T,
                              _drive_rates(model, x[-1:], p) if final_rate is None else final_rate]),
        tilt_names=model.tilt_states,
        fell=fell, fall_time_s=fall_time, state_names=model.state_names, dt_control_s=dt_c,
        torque_limit_Nm=model.drive.torque_limit_Nm, window=sig.window, scenario=sig.name,
        **extra,
    )


def _estimator_numbers(model: Model, plan: SensingPlan) -> np.ndarray:
    """theta_est of :func:`drive_period` (see ``_ESTIMATOR_PREFIX``)."""
    return np.concatenate([[plan.quantum_rad, model.drive.torque_limit_Nm],
                           noise_numbers(plan.sensors), plan.theta])


def _initial_sensing_state(model: Model, plan: SensingPlan, x0: np.ndarray,
                           p: np.ndarray) -> np.ndarray:
    rates = np.array(model.drive_rate_p(x0, p)).ravel()
    return np.concatenate([plan.initial_state(x0),
                           initial_noise_state(plan.seed, plan.layout, plan.encoder_start(x0), rates)])


def _simulate_compiled_drive(models, controllers, laws, scenario, options, split, kind, plans):
    """The compiled loop with a motor, a delay and/or sensing (see :func:`drive_loop`)."""
    dt_c = controllers[0].dt_s
    n_sub = _substeps(dt_c, options.dt_s)
    signals = [_signals_for(m, c, scenario) for m, c in zip(models, controllers)]
    n_periods = signals[0].t.size - 1
    n_cases = len(controllers)
    plan0 = plans[0]
    loop = drive_loop(models[0], laws[0], n_periods, n_sub, options, n_cases, split, kind, plan0)
    p_all = np.column_stack([_run_params(m, sig) for m, sig in zip(models, signals)])
    s0 = np.column_stack([
        np.concatenate([sig.x0, law.c0, [0.0], _initial_drive_state(m, c, split)]
                       + ([] if plan is None else [_initial_sensing_state(m, plan, sig.x0, p)]))
        for sig, law, m, c, plan, p in zip(signals, laws, models, controllers, plans, p_all.T)])
    refs = np.hstack([sig.reference[:-1].T for sig in signals])
    pushes = np.hstack([sig.push.T for sig in signals])
    thetas = np.column_stack([law.theta for law in laws])
    fall_bound = math.radians(options.fall_pitch_deg)
    limits_all = np.column_stack([np.concatenate([[fall_bound], drive_vector(m.drive)])
                                  for m in models])
    args = [s0, refs, pushes, p_all, thetas, limits_all]
    if plan0 is not None:
        args.append(np.column_stack([_estimator_numbers(m, plan) for m, plan in zip(models, plans)]))
    outputs = call_dense(loop, args)
    S, U_cmd, U, RATES, LOG = outputs[:5]
    model = models[0]
    nx, nu, nc = model.nx, model.nu, laws[0].c0.size
    out = []
    for k, sig in enumerate(signals):
        cols = slice(k * n_periods, (k + 1) * n_periods)
        estimate = None
        if plan0 is not None:
            start = S.shape[0] - plan0.state_size - noise_state_size(plan0.layout)
            # The estimate after each period is the one the law reads at the next sample.
            estimate = np.vstack([sig.x0, S[start:start + nx, cols].T])
        out.append(_unpacked(
            models[k], sig, cols, S, U_cmd, U, RATES, p_all[:, k], dt_c, nx + nc,
            drive_log=DriveLog.from_columns(LOG[:, cols].T, nu) if kind.motor else None,
            x_estimate=estimate))
    return out


def drive_period(model: Model, law: CompiledLaw, n_sub: int, dt_s: float, split: DelaySplit,
                 kind: DriveKind, plan: SensingPlan | None = None) -> ca.Function:
    """One controller period of the loop with a drive model, a delay line and, optionally,
    sensors and an estimator (``plan``): then the law acts on the estimate.

    State s = (x, c, fell, motor currents, delay line of the last ``split.buffered`` commands,
    oldest first, estimator state, noise state); inputs ``(s, r, w, p, theta, limits)`` with
    limits = (fall bound [rad], :func:`workbench.sim.drive.drive_vector`), and with a plan also
    ``theta_est`` ((encoder quantum, flat torque limit, the sensors' noise numbers, the
    estimator's numbers)); outputs ``(s_next, u_cmd, u, drive_rate, log)``. Public so that analyses can linearize exactly what the
    loop simulates.
    """
    nx, nu, nc = model.nx, model.nu, law.c0.size
    ne = nu if kind.inductive else 0
    nb = split.buffered
    nest = 0 if plan is None else plan.state_size + noise_state_size(plan.layout)
    nd = drive_vector_size(kind)
    s = ca.MX.sym("s", nx + nc + 1 + ne + nb * nu + nest)
    r = ca.MX.sym("r", len(model.reference_states))
    w = ca.MX.sym("w", model.nw)
    p = ca.MX.sym("p", len(model.p))
    theta = ca.MX.sym("theta", law.theta.size)
    limits = ca.MX.sym("limits", 1 + nd)
    x, c, fell = s[:nx], s[nx:nx + nc], s[nx + nc]
    at = nx + nc + 1
    e = s[at:at + ne] if ne else ca.MX(0, 1)
    line = s[at + ne:at + ne + nb * nu] if nb else ca.MX(0, 1)
    est = s[at + ne + nb * nu:] if nest else ca.MX(0, 1)
    seen = x if plan is None else est[:nx]  # the estimator's state first, then the noise's
    u_cmd, c_next = law.function(seen, c, r, theta)
    u_cmd = ca.if_else(fell, 0, u_cmd)
    commands = ca.vertcat(line, u_cmd)  # u_{k-nb}, ..., u_{k-1}, u_k
    m = split.periods
    late = commands[(nb - m) * nu:(nb - m + 1) * nu]
    early = commands[(nb - m - 1) * nu:(nb - m) * nu] if split.fraction_s > 0 else late
    steps = plant_steps(n_sub, dt_s, split.fraction_s)
    inputs = [s, r, w, p, theta, limits]
    if plan is None:
        x_new, e_new, u_mean, log, _ = integrate_period(model, kind, steps, x, e, early, late, w,
                                                        p, limits[1:])
        est_new = est
    else:
        theta_est = ca.MX.sym("theta_est", _ESTIMATOR_PREFIX + plan.theta.size)
        inputs += [theta_est]
        on_step = _sampler(model, plan, theta_est, w, p, steps)
        x_new, e_new, u_mean, log, carry = integrate_period(
            model, kind, steps, x, e, early, late, w, p, limits[1:], on_step=on_step,
            carry=(est[:plan.state_size], 0, est[plan.state_size:]))
        est_new = ca.vertcat(carry[0], carry[2])
    finite, upright = _finite_and_upright(model, x_new, limits[0])
    keep = ca.logic_or(fell, ca.logic_not(finite))
    parts = [ca.if_else(keep, x, x_new), ca.if_else(fell, c, c_next),
             ca.logic_or(fell, ca.logic_not(ca.logic_and(finite, upright)))]
    if ne:
        parts.append(ca.if_else(keep, e, e_new))
    if nb:
        parts.append(commands[nu:])
    if nest:
        parts.append(ca.if_else(keep, est, est_new))
    s_next = ca.vertcat(*parts)
    outputs = [s_next, u_cmd, ca.if_else(fell, 0, u_mean), model.drive_rate_p(x, p),
               ca.if_else(fell, 0, log)]
    names_in = ["s", "r", "w", "p", "theta", "limits"] + (["theta_est"] if plan else [])
    names_out = ["s_next", "u_cmd", "u", "drive_rate", "log"]
    return ca.Function("drive_period", inputs, outputs, names_in, names_out)


# theta_est = (encoder quantum, flat torque limit, noise_numbers (6), the plan's numbers).
_ESTIMATOR_PREFIX = 8


def _sampler(model: Model, plan: SensingPlan, theta_est, w, p, steps):
    """The on-step hook that samples the sensors every IMU period (drawing their noise from the
    loop's generator) and steps the estimator; with integrated encoders (3-D) it also
    integrates the wheel rates over every plant step (trapezoidal rule)."""
    measure = measurement_function(model, plan.sensors.imu)
    update = estimator_step(model, plan)
    layout = plan.layout
    h = plan.imu_period_s
    quantum, flat = theta_est[0], theta_est[1]
    numbers = theta_est[2:_ESTIMATOR_PREFIX]
    n_imu, ne = layout.n_imu, len(layout.encoders)
    kept = noise_state_size(layout) - (2 * ne if layout.integrated_encoders else 0)

    def on_step(index, t_end, x, u_applied, command, carry):
        est, taken, noise_state = carry
        if layout.integrated_encoders:
            angles, rates = noise_state[kept:kept + ne], noise_state[kept + ne:]
            new_rates = model.drive_rate_p(x, p)
            angles = angles + steps[index][0] / 2 * (rates + new_rates)
            noise_state = ca.vertcat(noise_state[:kept], angles, new_rates)
        if abs(t_end - (taken + 1) * h) > 1e-9 * h:
            return est, taken, noise_state
        y = measure(x, u_applied, w, p)
        errors, generator = sensor_errors(noise_state, numbers, layout, plan.noise_sources)
        if layout.integrated_encoders:
            y = ca.vertcat(y + errors, quantize(angles, quantum))
            noise_state = ca.vertcat(generator, noise_state[kept:])
        else:
            y = ca.vertcat(y[:n_imu] + errors, quantize(y[n_imu:], quantum))
            noise_state = generator
        known = ca.fmin(ca.fmax(command, -flat), flat)
        return update(est, y, known, p, theta_est[_ESTIMATOR_PREFIX:]), taken + 1, noise_state

    return on_step


def drive_loop(model: Model, law: CompiledLaw, n_periods: int, n_sub: int, options: SimOptions,
               n_cases: int, split: DelaySplit, kind: DriveKind,
               plan: SensingPlan | None = None) -> ca.Function:
    """The closed loop with a drive model and delay line as one CasADi Function (memoized);
    like :func:`compiled_loop`, with limits = (fall bound, drive vector) and a fifth output, the
    drive log."""
    key = (law.structure, n_periods, n_sub, options.dt_s, options.compile, n_cases,
           options.batch_threads, split, kind, None if plan is None else plan.structure)
    return _LOOPS.get(key, lambda: _build_mapped(
        drive_period(model, law, n_sub, options.dt_s, split, kind, plan), model, law, n_periods,
        options, n_cases), anchors=(model.f_w_p,))


# Compiled loops are expensive to build (C compilation) and pure functions of their key and of
# the model's compiled dynamics, so they are memoized per process.
_LOOPS = Memo("closed loops")
_DRIVE = Memo("drive-rate maps")
_PLANTS = Memo("plant periods")


def compiled_loop(model: Model, law: CompiledLaw, n_periods: int, n_sub: int, options: SimOptions,
                  n_cases: int) -> ca.Function:
    """The closed loop as one CasADi Function (memoized).

    Inputs ``(s0, r, w, p, theta, limits)``, one column per case: s0 = (x0, c0, fell=0), r the
    (θ_ref, θ̇_ref) samples (2 × n_periods per case), w the pushes, p the model parameters, theta
    the law's parameters, limits = (torque limit [N m], fall bound [rad]). Outputs the state
    samples s_1..s_N, commanded and applied inputs.
    """
    # Keyed on the model's compiled dynamics (identity) and the law's structure: a new gain or
    # parameter value re-uses the loop, a new model structure or horizon builds a new one.
    key = (law.structure, n_periods, n_sub, options.dt_s, options.compile, n_cases,
           options.batch_threads)
    return _LOOPS.get(key, lambda: _build_loop(model, law, n_periods, n_sub, options, n_cases),
                      anchors=(model.f_w_p,))


def _build_loop(model: Model, law: CompiledLaw, n_periods: int, n_sub: int, options: SimOptions,
                n_cases: int) -> ca.Function:
    return _build_mapped(_loop_period(model, law, n_sub, options.dt_s), model, law, n_periods,
                         options, n_cases)


_PER_PERIOD = ("r", "w")  # period inputs that change every period; the rest per case


def _build_mapped(period: ca.Function, model: Model, law: CompiledLaw, n_periods: int,
                  options: SimOptions, n_cases: int) -> ca.Function:
    """A period function accumulated over the run and mapped over the cases of a batch.

    Input 0 is the accumulated loop state; inputs named in ``_PER_PERIOD`` take one column per
    period, the others (parameters, gains, limits) one column per case.
    """
    accumulate = period.mapaccum("loop", n_periods, [0], [0])
    args, inner = [], []
    for i in range(period.n_in()):
        name, size = period.name_in(i), period.size1_in(i)
        if i == 0:
            sym = ca.MX.sym("s0", size)
            inner.append(sym)
        elif name in _PER_PERIOD:
            sym = ca.MX.sym(name, size, n_periods)
            inner.append(sym)
        else:
            # Per-case constants enter once and are repeated inside, so a batch passes one
            # column per case (not one per period).
            sym = ca.MX.sym(name, size)
            inner.append(ca.repmat(sym, 1, n_periods))
        args.append(sym)
    loop = ca.Function("closed_loop_case", args, accumulate(*inner))
    if n_cases > 1:
        loop = loop.map(n_cases, "thread", options.batch_threads) if options.batch_threads > 1 \
            else loop.map(n_cases, "serial")
    args = [ca.MX.sym(loop.name_in(i), loop.sparsity_in(i)) for i in range(loop.n_in())]
    return compile_function(ca.Function("closed_loop", args, loop(*args)), options.compile)


def _drive_rates(model: Model, x: np.ndarray, p: np.ndarray) -> np.ndarray:
    # Building a mapped Function costs more than the run it serves: keep one per length.
    mapped = _DRIVE.get(x.shape[0], lambda: model.drive_rate_p.map(x.shape[0]),
                        anchors=(model.drive_rate_p,))
    return np.array(mapped(x.T, p)).T.reshape(x.shape[0], model.nu)


def _controller_step(controller: Controller, t: float, seen: np.ndarray, ref: np.ndarray,
                     nu: int) -> tuple[np.ndarray, StepInfo]:
    """One call of a Python-loop controller; a controller that raises is a recorded failure
    (zero torque, its message in the step's status)."""
    start = time.perf_counter()
    try:
        cmd, info = controller.step(t, seen, ref)
        return np.asarray(cmd, float).reshape(nu), info
    except Exception as err:  # noqa: BLE001 - a crashing controller is a recorded failure
        return np.zeros(nu), StepInfo(False, f"controller raised {type(err).__name__}: {err}",
                                      time.perf_counter() - start, 0, "zero")


def _simulate_python(model, controller, scenario, options, split=NO_DELAY, plan=None):
    kind = drive_kind(model.drive)
    if not _ideal(kind, split, plan):
        return _simulate_python_drive(model, controller, scenario, options, split, kind, plan)
    dt_c = controller.dt_s
    n_sub = _substeps(dt_c, options.dt_s)
    sig = _signals_for(model, controller, scenario)
    p_run = _run_params(model, sig)
    plant = _cached_plant(model, n_sub, options.dt_s)
    n = sig.t.size - 1
    x = np.empty((n + 1, model.nx))
    x[0] = sig.x0
    u_cmd = np.zeros((n, model.nu))
    u = np.zeros((n, model.nu))
    infos: list[StepInfo] = []
    limit, bound = model.drive.torque_limit_Nm, math.radians(options.fall_pitch_deg)
    tilt = _tilt_indices(model)
    controller.reset(sig.x0)
    controller.set_reference(sig.t, sig.reference)  # controllers that plan ahead see it all
    fell, fall_time = False, float("nan")
    for k in range(n):
        if fell:
            x[k + 1] = x[k]
            continue
        cmd, info = _controller_step(controller, float(sig.t[k]), x[k], sig.reference[k],
                                     model.nu)
        infos.append(info)
        u_cmd[k] = cmd
        u[k] = np.clip(np.nan_to_num(cmd, nan=0.0), -limit, limit)
        x_new = np.array(plant(x[k], u[k], sig.push[k], p_run)).ravel()
        finite = np.all(np.isfinite(x_new)) and np.all(np.abs(x_new) < 1e12)
        x[k + 1] = x_new if finite else x[k]
        if not finite or any(abs(x_new[i]) >= bound for i in tilt):
            fell, fall_time = True, float(sig.t[k + 1])
    return Trajectory(
        t=sig.t, x=x, u=u, u_cmd=u_cmd, reference=sig.reference,
        reference_names=model.reference_states, push=sig.push,
        drive_rate=_drive_rates(model, x, p_run), tilt_names=model.tilt_states, fell=fell, fall_time_s=fall_time, state_names=model.state_names,
        dt_control_s=dt_c, torque_limit_Nm=limit, window=sig.window, scenario=sig.name,
        step_info=tuple(infos),
    )


def sensed_plant_period(model: Model, n_sub: int, dt_s: float, split: DelaySplit,
                        kind: DriveKind, plan: SensingPlan) -> ca.Function:
    """One controller period of plant, drive, sensors and estimator (the Python loop's):
    ``(x, e, est, u_early, u_late, w, p, d, theta_est) -> (x_next, e_next, est_next, u_mean,
    log)``, est the estimator's then the noise's state; see :func:`drive_period`."""
    nu = model.nu
    x = ca.MX.sym("x", model.nx)
    e = ca.MX.sym("e", nu if kind.inductive else 0)
    est = ca.MX.sym("est", plan.state_size + noise_state_size(plan.layout))
    u_early, u_late = ca.MX.sym("u_early", nu), ca.MX.sym("u_late", nu)
    w, p = ca.MX.sym("w", model.nw), ca.MX.sym("p", len(model.p))
    d = ca.MX.sym("d", drive_vector_size(kind))
    theta_est = ca.MX.sym("theta_est", _ESTIMATOR_PREFIX + plan.theta.size)
    steps = plant_steps(n_sub, dt_s, split.fraction_s)
    x_next, e_next, u_mean, log, carry = integrate_period(
        model, kind, steps, x, e, u_early, u_late, w, p, d,
        on_step=_sampler(model, plan, theta_est, w, p, steps),
        carry=(est[:plan.state_size], 0, est[plan.state_size:]))
    return ca.Function("sensed_plant_period", [x, e, est, u_early, u_late, w, p, d, theta_est],
                       [x_next, e_next, ca.vertcat(carry[0], carry[2]), u_mean, log])


def _simulate_python_drive(model, controller, scenario, options, split, kind, plan=None):
    """The Python loop with a drive model, a delay line and/or sensing (the same plant, drive,
    sensors and estimator as the compiled loop)."""
    dt_c = controller.dt_s
    n_sub = _substeps(dt_c, options.dt_s)
    sig = _signals_for(model, controller, scenario)
    p_run = _run_params(model, sig)
    if plan is None:
        plain = _PLANTS.get((n_sub, options.dt_s, split.fraction_s, kind),
                            lambda: plant_period(model, n_sub, options.dt_s, split.fraction_s, kind),
                            anchors=(model.f_w_p,))

        def plant(x, e, est, early, late, w, k):
            x_next, e_next, u_mean, log = plain(x, e, early, late, w, p_run, d)
            return x_next, e_next, est, u_mean, log
    else:
        sensed = _PLANTS.get((n_sub, options.dt_s, split, kind, plan.structure),
                             lambda: sensed_plant_period(model, n_sub, options.dt_s, split, kind,
                                                         plan), anchors=(model.f_w_p,))
        theta_est = _estimator_numbers(model, plan)

        def plant(x, e, est, early, late, w, k):
            return sensed(x, e, est, early, late, w, p_run, d, theta_est)
    d = drive_vector(model.drive)
    n = sig.t.size - 1
    x = np.empty((n + 1, model.nx))
    x[0] = sig.x0
    u_cmd = np.zeros((n, model.nu))
    u = np.zeros((n, model.nu))
    log = np.zeros((n, 2 * model.nu + 2))
    estimate = None if plan is None else np.empty((n + 1, model.nx))
    est = np.zeros(0) if plan is None else _initial_sensing_state(model, plan, sig.x0, p_run)
    infos: list[StepInfo] = []
    bound = math.radians(options.fall_pitch_deg)
    tilt = _tilt_indices(model)
    state0 = _initial_drive_state(model, controller, split)
    ne = model.nu if kind.inductive else 0
    e = state0[:ne]
    line = list(state0[ne:].reshape(split.buffered, model.nu))
    controller.reset(sig.x0)
    controller.set_reference(sig.t, sig.reference)
    fell, fall_time = False, float("nan")
    m, nb = split.periods, split.buffered
    for k in range(n):
        if estimate is not None:
            estimate[k] = est[:model.nx]
        if fell:
            x[k + 1] = x[k]
            continue
        seen = x[k] if plan is None else est[:model.nx]
        cmd, info = _controller_step(controller, float(sig.t[k]), seen, sig.reference[k],
                                     model.nu)
        infos.append(info)
        u_cmd[k] = cmd
        commands = line + [np.nan_to_num(cmd, nan=0.0)]
        late = commands[nb - m]
        early = commands[nb - m - 1] if split.fraction_s > 0 else late
        line = commands[1:]
        x_new, e_new, est_new, u_mean, period_log = plant(x[k], e, est, early, late,
                                                          sig.push[k], k)
        x_new = np.array(x_new).ravel()
        u[k] = np.array(u_mean).ravel()
        log[k] = np.array(period_log).ravel()
        finite = np.all(np.isfinite(x_new)) and np.all(np.abs(x_new) < 1e12)
        x[k + 1] = x_new if finite else x[k]
        if finite:
            e = np.array(e_new).ravel()
            est = np.array(est_new).ravel()
        if not finite or any(abs(x_new[i]) >= bound for i in tilt):
            fell, fall_time = True, float(sig.t[k + 1])
    if estimate is not None:
        estimate[n] = est[:model.nx]
    return Trajectory(
        t=sig.t, x=x, u=u, u_cmd=u_cmd, reference=sig.reference,
        reference_names=model.reference_states, push=sig.push,
        drive_rate=_drive_rates(model, x, p_run), tilt_names=model.tilt_states, fell=fell,
        fall_time_s=fall_time, state_names=model.state_names, dt_control_s=dt_c,
        torque_limit_Nm=model.drive.torque_limit_Nm, window=sig.window, scenario=sig.name,
        step_info=tuple(infos), drive_log=DriveLog.from_columns(log, model.nu) if kind.motor else None,
        x_estimate=estimate,
    )


def _cached_plant(model: Model, n_sub: int, dt_s: float) -> ca.Function:
    return _PLANTS.get((n_sub, dt_s), lambda: _plant_period(model, n_sub, dt_s),
                       anchors=(model.f_w_p,))
