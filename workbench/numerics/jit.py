"""Just-in-time compilation of CasADi Functions to C, with the build files kept out of sight.

A Function is generated as C into one private temporary folder per process (removed when the
process exits), compiled there by the system C compiler, and loaded back as an external
Function. The compiler runs as a Python subprocess, not through CasADi's shell compiler: that
one calls C's ``system()``, which ignores SIGINT in the calling process while the compiler runs,
so a Ctrl-C during a build was lost; and a Function loaded here owns no file, so nothing warns
about a build folder that has gone at exit.

Worker processes (:mod:`workbench.study.executors`) build in a folder inside their parent's
(:data:`PARENT_FOLDER_ENV`), so a worker stopped without its own clean-up leaves nothing behind
once the parent has cleaned up.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import gc
import itertools
import os
import shutil
import signal
import subprocess
import tempfile
import typing
from typing import Literal

import casadi as ca

from workbench.numerics.interrupts import held_interrupts

__all__ = ["COMPILE_MODES", "CompileMode", "PARENT_FOLDER_ENV", "build_folder", "compile_function",
           "compile_objects", "compile_shared_library", "have_compiler", "register_cache",
           "stop_compilers", "will_compile"]

CompileMode = Literal["auto", "jit", "none"]
COMPILE_MODES: tuple[str, ...] = typing.get_args(CompileMode)

PARENT_FOLDER_ENV = "WORKBENCH_JIT_PARENT"
# No fused multiply-adds (GCC's GNU mode contracts where the CPU has them, e.g. aarch64): every
# compiled function rounds as the C it came from says, on every machine.
_FLAGS = ("-O2", "-fPIC", "-shared", "-pipe", "-ffp-contract=off")


def _compiler() -> str | None:
    return shutil.which("gcc") or shutil.which("cc")


@functools.lru_cache(maxsize=1)
def have_compiler() -> bool:
    """Whether a C compiler is on the PATH."""
    return _compiler() is not None


_CACHES: list = []


def register_cache(cache):
    """Declare a memo of compiled Functions (anything with ``clear()``), emptied before the build
    folder is removed at exit. :class:`workbench.numerics.memo.Memo` registers itself."""
    _CACHES.append(cache)
    return cache


def _cleanup(folder: str) -> None:
    # Free the compiled Functions first, so their shared objects are closed before the files go.
    for cache in _CACHES:
        cache.clear()
    gc.collect()
    shutil.rmtree(folder, ignore_errors=True)


@functools.lru_cache(maxsize=1)
def build_folder() -> str:
    """This process's private build folder (made on first use, removed at exit)."""
    parent = os.environ.get(PARENT_FOLDER_ENV)
    folder = tempfile.mkdtemp(prefix="workbench-jit-",
                              dir=parent if parent and os.path.isdir(parent) else None)
    atexit.register(_cleanup, folder)
    return folder


# Compiler processes running now; :func:`stop_compilers` ends them (a worker being stopped).
_RUNNING: set[subprocess.Popen] = set()
_SERIAL = itertools.count()


def _kill(proc: subprocess.Popen) -> None:
    # The whole group: the compiler driver's own children (cc1, as, ld) would outlive it.
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)


def stop_compilers() -> None:
    """Kill the compiler processes this process is waiting on (for a process about to exit
    without unwinding, e.g. from a signal handler)."""
    for proc in list(_RUNNING):
        _kill(proc)


def _wait_output(proc: subprocess.Popen, poll_s: float = 0.1) -> str:
    """The output of a finished ``proc``, waited for in short steps.

    A SIGINT to the process may be delivered to any of its threads (BLAS's, CasADi's); one
    blocked wait in the main thread would then see the KeyboardInterrupt only when the compiler
    had finished. Each step's return lets Python run the signal handler.
    """
    while True:
        try:
            return proc.communicate(timeout=poll_s)[0]
        except subprocess.TimeoutExpired:
            continue  # communicate() keeps what it has read; the next call goes on


def _run_compiler(command: list[str], what: str, compiler: str, cwd: str | None = None) -> None:
    """Run one compiler command (in ``cwd``, default the build folder) in its own process group;
    the build's output in the error."""
    folder = build_folder()
    # A Python subprocess: a SIGINT while it runs raises KeyboardInterrupt here instead of
    # being ignored as under system(). The compiler runs in a process group of its own, killed
    # whole on the way out; its temporaries go to the build folder, so a compiler killed
    # half-way leaves nothing once the folder is removed.
    proc = None
    try:
        # Held while it starts: an interrupt inside Popen() would leave a compiler nobody kills.
        with held_interrupts():
            proc = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True, process_group=0,
                                    env={**os.environ, "TMPDIR": folder},
                                    cwd=folder if cwd is None else cwd)
            _RUNNING.add(proc)
        output = _wait_output(proc)
    except BaseException:
        if proc is not None:
            _kill(proc)
            proc.stdout.close()
            proc.wait()
        raise
    finally:
        _RUNNING.discard(proc)
    if proc.returncode != 0:
        raise RuntimeError(f"compiling {what!r} failed ({compiler} exit status "
                           f"{proc.returncode}): {output.strip()[-2000:]}")


