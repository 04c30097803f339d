"""Performance metrics of a closed-loop trajectory.

Definitions (samples are at the controller rate; the "window" is the scenario's evaluation
window, e.g. the 8 s of a velocity step or the whole run after an initial tilt):

The tilt is the body pitch ψ for planar models and the tilt magnitude √(ψx² + ψy²) for the
3-D model; torques are taken over all inputs (per-wheel peaks in 3-D).

``settling_time_s``
    Like MATLAB's ``stepinfo`` on the body tilt ψ: time from the window start after which
    |ψ − ψ_final| stays within the band max(2 % of the peak deviation, 0.05°), ψ_final being ψ at
    the window end. ``inf`` if the run fell or ψ is still outside the band at the end of the window
    (the response has not settled); 0 if it never leaves the band.
``pitch_overshoot_deg``
    How far the tilt goes, inside the window, beyond the range between where the run starts and
    where the window ends [deg]. With ψ₀ the tilt at the run's first sample (the state the
    scenario starts from) and ψ_f at the window's last sample,

        max( max ψ − max(ψ₀, ψ_f),  min(ψ₀, ψ_f) − min ψ,  0 )    (max, min over the window).

    When the tilt moves from one equilibrium to another this is the classical step-response
    overshoot past the final value, in absolute units: started upright on a slope, the swing
    past the leaning trim; recovering from an initial tilt, the swing past upright. When it
    starts and ends at the same equilibrium it is the peak lean away from it: a push, and a
    velocity step, in which the body leans into the acceleration and comes back to its steady
    lean at speed (zero on a level floor without rolling resistance; with it, the small lean
    that holds the speed, and the overshoot is the peak beyond that lean). That is the quantity
    of the thesis's control requirement "overshoot in body pitch angle response to a step input
    should be less than 10°" (*Preliminary study for the design of a Ballbot*, 3.1.2) and of
    its Table 7.1, read there from an upright start that is also the steady state. Swings to
    either side count (a bound on the lean, whichever way).

    Why the run's start and not the window's: a controller with reference preview (the MPC)
    leans before the step begins and again before it ends, so at both edges of the window it
    is mid-lean. Measured from the window's end alone (the earlier definition) its 4.6° lean in
    a 3 rad/s step read 9.1° (lean forward at the start to lean back at the end); from both
    window edges, 0.01°. From the run's start, which is at rest, it reads 4.6°.

    Consequences worth knowing. When the range contains zero (the run starts upright, or starts
    and ends on opposite sides) the overshoot never exceeds ``max_pitch_deg``; otherwise it can,
    by at most the range's distance from zero: where the equilibrium itself leans (a trim of −2°
    on a slope and a swing to +3° give 5°, with a max pitch of 3°), and, by a residual's size,
    where a response from a tilt has not quite settled (a saturated recovery from 15° that
    swings to −15.882° and is at +0.0008° when the window ends reads 15.883°). A residual at
    the window's end is measured from like a classical final value; one on the other side of
    the start from the peak no longer adds to it, as it did in the earlier definition: a −0.04°
    residual turned a 6.61° velocity-step lean into 6.65°, more than the run's 6.64° max pitch.
    After a fall: max |ψ − ψ₀| over the run, at least the 45° fall bound less the start, so a
    fall never passes a bound below that.
``max_pitch_deg``
    max |ψ| over the whole run [deg] (for a velocity pulse this includes the stop after the
    window, where the lean backwards can be the largest).
``peak_torque_Nm``
    max |u_cmd| of the commanded (pre-saturation) torque [N m], i.e. what the controller asked for.
``saturated_fraction``
    Fraction of controller samples whose command exceeded the torque limit.
``tracking_rms_rad_s``
    RMS over the run of the ball-rate error θ̇ − θ̇_ref (its Euclidean norm over the two ball
    axes in 3-D) [rad/s].
``control_energy_J``
    Mechanical work the drives deliver or absorb, Σ ∫ |u_i ω_i| dt [J], ω_i the rate input i works
    through (θ̇ − ψ̇ planar, the wheel spins in 3-D; u held over each period, ω averaged over its
    end samples).
``fell``, ``fall_time_s``
    Whether the run ended by a fall (or a non-finite state) and when [s] (NaN if not).
``solve_time_median_ms``, ``solve_time_max_ms``
    Median and largest controller step time [ms] for controllers that report it (MPC); NaN for
    compiled loops, where no step is timed on its own.
``failed_steps``, ``fallback_steps``
    Steps whose solve failed, and steps whose torque came from a fallback (shifted plan or LQR).

With a motor on the drive (:class:`DriveMetrics`, from the run's drive log, see
:mod:`workbench.sim.drive`):

``peak_motor_current_A``, ``peak_motor_speed_rad_s``
    Largest |current| and |motor speed| of any motor over the run [A], [rad/s] (speed after the
    gear: the motor shaft's).
``voltage_limited_fraction``
    Fraction of the run during which the supply voltage was the binding limit of a drive [-].
``supply_energy_J``
    Energy drawn from the supply over the run, all motors, regeneration not credited [J].

With sensors and an estimator (:class:`SensingMetrics`, from the estimate the controller acted
on):

``estimation_rms_pitch_deg``
    RMS over the controller samples of the tilt estimate's error ψ̂ − ψ [deg] (up to a fall);
    3-D: of the length of the (roll, pitch) error.
``estimator_diverged``
    The estimate stopped being finite, or its tilt was off by more than the fall bound's 45°.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from workbench.sim.closed_loop import Trajectory

__all__ = ["Metrics", "DriveMetrics", "SensingMetrics", "metrics", "metrics_batch", "drive_metrics",
           "sensing_metrics", "METRIC_NAMES", "DRIVE_METRIC_NAMES", "SENSING_METRIC_NAMES", "tilt",
           "settling_time", "overshoot"]

SETTLING_FRACTION = 0.02
SETTLING_FLOOR_DEG = 0.05


@dataclass(frozen=True)
class Metrics:
    """Named metrics of one run (see the module docstring for definitions)."""

    settling_time_s: float
    pitch_overshoot_deg: float
    max_pitch_deg: float
    peak_torque_Nm: float
    saturated_fraction: float
    tracking_rms_rad_s: float
    control_energy_J: float
    fell: bool
    fall_time_s: float
    solve_time_median_ms: float = math.nan
    solve_time_max_ms: float = math.nan
    failed_steps: int = 0
    fallback_steps: int = 0

    def as_dict(self) -> dict:
        """Plain dict, for tables (every field a scalar: what ``dataclasses.asdict`` gives,
        without its recursive copy, once per case of a sweep)."""
        return {name: getattr(self, name) for name in METRIC_NAMES}


METRIC_NAMES = tuple(Metrics.__dataclass_fields__)
# The metrics that are measured wall-clock times, not functions of the case.
MEASURED_METRIC_NAMES = ("solve_time_median_ms", "solve_time_max_ms")


@dataclass(frozen=True)
class DriveMetrics:
    """What the motors did over a run (see the module docstring); NaN where there was no run."""

    peak_motor_current_A: float = math.nan
    peak_motor_speed_rad_s: float = math.nan
    voltage_limited_fraction: float = math.nan
    supply_energy_J: float = math.nan

    def as_dict(self) -> dict:
        """Plain dict, for tables (every field a scalar: what ``dataclasses.asdict`` gives,
        without its recursive copy, once per case of a sweep)."""
        return {name: getattr(self, name) for name in DRIVE_METRIC_NAMES}


DRIVE_METRIC_NAMES = tuple(DriveMetrics.__dataclass_fields__)


@dataclass(frozen=True)
class SensingMetrics:
    """How well the estimator tracked the state (see the module docstring); NaN/None where
    there was no run."""

    estimation_rms_pitch_deg: float = math.nan
    estimator_diverged: bool | None = None


SENSING_METRIC_NAMES = tuple(SensingMetrics.__dataclass_fields__)
DIVERGED_DEG = 45.0


def sensing_metrics(traj: Trajectory) -> SensingMetrics | None:
    """The estimation metrics of a run through an estimator (None when the controller saw the
    true state)."""
    if traj.x_estimate is None:
        return None
    last = traj.x.shape[0] if not traj.fell else int(np.searchsorted(traj.t, traj.fall_time_s))
    columns = [traj.state_names.index(name) for name in traj.tilt_names]
    # The tilt error vector's length (3-D: roll and pitch errors together).
    difference = traj.x_estimate[:max(last, 1), columns] - traj.x[:max(last, 1), columns]
    error = np.degrees(difference[:, 0] if len(columns) == 1
                       else np.sqrt(np.sum(difference ** 2, axis=1)))
    finite = np.all(np.isfinite(traj.x_estimate[:max(last, 1)]))
    diverged = (not finite) or bool(np.nanmax(np.abs(error)) > DIVERGED_DEG)
    rms = float(np.sqrt(np.mean(error ** 2))) if finite else math.inf
    return SensingMetrics(rms, diverged)


def tilt_of(traj: Trajectory, x: np.ndarray) -> np.ndarray:
    """The tilt (as :func:`tilt`) of any state history in the trajectory's state order."""
    columns = [x[:, traj.state_names.index(name)] for name in traj.tilt_names]
    return columns[0] if len(columns) == 1 else np.sqrt(sum(c ** 2 for c in columns))


