"""Report figures (the only plotting module): plain data in, a :class:`Figure` block out.

Figures are drawn on ``matplotlib.figure.Figure`` objects with the Agg canvas, never through
pyplot, so no global state or GUI backend is touched and reports build in worker processes.
Every axis carries a unit; limit and requirement lines are drawn and named in the legend.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure as MplFigure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from PIL import Image

from workbench.report.document import Figure

__all__ = ["Response", "label_for", "sweep_plot", "time_response_plot", "pareto_plot",
           "solve_time_plot", "pole_zero_plot", "stability_map_plot", "pareto_front",
           "envelope_plot", "noise_gain_plot", "estimate_plot", "design_map_plot", "MapPanel",
           "optimization_history_plot", "objective_space_plot", "convergence_plot",
           "probability_map_plot", "sensitivity_plot"]

# Axis labels with units for metrics, swept parameters and scenario fields.
_LABELS = {
    "max_pitch_deg": "max |pitch| [deg]",
    "pitch_overshoot_deg": "pitch overshoot [deg]",
    "settling_time_s": "settling time [s]",
    "peak_torque_Nm": "peak torque [N·m]",
    "saturated_fraction": "time at the torque limit [–]",
    "tracking_rms_rad_s": "RMS ball-rate error [rad/s]",
    "control_energy_J": "control effort ∫u² dt [N²·m²·s]",
    "cl_max_real_pole": "slowest closed-loop pole Re [1/s]",
    "solve_time_median_ms": "median solve time [ms]",
    "solve_time_max_ms": "max solve time [ms]",
    "fall_time_s": "fall time [s]",
    "body_mass": "body mass [kg]",
    "ball_mass": "ball mass [kg]",
    "com_height": "COM height above the ball centre [m]",
    "slope_deg": "floor slope [deg]",
    "weight_fraction": "push force / payload weight [–]",
    "pitch_deg": "initial tilt [deg]",
    "rate_rad_s": "ball-rate step [rad/s]",
    "accel_rad_s2": "ball acceleration [rad/s²]",
    "torque_limit_Nm": "torque limit [N·m]",
    "yaw_rate_deg_s": "yaw rate [deg/s]",
    "ball_radius": "ball radius [m]",
    "gear_ratio": "gear ratio [–]",
    "supply_voltage_V": "supply voltage [V]",
    "current_limit_A": "current limit [A]",
    "torque_constant_Nm_A": "motor torque constant [N·m/A]",
    "resistance_ohm": "motor resistance [Ω]",
    "rotor_inertia_kgm2": "rotor inertia [kg·m²]",
    "inductance_H": "motor inductance [H]",
    "gear_efficiency": "gear efficiency [–]",
    "rate_hz": "IMU rate [Hz]",
    "sample_hz": "loop rate [Hz]",
    "computation_delay_s": "computation delay [s]",
    "transport_delay_s": "transport delay [s]",
    "crossover_hz": "complementary-filter crossover [Hz]",
    "peak_motor_current_A": "peak motor current [A]",
    "peak_motor_speed_rad_s": "peak motor speed [rad/s]",
    "voltage_limited_fraction": "time voltage-limited [–]",
    "supply_energy_J": "supply energy [J]",
    "estimation_rms_pitch_deg": "RMS tilt-estimate error [deg]",
    "total_mass_kg": "total mass [kg]",
    "physical_recovery_scale": "recoverable multiple of the initial offset [–]",
}


# Unit suffixes of Bryson maxima (``controllers.<name>.bryson.<maximum>``).
_BRYSON_UNITS = (("_rad_times_s", "rad·s"), ("_deg_times_s", "deg·s"), ("_rad_s", "rad/s"),
                 ("_deg_s", "deg/s"), ("_rad", "rad"), ("_deg", "deg"), ("_Nm", "N·m"))


def label_for(name: str) -> str:
    """Axis label with unit for a metric column or a dotted parameter path."""
    leaf = name.rsplit(".", 1)[-1]
    if ".bryson." in name:
        for suffix, unit in _BRYSON_UNITS:
            if leaf.endswith(suffix):
                return f"Bryson maximum {leaf[:-len(suffix)].replace('_', ' ')} [{unit}]"
        return f"Bryson maximum {leaf}"
    return _LABELS.get(name, _LABELS.get(leaf, name))


def _new(width: float = 7.5, height: float = 4.2) -> MplFigure:
    fig = MplFigure(figsize=(width, height), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _png(fig: MplFigure) -> bytes:
    # A 64-colour palette: line plots with their anti-aliased edges need no more, and the file
    # (committed, and embedded in the HTML) is about a quarter of the full-colour one's size.
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    image = Image.open(io.BytesIO(buffer.getvalue())).convert("RGB")
    palette = image.quantize(colors=64, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    out = io.BytesIO()
    palette.save(out, format="PNG", optimize=True)
    return out.getvalue()


def sweep_plot(frame: pd.DataFrame, parameter: str, metric: str, *, group: Sequence[str],
               name: str, limits: Sequence[tuple[str, float]] = (),
               bound: tuple[str, float] | None = None, caption: str = "") -> Figure:
    """Metric against a swept parameter, one line per group, limits as vertical lines.

    Parameters
    ----------
    frame : pandas.DataFrame
        Rows of ``cases.csv`` (``fell`` cases drawn as crosses).
    parameter, metric : str
        Column names.
    group : sequence of str
        Columns whose combination makes one line (e.g. controller, scenario).
    limits : sequence of (label, value)
        Stability limits on this parameter.
    bound : (label, value), optional
        A requirement bound on the metric (horizontal line).
    """
    fig = _new()
    ax = fig.add_subplot()
    for key, rows in frame.groupby(list(group), sort=False, dropna=False):
        rows = rows.sort_values(parameter)
        label = " · ".join(str(k) for k in (key if isinstance(key, tuple) else (key,)))
        fell = rows["fell"].astype(str).str.lower().eq("true") if "fell" in rows else np.zeros(len(rows), bool)
        line, = ax.plot(rows[parameter], rows[metric], marker="o", ms=4, label=label)
        if np.any(fell):
            ax.plot(rows.loc[fell.values, parameter], rows.loc[fell.values, metric], "x",
                    color=line.get_color(), ms=9, mew=2)
    if "fell" in frame and frame["fell"].astype(str).str.lower().eq("true").any():
        ax.plot([], [], "kx", ms=9, mew=2, label="fell")
    for i, (text, value) in enumerate(limits):
        ax.axvline(value, color="C3", ls="--", lw=1.2, alpha=0.85,
                   label=f"limit: {text} = {value:.4g}" if i < 6 else None)
    if bound is not None:
        ax.axhline(bound[1], color="k", ls=":", lw=1.3, label=f"requirement: {bound[0]}")
    ax.set_xlabel(label_for(parameter))
    ax.set_ylabel(label_for(metric))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return Figure(name, _png(fig), caption or f"{label_for(metric)} against {label_for(parameter)}")


@dataclass(frozen=True)
class Response:
    """One time response to draw: pitch [deg], ball rate and its reference [rad/s], torque [N m]."""

    label: str
    t_s: np.ndarray
    pitch_deg: np.ndarray
    ball_rate_rad_s: np.ndarray
    ball_rate_ref_rad_s: np.ndarray | None
    torque_t_s: np.ndarray
    torque_Nm: np.ndarray


def time_response_plot(responses: Sequence[Response], *, name: str, torque_limit_Nm: float | None,
                       caption: str) -> Figure:
    """Pitch, ball rate (with reference) and torque (with the limit) on shared time axes."""
    fig = _new(7.5, 6.4)
    axes = fig.subplots(3, 1, sharex=True)
    clip = _torque_axis(responses, torque_limit_Nm)
    for i, r in enumerate(responses):
        color = f"C{i % 10}"
        axes[0].plot(r.t_s, r.pitch_deg, color=color, label=r.label)
        axes[1].plot(r.t_s, r.ball_rate_rad_s, color=color, label=r.label)
        if r.ball_rate_ref_rad_s is not None and np.any(r.ball_rate_ref_rad_s != 0):
            axes[1].plot(r.t_s, r.ball_rate_ref_rad_s, color=color, ls=":", lw=1,
                         label=f"{r.label} reference")
        axes[2].step(r.torque_t_s, r.torque_Nm, where="post", color=color, label=r.label)
    if torque_limit_Nm is not None and math.isfinite(torque_limit_Nm):
        for sign in (1, -1):
            axes[2].axhline(sign * torque_limit_Nm, color="C3", ls="--", lw=1.1,
                            label=f"torque limit ±{torque_limit_Nm:g} N·m" if sign > 0 else None)
    if clip is not None:
        # An unsaturated design can command 100× the limit; scaled to that, the limit line and the
        # applied torque vanish into the axis. Show ±2× the limit and say what was cut.
        axes[2].set_ylim(-clip[0], clip[0])
        axes[2].plot([], [], " ", label=f"commanded peak {clip[1]:.4g} N·m (off the axis)")
    axes[0].set_ylabel("pitch ψ [deg]")
    axes[1].set_ylabel("ball rate θ̇ [rad/s]")
    axes[2].set_ylabel("torque [N·m]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    return Figure(name, _png(fig), caption)


def _torque_axis(responses: Sequence[Response], limit_Nm: float | None) -> tuple[float, float] | None:
    """(half-range, peak) of a clipped torque axis when the commands exceed twice the limit."""
    if limit_Nm is None or not math.isfinite(limit_Nm) or not responses:
        return None
    peak = max((float(np.nanmax(np.abs(r.torque_Nm))) for r in responses if len(r.torque_Nm)),
               default=0.0)
    return (2.0 * limit_Nm, peak) if peak > 2.0 * limit_Nm else None


@dataclass(frozen=True)
class MapPanel:
    """One panel of a design map: a metric on the (x, y) grid of a sweep.

    Attributes
    ----------
    title : str
        What the panel holds (e.g. the value of the faceted parameter).
    x_values, y_values : numpy.ndarray
        Sorted grid values of the two parameters.
    metric : numpy.ndarray, shape (len(y_values), len(x_values))
        The metric at each design (NaN where no case ran).
    fell : numpy.ndarray of bool, same shape
        The robot fell (or the case failed) at that design.
    nominal_here : bool
        Whether the nominal design lies in this panel (its facet value is the nominal one).
    """

    title: str
    x_values: np.ndarray
    y_values: np.ndarray
    metric: np.ndarray
    fell: np.ndarray
    nominal_here: bool = True  # the nominal design lies in this panel's facet


def _edges(values: np.ndarray) -> np.ndarray:
    """Cell edges halfway between grid values (a single value gets a unit-wide cell)."""
    v = np.asarray(values, float)
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def design_map_plot(panels: Sequence[MapPanel], *, x: str, y: str, metric: str, name: str,
                    caption: str, nominal: tuple[float | None, float | None] = (None, None),
                    limits: Sequence[tuple[str, str, float]] = ()) -> Figure:
    """Heat maps of a metric over two swept parameters, one panel per facet value.

    Cells where the robot fell are shaded grey and hatched; the boundary between the upright and
    the fallen designs (the stability limit in this plane) is drawn as a contour; stability limits
    found on either parameter (``limits``: (axis "x" or "y", label, value)) as dashed lines; the
    nominal design as a star.
    """
    n = len(panels)
    cols = min(n, 3)
    rows = int(math.ceil(n / cols))
    fig = _new(3.2 * cols + 1.4, 2.9 * rows + 0.6)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    finite = np.concatenate([p.metric[np.isfinite(p.metric) & ~p.fell].ravel() for p in panels]
                            or [np.zeros(0)])
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if vmax <= vmin:
        vmax = vmin + 1.0
    mesh = None
    for ax, panel in zip(axes, panels):
        xe, ye = _edges(panel.x_values), _edges(panel.y_values)
        shown = np.where(panel.fell, np.nan, panel.metric)
        mesh = ax.pcolormesh(xe, ye, np.ma.masked_invalid(shown), cmap="viridis", vmin=vmin,
                             vmax=vmax, shading="flat")
        if panel.fell.any():
            ax.pcolor(xe, ye, np.ma.masked_where(~panel.fell, np.ones_like(panel.metric)),
                      cmap="Greys", vmin=0, vmax=2.5, hatch="xx", edgecolor="0.45", lw=0)
            if (~panel.fell).any() and min(panel.fell.shape) >= 2:
                ax.contour(panel.x_values, panel.y_values, panel.fell.astype(float), levels=[0.5],
                           colors="C3", linewidths=1.8)
        for axis, text, value in limits:
            (ax.axvline if axis == "x" else ax.axhline)(value, color="C1", ls="--", lw=1.3)
        if nominal[0] is not None and nominal[1] is not None and panel.nominal_here:
            ax.plot(nominal[0], nominal[1], marker="*", ms=13, color="w", mec="k", mew=1.0)
        ax.set_title(panel.title, fontsize=8)
        ax.set_xlabel(label_for(x), fontsize=8)
        ax.set_ylabel(label_for(y), fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes[n:]:
        ax.set_visible(False)
    if mesh is not None:
        fig.colorbar(mesh, ax=list(axes[:n]), shrink=0.9, label=label_for(metric))
    handles = [Line2D([], [], color="C3", lw=1.8, label="upright | fell boundary"),
               Patch(facecolor="0.75", edgecolor="0.45", hatch="xx", label="fell"),
               Line2D([], [], marker="*", ms=11, color="w", mec="k", ls="", label="nominal design")]
    handles += [Line2D([], [], color="C1", ls="--", label=f"limit: {text} = {value:.4g}")
                for _, text, value in limits[:4]]
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 3), fontsize=7)
    return Figure(name, _png(fig), caption)


def pareto_front(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Mask of the points not dominated in (minimize x, minimize y); NaNs are never on it."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    front = np.zeros(len(x), bool)
    for i in np.flatnonzero(ok):
        dominated = ok & (x <= x[i]) & (y <= y[i]) & ((x < x[i]) | (y < y[i]))
        front[i] = not dominated.any()
    return front


def pareto_plot(frame: pd.DataFrame, x: str, y: str, *, group: str, name: str,
                bounds: dict[str, float] | None = None, caption: str = "") -> Figure:
    """Two-objective trade (both minimized): all designs, the Pareto front highlighted."""
    fig = _new()
    ax = fig.add_subplot()
    for key, rows in frame.groupby(group, sort=False, dropna=False):
        ax.scatter(rows[x], rows[y], s=18, alpha=0.6, label=str(key))
    front = pareto_front(frame[x].to_numpy(), frame[y].to_numpy())
    if front.any():
        pts = frame.loc[front, [x, y]].sort_values(x)
        ax.plot(pts[x], pts[y], "k-", lw=1.2, marker="D", ms=5, mfc="none", label="Pareto front")
    for column, value in (bounds or {}).items():
        line = ax.axvline if column == x else ax.axhline
        line(value, color="C3", ls="--", lw=1.1, label=f"requirement: {label_for(column)} ≤ {value:g}")
    ax.set_xlabel(label_for(x))
    ax.set_ylabel(label_for(y))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return Figure(name, _png(fig), caption or f"Trade: {label_for(y)} against {label_for(x)}")


def solve_time_plot(samples: dict[str, np.ndarray], *, name: str, period_ms: float | None,
                    caption: str) -> Figure:
    """Distribution of per-step solve times [ms] (log axis), with the controller period."""
    fig = _new(7.5, 3.6)
    ax = fig.add_subplot()
    finite = {k: np.asarray(v, float)[np.isfinite(v)] for k, v in samples.items()}
    finite = {k: v[v > 0] for k, v in finite.items() if np.any(v > 0)}
    if finite:
        lo = min(v.min() for v in finite.values())
        hi = max(v.max() for v in finite.values())
        bins = np.geomspace(max(lo, 1e-3), max(hi, lo * 1.01), 40)
        for k, v in finite.items():
            ax.hist(v, bins=bins, alpha=0.55, label=f"{k} (median {np.median(v):.3g} ms)")
        ax.set_xscale("log")
    if period_ms is not None:
        ax.axvline(period_ms, color="C3", ls="--", label=f"controller period {period_ms:g} ms")
    ax.set_xlabel("solve time per step [ms]")
    ax.set_ylabel("steps [–]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return Figure(name, _png(fig), caption)


def pole_zero_plot(poles: Sequence[complex], zeros: Sequence[complex], *, name: str,
                   caption: str, extra: dict[str, Sequence[complex]] | None = None) -> Figure:
    """Pole–zero map in the s-plane [1/s]."""
    fig = _new(6.0, 4.4)
    ax = fig.add_subplot()
    poles, zeros = np.asarray(poles, complex), np.asarray(zeros, complex)
    ax.plot(poles.real, poles.imag, "x", ms=10, mew=2, color="C3", label="open-loop poles")
    if zeros.size:
        ax.plot(zeros.real, zeros.imag, "o", ms=9, mfc="none", mew=1.6, color="C0", label="zeros")
    for i, (label, points) in enumerate((extra or {}).items()):
        points = np.asarray(points, complex)
        ax.plot(points.real, points.imag, "+", ms=9, mew=1.6, color=f"C{i + 2}", label=label)
    ax.axvline(0, color="k", lw=0.8)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("Re s [1/s]")
    ax.set_ylabel("Im s [1/s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return Figure(name, _png(fig), caption)


def stability_map_plot(frame: pd.DataFrame, x: str, y: str, *, name: str, caption: str,
                       box: tuple[tuple[float, float], tuple[float, float]] | None = None,
                       box_label: str = "certified box") -> Figure:
    """Upright (o) / fell (x) over two swept parameters, with an optional certified box."""
    fig = _new(6.4, 4.8)
    ax = fig.add_subplot()
    fell = frame["fell"].astype(str).str.lower().eq("true").to_numpy()
    ax.scatter(frame.loc[~fell, x], frame.loc[~fell, y], marker="o", s=30, color="C2", label="upright")
    ax.scatter(frame.loc[fell, x], frame.loc[fell, y], marker="x", s=40, color="C3", label="fell")
    if box is not None:
        (x0, x1), (y0, y1) = box
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], "b-", lw=1.6, label=box_label)
    ax.set_xlabel(label_for(x))
    ax.set_ylabel(label_for(y))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return Figure(name, _png(fig), caption)


def envelope_plot(speed_rad_s: np.ndarray, lower_Nm: np.ndarray, upper_Nm: np.ndarray,
                  points: dict[str, tuple[np.ndarray, np.ndarray]], *, name: str,
                  caption: str) -> Figure:
    """The drive's torque–speed envelope with the operating points of runs (speed and torque
    at the drive's input, one colour per label)."""
    fig = _new(7.5, 4.6)
    ax = fig.subplots()
    ax.fill_between(speed_rad_s, lower_Nm, upper_Nm, color="0.9", label="what the drive can apply")
    ax.plot(speed_rad_s, upper_Nm, color="C3", lw=1.2, label="envelope (current and voltage)")
    ax.plot(speed_rad_s, lower_Nm, color="C3", lw=1.2)
    for i, (label, (speed, torque)) in enumerate(points.items()):
        ax.plot(speed, torque, ".", ms=2.5, color=f"C{i % 10}", label=label)
    ax.set_xlabel("drive rate (ball relative to body) [rad/s]")
    ax.set_ylabel("torque at the input [N·m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best", markerscale=3)
    return Figure(name, _png(fig), caption)


