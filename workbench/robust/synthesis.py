"""Robust state-feedback synthesis on a polytope, and its comparison with the nominal LQR.

With W = P⁻¹ and Y = K W the decay condition becomes linear (scaled coordinates, see
:mod:`workbench.robust.scaling`):

    A_i W + W A_iᵀ − B_i Y − Yᵀ B_iᵀ + 2(α + ε) W ⪯ 0      every vertex i,

and K = Y W⁻¹ makes E = {x : xᵀ W⁻¹ x ≤ 1} invariant, with decay rate α, for every closed loop
in the hull of the vertices. Optional extra constraints:

    [ W   Yᵀ ]
    [ Y  ū² I] ⪰ 0           torque bound: |K x| ≤ u_max on E (ū = u_max in scaled units), so a
                             trajectory starting in E never saturates;
    [ 1   x0ᵀ]
    [ x0   W ] ⪰ 0           E contains the given initial states x0 (e.g. a 3° tilt).

Objectives:

``ball`` (needs a torque limit)
    maximize β subject to β I ⪯ W ⪯ w_max I: E contains every state with Σ (x_i / x_i,max)² ≤ β
    (x_i,max the Bryson maxima), the largest such ball of initial states from which the torque
    limit is never reached. w_max (``LmiSettings.max_scaled_size``) only stops the ellipsoid from
    growing without bound along directions that cost no torque.
``gain`` (without a torque limit)
    minimize μ subject to ‖Y‖₂ ≤ μ and I ⪯ W ⪯ w_max I, so ‖K̃‖₂ ≤ μ: a small gain (in
    scaled units) that achieves the decay rate on the whole polytope.

The result is verified like a certificate: K is recomputed as Y W⁻¹ and the decay rate
P = W⁻¹ proves for A_i − B_i K is checked in floating point, as are the torque bound and the
initial-state containment, before it is reported as ``certified``.

The integral state needs no special treatment: the augmented pair is stabilizable. But an
integrator costs no torque to hold, so without a decay rate α > 0 the ``ball`` objective may pick
a gain with almost no integral action (the ellipsoid then grows along z). α = 0.2 rad/s is the
default for that reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from workbench.control.lqr import zoh
from workbench.models.base import Model
from workbench.robust.box import ParameterBox
from workbench.robust.certificate import verify_lyapunov
from workbench.robust.ellipsoid import axis_limits
from workbench.robust.lmi import LmiSettings, SolveInfo, outcome, solve_lmi
from workbench.robust.polytope import Polytope, interior_systems, spectral_abscissa
from workbench.robust.records import record_dict
from workbench.robust.scaling import StateScaling

__all__ = ["GainComparison", "RobustGain", "SYNTHESIS_OBJECTIVES", "compare_gains", "robust_gain"]

SYNTHESIS_OBJECTIVES = ("ball", "gain")
_BOUND_TOL = 1e-6  # relative slack of the torque and containment checks


@dataclass(frozen=True)
class RobustGain:
    """A state-feedback gain synthesized on a polytope.

    Attributes
    ----------
    certified : bool
        Solved and verified numerically (decay, torque bound, containment).
    status : str
        One of :data:`~workbench.robust.lmi.OUTCOMES`.
    message : str
    objective : str
        ``ball`` or ``gain``.
    alpha_rad_s : float
        Decay rate guaranteed on the polytope [rad/s].
    torque_limit_Nm : float or None
        Torque bound imposed on the invariant ellipsoid [N m].
    state_names : tuple of str
    K : numpy.ndarray or None, shape (nu, n)
        Gain, u = −K x (SI), when the solver returned one.
    W : numpy.ndarray or None
        Ellipsoid shape in SI: E = {x : xᵀ W⁻¹ x ≤ 1}.
    ball_radius : float or None
        √λ_min of the scaled W: E contains every state with √Σ(x_i/x_i,max)² ≤ this.
    axis_limits : dict or None
        Largest value of each state alone inside E (SI), e.g. the tilt from which the robot is
        guaranteed to recover without reaching the torque limit (linear model).
    max_torque_Nm : float or None
        Largest |K x| over E [N m].
    min_vertex_decay_rad_s : float or None
        Smallest decay rate W⁻¹ proves over the vertices [rad/s].
    max_vertex_abscissa_rad_s : float or None
        Largest Re(eig) of the vertex closed loops with K [rad/s].
    box : ParameterBox
    scale : float
    bounds : dict
    grid_points : int
    n_vertices : int
    solve : SolveInfo or None
        None when the polytope could not be built (``model_error``).
    """

    certified: bool
    status: str
    message: str
    objective: str
    alpha_rad_s: float
    torque_limit_Nm: float | None
    state_names: tuple[str, ...]
    K: np.ndarray | None
    W: np.ndarray | None
    ball_radius: float | None
    axis_limits: dict | None
    max_torque_Nm: float | None
    min_vertex_decay_rad_s: float | None
    max_vertex_abscissa_rad_s: float | None
    box: ParameterBox
    scale: float
    bounds: dict
    grid_points: int
    n_vertices: int
    solve: SolveInfo | None

    def to_dict(self) -> dict:
        """JSON-able dict of the fields."""
        return record_dict(self)


def _psd_block(blocks) -> cp.Expression:
    block = cp.bmat(blocks)
    return 0.5 * (block + block.T)


def robust_gain(
    polytope: Polytope,
    *,
    scaling: StateScaling,
    alpha: float = 0.2,
    torque_limit_Nm: float | None = 30.0,
    initial_states: tuple = (),
    objective: str = "ball",
    settings: LmiSettings | None = None,
) -> RobustGain:
    """Synthesize a gain that gives decay rate α on every vertex (module docstring).

    Parameters
    ----------
    polytope : Polytope
    scaling : StateScaling
    alpha : float
        Decay rate to guarantee [rad/s], ≥ 0.
    torque_limit_Nm : float or None
        Bound on |u| over the invariant ellipsoid [N m]; None: no torque bound.
    initial_states : tuple of numpy.ndarray
        States (SI, augmented order; a plant-only vector is padded with zero integral states)
        the ellipsoid must contain.
    objective : {"ball", "gain"}
        ``ball`` needs ``torque_limit_Nm``; ``gain`` needs ``torque_limit_Nm=None``.
    settings : LmiSettings, optional

    Returns
    -------
    RobustGain

    Raises
    ------
    ValueError
        For an unknown objective, ``ball`` without or ``gain`` with a torque limit, a negative α
        or an initial state of the wrong size.
    """
    if objective not in SYNTHESIS_OBJECTIVES:
        raise ValueError(f"objective: {objective!r} is not one of {', '.join(SYNTHESIS_OBJECTIVES)}")
    if objective == "ball" and torque_limit_Nm is None:
        raise ValueError("objective 'ball' needs a torque limit")
    if objective == "gain" and torque_limit_Nm is not None:
        raise ValueError("objective 'gain' is posed without a torque bound (its normalization "
                         "W ⪰ I would turn the bound into a constraint on the unit ball); "
                         "pass torque_limit_Nm=None")
    if not (math.isfinite(alpha) and alpha >= 0):
        raise ValueError(f"alpha: must be finite and >= 0, got {alpha!r}")
    if torque_limit_Nm is not None and not torque_limit_Nm > 0:
        raise ValueError(f"torque_limit_Nm: must be > 0, got {torque_limit_Nm!r}")
    settings = LmiSettings() if settings is None else settings
    n, m = polytope.A.shape[1], polytope.B.shape[2]
    x0s = []
    for x0 in initial_states:
        x0 = np.asarray(x0, float)
        if x0.size < n:
            x0 = np.concatenate([x0, np.zeros(n - x0.size)])
        if x0.shape != (n,):
            raise ValueError(f"initial state: expected {n} entries, got {x0.size}")
        x0s.append(x0 / np.asarray(scaling.state))
    As, Bs = scaling.system(polytope.A, polytope.B)
    W = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((m, n))
    eye = np.eye(n)
    rate = 2.0 * (alpha + settings.decay_margin_rad_s)
    constraints = [W << settings.max_scaled_size * eye]
    for a, b in zip(As, Bs):
        lmi = a @ W - b @ Y
        constraints.append(lmi + lmi.T + rate * W << 0)
    u_bar = None
    if torque_limit_Nm is not None:
        u_bar = torque_limit_Nm / np.asarray(scaling.input)
        constraints.append(_psd_block([[W, Y.T], [Y, np.diag(u_bar**2)]]) >> 0)
    for x0 in x0s:
        col = x0[:, None]
        constraints.append(_psd_block([[np.ones((1, 1)), col.T], [col, W]]) >> 0)
    if objective == "ball":
        beta = cp.Variable()
        beta_min = settings.max_scaled_size / settings.max_condition
        constraints += [W >> beta * eye, beta >= beta_min]
        problem = cp.Problem(cp.Maximize(beta), constraints)
    else:
        mu = cp.Variable()
        constraints += [W >> eye, _psd_block([[mu * np.eye(m), Y], [Y.T, mu * eye]]) >> 0]
        problem = cp.Problem(cp.Minimize(mu), constraints)

    def evaluate():
        W_s = 0.5 * (W.value + W.value.T)
        try:
            K_s = np.linalg.solve(W_s, Y.value.T).T  # Y W⁻¹
            P_s = np.linalg.inv(W_s)
        except np.linalg.LinAlgError:
            return None
        return W_s, K_s, P_s

    def check() -> tuple[bool, str]:
        values = evaluate()
        if values is None:
            return False, "W is singular"
        W_s, K_s, P_s = values
        passed, message, _, _ = verify_lyapunov(As - Bs @ K_s, P_s, alpha, settings)
        if not passed:
            return False, message
        if u_bar is not None:
            torque = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", K_s, W_s, K_s), 0.0))
            if np.any(torque > u_bar * (1 + _BOUND_TOL)):
                return False, f"|Kx| reaches {np.max(torque / u_bar):.8g} × the torque limit on E"
        for x0 in x0s:
            if x0 @ P_s @ x0 > 1 + _BOUND_TOL:
                return False, f"an initial state is outside E (x0ᵀPx0 = {x0 @ P_s @ x0:.8g})"
        return True, message + (", torque bound and containment hold" if u_bar is not None
                                or x0s else "")

    info = solve_lmi(problem, settings, check)
    values = evaluate() if info.has_solution else None
    certified, status, message = outcome(info)
    K = W_si = ball = limits = torque = decay = abscissa = None
    if values is not None:
        W_s, K_s, P_s = values
        K = scaling.gain_from_scaled(K_s)
        W_si = scaling.shape_from_scaled(W_s)
        ball = float(np.sqrt(max(np.linalg.eigvalsh(W_s)[0], 0.0)))
        limits = axis_limits(np.linalg.inv(W_si), polytope.state_names)
        torque = float(np.max(np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", K_s, W_s, K_s), 0.0))
                              * np.asarray(scaling.input)))
        decay = float(np.min(verify_lyapunov(As - Bs @ K_s, P_s, alpha, settings)[3]))
        abscissa = float(np.max(spectral_abscissa(polytope.closed_loops(K))))
    return RobustGain(
        certified=certified, status=status, message=message, objective=objective,
        alpha_rad_s=float(alpha),
        torque_limit_Nm=None if torque_limit_Nm is None else float(torque_limit_Nm),
        state_names=polytope.state_names, K=K, W=W_si, ball_radius=ball, axis_limits=limits,
        max_torque_Nm=torque, min_vertex_decay_rad_s=decay, max_vertex_abscissa_rad_s=abscissa,
        box=polytope.box, scale=polytope.scale, bounds=polytope.box.bounds(polytope.scale),
        grid_points=polytope.grid_points, n_vertices=polytope.n_vertices, solve=info,
    )


@dataclass(frozen=True)
class GainComparison:
    """Robust versus nominal gain on the same vertex set and interior samples.

    Attributes
    ----------
    K_robust, K_nominal : numpy.ndarray
        The two gains (SI).
    gain_norm_robust, gain_norm_nominal : float
        ‖K̃‖₂ in scaled units (dimensionless: torque in units of the Bryson torque per state in
        units of its Bryson maximum), the only unit-consistent norm of a mixed-unit gain.
    vertex_abscissa_robust, vertex_abscissa_nominal : float
        Largest Re(eig) over the vertex closed loops [rad/s].
    interior_abscissa_robust, interior_abscissa_nominal : float
        Largest Re(eig) over the random interior closed loops [rad/s].
    unstable_vertices_robust, unstable_vertices_nominal : int
        Vertices with Re(eig) ≥ 0.
    unstable_interior_robust, unstable_interior_nominal : int
        Interior samples with Re(eig) ≥ 0.
    sampled_vertex_abscissa_robust, sampled_vertex_abscissa_nominal : float or None
        The same as ``vertex_abscissa`` for the gain applied with zero-order hold at
        ``sample_hz``: max over vertices of ln|z|/dt for the eigenvalues z of the discretized
        closed loop [rad/s] (None without a sample rate). The LMIs are continuous-time; this
        shows what sampling does to the vertices.
    sample_hz : float or None
    n_vertices, n_samples, seed : int
    """

    K_robust: np.ndarray
    K_nominal: np.ndarray
    gain_norm_robust: float
    gain_norm_nominal: float
    vertex_abscissa_robust: float
    vertex_abscissa_nominal: float
    interior_abscissa_robust: float
    interior_abscissa_nominal: float
    unstable_vertices_robust: int
    unstable_vertices_nominal: int
    unstable_interior_robust: int
    unstable_interior_nominal: int
    sampled_vertex_abscissa_robust: float | None
    sampled_vertex_abscissa_nominal: float | None
    sample_hz: float | None
    n_vertices: int
    n_samples: int
    seed: int

    def to_dict(self) -> dict:
        """JSON-able dict of the fields."""
        return record_dict(self)


def compare_gains(
    model: Model,
    polytope: Polytope,
    K_robust: np.ndarray,
    K_nominal: np.ndarray,
    *,
    scaling: StateScaling,
    n_samples: int = 16,
    seed: int = 0,
    sample_hz: float | None = 100.0,
) -> GainComparison:
    """Spectral abscissae and gain sizes of two gains on a polytope and inside its box.

    Parameters
    ----------
    model, polytope
        The model and the vertex set (interior samples are drawn from its box).
    K_robust, K_nominal : numpy.ndarray
        Gains (SI).
    scaling : StateScaling
        For the scaled gain norms.
    n_samples, seed
        Interior samples.
    sample_hz : float or None
        Controller rate for the sampled-data abscissa [Hz] (None: skip).

    Raises
    ------
    ValueError
        If an interior sample has no equilibrium.
    """
    _, A, B = interior_systems(model, polytope, n_samples, seed)
    out = {}
    for label, K in (("robust", K_robust), ("nominal", K_nominal)):
        K = np.atleast_2d(np.asarray(K, float))
        vertex = spectral_abscissa(polytope.closed_loops(K))
        interior = spectral_abscissa(A - B @ K)
        out[f"gain_norm_{label}"] = float(np.linalg.norm(scaling.gain_to_scaled(K), 2))
        out[f"vertex_abscissa_{label}"] = float(np.max(vertex))
        out[f"interior_abscissa_{label}"] = float(np.max(interior))
        out[f"unstable_vertices_{label}"] = int(np.sum(vertex >= 0))
        out[f"unstable_interior_{label}"] = int(np.sum(interior >= 0))
        out[f"sampled_vertex_abscissa_{label}"] = (
            None if sample_hz is None else _sampled_abscissa(polytope, K, 1.0 / sample_hz))
    return GainComparison(K_robust=np.atleast_2d(K_robust), K_nominal=np.atleast_2d(K_nominal),
                          n_vertices=polytope.n_vertices, n_samples=n_samples, seed=seed,
                          sample_hz=None if sample_hz is None else float(sample_hz), **out)


def _sampled_abscissa(polytope: Polytope, K: np.ndarray, dt_s: float) -> float:
    worst = -np.inf
    for A, B in zip(polytope.A, polytope.B):
        Ad, Bd = zoh(A, B, dt_s)
        radius = np.max(np.abs(np.linalg.eigvals(Ad - Bd @ K)))
        worst = max(worst, np.log(radius) / dt_s if radius > 0 else -np.inf)
    return float(worst)
