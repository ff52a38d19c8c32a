"""The Cartesian judge: is a path of rear-axle poses safe for the bus? (docs/design.md §7)

The judge shares nothing with the planner's approximations (no road-aligned frame, no body points, no
arc-circle distortion). It rebuilds the body at densely interpolated poses in the Cartesian frame and
measures it against the labelled space with exact polygon geometry (shapely/GEOS).

**Interpolation.** Between consecutive poses i, i+1 the bus follows the circular arc that leaves pose i
along its heading ψ_i and passes through the position of pose i+1: with chord c and α = ψ(chord) − ψ_i
(wrapped to [−π, π)), curvature κ = 2 sin α / c, arc length ℓ = c·α / sin α, end heading ψ_i + 2α (a
straight line when α = 0). A planner that rolls out piecewise-constant curvature is reproduced exactly.
The arcs are sampled at ≤ ``spacing`` of arc length (finer where the body passes near obstacles,
below); the given poses are samples.

**Depth measures.** For a set G (``allowed`` or ``drivable``) and a polygon P (body or wheelbase), the
depth of P outside G is δ(P, G) = sup_{p ∈ P} dist(p, G) [m] (0 when P ⊆ G): the farthest any point of P
is from G. It is computed exactly up to a certified bracket: δ ≤ r ⟺ P ⊆ G ⊕ r (G buffered by r), a
polygon containment test. The lower bound is the largest exact depth of a body corner. Where ∂G cuts
P's only outside corner c off by one convex chain, δ(P, G) ≤ dist(c, chain) exactly
(:meth:`busplan.judge.geometry.Rects.chain_bound`); a pose whose bound does not exceed the lower bound
needs nothing more. The others (typically the deepest few, and those over a concave boundary or with an
obstacle under the body) are certified with buffers: r is raised by doubling steps (at the first
failure, points along the edges of what sticks out raise the lower bound) until every polygon is
contained and bisected down to the bracket ``_DEPTH_RESOLUTION`` (0.1 mm). GEOS approximates the
buffer's round joins by chords inscribed in the arcs (``_QUAD_SEGS`` = 64 per quarter circle), which
makes the buffer smaller by at most r·(1 − cos(π/256)) ≈ 7.5e-5·r, so the reported depth is a depth some
point of the body certainly has, and the true supremum exceeds it by at most 0.1 mm + 1.5e-4·δ.
Interior maxima (an obstacle entirely under the body, e.g. a bollard) are found as well as boundary
ones: no sampling of the body is involved in the upper bounds. Only poses whose rectangle is not inside
G enter this computation, and a pose drops out as soon as it is contained.

**Other measures.** Which poses leave G at all is decided without GEOS, exactly (floating point), against
the boundary segments of G near each rectangle (:mod:`busplan.judge.geometry`); GEOS polygons are made
only for the poses that leave. min_clearance is exact at the samples: the distance between two disjoint
polygons is attained at a vertex of one of them, so it is the smallest distance between a body rectangle
and a boundary segment of allowed space near it, min(segment ends → rectangle, rectangle corners →
segment). The swept area is the area of S ∖ drivable, S the region swept by the body moving continuously
through the samples (over the steps next to a pose whose body leaves drivable space), built from the
traces of the body's corners and of the side points abeam the rear axle drawn as chords between samples
(:func:`busplan.judge.swept.swept_area`). A chord misses at most (2/3)·ℓ·ℓ²/(8R) of a trace that moves
ℓ on a circle of radius R (≈ 1e-4 m² per step at Δs = 0.1 m and κ = 0.18 1/m); against unions of bodies
sampled densely (extrapolated to Δs → 0) it agrees within 0.5 % (tests/test_verify.py). The union of the
bodies at the samples alone is far smaller on turns: between two samples a corner moves obliquely to the
body's edges and leaves a tooth of area ≈ ½·Δs²·|κ|·|u| (u: the corner's distance ahead of the rear
axle) outside both bodies.

**Between samples.** The measures are exact at the sampled poses, and the samples are refined
where a part could reach outside its region between two of them: between samples Δs apart on an
arc of curvature κ a part reaches at most b₁ + b₂ beyond the union of its two sampled outlines
(:func:`between_samples`; 0 on a straight line), so an arc whose sampled parts keep a clearance
c ≤ b₁ + b₂ is sampled finer until the bound is below max(c, tolerance/2) (:func:`_refined`). The
depth along the continuous motion then exceeds the sampled one by at most tolerance/2 there, and
nothing elsewhere. An articulated bus's sections are refined with their own axles' motion; the
bellows are judged at the samples.

**Its own space.** The judge labels the scenario's polygons itself (:mod:`busplan.judge.space`, with
the world's labelling, never the planner's), once per scenario object: judging many paths in one
scenario prepares its regions once.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from busplan.core.errors import BusplanError, TimeLimitError
from busplan.core.vehicle import ArticulatedBus, Bus, Vehicle
from busplan.judge.articulated import (
    ARTICULATION_SLACK,
    ARTICULATION_TOLERANCE,
    Sections,
    bellows_clearance,
    bellows_depth,
    rear_headings,
)
from busplan.judge.geometry import (
    Depth,
    Pairs,
    Rects,
    Region,
    max_depth,
    not_within,
    outline_at,
)
from busplan.judge.space import judged_space
from busplan.judge.stop import StopMeasure, measure_stop
from busplan.judge.swept import swept_area, swept_region
from busplan.world.scenario import Scenario

FloatArray = NDArray[np.float64]

_CURVATURE_SLACK = 1e-6  # allowance on the curvature and curvature-rate limits
_HEADING_TOLERANCE = 1e-3  # largest accepted heading mismatch at a pose [rad]
_DEGENERATE_CHORD = 1e-9  # consecutive positions closer than this are the same point [m]
_MAX_SAMPLES = 5_000_000
_CLEARANCE_MARGIN = 0.25  # first search radius around the bodies for the minimum clearance [m]


class VerificationError(BusplanError, ValueError):
    """The poses or the judge's options are invalid (lengths, NaN, spacing), or the scenario has no
    allowed or drivable space to judge against."""


class ReportFigures:
    """The verdict's report figures (max_overhang_exit [m], swept_area_outside_drivable [m²]), measured
    on first use: they are not part of ``safe`` and their construction (the depth outside drivable
    space, the swept region) is work that a caller that plans every cycle and reads only the safety
    figures need not pay for. The measurement keeps the
    judged samples alive until then; pickling (and a deep copy) measures first."""

    __slots__ = ("_measure", "_values")

    def __init__(
        self, measure: Callable[[], tuple[float, float]] | None, values: tuple[float, float] | None = None
    ):
        self._measure = measure
        self._values = values

    def values(self) -> tuple[float, float]:
        """(max_overhang_exit, swept_area_outside_drivable), measured now if not yet."""
        if self._values is None:
            assert self._measure is not None
            self._values = self._measure()
            self._measure = None  # release the samples
        return self._values

    def __reduce__(self) -> tuple[Any, ...]:
        return (ReportFigures, (None, self.values()))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ReportFigures) and self.values() == other.values()

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True)
class Verdict:
    """What the judge measured on a path (lengths in [m], areas in [m²], angles in [rad]).

    safe: penetration ≤ tolerance, and wheel_exit ≤ tolerance (if wheels are required in drivable
        space), and the kinematic checks pass (if checked).
    penetration: δ(body, allowed), the deepest point of the body inside obstacle space, 0 when clear.
    min_clearance: min over poses of dist(body, obstacle space), 0 when touching or penetrating.
    wheel_exit: δ(wheelbase rectangle, drivable).
    max_curvature: max |κ| of the interpolating arcs [1/m].
    max_curvature_rate: max |κ_{i+1} − κ_i| / ((ℓ_i + ℓ_{i+1})/2) over consecutive arcs [1/m per m].
    max_heading_mismatch: max |ψ_{i+1} − (end heading of arc i)| [rad].
    problems: why it is unsafe, each naming the path length and (x, y).
    worst_penetration_at: (x, y) of the deepest body point in obstacle space [m], None when clear.
    figures: the report figures below, measured when first read (None: not measured at all,
        ``verify(report=False)``).
    max_articulation: max |φ| over the judged samples [rad] (articulated bus; None for a rigid one).
    stop: the docking measured at the stop pose (:mod:`busplan.judge.stop`), when a stop pose was given.

    Properties (the report figures, not part of ``safe``):
    max_overhang_exit: δ(body, drivable), the paper's "maximum amount the body exits the road"; None
        without ``figures``.
    swept_area_outside_drivable: area of S ∖ drivable [m²], S the region swept by the body moving
        through the samples (see the module docstring; ≥ the union of the sampled bodies); None
        without ``figures``.
    """

    safe: bool
    penetration: float
    min_clearance: float
    wheel_exit: float
    max_curvature: float
    max_curvature_rate: float
    max_heading_mismatch: float
    problems: tuple[str, ...]
    worst_penetration_at: tuple[float, float] | None
    figures: ReportFigures | None = field(default=None, repr=False)
    max_articulation: float | None = None
    stop: StopMeasure | None = None

    @property
    def max_overhang_exit(self) -> float | None:
        """δ(body, drivable) over the poses [m]: how far the body leaves drivable space (measured on
        first read); None without report figures."""
        return None if self.figures is None else self.figures.values()[0]

    @property
    def swept_area_outside_drivable(self) -> float | None:
        """Area [m²] the body sweeps outside drivable space moving continuously along the path
        (measured on first read); None without report figures."""
        return None if self.figures is None else self.figures.values()[1]

    def to_dict(self) -> dict[str, Any]:
        """The verdict as written in plan files (floats rounded to 1e-6; ``max_articulation`` only for
        an articulated bus)."""
        out: dict[str, Any] = {
            "safe": bool(self.safe),
            "penetration": round(float(self.penetration), 6),
            "min_clearance": round(float(self.min_clearance), 6),
            "wheel_exit": round(float(self.wheel_exit), 6),
            "max_overhang_exit": _rounded(self.max_overhang_exit),
            "swept_area_outside_drivable": _rounded(self.swept_area_outside_drivable),
        }
        if self.max_articulation is not None:
            out["max_articulation"] = _rounded(self.max_articulation)
        return out


def _rounded(v: float | None) -> float | None:
    return None if v is None else round(float(v), 6)


def report_text(v: Verdict, exit_digits: int = 3, area_digits: int = 2) -> str:
    """ "max body exit 0.850 m, swept outside drivable 10.50 m²" (the report figures, and the largest
    articulation of an articulated bus), for messages."""
    phi = f", max articulation {v.max_articulation:.3f} rad" if v.max_articulation is not None else ""
    if v.max_overhang_exit is None or v.swept_area_outside_drivable is None:
        return "max body exit and swept area not measured" + phi
    return (
        f"max body exit {v.max_overhang_exit:.{exit_digits}f} m, swept outside drivable "
        f"{v.swept_area_outside_drivable:.{area_digits}f} m²{phi}"
    )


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
    x: FloatArray, y: FloatArray, heading: FloatArray, arcs: _Arcs, spacing: float | FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, NDArray[np.intp]]:
    """Samples along the arcs (``spacing`` [m] one for all, or one per arc); also returns the index of
    the first sample of every given pose."""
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


#: Rounds of :func:`_refined`, and the finest spacing it samples an arc at [m].
_REFINE_ROUNDS, _FINEST = 12, 2e-4


def between_samples(
    step: float | FloatArray, curvature: float | FloatArray, reach: tuple[float, float]
) -> tuple[FloatArray, FloatArray]:
    """How far [m] the body can reach beyond the union of its outlines at two samples ``step`` Δs [m]
    apart on an arc of ``curvature`` κ [1/m], for a body whose points lie within ``reach`` = (X, Y)
    [m] of the rear axle along and across it: (b₁, b₂), with b₁ = Δs·AB/(A + B), A = 1 + |κ|Y,
    B = |κ|X, near the outline's corners, and b₂ = ½|κ|Δs²(1 + |κ|√(X² + Y²)) everywhere.

    Between the samples the body turns by κΔs about the arc's centre. Seen from the first sample's
    frame a body point (x, y) reaches (x + δ(1 − κy), y + κδx) to first order after a travel δ,
    and from the second's (x − (Δs − δ)(1 − κy), y − κ(Δs − δ)x): it lies in one of the two outlines
    except at a corner, beyond the first outline's end by at most Aδ and the second's side by
    B(Δs − δ), so at most min(Aδ, B(Δs − δ)) ≤ b₁ from both. The second order (the axle's arc,
    ½κδ², and the rotation's, ½κ²δ²r) is b₂. On a straight line (κ = 0) the two outlines' union
    holds the sweep."""
    kappa = np.abs(np.asarray(curvature, dtype=float))
    h = np.asarray(step, dtype=float)
    a, b = 1.0 + kappa * reach[1], kappa * reach[0]
    r = math.hypot(*reach)
    return np.asarray(h * a * b / (a + b)), np.asarray(0.5 * kappa * h * h * (1.0 + kappa * r))


def _refined(
    samples: _Samples, x: FloatArray, y: FloatArray, heading: FloatArray, arcs: _Arcs, spacing: float,
    bus: Bus, regions: tuple[tuple[str, Region], ...], tolerance: float, deadline: float,
) -> tuple[_Samples, Pairs | None]:  # fmt: skip
    """The samples, finer on the arcs where a part passes nearer its region's boundary than it can
    reach between two samples (:func:`between_samples`, b = b₁ + b₂, r the part's farthest corner
    from the rear axle): ``regions`` pairs "bodies" with allowed space and "wheels" with drivable
    space. An arc whose sampled parts (and the next arc's first) keep a clearance c is sampled again
    at the spacing whose reach is 0.8 of max(c, tolerance/2), until no arc needs it (or one reaches
    :data:`_FINEST`). Then between two samples the part lies within b < c of a sampled one that is
    inside its region with clearance c, so inside too, or within tolerance/2 of one that is
    measured; the given spacing is kept elsewhere. Parts outside their region at a sample are
    measured and refused. Also the bodies' pairs with the first region at the returned samples
    (None if not computed there), which the obstacle-space check reads again."""
    if len(arcs.length) == 0 or not regions:
        return samples, None
    reach = {"bodies": _reach(bus.outline()), "wheels": _reach(bus.wheelbase_outline())}
    step = np.full(len(arcs.length), float(spacing))
    for _ in range(_REFINE_ROUNDS):
        _on_time(deadline, "sampling")
        travel, curv = np.diff(samples.s), samples.curvature[:-1]
        parts = [(getattr(samples, part), region, travel, curv, reach[part]) for part, region in regions]
        finer, found = _finer_by_reach(arcs, samples.first, parts, tolerance)
        if finer is None or not _within_budget(arcs, np.minimum(step, finer)):
            return samples, found[0]
        step = np.minimum(step, finer)
        samples = _Samples.along(x, y, heading, arcs, step, bus)
    return samples, None


def _within_budget(arcs: _Arcs, step: FloatArray) -> bool:
    """Whether sampling the arcs at ``step`` stays within :data:`_MAX_SAMPLES` (past it the
    refinement stops: only a path that grazes its region's boundary for kilometres gets there)."""
    return int(np.maximum(1, np.ceil(arcs.length / step - 1e-9)).sum()) + 1 <= _MAX_SAMPLES


def _finer_by_reach(
    arcs: _Arcs,
    first: NDArray[np.intp],
    parts: list[tuple[Rects, Region, FloatArray, FloatArray, tuple[float, float]]],
    tolerance: float,
) -> tuple[FloatArray | None, list[Pairs]]:
    """The spacing [m] per arc at which every part certainly stays in its region between two samples,
    where the present spacing does not show it (the rule of :func:`_refined`); None when it does
    everywhere (or the arcs needing it are at :data:`_FINEST`). A part is its rectangles at the
    samples, its region, the travel Δs [m] and curvature κ [1/m] of its own axle over each interval
    between samples, and its reach r [m] (:func:`between_samples`). Also each part's pairs (within
    at least :data:`_CLEARANCE_MARGIN`), for the checks that follow on the same samples."""
    per_arc = np.diff(first)
    h = arcs.length / np.maximum(per_arc, 1)
    arc = np.repeat(np.arange(len(arcs.length)), per_arc)  # the arc of each interval
    worst = np.zeros(len(arcs.length))  # reach over target, the largest over the arc's intervals
    found: list[Pairs] = []
    for rects, region, travel, curvature, reach in parts:
        b1, b2 = between_samples(travel, curvature, reach)
        # every boundary segment nearer a sample than it can reach is among the pairs
        margin = max(_CLEARANCE_MARGIN, 1.01 * float(np.max(b1 + b2, initial=0.0)))
        pairs = rects.pairs(region, margin)
        found.append(pairs)
        clear = np.full(len(rects), np.inf)
        if pairs.rect.size:
            np.minimum.at(clear, pairs.rect, rects.distance(pairs, region.segments, margin))
        target = np.maximum(np.minimum(clear[:-1], clear[1:]), max(0.5 * tolerance, 1e-15))
        np.maximum.at(worst, arc, (b1 + b2) / target)
    need = (worst >= 1.0) & (h > _FINEST) & ~arcs.behind
    if not need.any():
        return None, found
    out = np.full(len(arcs.length), np.inf)
    # the reach is at most linear in the spacing once below the present one: 0.8 of the target
    out[need] = np.maximum(np.minimum(0.8 * h[need] / worst[need], 0.5 * h[need]), _FINEST)
    return out, found


def _reach(outline: ArrayLike) -> tuple[float, float]:
    """How far a vehicle-frame outline reaches from its axle (the frame's origin) along and across
    it: (max |x|, max |y|) [m]."""
    pts = np.abs(np.asarray(outline, dtype=float))
    return float(pts[:, 0].max()), float(pts[:, 1].max())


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


def _polygons(corners: FloatArray) -> NDArray[np.object_]:
    return np.asarray(shapely.polygons(corners), dtype=object)


def body_polygons(bus: Bus, x: ArrayLike, y: ArrayLike, heading: ArrayLike) -> NDArray[np.object_]:
    """The body rectangle at each rear-axle pose (x, y [m], heading [rad]): an array of polygons."""
    xa, ya, ha = _as_poses(x, y, heading)
    return _polygons(outline_at(bus.outline(), xa, ya, ha))


def wheelbase_polygons(bus: Bus, x: ArrayLike, y: ArrayLike, heading: ArrayLike) -> NDArray[np.object_]:
    """The wheelbase rectangle x ∈ [0, L], |y| ≤ w/2 at each rear-axle pose: an array of polygons."""
    xa, ya, ha = _as_poses(x, y, heading)
    return _polygons(outline_at(bus.wheelbase_outline(), xa, ya, ha))


def _positive(name: str, v: float) -> float:
    if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
        raise VerificationError(f"{name} must be a positive finite number, got {v!r}")
    return float(v)


# ---------------------------------------------------------------------------------------- kinematics
class _Kinematics(NamedTuple):
    """Kinematic measures of the arcs and the (pose index, text) of each violated limit."""

    max_curvature: float
    max_curvature_rate: float
    max_heading_mismatch: float
    violations: tuple[tuple[int, str], ...]


def _kinematics(arcs: _Arcs, heading: FloatArray, bus: Vehicle) -> _Kinematics:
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
    articulation: ArrayLike | None = None,
    stop_index: int | None = None,
    sweepable_is_obstacle: bool = False,
    require_wheels_in_drivable: bool = True,
    check_kinematics: bool = True,
    spacing: float = 0.1,
    tolerance: float = 1e-3,
    deadline: float = math.inf,
    report: bool = True,
) -> Verdict:
    """Judge the path of rear-axle poses (x, y [m], heading [rad], in driving order) in ``scenario``.

    articulation: for an articulated bus (required there, refused otherwise): the poses are the middle
        axle's and φ [rad] the articulation angle at each; both sections and the bellows are judged
        (:mod:`busplan.judge.articulated`), |φ| ≤ max_articulation, and the given φ must follow from
        the first one along the path (within 1e-3 rad).
    stop_index: the index of the pose where the bus stops at the scenario's stop: the docking is
        measured there (:mod:`busplan.judge.stop`) and must be within its tolerances for ``safe``.

    sweepable_is_obstacle: count sweepable regions as obstacles (allowed = drivable).
    require_wheels_in_drivable: the wheelbase rectangle must stay in drivable space (wheel_exit ≤ tol).
    check_kinematics: the arcs must respect bus.max_curvature and bus.max_curvature_rate (+1e-6) and
        reproduce the given headings (mismatch ≤ 1e-3 rad).
    spacing: largest arc length Δs between judged poses [m] (> 0, default 0.1).
    tolerance: largest accepted penetration and wheel exit [m] (≥ 0, default 1e-3).
    deadline: a ``time.perf_counter()`` value, checked between the judge's stages (sampling, obstacle
        space, drivable space); past it the judge stops with
        :class:`busplan.core.errors.TimeLimitError` (a judgement is complete or not given). The report
        figures are measured after, when first read, whatever the deadline.
    report: give the report figures max_overhang_exit and swept_area_outside_drivable, measured when
        first read (:class:`ReportFigures`); without
        them they are None, and ``safe`` and every other figure are the same.

    Raises :class:`VerificationError` for invalid poses or options, or a scenario without allowed or
    drivable space.
    """
    _on_time(deadline, "start")
    xa, ya, ha = _as_poses(x, y, heading)
    spacing = _positive("spacing", spacing)
    _check_tolerance(tolerance)
    allowed, drivable = _judged_regions(scenario, sweepable_is_obstacle, deadline)
    arcs = _arcs(xa, ya, ha)
    bus = scenario.bus
    if isinstance(bus, ArticulatedBus) or articulation is not None:
        if not isinstance(bus, ArticulatedBus):
            raise VerificationError(
                "articulation angles are given, but the scenario's bus is not articulated"
            )
        phi = _articulation(articulation, len(xa))
        verdict = _verify_articulated(
            bus, xa, ya, ha, phi, arcs, spacing, allowed, drivable, tolerance,
            require_wheels_in_drivable, check_kinematics, deadline, report,
        )  # fmt: skip
        return _docked(verdict, scenario, xa, ya, ha, phi, stop_index)
    samples = _Samples.along(xa, ya, ha, arcs, spacing, bus)
    parts = (
        (("bodies", allowed), ("wheels", drivable)) if require_wheels_in_drivable else (("bodies", allowed),)
    )
    samples, near = _refined(samples, xa, ya, ha, arcs, spacing, bus, parts, tolerance, deadline)
    _on_time(deadline, "sampling")

    problems: list[str] = []
    pen, clearance = _obstacle_space(samples, allowed, tolerance, problems, near=near)
    _on_time(deadline, "obstacle space")
    wheel, near_drivable = _drivable_space(samples, drivable, tolerance, require_wheels_in_drivable, problems)
    _on_time(deadline, "drivable space")
    kin = _kinematics(arcs, ha, scenario.bus)
    if check_kinematics:
        problems.extend(f"{text}, {samples.where(int(samples.first[i]))}" for i, text in kin.violations)

    safe = (
        pen.value <= tolerance
        and (not require_wheels_in_drivable or wheel.value <= tolerance)
        and (not check_kinematics or not kin.violations)
    )
    figures = (
        ReportFigures(_report_measure(samples, drivable, near_drivable, bus.outline())) if report else None
    )
    verdict = _verdict(bool(safe), pen, clearance, wheel, kin, problems, figures)
    return _docked(verdict, scenario, xa, ya, ha, np.zeros(len(xa)), stop_index)


def _docked(
    verdict: Verdict, scenario: Scenario, x: FloatArray, y: FloatArray, heading: FloatArray, phi: FloatArray,
    index: int | None,
) -> Verdict:  # fmt: skip
    """``verdict`` with the docking measured at pose ``index`` (if given): unsafe when it is not
    within the stop's tolerances."""
    if index is None:
        return verdict
    stop = scenario.stop
    if stop is None:
        raise VerificationError("a stop pose is given, but the scenario has no [stop]")
    if not 0 <= index < len(x):
        raise VerificationError(f"the stop pose {index} is not one of the path's {len(x)} poses")
    pose = (float(x[index]), float(y[index]), float(heading[index]), float(phi[index]))
    m = measure_stop(scenario.bus, stop, *pose, index)
    problems = verdict.problems + tuple(f"at the stop: {p}" for p in m.problems)
    return dataclasses.replace(verdict, safe=verdict.safe and m.within, problems=problems, stop=m)


# ---------------------------------------------------------------------------------------- verify steps
def _on_time(deadline: float, stage: str) -> None:
    """Raises :class:`TimeLimitError` naming ``stage`` once ``time.perf_counter()`` is past ``deadline``."""
    if time.perf_counter() > deadline:
        raise TimeLimitError(f"time limit reached while the judge checked the path ({stage})")


def _check_tolerance(tolerance: float) -> None:
    """The judge's tolerance [m] is a finite number ≥ 0, else :class:`VerificationError`."""
    if not isinstance(tolerance, int | float) or not math.isfinite(tolerance) or tolerance < 0:
        raise VerificationError(f"tolerance must be a finite number ≥ 0, got {tolerance!r}")


def _judged_regions(
    scenario: Scenario, sweepable_is_obstacle: bool, deadline: float = math.inf
) -> tuple[Region, Region]:
    """The judge's own prepared (allowed, drivable) regions of ``scenario`` (:mod:`busplan.judge.space`;
    allowed = drivable with ``sweepable_is_obstacle``). Raises :class:`VerificationError` if either is
    empty, :class:`TimeLimitError` if the space being made in the background is not ready by
    ``deadline``."""
    judged = judged_space(scenario, deadline)
    allowed_geom = judged.space.drivable if sweepable_is_obstacle else judged.space.allowed
    for name, g in (("allowed (drivable or sweepable)", allowed_geom), ("drivable", judged.space.drivable)):
        if g.is_empty:
            raise VerificationError(f"scenario {scenario.name!r} has no {name} space to judge the path in")
    return judged.allowed_for(sweepable_is_obstacle), judged.drivable


@dataclass(frozen=True, eq=False)
class _Samples:
    """The judged poses: samples of the interpolating arcs (:func:`_sample`) and the bus's body and
    wheelbase rectangles at them.

    x, y [m], heading [rad], s: path length from the first pose [m], curvature: κ of each sample's arc
    [1/m]; first: the index of the sample of every given pose."""

    bus: Vehicle
    x: FloatArray
    y: FloatArray
    heading: FloatArray
    s: FloatArray
    curvature: FloatArray
    first: NDArray[np.intp]
    bodies: Rects
    wheels: Rects

    @classmethod
    def along(
        cls, x: FloatArray, y: FloatArray, heading: FloatArray, arcs: _Arcs, spacing: float | FloatArray,
        bus: Bus,
    ) -> _Samples:  # fmt: skip
        """The samples at ≤ ``spacing`` [m] (one for all, or one per arc) of arc length along ``arcs``
        (the given poses among them)."""
        sx, sy, sh, ss, curv, first = _sample(x, y, heading, arcs, spacing)
        bodies = Rects(bus.outline(), sx, sy, sh)
        wheels = Rects(bus.wheelbase_outline(), sx, sy, sh)
        return cls(bus, sx, sy, sh, ss, curv, first, bodies, wheels)

    def __len__(self) -> int:
        return len(self.x)

    def where(self, i: int, point: tuple[float, float] | None = None) -> str:
        """Where sample i is, "at path length … m (x=…, y=…)", with ``point`` [m] (default: its position)."""
        px, py = point if point is not None else (self.x[i], self.y[i])
        return f"at path length {self.s[i]:.2f} m (x={px:.2f}, y={py:.2f})"

    def depth_problem(
        self, what: str, depth: Depth, rects: Rects, out: NDArray[np.intp], region: Region, tolerance: float
    ) -> str | None:
        """The problem text of a depth measure above ``tolerance`` [m] (None when within it): where the
        deepest point is, and the span of the samples (among ``out``, those whose rectangle leaves
        ``region``) that exceed the tolerance."""
        if depth.value <= tolerance or depth.pose is None:
            return None
        bad = out[not_within(rects.polygons(out), np.arange(len(out)), region.geom, tolerance)[0]]
        if bad.size == 0:  # only the deepest pose, within the buffer's chord error of the tolerance
            bad = np.array([depth.pose])
        span = f"at path length {self.s[bad[0]]:.2f} m"
        if bad.size > 1:
            span = f"between path length {self.s[bad.min()]:.2f} m and {self.s[bad.max()]:.2f} m"
        return (
            f"{what} by {depth.value:.3f} m {self.where(depth.pose, depth.point)}; {bad.size} of {len(self)} "
            f"judged poses exceed the tolerance {tolerance:g} m, {span}"
        )


def _obstacle_space(
    samples: _Samples, allowed: Region, tolerance: float, problems: list[str], part: str = "",
    near: Pairs | None = None,
) -> tuple[Depth, float]:  # fmt: skip
    """Obstacle space: the penetration δ(body, allowed) [m] (certified bracket, :func:`max_depth`) and the
    exact minimum clearance [m] of the bodies (0 when one leaves allowed space); appends the
    penetration's problem to ``problems`` when it exceeds ``tolerance`` [m].

    The bodies are inside allowed space iff no boundary segment meets them and their centres are in it;
    the pairs within the clearance margin hold them all (``near``: those pairs, or pairs within a
    larger margin, already found for these samples)."""
    bodies = samples.bodies
    near_allowed = near if near is not None else bodies.pairs(allowed, _CLEARANCE_MARGIN)
    body_out = np.flatnonzero(~bodies.inside(allowed, near_allowed))
    pen = max_depth(bodies, body_out, allowed, near_allowed)
    clearance = 0.0 if body_out.size else bodies.clearance(allowed, near_allowed)
    what = f"{part}body penetrates obstacle space"
    problem = samples.depth_problem(what, pen, bodies, body_out, allowed, tolerance)
    if problem is not None:
        problems.append(problem)
    return pen, clearance


def _drivable_space(
    samples: _Samples, drivable: Region, tolerance: float, require_wheels: bool, problems: list[str],
    part: str = "",
) -> tuple[Depth, Pairs]:  # fmt: skip
    """Drivable space: the wheel exit δ(wheelbase, drivable) [m] and the pairs of bodies and drivable
    boundary segments that meet them (margin 0; the wheelbase lies inside the body, so they hold the
    wheelbase's too); appends the wheel exit's problem when ``require_wheels`` and it exceeds
    ``tolerance`` [m]."""
    near_drivable = samples.bodies.pairs(drivable, 0.0)
    wheels = samples.wheels
    wheel_out = np.flatnonzero(~wheels.inside(drivable, near_drivable))
    wheel = max_depth(wheels, wheel_out, drivable, near_drivable)
    if require_wheels:
        what = f"{part}wheelbase leaves drivable space"
        problem = samples.depth_problem(what, wheel, wheels, wheel_out, drivable, tolerance)
        if problem is not None:
            problems.append(problem)
    return wheel, near_drivable


def _report_measure(
    samples: _Samples, drivable: Region, near_drivable: Pairs, outline: FloatArray
) -> Callable[[], tuple[float, float]]:
    """The measurement of the report figures (:class:`ReportFigures`): (max_overhang_exit
    δ(body, drivable) [m], swept_area_outside_drivable [m²]) of the bodies (vehicle-frame
    ``outline``), run when first read."""

    def measure_report() -> tuple[float, float]:
        s, bodies = samples, samples.bodies
        off_road = ~bodies.inside(drivable, near_drivable)
        overhang = max_depth(bodies, np.flatnonzero(off_road), drivable, near_drivable).value
        return overhang, swept_area(bodies, s.x, s.y, s.heading, s.curvature, outline, off_road, drivable)

    return measure_report


def _verdict(
    safe: bool,
    pen: Depth,
    clearance: float,
    wheel: Depth,
    kin: _Kinematics,
    problems: list[str],
    figures: ReportFigures | None,
) -> Verdict:
    """The verdict of the measures: penetration and wheel exit [m] (worst point only when penetrating),
    clearance [m], the kinematic maxima, and the problems in the order found."""
    return Verdict(
        safe=safe,
        penetration=pen.value,
        min_clearance=clearance,
        wheel_exit=wheel.value,
        max_curvature=kin.max_curvature,
        max_curvature_rate=kin.max_curvature_rate,
        max_heading_mismatch=kin.max_heading_mismatch,
        problems=tuple(problems),
        worst_penetration_at=pen.point if pen.value > 0 else None,
        figures=figures,
    )


# ---------------------------------------------------------------------------------------- articulated
def _articulation(articulation: ArrayLike | None, n: int) -> FloatArray:
    """The given articulation angles as a finite (n,) array [rad], else :class:`VerificationError`."""
    if articulation is None:
        raise VerificationError("an articulated bus's path needs its articulation angles (articulation=...)")
    try:
        a = np.asarray(articulation, dtype=float)
    except (TypeError, ValueError) as exc:
        raise VerificationError(f"articulation must be numbers: {exc}") from None
    if a.shape != (n,):
        raise VerificationError(f"articulation must have one angle per pose ({n}), got shape {a.shape}")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise VerificationError(f"articulation[{bad[0]}] is {a[bad[0]]}, expected a finite number")
    return a


def _verify_articulated(
    bus: ArticulatedBus, x: FloatArray, y: FloatArray, heading: FloatArray, phi: FloatArray, arcs: _Arcs,
    spacing: float, allowed: Region, drivable: Region, tolerance: float, require_wheels: bool,
    check_kinematics: bool, deadline: float, report: bool,
) -> Verdict:  # fmt: skip
    """:func:`verify` for an articulated bus: the rear section's heading integrated along the samples
    (:func:`busplan.judge.articulated.rear_headings`), each section's body and low part measured as a
    rigid bus's, the bellows as convex quadrilaterals (GEOS where that test cannot show them inside),
    and the articulation checked."""
    step = np.full(len(arcs.length), float(spacing))
    shift = np.array([bus.rear_wheelbase, 0.0])  # the rear section's joint frame → its axle frame
    for _ in range(_REFINE_ROUNDS):
        sx, sy, sh, ss, curv, first = _sample(x, y, heading, arcs, step)
        th2, arrived = rear_headings(bus, sh, ss, curv, first, phi)
        sec = Sections.at(bus, sx, sy, sh, th2)
        _on_time(deadline, "sampling")
        # each section's own axle: the middle axle on its arcs, the rear axle as it is towed
        travel = np.diff(ss)
        rear_travel = np.hypot(np.diff(sec.rear_x), np.diff(sec.rear_y))
        turn = np.angle(np.exp(1j * np.diff(sec.rear_heading)))
        rear_curv = np.where(rear_travel > 1e-12, turn / np.maximum(rear_travel, 1e-12), 0.0)
        front_curv = np.repeat(arcs.curvature, np.diff(first))
        parts = [
            (sec.front_body, allowed, travel, front_curv, _reach(bus.front_outline())),
            (sec.rear_body, allowed, rear_travel, rear_curv, _reach(sec.rear_outline)),
        ]
        if require_wheels:
            parts += [
                (sec.front_low, drivable, travel, front_curv, _reach(bus.front_low_outline())),
                (sec.rear_low, drivable, rear_travel, rear_curv, _reach(bus.rear_low_outline() + shift)),
            ]
        finer, _ = _finer_by_reach(arcs, first, parts, tolerance)
        if finer is None or not _within_budget(arcs, np.minimum(step, finer)):
            break
        step = np.minimum(step, finer)
    front = _Samples(bus, sx, sy, sh, ss, curv, first, sec.front_body, sec.front_low)
    rear = _Samples(bus, sx, sy, sh, ss, curv, first, sec.rear_body, sec.rear_low)
    problems: list[str] = []
    pens, clearances, wheels, near = [], [], [], []
    for part, samples in (("front section ", front), ("rear section ", rear)):
        pen, clearance = _obstacle_space(samples, allowed, tolerance, problems, part)
        pens.append(pen)
        clearances.append(clearance)
    _on_time(deadline, "obstacle space")
    b_pen, _ = bellows_depth(sec.bellows, allowed, tolerance)
    if b_pen.value > tolerance and b_pen.pose is not None:
        problems.append(
            f"bellows penetrates obstacle space by {b_pen.value:.3f} m {front.where(b_pen.pose, b_pen.point)}"
        )
    pens.append(b_pen)
    clearances.append(0.0 if b_pen.value > 0 else bellows_clearance(sec.bellows, allowed, min(clearances)))
    for part, samples in (("front section ", front), ("rear section ", rear)):
        wheel, pairs = _drivable_space(samples, drivable, tolerance, require_wheels, problems, part)
        wheels.append(wheel)
        near.append(pairs)
    b_wheel, _ = bellows_depth(sec.bellows, drivable, tolerance)
    if require_wheels and b_wheel.value > tolerance and b_wheel.pose is not None:
        problems.append(
            f"bellows leaves drivable space by {b_wheel.value:.3f} m "
            f"{front.where(b_wheel.pose, b_wheel.point)}"
        )
    wheels.append(b_wheel)
    _on_time(deadline, "drivable space")
    kin = _kinematics(arcs, heading, bus)
    art_problems = _articulation_problems(bus, phi, arrived, sec.articulation, first)
    if check_kinematics:
        problems.extend(f"{text}, {front.where(int(front.first[i]))}" for i, text in kin.violations)
        problems.extend(f"{text}, {front.where(int(j))}" for j, text in art_problems)
    pen = max(pens, key=lambda d: d.value)
    wheel = max(wheels, key=lambda d: d.value)
    safe = (
        pen.value <= tolerance
        and (not require_wheels or wheel.value <= tolerance)
        and (not check_kinematics or not (kin.violations or art_problems))
    )
    figures = None
    if report:

        def measure() -> tuple[float, float]:
            return _articulated_report(bus, front, rear, sec, drivable, near)

        figures = ReportFigures(measure)
    verdict = _verdict(bool(safe), pen, min(clearances), wheel, kin, problems, figures)
    return dataclasses.replace(verdict, max_articulation=float(np.max(np.abs(sec.articulation))))


def _articulation_problems(
    bus: ArticulatedBus, given: FloatArray, arrived: FloatArray, judged: FloatArray, first: NDArray[np.intp]
) -> list[tuple[int, str]]:
    """(sample, text) of each articulation check that fails: the limit |φ| ≤ φ_max over the samples
    (``judged``), and the given φ of each pose against the integration ``arrived`` there."""
    out: list[tuple[int, str]] = []
    worst = int(np.argmax(np.abs(judged)))
    if abs(judged[worst]) > bus.max_articulation + ARTICULATION_SLACK:
        out.append(
            (
                worst,
                f"articulation {judged[worst]:.4f} rad exceeds the bus's max_articulation "
                f"{bus.max_articulation:g} rad",
            )
        )
    mismatch = np.abs(_wrap(given - arrived))
    i = int(np.argmax(mismatch))
    if mismatch[i] > ARTICULATION_TOLERANCE:
        out.append(
            (
                int(first[i]),
                f"articulation of pose {i} differs by {mismatch[i]:.4f} rad from the rear section's heading "
                f"integrated along the arc reaching it (tolerance {ARTICULATION_TOLERANCE:g} rad): the poses "
                "are not a drivable motion of the articulated bus",
            )
        )
    return out


def _articulated_report(
    bus: ArticulatedBus, front: _Samples, rear: _Samples, sec: Sections, drivable: Region,
    near: list[Pairs],
) -> tuple[float, float]:  # fmt: skip
    """(max_overhang_exit [m], swept_area_outside_drivable [m²]) of the whole articulated bus: the
    deeper body exit of the two sections, and the area outside drivable space of the union of the two
    sections' swept regions and the bellows at the samples next to an exit."""
    exits, regions = [], []
    for samples, pairs, x, y, heading, outline in (
        (front, near[0], front.x, front.y, front.heading, bus.front_outline()),
        (rear, near[1], sec.rear_x, sec.rear_y, sec.rear_heading, sec.rear_outline),
    ):
        off_road = ~samples.bodies.inside(drivable, pairs)
        exits.append(max_depth(samples.bodies, np.flatnonzero(off_road), drivable, pairs).value)
        curvature = _step_curvature(x, y, heading)
        regions.append(swept_region(samples.bodies, x, y, heading, curvature, outline, off_road))
        if off_road.any():
            regions.append(shapely.union_all(sec.bellows_polygons(np.flatnonzero(off_road))))
    swept = shapely.union_all(regions)
    return max(exits), float(shapely.area(shapely.difference(swept, drivable.geom)))


def _step_curvature(x: FloatArray, y: FloatArray, heading: FloatArray) -> FloatArray:
    """Δheading / chord of each step between samples [1/m] (the last repeats)."""
    chord = np.hypot(np.diff(x), np.diff(y))
    k = _wrap(np.diff(heading)) / np.maximum(chord, 1e-12)
    return np.append(k, k[-1:]) if k.size else np.zeros(len(x))
