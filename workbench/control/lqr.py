"""Linear-quadratic regulators: continuous, discrete (ZOH), with integral action.

Integral action follows the thesis (5.3): the reference ball rate is integrated to θ_ref, the plant
is augmented with z = ∫(θ − θ_ref) dt, and the control law is

    u = u_trim − K_x (x − x_ref) − K_z z,

with x_ref the trim state moved by θ_ref and θ̇_ref. The design functions are dimension-agnostic:
they work on any (A, B) and any number of integrated outputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from workbench.control.analysis import ball_angle_output
from workbench.models.base import Model, TrimPoint
from workbench.numerics.riccati import solve_care
from workbench.numerics.trims import static_linearization, static_trim

__all__ = [
    "LqrDesign",
    "StateFeedback",
    "augment_integral",
    "design_lqr",
    "lqr_gain",
    "riccati_residual",
    "spectral_margin",
    "INTEGRAL_STATE",
]

INTEGRAL_STATE = "theta_int"


@dataclass(frozen=True)
class StateFeedback:
    """A linear state-feedback design: u = u_trim − K (x_aug − x_aug_ref).

    What every linear gain has, however it was found (one Riccati equation, planes designed one
    by one, a robust synthesis): the law, the design model and its closed loop.

    Attributes
    ----------
    K : numpy.ndarray, shape (nu, n)
        Gain on the (augmented) state [N m per state unit].
    poles_s : numpy.ndarray
        Closed-loop eigenvalues in the s-plane (log(z)/dt for discrete designs) [rad/s].
    A, B : numpy.ndarray
        Continuous-time (augmented) design matrices.
    state_names : tuple of str
        Augmented state order; the integral states (``theta_int``, ...) are last when present.
    integral : bool
        Whether the design has integral action.
    dt_s : float or None
        Controller sample time the gain was designed for [s]; None for a continuous design.
    trim : TrimPoint
        Operating point of the linearization (x_trim, u_trim).
    C_int : numpy.ndarray
        Output rows integrated by the integral states (empty without integral action).
    """

    K: np.ndarray
    poles_s: np.ndarray
    A: np.ndarray
    B: np.ndarray
    state_names: tuple[str, ...]
    integral: bool
    dt_s: float | None
    trim: TrimPoint
    C_int: np.ndarray

    @property
    def n_plant(self) -> int:
        """Number of plant states (without the integral states)."""
        return self.A.shape[0] - self.C_int.shape[0]

    @property
    def K_state(self) -> np.ndarray:
        """Gain on the plant states, K_x."""
        return self.K[:, : self.n_plant]

    @property
    def K_integral(self) -> np.ndarray:
        """Gain on the integral states, K_z (empty without integral action)."""
        return self.K[:, self.n_plant :]

    @property
    def stable(self) -> bool:
        """All closed-loop poles strictly stable."""
        return bool(np.all(self.poles_s.real < 0))


@dataclass(frozen=True)
class LqrDesign(StateFeedback):
    """A state feedback that is the optimum of one LQR problem.

    Attributes
    ----------
    S : numpy.ndarray, shape (n, n)
        Stabilizing solution of the continuous or discrete algebraic Riccati equation.
    poles : numpy.ndarray
        Closed-loop eigenvalues: s-plane [rad/s] for continuous, z-plane for discrete designs.
    Ad, Bd : numpy.ndarray or None
        The zero-order-hold discretization of A, B (discrete designs only).
    Q, R : numpy.ndarray
        Weights.

    See :class:`StateFeedback` for the rest.
    """

    S: np.ndarray
    poles: np.ndarray
    Ad: np.ndarray | None
    Bd: np.ndarray | None
    Q: np.ndarray
    R: np.ndarray

    def __repr__(self) -> str:
        kind = "continuous" if self.dt_s is None else f"discrete, dt={self.dt_s:g} s"
        worst = float(np.max(self.poles_s.real))
        return (f"LqrDesign({kind}, K {self.K.shape[0]}×{self.K.shape[1]} over "
                f"{self.state_names}, slowest pole Re = {worst:.4g} rad/s, "
                f"integral={self.integral})")


def augment_integral(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Augment ẋ = Ax + Bu with ż = Cx (thesis eq. 5.4).

    Returns
    -------
    A_aug : numpy.ndarray
        ``[[A, 0], [C, 0]]``.
    B_aug : numpy.ndarray
        ``[[B], [0]]``.
    """
    n, m = A.shape[0], C.shape[0]
    # (Filled in place: np.block's generality costs more than the copy, once per design.)
    A_aug = np.zeros((n + m, n + m), dtype=np.result_type(A, C, float))
    A_aug[:n, :n] = A
    A_aug[n:, :n] = C
    B_aug = np.zeros((n + m, B.shape[1]), dtype=np.result_type(B, float))
    B_aug[:n] = B
    return A_aug, B_aug


