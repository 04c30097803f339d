"""Equations of motion from the bodies' velocities (Kane's method), in compact expressions.

:mod:`workbench.models.lagrange` differentiates the kinetic energy twice; for a body whose
attitude is a product of three rotations the expressions it leaves are large (the 3-D model's
mass matrix takes 2 200 operations, its right-hand side 3 600), and every Jacobian of the
dynamics an MPC evaluates grows with them. Here each body enters through its velocity, which is
linear in the rates q̇ (generalized speeds u = q̇):

* a point mass m at r(q): v = J q̇ with J = ∂v/∂q̇, its acceleration J q̈ + (∂v/∂q) q̇;
* a rigid rotation with angular velocity ω = J_ω q̇ in the frame where its inertia I is constant
  (body axes; any frame for an isotropic body): Euler's I ω̇ + ω × I ω;
* a rotor of axial inertia J_r (no transverse inertia) about an axis a fixed in a carrier that
  turns at ω_c, with total axial rate s = h q̇: angular momentum J_r s a, whose rate is
  J_r (ṡ a + s ω_c × a).

Kane's equations Σ (∂v/∂q̇)ᵀ m a + Σ (∂ω/∂q̇)ᵀ (I ω̇ + ω × I ω) = Q − ∂U/∂q then read
M(q) q̈ = bias(q, q̇) with

    M    = Σ m Jᵀ J + Σ J_ωᵀ I J_ω + Σ J_r hᵀ h
    bias = Q − ∂U/∂q − Σ m Jᵀ (∂v/∂q) q̇ − Σ J_ωᵀ (I (∂ω/∂q) q̇ + ω × I ω)
           − Σ J_r (hᵀ (∂s/∂q) q̇ + s J_cᵀ (ω_c × a))

(the rotor's partial angular velocity is (1 − a aᵀ) J_c + a h, J_c = ∂ω_c/∂q̇; |a| = 1). The
rates need not be derivatives of coordinates, so a rate tied to q̇ by a non-integrable rolling
constraint (an omniwheel's spin) is simply a rotor's s = h(q) q̇: Kane's equations hold for
generalized speeds as they are, with no Lagrange–d'Alembert term to add. The same physics as the
energy route, in far fewer operations (the 3-D model's tests check the two against each other
and against a constrained formulation with the wheel angles as coordinates).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca

from workbench.models.lagrange import MechanicalSystem

__all__ = ["Inertia", "point_mass", "rigid_rotation", "rigid_body", "rotor", "rotors", "kane_system"]


@dataclass(frozen=True)
class Inertia:
    """One body's share of the equations of motion.

    Attributes
    ----------
    mass_matrix : casadi.SX
        Its part of M(q) [kg m² or kg].
    inertial : casadi.SX
        Its velocity-dependent inertia terms (the part of the generalized inertia force that
        does not multiply q̈), on the left-hand side [N m or N].
    kinetic : casadi.SX
        Its kinetic energy [J].
    """

    mass_matrix: ca.SX
    inertial: ca.SX
    kinetic: ca.SX


def point_mass(mass, position: ca.SX, q: ca.SX, qd: ca.SX) -> Inertia:
    """A mass ``mass`` [kg] at ``position`` r(q) [m] (any fixed frame)."""
    v = ca.jtimes(position, q, qd)
    J = ca.jacobian(v, qd)
    return Inertia(mass * (J.T @ J), mass * (J.T @ ca.jtimes(v, q, qd)), 0.5 * mass * ca.dot(v, v))


def rigid_rotation(inertia, omega: ca.SX, q: ca.SX, qd: ca.SX) -> Inertia:
    """A body turning at ``omega`` (3, linear in q̇) [rad/s], in the frame where its inertia
    ``inertia`` (3 × 3) [kg m²] is constant; a scalar ``inertia`` is an isotropic body (a
    uniform ball: any frame, no gyroscopic term)."""
    J = ca.jacobian(omega, qd)
    acceleration = ca.jtimes(omega, q, qd)
    if ca.SX(inertia).numel() == 1:
        return Inertia(inertia * (J.T @ J), inertia * (J.T @ acceleration),
                       0.5 * inertia * ca.dot(omega, omega))
    momentum = inertia @ omega
    rate = inertia @ acceleration + ca.cross(omega, momentum)
    return Inertia(J.T @ inertia @ J, J.T @ rate, 0.5 * ca.dot(omega, momentum))


def rotor(inertia, axis: ca.SX, rate: ca.SX, carrier_omega: ca.SX, q: ca.SX,
          qd: ca.SX) -> Inertia:
    """A rotor of axial inertia ``inertia`` [kg m²] about the unit ``axis`` (3) fixed in a
    carrier turning at ``carrier_omega`` (3, same frame) [rad/s], its total axial rate ``rate``
    (linear in q̇: the carrier's a·ω_c plus the spin relative to it) [rad/s]."""
    h = ca.jacobian(rate, qd)
    J_c = ca.jacobian(carrier_omega, qd)
    inertial = inertia * (h.T @ ca.jtimes(rate, q, qd)
                          + rate * (J_c.T @ ca.cross(carrier_omega, axis)))
    return Inertia(inertia * (h.T @ h), inertial, 0.5 * inertia * rate ** 2)


def rotors(inertia, axes: Sequence[ca.SX], rate: ca.SX, carrier_omega: ca.SX, q: ca.SX,
           qd: ca.SX) -> Inertia:
    """Identical rotors (:func:`rotor`) on the unit ``axes`` a_i, whose total axial rates are
    the projections s_i = a_i · v of one ``rate`` vector v (3, linear in q̇) [rad/s].

    Their sum, in one pass: with G = Σ a_i a_iᵀ and K = ∂v/∂q̇, M = J_r Kᵀ G K and the inertia
    terms J_r (Kᵀ G (∂v/∂q) q̇ + J_cᵀ (ω_c × G v)) (since Σ s_i a_i = G v).
    """
    G = ca.SX.zeros(3, 3)
    for axis in axes:
        G += axis @ axis.T
    K = ca.jacobian(rate, qd)
    J_c = ca.jacobian(carrier_omega, qd)
    Gv = G @ rate
    inertial = inertia * (K.T @ (G @ ca.jtimes(rate, q, qd)) + J_c.T @ ca.cross(carrier_omega, Gv))
    return Inertia(inertia * (K.T @ G @ K), inertial, 0.5 * inertia * ca.dot(rate, Gv))


def rigid_body(mass, centre: ca.SX, inertia, omega: ca.SX, q: ca.SX, qd: ca.SX) -> Inertia:
    """A rigid body of ``mass`` [kg] with its centre of mass at ``centre`` [m], turning at
    ``omega`` with ``inertia`` about its centre (:func:`point_mass` + :func:`rigid_rotation`)."""
    parts = (point_mass(mass, centre, q, qd), rigid_rotation(inertia, omega, q, qd))
    return Inertia(parts[0].mass_matrix + parts[1].mass_matrix,
                   parts[0].inertial + parts[1].inertial, parts[0].kinetic + parts[1].kinetic)


def kane_system(q: ca.SX, qd: ca.SX, bodies: Sequence[Inertia], potential: ca.SX,
                generalized_force: ca.SX) -> MechanicalSystem:
    """``M(q) q̈ = bias`` of these bodies (see the module docstring).

    Parameters
    ----------
    q, qd : casadi.SX
        Generalized coordinates [rad or m] and their rates (the generalized speeds).
    bodies : sequence of Inertia
        From :func:`point_mass`, :func:`rigid_rotation`, :func:`rigid_body`, :func:`rotor` and
        :func:`rotors`.
    potential : casadi.SX
        Potential energy U(q) [J].
    generalized_force : casadi.SX
        Non-conservative generalized forces Q [N m or N].
    """
    n = q.shape[0]
    mass_matrix = ca.SX.zeros(n, n)
    inertial = ca.SX.zeros(n, 1)
    kinetic = ca.SX(0)
    for body in bodies:
        mass_matrix += body.mass_matrix
        inertial += body.inertial
        kinetic += body.kinetic
    bias = generalized_force - ca.gradient(potential, q) - inertial
    return MechanicalSystem(q, qd, mass_matrix, bias, kinetic, potential)
