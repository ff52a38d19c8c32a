"""Cutting region boundaries with the normals of a reference path: steps 1 and 3 of
:meth:`busplan.planning.corridors.Corridors.build`, for all kinds of corridor at once.

Notation: stations s_0 < … < s_n (spacing h) with points p_j = γ(s_j), unit tangents τ_j, left normals
n_j and curvatures κ_j. A point x lies ahead of station j by d_j(x) = (x − p_j)·τ_j [m] and beside it
by e_j(x) = (x − p_j)·n_j [m].

The region boundaries are rings of edges no longer than h (:class:`Boundary`). Every vertex v gets
its foot points on the path (:func:`find_feet`): the stations s with (v − γ(s))·τ(s) = 0, one per
stretch of the path within reach, so a road that comes back near itself gives a vertex a foot in each
branch. Since ∂/∂s [(v − γ(s))·τ(s)] = −(1 − κ(s) e(s)) with e(s) = (v − γ(s))·n(s), the offsets d_j(v)
decrease strictly with j wherever κe < 1: a foot then lies in exactly one bracket [s_j, s_{j+1}), the
j with d_j(v) ≥ 0 > d_{j+1}(v). The foot is refined by Newton's method (:meth:`ReferencePath.to_road`).

Both ends of an edge v → w have d_j of the sign of their foot minus s_j, so the edge can cross the
normals of the stations between its ends' brackets only; this gives the crossings of each normal
segment (:func:`station_intervals`) and the boundary pieces inside each cell (:func:`clear_cells`).
Side obstacles are cut with the normal segments directly (:func:`segment_cuts`).

The set-up is vectorised over stations, vertices and edges; the per-pair work (the brackets of a
block's vertices, the edges' crossings with the normals, the edges' pieces in the cells) runs in
compiled loops (numba). The only Python loop is over groups of :data:`GROUP` (or
:data:`TIMED_GROUP`) blocks of stations in the foot search, with a deadline check after each
(:class:`Deadline`).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry

from busplan.core.errors import TimeLimitError
from busplan.core.geometry import FloatArray, ReferencePath
from busplan.core.kernels import kernel

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

TOL = 1e-9  # [m] merge gap / tie tolerance of interval endpoints
BLOCK = 32  # stations per block of the bracket search
CHUNK = 16  # consecutive ring vertices per chunk of the bracket search
MONOTONE = 0.9  # largest bound on κ·e for which d_j(v) is taken as monotone over a block
GROUP = 64  # blocks per step between two deadline checks (~200 m at h = 0.1 m)
#: Blocks per step when a deadline is set: ~25 m of stations at h = 0.1 m between two checks, so
#: that a time limit is seen within a short stretch of road rather than one :data:`GROUP`.
TIMED_GROUP = 8


@dataclass(frozen=True)
class Deadline:
    """A ``time.perf_counter()`` value after which the corridor build stops."""

    at: float
    s_min: float

    def check(self, stage: str, s_done: float) -> None:
        """Raise :class:`TimeLimitError` if the deadline has passed; ``stage`` has covered the
        stations s_min..s_done [m]."""
        if time.perf_counter() > self.at:
            raise TimeLimitError(
                f"time limit reached while building corridors "
                f"({stage}: s = {self.s_min:.2f}–{s_done:.2f} m done)"
            )


@dataclass(frozen=True)
class Frame:
    """The station grid and its normal segments. Index n + 1 is a virtual station s_n + h beyond the
    grid, so that a foot at s_n has a bracket; ``reach_l``/``reach_r`` cover the grid only."""

    stations: FloatArray  # (n+2,) s_0..s_n, s_n + h [m]
    p: FloatArray  # (n+2, 2) γ(s_j) [m]
    nrm: FloatArray  # (n+2, 2) left normals
    kappa: FloatArray  # (n+2,) κ(s_j) [1/m]
    kappa_cell: FloatArray  # (n+1,) the larger-|κ| of κ_j, κ_{j+1} [1/m]
    cols: FloatArray  # (4, n+2) rows p_x, p_y, τ_x, τ_y (one gather per look-up)
    reach_l: FloatArray  # (n+1,) left end t of each normal segment [m]
    reach_r: FloatArray  # (n+1,) right end −t of each normal segment [m]

    @classmethod
    def of(
        cls, path: ReferencePath, stations: FloatArray, lateral_range: float, singular_margin: float
    ) -> Frame:
        """Normal segments t ∈ [−reach_r, reach_l] at ``stations``: reach R = ``lateral_range`` [m],
        cut to μ/|κ| (μ = ``singular_margin``) on the inside of a curve."""
        s = np.r_[stations, stations[-1] + (stations[1] - stations[0])]
        p, tau, kappa = path.position(s), path.tangent(s), path.curvature(s)
        k = kappa[:-1]
        cap = np.divide(singular_margin, np.abs(k), out=np.full_like(k, np.inf), where=k != 0)
        return cls(
            stations=s,
            p=p,
            nrm=np.stack([-tau[:, 1], tau[:, 0]], axis=1),
            kappa=kappa,
            kappa_cell=np.where(np.abs(kappa[:-1]) >= np.abs(kappa[1:]), kappa[:-1], kappa[1:]),
            cols=np.ascontiguousarray(np.r_[p.T, tau.T]),
            reach_l=np.where(k > 0, np.minimum(lateral_range, cap), lateral_range),
            reach_r=np.where(k < 0, np.minimum(lateral_range, cap), lateral_range),
        )

    @property
    def n(self) -> int:
        """Number of cells [s_j, s_{j+1}] of the grid."""
        return len(self.stations) - 2

    @property
    def h(self) -> float:
        """Grid spacing [m]."""
        return float(self.stations[1] - self.stations[0])

    def ahead(self, x: FloatArray, y: FloatArray, j: IntArray) -> FloatArray:
        """d_j(x) [m]."""
        px, py, tx, ty = np.take(self.cols, j, axis=1)
        return (x - px) * tx + (y - py) * ty

    def local(self, x: FloatArray, y: FloatArray, j: IntArray) -> tuple[FloatArray, FloatArray]:
        """(d_j(x), e_j(x)) [m]."""
        px, py, tx, ty = np.take(self.cols, j, axis=1)
        dx, dy = x - px, y - py
        return dx * tx + dy * ty, dy * tx - dx * ty

    def segment_ends(self) -> tuple[FloatArray, FloatArray]:
        """(right, left) ends of the normal segments of the grid, (n+1, 2) each [m]."""
        p, nrm = self.p[:-1], self.nrm[:-1]
        return p - self.reach_r[:, None] * nrm, p + self.reach_l[:, None] * nrm


@dataclass(frozen=True)
class Boundary:
    """The boundary rings (exteriors and holes) of the polygons of several geometries ("parts"),
    edges split to length ≤ max_edge. Vertex v starts the edge v → nxt[v]."""

    x: FloatArray  # (V,) ring vertices [m], closing duplicates dropped
    y: FloatArray  # (V,)
    nxt: IntArray  # (V,) next vertex on the same ring
    prev: IntArray  # (V,) previous vertex on the same ring
    part: IntArray  # (V,) index of the geometry the vertex belongs to
    chunks: IntArray  # (C+1,) chunk i holds vertices chunks[i] .. chunks[i+1] − 1 of one ring

    @classmethod
    def of(cls, geoms: Sequence[BaseGeometry], max_edge: float) -> Boundary:
        """The rings of the polygons of ``geoms``, each edge P → Q of length L > max_edge split into
        m = ⌈L / max_edge⌉ equal parts at P + ((i L/m) / L)(Q − P), i = 1..m − 1 (as
        ``shapely.segmentize``, to the last bit)."""
        polys, owner = [], []
        for index, g in enumerate(geoms):
            parts = shapely.get_parts(g)
            parts = parts[shapely.get_type_id(parts) == 3]
            polys.append(parts)
            owner.append(np.full(len(parts), index, dtype=np.intp))
        rings, poly = shapely.get_rings(np.concatenate(polys), return_index=True)
        xy, ring = shapely.get_coordinates(rings, return_index=True)
        link = np.flatnonzero(ring[1:] == ring[:-1])  # edges P → Q within a ring
        px, py = xy[link, 0], xy[link, 1]
        dx, dy = xy[link + 1, 0] - px, xy[link + 1, 1] - py
        length = np.sqrt(dx * dx + dy * dy)
        m = np.where(length > max_edge, np.ceil(length / max_edge), 1.0).astype(np.intp)
        i, e = _expand(np.zeros_like(m), m, np.arange(len(m)))
        frac = (i * (length / m)[e]) / np.where(i > 0, length[e], 1.0)
        x, y = px[e] + frac * dx[e], py[e] + frac * dy[e]
        size = np.bincount(ring[link], weights=m, minlength=len(rings)).astype(np.intp)
        keep = size > 0
        size, part = size[keep], np.concatenate(owner)[poly[keep]] if keep.any() else np.zeros(0, np.intp)
        first = np.cumsum(size) - size
        last = first + size - 1
        V = len(x)
        nxt, prev = np.arange(1, V + 1), np.arange(-1, V - 1)
        nxt[last], prev[first] = first, last
        offset, ring_first = _expand(np.zeros_like(size), -(-size // CHUNK), first)
        chunks = np.r_[ring_first + CHUNK * offset, V]
        return cls(x=x, y=y, nxt=nxt, prev=prev, part=np.repeat(part, size), chunks=chunks)

    def points(self, k: IntArray) -> FloatArray:
        """Vertices ``k`` as an (len(k), 2) array [m]."""
        return np.stack([self.x[k], self.y[k]], axis=1)


@dataclass(frozen=True)
class Feet:
    """Foot points (s, t) [m] of boundary vertices, with the bracket j (s ∈ [s_j, s_{j+1}]), the
    offsets d_j, d_{j+1} [m] of the vertex, and whether d was proven monotone around the bracket."""

    vertex: IntArray
    bracket: IntArray
    s: FloatArray
    t: FloatArray
    d0: FloatArray
    d1: FloatArray
    mono: BoolArray


@dataclass(frozen=True)
class Edges:
    """Boundary edges v → w = nxt[v] mapped to (s, t) [m] by the feet of both ends in one branch,
    with the stations j_lo..j_hi whose normals the edge may cross."""

    v: IntArray
    sv: FloatArray
    tv: FloatArray
    sw: FloatArray
    tw: FloatArray
    j_lo: IntArray
    j_hi: IntArray


# ---------------------------------------------------------------------- foot points
def find_feet(
    b: Boundary, f: Frame, path: ReferencePath, reach: float, singular_margin: float, clock: Deadline
) -> Feet:
    """Every foot with |t| ≤ ``reach`` [m] of every vertex on the stations s_0..s_n + h: its bracket
    (:func:`_brackets`), then Newton's method from the estimate of :func:`_first_foot`.

    The blocks of stations are processed up to :data:`GROUP` at a time (:data:`TIMED_GROUP` when a
    deadline is set), with a deadline check after each step."""
    n_blocks = -(-(len(f.stations) - 1) // BLOCK)
    if len(b.x) == 0:
        none = np.zeros(0)
        return Feet(np.zeros(0, np.intp), np.zeros(0, np.intp), none, none, none, none, np.zeros(0, bool))
    start = b.chunks[:-1]
    x0, x1 = np.minimum.reduceat(b.x, start), np.maximum.reduceat(b.x, start)
    y0, y1 = np.minimum.reduceat(b.y, start), np.maximum.reduceat(b.y, start)
    centre, rho = np.stack([0.5 * (x0 + x1), 0.5 * (y0 + y1)], axis=1), 0.5 * np.hypot(x1 - x0, y1 - y0)
    from scipy.spatial import cKDTree  # imported when corridors are first cut, not at start-up

    tree = cKDTree(centre)
    out = []
    group = GROUP if clock.at == math.inf else TIMED_GROUP
    steps = np.array_split(np.arange(n_blocks), -(-n_blocks // group))
    for blocks in steps:
        k, j, d0, d1, e0, mono = _brackets(b, f, blocks, tree, centre, rho, reach, singular_margin)
        hint = _first_foot(f, j, d0, e0, max(1.0 - singular_margin, 1e-3))
        s, t = path.to_road(b.points(k), s_hint=hint, iterations=2)
        within = np.flatnonzero(np.abs(t) <= reach)
        out.append([a[within] for a in (k, j, s, t, d0, d1, mono)])
        clock.check("foot points", float(f.stations[min((blocks[-1] + 1) * BLOCK, f.n)]))
    k, j, s, t, d0, d1, mono = (np.concatenate(a) for a in zip(*out, strict=True))
    return Feet(k, j, s, t, d0, d1, mono)


def _first_foot(f: Frame, j: IntArray, d: FloatArray, e: FloatArray, q_min: float) -> FloatArray:
    """Foot estimate [m] in bracket j of a point at offsets (d, e) from station j: d = ∫ q ds over
    [s_j, s] with q = 1 − κe, so s − s_j ≈ d / (1 − κ̄ e) with κ̄ the mean curvature over that stretch
    (κ linear in s between the stations; q ≥ ``q_min``), kept in the bracket. Its error is ~1e-5 m
    where κ changes fast, so that Newton's method converges in two steps."""
    k0, dk = f.kappa[j], (f.kappa[j + 1] - f.kappa[j]) / f.h
    ds = d / np.maximum(1.0 - k0 * e, q_min)
    ds = d / np.maximum(1.0 - (k0 + 0.5 * dk * ds) * e, q_min)
    return np.clip(f.stations[j] + ds, f.stations[j], f.stations[j + 1])


