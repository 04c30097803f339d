"""The drive between a controller's command and the torque on the robot, in the closed loop.

Without a motor (``Drive.motor`` None) every input is clipped at the flat torque limit. With a
motor (:class:`workbench.params.Motor`), at every plant step (``sim.dt_s``) each input's command
becomes a current command i_cmd = u / (c n η k_t) (c the model's input gearing, see
``Model.input_gearing_p``) and the current the drive delivers is

* without inductance: i_cmd clipped to the current limit and to the voltage left after the
  back-EMF at the motor speed of the step's start, ``workbench.params.current_bounds``;
* with inductance L: the state of a first-order current loop, di/dt = ω_c (i_ref − i) with
  i_ref = i_cmd within ±i_max, unless that rate needs more than the supply voltage, when
  di/dt = (±V − R i − k_t ω_m)/L (the RL circuit at full voltage). Each regime is a linear ODE
  in i and is integrated exactly over the step (exponential update, stable however stiff), with
  the regime picked at the step's start (at full voltage, until the current reaches its
  reference; from then on the loop holds it).

The torque on the robot is c n η k_t times the current: held over the step without inductance,
with it along the exact current path at the RK4 stage times where the step resolves the current
loop (rate·h ≤ 1), else the step's mean current; ``u`` reports the period's mean. What the drive
records per step — peak current and motor speed, the time the voltage bound was the binding one,
and the energy drawn from the supply, ∫ max(0, V_a i) dt summed over the drives (regeneration is
not credited: a supply that cannot take current back is the conservative case) — is summed into
each controller period (:class:`DriveLog`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.models.base import Model
from workbench.numerics.rk4 import rk4
from workbench.params import MOTOR_VECTOR, Drive, Motor, current_bounds
from workbench.sim.timing import plant_steps

__all__ = ["DriveLog", "DriveKind", "drive_kind", "drive_vector", "drive_vector_size", "plant_period", "current_update",
           "with_motor", "input_torque_bounds", "integrate_period"]



@dataclass(frozen=True)
class DriveLog:
    """What the motors did in each controller period of a run.

    Attributes
    ----------
    current_peak_A : numpy.ndarray, shape (N, nu)
        Largest |current| of each motor in the period [A].
    speed_peak_rad_s : numpy.ndarray, shape (N, nu)
        Largest |motor speed| (after the gear) in the period [rad/s].
    voltage_limited_fraction : numpy.ndarray, shape (N,)
        Fraction of the period during which the supply voltage bound was the binding limit of
        at least one drive [-].
    supply_energy_J : numpy.ndarray, shape (N,)
        Energy drawn from the supply in the period, all drives [J].
    """

    current_peak_A: np.ndarray
    speed_peak_rad_s: np.ndarray
    voltage_limited_fraction: np.ndarray
    supply_energy_J: np.ndarray

    @classmethod
    def from_columns(cls, log: np.ndarray, nu: int) -> "DriveLog":
        """From the loop's per-period log, shape (N, 2 nu + 2)."""
        return cls(log[:, :nu], log[:, nu:2 * nu], log[:, 2 * nu], log[:, 2 * nu + 1])


@dataclass(frozen=True)
class DriveKind:
    """The compiled structure a drive needs: a motor or not, with electrical dynamics or not."""

    motor: bool
    inductive: bool  # the motor currents are states


def drive_kind(drive: Drive) -> DriveKind:
    """The structure of a drive (part of a compiled loop's key)."""
    motor = drive.motor
    return DriveKind(motor is not None, motor is not None and motor.inductance_H > 0)


def drive_vector_size(kind: DriveKind) -> int:
    """Length of :func:`drive_vector` for a drive of this kind."""
    return len(MOTOR_VECTOR) if kind.motor else 1


def drive_vector(drive: Drive) -> np.ndarray:
    """The numbers of a drive a compiled loop takes: (flat limit,) or the motor's vector."""
    if drive.motor is None:
        return np.array([drive.torque_limit_Nm])
    return np.array(drive.motor.vector())


def with_motor(model: Model, motor: Motor) -> Model:
    """The model driven by this motor on every input.

    The rotor's reflected inertia n² J_r is added to ``wheel_inertia`` (the model's wheel
    inertia is the wheel's own), and the flat torque limit becomes the envelope's standstill
    peak at the input, min_i |c_i| n η k_t min(i_max, V/R) — the bound the MPC and the tuner
    keep while the loop saturates on the envelope.

    Raises
    ------
    ValueError
        If the model already has a motor (its inertia would be added twice).
    """
    if model.drive.motor is not None:
        raise ValueError("drive: this model already has a motor")
    params = model.params.replace(
        wheel_inertia=model.params.wheel_inertia + motor.reflected_inertia_kgm2)
    equipped = model.with_values(params)
    peak = float(np.min(np.abs(equipped.input_gearing()))) * motor.peak_torque_Nm
    return equipped.with_values(drive=Drive(torque_limit_Nm=peak, motor=motor))


