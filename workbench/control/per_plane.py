"""Planar designs on the 3-D robot: one planar LQR per tilt plane plus a yaw loop, mapped to the
three wheels through the torque map (what the thesis's "decoupled planes" design means on the
real robot)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.control.bryson import BrysonMaxima, bryson_weights
from workbench.control.lqr import LqrDesign, StateFeedback, augment_integral, design_lqr, lqr_gain
from workbench.models.base import Model
from workbench.models.planar import planar_model
from workbench.models.spatial import torque_map

__all__ = ["PerPlaneDesign", "design_per_plane"]


@dataclass(frozen=True)
class PerPlaneDesign(StateFeedback):
    """The 3-D gain assembled from planar designs: no single Riccati equation produced it.

    Attributes
    ----------
    planar : LqrDesign
        The planar integral LQR used in both tilt planes.
    yaw_gain : numpy.ndarray, shape (3,)
        Gain of the yaw loop on (ψz, ψ̇z, ∫ψz) in the planar-equivalent yaw torque.
    torque_map : numpy.ndarray, shape (3, 3)
        The map from wheel torques to planar-equivalent torques the gains were mapped through.

    ``K`` (see :class:`StateFeedback`) is the wheel-torque gain on the 3-D augmented state and
    ``poles_s`` the 3-D closed loop's at upright.
    """

    planar: LqrDesign
    yaw_gain: np.ndarray
    torque_map: np.ndarray

# Which 3-D states each planar state stands for, per plane (the yz plane mirrors the xz plane:
# θx and ψx carry the planar θ and ψ with the same signs, see workbench.models.spatial).
_PLANES = {
    "xz": (("theta_y", "psi_y", "theta_y_dot", "psi_y_dot", "theta_y_int"), 1),
    "yz": (("theta_x", "psi_x", "theta_x_dot", "psi_x_dot", "theta_x_int"), 0),
}
_YAW = ("psi_z", "psi_z_dot", "psi_z_int")


def design_per_plane(spatial: Model, maxima: BrysonMaxima | None = None) -> PerPlaneDesign:
    """Planar integral LQR (Bryson ``maxima``) in both tilt planes, an LQR yaw loop, wheels by M⁻¹.

    The planar design is made on the planar model with the same parameters; the yaw loop on the
    3-D model's yaw block at upright.

    Returns
    -------
    PerPlaneDesign
        The wheel-torque gain on the 3-D augmented state and its closed loop at upright.
    """
    maxima = BrysonMaxima() if maxima is None else maxima
    if spatial.name != "spatial":
        raise ValueError("design_per_plane: needs the spatial model")
    planar = planar_model(spatial.params, slope=spatial.slope_rad)
    Qp, Rp = bryson_weights(planar, maxima, integral=True)
    planar_design = design_lqr(planar, Q=Qp, R=Rp, integral=True)
    trim = spatial.trim()
    if not trim.success:
        raise ValueError(f"design_per_plane: {trim.message}")
    A, B = spatial.linearize(trim.x, trim.u)
    C_int = np.array(spatial.integral_outputs, dtype=float)
    A_aug, B_aug = augment_integral(A, B, C_int)
    names = spatial.state_names + spatial.integral_names
    index = {name: i for i, name in enumerate(names)}
    M = torque_map(spatial.params)
    B_eq = B_aug @ np.linalg.inv(M)
    K_eq = np.zeros((3, len(names)))
    for states, row in _PLANES.values():
        for gain, state in zip(planar_design.K[0], states):
            K_eq[row, index[state]] = gain
    yaw = [index[s] for s in _YAW]
    Q_yaw = np.diag([1 / maxima.si_value(f) ** 2 for f in ("yaw_deg", "yaw_rate_deg_s", "yaw_int_deg_times_s")])
    R_yaw = np.array([[1 / maxima.torque_Nm**2]])
    K_yaw, _ = lqr_gain(A_aug[np.ix_(yaw, yaw)], B_eq[yaw][:, [2]], Q_yaw, R_yaw)
    K_eq[2, yaw] = K_yaw[0]
    K = np.linalg.solve(M, K_eq)
    poles = np.sort_complex(np.linalg.eigvals(A_aug - B_aug @ K))
    return PerPlaneDesign(
        K=K, poles_s=poles, A=A_aug, B=B_aug, state_names=names, integral=True, dt_s=None,
        trim=trim, C_int=C_int, planar=planar_design, yaw_gain=K_yaw[0], torque_map=M,
    )
