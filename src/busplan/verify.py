"""The Cartesian judge: is a path of rear-axle poses safe for the bus? (DESIGN.md §7)

The judge shares nothing with the planner's approximations (no road-aligned frame, no body points, no
arc-circle distortion). It rebuilds the body at densely interpolated poses in the Cartesian frame and
measures it against the labelled space with exact polygon geometry (shapely/GEOS).

**Interpolation.** Between consecutive poses i, i+1 the bus follows the circular arc that leaves pose i
along its heading ψ_i and passes through the position of pose i+1: with chord c and α = ψ(chord) − ψ_i
(wrapped to [−π, π)), curvature κ = 2 sin α / c, arc length ℓ = c·α / sin α, end heading ψ_i + 2α (a
straight line when α = 0). A planner that rolls out piecewise-constant curvature is reproduced exactly.
The arcs are sampled at ≤ ``spacing`` of arc length; the given poses are samples.

**Depth measures.** For a set G (``allowed`` or ``drivable``) and a polygon P (body or wheelbase), the
depth of P outside G is δ(P, G) = sup_{p ∈ P} dist(p, G) [m] (0 when P ⊆ G): the farthest any point of P
is from G. It is computed exactly up to a certified bracket: δ ≤ r ⟺ P ⊆ G ⊕ r (G buffered by r), a
polygon containment test. A lower bound comes from the distances of points along P's edges; then the
radius r is raised by doubling steps until every polygon is contained and bisected down to the bracket
``_DEPTH_RESOLUTION`` (0.1 mm). GEOS approximates the buffer's round joins by chords inscribed in the
arcs (``_QUAD_SEGS`` = 64 per quarter circle), which makes the buffer smaller by at most
r·(1 − cos(π/256)) ≈ 7.5e-5·r, so the reported depth is a depth some point of the body certainly has,
and the true supremum exceeds it by at most 0.1 mm + 1.5e-4·δ. Interior maxima (an obstacle entirely
under the body, e.g. a bollard) are found as well as boundary ones: no sampling of the body is involved
in the upper bound. Only poses whose polygon is not contained in G (one vectorised ``contains`` test
against prepared geometry) enter this computation, and a pose drops out as soon as it is contained.

**Other measures.** min_clearance is exact (floating point) at the samples: the distance between two
disjoint polygons is attained at a vertex of one of them, so it is the smaller of (body corners →
boundary segments of allowed) and (boundary vertices → body rectangles); point-to-segment distances use
a k-d tree with a certified search (:class:`_Segments`). The swept area is the exact area of
(∪ sampled bodies) ∖ drivable; it equals the continuous sweep for straight motion and on turns misses
only the scallops between samples (each ≈ (2/3)·ℓ·ℓ²/(8r) for a corner moving ℓ on a circle of radius
r; below 0.02 m² per 100 m at Δs = 0.1 m and ρ = 10 m).

**Between samples.** The measures are exact at the sampled poses. Between two samples a body point moves
at most Δs·(1 + |κ|·r_max) (r_max: the distance from the rear axle to the farthest body corner, ≈ 9.7 m
for a 12 m bus), so the depth along the continuous motion exceeds the sampled maximum by at most half of
that (0.05 m·(1 + 0.97) at Δs = 0.1 m, κ = 0.1 1/m); in practice far less. Decrease ``spacing`` to
tighten it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree
from shapely.geometry.base import BaseGeometry

from busplan.errors import BusplanError
from busplan.regions import LabelledSpace, label_space
from busplan.scenario import Scenario
from busplan.vehicle import Bus

FloatArray = NDArray[np.float64]
Mask = NDArray[np.bool_]

_DEPTH_RESOLUTION = 1e-4  # width of the certified bracket of every depth measure [m]
_QUAD_SEGS = 64  # buffer segments per quarter circle
_CHORD_FACTOR = math.cos(math.pi / (4 * _QUAD_SEGS))  # buffer(r) ⊇ true buffer(r·factor)
_EDGE_SAMPLE = 0.5  # spacing of the edge points that give the first lower bound [m]
_PIECE = 1.0  # boundaries are cut into pieces ≤ this for the exact point-to-segment distance [m]
_CLIP_MARGIN = 0.05  # extra margin when clipping a region around the polygons it is tested against [m]
_CURVATURE_SLACK = 1e-6  # allowance on the curvature and curvature-rate limits
_HEADING_TOLERANCE = 1e-3  # largest accepted heading mismatch at a pose [rad]
_DEGENERATE_CHORD = 1e-9  # consecutive positions closer than this are the same point [m]
_MAX_SAMPLES = 5_000_000


class VerificationError(BusplanError, ValueError):
    """The poses or the judge's options are invalid (lengths, NaN, spacing), or the scenario has no
    allowed or drivable space to judge against."""


@dataclass(frozen=True)
class Verdict:
    """What the judge measured on a path (lengths in [m], areas in [m²], angles in [rad]).

    safe: penetration ≤ tolerance, and wheel_exit ≤ tolerance (if wheels are required in drivable
        space), and the kinematic checks pass (if checked).
    penetration: δ(body, allowed), the deepest point of the body inside obstacle space, 0 when clear.
    min_clearance: min over poses of dist(body, obstacle space), 0 when touching or penetrating.
    wheel_exit: δ(wheelbase rectangle, drivable).
    max_overhang_exit: δ(body, drivable), the paper's "maximum amount the body exits the road".
    swept_area_outside_drivable: area of (∪ sampled bodies) ∖ drivable [m²].
    max_curvature: max |κ| of the interpolating arcs [1/m].
    max_curvature_rate: max |κ_{i+1} − κ_i| / ((ℓ_i + ℓ_{i+1})/2) over consecutive arcs [1/m per m].
    max_heading_mismatch: max |ψ_{i+1} − (end heading of arc i)| [rad].
    problems: why it is unsafe, each naming the path length and (x, y).
    worst_penetration_at: (x, y) of the deepest body point in obstacle space [m], None when clear.
    """

    safe: bool
    penetration: float
    min_clearance: float
    wheel_exit: float
    max_overhang_exit: float
    swept_area_outside_drivable: float
    max_curvature: float
    max_curvature_rate: float
    max_heading_mismatch: float
    problems: tuple[str, ...]
    worst_penetration_at: tuple[float, float] | None

    def to_dict(self) -> dict[str, Any]:
        """The verdict as written in plan files (floats rounded to 1e-6)."""
        return {
            "safe": bool(self.safe),
            "penetration": round(float(self.penetration), 6),
            "min_clearance": round(float(self.min_clearance), 6),
            "wheel_exit": round(float(self.wheel_exit), 6),
            "max_overhang_exit": round(float(self.max_overhang_exit), 6),
            "swept_area_outside_drivable": round(float(self.swept_area_outside_drivable), 6),
        }


# ---------------------------------------------------------------------------------------- poses
def _as_poses(x: ArrayLike, y: ArrayLike, heading: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    out = []
    for name, v in (("x", x), ("y", y), ("heading", heading)):
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError) as exc:
            raise VerificationError(f"pose {name} must be numbers: {exc}") from None
        if a.ndim != 1:
            raise VerificationError(f"pose {name} must be a 1-D array, got shape {a.shape}")
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise VerificationError(f"pose {name}[{bad[0]}] is {a[bad[0]]}, expected a finite number")
        out.append(a)
    if not len(out[0]) == len(out[1]) == len(out[2]):
        raise VerificationError(
            f"x, y and heading must have equal lengths, got {len(out[0])}, {len(out[1])}, {len(out[2])}"
        )
    if len(out[0]) == 0:
        raise VerificationError("a path needs at least one pose, got none")
    return out[0], out[1], out[2]


def _wrap(a: FloatArray) -> FloatArray:
    """Angles wrapped to [−π, π) [rad]."""
    return np.asarray((a + np.pi) % (2 * np.pi) - np.pi, dtype=float)


class _Arcs(NamedTuple):
    """The interpolating arc of each pair of consecutive poses (n − 1 of each)."""

    start_heading: FloatArray  # heading the arc starts with [rad] (the pose's, or the chord's if behind)
    curvature: FloatArray  # κ [1/m]
    length: FloatArray  # ℓ [m]
    end_heading: FloatArray  # [rad]
    behind: NDArray[np.bool_]  # the next position lies behind the pose (|α| > π/2): drawn as the chord
    degenerate: NDArray[np.bool_]  # the next position coincides with this one


def _arcs(x: FloatArray, y: FloatArray, heading: FloatArray) -> _Arcs:
    dx, dy = np.diff(x), np.diff(y)
    chord = np.hypot(dx, dy)
    chord_dir = np.arctan2(dy, dx)
    alpha = _wrap(chord_dir - heading[:-1])
    degenerate = chord <= _DEGENERATE_CHORD
    behind = ~degenerate & (np.abs(alpha) > 0.5 * np.pi)
    alpha = np.where(degenerate | behind, 0.0, alpha)
    start = np.where(behind, chord_dir, heading[:-1])
    curvature = np.where(degenerate, 0.0, 2.0 * np.sin(alpha) / np.where(degenerate, 1.0, chord))
    length = np.where(degenerate, 0.0, chord / np.sinc(alpha / np.pi))  # c·α/sin α
    return _Arcs(start, curvature, length, start + 2.0 * alpha, behind, degenerate)


def _sample(
    x: FloatArray, y: FloatArray, heading: FloatArray, arcs: _Arcs, spacing: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, NDArray[np.intp]]:
    """Samples along the arcs; also returns the index of the first sample of every given pose."""
    n_sub = np.maximum(1, np.ceil(arcs.length / spacing - 1e-9)).astype(np.intp)
    total = int(n_sub.sum()) + 1
    if total > _MAX_SAMPLES:
        raise VerificationError(
            f"spacing {spacing} m gives {total} samples (more than {_MAX_SAMPLES}); use a larger spacing"
        )
    first = np.concatenate([[0], np.cumsum(n_sub)])
    seg = np.repeat(np.arange(len(n_sub)), n_sub)
    s_loc = (np.arange(total - 1) - first[seg]) * (arcs.length / n_sub)[seg]
    k = arcs.curvature[seg]
    half_turn = 0.5 * k * s_loc
    mid_heading = arcs.start_heading[seg] + half_turn
    chord = s_loc * np.sinc(half_turn / np.pi)  # 2 sin(κs/2)/κ, stable as κ → 0
    path_start = np.concatenate([[0.0], np.cumsum(arcs.length)])
    xs = np.append(x[seg] + chord * np.cos(mid_heading), x[-1])
    ys = np.append(y[seg] + chord * np.sin(mid_heading), y[-1])
    hs = np.append(arcs.start_heading[seg] + 2.0 * half_turn, heading[-1])
    s = np.append(path_start[seg] + s_loc, path_start[-1])
    curv = np.append(k, arcs.curvature[-1] if len(arcs.curvature) else 0.0)
    return xs, ys, hs, s, curv, first


def interpolate_poses(
    x: ArrayLike, y: ArrayLike, heading: ArrayLike, spacing: float = 0.1
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Sample the arc interpolation of rear-axle poses at ≤ ``spacing`` of arc length.

    x, y: positions [m]; heading: [rad]; spacing: largest arc length between samples Δs [m] (> 0).
    Between poses i and i+1: the arc leaving pose i along ψ_i through position i+1, curvature
    κ = 2 sin α / c (see the module docstring). A next position behind the pose (|α| > π/2, not drivable
    forwards) is joined by its straight chord. The given poses are among the samples.

    Returns (x [m], y [m], heading [rad], path length s [m] from the first pose, curvature κ [1/m] of
    the arc each sample lies on; the last sample carries the last arc's curvature).
    """
    xa, ya, ha = _as_poses(x, y, heading)
    spacing = _positive("spacing", spacing)
    xs, ys, hs, s, curv, _ = _sample(xa, ya, ha, _arcs(xa, ya, ha), spacing)
    return xs, ys, hs, s, curv


