"""Fixtures shared across the test packages."""

import pytest

from workbench.control.bryson import BrysonMaxima, bryson_weights
from workbench.control.lqr import design_lqr
from workbench.models import planar_model, spatial_model

# Softer than the thesis maxima: the 3-D tests turn, push and pulse at rates the thesis
# weights would saturate on.
SPATIAL_SOFT = BrysonMaxima(theta_rad=10, pitch_deg=30, theta_dot_rad_s=50, pitch_rate_deg_s=60,
                            theta_int_rad_times_s=30)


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
