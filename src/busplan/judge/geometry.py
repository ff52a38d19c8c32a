"""Exact planar geometry of the Cartesian judge (:mod:`busplan.judge.verify`, docs/design.md §7).

**Regions.** A region G (allowed or drivable space) is prepared once (:class:`Region`, kept per
scenario by :mod:`busplan.judge.space`): the prepared GEOS geometry, its boundary ∂G cut into
segments ≤ ``_PIECE`` with a k-d tree of their midpoints (point distances, :class:`Segments`) and a
uniform grid of the same midpoints (box queries: a segment of half-length ≤ h meeting a box has its
midpoint in the box grown by h).

**Rectangles against a region (numpy, no GEOS polygon per pose).** A bus rectangle P at a pose is tested
against the segments of ∂G near it: consecutive poses are taken in chunks of ``CHUNK``, each chunk's
rectangles lie in one oriented box, and the grid gives the segments within a margin of each box.
For a segment [a, b] and a rectangle with centre o, axes e₁, e₂ and half sides A, B, write
p = (a − o)·(e₁, e₂), d = (b − a)·(e₁, e₂) in the rectangle's frame:

- the segment meets the open rectangle iff the projections overlap strictly on the three separating axes
  e₁, e₂ and the segment normal: max/min of p₁, p₁ + d₁ straddle (−A, A), likewise for B, and
  |d₁p₂ − d₂p₁| < A|d₂| + B|d₁| (exact: two convex sets are disjoint iff one of these axes separates);
- P ⊆ G iff no segment of ∂G meets the open rectangle and P's centre lies in G (the open rectangle is
  connected, so it lies wholly in G's interior or wholly outside G);
- for a segment disjoint from P, dist(P, segment) = min(dist of a, b to P, dist of P's corners to the
  segment): the distance between two disjoint convex polygons is attained at a vertex of one of them.

**Depth.** δ(P, G) = sup_{p ∈ P} dist(p, G): exact corner depths, a certified upper bound where ∂G cuts
one corner off by a convex chain (:meth:`Rects.chain_bound`), and buffer containment for the rest
(:func:`max_depth`).

The swept area is in :mod:`busplan.judge.swept`.
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry.base import BaseGeometry

from busplan.core.buckets import bucket_order
from busplan.core.kernels import kernel

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
Mask = NDArray[np.bool_]

_DEPTH_RESOLUTION = 1e-4  # width of the certified bracket of every depth measure [m]
_QUAD_SEGS = 64  # buffer segments per quarter circle
_CHORD_FACTOR = math.cos(math.pi / (4 * _QUAD_SEGS))  # buffer(r) ⊇ true buffer(r·factor)
_EDGE_SAMPLE = 0.5  # spacing of the edge points that give a lower bound of a depth [m]
_PIECE = 1.0  # boundaries are cut into pieces ≤ this for the exact point-to-segment distance [m]
_CLIP_MARGIN = 0.05  # extra margin when clipping a region around the polygons it is tested against [m]
CHUNK = 16  # consecutive poses whose rectangles share one box in the boundary-segment query
_BOX_SLACK = 1e-9  # a chunk's box is grown by this, so that rounding never drops a touching segment [m]
_BOUND_SLACK = 1e-9  # a depth bound within this of the lower bound (rounding) certifies it [m]
_FAR = 1e-9  # a boundary piece this close to the far edges of a rectangle touches them [m]


# ---------------------------------------------------------------------------------------- regions
class Segments:
    """Exact Euclidean distance [m] from points to a set of segments [a_j, b_j].

    A k-d tree holds the segment midpoints m_j. A segment of half-length ≤ h lies at distance
    ≥ |p − m_j| − h from p, so the minimum over the segments whose midpoints lie within d + h of p is
    exact for any d ≥ the true distance. First the K = 16 nearest segments give such a d for every point;
    where a farther midpoint is still within d + h, the points are re-queried with as many neighbours
    as the tree counts in that ball.
    """

    def __init__(self, a: FloatArray, b: FloatArray) -> None:
        keep = np.any(a != b, axis=1)
        self.a = a[keep]
        self.ab = (b - a)[keep]
        self.len2 = np.einsum("ij,ij->i", self.ab, self.ab)
        self.half = 0.5 * float(np.sqrt(self.len2.max())) if len(self.a) else 0.0

    @cached_property
    def tree(self) -> cKDTree | None:
        """The k-d tree of the midpoints, built on the first distance query (a path whose bodies stay
        inside the region never needs it)."""
        from scipy.spatial import cKDTree

        return cKDTree(self.a + 0.5 * self.ab) if len(self.a) else None

    def _nearest(self, tree: cKDTree, p: FloatArray, k: int, bound: float) -> tuple[FloatArray, FloatArray]:
        """Distance to the nearest of the (at most) k segments whose midpoints are nearest and within
        ``bound``, and the k-th midpoint distance (inf when fewer than k lie within the bound)."""
        dk, ik = tree.query(p, k=k, distance_upper_bound=bound)
        dk, ik = dk.reshape(len(p), k), ik.reshape(len(p), k)
        missing = ik >= len(self.a)
        ik = np.where(missing, 0, ik)
        rel = p[:, None, :] - self.a[ik]
        ab = self.ab[ik]
        t = np.clip(np.einsum("ijk,ijk->ij", rel, ab) / self.len2[ik], 0.0, 1.0)
        d = np.hypot(*np.moveaxis(rel - t[..., None] * ab, -1, 0))
        return np.where(missing, np.inf, d).min(axis=1), dk[:, -1]

    def distance(self, p: FloatArray, cap: float = math.inf) -> FloatArray:
        """Distance of each point (n×2) to the nearest segment [m]; exact where it is < ``cap``, and
        some value ≥ cap elsewhere (a cap speeds up a search for the minimum)."""
        m = len(self.a)
        if self.tree is None or len(p) == 0:
            return np.full(len(p), np.inf)
        bound = cap + self.half
        best, kth = self._nearest(self.tree, p, min(16, m), bound)
        radius = np.minimum(best, cap) + self.half
        todo = np.flatnonzero((kth < radius) & (best > 0.0))
        if todo.size:
            count = np.asarray(self.tree.query_ball_point(p[todo], radius[todo], return_length=True))
            bucket = np.minimum(m, 2 ** np.ceil(np.log2(np.maximum(count, 1))).astype(np.intp))
            for k in np.unique(bucket):
                sel = todo[bucket == k]
                near, _ = self._nearest(self.tree, p[sel], int(k), float(radius[sel].max()))
                best[sel] = np.minimum(best[sel], near)
        return best


class Region:
    """A planar region G (prepared) with its boundary ∂G cut into segments ≤ ``_PIECE``: a k-d tree of
    their midpoints (:class:`Segments`) and a uniform grid of the same midpoints for box queries
    (:class:`_MidpointGrid`)."""

    def __init__(self, geom: BaseGeometry) -> None:
        self.geom = geom
        shapely.prepare(geom)
        parts = shapely.get_parts(geom)
        parts = parts[shapely.get_type_id(parts) == shapely.GeometryType.POLYGON]
        rings = shapely.segmentize(shapely.get_rings(parts), _PIECE)
        xy, ring = shapely.get_coordinates(rings, return_index=True)
        same = ring[1:] == ring[:-1]
        self.segments = Segments(xy[:-1][same], xy[1:][same])
        self.grid = _MidpointGrid(self.segments.a + 0.5 * self.segments.ab)

    def near_boxes(
        self, x0: FloatArray, y0: FloatArray, x1: FloatArray, y1: FloatArray
    ) -> tuple[IntArray, IntArray]:
        """(box, segment) pairs, sorted, holding every segment that meets one of the axis-aligned boxes
        [x0, x1] × [y0, y1]: the segments whose midpoints lie in the box grown by their largest
        half-length (a segment meeting the box has its midpoint within that of the box)."""
        reach = self.segments.half + _BOX_SLACK
        return self.grid.query(x0 - reach, y0 - reach, x1 + reach, y1 + reach)

    def distance(self, p: FloatArray) -> FloatArray:
        """dist(p, G) for points p (n×2) [m]: 0 inside, the distance to the boundary outside."""
        d = np.zeros(len(p))
        out = ~shapely.contains_xy(self.geom, p[:, 0], p[:, 1])
        d[out] = self.segments.distance(p[out])
        return d


class _MidpointGrid:
    """Points (m×2) [m] bucketed in a uniform grid of square cells (side ≥ 2 m, and no more than ~4
    cells per point), for the points in axis-aligned boxes (compiled: :func:`_grid_buckets`,
    :func:`_grid_query`)."""

    def __init__(self, points: FloatArray) -> None:
        m = len(points)
        lo = points.min(axis=0) if m else np.zeros(2)
        hi = points.max(axis=0) if m else np.zeros(2)
        width, height = float(hi[0] - lo[0]), float(hi[1] - lo[1])
        self.cell = max(2.0, math.sqrt(width * height / (4.0 * max(m, 1))))
        self.x0, self.y0 = float(lo[0]), float(lo[1])
        self.nx = int(width // self.cell) + 1
        self.ny = int(height // self.cell) + 1
        self.start, self.order = _grid_buckets(
            np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1]),
            self.x0, self.y0, self.cell, self.nx, self.ny,
        )  # fmt: skip
        self.x, self.y = np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1])

    def query(
        self, x0: FloatArray, y0: FloatArray, x1: FloatArray, y1: FloatArray
    ) -> tuple[IntArray, IntArray]:
        """(box, point) pairs, sorted, of the points inside each box [x0, x1] × [y0, y1] (closed)."""
        return _grid_query(
            self.start, self.order, self.x, self.y, self.x0, self.y0, self.cell, self.nx, self.ny,
            *(np.ascontiguousarray(v, dtype=np.float64) for v in (x0, y0, x1, y1)),
        )  # fmt: skip


@kernel("F1, F1, f8, f8, f8, i8, i8")
def _grid_buckets(
    x: FloatArray, y: FloatArray, x0: float, y0: float, cell: float, nx: int, ny: int
) -> tuple[IntArray, IntArray]:
    """Counting sort of the points by cell (ix + nx·iy): cell c holds order[start[c]:start[c + 1]]."""
    m = x.shape[0]
    key = np.empty(m, dtype=np.intp)
    for k in range(m):
        ix = min(max(int((x[k] - x0) // cell), 0), nx - 1)
        iy = min(max(int((y[k] - y0) // cell), 0), ny - 1)
        key[k] = ix + nx * iy
    return bucket_order(key, nx * ny)


@kernel("I1, I1, F1, F1, f8, f8, f8, i8, i8, F1, F1, F1, F1")
def _grid_query(
    start: IntArray,
    order: IntArray,
    x: FloatArray,
    y: FloatArray,
    gx0: float,
    gy0: float,
    cell: float,
    nx: int,
    ny: int,
    x0: FloatArray,
    y0: FloatArray,
    x1: FloatArray,
    y1: FloatArray,
) -> tuple[IntArray, IntArray]:
    """For each box q, the points of the cells it overlaps that lie in [x0, x1] × [y0, y1], in
    ascending index (two passes: count, then fill)."""
    n_box = x0.shape[0]
    count = 0
    out_box = np.empty(0, dtype=np.intp)
    out_pt = np.empty(0, dtype=np.intp)
    for pass_ in range(2):
        if pass_ == 1:
            out_box = np.empty(count, dtype=np.intp)
            out_pt = np.empty(count, dtype=np.intp)
        q = 0
        for b in range(n_box):
            if not (x1[b] >= x0[b] and y1[b] >= y0[b]):
                continue
            # cell ranges, clamped as floats first (a box far off the grid stays in range)
            i0 = int(min(max((x0[b] - gx0) // cell, 0.0), nx - 1.0))
            i1 = int(min(max((x1[b] - gx0) // cell, 0.0), nx - 1.0))
            j0 = int(min(max((y0[b] - gy0) // cell, 0.0), ny - 1.0))
            j1 = int(min(max((y1[b] - gy0) // cell, 0.0), ny - 1.0))
            first = q
            for j in range(j0, j1 + 1):
                for i in range(i0, i1 + 1):
                    c = i + nx * j
                    for t in range(start[c], start[c + 1]):
                        k = order[t]
                        if x0[b] <= x[k] <= x1[b] and y0[b] <= y[k] <= y1[b]:
                            if pass_ == 1:
                                out_box[q], out_pt[q] = b, k
                            q += 1
            if pass_ == 1:
                out_pt[first:q].sort()
        count = q
    return out_box, out_pt


# ---------------------------------------------------------------------------------------- rectangles
def outline_at(outline: FloatArray, x: FloatArray, y: FloatArray, heading: FloatArray) -> FloatArray:
    """Corners of a vehicle-frame outline (k×2) [m] placed at n poses: an (n, k, 2) array [m]."""
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    px = x[:, None] + c * outline[:, 0] - s * outline[:, 1]
    py = y[:, None] + s * outline[:, 0] + c * outline[:, 1]
    return np.stack([px, py], axis=-1)


class Pairs(NamedTuple):
    """Candidate (rectangle, boundary segment) pairs: every segment within ``margin`` [m] of a
    rectangle is among them (with others farther away)."""

    rect: IntArray
    seg: IntArray
    margin: float


class _Chain(NamedTuple):
    """The pieces of ∂G inside the rectangles of :meth:`Rects.chain_bound`, each in its rectangle's
    frame [m], sorted by rectangle, then by boundary segment (ring order)."""

    m: int  # number of rectangles
    body: IntArray  # position of each piece's rectangle among them
    seg: IntArray  # the boundary segment each piece is cut from
    px: FloatArray  # segment start p [m]
    py: FloatArray
    dx: FloatArray  # segment direction d = b − a [m]
    dy: FloatArray
    ax: FloatArray  # piece start (the segment clipped to the closed rectangle) [m]
    ay: FloatArray
    bx: FloatArray  # piece end [m]
    by: FloatArray
    kx: FloatArray  # the outside corner c of the piece's rectangle [m]
    ky: FloatArray


def _in_frame(
    cx: FloatArray, cy: FloatArray, c: FloatArray, s: FloatArray, segs: Segments, seg: IntArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Segment starts p and directions d in frames with origins (cx, cy) and axes (c, s), one per
    segment index in ``seg``."""
    ax, ay = segs.a[seg, 0] - cx, segs.a[seg, 1] - cy
    dx, dy = segs.ab[seg, 0], segs.ab[seg, 1]
    return ax * c + ay * s, -ax * s + ay * c, dx * c + dy * s, -dx * s + dy * c


