import textwrap

import pytest

SMALL_STUDY = """
name: small
model: {kind: planar}
controllers:
  soft: {kind: lqr, integral: true, bryson: {pitch_deg: 30, theta_rad: 10, theta_dot_rad_s: 50, pitch_rate_deg_s: 60, theta_int_rad_times_s: 30}}
  stiff: {kind: lqr, integral: true}
scenarios:
  - {kind: initial_tilt, pitch_deg: 3, duration_s: 2}
  - {kind: push, duration_s: 2, push_s: 0.3}
sweep:
  grid: {model.params.body_mass: [40, 60, 80]}
  zip: {model.params.com_height: [0.5, 0.7]}
execution: {chunk_size: 2}
"""


@pytest.fixture
def write_study(tmp_path):
    def write(text: str, name: str = "study.yaml"):
        path = tmp_path / name
        path.write_text(textwrap.dedent(text))
        return path

    return write
