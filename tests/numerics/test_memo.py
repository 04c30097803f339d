"""The one memo: hits by value and identity, never a stale entry for a new object."""

import gc
import weakref

import pytest

from workbench.numerics.memo import Memo


class Anchor:
    """Stands for a compiled CasADi Function a cached object was built from."""


def test_same_key_and_anchor_builds_once():
    memo = Memo("test")
    a = Anchor()
    calls = []
    first = memo.get(("loop", 10), lambda: calls.append(1) or object(), anchors=(a,))
    again = memo.get(("loop", 10), lambda: calls.append(1) or object(), anchors=(a,))
    assert first is again and len(calls) == 1
    other = memo.get(("loop", 11), lambda: object(), anchors=(a,))
    assert other is not first


def test_another_anchor_is_another_entry():
    memo = Memo("test")
    a, b = Anchor(), Anchor()
    assert memo.get("k", object, anchors=(a,)) is not memo.get("k", object, anchors=(b,))


def test_an_entry_keeps_its_anchor_alive_so_its_id_cannot_be_reused():
    memo = Memo("test")
    a = Anchor()
    ref = weakref.ref(a)
    memo.get("k", object, anchors=(a,))
    del a
    gc.collect()
    assert ref() is not None  # the id in the key still belongs to the anchor
    memo.clear()
    gc.collect()
    assert ref() is None


def test_the_memo_is_bounded():
    memo = Memo("test", max_entries=3)
    for i in range(10):
        memo.get(i, object)
    assert len(memo) <= 3
    with pytest.raises(ValueError, match="max_entries"):
        Memo("bad", max_entries=0)
