"""Parameter boxes, vertex grids and scaling: definitions checked on small cases."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench import BallbotParams
from workbench.robust import ParameterBox, StateScaling, model_at


def test_box_about_a_model_reads_its_values_and_scales_about_them(model):
    box = ParameterBox.about(model, {"com_height": 0.2, "slope_deg": 4.0})
    assert box.nominal == (0.6, 0.0)
    assert box.bounds(0.5) == {"com_height": pytest.approx((0.5, 0.7)), "slope_deg": (-2.0, 2.0)}
    assert box.bounds(0.0) == {"com_height": (0.6, 0.6), "slope_deg": (0.0, 0.0)}


def test_from_bounds_is_centred():
    box = ParameterBox.from_bounds({"body_mass": (40.0, 60.0)})
    assert box.nominal == (50.0,) and box.half_width == (10.0,)


@pytest.mark.parametrize("points, count", [(2, 8), (3, 27), (4, 64)])
def test_grid_counts_and_contains_the_corners(points, count):
    box = ParameterBox.about(BallbotParams(), {"body_mass": 10, "com_height": 0.1, "ball_radius": 0.02})
    grid = box.grid(1.0, points)
    assert grid.shape == (count, 3)
    for corner in [box.lower(), box.upper()]:
        assert np.min(np.linalg.norm(grid - corner, axis=1)) < 1e-12


def test_zero_width_axes_collapse():
    box = ParameterBox.about(BallbotParams(), {"body_mass": 0.0, "com_height": 0.1})
    assert box.grid(1.0, 3).shape == (3, 2)
    assert box.grid(0.0, 2).shape == (1, 2)


def test_invalid_boxes_name_the_problem():
    with pytest.raises(ValueError, match="valid names"):
        ParameterBox.about(BallbotParams(), {"com_heigth": 0.1})
    with pytest.raises(ValueError, match="half_width.com_height"):
        ParameterBox(("com_height",), (0.6,), (-0.1,))
    with pytest.raises(ValueError, match="repeated"):
        ParameterBox(("com_height", "com_height"), (0.6, 0.6), (0.1, 0.1))
    with pytest.raises(ValueError, match="grid_points"):
        ParameterBox.from_bounds({"body_mass": (40, 60)}).grid(1.0, 1)


def test_model_at_sets_fields_and_the_slope_in_degrees(model):
    box = ParameterBox.about(model, {"body_mass": 10.0, "slope_deg": 5.0})
    variant = model_at(model, box, [55.0, 3.0])
    assert variant.params.body_mass == 55.0
    assert variant.slope_rad == pytest.approx(math.radians(3.0))
    assert variant.params.com_height == model.params.com_height
    with pytest.raises(ValueError, match="body_mass"):
        model_at(model, box, [-1.0, 0.0])


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(0.01, 100.0), min_size=5, max_size=5), st.floats(0.1, 100.0),
       st.integers(0, 2**31 - 1))
def test_scaling_round_trips(state, torque, seed):
    # x̃ᵀP̃x̃ = xᵀPx and ũ = −K̃x̃ ⇔ u = −Kx for x = T x̃: definitions of the scaled coordinates.
    sc = StateScaling(("a", "b", "c", "d", "e"), tuple(state), (torque,))
    rng = np.random.default_rng(seed)
    K = rng.standard_normal((1, 5))
    x_s = rng.standard_normal(5)
    x = sc.T @ x_s
    np.testing.assert_allclose(sc.gain_from_scaled(sc.gain_to_scaled(K)), K, rtol=1e-12)
    np.testing.assert_allclose(sc.U @ (sc.gain_to_scaled(K) @ x_s), K @ x, rtol=1e-9, atol=1e-12)
    M = rng.standard_normal((5, 5))
    P_s = M @ M.T + np.eye(5)
    assert x @ sc.form_from_scaled(P_s) @ x == pytest.approx(x_s @ P_s @ x_s, rel=1e-9)
    np.testing.assert_allclose(sc.shape_from_scaled(np.linalg.inv(P_s)),
                               np.linalg.inv(sc.form_from_scaled(P_s)), rtol=1e-7,
                               atol=1e-9 * np.abs(sc.shape_from_scaled(np.linalg.inv(P_s))).max())
