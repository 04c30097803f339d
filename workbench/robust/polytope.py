"""Polytopic linear models: linearizations at the vertices of a parameter box, and how well the
vertex set covers the box.

Vertex set
----------
The planar ballbot's A and B depend on the parameters through the inverse mass matrix (and the
slope through the trim), so they are rational, not affine, in the box coordinates: the matrices at
the corners of a box do not in general span the matrices inside it. The vertex set is therefore a
tensor grid of the box (``grid_points`` values per axis: 2 gives the 2^k corners, 3 adds edge and
face mid-points and the centre, ...), each point linearized at its own equilibrium (the leaning
trim on a slope) and, with integral action, augmented with ż = θ exactly as
:func:`~workbench.control.lqr.design_lqr` does. With a :class:`~workbench.robust.trust.TrustRegion`
every parameter point also contributes the Jacobians at a grid of off-equilibrium operating points.

An LMI that holds on all vertices holds on their convex hull (LMIs are affine in A and B), so a
certificate is rigorous for every (A, B) in the hull — including time-varying parameters. For
the parameter box itself it is rigorous only as far as the hull covers the box; :func:`coverage`
checks that at random interior points: their distance to the hull, their closed-loop
eigenvalues, and the decay rate the certificate's Lyapunov matrix proves there.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from workbench.control.analysis import ball_angle_output
from workbench.control.lqr import augment_integral
from workbench.models.base import Model
from workbench.robust.box import ParameterBox, model_at
from workbench.robust.records import record_dict
from workbench.robust.scaling import StateScaling
from workbench.robust.trust import TrustRegion, jacobian_states

__all__ = [
    "Coverage",
    "Polytope",
    "coverage",
    "interior_systems",
    "linear_polytope",
    "lyapunov_decay",
    "nominal_box",
    "spectral_abscissa",
]


@dataclass(frozen=True, eq=False)
class Polytope:
    """Linearizations at the vertices of a parameter box.

    Attributes
    ----------
    box : ParameterBox
    scale : float
        Box scale the vertices were taken at.
    grid_points : int
        Grid values per box axis (2: corners only).
    state_names : tuple of str
        (Augmented) state order of A and B.
    integral : bool
        Whether A, B are augmented with the integral of the ball angle.
    points : numpy.ndarray, shape (N, k)
        Box coordinates of each vertex (SI; slope in degrees).
    dx : numpy.ndarray, shape (N, nx)
        Operating-point offset of each vertex from its equilibrium (zero without a trust region)
        [rad, rad/s].
    du : numpy.ndarray, shape (N, nu)
        Input offset from the equilibrium torque [N m].
    A : numpy.ndarray, shape (N, n, n)
    B : numpy.ndarray, shape (N, n, nu)
        Jacobians at the vertices (continuous time, SI).
    x_trim : numpy.ndarray, shape (N, nx)
    u_trim : numpy.ndarray, shape (N, nu)
        Equilibrium of each vertex's parameters [N m].
    trust : TrustRegion or None
    torque_limit_Nm : float or None
        Torque range of the operating-point grid (trust region only).
    """

    box: ParameterBox
    scale: float
    grid_points: int
    state_names: tuple[str, ...]
    integral: bool
    points: np.ndarray
    dx: np.ndarray
    du: np.ndarray
    A: np.ndarray
    B: np.ndarray
    x_trim: np.ndarray
    u_trim: np.ndarray
    trust: TrustRegion | None
    torque_limit_Nm: float | None

    @property
    def n_vertices(self) -> int:
        """Number of vertices N."""
        return self.A.shape[0]

    def closed_loops(self, K: np.ndarray) -> np.ndarray:
        """A_i − B_i K for every vertex, shape (N, n, n)."""
        return self.A - self.B @ np.asarray(K, float)

    def to_dict(self) -> dict:
        """JSON-able summary: box, scale, vertex points and offsets (not the matrices)."""
        return record_dict(self, exclude=("A", "B"))


def nominal_box(model: Model) -> ParameterBox:
    """A box of zero width at the model's own values (the vertex set is the nominal point)."""
    return ParameterBox.about(model, {"body_mass": 0.0})