def _brackets(
    b: Boundary,
    f: Frame,
    blocks: IntArray,
    tree: cKDTree,
    centre: FloatArray,
    rho: FloatArray,
    reach: float,
    mu: float,
) -> tuple[IntArray, IntArray, FloatArray, FloatArray, FloatArray, BoolArray]:
    """(vertex, bracket j, d_j, d_{j+1}, e_j, monotone) of the feet with |t| ≤ ``reach`` in ``blocks``.

    Block i holds the brackets a_i .. e_i − 1 (stations a_i = B·i .. e_i). Its stations lie within
    r_i of the centre c = p_{(a_i+e_i)/2}, and their headings within θ_i of the centre's. For a chunk
    of vertices within ρ of its centre m, and v in the chunk, s in the block:
    e(s) = (v − γ(s))·n(s) ≤ ±(m − c)·n_c + |m − c| θ_i + ρ + r_i =: T± (|n(s) − n_c| ≤ θ_i), so
    κ(s) e(s) ≤ K⁺ T⁺ and −κ(s) e(s) ≤ K⁻ T⁻ with K± the largest ±κ of the block. Where both are below
    :data:`MONOTONE`, d_j(v) decreases over the block: a vertex with d_a ≥ 0 > d_e has its bracket at
    the linear interpolation of d between a and e, checked, else bisected. Elsewhere every station
    is tested. A foot with |t| ≤ reach lies within reach + r_i + h of c, which bounds the k-d tree
    query."""
    n1 = len(f.stations) - 1
    a = blocks * BLOCK
    e = np.minimum(a + BLOCK, n1)
    idx = np.minimum(a[:, None] + np.arange(BLOCK + 1), e[:, None])  # (blocks, B+1) stations
    mid = (a + e) // 2
    c = f.p[mid]
    r = np.hypot(*(f.p[idx] - c[:, None, :]).transpose(2, 0, 1)).max(axis=1)
    cos = (f.nrm[idx] * f.nrm[mid][:, None, :]).sum(axis=2)
    sin = f.nrm[idx][..., 1] * f.nrm[mid][:, None, 0] - f.nrm[idx][..., 0] * f.nrm[mid][:, None, 1]
    theta = np.abs(np.arctan2(sin, cos)).max(axis=1)
    k_pos = np.maximum(f.kappa[idx].max(axis=1), 0.0)
    k_neg = np.maximum(-f.kappa[idx].min(axis=1), 0.0)
    # curving one way over the whole block: the inside (side ±1) and the least curvature there
    k_min, k_max = f.kappa[idx].min(axis=1), f.kappa[idx].max(axis=1)
    side = np.where(k_min > 0.0, 1.0, -1.0)
    k_in = np.where(k_min > 0.0, k_min, np.where(k_max < 0.0, -k_max, 0.0))
    h = f.h
    from scipy.spatial import cKDTree

    pairs = cKDTree(c).sparse_distance_matrix(
        tree, reach + float(r.max()) + float(rho.max()) + h, output_type="ndarray"
    )
    i, g, dist = pairs["i"].astype(np.intp), pairs["j"].astype(np.intp), pairs["v"]
    near = np.flatnonzero(dist <= reach + r[i] + rho[g] + h)
    i, g, dist = i[near], g[near], dist[near]
    mx, my, rh = centre[g, 0], centre[g, 1], rho[g]
    across = (mx - c[i, 0]) * f.nrm[mid[i], 0] + (my - c[i, 1]) * f.nrm[mid[i], 1]
    spread = dist * theta[i] + rh + r[i]
    mono = (k_pos[i] * (across + spread) < MONOTONE) & (k_neg[i] * (spread - across) < MONOTONE)
    da = f.ahead(mx, my, a[i])
    # where d_j is monotone, a foot needs a vertex of the chunk ahead of a_i and one behind e_i
    keep = (da + rh >= -1e-6) & (f.ahead(mx, my, e[i]) - rh < 1e-6)
    # elsewhere, |∂d/∂s| = |1 − κe| ≤ 1 + K|e| bounds how far behind or ahead of a_i a foot can lie,
    # and a chunk beyond the inside reach μ/κ of all the block's stations (by a margin) has no foot
    # that matters (no crossing of a normal segment, no piece inside a cell's interval)
    slope = 1.0 + np.maximum(k_pos[i], k_neg[i]) * (dist + rh + r[i])
    beyond = (k_in[i] > 0.0) & (side[i] * across - spread >= mu / np.maximum(k_in[i], 1e-300) + 0.5)
    keep = np.where(mono, keep, (np.abs(da) <= (e[i] - a[i]) * h * slope + rh) & ~beyond)
    i, g, mono = i[keep], g[keep], mono[keep]

    return _pair_brackets(b.chunks, g, i, mono, a, e, b.x, b.y, f.cols, int(np.ceil(np.log2(BLOCK))))


