"""The one memo of built objects (compiled CasADi Functions, loops, solvers) of the workbench.

Building a compiled Function costs milliseconds to seconds, so every builder keeps what it built
for the life of the process. Many of those are keyed by *which* object they were built from (a
model's compiled dynamics), and an ``id()`` alone is not a safe key: once the object dies, a new
one may get its id and hit a stale entry. :class:`Memo` keys such entries by the identities of
their *anchors* and keeps the anchors alive with the entry, so an id in a key can never be reused
while the entry exists. Every memo is emptied before the JIT build folder is removed at exit.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Any, TypeVar

from workbench.numerics.jit import register_cache

__all__ = ["Memo"]

T = TypeVar("T")


class Memo:
    """A bounded memo keyed by values and by the identity of anchor objects.

    Parameters
    ----------
    name : str
        What it holds (for messages and debugging).
    max_entries : int
        When full, the memo is emptied before a new entry (entries are cheap to rebuild compared
        with an unbounded process).

    Examples
    --------
    >>> loops = Memo("closed loops")
    >>> fn = loops.get(("loop", 100), lambda: build_loop(model), anchors=(model.f_w_p,))
    """

    def __init__(self, name: str, max_entries: int = 64):
        if max_entries < 1:
            raise ValueError(f"Memo {name}: max_entries must be >= 1, got {max_entries}")
        self.name = name
        self.max_entries = max_entries
        self._entries: dict[tuple, tuple[tuple, Any]] = {}
        register_cache(self)

    def get(self, key: Hashable, build: Callable[[], T], *, anchors: tuple = ()) -> T:
        """The value memoized for ``key`` and ``anchors``, built by ``build()`` on a miss.

        Parameters
        ----------
        key : hashable
            Everything by value that determines the result.
        build : callable
            Builds the value; called only on a miss.
        anchors : tuple
            Objects the result was built from, matched by identity (``is``) and kept alive
            with the entry.
        """
        # The entry holds its anchors, so none of these ids can belong to another object while
        # it exists: a hit is always the same objects.
        full = (key, tuple(id(a) for a in anchors))
        entry = self._entries.get(full)
        if entry is not None:
            return entry[1]
        value = build()
        if len(self._entries) >= self.max_entries:
            self._entries.clear()
        self._entries[full] = (tuple(anchors), value)
        return value

    def has(self, key: Hashable, *, anchors: tuple = ()) -> bool:
        """Whether :meth:`get` with ``key`` and ``anchors`` would be a hit."""
        return (key, tuple(id(a) for a in anchors)) in self._entries

    def clear(self) -> None:
        """Forget every entry (the JIT clean-up calls this before deleting the build folder)."""
        self._entries.clear()

    def __len__(self) -> int:
        return len(self._entries)
