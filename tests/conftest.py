"""Fixtures shared across the test packages."""

import gc
import math

import numpy as np
import pytest

from workbench.control.bryson import BrysonMaxima, bryson_weights
from workbench.control.lqr import design_lqr
from workbench.models import planar_model, spatial_model

# Softer than the thesis maxima: the 3-D tests turn, push and pulse at rates the thesis
# weights would saturate on.
SPATIAL_SOFT = BrysonMaxima(theta_rad=10, pitch_deg=30, theta_dot_rad_s=50, pitch_rate_deg_s=60,
                            theta_int_rad_times_s=30)


# -- garbage collection ------------------------------------------------------------------------
# Every MPC ``reset`` runs a full ``gc.collect()`` (workbench/control/mpc/controller.py), and the
# suite resets MPCs many hundreds of times. A full collection walks every tracked object of the
# process — here the ~220 000 of the imported packages (CasADi, pandas, matplotlib, Hypothesis,
# the test modules): ~0.1 s each time (measured), 20 s of the lqr_vs_mpc study alone. ``gc.freeze()`` moves the objects alive at that moment
# into the permanent generation, which collections skip; it changes no object and no test's
# outcome (what is garbage now is collected first; objects made later are collected as before),
# only how long each collection takes. Done once collection has imported everything, and again
# at each new test module, after the previous module's fixtures are gone.

def pytest_collection_finish(session):
    gc.collect()
    gc.freeze()


_LAST_MODULE = []


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    module = getattr(item, "module", None)
    if not _LAST_MODULE or _LAST_MODULE[0] is not module:
        _LAST_MODULE[:] = [module]
        gc.collect()
        gc.freeze()


@pytest.fixture(scope="session")
def planar():
    """The planar model at Table 3.2 and its integral LQR of the thesis's Bryson maxima."""
    model = planar_model()
    Q, R = bryson_weights(model, None, integral=True)
    return model, design_lqr(model, Q=Q, R=R, integral=True)


@pytest.fixture(scope="session")
def spatial():
    """The 3-D model at Table 3.2 and its integral LQR of :data:`SPATIAL_SOFT`."""
    model = spatial_model()
    Q, R = bryson_weights(model, SPATIAL_SOFT, integral=True)
    return model, design_lqr(model, Q=Q, R=R, integral=True)


def as_the_studies_build_it(reference, **spec):
    """``build_model(ModelSpec(**spec))``, checked to be the same model as ``reference``.

    ``build_model`` keeps one compiled model structure per process, and the MPC's compiled
    pieces (RTI steps, sparse QPs, IPOPT NLPs; memoized on that structure's Functions) are then
    shared by every test and study built on it, instead of each module compiling its own. The
    asserts make sure nothing else changes: the same parameters, drive, friction, layout and
    slope as ``reference`` (e.g. ``planar_model()``), and bit-identical dynamics at a state with
    torque and push.
    """
    from workbench.study.build import build_model
    from workbench.study.schema import ModelSpec

    model = build_model(ModelSpec(**spec))
    assert np.array_equal(model.p, reference.p) and model.params == reference.params
    assert (model.name, model.drive, model.friction, model.layout, model.slope_rad) == (
        reference.name, reference.drive, reference.friction, reference.layout, reference.slope_rad)
    x, u, w = [0.3, math.radians(12.0), -1.5, 0.7], [12.5], [40.0]
    assert np.array_equal(np.array(model.f_w_p(x, u, w, model.p)),
                          np.array(reference.f_w_p(x, u, w, reference.p)))
    return model
