"""The physical recovery limit: what *any* controller could do with this drive.

From an initial state x0, is there a torque sequence within the drive's limits that brings the
robot back to balance — every tilt at its trim value and every tilt rate zero; the ball may roll
and the heading may turn — without a tilt leaving the fall bound on the way? It is the best any
controller can do with this motor, and the yardstick for the LQR's and the MPC's recoverable
tilts.

Computed as one optimal-control problem (direct multiple shooting, RK4 with ``substeps`` steps
per control interval on the model's smooth-friction form, zero-order-hold torques, IPOPT), not as
a yes/no feasibility test: the initial state is moved along its offset from the trim,
x(0) = x_trim + s·(x0 − x_trim), and the largest recoverable scale s* is maximized. x0 is
recoverable iff s* ≥ 1, and s* − 1 is a continuous margin (a limit search refines it with Brent's
method); for an initial tilt ψ0 at rest, s*·ψ0 is the recoverable tilt itself. The problem is
always feasible (s = 0 is the trim) and converges in ~30 iterations, where a feasibility test
crawls for hundreds of iterations on the unrecoverable side before IPOPT declares it infeasible.

With a motor drive the torques also keep to its torque–speed envelope: the back-EMF leaves
|u + κ ω(x)| ≤ the stall torque (:func:`~workbench.control.mpc.problem.drive_envelope`, the
rows the MPC plans with and the bound the plant's drive applies), held at both ends of every
control interval, as well as the flat current limit. An inductance's current loop is not
modelled here: its lag only makes the true limit lower.

The horizon must be long enough that a longer one gives the same answer:
:func:`recovery_margin` with ``check_horizon`` solves again with twice the horizon and reports
the difference. On the Table 3.2 robot with 30 N·m the limit converges by 3 s (25.2916° at 3 s,
25.2917° at 4 s) and in the discretization (25.2916° with 20 ms and one RK4 step, 5 ms, or
50 ms and five steps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.control.mpc.problem import drive_envelope
from workbench.models.base import Model
from workbench.numerics.interrupts import held_interrupts
from workbench.numerics.memo import Memo
from workbench.numerics.rk4 import rk4

__all__ = ["RecoveryMargin", "recovery_margin", "tilt_rate_names"]

SCALE_MAX = 10.0  # s* is capped here: "recovers from ten times this offset" is margin enough
_OCPS = Memo("recovery OCPs", max_entries=16)


@dataclass(frozen=True)
class RecoveryMargin:
    """Outcome of :func:`recovery_margin`.

    Attributes
    ----------
    scale : float
        s*: the largest multiple of the initial offset from the trim that recovers (capped at
        ``SCALE_MAX``; inf when x0 is the trim itself).
    recoverable : bool
        s* ≥ 1 and the solve succeeded.
    status : str
        IPOPT's return status ("at balance" when x0 is the trim).
    iterations : int
    horizon_s, dt_s : float
        Horizon and control interval of the problem [s].
    torque_limit_Nm : float
        The drive limit used [N m].
    torques : numpy.ndarray, shape (N, nu)
        The recovering torque sequence at s* [N m] (empty when at balance).
    states : numpy.ndarray, shape (N + 1, nx)
        Its state trajectory.
    scale_double_horizon : float or None
        s* with twice the horizon (``check_horizon``), None when not checked.
    """

    scale: float
    recoverable: bool
    status: str
    iterations: int
    horizon_s: float
    dt_s: float
    torque_limit_Nm: float
    torques: np.ndarray
    states: np.ndarray
    scale_double_horizon: float | None = None

    @property
    def margin(self) -> float:
        """s* − 1: positive where x0 recovers, continuous across the limit."""
        return self.scale - 1.0


def tilt_rate_names(model: Model) -> tuple[str, ...]:
    """The rate state of each tilt state (``psi`` -> ``psi_dot``)."""
    return tuple(f"{name}_dot" for name in model.tilt_states)


def _problem(model: Model, steps: int, dt_s: float, substeps: int, motor: bool):
    """The OCP for this model structure and discretization; values enter as NLP parameters.
    With ``motor``, the voltage rows of the drive's envelope hold at both ends of each interval."""
    nx, nu = model.nx, model.nu
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    p = ca.SX.sym("p", len(model.p))
    xk = x
    for _ in range(substeps):
        xk = rk4(lambda state, tau: model.f_smooth_p(state, u, p), xk, dt_s / substeps)
    F = ca.Function("F", [x, u, p], [xk])
    X = ca.MX.sym("X", nx, steps + 1)
    U = ca.MX.sym("U", nu, steps)
    s = ca.MX.sym("s")
    x_trim = ca.MX.sym("x_trim", nx)
    offset = ca.MX.sym("offset", nx)
    pm = ca.MX.sym("p", len(model.p))
    limit = ca.MX.sym("limit")
    speed_gain = ca.MX.sym("speed_gain", nu)  # the envelope's rows (see DriveEnvelope)
    stall = ca.MX.sym("stall", nu)
    tilts = [model.index(name) for name in model.tilt_states]
    rates = [model.index(name) for name in tilt_rate_names(model)]
    defects = F.map(steps)(X[:, :steps], U, ca.repmat(pm, 1, steps)) - X[:, 1:]
    g = [X[:, 0] - x_trim - s * offset, ca.vec(defects), ca.vec(U) / limit]
    g += [X[i, :].T for i in tilts]  # inside the fall bound all the way
    g += [X[i, steps] - x_trim[i] for i in tilts] + [X[i, steps] for i in rates]  # balanced
    n_envelope = 0
    if motor:
        # The back-EMF leaves |u + κ ω(x)| ≤ stall torque; a held torque must fit the drive
        # rate at the interval's start and at its end (the rate moves between them).
        omega = model.drive_rate_p.map(steps + 1)(X, ca.repmat(pm, 1, steps + 1))
        for ends in (omega[:, :steps], omega[:, 1:]):
            rows = (U + ca.repmat(speed_gain, 1, steps) * ends) / ca.repmat(stall, 1, steps)
            g += [ca.vec(rows)]
            n_envelope += nu * steps
    # The tiny effort term picks one of the many recovering sequences; it cannot move s*.
    objective = -s + 1e-9 * ca.sumsqr(U / limit)
    nlp = {"x": ca.vertcat(ca.vec(X), ca.vec(U), s), "f": objective, "g": ca.vertcat(*g),
           "p": ca.vertcat(x_trim, offset, pm, limit, speed_gain, stall)}
    solver = ca.nlpsol("recovery", "ipopt", nlp, {
        "ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-9,
        # Not expanded to SX: the mapped stage keeps the derivatives small (0.1 s to build, ~0.6 s
        # to solve at N = 150, against 27 s and 1.7 s expanded).
        "ipopt.max_iter": 1000, "error_on_fail": False,
    })
    n_eq = nx * (steps + 1)
    n_tilt = len(tilts) * (steps + 1)
    terminal = len(tilts) + len(rates)
    lbg = np.concatenate([np.zeros(n_eq), -np.ones(nu * steps), -np.ones(n_tilt),
                          np.zeros(terminal), -np.ones(n_envelope)])
    ubg = np.concatenate([np.zeros(n_eq), np.ones(nu * steps), np.ones(n_tilt),
                          np.zeros(terminal), np.ones(n_envelope)])
    return solver, lbg, ubg, n_eq, n_tilt


