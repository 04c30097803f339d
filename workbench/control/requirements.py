"""Design requirements (thesis 3.1.2, Table 7.1) and their evaluation for an LQR design.

The requirements and exactly what is checked:

``stable_linear`` / ``stable_nonlinear``
    All closed-loop poles of the linear design have real part below −``min_decay_rate_rad_s``
    (default 0, the thesis's plain stability; value: the largest real part [rad/s]), and no
    nonlinear velocity-step run fell. The thesis's requirements do not bound the slowest pole, so
    a tuner may return a design whose ball-position integral recovers over tens of seconds; set a
    decay rate to exclude that.
``pitch_overshoot``
    For every velocity step (default 1, 3, 5 rad/s held 8 s, thesis 7.1), the body-pitch
    overshoot (``pitch_overshoot_deg``: how far the pitch goes, during the step, beyond the range
    between its values at the run's start and the step's end — on a level floor the peak lean,
    see :mod:`workbench.sim.metrics`) is at most ``max_pitch_overshoot_deg`` (thesis: 10°).
    Value: the worst step.
``settling_time``
    The pitch settling time of every step (2 % band, see :mod:`workbench.sim.metrics`) lies in
    ``settling_window_s`` (thesis: 5–6 s). Value: the worst distance outside the window, with the
    range of settling times reported.
``peak_torque``
    The commanded torque of every step stays within the drive's limit (``model.drive``; thesis:
    30 N m); the saturated fraction is reported and minimized by the tuner.
``noise_attenuation``
    Measurement noise n on the pitch sensor (IMU; the first tilt state, ψy in 3-D) enters the
    loop as u = −K(x + e_ψ n). The
    closed-loop transfer T(s) = e_ψᵀ (sI − A + BK)⁻¹ (−B K_ψ) from n to the true pitch must satisfy
    1 − |T(j2πf)| ≥ ``noise_attenuation`` (thesis: 70 %) for every f ≥ ``noise_frequency_hz``
    (80 Hz), checked on a log grid up to 100× that frequency (|T| falls monotonically there:
    the plant has relative degree 2 from torque to pitch). The check is on the continuous-time
    loop; a controller sampled at 100 Hz cannot see 80 Hz except aliased, so on the robot this
    requirement is a statement about the IMU's anti-alias filter plus this loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import annotated_types as at
import numpy as np

from workbench.control.lqr import StateFeedback
from workbench.models.base import Model
from workbench.params import PositiveFloat, check_bounds

__all__ = ["Requirements", "RequirementResult", "noise_transfer_peak", "linear_checks"]


@dataclass(frozen=True)
class Requirements:
    """Bounds a design must meet (defaults: thesis 3.1.2 and Table 7.1).

    Parameters
    ----------
    max_pitch_overshoot_deg : float
    settling_window_s : tuple of float
        (min, max) pitch settling time [s].
    noise_frequency_hz : float
    noise_attenuation : float
        Required attenuation fraction above ``noise_frequency_hz`` (0.70 = 70 %).
    step_rates_rad_s : tuple of float
        Velocity steps to judge (thesis 7.1: 1, 3, 5 rad/s).
    step_hold_s : float
        How long each step is held [s] (thesis: 8 s).
    min_decay_rate_rad_s : float
        Required stability margin: every closed-loop pole has Re ≤ −this [rad/s] (default 0).
    """

    max_pitch_overshoot_deg: PositiveFloat = 10.0
    settling_window_s: tuple[float, float] = (5.0, 6.0)
    noise_frequency_hz: PositiveFloat = 80.0
    noise_attenuation: Annotated[float, at.Ge(0), at.Lt(1)] = 0.70
    step_rates_rad_s: tuple[float, ...] = (1.0, 3.0, 5.0)
    step_hold_s: PositiveFloat = 8.0
    min_decay_rate_rad_s: Annotated[float, at.Ge(0)] = 0.0

    def __post_init__(self) -> None:
        check_bounds(self, "requirements")
        lo, hi = self.settling_window_s
        if not 0 <= lo <= hi:
            raise ValueError(f"requirements.settling_window_s: need 0 <= min <= max, got {self.settling_window_s}")
        if not self.step_rates_rad_s:
            raise ValueError("requirements.step_rates_rad_s: need at least one step")


@dataclass(frozen=True)
class RequirementResult:
    """One requirement's outcome.

    Attributes
    ----------
    name : str
    value : float
        The measured value (units in ``unit``).
    bound : str
        The requirement, human-readable.
    passed : bool
    violation : float
        Normalized amount by which it is missed (0 when passed), e.g. 0.2 = 20 % over the bound.
    unit : str
    detail : str
    """

    name: str
    value: float
    bound: str
    passed: bool
    violation: float
    unit: str = ""
    detail: str = ""


def noise_transfer_peak(model: Model, design: StateFeedback, frequency_hz: float) -> float:
    """max |T(j2πf)| for f in [frequency_hz, 100·frequency_hz] (see module docstring)."""
    A, B, K = design.A, design.B, design.K
    i = model.index(model.tilt_states[0])
    e = np.zeros(A.shape[0])
    e[i] = 1.0
    Acl = A - B @ K
    inject = -B @ K[:, [i]]
    peak = 0.0
    for f in np.geomspace(frequency_hz, 100 * frequency_hz, 120):
        s = 2j * math.pi * f
        response = np.linalg.solve(s * np.eye(A.shape[0]) - Acl, inject)
        peak = max(peak, float(abs(e @ response[:, 0])))
    return peak


def linear_checks(model: Model, design: StateFeedback, req: Requirements) -> list[RequirementResult]:
    """The requirements decided by the linear design alone: stability margin and noise."""
    worst = float(np.max(design.poles_s.real))
    margin = req.min_decay_rate_rad_s
    peak = noise_transfer_peak(model, design, req.noise_frequency_hz)
    attenuation = 1.0 - peak
    need = req.noise_attenuation
    return [
        RequirementResult(
            "stable_linear", worst, f"max Re(pole) < {-margin:g}", worst < -margin,
            0.0 if worst < -margin else 1.0 + (worst + margin) / max(margin, 1.0), "rad/s",
            "closed-loop poles of the linearized design",
        ),
        RequirementResult(
            "noise_attenuation", attenuation, f">= {need:.0%} above {req.noise_frequency_hz:g} Hz",
            attenuation >= need, max(0.0, (need - attenuation) / max(1 - need, 1e-9)), "",
            f"max |T| = {peak:.3g} from pitch-sensor noise to pitch",
        ),
    ]
