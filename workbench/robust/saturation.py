"""Region of attraction under torque saturation: the largest invariant ellipsoid for
u = sat(−K x), by the auxiliary-gain condition of Hu & Lin.

Condition (Hu, Lin & Chen, "An analysis and design method for linear systems subject to actuator
saturation", Systems & Control Letters 45, 2002; Tarbouriech et al., "Stability and
Stabilization of Linear Systems with Saturating Actuators", Springer 2011, ch. 3). With F = −K:
if E = {x : xᵀ P x ≤ 1} lies in L(H) = {x : |h_j x| ≤ ū_j for every input j}, then for x ∈ E
sat(F x) ∈ co{F x, H x} (input by input), and E is contractively invariant for every closed loop
of the polytope if, with Q = P⁻¹ and G = H Q (scaled coordinates),

    A_i Q + Q A_iᵀ + B_i (D F Q + D⁻ G) + (B_i (D F Q + D⁻ G))ᵀ + 2(α + ε) Q ⪯ 0

for every vertex i and every diagonal D with 0/1 entries (D⁻ = I − D), and

    [ ū_j²  g_j ]
    [ g_jᵀ   Q  ] ⪰ 0     for every input j   (E inside L(H)).

The ellipsoid is made as long as possible along one state (default the tilt ψ): maximize t with
Q ⪰ t e eᵀ, so ψ0 e_ψ ∈ E for |ψ0| ≤ √t; the result is read off the verified P as 1/√P_ψψ.

Linearization and nonlinearity
------------------------------
The LMI is about linear dynamics. On the linearization at the equilibrium alone it says nothing
about the nonlinear robot: the ellipsoid found that way extends to ~100° of tilt. Here the
vertices are instead the Jacobians of the nonlinear dynamics on a grid of tilts, tilt rates and
torques inside a :class:`~workbench.robust.trust.TrustRegion`, and the ellipsoid is constrained
to lie inside that region (Q_ii ≤ bound_i²). Inside the region the nonlinear dynamics are a
convex combination of Jacobians from the region (mean-value theorem), so the certificate holds
for the nonlinear plant up to (i) the gridding of the Jacobians (measured by
:func:`~workbench.robust.polytope.coverage` at random points of the region), (ii) continuous
time — the controller in the simulation is sampled at 100 Hz with zero-order hold — and (iii)
the integral state starting at zero (the recovery claims use the slice z = 0 of E). It is not a
formal proof for the sampled nonlinear robot; :mod:`workbench.robust.recovery` checks it against
nonlinear simulation.

Asymmetric saturation about a non-zero equilibrium torque (a slope) is handled conservatively:
the deviation torque is limited to ū = u_max − |u_trim| on both sides.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from workbench.models.base import Model
from workbench.robust.box import ParameterBox
from workbench.robust.certificate import verify_lyapunov
from workbench.robust.ellipsoid import axis_limits, extents
from workbench.robust.lmi import LmiSettings, SolveInfo, outcome, solve_lmi
from workbench.robust.polytope import Coverage, coverage, linear_polytope, nominal_box
from workbench.robust.records import record_dict
from workbench.robust.scaling import StateScaling
from workbench.robust.trust import TrustRegion, rate_name

__all__ = ["SaturationRegion", "saturation_region"]

_BOUND_TOL = 1e-6  # relative slack of the torque and trust-region checks


@dataclass(frozen=True)
class SaturationRegion:
    """Certified invariant ellipsoid of the saturated closed loop.

    Attributes
    ----------
    certified : bool
        Solved and verified numerically (decay on every vertex × saturation pattern, |Hx| ≤ ū
        on E, E inside the trust region).
    status : str
        One of :data:`~workbench.robust.lmi.OUTCOMES`.
    message : str
    maximize : str
        State along which E was made as long as possible.
    state_names : tuple of str
    torque_limit_Nm : float
        Saturation level |u| ≤ u_max [N m].
    torque_margin_Nm : float or None
        Deviation torque available on both sides, min over vertices of u_max − |u_trim| [N m].
    trust : TrustRegion or None
        None: linearization at the equilibrium only (not trusted for the nonlinear robot).
    alpha_rad_s : float
        Decay rate of V = xᵀPx inside E [rad/s].
    K : numpy.ndarray
        Gain analysed (SI), u = sat(−K x).
    P : numpy.ndarray or None
        E = {x : xᵀ P x ≤ 1} in SI coordinates (augmented state).
    H : numpy.ndarray or None
        Auxiliary gain (SI), |H x| ≤ ū on E.
    axis_limits : dict or None
        Largest value of each state alone in E (SI): ``axis_limits["psi"]`` is the certified
        initial tilt [rad] (all other states, the integral included, zero).
    extents : dict or None
        Largest |x_i| anywhere in E (SI).
    tilt_deg : float or None
        Certified initial tilt (first tilt state) [deg].
    tilt_rate_deg_s : float or None
        Certified initial tilt rate alone [deg/s] (read from the same E).
    min_vertex_decay_rad_s : float or None
        Smallest decay rate P proves over vertices × saturation patterns [rad/s].
    box : ParameterBox
    scale : float
    bounds : dict
    grid_points : int
    n_vertices : int
        Vertices of the polytope (parameter points × trust-region operating points).
    solve : SolveInfo or None
    coverage : Coverage or None
        Interior check (random parameters and operating points) of both closed loops
        A − BK and A + BH with P.
    """

    certified: bool
    status: str
    message: str
    maximize: str
    state_names: tuple[str, ...]
    torque_limit_Nm: float
    torque_margin_Nm: float | None
    trust: TrustRegion | None
    alpha_rad_s: float
    K: np.ndarray
    P: np.ndarray | None
    H: np.ndarray | None
    axis_limits: dict | None
    extents: dict | None
    tilt_deg: float | None
    tilt_rate_deg_s: float | None
    min_vertex_decay_rad_s: float | None
    box: ParameterBox
    scale: float
    bounds: dict
    grid_points: int
    n_vertices: int
    solve: SolveInfo | None
    coverage: Coverage | None = None

    def to_dict(self) -> dict:
        """JSON-able dict of the fields."""
        return record_dict(self)


def saturation_region(
    model: Model,
    K: np.ndarray,
    *,
    scaling: StateScaling,
    torque_limit_Nm: float = 30.0,
    maximize: str = "psi",
    trust: TrustRegion | None = TrustRegion(),
    box: ParameterBox | None = None,
    scale: float = 1.0,
    grid_points: int = 2,
    alpha: float = 0.0,
    integral: bool = True,
    settings: LmiSettings | None = None,
    coverage_samples: int = 0,
    seed: int = 0,
) -> SaturationRegion:
    """Largest certified invariant ellipsoid of u = sat(−Kx) along one state (module docstring).

    Parameters
    ----------
    model : Model
    K : numpy.ndarray, shape (nu, n)
        Gain on the (augmented) state, SI.
    scaling : StateScaling
    torque_limit_Nm : float
        Saturation level [N m] (thesis: 30).
    maximize : str
        State name along which the ellipsoid is stretched (``psi``: largest initial tilt;
        ``psi_dot``: largest initial tilt rate).
    trust : TrustRegion or None
        Operating-point vertices and the region E must stay in; None uses the linearization at
        the equilibrium only.
    box : ParameterBox, optional
        Parameter uncertainty (default: the model's own values only).
    scale, grid_points
        Box scale and vertex grid per axis.
    alpha : float
        Decay rate inside E [rad/s].
    integral : bool
        Whether K acts on the state augmented with the integral of the ball angle.
    settings : LmiSettings, optional
    coverage_samples, seed
        Random interior points for the coverage check (0: none).

    Returns
    -------
    SaturationRegion
        ``model_error`` when the polytope cannot be built (no equilibrium, trim torque above
        the limit, Jacobians depending on states the trust region does not bound).

    Raises
    ------
    ValueError
        For an unknown state name, a gain of the wrong shape or a non-positive torque limit.
    """
    if not (math.isfinite(torque_limit_Nm) and torque_limit_Nm > 0):
        raise ValueError(f"torque_limit_Nm: must be finite and > 0, got {torque_limit_Nm!r}")
    if not (math.isfinite(alpha) and alpha >= 0):
        raise ValueError(f"alpha: must be finite and >= 0, got {alpha!r}")
    settings = LmiSettings() if settings is None else settings
    box = nominal_box(model) if box is None else box
    names = model.state_names + (model.integral_names if integral else ())
    if maximize not in names:
        raise ValueError(f"maximize: unknown state {maximize!r}; valid names: {', '.join(names)}")
    K = np.atleast_2d(np.asarray(K, float))
    if K.shape != (model.nu, len(names)):
        raise ValueError(f"K: expected shape {(model.nu, len(names))}, got {K.shape}")
    tilt = model.tilt_states[0]
    record = dict(
        maximize=maximize, state_names=names, torque_limit_Nm=float(torque_limit_Nm),
        trust=trust, alpha_rad_s=float(alpha), K=K, box=box, scale=float(scale),
        bounds=box.bounds(scale), grid_points=grid_points,
    )
    empty = dict(P=None, H=None, axis_limits=None, extents=None, tilt_deg=None,
                 tilt_rate_deg_s=None, min_vertex_decay_rad_s=None)
    try:
        # Without a trust region the vertices are the equilibria only; the torque range is still
        # needed for the margin, so the polytope is built with the torque limit either way.
        polytope = linear_polytope(model, box, scale=scale, grid_points=grid_points,
                                   integral=integral, trust=trust,
                                   torque_limit_Nm=torque_limit_Nm if trust is not None else None)
    except ValueError as err:
        return SaturationRegion(certified=False, status="model_error", message=str(err),
                                torque_margin_Nm=None, n_vertices=0, solve=None, **record, **empty)
    margin = torque_limit_Nm - np.max(np.abs(polytope.u_trim), axis=0)
    if np.any(margin <= 0):
        return SaturationRegion(
            certified=False, status="model_error",
            message=f"the equilibrium torque reaches the limit {torque_limit_Nm} N m",
            torque_margin_Nm=float(np.min(margin)), n_vertices=polytope.n_vertices, solve=None,
            **record, **empty)
    u_bar = margin / np.asarray(scaling.input)
    t_scale = np.asarray(scaling.state)
    As, Bs = scaling.system(polytope.A, polytope.B)
    F = -scaling.gain_to_scaled(K)
    n, m = As.shape[1], Bs.shape[2]
    eye = np.eye(n)
    Q = cp.Variable((n, n), symmetric=True)
    G = cp.Variable((m, n))
    t = cp.Variable(nonneg=True)
    rate = 2.0 * (alpha + settings.decay_margin_rad_s)
    patterns = [np.diag(d) for d in itertools.product((0.0, 1.0), repeat=m)]
    constraints = [Q << settings.max_scaled_size * eye,
                   Q >> (settings.max_scaled_size / settings.max_condition) * eye]
    for a, b in zip(As, Bs):
        for D in patterns:
            lmi = a @ Q + b @ (D @ F @ Q + (np.eye(m) - D) @ G)
            constraints.append(lmi + lmi.T + rate * Q << 0)
    for j in range(m):
        block = cp.bmat([[np.array([[u_bar[j] ** 2]]), G[j : j + 1, :]], [G[j : j + 1, :].T, Q]])
        constraints.append(0.5 * (block + block.T) >> 0)
    bounded = {} if trust is None else trust.state_bounds(model)
    for state, bound in bounded.items():
        i = names.index(state)
        constraints.append(Q[i, i] <= (bound / t_scale[i]) ** 2)
    e = np.zeros((n, 1))
    e[names.index(maximize)] = 1.0
    constraints.append(Q - t * (e @ e.T) >> 0)
    problem = cp.Problem(cp.Maximize(t), constraints)

    def evaluate():
        Q_s = 0.5 * (Q.value + Q.value.T)
        try:
            P_s = np.linalg.inv(Q_s)
        except np.linalg.LinAlgError:
            return None
        H_s = G.value @ P_s
        loops = np.array([a + b @ (D @ F + (np.eye(m) - D) @ H_s)
                          for a, b in zip(As, Bs) for D in patterns])
        return Q_s, P_s, H_s, loops

    def check() -> tuple[bool, str]:
        values = evaluate()
        if values is None:
            return False, "Q is singular"
        Q_s, P_s, H_s, loops = values
        passed, message, _, _ = verify_lyapunov(loops, P_s, alpha, settings)
        if not passed:
            return False, message
        reach = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", H_s, Q_s, H_s), 0.0))
        if np.any(reach > u_bar * (1 + _BOUND_TOL)):
            return False, f"|Hx| reaches {np.max(reach / u_bar):.8g} × the torque margin on E"
        for state, bound in bounded.items():
            i = names.index(state)
            if math.sqrt(max(Q_s[i, i], 0.0)) * t_scale[i] > bound * (1 + _BOUND_TOL):
                return False, f"E leaves the trust region in {state}"
        return True, message + ", |Hx| ≤ ū on E" + (", E inside the trust region" if bounded else "")

    info = solve_lmi(problem, settings, check)
    certified, status, message = outcome(info)
    values = evaluate() if info.has_solution else None
    if values is None:
        return SaturationRegion(certified=certified, status=status, message=message,
                                torque_margin_Nm=float(np.min(margin)),
                                n_vertices=polytope.n_vertices, solve=info, **record, **empty)
    Q_s, P_s, H_s, loops = values
    P = scaling.form_from_scaled(P_s)
    H = scaling.gain_from_scaled(H_s)
    limits = axis_limits(P, names)
    rate_state = rate_name(model, tilt)
    result = SaturationRegion(
        certified=certified, status=status, message=message,
        torque_margin_Nm=float(np.min(margin)), P=P, H=H, axis_limits=limits,
        extents=extents(P, names), tilt_deg=math.degrees(limits[tilt]),
        tilt_rate_deg_s=math.degrees(limits[rate_state]),
        min_vertex_decay_rad_s=float(np.min(verify_lyapunov(loops, P_s, alpha, settings)[3])),
        n_vertices=polytope.n_vertices, solve=info, **record,
    )
    if coverage_samples > 0 and certified:
        try:
            check_inside = coverage(model, polytope, K, scaling=scaling, n_samples=coverage_samples,
                                    seed=seed, alpha=alpha, P=P, extra_gains=(-H,))
        except ValueError:
            check_inside = None
        result = dataclasses.replace(result, coverage=check_inside)
    return result
