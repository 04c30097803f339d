"""Where each stage's dense blocks sit among the stage-wise QP's nonzeros, as C tables.

The sparse RTI step's C (:mod:`workbench.control.mpc.sparse_c`) hands HPIPM dense stage blocks,
and its Riccati shortcut (:mod:`workbench.control.mpc.riccati_c`) reads the same blocks; both
take them from the QP's nonzeros (CasADi's conic form of :mod:`workbench.control.mpc.ocp_qp`)
through the tables written here, ``rti_sparse_tables.h``.
"""

from __future__ import annotations

import casadi as ca

from workbench.control.mpc.ocp_qp import OcpQpLayout

__all__ = ["stage_tables"]


def _nonzero_index(sparsity: ca.Sparsity) -> dict[tuple[int, int], int]:
    rows, cols = sparsity.get_triplet()
    return {(r, c): i for i, (r, c) in enumerate(zip(rows, cols))}


def _block(index: dict, rows: range, cols: range, used: set) -> list[int]:
    """Nonzero positions of the dense block rows × cols, column-major (-1: structural zero);
    the positions found are added to ``used``."""
    out = []
    for c in cols:
        for r in rows:
            at = index.get((r, c), -1)
            if at >= 0:
                used.add(at)
            out.append(at)
    return out


def _c_array(name: str, values, kind: str = "int") -> str:
    values = list(values) or [0]  # C has no empty arrays
    body = ",".join(str(int(v)) for v in values)
    return f"static const {kind} {name}[{len(values)}] = {{{body}}};\n"


def stage_tables(layout: OcpQpLayout) -> tuple[str, dict[str, int]]:
    """``rti_sparse_tables.h`` and its size macros.

    The stage blocks are those of CasADi's HPIPM interface for the layout's ``nx``, ``nu_stage``
    and ``ng``: per stage k the columns x_k then u_k, the rows of the dynamics into k + 1 (its
    A_k, B_k and the −I on x_{k+1}) then the stage's other rows (C_k, D_k). Every nonzero of the
    QP must fall in one of them, and the −I blocks must be constant: checked here.
    """
    L = layout
    N, nu = L.N, L.nu
    ns = L.nx[0]
    if any(v != ns for v in L.nx) or L.nu_stage != [nu] * N + [0]:
        raise ValueError("sparse step: every stage must have the same states, and inputs but the last")
    h_index, a_index = _nonzero_index(L.h_sparsity), _nonzero_index(L.a_sparsity)
    h_used: set[int] = set()
    a_used: set[int] = set()
    xcol, ucol, drow, grow, goff = [], [], [], [], []
    A, B, C, D, Q, S, R = ([] for _ in range(7))
    col = row = offset = 0
    for k in range(N + 1):
        nu_k, ng_k = L.nu_stage[k], L.ng[k]
        xs, us = range(col, col + ns), range(col + ns, col + ns + nu_k)
        xcol.append(col)
        Q += _block(h_index, xs, xs, h_used)
        if k < N:
            ucol.append(col + ns)
            R += _block(h_index, us, us, h_used)
            S += _block(h_index, us, xs, h_used)
            _block(h_index, xs, us, h_used)  # Sᵀ, which the interface ignores (H is symmetric)
            dyn = range(row, row + ns)
            drow.append(row)
            A += _block(a_index, dyn, xs, a_used)
            B += _block(a_index, dyn, us, a_used)
            eye = _block(a_index, dyn, range(col + ns + nu_k, col + 2 * ns + nu_k), a_used)
            for i, at in enumerate(eye):
                on_diagonal = i % (ns + 1) == 0
                if on_diagonal != (at >= 0) or (on_diagonal and L.a_constant[at] != -1.0):
                    raise ValueError("sparse step: the next state's block of the dynamics rows "
                                     "must be a constant -I")
            row += ns
        rows_g = range(row, row + ng_k)
        grow.append(row)
        goff.append(offset)
        # C and D of the stage at the stage's offset; the last stage has no input, so its D
        # entries are padding the C never reads.
        C += _block(a_index, rows_g, xs, a_used)
        D += _block(a_index, rows_g, us, a_used) if nu_k else [-1] * (ng_k * nu)
        row += ng_k
        offset += ng_k
        col += ns + nu_k
    if len(h_used) != L.h_sparsity.nnz() or len(a_used) != L.a_sparsity.nnz():
        raise ValueError("sparse step: the QP has entries outside HPIPM's stage blocks")
    ng_total = offset
    text = ["/* Where each stage's HPIPM data sits in the sparse RTI step's QP (generated). */\n",
            "#ifndef BB_RTI_SPARSE_TABLES_H\n#define BB_RTI_SPARSE_TABLES_H\n",
            _c_array("bb_sp_ng", L.ng), _c_array("bb_sp_goff", goff),
            _c_array("bb_sp_xcol", xcol), _c_array("bb_sp_ucol", ucol),
            _c_array("bb_sp_drow", drow), _c_array("bb_sp_grow", grow),
            _c_array("bb_sp_A", A), _c_array("bb_sp_B", B), _c_array("bb_sp_C", C),
            _c_array("bb_sp_D", D), _c_array("bb_sp_Q", Q), _c_array("bb_sp_S", S),
            _c_array("bb_sp_R", R), "#endif\n"]
    sizes = {"BB_SP_NS": ns, "BB_SP_NNZ_H": L.h_sparsity.nnz(), "BB_SP_NNZ_A": L.a_sparsity.nnz(),
             "BB_SP_NG_TOTAL": ng_total, "BB_SP_NG_MAX": max(L.ng)}
    return "".join(text), sizes
