"""How far the 3-D linearization is from three decoupled subsystems (xz, yz, yaw)."""

from __future__ import annotations

import numpy as np

from workbench.models.base import Model
from workbench.models.spatial import torque_map

__all__ = ["SUBSYSTEMS", "coupling_report"]

# Planar subsystems of the 3-D state and the planar-equivalent input that drives each.
SUBSYSTEMS = {
    "xz": (("theta_y", "psi_y", "theta_y_dot", "psi_y_dot"), 1),
    "yz": (("theta_x", "psi_x", "theta_x_dot", "psi_x_dot"), 0),
    "yaw": (("psi_z", "psi_z_dot"), 2),
}


def coupling_report(model: Model, A: np.ndarray, B: np.ndarray) -> dict:
    """Norms of the off-diagonal blocks of A and B relative to the diagonal ones.

    B is first expressed in the planar-equivalent inputs (u_yz, u_xz, u_yaw) through the
    torque map, so each subsystem has one input of its own. For blocks i ≠ j the ratio is
    ‖X_ij‖_F / ‖X_ii‖_F: the coupling from subsystem j into subsystem i relative to i's own
    dynamics (for A) or own input (for B).

    Returns
    -------
    dict
        ``{"A": {"xz<-yz": ratio, ...}, "B": {...}, "max_ratio": float}``.
    """
    B_eq = B @ np.linalg.inv(torque_map(model.params))
    index = {name: [model.index(s) for s in states] for name, (states, _) in SUBSYSTEMS.items()}
    out: dict = {"A": {}, "B": {}}
    for i, rows in index.items():
        own_a = np.linalg.norm(A[np.ix_(rows, rows)])
        own_b = np.linalg.norm(B_eq[rows, SUBSYSTEMS[i][1]])
        for j, cols in index.items():
            if i == j:
                continue
            out["A"][f"{i}<-{j}"] = float(np.linalg.norm(A[np.ix_(rows, cols)]) / own_a) if own_a else float("inf")
            out["B"][f"{i}<-{j}"] = float(np.linalg.norm(B_eq[rows, SUBSYSTEMS[j][1]]) / own_b) if own_b else float("inf")
    out["max_ratio"] = max(max(out["A"].values()), max(out["B"].values()))
    return out
