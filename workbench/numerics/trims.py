"""The static trim of a model, computed once per model object.

A model is immutable, so its trim is a pure function of it. In a sweep the same case asks for
it several times (the LQR design, the Kalman filter's design, the loop's held input), each a
Newton solve by continuation (≈ 0.8 ms): this memo answers the repeats. The arrays of a
memoized trim are read-only, so no caller can change what the next one reads.
"""

from __future__ import annotations

from workbench.models.base import Model, TrimPoint
from workbench.numerics.memo import Memo

__all__ = ["static_trim"]

_TRIMS = Memo("static trims", max_entries=512)


def static_trim(model: Model) -> TrimPoint:
    """``model.trim()`` (the static equilibrium), memoized per model object.

    Returns
    -------
    TrimPoint
        With read-only ``x`` and ``u``.
    """
    def build() -> TrimPoint:
        trim = model.trim()
        trim.x.setflags(write=False)
        trim.u.setflags(write=False)
        return trim

    return _TRIMS.get("static", build, anchors=(model,))
