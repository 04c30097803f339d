"""Writing, building and calling an exported controller library.

``write_library`` puts a :class:`~workbench.export.lqr_c.CLibrary`'s files in a folder;
``build_library`` runs its Makefile; :class:`LibraryController` loads it through ``ctypes``,
together with a small timing shim (``sil_shim.c``, compiled next to the exported source, not
part of the export) that converts between the loop's doubles and the library's precision and
times each ``bb_step`` with the monotonic clock, so the measured time is the step's own and
not the ``ctypes`` call's.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np

from workbench.export.lqr_c import CLibrary
from workbench.models.base import TrimPoint
from workbench.sim.protocol import Controller, StepInfo

__all__ = ["write_library", "build_library", "LibraryController", "BuildError"]


class BuildError(RuntimeError):
    """The C compiler or make failed (the message carries its output)."""


def write_library(library: CLibrary, out_dir: Path) -> Path:
    """Write the library's files into ``out_dir`` (created), with its vendored sources in
    ``out_dir/daqp``; returns it."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, text in library.files.items():
        (out_dir / name).write_text(text)
    if library.vendor is not None:
        target = out_dir / "daqp"
        if target.exists():
            shutil.rmtree(target)
        shutil.copytree(library.vendor, target)
    return out_dir


def _run(command: list[str], cwd: Path) -> None:
    done = subprocess.run(command, cwd=cwd, capture_output=True, text=True)
    if done.returncode != 0:
        raise BuildError(f"{' '.join(command)} failed in {cwd}:\n{done.stdout}{done.stderr}")


def build_library(folder: Path) -> Path:
    """``make`` in an exported folder; returns the path of ``libcontroller.so``.

    Raises
    ------
    BuildError
        Without ``make`` or a C compiler, or when the build fails.
    """
    folder = Path(folder)
    if shutil.which("make") is None:
        raise BuildError("make: not found (install make and a C compiler to build the library)")
    try:
        _run(["make", "-s"], folder)
    except KeyboardInterrupt:
        # make killed on Ctrl-C cannot remove a half-written object or library, which a later
        # make would take as up to date (and `workbench sil` would load).
        for path in [*folder.glob("*.o"), *folder.glob("daqp/src/*.o"),
                     folder / "libcontroller.so", folder / "libcontroller.a"]:
            path.unlink(missing_ok=True)
        raise
    return folder / "libcontroller.so"


_SHIM = r"""
#define _POSIX_C_SOURCE 199309L
#include <time.h>
#include "controller.h"

int bb_sil_sizes(int *sizes)
{
    sizes[0] = BB_NX;
    sizes[1] = BB_NU;
    sizes[2] = BB_NR;
    return (int)sizeof(bb_real);
}

void bb_sil_reset(const double *x0)
{
    static int initialized;
    bb_real x[BB_NX];
    int i;
    if (!initialized) {
        bb_init();
        initialized = 1;
    }
    for (i = 0; i < BB_NX; ++i) {
        x[i] = (bb_real)x0[i];
    }
    bb_reset(x);
}

int bb_sil_step(const double *x_in, const double *ref_in, double t, double *u_out, long long *ns)
{
    bb_real x[BB_NX], ref[BB_NR], u[BB_NU];
    struct timespec start, end;
    int i, status;
    for (i = 0; i < BB_NX; ++i) {
        x[i] = (bb_real)x_in[i];
    }
    for (i = 0; i < BB_NR; ++i) {
        ref[i] = (bb_real)ref_in[i];
    }
    clock_gettime(CLOCK_MONOTONIC, &start);
    status = bb_step(x, ref, (bb_real)t, u);
    clock_gettime(CLOCK_MONOTONIC, &end);
    for (i = 0; i < BB_NU; ++i) {
        u_out[i] = (double)u[i];
    }
    *ns = (long long)(end.tv_sec - start.tv_sec) * 1000000000LL + (end.tv_nsec - start.tv_nsec);
    return status;
}
"""


def _build_shim(folder: Path) -> Path:
    """The timing shim linked with the built static library into ``sil/libsil.so``."""
    build = folder / "sil"
    build.mkdir(exist_ok=True)
    (build / "sil_shim.c").write_text(_SHIM)
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise BuildError("cc: no C compiler found")
    if not (folder / "libcontroller.a").exists():
        build_library(folder)
    _run([compiler, "-O2", "-Wall", "-Wextra", "-Werror", "-std=c99", "-fPIC", "-shared",
          "-I", str(folder), str(build / "sil_shim.c"), str(folder / "libcontroller.a"),
          "-o", str(build / "libsil.so"), "-lm"], build)
    return build / "libsil.so"


class LibraryController(Controller):
    """An exported controller library in the closed loop (the Python loop calls it each period).

    Parameters
    ----------
    folder : Path
        An exported folder (``controller.c``/``controller.h``); the timing shim is built there.
    dt_s : float
        Its sample period [s].
    trim : TrimPoint
        The design's operating point (where scenarios start).
    failure_bits : int
        Status bits that mean the step did not produce its intended input (the LQR's non-finite
        input; the NMPC's failed QP and non-finite input).

    Attributes
    ----------
    step_times_s : list of float
        Each step's own run time [s], measured inside the library's process.
    statuses : list of int
        Each step's status bits.
    precision_bytes : int
        sizeof(bb_real): 8 double, 4 float.
    """

    def __init__(self, folder: Path, dt_s: float, trim: TrimPoint, failure_bits: int = 2):
        path = _build_shim(Path(folder))
        self._lib = ctypes.CDLL(str(path))
        sizes = (ctypes.c_int * 3)()
        self.precision_bytes = int(self._lib.bb_sil_sizes(sizes))
        self.nx, self.nu, self.nr = int(sizes[0]), int(sizes[1]), int(sizes[2])
        double_p = ctypes.POINTER(ctypes.c_double)
        self._lib.bb_sil_step.argtypes = [double_p, double_p, ctypes.c_double, double_p,
                                          ctypes.POINTER(ctypes.c_longlong)]
        self._lib.bb_sil_step.restype = ctypes.c_int
        self._lib.bb_sil_reset.argtypes = [double_p]
        self.dt_s = float(dt_s)
        self._trim = trim
        self._failure_bits = int(failure_bits)
        self._u = np.zeros(self.nu)
        self._ns = ctypes.c_longlong(0)
        self.step_times_s: list[float] = []
        self.statuses: list[int] = []

    @property
    def trim(self) -> TrimPoint:
        """The design's operating point."""
        return self._trim

    def reset(self, x0: np.ndarray) -> None:
        """``bb_reset``, and forget the recorded times and statuses."""
        x = np.ascontiguousarray(x0, dtype=float)
        self._lib.bb_sil_reset(x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        self.step_times_s, self.statuses = [], []

    def step(self, t: float, x: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, StepInfo]:
        """One ``bb_step``."""
        double_p = ctypes.POINTER(ctypes.c_double)
        xs = np.ascontiguousarray(x, dtype=float)
        rs = np.ascontiguousarray(ref, dtype=float)
        u = np.zeros(self.nu)
        status = self._lib.bb_sil_step(xs.ctypes.data_as(double_p), rs.ctypes.data_as(double_p),
                                       float(t), u.ctypes.data_as(double_p), ctypes.byref(self._ns))
        seconds = self._ns.value * 1e-9
        self.step_times_s.append(seconds)
        self.statuses.append(int(status))
        return u, StepInfo(success=not status & self._failure_bits, status=f"status {status}",
                           solve_time_s=seconds)
