"""The MPC's optimal-control problem as typed records every back end reads, and its prediction.

Optimal-control problem (direct multiple shooting, RK4 over each step of ``dt_s``, horizon N):

    min  Σ_k (x_k − x_ref,k)ᵀ Q (x_k − x_ref,k) + (u_k − u_trim)ᵀ R (u_k − u_trim)
         + (x_N − x_ref,N)ᵀ P (x_N − x_ref,N) + ρ s
    s.t. x_0 = x̂,  x_{k+1} = F(x_k, u_k)                       (multiple-shooting continuity)
         |u_k| ≤ torque_limit_Nm,  |u_k − u_{k−1}| ≤ rate · dt    (optional rate limit)
         |ψ_k| ≤ tilt_limit + s,  s ≥ 0                          (soft tilt bound, exact L∞ penalty)
         |u_k,i + κ_i c_i² ω_i(x_k)| ≤ |c_i| β_i                  (a motor's voltage limit)

The last rows exist when the model's drive has a motor (:class:`DriveEnvelope`): with the supply
voltage V, the wheel torque τ = u/c and speed c ω (c the model's input gearing), the back-EMF
bound n η k_t (±V − k_t n c ω)/R on τ is this row, linear in u and in the drive rate ω(x) —
exact in the IPOPT back end, ω linearized per stage at the current plan in the RTI back end.

The state is the plant state plus, with integral action, z = ∫(θ − θ_ref) dt (predicted exactly
like the LQR's augmented state). F is RK4 on the model's smooth-friction form (``f_smooth_p``).
"""

from __future__ import annotations

import functools

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.control.lqr import LqrDesign
from workbench.control.mpc.config import MpcConfig
from workbench.models.base import Model
from workbench.numerics.rk4 import rk4, rk4_combine_function, rk4_sensitivity

__all__ = ["MpcProblem", "DriveEnvelope", "Plan", "SolveResult", "StepData", "stage_function",
           "stage_linearization", "drive_envelope", "drive_rate_linearization"]


@dataclass(frozen=True)
class DriveEnvelope:
    """The voltage rows of a motor drive: |u_i + speed_gain_i ω_i(x)| ≤ bound_i.

    Attributes
    ----------
    speed_gain : numpy.ndarray, shape (nu,)
        κ c² = n η k_t · k_t n / R · c² [N m s/rad] (torque lost per rad/s of drive rate).
    bound_Nm : numpy.ndarray, shape (nu,)
        |c| n η k_t V / R: the stall torque at the input [N m].
    """

    speed_gain: np.ndarray
    bound_Nm: np.ndarray


def drive_envelope(model: Model) -> DriveEnvelope | None:
    """The voltage rows of the model's motor drive (None without a motor)."""
    motor = model.drive.motor
    if motor is None:
        return None
    c = model.input_gearing()
    per_speed = motor.torque_per_amp_Nm_A * motor.torque_constant_Nm_A * motor.gear_ratio \
        / motor.resistance_ohm
    return DriveEnvelope(per_speed * c ** 2, np.abs(c) * motor.stall_torque_Nm)


def drive_rate_linearization(model: Model, n: int) -> ca.Function:
    """(x, p) -> (ω, ∂ω/∂x) of the model's drive rates, x the (augmented, size n) MPC state."""
    x = ca.SX.sym("x", n)
    p = ca.SX.sym("p", len(model.p))
    omega = model.drive_rate_p(x[:model.nx], p)
    return ca.Function("drive_rate_lin", [x, p], [omega, ca.jacobian(omega, x)])


