"""The sparse step's shortcut: the stage-wise QP without its inequalities, by one Riccati recursion.

A strictly convex QP whose equality-constrained minimizer satisfies every inequality is solved
by that minimizer, exactly. For the real-time iteration's QP (:mod:`workbench.control.mpc.ocp_qp`)
the equality-constrained problem keeps the dynamics and the initial state, with the exact-penalty
slack held at its lower bound σ = 0 (then σ_k = 0 at every stage, since σ_{k+1} = σ_k): a
linear-quadratic problem in (δx, δu) that one backward Riccati recursion and one forward roll-out
solve in O(N) — tens of microseconds where an interior-point solve takes a millisecond. When no
bound is active (a robot in normal operation), the sparse step's answer check
(``bb_sparse_post``, :mod:`workbench.control.mpc.sparse_step`) accepts it; otherwise HPIPM solves
the QP as before.

Its multipliers: every inequality's is 0 but that of σ₀'s lower bound, which is −(∂J/∂σ₀) = −ρ
(CasADi's sign: negative on an active lower bound). The dynamics rows' and the fixed initial
state's are left to ``bb_sparse_post``, which recovers them by its backward recursion, as it
does for HPIPM's answer. A Riccati matrix R + BᵀPB that is not positive definite (or a NaN in the
data the recursion reads) gives a NaN answer, which the check rejects. The inequalities' data it
does not read at all; a NaN there fails the check, which counts a NaN as a violation.

The function is C in CasADi's external-function convention, so the same source serves the
compiled whole step (which calls it directly) and the Python sequence (through
``casadi.external``): both compute the same bits. It reads the QP's stage blocks through the
tables of :mod:`workbench.control.mpc.sparse_tables`. Every product accumulates in one fixed
order with the loop over independent outputs innermost, so a vectorizing build (``-O3
-march=native``, without contraction) rounds exactly as a portable ``-O2`` one.
"""

from __future__ import annotations

import casadi as ca

from workbench.control.mpc.ocp_qp import OcpQpLayout
from workbench.control.mpc.sparse_tables import stage_tables
from workbench.numerics.jit import compile_shared_library
from workbench.numerics.memo import Memo

__all__ = ["RICCATI_NAME", "riccati_work", "riccati_c_files", "riccati_function"]

RICCATI_NAME = "bb_sparse_riccati"
_FUNCTIONS = Memo("Riccati shortcuts")


def riccati_work(layout: OcpQpLayout) -> int:
    """Doubles of work memory the shortcut needs (CasADi's ``sz_w``)."""
    n, nu, N = layout.n, layout.nu, layout.N
    # K and k of every stage; P, p, PA, PB, t, Re, Ge, ge, Pn, A, Aᵀ, B, Bᵀ, Geᵀ, x, x_next.
    return N * nu * (n + 1) + 5 * n * n + 5 * n * nu + nu * nu + nu + 4 * n


def _sparsity_array(name: str, sparsity: ca.Sparsity) -> str:
    values = ",".join(str(int(v)) for v in sparsity.compress())
    return f"static const casadi_int {name}[{len(sparsity.compress())}] = {{{values}}};\n"


def riccati_c_files(layout: OcpQpLayout) -> dict[str, str]:
    """``rti_riccati.h`` and ``rti_riccati.c`` of ``layout``'s shortcut (they include
    ``rti_sparse_tables.h``, which :func:`~workbench.control.mpc.sparse_tables.stage_tables`
    writes)."""
    L = layout
    defines = {"BB_RIC_NX": L.n, "BB_RIC_NU": L.nu, "BB_RIC_N": L.N, "BB_RIC_NS": L.nx[0],
               "BB_RIC_NV": L.n_var, "BB_RIC_NCON": L.n_con, "BB_RIC_SZ_W": riccati_work(L)}
    header = (_HEADER.replace("@NAME@", RICCATI_NAME)
              .replace("@DEFINES@", "\n".join(f"#define {k} {v}" for k, v in defines.items())))
    vector = ca.Sparsity.dense
    sparsities = "".join([
        _sparsity_array("bb_ric_sp_h", L.h_sparsity), _sparsity_array("bb_ric_sp_v", vector(L.n_var)),
        _sparsity_array("bb_ric_sp_a", L.a_sparsity), _sparsity_array("bb_ric_sp_c", vector(L.n_con)),
    ])
    source = _SOURCE.replace("@NAME@", RICCATI_NAME).replace("@SPARSITIES@", sparsities)
    return {"rti_riccati.h": header, "rti_riccati.c": source}


