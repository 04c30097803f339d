"""Euler–Lagrange equations from CasADi expressions.

Every model of the workbench is built here from its kinetic energy T(q, q̇), potential energy U(q)
and generalized forces, never from hand-typed accelerations. With p = ∂T/∂q̇ the equations

    d/dt(∂T/∂q̇) − ∂T/∂q + ∂U/∂q = Q

become M(q) q̈ = Q − (∂p/∂q) q̇ + ∂T/∂q − ∂U/∂q, with M = ∂²T/∂q̇² (exact for any T that does not
depend explicitly on time).

Constrained rates. Some bodies turn through angles that are not coordinates of the model but are
tied to them by a velocity constraint r = H(q) q̇: an omniwheel's spin φ̇_i rolls on the ball. If
the constraint is integrable (H = ∂φ/∂q for some φ(q), as the planar model's wheel), φ is a
function of q and substituting r into T is exact. If it is not (the 3-D omniwheels: rolling the
ball along θx at two headings spins a wheel by different amounts), substituting r into T and
applying Euler–Lagrange to q drops a term. Lagrange–d'Alembert with the angles φ as extra
coordinates and the constraint φ̇ = H q̇ (virtual displacements δφ = H δq) gives, after
eliminating φ̈ and the constraint forces,

    E_q[T(q, q̇, Hq̇)] = Q + Σ_i p_i (D_i − D_iᵀ) q̇,   p_i = ∂T/∂r_i,   (D_i)_jk = ∂H_ij/∂q_k

with E_q the Euler–Lagrange operator of the substituted energy: the naive equations plus a term
that is quadratic in the rates and does no work (D_i − D_iᵀ is skew), so energy conservation,
the linearization at rest and motions along one axis cannot reveal its absence. It vanishes
exactly when every H_i is a gradient (D_i symmetric). :func:`euler_lagrange` adds it for the
rates it is given as ``constrained_rates``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca

__all__ = [
    "MechanicalSystem",
    "euler_lagrange",
    "virtual_work_force",
    "power_force",
    "rayleigh_force",
]


@dataclass(frozen=True)
class MechanicalSystem:
    """Symbolic equations of motion ``mass_matrix @ q̈ = bias``.

    Attributes
    ----------
    q, qd : casadi.SX
        Generalized coordinates and velocities (column vectors).
    mass_matrix : casadi.SX
        M(q), symmetric positive definite for a physical system.
    bias : casadi.SX
        Right-hand side: generalized forces minus Coriolis/centripetal and gravity terms.
    kinetic, potential : casadi.SX
        Kinetic and potential energy [J].
    """

    q: ca.SX
    qd: ca.SX
    mass_matrix: ca.SX
    bias: ca.SX
    kinetic: ca.SX
    potential: ca.SX

    def accelerations(self, extra_force: ca.SX | None = None) -> ca.SX:
        """q̈ = M⁻¹ (bias + extra_force), symbolically."""
        rhs = self.bias if extra_force is None else self.bias + extra_force
        return ca.solve(self.mass_matrix, rhs)


def euler_lagrange(
    q: ca.SX,
    qd: ca.SX,
    kinetic: ca.SX,
    potential: ca.SX,
    generalized_force: ca.SX,
    constrained_rates: tuple[ca.SX, ca.SX] | None = None,
) -> MechanicalSystem:
    """Derive ``M(q) q̈ = bias(q, q̇)`` from the energies.

    Parameters
    ----------
    q, qd : casadi.SX
        Column vectors of generalized coordinates [rad or m] and their rates.
    kinetic : casadi.SX
        Scalar kinetic energy T(q, q̇) [J]; with ``constrained_rates``, T(q, q̇, r).
    potential : casadi.SX
        Scalar potential energy U(q) [J].
    generalized_force : casadi.SX
        Non-conservative generalized forces Q, same length as q [N m or N].
    constrained_rates : (r, rates), optional
        Symbols r appearing in ``kinetic`` for rates that are not derivatives of coordinates, and
        their values ``rates`` = H(q) q̇ (linear in q̇). They are substituted and the
        Lagrange–d'Alembert term of the module docstring is added, so the constraint need not
        be integrable.

    Returns
    -------
    MechanicalSystem
        ``kinetic`` there is T with the constrained rates substituted.
    """
    correction = ca.SX.zeros(q.shape[0], 1)
    if constrained_rates is not None:
        r, rates = constrained_rates
        impulses = ca.substitute(ca.gradient(kinetic, r), r, rates)  # p_i = ∂T/∂r_i
        kinetic = ca.substitute(kinetic, r, rates)
        for i in range(r.shape[0]):
            h = ca.gradient(rates[i], qd)  # row i of H, a function of q
            D = ca.jacobian(h, q)
            correction += impulses[i] * ((D - D.T) @ qd)
    momentum = ca.gradient(kinetic, qd)
    mass_matrix = ca.jacobian(momentum, qd)
    momentum_rate_from_q = ca.jtimes(momentum, q, qd)
    bias = (
        generalized_force
        - momentum_rate_from_q
        + ca.gradient(kinetic, q)
        - ca.gradient(potential, q)
        + correction
    )
    return MechanicalSystem(q, qd, mass_matrix, bias, kinetic, potential)


def virtual_work_force(q: ca.SX, torques_and_angles: Sequence[tuple[ca.SX, ca.SX]]) -> ca.SX:
    """Generalized force of torques acting through angles: Q = Σ τ_k ∂α_k/∂q.

    Each pair is a torque τ_k [N m] and the angle α_k(q) [rad] through which it does work
    (δW = τ_k δα_k), so a torque between two bodies is given once with their relative angle.
    """
    force = ca.SX.zeros(q.shape[0], 1)
    for torque, angle in torques_and_angles:
        force += torque * ca.gradient(angle, q)
    return force


def power_force(qd: ca.SX, torques_and_rates: Sequence[tuple[ca.SX, ca.SX]]) -> ca.SX:
    """Generalized force of torques acting through rates linear in q̇: Q = Σ τ_k ∂ω_k/∂q̇.

    For rotations that are not derivatives of a coordinate (an omniwheel's spin relative to the
    body, say), the power τ·ω = Qᵀq̇ defines the generalized force; for ω = dα/dt it equals
    :func:`virtual_work_force`.
    """
    force = ca.SX.zeros(qd.shape[0], 1)
    for torque, rate in torques_and_rates:
        force += torque * ca.gradient(rate, qd)
    return force


def rayleigh_force(qd: ca.SX, dissipation: ca.SX) -> ca.SX:
    """Generalized damping force −∂D/∂q̇ of a Rayleigh dissipation function D(q̇) [W/2]."""
    return -ca.gradient(dissipation, qd)
