"""A random-number generator that runs inside compiled CasADi loops: L'Ecuyer's MRG32k3a.

Sensor noise is drawn in the closed loop itself, so that no per-sample noise array has to be
converted and passed into the compiled function (CasADi converts NumPy input at ~0.1 µs per
number, which for a 10-s run at 500 Hz costs more than the run). MRG32k3a (P. L'Ecuyer, "Good
parameters and implementations for combined multiple recursive random number generators",
Operations Research 47(1), 1999) needs only products below 2^53 and an exact ``fmod``, so its
floating-point form is exact in doubles, in NumPy and in CasADi's generated C alike (the
remainders are taken with a division and a floor, corrected by one modulus where the quotient
rounded); its period is about 2^191. Normal deviates come from the Box–Muller transform.

The state is six doubles (s10, s11, s12, s20, s21, s22), oldest first in each component.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

__all__ = ["mrg32k3a_step", "normals", "seed_state", "STATE_SIZE"]

STATE_SIZE = 6
_M1, _M2 = 4294967087.0, 4294944443.0
_A12, _A13N, _A21, _A23N = 1403580.0, 810728.0, 527612.0, 1370589.0
_NORM = 2.328306549295728e-10  # 1 / (m1 + 1)


def _ops(value):
    if isinstance(value, (ca.SX, ca.MX, ca.DM)):
        return ca.floor, ca.if_else, ca
    return np.floor, np.where, np


def _mod(p, m, floor, where):
    """p mod m in [0, m) for integers |p| < 2^53 held in doubles, exactly: the quotient's
    rounding can only put the remainder one m outside, which the two corrections undo (a
    division and a floor cost a fraction of the exact ``fmod`` of the C library)."""
    r = p - m * floor(p / m)
    r = where(r < 0, r + m, r)
    return where(r >= m, r - m, r)


def mrg32k3a_step(state):
    """One step: (new state, uniform deviate in (0, 1)) — NumPy floats or CasADi expressions.

    The combination is the paper's floating-point one: (p1 − p2) / (m1 + 1), plus m1 when
    p1 ≤ p2.
    """
    floor, where, _ = _ops(state[0])
    p1 = _mod(_A12 * state[1] - _A13N * state[0], _M1, floor, where)
    p2 = _mod(_A21 * state[5] - _A23N * state[3], _M2, floor, where)
    u = where(p1 <= p2, (p1 - p2 + _M1) * _NORM, (p1 - p2) * _NORM)
    if isinstance(state[0], (ca.SX, ca.MX, ca.DM)):
        new = ca.vertcat(state[1], state[2], p1, state[4], state[5], p2)
    else:
        new = np.array([state[1], state[2], p1, state[4], state[5], p2], dtype=float)
    return new, u


def normals(state, count: int):
    """``count`` standard normal deviates (Box–Muller on pairs of uniforms) and the new state."""
    _, _, module = _ops(state[0])
    out = []
    while len(out) < count:
        state, u1 = mrg32k3a_step(state)
        state, u2 = mrg32k3a_step(state)
        radius = module.sqrt(-2.0 * module.log(u1))
        out += [radius * module.cos(2 * math.pi * u2), radius * module.sin(2 * math.pi * u2)]
    return state, out[:count]


def seed_state(seed: int) -> np.ndarray:
    """A valid MRG32k3a state (each component in [1, m − 1]) derived from an integer seed."""
    rng = np.random.default_rng(int(seed))
    first = rng.integers(1, int(_M1) - 1, size=3)
    second = rng.integers(1, int(_M2) - 1, size=3)
    return np.concatenate([first, second]).astype(float)