@kernel("I1, I1, I1, B1, I1, I1, F1, F1, F2, i8")
def _pair_brackets(
    chunks: IntArray,
    g: IntArray,
    blk: IntArray,
    mono: BoolArray,
    a: IntArray,
    e: IntArray,
    x: FloatArray,
    y: FloatArray,
    cols: FloatArray,
    bisect_steps: int,
) -> tuple[IntArray, IntArray, FloatArray, FloatArray, FloatArray, BoolArray]:
    """The feet of the vertices of chunk g[q] in block blk[q] (brackets a..e − 1) for each pair q:
    (vertex, bracket j, d_j, d_{j+1}, e_j, monotone). Where d is monotone over the block (mono[q]),
    a vertex with d_a ≥ 0 > d_e has its bracket at the linear interpolation of d between a and e,
    moved by one station where it is off by one, else bisected; elsewhere every bracket of the
    block is tested. d_j(v) = (v − p_j)·τ_j, e_j(v) = (v − p_j)·n_j (``cols``: p_x, p_y, τ_x, τ_y)."""
    total = 0
    for q in range(g.shape[0]):
        size = chunks[g[q] + 1] - chunks[g[q]]
        total += size if mono[q] else size * max(e[blk[q]] - a[blk[q]], 0)
    k_out = np.empty(total, dtype=np.intp)
    j_out = np.empty(total, dtype=np.intp)
    d0_out, d1_out, e0_out = np.empty(total), np.empty(total), np.empty(total)
    mono_out = np.empty(total, dtype=np.bool_)
    m = 0
    for q in range(g.shape[0]):
        lo, hi = a[blk[q]], e[blk[q]]
        for k in range(chunks[g[q]], chunks[g[q] + 1]):
            vx, vy = x[k], y[k]
            if mono[q]:
                da = (vx - cols[0, lo]) * cols[2, lo] + (vy - cols[1, lo]) * cols[3, lo]
                de = (vx - cols[0, hi]) * cols[2, hi] + (vy - cols[1, hi]) * cols[3, hi]
                if not (da >= 0.0 and de < 0.0):
                    continue
                j = min(lo + int((hi - lo) * (da / (da - de))), hi - 1)
                for attempt in range(2):
                    dx, dy = vx - cols[0, j], vy - cols[1, j]
                    d0 = dx * cols[2, j] + dy * cols[3, j]
                    e0 = dy * cols[2, j] - dx * cols[3, j]
                    d1 = (vx - cols[0, j + 1]) * cols[2, j + 1] + (vy - cols[1, j + 1]) * cols[3, j + 1]
                    if attempt == 1:
                        break
                    back = d0 < 0.0
                    step = j - int(back) + int((not back) and d1 >= 0.0)
                    step = min(max(step, lo), hi - 1)
                    if step == j:
                        break
                    j = step  # the interpolation is off by one station near a bracket end
                if d0 < 0.0 or d1 >= 0.0:
                    lo_m, hi_m = (lo, j) if d0 < 0.0 else (j + 1, hi)
                    for _ in range(bisect_steps):
                        half = (lo_m + hi_m) // 2
                        fwd = (vx - cols[0, half]) * cols[2, half] + (vy - cols[1, half]) * cols[
                            3, half
                        ] >= 0.0
                        lo_m, hi_m = (half, hi_m) if fwd else (lo_m, half)
                    j = lo_m
                    dx, dy = vx - cols[0, j], vy - cols[1, j]
                    d0 = dx * cols[2, j] + dy * cols[3, j]
                    e0 = dy * cols[2, j] - dx * cols[3, j]
                    d1 = (vx - cols[0, j + 1]) * cols[2, j + 1] + (vy - cols[1, j + 1]) * cols[3, j + 1]
                k_out[m], j_out[m], d0_out[m], d1_out[m], e0_out[m], mono_out[m] = k, j, d0, d1, e0, True
                m += 1
            else:
                for j in range(lo, hi):
                    dx, dy = vx - cols[0, j], vy - cols[1, j]
                    d0 = dx * cols[2, j] + dy * cols[3, j]
                    d1 = (vx - cols[0, j + 1]) * cols[2, j + 1] + (vy - cols[1, j + 1]) * cols[3, j + 1]
                    if d0 >= 0.0 and d1 < 0.0:
                        e0 = dy * cols[2, j] - dx * cols[3, j]
                        k_out[m], j_out[m], d0_out[m], d1_out[m], e0_out[m] = k, j, d0, d1, e0
                        mono_out[m] = False
                        m += 1
    return k_out[:m], j_out[:m], d0_out[:m], d1_out[:m], e0_out[:m], mono_out[:m]


