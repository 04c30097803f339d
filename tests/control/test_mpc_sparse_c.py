"""The ``rti_sparse`` step as one compiled call equals the Python sequence of its phases.

The compiled step (workbench.control.mpc.sparse_c) runs the same generated preparation and post
as the Python sequence and the same HPIPM library (CasADi's), posed as CasADi's HPIPM interface
poses it. On the planar model nothing differs: torques, states, statuses and fallbacks are equal
bit for bit, where the fast answer fails its check and the careful solve takes over, and where
every QP fails and the controller falls back. On the 3-D model the terminal weight turned into
the heading frame is a product in C there and in NumPy here, which rounds differently: the
torques agree to 1e-9 N m.
"""

import dataclasses
import math

import numpy as np
import pytest

from workbench import planar_model, spatial_model
from workbench.control.bryson import BrysonMaxima, bryson_weights
from workbench.control.mpc import MpcConfig, build_mpc
from workbench.control.mpc.problem import StepData
from workbench.control.mpc.sparse_c import hpipm_libraries
from workbench.control.mpc.sparse_tables import stage_tables
from workbench.control.mpc.sparse import SparseRti
from workbench.control.mpc.sparse_step import (FAST_ITERATIONS, QP_DATA, SPARSE_PREPARE_INPUTS,
                                               build_sparse_step, hpipm_solver,
                                               sparse_step_constants)
from workbench.numerics.jit import have_compiler
from workbench.params import Motor
from workbench.sim.closed_loop import simulate
from workbench.sim.drive import with_motor
from workbench.sim.scenarios import InitialTilt, TurnAtSpeed, VelocityPulse
from tests.control.whole_step_pairs import (same_runs, same_runs_with_motor_envelope,
                                            same_steps_at_random_states, whole_and_phases)

pytestmark = pytest.mark.skipif(not have_compiler() or not hpipm_libraries(),
                                reason="the compiled sparse step needs a C compiler and "
                                       "CasADi's HPIPM libraries")

SOFT = BrysonMaxima(theta_rad=10, pitch_deg=30, theta_dot_rad_s=50, pitch_rate_deg_s=60,
                    theta_int_rad_times_s=30)


def _pair(model, weights, **config):
    return whole_and_phases(model, weights, "rti_sparse", **config)


@pytest.fixture(scope="module")
def planar():
    model = planar_model()
    return model, bryson_weights(model, SOFT, integral=True)


def test_random_states_references_and_cold_starts_give_the_same_bits(planar):
    """150 steps at random states and references, each on the plan the step before left, a
    reset (and so a cold start) every 25th."""
    model, weights = planar
    whole, phases = _pair(model, weights, horizon_s=0.5)
    ia, planned = same_steps_at_random_states(whole, phases, 150, seed=5)
    assert planned >= 140  # nearly every step solved (a start beyond the bound may fall back)
    assert ia.preparation_time_s > 0 and ia.feedback_time_s > 0  # the phases timed in C


def _fast_answer_fails_in_the_cold_start(phases, x) -> bool:
    """Whether the cold start from state ``x`` meets a QP whose fast (speed_abs) answer fails
    its KKT check: the controller's rounds replayed with the Python pieces."""
    pb = phases.problem
    step = build_sparse_step(pb, "none")
    fast = hpipm_solver(step.layout, "speed_abs", FAST_ITERATIONS)
    backend = SparseRti(pb)
    REF, XR = phases._horizon(0.0, np.zeros(2))
    xhat = np.concatenate([x, np.zeros(pb.n - x.size)])
    plan = phases._reference_guess(xhat, XR)
    data = StepData(xhat=xhat, XR=XR, REF=REF, u_prev=pb.design.trim.u, P=pb.design.S, cold=True)
    first = step.layout.x_cols[0]
    settled = 1e-6 * pb.torque_limit_Nm  # MpcController._solve's stop
    assert pb.config.sqp_iterations == 1
    for _ in range(pb.config.cold_start_iterations):
        values = {"X": plan.X, "U": plan.U, "p": pb.model.p, "REF": REF, "XR": XR,
                  "P": pb.design.S, **sparse_step_constants(pb)}
        qp = list(step.prepare(*[values[name] for name in SPARSE_PREPARE_INPUTS]))
        for name in ("lbx", "ubx"):
            bound = np.array(qp[QP_DATA.index(name)], float).ravel()
            bound[first] = xhat - plan.X[:, 0]
            qp[QP_DATA.index(name)] = bound
        x_qp, _, lam_a, lam_x = fast(*qp)
        if int(step.post(*qp, plan.X, plan.U, x_qp, lam_a, lam_x)[2]) in (1, 2, 3, 4):
            return True
        result = backend.solve(plan, data)
        if not result.success:
            return False
        change = float(np.max(np.abs(result.plan.U - plan.U)))
        plan = result.plan
        if change <= settled:
            return False
    return False


