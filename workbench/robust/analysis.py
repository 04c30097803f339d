"""One entry point for the whole robust analysis of a design, returning one record.

:func:`robust_analysis` runs, for a model, a parameter box and an LQR design (default: the
thesis's first design, Bryson weights with the default maxima and integral action):

1. the quadratic-stability certificate of the design's gain on the box (scale 1) and the
   largest certified box scale by bisection (:mod:`workbench.robust.certificate`);
2. a robust gain synthesized on the box with a torque bound, compared with the design's gain on
   the same vertices and interior points (:mod:`workbench.robust.synthesis`);
3. the certified region of attraction of the design under saturation, stretched once along the
   tilt and once along the tilt rate (:mod:`workbench.robust.saturation`), and — optionally —
   the nonlinear simulation's largest recoverable tilt and tilt rate plus sampled runs from the
   certified ellipsoid (:mod:`workbench.robust.recovery`).

Nothing is written to disk; :meth:`RobustAnalysis.to_dict` gives the JSON-able record.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from workbench.control.bryson import BrysonMaxima, bryson_weights
from workbench.control.lqr import LqrDesign, design_lqr
from workbench.models.base import Model
from workbench.models.planar import planar_model
from workbench.params import BallbotParams
from workbench.robust.box import ParameterBox
from workbench.robust.certificate import BoxSearch, Certificate, certify_box, largest_certified_box
from workbench.robust.lmi import LmiSettings
from workbench.robust.polytope import linear_polytope
from workbench.robust.records import jsonable, record_dict
from workbench.robust.recovery import (
    RecoveryLimit,
    SampledRecovery,
    largest_recoverable,
    sampled_recovery,
)
from workbench.robust.saturation import SaturationRegion, saturation_region
from workbench.robust.scaling import StateScaling, bryson_scaling
from workbench.robust.synthesis import GainComparison, RobustGain, compare_gains, robust_gain
from workbench.robust.trust import TrustRegion, rate_name

__all__ = ["RobustAnalysis", "robust_analysis", "thesis_design"]


def thesis_design(model: Model) -> LqrDesign:
    """The thesis's first design (5.4): Bryson weights with the default maxima, integral action,
    continuous-time, at the model's equilibrium (what ``{kind: lqr, integral: true}`` builds)."""
    Q, R = bryson_weights(model, BrysonMaxima(), integral=True)
    return design_lqr(model, Q=Q, R=R, integral=True)


@dataclass(frozen=True)
class RobustAnalysis:
    """Everything :func:`robust_analysis` computed.

    Attributes
    ----------
    box : ParameterBox
    design_K : numpy.ndarray
        The analysed design's gain (SI, augmented state).
    state_names : tuple of str
    torque_limit_Nm : float
    alpha_rad_s : float
        Decay rate of the certificate [rad/s].
    scaling : StateScaling
    settings : LmiSettings
    certificate : Certificate
        The design's gain on the box at scale 1.
    box_search : BoxSearch
        Largest certified box scale for the design's gain.
    robust : RobustGain
        Gain synthesized on the box (scale 1).
    comparison : GainComparison or None
        Robust vs design gain on the box (None if the synthesis returned no gain).
    saturation_tilt, saturation_rate : SaturationRegion
        Certified ellipsoids of the saturated design, stretched along the tilt / tilt rate.
    simulated_tilt, simulated_rate : RecoveryLimit or None
        Nonlinear largest recoverable tilt / tilt rate (None when simulation is off).
    sampled : SampledRecovery or None
        Nonlinear runs from the boundary of the tilt ellipsoid's z = 0 slice.
    summary : dict
        The headline numbers (see :func:`robust_analysis`).
    wall_s : float
        Wall time of the analysis [s].
    """

    box: ParameterBox
    design_K: np.ndarray
    state_names: tuple[str, ...]
    torque_limit_Nm: float
    alpha_rad_s: float
    scaling: StateScaling
    settings: LmiSettings
    certificate: Certificate
    box_search: BoxSearch
    robust: RobustGain
    comparison: GainComparison | None
    saturation_tilt: SaturationRegion
    saturation_rate: SaturationRegion
    simulated_tilt: RecoveryLimit | None
    simulated_rate: RecoveryLimit | None
    sampled: SampledRecovery | None
    summary: dict
    wall_s: float

    def to_dict(self) -> dict:
        """JSON-able dict of the fields (passes ``json.dumps(..., allow_nan=False)``)."""
        return record_dict(self)