@dataclass(frozen=True, eq=False)
class MpcProblem:
    """Everything a back end needs to know about one MPC controller's problem.

    Attributes
    ----------
    model : Model
        Prediction model (its smooth-friction form and parameter values).
    design : LqrDesign
        The discrete LQR at the MPC step: Q and R are the MPC's weights, its Riccati solution the
        terminal weight P, its gain the initial guess and the fallback.
    config : MpcConfig
    torque_limit_Nm : float
        The resolved bound the plan keeps [N m].
    tilt_indices : tuple of int
        State rows of the tilt angles that carry the soft bound.
    envelope : DriveEnvelope or None
        The motor's voltage rows (None: the flat bound only).
    compile_mode : {"auto", "jit", "none"}
        Whether the ``rti`` back end compiles its arithmetic to C.
    threads : int
        Threads the compiled ``rti_sparse`` step linearizes the horizon's stages on (1: the
        calling thread only). An execution setting, like ``compile_mode``: the answers are the
        same bits on any number.
    """

    model: Model
    design: LqrDesign
    config: MpcConfig
    torque_limit_Nm: float
    tilt_indices: tuple[int, ...]
    envelope: DriveEnvelope | None = None
    compile_mode: str = "auto"
    threads: int = 1

    # Read several times in every step: computed once (the record is frozen).
    @functools.cached_property
    def N(self) -> int:
        """Horizon in steps."""
        return self.config.steps

    @functools.cached_property
    def n(self) -> int:
        """Predicted (augmented) state size."""
        return self.design.A.shape[0]

    @functools.cached_property
    def nu(self) -> int:
        """Number of inputs."""
        return self.model.nu

    @property
    def integral(self) -> bool:
        """Whether the state carries integral action."""
        return self.design.integral

    @property
    def soft(self) -> bool:
        """Whether the tilt bound has its exact-penalty slack."""
        return self.config.tilt_constraint == "soft"

    @property
    def rate_limited(self) -> bool:
        """Whether the torque rate is bounded."""
        return self.config.torque_rate_limit_Nm_s is not None

    @property
    def tilt_limit_rad(self) -> float:
        """The soft tilt bound [rad]."""
        return math.radians(self.config.tilt_limit_deg)

    @property
    def q_diag(self) -> np.ndarray:
        """The diagonal of Q (the back ends need a diagonal Q)."""
        return np.diag(self.design.Q)

    @property
    def structure(self) -> tuple:
        """What the compiled pieces depend on, by value (weights, gains and parameters are
        inputs, not part of it)."""
        return (self.config.dt_s, self.N, self.integral, self.design.C_int.tobytes(),
                self.rate_limited, self.envelope is not None)


@dataclass(frozen=True)
class Plan:
    """A predicted trajectory: states X (n × N+1) and inputs U (nu × N) [N m]."""

    X: np.ndarray
    U: np.ndarray


@dataclass(frozen=True)
class StepData:
    """What changes from one sample to the next.

    Attributes
    ----------
    xhat : numpy.ndarray, shape (n,)
        Measured (augmented) state.
    XR : numpy.ndarray, shape (n, N+1)
        State reference over the horizon.
    REF : numpy.ndarray, shape (n_ref, N+1)
        Reference samples (positions, then rates) over the horizon.
    u_prev : numpy.ndarray, shape (nu,)
        The input applied at the previous sample [N m] (for the rate limit).
    P : numpy.ndarray, shape (n, n)
        Terminal weight, turned into the heading frame for 3-D models.
    cold : bool
        The guess is the reference trajectory, not a shifted plan (a cold start).
    """

    xhat: np.ndarray
    XR: np.ndarray
    REF: np.ndarray
    u_prev: np.ndarray
    P: np.ndarray
    cold: bool = False


@dataclass(frozen=True)
class SolveResult:
    """The outcome of one back-end solve: failure is data.

    Attributes
    ----------
    success : bool
        The answer passed its check (KKT for the QP back ends, IPOPT's status for IPOPT).
    status : str
        Why not, or the solver's status text.
    iterations : int
        SQP iterations (RTI) or IPOPT iterations.
    plan : Plan or None
        The new plan when successful.
    preparation_s, feedback_s : float
        Time in the preparation (linearize and condense) and in the feedback (QP and check)
        phases of the RTI back end [s]; 0 for the others.
    """

    success: bool
    status: str
    iterations: int
    plan: Plan | None = None
    preparation_s: float = 0.0
    feedback_s: float = 0.0


