"""``analysis: {linear: true}``: the linear model and designs of a study's nominal point.

Written to ``linear.json`` next to ``cases.csv`` so reports can show poles, zeros, the
controllability matrix and every LQR gain without rebuilding anything. The nominal point is
the study's ``model`` section itself (sweeps are not applied).
"""

from __future__ import annotations

import math

import numpy as np

from workbench.control.analysis import analyze_linear, ball_angle_output, complex_pairs
from workbench.control.lqr import design_lqr
from workbench.control.noise_response import simulated_noise_response
from workbench.study.build import build_model, lqr_design, requirements_for, sim_options, weights
from workbench.study.schema import LqrSpec, NmpcSpec, StudyConfig, TunedLqrSpec

__all__ = ["linear_analysis", "noise_analysis"]


def linear_analysis(config: StudyConfig) -> dict:
    """Linear analysis of a study's nominal point as a JSON-ready dict (``linear.json``).

    Keys: ``state_names``, ``E``, ``A``, ``B`` (at the static trim), ``open_loop_poles``,
    ``zeros_torque_to_theta`` and ``zeros_torque_to_psi`` (planar only; as [re, im] pairs
    [rad/s]), ``controllability_matrix``, its ``controllability_rank`` and singular values,
    ``trim``, and per LQR-family or MPC controller: ``Q``, ``R``, ``K``, ``closed_loop_poles``
    (the MPC's entry is its terminal/fallback discrete LQR's continuous twin), or ``error``.
    """
    import control as ct  # here, not at import: python-control takes a second to import

    model = build_model(config.model)
    analysis = analyze_linear(model)
    A, B = analysis.A, analysis.B
    ctrb = ct.ctrb(A, B)
    out = {
        "model": model.name,
        "state_names": list(model.state_names),
        "input_names": list(model.input_names),
        "E": analysis.E.tolist(),
        "A": A.tolist(),
        "B": B.tolist(),
        "open_loop_poles": complex_pairs(analysis.eigenvalues),
        "controllability_matrix": ctrb.tolist(),
        "controllability_rank": analysis.controllability_rank,
        "controllability_singular_values": np.linalg.svd(ctrb, compute_uv=False).tolist(),
        "trim": {"x": analysis.trim.x.tolist(), "u": analysis.trim.u.tolist(),
                 "friction_torque_Nm": analysis.trim.friction_torque_Nm},
        "controllers": {},
    }
    if model.nu == 1:
        for name, C in (("theta", ball_angle_output(model)),
                        ("psi", np.eye(model.nx)[[model.index("psi")]])):
            zeros = ct.ss(A, B, C, np.zeros((1, 1))).zeros()
            out[f"zeros_torque_to_{name}"] = complex_pairs(np.sort_complex(zeros))
    for name, spec in config.controllers.items():
        if not isinstance(spec, (LqrSpec, TunedLqrSpec, NmpcSpec)):
            continue
        try:
            if isinstance(spec, NmpcSpec):
                Q, R = weights(spec, model)
                design = design_lqr(model, Q=Q, R=R, integral=spec.integral)
            else:
                design = lqr_design(spec, model)
        except ValueError as err:
            out["controllers"][name] = {"error": str(err).splitlines()[0]}
            continue
        poles = np.sort_complex(design.poles_s)
        out["controllers"][name] = {
            "kind": spec.kind,
            "integral": bool(design.integral),
            "Q": design.Q.tolist(),
            "R": design.R.tolist(),
            "K": design.K.tolist(),
            "closed_loop_poles": complex_pairs(poles),
            "slowest_pole_s": float(np.max(poles.real)),
            "damping_min": float(min((-p.real / abs(p) for p in poles if abs(p) > 0), default=math.nan)),
        }
    return out


def noise_analysis(config: StudyConfig) -> dict:
    """``analysis: {noise: ...}``: the noise requirement measured on the nonlinear loop at the
    study's nominal point, for every ``lqr`` and ``lqr_tuned`` controller (``noise.json``).

    Per controller: the :class:`~workbench.control.noise_response.NoiseResponse` as a dict, or
    ``error``.
    """
    spec = config.analysis.noise
    model = build_model(config.model)
    out = {"sample_hz": spec.sample_hz, "noise_deg_rms": spec.noise_deg_rms,
           "duration_s": spec.duration_s, "controllers": {}}
    for name, controller in config.controllers.items():
        if not isinstance(controller, (LqrSpec, TunedLqrSpec)):
            continue
        try:
            design = lqr_design(controller, model)
            response = simulated_noise_response(
                model, design, requirements_for(controller), sample_hz=spec.sample_hz,
                noise_deg_rms=spec.noise_deg_rms, duration_s=spec.duration_s, seed=spec.seed,
                options=sim_options(config.execution.sim))
        except ValueError as err:
            out["controllers"][name] = {"error": str(err).splitlines()[0]}
            continue
        out["controllers"][name] = response.as_dict()
    return out