def _summary(model, certificate, search, robust, comparison, sat_tilt, sat_rate, sim_tilt,
             sim_rate, sampled) -> dict:
    rate_state = rate_name(model, model.tilt_states[0])
    out = {
        "certified_at_scale_1": certificate.certified,
        "certificate_status": certificate.status,
        "largest_certified_scale": search.scale,
        "largest_certified_bounds": search.bounds,
        "robust_gain_status": robust.status,
        "robust_K": robust.K,
        "certified_tilt_deg": sat_tilt.tilt_deg if sat_tilt.certified else None,
        "certified_tilt_rate_deg_s": (math.degrees(sat_rate.axis_limits[rate_state])
                                      if sat_rate.certified else None),
        "simulated_tilt_deg": None if sim_tilt is None else sim_tilt.value_deg,
        "simulated_tilt_rate_deg_s": None if sim_rate is None else sim_rate.value_deg,
        "sampled_all_recovered": None if sampled is None else sampled.all_recovered,
    }
    if comparison is not None:
        out.update({
            "gain_norm_robust": comparison.gain_norm_robust,
            "gain_norm_design": comparison.gain_norm_nominal,
            "vertex_abscissa_robust_rad_s": comparison.vertex_abscissa_robust,
            "vertex_abscissa_design_rad_s": comparison.vertex_abscissa_nominal,
            "interior_abscissa_robust_rad_s": comparison.interior_abscissa_robust,
            "interior_abscissa_design_rad_s": comparison.interior_abscissa_nominal,
            "sampled_vertex_abscissa_robust_rad_s": comparison.sampled_vertex_abscissa_robust,
            "sampled_vertex_abscissa_design_rad_s": comparison.sampled_vertex_abscissa_nominal,
        })
    return jsonable(out)