def test_the_careful_solve_in_c_is_the_python_one(planar):
    """Starts beyond the soft tilt bound, where some cold start meets a QP whose fast answer
    fails its check (so the careful HPIPM solve decides it): the first steps are equal."""
    model, weights = planar
    whole, phases = _pair(model, weights, horizon_s=0.5)
    rescued = 0
    for deg in (18, 21, 23, 25, 27):
        x = model.state(psi=math.radians(deg))
        whole.reset(x)
        phases.reset(x)
        (ua, ia), (ub, ib) = whole.step(0.0, x, np.zeros(2)), phases.step(0.0, x, np.zeros(2))
        assert np.array_equal(ua, ub), deg
        assert (ia.success, ia.status, ia.fallback) == (ib.success, ib.status, ib.fallback)
        rescued += ia.success and _fast_answer_fails_in_the_cold_start(phases, x)
    assert rescued >= 1


def test_failed_qps_fall_back_exactly_as_the_python_sequence(planar):
    """A hard 10° tilt bound from 18°: the QPs fail, the LQR then the shifted plan take over,
    in the same steps with the same torques."""
    model, weights = planar
    whole, phases = _pair(model, weights, horizon_s=0.5, tilt_constraint="hard", tilt_limit_deg=10)
    run = same_runs(model, whole, phases, InitialTilt(pitch_deg=18, duration_s=2.0))
    assert "lqr" in {info.fallback for info in run.step_info}
    assert any(not info.success for info in run.step_info)


def test_a_long_horizon_closed_loop_is_equal_bit_for_bit(planar):
    model, weights = planar
    whole, phases = _pair(model, weights, horizon_s=2.0)
    run = same_runs(model, whole, phases, VelocityPulse(rate_rad_s=3, hold_s=1.0, after_s=0.5))
    assert not run.fell


def test_the_motor_envelope_rows_are_the_same_in_c():
    same_runs_with_motor_envelope("rti_sparse")


def test_the_3d_step_in_c_agrees_with_the_python_sequence_on_any_number_of_threads():
    """The 3-D turn at speed: the compiled step agrees with the Python sequence; linearizing the
    stages on two threads (OpenMP) changes no bit; and the turn keeps far from every bound, so
    every QP of every step (one per SQP iteration; the first step's cold start takes several)
    is the Riccati shortcut's."""
    model = spatial_model()
    weights = bryson_weights(model, SOFT, integral=True)
    whole, phases = _pair(model, weights, horizon_s=0.8, dt_s=0.02)
    two = build_mpc(model, Q=weights[0], R=weights[1], config=whole.config, threads=2)
    assert two.whole_step
    scenario = TurnAtSpeed(rate_rad_s=3, yaw_rate_deg_s=45)
    ra, rb = simulate(model, whole, scenario), simulate(model, phases, scenario)
    assert np.max(np.abs(np.asarray(ra.u) - np.asarray(rb.u))) <= 1e-9
    assert all(i.success for i in ra.step_info) and not ra.fell
    r2 = simulate(model, two, scenario)
    assert np.array_equal(ra.u, r2.u) and np.array_equal(ra.x, r2.x)
    shortcuts = [i.qp_shortcuts for i in ra.step_info]
    assert shortcuts == [i.qp_shortcuts for i in r2.step_info] == [i.iterations for i in ra.step_info]
    assert ra.step_info[0].iterations > 1 and ra.step_info[1].iterations == 1