def _meets(
    px: FloatArray, py: FloatArray, dx: FloatArray, dy: FloatArray, a: ArrayLike, b: ArrayLike, *, open_: bool
) -> Mask:
    """The segments p + t·d (t ∈ [0, 1], rectangle frame) meeting the rectangle |x| ≤ a, |y| ≤ b (its
    interior if ``open_``): overlap on the three separating axes x, y and the segment normal."""
    qx, qy = px + dx, py + dy
    a, b = np.asarray(a), np.asarray(b)
    if open_:
        return np.asarray(
            (np.maximum(px, qx) > -a)
            & (np.minimum(px, qx) < a)
            & (np.maximum(py, qy) > -b)
            & (np.minimum(py, qy) < b)
            & (np.abs(dx * py - dy * px) < a * np.abs(dy) + b * np.abs(dx))
        )
    return np.asarray(
        (np.maximum(px, qx) >= -a)
        & (np.minimum(px, qx) <= a)
        & (np.maximum(py, qy) >= -b)
        & (np.minimum(py, qy) <= b)
        & (np.abs(dx * py - dy * px) <= a * np.abs(dy) + b * np.abs(dx))
    )


class Rects:
    """The vehicle-frame rectangle ``outline`` (4×2, counter-clockwise) at n poses x, y [m], heading
    [rad]: corners (n, 4, 2) [m], centres, axes and half sides A, B [m]."""

    def __init__(self, outline: FloatArray, x: FloatArray, y: FloatArray, heading: FloatArray) -> None:
        lo, hi = outline.min(axis=0), outline.max(axis=0)
        mid = 0.5 * (lo + hi)
        self.half_a, self.half_b = (float(v) for v in 0.5 * (hi - lo))
        self.local = outline - mid  # the corners in each rectangle's frame
        self.cos, self.sin = np.cos(heading), np.sin(heading)
        self.cx = x + self.cos * mid[0] - self.sin * mid[1]
        self.cy = y + self.sin * mid[0] + self.cos * mid[1]
        self.corners = outline_at(outline, x, y, heading)
        self._box_cache: tuple[FloatArray, ...] | None = None

    def __len__(self) -> int:
        return len(self.cx)

    @property
    def _box(self) -> tuple[FloatArray, ...]:
        """Chunk boxes: centre x, y, axes cos, sin, half sides (each chunk's rectangles lie inside)."""
        if self._box_cache is None:
            n = len(self)
            m = -(-n // CHUNK)
            pts = self.corners[np.minimum(np.arange(m * CHUNK), n - 1)].reshape(m, 4 * CHUNK, 2)
            k = np.minimum(np.arange(m) * CHUNK + CHUNK // 2, n - 1)
            c, s = self.cos[k][:, None], self.sin[k][:, None]
            u = pts[..., 0] * c + pts[..., 1] * s
            w = -pts[..., 0] * s + pts[..., 1] * c
            um, wm = 0.5 * (u.min(axis=1) + u.max(axis=1)), 0.5 * (w.min(axis=1) + w.max(axis=1))
            c, s = c[:, 0], s[:, 0]
            self._box_cache = (
                um * c - wm * s,
                um * s + wm * c,
                c,
                s,
                u.max(axis=1) - um + _BOX_SLACK,
                w.max(axis=1) - wm + _BOX_SLACK,
            )
        return self._box_cache

    def polygons(self, idx: IntArray) -> NDArray[np.object_]:
        """GEOS polygons of the rectangles ``idx``."""
        return np.asarray(shapely.polygons(self.corners[idx]), dtype=object)

    def _chunk_pairs(self, region: Region, margin: float) -> tuple[IntArray, IntArray]:
        """The chunks and boundary segments of ``region`` that meet the chunk's box grown by ``margin``
        [m] (≥ 0; so every segment within the margin of a rectangle of the chunk): the box's envelope
        (:meth:`Region.near_boxes`), then the three-axis test against the grown box."""
        cx, cy, c, s, ha, hb = self._box
        ha, hb = ha + margin, hb + margin
        ex, ey = np.abs(c) * ha + np.abs(s) * hb, np.abs(s) * ha + np.abs(c) * hb
        chunk, seg = region.near_boxes(cx - ex, cy - ey, cx + ex, cy + ey)
        keep = np.empty(len(chunk), dtype=bool)
        segs = region.segments
        _boxes_meet(cx, cy, c, s, segs.a, segs.ab, chunk, seg, ha, hb, keep)
        return chunk[keep], seg[keep]

    def _expand(self, chunk: IntArray, seg: IntArray, margin: float) -> Pairs:
        """Each (chunk, segment) pair as the pairs of the chunk's rectangles with the segment."""
        rect = (chunk[:, None] * CHUNK + np.arange(CHUNK)).ravel()
        seg = np.repeat(seg, CHUNK)
        inside = rect < len(self)
        return Pairs(rect[inside], seg[inside], margin)

    def pairs(self, region: Region, margin: float) -> Pairs:
        """Pairs of rectangles and boundary segments of ``region`` holding all within ``margin`` [m]."""
        return self._expand(*self._chunk_pairs(region, margin), margin)

    def _frame(self, pairs: Pairs, segs: Segments) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Each pair's segment start p and direction d in its rectangle's frame (centre origin)."""
        r = pairs.rect
        return _in_frame(self.cx[r], self.cy[r], self.cos[r], self.sin[r], segs, pairs.seg)

    def inside(self, region: Region, pairs: Pairs) -> Mask:
        """Per rectangle: P ⊆ G (no boundary segment meets the open rectangle, and its centre is in G).
        ``pairs`` must hold every segment of ∂G that meets a rectangle (any margin ≥ 0).

        G's point test runs once per run of rectangles that share their side of ∂G
        (:func:`_shared_sides`): two open rectangles that overlap and that no segment of ∂G meets
        have a connected union disjoint from ∂G, so both lie in G or both outside it."""
        out = np.zeros(len(self), dtype=bool)
        segs = region.segments
        _mark_met(
            self.cx, self.cy, self.cos, self.sin, segs.a, segs.ab, pairs.rect, pairs.seg, self.half_a,
            self.half_b, out,
        )  # fmt: skip
        side = np.empty(len(self), dtype=np.intp)
        _shared_sides(self.cx, self.cy, self.cos, self.sin, self.half_a, self.half_b, out, side)
        return centres_in(region, self.cx, self.cy, out, side)

    def distance(self, pairs: Pairs, segs: Segments, cap: float = math.inf) -> FloatArray:
        """dist(rectangle, segment) [m] of each pair (see :func:`_rect_distance`), or inf where the
        separation along one of the three axes x, y and the segment normal (a lower bound of the
        distance) exceeds ``cap`` (compiled: :func:`_pair_distances`)."""
        out = np.empty(len(pairs.rect))
        _pair_distances(
            self.cx, self.cy, self.cos, self.sin, segs.a, segs.ab, segs.len2, pairs.rect, pairs.seg,
            self.half_a, self.half_b, float(cap) + _BOX_SLACK, out,
        )  # fmt: skip
        return out

    def clearance(self, region: Region, first: Pairs) -> float:
        """min over the rectangles of dist(rectangle, ∂G) [m], exact, for rectangles inside G.

        ``first``: pairs within some margin M > 0; the minimum d among them is exact if d ≤ M (every
        closer pair is among them). Otherwise, with an upper bound U ≥ the minimum (d, or the distance
        of the rectangles of the chunk whose box is nearest a segment within 4·M, 16·M, ... of the boxes):
        the pairs of chunk boxes within U of a segment hold the minimum, and of those only the pairs whose
        box is within U (the box's distance is a lower bound for its rectangles) are expanded."""
        segs = region.segments
        upper = float(self.distance(first, segs, first.margin).min()) if first.rect.size else math.inf
        margin = first.margin
        if upper <= margin or not len(segs.a):
            return upper
        cx, cy, c, s, ha, hb = self._box
        while True:
            margin = upper if math.isfinite(upper) else 4.0 * margin
            chunk, seg = self._chunk_pairs(region, margin)
            if chunk.size == 0:  # nothing within the margin: grow it
                upper = math.inf
                continue
            frame = _in_frame(cx[chunk], cy[chunk], c[chunk], s[chunk], segs, seg)
            lower = _rect_distance(*frame, ha[chunk], hb[chunk], segs.len2[seg])
            lower[_meets(*frame, ha[chunk], hb[chunk], open_=True)] = 0.0  # a segment crossing the box
            if not math.isfinite(upper):
                k = int(np.argmin(lower))
                upper = float(
                    self.distance(self._expand(chunk[k : k + 1], seg[k : k + 1], margin), segs).min()
                )
            if upper <= margin:
                near = lower <= upper + _BOX_SLACK
                return float(self.distance(self._expand(chunk[near], seg[near], upper), segs, upper).min())

    def chain_bound(self, idx: IntArray, pairs: Pairs, segs: Segments, corner_out: Mask) -> FloatArray:
        """An upper bound of δ(P, G) [m] for each rectangle P in ``idx`` (inf where none is certified).

        corner_out (len(idx), 4): which corners are outside G; ``pairs`` must hold every boundary
        segment meeting the rectangles. The bound applies where ∂G ∩ P is one convex chain cutting off
        the only outside corner c:

        - ∂G does not touch the two edges of P away from c, so they lie in G (they hold inside
          corners) and every ray from c into P ends in G, crossing ∂G;
        - the pieces of ∂G in P subtend angles at c that sum to ≤ π/2, the angle of P at c: every ray
          crosses exactly one piece, so ∂G ∩ P is a single chain from one edge at c to the other;
        - c lies on the same side of every piece, and consecutive pieces (consecutive segments of a
          ring, linked inside P) turn all away from c or all toward it.

        Turning away, the region H between the chain and its chord is convex and H ⊆ G, so dist(p, G) ≤
        dist(p, H), a convex function, largest over P ∖ G at one of its vertices (c, or points of the
        chain, at distance 0): δ(P, G) ≤ dist(c, chain) = min over pieces. Turning toward c (G not
        convex there), the chain bulges beyond its chord by at most σ (the largest distance of a chain
        vertex from the chord line) and, every piece advancing along the chord, is a graph over it: from
        p ∈ P ∖ G, straight across the chord line, the chain is at most dist(p, chord line) + σ away,
        and the feet of the triangle (c, chord) fall on the chord (its angles there are acute): δ(P, G) ≤
        dist(c, chord line) + σ."""
        chain = self._chain_pieces(idx, pairs, segs, corner_out)
        if chain.body.size == 0:  # no piece of ∂G in any of the rectangles: no chain bounds them
            return np.full(chain.m, np.inf)
        pieces = np.bincount(chain.body, minlength=chain.m)
        bad, side = self._cuts_one_corner(chain)
        not_chain, toward = _chain_turns(chain, side, pieces)
        bad |= not_chain
        dist = _convex_bound(chain)
        bulge, not_graph = _concave_bound(chain, toward)
        bad |= not_graph
        bound = np.where(toward, bulge, dist)
        return np.where((corner_out.sum(axis=1) == 1) & ~bad & (pieces > 0), bound, np.inf)

    def _chain_pieces(self, idx: IntArray, pairs: Pairs, segs: Segments, corner_out: Mask) -> _Chain:
        """Step 1 of :meth:`chain_bound`: the pieces of ∂G inside the rectangles ``idx`` (the pairs'
        segments clipped to each closed rectangle, Liang–Barsky) in the rectangle's frame [m], sorted by
        rectangle, then by segment index (ring order), with the rectangle's first outside corner c."""
        pos = np.full(len(self), -1)
        pos[idx] = np.arange(len(idx))
        sel = pos[pairs.rect] >= 0
        sub = Pairs(pairs.rect[sel], pairs.seg[sel], pairs.margin)
        px, py, dx, dy = self._frame(sub, segs)
        t0, t1 = _clip_to_rect(px, py, dx, dy, self.half_a, self.half_b)
        hit = np.flatnonzero(t0 <= t1)
        hit = hit[np.lexsort((sub.seg[hit], pos[sub.rect[hit]]))]  # by rectangle, then ring order
        body, seg = pos[sub.rect[hit]], sub.seg[hit]
        px, py, dx, dy = px[hit], py[hit], dx[hit], dy[hit]
        ax, ay = px + t0[hit] * dx, py + t0[hit] * dy
        bx, by = px + t1[hit] * dx, py + t1[hit] * dy
        kx, ky = self.local[np.argmax(corner_out, axis=1)].T
        return _Chain(len(idx), body, seg, px, py, dx, dy, ax, ay, bx, by, kx[body], ky[body])

    def _cuts_one_corner(self, chain: _Chain) -> tuple[Mask, FloatArray]:
        """Step 2 of :meth:`chain_bound`: per rectangle, whether its pieces fail to cut off the corner c
        alone (len m, True: no bound), and per piece the side of its line c lies on (sign, −1, 0 or 1).

        Not failed guarantees: no piece end within ``_FAR`` of the two edges away from c; the angles the
        pieces subtend at c sum to ≤ π/2 + ``_FAR`` [rad]; c strictly on the same side of every piece."""
        body, m, px, py, dx, dy = chain.body, chain.m, chain.px, chain.py, chain.dx, chain.dy
        kx, ky, ax, ay, bx, by = chain.kx, chain.ky, chain.ax, chain.ay, chain.bx, chain.by
        bad = np.zeros(m, dtype=bool)
        sx, sy = np.sign(kx), np.sign(ky)
        for ex, ey in ((ax, ay), (bx, by)):
            far = (sx * ex <= _FAR - self.half_a) | (sy * ey <= _FAR - self.half_b)
            bad[body[far]] = True
        ux, uy, vx, vy = ax - kx, ay - ky, bx - kx, by - ky
        angle = np.bincount(body, np.abs(np.arctan2(ux * vy - uy * vx, ux * vx + uy * vy)), minlength=m)
        bad |= angle > 0.5 * math.pi + _FAR
        side = np.sign(dx * (ky - py) - dy * (kx - px))  # c's side of each piece's line
        lo_side, hi_side = np.full(m, 2.0), np.full(m, -2.0)
        np.minimum.at(lo_side, body, side)
        np.maximum.at(hi_side, body, side)
        bad |= (lo_side != hi_side) | (lo_side == 0.0)
        return bad, side


# ---------------------------------------------------------------------------------------- chain bound
def rect_clearances(
    outline: FloatArray, region: Region, x: FloatArray, y: FloatArray, heading: FloatArray, cap: float
) -> FloatArray:
    """Per pose (x, y [m], heading [rad]) of the vehicle-frame rectangle ``outline``: min(dist(P, ∂G),
    cap) [m] where the rectangle P lies inside G, −1 where it does not (exact: :meth:`Rects.inside`
    and the pair distances of the boundary segments within ``cap`` > 0)."""
    out = np.full(len(x), float(cap))
    if len(x) == 0:
        return out
    rects = Rects(outline, x, y, heading)
    pairs = rects.pairs(region, cap)
    np.minimum.at(out, pairs.rect, rects.distance(pairs, region.segments, cap))
    out[~rects.inside(region, pairs)] = -1.0
    return out


def _clip_to_rect(
    px: FloatArray, py: FloatArray, dx: FloatArray, dy: FloatArray, half_a: float, half_b: float
) -> tuple[FloatArray, FloatArray]:
    """Liang–Barsky clip of the segments p + t·d, t ∈ [0, 1] (rectangle frame [m]), to the closed
    rectangle |x| ≤ half_a, |y| ≤ half_b [m]: the parameter range [t0, t1] inside it (t0 > t1: the
    segment misses the rectangle)."""
    t0, t1 = np.zeros(len(px)), np.ones(len(px))
    for q, d, h in ((px, dx, half_a), (py, dy, half_b)):
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ta, tb = (-h - q) / d, (h - q) / d
        flat = d == 0.0
        inside = np.abs(q) <= h
        t0 = np.maximum(t0, np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(ta, tb)))
        t1 = np.minimum(t1, np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(ta, tb)))
    return t0, t1


def _links(chain: _Chain) -> Mask:
    """Per pair of consecutive pieces (len − 1): the same rectangle, consecutive ring segments, and the
    first's end within ``_FAR`` [m] (L1) of the second's start."""
    body, seg = chain.body, chain.seg
    linked = np.abs(chain.bx[:-1] - chain.ax[1:]) + np.abs(chain.by[:-1] - chain.ay[1:]) <= _FAR
    return np.asarray((body[1:] == body[:-1]) & (seg[1:] == seg[:-1] + 1) & linked)


def _chain_turns(chain: _Chain, side: FloatArray, pieces: IntArray) -> tuple[Mask, Mask]:
    """Step 3 of :meth:`Rects.chain_bound`, per rectangle (``pieces``: its number of pieces): whether
    its pieces are not one chain of linked ring segments (:func:`_links`) turning one way only (True:
    no bound), and whether the chain turns toward c (G not convex there: :func:`_concave_bound`).

    The turn of consecutive pieces k, k + 1 is d_k × d_{k+1} [m²] times c's ``side`` of piece k: > 0
    toward c, < 0 away from it; a chain with both is not certified."""
    body, m, dx, dy = chain.body, chain.m, chain.dx, chain.dy
    nxt = _links(chain)
    bad = np.bincount(body[:-1][nxt], minlength=m) != pieces - 1  # not one chain of ring segments
    turn = (dx[:-1] * dy[1:] - dy[:-1] * dx[1:]) * side[:-1]
    toward, away = np.zeros(m, dtype=bool), np.zeros(m, dtype=bool)
    toward[body[:-1][nxt & (turn > 0.0)]] = True
    away[body[:-1][nxt & (turn < 0.0)]] = True
    return np.asarray(bad | (toward & away)), toward


def _convex_bound(chain: _Chain) -> FloatArray:
    """Step 4 of :meth:`Rects.chain_bound`, a chain turning away from c (or straight): dist(c, chain) =
    min over the pieces of |c − piece| [m] per rectangle (inf without pieces)."""
    ax, ay, bx, by = chain.ax, chain.ay, chain.bx, chain.by
    ux, uy = ax - chain.kx, ay - chain.ky
    dist = np.full(chain.m, np.inf)  # turning away from c (or straight): dist(c, chain)
    np.minimum.at(dist, chain.body, _to_segment(-ux, -uy, bx - ax, by - ay, (bx - ax) ** 2 + (by - ay) ** 2))
    return dist


def _concave_bound(chain: _Chain, toward: Mask) -> tuple[FloatArray, Mask]:
    """Step 5 of :meth:`Rects.chain_bound`, a chain turning toward c: dist(c, chord line) + σ [m] per
    rectangle (σ ≥ 0: the largest distance of a piece end beyond the chord, away from c), and where it
    is not certified (True: a zero-length chord, c on the chord line, or a chain turning toward c with a
    piece that does not advance along its chord, so not a graph over it)."""
    body, m, ax, ay, bx, by = chain.body, chain.m, chain.ax, chain.ay, chain.bx, chain.by
    start = np.flatnonzero(np.diff(body, prepend=-1))
    end = np.append(start[1:], len(body)) - 1
    ox, oy, wx, wy = np.zeros(m), np.zeros(m), np.zeros(m), np.ones(m)
    ox[body[start]], oy[body[start]] = ax[start], ay[start]
    wx[body[start]], wy[body[start]] = bx[end] - ax[start], by[end] - ay[start]
    norm = np.hypot(wx, wy)
    bad = norm == 0.0
    norm[norm == 0.0] = 1.0

    def across(qx: FloatArray, qy: FloatArray) -> FloatArray:
        """Signed distance of points of each piece's rectangle from its chord line [m]."""
        b = body
        return np.asarray((wx[b] * (qy - oy[b]) - wy[b] * (qx - ox[b])) / norm[b])

    c_side = across(chain.kx, chain.ky)
    bad[body[c_side == 0.0]] = True
    beyond = np.maximum(-np.sign(c_side) * across(ax, ay), -np.sign(c_side) * across(bx, by))
    sagitta = np.zeros(m)
    np.maximum.at(sagitta, body, np.maximum(beyond, 0.0))
    chord = np.zeros(m)
    chord[body] = np.abs(c_side)
    back = chain.dx * wx[body] + chain.dy * wy[body] <= 0.0  # a piece not advancing along the chord
    bad[body[toward[body] & back]] = True  # not a graph over the chord
    return chord + sagitta, bad


def _rect_distance(
    px: FloatArray,
    py: FloatArray,
    dx: FloatArray,
    dy: FloatArray,
    a: FloatArray | float,
    b: FloatArray | float,
    len2: FloatArray,
) -> FloatArray:
    """dist(rectangle |x| ≤ a, |y| ≤ b, segment p + t·d) [m] in the rectangle's frame, for segments not
    meeting its open interior: min(dist of the segment's ends to the rectangle, dist of the rectangle's
    corners to the segment), the distance of two disjoint convex polygons being attained at a vertex."""

    def to_rect(x: FloatArray, y: FloatArray) -> FloatArray:
        return np.asarray(np.hypot(np.maximum(np.abs(x) - a, 0.0), np.maximum(np.abs(y) - b, 0.0)))

    best = np.minimum(to_rect(px, py), to_rect(px + dx, py + dy))
    for sa, sb in ((1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)):
        best = np.minimum(best, _to_segment(sa * a - px, sb * b - py, dx, dy, len2))
    return np.asarray(best)


def _to_segment(
    rx: FloatArray, ry: FloatArray, dx: FloatArray, dy: FloatArray, len2: FloatArray
) -> FloatArray:
    """|r − t·d| for the t ∈ [0, 1] nearest to r (r: point minus segment start, d: segment vector)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(len2 > 0.0, np.clip((rx * dx + ry * dy) / len2, 0.0, 1.0), 0.0)
    return np.asarray(np.hypot(rx - t * dx, ry - t * dy))


@kernel()
def _frame_of(
    cx: FloatArray, cy: FloatArray, cos: FloatArray, sin: FloatArray, seg_a: FloatArray, seg_ab: FloatArray,
    r: int, j: int,
) -> tuple[float, float, float, float]:  # fmt: skip
    """:func:`_in_frame` of segment j in the frame of rectangle (or box) r: (p_x, p_y, d_x, d_y)."""
    c, s = cos[r], sin[r]
    ax, ay = seg_a[j, 0] - cx[r], seg_a[j, 1] - cy[r]
    return (
        ax * c + ay * s,
        -ax * s + ay * c,
        seg_ab[j, 0] * c + seg_ab[j, 1] * s,
        -seg_ab[j, 0] * s + seg_ab[j, 1] * c,
    )


@kernel()
def _meets_one(px: float, py: float, dx: float, dy: float, a: float, b: float, open_: bool) -> bool:
    """:func:`_meets` for one segment p + t·d and the rectangle |x| ≤ a, |y| ≤ b (open: its interior)."""
    qx, qy = px + dx, py + dy
    if open_:
        return (
            max(px, qx) > -a
            and min(px, qx) < a
            and max(py, qy) > -b
            and min(py, qy) < b
            and abs(dx * py - dy * px) < a * abs(dy) + b * abs(dx)
        )
    return (
        max(px, qx) >= -a
        and min(px, qx) <= a
        and max(py, qy) >= -b
        and min(py, qy) <= b
        and abs(dx * py - dy * px) <= a * abs(dy) + b * abs(dx)
    )


@kernel("F1, F1, F1, F1, F2, F2, I1, I1, F1, F1, B1")
def _boxes_meet(
    cx: FloatArray,
    cy: FloatArray,
    cos: FloatArray,
    sin: FloatArray,
    seg_a: FloatArray,
    seg_ab: FloatArray,
    box: IntArray,
    seg: IntArray,
    ha: FloatArray,
    hb: FloatArray,
    keep: Mask,
) -> None:
    """keep[k]: segment seg[k] meets the closed box box[k] (centre cx, cy, axes cos, sin, half sides
    ha, hb): :func:`_in_frame`, then :func:`_meets` without ``open_``, pair by pair."""
    for k in range(box.shape[0]):
        r, j = box[k], seg[k]
        px, py, dx, dy = _frame_of(cx, cy, cos, sin, seg_a, seg_ab, r, j)
        keep[k] = _meets_one(px, py, dx, dy, ha[r], hb[r], False)


def centres_in(region: Region, x: FloatArray, y: FloatArray, met: Mask, side: IntArray) -> Mask:
    """Per item (a rectangle or quadrilateral with centre x, y [m]): not ``met`` and its centre in G,
    with G's point test run only on the first item of each run (side[i]: the first of i's run, whose
    items share their side of ∂G: :func:`_shared_sides`)."""
    first = np.flatnonzero(~met & (side == np.arange(len(side))))
    centre_in = np.zeros(len(side), dtype=bool)
    centre_in[first] = shapely.contains_xy(region.geom, x[first], y[first])
    return ~met & centre_in[side]


#: A rectangle's centre shows that it overlaps the rectangle before it when it lies within this
#: fraction of that rectangle's half sides from its centre (far from the edges, so that rounding in the
#: transform cannot decide it).
_SHARE_FRACTION = 0.5


@kernel("F1, F1, F1, F1, f8, f8, B1, I1")
def _shared_sides(
    cx: FloatArray, cy: FloatArray, cos: FloatArray, sin: FloatArray, a: float, b: float, met: Mask,
    side: IntArray,
) -> None:  # fmt: skip
    """side[i] = the first rectangle of i's run: a run continues from i − 1 to i when neither is
    ``met`` (no segment of ∂G meets the open rectangle) and i's centre lies within
    :data:`_SHARE_FRACTION` of i − 1's half sides a, b from its centre (in i − 1's frame), so the
    two open rectangles overlap; every rectangle of a run is then on the same side of ∂G as the
    first. Rectangles that are met start their own run."""
    for i in range(cx.shape[0]):
        side[i] = i
        if i == 0 or met[i] or met[i - 1]:
            continue
        dx, dy = cx[i] - cx[i - 1], cy[i] - cy[i - 1]
        u = dx * cos[i - 1] + dy * sin[i - 1]
        v = -dx * sin[i - 1] + dy * cos[i - 1]
        if abs(u) <= _SHARE_FRACTION * a and abs(v) <= _SHARE_FRACTION * b:
            side[i] = side[i - 1]


@kernel("F1, F1, F1, F1, F2, F2, I1, I1, f8, f8, B1")
def _mark_met(
    cx: FloatArray,
    cy: FloatArray,
    cos: FloatArray,
    sin: FloatArray,
    seg_a: FloatArray,
    seg_ab: FloatArray,
    rect: IntArray,
    seg: IntArray,
    a: float,
    b: float,
    out: Mask,
) -> None:
    """out[r] = True for each pair (r, segment) whose segment meets the open rectangle r (half sides
    a, b): :func:`_in_frame`, then :func:`_meets` with ``open_``, pair by pair."""
    for k in range(rect.shape[0]):
        r, j = rect[k], seg[k]
        px, py, dx, dy = _frame_of(cx, cy, cos, sin, seg_a, seg_ab, r, j)
        if _meets_one(px, py, dx, dy, a, b, True):
            out[r] = True


@kernel("F1, F1, F1, F1, F2, F2, F1, I1, I1, f8, f8, f8, F1")
def _pair_distances(
    cx: FloatArray,
    cy: FloatArray,
    cos: FloatArray,
    sin: FloatArray,
    seg_a: FloatArray,
    seg_ab: FloatArray,
    len2: FloatArray,
    rect: IntArray,
    seg: IntArray,
    a: float,
    b: float,
    cap: float,
    out: FloatArray,
) -> None:
    """:meth:`Rects.distance` pair by pair: the separation along x, y and the segment's normal (a
    lower bound of the distance); above ``cap`` (slack included) inf, else :func:`_rect_distance`."""
    for k in range(rect.shape[0]):
        r, j = rect[k], seg[k]
        px, py, dx, dy = _frame_of(cx, cy, cos, sin, seg_a, seg_ab, r, j)
        qx, qy = px + dx, py + dy
        l2 = len2[j]
        gap = max(min(px, qx) - a, -a - max(px, qx))
        gap = max(gap, max(min(py, qy) - b, -b - max(py, qy)))
        gap = max(gap, (abs(dx * py - dy * px) - a * abs(dy) - b * abs(dx)) / math.sqrt(l2))
        if not gap <= cap:
            out[k] = math.inf
            continue
        best = min(
            math.hypot(max(abs(px) - a, 0.0), max(abs(py) - b, 0.0)),
            math.hypot(max(abs(qx) - a, 0.0), max(abs(qy) - b, 0.0)),
        )
        for sa, sb in ((1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)):
            rx, ry = sa * a - px, sb * b - py
            t = min(max((rx * dx + ry * dy) / l2, 0.0), 1.0) if l2 > 0.0 else 0.0
            best = min(best, math.hypot(rx - t * dx, ry - t * dy))
        out[k] = best


# ---------------------------------------------------------------------------------------- depth
class Depth(NamedTuple):
    """δ(P, G) over some polygons: value [m], the polygon attaining it and its deepest point (x, y)."""

    value: float
    pose: int | None
    point: tuple[float, float] | None


def _edge_points(corners: FloatArray, gap: float) -> FloatArray:
    """Points along the closed outline of each (k×2) polygon in ``corners`` (n, k, 2), corners included,
    at most ``gap`` [m] apart, in outline order: an (n, P, 2) array."""
    nxt = np.roll(corners, -1, axis=1)
    lengths = np.linalg.norm(nxt[0] - corners[0], axis=1)  # rigid: the same at every pose
    pieces = np.maximum(1, np.ceil(lengths / gap - 1e-9)).astype(np.intp)
    edge = np.repeat(np.arange(corners.shape[1]), pieces)
    frac = np.concatenate([np.arange(q) / q for q in pieces])[None, :, None]
    return np.asarray(corners[:, edge] + frac * (nxt[:, edge] - corners[:, edge]))


def _deepest(points: FloatArray, active: IntArray, region: Region) -> tuple[float, int, tuple[float, float]]:
    """The largest dist(point, G) over ``points`` (len(active), P, 2) of the polygons ``active``: its
    value [m], polygon and point."""
    flat = points.reshape(-1, 2)
    d = region.distance(flat)
    j = int(np.argmax(d))
    return float(d[j]), int(active[j // points.shape[1]]), (float(flat[j, 0]), float(flat[j, 1]))


def not_within(
    polys: NDArray[np.object_], active: IntArray, geom: BaseGeometry, r: float
) -> tuple[IntArray, BaseGeometry]:
    """The polygons among ``active`` not inside G ⊕ r, and that buffer (clipped near them)."""
    xmin, ymin, xmax, ymax = shapely.total_bounds(polys[active])
    m = r + _CLIP_MARGIN
    local = shapely.intersection(geom, shapely.box(xmin - m, ymin - m, xmax + m, ymax + m))
    grown = shapely.buffer(local, r, quad_segs=_QUAD_SEGS)
    shapely.prepare(grown)
    return active[~shapely.contains(grown, polys[active])], grown


def _certify(polys: NDArray[np.object_], corners: FloatArray, region: Region, start: Depth) -> Depth:
    """Raise the lower bound ``start`` (of δ over ``polys``, pose indices into them) until certified:
    r is raised by doubling steps until every polygon is inside G ⊕ r, then bisected down to the
    bracket. At the first failure, points along the edges of the polygons that stick out (``_EDGE_SAMPLE``
    apart) may raise the lower bound."""
    lo, pose, point = start
    active = np.arange(len(polys))
    hi: float | None = None
    step = _DEPTH_RESOLUTION
    last_fail: tuple[IntArray, BaseGeometry] | None = None
    edges_done = False
    for _ in range(200):
        r = lo + step if hi is None else 0.5 * (lo + hi)
        fail, grown = not_within(polys, active, region.geom, r)
        if fail.size == 0:
            hi = r
        else:
            if not edges_done:  # a better lower bound from the edges of what sticks out
                edges_done = True
                edge = _deepest(_edge_points(corners[fail], _EDGE_SAMPLE), fail, region)
                if edge[0] > lo:
                    lo, pose, point = edge
            active, last_fail = fail, (fail, grown)
            lo = max(lo, r * _CHORD_FACTOR)
            step *= 2.0
        if hi is not None and hi - lo <= _DEPTH_RESOLUTION + 2.0 * (1.0 - _CHORD_FACTOR) * hi:
            break
    if last_fail is not None:
        # the deepest point lies in what sticks out of the last buffer that did not hold everything
        fail, grown = last_fail
        rest = shapely.difference(polys[fail], grown)
        k = int(np.argmax(shapely.area(rest)))
        pose = int(fail[k])
        p = shapely.point_on_surface(rest[k])
        if not p.is_empty:
            point = (float(p.x), float(p.y))
    return Depth(lo, pose, point)


def max_depth(rects: Rects, idx: IntArray, region: Region, pairs: Pairs) -> Depth:
    """δ = max_j sup_{p ∈ P_j} dist(p, G) [m] over the rectangles ``idx`` (those not inside G; pose
    indices into ``rects``), certified to the bracket of the module docstring of :mod:`busplan.judge.verify`.
    ``pairs``: every boundary segment meeting the rectangles.

    The lower bound lo is the largest exact depth of a corner. A rectangle whose
    :meth:`Rects.chain_bound` is ≤ lo + ``_BOUND_SLACK`` is not deeper (than that) and needs no more; the
    exact corner depths are computed for the rectangles without such a bound and for those whose bound
    exceeds lo. The rest (typically the few deepest, or those over a concave boundary) are
    certified with GEOS buffers (:func:`_certify`)."""
    if idx.size == 0:
        return Depth(0.0, None, None)
    corners = rects.corners[idx]
    out = ~shapely.contains_xy(region.geom, corners[..., 0], corners[..., 1])
    bound = rects.chain_bound(idx, pairs, region.segments, out)
    depth = np.full(corners.shape[:2], np.nan)  # exact depth of each corner, where computed

    def exact(sel: IntArray) -> float:
        d = np.zeros((len(sel), 4))
        d[out[sel]] = region.segments.distance(corners[sel][out[sel]])
        depth[sel] = d
        return float(np.nanmax(depth))

    finite = np.isfinite(bound)
    first = np.flatnonzero(~finite)
    if finite.any():
        first = np.append(first, np.argmax(np.where(finite, bound, -np.inf)))
    lo = exact(first)
    rest = np.flatnonzero(finite & (bound > lo + _BOUND_SLACK) & np.isnan(depth[:, 0]))
    if rest.size:
        lo = exact(rest)
    j, k = np.unravel_index(int(np.nanargmax(depth)), depth.shape)
    start = Depth(lo, int(j), (float(corners[j, k, 0]), float(corners[j, k, 1])))
    geos = np.flatnonzero(~finite | (bound > lo + _BOUND_SLACK))
    if geos.size == 0:
        return start._replace(pose=int(idx[j]))
    polys = rects.polygons(idx[geos])
    at = np.flatnonzero(geos == j)
    local = start._replace(pose=int(at[0]) if at.size else None)
    d = _certify(polys, corners[geos], region, local)
    if d.pose is None:  # the deepest corner's rectangle was already bounded, and nothing went deeper
        return start._replace(value=d.value, pose=int(idx[j]))
    return d._replace(pose=int(idx[geos[d.pose]]))