def _outline_at(outline: FloatArray, x: FloatArray, y: FloatArray, heading: FloatArray) -> FloatArray:
    """Corners of a vehicle-frame outline (k×2) [m] placed at n poses: an (n, k, 2) array [m]."""
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    px = x[:, None] + c * outline[:, 0] - s * outline[:, 1]
    py = y[:, None] + s * outline[:, 0] + c * outline[:, 1]
    return np.stack([px, py], axis=-1)


def _polygons(corners: FloatArray) -> NDArray[np.object_]:
    return np.asarray(shapely.polygons(corners), dtype=object)


def body_polygons(bus: Bus, x: ArrayLike, y: ArrayLike, heading: ArrayLike) -> NDArray[np.object_]:
    """The body rectangle at each rear-axle pose (x, y [m], heading [rad]): an array of polygons."""
    xa, ya, ha = _as_poses(x, y, heading)
    return _polygons(_outline_at(bus.outline(), xa, ya, ha))


def wheelbase_polygons(bus: Bus, x: ArrayLike, y: ArrayLike, heading: ArrayLike) -> NDArray[np.object_]:
    """The wheelbase rectangle x ∈ [0, L], |y| ≤ w/2 at each rear-axle pose: an array of polygons."""
    xa, ya, ha = _as_poses(x, y, heading)
    return _polygons(_outline_at(bus.wheelbase_outline(), xa, ya, ha))


