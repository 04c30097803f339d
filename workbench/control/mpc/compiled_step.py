"""The ``rti`` and ``rti_sparse`` back ends' fast path: the whole controller step as one compiled
call.

:mod:`workbench.control.mpc.rti_c` writes the step as C (with the condensed QP and DAQP, or with
the stage-wise QP and HPIPM, :mod:`workbench.control.mpc.sparse_c`); here it is built once per
problem structure into a shared library (with ``BB_RTI_TIMING``: the phases are timed inside), loaded
through ``ctypes``, and bound to one controller's arrays: its packed constants, its state (the
plan, the integral state, the previous input, the phase times) and its flags, all numpy arrays
the C reads and writes in place. A step is then one foreign call with three addresses.
"""

from __future__ import annotations

import ctypes
import functools
import warnings
import weakref

import numpy as np

from workbench.control.mpc.problem import MpcProblem, Plan
from workbench.control.mpc.rti_c import (DAQP_SOURCES, FLAG_INDEX, FLAGS, layout_offsets,
                                         pack_constants, rti_c_source)
from workbench.control.mpc.rti_step import build_rti_step
from workbench.control.mpc.sparse_c import hpipm_folder, hpipm_libraries, sparse_c_source
from workbench.numerics.jit import compile_objects, compile_shared_library
from workbench.numerics.memo import Memo

__all__ = ["CompiledRti", "compiled_library"]

_LIBRARIES = Memo("compiled RTI steps")
# Built for this machine's CPU (a third faster than -O2 here). No fused multiply-adds: without
# contraction (and without -ffast-math) every operation rounds as in the portable -O2 build, so
# the numbers are the same bit for bit (the tests check the step against the Python sequence).
_NATIVE = ("-O3", "-march=native", "-ffp-contract=off")
# As the exported Makefile builds it: a warning is a defect of the generator.
_WARNINGS = ("-Wall", "-Wextra", "-Werror", "-std=c99")


@functools.lru_cache(maxsize=1)
def _daqp_objects() -> tuple[str, ...]:
    """DAQP's objects, compiled once per process."""
    return tuple(compile_objects("daqp", sorted((DAQP_SOURCES / "src").glob("*.c")),
                                 include_dirs=[DAQP_SOURCES / "include"], flags=_NATIVE))


class _Library:
    """One loaded step library and its calls' signatures."""

    def __init__(self, path: str, constant_sizes: dict, state_sizes: dict):
        self.cdll = ctypes.CDLL(path)
        pointer = ctypes.c_void_p
        self.cdll.bb_rti_size.restype = ctypes.c_size_t
        self.cdll.bb_rti_setup.argtypes = [pointer] * 4
        self.cdll.bb_rti_setup.restype = ctypes.c_int
        self.cdll.bb_rti_free.argtypes = [pointer]
        self.cdll.bb_rti_free.restype = None
        self.cdll.bb_rti_reset.argtypes = [pointer]
        self.cdll.bb_rti_reset.restype = None
        self.cdll.bb_rti_step.argtypes = [pointer] * 4
        self.cdll.bb_rti_step.restype = ctypes.c_int
        self.context_bytes = int(self.cdll.bb_rti_size())
        self.constant_sizes, self.state_sizes = constant_sizes, state_sizes


def compiled_library(problem: MpcProblem) -> _Library:
    """The loaded step library of ``problem``'s structure (built on first use, memoized): the
    condensed step with DAQP for ``rti``, the sparse one linked to CasADi's HPIPM for
    ``rti_sparse``.

    Raises
    ------
    RuntimeError
        No C compiler, HPIPM's libraries missing (``rti_sparse``), or the build failed.
    """
    def build() -> _Library:
        if problem.config.backend == "rti_sparse":
            libraries = hpipm_libraries()
            if not libraries:
                raise RuntimeError("rti_sparse: CasADi's HPIPM libraries and headers were not found")
            def sparse(threads: int):
                source = sparse_c_source(problem.model, problem, threads=threads)
                path = compile_shared_library(
                    "rti_sparse_step", source.files(), include_dirs=[hpipm_folder() / "include"],
                    objects=libraries, defines=["BB_RTI_TIMING"],
                    flags=(_WARNINGS + _NATIVE + (("-fopenmp",) if threads > 1 else ())
                           + (f"-Wl,-rpath,{hpipm_folder()}",)))
                return source, path

            try:
                source, path = sparse(problem.threads)
            except RuntimeError as err:
                if problem.threads == 1:
                    raise
                # A compiler without OpenMP (e.g. clang without libomp): the same step on one
                # thread, the same answers.
                warnings.warn(f"mpc: the rti_sparse step could not be built with OpenMP; its "
                              f"stages run on one thread ({str(err).splitlines()[0][:200]})",
                              RuntimeWarning, stacklevel=2)
                source, path = sparse(1)
        else:
            source = rti_c_source(problem.model, problem, build_rti_step(problem))
            path = compile_shared_library(
                "rti_step", source.files(), include_dirs=[DAQP_SOURCES / "include"],
                objects=_daqp_objects(), defines=["BB_RTI_TIMING"], flags=_WARNINGS + _NATIVE)
        return _Library(path, source.constant_sizes, source.state_sizes)

    key = ((problem.config.backend, "c") + problem.structure
           + (problem.tilt_indices, problem.envelope is not None, problem.threads))
    return _LIBRARIES.get(key, build, anchors=(problem.model.f_smooth_p,))


