"""The RK4 step's chain-rule Jacobians are the exact derivatives of the discrete map."""

import casadi as ca
import numpy as np
import pytest

from workbench import planar_model, spatial_model
from workbench.numerics.rk4 import rk4, rk4_sensitivity


@pytest.mark.parametrize("make", [planar_model, spatial_model], ids=["planar", "spatial"])
def test_rk4_sensitivity_equals_algorithmic_differentiation_of_rk4(make):
    model = make()
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    h = 0.02
    f = model.f_smooth_p(x, u, model.p)
    jac = ca.Function("j", [x, u], [f, ca.jacobian(f, x), ca.jacobian(f, u)])
    reference = rk4(lambda s, tau: model.f_smooth_p(s, u, model.p), x, h)
    ad = ca.Function("ad", [x, u], [reference, ca.jacobian(reference, x), ca.jacobian(reference, u)])
    chain = ca.Function("chain", [x, u], list(rk4_sensitivity(lambda s, tau: jac(s, u), x, h)))
    rng = np.random.default_rng(3)
    for _ in range(5):
        xv = rng.normal(size=model.nx) * 0.4
        uv = rng.normal(size=model.nu) * 10
        for a, b in zip(ad(xv, uv), chain(xv, uv)):
            a, b = np.array(a), np.array(b)
            assert np.max(np.abs(a - b)) <= 1e-12 * (1 + np.max(np.abs(a)))