def _expand(start: IntArray, stop: IntArray, label: IntArray) -> tuple[IntArray, IntArray]:
    """The integers start[i] .. stop[i] − 1 of all i, each with label[i]."""
    count = np.maximum(stop - start, 0)
    rep = np.repeat(np.arange(len(start)), count)
    offset = np.arange(len(rep)) - np.repeat(np.cumsum(count) - count, count)
    return start[rep] + offset, label[rep]


def edge_feet(
    b: Boundary, feet: Feet, f: Frame, path: ReferencePath, max_edge: float, lateral_range: float, mu: float
) -> Edges:
    """Each edge v → w once per branch, unless both ends lie beyond ±R (R = ``lateral_range`` [m]) on
    the same side: from every foot of v, with w's foot in the same branch (its bracket within J of
    v's, J = ⌈max_edge / ((1 − μ) h)⌉ + 1, the most brackets an edge can span within reach; any for
    μ = 1), else w
    projected from v's foot; and from every foot of w whose v has no foot in that branch on the grid
    (v's foot lies before s_0 or after s_n + h), v projected from w's foot. Feet of |t| > R + max_edge
    start no edge (both its ends lie beyond R).

    Stations to test for crossings: with both brackets from monotone offsets, d_j(v) d_j(w) ≤ 0 only
    for j in (min(j_v, j_w), max(j_v, j_w)] and where d_j vanishes (|d_j| ≤ 1e-9 m is kept too, for
    edges along a normal), i.e. at a bracket's ends; otherwise every station from the one at or
    before min(s_v, s_w) to the one after max(s_v, s_w)."""
    none = np.zeros(0, np.intp)
    if len(feet.vertex) == 0:
        return Edges(none, *(np.zeros(0),) * 4, none, none)
    J = int(np.ceil(max_edge / ((1.0 - mu) * f.h))) + 1 if mu < 1.0 else len(f.stations)
    order = np.argsort(feet.vertex * len(f.stations) + feet.bracket, kind="stable")
    vertex, bracket, s, t = feet.vertex[order], feet.bracket[order], feet.s[order], feet.t[order]
    d0, d1, mono = feet.d0[order], feet.d1[order], feet.mono[order]
    count = np.bincount(vertex, minlength=len(b.x))
    first = np.cumsum(count) - count

    def nearest(other: IntArray) -> tuple[IntArray, BoolArray]:
        """The foot of each vertex ``other`` with the bracket nearest ``bracket``; whether within J."""
        c = count[other]
        pick = np.minimum(first[other], len(vertex) - 1)
        multi = np.flatnonzero(c > 1)  # vertices near two branches
        if len(multi):
            cand, i = _expand(first[other[multi]], first[other[multi]] + c[multi], multi)
            best = np.lexsort((np.abs(bracket[cand] - bracket[i]), i))
            head = best[np.r_[True, i[best][1:] != i[best][:-1]]]
            pick[i[head]] = cand[head]
        return pick, (c > 0) & (np.abs(bracket[pick] - bracket) <= J)

    inner = np.abs(t) <= lateral_range + max_edge
    pick, matched = nearest(b.nxt[vertex])
    sw, tw = s[pick], t[pick]
    project = ~matched & inner
    if project.any():
        sw[project], tw[project] = path.to_road(
            b.points(b.nxt[vertex[project]]), s_hint=s[project], iterations=3
        )
    exact = matched & mono & mono[pick]
    jv, jw = bracket, bracket[pick]
    zero0 = (np.abs(d0) <= TOL) | (np.abs(d0[pick]) <= TOL)
    zero1 = (np.abs(d1) <= TOL) | (np.abs(d1[pick]) <= TOL)
    j_lo = np.where(exact, np.minimum(jv, jw) + 1 - zero0, -1)
    j_hi = np.where(exact, np.maximum(jv, jw) + zero1, -1)
    alone = ~nearest(b.prev[vertex])[1] & inner
    v2 = b.prev[vertex[alone]]
    sv2, tv2 = path.to_road(b.points(v2), s_hint=s[alone], iterations=3) if len(v2) else (np.zeros(0),) * 2
    v, sv, tv = np.r_[vertex, v2], np.r_[s, sv2], np.r_[t, tv2]
    sw, tw = np.r_[sw, s[alone]], np.r_[tw, t[alone]]
    j_lo, j_hi = np.r_[j_lo, np.full(len(v2), -1)], np.r_[j_hi, np.full(len(v2), -1)]
    wide = j_hi < 0
    s0, h = f.stations[0], f.h
    j_lo[wide] = np.floor((np.minimum(sv[wide], sw[wide]) - s0) / h)
    j_hi[wide] = np.floor((np.maximum(sv[wide], sw[wide]) - s0) / h) + 1
    R = lateral_range
    # a projected end farther than J brackets away lies on another branch: the edge crosses a fold
    # of the frame (1 − κt = 0), beyond the reach μ/|κ| of the stations around it
    keep = np.r_[matched | inner, np.ones(len(v2), bool)] & (np.abs(sw - sv) <= J * h)
    keep &= ~(((tv > R) & (tw > R)) | ((tv < -R) & (tw < -R)))
    return Edges(v[keep], sv[keep], tv[keep], sw[keep], tw[keep], j_lo[keep], j_hi[keep])