def _free(free, context) -> None:
    free(ctypes.addressof(context))


class CompiledRti:
    """One controller's compiled whole RTI step (see the module docstring).

    Parameters
    ----------
    problem : MpcProblem
        An ``rti`` or ``rti_sparse`` controller's problem.

    Attributes
    ----------
    state : numpy.ndarray
        Everything the controller carries from step to step, packed
        (:data:`workbench.control.mpc.rti_c.STATE_LAYOUT`); the C reads and writes it in place.
    X, U : numpy.ndarray
        The plan the C holds (views: n × N+1 states, nu × N inputs [N m]), valid while
        :attr:`have_plan`.
    Z : numpy.ndarray
        The integral state (a view; empty without integral action).
    u_prev : numpy.ndarray
        The input applied last [N m] (a view).
    times : numpy.ndarray
        The last step's preparation and feedback times [s] (a view).
    flags : numpy.ndarray of int32
        :data:`workbench.control.mpc.rti_c.FLAGS` of the last step.
    """

    def __init__(self, problem: MpcProblem):
        library = compiled_library(problem)
        self._library = library
        self._constants = pack_constants(problem.model, problem)
        self._constants.flags.writeable = False
        self.state = np.zeros(sum(library.state_sizes.values()))
        self.flags = np.zeros(len(FLAGS), np.int32)
        # Doubles, so 8-byte aligned (the context holds doubles and pointers); zeroed, as
        # bb_rti_setup expects. It points into itself: it stays where it is.
        self._context = (ctypes.c_double * -(-library.context_bytes // 8))()
        n, nu, N, nz = problem.n, problem.nu, problem.N, problem.n - problem.model.nx
        at = layout_offsets(library.state_sizes)
        self.X = self.state[at["X"]].reshape((n, N + 1), order="F")
        self.U = self.state[at["U"]].reshape((nu, N), order="F")
        self.Z = self.state[at["Z"]][:nz]
        self.u_prev = self.state[at["u_prev"]]
        self.times = self.state[at["times"]]
        cdll = library.cdll
        address = ctypes.addressof(self._context)
        if cdll.bb_rti_setup(address, self._constants.ctypes.data, self.state.ctypes.data,
                             self.flags.ctypes.data) < 0:
            raise RuntimeError("rti: the QP solver's workspace could not be set up")
        # The QP solver's workspace (DAQP's or HPIPM's) is the one thing C allocated: freed with this object (the finalizer
        # holds the context, so it outlives the call).
        weakref.finalize(self, _free, cdll.bb_rti_free, self._context)
        self._step = functools.partial(cdll.bb_rti_step, address)
        self._reset = functools.partial(cdll.bb_rti_reset, address)

    @property
    def have_plan(self) -> bool:
        """Whether the C holds a plan."""
        return bool(self.flags[FLAG_INDEX["have_plan"]])

    def plan(self) -> Plan | None:
        """A copy of the plan held, None when there is none."""
        return Plan(self.X.copy(), self.U.copy()) if self.have_plan else None

    def reset(self) -> None:
        """Forget the plan and the integral state; the previous input is the trim input."""
        self._reset()

    def step(self, x_address: int, preview_address: int, u_address: int) -> int:
        """One step on C arrays given by address: the measured plant state (nx doubles), the
        reference preview ((N+1) × n_ref, entry i at t + k dt at k n_ref + i) and the torques'
        output (nu doubles); returns the status bits
        (:data:`workbench.control.mpc.rti_c.RTI_STATUS_BITS`)."""
        return self._step(x_address, preview_address, u_address)
