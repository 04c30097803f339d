"""Requirement checks cross-checked against python-control."""

import math

import control as ct
import numpy as np

from workbench import planar_model
from workbench.control.bryson import bryson_weights
from workbench.control.lqr import design_lqr
from workbench.control.requirements import Requirements, linear_checks, noise_transfer_peak


def test_noise_transfer_equals_python_control_frequency_response():
    model = planar_model()
    Q, R = bryson_weights(model, integral=True)
    d = design_lqr(model, Q=Q, R=R, integral=True)
    i = model.index("psi")
    C = np.zeros((1, d.A.shape[0]))
    C[0, i] = 1
    sys = ct.ss(d.A - d.B @ d.K, -d.B @ d.K[:, [i]], C, 0)
    f = np.geomspace(80, 8000, 120)
    mag = np.abs(sys(2j * math.pi * f)).ravel()
    assert abs(noise_transfer_peak(model, d, 80.0) - np.max(mag)) < 1e-12 * np.max(mag)
    # Relative degree 2 from torque to pitch: |T| decays like 1/ω² well above the bandwidth.
    assert mag[-1] < mag[0] * 2e-4 * 1.01


def test_linear_checks_flag_instability_and_noise():
    model = planar_model()
    Q, R = bryson_weights(model, integral=True)
    d = design_lqr(model, Q=Q, R=R, integral=True)
    results = {r.name: r for r in linear_checks(model, d, Requirements())}
    assert results["stable_linear"].passed and results["noise_attenuation"].passed
    # Demanding 99.99 % attenuation cannot be met by this design (|T(80 Hz)| = 2.5e-3).
    strict = {r.name: r for r in linear_checks(model, d, Requirements(noise_attenuation=0.9999))}
    assert not strict["noise_attenuation"].passed and strict["noise_attenuation"].violation > 0