# ---------------------------------------------------------------------- step 1: station intervals
def segment_cuts(geom: BaseGeometry, f: Frame) -> tuple[IntArray, FloatArray]:
    """Station index and t [m] of the points of normal segment ∩ ``geom`` that can be extreme along
    the segment: its crossings with the boundary (an edge along the normal gives both its ends) and
    the segment's ends where they lie in ``geom`` (boundary included). Only segments and boundary
    edges whose bounding boxes overlap are tested."""
    right, left = f.segment_ends()
    lo, hi = np.minimum(right, left), np.maximum(right, left)
    x0, y0, x1, y1 = shapely.bounds(geom)
    near = np.flatnonzero((lo[:, 0] <= x1) & (hi[:, 0] >= x0) & (lo[:, 1] <= y1) & (hi[:, 1] >= y0))
    xy, ring = shapely.get_coordinates(shapely.get_rings(shapely.get_parts(geom)), return_index=True)
    link = np.flatnonzero(ring[1:] == ring[:-1])
    P, Q = xy[link], xy[link + 1]
    elo, ehi = np.minimum(P, Q), np.maximum(P, Q)
    meet = (lo[near, None, 0] <= ehi[None, :, 0]) & (hi[near, None, 0] >= elo[None, :, 0])
    meet &= (lo[near, None, 1] <= ehi[None, :, 1]) & (hi[near, None, 1] >= elo[None, :, 1])
    j, e = np.nonzero(meet)
    j = near[j]
    dP, tP = f.local(P[e, 0], P[e, 1], j)
    dQ, tQ = f.local(Q[e, 0], Q[e, 1], j)
    cross = (dP * dQ <= 0.0) & (dP != dQ)
    on = (np.abs(dP) <= TOL) & (np.abs(dQ) <= TOL)
    frac = dP[cross] / (dP[cross] - dQ[cross])
    st = np.concatenate([j[cross], j[on], j[on]])
    t = np.concatenate([tP[cross] + frac * (tQ[cross] - tP[cross]), tP[on], tQ[on]])
    inside = (t >= -f.reach_r[st]) & (t <= f.reach_l[st])
    st, t = st[inside], t[inside]
    ends = [
        (near[shapely.intersects_xy(geom, z[near, 0], z[near, 1])], side)
        for z, side in ((right, -1), (left, 1))
    ]
    return (
        np.concatenate([st, *(k for k, _ in ends)]),
        np.concatenate([t, *(f.reach_l[k] if side > 0 else -f.reach_r[k] for k, side in ends)]),
    )


def station_intervals(
    geoms: Sequence[BaseGeometry], b: Boundary, edges: Edges, f: Frame
) -> list[tuple[IntArray, FloatArray, FloatArray]]:
    """Per geometry, the disjoint free intervals [lo, hi] [m] of the normal segments, sorted by
    (station, lo), as arrays (station, lo, hi).

    Breakpoints on each segment are its two ends and its crossings with the boundary edges (at the
    stations of :class:`Edges`); a crossing is found by interpolating the offsets d_j of the edge's
    ends, exact to rounding, and an edge lying on the normal adds both its ends. Each piece between
    consecutive breakpoints is free iff its midpoint lies in the interior of its geometry; free
    pieces that touch are merged. Extra breakpoints only split pieces, so near-degenerate crossings
    (through a vertex, along an edge) are counted generously and cannot be missed."""
    n = f.n
    ck, ct, cflip = _crossings(edges.j_lo, edges.j_hi, edges.v, b.nxt, b.part, b.x, b.y, f.cols, n)
    stations = np.arange(n + 1)
    ends = [(g * (n + 1) + stations, t) for g in range(len(geoms)) for t in (-f.reach_r, f.reach_l)]
    key = np.concatenate([*(k for k, _ in ends), ck])
    t = np.concatenate([*(t for _, t in ends), ct])
    flip = np.r_[np.zeros(2 * len(geoms) * (n + 1), bool), cflip]
    st = key % (n + 1)
    inside = np.flatnonzero((t >= -f.reach_r[st]) & (t <= f.reach_l[st]))
    key, t, flip = key[inside], t[inside], flip[inside]
    order = np.lexsort((t, key))
    key, t, flip = key[order], t[order], flip[order]
    # a breakpoint flips inside/outside if it is a proper crossing at least 1e-6 m from the others
    gap = np.r_[np.inf, np.where(key[1:] == key[:-1], t[1:] - t[:-1], np.inf), np.inf]
    flip &= (gap[:-1] > 1e-6) & (gap[1:] > 1e-6)
    same = np.flatnonzero((key[1:] == key[:-1]) & (t[1:] - t[:-1] > 1e-12))
    key, lo, hi, flip = key[same], t[same], t[same + 1], flip[same]
    free = _classify(geoms, f, key, lo, hi, ~flip)
    key, lo, hi = key[free], lo[free], hi[free]
    if len(key):
        new = np.r_[True, (key[1:] != key[:-1]) | (lo[1:] > hi[:-1] + TOL)]
        first = np.flatnonzero(new)
        key, lo, hi = key[first], lo[first], np.maximum.reduceat(hi, first)
    cut = np.searchsorted(key, np.arange(len(geoms) + 1) * (n + 1))
    return [(key[z0:z1] % (n + 1), lo[z0:z1], hi[z0:z1]) for z0, z1 in itertools.pairwise(cut)]