def stage_function(model: Model, dt: float, integral: bool, C_int: np.ndarray) -> ca.Function:
    """F(x, u, p, r) -> x_next: RK4 on the (augmented) smooth-friction model over one step.

    r is the reference at the step start (positions, then rates, in the model's
    ``reference_states`` order); the positions ramp linearly inside the step.
    """
    nx = model.nx
    n_ref = len(model.reference_states)
    half = n_ref // 2
    n = nx + (C_int.shape[0] if integral else 0)
    x = ca.SX.sym("x", n)
    u = ca.SX.sym("u", model.nu)
    p = ca.SX.sym("p", len(model.p))
    r = ca.SX.sym("r", n_ref)
    C = ca.DM(C_int)

    def ode(state, tau):
        xdot = model.f_smooth_p(state[:nx], u, p)
        if not integral:
            return xdot
        return ca.vertcat(xdot, C @ state[:nx] - (r[:half] + r[half:] * tau))

    return ca.Function("F", [x, u, p, r], [rk4(ode, x, dt)],
                       ["x", "u", "p", "r"], ["x_next"])


def _augmented_jacobian(jac: ca.Function, x: ca.SX, u: ca.SX, p: ca.SX, r: ca.SX, tau: ca.SX,
                        C: ca.DM, integral: bool, half: int) -> ca.Function:
    """(x, u, p, r, τ) -> (ẋ, ∂ẋ/∂x, ∂ẋ/∂u) of the plant and, with integral action, the integral
    states ż = C x − (r_pos + r_vel τ), as one SX function."""
    nx = jac.size1_in(0)
    f, fx, fu = jac(x[:nx], u, p)
    if integral:
        n_int, nu = C.shape[0], u.shape[0]
        f = ca.vertcat(f, C @ x[:nx] - (r[:half] + r[half:] * tau))
        fx = ca.blockcat([[fx, ca.SX(nx, n_int)], [ca.SX(C), ca.SX(n_int, n_int)]])
        fu = ca.vertcat(fu, ca.SX(n_int, nu))
    return ca.Function("ode_jac_aug", [x, u, p, r, tau], [f, fx, fu])


def stage_linearization(model: Model, dt: float, integral: bool, C_int: np.ndarray,
                        inline: bool = False) -> ca.Function:
    """(x, u, p, r) -> (x_next, A, B): the step of :func:`stage_function` and its exact Jacobians.

    The continuous Jacobian is one compiled SX function called at the four RK4 stages
    (:func:`workbench.numerics.rk4.rk4_sensitivity`): from an MX graph, so the generated code
    holds it once, or with ``inline=True`` expanded into one SX expression, about 3× faster to
    evaluate (no calls, common terms shared across the stages) for four times the code.
    """
    nx, nu = model.nx, model.nu
    n_ref = len(model.reference_states)
    half = n_ref // 2
    n_int = C_int.shape[0] if integral else 0
    xs = ca.SX.sym("x", nx)
    us = ca.SX.sym("u", nu)
    ps = ca.SX.sym("p", len(model.p))
    fs = model.f_smooth_p(xs, us, ps)
    jac = ca.Function("ode_jac", [xs, us, ps], [fs, ca.jacobian(fs, xs), ca.jacobian(fs, us)])
    # The plant's and (with integral action) the integral states' derivatives and Jacobians, one
    # SX function: called at each RK4 stage, or expanded into one SX expression (inline).
    f_aug = _augmented_jacobian(jac, ca.SX.sym("x", nx + n_int), ca.SX.sym("u", nu),
                                ca.SX.sym("p", len(model.p)), ca.SX.sym("r", n_ref),
                                ca.SX.sym("tau"), ca.DM(C_int), integral, half)
    sym = ca.SX.sym if inline else ca.MX.sym
    x = sym("x", nx + n_int)
    u = sym("u", nu)
    p = sym("p", len(model.p))
    r = sym("r", n_ref)

    def ode_jac(state, tau):
        return f_aug(state, u, p, r, tau)

    if inline:
        x_next, A, B = rk4_sensitivity(ode_jac, x, dt)
    else:
        # Each stage one call of the SX function (the integral rows assembled in MX would cost
        # two transposes of the sparse blocks per stage); the products that chain the stages one
        # SX function on their sparsity (see rk4_combine_function).
        combine = rk4_combine_function(nx + n_int, f_aug.sparsity_out(0), f_aug.sparsity_out(1),
                                       f_aug.sparsity_out(2), dt)
        x_next, A, B = rk4_sensitivity(
            ode_jac, x, dt, combine=lambda x0, stages: combine(x0, *(v for st in stages for v in st)))
    return ca.Function("F_lin", [x, u, p, r], [x_next, A, B], ["x", "u", "p", "r"], ["x_next", "A", "B"])
