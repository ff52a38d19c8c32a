"""Point rows that the other point rows of their station already imply (docs/design.md §4).

At station i every body and wheelbase row reads l ≤ a e_y,i + b e_ψ,i ≤ u: two half-planes in the
plane of that station's (e_y, e_ψ) [m, rad]. Along a straight stretch of wall the rows of a bus
side differ only in b (the point's distance along the body), and the half-planes of the points
between the bumpers and the axles are implied by those of a few points. This module finds, station
by station, the one-sided bounds that the polygon P_i = ∩ (half-planes of station i) already
satisfies with room to spare: max over P_i of (a, b)·v ≤ u − τ (and likewise for l). Such a bound
is implied by the others, so dropping it leaves the QP's feasible set and hence its optimum
unchanged, and the QP solver carries only the rows that can bind (docs/benchmarks.md has how many).

The test is exact geometry (P_i by clipping, checked on its vertices) with a margin
τ = :data:`MARGIN`·(1 + |u|) [m] that keeps every bound within a micrometre of P_i. A station whose
polygon is empty, degenerate (fewer than three vertices) or unbounded (the rows leave a direction
free) keeps all its rows.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from busplan.core.kernels import kernel

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

#: A bound is dropped only if the polygon of its station stays this far inside it, relative to
#: 1 + |bound| (the bounds are in metres: about a micrometre).
MARGIN = 1e-6
#: Half-width of the box the clipping starts from ([m] and [rad]): a polygon that still touches
#: half of it is unbounded for this purpose, and its station keeps its rows.
BOX = 1e7


def redundant_bounds(
    a: FloatArray, b: FloatArray, lower: FloatArray, upper: FloatArray, use: BoolArray
) -> tuple[BoolArray, BoolArray]:
    """(drop_lower, drop_upper), each (N, P): the bounds of the rows l ≤ a e_y + b e_ψ ≤ u (a, b,
    lower, upper all (N, P): N stations, P points each; ±inf for an absent bound) that the other
    rows of the same station imply with the margin τ; only rows with ``use`` take part (as bounds
    to drop and as the polygon's sides). The arrays are not changed."""
    shape = np.shape(a)
    if not (np.shape(b) == np.shape(lower) == np.shape(upper) == np.shape(use) == shape and len(shape) == 2):
        raise ValueError(f"redundant_bounds needs (N, P) arrays of one shape, got {shape}")
    n, p = shape
    lo = np.array(lower, dtype=np.float64).ravel()
    hi = np.array(upper, dtype=np.float64).ravel()
    a_c, b_c = np.ascontiguousarray(a, dtype=np.float64), np.ascontiguousarray(b, dtype=np.float64)
    order = cutting_order(b_c)
    drop_implied(
        a_c, b_c, np.ascontiguousarray(use, dtype=np.bool_), np.arange(p, dtype=np.intp),
        np.full(p, p, dtype=np.intp), order, lo, hi,
    )  # fmt: skip
    return (np.isneginf(lo) & ~np.isneginf(np.asarray(lower))).reshape(n, p), (
        np.isposinf(hi) & ~np.isposinf(np.asarray(upper))
    ).reshape(n, p)


def cutting_order(b: FloatArray) -> IntArray:
    """The points (columns of b (N, P), ∂ê/∂e_ψ [m]: how far along the body) ordered by how far
    their first station's b lies from the middle of its range, farthest first: :func:`drop_implied`'s
    ``order``."""
    if b.size == 0:
        return np.arange(b.shape[1] if b.ndim == 2 else 0, dtype=np.intp)
    row = b[0]
    return np.argsort(-np.abs(row - 0.5 * (row.max() + row.min())), kind="stable").astype(np.intp)


@kernel()
def _clip(
    sx: FloatArray,
    sy: FloatArray,
    m: int,
    gx: float,
    gy: float,
    h: float,
    f: FloatArray,
    ox: FloatArray,
    oy: FloatArray,
) -> int:
    """The convex polygon (sx, sy)[:m] cut by gx·x + gy·y ≤ h into (ox, oy) (Sutherland–Hodgman);
    returns its vertex count (0: empty), or −1 when every vertex satisfies the cut (the polygon is
    unchanged and nothing is written). f: room for m values."""
    inside = True
    for i in range(m):
        f[i] = gx * sx[i] + gy * sy[i] - h
        inside = inside and f[i] <= 0.0
    if inside:
        return -1
    k = 0
    for i in range(m):
        j = i + 1 if i + 1 < m else 0
        fp, fq = f[i], f[j]
        if fp <= 0.0:
            ox[k], oy[k] = sx[i], sy[i]
            k += 1
        if (fp < 0.0 < fq) or (fq < 0.0 < fp):
            t = fp / (fp - fq)
            ox[k] = sx[i] + t * (sx[j] - sx[i])
            oy[k] = sy[i] + t * (sy[j] - sy[i])
            k += 1
    return k


@kernel("F2, F2, B2, I1, I1, I1, F1, F1")
def drop_implied(
    a: FloatArray,
    b: FloatArray,
    use: BoolArray,
    first: IntArray,
    stride: IntArray,
    order: IntArray,
    lower: FloatArray,
    upper: FloatArray,
) -> int:
    """:func:`redundant_bounds` in place on a QP's bounds: point k of station i (a[i, k], b[i, k],
    taking part if use[i, k]) is row first[k] + i·stride[k] of ``lower`` and ``upper``; each implied
    bound is set to ∓inf. ``order``: the points in the order they cut the polygon (any permutation
    gives the same answer). Station by station: the polygon (:func:`_polygon`), then each bound
    against it (:func:`_free`). Returns the count of bounds freed.

    Both steps first try a test in O(1) (:func:`_chord`): with β = b/a, a row's value a·(e_y + β e_ψ)
    interpolates those of the station's extreme β_lo and β_hi, so its maximum over the polygon is at
    most a·(t M_hi + (1 − t) M_lo), t = (β − β_lo)/(β_hi − β_lo), M the extreme rows' maxima (and
    its minimum at least the same of their minima). A cut this bound shows to be no cut is skipped,
    which can only leave the polygon larger: the bounds freed are still implied, as the polygon of
    the cuts made is bounded by rows that are kept."""
    n, p = a.shape
    cap = 2 * p + 8
    xs, ys, f = np.empty((2, cap)), np.empty((2, cap)), np.empty(cap)
    sup = np.empty(6)  # β_lo, β_hi, then max and min of e_y + β e_ψ over the polygon at β_lo, β_hi
    freed = 0
    for i in range(n):
        m, cur = _polygon(a, b, use, first, stride, order, lower, upper, i, xs, ys, f, sup)
        if m < 3:
            continue
        reach = 0.0
        for q in range(m):
            reach = max(reach, abs(xs[cur, q]), abs(ys[cur, q]))
        if reach < 0.5 * BOX:
            freed += _free(a, b, use, first, stride, lower, upper, i, xs[cur], ys[cur], m, sup)
    return freed


@kernel()
def _supports(vx: FloatArray, vy: FloatArray, m: int, sup: FloatArray) -> None:
    """sup[2:6] = max and min of e_y + β e_ψ over the vertices (vx, vy)[:m] at β = sup[0], sup[1]."""
    sup[2], sup[3], sup[4], sup[5] = -math.inf, math.inf, -math.inf, math.inf
    for q in range(m):
        lo_val, hi_val = vx[q] + sup[0] * vy[q], vx[q] + sup[1] * vy[q]
        sup[2], sup[3] = max(sup[2], lo_val), min(sup[3], lo_val)
        sup[4], sup[5] = max(sup[4], hi_val), min(sup[5], hi_val)


@kernel()
def _chord(a: float, b: float, sup: FloatArray) -> tuple[float, float]:
    """(an upper bound on the maximum, a lower bound on the minimum) of a·e_y + b·e_ψ over the
    polygon whose :func:`_supports` are ``sup``; (inf, −inf) unless a > 0 and β = b/a lies in
    [β_lo, β_hi]."""
    if not a > 0.0:
        return math.inf, -math.inf
    beta = b / a
    width = sup[1] - sup[0]
    if not (sup[0] <= beta <= sup[1]):
        return math.inf, -math.inf
    t = (beta - sup[0]) / width if width > 0.0 else 0.0
    return a * (t * sup[4] + (1.0 - t) * sup[2]), a * (t * sup[5] + (1.0 - t) * sup[3])


@kernel()
def _polygon(
    a: FloatArray,
    b: FloatArray,
    use: BoolArray,
    first: IntArray,
    stride: IntArray,
    order: IntArray,
    lower: FloatArray,
    upper: FloatArray,
    i: int,
    xs: FloatArray,
    ys: FloatArray,
    f: FloatArray,
    sup: FloatArray,
) -> tuple[int, int]:
    """Station i's polygon: the box of half-width :data:`BOX` cut by each used half-plane that
    :func:`_chord` does not show to leave it whole, in ``order``; its supports in ``sup``. Returns
    (vertex count, 0 when empty; the row of xs, ys (2, cap) that holds it)."""
    cur, m = 0, 4
    xs[0, 0], xs[0, 1], xs[0, 2], xs[0, 3] = -BOX, BOX, BOX, -BOX
    ys[0, 0], ys[0, 1], ys[0, 2], ys[0, 3] = -BOX, -BOX, BOX, BOX
    sup[0], sup[1] = math.inf, -math.inf
    for k in range(a.shape[1]):
        if use[i, k] and a[i, k] > 0.0:
            sup[0], sup[1] = min(sup[0], b[i, k] / a[i, k]), max(sup[1], b[i, k] / a[i, k])
    _supports(xs[cur], ys[cur], m, sup)
    for kk in range(order.shape[0]):
        k = order[kk]
        if not use[i, k]:
            continue
        r = first[k] + i * stride[k]
        for side in range(2):
            h = upper[r] if side == 0 else -lower[r]
            if not h < math.inf:
                continue
            top, bottom = _chord(a[i, k], b[i, k], sup)
            if (top <= h) if side == 0 else (-bottom <= h):
                continue
            sg = 1.0 if side == 0 else -1.0
            cut = _clip(xs[cur], ys[cur], m, sg * a[i, k], sg * b[i, k], h, f, xs[1 - cur], ys[1 - cur])
            if cut < 0:
                continue
            m, cur = cut, 1 - cur
            if m == 0:
                return 0, cur
            _supports(xs[cur], ys[cur], m, sup)
    return m, cur


@kernel()
def _free(
    a: FloatArray,
    b: FloatArray,
    use: BoolArray,
    first: IntArray,
    stride: IntArray,
    lower: FloatArray,
    upper: FloatArray,
    i: int,
    vx: FloatArray,
    vy: FloatArray,
    m: int,
    sup: FloatArray,
) -> int:
    """Free station i's bounds that its polygon (vx, vy)[:m] (supports ``sup``) stays inside by the
    margin, by :func:`_chord` or else on the vertices; returns their count."""
    freed = 0
    for k in range(a.shape[1]):
        if not use[i, k]:
            continue
        r = first[k] + i * stride[k]
        u, ell = upper[r], lower[r]
        tau_u, tau_l = MARGIN * (1.0 + abs(u)), MARGIN * (1.0 + abs(ell))
        top, bottom = _chord(a[i, k], b[i, k], sup)
        if not (top < u - tau_u and bottom > ell + tau_l):
            top, bottom = -math.inf, math.inf
            for q in range(m):
                val = a[i, k] * vx[q] + b[i, k] * vy[q]
                top = max(top, val)
                bottom = min(bottom, val)
        if u < math.inf and top < u - tau_u:
            upper[r] = math.inf
            freed += 1
        if ell > -math.inf and bottom > ell + tau_l:
            lower[r] = -math.inf
            freed += 1
    return freed