def _positive(name: str, v: float) -> float:
    if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
        raise VerificationError(f"{name} must be a positive finite number, got {v!r}")
    return float(v)


# ---------------------------------------------------------------------------------------- distances
class _Segments:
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
        self.tree = cKDTree(self.a + 0.5 * self.ab) if len(self.a) else None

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


class _Region:
    """A planar region (prepared) with its boundary cut into pieces ≤ ``_PIECE`` for :class:`_Segments`."""

    def __init__(self, geom: BaseGeometry) -> None:
        self.geom = geom
        shapely.prepare(geom)
        self._segments: _Segments | None = None

    @property
    def segments(self) -> _Segments:
        if self._segments is None:
            parts = shapely.get_parts(self.geom)
            parts = parts[shapely.get_type_id(parts) == shapely.GeometryType.POLYGON]
            rings = shapely.segmentize(shapely.get_rings(parts), _PIECE)
            xy, ring = shapely.get_coordinates(rings, return_index=True)
            same = ring[1:] == ring[:-1]
            self._segments = _Segments(xy[:-1][same], xy[1:][same])
        return self._segments

    def distance(self, p: FloatArray) -> FloatArray:
        """dist(p, region) for points p (n×2) [m]: 0 inside, the distance to the boundary outside."""
        d = np.zeros(len(p))
        out = ~shapely.contains_xy(self.geom, p[:, 0], p[:, 1])
        d[out] = self.segments.distance(p[out])
        return d


