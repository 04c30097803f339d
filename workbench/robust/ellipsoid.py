"""Reading an ellipsoid {x : xᵀ P x ≤ 1} state by state."""

from __future__ import annotations

import numpy as np

__all__ = ["axis_limits", "extents", "contains"]


def axis_limits(P: np.ndarray, names: tuple[str, ...]) -> dict[str, float]:
    """Largest |x_i| with every other state zero inside the ellipsoid: 1/√P_ii (SI units).

    This is the "largest initial tilt" reading: x = ψ0 e_ψ is inside iff |ψ0| ≤ 1/√P_ψψ.
    NaN where P_ii ≤ 0 (P not positive definite: no ellipsoid).
    """
    return {name: float(1.0 / np.sqrt(P[i, i])) if P[i, i] > 0 else float("nan")
            for i, name in enumerate(names)}


def extents(P: np.ndarray, names: tuple[str, ...]) -> dict[str, float]:
    """Largest |x_i| anywhere in the ellipsoid: √((P⁻¹)_ii) (SI units); NaN where undefined."""
    shape = np.linalg.inv(0.5 * (P + P.T))
    return {name: float(np.sqrt(shape[i, i])) if shape[i, i] > 0 else float("nan")
            for i, name in enumerate(names)}


def contains(P: np.ndarray, x: np.ndarray) -> bool:
    """Whether xᵀ P x ≤ 1."""
    x = np.asarray(x, float)
    return bool(x @ P @ x <= 1.0)
