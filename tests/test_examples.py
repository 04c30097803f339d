"""The example under examples/ runs, and the notebook conveniences it shows hold: the
python-control view of a model is its linearization with named signals, and the records print
as short summaries."""

import runpy
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def test_the_tour_runs_and_shows_what_it_says(capsys):
    tour = runpy.run_path(str(ROOT / "examples" / "tour.py"))
    out = tour["main"]()
    printed = capsys.readouterr().out
    assert not out["run"].fell and out["metrics"].max_pitch_deg > 0
    # Every printed summary is one short line, not the 80 000 characters of a dataclass repr.
    assert max(len(line) for line in printed.splitlines()) < 300
    assert "Trajectory('velocity_pulse_2rad_s'" in printed and "LqrDesign(continuous" in printed


def test_to_statespace_is_the_linearization_with_named_signals(planar):
    import control as ct

    model, _ = planar
    plant = model.to_statespace()
    A, B = model.linearize()
    np.testing.assert_array_equal(plant.A, A)
    np.testing.assert_array_equal(plant.B, B)
    np.testing.assert_array_equal(plant.C, np.eye(model.nx))
    assert plant.state_labels == list(model.state_names)
    assert plant.input_labels == list(model.input_names)
    assert plant.output_labels == list(model.state_names)
    # The balancing pendulum's unstable pair ±√(g_eff/l) is there (reference: planar_table32,
    # eigenvalues 0, 0, ±4.662 at Table 3.2).
    poles = np.sort(ct.poles(plant).real)
    np.testing.assert_allclose(poles, [-4.662, 0.0, 0.0, 4.662], atol=2e-3)