def test_the_tables_place_every_stage_block_of_the_qp():
    """The tables' stage columns and rows are the layout's, and each stage's dense blocks read
    through them are the QP's blocks there (a random QP on the layout's pattern, with the motor's
    voltage rows); a layout whose next-state block is not -I is refused."""
    motor = Motor(torque_constant_Nm_A=0.07, resistance_ohm=0.2, current_limit_A=25,
                  supply_voltage_V=12, gear_ratio=30)
    model = with_motor(planar_model(), motor)  # voltage rows: a D block at every stage but the last
    Q, R = bryson_weights(model, None, integral=True)
    pb = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti_sparse", horizon_s=0.3),
                   compile_mode="none").problem
    L = build_sparse_step(pb, "none").layout
    assert L.env_rows.size and L.tilt_rows.size
    text, sizes = stage_tables(L)
    tables = {}
    for line in text.splitlines():
        if line.startswith("static const int"):
            name = line.split()[3].split("[")[0]
            tables[name] = np.array([int(v) for v in line.split("{")[1].rstrip("};").split(",")])
    rng = np.random.default_rng(0)
    h = rng.normal(size=L.h_sparsity.nnz())
    a = rng.normal(size=L.a_sparsity.nnz())
    H = np.zeros(L.h_sparsity.shape)
    A = np.zeros(L.a_sparsity.shape)
    for values, dense, sparsity in ((h, H, L.h_sparsity), (a, A, L.a_sparsity)):
        rows, cols = sparsity.get_triplet()
        dense[rows, cols] = values
    ns, nu, N = sizes["BB_SP_NS"], L.nu, L.N

    def read(name, nonzeros, start, shape):
        at = tables[name][start:start + shape[0] * shape[1]]
        return np.where(at >= 0, nonzeros[np.maximum(at, 0)], 0.0).reshape(shape, order="F")

    # The stages' columns and rows are the layout's: x_k (with its slack), u_k, the dynamics
    # rows into k + 1 (with the slack row), then stage k's tilt rows and voltage rows.
    assert np.array_equal(tables["bb_sp_xcol"], L.x_cols[:, 0])
    assert np.array_equal(tables["bb_sp_xcol"] + L.n, L.slack_cols)
    assert np.array_equal(tables["bb_sp_ucol"], L.u_cols[:, 0])
    assert np.array_equal(tables["bb_sp_drow"], L.dyn_rows[:, 0])
    for k in range(N + 1):
        rows = [*(L.tilt_rows[k - 1].ravel() if k else []), *(L.env_rows[k] if k < N else [])]
        assert np.array_equal(np.arange(L.ng[k]) + tables["bb_sp_grow"][k], rows), k
    for k in range(N + 1):
        x0, ng, g0 = tables["bb_sp_xcol"][k], L.ng[k], tables["bb_sp_grow"][k]
        xs = slice(x0, x0 + ns)
        assert np.array_equal(read("bb_sp_Q", h, k * ns * ns, (ns, ns)), H[xs, xs])
        goff = tables["bb_sp_goff"][k]
        assert np.array_equal(read("bb_sp_C", a, goff * ns, (ng, ns)), A[g0:g0 + ng, xs])
        if k < N:
            u0, d0 = tables["bb_sp_ucol"][k], tables["bb_sp_drow"][k]
            us, dyn = slice(u0, u0 + nu), slice(d0, d0 + ns)
            assert np.array_equal(read("bb_sp_A", a, k * ns * ns, (ns, ns)), A[dyn, xs])
            assert np.array_equal(read("bb_sp_B", a, k * ns * nu, (ns, nu)), A[dyn, us])
            assert np.array_equal(read("bb_sp_R", h, k * nu * nu, (nu, nu)), H[us, us])
            assert np.array_equal(read("bb_sp_S", h, k * nu * ns, (nu, ns)), H[us, xs])
            assert np.array_equal(read("bb_sp_D", a, goff * nu, (ng, nu)), A[g0:g0 + ng, us])
    broken = L.a_constant.copy()
    broken[broken == -1.0] = -2.0
    with pytest.raises(ValueError, match="-I"):
        stage_tables(dataclasses.replace(L, a_constant=broken))