def _augmented(model: Model, A: np.ndarray, B: np.ndarray, integral: bool):
    if integral:
        return augment_integral(A, B, ball_angle_output(model))
    return A, B


def _operating_offsets(model: Model, trust: TrustRegion | None, u_room: np.ndarray):
    """(dx, du) grid of a trust region at one vertex, or the single zero offset."""
    if trust is None:
        return [(np.zeros(model.nx), np.zeros(model.nu))]
    bounds = trust.state_bounds(model)
    names = list(bounds)
    axes = [np.linspace(-bounds[n], bounds[n], trust.grid_points) for n in names]
    axes += [np.linspace(-r, r, trust.grid_points) for r in u_room]
    out = []
    for values in itertools.product(*axes):
        dx = np.zeros(model.nx)
        for name, v in zip(names, values[: len(names)]):
            dx[model.index(name)] = v
        out.append((dx, np.array(values[len(names):])))
    return out


def _check_trust(model: Model, trust: TrustRegion) -> None:
    bounded = set(trust.state_bounds(model))
    missing = [s for s in jacobian_states(model) if s not in bounded]
    if missing:
        raise ValueError(
            f"trust region: the Jacobians of model {model.name!r} depend on {', '.join(missing)}, "
            f"which a TrustRegion does not bound (it bounds {', '.join(sorted(bounded))})"
        )


def linear_polytope(
    model: Model,
    box: ParameterBox,
    *,
    scale: float = 1.0,
    grid_points: int = 2,
    integral: bool = True,
    trust: TrustRegion | None = None,
    torque_limit_Nm: float | None = None,
) -> Polytope:
    """Linearize the model at the vertices of ``box`` at ``scale``.

    Parameters
    ----------
    model : Model
        Compiled model; vertices are made with ``Model.with_values`` (nothing is re-derived).
    box : ParameterBox
    scale : float
        Box scale (nominal ± scale · half width), ≥ 0.
    grid_points : int
        Grid values per axis (see the module docstring).
    integral : bool
        Augment with the integral of the ball angle (as the thesis design does).
    trust : TrustRegion, optional
        Also linearize at a grid of tilts, tilt rates and torques about each equilibrium.
    torque_limit_Nm : float, optional
        Torque range of that grid, |u| ≤ limit [N m] (required with ``trust``).

    Returns
    -------
    Polytope

    Raises
    ------
    ValueError
        If a vertex has invalid parameters or no equilibrium (the message names the vertex),
        if the equilibrium torque is not below the torque limit, or if the model's Jacobians
        depend on states the trust region does not bound.
    """
    if trust is not None:
        if torque_limit_Nm is None or not torque_limit_Nm > 0:
            raise ValueError("torque_limit_Nm: a trust region needs a torque limit > 0")
        _check_trust(model, trust)
    points = box.grid(scale, grid_points)
    rows = {k: [] for k in ("p", "dx", "du", "A", "B", "x", "u")}
    for point in points:
        label = ", ".join(f"{n}={v:.6g}" for n, v in zip(box.names, point))
        try:
            vertex = model_at(model, box, point)
        except ValueError as err:
            raise ValueError(f"vertex ({label}): {err}") from None
        trim = vertex.trim()
        if not trim.success:
            raise ValueError(f"vertex ({label}): {trim.message}")
        room = np.zeros(model.nu)
        if trust is not None:
            room = torque_limit_Nm - np.abs(trim.u)
            if np.any(room <= 0):
                raise ValueError(
                    f"vertex ({label}): the equilibrium torque {trim.u} N m is not below the "
                    f"torque limit {torque_limit_Nm} N m"
                )
        for dx, du in _operating_offsets(model, trust, room):
            A, B = vertex.linearize(trim.x + dx, trim.u + du)
            A, B = _augmented(vertex, A, B, integral)
            for key, value in zip(rows, (point, dx, du, A, B, trim.x, trim.u)):
                rows[key].append(np.asarray(value, float))
    names = model.state_names + (model.integral_names if integral else ())
    return Polytope(
        box=box, scale=float(scale), grid_points=grid_points, state_names=names,
        integral=integral, points=np.array(rows["p"]), dx=np.array(rows["dx"]),
        du=np.array(rows["du"]), A=np.array(rows["A"]), B=np.array(rows["B"]),
        x_trim=np.array(rows["x"]), u_trim=np.array(rows["u"]), trust=trust,
        torque_limit_Nm=None if torque_limit_Nm is None else float(torque_limit_Nm),
    )


