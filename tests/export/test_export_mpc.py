"""The exported NMPC (real-time iteration in C, DAQP): it equals the Python controller, falls
back as it does, builds warning-free from a clean folder and allocates nothing in bb_step."""

import json
import math
import shutil
import subprocess

import numpy as np
import pytest

from workbench.cli import main
from workbench.control.lqr import design_lqr
from workbench.export.library import LibraryController, build_library
from workbench.export.mpc_c import MPC_STATUS_BITS
from workbench.control.mpc import build_mpc
from workbench.control.mpc.condensed import hessian_condition
from workbench.control.mpc.controller import MpcController
from workbench.export.sil import (_WithoutPreview, _nominal_controller, export_controller,
                                  software_in_the_loop)
from workbench.sim.closed_loop import simulate
from workbench.sim.metrics import metrics
from workbench.study.build import build_model, weights
from workbench.study.loader import validate_study_dict

needs_cc = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                              reason="the export tests build C: they need cc and make")

PLANAR = {
    "name": "export_mpc",
    "model": {"kind": "planar", "torque_limit_Nm": 30},
    "controllers": {"mpc": {"kind": "nmpc", "integral": True, "horizon_s": 0.5, "dt_s": 0.02},
                    "hard": {"kind": "nmpc", "integral": True, "horizon_s": 0.5, "dt_s": 0.02,
                             "tilt_constraint": "hard", "tilt_limit_deg": 10}},
    # The thesis's kinds of scenario: a tilt the torque limit binds on, and a velocity step.
    "scenarios": [{"kind": "initial_tilt", "pitch_deg": 12, "duration_s": 1.5},
                  {"kind": "velocity_pulse", "rate_rad_s": 3, "hold_s": 1, "after_s": 0.5}],
}


@pytest.fixture(scope="module")
def planar(tmp_path_factory):
    config = validate_study_dict(PLANAR)
    folder = tmp_path_factory.mktemp("mpc_c")
    export_controller(config, "mpc", folder)
    _, controller = _nominal_controller(config, "mpc")
    # The reference is the Python sequence of phases: the in-process whole step is this C.
    return config, folder, MpcController(controller.problem, whole_step=False)


def _library(folder, controller):
    bits = MPC_STATUS_BITS["qp_failed"] | MPC_STATUS_BITS["nonfinite_input"]
    return LibraryController(folder, controller.dt_s, controller.trim, failure_bits=bits)


@needs_cc
def test_a_thousand_random_states_and_references_give_the_python_torques(planar):
    """A thousand steps at random states and references, each a real-time iteration on the plan
    the step before left (both keep their own), and every 25th a cold start from a reset (the
    SQP iterated to convergence from the reference trajectory): C and Python agree."""
    _, folder, mpc = planar
    library = _library(folder, mpc)
    rng = np.random.default_rng(7)
    worst, saturated = 0.0, 0
    scale = np.array([0.3, math.radians(3), 1.0, math.radians(15)])
    for k in range(1000):
        x = mpc.trim.x + rng.normal(0, scale)
        ref = rng.normal(0, [0.3, 1.0])
        if k % 25 == 0:
            mpc.reset(x)
            library.reset(x)
        u_py, info = mpc.step(0.02 * k, x, ref)
        u_c, step = library.step(0.02 * k, x, ref)
        assert info.success == step.success
        worst = max(worst, float(np.max(np.abs(u_py - u_c))))
        saturated += abs(u_py[0]) >= mpc.problem.torque_limit_Nm - 1e-9
    assert worst <= 1e-9
    assert saturated > 50  # the states reach the torque bound: the QP's constraints are exercised


