"""Open-loop roll-outs of a model under a given input sequence (RK4, one compiled call)."""

from __future__ import annotations

import casadi as ca
import numpy as np

from workbench.models.base import Model
from workbench.numerics.rk4 import rk4_step

__all__ = ["open_loop"]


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
