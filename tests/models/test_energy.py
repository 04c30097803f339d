"""Energy conservation of the unforced, undamped, frictionless model (a physics identity)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from workbench import BallbotParams, planar_model


def _drift(model, x0, t_end=10.0):
    rhs = lambda t, x: np.array(model.f(x, 0.0)).ravel()  # noqa: E731
    sol = solve_ivp(rhs, (0, t_end), x0, method="DOP853", rtol=1e-13, atol=1e-13, dense_output=False)
    assert sol.success, sol.message
    energies = np.array([model.energy(x) for x in sol.y.T])
    return np.max(np.abs(energies - energies[0])) / abs(energies[0]), sol


@pytest.mark.parametrize(
    "params, slope, coordinates",
    [
        (BallbotParams(), 0.0, "absolute"),
        (BallbotParams(wheel_mass=1.5, wheel_inertia=0.004, wheel_radius=0.05), 0.0, "absolute"),
        (BallbotParams(wheel_mass=1.5, wheel_inertia=0.004), math.radians(5), "relative"),
    ],
)
def test_energy_conserved_from_10_deg_tilt(params, slope, coordinates):
    model = planar_model(params, slope=slope, coordinates=coordinates)
    x0 = model.state(psi=math.radians(10))
    drift, sol = _drift(model, x0)
    assert drift <= 1e-8
    # The robot really moved: it fell through large angles, so the check is not vacuous.
    assert np.max(np.abs(sol.y[model.index("psi")])) > 1.0


def test_damping_dissipates_energy():
    model = planar_model(BallbotParams(ball_body_damping=2.0))
    x0 = model.state(psi=math.radians(10))
    rhs = lambda t, x: np.array(model.f(x, 0.0)).ravel()  # noqa: E731
    sol = solve_ivp(rhs, (0, 3), x0, method="DOP853", rtol=1e-11, atol=1e-11)
    energies = np.array([model.energy(x) for x in sol.y.T])
    assert np.all(np.diff(energies) <= 1e-7)
    assert energies[-1] < energies[0] - 1.0
