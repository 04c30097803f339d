"""The exported C controller: it builds warning-free, allocates nothing, and in the loop gives the
Python law's torques (to rounding in double precision; a measured deviation in float32),
planar and 3-D."""

import json
import shutil
import subprocess

import numpy as np
import pytest

from workbench.cli import main
from workbench.export.library import LibraryController
from workbench.export.sil import EXPORT_RECORD, export_controller, software_in_the_loop
from workbench.study.loader import validate_study_dict

needs_cc = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                              reason="the export tests build C: they need cc and make")

PLANAR = {
    "name": "export_planar",
    "controllers": {"lqr": {"kind": "lqr", "integral": True},
                    "mpc": {"kind": "nmpc", "horizon_s": 0.5, "backend": "ipopt"}},
    "scenarios": [{"kind": "initial_tilt", "pitch_deg": 6, "duration_s": 2},
                  {"kind": "velocity_pulse", "rate_rad_s": 2, "hold_s": 1, "after_s": 1}],
}
SPATIAL = {
    "name": "export_spatial",
    "model": {"kind": "spatial"},
    "controllers": {"lqr": {"kind": "lqr", "integral": True}, "planes": {"kind": "lqr_per_plane"}},
    "scenarios": [{"kind": "turn"}],
}


@pytest.fixture(scope="module")
def planar_export(tmp_path_factory):
    config = validate_study_dict(PLANAR)
    folder = tmp_path_factory.mktemp("planar_c")
    export_controller(config, "lqr", folder)
    return config, folder


@needs_cc
def test_the_library_builds_with_the_strict_flags_and_calls_no_allocator(planar_export):
    _, folder = planar_export
    for name in ("controller.h", "controller.c", "Makefile", "README.md", "libcontroller.so",
                 "libcontroller.a", EXPORT_RECORD):
        assert (folder / name).exists(), name
    assert "-Wall -Wextra -Werror" in (folder / "Makefile").read_text()
    undefined = subprocess.run(["nm", "-u", str(folder / "controller.o")], capture_output=True,
                               text=True, check=True).stdout
    for allocator in ("malloc", "calloc", "realloc", "free"):
        assert allocator not in undefined.split()
    source = (folder / "controller.c").read_text()
    assert "#include <stdlib.h>" not in source and "static bb_real z[BB_NZ];" in source


@needs_cc
def test_in_the_loop_the_library_gives_the_python_laws_torques(planar_export):
    config, folder = planar_export
    report = software_in_the_loop(config, "lqr", folder)
    assert report.precision == "double" and report.fallback_steps == 0
    assert report.max_torque_difference_Nm <= 1e-9
    assert [r.scenario for r in report.runs] == ["initial_tilt_6deg", "velocity_pulse_2rad_s"]
    for run in report.runs:
        assert run.python.max_pitch_deg == pytest.approx(run.library.max_pitch_deg, abs=1e-9)
        assert run.steps > 100
    # The 6° start drives the torque into its limit: the library flags it.
    assert report.runs[0].saturated_steps > 0
    assert 0 < report.step_time_median_us <= report.step_time_max_us


@needs_cc
def test_single_precision_deviates_measurably_but_keeps_the_loop(tmp_path):
    config = validate_study_dict(PLANAR)
    export_controller(config, "lqr", tmp_path, precision="float32")
    assert "typedef float bb_real;" in (tmp_path / "controller.h").read_text()
    report = software_in_the_loop(config, "lqr", tmp_path)
    assert report.precision == "float32"
    # Float rounding of the gains and states (≈ 1e-7 relative of torques of tens of N·m).
    assert 1e-9 < report.max_torque_difference_Nm < 1e-3
    for run in report.runs:
        assert run.python.fell == run.library.fell
        assert run.python.max_pitch_deg == pytest.approx(run.library.max_pitch_deg, rel=1e-4)


@needs_cc
@pytest.mark.parametrize("name", ["lqr", "planes"])
def test_the_3d_library_turns_the_error_into_the_heading_frame(tmp_path, name):
    # The MIMO LQR and the per-plane design (three planar loops mapped to the wheels) alike.
    config = validate_study_dict(SPATIAL)
    export_controller(config, name, tmp_path)
    assert "sin(x[4])" in (tmp_path / "controller.c").read_text()  # ψz, the heading
    report = software_in_the_loop(config, name, tmp_path)
    assert report.max_torque_difference_Nm <= 1e-9
    run = report.runs[0]
    assert not run.library.fell and run.steps > 300


@needs_cc
def test_a_non_finite_input_returns_the_trim_torque_and_says_so(planar_export):
    config, folder = planar_export
    from workbench.export.sil import _nominal_controller
    _, controller = _nominal_controller(config, "lqr")
    library = LibraryController(folder, controller.dt_s, controller.trim)
    library.reset(controller.trim.x)
    x = np.array(controller.trim.x, float)
    x[1] = np.nan
    u, info = library.step(0.0, x, np.zeros(2))
    assert library.statuses[-1] & 2 and not info.success
    np.testing.assert_allclose(u, controller.trim.u)


def test_bad_requests_name_what_is_wrong(tmp_path):
    config = validate_study_dict(PLANAR)
    with pytest.raises(ValueError, match="'nope' is not one of the study's controllers"):
        export_controller(config, "nope", tmp_path, build=False)
    with pytest.raises(ValueError, match="only the condensed real-time iteration"):
        export_controller(config, "mpc", tmp_path / "ipopt", build=False)
    assert not (tmp_path / "ipopt").exists()  # refused before anything is written
    with pytest.raises(ValueError, match="holds no exported controller"):
        software_in_the_loop(config, "lqr", tmp_path)
    other = validate_study_dict(dict(PLANAR, name="other", scenarios=PLANAR["scenarios"][:1]))
    export_controller(other, "lqr", tmp_path, build=False)
    with pytest.raises(ValueError, match="export it again"):
        software_in_the_loop(config, "lqr", tmp_path)


@needs_cc
def test_the_commands_export_and_compare(tmp_path, capsys):
    study = tmp_path / "s.yaml"
    study.write_text(json.dumps(PLANAR))
    out = tmp_path / "c"
    assert main(["export", str(study), "--controller", "lqr", "--out", str(out)]) == 0
    assert main(["sil", str(study), "--controller", "lqr", "--export", str(out), "--json"]) == 0
    printed = capsys.readouterr().out
    record = json.loads(printed[printed.index("{"):])
    assert record["max_torque_difference_Nm"] <= 1e-9 and record["fallback_steps"] == 0
    assert main(["export", str(study), "--controller", "mpc", "--out", str(out)]) == 2
