"""Just-in-time compilation of CasADi Functions to C, with the build files kept out of sight.

CasADi's shell compiler writes the generated C and the shared objects next to the current
directory unless told otherwise, and compiled functions that live for the whole process (the
workbench memoizes them) are never cleaned up. Here every build goes to one private temporary
folder per process, removed when the process exits.
"""

from __future__ import annotations

import atexit
import functools
import gc
import shutil
import tempfile
import typing
from typing import Literal

__all__ = ["COMPILE_MODES", "CompileMode", "have_compiler", "function_options", "register_cache"]

CompileMode = Literal["auto", "jit", "none"]
COMPILE_MODES: tuple[str, ...] = typing.get_args(CompileMode)


@functools.lru_cache(maxsize=1)
def have_compiler() -> bool:
    """Whether a C compiler is on the PATH."""
    return shutil.which("gcc") is not None or shutil.which("cc") is not None


_CACHES: list = []


def register_cache(cache):
    """Declare a memo of compiled Functions (anything with ``clear()``), emptied before the build
    folder is removed at exit. :class:`workbench.numerics.memo.Memo` registers itself."""
    _CACHES.append(cache)
    return cache


def _cleanup(folder: str) -> None:
    # Free the compiled Functions first: CasADi deletes its own objects when they die, and
    # warns if the folder has gone before them.
    for cache in _CACHES:
        cache.clear()
    gc.collect()
    shutil.rmtree(folder, ignore_errors=True)


@functools.lru_cache(maxsize=1)
def _build_folder() -> str:
    folder = tempfile.mkdtemp(prefix="workbench-jit-")
    atexit.register(_cleanup, folder)
    return folder


def function_options(compile_mode: str) -> dict:
    """``casadi.Function`` options for a compile mode (``auto`` = JIT when a compiler exists)."""
    if compile_mode not in COMPILE_MODES:
        raise ValueError(f"compile: {compile_mode!r} is not one of {', '.join(COMPILE_MODES)}")
    if compile_mode == "jit" or (compile_mode == "auto" and have_compiler()):
        return {
            "jit": True,
            "compiler": "shell",
            "jit_name": "workbench",
            "jit_temp_suffix": True,
            "jit_options": {"flags": ["-O2"], "verbose": False, "directory": _build_folder() + "/"},
        }
    return {}
