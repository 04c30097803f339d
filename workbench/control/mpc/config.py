"""MPC settings: one frozen record whose fields, bounds and defaults the study schema reads."""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass
from typing import Annotated, Literal

import annotated_types as at

from workbench.params import PositiveFloat, check_bounds

__all__ = ["MpcConfig", "MpcBackendName", "MPC_BACKENDS"]

MpcBackendName = Literal["rti", "rti_sparse", "ipopt"]
MPC_BACKENDS: tuple[str, ...] = typing.get_args(MpcBackendName)


@dataclass(frozen=True)
class MpcConfig:
    """MPC settings.

    Parameters
    ----------
    horizon_s : float
        Prediction horizon [s]; N = round(horizon_s / dt_s). The default 2 s recovers the Table
        3.2 robot from 24.5° with 30 N·m, 0.8° short of the physical limit (25.3°); 1 s reaches
        22.4° (``docs/mpc.md``).
    dt_s : float
        Prediction step and controller period [s].
    torque_limit_Nm : float or None
        Hard torque bound the plan keeps [N m]; None (default): the model's drive limit.
    tilt_limit_deg : float
        Soft bound on |ψ| [deg].
    tilt_penalty : float
        Exact-penalty weight ρ on the tilt slack [cost per rad]; large enough to be exact.
    tilt_constraint : {"soft", "hard"}
        ``hard`` drops the slack: the problem becomes infeasible when the tilt cannot be kept
        inside the bound, and the step falls back (useful to see the failure handling work).
    torque_rate_limit_Nm_s : float or None
        Optional bound on |u_k − u_{k−1}| / dt [N m/s].
    backend : {"rti", "rti_sparse", "ipopt"}
        See :data:`workbench.control.mpc.BACKENDS`.
    sqp_iterations : int
        SQP iterations per sample for the RTI back ends (1 = real-time iteration).
    cold_start_iterations : int
        SQP iterations at most on a sample without a plan to start from (the first sample, or
        after the LQR fallback): the RTI back ends iterate from the reference trajectory until
        the plan's inputs move by less than 1e-6 of the torque limit, so a cold start from a
        large tilt is as sound as a warm one (see ``docs/mpc.md``).

    Raises
    ------
    ValueError
        Naming the field (``mpc.<field>``) for a value outside its bounds, an unknown back end, a
        horizon shorter than two steps, or a rate limit with ``rti_sparse``.
    """

    horizon_s: PositiveFloat = 2.0
    dt_s: PositiveFloat = 0.02
    torque_limit_Nm: PositiveFloat | None = None
    tilt_limit_deg: Annotated[float, at.Gt(0), at.Lt(90)] = 20.0
    tilt_penalty: PositiveFloat = 1e4
    tilt_constraint: Literal["soft", "hard"] = "soft"
    torque_rate_limit_Nm_s: PositiveFloat | None = None
    backend: MpcBackendName = "rti"
    sqp_iterations: Annotated[int, at.Ge(1), at.Le(20)] = 1
    cold_start_iterations: Annotated[int, at.Ge(1), at.Le(100)] = 20

    def __post_init__(self) -> None:
        check_bounds(self, "mpc")
        if self.tilt_constraint not in ("soft", "hard"):
            raise ValueError(f"mpc.tilt_constraint: {self.tilt_constraint!r} is not one of soft, hard")
        if self.backend not in MPC_BACKENDS:
            raise ValueError(f"mpc.backend: {self.backend!r} is not one of {', '.join(MPC_BACKENDS)}")
        for name in ("sqp_iterations", "cold_start_iterations"):
            if not isinstance(getattr(self, name), int):
                raise ValueError(f"mpc.{name}: must be an integer >= 1, got {getattr(self, name)!r}")
        if self.backend == "rti_sparse" and self.torque_rate_limit_Nm_s is not None:
            raise ValueError("mpc.torque_rate_limit_Nm_s: not supported by backend rti_sparse "
                             "(use rti or ipopt)")
        if not math.isfinite(self.horizon_s / self.dt_s):
            raise ValueError(f"mpc.horizon_s: {self.horizon_s:g} s in steps of dt_s = {self.dt_s:g} s "
                             "is not a finite number of steps")
        if self.steps < 2:
            raise ValueError("mpc.horizon_s: must cover at least two steps of dt_s")

    @property
    def steps(self) -> int:
        """Horizon length N in steps."""
        return int(round(self.horizon_s / self.dt_s))

    def torque_limit(self, drive_limit_Nm: float) -> float:
        """The bound the plan keeps: this config's, or the drive's [N m]."""
        return drive_limit_Nm if self.torque_limit_Nm is None else float(self.torque_limit_Nm)
