"""The one classical Runge–Kutta step of the workbench, and its exact chain-rule sensitivities.

Plant simulation, open-loop roll-outs and the MPC's prediction all step through :func:`rk4`, so
the three can never disagree about what one step of the model is.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["rk4", "rk4_combine", "rk4_combine_function", "rk4_sensitivity", "rk4_step"]


def rk4(ode, x, h: float):
    """One classical Runge–Kutta step of ``ẋ = ode(x, τ)`` over [0, h] (τ: time into the step).

    Parameters
    ----------
    ode : callable
        ``(state, tau) -> state derivative``, on CasADi expressions or numpy arrays.
    x : casadi.SX, casadi.MX or numpy.ndarray
        State at the start of the step.
    h : float
        Step [s].

    Returns
    -------
    The state after the step, of the type of ``x``.
    """
    k1 = ode(x, 0.0)
    k2 = ode(x + 0.5 * h * k1, 0.5 * h)
    k3 = ode(x + 0.5 * h * k2, 0.5 * h)
    k4 = ode(x + h * k3, h)
    return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_sensitivity(ode_jac, x, h: float, combine=None):
    """The RK4 step of :func:`rk4` and its exact Jacobians, by the chain rule through the stages.

    ``ode_jac(x, τ)`` returns ``(ẋ, ∂ẋ/∂x, ∂ẋ/∂u)`` for ``ẋ = g(x, u, τ)`` with u held over the
    step. Differentiating the four stages explicitly costs four continuous Jacobians plus small
    matrix products; handing the whole step to algorithmic differentiation instead builds the
    derivative of each stage through every later stage (2.5× the expression on the 3-D model).

    Parameters
    ----------
    combine : callable, optional
        ``combine(x, stages)`` in place of :func:`rk4_combine` (e.g. the same formulas as one
        compiled SX function, :func:`rk4_combine_function`), with ``stages`` the four
        ``(k_i, A_i, B_i)``.

    Returns
    -------
    x_next, A, B
        ``x(h)`` and ``∂x(h)/∂x(0)``, ``∂x(h)/∂u``; exact for the discrete RK4 map.
    """
    k1, A1, B1 = ode_jac(x, 0.0)
    k2, A2, B2 = ode_jac(x + 0.5 * h * k1, 0.5 * h)
    k3, A3, B3 = ode_jac(x + 0.5 * h * k2, 0.5 * h)
    k4, A4, B4 = ode_jac(x + h * k3, h)
    stages = [(k1, A1, B1), (k2, A2, B2), (k3, A3, B3), (k4, A4, B4)]
    if combine is None:
        return rk4_combine(x, stages, h)
    return combine(x, stages)


def rk4_combine(x, stages, h: float):
    """x(h), ∂x(h)/∂x(0) and ∂x(h)/∂u of one RK4 step from its four stages' (k_i, A_i, B_i),
    each A_i, B_i the continuous Jacobians at stage i's state (see :func:`rk4_sensitivity`)."""
    n = x.shape[0]
    eye = ca.DM.eye(n)
    (k1, A1, B1), (k2, A2, B2), (k3, A3, B3), (k4, A4, B4) = stages
    S2x = A2 @ (eye + 0.5 * h * A1)
    S2u = A2 @ (0.5 * h * B1) + B2
    S3x = A3 @ (eye + 0.5 * h * S2x)
    S3u = A3 @ (0.5 * h * S2u) + B3
    S4x = A4 @ (eye + h * S3x)
    S4u = A4 @ (h * S3u) + B4
    x_next = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    A = eye + h / 6.0 * (A1 + 2 * S2x + 2 * S3x + S4x)
    B = h / 6.0 * (B1 + 2 * S2u + 2 * S3u + S4u)
    return x_next, A, B


def rk4_combine_function(n: int, k_sparsity: ca.Sparsity, A_sparsity: ca.Sparsity,
                         B_sparsity: ca.Sparsity, h: float) -> ca.Function:
    """:func:`rk4_combine` as one SX Function ``(x, k1, A1, B1, ..., k4, A4, B4) -> (x_next, A,
    B)`` for stage outputs of the given sparsity patterns.

    In an MX graph a matrix product is a general sparse product (with index work, and a transpose
    of its first factor); as SX the products keep only the structural nonzeros' operations,
    unrolled: on the 3-D model this is a third of the cost of an MX stage linearization.
    """
    x = ca.SX.sym("x", n)
    ins, stages = [x], []
    for i in range(1, 5):
        k = ca.SX.sym(f"k{i}", k_sparsity)
        A = ca.SX.sym(f"A{i}", A_sparsity)
        B = ca.SX.sym(f"B{i}", B_sparsity)
        ins += [k, A, B]
        stages.append((k, A, B))
    return ca.Function("rk4_combine", ins, list(rk4_combine(x, stages, h)))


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