def recovery_margin(
    model: Model,
    x0: np.ndarray,
    *,
    horizon_s: float = 3.0,
    dt_s: float = 0.02,
    substeps: int = 1,
    fall_pitch_deg: float = 45.0,
    torque_limit_Nm: float | None = None,
    check_horizon: bool = False,
) -> RecoveryMargin:
    """The largest recoverable multiple of x0's offset from the static trim (module docstring).

    Parameters
    ----------
    model : Model
        The robot (its parameter values, slope and drive).
    x0 : numpy.ndarray
        Initial state.
    horizon_s, dt_s : float
        OCP horizon and control interval [s].
    substeps : int
        RK4 steps per control interval.
    fall_pitch_deg : float
        Bound on every tilt on the way [deg] (the closed loop's fall bound).
    torque_limit_Nm : float, optional
        The flat limit [N m]; default: the model's drive. A motor's envelope holds either way.
    check_horizon : bool
        Also solve with twice the horizon (``scale_double_horizon``).

    Returns
    -------
    RecoveryMargin

    Raises
    ------
    ValueError
        If the model has no static trim or the settings are not positive.
    """
    if not (horizon_s > 0 and dt_s > 0 and substeps >= 1 and 0 < fall_pitch_deg < 180):
        raise ValueError("recovery_margin: horizon_s, dt_s, substeps and fall_pitch_deg must be "
                         f"positive (fall below 180), got {horizon_s}, {dt_s}, {substeps}, "
                         f"{fall_pitch_deg}")
    trim = model.trim()
    if not trim.success:
        raise ValueError(f"recovery_margin: no balance to return to: {trim.message}")
    limit = model.drive.torque_limit_Nm if torque_limit_Nm is None else float(torque_limit_Nm)
    x0 = np.asarray(x0, float)
    offset = x0 - trim.x
    steps = int(round(horizon_s / dt_s))
    empty = (np.zeros((0, model.nu)), np.zeros((0, model.nx)))
    if np.max(np.abs(offset)) == 0.0:
        return RecoveryMargin(math.inf, True, "at balance", 0, horizon_s, dt_s, limit, *empty)
    envelope = drive_envelope(model)
    motor = envelope is not None
    solver, lbg, ubg, n_eq, n_tilt = _OCPS.get(
        (steps, dt_s, substeps, motor), lambda: _problem(model, steps, dt_s, substeps, motor),
        anchors=(model.f_smooth_p,))
    # (Without a motor the rows are absent; their parameters are set to anything finite.)
    gains = (envelope.speed_gain, envelope.bound_Nm) if motor else (np.zeros(model.nu),
                                                                    np.ones(model.nu))
    fall = math.radians(fall_pitch_deg)
    lbg, ubg = lbg.copy(), ubg.copy()
    tilt_rows = slice(n_eq + model.nu * steps, n_eq + model.nu * steps + n_tilt)
    lbg[tilt_rows], ubg[tilt_rows] = -fall, fall
    n_w = model.nx * (steps + 1) + model.nu * steps
    guess = np.concatenate([np.tile(trim.x, steps + 1), np.tile(trim.u, steps), [0.0]])
    with held_interrupts():  # IPOPT would end on a Ctrl-C as a failed solve
        sol = solver(x0=guess, p=np.concatenate([trim.x, offset, model.p, [limit], *gains]),
                     lbg=lbg, ubg=ubg, lbx=np.concatenate([np.full(n_w, -np.inf), [0.0]]),
                     ubx=np.concatenate([np.full(n_w, np.inf), [SCALE_MAX]]))
    stats = solver.stats()
    w = np.array(sol["x"]).ravel()
    ok = bool(stats.get("success", False))
    scale = float(w[-1]) if ok else 0.0
    states = w[: model.nx * (steps + 1)].reshape(steps + 1, model.nx)
    torques = w[model.nx * (steps + 1) : n_w].reshape(steps, model.nu)
    double = None
    if check_horizon:
        double = recovery_margin(model, x0, horizon_s=2 * horizon_s, dt_s=dt_s, substeps=substeps,
                                 fall_pitch_deg=fall_pitch_deg, torque_limit_Nm=limit).scale
    return RecoveryMargin(scale, ok and scale >= 1.0, str(stats.get("return_status")),
                          int(stats.get("iter_count", 0)), horizon_s, dt_s, limit, torques, states,
                          double)