def _edge_points(corners: FloatArray, gap: float) -> FloatArray:
    """Points along the closed outline of each (k×2) polygon in ``corners`` (n, k, 2), corners included,
    at most ``gap`` [m] apart, in outline order: an (n, P, 2) array."""
    nxt = np.roll(corners, -1, axis=1)
    lengths = np.linalg.norm(nxt[0] - corners[0], axis=1)  # rigid: the same at every pose
    pieces = np.maximum(1, np.ceil(lengths / gap - 1e-9)).astype(np.intp)
    edge = np.repeat(np.arange(corners.shape[1]), pieces)
    frac = np.concatenate([np.arange(q) / q for q in pieces])[None, :, None]
    return np.asarray(corners[:, edge] + frac * (nxt[:, edge] - corners[:, edge]))


# ---------------------------------------------------------------------------------------- depth
class _Depth(NamedTuple):
    """δ(P, G) over all polygons: value [m], the pose attaining it and the deepest point (x, y)."""

    value: float
    pose: int | None
    point: tuple[float, float] | None


def _not_within(
    polys: NDArray[np.object_], active: NDArray[np.intp], region: BaseGeometry, r: float
) -> tuple[NDArray[np.intp], BaseGeometry]:
    """The polygons among ``active`` not inside region ⊕ r, and that buffer (clipped near them)."""
    xmin, ymin, xmax, ymax = shapely.total_bounds(polys[active])
    m = r + _CLIP_MARGIN
    local = shapely.intersection(region, shapely.box(xmin - m, ymin - m, xmax + m, ymax + m))
    grown = shapely.buffer(local, r, quad_segs=_QUAD_SEGS)
    shapely.prepare(grown)
    return active[~shapely.contains(grown, polys[active])], grown


