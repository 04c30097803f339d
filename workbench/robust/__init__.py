"""Robust analysis of ballbot controllers with LMIs (cvxpy): polytopic models, quadratic
certificates, robust synthesis and the region of attraction under torque saturation.

See ``docs/robust.md`` for what is certified and what is not.
"""

from workbench.robust.analysis import RobustAnalysis, robust_analysis, thesis_design
from workbench.robust.box import SLOPE_AXIS, ParameterBox, box_axis_names, model_at
from workbench.robust.certificate import (
    BoxSearch,
    Certificate,
    certify,
    certify_box,
    largest_certified_box,
    verify_lyapunov,
)
from workbench.robust.ellipsoid import axis_limits, contains, extents
from workbench.robust.lmi import OUTCOMES, LmiSettings, SolveInfo, outcome, solve_lmi
from workbench.robust.polytope import (
    Coverage,
    Polytope,
    coverage,
    interior_systems,
    linear_polytope,
    lyapunov_decay,
    nominal_box,
    spectral_abscissa,
)
from workbench.robust.records import jsonable, record_dict
from workbench.robust.recovery import (
    InitialState,
    RecoveryLimit,
    SampledRecovery,
    ellipsoid_samples,
    largest_recoverable,
    recovers,
    sampled_recovery,
    with_gain,
)
from workbench.robust.saturation import SaturationRegion, saturation_region
from workbench.robust.scaling import StateScaling, bryson_scaling
from workbench.robust.synthesis import (
    SYNTHESIS_OBJECTIVES,
    GainComparison,
    RobustGain,
    compare_gains,
    robust_gain,
)
from workbench.robust.trust import TrustRegion, jacobian_states, rate_name

__all__ = [
    "OUTCOMES",
    "SLOPE_AXIS",
    "SYNTHESIS_OBJECTIVES",
    "BoxSearch",
    "Certificate",
    "Coverage",
    "GainComparison",
    "InitialState",
    "LmiSettings",
    "ParameterBox",
    "Polytope",
    "RecoveryLimit",
    "RobustAnalysis",
    "RobustGain",
    "SampledRecovery",
    "SaturationRegion",
    "SolveInfo",
    "StateScaling",
    "TrustRegion",
    "axis_limits",
    "box_axis_names",
    "bryson_scaling",
    "certify",
    "certify_box",
    "compare_gains",
    "contains",
    "coverage",
    "ellipsoid_samples",
    "extents",
    "interior_systems",
    "jacobian_states",
    "jsonable",
    "largest_certified_box",
    "largest_recoverable",
    "linear_polytope",
    "lyapunov_decay",
    "model_at",
    "nominal_box",
    "outcome",
    "rate_name",
    "record_dict",
    "recovers",
    "robust_analysis",
    "robust_gain",
    "sampled_recovery",
    "saturation_region",
    "solve_lmi",
    "spectral_abscissa",
    "thesis_design",
    "verify_lyapunov",
    "with_gain",
]
