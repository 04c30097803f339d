"""The noise requirement measured on the nonlinear loop agrees with the exact sampled loop's
transfer function (the loop is linear at this noise level), planar and 3-D."""

import numpy as np
import pytest

from workbench.control.noise_response import simulated_noise_response


@pytest.mark.parametrize("which", ["planar", "spatial"])
def test_the_measured_noise_gain_is_the_sampled_loops(planar, spatial, which):
    model, design = planar if which == "planar" else spatial
    response = simulated_noise_response(model, design, sample_hz=1000.0, duration_s=12.0,
                                        segment=2048, seed=2)
    assert response.frequency_hz[0] >= 80.0 and response.frequency_hz[-1] < 500.0
    # Welch's estimate with ~11 averaged segments: where the coherence is high, within 3 %.
    sure = response.coherence > 0.9
    assert sure.mean() > 0.5
    np.testing.assert_allclose(response.simulated_gain[sure], response.sampled_gain[sure],
                               rtol=0.03)
    assert response.simulated_attenuation == pytest.approx(response.sampled_attenuation, abs=5e-3)
    # The thesis requirement (≥ 70 % above 80 Hz) holds for both designs, measured.
    assert response.simulated_attenuation >= 0.7
    assert response.torque_rms_Nm > 0  # the noise does reach the drive (3-D: some wheel)
