"""The compiled-code cache: the same code is compiled once and loaded after that; anything that
changes its bits is a new entry; a failed build files nothing; the cache stays bounded."""

from __future__ import annotations

import os
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from workbench.numerics import jit

pytestmark = pytest.mark.skipif(not jit.have_compiler(), reason="needs a C compiler")


@pytest.fixture
def compiles(monkeypatch, tmp_path):
    """The cache in a fresh folder, and a record of the compiler runs."""
    monkeypatch.setenv(jit.CACHE_ENV, str(tmp_path / "cache"))
    runs: list[str] = []
    real = jit._run_compiler

    def counting(command, what, compiler, cwd=None):
        runs.append(what)
        return real(command, what, compiler, cwd)

    monkeypatch.setattr(jit, "_run_compiler", counting)
    return runs


def _function(gain: float) -> ca.Function:
    x = ca.SX.sym("x", 3)
    return ca.Function("scaled", [x], [gain * ca.sin(x)])


def test_the_same_function_is_compiled_once_then_loaded(compiles, tmp_path):
    first = jit.compile_function(_function(2.0), "jit")
    again = jit.compile_function(_function(2.0), "jit")
    assert compiles == ["scaled"]
    x = np.array([0.1, 0.2, 0.3])
    assert np.array_equal(np.array(first(x)), np.array(again(x)))
    assert np.array_equal(np.array(again(x)).ravel(), 2.0 * np.sin(x))
    assert len(list((tmp_path / "cache").glob("scaled_*.so"))) == 1


def test_other_code_is_another_entry(compiles, tmp_path):
    jit.compile_function(_function(2.0), "jit")
    other = jit.compile_function(_function(3.0), "jit")
    assert compiles == ["scaled", "scaled"]
    assert np.array(other(np.ones(3))).ravel() == pytest.approx(3.0 * np.sin(1.0))
    assert len(list((tmp_path / "cache").glob("scaled_*.so"))) == 2


def test_switched_off_it_compiles_every_time(compiles, monkeypatch):
    monkeypatch.setenv(jit.CACHE_ENV, "off")
    assert jit.cache_folder() is None
    jit.compile_function(_function(2.0), "jit")
    jit.compile_function(_function(2.0), "jit")
    assert compiles == ["scaled", "scaled"]


def test_a_failed_build_files_nothing(compiles, monkeypatch, tmp_path):
    def failing(command, what, compiler, cwd=None):
        raise RuntimeError("compiler killed")

    monkeypatch.setattr(jit, "_run_compiler", failing)
    with pytest.raises(RuntimeError):
        jit.compile_function(_function(5.0), "jit")
    assert not [p for p in (tmp_path / "cache").iterdir()]


def test_a_shared_library_is_cached_by_its_sources_and_macros(compiles):
    sources = {"lib.c": "double twice(double x) { return 2.0 * x; }\n"}
    first = jit.compile_shared_library("twice", sources)
    again = jit.compile_shared_library("twice", sources)
    assert compiles == ["twice"]
    assert Path(again).read_bytes() == Path(first).read_bytes()  # the build, filed
    jit.compile_shared_library("twice", sources, defines=["SOMETHING"])
    assert compiles == ["twice", "twice"]


def test_the_cache_keeps_the_most_recently_used(compiles, monkeypatch, tmp_path):
    monkeypatch.setattr(jit, "CACHE_MAX_FILES", 2)
    for gain in (1.0, 2.0, 3.0):
        jit.compile_function(_function(gain), "jit")
    kept = sorted((tmp_path / "cache").glob("scaled_*.so"), key=os.path.getmtime)
    assert len(kept) == 2
    # The first (least recently used) is the one that went: building it again compiles.
    jit.compile_function(_function(3.0), "jit")
    assert len(compiles) == 3
    jit.compile_function(_function(1.0), "jit")
    assert len(compiles) == 4


def test_an_entry_that_does_not_load_is_built_anew(compiles, tmp_path):
    jit.compile_function(_function(2.0), "jit")
    (entry,) = (tmp_path / "cache").glob("scaled_*.so")
    entry.write_bytes(b"not a shared object")
    again = jit.compile_function(_function(2.0), "jit")
    assert compiles == ["scaled", "scaled"]
    assert np.array(again(np.ones(3))).ravel() == pytest.approx(2.0 * np.sin(1.0))
    assert entry.read_bytes()[:4] == b"\x7fELF"  # filed again, whole
