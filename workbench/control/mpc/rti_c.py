"""The whole condensed RTI step as C: one function per controller step, in process and exported.

``bb_rti_step`` does in C what :class:`workbench.control.mpc.MpcController` does each period with
the ``rti`` back end, on the same CasADi graphs (:mod:`workbench.control.mpc.rti_step`) generated
as plain C and the same QP solver's own C sources (DAQP 0.5.1, the release CasADi's ``daqp`` plugin is built
with, vendored in ``vendor/daqp``; each QP solved from an empty working set, as the plugin's
fresh workspace per solve does, but without allocating):

1. the state reference over the horizon and, for a model with a heading, the terminal weight and
   the LQR gain turned into the heading frame (``bb_rti_frame``);
2. on a sample without a plan (the first, or after the LQR fallback) the reference trajectory as
   the guess, iterated up to ``cold_start_iterations`` rounds until the inputs settle; otherwise
   one real-time iteration on the shifted plan;
3. each iteration: ``bb_rti_prepare`` (linearize and condense along the plan), ``bb_rti_qp_data``
   (the QP for the measured state), DAQP (at most :data:`QP_ITERATION_LIMIT` active-set
   iterations) and ``bb_rti_post`` (the answer's KKT check and the new plan);
4. on success the first input and the plan shifted by one step (the appended input is the
   terminal LQR's); on a failed QP the previous plan shifted once more while it lasts, then the
   discrete LQR; the torque clipped to the limit; the integral state updated.

Everything a controller owns is the caller's: the constants (parameters, weights, gains, limits)
in one packed array, the state (plan, integral, previous input, phase times) in another, the
flags (plan held, plan left, QP status, iterations, fallback, QPs the sparse step's Riccati
shortcut answered) in an int array. The context
(:data:`CONTEXT_TYPE`) holds only work arrays and DAQP's workspace. So one compiled library
serves every controller of one problem structure in process — each with its own context and
arrays, which numpy sees without copies — and an exported library is the same file with static
arrays (:mod:`workbench.export.mpc_c`). ``bb_rti_step`` allocates nothing: DAQP allocates its
workspace once, in ``bb_rti_setup``.

With ``BB_RTI_TIMING`` defined (the in-process build), each step's preparation and feedback
phases are timed with the monotonic clock, as acados reports them.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from workbench.control.feedback import reference_matrix
from workbench.control.mpc.problem import MpcProblem
from workbench.control.mpc.rti_step import (KKT_TOLERANCES, QP_ITERATION_LIMIT, RtiStep,
                                            build_rti_step, step_constants)
from workbench.models.base import Model, heading_transform

__all__ = ["RtiCSource", "rti_c_source", "DAQP_SOURCES", "CONSTANT_LAYOUT", "STATE_LAYOUT",
           "FLAGS", "FLAG_INDEX", "FALLBACKS", "RTI_STATUS_BITS", "ERROR_CODE", "pack_constants",
           "SETTLE_FRACTION", "layout_offsets"]

DAQP_SOURCES = Path(__file__).parent / "vendor" / "daqp"

# Status bits of bb_rti_step's return value.
RTI_STATUS_BITS = {"qp_failed": 1, "fallback_shifted_plan": 2, "fallback_lqr": 4, "saturated": 8}
# The flags array, in order, and each flag's index in it.
FLAGS = ("have_plan", "plan_left", "qp_status", "iterations", "fallback", "riccati_answers")
FLAG_INDEX = {name: i for i, name in enumerate(FLAGS)}
# Flag ``fallback``: index -> the controller's fallback name.
FALLBACKS = ("", "shifted_plan", "lqr")
# ``qp_status`` when a generated function reported an error (the checks' codes are 1..5).
ERROR_CODE = 6

# The packed constants (each column-major) and state, in order; sizes from the problem.
CONSTANT_LAYOUT = ("p", "c_int", "q", "R", "u_trim", "limits", "speed_gain", "bound", "trim_x",
                   "S", "K", "scalars")
STATE_LAYOUT = ("X", "U", "Z", "u_prev", "times")
# ``scalars``: torque limit [N m], sample period [s], settle threshold [N m], cold-start rounds,
# SQP iterations per round.
_SCALARS = ("u_limit", "dt", "settled", "cold_iterations", "sqp_iterations")


@dataclass(frozen=True)
class RtiCSource:
    """The C of one problem structure's whole RTI step.

    Attributes
    ----------
    core_h, core_c : str
        ``rti_core.h`` (sizes, the context type, the calls) and ``rti_core.c``.
    generated_h, generated_c : str
        ``rti_generated.h``/``.c``: CasADi's C of ``bb_rti_frame``, ``bb_rti_prepare``,
        ``bb_rti_qp_data`` and ``bb_rti_post`` (the sparse step's: ``bb_rti_frame``,
        ``bb_sparse_stage``, ``bb_sparse_fill`` and ``bb_sparse_post``).
    constant_sizes, state_sizes : dict of str to int
        Entries of each block of the packed constants and state (:func:`layout_offsets`).
    n_con : int
        QP constraint rows.
    tables_h : str
        ``rti_sparse_tables.h`` of the sparse step (where each stage's HPIPM data sits in the
        QP's nonzeros); empty for the condensed one.
    extra_files : tuple of (str, str)
        More (file name, text) pairs: the sparse step's Riccati shortcut
        (:mod:`workbench.control.mpc.riccati_c`).
    """

    core_h: str
    core_c: str
    generated_h: str
    generated_c: str
    constant_sizes: dict[str, int]
    state_sizes: dict[str, int]
    n_con: int
    tables_h: str = ""
    extra_files: tuple[tuple[str, str], ...] = ()

    def files(self) -> dict[str, str]:
        """File name -> text of every file of the step's C."""
        files = {"rti_core.h": self.core_h, "rti_core.c": self.core_c,
                 "rti_generated.h": self.generated_h, "rti_generated.c": self.generated_c}
        if self.tables_h:
            files["rti_sparse_tables.h"] = self.tables_h
        files.update(self.extra_files)
        return files


def layout_offsets(sizes: dict[str, int]) -> dict[str, slice]:
    """Each block's slice of a packed array (blocks in the dict's order)."""
    out, at = {}, 0
    for name, size in sizes.items():
        out[name] = slice(at, at + size)
        at += size
    return out


def frame_function(model: Model, pb: MpcProblem) -> ca.Function:
    """(yaw, REF, trim_x, S, K) -> (XR, P, K): the state reference over the horizon and, turned
    into the heading frame (3-D), the terminal weight and the LQR gain — as
    :meth:`MpcController.step` forms them. Weights and gains are inputs: one compiled step serves
    every design of one structure."""
    n, N, nx, nu = pb.n, pb.N, model.nx, model.nu
    yaw = ca.MX.sym("yaw")
    REF = ca.MX.sym("REF", len(model.reference_states), N + 1)
    trim_x = ca.MX.sym("trim_x", nx)
    S = ca.MX.sym("S", n, n)
    K = ca.MX.sym("K", nu, n)
    E = ca.DM(reference_matrix(model))
    XR = ca.vertcat(ca.repmat(trim_x, 1, N + 1) + E @ REF, ca.DM.zeros(n - nx, N + 1))
    if model.heading is None:
        P, Kh = S, K
    else:
        T = heading_transform(model, yaw, n, module=ca)
        P, Kh = T.T @ S @ T, K @ T
    return ca.Function("bb_rti_frame", [yaw, REF, trim_x, S, K], [XR, P, Kh],
                       ["yaw", "REF", "trim_x", "S", "K"], ["XR", "P", "K_heading"])


def _sizes(model: Model, pb: MpcProblem) -> tuple[dict[str, int], dict[str, int]]:
    n, nu, nx, N = pb.n, model.nu, model.nx, pb.N
    nz = n - nx
    constants = {"p": len(model.p), "c_int": max(nz * nx, 1), "q": n, "R": nu * nu, "u_trim": nu,
                 "limits": 5, "speed_gain": nu, "bound": nu, "trim_x": nx, "S": n * n,
                 "K": nu * n, "scalars": len(_SCALARS)}
    state = {"X": n * (N + 1), "U": nu * N, "Z": max(nz, 1), "u_prev": nu, "times": 2}
    assert tuple(constants) == CONSTANT_LAYOUT and tuple(state) == STATE_LAYOUT
    return constants, state


# A cold start stops iterating when no planned input moves by more than this fraction of the
# torque limit in a round: the Python controller's 1e-6 in double; in float, changes below ~1e-4
# (a few hundred ε_float) are the rounding of the iteration itself, which never settles there.
SETTLE_FRACTION = {"double": 1e-6, "float32": 1e-4}


def pack_constants(model: Model, pb: MpcProblem, precision: str = "double") -> np.ndarray:
    """The packed constants of ``pb``'s controller (:data:`CONSTANT_LAYOUT`, column-major), for
    a step in ``precision`` arithmetic (its cold start's settle threshold,
    :data:`SETTLE_FRACTION`)."""
    cfg, design = pb.config, pb.design
    sizes, _ = _sizes(model, pb)
    blocks = dict(step_constants(pb))
    blocks["p"] = np.asarray(model.p, float)
    blocks["c_int"] = design.C_int if design.C_int.size else np.zeros(1)
    blocks["trim_x"] = design.trim.x
    blocks["S"], blocks["K"] = design.S, design.K
    blocks["scalars"] = np.array([pb.torque_limit_Nm, cfg.dt_s,
                                  SETTLE_FRACTION[precision] * pb.torque_limit_Nm,
                                  cfg.cold_start_iterations, cfg.sqp_iterations], float)
    out = np.concatenate([np.ravel(np.asarray(blocks[name], float), order="F")
                          for name in CONSTANT_LAYOUT])
    assert out.size == sum(sizes.values())
    return out


# math.h's double functions as called in CasADi's C (not a casadi_ helper: no word character
# before the name).
_FLOAT_MATH = re.compile(r"(?<![\w.])(sin|cos|tan|asin|acos|atan|atan2|sinh|cosh|tanh|exp|log|"
                         r"sqrt|pow|fabs|fmax|fmin|floor|ceil|fmod|erf|expm1|log1p|cbrt|hypot|"
                         r"copysign|round|trunc)\(")


# CasADi's dense product z += x y (x: nrow × ncol, column-major) runs its inner loop along a row
# of x, a stride of nrow apart, and stores z at every step: the condensing's products over the
# horizon (n × n times n × N·nu per stage) take a third of the 3-D step that way. The same sums,
# each entry of z added in the same order of k, with the inner loop down a column of x and z
# (contiguous, vectorizable): the same bits, about three times faster. CasADi never passes a z
# that overlaps x or y (its products write a fresh work vector or accumulate in place into z).
_SLOW_MTIMES = """    for (i=0; i<ncol_y; ++i) {
      for (j=0; j<nrow_x; ++j) {
        for (k=0; k<ncol_x; ++k) {
          z[j + i*nrow_x] += x[j + k*nrow_x] * y[k + i*ncol_x];
        }
      }
    }"""
_FAST_MTIMES = """    for (i=0; i<ncol_y; ++i) {
      for (k=0; k<ncol_x; ++k) {
        const casadi_real y_ki = y[k + i*ncol_x];
        for (j=0; j<nrow_x; ++j) {
          z[j + i*nrow_x] += x[j + k*nrow_x] * y_ki;
        }
      }
    }"""


def _generated(functions: list[ca.Function], real: str = "double") -> tuple[str, str]:
    """CasADi's C for the functions, in ``real`` arithmetic (``double`` or ``float``), with its
    dense product's loops in the faster order (:data:`_FAST_MTIMES`). CasADi's calling
    convention passes work pointers every function does not use; that one warning class is
    silenced in the file."""
    cg = ca.CodeGenerator("rti_generated.c",
                          {"with_header": True, "prefix": "bb_", "casadi_real": real})
    for fn in functions:
        cg.add(fn)
    body = cg.dump().replace(_SLOW_MTIMES, _FAST_MTIMES)
    if real == "float":
        # CasADi calls the double functions of math.h on its casadi_real: a float build would
        # convert each argument to double and back (soft-float on a single-precision FPU).
        body = _FLOAT_MATH.sub(r"\1f(", body)
    text = ("/* Generated by CasADi for the ballbot workbench's RTI step. */\n"
            "#if defined(__GNUC__) || defined(__clang__)\n"
            "#pragma GCC diagnostic ignored \"-Wunused-parameter\"\n#endif\n" + body)
    names = "\n".join(
        f"int {fn.name()}(const {real}** arg, {real}** res, long long int* iw, {real}* w, int mem);"
        for fn in functions)
    header = ("/* The generated functions bb_rti_step calls (CasADi's calling convention). */\n"
              "#ifndef BB_RTI_GENERATED_H\n#define BB_RTI_GENERATED_H\n" + names + "\n#endif\n")
    return header, text


def rti_c_source(model: Model, problem: MpcProblem, step: RtiStep | None = None, *,
                 precision: str = "double") -> RtiCSource:
    """The C of ``problem``'s whole RTI step (see the module docstring).

    Parameters
    ----------
    model : Model
        The model the controller predicts with (state order, reference map, heading).
    problem : MpcProblem
        An ``rti`` controller's problem.
    step : RtiStep, optional
        Its built phases (uncompiled), when the caller has them; they must have been built with
        the precision's tolerances (:data:`~workbench.control.mpc.rti_step.KKT_TOLERANCES`).
    precision : {"double", "float32"}
        The arithmetic of every part: the generated functions, the step and DAQP (which must
        then be compiled with ``-DDAQP_SINGLE_PRECISION``; the header checks). ``float32``
        accepts a QP answer by looser KKT tolerances, since float rounding alone exceeds the
        double ones.

    Raises
    ------
    ValueError
        For another back end or an unknown precision.
    """
    pb = problem
    if pb.config.backend != "rti":
        raise ValueError(f"backend: {pb.config.backend!r} has no compiled whole step here; the "
                         "condensed real-time iteration (backend: rti) has, and rti_sparse has "
                         "its own (workbench.control.mpc.sparse_c)")
    if precision not in KKT_TOLERANCES:
        raise ValueError(f"precision: {precision!r} is not one of {', '.join(KKT_TOLERANCES)}")
    real = "float" if precision == "float32" else "double"
    step = build_rti_step(pb, tolerances=KKT_TOLERANCES[precision]) if step is None else step
    functions = [frame_function(model, pb), step.prepare, step.qp_data, step.post]
    qp_defines = {"BB_RTI_SPARSE": 0, "BB_RTI_NV": pb.N * pb.nu + 1, "BB_RTI_NCON": step.n_con,
                  "BB_RTI_QP_ITERATIONS": QP_ITERATION_LIMIT}
    return core_source(model, pb, functions, qp_defines, real, step.n_con)


def core_source(model: Model, problem: MpcProblem, functions: list[ca.Function],
                qp_defines: dict[str, object], real: str, n_con: int,
                tables_h: str = "", extra_files: tuple[tuple[str, str], ...] = (),
                extra_work: tuple[int, int, int, int] = (0, 0, 0, 0)) -> RtiCSource:
    """The C of a whole RTI step around ``functions`` (the frame first, then the QP back end's
    generated phases) with the QP back end's macros ``qp_defines`` (``BB_RTI_SPARSE`` selects
    the core's QP part: 0 the condensed QP and DAQP, 1 the stage-wise QP and HPIPM), more
    source files ``extra_files`` and the work sizes (arg, res, iw, w) of functions they hold
    that the core calls as it calls the generated ones."""
    pb = problem
    constant_sizes, state_sizes = _sizes(model, pb)
    heading = -1 if model.heading is None else model.index(model.heading[0])
    defines = {
        "BB_RTI_NX": model.nx, "BB_RTI_NU": model.nu, "BB_RTI_NR": len(model.reference_states),
        "BB_RTI_NZ": pb.n - model.nx, "BB_RTI_NA": pb.n, "BB_RTI_N": pb.N,
        **qp_defines,
        "BB_RTI_NP": len(model.p),
        "BB_RTI_HEADING": heading,
        "BB_RTI_SZ_ARG": max(max(f.sz_arg() for f in functions), extra_work[0]),
        "BB_RTI_SZ_RES": max(max(f.sz_res() for f in functions), extra_work[1]),
        "BB_RTI_SZ_IW": max(max(f.sz_iw() for f in functions), extra_work[2], 1),
        "BB_RTI_SZ_W": max(max(f.sz_w() for f in functions), extra_work[3], 1),
        "BB_RTI_N_CONSTANTS": sum(constant_sizes.values()),
        "BB_RTI_N_STATE": sum(state_sizes.values()),
        "BB_RTI_N_FLAGS": len(FLAGS),
        "BB_RTI_ERROR": ERROR_CODE,
        "BB_RTI_REAL": real,
        "BB_RTI_SINGLE": int(real == "float"),
    }
    for block, where in layout_offsets(constant_sizes).items():
        defines[f"BB_RTI_C_{block.upper()}"] = where.start
    for block, where in layout_offsets(state_sizes).items():
        defines[f"BB_RTI_S_{block.upper()}"] = where.start
    for i, name in enumerate(FLAGS):
        defines[f"BB_RTI_F_{name.upper()}"] = i
    for i, name in enumerate(_SCALARS):
        defines[f"BB_RTI_K_{name.upper()}"] = i
    for name, bit in RTI_STATUS_BITS.items():
        defines[f"BB_RTI_{name.upper()}"] = bit
    generated_h, generated_c = _generated(functions, real)
    lines = "\n".join(f"#define {key} {value}" for key, value in defines.items())
    return RtiCSource(_CORE_H.replace("@DEFINES@", lines), _CORE_C, generated_h, generated_c,
                      constant_sizes, state_sizes, n_con, tables_h, tuple(extra_files))


_CORE_H = r"""/* The ballbot workbench's RTI step, one call per period (generated sizes). */
#ifndef BB_RTI_CORE_H
#define BB_RTI_CORE_H

#include <stddef.h>

@DEFINES@

/* The arithmetic's type (BB_RTI_REAL above): double, or float for a single-precision build,
   whose DAQP must be compiled with DAQP_SINGLE_PRECISION too (its c_float is this type). */
typedef BB_RTI_REAL bb_rti_real;
#if BB_RTI_SPARSE
/* The stage-wise QP, solved by HPIPM (double precision only). */
#include "hpipm_d_ocp_qp.h"
#include "hpipm_d_ocp_qp_dim.h"
#include "hpipm_d_ocp_qp_ipm.h"
#include "hpipm_d_ocp_qp_sol.h"
#if BB_RTI_SINGLE
#error "the sparse RTI step is double precision only"
#endif
#else
#include "api.h"
#if BB_RTI_SINGLE && !defined(DAQP_SINGLE_PRECISION)
#error "a single-precision rti_core needs DAQP built with -DDAQP_SINGLE_PRECISION"
#endif
#if !BB_RTI_SINGLE && defined(DAQP_SINGLE_PRECISION)
#error "a double-precision rti_core needs DAQP built without DAQP_SINGLE_PRECISION"
#endif
#endif

/* Work of one controller: everything it owns besides that lives in the caller's arrays. */
typedef struct {
    const bb_rti_real *constants;  /* packed, BB_RTI_N_CONSTANTS */
    bb_rti_real *state;            /* packed, BB_RTI_N_STATE: plan X, U, integral Z, u_prev, times */
    int *flags;               /* BB_RTI_N_FLAGS */
    int ready;                /* the QP solver's workspace is set up */
    const bb_rti_real *arg[BB_RTI_SZ_ARG];
    bb_rti_real *res[BB_RTI_SZ_RES];
    long long int iw[BB_RTI_SZ_IW];
    bb_rti_real w[BB_RTI_SZ_W];
    bb_rti_real xhat[BB_RTI_NA], preview[(BB_RTI_N + 1) * BB_RTI_NR];
    bb_rti_real XR[BB_RTI_NA * (BB_RTI_N + 1)], P[BB_RTI_NA * BB_RTI_NA], K[BB_RTI_NU * BB_RTI_NA];
    bb_rti_real U_NEW[BB_RTI_NU * BB_RTI_N], X_NEW[BB_RTI_NA * (BB_RTI_N + 1)], STATUS[1];
    bb_rti_real XT[BB_RTI_NA * (BB_RTI_N + 1)], UT[BB_RTI_NU * BB_RTI_N], start_u[BB_RTI_NU * BB_RTI_N];
    bb_rti_real start_x[BB_RTI_NA * (BB_RTI_N + 1)];  /* the plan before a cold-start round */
#if BB_RTI_SPARSE
    /* The prepared QP in CasADi's conic form (the Hessian and constraint matrix as their
       nonzeros), the answer and its multipliers in that form. */
    double QH[BB_SP_NNZ_H], QG[BB_RTI_NV], QA[BB_SP_NNZ_A], QLBA[BB_RTI_NCON], QUBA[BB_RTI_NCON];
    double QLBX[BB_RTI_NV], QUBX[BB_RTI_NV], QW[BB_RTI_NV], QLAM_A[BB_RTI_NCON], QLAM_X[BB_RTI_NV];
    double limits[4];
    /* The stages' linearizations (x_next, A, B: the nonzeros of stage k's blocks after stage
       k - 1's) and each thread's work for bb_sparse_stage. */
    double LXN[BB_SP_LIN_NNZ_X * BB_RTI_N], LA[BB_SP_LIN_NNZ_A * BB_RTI_N];
    double LB[BB_SP_LIN_NNZ_B * BB_RTI_N];
    long long int lin_iw[BB_SP_THREADS][BB_SP_LIN_SZ_IW];
    double lin_w[BB_SP_THREADS][BB_SP_LIN_SZ_W];
    /* HPIPM's stage data (dense, column-major), as CasADi's HPIPM interface forms it. */
    double sA[BB_RTI_N * BB_SP_NS * BB_SP_NS], sB[BB_RTI_N * BB_SP_NS * BB_RTI_NU];
    double sb[BB_RTI_N * BB_SP_NS], sQ[(BB_RTI_N + 1) * BB_SP_NS * BB_SP_NS];
    double sS[BB_RTI_N * BB_RTI_NU * BB_SP_NS], sR[BB_RTI_N * BB_RTI_NU * BB_RTI_NU];
    double sq[(BB_RTI_N + 1) * BB_SP_NS], sr[BB_RTI_N * BB_RTI_NU];
    double slbx[(BB_RTI_N + 1) * BB_SP_NS], subx[(BB_RTI_N + 1) * BB_SP_NS];
    double slbu[BB_RTI_N * BB_RTI_NU], subu[BB_RTI_N * BB_RTI_NU];
    double sC[BB_SP_NG_TOTAL * BB_SP_NS + 1], sD[BB_SP_NG_TOTAL * BB_RTI_NU + 1];
    double slg[BB_SP_NG_TOTAL + 1], sug[BB_SP_NG_TOTAL + 1];
    double lam_lb[BB_RTI_NU + BB_SP_NS], lam_ub[BB_RTI_NU + BB_SP_NS];
    double lam_lg[BB_SP_NG_MAX + 1], lam_ug[BB_SP_NG_MAX + 1], pi[BB_SP_NS];
    int idxbx[BB_SP_NS], idxbu[BB_RTI_NU];
    int nx[BB_RTI_N + 1], nu[BB_RTI_N + 1], nbx[BB_RTI_N + 1], nbu[BB_RTI_N + 1];
    int ng[BB_RTI_N + 1], ns[BB_RTI_N + 1];
    /* HPIPM's records: one QP, one solution, a fast (speed_abs) and a careful (balance) solver. */
    struct d_ocp_qp_dim dim;
    struct d_ocp_qp qp;
    struct d_ocp_qp_sol sol;
    struct d_ocp_qp_ipm_arg ipm_arg[2];
    struct d_ocp_qp_ipm_ws ipm_ws[2];
    void *memory[7];          /* their memory, allocated once by bb_rti_setup */
#else
    bb_rti_real H[BB_RTI_NV * BB_RTI_NV], G0[BB_RTI_NV], GD[BB_RTI_NV * BB_RTI_NA];
    bb_rti_real A[BB_RTI_NCON * BB_RTI_NV], LBA0[BB_RTI_NCON], UBA0[BB_RTI_NCON];
    bb_rti_real LD[BB_RTI_NCON * BB_RTI_NA], LBX[BB_RTI_NV], UBX[BB_RTI_NV];
    bb_rti_real XC[BB_RTI_NA * BB_RTI_N], PHI[BB_RTI_NA * BB_RTI_NA * BB_RTI_N];
    bb_rti_real GAMMA[BB_RTI_NA * BB_RTI_N * BB_RTI_NU * BB_RTI_N];
    bb_rti_real G[BB_RTI_NV], LBA[BB_RTI_NCON], UBA[BB_RTI_NCON];
    /* DAQP's data in its layout (A row-major, the variables' bounds first). */
    DAQPProblem qp;
    DAQPWorkspace work;
    DAQPResult result;
    c_float qp_h[BB_RTI_NV * BB_RTI_NV], qp_f[BB_RTI_NV], qp_a[BB_RTI_NCON * BB_RTI_NV];
    c_float qp_upper[BB_RTI_NV + BB_RTI_NCON], qp_lower[BB_RTI_NV + BB_RTI_NCON];
    c_float qp_x[BB_RTI_NV], qp_lam[BB_RTI_NV + BB_RTI_NCON];
    int qp_sense[BB_RTI_NV + BB_RTI_NCON];
#endif
} bb_rti;

/* sizeof(bb_rti), for a caller that allocates the context itself: zeroed, aligned for doubles
   and pointers, and never moved or copied once set up (it points into itself). */
size_t bb_rti_size(void);
/* Bind the caller's arrays, set up the QP solver's workspace (its only allocation; a context
   set up before is freed first) and reset. Returns 0, or -1 if the workspace could not be set up. */
int bb_rti_setup(bb_rti *c, const bb_rti_real *constants, bb_rti_real *state, int *flags);
/* Free the QP solver's workspace. */
void bb_rti_free(bb_rti *c);
/* Forget the plan and the integral state; the previous input is the trim input. */
void bb_rti_reset(bb_rti *c);
/* One period: the measured plant state x (BB_RTI_NX) and the reference preview
   (preview[k * BB_RTI_NR + i]: entry i at t + k dt, k = 0..BB_RTI_N) -> torques u (BB_RTI_NU).
   Returns the status bits. No allocation; bounded run time. */
int bb_rti_step(bb_rti *c, const bb_rti_real *x, const bb_rti_real *preview, bb_rti_real *u);

#endif
"""

_CORE_C = r"""/* The ballbot workbench's RTI step, condensed or sparse (see rti_core.h). */
#ifdef BB_RTI_TIMING
#define _POSIX_C_SOURCE 199309L
#include <time.h>
#endif
#include <math.h>
#include "rti_core.h"
#include "rti_generated.h"
#if BB_RTI_SPARSE
#include <stdlib.h>
#include "rti_sparse_tables.h"
#include "rti_riccati.h"
#if defined(_OPENMP) && BB_SP_THREADS > 1
#include <omp.h>
#define BB_SP_PARALLEL 1
#else
#define BB_SP_PARALLEL 0
#endif
#else
#include "auxiliary.h"
#include "daqp.h"
#include "utils.h"
#endif

#define NA BB_RTI_NA
#define NU BB_RTI_NU
#define PLANT_NX BB_RTI_NX
#define NZ BB_RTI_NZ
#define NV BB_RTI_NV
#define NCON BB_RTI_NCON
#define HORIZON BB_RTI_N
#define CONST(c, block) ((c)->constants + BB_RTI_C_##block)
#define STATE(c, block) ((c)->state + BB_RTI_S_##block)
#define SCALAR(c, name) (CONST(c, SCALARS)[BB_RTI_K_##name])

static double now(void)
{
#ifdef BB_RTI_TIMING
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
#else
    return 0.0;
#endif
}

size_t bb_rti_size(void)
{
    return sizeof(bb_rti);
}

#if !BB_RTI_SPARSE
int bb_rti_setup(bb_rti *c, const bb_rti_real *constants, bb_rti_real *state, int *flags)
{
    int i;
    bb_rti_free(c);
    c->constants = constants;
    c->state = state;
    c->flags = flags;
    for (i = 0; i < NV * NV; ++i) {
        c->qp_h[i] = (i % (NV + 1) == 0) ? 1.0 : 0.0;
    }
    for (i = 0; i < NV; ++i) {
        c->qp_f[i] = 0.0;
    }
    for (i = 0; i < NCON * NV; ++i) {
        c->qp_a[i] = 0.0;
    }
    for (i = 0; i < NV + NCON; ++i) {
        c->qp_upper[i] = 1.0;
        c->qp_lower[i] = -1.0;
        c->qp_sense[i] = 0;
    }
    c->qp.n = NV;
    c->qp.m = NV + NCON;
    c->qp.ms = NV;
    c->qp.H = c->qp_h;
    c->qp.f = c->qp_f;
    c->qp.A = c->qp_a;
    c->qp.bupper = c->qp_upper;
    c->qp.blower = c->qp_lower;
    c->qp.sense = c->qp_sense;
    c->ready = 0;
    c->work.settings = 0;
    if (setup_daqp(&c->qp, &c->work, 0) < 0) {
        return -1;
    }
    c->work.settings->iter_limit = BB_RTI_QP_ITERATIONS;
    c->ready = 1;
    c->result.x = c->qp_x;
    c->result.lam = c->qp_lam;
    bb_rti_reset(c);
    return 0;
}

void bb_rti_free(bb_rti *c)
{
    if (c->ready) {
        free_daqp_workspace(&c->work);
        free_daqp_ldp(&c->work);
        c->ready = 0;
    }
}

#endif

void bb_rti_reset(bb_rti *c)
{
    int i;
    for (i = 0; i < BB_RTI_N_FLAGS; ++i) {
        c->flags[i] = 0;
    }
    for (i = 0; i < NZ; ++i) {
        STATE(c, Z)[i] = 0.0;
    }
    for (i = 0; i < NU; ++i) {
        STATE(c, U_PREV)[i] = CONST(c, U_TRIM)[i];
    }
    STATE(c, TIMES)[0] = STATE(c, TIMES)[1] = 0.0;
}

typedef int (*generated)(const bb_rti_real **, bb_rti_real **, long long int *, bb_rti_real *, int);

static int call(bb_rti *c, generated f)
{
    return f(c->arg, c->res, c->iw, c->w, 0);
}

/* The end of an SQP iteration: a generated function's error, the answer's check code, or 0
   with the new plan taken into XT, UT. */
static int finish_iteration(bb_rti *c, int code)
{
    int i;
    if (code) {
        return BB_RTI_ERROR;
    }
    code = (int)c->STATUS[0];
    if (code) {
        return code;
    }
    for (i = 0; i < NU * HORIZON; ++i) {
        c->UT[i] = c->U_NEW[i];
    }
    for (i = 0; i < NA * (HORIZON + 1); ++i) {
        c->XT[i] = c->X_NEW[i];
    }
    return 0;
}

#if BB_RTI_SPARSE
/* The sparse step's QP solver: HPIPM on the stage-wise QP, posed as CasADi's HPIPM interface
   poses it (the rti_sparse back end's in-process path): every state and input bounded, the
   bounds clipped to +-BB_SP_INF, the Hessian and gradient halved (HPIPM's cost is
   x'Qx/2 + q'x with CasADi's H = 2Q), the dynamics offsets negated; the multipliers returned
   doubled, bound multipliers as upper minus lower. */
/* malloc of at least one byte (HPIPM reports 0 bytes for some records, and malloc(0) may
   return NULL). */
static void *allocate(size_t size)
{
    return malloc(size ? size : 1);
}

static void sparse_free(bb_rti *c)
{
    int i;
    for (i = 0; i < 7; ++i) {
        free(c->memory[i]);
        c->memory[i] = 0;
    }
}

int bb_rti_setup(bb_rti *c, const bb_rti_real *constants, bb_rti_real *state, int *flags)
{
    int i, k, mode;
    int iterations[2] = {BB_SP_FAST_ITERATIONS, BB_SP_CAREFUL_ITERATIONS}, cold = 0;
    const enum hpipm_mode modes[2] = {SPEED_ABS, BALANCE};
    bb_rti_free(c);
    c->constants = constants;
    c->state = state;
    c->flags = flags;
    for (k = 0; k <= HORIZON; ++k) {
        c->nx[k] = BB_SP_NS;
        c->nu[k] = k < HORIZON ? NU : 0;
        c->nbx[k] = BB_SP_NS;
        c->nbu[k] = c->nu[k];
        c->ng[k] = bb_sp_ng[k];
        c->ns[k] = 0;
    }
    for (i = 0; i < BB_SP_NS; ++i) {
        c->idxbx[i] = i;
    }
    for (i = 0; i < NU; ++i) {
        c->idxbu[i] = i;
    }
    c->memory[0] = allocate(d_ocp_qp_dim_memsize(HORIZON));
    if (!c->memory[0]) {
        return -1;
    }
    d_ocp_qp_dim_create(HORIZON, &c->dim, c->memory[0]);
    d_ocp_qp_dim_set_all(c->nx, c->nu, c->nbx, c->nbu, c->ng, c->ns, &c->dim);
    c->memory[1] = allocate(d_ocp_qp_memsize(&c->dim));
    c->memory[2] = allocate(d_ocp_qp_sol_memsize(&c->dim));
    if (!c->memory[1] || !c->memory[2]) {
        sparse_free(c);
        return -1;
    }
    d_ocp_qp_create(&c->dim, &c->qp, c->memory[1]);
    d_ocp_qp_sol_create(&c->dim, &c->sol, c->memory[2]);
    for (mode = 0; mode < 2; ++mode) {
        c->memory[3 + mode] = allocate(d_ocp_qp_ipm_arg_memsize(&c->dim));
        if (!c->memory[3 + mode]) {
            sparse_free(c);
            return -1;
        }
        d_ocp_qp_ipm_arg_create(&c->dim, &c->ipm_arg[mode], c->memory[3 + mode]);
        d_ocp_qp_ipm_arg_set_default(modes[mode], &c->ipm_arg[mode]);
        d_ocp_qp_ipm_arg_set_iter_max(&iterations[mode], &c->ipm_arg[mode]);
        d_ocp_qp_ipm_arg_set_warm_start(&cold, &c->ipm_arg[mode]);
        c->memory[5 + mode] = allocate(d_ocp_qp_ipm_ws_memsize(&c->dim, &c->ipm_arg[mode]));
        if (!c->memory[5 + mode]) {
            sparse_free(c);
            return -1;
        }
        d_ocp_qp_ipm_ws_create(&c->dim, &c->ipm_arg[mode], &c->ipm_ws[mode], c->memory[5 + mode]);
    }
    c->ready = 1;
    bb_rti_reset(c);
    return 0;
}

void bb_rti_free(bb_rti *c)
{
    if (c->ready) {
        sparse_free(c);
        c->ready = 0;
    }
}

/* The entry of a conic nonzero array at a table's position (-1: a structural zero). */
static double entry(const double *nonzeros, int at, double factor)
{
    return at < 0 ? 0.0 : factor * nonzeros[at];
}

/* Bounds clipped to +-BB_SP_INF, as the interface clips them (an infinite one among them). */
static double finite_lower(double v)
{
    return v < -BB_SP_INF ? -BB_SP_INF : v;
}

static double finite_upper(double v)
{
    return v > BB_SP_INF ? BB_SP_INF : v;
}

/* HPIPM's stage data from the prepared QP (with the initial state's bounds set). */
static void fill_qp(bb_rti *c)
{
    int i, k;
    for (k = 0; k <= HORIZON; ++k) {
        const int xcol = bb_sp_xcol[k], grow = bb_sp_grow[k], ng = bb_sp_ng[k], goff = bb_sp_goff[k];
        double *Q = c->sQ + k * BB_SP_NS * BB_SP_NS, *q = c->sq + k * BB_SP_NS;
        double *lbx = c->slbx + k * BB_SP_NS, *ubx = c->subx + k * BB_SP_NS;
        for (i = 0; i < BB_SP_NS * BB_SP_NS; ++i) {
            Q[i] = entry(c->QH, bb_sp_Q[k * BB_SP_NS * BB_SP_NS + i], 0.5);
        }
        for (i = 0; i < BB_SP_NS; ++i) {
            q[i] = 0.5 * c->QG[xcol + i];
            lbx[i] = finite_lower(c->QLBX[xcol + i]);
            ubx[i] = finite_upper(c->QUBX[xcol + i]);
        }
        d_ocp_qp_set_Q(k, Q, &c->qp);
        d_ocp_qp_set_q(k, q, &c->qp);
        d_ocp_qp_set_idxbx(k, c->idxbx, &c->qp);
        d_ocp_qp_set_lbx(k, lbx, &c->qp);
        d_ocp_qp_set_ubx(k, ubx, &c->qp);
        if (ng) {
            double *C = c->sC + goff * BB_SP_NS, *lg = c->slg + goff, *ug = c->sug + goff;
            for (i = 0; i < ng * BB_SP_NS; ++i) {
                C[i] = entry(c->QA, bb_sp_C[goff * BB_SP_NS + i], 1.0);
            }
            for (i = 0; i < ng; ++i) {
                lg[i] = finite_lower(c->QLBA[grow + i]);
                ug[i] = finite_upper(c->QUBA[grow + i]);
            }
            d_ocp_qp_set_C(k, C, &c->qp);
            d_ocp_qp_set_lg(k, lg, &c->qp);
            d_ocp_qp_set_ug(k, ug, &c->qp);
            if (k < HORIZON) {
                double *D = c->sD + goff * NU;
                for (i = 0; i < ng * NU; ++i) {
                    D[i] = entry(c->QA, bb_sp_D[goff * NU + i], 1.0);
                }
                d_ocp_qp_set_D(k, D, &c->qp);
            }
        }
        if (k < HORIZON) {
            const int ucol = bb_sp_ucol[k], drow = bb_sp_drow[k];
            double *A = c->sA + k * BB_SP_NS * BB_SP_NS, *B = c->sB + k * BB_SP_NS * NU;
            double *b = c->sb + k * BB_SP_NS, *R = c->sR + k * NU * NU, *S = c->sS + k * NU * BB_SP_NS;
            double *r = c->sr + k * NU, *lbu = c->slbu + k * NU, *ubu = c->subu + k * NU;
            /* The next state's block of the dynamics rows is -I (checked when the tables are
               made), so A, B and b need no scaling. */
            for (i = 0; i < BB_SP_NS * BB_SP_NS; ++i) {
                A[i] = entry(c->QA, bb_sp_A[k * BB_SP_NS * BB_SP_NS + i], 1.0);
            }
            for (i = 0; i < BB_SP_NS * NU; ++i) {
                B[i] = entry(c->QA, bb_sp_B[k * BB_SP_NS * NU + i], 1.0);
            }
            for (i = 0; i < BB_SP_NS; ++i) {
                b[i] = -c->QLBA[drow + i];
            }
            for (i = 0; i < NU * NU; ++i) {
                R[i] = entry(c->QH, bb_sp_R[k * NU * NU + i], 0.5);
            }
            for (i = 0; i < NU * BB_SP_NS; ++i) {
                S[i] = entry(c->QH, bb_sp_S[k * NU * BB_SP_NS + i], 0.5);
            }
            for (i = 0; i < NU; ++i) {
                r[i] = 0.5 * c->QG[ucol + i];
                lbu[i] = finite_lower(c->QLBX[ucol + i]);
                ubu[i] = finite_upper(c->QUBX[ucol + i]);
            }
            d_ocp_qp_set_A(k, A, &c->qp);
            d_ocp_qp_set_B(k, B, &c->qp);
            d_ocp_qp_set_b(k, b, &c->qp);
            d_ocp_qp_set_R(k, R, &c->qp);
            d_ocp_qp_set_S(k, S, &c->qp);
            d_ocp_qp_set_r(k, r, &c->qp);
            d_ocp_qp_set_idxbu(k, c->idxbu, &c->qp);
            d_ocp_qp_set_lbu(k, lbu, &c->qp);
            d_ocp_qp_set_ubu(k, ubu, &c->qp);
        }
    }
}

/* bb_sparse_post on the answer in QW, QLAM_A, QLAM_X (multipliers completed, KKT check, new
   plan). */
static int check(bb_rti *c)
{
    c->arg[0] = c->QH; c->arg[1] = c->QG; c->arg[2] = c->QA; c->arg[3] = c->QLBA;
    c->arg[4] = c->QUBA; c->arg[5] = c->QLBX; c->arg[6] = c->QUBX; c->arg[7] = c->XT;
    c->arg[8] = c->UT; c->arg[9] = c->QW; c->arg[10] = c->QLAM_A; c->arg[11] = c->QLAM_X;
    c->res[0] = c->X_NEW; c->res[1] = c->U_NEW; c->res[2] = c->STATUS; c->res[3] = 0; c->res[4] = 0;
    return call(c, bb_sparse_post);
}

/* The Riccati shortcut (rti_riccati.c): the QP without its inequalities, then the check. */
static int shortcut_and_check(bb_rti *c)
{
    c->arg[0] = c->QH; c->arg[1] = c->QG; c->arg[2] = c->QA; c->arg[3] = c->QLBA;
    c->arg[4] = c->QLBX;
    c->res[0] = c->QW; c->res[1] = c->QLAM_A; c->res[2] = c->QLAM_X;
    if (call(c, bb_sparse_riccati)) {
        return BB_RTI_ERROR;
    }
    return check(c);
}

/* Solve the filled QP in mode 0 (fast) or 1 (careful); the answer and its multipliers in the
   conic form, then the check. */
static int solve_and_check(bb_rti *c, int mode)
{
    int i, k;
    d_ocp_qp_ipm_solve(&c->qp, &c->sol, &c->ipm_arg[mode], &c->ipm_ws[mode]);
    for (k = 0; k <= HORIZON; ++k) {
        const int xcol = bb_sp_xcol[k], nbu = c->nbu[k], ng = bb_sp_ng[k], grow = bb_sp_grow[k];
        d_ocp_qp_sol_get_x(k, &c->sol, c->QW + xcol);
        d_ocp_qp_sol_get_lam_lb(k, &c->sol, c->lam_lb);
        d_ocp_qp_sol_get_lam_ub(k, &c->sol, c->lam_ub);
        for (i = 0; i < BB_SP_NS; ++i) {
            c->QLAM_X[xcol + i] = (c->lam_ub[nbu + i] - c->lam_lb[nbu + i]) * 2;
        }
        if (k < HORIZON) {
            d_ocp_qp_sol_get_u(k, &c->sol, c->QW + bb_sp_ucol[k]);
            for (i = 0; i < nbu; ++i) {
                c->QLAM_X[bb_sp_ucol[k] + i] = (c->lam_ub[i] - c->lam_lb[i]) * 2;
            }
            d_ocp_qp_sol_get_pi(k, &c->sol, c->pi);
            for (i = 0; i < BB_SP_NS; ++i) {
                c->QLAM_A[bb_sp_drow[k] + i] = c->pi[i] * 2;
            }
        }
        if (ng) {
            d_ocp_qp_sol_get_lam_lg(k, &c->sol, c->lam_lg);
            d_ocp_qp_sol_get_lam_ug(k, &c->sol, c->lam_ug);
            for (i = 0; i < ng; ++i) {
                c->QLAM_A[grow + i] = (c->lam_ug[i] - c->lam_lg[i]) * 2;
            }
        }
    }
    return check(c);
}

/* Every stage's linearization along the plan XT, UT into LXN, LA, LB (on BB_SP_THREADS threads
   when built with OpenMP: the stages are independent, and each thread has its own work); 0, or 1
   if a stage's function reported an error. */
static int linearize(bb_rti *c)
{
    int k, failed = 0;
#if BB_SP_PARALLEL
#pragma omp parallel for num_threads(BB_SP_THREADS) schedule(static) reduction(|:failed)
#endif
    for (k = 0; k < HORIZON; ++k) {
#if BB_SP_PARALLEL
        const int t = omp_get_thread_num();
#else
        const int t = 0;
#endif
        const double *arg[BB_SP_LIN_SZ_ARG];
        double *res[BB_SP_LIN_SZ_RES];
        arg[0] = c->XT + k * NA; arg[1] = c->UT + k * NU; arg[2] = CONST(c, P);
        arg[3] = c->preview + k * BB_RTI_NR;
        res[0] = c->LXN + k * BB_SP_LIN_NNZ_X; res[1] = c->LA + k * BB_SP_LIN_NNZ_A;
        res[2] = c->LB + k * BB_SP_LIN_NNZ_B;
        failed |= bb_sparse_stage(arg, res, c->lin_iw[t], c->lin_w[t], 0) != 0;
    }
    return failed;
}

/* One SQP iteration on the plan XT, UT: 0 and the new plan in XT, UT, or the failure code. */
static int iterate(bb_rti *c)
{
    int i, code;
    double start = now(), middle;
    const bb_rti_real *limits = CONST(c, LIMITS);
    /* The sparse preparation's limits: torque, tilt, tilt penalty, slack bound (no rate step). */
    c->limits[0] = limits[0]; c->limits[1] = limits[1];
    c->limits[2] = limits[3]; c->limits[3] = limits[4];
    code = linearize(c);
    c->arg[0] = c->LXN; c->arg[1] = c->LA; c->arg[2] = c->LB;
    c->arg[3] = c->XT; c->arg[4] = c->UT; c->arg[5] = CONST(c, P); c->arg[6] = c->preview;
    c->arg[7] = c->XR; c->arg[8] = c->P; c->arg[9] = CONST(c, Q); c->arg[10] = CONST(c, R);
    c->arg[11] = CONST(c, U_TRIM); c->arg[12] = c->limits; c->arg[13] = CONST(c, SPEED_GAIN);
    c->arg[14] = CONST(c, BOUND);
    c->res[0] = c->QH; c->res[1] = c->QG; c->res[2] = c->QA; c->res[3] = c->QLBA;
    c->res[4] = c->QUBA; c->res[5] = c->QLBX; c->res[6] = c->QUBX;
    if (!code) {
        code = call(c, bb_sparse_fill);
    }
    middle = now();
    STATE(c, TIMES)[0] += middle - start;
    if (code) {
        return BB_RTI_ERROR;
    }
    /* The initial state's bounds: the measured state's offset from the plan's. */
    for (i = 0; i < NA; ++i) {
        c->QLBX[i] = c->QUBX[i] = c->xhat[i] - c->XT[i];
    }
    /* No inequality active: the Riccati answer passes the check, and HPIPM is not needed. */
    code = shortcut_and_check(c);
    if (!code && c->STATUS[0] == 0) {
        c->flags[BB_RTI_F_RICCATI_ANSWERS] += 1;
    } else {
        fill_qp(c);
        code = solve_and_check(c, 0);
        if (!code && c->STATUS[0] >= 1 && c->STATUS[0] <= 4) {
            /* the fast answer failed its check: once more in HPIPM's careful mode */
            code = solve_and_check(c, 1);
        }
    }
    STATE(c, TIMES)[1] += now() - middle;
    return finish_iteration(c, code);
}

#else
/* The QP of the prepared data for the measured state, solved by DAQP (posed as CasADi's daqp
   plugin poses it: the variables' bounds first, equal bounds fixed). */
static void solve_qp(bb_rti *c)
{
    int i, j;
    for (i = 0; i < NV * NV; ++i) {
        c->qp_h[i] = c->H[i];
    }
    for (i = 0; i < NV; ++i) {
        c->qp_f[i] = c->G[i];
        c->qp_lower[i] = c->LBX[i];
        c->qp_upper[i] = c->UBX[i];
        c->qp_sense[i] = c->LBX[i] == c->UBX[i] ? 5 : 0;
    }
    for (i = 0; i < NCON; ++i) {
        for (j = 0; j < NV; ++j) {
            c->qp_a[i * NV + j] = c->A[j * NCON + i];
        }
        c->qp_lower[NV + i] = c->LBA[i];
        c->qp_upper[NV + i] = c->UBA[i];
        c->qp_sense[NV + i] = c->LBA[i] == c->UBA[i] ? 5 : 0;
    }
    /* What CasADi's plugin does with a fresh workspace per solve (setup_daqp, then solve),
       without allocating: an empty working set, the LDP formed anew from all the data, the
       equality rows activated. */
    reset_daqp_workspace(&c->work);
    if (update_ldp(UPDATE_Rinv + UPDATE_M + UPDATE_v + UPDATE_d + UPDATE_sense, &c->work) < 0
        || activate_constraints(&c->work) < 0) {
        for (i = 0; i < NV; ++i) {
            c->qp_x[i] = NAN;
        }
        return;
    }
    daqp_solve(&c->result, &c->work);
}

/* One SQP iteration on the plan XT, UT: 0 and the new plan in XT, UT, or the failure code. */
static int iterate(bb_rti *c)
{
    int code;
    double start = now(), middle;
    c->arg[0] = c->XT; c->arg[1] = c->UT; c->arg[2] = CONST(c, P); c->arg[3] = c->preview;
    c->arg[4] = c->XR; c->arg[5] = c->P; c->arg[6] = STATE(c, U_PREV); c->arg[7] = CONST(c, Q);
    c->arg[8] = CONST(c, R); c->arg[9] = CONST(c, U_TRIM); c->arg[10] = CONST(c, LIMITS);
    c->arg[11] = CONST(c, SPEED_GAIN); c->arg[12] = CONST(c, BOUND);
    c->res[0] = c->H; c->res[1] = c->G0; c->res[2] = c->GD; c->res[3] = c->A; c->res[4] = c->LBA0;
    c->res[5] = c->UBA0; c->res[6] = c->LD; c->res[7] = c->LBX; c->res[8] = c->UBX;
    c->res[9] = c->XC; c->res[10] = c->PHI; c->res[11] = c->GAMMA;
    code = call(c, bb_rti_prepare);
    middle = now();
    STATE(c, TIMES)[0] += middle - start;
    if (code) {
        return BB_RTI_ERROR;
    }
    c->arg[0] = c->G0; c->arg[1] = c->GD; c->arg[2] = c->LBA0; c->arg[3] = c->UBA0;
    c->arg[4] = c->LD; c->arg[5] = c->XT; c->arg[6] = c->xhat;
    c->res[0] = c->G; c->res[1] = c->LBA; c->res[2] = c->UBA;
    code = call(c, bb_rti_qp_data);
    if (!code) {
        solve_qp(c);
        c->arg[0] = c->H; c->arg[1] = c->G; c->arg[2] = c->A; c->arg[3] = c->LBA;
        c->arg[4] = c->UBA; c->arg[5] = c->LBX; c->arg[6] = c->UBX; c->arg[7] = c->XC;
        c->arg[8] = c->PHI; c->arg[9] = c->GAMMA; c->arg[10] = c->XT; c->arg[11] = c->UT;
        c->arg[12] = c->xhat; c->arg[13] = c->qp_x; c->arg[14] = c->qp_lam + NV;
        c->arg[15] = c->qp_lam;
        c->res[0] = c->U_NEW; c->res[1] = c->X_NEW; c->res[2] = c->STATUS;
        code = call(c, bb_rti_post);
    }
    STATE(c, TIMES)[1] += now() - middle;
    return finish_iteration(c, code);
}

#endif

static bb_rti_real clip(bb_rti_real v, bb_rti_real limit)
{
    return v > limit ? limit : (v < -limit ? -limit : v);
}

/* The plan shifted by one step; the appended input is the terminal LQR's (clipped). */
static void shift(const bb_rti *c, bb_rti_real *Xs, bb_rti_real *Us)
{
    int i, j, k;
    const bb_rti_real limit = SCALAR(c, U_LIMIT);
    for (k = 0; k < HORIZON; ++k) {
        for (i = 0; i < NA; ++i) {
            Xs[k * NA + i] = Xs[(k + 1) * NA + i];
        }
    }
    for (k = 0; k + 1 < HORIZON; ++k) {
        for (i = 0; i < NU; ++i) {
            Us[k * NU + i] = Us[(k + 1) * NU + i];
        }
    }
    for (i = 0; i < NU; ++i) {
        bb_rti_real acc = 0.0;
        for (j = 0; j < NA; ++j) {
            acc += c->K[j * NU + i] * (Xs[HORIZON * NA + j] - c->XR[HORIZON * NA + j]);
        }
        Us[(HORIZON - 1) * NU + i] = clip(CONST(c, U_TRIM)[i] - acc, limit);
    }
}

int bb_rti_step(bb_rti *c, const bb_rti_real *x, const bb_rti_real *preview, bb_rti_real *u)
{
    bb_rti_real *X = STATE(c, X), *U = STATE(c, U), *Z = STATE(c, Z), *u_prev = STATE(c, U_PREV);
    const bb_rti_real limit = SCALAR(c, U_LIMIT), dt = SCALAR(c, DT), settled = SCALAR(c, SETTLED);
    const int sqp = (int)SCALAR(c, SQP_ITERATIONS);
    int *flags = c->flags;
    int i, j, k, round, rounds, code = 0, status = 0, solved, iterations;
#if BB_RTI_SINGLE
    bb_rti_real previous = INFINITY;  /* the last round's change of the planned inputs */
#endif
    STATE(c, TIMES)[0] = STATE(c, TIMES)[1] = 0.0;
    flags[BB_RTI_F_RICCATI_ANSWERS] = 0;
    if (!c->ready) {
        /* no QP workspace: the LQR fallback, as for a failed QP */
        code = BB_RTI_ERROR;
    }
    for (i = 0; i < (HORIZON + 1) * BB_RTI_NR; ++i) {
        c->preview[i] = preview[i];
    }
    for (i = 0; i < PLANT_NX; ++i) {
        c->xhat[i] = x[i];
    }
    for (i = 0; i < NZ; ++i) {
        c->xhat[PLANT_NX + i] = Z[i];
    }
    {
        const bb_rti_real yaw = BB_RTI_HEADING >= 0 ? x[BB_RTI_HEADING >= 0 ? BB_RTI_HEADING : 0] : 0.0;
        c->arg[0] = &yaw; c->arg[1] = c->preview; c->arg[2] = CONST(c, TRIM_X);
        c->arg[3] = CONST(c, S); c->arg[4] = CONST(c, K);
        c->res[0] = c->XR; c->res[1] = c->P; c->res[2] = c->K;
        if (call(c, bb_rti_frame)) {
            code = BB_RTI_ERROR;
        }
    }
    if (!flags[BB_RTI_F_HAVE_PLAN]) {
        /* a cold start: the measured state, then the reference, at the trim input */
        for (i = 0; i < NA * (HORIZON + 1); ++i) {
            X[i] = c->XR[i];
        }
        for (i = 0; i < NA; ++i) {
            X[i] = c->xhat[i];
        }
        for (k = 0; k < HORIZON; ++k) {
            for (i = 0; i < NU; ++i) {
                U[k * NU + i] = CONST(c, U_TRIM)[i];
            }
        }
    }
    rounds = flags[BB_RTI_F_HAVE_PLAN] ? 1 : (int)SCALAR(c, COLD_ITERATIONS);
    for (i = 0; i < NA * (HORIZON + 1); ++i) {
        c->XT[i] = X[i];
    }
    for (i = 0; i < NU * HORIZON; ++i) {
        c->UT[i] = U[i];
    }
    iterations = 0;
    solved = code == 0;
    for (round = 0; round < rounds && solved; ++round) {
        bb_rti_real change = 0.0;
        for (i = 0; i < NU * HORIZON; ++i) {
            c->start_u[i] = c->UT[i];
        }
        for (i = 0; i < NA * (HORIZON + 1); ++i) {
            c->start_x[i] = c->XT[i];
        }
        for (j = 0; j < sqp && solved; ++j) {
            code = iterate(c);
            solved = code == 0;
        }
        if (!solved) {
            break;
        }
        iterations += sqp;  /* counted per completed round, as the Python controller counts */
        if (rounds == 1) {
            break;
        }
        for (i = 0; i < NU * HORIZON; ++i) {
            const bb_rti_real d = fabs(c->UT[i] - c->start_u[i]);
            change = d > change ? d : change;
        }
        if (change <= settled) {
            break;
        }
#if BB_RTI_SINGLE
        /* In float the iteration can reach its rounding floor above the settle threshold, and a
           mode the full-step iteration does not damp then grows from that floor (3x per round
           on the 3-D model's symmetric tilt): at the first round that moves the plan more than
           the round before it, keep the plan from before that round and stop. Double settles
           long before its rounding matters. */
        if (change > previous) {
            for (i = 0; i < NU * HORIZON; ++i) {
                c->UT[i] = c->start_u[i];
            }
            for (i = 0; i < NA * (HORIZON + 1); ++i) {
                c->XT[i] = c->start_x[i];
            }
            break;
        }
        previous = change;
#endif
    }
    flags[BB_RTI_F_QP_STATUS] = solved ? 0 : code;
    flags[BB_RTI_F_ITERATIONS] = iterations;
    flags[BB_RTI_F_FALLBACK] = 0;
    if (solved) {
        for (i = 0; i < NU; ++i) {
            u[i] = c->UT[i];
        }
        shift(c, c->XT, c->UT);
        for (i = 0; i < NA * (HORIZON + 1); ++i) {
            X[i] = c->XT[i];
        }
        for (i = 0; i < NU * HORIZON; ++i) {
            U[i] = c->UT[i];
        }
        flags[BB_RTI_F_HAVE_PLAN] = 1;
        flags[BB_RTI_F_PLAN_LEFT] = HORIZON - 1;
    } else {
        status |= BB_RTI_QP_FAILED;
        if (flags[BB_RTI_F_PLAN_LEFT] > 0) {
            /* the previous plan, shifted once per failed step, is still a feasible sequence */
            for (i = 0; i < NU; ++i) {
                u[i] = U[i];
            }
            shift(c, X, U);
            flags[BB_RTI_F_PLAN_LEFT] -= 1;
            flags[BB_RTI_F_FALLBACK] = 1;
            status |= BB_RTI_FALLBACK_SHIFTED_PLAN;
        } else {
            for (i = 0; i < NU; ++i) {
                bb_rti_real acc = 0.0;
                for (j = 0; j < NA; ++j) {
                    acc += c->K[j * NU + i] * (c->xhat[j] - c->XR[j]);
                }
                u[i] = CONST(c, U_TRIM)[i] - acc;
            }
            flags[BB_RTI_F_HAVE_PLAN] = 0;
            flags[BB_RTI_F_FALLBACK] = 2;
            status |= BB_RTI_FALLBACK_LQR;
        }
    }
    for (i = 0; i < NU; ++i) {
        bb_rti_real v = isnan(u[i]) ? 0.0 : u[i];
        if (v > limit || v < -limit) {
            v = v > limit ? limit : -limit;
            status |= BB_RTI_SATURATED;
        }
        u[i] = v;
        u_prev[i] = v;
    }
    for (i = 0; i < NZ; ++i) {
        bb_rti_real acc = 0.0;
        for (j = 0; j < PLANT_NX; ++j) {
            acc += CONST(c, C_INT)[j * NZ + i] * (x[j] - c->XR[j]);
        }
        Z[i] += dt * acc;
    }
    return status;
}
"""
