"""The sampled-data closed loop of a linear law, exactly: sample rate, delay and current loop.

The robot is continuous, the controller discrete: it samples x_k every T, computes u_k, and u_k
acts from t_k + τ on (:mod:`workbench.sim.timing`, τ = m T + δ). Linearized at the plant's static
trim, one period maps the stacked state ξ_k = (x_k, current-loop torques, controller state c_k,
the last ``m + (δ > 0)`` commands) linearly to ξ_{k+1}:

    x_{k+1} = Φ x_k + Γ_early u_{k−m−1} + Γ_late u_{k−m},
    Φ = e^{AT},  Γ_late = ∫_0^{T−δ} e^{As} ds B,  Γ_early = e^{A(T−δ)} ∫_0^{δ} e^{As} ds B,

with u_k and c_{k+1} the law's exact Jacobians (CasADi, on the very function the compiled loop
runs). With an inductive motor (``Drive.motor.inductance_H > 0``) each input reaches the robot
through its current loop, τ̇ = ω_c (u − τ), which joins A. Nothing is approximated (no Padé):
stability is the spectral radius of the period map being below 1, and the margin
−ln(ρ)/T [1/s] continues the continuous spectral abscissa.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.models.base import Model
from workbench.numerics.hold import hold_integrals
from workbench.sim.protocol import Controller
from workbench.sim.timing import NO_DELAY, DelaySplit, LoopTiming

__all__ = ["SampledLoop", "sampled_closed_loop"]


@dataclass(frozen=True)
class SampledLoop:
    """The linear map of one controller period of the closed loop.

    Attributes
    ----------
    matrix : numpy.ndarray
        ξ_{k+1} = matrix ξ_k (deviations from the trim).
    block_names : tuple of str
        What the blocks of ξ are, in order (states, ``current_loop``, ``controller``,
        ``delay_line``).
    period_s : float
        T [s].
    split : DelaySplit
        The delay as whole periods and remainder.
    measurement_input : numpy.ndarray, shape (n, nx)
        How an error e_k in the state the law reads at sample k moves ξ_{k+1}
        (ξ_{k+1} = matrix ξ_k + measurement_input e_k).
    """

    matrix: np.ndarray
    block_names: tuple[str, ...]
    period_s: float
    split: DelaySplit
    measurement_input: np.ndarray

    def measurement_response(self, from_state: int, to_state: int,
                             frequency_hz: np.ndarray) -> np.ndarray:
        """T(e^{jωT}) from an error on measured state ``from_state`` to the true state
        ``to_state`` (indices in the model's state order), at the samples [-]."""
        n = self.matrix.shape[0]
        out = []
        for f in np.atleast_1d(frequency_hz):
            z = np.exp(2j * math.pi * f * self.period_s)
            response = np.linalg.solve(z * np.eye(n) - self.matrix,
                                       self.measurement_input[:, from_state])
            out.append(response[to_state])
        return np.array(out)

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of the period map (z-plane)."""
        return np.linalg.eigvals(self.matrix)

    @property
    def spectral_radius(self) -> float:
        """Largest |pole|; below 1 is stable."""
        return float(np.max(np.abs(self.poles)))

    @property
    def margin_per_s(self) -> float:
        """−ln(spectral radius)/T [1/s]: > 0 stable (inf for a deadbeat loop)."""
        radius = self.spectral_radius
        return math.inf if radius == 0 else -math.log(radius) / self.period_s


def _law_jacobians(controller: Controller, model: Model, x_at: np.ndarray):
    law = controller.compiled_law()
    if law is None:
        raise ValueError("the sampled-data analysis needs a controller with a compiled law "
                         "(a linear state feedback)")
    x = ca.SX.sym("x", model.nx)
    c = ca.SX.sym("c", law.c0.size)
    r = ca.DM.zeros(len(model.reference_states))
    u, c_next = law.function(x, c, r, ca.DM(law.theta))
    jac = ca.Function("law_jacobians", [x, c], [ca.jacobian(u, x), ca.jacobian(u, c),
                                                 ca.jacobian(c_next, x), ca.jacobian(c_next, c)])
    Ux, Uc, Cx, Cc = (np.array(v).reshape(shape) for v, shape in zip(
        jac(x_at, law.c0), ((model.nu, model.nx), (model.nu, law.c0.size),
                            (law.c0.size, model.nx), (law.c0.size, law.c0.size))))
    return Ux, Uc, Cx, Cc


def sampled_closed_loop(model: Model, controller: Controller,
                        timing: LoopTiming | None = None) -> SampledLoop:
    """The exact period map of ``controller`` on ``model`` linearized at its static trim.

    Parameters
    ----------
    model : Model
        The plant (its drive: an inductive motor adds its current loop).
    controller : Controller
        A controller with a compiled law (LQR); its ``dt_s`` is the period T.
    timing : LoopTiming, optional
        Delays (default: none).

    Raises
    ------
    ValueError
        Without a trim, or for a controller without a compiled law.
    """
    trim = model.trim()
    if not trim.success:
        raise ValueError(f"no trim to linearize at: {trim.message}")
    T = controller.dt_s
    split = NO_DELAY if timing is None else timing.split(T)
    A, B = model.linearize(trim.x, trim.u)
    nx, nu = model.nx, model.nu
    motor = model.drive.motor
    lag = motor is not None and motor.inductance_H > 0
    if lag:
        omega_c = 2 * math.pi * motor.current_loop_bandwidth_Hz
        A = np.block([[A, B], [np.zeros((nu, nx)), -omega_c * np.eye(nu)]])
        B = np.vstack([np.zeros((nx, nu)), omega_c * np.eye(nu)])
    n_plant = A.shape[0]
    Ux, Uc, Cx, Cc = _law_jacobians(controller, model, trim.x)
    nc = Cc.shape[0]
    nb = split.buffered
    n = n_plant + nc + nb * nu
    delta = split.fraction_s
    Phi_late, Gamma_late = hold_integrals(A, B, T - delta)
    Phi_early, Gamma_early_part = hold_integrals(A, B, delta)
    Phi = Phi_late @ Phi_early
    Gamma_early = Phi_late @ Gamma_early_part

    def slot(j: int) -> np.ndarray:
        """Rows giving command slot j of (u_{k−nb}, …, u_{k−1}, u_k) from ξ_k."""
        rows = np.zeros((nu, n))
        if j < nb:
            start = n_plant + nc + j * nu
            rows[:, start:start + nu] = np.eye(nu)
        else:
            rows[:, :nx] = Ux
            rows[:, n_plant:n_plant + nc] = Uc
        return rows

    m = split.periods
    M = np.zeros((n, n))
    M[:n_plant, :n_plant] = Phi
    M[:n_plant] += Gamma_late @ slot(nb - m)
    if delta > 0:
        M[:n_plant] += Gamma_early @ slot(nb - m - 1)
    M[n_plant:n_plant + nc, :nx] = Cx
    M[n_plant:n_plant + nc, n_plant:n_plant + nc] = Cc
    for j in range(nb):
        M[n_plant + nc + j * nu:n_plant + nc + (j + 1) * nu] = slot(j + 1)
    # A measurement error e changes u_k by Ux e and c_{k+1} by Cx e; u_k reaches the plant (or
    # the delay line's newest slot) as the law's own command does.
    N = np.zeros((n, nx))
    if nb == 0:
        N[:n_plant] = Gamma_late @ Ux
    else:
        N[n_plant + nc + (nb - 1) * nu:n_plant + nc + nb * nu] = Ux
        if m == 0 and delta > 0:  # u_k itself acts over the period's late part
            N[:n_plant] = Gamma_late @ Ux
    N[n_plant:n_plant + nc] = Cx
    blocks = ("states",) + (("current_loop",) if lag else ()) + (("controller",) if nc else ()) \
        + (("delay_line",) if nb else ())
    return SampledLoop(M, blocks, T, split, N)
