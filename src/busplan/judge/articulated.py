"""The judge's articulated bus: both sections and the bellows rebuilt in the Cartesian frame from the
middle axle's poses and the articulation angles (docs/articulated.md §4).

The judge interpolates the middle axle's poses by arcs exactly as for a rigid bus
(:mod:`busplan.judge.verify`) and integrates the rear section's heading along the samples by itself,
in the Cartesian heading form dθ₂/dσ = (sin(θ − θ₂) − d κ cos(θ − θ₂)) / L₂ (θ = θ_i + κσ on each
arc; classical Runge–Kutta, :data:`SUBSTEPS` steps per sample step), from θ₂ = θ_i − φ_i at every
given pose i along the arc to the next: as each arc starts from its pose's heading. It shares none
of the planner's code (the planner steps φ with a closed-form Möbius map). The given φ_{i+1} must
agree with the integration arriving at pose i + 1 within :data:`ARTICULATION_TOLERANCE`.

At every sample it builds: the front section's body (planning frame, middle axle at the origin) and
its low part behind the front axle; the rear section's body and its low part ahead of the rear axle
(at the rear axle's pose R = J − L₂ t(θ₂), J = M − d t(θ)); and the bellows, the convex hull of the
front section's rear corners and the rear section's front corners. Every body part and the bellows
must stay out of obstacle space, every low part and the bellows in drivable space, and |φ| ≤ φ_max.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray

from busplan.core.kernels import kernel
from busplan.core.vehicle import ArticulatedBus
from busplan.judge.geometry import CHUNK, Depth, Rects, Region, centres_in, not_within

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Runge–Kutta steps per sample step of the rear section's heading.
SUBSTEPS = 4
#: Largest accepted difference between a pose's given articulation and the judge's integration [rad].
ARTICULATION_TOLERANCE = 1e-3
#: Allowance on the articulation limit [rad].
ARTICULATION_SLACK = 1e-6


@kernel("F1, F1, F1, I1, F1, f8, f8, i8, F1, F1")
def _rear_headings(
    heading: FloatArray, step: FloatArray, curvature: FloatArray, first: NDArray[np.intp],
    start: FloatArray, d: float, l2: float, substeps: int, out: FloatArray, arrived: FloatArray,
) -> None:  # fmt: skip
    """θ₂ at every sample into ``out``: RK4 on dθ₂/dσ = (sin(θ − θ₂) − dκ cos(θ − θ₂))/L₂ over each
    step of length ``step[j]`` on curvature ``curvature[j]`` from heading ``heading[j]``, restarted
    at θ₂ = ``start[i]`` at sample ``first[i]`` of every given pose i; ``arrived[i]`` gets the value
    the integration reached there before the restart (``start[0]`` for the first)."""
    out[0] = start[0]
    arrived[0] = start[0]
    pose = 1
    for j in range(step.shape[0]):
        h = step[j] / substeps
        k = curvature[j]
        th2 = out[j]
        for m in range(substeps):
            t0 = heading[j] + k * m * h
            a = t0 - th2
            f1 = (math.sin(a) - d * k * math.cos(a)) / l2
            a = t0 + 0.5 * k * h - (th2 + 0.5 * h * f1)
            f2 = (math.sin(a) - d * k * math.cos(a)) / l2
            a = t0 + 0.5 * k * h - (th2 + 0.5 * h * f2)
            f3 = (math.sin(a) - d * k * math.cos(a)) / l2
            a = t0 + k * h - (th2 + h * f3)
            f4 = (math.sin(a) - d * k * math.cos(a)) / l2
            th2 += h * (f1 + 2.0 * f2 + 2.0 * f3 + f4) / 6.0
        out[j + 1] = th2
        while pose < first.shape[0] and first[pose] == j + 1:
            arrived[pose] = th2
            out[j + 1] = start[pose]
            pose += 1


def rear_headings(
    bus: ArticulatedBus, heading: FloatArray, s: FloatArray, curvature: FloatArray, first: NDArray[np.intp],
    phi: FloatArray,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """The rear section's heading θ₂ [rad] at samples of the middle axle (heading [rad], path length s
    [m], curvature of each sample's step [1/m]), restarted from the given articulation φ_i at the
    sample ``first[i]`` of every given pose; and the articulation the integration arrives with at
    each given pose, θ − θ₂ before the restart [rad] (φ_0 at the first)."""
    h = np.ascontiguousarray(heading, dtype=np.float64)
    at = np.ascontiguousarray(first, dtype=np.intp)
    out, arrived = np.empty(len(s)), np.empty(len(at))
    step = np.ascontiguousarray(np.diff(s), dtype=np.float64)
    kappa = np.ascontiguousarray(curvature, dtype=np.float64)
    start = np.ascontiguousarray(h[at] - np.asarray(phi, dtype=float))
    _rear_headings(h, step, kappa, at, start, bus.joint_offset, bus.rear_wheelbase, SUBSTEPS, out, arrived)
    return out, h[at] - arrived


@dataclass(frozen=True)
class Sections:
    """The articulated bus at the judged samples: the rear axle's poses, the articulation angles, the
    parts as rectangles (vehicle-frame outlines in each section's axle frame) and the bellows."""

    rear_x: FloatArray
    rear_y: FloatArray
    rear_heading: FloatArray
    articulation: FloatArray
    front_body: Rects
    front_low: Rects
    rear_body: Rects
    rear_low: Rects
    rear_outline: FloatArray
    bellows: FloatArray  # (n, 4, 2) corners, counter-clockwise

    @classmethod
    def at(
        cls, bus: ArticulatedBus, x: FloatArray, y: FloatArray, heading: FloatArray, rear_heading: FloatArray
    ) -> Sections:
        """The sections at middle-axle samples (x, y, heading) with the rear section's headings."""
        phi = heading - rear_heading
        rx, ry, rh = bus.rear_axle_pose(x, y, heading, phi)
        shift = np.array([bus.rear_wheelbase, 0.0])  # joint frame → rear-axle frame
        rear_outline = bus.rear_outline() + shift
        front_body = Rects(bus.front_outline(), x, y, heading)
        rear_body = Rects(rear_outline, rx, ry, rh)
        # bellows: the front section's rear corners (outline 0 = rear right, 3 = rear left) and the
        # rear section's front corners (1 = front right, 2 = front left)
        fc, rc = front_body.corners, rear_body.corners
        bellows = _convex_order(np.stack([fc[:, 0], rc[:, 1], rc[:, 2], fc[:, 3]], axis=1))
        return cls(
            rx, ry, rh, phi, front_body, Rects(bus.front_low_outline(), x, y, heading), rear_body,
            Rects(bus.rear_low_outline() + shift, rx, ry, rh), rear_outline, bellows,
        )  # fmt: skip

    def bellows_polygons(self, idx: NDArray[np.intp]) -> NDArray[np.object_]:
        """GEOS polygons of the bellows at samples ``idx``."""
        return np.asarray(shapely.polygons(self.bellows[idx]), dtype=object)


def _convex_order(points: FloatArray) -> FloatArray:
    """Four points per sample (n, 4, 2) ordered counter-clockwise by their angle about their centroid
    (equal angles keep their given order). They are in convex position (an isosceles trapezoid,
    symmetric about the normal of the two sections' mean heading at the joint; a rectangle when the
    bus is straight), so the order is their convex hull's. Compiled: :func:`_angle_order`."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    out = np.empty(pts.shape)
    _angle_order(pts, out)
    return out


@kernel("F3, F3")
def _angle_order(points: FloatArray, out: FloatArray) -> None:
    """out[i] = points[i]'s four corners sorted by atan2 about their centroid (the mean of the four),
    by a stable insertion sort."""
    ang = np.empty(4)
    idx = np.empty(4, dtype=np.intp)
    for i in range(points.shape[0]):
        mx = (points[i, 0, 0] + points[i, 1, 0] + points[i, 2, 0] + points[i, 3, 0]) / 4.0
        my = (points[i, 0, 1] + points[i, 1, 1] + points[i, 2, 1] + points[i, 3, 1]) / 4.0
        for k in range(4):
            ang[k] = math.atan2(points[i, k, 1] - my, points[i, k, 0] - mx)
            idx[k] = k
        for k in range(1, 4):
            j = k
            while j > 0 and ang[idx[j - 1]] > ang[idx[j]]:
                idx[j - 1], idx[j] = idx[j], idx[j - 1]
                j -= 1
        for k in range(4):
            out[i, k, 0] = points[i, idx[k], 0]
            out[i, k, 1] = points[i, idx[k], 1]


@kernel()
def _meets_open_quad(c: FloatArray, q: int, px: float, py: float, dx: float, dy: float) -> bool:
    """Whether the segment p + t·d, t ∈ [0, 1], may meet the open interior of quadrilateral q of
    ``c`` (n, 4, 2): False only when an axis separates them, the outward normal of one of its edges
    (corners counter-clockwise; zero-length edges skipped) or the segment's normal, so False proves
    them disjoint. A quadrilateral that is not counter-clockwise with positive area is always met."""
    area = 0.0
    for e in range(4):
        f = (e + 1) % 4
        area += c[q, e, 0] * c[q, f, 1] - c[q, f, 0] * c[q, e, 1]
    if not area > 0.0:
        return True
    qx, qy = px + dx, py + dy
    for e in range(4):
        f = (e + 1) % 4
        ax, ay = c[q, e, 0], c[q, e, 1]
        ex, ey = c[q, f, 0] - ax, c[q, f, 1] - ay
        if ex == 0.0 and ey == 0.0:
            continue
        if min((px - ax) * ey - (py - ay) * ex, (qx - ax) * ey - (qy - ay) * ex) >= 0.0:
            return False  # the segment lies in the closed outer half-plane of edge e
    lo, hi = math.inf, -math.inf
    for e in range(4):
        v = (c[q, e, 0] - px) * dy - (c[q, e, 1] - py) * dx
        lo, hi = min(lo, v), max(hi, v)
    return lo < 0.0 < hi  # else every corner on one closed side of the segment's line


@kernel("F3, F2, F2, I1, I1, B1")
def _mark_quads_met(
    corners: FloatArray, seg_a: FloatArray, seg_ab: FloatArray, quad: NDArray[np.intp],
    seg: NDArray[np.intp], out: NDArray[np.bool_],
) -> None:  # fmt: skip
    """out[q] = True for each pair (q, segment) that :func:`_meets_open_quad` cannot separate."""
    for k in range(quad.shape[0]):
        q, j = quad[k], seg[k]
        if not out[q] and _meets_open_quad(corners, q, seg_a[j, 0], seg_a[j, 1], seg_ab[j, 0], seg_ab[j, 1]):
            out[q] = True


@kernel()
def _point_segment(px: float, py: float, ax: float, ay: float, dx: float, dy: float) -> float:
    """Distance [m] from (px, py) to the segment a + t·d, t ∈ [0, 1]."""
    len2 = dx * dx + dy * dy
    t = 0.0 if len2 == 0.0 else min(max(((px - ax) * dx + (py - ay) * dy) / len2, 0.0), 1.0)
    return math.hypot(px - ax - t * dx, py - ay - t * dy)


@kernel("F3, F2, F2, I1, I1, f8")
def _least_distance(
    corners: FloatArray, seg_a: FloatArray, seg_ab: FloatArray, quad: NDArray[np.intp],
    seg: NDArray[np.intp], cap: float,
) -> float:  # fmt: skip
    """min(cap, the least distance [m] over the pairs (quad[k], seg[k])): per pair, the least
    distance between the quadrilateral's corners and the segment and between the segment's ends
    and the quadrilateral's edges, which is their distance when they do not cross (two disjoint
    convex sets are nearest at a vertex of one of them). A pair whose bounding boxes are at least
    the best distance so far apart is skipped (the boxes' gap is a lower bound)."""
    best = cap
    for k in range(quad.shape[0]):
        q, j = quad[k], seg[k]
        ax, ay, dx, dy = seg_a[j, 0], seg_a[j, 1], seg_ab[j, 0], seg_ab[j, 1]
        x0, x1 = min(corners[q, 0, 0], corners[q, 1, 0]), max(corners[q, 0, 0], corners[q, 1, 0])
        y0, y1 = min(corners[q, 0, 1], corners[q, 1, 1]), max(corners[q, 0, 1], corners[q, 1, 1])
        for e in range(2, 4):
            x0, x1 = min(x0, corners[q, e, 0]), max(x1, corners[q, e, 0])
            y0, y1 = min(y0, corners[q, e, 1]), max(y1, corners[q, e, 1])
        gx = max(x0 - max(ax, ax + dx), min(ax, ax + dx) - x1, 0.0)
        gy = max(y0 - max(ay, ay + dy), min(ay, ay + dy) - y1, 0.0)
        if gx * gx + gy * gy >= best * best:
            continue
        for e in range(4):
            f = (e + 1) % 4
            cx, cy = corners[q, e, 0], corners[q, e, 1]
            ex, ey = corners[q, f, 0] - cx, corners[q, f, 1] - cy
            best = min(best, _point_segment(cx, cy, ax, ay, dx, dy))
            best = min(best, _point_segment(ax, ay, cx, cy, ex, ey))
            best = min(best, _point_segment(ax + dx, ay + dy, cx, cy, ex, ey))
    return best


@kernel("F3, i8, f8, F2")
def _chunk_boxes(corners: FloatArray, size: int, margin: float, out: FloatArray) -> None:
    """out[:, i] = (x0, y0, x1, y1): the axis-aligned box of the corners of quadrilaterals
    i·size … (i + 1)·size − 1 (those that exist), grown by ``margin`` [m]."""
    for i in range(out.shape[1]):
        x0, y0, x1, y1 = math.inf, math.inf, -math.inf, -math.inf
        for q in range(i * size, min((i + 1) * size, corners.shape[0])):
            for e in range(4):
                x0, x1 = min(x0, corners[q, e, 0]), max(x1, corners[q, e, 0])
                y0, y1 = min(y0, corners[q, e, 1]), max(y1, corners[q, e, 1])
        out[0, i], out[1, i], out[2, i], out[3, i] = x0 - margin, y0 - margin, x1 + margin, y1 + margin


def _chunk_pairs(quads: FloatArray, region: Region, margin: float) -> tuple[IntArray, IntArray]:
    """(quadrilateral, boundary segment) pairs holding every segment of ∂G within ``margin`` [m] of a
    quadrilateral of ``quads`` (n, 4, 2): CHUNK consecutive ones share the axis-aligned box of their
    corners, grown by the margin, in :meth:`Region.near_boxes`."""
    n = len(quads)
    m = -(-n // CHUNK)
    box = np.empty((4, m))
    _chunk_boxes(quads, CHUNK, margin, box)
    chunk, seg = region.near_boxes(box[0], box[1], box[2], box[3])
    quad = (chunk[:, None] * CHUNK + np.arange(CHUNK)).ravel()
    seg = np.repeat(seg, CHUNK)
    keep = quad < n
    return quad[keep], seg[keep]


def quads_inside(quads: FloatArray, region: Region) -> NDArray[np.bool_]:
    """Per convex quadrilateral of ``quads`` (n, 4, 2), counter-clockwise: Q ⊆ G, shown without GEOS
    (no segment of ∂G meets the open quadrilateral, :func:`_meets_open_quad`, and its centroid lies in
    G: the open quadrilateral is connected, so it is then in G's interior). False where that is not
    shown (G's own test decides those). G's point test runs once per run of overlapping
    quadrilaterals that ∂G does not meet (:func:`_shared_quad_sides`), as for rectangles
    (:meth:`~busplan.judge.geometry.Rects.inside`)."""
    n = len(quads)
    met = np.zeros(n, dtype=bool)
    if n == 0:
        return met
    segs = region.segments
    c = np.ascontiguousarray(quads, dtype=np.float64)
    quad, seg = _chunk_pairs(c, region, 0.0)
    _mark_quads_met(c, segs.a, segs.ab, quad, seg, met)
    x = 0.25 * (c[:, 0, 0] + c[:, 1, 0] + c[:, 2, 0] + c[:, 3, 0])
    y = 0.25 * (c[:, 0, 1] + c[:, 1, 1] + c[:, 2, 1] + c[:, 3, 1])
    side = np.empty(n, dtype=np.intp)
    _shared_quad_sides(c, x, y, met, side)
    return centres_in(region, x, y, met, side)


#: How far inside the quadrilateral before it a centroid must lie [m] (from each edge's line) for
#: the two to count as overlapping: far above the rounding of the edge tests.
_SHARE_DEPTH = 1e-6


@kernel("F3, F1, F1, B1, I1")
def _shared_quad_sides(
    c: FloatArray, x: FloatArray, y: FloatArray, met: NDArray[np.bool_], side: IntArray
) -> None:
    """side[i] = the first quadrilateral of i's run: a run continues from i − 1 to i when neither is
    ``met`` (∂G does not meet the open quadrilateral; a degenerate or clockwise one is always met) and
    i's centroid (x, y) lies at least :data:`_SHARE_DEPTH` inside every edge of quadrilateral i − 1
    (counter-clockwise corners ``c`` (n, 4, 2)), so the two open quadrilaterals overlap and are on
    the same side of ∂G."""
    for i in range(c.shape[0]):
        side[i] = i
        if i == 0 or met[i] or met[i - 1]:
            continue
        deep = True
        for e in range(4):
            f = (e + 1) % 4
            ex, ey = c[i - 1, f, 0] - c[i - 1, e, 0], c[i - 1, f, 1] - c[i - 1, e, 1]
            length = math.sqrt(ex * ex + ey * ey)
            if length == 0.0:
                continue
            cross = ex * (y[i] - c[i - 1, e, 1]) - ey * (x[i] - c[i - 1, e, 0])
            if not cross >= _SHARE_DEPTH * length:
                deep = False
                break
        if deep:
            side[i] = side[i - 1]


def bellows_clearance(quads: FloatArray, region: Region, cap: float) -> float:
    """The least distance [m] of the bellows ``quads`` (n, 4, 2), each inside G (:func:`bellows_depth`
    0), to ∂G, or ``cap`` [m] if none is nearer: the pairs of :func:`_chunk_pairs` within the cap,
    measured exactly (:func:`_least_distance`). With an infinite cap, the margin grows from 1 m
    until a pair is found, and once more to the distance found, so the result is exact."""
    segs = region.segments
    if len(quads) == 0 or not len(segs.a) or not cap > 0:
        return cap
    c = np.ascontiguousarray(quads, dtype=np.float64)
    margin = cap if math.isfinite(cap) else 1.0
    while True:
        quad, seg = _chunk_pairs(c, region, margin)
        if quad.size:
            d = float(_least_distance(c, segs.a, segs.ab, quad, seg, math.inf if math.isinf(cap) else cap))
            if d <= margin or math.isfinite(cap):
                return min(cap, d)
            margin = d  # every segment nearer than d is among the next pairs
        elif math.isfinite(cap):
            return cap
        else:
            margin *= 4.0


def bellows_depth(quads: FloatArray, region: Region, tolerance: float) -> tuple[Depth, NDArray[np.intp]]:
    """δ(bellows, G) [m] over the bellows ``quads`` (n, 4, 2): 0 when all lie in G (shown by
    :func:`quads_inside`, or by GEOS for those it does not show), else an upper bound certified to
    0.1 mm by doubling and bisecting r until every polygon lies in G ⊕ r (GEOS buffers); and the
    indices of the bellows not inside G ⊕ ``tolerance``."""
    out = np.flatnonzero(~quads_inside(quads, region))
    if out.size == 0:
        return Depth(0.0, None, None), out
    polys = np.empty(len(quads), dtype=object)
    polys[out] = shapely.polygons(quads[out])
    out = out[~shapely.contains(region.geom, polys[out])]
    if out.size == 0:
        return Depth(0.0, None, None), out
    bad, _ = not_within(polys, out, region.geom, tolerance)
    lo, hi = 0.0, max(tolerance, 1e-4)
    while True:
        fail, _ = not_within(polys, out, region.geom, hi)
        if fail.size == 0:
            break
        lo, hi = hi, 2.0 * hi
    while hi - lo > 1e-4:
        mid = 0.5 * (lo + hi)
        fail, _ = not_within(polys, out, region.geom, mid)
        lo, hi = (mid, hi) if fail.size else (lo, mid)
    worst = int(out[0]) if bad.size == 0 else int(bad[0])
    p = shapely.point_on_surface(shapely.difference(polys[worst], region.geom))
    point = None if p.is_empty else (float(p.x), float(p.y))
    return Depth(hi, worst, point), bad