def test_the_compiled_step_never_loads_casadis_hpipm_plugin():
    """Building and running the compiled step needs only HPIPM's library, not CasADi's plugin
    for it: the plugin binds its own BLASFEO first, and a process that never loads it lets
    HPIPM take one built for the machine (``LD_PRELOAD``, docs/mpc.md)."""
    code = """if True:
        import numpy as np
        from workbench import planar_model
        from workbench.control.bryson import bryson_weights
        from workbench.control.mpc import MpcConfig, build_mpc
        model = planar_model()
        Q, R = bryson_weights(model, integral=True)
        mpc = build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti_sparse", horizon_s=0.5))
        assert mpc.whole_step
        u, info = mpc.step(0.0, model.state(psi=0.05), np.zeros(2))
        assert info.success
        maps = open("/proc/self/maps").read()
        assert "libhpipm" in maps and "conic_hpipm" not in maps
    """
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]


def test_saturated_steps_go_to_hpipm_and_the_rest_to_the_shortcut(planar):
    """From a large tilt the torque bound is active for a while: those steps' QPs fail the
    shortcut's check and HPIPM answers them; once the robot is back, the shortcut answers."""
    model, weights = planar
    whole, phases = _pair(model, weights, horizon_s=0.5)
    run = same_runs(model, whole, phases, InitialTilt(pitch_deg=20, duration_s=2.0))
    assert not run.fell
    assert np.max(np.abs(run.u)) == pytest.approx(whole.problem.torque_limit_Nm)
    shortcuts = [i.qp_shortcuts for i in run.step_info]
    assert shortcuts[0] == 0 and shortcuts[-1] == 1
    assert set(shortcuts) == {0, 1}


def test_threads_need_the_sparse_back_end():
    model = planar_model()
    Q, R = bryson_weights(model, SOFT, integral=True)
    with pytest.raises(ValueError, match="threads: 2 threads need the rti_sparse back end"):
        build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti"), threads=2)
    with pytest.raises(ValueError, match="threads: must be an integer >= 1"):
        build_mpc(model, Q=Q, R=R, config=MpcConfig(backend="rti_sparse"), threads=0)


def test_a_compiler_without_openmp_builds_the_step_on_one_thread(planar, monkeypatch):
    """-fopenmp refused: a warning, and the same step on one thread (the same bits)."""
    from workbench.control.mpc import compiled_step

    build = compiled_step.compile_shared_library

    def without_openmp(name, sources, **kwargs):
        if "-fopenmp" in kwargs.get("flags", ()):
            raise RuntimeError("cc: error: unsupported option '-fopenmp'")
        return build(name, sources, **kwargs)

    monkeypatch.setattr(compiled_step, "compile_shared_library", without_openmp)
    model, (Q, R) = planar
    config = MpcConfig(backend="rti_sparse", horizon_s=0.5)
    with pytest.warns(RuntimeWarning, match="could not be built with OpenMP"):
        threaded = build_mpc(model, Q=Q, R=R, config=config, threads=3)
    one = build_mpc(model, Q=Q, R=R, config=config)
    assert threaded.whole_step
    scenario = InitialTilt(pitch_deg=10, duration_s=1.0)
    assert np.array_equal(simulate(model, threaded, scenario).u, simulate(model, one, scenario).u)
