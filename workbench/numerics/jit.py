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

**Compiled code is kept between runs.** A built library is also filed in a cache folder under
the hash of everything that decides its bits (the C text, the headers and objects it includes,
the compiler's version, the flags and this machine's CPU), and later builds of the same code
load it instead of compiling it again: a second run of a study, each worker of a pool, each test
process. The folder is :data:`CACHE_ENV` if set (``off`` switches the cache off), else
``$XDG_CACHE_HOME/workbench/jit`` (``~/.cache/workbench/jit``); it keeps the most recently used
:data:`CACHE_MAX_FILES` libraries, at most :data:`CACHE_MAX_BYTES` in all. A library is written
to the cache only once built, under a temporary name then renamed, so an interrupted or killed
build leaves nothing there; a cache that cannot be written is not used.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import gc
import hashlib
import itertools
import os
import platform
import shutil
import signal
import subprocess
import tempfile
import typing
from pathlib import Path
from typing import Literal

import casadi as ca

from workbench.numerics.interrupts import held_interrupts

__all__ = ["CACHE_ENV", "CACHE_MAX_BYTES", "CACHE_MAX_FILES", "COMPILE_MODES", "CompileMode",
           "PARENT_FOLDER_ENV", "build_folder", "cache_folder", "compile_function",
           "compile_objects", "compile_shared_library", "have_compiler", "register_cache",
           "stop_compilers", "will_compile"]

CompileMode = Literal["auto", "jit", "none"]
COMPILE_MODES: tuple[str, ...] = typing.get_args(CompileMode)

PARENT_FOLDER_ENV = "WORKBENCH_JIT_PARENT"
# No fused multiply-adds (GCC's GNU mode contracts where the CPU has them, e.g. aarch64): every
# compiled function rounds as the C it came from says, on every machine.
_FLAGS = ("-O2", "-fPIC", "-shared", "-pipe", "-ffp-contract=off")


CACHE_ENV = "WORKBENCH_JIT_CACHE"
CACHE_MAX_FILES = 400
CACHE_MAX_BYTES = 2_000_000_000


def cache_folder() -> str | None:
    """The folder of the compiled-code cache (made on first use), or None when it is switched
    off (``WORKBENCH_JIT_CACHE=off``) or cannot be made."""
    value = os.environ.get(CACHE_ENV)
    if value is not None and value.strip().lower() in ("", "off", "0", "no", "none"):
        return None
    if value:
        folder = value
    else:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        folder = os.path.join(base, "workbench", "jit")
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError:
        return None
    return folder if os.access(folder, os.W_OK) else None


@functools.lru_cache(maxsize=4)
def _toolchain(compiler: str) -> str:
    """What besides the sources decides a build's bits: the compiler's version and the CPU
    (``-march=native`` builds differ between CPUs)."""
    try:
        version = subprocess.run([compiler, "--version"], capture_output=True, text=True,
                                 timeout=30, stdin=subprocess.DEVNULL).stdout
    except (OSError, subprocess.SubprocessError):
        version = ""
    cpu = ""
    with contextlib.suppress(OSError):
        with open("/proc/cpuinfo") as handle:
            lines = [line for line in handle if line.startswith(("model name", "flags"))]
        cpu = "".join(sorted(set(lines)))
    return "\0".join([os.path.realpath(compiler), version, platform.machine(), cpu])


def _cache_key(compiler: str, command: list[str], texts, files) -> str:
    digest = hashlib.sha256(_toolchain(compiler).encode())
    digest.update("\0".join(command).encode())
    for text in texts:
        digest.update(b"\0text\0" + text.encode())
    for path in files:
        with open(path, "rb") as handle:
            digest.update(b"\0file\0" + handle.read())
    return digest.hexdigest()[:32]


def _cached(folder: str | None, name: str) -> str | None:
    """The cached library ``name``, marked as just used, or None."""
    if folder is None:
        return None
    path = os.path.join(folder, name)
    if not os.path.isfile(path):
        return None
    with contextlib.suppress(OSError):
        os.utime(path)
    return path


def _file(folder: str | None, built: str, name: str) -> None:
    """Put a library just built into the cache (best effort), then keep the cache bounded."""
    if folder is None:
        return
    temporary = os.path.join(folder, f".{name}.{os.getpid()}.tmp")
    try:
        shutil.copyfile(built, temporary)
        os.replace(temporary, os.path.join(folder, name))
    except OSError:
        with contextlib.suppress(OSError):
            os.remove(temporary)
        return
    _prune(folder)


def _prune(folder: str) -> None:
    entries = []
    with contextlib.suppress(OSError):
        for entry in os.scandir(folder):
            if entry.name.endswith(".so") and entry.is_file():
                info = entry.stat()
                entries.append((info.st_mtime, info.st_size, entry.path))
    entries.sort(reverse=True)  # the most recently used first
    total = 0
    for count, (_, size, path) in enumerate(entries):
        total += size
        if count >= CACHE_MAX_FILES or total > CACHE_MAX_BYTES:
            with contextlib.suppress(OSError):
                os.remove(path)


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
    # One generator name for every build: its internal symbols carry it, so the same Function
    # gives the same C text (the cache key) whichever build of the process it is.
    generator = ca.CodeGenerator(f"{fn.name()}_jit.c")
    generator.add(fn)
    text = generator.dump()
    cache = cache_folder()
    name = f"{fn.name()}_{_cache_key(compiler, [*_FLAGS, '-lm'], [text], [])}.so"
    cached = _cached(cache, name)
    if cached is not None:
        try:
            return ca.external(fn.name(), cached)
        except RuntimeError:  # an entry that does not load (a truncated file): built anew
            with contextlib.suppress(OSError):
                os.remove(cached)
    folder = build_folder()
    stem = f"{fn.name()}_{next(_SERIAL)}"
    source = os.path.join(folder, f"{stem}.c")
    with open(source, "w") as handle:
        handle.write(text)
    target = os.path.join(folder, f"{stem}.so")
    _run_compiler([compiler, *_FLAGS, source, "-o", target, "-lm"], fn.name(), compiler)
    _file(cache, target, name)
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
    # The key: the sources by name and text, every header of the include folders, the objects'
    # bytes, the macros and flags (not the build folder's path, which differs every time).
    headers = sorted(str(h) for d in include_dirs for h in Path(d).glob("*.h"))
    options = [*_FLAGS, *flags, "-Wl,-Bsymbolic", *(f"-D{d}" for d in defines), "-lm",
               *sorted(sources)]
    cache = cache_folder()
    key = _cache_key(compiler, options, [sources[f] for f in sorted(sources)],
                     headers + [str(o) for o in objects])
    cached = _cached(cache, f"lib{name}_{key}.so")
    if cached is not None:
        return cached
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
    _file(cache, target, f"lib{name}_{key}.so")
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