def drive_metrics(traj: Trajectory) -> DriveMetrics | None:
    """The drive metrics of a run on a motor drive (None without a motor)."""
    log = traj.drive_log
    if log is None:
        return None
    if log.current_peak_A.size == 0:
        return DriveMetrics(0.0, 0.0, 0.0, 0.0)
    return DriveMetrics(
        peak_motor_current_A=float(np.max(log.current_peak_A)),
        peak_motor_speed_rad_s=float(np.max(log.speed_peak_rad_s)),
        voltage_limited_fraction=float(np.mean(log.voltage_limited_fraction)),
        supply_energy_J=float(np.sum(log.supply_energy_J)),
    )


def _tracking_errors(traj: Trajectory) -> np.ndarray:
    """Ball-rate errors (samples × ball axes); the yaw-rate reference is not a ball rate."""
    errors = []
    half = len(traj.reference_names) // 2
    for name in traj.reference_names[half:]:
        if name == "psi_z_dot":
            continue
        if name == "phi_dot":  # relative coordinates: the ball rate is φ̇ + ψ̇
            rate = traj.state("phi_dot") + traj.state("psi_dot")
        else:
            rate = traj.state(name)
        errors.append(rate - traj.ref(name))
    return np.column_stack(errors)


def tilt(traj: Trajectory) -> np.ndarray:
    """Body tilt [rad]: the pitch for a planar model, the tilt magnitude √(ψx² + ψy²) in 3-D."""
    if len(traj.tilt_names) == 1:
        return traj.state(traj.tilt_names[0])
    return np.sqrt(sum(traj.state(name) ** 2 for name in traj.tilt_names))


