"""Rolling resistance of the ball on the floor, for simulation and for optimization.

Physics (thesis 4.2): the floor's pressure distribution shifts forward in rolling and produces a
resisting torque M_R = F_N R_s f_v with f_v = f_v0 + f_v2 ω² (thesis eq. 4.5), ω the ball's rolling
rate. F_N is the static normal force (total weight times cos γ); its dynamic variation is neglected.

Three forms are offered:

``stick_slip`` (simulation)
    Karnopp/Borello logic made usable by a fixed-step integrator. Inside a small band
    |ω| < ``stick_velocity_rad_s`` the ball is treated as stuck: friction takes the value that would
    hold the rolling rate (it drives ω to zero with time constant ``stick_time_constant_s``, so a
    ball that has just entered the band settles at rest instead of jumping across zero), clipped to
    the breakaway limit C_S. Outside the band it is the dynamic value −sgn(ω) M_R(ω). The band must
    exceed the velocity change one integrator step can make under the largest friction torque,
    ``h * C_max / J_eff``, or the ball may step over it; the defaults suit RK4 at 1 kHz on
    Table 3.2-like robots with C_max up to ~6 N m (J_eff ≈ 0.6 kg m²).
``smooth`` (optimization)
    −tanh(ω/ω_s) M_R(ω): differentiable everywhere. It has no static friction, and its error
    against the dynamic value is C_D(ω)·(1 − tanh(|ω|/ω_s)) ≤ 2·C_D(ω)·exp(−2|ω|/ω_s), e.g. below
    0.1 % of M_R for |ω| > 3.8 ω_s (see :func:`smooth_friction_error_bound`).
``none``
    No rolling resistance terms at all.

Linearization always uses the rolling (dynamic) branch −sign(ω) M_R(ω) with sign(0) = 0: the
Coulomb jump contributes nothing to a Jacobian, the ω² term contributes −2 f_v2 F_N R_s |ω|.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca

from workbench.params import BallbotParams

__all__ = [
    "FRICTION_MODES",
    "FrictionModel",
    "has_friction",
    "resolve_friction",
    "rolling_resistance_torque",
    "dynamic_friction_torque",
    "smooth_friction_torque",
    "smooth_friction_error_bound",
    "holding_torque",
    "stick_slip_torque",
]

FRICTION_MODES = ("auto", "none", "stick_slip", "smooth")


@dataclass(frozen=True)
class FrictionModel:
    """How rolling resistance enters a model.

    Parameters
    ----------
    mode : {"auto", "none", "stick_slip", "smooth"}
        ``auto`` resolves to ``stick_slip`` when the parameters have any friction coefficient above
        zero and to ``none`` otherwise. Sweeps that vary friction coefficients from zero should
        name ``stick_slip`` or ``smooth`` explicitly, since the choice fixes the model's structure.
    stick_velocity_rad_s : float
        Half-width of the stuck band on the rolling rate [rad/s].
    stick_time_constant_s : float
        Time constant with which a stuck ball's residual rate is driven to zero [s]. Keep it
        several integrator steps long (RK4 is stable for steps below ~2.8 time constants).
    smoothing_velocity_rad_s : float
        ω_s of the smooth form [rad/s].
    """

    mode: str = "auto"
    stick_velocity_rad_s: float = 0.01
    stick_time_constant_s: float = 0.01
    smoothing_velocity_rad_s: float = 0.05

    def __post_init__(self) -> None:
        if self.mode not in FRICTION_MODES:
            raise ValueError(
                f"friction.mode: {self.mode!r} is not one of {', '.join(FRICTION_MODES)}"
            )
        for name in ("stick_velocity_rad_s", "stick_time_constant_s", "smoothing_velocity_rad_s"):
            value = getattr(self, name)
            if not value > 0.0:
                raise ValueError(f"friction.{name}: must be > 0, got {value!r}")

    def resolved(self, has_friction: bool) -> "FrictionModel":
        """Replace ``auto`` by the concrete mode for parameters with/without friction."""
        if self.mode != "auto":
            return self
        return replace(self, mode="stick_slip" if has_friction else "none")


def has_friction(params: BallbotParams) -> bool:
    """Whether any rolling-resistance or breakaway coefficient is above zero."""
    return (
        params.rolling_resistance_f0 > 0
        or params.rolling_resistance_f2 > 0
        or params.static_friction_torque > 0
    )


def resolve_friction(friction: "str | FrictionModel", params: BallbotParams) -> FrictionModel:
    """The concrete friction form for these parameters: ``auto`` decided, ``none`` checked.

    The one place where ``auto`` is resolved (models, study cases and their grouping all ask
    here).

    Raises
    ------
    ValueError
        For an unknown mode, or mode ``none`` with non-zero friction coefficients.
    """
    model = friction if isinstance(friction, FrictionModel) else FrictionModel(friction)
    if model.mode == "none" and has_friction(params):
        raise ValueError(
            "friction: mode 'none' drops the friction terms, but the parameters have friction "
            "coefficients; use 'stick_slip', 'smooth' or 'auto', or set them to 0"
        )
    return model.resolved(has_friction(params))


def rolling_resistance_torque(omega, normal_force, radius, f0, f2):
    """Magnitude of the rolling-resistance torque M_R = F_N R_s (f_v0 + f_v2 ω²) [N m].

    Works on floats, numpy arrays and CasADi expressions alike.
    """
    return normal_force * radius * (f0 + f2 * omega**2)


def dynamic_friction_torque(omega, magnitude):
    """Rolling branch −sign(ω)·M_R on the ball [N m] (zero at ω = 0)."""
    return -ca.sign(omega) * magnitude


def smooth_friction_torque(omega, magnitude, smoothing_velocity):
    """Smooth approximation −tanh(ω/ω_s)·M_R [N m] for gradient-based optimization."""
    return -ca.tanh(omega / smoothing_velocity) * magnitude


def smooth_friction_error_bound(omega, magnitude, smoothing_velocity):
    """Upper bound 2·M_R·exp(−2|ω|/ω_s) on |smooth − dynamic| friction torque [N m].

    Follows from 1 − tanh(a) = 2/(exp(2a) + 1) ≤ 2 exp(−2a) for a ≥ 0.
    """
    return 2.0 * magnitude * ca.exp(-2.0 * ca.fabs(omega) / smoothing_velocity)


def holding_torque(mass_matrix, bias, direction, rolling_rate, time_constant):
    """Friction torque that makes the rolling rate decay as ω̇ = −ω/τ [N m].

    With the friction torque F acting through the rolling angle whose gradient is ``direction``
    (d), the dynamics are M q̈ = bias + d F and the rolling acceleration is dᵀq̈. Solving
    dᵀ M⁻¹ (bias + d F) = −ω/τ for F gives the torque that the floor must supply to keep a
    stuck ball stuck; at ω = 0 it is exactly the "active torque balanced by static friction".
    """
    minv_bias = ca.solve(mass_matrix, bias)
    minv_d = ca.solve(mass_matrix, direction)
    free_accel = ca.dot(direction, minv_bias)
    compliance = ca.dot(direction, minv_d)
    return (-rolling_rate / time_constant - free_accel) / compliance


def stick_slip_torque(rolling_rate, stuck_torque, static_limit, dynamic_magnitude, band):
    """Karnopp stick–slip friction torque on the ball [N m].

    Parameters
    ----------
    rolling_rate : SX
        ω [rad/s].
    stuck_torque : SX
        Torque that would hold the ball (:func:`holding_torque`).
    static_limit : SX
        Breakaway limit C_S ≥ 0 [N m].
    dynamic_magnitude : SX
        M_R(ω) ≥ 0 [N m].
    band : float
        Stuck band half-width [rad/s].
    """
    stuck = ca.fmin(ca.fmax(stuck_torque, -static_limit), static_limit)
    return ca.if_else(
        ca.fabs(rolling_rate) < band,
        stuck,
        dynamic_friction_torque(rolling_rate, dynamic_magnitude),
    )
