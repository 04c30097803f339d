"""One BLAS thread for blocks of small linear algebra.

The workbench's matrices are tiny (a Riccati equation of 5×5 blocks, a 250×50 QP product):
waking OpenBLAS's thread pool for them costs more than the arithmetic, and on a loaded machine a
spinning pool thread turns a microsecond triangular solve into milliseconds.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator

__all__ = ["one_blas_thread", "warm_up"]


@functools.lru_cache(maxsize=1)
def _blas_controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def warm_up() -> None:
    """Scan the loaded BLAS libraries now (milliseconds): not inside the first timed block."""
    _blas_controller()


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run the block with one BLAS thread."""
    with _blas_controller().limit(limits=1, user_api="blas"):
        yield