def settling_time(t: np.ndarray, y: np.ndarray, window: tuple[float, float]) -> tuple[float, float]:
    """Settling time [s] and peak deviation of y from its final value inside the window.

    Returns
    -------
    settling_time_s, peak_deviation : float
        In the units of t and y; see the module docstring for the band.
    """
    t0, t1 = window
    inside = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
    tw, yw = t[inside], y[inside]
    if tw.size < 2 or not np.all(np.isfinite(yw)):
        return math.inf, math.nan
    deviation = np.abs(yw - yw[-1])
    peak = float(np.max(deviation))
    band = max(SETTLING_FRACTION * peak, math.radians(SETTLING_FLOOR_DEG))
    outside = np.flatnonzero(deviation > band)
    if outside.size == 0:
        return 0.0, peak
    tail = tw >= tw[-1] - 0.1 * (tw[-1] - tw[0])
    if np.ptp(yw[tail]) > band:
        return math.inf, peak
    last = outside[-1]
    return float(tw[min(last + 1, tw.size - 1)] - t0), peak


def overshoot(t: np.ndarray, y: np.ndarray, window: tuple[float, float]) -> float:
    """Overshoot of y inside the window beyond the range between y's first sample and its last
    sample in the window (the ``pitch_overshoot_deg`` definition of the module docstring).

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s], from the run's start.
    y : numpy.ndarray
        The signal at those times, any unit; ``y[0]`` is where the run starts.
    window : tuple of float
        (start, end) [s]; the samples inside it (to 1e-12 s) are judged.

    Returns
    -------
    float
        max(max y − max(y₀, y_f), min(y₀, y_f) − min y, 0) over the window, in the unit of y,
        with y₀ = y[0] and y_f the window's last sample; NaN with fewer than two samples in
        the window or a non-finite one.
    """
    t0, t1 = window
    inside = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
    yw = y[inside]
    if yw.size < 2 or not np.all(np.isfinite(yw)) or not math.isfinite(y[0]):
        return math.nan
    low, high = min(y[0], yw[-1]), max(y[0], yw[-1])
    return float(max(np.max(yw) - high, low - np.min(yw), 0.0))