@needs_cc
def test_in_the_loop_the_library_gives_the_python_torques(planar):
    config, folder, _ = planar
    report = software_in_the_loop(config, "mpc", folder)
    assert report.max_torque_difference_Nm <= 1e-9 and report.fallback_steps == 0
    for run in report.runs:
        assert run.python.max_pitch_deg == pytest.approx(run.library.max_pitch_deg, abs=1e-9)
        assert run.python.fell is False and run.library.fell is False
    assert report.runs[0].saturated_steps > 0  # 12° needs the full 30 N·m
    assert 0 < report.step_time_median_us <= report.step_time_max_us


@needs_cc
def test_unconstrained_first_move_is_the_discrete_lqr(planar):
    _, folder, mpc = planar
    library = _library(folder, mpc)
    model = mpc.model
    x = model.state(psi=math.radians(0.1))
    library.reset(x)
    u, _ = library.step(0.0, x, np.zeros(2))
    lqr = design_lqr(model, Q=mpc.design.Q, R=mpc.design.R, integral=True, discrete_hz=1 / mpc.dt_s)
    expected = lqr.trim.u - lqr.K @ np.concatenate([x, [0.0]])
    assert library.statuses[-1] == 0
    assert u[0] == pytest.approx(expected[0], rel=1e-4)  # as the Python test of the MPC


@needs_cc
def test_a_hard_infeasible_problem_falls_back_in_c_as_in_python(planar, tmp_path):
    config, _, _ = planar
    export_controller(config, "hard", tmp_path)
    _, hard = _nominal_controller(config, "hard")
    hard = MpcController(hard.problem, whole_step=False)
    library = _library(tmp_path, hard)
    x = hard.model.state(psi=math.radians(18))  # beyond the hard 10° bound: no feasible plan
    hard.reset(x)
    library.reset(x)
    u_py, info = hard.step(0.0, x, np.zeros(2))
    u_c, step = library.step(0.0, x, np.zeros(2))
    assert not info.success and info.fallback == "lqr"
    status = library.statuses[-1]
    assert status & MPC_STATUS_BITS["qp_failed"] and status & MPC_STATUS_BITS["fallback_lqr"]
    assert not step.success
    np.testing.assert_allclose(u_c, u_py, atol=1e-9)


