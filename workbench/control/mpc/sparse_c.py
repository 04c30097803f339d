"""The whole sparse RTI step as C: one compiled call per controller step, in process.

The same step as :mod:`workbench.control.mpc.rti_c` writes for the condensed back end (the frame,
the cold start, the real-time iteration, the shift, the fallbacks, the integral state: one C core,
``BB_RTI_SPARSE`` selecting its QP part), with the ``rti_sparse`` back end's QP: each iteration
calls the generated preparation (:mod:`workbench.control.mpc.sparse_step`: linearize and fill the
stage-wise QP), sets the initial state's bounds, solves the QP without its inequalities by one
Riccati recursion (:mod:`workbench.control.mpc.riccati_c`) and calls the generated post
(multipliers completed, KKT check, new plan) on that answer. When a bound is active the check
fails, and the QP goes to HPIPM through its own C API, then to the post again; when that check
fails too, HPIPM solves it once more in its careful mode. The Python feedback does the same.

HPIPM and BLASFEO are the libraries and headers CasADi's wheel ships (``libhpipm.so``,
``libblasfeo.so``): the step links them where CasADi has them. It poses the QP as CasADi's HPIPM
interface does (every state and input bounded, the bounds clipped to ±1e8, the Hessian and
gradient halved, the multipliers doubled back), with the same solver settings, so that it computes what
the Python sequence computes (the tests compare the two). What it needs from the layout — where
each stage's dense blocks sit among the QP's nonzeros — is generated as tables
(``rti_sparse_tables.h``). The step is double precision and not exported: HPIPM's and BLASFEO's
sources are not in the wheel.
"""

from __future__ import annotations

import functools
from pathlib import Path

import casadi as ca

from workbench.control.mpc.problem import MpcProblem
from workbench.control.mpc.riccati_c import riccati_c_files, riccati_work
from workbench.control.mpc.rti_c import RtiCSource, core_source, frame_function
from workbench.control.mpc.sparse_step import (CAREFUL_ITERATIONS, FAST_ITERATIONS, SparseStep,
                                               build_sparse_step)
from workbench.control.mpc.sparse_tables import stage_tables
from workbench.models.base import Model

__all__ = ["sparse_c_source", "hpipm_folder", "hpipm_libraries", "HPIPM_INF"]

# Where CasADi's HPIPM interface clips the bounds, an infinite one among them (its option ``inf``).
HPIPM_INF = 1e8


def hpipm_folder() -> Path:
    """CasADi's package folder: ``libhpipm.so``, ``libblasfeo.so`` and, under ``include``, their
    headers."""
    return Path(ca.__file__).parent


@functools.lru_cache(maxsize=1)
def hpipm_libraries() -> tuple[str, ...]:
    """The HPIPM and BLASFEO shared libraries to link (empty when the wheel lacks them, e.g. a
    wheel whose libraries have other file names than Linux's)."""
    folder = hpipm_folder()
    libraries = [folder / "libhpipm.so", folder / "libblasfeo.so"]
    if not all(path.is_file() for path in libraries) or not (folder / "include" / "hpipm_d_ocp_qp.h").is_file():
        return ()
    return tuple(str(path) for path in libraries)


def sparse_c_source(model: Model, problem: MpcProblem, step: SparseStep | None = None,
                    threads: int = 1) -> RtiCSource:
    """The C of ``problem``'s whole sparse RTI step (see the module docstring).

    Parameters
    ----------
    model : Model
        The model the controller predicts with.
    problem : MpcProblem
        An ``rti_sparse`` controller's problem.
    step : SparseStep, optional
        Its built phases (uncompiled), when the caller has them.
    threads : int
        Threads the stages are linearized on (``BB_SP_THREADS``; they run in parallel only in a
        build with OpenMP, ``-fopenmp``).

    Raises
    ------
    ValueError
        For another back end.
    """
    pb = problem
    if pb.config.backend != "rti_sparse":
        raise ValueError(f"backend: {pb.config.backend!r} is not rti_sparse")
    step = build_sparse_step(pb, feedback=False) if step is None else step
    tables, sizes = stage_tables(step.layout)
    if not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads: must be an integer >= 1, got {threads!r}")
    functions = [frame_function(model, pb), step.stage, step.fill, step.post]
    stage = step.stage
    qp_defines = {"BB_RTI_SPARSE": 1, "BB_RTI_NV": step.layout.n_var,
                  "BB_SP_THREADS": threads, "BB_SP_LIN_SZ_ARG": stage.sz_arg(),
                  "BB_SP_LIN_SZ_RES": stage.sz_res(), "BB_SP_LIN_SZ_IW": max(stage.sz_iw(), 1),
                  "BB_SP_LIN_SZ_W": max(stage.sz_w(), 1),
                  **{f"BB_SP_LIN_NNZ_{name.upper()[0]}": stage.sparsity_out(i).nnz()
                     for i, name in enumerate(("x_next", "A", "B"))},
                  "BB_RTI_NCON": step.layout.n_con, **sizes,
                  "BB_SP_FAST_ITERATIONS": FAST_ITERATIONS,
                  "BB_SP_CAREFUL_ITERATIONS": CAREFUL_ITERATIONS,
                  "BB_SP_INF": f"{HPIPM_INF:.1f}"}
    riccati = tuple(riccati_c_files(step.layout).items())
    return core_source(model, pb, functions, qp_defines, "double", step.layout.n_con, tables,
                       riccati, (5, 3, 0, riccati_work(step.layout)))