def input_torque_bounds(model: Model, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) input torques the model's drives can apply at state x [N m], shape (nu,)
    each (the flat limit without a motor)."""
    motor = model.drive.motor
    if motor is None:
        limit = np.full(model.nu, model.drive.torque_limit_Nm)
        return -limit, limit
    c = model.input_gearing()
    wheel_speed = c * np.array(model.drive_rate_p(np.asarray(x, float), model.p)).ravel()
    lo, hi = motor.wheel_torque_bounds(wheel_speed)
    a, b = c * lo, c * hi  # c < 0 flips the bounds
    return np.minimum(a, b), np.maximum(a, b)


def current_update(values, i0, i_cmd, motor_speed, h, module=ca):
    """One plant step of the inductive current loop (see the module docstring).

    Parameters
    ----------
    values : sequence
        The motor's numbers, :data:`workbench.params.MOTOR_VECTOR` order.
    i0, i_cmd, motor_speed : float or casadi expression
        Current at the step's start [A], commanded current [A], motor speed [rad/s].
    h : float
        Step length [s].
    module : casadi or numpy
        Which functions to use (``numpy`` for plain numbers).

    Returns
    -------
    i1, i_mean, voltage_limited, current_at
        Current at the step's end and its mean over the step [A], the fraction of the step
        during which the voltage bound decided the current, and ``current_at(tau)``, the current
        τ into the step [A].
    """
    k_t, R, i_max, V = values[0], values[1], values[2], values[3]
    L, omega_c = values[6], 2 * np.pi * values[7]
    where = module.if_else if module is ca else np.where
    fmin, fmax = (ca.fmin, ca.fmax) if module is ca else (np.minimum, np.maximum)
    i_ref = fmin(fmax(i_cmd, -i_max), i_max)
    wanted = omega_c * (i_ref - i0)
    top = (V - R * i0 - k_t * motor_speed) / L
    bottom = (-V - R * i0 - k_t * motor_speed) / L
    high, low = wanted > top, wanted < bottom
    either = ca.logic_or(high, low) if module is ca else (high | low)
    target = where(high, (V - k_t * motor_speed) / R,
                   where(low, (-V - k_t * motor_speed) / R, i_ref))
    rate = where(either, R / L, omega_c)
    # At full voltage the current may reach i_ref inside the step (i0 → i_ref → target in that
    # order); from then on the current loop holds it there. t_hit is when it gets there.
    crosses = ca.logic_and(either, (i_ref - i0) * (target - i_ref) > 0) if module is ca else \
        either & ((i_ref - i0) * (target - i_ref) > 0)
    ratio = (target - i0) / where(crosses, target - i_ref, 1.0)
    t_hit = where(crosses, module.log(fmax(ratio, 1.0)) / rate, h)
    t_run = fmin(t_hit, h)  # time on the exponential
    decay = module.exp(-rate * t_run)
    i_exp = target + (i0 - target) * decay
    i1 = where(t_hit < h, i_ref, i_exp)
    area = target * t_run + (i0 - target) * (1 - decay) / rate + (h - t_run) * i_ref
    mean = area / h
    limited = where(either, t_run / h, 0.0)

    resolved = rate * h <= 1.0

    def current_at(tau):
        """The current the mechanics sees τ into the step: the exact path where the step
        resolves it (rate·h ≤ 1), else the step's mean (the transient is over almost at once,
        and RK4's samples at 0, h/2, h would weigh its start far too much)."""
        path = where(tau <= t_hit, target + (i0 - target) * module.exp(-rate * tau), i_ref)
        return where(resolved, path, mean)

    return i1, mean, limited, current_at


def plant_period(model: Model, n_sub: int, dt_s: float, fraction_s: float,
                 kind: DriveKind) -> ca.Function:
    """One controller period of plant and drive.

    ``(x, e, u_early, u_late, w, p, d) -> (x_next, e_next, u_mean, log)``: e the motor currents
    (empty without inductance), u_early the command applied before the delay remainder δ and
    u_late after it (:func:`workbench.sim.timing.plant_steps`), d :func:`drive_vector`, u_mean
    the period's mean torque on the robot, log the period's :class:`DriveLog` entries (zeros
    without a motor).
    """
    nx, nu = model.nx, model.nu
    ne = nu if kind.inductive else 0
    x = ca.MX.sym("x", nx)
    e = ca.MX.sym("e", ne)
    u_early = ca.MX.sym("u_early", nu)
    u_late = ca.MX.sym("u_late", nu)
    w = ca.MX.sym("w", model.nw)
    p = ca.MX.sym("p", len(model.p))
    d = ca.MX.sym("d", drive_vector_size(kind))
    x_next, e_next, u_mean, log, _ = integrate_period(
        model, kind, plant_steps(n_sub, dt_s, fraction_s), x, e, u_early, u_late, w, p, d)
    return ca.Function("plant_period", [x, e, u_early, u_late, w, p, d],
                       [x_next, e_next, u_mean, log],
                       ["x", "e", "u_early", "u_late", "w", "p", "d"],
                       ["x_next", "e_next", "u_mean", "log"])