def riccati_function(layout: OcpQpLayout) -> ca.Function:
    """The shortcut as a CasADi Function, (h, g, a, lba, lbx) -> (w, lam_a, lam_x), compiled on
    first use per layout (memoized; needs a C compiler).

    ``lbx`` holds the fixed initial state δx₀ = lbx at its columns; the other inputs are the QP
    data of :data:`~workbench.control.mpc.sparse_step.QP_DATA` (``uba`` and ``ubx`` are not
    read: the inequalities are left to the answer's check).

    Raises
    ------
    RuntimeError
        No C compiler, or the build failed.
    """
    def build() -> ca.Function:
        tables, _ = stage_tables(layout)
        files = {**riccati_c_files(layout), "rti_sparse_tables.h": tables}
        path = compile_shared_library("sparse_riccati", files,
                                      flags=("-Wall", "-Wextra", "-Werror", "-std=c99"))
        return ca.external(RICCATI_NAME, path)

    key = (layout.N, layout.n, layout.nu, layout.tilt_indices, layout.env_rows.shape[1])
    return _FUNCTIONS.get(key, build)


_HEADER = r"""/* The sparse RTI step's Riccati shortcut (generated sizes; see rti_riccati.c). */
#ifndef BB_RTI_RICCATI_H
#define BB_RTI_RICCATI_H

@DEFINES@

#ifndef casadi_int
#define casadi_int long long int
#endif

/* (h, g, a, lba, lbx) -> (w, lam_a, lam_x), CasADi's calling convention; returns 0. */
int @NAME@(const double **arg, double **res, casadi_int *iw, double *w, int mem);
casadi_int @NAME@_n_in(void);
casadi_int @NAME@_n_out(void);
const casadi_int *@NAME@_sparsity_in(casadi_int i);
const casadi_int *@NAME@_sparsity_out(casadi_int i);
int @NAME@_work(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w);

#endif
"""