def interior_systems(
    model: Model, polytope: Polytope, n_samples: int, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B) at random points inside the polytope's box (and trust region).

    Parameter points are uniform in the box at the polytope's scale; with a trust region, the
    operating point is uniform in its tilt / rate / torque bounds as well.

    Returns
    -------
    points : numpy.ndarray, shape (n_samples, k)
    A : numpy.ndarray, shape (n_samples, n, n)
    B : numpy.ndarray, shape (n_samples, n, nu)

    Raises
    ------
    ValueError
        As :func:`linear_polytope`, for a sample without equilibrium.
    """
    rng = np.random.default_rng(seed)
    points = polytope.box.sample(polytope.scale, n_samples, rng)
    As, Bs = [], []
    for point in points:
        vertex = model_at(model, polytope.box, point)
        trim = vertex.trim()
        if not trim.success:
            raise ValueError(f"interior point {point}: {trim.message}")
        dx, du = np.zeros(model.nx), np.zeros(model.nu)
        if polytope.trust is not None:
            for name, bound in polytope.trust.state_bounds(model).items():
                dx[model.index(name)] = rng.uniform(-bound, bound)
            room = polytope.torque_limit_Nm - np.abs(trim.u)
            du = rng.uniform(-room, room)
        A, B = vertex.linearize(trim.x + dx, trim.u + du)
        A, B = _augmented(vertex, A, B, polytope.integral)
        As.append(A)
        Bs.append(B)
    return points, np.array(As), np.array(Bs)


def _stack(matrices: np.ndarray) -> np.ndarray:
    matrices = np.asarray(matrices, float)
    return matrices[None] if matrices.ndim == 2 else matrices


def spectral_abscissa(A_cl: np.ndarray) -> np.ndarray:
    """max Re(eig) of each matrix of a stack (or of one matrix), shape (N,) [rad/s]."""
    return np.array([np.max(np.linalg.eigvals(a).real) for a in _stack(A_cl)])


def lyapunov_decay(A_cl: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Decay rate V = xᵀPx proves for each closed loop of a stack [rad/s].

    −½ λ_max(L⁻¹ (A_clᵀ P + P A_cl) L⁻ᵀ) with P = L Lᵀ: the largest a with
    V̇ ≤ −2a V along ẋ = A_cl x. −inf if P is not positive definite.
    """
    P = 0.5 * (P + P.T)
    try:
        L = np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        return np.full(_stack(A_cl).shape[0], -np.inf)
    Linv = np.linalg.inv(L)
    out = []
    for a in _stack(A_cl):
        M = Linv @ (a.T @ P + P @ a) @ Linv.T
        out.append(-0.5 * np.max(np.linalg.eigvalsh(0.5 * (M + M.T))))
    return np.array(out)


@dataclass(frozen=True)
class Coverage:
    """How well a vertex set and a certificate cover the inside of the box.

    Attributes
    ----------
    n_samples : int
        Random interior points checked.
    seed : int
        Seed of the sampler.
    max_hull_distance : float
        Largest Frobenius distance of a sample's scaled (Ã, B̃) to the convex hull of the vertex
        matrices (scaled units, 1/s). 0 would mean the hull contains every sample.
    max_relative_hull_distance : float
        The same divided by the diameter of the vertex set (largest distance between two
        vertices); 0 when the vertex set is a single point.
    max_spectral_abscissa_rad_s : float
        Largest Re(eig) of the samples' closed loops with the gain [rad/s].
    min_decay_rad_s : float or None
        Smallest decay rate the certificate's P proves at the samples [rad/s] (None without P).
    alpha_rad_s : float
        Decay rate that was certified on the vertices [rad/s].
    holds : bool
        Every sample has Re(eig) < −alpha and, with P, a proven decay ≥ alpha.
    """

    n_samples: int
    seed: int
    max_hull_distance: float
    max_relative_hull_distance: float
    max_spectral_abscissa_rad_s: float
    min_decay_rad_s: float | None
    alpha_rad_s: float
    holds: bool

    def to_dict(self) -> dict:
        """JSON-able dict of the fields."""
        return record_dict(self)