def _need_compiler(what: str) -> str:
    compiler = _compiler()
    if compiler is None:
        raise RuntimeError(f"compile: jit: no C compiler (gcc or cc) on the PATH to build "
                           f"{what!r}; use compile: none or auto")
    return compiler


def _build(fn: ca.Function) -> ca.Function:
    compiler = _need_compiler(fn.name())
    folder = build_folder()
    stem = f"{fn.name()}_{next(_SERIAL)}"
    generator = ca.CodeGenerator(f"{stem}.c")
    generator.add(fn)
    source = generator.generate(folder + os.sep)
    target = os.path.join(folder, f"{stem}.so")
    _run_compiler([compiler, *_FLAGS, source, "-o", target, "-lm"], fn.name(), compiler)
    return ca.external(fn.name(), target)


def compile_shared_library(name: str, sources: dict[str, str], *, include_dirs=(),
                           objects=(), defines=(), flags=()) -> str:
    """A shared library built in the build folder from C sources given as text.

    Parameters
    ----------
    name : str
        Stem of the library's file (a serial number keeps builds apart).
    sources : dict of str to str
        File name -> C text, written to a folder of their own (so their includes find each
        other); the ``.c`` files are compiled.
    include_dirs : sequence of path-like
        More include folders.
    objects : sequence of path-like
        Object files or static libraries linked in.
    defines : sequence of str
        Preprocessor macros (``NAME`` or ``NAME=VALUE``).
    flags : sequence of str
        More compiler flags (warnings, a language standard; they follow the default ``-O2``,
        so an optimization level here wins).

    Returns
    -------
    str
        The library's path (``ctypes.CDLL`` loads it). Its own calls to its own functions bind
        inside it (``-Bsymbolic``): two such libraries in one process never call each other's.

    Raises
    ------
    RuntimeError
        No C compiler, or the build failed (its output is in the message).
    """
    compiler = _need_compiler(name)
    folder = os.path.join(build_folder(), f"{name}_{next(_SERIAL)}")
    os.mkdir(folder)
    for file_name, text in sources.items():
        with open(os.path.join(folder, file_name), "w") as handle:
            handle.write(text)
    target = os.path.join(folder, f"lib{name}.so")
    command = [compiler, *_FLAGS, *flags, "-Wl,-Bsymbolic", f"-I{folder}",
               *(f"-I{path}" for path in include_dirs), *(f"-D{d}" for d in defines),
               *(os.path.join(folder, f) for f in sources if f.endswith(".c")),
               *map(str, objects), "-o", target, "-lm"]
    _run_compiler(command, name, compiler)
    return target


def compile_objects(name: str, sources, *, include_dirs=(), flags=()) -> list[str]:
    """Position-independent object files of C source files (for :func:`compile_shared_library`),
    in a folder of their own inside the build folder.

    Parameters
    ----------
    name : str
        The folder's stem.
    sources : sequence of path-like
        The ``.c`` files.
    include_dirs : sequence of path-like
    flags : sequence of str
        More compiler flags (they follow the default ``-O2``, so an optimization level here
        wins).

    Returns
    -------
    list of str
        The objects' paths, in the order of ``sources``.
    """
    compiler = _need_compiler(name)
    folder = os.path.join(build_folder(), f"{name}_{next(_SERIAL)}")
    os.mkdir(folder)
    sources = [str(path) for path in sources]
    command = [compiler, "-O2", "-fPIC", "-pipe", "-ffp-contract=off", *flags, "-c",
               *(f"-I{path}" for path in include_dirs), *sources]
    _run_compiler(command, name, compiler, cwd=folder)  # -c writes each object into cwd
    return [os.path.join(folder, os.path.splitext(os.path.basename(path))[0] + ".o")
            for path in sources]


def compile_function(fn: ca.Function, compile_mode: str) -> ca.Function:
    """``fn`` compiled to C for a compile mode (``auto`` = ``jit`` when a compiler exists).

    Parameters
    ----------
    fn : casadi.Function
        Any Function that CasADi can generate C for; evaluated numerically only (the compiled
        Function has the same inputs, outputs and names but no derivatives).
    compile_mode : {"auto", "jit", "none"}

    Returns
    -------
    casadi.Function
        The compiled Function, or ``fn`` itself for ``none`` (and ``auto`` without a compiler).

    Raises
    ------
    ValueError
        An unknown compile mode.
    RuntimeError
        ``jit`` without a C compiler, or the compiler failed (its output is in the message).
    KeyboardInterrupt
        SIGINT during the build (the compiler process is killed first).
    """
    if will_compile(compile_mode):
        return _build(fn)
    return fn


def will_compile(compile_mode: str) -> bool:
    """Whether ``compile_mode`` compiles here (``jit``; ``auto`` when a compiler exists).

    Raises
    ------
    ValueError
        An unknown compile mode.
    """
    if compile_mode not in COMPILE_MODES:
        raise ValueError(f"compile: {compile_mode!r} is not one of {', '.join(COMPILE_MODES)}")
    return compile_mode == "jit" or (compile_mode == "auto" and have_compiler())
