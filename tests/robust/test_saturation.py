"""Region of attraction of the saturated thesis design: certificate against nonlinear simulation."""

import json
import math

import numpy as np
import pytest

from workbench.control.bryson import bryson_weights
from workbench.control.feedback import LqrController
from workbench.control.lqr import design_lqr
from workbench.robust import (
    InitialState,
    LmiSettings,
    ParameterBox,
    TrustRegion,
    largest_recoverable,
    sampled_recovery,
    saturation_region,
    with_gain,
)
from workbench.sim.closed_loop import SimOptions, simulate
from workbench.sim.scenarios import InitialTilt

TORQUE = 30.0  # thesis torque limit [N m]


@pytest.fixture(scope="module")
def tilt_region(model, design, scaling):
    return saturation_region(model, design.K, scaling=scaling, torque_limit_Nm=TORQUE,
                             maximize="psi", trust=TrustRegion(), coverage_samples=16)


@pytest.fixture(scope="module")
def simulated_tilt(model, design):
    return largest_recoverable(model, design, state="psi", torque_limit_Nm=TORQUE)


def test_region_is_certified_and_its_conditions_hold(tilt_region, design, scaling):
    r = tilt_region
    assert r.certified, r.message
    assert r.solve.check_passed
    P, H = r.P, r.H
    Q = np.linalg.inv(P)
    # |H x| ≤ u_max on E (max over E is √(H Q Hᵀ)); E inside the trust region.
    assert math.sqrt((H @ Q @ H.T).item()) <= TORQUE * (1 + 1e-6)
    assert math.sqrt(Q[1, 1]) <= math.radians(10.0) * (1 + 1e-6)
    assert math.sqrt(Q[3, 3]) <= math.radians(120.0) * (1 + 1e-6)
    # The unsaturated loop is one vertex of co{−Kx, Hx}: since it is inside the hull, the
    # saturation limit is reached inside E (the thesis gain saturates at ~0.9° of tilt).
    assert math.sqrt((design.K @ Q @ design.K.T).item()) > TORQUE
    assert r.coverage is not None and r.coverage.holds
    json.dumps(r.to_dict(), allow_nan=False)


def test_certified_tilt_does_not_exceed_the_simulated_recoverable_tilt(tilt_region, simulated_tilt):
    assert simulated_tilt.status == "found"
    # Measured (docs/robust.md): certified 6.50°, simulated 15.37° (bisection to 0.05°).
    assert tilt_region.tilt_deg <= simulated_tilt.value_deg
    # Golden values, measured here (docs/robust.md, trust region 10°, 120°/s): a certificate that
    # shrank to nothing or grew past the simulation would both show.
    assert tilt_region.tilt_deg == pytest.approx(6.50, abs=0.05)
    assert simulated_tilt.value_deg == pytest.approx(15.37, abs=0.2)


def test_states_inside_the_ellipsoid_recover_in_nonlinear_simulation(model, design, tilt_region):
    # Eight states on the boundary (0.99 level) of the z = 0 slice, nonlinear plant, 100 Hz
    # sampled controller, saturation at 30 N m.
    runs = sampled_recovery(model, design, tilt_region.P, n_samples=8, seed=0, radius=0.99,
                            torque_limit_Nm=TORQUE)
    assert runs.all_recovered, runs.recovered
    levels = [np.concatenate([x, [0.0]]) @ tilt_region.P @ np.concatenate([x, [0.0]])
              for x in runs.offsets]
    np.testing.assert_allclose(levels, 0.99**2, rtol=1e-9)


def test_tilt_rate_region_against_simulation(model, design, scaling):
    r = saturation_region(model, design.K, scaling=scaling, torque_limit_Nm=TORQUE,
                          maximize="psi_dot")
    assert r.certified, r.message
    rate = largest_recoverable(model, design, state="psi_dot", upper=math.radians(1000.0),
                               tolerance=math.radians(0.2), torque_limit_Nm=TORQUE)
    # Measured: certified 17.6°/s, simulated 46.7°/s.
    assert 5.0 < math.degrees(r.axis_limits["psi_dot"]) <= rate.value_deg


def test_equilibrium_linearization_alone_overreaches(model, design, scaling, tilt_region):
    # Without a trust region the ellipsoid of the linear model extends to ~115° of tilt (and
    # certifies an 8.9° tilt axis): the LMI knows nothing of sin ψ. That is why the trust region
    # is the default.
    linear = saturation_region(model, design.K, scaling=scaling, trust=None)
    assert linear.certified
    assert math.degrees(linear.extents["psi"]) > 45.0
    assert math.degrees(tilt_region.extents["psi"]) <= 10.0 * (1 + 1e-6)


def test_parameter_box_shrinks_the_region(model, design, scaling, tilt_region):
    # grid_points=3 puts the nominal point among the vertices, so the feasible set is a subset
    # of the nominal one's and the optimum cannot grow.
    box = ParameterBox.about(model, {"body_mass": 5.0, "com_height": 0.05})
    r = saturation_region(model, design.K, scaling=scaling, box=box, grid_points=3,
                          trust=TrustRegion(grid_points=2))
    nominal = saturation_region(model, design.K, scaling=scaling, trust=TrustRegion(grid_points=2))
    assert r.certified and nominal.certified
    assert r.n_vertices == 9 * 8
    assert r.tilt_deg <= nominal.tilt_deg * (1 + 1e-6)


def test_failures_are_data(model, design, scaling):
    broken = saturation_region(model, design.K, scaling=scaling,
                               settings=LmiSettings(solvers=("NOPE",)))
    assert not broken.certified and broken.status == "solver_failed"
    steep = saturation_region(model.with_values(slope=math.radians(30.0)), design.K,
                              scaling=scaling)
    assert steep.status == "model_error" and "torque limit" in steep.message
    with pytest.raises(ValueError, match="valid names"):
        saturation_region(model, design.K, scaling=scaling, maximize="pitch")


def test_initial_state_scenario_matches_initial_tilt(model, design):
    # The two scenarios start the same tilt from the same trim: identical runs.
    controller = LqrController(model, design, 100.0)
    options = SimOptions()  # the model's drive: the thesis's 30 N m
    a = simulate(model, controller, InitialTilt(pitch_deg=5.0, duration_s=2.0), options)
    b = simulate(model, controller, InitialState(tuple(model.state(psi=math.radians(5.0))), 2.0),
                 options)
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)


def test_with_gain_recomputes_the_poles(design, model):
    same = with_gain(design, design.K)
    np.testing.assert_allclose(np.sort_complex(same.poles), np.sort_complex(design.poles),
                               rtol=1e-9)
    Q, R = bryson_weights(model, integral=True)
    discrete = design_lqr(model, Q=Q, R=R, integral=True, discrete_hz=100.0)
    again = with_gain(discrete, discrete.K)
    np.testing.assert_allclose(np.sort_complex(again.poles), np.sort_complex(discrete.poles),
                               rtol=1e-9)
    with pytest.raises(ValueError, match="shape"):
        with_gain(design, design.K[:, :4])