def robust_analysis(
    model: Model | BallbotParams,
    box: ParameterBox | dict,
    design: LqrDesign | None = None,
    *,
    torque_limit_Nm: float | None = None,
    alpha: float = 0.0,
    synthesis_alpha: float = 0.2,
    grid_points: int = 2,
    scale_max: float = 1.0,
    scale_tolerance: float = 0.01,
    trust: TrustRegion | None = TrustRegion(),
    simulate: bool = True,
    sample_hz: float = 100.0,
    recovery_samples: int = 8,
    coverage_samples: int = 16,
    seed: int = 0,
    scaling: StateScaling | None = None,
    settings: LmiSettings | None = None,
) -> RobustAnalysis:
    """Certificate, largest certified box, robust synthesis and saturated region of attraction.

    Parameters
    ----------
    model : Model or BallbotParams
        The plant; parameters are turned into ``planar_model(params)``.
    box : ParameterBox or dict
        Parameter box, or half widths per axis about the model's values (scale 1).
    design : LqrDesign, optional
        Design to analyse (default :func:`thesis_design`). Must have integral action.
    torque_limit_Nm : float, optional
        Torque limit [N m] for the synthesis bound, the saturation analysis and the simulations
        (default: the model's drive).
    alpha : float
        Decay rate certified for the design's gain [rad/s].
    synthesis_alpha : float
        Decay rate required of the robust gain [rad/s].
    grid_points : int
        Vertex grid per box axis (2: corners).
    scale_max, scale_tolerance
        Range and tolerance of the box-scale bisection.
    trust : TrustRegion or None
        Trust region of the saturation analysis (None: equilibrium linearization only).
    simulate : bool
        Run the nonlinear comparisons (bisection on tilt and tilt rate, sampled runs).
    sample_hz : float
        Controller rate in the simulations [Hz].
    recovery_samples : int
        Sampled runs from the tilt ellipsoid.
    coverage_samples : int
        Random interior points for the coverage checks.
    seed : int
    scaling : StateScaling, optional
        Default: :func:`~workbench.robust.scaling.bryson_scaling` of the model.
    settings : LmiSettings, optional

    Returns
    -------
    RobustAnalysis
        Its ``summary`` holds: whether the box is certified at scale 1, the largest certified
        scale and bounds, the robust gain, certified vs simulated tilt [deg] and tilt rate
        [deg/s], and the gain norms and spectral abscissae of robust vs design gain.

    Raises
    ------
    ValueError
        If the design has no integral action or the nominal model cannot be linearized; every
        failure after that is recorded in the sub-records' ``status``.
    """
    start = time.perf_counter()
    model = planar_model(model) if isinstance(model, BallbotParams) else model
    torque_limit_Nm = model.drive.torque_limit_Nm if torque_limit_Nm is None else torque_limit_Nm
    box = box if isinstance(box, ParameterBox) else ParameterBox.about(model, box)
    design = thesis_design(model) if design is None else design
    if not design.integral:
        raise ValueError("design: robust_analysis expects an integral-action design")
    scaling = bryson_scaling(model) if scaling is None else scaling
    settings = LmiSettings() if settings is None else settings
    common = dict(scaling=scaling, grid_points=grid_points, settings=settings)

    certificate = certify_box(model, box, design.K, alpha=alpha, coverage_samples=coverage_samples,
                              seed=seed, **common)
    search = largest_certified_box(model, box, design.K, alpha=alpha, scale_max=scale_max,
                                   tolerance=scale_tolerance, coverage_samples=coverage_samples,
                                   seed=seed, **common)
    comparison = None
    try:
        polytope = linear_polytope(model, box, grid_points=grid_points, integral=True)
    except ValueError as err:
        polytope, message = None, str(err)
    if polytope is not None:
        robust = robust_gain(polytope, scaling=scaling, alpha=synthesis_alpha,
                             torque_limit_Nm=torque_limit_Nm, settings=settings)
        if robust.K is not None:
            try:
                comparison = compare_gains(model, polytope, robust.K, design.K, scaling=scaling,
                                           n_samples=coverage_samples, seed=seed,
                                           sample_hz=sample_hz)
            except ValueError:
                comparison = None
    else:
        robust = _failed_synthesis(box, grid_points, synthesis_alpha, torque_limit_Nm,
                                   design.state_names, message)
    saturation = dict(scaling=scaling, torque_limit_Nm=torque_limit_Nm, trust=trust,
                      settings=settings, coverage_samples=coverage_samples, seed=seed)
    tilt_state = model.tilt_states[0]
    sat_tilt = saturation_region(model, design.K, maximize=tilt_state, **saturation)
    sat_rate = saturation_region(model, design.K, maximize=rate_name(model, tilt_state), **saturation)
    sim_tilt = sim_rate = sampled = None
    if simulate:
        run = dict(torque_limit_Nm=torque_limit_Nm, sample_hz=sample_hz)
        sim_tilt = largest_recoverable(model, design, state=tilt_state, **run)
        sim_rate = largest_recoverable(model, design, state=rate_name(model, tilt_state),
                                       upper=math.radians(1000.0),
                                       tolerance=math.radians(0.2), **run)
        if sat_tilt.certified and recovery_samples > 0:
            sampled = sampled_recovery(model, design, sat_tilt.P, n_samples=recovery_samples,
                                       seed=seed, **run)
    summary = _summary(model, certificate, search, robust, comparison, sat_tilt, sat_rate,
                       sim_tilt, sim_rate, sampled)
    return RobustAnalysis(
        box=box, design_K=design.K, state_names=design.state_names,
        torque_limit_Nm=float(torque_limit_Nm), alpha_rad_s=float(alpha), scaling=scaling,
        settings=settings, certificate=certificate, box_search=search, robust=robust,
        comparison=comparison, saturation_tilt=sat_tilt, saturation_rate=sat_rate,
        simulated_tilt=sim_tilt, simulated_rate=sim_rate, sampled=sampled, summary=summary,
        wall_s=time.perf_counter() - start,
    )


def _failed_synthesis(box, grid_points, alpha, torque, names, message) -> RobustGain:
    return RobustGain(
        certified=False, status="model_error", message=message, objective="ball",
        alpha_rad_s=float(alpha), torque_limit_Nm=float(torque), state_names=names, K=None,
        W=None, ball_radius=None, axis_limits=None, max_torque_Nm=None,
        min_vertex_decay_rad_s=None, max_vertex_abscissa_rad_s=None, box=box, scale=1.0,
        bounds=box.bounds(1.0), grid_points=grid_points, n_vertices=0, solve=None,
    )
