"""Shared factories and golden values for the tests.

Golden numbers are from an independent derivation of the planar model at the thesis's Table 3.2
parameters (the project's reference material, not part of this repository), quoted there to 6-7
significant digits; the tolerances below allow for that rounding only.
"""

from __future__ import annotations

import numpy as np

from workbench.sim.protocol import Controller

# planar_table32.md, "State x = [θ, ψ, θ̇, ψ̇]" block.
REF_A_ABSOLUTE = np.array(
    [
        [0, 0, 1, 0],
        [0, 0, 0, 1],
        [0, -76.720542, 0, 0],
        [0, 21.737487, 0, 0],
    ]
)
REF_B_ABSOLUTE = np.array([0, 0, 1.916058, -0.334550])
# planar_table32.md, relative ball angle φ = θ − ψ.
REF_A32_RELATIVE = -98.458029
REF_B_RELATIVE = np.array([0, 0, 2.250608, -0.334550])
REF_EIGENVALUES = np.array([-4.662348, 0.0, 0.0, 4.662348])
REF_ZEROS = np.array([-2.888224, 2.888224])
REF_E0 = np.array([[1.36, 4.8], [4.8, 30.48]])
REF_DET_E0 = 18.4128
# planar_table32.md slope table: γ [deg] -> (ψ_eq uphill [deg], |u_eq| [N m]).
REF_SLOPE_TRIM = {3: (0.839646, 4.312692), 5: (1.398363, 7.181982), 10: (2.786905, 14.309304)}
# Values are printed with 6 decimals: relative rounding error ≤ 0.5e-6 / smallest magnitude (0.33).
REF_RTOL = 2e-6


def lqr_controller(model, integral=True, **maxima):
    """An integral-action LQR controller from Bryson maxima (default: a soft design that keeps a
    5 rad/s step near the 30 N m limit at Table 3.2 values)."""
    from workbench.control.bryson import BrysonMaxima, bryson_weights
    from workbench.control.feedback import LqrController
    from workbench.control.lqr import design_lqr

    values = dict(theta_rad=10.0, pitch_deg=30.0, theta_dot_rad_s=50.0, pitch_rate_deg_s=60.0,
                  theta_int_rad_times_s=30.0)
    values.update(maxima)
    Q, R = bryson_weights(model, BrysonMaxima(**values), integral=integral)
    return LqrController(model, design_lqr(model, Q=Q, R=R, integral=integral))


class ZeroTorque(Controller):
    """A controller that never acts (protocol test double; the robot must fall)."""

    dt_s = 0.01

    def reset(self, x0):
        pass

    def step(self, t, x, ref):
        import numpy as np

        from workbench.sim.protocol import StepInfo

        return np.zeros(1), StepInfo()