def _hull_distances(vertices: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Euclidean distance of each target row to the convex hull of the vertex rows."""
    N = vertices.shape[0]
    lam = cp.Variable(N, nonneg=True)
    target = cp.Parameter(vertices.shape[1])
    problem = cp.Problem(cp.Minimize(cp.sum_squares(vertices.T @ lam - target)), [cp.sum(lam) == 1])
    out = []
    for row in targets:
        target.value = row
        try:
            problem.solve(solver="CLARABEL")
            value = lam.value
        except cp.error.SolverError:
            value = None
        if value is None:  # fall back on the nearest vertex: an upper bound of the distance
            out.append(float(np.min(np.linalg.norm(vertices - row, axis=1))))
            continue
        # Distance of an exact convex combination (the solver's weights, projected back onto
        # the simplex), so the figure is an upper bound whatever the solver's accuracy.
        weights = np.clip(value, 0, None)
        weights = weights / weights.sum() if weights.sum() > 0 else np.full(N, 1.0 / N)
        out.append(float(np.linalg.norm(vertices.T @ weights - row)))
    return np.array(out)


def coverage(
    model: Model,
    polytope: Polytope,
    K: np.ndarray,
    *,
    scaling: StateScaling,
    n_samples: int = 16,
    seed: int = 0,
    alpha: float = 0.0,
    P: np.ndarray | None = None,
    extra_gains: tuple = (),
) -> Coverage:
    """Check a vertex set (and optionally a Lyapunov matrix) at random interior points.

    Parameters
    ----------
    model : Model
    polytope : Polytope
    K : numpy.ndarray, shape (nu, n)
        Gain, u = −K x (SI).
    scaling : StateScaling
        Coordinates in which hull distances are measured.
    n_samples : int
    seed : int
    alpha : float
        Decay rate certified on the vertices [rad/s].
    P : numpy.ndarray, optional
        The certificate's Lyapunov matrix (SI): its decay rate is evaluated at each sample.
    extra_gains : tuple of numpy.ndarray
        Further gains whose closed loops are checked too (the saturation analysis passes its
        auxiliary gain H: both vertices of co{Kx, Hx}).

    Returns
    -------
    Coverage
    """
    _, A, B = interior_systems(model, polytope, n_samples, seed)
    A_cl = np.concatenate([A - B @ np.asarray(G, float) for G in (K,) + tuple(extra_gains)])
    abscissa = spectral_abscissa(A_cl)
    As, Bs = scaling.system(polytope.A, polytope.B)
    vertices = np.hstack([As.reshape(polytope.n_vertices, -1), Bs.reshape(polytope.n_vertices, -1)])
    At, Bt = scaling.system(A, B)
    targets = np.hstack([At.reshape(n_samples, -1), Bt.reshape(n_samples, -1)])
    distances = _hull_distances(vertices, targets)
    diameter = max(
        (float(np.linalg.norm(a - b)) for a, b in itertools.combinations(vertices, 2)), default=0.0
    )
    decay = None if P is None else lyapunov_decay(A_cl, P)
    holds = bool(np.all(abscissa < -alpha)) and (decay is None or bool(np.all(decay >= alpha)))
    return Coverage(
        n_samples=n_samples, seed=seed,
        max_hull_distance=float(np.max(distances)),
        max_relative_hull_distance=float(np.max(distances) / diameter) if diameter > 0 else 0.0,
        max_spectral_abscissa_rad_s=float(np.max(abscissa)),
        min_decay_rad_s=None if decay is None else float(np.min(decay)),
        alpha_rad_s=float(alpha), holds=holds,
    )