@needs_cc
def test_it_builds_warning_free_from_a_clean_folder_without_python(planar, tmp_path):
    _, folder, _ = planar
    clean = tmp_path / "clean"
    shutil.copytree(folder, clean, ignore=shutil.ignore_patterns("*.o", "*.so", "*.a", "sil"))
    makefile = (clean / "Makefile").read_text()
    assert "-Wall -Wextra -Werror" in makefile and "python" not in makefile.lower()
    done = subprocess.run(["make"], cwd=clean, capture_output=True, text=True,
                          env={"PATH": "/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr
    assert "warning" not in (done.stdout + done.stderr).lower()
    assert (clean / "libcontroller.so").exists() and (clean / "libcontroller.a").exists()
    for name in ("controller.c", "rti_generated.c"):
        assert "casadi.h" not in (clean / name).read_text()  # no CasADi runtime needed


@pytest.fixture(scope="module")
def planar_float(planar, tmp_path_factory):
    config, _, _ = planar
    folder = tmp_path_factory.mktemp("mpc_c_float")
    export_controller(config, "mpc", folder, precision="float32")
    return folder


@needs_cc
def test_single_precision_deviates_by_rounding_and_keeps_the_loop(planar, planar_float):
    config, _, _ = planar
    assert "typedef float bb_real;" in (planar_float / "controller.h").read_text()
    assert "-DDAQP_SINGLE_PRECISION" in (planar_float / "Makefile").read_text()
    generated = (planar_float / "rti_generated.c").read_text()
    # float arithmetic throughout: the float math functions, no round trip through double
    assert "#define casadi_real float" in generated and "sinf(" in generated
    assert " sin(" not in generated and "=sin(" not in generated
    # The recorded condition is the nominal controller's: 9.0e3 at this 0.5-s horizon (measured
    # this session; it grows to 1.3e6 at 1 s, see test_mpc_horizon).
    record = json.loads((planar_float / "export.json").read_text())
    _, nominal = _nominal_controller(config, "mpc", problem_only=True)
    assert record["qp_hessian_condition"] == pytest.approx(hessian_condition(nominal), rel=1e-9)
    assert 5e3 < record["qp_hessian_condition"] < 2e4
    report = software_in_the_loop(config, "mpc", planar_float)
    assert report.precision == "float32"
    # Float rounding moves the torques measurably (the double library agrees to 1e-9) but by
    # no more than the float tolerances' order (10 mN·m), with no QP answer rejected.
    assert 1e-7 < report.max_torque_difference_Nm < 1e-2
    assert report.fallback_steps == 0
    for run in report.runs:
        assert run.python.fell == run.library.fell
        assert run.library.control_energy_J == pytest.approx(run.python.control_energy_J, rel=1e-4)
        assert run.library.max_pitch_deg == pytest.approx(run.python.max_pitch_deg, abs=1e-3)


@needs_cc
def test_a_single_precision_core_refuses_a_double_qp_solver(planar_float, tmp_path):
    """rti_core.h stops a build whose DAQP would use another float type than the step."""
    done = subprocess.run(["cc", "-std=c99", "-I", str(planar_float),
                           "-I", str(planar_float / "daqp" / "include"), "-c",
                           str(planar_float / "rti_core.c"), "-o", str(tmp_path / "x.o")],
                          capture_output=True, text=True)
    assert done.returncode != 0 and "DAQP_SINGLE_PRECISION" in done.stderr


def test_single_precision_is_refused_for_a_qp_float_cannot_solve(tmp_path):
    # A 1.5-s horizon: the condensed Hessian's condition at the trim is ~1.5e8 (measured), past
    # what float resolves (1/ε ≈ 8.4e6); every QP of the library would fail.
    config = validate_study_dict(dict(PLANAR, controllers={
        "long": {"kind": "nmpc", "integral": True, "horizon_s": 1.5, "dt_s": 0.02}}))
    with pytest.raises(ValueError, match=r"--float32: .*'long'.*condition"):
        export_controller(config, "long", tmp_path / "out", precision="float32", build=False)
    assert not (tmp_path / "out").exists()


_COUNTING = r"""
#include <stdio.h>
#include <stdlib.h>
#include "controller.h"
static long calls;
void *__real_malloc(size_t); void *__real_calloc(size_t, size_t);
void *__real_realloc(void *, size_t); void __real_free(void *);
void *__wrap_malloc(size_t n) { ++calls; return __real_malloc(n); }
void *__wrap_calloc(size_t a, size_t b) { ++calls; return __real_calloc(a, b); }
void *__wrap_realloc(void *p, size_t n) { ++calls; return __real_realloc(p, n); }
void __wrap_free(void *p) { ++calls; __real_free(p); }
int main(void)
{
    bb_real x[BB_NX] = {0}, ref[BB_NR] = {0}, u[BB_NU];
    long after_init;
    int k;
    if (bb_init() != 0) return 2;
    after_init = calls;
    x[1] = 0.2;  /* a tilt that saturates the torque: the QP's constraints are active */
    for (k = 0; k < 200; ++k) {
        bb_step(x, ref, k * BB_SAMPLE_PERIOD_S, u);
        x[1] *= 0.97;
    }
    bb_reset(x);
    bb_step(x, ref, 0.0, u);  /* a cold start after a reset */
    printf("%ld %ld\n", after_init, calls - after_init);
    return 0;
}
"""


_WITHOUT_INIT = r"""
#include <stdio.h>
#include "controller.h"
int main(void)
{
    bb_real x[BB_NX] = {0}, ref[BB_NR] = {0}, u[BB_NU];
    int status;
    x[1] = 0.05;
    status = bb_step(x, ref, 0.0, u);  /* no bb_init: the step sets the workspace up itself */
    printf("%d %.17g\n", status, u[0]);
    return 0;
}
"""


@needs_cc
def test_a_step_before_bb_init_sets_the_solver_up_instead_of_crashing(planar, tmp_path):
    _, folder, mpc = planar
    (tmp_path / "first.c").write_text(_WITHOUT_INIT)
    subprocess.run(["cc", "-O2", "-std=c99", "-I", str(folder), str(tmp_path / "first.c"),
                    str(folder / "libcontroller.a"), "-lm", "-o", str(tmp_path / "first")],
                   check=True, capture_output=True)
    out = subprocess.run([str(tmp_path / "first")], check=True, capture_output=True, text=True)
    status, u = out.stdout.split()
    x = np.zeros(mpc.model.nx)
    x[1] = 0.05
    mpc.reset(x)
    u_py, _ = mpc.step(0.0, x, np.zeros(2))
    assert int(status) & MPC_STATUS_BITS["qp_failed"] == 0
    assert float(u) == pytest.approx(u_py[0], abs=1e-9)


@needs_cc
def test_bb_step_calls_no_allocator(planar, tmp_path):
    """Counted at run time: the allocator calls (DAQP's workspace, in bb_init) all happen before
    the first step, none in 201 steps (cold and warm)."""
    _, folder, _ = planar
    (tmp_path / "count.c").write_text(_COUNTING)
    wrap = "-Wl," + ",".join(f"--wrap={f}" for f in ("malloc", "calloc", "realloc", "free"))
    subprocess.run(["cc", "-O2", "-std=c99", "-I", str(folder), str(tmp_path / "count.c"),
                    str(folder / "libcontroller.a"), wrap, "-lm", "-o", str(tmp_path / "count")],
                   check=True, capture_output=True)
    out = subprocess.run([str(tmp_path / "count")], check=True, capture_output=True, text=True)
    in_init, in_steps = map(int, out.stdout.split())
    assert in_init > 0 and in_steps == 0


SPATIAL = {
    "name": "export_mpc_3d",
    "model": {"kind": "spatial", "torque_limit_Nm": 30},
    "controllers": {"mpc": {"kind": "nmpc", "integral": True, "horizon_s": 0.4, "dt_s": 0.02}},
    "scenarios": [{"kind": "initial_tilt", "pitch_deg": 6, "duration_s": 1.0}],
}


def _spatial_runs(folder, monkeypatch, cflags: str, precision: str = "double"):
    """The 3-D NMPC exported (built with ``cflags``) and the uncompiled Python controller, each
    in the loop of the SPATIAL scenario: (python, library, python run, library run)."""
    config = validate_study_dict(SPATIAL)
    monkeypatch.setenv("CFLAGS", cflags)
    export_controller(config, "mpc", folder, precision=precision)
    model = build_model(config.model)
    spec = config.controllers["mpc"]
    Q, R = weights(spec, model)
    python = build_mpc(model, Q=Q, R=R, integral=True, config=spec.mpc_config(), compile_mode="none")
    library = _library(folder, python)
    scenario = config.scenarios[0].build()
    ours = simulate(model, _WithoutPreview(python), scenario)
    theirs = simulate(model, library, scenario)
    return python, library, ours, theirs


@needs_cc
def test_the_3d_nmpc_in_c_equals_the_python_controller(tmp_path, monkeypatch):
    """In the closed loop from a tilt, with the heading transform of the terminal cost. The
    Python controller runs uncompiled and the library is built at -O1: the same arithmetic
    without two long compilations of the 3-D model's Jacobian."""
    python, library, ours, theirs = _spatial_runs(tmp_path, monkeypatch, "-O1")
    assert len(library.statuses) == 50 and not any(s & 7 for s in library.statuses)
    assert not metrics(theirs).fell
    # The Python controller is uncompiled (CasADi's virtual machine, its own operation order) and
    # the library is built at -O1: 50 steps of closed loop (plant, integral, plan) carry their
    # rounding differences, hence the looser bound here than for single steps below.
    assert float(np.max(np.abs(ours.u_cmd - theirs.u_cmd))) <= 1e-8
    rng = np.random.default_rng(3)
    for _ in range(6):  # single cold steps at random tilted, turning states
        x = np.array(python.trim.x, float)
        x[[2, 3]] = rng.normal(0, math.radians(3), 2)
        x[4] = rng.uniform(-math.pi, math.pi)  # any heading: the terminal cost is turned
        x[[7, 8, 9]] = rng.normal(0, 0.3, 3)
        ref = rng.normal(0, 0.5, 6)
        python.reset(x)
        library.reset(x)
        u_py, _ = python.step(0.0, x, ref)
        u_c, _ = library.step(0.0, x, ref)
        assert float(np.max(np.abs(u_py - u_c))) <= 1e-9


def test_bad_requests_are_refused_before_anything_is_written(tmp_path):
    config = validate_study_dict(dict(PLANAR, controllers={
        "mpc": PLANAR["controllers"]["mpc"],
        "sparse": {"kind": "nmpc", "horizon_s": 0.5, "backend": "rti_sparse"}}))
    with pytest.raises(ValueError, match="rti_sparse back end"):
        export_controller(config, "sparse", tmp_path / "a", build=False)
    with pytest.raises(ValueError, match="precision: 'half'"):
        export_controller(config, "mpc", tmp_path / "b", precision="half", build=False)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    study = tmp_path / "s.yaml"
    study.write_text(json.dumps(PLANAR))
    file = tmp_path / "a_file"
    file.write_text("x")
    assert main(["export", str(study), "--controller", "mpc", "--out", str(file)]) == 2
    assert file.read_text() == "x"


@needs_cc
def test_the_3d_nmpc_in_single_precision_settles_its_cold_start(tmp_path, monkeypatch):
    """In float the cold start's plan never moves by less than the double settle threshold
    (1e-6 of the limit, below float's rounding), and run to all its rounds the SQP iteration
    grows a wheel torque the symmetric tilt leaves at 0 from the rounding floor, about 3x per
    round (to 5 N m at the first step; the round changes were 30, 0.88, 0.026, 0.0052, 0.016,
    0.046, ... N m). The floor is above the float settle threshold (3 mN m), so the step also
    stops at the first round that moves the plan more than the last, keeping the plan from
    before it. Built at -O0: the same IEEE arithmetic, a quicker build of the 3-D Jacobian."""
    python, library, ours, theirs = _spatial_runs(tmp_path, monkeypatch, "-O0", "float32")
    assert not any(s & 7 for s in library.statuses) and not metrics(theirs).fell
    assert abs(theirs.u_cmd[0, 0]) < 1e-2  # the first wheel: 0 by symmetry in double
    # Cold starts at other pure pitch tilts, where the mode's floor and growth differ: measured
    # 7e-5 .. 1.4e-2 N m from the double controller; without the round rule (and with the
    # energy-route model) 17-20 N m at four of these eight tilts.
    pitch = python.model.index("psi_y")
    for degrees in (3.0, 3.643, 4.5, 6.0, 6.007, 7.0, 7.742, 8.5):
        x = np.array(python.trim.x, float)
        x[pitch] = math.radians(degrees)
        python.reset(x)
        library.reset(x)
        u_py, _ = python.step(0.0, x, np.zeros(6))
        u_c, _ = library.step(0.0, x, np.zeros(6))
        assert float(np.max(np.abs(u_py - u_c))) < 0.05, degrees
    # Each later step is one iteration from the shifted plan, which carries its rounding on:
    # the same mode grows for ~10 steps before the closed loop damps it. Measured 0.024 N m at
    # this tilt (the energy-route model without the round rule stayed under the earlier bound,
    # 2e-2, here, and was 31 N m off at 6.007 degrees); a tenth of a percent of the limit.
    assert float(np.max(np.abs(ours.u_cmd - theirs.u_cmd))) < 0.03
