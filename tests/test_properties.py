"""Property tests (hypothesis): invariants that must hold for any valid parameters."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench import BallbotParams, planar_model

positive = st.floats(min_value=0.05, max_value=200.0, allow_nan=False)
MODEL = planar_model()


@settings(max_examples=60, deadline=None)
@given(body_mass=positive, com_height=st.floats(0.05, 3.0), pitch_inertia=positive,
       ball_radius=st.floats(0.02, 0.5), slope_deg=st.floats(-20, 20))
def test_mass_matrix_is_symmetric_positive_definite(body_mass, com_height, pitch_inertia,
                                                    ball_radius, slope_deg):
    params = BallbotParams(body_mass=body_mass, com_height=com_height,
                           body_pitch_inertia=pitch_inertia, ball_radius=ball_radius)
    model = MODEL.with_values(params, slope=math.radians(slope_deg))
    for psi in (-1.0, 0.0, 0.7):
        M = model.mass_matrix(model.state(psi=psi))
        np.testing.assert_allclose(M, M.T, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(M) > 0)


@settings(max_examples=60, deadline=None)
@given(body_mass=positive, com_height=st.floats(0.05, 3.0))
def test_upright_robot_is_unstable_with_one_real_pole_pair(body_mass, com_height):
    """An inverted pendulum on a ball: the linearization has eigenvalues 0, 0, ±λ with λ real."""
    model = MODEL.with_values(BallbotParams(body_mass=body_mass, com_height=com_height))
    eig = np.sort(np.linalg.eigvals(model.linearize()[0]))
    assert np.max(np.abs(eig.imag)) < 1e-9
    assert eig.real[-1] > 0 and abs(eig.real[0] + eig.real[-1]) < 1e-9 * eig.real[-1]
