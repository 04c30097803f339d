"""Fixtures shared across the test packages."""

import pytest

from workbench.control.bryson import bryson_weights
from workbench.control.lqr import design_lqr
from workbench.models import planar_model


@pytest.fixture(scope="session")
def planar():
    """The planar model at Table 3.2 and its integral LQR of the thesis's Bryson maxima."""
    model = planar_model()
    Q, R = bryson_weights(model, None, integral=True)
    return model, design_lqr(model, Q=Q, R=R, integral=True)