@kernel("I1, I1, I1, I1, I1, F1, F1, F2, i8")
def _crossings(
    j_lo: IntArray,
    j_hi: IntArray,
    v: IntArray,
    nxt: IntArray,
    part: IntArray,
    x: FloatArray,
    y: FloatArray,
    cols: FloatArray,
    n: int,
) -> tuple[IntArray, FloatArray, BoolArray]:
    """The breakpoints that the edges v → nxt[v] put on the normal segments of their stations
    max(j_lo, 0)..min(j_hi, n): (key = part·(n + 1) + station, t [m], whether it flips inside and
    outside). With the ends' offsets (d_P, t_P), (d_Q, t_Q) from station j (``cols``: p_x, p_y, τ_x,
    τ_y), an edge with d_P d_Q ≤ 0 ≠ d_P − d_Q crosses the normal at t_P + d_P/(d_P − d_Q)·(t_Q − t_P),
    a flip if d_P d_Q < 0 and |d_P − d_Q| ≥ 1e-3·|Q − P| (transversal, angle > 1e-3 rad); an edge
    along the normal (|d_P|, |d_Q| ≤ TOL) adds both its ends. The crossings come first, then the
    ends along the normal, t_P then t_Q."""
    n_cross = n_on = 0
    for pass_ in range(2):
        if pass_ == 1:
            key = np.empty(n_cross + 2 * n_on, dtype=np.intp)
            t = np.empty(n_cross + 2 * n_on)
            flip = np.zeros(n_cross + 2 * n_on, dtype=np.bool_)
            q_cross, q_on = 0, n_cross
        for e in range(v.shape[0]):
            a, b = v[e], nxt[v[e]]
            for j in range(max(j_lo[e], 0), min(j_hi[e], n) + 1):
                px, py, tx, ty = cols[0, j], cols[1, j], cols[2, j], cols[3, j]
                dx, dy = x[a] - px, y[a] - py
                dP, tP = dx * tx + dy * ty, dy * tx - dx * ty
                dx, dy = x[b] - px, y[b] - py
                dQ, tQ = dx * tx + dy * ty, dy * tx - dx * ty
                cross = dP * dQ <= 0.0 and dP != dQ
                on = abs(dP) <= TOL and abs(dQ) <= TOL
                if pass_ == 0:
                    n_cross += cross
                    n_on += on
                    continue
                k = part[a] * (n + 1) + j
                if cross:
                    key[q_cross] = k
                    t[q_cross] = tP + dP / (dP - dQ) * (tQ - tP)
                    flip[q_cross] = dP * dQ < 0.0 and abs(dP - dQ) >= 1e-3 * math.hypot(
                        x[b] - x[a], y[b] - y[a]
                    )
                    q_cross += 1
                if on:
                    key[q_on], t[q_on] = k, tP
                    key[q_on + n_on], t[q_on + n_on] = k, tQ
                    q_on += 1
    return key, t, flip


def _classify(
    geoms: Sequence[BaseGeometry], f: Frame, key: IntArray, lo: FloatArray, hi: FloatArray, anchor: BoolArray
) -> BoolArray:
    """Whether each piece [lo, hi] of the normal segments (sorted by key = part·(n+1) + station, then
    lo) has its midpoint in the interior of its part's geometry. Pieces after a breakpoint that
    flips inside/outside take the opposite of the piece before; the others (``anchor``, e.g. the
    first of each segment) and the last of each segment are tested by ``shapely.contains_xy``, and a
    segment whose last piece disagrees with the alternation is tested piece by piece."""
    n1 = len(f.stations) - 1
    if len(key) == 0:
        return np.zeros(0, bool)
    last = np.r_[key[1:] != key[:-1], True]
    group = np.cumsum(anchor) - 1
    start = np.flatnonzero(anchor)
    odd = ((np.arange(len(key)) - start[group]) & 1).astype(bool)

    def contains(sel: IntArray) -> BoolArray:
        mid = 0.5 * (lo[sel] + hi[sel])
        px, py, tx, ty = np.take(f.cols, key[sel] % n1, axis=1)
        x, y = px - mid * ty, py + mid * tx  # γ + mid·n, n = (−τ_y, τ_x)
        part = key[sel] // n1
        out = np.zeros(len(sel), bool)
        for g, geom in enumerate(geoms):
            here = np.flatnonzero(part == g)
            out[here] = shapely.contains_xy(geom, x[here], y[here])
        return out

    test = np.flatnonzero(anchor | last)
    tested = contains(test)
    at_anchor = np.zeros(len(key), bool)
    at_anchor[test] = tested
    free = at_anchor[start][group] ^ odd
    wrong = test[last[test] & (tested != free[test])]
    if len(wrong):  # a segment with a crossing that does not alternate: test all its pieces
        redo = np.flatnonzero(np.isin(key, key[wrong]))
        free[redo] = contains(redo)
    return free


@kernel("F1, I1, F1")
def scatter_min(target: FloatArray, index: IntArray, values: FloatArray) -> None:
    """target[index[i]] = min(target[index[i]], values[i]) for every i, in place, NaN propagating
    (``np.minimum.at``)."""
    for i in range(index.shape[0]):
        k = index[i]
        v = values[i]
        if v < target[k] or v != v:
            target[k] = v


@kernel("F1, I1, F1")
def scatter_max(target: FloatArray, index: IntArray, values: FloatArray) -> None:
    """target[index[i]] = max(target[index[i]], values[i]) for every i, in place, NaN propagating
    (``np.maximum.at``)."""
    for i in range(index.shape[0]):
        k = index[i]
        v = values[i]
        if v > target[k] or v != v:
            target[k] = v


# ---------------------------------------------------------------------- step 3: cells
def clear_cells(
    b: Boundary, edges: Edges, f: Frame, cl: FloatArray, cu: FloatArray, singular_margin: float
) -> None:
    """Tighten the cell bounds (cl, cu) [m], shape (parts, n), in place so that no boundary piece of
    a part lies inside its cells' intervals (step 3 of :meth:`Corridors.build`): each edge is cut at
    the normals of the cell ends, each piece's t-range [a, b] widened by the bend bound δ
    (:func:`_cell_pieces`); an edge within one cell is a single piece."""
    flat_l, flat_u = cl.reshape(-1), cu.reshape(-1)
    v = edges.v
    w = b.nxt[v]
    cg, c, k, lo, hi = _cell_pieces(
        edges.sv, edges.tv, edges.sw, edges.tw, b.x[v], b.y[v], b.x[w], b.y[w], b.part[v], f.stations,
        f.cols, f.n, f.h, f.kappa, f.kappa_cell, singular_margin, flat_l, flat_u,
    )  # fmt: skip
    _clear(flat_l, flat_u, cg, c, v[k], edges.sv[k], lo, hi, b, f.stations)