def _max_depth(polys: NDArray[np.object_], corners: FloatArray, region: _Region, outside: Mask) -> _Depth:
    """δ = max_j sup_{p ∈ polys[j]} dist(p, region) [m], certified to the bracket described in the module
    docstring. corners: the polygons' vertices (n, k, 2); outside: the polygons not contained in the
    region (the others have depth 0)."""
    active = np.flatnonzero(outside)
    if active.size == 0:
        return _Depth(0.0, None, None)
    # lower bound: exact distances of points along the edges (corners included)
    pts = _edge_points(corners[active], _EDGE_SAMPLE)
    d = region.distance(pts.reshape(-1, 2))
    j = int(np.argmax(d))
    pose = int(active[j // pts.shape[1]])
    lo, point = float(d[j]), (float(pts.reshape(-1, 2)[j, 0]), float(pts.reshape(-1, 2)[j, 1]))
    # certify: raise r by doubling steps until every polygon is inside region ⊕ r, then bisect
    hi: float | None = None
    step = _DEPTH_RESOLUTION
    last_fail: tuple[NDArray[np.intp], BaseGeometry] | None = None
    for _ in range(200):
        r = lo + step if hi is None else 0.5 * (lo + hi)
        fail, grown = _not_within(polys, active, region.geom, r)
        if fail.size == 0:
            hi = r
        else:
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
    return _Depth(lo, pose, point)


def _min_clearance(
    outline: FloatArray,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    corners: FloatArray,
    allowed: _Region,
) -> float:
    """min_j dist(body_j, obstacle space) [m] for bodies inside ``allowed``, i.e. the distance between
    the body rectangles (vehicle-frame ``outline``, corners (n, 4, 2) at poses x, y, heading) and the
    boundary of allowed. Exact: the smaller of (body corners → boundary segments) and (boundary vertices →
    body rectangles, in each body's frame)."""
    flat = corners.reshape(-1, 2)
    segs = allowed.segments
    first = segs.distance(flat[:: max(1, len(flat) // 64)])  # a few exact values give a cap
    best = float(segs.distance(flat, cap=float(first.min())).min())
    # boundary vertices near a body, in that body's frame: distance to the rectangle
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    c, s = np.cos(heading), np.sin(heading)
    centres = np.column_stack([x + c * mid[0] - s * mid[1], y + s * mid[0] + c * mid[1]])
    pairs = cKDTree(segs.a).sparse_distance_matrix(
        cKDTree(centres), best + float(np.hypot(*half)), output_type="ndarray"
    )
    if len(pairs):
        v, j = segs.a[pairs["i"]], pairs["j"]
        rel = v - centres[j]
        u = np.abs(c[j] * rel[:, 0] + s[j] * rel[:, 1]) - half[0]
        w = np.abs(-s[j] * rel[:, 0] + c[j] * rel[:, 1]) - half[1]
        best = min(best, float(np.hypot(np.maximum(u, 0.0), np.maximum(w, 0.0)).min()))
    return best


# ---------------------------------------------------------------------------------------- kinematics
class _Kinematics(NamedTuple):
    """Kinematic measures of the arcs and the (pose index, text) of each violated limit."""

    max_curvature: float
    max_curvature_rate: float
    max_heading_mismatch: float
    violations: tuple[tuple[int, str], ...]


def _kinematics(arcs: _Arcs, heading: FloatArray, bus: Bus) -> _Kinematics:
    """κ_i of every arc; rate_i = |κ_{i+1} − κ_i| / ((ℓ_i + ℓ_{i+1})/2) over consecutive arcs of non-zero
    length; mismatch_{i+1} = |ψ_{i+1} − (end heading of arc i)|."""
    k_abs = np.abs(arcs.curvature)
    real = np.flatnonzero(~arcs.degenerate)
    rate = np.abs(np.diff(arcs.curvature[real])) / (0.5 * (arcs.length[real[:-1]] + arcs.length[real[1:]]))
    mismatch = np.abs(_wrap(heading[1:] - arcs.end_heading))
    max_k = float(k_abs.max()) if k_abs.size else 0.0
    max_rate = float(rate.max()) if rate.size else 0.0
    max_mismatch = float(mismatch.max()) if mismatch.size else 0.0
    out: list[tuple[int, str]] = []
    k_limit = bus.max_curvature + _CURVATURE_SLACK
    if max_k > k_limit:
        i = int(np.argmax(k_abs))
        out.append(
            (
                i,
                f"curvature {max_k:.4f} 1/m exceeds the bus's max_curvature {bus.max_curvature:g} 1/m on the "
                f"arc from pose {i} to pose {i + 1} ({int(np.sum(k_abs > k_limit))} arcs exceed it)",
            )
        )
    if max_rate > bus.max_curvature_rate + _CURVATURE_SLACK:
        i = int(real[int(np.argmax(rate)) + 1])
        out.append(
            (
                i,
                f"curvature rate {max_rate:.4f} 1/m² exceeds the bus's max_curvature_rate "
                f"{bus.max_curvature_rate:g} 1/m² where the arc of pose {i} starts",
            )
        )
    if max_mismatch > _HEADING_TOLERANCE:
        i = int(np.argmax(mismatch)) + 1
        out.append(
            (
                i,
                f"heading of pose {i} differs by {max_mismatch:.4f} rad from the end heading of the arc "
                f"reaching it (tolerance {_HEADING_TOLERANCE:g} rad): the poses are not a drivable path",
            )
        )
    if arcs.behind.any():
        i = int(np.flatnonzero(arcs.behind)[0]) + 1
        out.append(
            (
                i,
                f"pose {i} lies behind pose {i - 1} ({int(arcs.behind.sum())} poses do): the path reverses, "
                "which is not supported",
            )
        )
    return _Kinematics(max_k, max_rate, max_mismatch, tuple(out))


# ---------------------------------------------------------------------------------------- verify
def verify(
    scenario: Scenario,
    x: ArrayLike,
    y: ArrayLike,
    heading: ArrayLike,
    *,
    sweepable_is_obstacle: bool = False,
    require_wheels_in_drivable: bool = True,
    check_kinematics: bool = True,
    spacing: float = 0.1,
    tolerance: float = 1e-3,
    space: LabelledSpace | None = None,
) -> Verdict:
    """Judge the path of rear-axle poses (x, y [m], heading [rad], in driving order) in ``scenario``.

    sweepable_is_obstacle: count sweepable regions as obstacles (allowed = drivable).
    require_wheels_in_drivable: the wheelbase rectangle must stay in drivable space (wheel_exit ≤ tol).
    check_kinematics: the arcs must respect bus.max_curvature and bus.max_curvature_rate (+1e-6) and
        reproduce the given headings (mismatch ≤ 1e-3 rad).
    spacing: largest arc length Δs between judged poses [m] (> 0, default 0.1).
    tolerance: largest accepted penetration and wheel exit [m] (≥ 0, default 1e-3).
    space: the scenario's labelled space, if already computed (``label_space(scenario.regions)``).

    Raises :class:`VerificationError` for invalid poses or options, or a scenario without allowed or
    drivable space.
    """
    xa, ya, ha = _as_poses(x, y, heading)
    spacing = _positive("spacing", spacing)
    if not isinstance(tolerance, int | float) or not math.isfinite(tolerance) or tolerance < 0:
        raise VerificationError(f"tolerance must be a finite number ≥ 0, got {tolerance!r}")
    bus = scenario.bus
    space = space if space is not None else label_space(scenario.regions)
    allowed_geom = space.drivable if sweepable_is_obstacle else space.allowed
    for name, g in (("allowed (drivable or sweepable)", allowed_geom), ("drivable", space.drivable)):
        if g.is_empty:
            raise VerificationError(f"scenario {scenario.name!r} has no {name} space to judge the path in")
    allowed, drivable = _Region(allowed_geom), _Region(space.drivable)

    arcs = _arcs(xa, ya, ha)
    sx, sy, sh, ss, _, first = _sample(xa, ya, ha, arcs, spacing)
    body_xy = _outline_at(bus.outline(), sx, sy, sh)
    wheel_xy = _outline_at(bus.wheelbase_outline(), sx, sy, sh)
    bodies, wheels = _polygons(body_xy), _polygons(wheel_xy)
    problems: list[str] = []

    def where(i: int, point: tuple[float, float] | None = None) -> str:
        px, py = point if point is not None else (sx[i], sy[i])
        return f"at path length {ss[i]:.2f} m (x={px:.2f}, y={py:.2f})"

    def depth_problem(
        what: str, depth: _Depth, polys: NDArray[np.object_], region: _Region, outside: Mask
    ) -> None:
        if depth.value <= tolerance or depth.pose is None:
            return
        bad = _not_within(polys, np.flatnonzero(outside), region.geom, tolerance)[0]
        if bad.size == 0:  # only the deepest pose, within the buffer's chord error of the tolerance
            bad = np.array([depth.pose])
        span = f"at path length {ss[bad[0]]:.2f} m"
        if bad.size > 1:
            span = f"between path length {ss[bad.min()]:.2f} m and {ss[bad.max()]:.2f} m"
        problems.append(
            f"{what} by {depth.value:.3f} m {where(depth.pose, depth.point)}; {bad.size} of {len(polys)} "
            f"judged poses exceed the tolerance {tolerance:g} m, {span}"
        )

    # obstacle space: penetration and clearance
    body_out = ~shapely.contains(allowed.geom, bodies)
    pen = _max_depth(bodies, body_xy, allowed, body_out)
    clearance = 0.0 if body_out.any() else _min_clearance(bus.outline(), sx, sy, sh, body_xy, allowed)
    depth_problem("body penetrates obstacle space", pen, bodies, allowed, body_out)

    # drivable space: wheels, overhang, swept area
    wheel_out = ~shapely.contains(drivable.geom, wheels)
    wheel = _max_depth(wheels, wheel_xy, drivable, wheel_out)
    if require_wheels_in_drivable:
        depth_problem("wheelbase leaves drivable space", wheel, wheels, drivable, wheel_out)
    off_road = ~shapely.contains(drivable.geom, bodies)
    overhang = _max_depth(bodies, body_xy, drivable, off_road)
    swept = 0.0
    if off_road.any():
        swept = float(shapely.area(shapely.difference(shapely.union_all(bodies[off_road]), drivable.geom)))

    kin = _kinematics(arcs, ha, bus)
    if check_kinematics:
        problems.extend(f"{text}, {where(int(first[i]))}" for i, text in kin.violations)

    safe = (
        pen.value <= tolerance
        and (not require_wheels_in_drivable or wheel.value <= tolerance)
        and (not check_kinematics or not kin.violations)
    )
    return Verdict(
        safe=bool(safe),
        penetration=pen.value,
        min_clearance=clearance,
        wheel_exit=wheel.value,
        max_overhang_exit=overhang.value,
        swept_area_outside_drivable=swept,
        max_curvature=kin.max_curvature,
        max_curvature_rate=kin.max_curvature_rate,
        max_heading_mismatch=kin.max_heading_mismatch,
        problems=tuple(problems),
        worst_penetration_at=pen.point if pen.value > 0 else None,
    )
