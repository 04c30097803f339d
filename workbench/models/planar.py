"""Planar ballbot: ball rolling on a (sloped) floor, body pivoting about the ball centre.

Derivation (see ``docs/models.md`` for the full text). Coordinates: θ, the absolute rotation of the
ball (its centre moves R_s θ along the floor), and ψ, the body pitch from the true vertical. The
floor descends in +x at the angle γ, so the ball centre is at (R_s θ cos γ, −R_s θ sin γ) and the
body's centre of mass at L (sin ψ, cos ψ) from it. An optional actuating wheel (mass m_w, inertia
J_w about its axle) sits on the body axis at a = R_s + r_w from the ball centre and rolls on the ball
without slip; in the body frame the contact gives R_s (θ̇ − ψ̇) = −r_w (φ̇_w − ψ̇), so its absolute
angle is φ_w = ψ − (R_s/r_w)(θ − ψ) and it is not an extra degree of freedom.

T = ½ M_s |v_s|² + ½ J_s θ̇² + ½ M_b |v_b|² + ½ J_ψ ψ̇² + ½ m_w |v_w|² + ½ J_w φ̇_w²
U = g (M_s z_s + M_b z_b + m_w z_w)

The input ``torque`` u is the drive torque between ball and body (on the ball, reaction on the
body): δW = u (δθ − δψ). With an actuating wheel the motor torque τ_m acts between wheel and body,
δW = τ_m (δφ_w − δψ) = −(R_s/r_w) τ_m (δθ − δψ); the input is then the ball-equivalent torque
u = −(R_s/r_w) τ_m (see :func:`motor_torque`), so torque limits and gains keep their meaning
whatever the wheel. Ball–body damping enters through D = ½ c (θ̇ − ψ̇)², rolling resistance as a
torque on θ (see :mod:`workbench.models.friction`).

The thesis's slope mass matrix (4.3.1) is not symmetric; the kinetic energy above gives the
symmetric coupling M_b L R_s cos(ψ − γ).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from workbench.models.base import (Derivation, FrictionForms, Model, ModelLayout, assemble_model,
                                   model_symbols)
from workbench.models.friction import (
    FrictionModel,
    dynamic_friction_torque,
    holding_torque,
    resolve_friction,
    rolling_resistance_torque,
    smooth_friction_torque,
    stick_slip_torque,
)
from workbench.models.lagrange import euler_lagrange, rayleigh_force, virtual_work_force
from workbench.params import BallbotParams, Drive

__all__ = ["planar_model", "planar_layout", "motor_torque", "PLANAR_COORDINATES"]

PLANAR_COORDINATES = ("absolute", "relative")

PLANAR_STATE_NAMES = {
    "absolute": ("theta", "psi", "theta_dot", "psi_dot"),
    "relative": ("phi", "psi", "phi_dot", "psi_dot"),
}


def planar_layout(coordinates: str = "absolute") -> ModelLayout:
    """Names (and so sizes) of the planar model in these coordinates.

    Raises
    ------
    ValueError
        For an unknown coordinates choice.
    """
    if coordinates not in PLANAR_COORDINATES:
        raise ValueError(
            f"coordinates: {coordinates!r} is not one of {', '.join(PLANAR_COORDINATES)}"
        )
    names = PLANAR_STATE_NAMES[coordinates]
    return ModelLayout(
        state_names=names,
        input_names=("torque",),
        disturbance_names=("push_force",),
        reference_states=(names[0], names[2]),
        tilt_states=("psi",),
        integral_names=("theta_int",),
    )


def motor_torque(params: BallbotParams, ball_torque):
    """Motor torque on the actuating wheel for a ball-equivalent input torque [N m].

    τ_m = −(r_w / R_s) · u: the wheel turns opposite to the ball, and its smaller radius reduces
    the torque the motor must give.
    """
    return -(params.wheel_radius / params.ball_radius) * ball_torque


def planar_model(
    params: BallbotParams | None = None,
    *,
    slope: float = 0.0,
    friction: str | FrictionModel = "auto",
    coordinates: str = "absolute",
    drive: Drive | None = None,
) -> Model:
    """Build the planar ballbot model.

    Parameters
    ----------
    params : BallbotParams, optional
        Physical parameters (default: thesis Table 3.2).
    slope : float
        Floor slope γ [rad]; positive means the floor descends in +x.
    friction : str or FrictionModel
        ``"auto"`` (default), ``"none"``, ``"stick_slip"`` or ``"smooth"``, or a
        :class:`FrictionModel` with numerical settings.
    coordinates : {"absolute", "relative"}
        ``absolute``: states (θ, ψ, θ̇, ψ̇), θ the absolute ball rotation (the thesis's choice).
        ``relative``: states (φ, ψ, φ̇, ψ̇) with φ = θ − ψ the ball angle relative to the body, as
        measured by motor encoders (Yamamoto's NXTway-GS, the CMU ballbot).
    drive : Drive, optional
        Torque limit of the drive (default: the thesis's 30 N m).

    Returns
    -------
    Model
        ``input_names == ("torque",)``: the ball–body (ball-equivalent) drive torque [N m];
        ``disturbance_names == ("push_force",)``: a horizontal force on the body's centre of
        mass [N] (+x), input of ``f_w_p``.

    Raises
    ------
    ValueError
        For an unknown coordinates or friction mode, or a non-finite slope.
    """
    params = BallbotParams() if params is None else params
    layout = planar_layout(coordinates)
    if not np.isfinite(slope):
        raise ValueError(f"slope: must be finite, got {slope!r}")
    friction_model = resolve_friction(friction, params)

    p, P, q, qd, u, w = model_symbols(layout)  # w: horizontal push on the body's CoM [N]

    psi = q[1]
    theta = q[0] if coordinates == "absolute" else q[0] + q[1]

    def rate(expr):
        return ca.jtimes(expr, q, qd)

    Rs, L, g, gamma = P["ball_radius"], P["com_height"], P["gravity"], P["slope"]
    rw = P["wheel_radius"]
    wheel_distance = Rs + rw
    ball_centre = ca.vertcat(Rs * theta * ca.cos(gamma), -Rs * theta * ca.sin(gamma))
    axis = ca.vertcat(ca.sin(psi), ca.cos(psi))
    body_com = ball_centre + L * axis
    wheel_centre = ball_centre + wheel_distance * axis
    wheel_angle = psi - (Rs / rw) * (theta - psi)

    def translational(mass, position):
        velocity = rate(position)
        return 0.5 * mass * ca.dot(velocity, velocity)

    kinetic = (
        translational(P["ball_mass"], ball_centre)
        + 0.5 * P["ball_inertia"] * rate(theta) ** 2
        + translational(P["body_mass"], body_com)
        + 0.5 * P["body_pitch_inertia"] * rate(psi) ** 2
        + translational(P["wheel_mass"], wheel_centre)
        + 0.5 * P["wheel_inertia"] * rate(wheel_angle) ** 2
    )
    potential = g * (
        P["ball_mass"] * ball_centre[1]
        + P["body_mass"] * body_com[1]
        + P["wheel_mass"] * wheel_centre[1]
    )
    relative_rate = rate(theta - psi)
    force = (
        virtual_work_force(q, [(u[0], theta - psi)])
        + rayleigh_force(qd, 0.5 * P["ball_body_damping"] * relative_rate**2)
        + w[0] * ca.gradient(body_com[0], q)
    )
    system = euler_lagrange(q, qd, kinetic, potential, force)

    direction = ca.gradient(theta, q)
    omega = rate(theta)
    normal_force = (P["ball_mass"] + P["body_mass"] + P["wheel_mass"]) * g * ca.cos(gamma)
    resistance = rolling_resistance_torque(
        omega, normal_force, Rs, P["rolling_resistance_f0"], P["rolling_resistance_f2"]
    )
    resistance_at_rest = rolling_resistance_torque(
        0.0, normal_force, Rs, P["rolling_resistance_f0"], P["rolling_resistance_f2"]
    )

    x = ca.vertcat(q, qd)
    forms = None
    sim_friction = ca.SX(0)
    if friction_model.mode != "none":
        rolling_friction = dynamic_friction_torque(omega, resistance)
        smooth_friction = smooth_friction_torque(
            omega, resistance, friction_model.smoothing_velocity_rad_s
        )
        if friction_model.mode == "smooth":
            sim_friction = smooth_friction
        else:
            stuck = holding_torque(
                system.mass_matrix,
                system.bias,
                direction,
                omega,
                friction_model.stick_time_constant_s,
            )
            static_limit = ca.fmax(P["static_friction_torque"], resistance_at_rest)
            sim_friction = stick_slip_torque(
                omega, stuck, static_limit, resistance, friction_model.stick_velocity_rad_s
            )
        forms = FrictionForms(
            f_smooth_p=_dynamics("f_smooth_p", x, u, p, qd, system, direction, smooth_friction, w),
            f_rolling_p=_dynamics("f_rolling_p", x, u, p, qd, system, direction, rolling_friction, w),
            friction_torque_p=ca.Function(
                "friction_torque_p", [x, u, p], [ca.substitute(sim_friction, w, 0.0)],
                ["x", "u", "p"], ["torque"],
            ),
            rolling_friction_torque_p=ca.Function(
                "rolling_friction_torque_p", [x, u, p], [rolling_friction], ["x", "u", "p"],
                ["torque"],
            ),
        )
    f_p = _dynamics("f_p", x, u, p, qd, system, direction, sim_friction, w)
    f_w_p = ca.Function(
        "f_w_p",
        [x, u, w, p],
        [ca.vertcat(qd, system.accelerations(direction * sim_friction))],
        ["x", "u", "w", "p"],
        ["xdot"],
    )

    # Trim unknowns z = (psi, u) at rolling rate omega_trim, with theta = 0 and psi_dot = 0.
    z = ca.SX.sym("z", 2)
    omega_trim = ca.SX.sym("w")
    if coordinates == "absolute":
        x_trim = ca.vertcat(0, z[0], omega_trim, 0)
    else:
        x_trim = ca.vertcat(-z[0], z[0], omega_trim, 0)
    direction_value = np.array(ca.DM(ca.evalf(direction))).ravel()
    # Ball-equivalent torque per wheel torque (see motor_torque): u = −(R_s/r_w) τ_m.
    gearing = -P["ball_radius"] / P["wheel_radius"]
    derived = Derivation(system, x, u, p, f_p, f_w_p, relative_rate, gearing, friction_model, forms,
                         trim=(z, omega_trim, x_trim, z[1]))
    return assemble_model(
        "planar", layout, derived, heading=None, params=params, slope_rad=float(slope),
        integral_outputs=np.concatenate([direction_value, np.zeros(2)])[None, :], drive=drive,
    )


def _dynamics(name, x, u, p, qd, system, direction, friction_torque, w):
    """``(x, u, p) -> xdot`` with this friction torque on the ball and no push."""
    qdd = ca.substitute(system.accelerations(direction * friction_torque), w, 0.0)
    return ca.Function(name, [x, u, p], [ca.vertcat(qd, qdd)], ["x", "u", "p"], ["xdot"])