@kernel()
def _bend(kap: float, a: float, b: float, ds: float, mu: float) -> float:
    """The bend bound δ = 2|κ| (q_max² Δs² + 2 (b − a)²) / (8 q_min) [m] of a straight edge whose exact
    projections span Δs = ``ds`` in s and [a, b] in t, at curvature κ, q = 1 − κt (q_min ≥ 1 − μ)."""
    qa, qb = 1.0 - kap * a, 1.0 - kap * b
    q_min = max(min(qa, qb), 1.0 - mu)
    q_max = max(qa, qb)
    return 2.0 * abs(kap) * (q_max * q_max * (ds * ds) + 2.0 * ((b - a) * (b - a))) / (8.0 * q_min)


@kernel()
def _bulge(k0: float, k1: float, h: float, a: float, b: float, delta: float) -> tuple[float, float]:
    """How far below a and above b [m] the image of a straight edge between the normals of a cell
    (curvatures κ₀, κ₁ at its ends, κ linear between, spacing h) may reach, given the exact t of its
    piece's ends, a ≤ b, and its bend bound δ.

    Along the image, t(s) of a straight line satisfies t'' = −[κ (q² + 2t'²) + κ' t t'] / q with
    q = 1 − κt. Where κ₀ and κ₁ have one sign, q > 0 and |κ'| |t| < 2√2 |κ|_min q_min (the
    discriminant of the bracket in |t'| is then negative), t'' has the sign of −κ for every t': the
    image is concave on a left curve (κ > 0), so it lies above its chord and reaches at most δ above b
    and nowhere below a, and convex on a right curve (at most δ below a). Otherwise (δ, δ)."""
    if k0 * k1 > 0.0:
        reach = max(abs(a), abs(b)) + delta
        q_min = 1.0 - max(abs(k0), abs(k1)) * reach
        if q_min > 0.0 and abs(k1 - k0) / h * reach < 2.0 * math.sqrt(2.0) * min(abs(k0), abs(k1)) * q_min:
            return (0.0, delta) if k0 > 0.0 else (delta, 0.0)
    return delta, delta


@kernel()
def _normal_crossing(
    vx: float, vy: float, wx: float, wy: float, cols: FloatArray, j: int
) -> tuple[bool, float]:
    """Whether the edge (vx, vy) → (wx, wy) crosses the normal line of station j, and at which t [m]:
    with the ends' offsets (d_P, t_P), (d_Q, t_Q) from the station, t_P + d_P/(d_P − d_Q)·(t_Q − t_P)
    where d_P d_Q ≤ 0 ≠ d_P − d_Q (``cols``: p_x, p_y, τ_x, τ_y)."""
    px, py, tx, ty = cols[0, j], cols[1, j], cols[2, j], cols[3, j]
    dx, dy = vx - px, vy - py
    dP, tP = dx * tx + dy * ty, dy * tx - dx * ty
    dx, dy = wx - px, wy - py
    dQ, tQ = dx * tx + dy * ty, dy * tx - dx * ty
    if dP * dQ <= 0.0 and dP != dQ:
        return True, tP + dP / (dP - dQ) * (tQ - tP)
    return False, 0.0


@kernel()
def _piece_ends(
    sv: float,
    tv: float,
    sw: float,
    tw: float,
    vx: float,
    vy: float,
    wx: float,
    wy: float,
    st: FloatArray,
    cols: FloatArray,
    c: int,
) -> tuple[float, float, float, float, bool]:
    """The piece in cell c of an edge (s, t) = (sv, tv) → (sw, tw) [m] (Cartesian (vx, vy) → (wx, wy))
    that spans more than one cell, sv ≠ sw: (u0, u1) along it, u = (s − s_v)/(s_w − s_v) clipped to
    [0, 1] (empty unless u1 > u0), the t [m] of its ends (the edge's own where u is 0 or 1, else its
    crossing with the normal, :func:`_normal_crossing`), and whether both were found (else the
    missing one is interpolated linearly in u)."""
    ds = sw - sv
    ua, ub = (st[c] - sv) / ds, (st[c + 1] - sv) / ds
    u0 = min(max(min(ua, ub), 0.0), 1.0)
    u1 = min(max(max(ua, ub), 0.0), 1.0)
    ta, tb = tv + u0 * (tw - tv), tv + u1 * (tw - tv)
    exact = True
    for end in range(2):
        u = u0 if end == 0 else u1
        if u1 <= u0 or u == 0.0 or u == 1.0:
            continue
        found, t = _normal_crossing(vx, vy, wx, wy, cols, c if u == ua else c + 1)
        if not found:
            exact = False
        elif end == 0:
            ta = t
        else:
            tb = t
    return u0, u1, ta, tb, exact


@kernel()
def _edge_bend(tv: float, tw: float, ds: float, kappa_cell: FloatArray, c0: int, c1: int, mu: float) -> float:
    """The bend bound of :func:`_bend` for a whole edge from t = tv to tw [m] over ds in s [m] across
    the cells c0..c1, at their largest |κ| on either side of the reference (q = 1 ± |κ| max|t|)."""
    kap = 0.0
    for c in range(c0, c1 + 1):
        kap = max(kap, abs(kappa_cell[c]))
    far = kap * max(abs(tv), abs(tw))
    q_min, q_max, dt = max(1.0 - far, 1.0 - mu), 1.0 + far, tw - tv
    return 2.0 * kap * (q_max * q_max * (ds * ds) + 2.0 * (dt * dt)) / (8.0 * q_min)


