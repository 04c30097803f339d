"""When a controller's input reaches the robot: computation and transport delay.

A controller samples the state at t_k = k T and computes u_k; the drive applies it from
t_k + τ on (τ = computation + transport delay), until the next command takes over at
t_{k+1} + τ. Writing τ = m T + δ with 0 ≤ δ < T, the input over the period [t_k, t_{k+1}) is
u_{k−m−1} on [t_k, t_k + δ) and u_{k−m} on [t_k + δ, t_{k+1}). The closed loop keeps the last
``m + (δ > 0)`` commands and splits the period's plant steps at δ exactly (a shorter RK4 step
ends on the switching instant), so a sub-sample delay is not rounded to the plant grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import annotated_types as at

from workbench.params import check_bounds

__all__ = ["LoopTiming", "DelaySplit", "NO_DELAY", "plant_steps"]


@dataclass(frozen=True)
class LoopTiming:
    """Delays between measuring the state and applying the torque it leads to.

    Parameters
    ----------
    computation_delay_s : float
        Time from sampling to the command being ready (estimation + control law) [s].
    transport_delay_s : float
        Time from the command to the drive acting on it (bus, drive electronics) [s].

    Raises
    ------
    ValueError
        Naming ``timing.<field>`` for a negative or non-finite value.
    """

    computation_delay_s: Annotated[float, at.Ge(0)] = 0.0
    transport_delay_s: Annotated[float, at.Ge(0)] = 0.0

    def __post_init__(self) -> None:
        check_bounds(self, "timing")
        object.__setattr__(self, "computation_delay_s", float(self.computation_delay_s))
        object.__setattr__(self, "transport_delay_s", float(self.transport_delay_s))

    @property
    def delay_s(self) -> float:
        """Total delay τ [s]."""
        return self.computation_delay_s + self.transport_delay_s

    def split(self, period_s: float, grid_s: float | None = None) -> "DelaySplit":
        """τ as whole controller periods m and the remainder δ [s] (see the module docstring).

        A remainder within 1e-9 of a period of 0 or T is snapped to it, so that τ = T gives one
        whole period (not 0.999… periods). With ``grid_s`` (the plant step), δ within 1e-9 s of a
        plant-step boundary is snapped onto it as well.
        """
        ratio = self.delay_s / period_s
        whole = math.floor(ratio + 1e-9)
        rest = max(0.0, (ratio - whole) * period_s)
        if rest < 1e-9 * period_s:
            rest = 0.0
        if grid_s is not None and rest > 0.0:
            steps = round(rest / grid_s)
            if abs(steps * grid_s - rest) < 1e-9:
                rest = steps * grid_s
        return DelaySplit(whole, rest)


@dataclass(frozen=True)
class DelaySplit:
    """τ = periods · T + fraction_s, 0 ≤ fraction_s < T.

    Attributes
    ----------
    periods : int
        Whole controller periods m.
    fraction_s : float
        Sub-period remainder δ [s].
    """

    periods: int
    fraction_s: float

    @property
    def buffered(self) -> int:
        """How many past commands the loop keeps: m, plus one while δ > 0."""
        return self.periods + (1 if self.fraction_s > 0 else 0)

    @property
    def none(self) -> bool:
        """No delay at all."""
        return self.periods == 0 and self.fraction_s == 0.0


NO_DELAY = DelaySplit(0, 0.0)


def plant_steps(n_sub: int, dt_s: float, fraction_s: float) -> list[tuple[float, bool]]:
    """The plant steps of one controller period: (length [s], runs on the earlier command).

    ``n_sub`` steps of ``dt_s``; with δ > 0 the step containing δ is split at it, and the steps
    before δ run on the earlier command u_{k−m−1}.
    """
    period = n_sub * dt_s
    if fraction_s <= 0.0:
        return [(dt_s, False)] * n_sub
    if not fraction_s < period:
        raise ValueError(f"delay remainder {fraction_s} s is not below the period {period} s")
    steps: list[tuple[float, bool]] = []
    t = 0.0
    for j in range(n_sub):
        end = (j + 1) * dt_s
        if t < fraction_s < end - 1e-12:
            steps += [(fraction_s - t, True), (end - fraction_s, False)]
        else:
            steps.append((dt_s, end <= fraction_s + 1e-12))
        t = end
    return steps
