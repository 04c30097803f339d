"""Fixed-step integration of model dynamics, compiled with CasADi."""

from __future__ import annotations

import casadi as ca
import numpy as np

from workbench.models.base import Model

__all__ = ["rk4", "rk4_step", "open_loop"]


def rk4(ode, x, h: float):
    """One classical Runge–Kutta step of ``ẋ = ode(x, τ)`` over [0, h] (τ: time into the step).

    The one RK4 of the workbench: plant simulation, open-loop roll-outs and the MPC's
    prediction all step through it.
    """
    k1 = ode(x, 0.0)
    k2 = ode(x + 0.5 * h * k1, 0.5 * h)
    k3 = ode(x + 0.5 * h * k2, 0.5 * h)
    k4 = ode(x + h * k3, h)
    return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_step(f_p: ca.Function, dt_s: float) -> ca.Function:
    """One classical Runge–Kutta step of ``xdot = f_p(x, u, p)`` with u held constant.

    Parameters
    ----------
    f_p : casadi.Function
        ``(x, u, p) -> xdot``.
    dt_s : float
        Step [s].

    Returns
    -------
    casadi.Function
        ``(x, u, p) -> x_next``.
    """
    if not dt_s > 0:
        raise ValueError(f"dt_s: must be > 0, got {dt_s!r}")
    x = ca.MX.sym("x", f_p.size1_in(0))
    u = ca.MX.sym("u", f_p.size1_in(1))
    p = ca.MX.sym("p", f_p.size1_in(2))
    x_next = rk4(lambda state, tau: f_p(state, u, p), x, dt_s)
    return ca.Function("rk4_step", [x, u, p], [x_next], ["x", "u", "p"], ["x_next"])


def open_loop(model: Model, x0, inputs, dt_s: float) -> np.ndarray:
    """Integrate the model under a given input sequence with RK4 (one compiled call).

    Parameters
    ----------
    model : Model
        The model; its ``f_p`` (simulation friction form) and ``p`` are used.
    x0 : array_like, shape (nx,)
        Initial state.
    inputs : array_like, shape (N, nu)
        Input held over each step [N m].
    dt_s : float
        Step [s].

    Returns
    -------
    numpy.ndarray, shape (N + 1, nx)
        States at t = 0, dt, ..., N dt.
    """
    inputs = np.atleast_2d(np.asarray(inputs, dtype=float))
    if inputs.shape[1] != model.nu and inputs.shape[0] == model.nu:
        inputs = inputs.T
    step = rk4_step(model.f_p, dt_s)
    x = ca.MX.sym("x", model.nx)
    u = ca.MX.sym("u", model.nu)
    p = ca.MX.sym("p", len(model.p))
    # mapaccum wants (state, input) -> state; the parameters ride along as a non-accumulated input.
    stepper = ca.Function("stepper", [x, u, p], [step(x, u, p)])
    roll = stepper.mapaccum("roll", inputs.shape[0], [0], [0])
    states = np.array(roll(np.asarray(x0, float), inputs.T, ca.repmat(model.p, 1, inputs.shape[0])))
    return np.vstack([np.asarray(x0, float), states.T])