@kernel("F1, F1, F1, F1, F1, F1, F1, F1, I1, F1, F2, i8, f8, F1, F1, f8, F1, F1")
def _cell_pieces(
    sv: FloatArray,
    tv: FloatArray,
    sw: FloatArray,
    tw: FloatArray,
    vx: FloatArray,
    vy: FloatArray,
    wx: FloatArray,
    wy: FloatArray,
    part: IntArray,
    st: FloatArray,
    cols: FloatArray,
    n: int,
    h: float,
    kappa: FloatArray,
    kappa_cell: FloatArray,
    mu: float,
    cl: FloatArray,
    cu: FloatArray,
) -> tuple[IntArray, IntArray, IntArray, FloatArray, FloatArray]:
    """The pieces of the edges (s, t) = (sv, tv) → (sw, tw) [m] (Cartesian ends (vx, vy) → (wx, wy))
    in the cells they cross that enter their part's cell interval: (flat cell index part·n + c, cell
    c, edge, and the piece's widened t-range a', b').

    An edge within one cell [s_c, s_c+1] is one piece; another is cut at the normals of the cells
    c0..c1 of its s-range (clipped to the grid), and its piece in cell c runs from its end or its
    exact crossing with normal c (:func:`_normal_crossing`) to its end or its crossing with normal
    c + 1 (a flat edge, s_v = s_w, is whole in its cell). A piece is then a straight edge with exact
    projections at both ends: with Δs and [a, b] its extent in s and t, in a cell of (larger-|κ|)
    curvature κ, its image lies within [a − δ, b + δ], δ the bend bound of :func:`_bend`, and on one
    side of [a, b] only where :func:`_bulge` shows it concave or convex. Where a crossing is not
    found (a frame folding near its singular distance), the piece's end is interpolated linearly in s
    between the edge's ends, and δ is the whole edge's, at the largest |κ| of its cells, on both
    sides (so for a flat edge). A piece [a', b'] so widened enters the interval if b' > cl + TOL and
    a' < cu − TOL."""
    m = sv.shape[0]
    s0 = st[0]
    first = np.empty(m, dtype=np.intp)
    last = np.empty(m, dtype=np.intp)
    single = np.empty(m, dtype=np.bool_)
    total = 0
    for e in range(m):
        s_lo, s_hi = min(sv[e], sw[e]), max(sv[e], sw[e])
        if not (math.isfinite(s_lo) and math.isfinite(s_hi)):
            first[e], last[e], single[e] = 0, -1, False
            continue
        c0 = math.floor(min(max((s_lo - s0) / h, -1.0), n + 1.0))
        c1 = math.floor(min(max((s_hi - s0) / h, -1.0), n + 1.0))
        one = c0 == c1 and 0 <= c0 < n and s_lo >= st[c0] and s_hi <= st[c0 + 1]
        single[e] = one
        first[e], last[e] = (c0, c0) if one else (max(c0, 0), min(c1, n - 1))
        total += max(last[e] - first[e] + 1, 0)
    cg = np.empty(total, dtype=np.intp)
    cell = np.empty(total, dtype=np.intp)
    edge = np.empty(total, dtype=np.intp)
    lo = np.empty(total)
    hi = np.empty(total)
    q = 0
    for e in range(m):
        ds = sw[e] - sv[e]
        flat = ds == 0.0
        whole = -1.0  # the whole edge's bend bound, made when a crossing is not found
        for c in range(first[e], last[e] + 1):
            curved = True  # a piece with exact ends whose bulge may be one-sided (:func:`_bulge`)
            if single[e]:
                ta, tb = tv[e], tw[e]
                delta = _bend(kappa_cell[c], min(ta, tb), max(ta, tb), ds, mu)
            elif flat:
                if not (sv[e] >= st[c] and sv[e] <= st[c + 1]):
                    continue
                ta, tb = tv[e], tw[e]
                delta = _bend(kappa_cell[c], min(ta, tb), max(ta, tb), 0.0, mu)
                curved = False
            else:
                u0, u1, ta, tb, exact = _piece_ends(
                    sv[e], tv[e], sw[e], tw[e], vx[e], vy[e], wx[e], wy[e], st, cols, c
                )
                if not u1 > u0:
                    continue
                if exact:
                    delta = _bend(kappa_cell[c], min(ta, tb), max(ta, tb), ds * (u1 - u0), mu)
                else:
                    if whole < 0.0:
                        whole = _edge_bend(tv[e], tw[e], ds, kappa_cell, first[e], last[e], mu)
                    delta = whole
                    curved = False
            a, b = min(ta, tb), max(ta, tb)
            below, above = _bulge(kappa[c], kappa[c + 1], h, a, b, delta) if curved else (delta, delta)
            a, b = a - below, b + above
            g = part[e] * n + c
            if b > cl[g] + TOL and a < cu[g] - TOL:
                cg[q], cell[q], edge[q], lo[q], hi[q] = g, c, e, a, b
                q += 1
    return cg[:q], cell[:q], edge[:q], lo[:q], hi[:q]


def _clear(
    cl: FloatArray,
    cu: FloatArray,
    cg: IntArray,
    c: IntArray,
    k: IntArray,
    sk: FloatArray,
    a: FloatArray,
    b: FloatArray,
    ring: Boundary,
    stations: FloatArray,
) -> None:
    """Tighten the cell intervals (cl, cu) in place so that no boundary piece lies inside them.

    Piece i is the part of edge k[i] (starting at the vertex with foot station sk[i]) in cell c[i]
    (index cg[i] into cl, cu), with t-range [a[i], b[i]]. Pieces of consecutive edges of a ring
    meeting at a vertex inside the cell form one chain (labelled by pointer doubling); a chain
    reaching the upper bound caps it at the chain's lowest t, one reaching the lower bound raises it
    to the highest t, one reaching both closes the cell, and one reaching neither is moved out on the
    side of the midpoint."""
    m = len(cg)
    if m == 0:
        return
    V = len(ring.x)
    key = cg.astype(np.int64) * V + k
    order = np.argsort(key, kind="stable")
    skey = key[order]
    want = cg.astype(np.int64) * V + ring.prev[k]
    j = np.minimum(np.searchsorted(skey, want), m - 1)
    found = (skey[j] == want) & (sk >= stations[c]) & (sk <= stations[c + 1])
    pred = np.where(found, order[j], np.arange(m))
    head, low = pred.copy(), np.arange(m)
    for _ in range(int(np.ceil(np.log2(m))) + 1):
        low = np.minimum(low, low[head])
        up = head[head]
        if np.array_equal(up, head):
            break
        head = up
    chain = np.where(pred[head] == head, head, low)  # chains: their head; cycles: their least member
    top = np.bincount(chain, weights=b >= cu[cg] - TOL, minlength=m) > 0
    bottom = np.bincount(chain, weights=a <= cl[cg] + TOL, minlength=m) > 0
    lo_t, hi_t = np.full(m, np.inf), np.full(m, -np.inf)
    scatter_min(lo_t, chain, a)
    scatter_max(hi_t, chain, b)
    g = np.flatnonzero(chain == np.arange(m))  # one label per chain
    cc, top, bottom, lo_t, hi_t = cg[g], top[g], bottom[g], lo_t[g], hi_t[g]
    above = np.where(top | bottom, top, lo_t + hi_t > cl[cc] + cu[cc])
    cross = top & bottom
    scatter_min(cu, cc[above & ~cross], lo_t[above & ~cross])
    scatter_max(cl, cc[~above & ~cross], hi_t[~above & ~cross])
    cl[cc[cross]] = np.inf
