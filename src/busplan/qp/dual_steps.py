"""The inner loop of the dual active-set method (:mod:`busplan.qp.active_set`), compiled with numba.

One step of Goldfarb–Idnani costs a sparse solve with K₀, a product with the working set's columns
and an update of every one-sided row's violation. In numpy each of these is a separate call with a
fixed overhead, repeated at every step; here the whole loop runs in compiled code, on the same data:

- K₀'s sparse LU factors (SuperLU's, split into strictly triangular CSC parts and the diagonals'
  reciprocals: Pr K₀ Pc = L U), solved by :func:`lu_solve` (by :func:`solve_columns` for many
  sparse right-hand sides at once);
- the one-sided rows gⱼ/‖gⱼ‖ (CSR), their norms and violations sn (= gⱼᵀx/‖gⱼ‖ − hⱼ/‖gⱼ‖);
- the working set: columns Hw = K₀⁻¹[G_Wᵀ; 0], S = G_W H G_Wᵀ, its Cholesky factor, the multipliers
  λ and the rows' positions.

Dropping a row removes its row and column from the factor and restores the trailing block by a
rank-one update (LINPACK's cholupdate), O(|W|²) instead of a refactorisation.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from busplan.core.buckets import bucket_order
from busplan.core.kernels import kernel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


class LUParts(NamedTuple):
    """Sparse LU factors Pr K Pc = L U as :func:`lu_solve` reads them: the strictly lower part of L
    (CSC indptr, indices, data) and the reciprocals of L's diagonal (a product per unknown, not a
    division), the same for U, and the permutations (SuperLU's perm_r, perm_c)."""

    Lp: IntArray
    Li: IntArray
    Lx: FloatArray
    Ld: FloatArray
    Up: IntArray
    Ui: IntArray
    Ux: FloatArray
    Ud: FloatArray
    perm_r: IntArray
    perm_c: IntArray


#: Screening distance of :func:`dual_steps` (normalised row units, ~metres).
SCREEN = 0.25

#: :func:`dual_steps` return codes.
DONE, BUDGET, MAX_ITER, INFEASIBLE, FAILURE, FULL = 0, 1, 2, 3, 4, 5


@kernel("I1, I1, F1, F1, I1, I1, F1, F1, J1, J1, F1, F1, F1")
def lu_solve(
    Lp: IntArray,
    Li: IntArray,
    Lx: FloatArray,
    Ld: FloatArray,
    Up: IntArray,
    Ui: IntArray,
    Ux: FloatArray,
    Ud: FloatArray,
    perm_r: IntArray,
    perm_c: IntArray,
    b: FloatArray,
    work: FloatArray,
    out: FloatArray,
) -> None:
    """out = K⁻¹b for Pr K Pc = L U: y[perm_r] = b, L w = y (forward), U v = w (backward),
    out = v[perm_c]. (Lp, Li, Lx) and (Up, Ui, Ux) are the strictly lower / upper parts in CSC,
    Ld and Ud the reciprocals of the diagonals (:class:`LUParts`)."""
    n = b.shape[0]
    for i in range(n):
        work[perm_r[i]] = b[i]
    for j in range(n):
        wj = work[j] * Ld[j]
        work[j] = wj
        if wj != 0.0:
            for k in range(Lp[j], Lp[j + 1]):
                work[Li[k]] -= Lx[k] * wj
    for j in range(n - 1, -1, -1):
        vj = work[j] * Ud[j]
        work[j] = vj
        if vj != 0.0:
            for k in range(Up[j], Up[j + 1]):
                work[Ui[k]] -= Ux[k] * vj
    for i in range(n):
        out[i] = work[perm_c[i]]


#: Right-hand sides :func:`solve_columns` carries through the triangular factors together.
COLUMN_BLOCK = 64


@kernel("I1, I1, F1, F1, I1, I1, F1, F1, J1, J1, I1, I1, F1, F2F")
def solve_columns(
    Lp: IntArray,
    Li: IntArray,
    Lx: FloatArray,
    Ld: FloatArray,
    Up: IntArray,
    Ui: IntArray,
    Ux: FloatArray,
    Ud: FloatArray,
    perm_r: IntArray,
    perm_c: IntArray,
    starts: IntArray,
    cols: IntArray,
    vals: FloatArray,
    out: FloatArray,
) -> None:
    """out[:, c] = K⁻¹[g_c; 0] for the sparse rows g_c (entries vals[starts[c]:starts[c+1]] at
    columns cols[...]), c = 0..len(starts) − 2, with K's factors as :func:`lu_solve` reads them;
    ``out`` (Fortran order) has at least that many columns.

    The columns go through the factors :data:`COLUMN_BLOCK` at a time, side by side in a
    row-major block, so that each factor entry is read once per block and its update runs along
    contiguous memory; each column gets :func:`lu_solve`'s operations, in its order (the same
    result, bit for bit), and a factor column is skipped when it meets zeros in every column."""
    nk = out.shape[0]
    total = starts.shape[0] - 1
    block = np.empty((nk, COLUMN_BLOCK))
    for c0 in range(0, total, COLUMN_BLOCK):
        k = min(COLUMN_BLOCK, total - c0)
        block[:, :k] = 0.0
        for c in range(k):
            for q in range(starts[c0 + c], starts[c0 + c + 1]):
                block[perm_r[cols[q]], c] += vals[q]
        _sweep(Lp, Li, Lx, Ld, block, k, True)
        _sweep(Up, Ui, Ux, Ud, block, k, False)
        for i in range(nk):
            src = perm_c[i]
            for c in range(k):
                out[i, c0 + c] = block[src, c]


@kernel()
def _sweep(
    Tp: IntArray, Ti: IntArray, Tx: FloatArray, Td: FloatArray, block: FloatArray, k: int, forward: bool
) -> None:
    """block[:, :k] = T⁻¹ block[:, :k] for the triangular T (strict part in CSC, reciprocals of its
    diagonal Td): lower (``forward``, columns first to last) or upper (last to first), as
    :func:`lu_solve`'s loops."""
    nk = Td.shape[0]
    for step in range(nk):
        j = step if forward else nk - 1 - step
        d, nonzero = Td[j], False
        for c in range(k):
            v = block[j, c] * d
            block[j, c] = v
            nonzero |= v != 0.0
        if not nonzero:
            continue
        for q in range(Tp[j], Tp[j + 1]):
            i, a = Ti[q], Tx[q]
            for c in range(k):
                block[i, c] -= a * block[j, c]


@kernel("F1, F1, U1")
def bound_kinds(lower: FloatArray, upper: FloatArray, code: NDArray[np.uint8]) -> None:
    """Each row's kind of bounds: code 1 for an equality (l and u finite, u − l ≤ 1e-12·(1 + |l|)),
    else 2·[u < ∞] + 4·[l > −∞] (0: a free row)."""
    for i in range(lower.shape[0]):
        lo, up = lower[i], upper[i]
        if math.isfinite(lo) and math.isfinite(up) and up - lo <= 1e-12 * (1.0 + abs(lo)):
            code[i] = 1
        else:
            code[i] = (2 if up < math.inf else 0) + (4 if lo > -math.inf else 0)


@kernel("F1, I1, J1, I1, F1, i8, F1, F1, I1, I1, F1, F1, F1, F1, F1")
def one_sided_rows(
    data: FloatArray,
    perm: IntArray,
    indptr: IntArray,
    crow: IntArray,
    csgn: FloatArray,
    n_up: int,
    lower: FloatArray,
    upper: FloatArray,
    src: IntArray,
    g_row: IntArray,
    r_data: FloatArray,
    gnorm: FloatArray,
    h: FloatArray,
    h_norm: FloatArray,
    g_data: FloatArray,
) -> None:
    """The one-sided rows g_jᵀx ≤ h_j of one solve, from A's CSC ``data``: r_data = data[perm] (A by
    rows, CSR ``indptr``); for row j (A's row crow[j], sign csgn[j]; the first n_up bound from
    above) ‖a‖ (1 for an empty row), h_j = csgn_j·(u or l), h_j/‖a‖; and the entries of the
    normalised rows, g_data = r_data[src]·csgn/‖a‖ (each entry's row g_row)."""
    for k in range(perm.shape[0]):
        r_data[k] = data[perm[k]]
    for j in range(crow.shape[0]):
        r = crow[j]
        sq = 0.0
        for k in range(indptr[r], indptr[r + 1]):
            sq += r_data[k] * r_data[k]
        g = math.sqrt(sq)
        if g == 0.0:
            g = 1.0
        gnorm[j] = g
        h[j] = csgn[j] * (upper[r] if j < n_up else lower[r])
        h_norm[j] = h[j] / g
    for k in range(src.shape[0]):
        j = g_row[k]
        g_data[k] = r_data[src[k]] * (csgn[j] / gnorm[j])


@kernel("I1, I1, i8")
def csc_order(rows: IntArray, cols: IntArray, n_cols: int) -> tuple[IntArray, IntArray, bool]:
    """The order of the entries (rows, cols) of a sparse matrix with ``n_cols`` columns in CSC: by
    column, then by row (a counting sort on the columns, :func:`~busplan.core.buckets.bucket_order`,
    then an insertion sort of each column's few rows, O(nnz·k) for k entries per column). Returns
    (order, indptr, distinct): the entries' positions in that order, the CSC column pointers, and
    whether no entry is given twice."""
    indptr, order = bucket_order(cols, n_cols)
    distinct = True
    for c in range(n_cols):
        for a in range(indptr[c] + 1, indptr[c + 1]):
            k = order[a]
            b = a - 1
            while b >= indptr[c] and rows[order[b]] > rows[k]:
                order[b + 1] = order[b]
                b -= 1
            order[b + 1] = k
            if b >= indptr[c] and rows[order[b]] == rows[k]:
                distinct = False
    return order, indptr, distinct


@kernel("U1, J1")
def one_sided_pattern(
    code: NDArray[np.uint8], indptr: IntArray
) -> tuple[IntArray, int, IntArray, IntArray, IntArray, IntArray]:
    """The one-sided rows of a bound pattern (``code``: :func:`bound_kinds`) over A by rows (CSR
    ``indptr``): crow (A's rows bounded above, then those bounded below), the count of the first,
    the one-sided rows' CSR indptr, each entry's one-sided row (g_row) and its position in A's CSR
    data (src), and each (side, row)'s position among them (index (2, m): −1 where none)."""
    m = code.shape[0]
    n_up, n_lo, nnz = 0, 0, 0
    for r in range(m):
        k = indptr[r + 1] - indptr[r]
        if code[r] & 2:
            n_up += 1
            nnz += k
        if code[r] & 4:
            n_lo += 1
            nnz += k
    crow = np.empty(n_up + n_lo, dtype=np.intp)
    index = np.full((2, m), -1, dtype=np.intp)
    g_indptr = np.empty(n_up + n_lo + 1, dtype=np.intp)
    g_row = np.empty(nnz, dtype=np.intp)
    src = np.empty(nnz, dtype=np.intp)
    j, q = 0, 0
    g_indptr[0] = 0
    for side in (2, 4):
        for r in range(m):
            if code[r] & side:
                crow[j] = r
                index[0 if side == 2 else 1, r] = j
                for k in range(indptr[r], indptr[r + 1]):
                    g_row[q] = j
                    src[q] = k
                    q += 1
                j += 1
                g_indptr[j] = q
    return crow, n_up, g_indptr, g_row, src, index


@kernel("J1, J1, F1, b1")
def split_triangle(
    indptr: IntArray, indices: IntArray, data: FloatArray, lower: bool
) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
    """The strictly lower (``lower``) or strictly upper part of a triangular CSC matrix (indptr,
    indices, data), as CSC arrays, and its diagonal (an absent diagonal entry reads 0)."""
    n = indptr.shape[0] - 1
    p = np.empty(n + 1, dtype=np.intp)
    i_out = np.empty(indices.shape[0], dtype=np.intp)
    x_out = np.empty(indices.shape[0])
    d = np.zeros(n)
    k_out = 0
    for j in range(n):
        p[j] = k_out
        for k in range(indptr[j], indptr[j + 1]):
            i = indices[k]
            if i == j:
                d[j] = data[k]
            elif (i > j) == lower:
                i_out[k_out] = i
                x_out[k_out] = data[k]
                k_out += 1
    p[n] = k_out
    return p, i_out[:k_out], x_out[:k_out], d


@kernel("J1, J1, F1, F1, F1, i8, F1, F1")
def kkt_residual(
    indptr: IntArray,
    indices: IntArray,
    data: FloatArray,
    v: FloatArray,
    back: FloatArray,
    n: int,
    rhs: FloatArray,
    out: FloatArray,
) -> float:
    """out = rhs − (M + diag(0, back)) v for the symmetric M whose upper triangle is the CSC matrix
    (indptr, indices, data), ``back`` on the diagonal after the first n entries (the regularisation
    put back); returns max|out| (NaN if any entry is NaN)."""
    symmetric_product(indptr, indices, data, v, out)
    worst = 0.0
    for i in range(out.shape[0]):
        prod = out[i] + back[i - n] * v[i] if i >= n else out[i]
        r = rhs[i] - prod
        out[i] = r
        if not abs(r) <= worst:  # larger, or NaN
            if r != r:
                return math.nan
            worst = abs(r)
    return worst


@kernel("J1, J1, F1, F1, F1")
def row_slacks(Gp: IntArray, Gi: IntArray, Gx: FloatArray, x: FloatArray, h: FloatArray) -> FloatArray:
    """g_jᵀx − h_j for each row j of the CSR matrix (Gp, Gi, Gx) (> 0: violated)."""
    out = np.empty(Gp.shape[0] - 1)
    for j in range(out.shape[0]):
        acc = 0.0
        for k in range(Gp[j], Gp[j + 1]):
            acc += Gx[k] * x[Gi[k]]
        out[j] = acc - h[j]
    return out


@kernel("J1, J1, F1, I1, F1, F1")
def equality_residual(
    indptr: IntArray, indices: IntArray, data: FloatArray, rows: IntArray, x: FloatArray, b: FloatArray
) -> float:
    """max_k |a_rᵀx − b_k| / ‖a_r‖ over the rows r = rows[k] of A (CSR: indptr, indices, data; ‖a‖
    taken as 1 for an empty row): how far x is from satisfying the equality rows, in the units of
    the one-sided rows' violations; NaN if any residual is NaN."""
    worst = 0.0
    for k in range(rows.shape[0]):
        r = rows[k]
        acc, sq = 0.0, 0.0
        for q in range(indptr[r], indptr[r + 1]):
            acc += data[q] * x[indices[q]]
            sq += data[q] * data[q]
        res = abs(acc - b[k]) / (math.sqrt(sq) if sq > 0.0 else 1.0)
        if not res <= worst:  # larger, or NaN
            if res != res:
                return math.nan
            worst = res
    return worst


#: Allowance [normalised row units] on the bound of :func:`violated_rows`, far above its rounding.
SCREEN_SLACK = 1e-12


@kernel("J1, J1, F1, F1, F1, F1, F1, f8, f8, B1")
def violated_rows(
    Gp: IntArray,
    Gi: IntArray,
    Gx: FloatArray,
    x: FloatArray,
    h: FloatArray,
    l1: FloatArray,
    ref: FloatArray,
    shift: float,
    tol: float,
    held: NDArray[np.bool_],
) -> tuple[IntArray, FloatArray]:
    """The rows j (ascending) not ``held`` with g_jᵀx − h_j > tol, as :func:`row_slacks` computes
    them, and those slacks, given each row's slack ``ref`` at another point x_r with
    max|x − x_r| = ``shift`` and the rows' ‖g_j‖₁ (``l1``): since |g_jᵀ(x − x_r)| ≤ ‖g_j‖₁·shift, a
    row with ref_j + ‖g_j‖₁·shift ≤ tol − :data:`SCREEN_SLACK` cannot be violated and is not
    evaluated (the others are)."""
    out = np.empty(Gp.shape[0] - 1, dtype=np.intp)
    excess = np.empty(Gp.shape[0] - 1)
    m = 0
    for j in range(out.shape[0]):
        if held[j] or ref[j] + l1[j] * shift <= tol - SCREEN_SLACK:
            continue
        acc = 0.0
        for k in range(Gp[j], Gp[j + 1]):
            acc += Gx[k] * x[Gi[k]]
        if acc - h[j] > tol:
            out[m] = j
            excess[m] = acc - h[j]
            m += 1
    return out[:m], excess[:m]


@kernel("J1, J1, F1, F1, F1")
def symmetric_product(
    indptr: IntArray, indices: IntArray, data: FloatArray, v: FloatArray, out: FloatArray
) -> None:
    """out = M v for the symmetric M whose upper triangle is the CSC matrix (indptr, indices, data)
    (the KKT residuals of :func:`busplan.qp.active_set._equality_optimum`)."""
    out[:] = 0.0
    for j in range(v.shape[0]):
        vj = v[j]
        acc = 0.0
        for k in range(indptr[j], indptr[j + 1]):
            i = indices[k]
            a = data[k]
            out[i] += a * vj
            if i != j:
                acc += a * v[i]
        out[j] += acc


@kernel()
def _forward(L: FloatArray, w: int, b: FloatArray, out: FloatArray) -> None:
    """out[:w] = L[:w, :w]⁻¹ b[:w] (L lower-triangular)."""
    for i in range(w):
        acc = b[i]
        for j in range(i):
            acc -= L[i, j] * out[j]
        out[i] = acc / L[i, i]


@kernel()
def _backward(L: FloatArray, w: int, b: FloatArray, out: FloatArray) -> None:
    """out[:w] = L[:w, :w]⁻ᵀ b[:w] (b unchanged), by columns of Lᵀ: each unknown, once known, is
    taken out of the ones before it, so that L is read by rows, as it is stored."""
    for i in range(w):
        out[i] = b[i]
    for j in range(w - 1, -1, -1):
        oj = out[j] / L[j, j]
        out[j] = oj
        for i in range(j):
            out[i] -= L[j, i] * oj


@kernel("F2F, F2, F2, F1, I1, i8, i8")
def _remove(
    Hw: FloatArray, S: FloatArray, Lw: FloatArray, lam: FloatArray, ids: IntArray, w: int, jd: int
) -> bool:
    """Remove working-set position jd (of w); False if the factor's update breaks down.

    L without row jd is [[L₁₁, 0], [L₃₁, L₃₃]] with L₃₃L₃₃ᵀ = S₃₃ − L₃₁L₃₁ᵀ − l lᵀ (l, ``col``, the removed
    column below the diagonal), so the new trailing block is L₃₃ updated by l: L' L'ᵀ = L₃₃L₃₃ᵀ + l lᵀ.
    """
    m = w - jd - 1
    col = np.empty(m)
    for i in range(m):
        col[i] = Lw[jd + 1 + i, jd]
    nk = Hw.shape[0]
    for j in range(jd, w - 1):
        for row in range(nk):
            Hw[row, j] = Hw[row, j + 1]
        lam[j] = lam[j + 1]
        ids[j] = ids[j + 1]
    for M in (S, Lw):
        for i in range(w):
            for j in range(jd, w - 1):
                M[i, j] = M[i, j + 1]
        for i in range(jd, w - 1):
            for j in range(w - 1):
                M[i, j] = M[i + 1, j]
    for i in range(w):
        Lw[i, w - 1] = 0.0
        Lw[w - 1, i] = 0.0
    for k in range(m):
        a = jd + k
        d = Lw[a, a]
        r = math.sqrt(d * d + col[k] * col[k])
        if not (d > 0.0 and math.isfinite(r)):
            return False
        c, s = r / d, col[k] / d
        Lw[a, a] = r
        for i in range(k + 1, m):
            b = jd + i
            Lw[b, a] = (Lw[b, a] + s * col[i]) / c
            col[i] = c * col[i] - s * Lw[b, a]
    return True


@kernel(
    "I1, I1, F1, F1, I1, I1, F1, F1, J1, J1, J1, J1, F1, F1, F1, B1, F2F, F2, F2, F1, I1, I1, i8, f8, i8, "
    "i8, F1, F1, F1, i8",
)
def dual_steps(
    Lp: IntArray,
    Li: IntArray,
    Lx: FloatArray,
    Ld: FloatArray,
    Up: IntArray,
    Ui: IntArray,
    Ux: FloatArray,
    Ud: FloatArray,
    perm_r: IntArray,
    perm_c: IntArray,
    Gp: IntArray,
    Gi: IntArray,
    Gx: FloatArray,
    gnorm: FloatArray,
    sn: FloatArray,
    active: NDArray[np.bool_],
    Hw: FloatArray,
    S: FloatArray,
    Lw: FloatArray,
    lam: FloatArray,
    ids: IntArray,
    info: IntArray,
    n: int,
    tol: float,
    max_iter: int,
    budget: int,
    hp: FloatArray,
    vv: FloatArray,
    l1: FloatArray,
    coupled: int,
) -> int:
    """Goldfarb–Idnani steps until no one-sided row is violated by more than tol (violation/‖g‖).

    info = [|W|, steps so far, row added last]: read and updated. Each pass adds the most violated
    row p: its column hp = K₀⁻¹[g_p; 0], then steps on λ_p, dropping the blocking rows (λ reaches 0),
    until p joins W. Returns DONE; BUDGET after ``budget`` added rows (call again: the caller checks
    its clock in between); MAX_ITER past ``max_iter`` steps; FULL when W has no room for one more
    row (grow the arrays, call again); FAILURE if a drop breaks the factor; INFEASIBLE when a step
    is unbounded in the dual (no primal step, no blocking row): then hp, vv[:|W|] and info[2] = p
    hold the Farkas ray's parts. sn is current for every row on return.

    Screening: a row more than :data:`SCREEN`·‖g_j‖₁ inside its bound (normalised units) cannot be
    violated before x has moved by SCREEN in max-norm (|g_jᵀΔx| ≤ ‖g_j‖₁ max|Δx|), so only the
    others are updated and searched at each step; the far ones are brought up to date when x has
    moved that far, and on return. The steps are those of the unscreened method (the most violated
    row is always among the near ones), with the same iterates. l1: the rows' ‖g_j‖₁
    (:func:`row_l1`, once per solve). coupled: the variables from this index on are decoupled in K₀
    (:func:`_primal_direction`).
    """
    rows = sn.shape[0]
    dx = np.zeros(n)
    near = np.empty(rows, dtype=np.intp)
    is_near = np.zeros(rows, dtype=np.bool_)
    code = _steps(
        Lp, Li, Lx, Ld, Up, Ui, Ux, Ud, perm_r, perm_c, Gp, Gi, Gx, gnorm, sn, active,
        Hw, S, Lw, lam, ids, info, n, tol, max_iter, budget, hp, vv, l1, dx, near, is_near, SCREEN, coupled,
    )  # fmt: skip
    _refresh(Gp, Gi, Gx, sn, dx, is_near)
    return code


@kernel("J1, F1")
def row_l1(Gp: IntArray, Gx: FloatArray) -> FloatArray:
    """‖g_j‖₁ of each row of the CSR matrix (Gp, ·, Gx)."""
    out = np.empty(Gp.shape[0] - 1)
    for j in range(out.shape[0]):
        acc = 0.0
        for k in range(Gp[j], Gp[j + 1]):
            acc += abs(Gx[k])
        out[j] = acc
    return out


@kernel()
def _screen(sn: FloatArray, l1: FloatArray, screen: float, near: IntArray, is_near: NDArray[np.bool_]) -> int:
    """near[:m] = the rows with sn_j > −screen·‖g_j‖₁ (is_near marks them); returns m."""
    m = 0
    for j in range(sn.shape[0]):
        close = sn[j] > -screen * l1[j]
        is_near[j] = close
        if close:
            near[m] = j
            m += 1
    return m


@kernel("J1, J1, F1, F1, F1, B1")
def _refresh(
    Gp: IntArray, Gi: IntArray, Gx: FloatArray, sn: FloatArray, dx: FloatArray, is_near: NDArray[np.bool_]
) -> None:
    """sn_j += g_jᵀdx for the rows not near (the near ones are current), then dx = 0."""
    for j in range(sn.shape[0]):
        if not is_near[j]:
            acc = 0.0
            for k in range(Gp[j], Gp[j + 1]):
                acc += Gx[k] * dx[Gi[k]]
            sn[j] += acc
    dx[:] = 0.0


#: What :func:`_join` returns when row p has joined the working set (the other codes: :func:`dual_steps`'s).
JOINED = -1


@kernel(
    "I1, I1, F1, F1, I1, I1, F1, F1, J1, J1, J1, J1, F1, F1, F1, B1, F2F, F2, F2, F1, I1, I1, i8, f8, i8, "
    "i8, F1, F1, F1, F1, I1, B1, f8, i8",
)
def _steps(
    Lp: IntArray,
    Li: IntArray,
    Lx: FloatArray,
    Ld: FloatArray,
    Up: IntArray,
    Ui: IntArray,
    Ux: FloatArray,
    Ud: FloatArray,
    perm_r: IntArray,
    perm_c: IntArray,
    Gp: IntArray,
    Gi: IntArray,
    Gx: FloatArray,
    gnorm: FloatArray,
    sn: FloatArray,
    active: NDArray[np.bool_],
    Hw: FloatArray,
    S: FloatArray,
    Lw: FloatArray,
    lam: FloatArray,
    ids: IntArray,
    info: IntArray,
    n: int,
    tol: float,
    max_iter: int,
    budget: int,
    hp: FloatArray,
    vv: FloatArray,
    l1: FloatArray,
    dx: FloatArray,
    near: IntArray,
    is_near: NDArray[np.bool_],
    screen: float,
    coupled: int,
) -> int:
    """:func:`dual_steps` on the screened rows: sn is current for near[:m] (is_near) and stale by at
    most ‖g_j‖₁·max|dx| (l1 = ‖g_j‖₁, dx: x's move since the last refresh) for the others, which were
    ≥ ``screen``·‖g_j‖₁ inside their bounds then (:func:`_refresh` once max|dx| reaches ``screen``).
    Each pass adds the most violated row p: its column (:func:`_row_column`), then steps (:func:`_join`)."""
    nk, cap = Hw.shape
    rhs = np.zeros(nk)  # zero between uses (:func:`_row_column`)
    work, c, z = np.empty(nk), np.empty(cap), np.empty(n)
    added = 0
    m = _screen(sn, l1, screen, near, is_near)
    while True:
        p = _most_violated(sn, near, m, tol)
        if p < 0:
            return DONE
        if added >= budget:
            return BUDGET
        if info[0] + 1 > cap:
            return FULL
        added += 1
        info[2] = p
        gph = _row_column(Lp, Li, Lx, Ld, Up, Ui, Ux, Ud, perm_r, perm_c, Gp, Gi, Gx, gnorm, p, rhs, work, hp)
        code, m = _join(
            Gp, Gi, Gx, gnorm, sn, active, Hw, S, Lw, lam, ids, info, n, max_iter, hp, vv, l1, dx,
            near, is_near, screen, p, gph, m, c, z, work, coupled,
        )  # fmt: skip
        if code != JOINED:
            return code


@kernel()
def _most_violated(sn: FloatArray, near: IntArray, m: int, tol: float) -> int:
    """The near row (among near[:m]) with the largest violation sn_j > tol (the first of equals),
    −1 if none exceeds tol."""
    p = -1
    worst = tol
    for q in range(m):
        j = near[q]
        if sn[j] > worst:
            worst = sn[j]
            p = j
    return p


@kernel()
def _row_column(
    Lp: IntArray,
    Li: IntArray,
    Lx: FloatArray,
    Ld: FloatArray,
    Up: IntArray,
    Ui: IntArray,
    Ux: FloatArray,
    Ud: FloatArray,
    perm_r: IntArray,
    perm_c: IntArray,
    Gp: IntArray,
    Gi: IntArray,
    Gx: FloatArray,
    gnorm: FloatArray,
    p: int,
    rhs: FloatArray,
    work: FloatArray,
    hp: FloatArray,
) -> float:
    """hp = K₀⁻¹[g_p; 0] (one sparse LU solve) for the one-sided row p, g_p = its normalised row
    times ‖g_p‖ (the row in its own units); returns g_pᵀH g_p = g_pᵀ hp[:n] (≥ 0: H is positive
    semidefinite). rhs (length nk) must be zero on entry and is zero again on return."""
    a, b = Gp[p], Gp[p + 1]
    for k in range(a, b):
        rhs[Gi[k]] = Gx[k] * gnorm[p]
    lu_solve(Lp, Li, Lx, Ld, Up, Ui, Ux, Ud, perm_r, perm_c, rhs, work, hp)
    gph = 0.0
    for k in range(a, b):
        gph += Gx[k] * gnorm[p] * hp[Gi[k]]
        rhs[Gi[k]] = 0.0
    return gph


@kernel()
def _join(
    Gp: IntArray,
    Gi: IntArray,
    Gx: FloatArray,
    gnorm: FloatArray,
    sn: FloatArray,
    active: NDArray[np.bool_],
    Hw: FloatArray,
    S: FloatArray,
    Lw: FloatArray,
    lam: FloatArray,
    ids: IntArray,
    info: IntArray,
    n: int,
    max_iter: int,
    hp: FloatArray,
    vv: FloatArray,
    l1: FloatArray,
    dx: FloatArray,
    near: IntArray,
    is_near: NDArray[np.bool_],
    screen: float,
    p: int,
    gph: float,
    m: int,
    c: FloatArray,
    z: FloatArray,
    work: FloatArray,
    coupled: int,
) -> tuple[int, int]:
    """Steps on λ_p (from 0) until row p joins W, dropping each row whose multiplier reaches 0 first
    (hp = K₀⁻¹[g_p; 0], gph = g_pᵀH g_p). A step (counted in info[1]): the dual direction
    (:func:`_dual_direction`), the step lengths (:func:`_step_lengths`), x's move if p bounds the
    step (:func:`_primal_direction`, :func:`_primal_move`), λ_W −= t·vv, λ_p += t; then p joins
    (:func:`_append`) or the blocking row leaves (:func:`_remove`). Returns (JOINED, or MAX_ITER,
    INFEASIBLE, FAILURE as :func:`dual_steps`; the near rows' count m, changed by a refresh)."""
    lam_p = 0.0
    while True:
        info[1] += 1
        if info[1] > max_iter:
            return MAX_ITER, m
        w = info[0]
        cv = _dual_direction(Gp, Gi, Gx, gnorm, p, Hw, Lw, w, c, work, vv)
        t_full, t_drop, jd = _step_lengths(sn, gnorm, p, gph, cv, lam, vv, w)
        if t_full == math.inf and t_drop == math.inf:
            return INFEASIBLE, m
        t = min(t_full, t_drop)
        if t_full < math.inf:
            _primal_direction(hp, Hw, vv, w, n, z, coupled, Gp, Gi, ids)
            m = _primal_move(Gp, Gi, Gx, sn, z, t, n, dx, near, m, is_near, l1, screen)
        for j in range(w):
            lam[j] -= t * vv[j]
        lam_p += t
        if t_full <= t_drop:
            _append(Hw, S, Lw, lam, ids, active, sn, info, c, work, hp, gph, lam_p, p, w)
            return JOINED, m
        active[ids[jd]] = False
        if not _remove(Hw, S, Lw, lam, ids, w, jd):
            return FAILURE, m
        info[0] = w - 1


@kernel()
def _dual_direction(
    Gp: IntArray,
    Gi: IntArray,
    Gx: FloatArray,
    gnorm: FloatArray,
    p: int,
    Hw: FloatArray,
    Lw: FloatArray,
    w: int,
    c: FloatArray,
    work: FloatArray,
    vv: FloatArray,
) -> float:
    """The couplings c_j = g_pᵀH g_j of row p with the w active rows (c = G_W H g_p, read from the
    columns Hw[:n, j] = H g_j) and the dual direction vv = S⁻¹c (two triangular solves with the
    factor L Lᵀ = S: the rate at which λ_W falls as λ_p grows); returns cᵀvv = cᵀS⁻¹c, and leaves
    L⁻¹c in work[:w] (the factor's new row if p joins: :func:`_append`)."""
    a, b = Gp[p], Gp[p + 1]
    for j in range(w):
        acc = 0.0
        for k in range(a, b):
            acc += Gx[k] * gnorm[p] * Hw[Gi[k], j]
        c[j] = acc
    _forward(Lw, w, c, work)
    _backward(Lw, w, work, vv)
    cv = 0.0
    for j in range(w):
        cv += c[j] * vv[j]
    return cv


@kernel()
def _step_lengths(
    sn: FloatArray, gnorm: FloatArray, p: int, gph: float, cv: float, lam: FloatArray, vv: FloatArray, w: int
) -> tuple[float, float, int]:
    """(t_full, t_drop, jd): the step on λ_p that makes row p hold with equality (its violation
    sn_p·‖g_p‖ over the rate −g_pᵀz = g_pᵀH g_p − cᵀS⁻¹c at which a unit of λ_p reduces it; ∞ when
    that rate is ≤ 1e-10·gph: no primal step), and the smallest λ_j/vv_j over the active rows with
    vv_j > 0 (the first to reach 0: at position jd), ∞ and −1 if none."""
    gz = gph - cv  # = −g_pᵀz ≥ 0
    t_full = sn[p] * gnorm[p] / gz if gz > 1e-10 * gph else math.inf
    t_drop, jd = math.inf, -1
    for j in range(w):
        if vv[j] > 0.0:
            ratio = lam[j] / vv[j]
            if ratio < t_drop:
                t_drop, jd = ratio, j
    return t_full, t_drop, jd


@kernel()
def _primal_direction(
    hp: FloatArray,
    Hw: FloatArray,
    vv: FloatArray,
    w: int,
    n: int,
    z: FloatArray,
    coupled: int,
    Gp: IntArray,
    Gi: IntArray,
    ids: IntArray,
) -> None:
    """z = −H g_p + Σ_j vv_j H g_j (= −hp[:n] + Hw[:n, :w] vv): the change of x per unit of λ_p, which
    keeps the active rows' values (G_W z = 0).

    The variables from ``coupled`` on are decoupled in K₀ (no entry off its diagonal: in the planner's
    QP the overhang slacks σ), so H g_j is zero on them but where row j has an entry, exactly so (their
    rows and columns of K₀'s factors hold only the diagonal): there the sum runs over the active rows'
    own entries (the rows ids[:w] of (Gp, Gi), canonical) instead of every column of Hw, with the
    same terms in the same order: the dense part is O(coupled·w), not O(n·w)."""
    for r in range(n):
        z[r] = -hp[r]
    for j in range(w):
        vj = vv[j]
        if vj != 0.0:
            for r in range(coupled):
                z[r] += Hw[r, j] * vj
            row = ids[j]
            for k in range(Gp[row], Gp[row + 1]):
                r = Gi[k]
                if r >= coupled:
                    z[r] += Hw[r, j] * vj


@kernel()
def _primal_move(
    Gp: IntArray,
    Gi: IntArray,
    Gx: FloatArray,
    sn: FloatArray,
    z: FloatArray,
    t: float,
    n: int,
    dx: FloatArray,
    near: IntArray,
    m: int,
    is_near: NDArray[np.bool_],
    l1: FloatArray,
    screen: float,
) -> int:
    """x moves by t·z: the near rows' violations sn_j += t·g_jᵀz (normalised units), dx += t·z; once
    max|dx| reaches ``screen`` the far rows may have come close, so every row is brought up to date
    (:func:`_refresh`, dx = 0) and the near rows chosen again (:func:`_screen`). Returns their count."""
    for q in range(m):
        row = near[q]
        acc = 0.0
        for k in range(Gp[row], Gp[row + 1]):
            acc += Gx[k] * z[Gi[k]]
        sn[row] += t * acc
    shift = 0.0  # max|dx|
    for r in range(n):
        dx[r] += t * z[r]
        shift = max(shift, abs(dx[r]))
    if shift >= screen:
        _refresh(Gp, Gi, Gx, sn, dx, is_near)
        m = _screen(sn, l1, screen, near, is_near)
    return m


@kernel()
def _append(
    Hw: FloatArray,
    S: FloatArray,
    Lw: FloatArray,
    lam: FloatArray,
    ids: IntArray,
    active: NDArray[np.bool_],
    sn: FloatArray,
    info: IntArray,
    c: FloatArray,
    work: FloatArray,
    hp: FloatArray,
    gph: float,
    lam_p: float,
    p: int,
    w: int,
) -> None:
    """Row p joins W at position w (the arrays have room): column hp, multiplier λ_p, S's new row
    and column (couplings c, diagonal d = g_pᵀH g_p) and the factor's new row [L⁻¹c, √(d − ‖L⁻¹c‖²)]
    (the root of at least 1e-300); info[0] = w + 1, p marked active and its violation set to 0.
    work[:w] must hold L⁻¹c, as :func:`_dual_direction` leaves it (this step's c and L)."""
    acc = gph
    for j in range(w):
        Lw[w, j] = work[j]
        Lw[j, w] = 0.0
        S[w, j] = c[j]
        S[j, w] = c[j]
        acc -= work[j] * work[j]
    S[w, w] = gph
    Lw[w, w] = math.sqrt(max(acc, 1e-300))
    for r in range(Hw.shape[0]):
        Hw[r, w] = hp[r]
    lam[w] = lam_p
    ids[w] = p
    info[0] = w + 1
    active[p] = True
    sn[p] = 0.0


@kernel(
    "F2F, I1",
    "F2, I1",
)
def gather_columns(A: FloatArray, keep: IntArray) -> None:
    """A[:, :m] = A[:, keep] in place (m = len(keep); keep distinct column indices), with one spare
    column: the working set's columns after a warm start picks its rows, without a second copy of
    them (nk × |J| doubles, ~100 MB for a 1 km plan).

    Column d receives old column keep[d]. Taking keep[d] → d as edges, every column has at most one
    edge in and one out, so they form paths and cycles: a path is copied from its end (a
    destination whose old column nobody needs) backwards, a cycle with its first column saved."""
    m = keep.shape[0]
    rows = A.shape[0]
    needed_by = np.full(A.shape[1], -1, dtype=np.intp)
    for d in range(m):
        needed_by[keep[d]] = d
    done = np.zeros(m, dtype=np.bool_)
    for end in range(m):
        if needed_by[end] >= 0 or done[end]:
            continue
        cur = end
        while cur < m and not done[cur]:
            src = keep[cur]
            if src != cur:
                for r in range(rows):
                    A[r, cur] = A[r, src]
            done[cur] = True
            cur = src
    spare = np.empty(rows)
    for start in range(m):
        if done[start]:
            continue
        for r in range(rows):
            spare[r] = A[r, start]
        cur = start
        while True:
            src = keep[cur]
            done[cur] = True
            if src == start:
                for r in range(rows):
                    A[r, cur] = spare[r]
                break
            for r in range(rows):
                A[r, cur] = A[r, src]
            cur = src
