"""``analysis: {robust: ...}``: the LMI robust analysis of a study's design, as ``robust.json``.

The design is the named (default: first integral ``kind: lqr``) controller's at the study's own
model section; the box bounds come from the YAML. A failed analysis is data: the record holds
its error text instead of results.
"""

from __future__ import annotations

from workbench.study.build import build_model, lqr_design
from workbench.study.schema import LqrSpec, StudyConfig

__all__ = ["robust_record"]


def robust_record(config: StudyConfig) -> dict:
    """The robust analysis of a study (``analysis.robust``) as a JSON-ready dict."""
    # Here, not at import: the LMIs' cvxpy is a fifth of a second that other runs need not pay.
    from workbench.robust import ParameterBox, TrustRegion, robust_analysis

    spec = config.analysis.robust
    name = spec.controller or next(n for n, c in config.controllers.items()
                                   if isinstance(c, LqrSpec) and c.integral)
    controller = config.controllers[name]  # the schema allows only an integral `kind: lqr`
    record = {"controller": name, "box_bounds": {k: list(v) for k, v in spec.box.items()}}
    try:
        model = build_model(config.model)
        design = lqr_design(controller, model)
        box = ParameterBox.from_bounds(dict(spec.box))
        result = robust_analysis(
            model, box, design, torque_limit_Nm=model.drive.torque_limit_Nm,
            alpha=spec.alpha_rad_s, synthesis_alpha=spec.synthesis_alpha_rad_s,
            grid_points=spec.grid_points,
            trust=TrustRegion(tilt_deg=spec.trust_tilt_deg, tilt_rate_deg_s=spec.trust_tilt_rate_deg_s),
            simulate=spec.simulate, sample_hz=controller.sample_hz)
    except (ValueError, RuntimeError, ArithmeticError) as err:
        record["error"] = f"{type(err).__name__}: {str(err).splitlines()[0][:300]}"
        return record
    record.update(result.to_dict())
    return record
