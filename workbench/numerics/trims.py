"""The static trim of a model, computed once per model object — or for many at once.

A model is immutable, so its trim is a pure function of it. In a sweep the same case asks for
it several times (the LQR design, the Kalman filter's design, the loop's held input), each a
Newton solve by continuation (≈ 1 ms, most of it ten calls of the root finder from Python): this
memo answers the repeats. :func:`prime_static_trims` solves the trims of a chunk's models in one
call of the continuation mapped over them and files each in the memo, bit for bit what
:func:`static_trim` would compute: the same root finder on the same inputs. A model whose
continuation fails somewhere is found by halving the batch and left to :func:`static_trim` (and
its message). The arrays of a memoized trim are read-only, so no caller can change what the next
one reads.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from workbench.models.base import TRIM_CONTINUATION, Model, TrimPoint
from workbench.numerics.memo import Memo

__all__ = ["static_trim", "prime_static_trims"]

_TRIMS = Memo("static trims", max_entries=2048)
_CONTINUATIONS = Memo("mapped trim continuations")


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
    for k, model in enumerate(group):
        trim = _read_only(model.trim_point(Z[:, k].copy()))
        _TRIMS.get("static", lambda: trim, anchors=(model,))


def prime_static_trims(models: Sequence[Model]) -> None:
    """File the static trims of ``models`` in :func:`static_trim`'s memo, solved together.

    Models of one structure (one root finder) are solved in one mapped call. A model whose trim
    is already filed is skipped; one whose continuation fails is left for :func:`static_trim` to
    solve on its own (which reports why).
    """
    groups: dict[int, list[Model]] = {}
    for model in models:
        if _TRIMS.has("static", anchors=(model,)):
            continue
        groups.setdefault(id(model.trim_solver), []).append(model)
    for group in groups.values():
        _solve_group(list({id(m): m for m in group}.values()))  # a model listed twice, once
