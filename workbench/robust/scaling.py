"""Diagonal state and input scaling that makes the LMIs well conditioned.

The ballbot's states differ by orders of magnitude in SI units (a body pitch of 10° is 0.17 rad, a
ball angle error of 1 rad is nothing remarkable; torques are tens of N m), and an LMI solver's
tolerances are absolute. Every LMI of :mod:`workbench.robust` is therefore posed in scaled
coordinates x̃ = T⁻¹ x, ũ = u / u_s, with T and u_s the Bryson maxima of the thesis design
(1 rad, 10°, 1 rad/s, 20°/s, 1 rad·s; 30 N m): a scaled unit is "as large as the design tolerates".
Quadratic forms and gains are converted back to SI before they are reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.control.bryson import BrysonMaxima, bryson_weights
from workbench.models.base import Model
from workbench.robust.records import jsonable

__all__ = ["StateScaling", "bryson_scaling"]


@dataclass(frozen=True)
class StateScaling:
    """x = T x̃, u = U ũ with T = diag(state), U = diag(input).

    Parameters
    ----------
    state_names : tuple of str
        (Augmented) state order.
    state : tuple of float
        SI size of one scaled unit per state (rad, rad/s, rad·s).
    input : tuple of float
        SI size of one scaled unit per input [N m].
    """

    state_names: tuple[str, ...]
    state: tuple[float, ...]
    input: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.state_names) != len(self.state):
            raise ValueError("scaling: one state scale per state name")
        for value in tuple(self.state) + tuple(self.input):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"scaling: every scale must be finite and > 0, got {value!r}")
        object.__setattr__(self, "state_names", tuple(self.state_names))
        object.__setattr__(self, "state", tuple(float(v) for v in self.state))
        object.__setattr__(self, "input", tuple(float(v) for v in self.input))

    @property
    def T(self) -> np.ndarray:
        """diag(state)."""
        return np.diag(self.state)

    @property
    def U(self) -> np.ndarray:
        """diag(input)."""
        return np.diag(self.input)

    def system(self, A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ã = T⁻¹ A T, B̃ = T⁻¹ B U (works on stacks of matrices, shape (..., n, n))."""
        t = np.asarray(self.state)
        u = np.asarray(self.input)
        return A * t[None, :] / t[:, None], B * u[None, :] / t[:, None]

    def gain_to_scaled(self, K: np.ndarray) -> np.ndarray:
        """K̃ = U⁻¹ K T (u = −K x ⇔ ũ = −K̃ x̃)."""
        return np.asarray(K) * np.asarray(self.state)[None, :] / np.asarray(self.input)[:, None]

    def gain_from_scaled(self, K_scaled: np.ndarray) -> np.ndarray:
        """K = U K̃ T⁻¹."""
        return (np.asarray(K_scaled) * np.asarray(self.input)[:, None]
                / np.asarray(self.state)[None, :])

    def form_from_scaled(self, P_scaled: np.ndarray) -> np.ndarray:
        """Quadratic form in SI: x̃ᵀ P̃ x̃ = xᵀ (T⁻¹ P̃ T⁻¹) x."""
        t = np.asarray(self.state)
        return np.asarray(P_scaled) / np.outer(t, t)

    def shape_from_scaled(self, Q_scaled: np.ndarray) -> np.ndarray:
        """Ellipsoid shape matrix (the inverse form) in SI: T Q̃ T."""
        t = np.asarray(self.state)
        return np.asarray(Q_scaled) * np.outer(t, t)

    def to_dict(self) -> dict:
        """JSON-able description."""
        return jsonable({"state_names": self.state_names, "state": self.state,
                         "input": self.input})


def bryson_scaling(
    model: Model, maxima: BrysonMaxima | None = None, *, integral: bool = True
) -> StateScaling:
    """Scaling by Bryson maxima (default: the thesis's, :class:`BrysonMaxima`).

    Raises
    ------
    ValueError
        If a state of the model has no Bryson maximum.
    """
    Q, R = bryson_weights(model, maxima, integral=integral)
    names = model.state_names + (model.integral_names if integral else ())
    return StateScaling(names, tuple(1.0 / np.sqrt(np.diag(Q))), tuple(1.0 / np.sqrt(np.diag(R))))
