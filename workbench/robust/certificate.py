"""Common quadratic Lyapunov certificate for a fixed gain on a polytope, and the largest box it
certifies.

For u = −K x and vertices (A_i, B_i), A_cl,i = A_i − B_i K, find P with (scaled coordinates
x̃ = T⁻¹x, see :mod:`workbench.robust.scaling`):

    I ⪯ P ⪯ κ I,
    A_cl,iᵀ P + P A_cl,i + 2(α + ε) P ⪯ 0      for every vertex i,

minimizing κ (the best-conditioned P). V = xᵀPx then decays at least as e^(−2αt) for every
closed loop in the convex hull of the vertices, time-varying or not; α ≥ 0 is the decay rate
asked for and ε the strictness margin of :class:`~workbench.robust.lmi.LmiSettings`. The
homogeneous LMI is normalized by P ⪰ I.

After the solve, P is checked in floating point: symmetric positive definite by Cholesky,
condition number ≤ ``max_condition``, and at every vertex the decay rate P proves,
−½ λ_max(L⁻¹(A_clᵀP + PA_cl)L⁻ᵀ) with P = LLᵀ, is at least α + ε/2. Only then is the box
``certified``. The closed-loop eigenvalues at the vertices are recorded too (a vertex with
Re λ ≥ −α makes the LMI infeasible, so the solver's "infeasible" there is expected).

The integral state
------------------
With integral action the state is augmented with z = ∫θ dt, a pure integrator of the ball angle.
That causes no difficulty here: the LMI is on the closed loop, which is Hurwitz when the design
is, and the augmented pair (A, B) is stabilizable (the torque → θ transfer has no zero at s = 0).
The scaling gives z the thesis's Bryson size, 1 rad·s.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from workbench.models.base import Model
from workbench.robust.box import ParameterBox
from workbench.robust.lmi import LmiSettings, SolveInfo, outcome, solve_lmi
from workbench.robust.polytope import (
    Coverage,
    Polytope,
    coverage,
    linear_polytope,
    lyapunov_decay,
    spectral_abscissa,
)
from workbench.robust.records import record_dict
from workbench.robust.scaling import StateScaling

__all__ = [
    "BoxSearch", "Certificate", "certify", "certify_box", "largest_certified_box", "verify_lyapunov",
]


@dataclass(frozen=True)
class Certificate:
    """Outcome of a quadratic-stability certificate for one gain on one vertex set.

    Attributes
    ----------
    certified : bool
        Solved and verified numerically (see the module docstring). Never True otherwise.
    status : str
        One of :data:`~workbench.robust.lmi.OUTCOMES`.
    message : str
        What was verified, or why not.
    alpha_rad_s : float
        Decay rate asked for [rad/s].
    box : ParameterBox or None
    scale : float
        Box scale of the vertex set.
    bounds : dict or None
        (low, high) per box axis at that scale (SI; slope in degrees).
    grid_points : int
    n_vertices : int
    solve : SolveInfo or None
        None when the problem could not be set up (``model_error``).
    P : numpy.ndarray or None
        Lyapunov matrix in SI coordinates (V = xᵀPx), when the solver returned one.
    condition : float or None
        Condition number of the scaled P.
    min_vertex_decay_rad_s : float or None
        Smallest decay rate P proves over the vertices [rad/s] (must be ≥ α + ε/2).
    max_vertex_abscissa_rad_s : float or None
        Largest Re(eig) over the vertex closed loops [rad/s].
    coverage : Coverage or None
        Interior check, if asked for.
    """

    certified: bool
    status: str
    message: str
    alpha_rad_s: float
    box: ParameterBox | None
    scale: float
    bounds: dict | None
    grid_points: int
    n_vertices: int
    solve: SolveInfo | None
    P: np.ndarray | None
    condition: float | None
    min_vertex_decay_rad_s: float | None
    max_vertex_abscissa_rad_s: float | None
    coverage: Coverage | None = None

    def to_dict(self) -> dict:
        """JSON-able dict of the fields."""
        return record_dict(self)


def _check_alpha(alpha: float) -> float:
    if not (isinstance(alpha, (int, float)) and math.isfinite(alpha) and alpha >= 0):
        raise ValueError(f"alpha: must be finite and >= 0, got {alpha!r}")
    return float(alpha)


def verify_lyapunov(A_cl: np.ndarray, P: np.ndarray, alpha: float,
                    settings: LmiSettings) -> tuple[bool, str, float, np.ndarray]:
    """Floating-point check of a Lyapunov matrix (scaled coordinates).

    Returns
    -------
    passed : bool
    message : str
    condition : float
        Condition number of P (inf if not positive definite).
    decay : numpy.ndarray
        Decay rate P proves at each closed loop [rad/s].
    """
    P = 0.5 * (P + P.T)
    eig = np.linalg.eigvalsh(P)
    condition = float(eig[-1] / eig[0]) if eig[0] > 0 else math.inf
    decay = lyapunov_decay(A_cl, P)
    need = alpha + 0.5 * settings.decay_margin_rad_s
    if not eig[0] > 0 or not np.isfinite(decay).all():
        return False, f"P is not positive definite (smallest eigenvalue {eig[0]:.3g})", condition, decay
    if condition > settings.max_condition:
        return False, f"P condition number {condition:.3g} > {settings.max_condition:.3g}", condition, decay
    worst = float(np.min(decay))
    if worst < need:
        return (False, f"P proves decay {worst:.6g} rad/s at vertex {int(np.argmin(decay))}, "
                f"below the required {need:.6g} rad/s", condition, decay)
    return True, f"P ≻ 0 (condition {condition:.3g}), decay ≥ {worst:.6g} rad/s on all vertices", \
        condition, decay


def certify(
    polytope: Polytope,
    K: np.ndarray,
    *,
    scaling: StateScaling,
    alpha: float = 0.0,
    settings: LmiSettings | None = None,
) -> Certificate:
    """Common quadratic Lyapunov function for u = −Kx on every vertex (module docstring).

    Parameters
    ----------
    polytope : Polytope
    K : numpy.ndarray, shape (nu, n)
        Gain on the (augmented) state, SI [N m per state unit].
    scaling : StateScaling
        Coordinates of the LMI (:func:`~workbench.robust.scaling.bryson_scaling`).
    alpha : float
        Decay rate to certify [rad/s], ≥ 0.
    settings : LmiSettings, optional

    Returns
    -------
    Certificate
        ``certified`` only if the solve succeeded and the numerical check passed.

    Raises
    ------
    ValueError
        For a negative α or a gain of the wrong shape.
    """
    alpha = _check_alpha(alpha)
    settings = LmiSettings() if settings is None else settings
    K = np.atleast_2d(np.asarray(K, float))
    expected = (polytope.B.shape[2], polytope.A.shape[1])
    if K.shape != expected:
        raise ValueError(f"K: expected shape {expected} for states {', '.join(polytope.state_names)}, "
                         f"got {K.shape}")
    abscissa = spectral_abscissa(polytope.closed_loops(K))
    As, Bs = scaling.system(polytope.A, polytope.B)
    A_cl = As - Bs @ scaling.gain_to_scaled(K)
    n = A_cl.shape[1]
    P = cp.Variable((n, n), symmetric=True)
    kappa = cp.Variable()
    eye = np.eye(n)
    rate = 2.0 * (alpha + settings.decay_margin_rad_s)
    constraints = [P >> eye, P << kappa * eye]
    for a in A_cl:
        lyap = a.T @ P + P @ a + rate * P
        constraints.append(0.5 * (lyap + lyap.T) << 0)
    def check() -> tuple[bool, str]:
        return verify_lyapunov(A_cl, P.value, alpha, settings)[:2]

    info = solve_lmi(cp.Problem(cp.Minimize(kappa), constraints), settings, check)
    P_scaled = P.value if info.has_solution else None
    condition = decay = None
    if P_scaled is not None:
        _, _, condition, decay_all = verify_lyapunov(A_cl, P_scaled, alpha, settings)
        decay = float(np.min(decay_all))
    certified, status, message = outcome(info)
    return Certificate(
        certified=certified, status=status, message=message, alpha_rad_s=alpha,
        box=polytope.box, scale=polytope.scale, bounds=polytope.box.bounds(polytope.scale),
        grid_points=polytope.grid_points, n_vertices=polytope.n_vertices, solve=info,
        P=None if P_scaled is None else scaling.form_from_scaled(0.5 * (P_scaled + P_scaled.T)),
        condition=condition, min_vertex_decay_rad_s=decay,
        max_vertex_abscissa_rad_s=float(np.max(abscissa)),
    )


def _model_error(box, scale, grid_points, alpha, err) -> Certificate:
    try:
        bounds = box.bounds(scale)
    except ValueError:
        bounds = None
    return Certificate(
        certified=False, status="model_error", message=str(err), alpha_rad_s=alpha, box=box,
        scale=float(scale), bounds=bounds, grid_points=grid_points, n_vertices=0, solve=None,
        P=None, condition=None, min_vertex_decay_rad_s=None, max_vertex_abscissa_rad_s=None,
    )


def certify_box(
    model: Model,
    box: ParameterBox,
    K: np.ndarray,
    *,
    scaling: StateScaling,
    scale: float = 1.0,
    alpha: float = 0.0,
    grid_points: int = 2,
    integral: bool = True,
    settings: LmiSettings | None = None,
    coverage_samples: int = 0,
    seed: int = 0,
) -> Certificate:
    """Build the vertex set of ``box`` at ``scale`` and :func:`certify` the gain on it.

    Parameters
    ----------
    model, box, K, scaling, alpha, settings
        As :func:`~workbench.robust.polytope.linear_polytope` and :func:`certify`.
    scale : float
        Box scale, nominal ± scale · half width.
    grid_points : int
        Vertex grid per axis (2: corners).
    integral : bool
        Whether K acts on the state augmented with the integral of the ball angle.
    coverage_samples : int
        Random interior points to check (0: none). With a certificate the check uses its P,
        and a box whose interior check fails is reported ``coverage_failed``, not certified.
    seed : int
        Seed of the interior sampler.

    Returns
    -------
    Certificate
        ``model_error`` (never an exception) if a vertex has invalid parameters or no
        equilibrium.
    """
    alpha = _check_alpha(alpha)
    try:
        polytope = linear_polytope(model, box, scale=scale, grid_points=grid_points,
                                   integral=integral)
    except ValueError as err:
        return _model_error(box, scale, grid_points, alpha, err)
    result = certify(polytope, K, scaling=scaling, alpha=alpha, settings=settings)
    if coverage_samples > 0:
        try:
            check = coverage(model, polytope, K, scaling=scaling, n_samples=coverage_samples,
                             seed=seed, alpha=alpha, P=result.P if result.certified else None)
        except ValueError as err:
            check, failure = None, f"interior check impossible: {err}"
        else:
            failure = "" if check.holds else _coverage_failure(check)
        result = dataclasses.replace(result, coverage=check)
        if result.certified and failure:
            result = dataclasses.replace(
                result, certified=False, status="coverage_failed",
                message=f"{result.message}; but {failure}: the hull of the vertex matrices is "
                        "certified, the box is not (refine grid_points)",
            )
    return result


def _coverage_failure(check: Coverage) -> str:
    if check.max_spectral_abscissa_rad_s >= -check.alpha_rad_s:
        return (f"an interior closed loop has Re(eig) = {check.max_spectral_abscissa_rad_s:.4g} "
                f"rad/s ≥ −α")
    return (f"at an interior point P proves only decay {check.min_decay_rad_s:.4g} rad/s "
            f"< α = {check.alpha_rad_s:.4g} rad/s")


@dataclass(frozen=True)
class BoxSearch:
    """Largest box scale with a certificate, by bisection.

    Attributes
    ----------
    status : str
        ``found`` (a bracket), ``certified_at_upper_bound`` (``scale_max`` itself is certified),
        ``nominal_not_certified`` (not even the nominal point: nothing to grow).
    scale : float
        Largest scale certified (0 for ``nominal_not_certified``, where even that failed).
    bracket : tuple of float
        (certified, not certified) scales; (scale_max, scale_max) at the upper bound.
    bounds : dict
        (low, high) per axis at ``scale``.
    tolerance : float
        Bisection tolerance on the scale.
    certificate : Certificate
        The certificate at ``scale`` (with its coverage check).
    evaluations : tuple
        ``(scale, status)`` of every certificate tried, in order.

    Notes
    -----
    Bisection assumes the certified scales form an interval [0, s*]. For a non-affine
    parameter dependence this is not guaranteed (the vertices of a smaller box need not lie in
    the hull of a larger one's), but a certificate is only ever reported for a scale at which it
    was actually computed and verified.
    """

    status: str
    scale: float
    bracket: tuple[float, float]
    bounds: dict
    tolerance: float
    certificate: Certificate
    evaluations: tuple

    def to_dict(self) -> dict:
        """JSON-able dict of the fields."""
        return record_dict(self)


def largest_certified_box(
    model: Model,
    box: ParameterBox,
    K: np.ndarray,
    *,
    scaling: StateScaling,
    alpha: float = 0.0,
    grid_points: int = 2,
    scale_max: float = 1.0,
    tolerance: float = 0.01,
    integral: bool = True,
    settings: LmiSettings | None = None,
    coverage_samples: int = 16,
    seed: int = 0,
) -> BoxSearch:
    """Bisection on the box scale for the largest certified box.

    Parameters
    ----------
    model, box, K, scaling, alpha, grid_points, integral, settings
        As :func:`certify_box`.
    scale_max : float
        Upper end of the search (> 0).
    tolerance : float
        Width of the final bracket on the scale (> 0).
    coverage_samples, seed
        Interior check at every scale tried (0: vertices only). A scale counts as certified
        only if the vertex LMI is verified and, with samples, the interior check holds too.

    Returns
    -------
    BoxSearch
    """
    if not (math.isfinite(scale_max) and scale_max > 0):
        raise ValueError(f"scale_max: must be finite and > 0, got {scale_max!r}")
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f"tolerance: must be finite and > 0, got {tolerance!r}")
    evaluations = []

    def attempt(scale: float) -> Certificate:
        result = certify_box(model, box, K, scaling=scaling, scale=scale, alpha=alpha,
                             grid_points=grid_points, integral=integral, settings=settings,
                             coverage_samples=coverage_samples, seed=seed)
        evaluations.append((float(scale), result.status))
        return result

    def finish(status, scale, bracket, result):
        return BoxSearch(status=status, scale=float(scale), bracket=tuple(map(float, bracket)),
                         bounds=box.bounds(scale), tolerance=float(tolerance),
                         certificate=result, evaluations=tuple(evaluations))

    top = attempt(scale_max)
    if top.certified:
        return finish("certified_at_upper_bound", scale_max, (scale_max, scale_max), top)
    nominal = attempt(0.0)
    if not nominal.certified:
        return finish("nominal_not_certified", 0.0, (0.0, 0.0), nominal)
    lo, hi, best = 0.0, float(scale_max), nominal
    while hi - lo > tolerance:
        mid = 0.5 * (lo + hi)
        result = attempt(mid)
        if result.certified:
            lo, best = mid, result
        else:
            hi = mid
    return finish("found", lo, (lo, hi), best)
