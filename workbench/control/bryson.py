"""Bryson's rule: LQR weights from the largest acceptable value of each state and input.

Q_ii = 1 / e_i,max², R_ii = 1 / u_i,max² (thesis 5.4, Bryson & Ho).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from workbench.control.lqr import INTEGRAL_STATE
from workbench.models.base import Model
from workbench.params import real_number, replace_known

__all__ = ["BrysonMaxima", "bryson_weights", "bryson_field_names"]

# Which maximum weighs which state. In relative coordinates the encoder angle φ = θ − ψ takes the
# ball-angle maximum; in 3-D both ball axes take the ball maxima and both tilts the pitch ones.
_STATE_TO_FIELD = {
    "theta": "theta_rad",
    "phi": "theta_rad",
    "psi": "pitch_deg",
    "theta_dot": "theta_dot_rad_s",
    "phi_dot": "theta_dot_rad_s",
    "psi_dot": "pitch_rate_deg_s",
    INTEGRAL_STATE: "theta_int_rad_times_s",
    "theta_x": "theta_rad",
    "theta_y": "theta_rad",
    "psi_x": "pitch_deg",
    "psi_y": "pitch_deg",
    "psi_z": "yaw_deg",
    "theta_x_dot": "theta_dot_rad_s",
    "theta_y_dot": "theta_dot_rad_s",
    "psi_x_dot": "pitch_rate_deg_s",
    "psi_y_dot": "pitch_rate_deg_s",
    "psi_z_dot": "yaw_rate_deg_s",
    "theta_x_int": "theta_int_rad_times_s",
    "theta_y_int": "theta_int_rad_times_s",
    "psi_z_int": "yaw_int_deg_times_s",
}


@dataclass(frozen=True)
class BrysonMaxima:
    """Largest acceptable deviations, by name, with their units in the name.

    Defaults reproduce the thesis's first design (5.4): Q = diag(1, (180/10π)², 1, (180/20π)², 1),
    R = 1/30². (The thesis's text says the rate maxima are twice the angle maxima, but its printed
    matrix weights the ball rate with 1, i.e. 1 rad/s; the matrix is what its gains came from.)

    Parameters
    ----------
    theta_rad : float
        Ball angle error [rad].
    pitch_deg : float
        Body pitch [deg].
    theta_dot_rad_s : float
        Ball rate error [rad/s].
    pitch_rate_deg_s : float
        Body pitch rate [deg/s].
    theta_int_rad_times_s : float
        Integral of the ball angle error ∫(θ − θ_ref) dt [rad·s].
    torque_Nm : float
        Drive torque [N m] (per wheel for the 3-D model).
    yaw_deg, yaw_rate_deg_s, yaw_int_deg_times_s : float
        Yaw error [deg], yaw rate error [deg/s] and its integral [deg·s] (3-D model only; not in
        the thesis, whose yaw is uncontrolled: defaults chosen loose, 30°, 60°/s, 30°·s).
    """

    theta_rad: float = 1.0
    pitch_deg: float = 10.0
    theta_dot_rad_s: float = 1.0
    pitch_rate_deg_s: float = 20.0
    theta_int_rad_times_s: float = 1.0
    torque_Nm: float = 30.0
    yaw_deg: float = 30.0
    yaw_rate_deg_s: float = 60.0
    yaw_int_deg_times_s: float = 30.0

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = real_number("bryson", field.name, getattr(self, field.name))
            if not value > 0:
                raise ValueError(f"bryson.{field.name}: must be > 0, got {value!r}")

    def replace(self, **changes: float) -> "BrysonMaxima":
        """Copy with some maxima changed; unknown names raise a ValueError listing valid ones."""
        return replace_known(self, "Bryson maximum", changes)

    def si_value(self, field: str) -> float:
        """A maximum in SI units (degrees converted to radians)."""
        value = getattr(self, field)
        return math.radians(value) if "_deg" in field else value


def bryson_field_names() -> tuple[str, ...]:
    """Names of the Bryson maxima."""
    return tuple(f.name for f in dataclasses.fields(BrysonMaxima))


def bryson_weights(
    model: Model, maxima: BrysonMaxima | None = None, *, integral: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal Q and R by Bryson's rule for this model's state order.

    Parameters
    ----------
    model : Model
    maxima : BrysonMaxima, optional
        Default: the thesis's first design.
    integral : bool
        Include the integral state (last).

    Returns
    -------
    Q : numpy.ndarray, shape (nx [+1], nx [+1])
    R : numpy.ndarray, shape (nu, nu)

    Raises
    ------
    ValueError
        If a state of the model has no Bryson maximum.
    """
    maxima = BrysonMaxima() if maxima is None else maxima
    names = model.state_names + (model.integral_names if integral else ())
    diag = []
    for name in names:
        if name not in _STATE_TO_FIELD:
            raise ValueError(f"no Bryson maximum for state {name!r} of model {model.name!r}")
        diag.append(1.0 / maxima.si_value(_STATE_TO_FIELD[name]) ** 2)
    R = np.eye(model.nu) / maxima.torque_Nm**2
    return np.diag(diag), R
