"""Where the linearization is trusted: bounds on the tilt and its rate, gridded into vertices.

An LMI on the linearization at the equilibrium says nothing about the nonlinear robot far from
it. :class:`TrustRegion` makes the saturation analysis (and any polytope built with it) cover a
neighbourhood instead: the Jacobians of the nonlinear dynamics are evaluated on a grid of operating
points (tilt, tilt rate, drive torque) inside the bounds, and those Jacobians become extra vertices
of the polytope. By the mean-value theorem,

    f(x*+δx, u*+δu) − f(x*, u*) = [∫₀¹ J(x* + sδx, u* + sδu) ds] · (δx, δu),

so while a trajectory stays where |tilt| ≤ tilt bound, |tilt rate| ≤ rate bound and |u| ≤ the
torque limit, its dynamics are a convex combination of Jacobians of that region — of the gridded
Jacobians up to the gridding error, which :func:`~workbench.robust.polytope.coverage` measures. The
ellipsoid that is certified is then constrained to lie inside the bounds, so the trajectories it
contains never leave them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.models.base import Model
from workbench.params import real_number
from workbench.robust.records import jsonable

__all__ = ["TrustRegion", "jacobian_states", "rate_name"]


@dataclass(frozen=True)
class TrustRegion:
    """Bounds of the region in which the linearization family is used.

    Parameters
    ----------
    tilt_deg : float
        Largest |tilt| (every tilt state of the model, planar: ψ) from the equilibrium [deg].
    tilt_rate_deg_s : float
        Largest |tilt rate| [deg/s].
    grid_points : int
        Grid values per bounded quantity (tilt, tilt rate, torque), ≥ 2; 3 gives −b, 0, +b.
    """

    tilt_deg: float = 10.0
    tilt_rate_deg_s: float = 120.0
    grid_points: int = 3

    def __post_init__(self) -> None:
        for name in ("tilt_deg", "tilt_rate_deg_s"):
            value = real_number("trust", name, getattr(self, name))
            if not value > 0:
                raise ValueError(f"trust.{name}: must be > 0, got {value!r}")
            object.__setattr__(self, name, value)
        if not (isinstance(self.grid_points, int) and self.grid_points >= 2):
            raise ValueError(f"trust.grid_points: must be an integer >= 2, got {self.grid_points!r}")

    def state_bounds(self, model: Model) -> dict[str, float]:
        """Bound per bounded state name, SI (rad, rad/s)."""
        out = {}
        for tilt in model.tilt_states:
            out[tilt] = math.radians(self.tilt_deg)
            out[rate_name(model, tilt)] = math.radians(self.tilt_rate_deg_s)
        return out

    def to_dict(self) -> dict:
        """JSON-able description."""
        return jsonable({"tilt_deg": self.tilt_deg, "tilt_rate_deg_s": self.tilt_rate_deg_s,
                         "grid_points": self.grid_points})


def rate_name(model: Model, state: str) -> str:
    """The rate state of a position state (``psi`` → ``psi_dot``).

    Raises
    ------
    ValueError
        If the model has no such state.
    """
    name = f"{state}_dot"
    if name not in model.state_names:
        raise ValueError(f"model {model.name!r} has no rate state {name!r} for {state!r}")
    return name


def jacobian_states(model: Model, samples: int = 5, seed: int = 0) -> tuple[str, ...]:
    """States the Jacobians (A, B) of the model's rolling dynamics depend on, at its parameters.

    A trust region bounds only the tilts and their rates; a model whose Jacobians depend on
    other states (e.g. rolling resistance through the ball rate) cannot be covered by it. The
    test is numerical — the derivative of the Jacobian entries with respect to each state at a
    few random states (tilts within ±30°, rates within ±2 rad/s, torques within ±30 N m) — because
    the symbolic expressions keep terms that vanish at the model's values (ball angle terms
    multiplied by ∂M/∂θ = 0, say).
    """
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    A, B = model.jacobian_p(x, u, ca.DM(model.p))
    entries = ca.vertcat(ca.vec(A), ca.vec(B))
    derivative = ca.Function("d_jacobian", [x, u], [ca.jacobian(entries, x)])
    rng = np.random.default_rng(seed)
    scale = np.array([0.5 if name in model.tilt_states else 2.0 for name in model.state_names])
    largest = np.zeros(model.nx)
    for _ in range(samples):
        x0 = scale * rng.uniform(-1, 1, model.nx)
        u0 = 30.0 * rng.uniform(-1, 1, model.nu)
        d = np.abs(np.array(derivative(x0, u0)))
        largest = np.maximum(largest, d.max(axis=0))
    tol = 1e-9 * max(1.0, float(largest.max()))
    return tuple(name for i, name in enumerate(model.state_names) if largest[i] > tol)