def lqr_gain(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, *, dt_s: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Optimal gain and Riccati solution.

    Parameters
    ----------
    A, B : numpy.ndarray
        Continuous-time matrices (discretized by zero-order hold when ``dt_s`` is given).
    Q, R : numpy.ndarray
        State and input weights.
    dt_s : float, optional
        Sample time [s] for a discrete design.

    Returns
    -------
    K, S : numpy.ndarray
        u = −K x minimizes ∫ xᵀQx + uᵀRu dt (continuous) or Σ xᵀQx + uᵀRu (discrete).
    """
    if dt_s is None:
        S = solve_care(A, B, Q, R)  # scipy.linalg.solve_continuous_are's answer, bit for bit
        K = np.linalg.solve(R, B.T @ S)
    else:
        Ad, Bd = zoh(A, B, dt_s)
        S = sla.solve_discrete_are(Ad, Bd, Q, R)
        K = np.linalg.solve(R + Bd.T @ S @ Bd, Bd.T @ S @ Ad)
    return K, S


def zoh(A: np.ndarray, B: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization (exact for piecewise-constant input)."""
    n, m = B.shape
    from scipy.signal import cont2discrete  # here: scipy.signal takes most of a second to import

    Ad, Bd, *_ = cont2discrete((A, B, np.eye(n), np.zeros((n, m))), dt_s, method="zoh")
    return Ad, Bd


def design_lqr(
    model: Model,
    *,
    Q: np.ndarray,
    R: np.ndarray,
    integral: bool = False,
    discrete_hz: float | None = None,
    trim: TrimPoint | None = None,
) -> LqrDesign:
    """LQR design on a model linearized at a trim point.

    Parameters
    ----------
    model : Model
    Q : numpy.ndarray, shape (n, n)
        State weight; n = nx, or nx + 1 with integral action (integral state last).
    R : numpy.ndarray, shape (nu, nu)
        Input weight [1/(N m)^2].
    integral : bool
        Augment with z = ∫(θ − θ_ref) dt (thesis 5.3).
    discrete_hz : float, optional
        Controller sample rate [Hz] for a discrete (ZOH) design; continuous if omitted.
    trim : TrimPoint, optional
        Operating point (default: the model's static equilibrium).

    Returns
    -------
    LqrDesign

    Raises
    ------
    ValueError
        For weights of the wrong shape, Q not symmetric positive semi-definite, R not positive
        definite, a non-positive sample rate, or a Riccati equation without stabilizing solution.
    """
    static = trim is None
    trim = static_trim(model) if static else trim
    if not trim.success:
        raise ValueError(f"cannot design at the trim point: {trim.message}")
    # (At the static trim, the memoized Jacobians: a sweep files a chunk's in one call.)
    A, B = ([np.array(m) for m in static_linearization(model)] if static
            else model.linearize(trim.x, trim.u))
    names = model.state_names
    C_int = np.zeros((0, model.nx))
    if integral:
        C_int = ball_angle_output(model)
        A, B = augment_integral(A, B, C_int)
        names = names + model.integral_names
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    R = np.atleast_2d(np.asarray(R, dtype=float))
    _check_weights(Q, R, A.shape[0], B.shape[1])
    dt_s = None
    if discrete_hz is not None:
        if not discrete_hz > 0:
            raise ValueError(f"discrete_hz: must be > 0, got {discrete_hz!r}")
        dt_s = 1.0 / discrete_hz
    try:
        K, S = lqr_gain(A, B, Q, R, dt_s=dt_s)
    except (np.linalg.LinAlgError, ValueError) as err:
        raise ValueError(f"no stabilizing LQR solution for these weights: {err}") from None
    if dt_s is None:
        Ad = Bd = None
        poles = np.linalg.eigvals(A - B @ K)
        poles_s = poles
    else:
        Ad, Bd = zoh(A, B, dt_s)
        poles = np.linalg.eigvals(Ad - Bd @ K)
        poles_s = np.log(poles.astype(complex)) / dt_s
    order = np.argsort(poles_s.real)
    return LqrDesign(
        K=K, S=S, poles=poles[order], poles_s=poles_s[order], A=A, B=B, Ad=Ad, Bd=Bd, Q=Q, R=R,
        state_names=names, integral=integral, dt_s=dt_s, trim=trim, C_int=C_int,
    )


def riccati_residual(design: LqrDesign) -> float:
    """Relative residual of the Riccati equation the design solved (≈ 1e-12 when right).

    Continuous: ‖AᵀS + SA − SBR⁻¹BᵀS + Q‖ / ‖Q‖; discrete: the DARE residual likewise.
    """
    S, Q, R = design.S, design.Q, design.R
    if design.dt_s is None:
        A, B = design.A, design.B
        res = A.T @ S + S @ A - S @ B @ np.linalg.solve(R, B.T @ S) + Q
    else:
        A, B = design.Ad, design.Bd
        gain_term = A.T @ S @ B @ np.linalg.solve(R + B.T @ S @ B, B.T @ S @ A)
        res = A.T @ S @ A - S - gain_term + Q
    return float(np.linalg.norm(res) / max(np.linalg.norm(Q), 1e-300))


def _check_weights(Q: np.ndarray, R: np.ndarray, n: int, m: int) -> None:
    if Q.shape != (n, n):
        raise ValueError(f"Q: expected shape ({n}, {n}), got {Q.shape}")
    if R.shape != (m, m):
        raise ValueError(f"R: expected shape ({m}, {m}), got {R.shape}")
    if not (np.isfinite(Q).all() and np.isfinite(R).all()):
        raise ValueError("Q, R: must be finite")
    smallest_q = _smallest_eigenvalue(Q)
    if smallest_q is None or smallest_q < -1e-12 * max(1.0, np.abs(Q).max()):
        raise ValueError("Q: must be symmetric positive semi-definite")
    smallest_r = _smallest_eigenvalue(R)
    if smallest_r is None or smallest_r <= 0:
        raise ValueError("R: must be symmetric positive definite")


def _smallest_eigenvalue(M: np.ndarray) -> float | None:
    """The smallest eigenvalue of a symmetric matrix, None for one that is not symmetric; of a
    diagonal one (Bryson weights, ``q_diag``) its smallest entry, without an eigenvalue solver
    (a sweep checks the weights of every case)."""
    diagonal = M.diagonal()
    # No nonzero off the diagonal (the caller has checked that M is finite).
    if np.count_nonzero(M) == np.count_nonzero(diagonal):
        return float(diagonal.min())
    if not np.allclose(M, M.T):
        return None
    return float(np.min(np.linalg.eigvalsh(M)))


def spectral_margin(model: Model, design: StateFeedback) -> float:
    """−max Re(eig) of the closed loop of ``design``'s gain on ``model`` linearized at its own
    static trim [rad/s] (discrete designs: −ln(spectral radius)/dt); −inf without a trim.

    The gain may come from another model (a fixed gain judged on a changed robot).
    """
    if not static_trim(model).success:
        return -math.inf
    A, B = static_linearization(model)
    if design.integral:
        A, B = augment_integral(A, B, ball_angle_output(model))
    Acl = A - B @ design.K
    if design.dt_s is not None:
        Ad, Bd = zoh(A, B, design.dt_s)
        radius = np.max(np.abs(np.linalg.eigvals(Ad - Bd @ design.K)))
        return -math.log(radius) / design.dt_s if radius > 0 else math.inf
    return -float(np.max(np.linalg.eigvals(Acl).real))
