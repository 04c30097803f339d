"""Calling a CasADi Function on NumPy arrays without converting them element by element.

An ordinary call converts every input through a ``DM`` and every output back through a Python
list (``DM.full`` builds the list of elements first): for a batch of closed loops with millions
of numbers that conversion costs more than the loop itself (≈ 0.1 µs a number; 0.56 s for 6
million). ``Function.buffer`` lets the Function read its inputs from, and write its outputs into,
NumPy memory directly. The numbers are the same as an ordinary call's; only the transport differs.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

__all__ = ["call_dense"]


def call_dense(function: ca.Function, args: Sequence) -> list[np.ndarray]:
    """``function(*args)`` as dense float arrays of the outputs' shapes.

    Inputs are anything NumPy converts to float arrays of the inputs' shapes (a scalar or a
    vector may be given flat). Falls back to an ordinary call when an input or output is not
    dense or the CasADi version has no buffer interface.

    Raises
    ------
    ValueError
        If an input does not have as many numbers as the Function's input.
    """
    n_in, n_out = function.n_in(), function.n_out()
    if len(args) != n_in:
        raise ValueError(f"{function.name()}: {len(args)} inputs given, {n_in} expected")
    dense = (all(function.sparsity_in(i).is_dense() for i in range(n_in))
             and all(function.sparsity_out(j).is_dense() for j in range(n_out)))
    if not dense or not hasattr(function, "buffer"):
        return [np.array(v, dtype=float).reshape(function.size_out(j))
                for j, v in enumerate(_as_list(function(*args), n_out))]
    inputs = []
    for i, value in enumerate(args):
        flat = np.asarray(value, dtype=float)
        shape = function.size_in(i)
        if flat.size != shape[0] * shape[1]:
            raise ValueError(f"{function.name()}: input {function.name_in(i)!r} has {flat.size} "
                             f"numbers, expected {shape[0]}×{shape[1]}")
        # Column-major, as CasADi stores matrices; a copy only when the layout differs.
        inputs.append(np.asfortranarray(flat.reshape(shape, order="F") if flat.ndim < 2 else flat)
                      .reshape(-1, order="F"))
    outputs = [np.zeros(function.size_out(j), order="F") for j in range(n_out)]
    buffer, trigger = function.buffer()
    for i, flat in enumerate(inputs):
        buffer.set_arg(i, memoryview(flat))
    for j, out in enumerate(outputs):
        buffer.set_res(j, memoryview(out.reshape(-1, order="F")))
    trigger()
    return outputs


def _as_list(result, n_out: int) -> list:
    return list(result) if n_out > 1 else [result]
