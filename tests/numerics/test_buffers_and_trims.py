"""Calling Functions through NumPy buffers gives the ordinary call's numbers; the memoized trim
is the model's own and cannot be changed by a caller."""

import casadi as ca
import numpy as np
import pytest

from workbench.models import planar_model
from workbench.numerics.buffers import call_dense
from workbench.numerics.trims import prime_static_trims, static_linearization, static_trim
from workbench.params import BallbotParams


def test_a_buffered_call_equals_the_ordinary_call_bit_for_bit():
    x = ca.MX.sym("x", 3, 2)
    y = ca.MX.sym("y", 2)
    f = ca.Function("f", [x, y], [ca.sin(x) @ y, ca.repmat(ca.vec(x), 1, 4), ca.sum1(y)])
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(3, 2)), rng.normal(size=2)
    got = call_dense(f, [a, b])
    want = [np.array(v) for v in f(a, b)]
    assert [g.shape for g in got] == [(3, 1), (6, 4), (1, 1)]
    for g, w in zip(got, want):
        assert np.array_equal(g, w)
    # A C-ordered or transposed view in: the same numbers (the layout is CasADi's, not NumPy's).
    assert np.array_equal(call_dense(f, [np.ascontiguousarray(a.T).T, b])[0], want[0])
    with pytest.raises(ValueError, match="input 'i1' has 3 numbers"):
        call_dense(f, [a, np.zeros(3)])


def test_a_sparse_output_falls_back_to_the_ordinary_call():
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [ca.diag(x)])  # structurally sparse 2×2
    assert not f.sparsity_out(0).is_dense()
    np.testing.assert_array_equal(call_dense(f, [[1.0, 2.0]])[0], [[1.0, 0.0], [0.0, 2.0]])


def test_the_static_trim_is_memoized_per_model_and_read_only():
    model = planar_model().with_values(slope=0.05)
    first, again = static_trim(model), static_trim(model)
    assert first is again
    fresh = model.trim()
    np.testing.assert_array_equal(first.x, fresh.x)
    np.testing.assert_array_equal(first.u, fresh.u)
    with pytest.raises(ValueError, match="read-only"):
        first.x[0] = 1.0
    # Another model object (other parameters) gets its own trim.
    other = model.with_values(slope=0.0)
    assert static_trim(other).x[1] != pytest.approx(first.x[1])


def test_trims_solved_together_equal_each_solved_alone_bit_for_bit():
    """One mapped call of the continuation (the model's own root finder on the same inputs) and,
    where a Newton solve fails somewhere in the batch, halving down to the model that fails:
    every trim, failed ones with their messages, is what Model.trim() gives alone."""
    base = planar_model()
    rng = np.random.default_rng(5)
    models = []
    for k in range(37):
        # A 0.1 m centre of mass cannot lean far enough to stand on 60°: some of these fail.
        com = 0.1 if k % 5 == 0 else float(rng.uniform(0.3, 1.5))
        slope = float(rng.uniform(-70.0, 70.0)) if k % 5 == 0 else float(rng.uniform(-20.0, 20.0))
        params = BallbotParams(body_mass=float(rng.uniform(30, 120)), com_height=com)
        models.append(base.with_values(params, slope=np.radians(slope)))
    alone = [m.trim() for m in models]
    assert any(not t.success for t in alone) and sum(t.success for t in alone) > 30
    prime_static_trims(models + models[:3])  # a model listed twice is solved once
    for model, expected in zip(models, alone):
        got = static_trim(model)
        assert np.array_equal(got.x, expected.x, equal_nan=True)
        assert np.array_equal(got.u, expected.u, equal_nan=True)
        assert (got.success, got.message) == (expected.success, expected.message)
        assert got.residual == expected.residual or (np.isinf(got.residual) and np.isinf(expected.residual))
        assert got.friction_torque_Nm == expected.friction_torque_Nm or np.isnan(expected.friction_torque_Nm)
        # The Jacobians filed with the batch are Model.linearize's at that trim, bit for bit.
        if expected.success:
            A, B = static_linearization(model)
            A_alone, B_alone = model.linearize(expected.x, expected.u)
            assert np.array_equal(A, A_alone) and np.array_equal(B, B_alone)
            assert not A.flags.writeable
        else:
            with pytest.raises(ValueError, match="cannot linearize"):
                static_linearization(model)


def test_trims_solved_together_with_rolling_friction_equal_each_alone_bit_for_bit():
    """A model with friction forms: the batch evaluates their rolling-branch torque (zero at
    rest, where a static trim is; the sign bit too) and the Jacobians of the rolling form."""
    friction = dict(rolling_resistance_f0=0.02, rolling_resistance_f2=5e-4, static_friction_torque=3)
    base = planar_model(BallbotParams(**friction), friction="smooth")
    assert base.friction_forms is not None
    models = [base.with_values(BallbotParams(body_mass=m, **friction), slope=np.radians(s))
              for m, s in ((40.0, 2.0), (80.0, -4.0), (110.0, 6.0))]
    alone = [m.trim() for m in models]
    prime_static_trims(models)
    for model, expected in zip(models, alone):
        got = static_trim(model)
        assert got.success and got.friction_torque_Nm == expected.friction_torque_Nm
        assert np.signbit(got.friction_torque_Nm) == np.signbit(expected.friction_torque_Nm)
        assert np.array_equal(got.x, expected.x) and np.array_equal(got.u, expected.u)
        A, B = static_linearization(model)
        assert all(np.array_equal(a, b) for a, b in zip((A, B), model.linearize(got.x, got.u)))
