"""The 3-D model: energy, decoupling at upright, wheel symmetry, torque mapping, coupling."""

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tests import problems as ref
from workbench import BallbotParams, planar_model, spatial_model
from workbench.cli import main
from workbench.models.coupling import SUBSYSTEMS, coupling_report
from workbench.models.spatial import equivalent_torques, torque_map, wheel_torques

THESIS_POINT = dict(theta_x_dot=4, theta_y_dot=8, psi_x=0.3, psi_x_dot=-0.5, psi_y=0.2,
                    psi_y_dot=0.4, psi_z_dot=0.4)  # thesis 4.4.2


@pytest.fixture(scope="module")
def model():
    return spatial_model()


@pytest.mark.parametrize("params", [BallbotParams(),
                                    BallbotParams(wheel_mass=1.2, wheel_inertia=0.003, body_yaw_inertia=2.0)])
def test_energy_conserved_from_a_tilted_spinning_state(params):
    model = spatial_model(params, slope=math.radians(3))
    x0 = model.state(psi_x=0.1, psi_y=0.15, theta_x_dot=0.5, theta_y_dot=-0.3, psi_x_dot=0.2,
                     psi_y_dot=0.1, psi_z_dot=1.0)
    sol = solve_ivp(lambda t, x: np.array(model.f(x, np.zeros(3))).ravel(), (0, 10), x0,
                    method="DOP853", rtol=1e-13, atol=1e-13)
    energies = np.array([model.energy(x) for x in sol.y.T])
    assert np.max(np.abs(energies - energies[0])) / abs(energies[0]) <= 1e-8
    assert np.max(np.abs(sol.y[model.index("psi_z")])) > 1.0  # it really spun and moved


def test_upright_linearization_decouples_into_planar_blocks(model):
    A, B = model.linearize()
    report = coupling_report(model, A, B)
    assert report["max_ratio"] <= 1e-12
    for name in ("xz", "yz"):
        states = [model.index(s) for s in SUBSYSTEMS[name][0]]
        eig = np.sort(np.linalg.eigvals(A[np.ix_(states, states)]).real)
        np.testing.assert_allclose(eig, ref.REF_EIGENVALUES, rtol=ref.REF_RTOL, atol=1e-9)


def test_tilt_blocks_equal_the_planar_model_through_the_torque_map(model):
    A, B = model.linearize()
    B_eq = B @ np.linalg.inv(torque_map(model.params))
    A_p, B_p = planar_model().linearize()
    xz = [model.index(s) for s in SUBSYSTEMS["xz"][0]]
    np.testing.assert_allclose(A[np.ix_(xz, xz)], A_p, atol=1e-10)
    np.testing.assert_allclose(B_eq[xz, 1], B_p[:, 0], rtol=1e-10, atol=1e-12)


def test_equal_wheel_torques_give_pure_yaw(model):
    xdot = np.array(model.f(np.zeros(10), [2.0, 2.0, 2.0])).ravel()
    assert xdot[model.index("psi_z_dot")] != 0
    others = [i for i in range(5, 10) if i != model.index("psi_z_dot")]
    assert np.max(np.abs(xdot[others])) < 1e-12
    u = equivalent_torques(model.params, [2.0, 2.0, 2.0])
    assert abs(u[0]) < 1e-12 and abs(u[1]) < 1e-12 and u[2] != 0


def test_rotating_the_wheels_by_120_degrees_permutes_the_inputs(model):
    rotated = spatial_model(model.params.replace(wheel_azimuth_deg=120.0))
    rng = np.random.default_rng(5)
    for _ in range(20):
        x, u = rng.normal(size=10) * 0.3, rng.normal(size=3) * 5
        np.testing.assert_allclose(np.array(rotated.f(x, u)), np.array(model.f(x, [u[2], u[0], u[1]])),
                                   rtol=1e-10, atol=1e-10)


def test_torque_map_round_trip_and_slope_trim(model):
    target = np.array([1.0, -2.0, 0.5])
    np.testing.assert_allclose(equivalent_torques(model.params, wheel_torques(model.params, target)), target)
    trim = spatial_model(slope=math.radians(5)).trim()
    psi_eq, u_eq = ref.REF_SLOPE_TRIM[5]
    assert math.degrees(trim.x[model.index("psi_y")]) == pytest.approx(-psi_eq, rel=ref.REF_RTOL)
    assert equivalent_torques(model.params, trim.u)[1] == pytest.approx(-u_eq, rel=ref.REF_RTOL)
    assert abs(trim.x[model.index("psi_x")]) < 1e-12


def test_coupling_is_reported_at_the_thesis_operating_point(model):
    A, B = model.linearize(model.state(**THESIS_POINT), np.zeros(3))
    report = coupling_report(model, A, B)
    assert min(report["A"].values()) > 0.05 and report["max_ratio"] > 1.0


def test_cli_spatial_json(capsys):
    at = ",".join(f"{k}={v}" for k, v in THESIS_POINT.items())
    assert main(["model", "spatial", "--at", at, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for key in ("state_names", "input_names", "A", "B", "eigenvalues", "controllable", "trim", "coupling"):
        assert key in data
    assert len(data["state_names"]) == 10 and data["operating_point"]["x"][6] == 8
    assert main(["model", "spatial", "--at", "psi=1"]) == 2
    assert "valid names" in capsys.readouterr().err


def test_friction_is_refused_in_3d():
    with pytest.raises(ValueError, match="not modelled in the spatial model"):
        spatial_model(BallbotParams(rolling_resistance_f0=0.01))


def test_per_plane_design_contains_the_planar_closed_loop_twice(model):
    from workbench.control.bryson import BrysonMaxima, bryson_weights
    from workbench.control.lqr import design_lqr
    from workbench.control.per_plane import design_per_plane

    maxima = BrysonMaxima(pitch_deg=30, theta_dot_rad_s=50)
    design = design_per_plane(model, maxima)
    planar = planar_model()
    Q, R = bryson_weights(planar, maxima, integral=True)
    planar_poles = design_lqr(planar, Q=Q, R=R, integral=True).poles
    for pole in planar_poles:
        assert np.sum(np.abs(design.poles_s - pole) < 1e-6) >= 2
    assert design.stable and design.K.shape == (3, 13)
