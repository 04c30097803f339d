"""The static trim of a model, computed once per model object — or for many at once.

A model is immutable, so its trim is a pure function of it. In a sweep the same case asks for
it several times (the LQR design, the Kalman filter's design, the loop's held input), each a
Newton solve by continuation (≈ 1 ms, most of it ten calls of the root finder from Python): this
memo answers the repeats. :func:`prime_static_trims` solves the trims of a chunk's models in one
call of the continuation mapped over them and files each in the memo, bit for bit what
:func:`static_trim` would compute: the same root finder on the same inputs. A model whose
continuation fails somewhere is found by halving the batch and left to :func:`static_trim` (and
its message). With the trims it files their records (rates, friction torque) and the Jacobians
at each trim (:func:`static_linearization`, what the LQR designs linearize at), one mapped call
each for the batch. The arrays of a memoized trim or linearization are read-only, so no caller
can change what the next one reads.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from workbench.models.base import TRIM_CONTINUATION, Model, TrimPoint
from workbench.numerics.memo import Memo

__all__ = ["static_trim", "static_linearization", "prime_static_trims"]

_TRIMS = Memo("static trims", max_entries=2048)
_CONTINUATIONS = Memo("mapped trim continuations")
_LINEARIZATIONS = Memo("static linearizations", max_entries=2048)
_MAPS = Memo("mapped trim functions")


def _read_only(trim: TrimPoint) -> TrimPoint:
    trim.x.setflags(write=False)
    trim.u.setflags(write=False)
    return trim


def static_trim(model: Model) -> TrimPoint:
    """``model.trim()`` (the static equilibrium), memoized per model object.

    Returns
    -------
    TrimPoint
        With read-only ``x`` and ``u``.
    """
    return _TRIMS.get("static", lambda: _read_only(model.trim()), anchors=(model,))


def _continuation(model: Model, n: int) -> ca.Function:
    """(p (n_p × n)) -> z (n_z × n): the static trim's continuation
    (:meth:`Model._continuation_solve`, the model's own root finder) for n parameter vectors in
    one call; it raises, as the root finder does, if any Newton solve fails."""
    solver = model.trim_solver

    def build() -> ca.Function:
        n_p = solver.size1_in(1) - 1
        slope = model.param_names.index("slope")
        p = ca.MX.sym("p", n_p)
        z = ca.MX(ca.DM.zeros(solver.size1_in(0)))
        for fraction in TRIM_CONTINUATION:
            scaled = ca.vertcat(p[:slope], p[slope] * fraction, p[slope + 1:])
            z = solver(z, ca.vertcat(0.0, scaled))  # a static trim: no rolling speed
        return ca.Function("trim_continuation", [p], [z]).map(n, "serial")

    return _CONTINUATIONS.get(("static", n), build, anchors=(solver,))


def _solve_group(group: list[Model]) -> None:
    """File the trims of ``group`` (one structure): all in one call, or, when some Newton solve
    fails, each half on its own, down to single models, which are left to static_trim."""
    if len(group) == 1:
        return  # static_trim solves it alone, with the message of where it stopped
    try:
        Z = np.array(_continuation(group[0], len(group))(np.column_stack([m.p for m in group])))
    except RuntimeError:  # a failed Newton solve, as the root finder reports it
        half = len(group) // 2
        _solve_group(group[:half])
        _solve_group(group[half:])
        return
    first = group[0]
    finite = np.all(np.isfinite(Z), axis=0)
    P = np.column_stack([m.p for m in group])
    # What Model.trim_point evaluates per model, one mapped call each for the batch: the same
    # Functions on the same numbers, so the same bits.
    X, U = (np.array(v) for v in _mapped(first.trim_map_p, len(group))(Z, 0.0, P))
    XDOT = np.array(_mapped(first.f_rolling_p, len(group))(X, U, P))
    forms = first.friction_forms
    friction = (np.zeros(len(group)) if forms is None else
                np.array(_mapped(forms.rolling_friction_torque_p, len(group))(X, U, P)).ravel())
    trims = []
    for k, model in enumerate(group):
        if not finite[k]:
            trim = _read_only(model.trim_point(Z[:, k].copy()))
        else:
            trim = _read_only(model.trim_record(X[:, k].copy(), U[:, k].copy(), XDOT[:, k],
                                                float(friction[k])))
        trims.append(_TRIMS.get("static", lambda: trim, anchors=(model,)))
    _prime_linearizations(group, trims)


def _mapped(fn: ca.Function, n: int) -> ca.Function:
    return _MAPS.get(n, lambda: fn.map(n, "serial"), anchors=(fn,))


def _read_only_pair(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    for mat in (A, B):
        mat.setflags(write=False)
    return A, B


def static_linearization(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """``model.linearize()`` at :func:`static_trim` (A, B of the rolling form), memoized per
    model object.

    Returns
    -------
    A : numpy.ndarray, shape (nx, nx)
    B : numpy.ndarray, shape (nx, nu)
        Read-only.

    Raises
    ------
    ValueError
        If the model has no static equilibrium (as :meth:`Model.linearize`).
    """
    def build():
        trim = static_trim(model)
        if not trim.success:
            raise ValueError(f"cannot linearize at the trim point: {trim.message}")
        return _read_only_pair(*model.linearize(trim.x, trim.u))

    return _LINEARIZATIONS.get("static", build, anchors=(model,))


def _prime_linearizations(group: list[Model], trims: list[TrimPoint]) -> None:
    """File the static linearizations of a group's models that have a trim: one mapped call of
    the Jacobians (Model.linearize's Function on the same numbers)."""
    ready = [(m, t) for m, t in zip(group, trims)
             if t.success and not _LINEARIZATIONS.has("static", anchors=(m,))]
    if not ready:
        return
    first = ready[0][0]
    nx, nu = first.nx, first.nu
    A_all, B_all = (np.array(v) for v in _mapped(first.jacobian_p, len(ready))(
        np.column_stack([t.x for _, t in ready]), np.column_stack([t.u for _, t in ready]),
        np.column_stack([m.p for m, _ in ready])))
    for k, (model, _) in enumerate(ready):
        pair = _read_only_pair(A_all[:, k * nx:(k + 1) * nx].copy(),
                               B_all[:, k * nu:(k + 1) * nu].copy())
        _LINEARIZATIONS.get("static", lambda: pair, anchors=(model,))


def prime_static_trims(models: Sequence[Model]) -> None:
    """File the static trims of ``models`` in :func:`static_trim`'s memo, solved together.

    Models of one structure (one root finder) are solved in one mapped call, and the
    :func:`static_linearization` of each that has a trim is filed too. A model whose trim is
    already filed is skipped; one whose continuation fails is left for :func:`static_trim` to
    solve on its own (which reports why).
    """
    groups: dict[int, list[Model]] = {}
    for model in models:
        if _TRIMS.has("static", anchors=(model,)):
            continue
        groups.setdefault(id(model.trim_solver), []).append(model)
    for group in groups.values():
        _solve_group(list({id(m): m for m in group}.values()))  # a model listed twice, once