def metrics(traj: Trajectory) -> Metrics:
    """Compute the metrics of a trajectory.

    Returns
    -------
    Metrics
    """
    psi = tilt(traj)
    dt = traj.dt_control_s
    u_cmd = traj.u_cmd
    u = traj.u
    if traj.fell:
        # The whole swing: a fall must not pass an overshoot bound because the window's last
        # sample (the frozen fallen state) widens the range.
        settle, peak = math.inf, float(np.nanmax(np.abs(psi - psi[0])))
    else:
        settle, _ = settling_time(traj.t, psi, traj.window)
        peak = overshoot(traj.t, psi, traj.window)
    drive = traj.drive_rate
    energy = float(np.sum(np.abs(u * 0.5 * (drive[1:] + drive[:-1]))) * dt)
    tracking = _tracking_errors(traj)
    times = np.array([info.solve_time_s for info in traj.step_info]) * 1e3
    return Metrics(
        settling_time_s=settle,
        pitch_overshoot_deg=math.degrees(peak),
        max_pitch_deg=math.degrees(float(np.max(np.abs(psi)))),
        peak_torque_Nm=float(np.max(np.abs(u_cmd))) if u_cmd.size else 0.0,
        saturated_fraction=float(np.mean(np.any(np.abs(u_cmd) > traj.torque_limit_Nm * (1 + 1e-12), axis=1)))
        if u_cmd.size else 0.0,
        tracking_rms_rad_s=float(np.sqrt(np.mean(np.sum(tracking**2, axis=1)))),
        control_energy_J=energy,
        fell=traj.fell,
        fall_time_s=traj.fall_time_s,
        solve_time_median_ms=float(np.median(times)) if times.size else math.nan,
        solve_time_max_ms=float(np.max(times)) if times.size else math.nan,
        failed_steps=sum(1 for info in traj.step_info if not info.success),
        fallback_steps=sum(1 for info in traj.step_info if info.fallback),
    )


def metrics_batch(trajs: Sequence[Trajectory]) -> list[Metrics]:
    """:func:`metrics` of each trajectory, bit for bit, the array work shared by the batch.

    A sweep's chunk holds hundreds of runs of one scenario: the same sample times and window,
    arrays of the same shapes. Their metrics are some thirty NumPy reductions each, whose calls
    cost more than their arithmetic on a thousand samples. Here each reduction runs once over
    the stacked runs (a reduction along a row gives the number it gives on the row alone, in
    the same order) and the per-run decisions are :func:`settling_time`'s and :func:`overshoot`'s
    own scalar steps. Runs that fell, report step times, or differ in shape or sampling from the
    first such run get :func:`metrics` itself.

    Parameters
    ----------
    trajs : sequence of Trajectory

    Returns
    -------
    list of Metrics
        In the order of ``trajs``.
    """
    out: list[Metrics | None] = [None] * len(trajs)
    batch: list[int] = []
    for i, traj in enumerate(trajs):
        if batch and _shares_batch(trajs[batch[0]], traj) or not batch and _batchable(traj):
            batch.append(i)
        else:
            out[i] = metrics(traj)
    if len(batch) < 2:
        for i in batch:
            out[i] = metrics(trajs[i])
        return out  # type: ignore[return-value]
    for i, value in zip(batch, _stacked_metrics([trajs[i] for i in batch])):
        out[i] = value
    return out  # type: ignore[return-value]


def _batchable(traj: Trajectory) -> bool:
    return not traj.fell and not traj.step_info and traj.u_cmd.size > 0


def _shares_batch(first: Trajectory, traj: Trajectory) -> bool:
    return (_batchable(traj) and traj.window == first.window
            and traj.dt_control_s == first.dt_control_s
            and traj.tilt_names == first.tilt_names
            and traj.reference_names == first.reference_names
            and traj.state_names == first.state_names
            and traj.x.shape == first.x.shape and traj.u.shape == first.u.shape
            and traj.u_cmd.shape == first.u_cmd.shape
            and traj.drive_rate.shape == first.drive_rate.shape
            and traj.reference.shape == first.reference.shape
            and (traj.t is first.t or np.array_equal(traj.t, first.t)))


