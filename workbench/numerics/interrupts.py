"""Ctrl-C that is not lost on its way up.

A SIGINT raises KeyboardInterrupt wherever Python happens to be, and some code on the way turns
it into something else: pydantic reports it from inside a serializer as a
``PydanticSerializationError`` (a ValueError), CasADi's IPOPT interface as a failed solve (with
a CasADi warning), and an ``except Exception`` that records failures as data then records it as
a failed case. Two tools keep it:

* :func:`noting_interrupts` remembers that a SIGINT came (:func:`interrupted`), so that code which
  catches such an error, or gets a result back, can tell an interrupt from a failure;
* :func:`held_interrupts` only notes a SIGINT during a block and raises KeyboardInterrupt after
  it: around IPOPT, and around starting a child process (an interrupt inside
  ``subprocess.Popen()`` leaves a child running that no one holds to stop).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

__all__ = ["held_interrupts", "interrupted", "noting_interrupts"]

_SEEN = False  # a SIGINT came inside noting_interrupts()


def _note_and_raise(signum, frame) -> None:
    global _SEEN
    _SEEN = True
    raise KeyboardInterrupt


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def interrupted() -> bool:
    """Whether a SIGINT came inside the current :func:`noting_interrupts` block."""
    return _SEEN


@contextlib.contextmanager
def noting_interrupts() -> Iterator[None]:
    """SIGINT raises KeyboardInterrupt as usual, and :func:`interrupted` remembers it.

    Only where SIGINT raises KeyboardInterrupt (Python's default handler, in the main thread):
    a process that ignores SIGINT, or has a handler of its own, keeps it. Nested blocks share the
    outermost one's record.
    """
    global _SEEN
    if not _main_thread() or signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield
        return
    _SEEN = False
    signal.signal(signal.SIGINT, _note_and_raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        _SEEN = False


@contextlib.contextmanager
def held_interrupts() -> Iterator[None]:
    """Hold SIGINT back for the duration of the block, then raise KeyboardInterrupt if one came.

    Only where SIGINT raises KeyboardInterrupt (see :func:`noting_interrupts`); elsewhere the
    block runs as it is.

    Raises
    ------
    KeyboardInterrupt
        After the block, if a SIGINT arrived during it (in place of any error of the block).
    """
    global _SEEN
    previous = signal.getsignal(signal.SIGINT) if _main_thread() else None
    if previous not in (signal.default_int_handler, _note_and_raise):
        yield
        return
    caught: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if caught:
            if previous is _note_and_raise:
                _SEEN = True
            raise KeyboardInterrupt