def integrate_period(model: Model, kind: DriveKind, steps, x, e, u_early, u_late, w, p, d,
                     on_step=None, carry=None):
    """The symbolic plant and drive over one period's steps (see :func:`plant_period`).

    ``on_step(index, t_end, x, u_applied, u_command, carry) -> carry`` is called after each step
    (sensors sample there); returns ``(x, e, u_mean, log, carry)``.
    """
    nu = model.nu
    step = _drive_step(model, kind)
    xk, ek = x, e
    total_u = 0
    peak_i = ca.MX.zeros(nu)
    peak_w = ca.MX.zeros(nu)
    limited = 0
    energy = 0
    period = sum(h for h, _ in steps)
    t = 0.0
    for index, (h, early) in enumerate(steps):
        command = u_early if early else u_late
        xk, ek, u_applied, i_peak, speed, vlim, joules = step(xk, ek, command, w, p, d, h)
        t += h
        total_u = total_u + h * u_applied
        peak_i = ca.fmax(peak_i, i_peak)
        peak_w = ca.fmax(peak_w, speed)
        limited += h * vlim
        energy += joules
        if on_step is not None:
            carry = on_step(index, t, xk, u_applied, command, carry)
    log = ca.vertcat(peak_i, peak_w, limited / period, energy)
    return xk, ek, total_u / period, log, carry


def _drive_step(model: Model, kind: DriveKind) -> ca.Function:
    """One plant step of length h: the drive's torque, then RK4 with it held."""
    nx, nu = model.nx, model.nu
    ne = nu if kind.inductive else 0
    x = ca.SX.sym("x", nx)
    e = ca.SX.sym("e", ne)
    u_cmd = ca.SX.sym("u", nu)
    w = ca.SX.sym("w", model.nw)
    p = ca.SX.sym("p", len(model.p))
    d = ca.SX.sym("d", drive_vector_size(kind))
    h = ca.SX.sym("h")
    zeros = ca.SX.zeros(nu)
    if not kind.motor:
        u = ca.fmin(ca.fmax(u_cmd, -d[0]), d[0])
        e_next, i_peak, speed, vlim, joules = e, zeros, zeros, 0, 0
    else:
        gearing = model.input_gearing_p(p)
        per_amp = gearing * d[4] * d[5] * d[0]  # input torque per ampere, c n η k_t
        motor_speed = d[4] * gearing * model.drive_rate_p(x, p)
        i_cmd = u_cmd / per_amp
        if kind.inductive:
            i_end, i_mean, limited, current_at = current_update(d, e, i_cmd, motor_speed, h)
            e_next = i_end
            i_peak = ca.fmax(ca.fabs(e), ca.fabs(i_end))
            # V_a i = R i² + L i di/dt + k_t ω i, with the step's mean current.
            power = d[1] * i_mean ** 2 + d[0] * motor_speed * i_mean
            joules = ca.sum1(ca.fmax(0, power * h + d[6] * (i_end ** 2 - e ** 2) / 2))
        else:
            lo, hi = current_bounds(d, motor_speed, ca.fmin, ca.fmax)
            i_mean = ca.fmin(ca.fmax(i_cmd, lo), hi)
            v_lo = (-d[3] - d[0] * motor_speed) / d[1]
            v_hi = (d[3] - d[0] * motor_speed) / d[1]
            # The voltage bound is the binding one when the command is beyond it and it lies
            # inside the current limit.
            limited = ca.logic_or(ca.logic_and(i_cmd > v_hi, v_hi < d[2]),
                                  ca.logic_and(i_cmd < v_lo, v_lo > -d[2]))
            e_next = e
            i_peak = ca.fabs(i_mean)
            power = d[1] * i_mean ** 2 + d[0] * motor_speed * i_mean
            joules = ca.sum1(ca.fmax(0, power)) * h
        u = per_amp * i_mean
        if kind.inductive:
            # RK4 sees the current path at its stage times (see current_update).
            x_next = rk4(lambda state, tau: model.f_w_p(state, per_amp * current_at(tau), w, p),
                         x, h)
        speed = ca.fabs(motor_speed)
        # Inductive: the longest voltage-limited share of the step among the drives.
        vlim = ca.mmax(limited) if kind.inductive else ca.if_else(ca.sum1(limited) > 0, 1, 0)
    if not kind.inductive:
        x_next = rk4(lambda state, tau: model.f_w_p(state, u, w, p), x, h)
    return ca.Function("drive_step", [x, e, u_cmd, w, p, d, h],
                       [x_next, e_next, u, i_peak, speed, vlim, joules])
