"""3-D ballbot: ball rolling on a (sloped) floor, body with three Euler angles, three omniwheels.

Coordinates q = (θx, θy, ψx, ψy, ψz) (thesis 4.4): θx, θy integrate the ball's angular velocity
about the floor's two in-plane axes (no spin about the floor normal, no slip), ψ the body's
Z-Y-X Euler angles (yaw ψz, then pitch ψy, then roll ψx: R = Rz(ψz) Ry(ψy) Rx(ψx)). The ball centre
is at R_s (θy e_x' − θx e_y) with e_x' the downhill direction of the floor, which descends in +x at
the angle γ (same convention as the planar model). So (θy, ψy) is the planar model's (θ, ψ) in the
xz plane and (θx, ψx) its mirror image in the yz plane.

Omniwheel i (i = 1, 2, 3) touches the ball at the body-frame direction
c_i = (sin β cos α_i, sin β sin α_i, cos β) (zenith β = ``wheel_zenith_deg``, azimuths
α_i = ``wheel_azimuth_deg`` + 120°(i − 1)). It drives along d_i = (−sin α_i, cos α_i, 0), its axle is
a_i = d_i × c_i and its rollers slip freely along a_i. No slip along d_i gives the wheel's spin
relative to the body, φ̇_i = −(R_s/r_w) a_i·(ω_ball − ω_body) (the planar model's relation for each
wheel). Kinetic energy: ball (translation + rotation), body (translation of its centre of mass +
rotation with inertia diag(J_roll, J_pitch, J_yaw) about it), each wheel's point mass m_w at
(R_s + r_w) c_i, and each wheel's spin J_w (φ̇_i + a_i·ω_body)². The inputs are the three motor
torques τ_i (on wheel i, reaction on the body), entering through their power τ_i φ̇_i.

The equations are Kane's (:mod:`workbench.models.kane`): each body through its velocity, the body
and the wheels' point masses as one rigid body, the three wheel spins as rotors on the axles. The
wheel spins are not functions of q (the constraint φ̇ = H(q) q̇ is not integrable in 3-D), which
Kane's equations take as they are; the energy route needs the Lagrange–d'Alembert term for it
(:func:`~workbench.models.lagrange.euler_lagrange`), and gives the same equations in about three
times the operations.

Friction and ball–body damping are not modelled in 3-D yet (the parameters must be zero).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from workbench.models.base import Derivation, Model, ModelLayout, assemble_model, model_symbols
from workbench.models.friction import FrictionModel
from workbench.models.kane import kane_system, point_mass, rigid_body, rigid_rotation, rotors
from workbench.models.lagrange import power_force
from workbench.params import BallbotParams, Drive

__all__ = ["spatial_model", "body_kinematics", "body_point_specific_force", "wheel_geometry", "torque_map", "wheel_torques", "equivalent_torques",
           "SPATIAL_LAYOUT", "SPATIAL_STATE_NAMES"]

_Q = ("theta_x", "theta_y", "psi_x", "psi_y", "psi_z")
SPATIAL_STATE_NAMES = _Q + tuple(f"{name}_dot" for name in _Q)
SPATIAL_LAYOUT = ModelLayout(
    state_names=SPATIAL_STATE_NAMES,
    input_names=("torque_1", "torque_2", "torque_3"),
    disturbance_names=("push_force", "push_force_y"),
    reference_states=("theta_x", "theta_y", "psi_z", "theta_x_dot", "theta_y_dot", "psi_z_dot"),
    tilt_states=("psi_y", "psi_x"),
    integral_names=("theta_x_int", "theta_y_int", "psi_z_int"),
)


def _rx(a):
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, ca.cos(a), -ca.sin(a)),
                      ca.horzcat(0, ca.sin(a), ca.cos(a)))


def _ry(a):
    return ca.vertcat(ca.horzcat(ca.cos(a), 0, ca.sin(a)), ca.horzcat(0, 1, 0),
                      ca.horzcat(-ca.sin(a), 0, ca.cos(a)))


def _rz(a):
    return ca.vertcat(ca.horzcat(ca.cos(a), -ca.sin(a), 0), ca.horzcat(ca.sin(a), ca.cos(a), 0),
                      ca.horzcat(0, 0, 1))


def wheel_geometry(zenith_rad, azimuth_rad, module=ca):
    """Contact directions c_i, drive directions d_i and axles a_i (rows, body frame)."""
    rows_c, rows_d, rows_a = [], [], []
    for i in range(3):
        alpha = azimuth_rad + 2 * math.pi * i / 3
        c = [module.sin(zenith_rad) * module.cos(alpha), module.sin(zenith_rad) * module.sin(alpha),
             module.cos(zenith_rad)]
        d = [-module.sin(alpha), module.cos(alpha), 0 * alpha]
        a = [d[1] * c[2] - d[2] * c[1], d[2] * c[0] - d[0] * c[2], d[0] * c[1] - d[1] * c[0]]
        rows_c.append(c)
        rows_d.append(d)
        rows_a.append(a)
    return rows_c, rows_d, rows_a


def torque_map(params: BallbotParams) -> np.ndarray:
    """M with (u_yz, u_xz, u_yaw) = M τ for the three wheel torques τ [N m].

    u_xz and u_yz are the planar-equivalent ball–body torques of the xz and yz planes (the planar
    model's input, about the body y and x axes), u_yaw the torque on the body about its vertical
    axis. From the power balance Σ τ_i φ̇_i = T·(ω_ball − ω_body) with φ̇ = −(R_s/r_w) A ω_rel:
    T = −(R_s/r_w) Aᵀ τ, and (u_yz, u_xz, u_yaw) = (T_x, T_y, −T_z). Valid at upright; at a tilt
    the body axes differ from the world's.
    """
    _, _, axles = wheel_geometry(math.radians(params.wheel_zenith_deg),
                                 math.radians(params.wheel_azimuth_deg), np)
    A = np.array(axles, dtype=float)
    T = -(params.ball_radius / params.wheel_radius) * A.T
    return np.diag([1.0, 1.0, -1.0]) @ T


def equivalent_torques(params: BallbotParams, wheel: np.ndarray) -> np.ndarray:
    """(u_yz, u_xz, u_yaw) of wheel torques (see :func:`torque_map`)."""
    return torque_map(params) @ np.asarray(wheel, float)


def wheel_torques(params: BallbotParams, equivalent: np.ndarray) -> np.ndarray:
    """Wheel torques that produce the planar-equivalent torques (u_yz, u_xz, u_yaw)."""
    return np.linalg.solve(torque_map(params), np.asarray(equivalent, float))


def body_kinematics(q, qd, ball_radius, slope):
    """Ball centre, attitude and angular velocities of a configuration q = (θx, θy, ψx, ψy, ψz)
    moving at q̇ (CasADi SX, symbols q and qd).

    Returns
    -------
    ball : casadi.SX (3)
        Ball centre in world coordinates [m].
    R : casadi.SX (3 × 3)
        Body-to-world rotation Rz(ψz) Ry(ψy) Rx(ψx).
    omega_ball : casadi.SX (3)
        Ball angular velocity, world frame (no spin about the floor normal) [rad/s].
    omega_body : casadi.SX (3)
        Body angular velocity in body coordinates (what a body-fixed gyro reads) [rad/s].
    """
    th_x, th_y, ps_x, ps_y, ps_z = (q[i] for i in range(5))

    def rate(expr):
        return ca.jtimes(expr, q, qd)

    e_down = ca.vertcat(ca.cos(slope), 0, -ca.sin(slope))  # floor's downhill direction
    e_y = ca.vertcat(0, 1, 0)
    ball = ball_radius * (th_y * e_down - th_x * e_y)
    omega_ball = rate(th_x) * e_down + rate(th_y) * e_y
    R = _rz(ps_z) @ _ry(ps_y) @ _rx(ps_x)
    # Z-Y-X Euler angles' rates mapped to body coordinates.
    omega_body = ca.vertcat(
        rate(ps_x) - ca.sin(ps_y) * rate(ps_z),
        ca.cos(ps_x) * rate(ps_y) + ca.sin(ps_x) * ca.cos(ps_y) * rate(ps_z),
        -ca.sin(ps_x) * rate(ps_y) + ca.cos(ps_x) * ca.cos(ps_y) * rate(ps_z),
    )
    return ball, R, omega_ball, omega_body


def body_point_specific_force(q, qd, qdd, ball_radius, slope, gravity, height):
    """Specific force (acceleration minus gravity) of the body point ``height`` [m] above the
    ball centre along the body axis, in body coordinates [m/s²] — what an accelerometer there
    reads. q and qd CasADi symbols, qdd their accelerations (any expression)."""
    ball, R, _, _ = body_kinematics(q, qd, ball_radius, slope)
    point = ball + R @ ca.vertcat(0, 0, height)
    velocity = ca.jtimes(point, q, qd)
    acceleration = ca.jtimes(velocity, q, qd) + ca.jtimes(velocity, qd, qdd)
    return R.T @ (acceleration + ca.vertcat(0, 0, gravity))


def spatial_model(params: BallbotParams | None = None, *, slope: float = 0.0,
                  drive: Drive | None = None) -> Model:
    """Build the 3-D ballbot model (10 states, three wheel torques).

    Parameters
    ----------
    params : BallbotParams, optional
    slope : float
        Floor slope γ [rad], floor descending in +x.
    drive : Drive, optional
        Torque limit of each wheel's motor (default: 30 N m).

    Returns
    -------
    Model
        ``state_names`` :data:`SPATIAL_STATE_NAMES`, ``input_names``
        ("torque_1", "torque_2", "torque_3") — motor torques on the wheels [N m];
        ``disturbance_names`` ("push_force", "push_force_y") — horizontal force on the body's
        centre of mass along x and y [N].

    Raises
    ------
    ValueError
        If friction or damping parameters are non-zero (not modelled in 3-D yet).
    """
    params = BallbotParams() if params is None else params
    for name in ("ball_body_damping", "rolling_resistance_f0", "rolling_resistance_f2",
                 "static_friction_torque"):
        if getattr(params, name) != 0:
            raise ValueError(f"{name}: friction and damping are not modelled in the spatial model yet "
                             "(must be 0)")
    if not np.isfinite(slope):
        raise ValueError(f"slope: must be finite, got {slope!r}")
    p, P, q, qd, u, w = model_symbols(SPATIAL_LAYOUT)
    Rs, L, g, gamma, rw = P["ball_radius"], P["com_height"], P["gravity"], P["slope"], P["wheel_radius"]

    ball, R, omega_ball, omega_body = body_kinematics(q, qd, Rs, gamma)
    body = ball + R @ ca.vertcat(0, 0, L)
    omega_rel = R.T @ omega_ball - omega_body  # ball relative to body, body frame
    contacts, _, axles = wheel_geometry(P["wheel_zenith_deg"] * math.pi / 180,
                                        P["wheel_azimuth_deg"] * math.pi / 180)
    inertia = ca.diag(ca.vertcat(P["body_roll_inertia"], P["body_pitch_inertia"], P["body_yaw_inertia"]))
    # The body and the three wheels' point masses (fixed in it at ρ_i = (R_s + r_w) c_i) move as
    # one rigid body: their mass at their common centre, their inertia about it (parallel axes).
    parts = [(P["body_mass"], ca.vertcat(0, 0, L), inertia)] + [
        (P["wheel_mass"], (Rs + rw) * ca.vertcat(*c), ca.SX.zeros(3, 3)) for c in contacts]
    total_mass = sum(m for m, _, _ in parts)
    centre = sum((m * r for m, r, _ in parts), ca.SX.zeros(3, 1)) / total_mass
    total_inertia = ca.SX.zeros(3, 3)
    for m, r, own in parts:
        d = r - centre
        total_inertia += own + m * (ca.dot(d, d) * ca.DM.eye(3) - d @ d.T)
    axes = [ca.vertcat(*a) for a in axles]
    ratio = Rs / rw
    # Wheel i spins at φ̇_i = −(R_s/r_w) a_i·ω_rel relative to the body (no slip along its drive
    # direction), so its axle turns at a_i·v in all with v = ω_body − (R_s/r_w) ω_rel.
    spin_rate = omega_body - ratio * omega_rel
    bodies = [point_mass(P["ball_mass"], ball, q, qd),
              rigid_rotation(P["ball_inertia"], omega_ball, q, qd),
              rigid_body(total_mass, ball + R @ centre, total_inertia, omega_body, q, qd),
              rotors(P["wheel_inertia"], axes, spin_rate, omega_body, q, qd)]
    potential = g * (P["ball_mass"] * ball[2] + total_mass * (ball + R @ centre)[2])
    spins = [-ratio * ca.dot(a, omega_rel) for a in axes]
    forces = list(zip([u[i] for i in range(3)], spins))
    force = power_force(qd, forces) + w[0] * ca.jacobian(body[0], q).T + w[1] * ca.jacobian(body[1], q).T
    system = kane_system(q, qd, bodies, potential, force)
    x = ca.vertcat(q, qd)
    qdd = system.accelerations()
    xdot = ca.vertcat(qd, qdd)
    xdot0 = ca.substitute(xdot, w, ca.DM.zeros(2))
    f_p = ca.Function("f_p", [x, u, p], [xdot0], ["x", "u", "p"], ["xdot"])
    f_w_p = ca.Function("f_w_p", [x, u, w, p], [xdot], ["x", "u", "w", "p"], ["xdot"])
    # Trim unknowns z = (psi_x, psi_y, tau_1, tau_2, tau_3) rolling along x at rate w_roll.
    z = ca.SX.sym("z", 5)
    w_roll = ca.SX.sym("w_roll")
    trim_state = ca.vertcat(0, 0, z[0], z[1], 0, 0, w_roll, 0, 0, 0)
    derived = Derivation(system, x, u, p, f_p, f_w_p, ca.vertcat(*spins), ca.DM.ones(3),
                         FrictionModel("none"),
                         None, trim=(z, w_roll, trim_state, z[2:]))
    heading = ("psi_z", (("theta_x", "theta_y"), ("theta_x_dot", "theta_y_dot")))
    return assemble_model("spatial", SPATIAL_LAYOUT, derived, integral_outputs=np.eye(10)[[0, 1, 4]],
                          heading=heading, params=params, slope_rad=float(slope), drive=drive)
