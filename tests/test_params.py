import dataclasses

import pytest

from workbench import BallbotParams
from workbench.params import param_names


def test_defaults_are_thesis_table_3_2():
    p = BallbotParams()
    assert (p.body_mass, p.ball_mass, p.ball_radius, p.ball_inertia) == (50, 2.5, 0.16, 0.016)
    assert (p.body_pitch_inertia, p.body_roll_inertia, p.com_height, p.gravity) == (
        12.48,
        12.48,
        0.6,
        9.81,
    )
    # Additions default to the thesis model (no wheel dynamics, damping or friction).
    assert p.wheel_mass == p.wheel_inertia == p.ball_body_damping == 0
    assert p.rolling_resistance_f0 == p.rolling_resistance_f2 == p.static_friction_torque == 0


def test_frozen_and_replace():
    p = BallbotParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.body_mass = 60  # type: ignore[misc]
    assert dataclasses.replace(p, body_mass=75).body_mass == 75.0
    assert p.replace(com_height=0.9).com_height == 0.9
    assert BallbotParams(body_mass=70).body_mass == 70


@pytest.mark.parametrize(
    "field",
    ["body_mass", "ball_mass", "ball_radius", "ball_inertia", "body_pitch_inertia", "com_height",
     "wheel_radius", "gravity"],
)
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_non_positive_rejected_naming_field(field, value):
    with pytest.raises(ValueError, match=field):
        BallbotParams(**{field: value})


@pytest.mark.parametrize(
    "field",
    ["wheel_mass", "wheel_inertia", "ball_body_damping", "rolling_resistance_f0",
     "rolling_resistance_f2", "static_friction_torque"],
)
def test_negative_rejected_zero_allowed(field):
    BallbotParams(**{field: 0.0})
    with pytest.raises(ValueError, match=field):
        BallbotParams(**{field: -0.1})


@pytest.mark.parametrize("value", [float("nan"), float("inf"), "50", True, None])
def test_non_numbers_rejected(value):
    with pytest.raises(ValueError, match="body_mass"):
        BallbotParams(body_mass=value)


def test_replace_unknown_name_lists_valid_names():
    with pytest.raises(ValueError, match="body_mass") as info:
        BallbotParams().replace(bodymass=3)
    assert "bodymass" in str(info.value)
    assert set(param_names()) <= set(str(info.value).replace(",", " ").split())