_SOURCE = r"""/* The stage-wise QP without its inequalities (the slack held at 0), by one Riccati recursion:
   the answer and the multipliers the answer check needs (see riccati_c.py). Cost 1/2 w'Hw + g'w
   in CasADi's conic form; stage k's dynamics rows read A_k dx_k + B_k du_k - dx_{k+1} = lba. */
#include <math.h>
#include "rti_riccati.h"
#include "rti_sparse_tables.h"

#define RX BB_RIC_NX
#define RU BB_RIC_NU
#define RN BB_RIC_N
#define RS BB_RIC_NS

@SPARSITIES@
/* A nonzero of a QP matrix at a table's position (-1: a structural zero). */
static double at(const double *nonzeros, int position)
{
    return position < 0 ? 0.0 : nonzeros[position];
}

/* C (m x n) += A (m x k) B (k x n), column-major, no two of them overlapping. The row loop is
   innermost: its outputs are independent, so vectorizing it keeps every sum's order (and inlined
   with the sizes known, -O3 keeps the columns in registers: 3x faster than -O2 here). */
static inline void gemm(int m, int n, int k, const double *restrict A, const double *restrict B,
                        double *restrict C)
{
    int i, j, l;
    for (j = 0; j < n; ++j) {
        for (l = 0; l < k; ++l) {
            const double s = B[l + j * k];
            for (i = 0; i < m; ++i) {
                C[i + j * m] += A[i + l * m] * s;
            }
        }
    }
}

static void transpose(int m, int n, const double *A, double *T)
{
    int i, j;
    for (j = 0; j < n; ++j) {
        for (i = 0; i < m; ++i) {
            T[j + i * n] = A[i + j * m];
        }
    }
}

/* Stage k's A_k (RX x RX), B_k (RX x RU) and offset b_k = -lba of its dynamics rows. */
static void dynamics(int k, const double *a, const double *lba, double *A, double *B, double *b)
{
    int i, j;
    for (j = 0; j < RX; ++j) {
        for (i = 0; i < RX; ++i) {
            A[i + j * RX] = at(a, bb_sp_A[k * RS * RS + j * RS + i]);
        }
    }
    for (j = 0; j < RU; ++j) {
        for (i = 0; i < RX; ++i) {
            B[i + j * RX] = at(a, bb_sp_B[k * RS * RU + j * RS + i]);
        }
    }
    for (i = 0; i < RX; ++i) {
        b[i] = -lba[bb_sp_drow[k] + i];
    }
}

/* L D L' of the symmetric RU x RU matrix M in place (L below the diagonal, D on it);
   0 unless a pivot is not positive (or not a number). */
static int factor(double *M)
{
    int i, j, l;
    for (j = 0; j < RU; ++j) {
        double d = M[j + j * RU];
        for (l = 0; l < j; ++l) {
            d -= M[j + l * RU] * M[j + l * RU] * M[l + l * RU];
        }
        if (!(d > 0.0)) {
            return 1;
        }
        M[j + j * RU] = d;
        for (i = j + 1; i < RU; ++i) {
            double v = M[i + j * RU];
            for (l = 0; l < j; ++l) {
                v -= M[i + l * RU] * M[j + l * RU] * M[l + l * RU];
            }
            M[i + j * RU] = v / d;
        }
    }
    return 0;
}

/* x <- -M^{-1} x for M factored by factor(). */
static void solve_negated(const double *M, double *x)
{
    int i, l;
    for (i = 0; i < RU; ++i) {
        for (l = 0; l < i; ++l) {
            x[i] -= M[i + l * RU] * x[l];
        }
    }
    for (i = 0; i < RU; ++i) {
        x[i] /= M[i + i * RU];
    }
    for (i = RU - 1; i >= 0; --i) {
        for (l = i + 1; l < RU; ++l) {
            x[i] -= M[l + i * RU] * x[l];
        }
    }
    for (i = 0; i < RU; ++i) {
        x[i] = -x[i];
    }
}

int @NAME@(const double **arg, double **res, casadi_int *iw, double *w, int mem)
{
    const double *h = arg[0], *g = arg[1], *a = arg[2], *lba = arg[3], *lbx = arg[4];
    double *x_out = res[0], *lam_a = res[1], *lam_x = res[2];
    double *K = w, *kk = K + RN * RU * RX, *P = kk + RN * RU, *p = P + RX * RX, *PA = p + RX;
    double *PB = PA + RX * RX, *t = PB + RX * RU, *Re = t + RX, *Ge = Re + RU * RU, *ge = Ge + RU * RX;
    double *Pn = ge + RU, *A = Pn + RX * RX, *AT = A + RX * RX, *B = AT + RX * RX, *BT = B + RX * RU;
    double *GeT = BT + RU * RX, *x = GeT + RX * RU, *xn = x + RX;
    int i, j, k, failed = 0;
    (void)iw;
    (void)mem;
    if (!x_out) {
        /* no answer wanted: the multipliers are all 0 but sigma_0's, which needs none */
        for (i = 0; lam_x && i < BB_RIC_NV; ++i) {
            lam_x[i] = 0.0;
        }
        for (i = 0; lam_a && i < BB_RIC_NCON; ++i) {
            lam_a[i] = 0.0;
        }
        if (lam_x && g) {
            lam_x[bb_sp_xcol[0] + RX] = -g[bb_sp_xcol[0] + RX];
        }
        return 0;
    }
    /* The inputs CasADi passes as null are all zeros: none of them may be here (the Hessian,
       the dynamics, the initial state); a null lba (no offsets) or g would be rare, so the
       shortcut declines them by a NaN answer. */
    if (!h || !g || !a || !lba || !lbx) {
        failed = 1;
    }
    /* Backward: the cost-to-go 1/2 x'P x + p'x of stage k + 1, from P_N = H_N, p_N = g_N. */
    for (j = 0; j < RX && !failed; ++j) {
        for (i = 0; i < RX; ++i) {
            P[i + j * RX] = at(h, bb_sp_Q[RN * RS * RS + j * RS + i]);
        }
        p[j] = g[bb_sp_xcol[RN] + j];
    }
    for (k = RN - 1; k >= 0 && !failed; --k) {
        double *Kk = K + k * RU * RX, *kk_k = kk + k * RU;
        dynamics(k, a, lba, A, B, xn);  /* xn: b_k */
        for (i = 0; i < RX; ++i) {
            t[i] = p[i];
        }
        gemm(RX, 1, RX, P, xn, t);                      /* t = P b + p */
        for (i = 0; i < RX * RX; ++i) {
            PA[i] = 0.0;
        }
        for (i = 0; i < RX * RU; ++i) {
            PB[i] = 0.0;
        }
        gemm(RX, RX, RX, P, A, PA);
        gemm(RX, RU, RX, P, B, PB);
        transpose(RX, RU, B, BT);
        for (j = 0; j < RU; ++j) {
            for (i = 0; i < RU; ++i) {
                Re[i + j * RU] = at(h, bb_sp_R[k * RU * RU + j * RU + i]);
            }
            ge[j] = g[bb_sp_ucol[k] + j];
        }
        for (j = 0; j < RX; ++j) {
            for (i = 0; i < RU; ++i) {
                Ge[i + j * RU] = at(h, bb_sp_S[k * RU * RS + j * RU + i]);
            }
        }
        gemm(RU, RU, RX, BT, PB, Re);                   /* Re = R + B'PB */
        gemm(RU, RX, RX, BT, PA, Ge);                   /* Ge = S + B'PA */
        gemm(RU, 1, RX, BT, t, ge);                     /* ge = r + B't */
        if (factor(Re)) {
            failed = 1;
            break;
        }
        for (j = 0; j < RX; ++j) {                      /* K = -Re^{-1} Ge, k = -Re^{-1} ge */
            for (i = 0; i < RU; ++i) {
                Kk[i + j * RU] = Ge[i + j * RU];
            }
            solve_negated(Re, Kk + j * RU);
        }
        for (i = 0; i < RU; ++i) {
            kk_k[i] = ge[i];
        }
        solve_negated(Re, kk_k);
        /* P_k = Q + A'PA + Ge'K, p_k = q + A't + Ge'k */
        for (j = 0; j < RX; ++j) {
            for (i = 0; i < RX; ++i) {
                Pn[i + j * RX] = at(h, bb_sp_Q[k * RS * RS + j * RS + i]);
            }
            p[j] = g[bb_sp_xcol[k] + j];
        }
        transpose(RX, RX, A, AT);
        transpose(RU, RX, Ge, GeT);
        gemm(RX, RX, RX, AT, PA, Pn);
        gemm(RX, RX, RU, GeT, Kk, Pn);
        gemm(RX, 1, RX, AT, t, p);
        gemm(RX, 1, RU, GeT, kk_k, p);
        /* kept symmetric: the two triangles' rounding would otherwise drift apart */
        for (j = 0; j < RX; ++j) {
            for (i = 0; i < RX; ++i) {
                P[i + j * RX] = 0.5 * (Pn[i + j * RX] + Pn[j + i * RX]);
            }
        }
    }
    for (i = 0; i < BB_RIC_NV; ++i) {
        x_out[i] = failed ? NAN : 0.0;
        if (lam_x) {
            lam_x[i] = 0.0;
        }
    }
    if (lam_a) {
        for (i = 0; i < BB_RIC_NCON; ++i) {
            lam_a[i] = 0.0;
        }
    }
    if (failed) {
        return 0;
    }
    /* Forward: the roll-out from the fixed dx_0; every slack stays 0. */
    for (i = 0; i < RX; ++i) {
        x[i] = lbx[bb_sp_xcol[0] + i];
    }
    for (k = 0; k < RN; ++k) {
        double *u = x_out + bb_sp_ucol[k];
        for (i = 0; i < RX; ++i) {
            x_out[bb_sp_xcol[k] + i] = x[i];
        }
        for (i = 0; i < RU; ++i) {
            u[i] = kk[k * RU + i];
        }
        gemm(RU, 1, RX, K + k * RU * RX, x, u);         /* du = K dx + k */
        dynamics(k, a, lba, A, B, xn);                  /* xn = b, then A dx + B du + b */
        gemm(RX, 1, RX, A, x, xn);
        gemm(RX, 1, RU, B, u, xn);
        for (i = 0; i < RX; ++i) {
            x[i] = xn[i];
        }
    }
    for (i = 0; i < RX; ++i) {
        x_out[bb_sp_xcol[RN] + i] = x[i];
    }
    if (lam_x) {
        /* sigma_0 at its lower bound 0: its multiplier balances the penalty's gradient */
        lam_x[bb_sp_xcol[0] + RX] = -g[bb_sp_xcol[0] + RX];
    }
    return 0;
}

casadi_int @NAME@_n_in(void)
{
    return 5;
}

casadi_int @NAME@_n_out(void)
{
    return 3;
}

const casadi_int *@NAME@_sparsity_in(casadi_int i)
{
    switch (i) {
    case 0: return bb_ric_sp_h;
    case 1: return bb_ric_sp_v;
    case 2: return bb_ric_sp_a;
    case 3: return bb_ric_sp_c;
    case 4: return bb_ric_sp_v;
    default: return 0;
    }
}

const casadi_int *@NAME@_sparsity_out(casadi_int i)
{
    switch (i) {
    case 0: return bb_ric_sp_v;
    case 1: return bb_ric_sp_c;
    case 2: return bb_ric_sp_v;
    default: return 0;
    }
}

int @NAME@_work(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w)
{
    if (sz_arg) *sz_arg = 5;
    if (sz_res) *sz_res = 3;
    if (sz_iw) *sz_iw = 0;
    if (sz_w) *sz_w = BB_RIC_SZ_W;
    return 0;
}
"""