def noise_gain_plot(curves: dict[str, tuple[np.ndarray, np.ndarray]], *, required_gain: float,
                    name: str, caption: str) -> Figure:
    """Noise-to-pitch gain against frequency (log–log), with the requirement's bound."""
    fig = _new(7.5, 4.2)
    ax = fig.subplots()
    for i, (label, (f, gain)) in enumerate(curves.items()):
        ax.loglog(f, gain, color=f"C{i % 10}", lw=1.2 if "measured" in label else 1.0,
                  ls="-" if "measured" in label else "--", label=label)
    ax.axhline(required_gain, color="C3", ls=":", lw=1.2,
               label=f"requirement: |T| ≤ {required_gain:.2g}")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("|T| pitch-sensor noise → pitch [–]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="best")
    return Figure(name, _png(fig), caption)


def estimate_plot(t_s: np.ndarray, truth_deg: np.ndarray, estimates: dict[str, np.ndarray], *,
                  name: str, caption: str, angle: str = "pitch") -> Figure:
    """True tilt (``angle``: its name) and the estimates the controllers acted on, and their
    errors [deg]."""
    fig = _new(7.5, 5.0)
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.plot(t_s, truth_deg, color="k", lw=1.4, label=f"true {angle}")
    for i, (label, estimate) in enumerate(estimates.items()):
        top.plot(t_s, estimate, color=f"C{i % 10}", lw=1.0, label=label)
        bottom.plot(t_s, estimate - truth_deg, color=f"C{i % 10}", lw=1.0, label=label)
    top.set_ylabel(f"{angle} [deg]")
    bottom.set_ylabel("estimate − truth [deg]")
    bottom.set_xlabel("time [s]")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    return Figure(name, _png(fig), caption)


def optimization_history_plot(index: np.ndarray, objective: np.ndarray, feasible: np.ndarray, *,
                              label: str, maximize: bool, chosen: int | None, name: str,
                              caption: str = "") -> Figure:
    """One objective over the evaluations: feasible designs as dots, infeasible ones as grey
    crosses, the best feasible value so far as a step line, the chosen design starred."""
    index, objective = np.asarray(index, float), np.asarray(objective, float)
    feasible = np.asarray(feasible, bool)
    fig = _new()
    ax = fig.add_subplot()
    finite = np.isfinite(objective)
    ax.plot(index[~feasible & finite], objective[~feasible & finite], "x", color="0.6", ms=5,
            label="infeasible design")
    ax.plot(index[feasible], objective[feasible], "o", color="C0", ms=3.5, alpha=0.7,
            label="feasible design")
    if feasible.any():
        values = np.where(feasible, objective, -np.inf if maximize else np.inf)
        best = np.maximum.accumulate(values) if maximize else np.minimum.accumulate(values)
        shown = np.isfinite(best)
        ax.step(index[shown], best[shown], where="post", color="C3", lw=1.5,
                label="best feasible so far")
    if chosen is not None:
        ax.plot([index[chosen]], [objective[chosen]], "*", color="gold", mec="k", ms=14,
                label="chosen design")
    ax.set_xlabel("evaluation [–]")
    ax.set_ylabel(label_for(label))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return Figure(name, _png(fig), caption or f"Optimization history of {label_for(label)}")


def objective_space_plot(x: np.ndarray, y: np.ndarray, feasible: np.ndarray,
                         front: np.ndarray, *, x_label: str, y_label: str,
                         chosen: int | None, name: str, caption: str = "") -> Figure:
    """Two objectives of every evaluated design: infeasible grey, feasible blue, the Pareto set
    joined, the chosen design starred."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    feasible, front = np.asarray(feasible, bool), np.asarray(front, bool)
    fig = _new()
    ax = fig.add_subplot()
    ok = np.isfinite(x) & np.isfinite(y)
    ax.plot(x[~feasible & ok], y[~feasible & ok], "x", color="0.65", ms=5,
            label="infeasible design")
    ax.plot(x[feasible & ~front], y[feasible & ~front], "o", color="C0", ms=3.5, alpha=0.6,
            label="feasible design")
    if front.any():
        order = np.argsort(x[front])
        ax.plot(x[front][order], y[front][order], "k-", lw=1.2, marker="D", ms=5, mfc="none",
                label="Pareto set")
    if chosen is not None:
        ax.plot([x[chosen]], [y[chosen]], "*", color="gold", mec="k", ms=15, label="chosen design")
    ax.set_xlabel(label_for(x_label))
    ax.set_ylabel(label_for(y_label))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return Figure(name, _png(fig), caption or f"{label_for(y_label)} against {label_for(x_label)}")


def convergence_plot(curves: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]], *,
                     name: str, caption: str = "") -> Figure:
    """Probability estimates against the number of samples (log axis), each with its 95 %
    interval as a band; ``curves``: label → (n, estimate, low, high)."""
    fig = _new()
    ax = fig.add_subplot()
    for i, (label, (n, p, lo, hi)) in enumerate(curves.items()):
        ax.plot(n, p, marker="o", ms=3.5, color=f"C{i % 10}", label=label)
        ax.fill_between(n, lo, hi, color=f"C{i % 10}", alpha=0.15)
    ax.set_xscale("log", base=2)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("samples [–]")
    ax.set_ylabel("probability [–]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return Figure(name, _png(fig), caption or "Convergence of the estimated probabilities")


def probability_map_plot(x_values: np.ndarray, y_values: np.ndarray, probability: np.ndarray, *,
                         x: str, y: str, name: str, caption: str) -> Figure:
    """A probability (rows: ``y_values``, columns: ``x_values``) as a heat map with each cell's
    value written in it; grey where there is none."""
    fig = _new(7.5, 4.8)
    ax = fig.add_subplot()
    grid = np.ma.masked_invalid(np.asarray(probability, float))
    cmap = matplotlib.colormaps["Reds"].with_extremes(bad="0.85")
    mesh = ax.pcolormesh(_edges(np.asarray(x_values, float)), _edges(np.asarray(y_values, float)),
                         grid, cmap=cmap, vmin=0.0, vmax=1.0, shading="flat")
    for i, yv in enumerate(y_values):
        for j, xv in enumerate(x_values):
            value = probability[i][j]
            if np.isfinite(value):
                ax.text(xv, yv, f"{value:.2f}", ha="center", va="center", fontsize=7,
                        color="white" if value > 0.6 else "black")
    fig.colorbar(mesh, ax=ax, label="probability of falling [–]")
    ax.set_xlabel(label_for(x))
    ax.set_ylabel(label_for(y))
    return Figure(name, _png(fig), caption)


def sensitivity_plot(parameters: Sequence[str], series: dict[str, tuple[np.ndarray, np.ndarray]],
                     *, ylabel: str, name: str, caption: str) -> Figure:
    """Grouped bars per parameter with error bars; ``series``: label → (values, half-widths)."""
    fig = _new(7.5, 3.8)
    ax = fig.add_subplot()
    n = max(len(series), 1)
    width = 0.8 / n
    positions = np.arange(len(parameters))
    for i, (label, (values, half)) in enumerate(series.items()):
        ax.bar(positions + (i - (n - 1) / 2) * width, values, width, yerr=half, capsize=3,
               color=f"C{i % 10}", alpha=0.85, label=label)
    ax.set_xticks(positions, [label_for(p) for p in parameters], fontsize=7, rotation=12)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7)
    return Figure(name, _png(fig), caption)