def _stacked_metrics(trajs: list[Trajectory]) -> list[Metrics]:
    """:func:`metrics` of runs that :func:`_shares_batch` (none fell, none timed steps)."""
    first = trajs[0]
    t, window, dt = first.t, first.window, first.dt_control_s
    psi = np.stack([tilt(traj) for traj in trajs])
    u = np.stack([traj.u for traj in trajs])
    u_cmd = np.stack([traj.u_cmd for traj in trajs])
    drive = np.stack([traj.drive_rate for traj in trajs])
    n = len(trajs)

    # settling_time and overshoot share the window's samples.
    t0, t1 = window
    inside = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
    tw, yw = t[inside], psi[:, inside]
    size = tw.size
    finite = np.isfinite(yw).all(axis=1)
    start_finite = np.isfinite(psi[:, 0])
    if size >= 2:
        last = yw[:, -1]
        deviation = np.abs(yw - last[:, None])
        peaks = np.max(deviation, axis=1)
        floor = math.radians(SETTLING_FLOOR_DEG)
        bands = np.array([max(SETTLING_FRACTION * float(p), floor) for p in peaks])
        outside = deviation > bands[:, None]
        any_outside = outside.any(axis=1)
        last_outside = size - 1 - np.argmax(outside[:, ::-1], axis=1)
        tail = tw >= tw[-1] - 0.1 * (tw[-1] - tw[0])
        spread = np.ptp(yw[:, tail], axis=1)
        y_max, y_min = np.max(yw, axis=1), np.min(yw, axis=1)

    energy = np.sum(np.abs(u * 0.5 * (drive[:, 1:] + drive[:, :-1])).reshape(n, -1), axis=1)
    tracking = _stacked_tracking_errors(trajs)
    rms = np.sqrt(np.mean(np.sum(tracking ** 2, axis=2), axis=1))
    limits = np.array([traj.torque_limit_Nm * (1 + 1e-12) for traj in trajs])
    saturated = np.mean(np.any(np.abs(u_cmd) > limits[:, None, None], axis=2), axis=1)
    max_pitch = np.max(np.abs(psi), axis=1)
    peak_torque = np.max(np.abs(u_cmd).reshape(n, -1), axis=1)

    out = []
    for k, traj in enumerate(trajs):
        if size < 2 or not finite[k]:
            settle, peak = math.inf, math.nan
        else:
            # settling_time's steps on this run's numbers
            band = float(bands[k])
            if not any_outside[k]:
                settle = 0.0
            elif spread[k] > band:
                settle = math.inf
            else:
                settle = float(tw[min(int(last_outside[k]) + 1, size - 1)] - t0)
            # overshoot's
            if not start_finite[k]:
                peak = math.nan
            else:
                y0, yf = psi[k, 0], yw[k, -1]
                low, high = min(y0, yf), max(y0, yf)
                peak = float(max(y_max[k] - high, low - y_min[k], 0.0))
        out.append(Metrics(
            settling_time_s=settle,
            pitch_overshoot_deg=math.degrees(peak),
            max_pitch_deg=math.degrees(float(max_pitch[k])),
            peak_torque_Nm=float(peak_torque[k]),
            saturated_fraction=float(saturated[k]),
            tracking_rms_rad_s=float(rms[k]),
            control_energy_J=float(energy[k] * dt),
            fell=traj.fell,
            fall_time_s=traj.fall_time_s,
            solve_time_median_ms=math.nan,
            solve_time_max_ms=math.nan,
            failed_steps=0,
            fallback_steps=0,
        ))
    return out


def _stacked_tracking_errors(trajs: list[Trajectory]) -> np.ndarray:
    """:func:`_tracking_errors` of each run, stacked: (runs, samples, ball axes)."""
    first = trajs[0]
    errors = []
    half = len(first.reference_names) // 2
    for name in first.reference_names[half:]:
        if name == "psi_z_dot":
            continue
        column = first.state_names.index(name) if name != "phi_dot" else None
        ref_column = first.reference_names.index(name)
        if column is None:  # relative coordinates: the ball rate is φ̇ + ψ̇
            phi, psi = first.state_names.index("phi_dot"), first.state_names.index("psi_dot")
            rate = np.stack([traj.x[:, phi] + traj.x[:, psi] for traj in trajs])
        else:
            rate = np.stack([traj.x[:, column] for traj in trajs])
        errors.append(rate - np.stack([traj.reference[:, ref_column] for traj in trajs]))
    return np.stack(errors, axis=2)
