"""Labelled regions → the space the body may occupy and the space the wheels may occupy.

Semantics (docs/design.md §3, docs/scenario-format.md): space covered by no region is obstacle; where an
obstacle overlaps drivable or sweepable, obstacle wins; drivable wins over sweepable.

:class:`Corridors` turns a :class:`LabelledSpace` into lateral bounds along the reference path
(docs/design.md §3): per station, the interval of the normal the body (resp. the wheelbase) may occupy.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry.base import BaseGeometry

from busplan.core.errors import GeometryError, ScenarioError, SettingsError
from busplan.core.geometry import FloatArray, ReferencePath
from busplan.core.kernels import kernel
from busplan.planning.corridor_cuts import (
    TOL,
    Boundary,
    Deadline,
    Edges,
    Frame,
    clear_cells,
    edge_feet,
    find_feet,
    scatter_max,
    scatter_min,
    segment_cuts,
    station_intervals,
)
from busplan.world.labels import Label, Region
from busplan.world.space import LabelledSpace

#: Longest boundary edge, in units of the station spacing h: the cells' pieces are cut at exact
#: crossings with the normals, so longer edges cost less and change the bounds by the bend bound
#: only (docs/design.md §3).
EDGE = 1.0


# ====================================================================== lateral corridors
class CorridorKind(StrEnum):
    """Which part of the bus a corridor bounds (docs/design.md §3): the body vs the obstacle-free space
    (``LabelledSpace.allowed``), the wheelbase vs the drivable space (``LabelledSpace.drivable``)."""

    BODY = "body"
    WHEELS = "wheels"


@dataclass(frozen=True)
class CorridorSettings:
    """How corridors are sampled.

    spacing: station grid spacing h in [m] (the grid uses the largest h' ≤ h that divides
        [s_min, s_max] evenly); default 0.1.
    lateral_range: R, how far each side of the reference each normal is cut, in [m]; default 12.
    window: half-width w in [m] of the s-interval [s − w, s + w] over which :meth:`Corridors.bounds`
        takes the tightest bound; default 0 (the cell of s only).
    singular_margin: μ in (0, 1]; on the inside of a curve the normal is cut at t = μ/|κ(s)| [m],
        short of the centre of curvature where the road-aligned frame stops being unique; default 0.9.
    """

    spacing: float = 0.1
    lateral_range: float = 12.0
    window: float = 0.0
    singular_margin: float = 0.9

    def __post_init__(self) -> None:
        checks = (
            ("spacing", self.spacing, self.spacing > 0, "positive"),
            ("lateral_range", self.lateral_range, self.lateral_range > 0, "positive"),
            ("window", self.window, self.window >= 0, "≥ 0"),
            ("singular_margin", self.singular_margin, 0 < self.singular_margin <= 1, "in (0, 1]"),
        )
        for name, value, ok, expected in checks:
            if not (np.isfinite(value) and ok):
                raise SettingsError(f"CorridorSettings.{name} must be finite and {expected}, got {value!r}")


@dataclass(frozen=True)
class _KindBounds:
    lower: FloatArray  # (n+1,) per station, closed = +inf
    upper: FloatArray  # (n+1,) per station, closed = −inf
    cell_lower: FloatArray  # (n,) per cell [s_j, s_{j+1}]
    cell_upper: FloatArray
    win_lower: FloatArray  # padded: max of cell_lower over the m cells starting at each index
    win_upper: FloatArray  # padded: min of cell_upper over the m cells starting at each index


class Corridors:
    """Lateral bounds lower(s) ≤ t ≤ upper(s) [m] along the reference path, per :class:`CorridorKind`.

    A point p = γ(s) + t·n(s) satisfies the corridor at s if lower(s) ≤ t ≤ upper(s). A station
    (or cell) with no admissible interval is *closed*: lower = +inf, upper = −inf, so lower > upper.

    Build with :meth:`build`; the algorithm is in the docstrings of its steps. Attributes: ``stations``
    (n+1,) the grid s_min = s_0 < … < s_n = s_max [m]; ``spacing`` h [m], the actual grid step;
    ``settings``.
    """

    def __init__(
        self,
        stations: FloatArray,
        settings: CorridorSettings,
        bounds: dict[CorridorKind, _KindBounds],
        window_cells: int,
        pad: int,
        space: LabelledSpace | None = None,
    ) -> None:
        self.space = space  # the labelled space the corridors were cut from
        self.stations = stations
        self.settings = settings
        self.s_min = float(stations[0])
        self.s_max = float(stations[-1])
        self.n_cells = len(stations) - 1
        self.spacing = (self.s_max - self.s_min) / self.n_cells
        self._b = bounds
        self._m = window_cells
        self._pad = pad

    # ------------------------------------------------------------------ construction
    @classmethod
    def build(
        cls,
        space: LabelledSpace,
        path: ReferencePath,
        regions: Sequence[Region] = (),
        *,
        s_min: float,
        s_max: float,
        settings: CorridorSettings = CorridorSettings(),
        deadline: float = math.inf,
    ) -> Corridors:
        """Cut the normals of ``path`` on stations s_min..s_max [m] with ``space``, in four steps:

        1. normal segments: per station the intervals [t_lo, t_hi] [m] of its normal inside allowed
           (BODY) and drivable (WHEELS) space (:func:`_station_grid`, :func:`_boundary_edges`);
        2. the "side" rule: per station one body and one wheel interval (:func:`_side_caps`,
           :func:`_choose_intervals`);
        3. cells: per cell the interval of its two stations, cleared of the boundary (:func:`_cell_bounds`);
        4. window: the sliding max/min over a window's cells, for O(1) queries (:func:`_kind_bounds`).

        Conservativeness: every (s, t) with lower < t < upper returned by :meth:`bounds` is in the
        region, exactly on straight roads and to leading order in κh² on curves (the tests check
        both with shapely). Closing cells where the chosen intervals of two stations belong to
        different channels (an obstacle on the reference picked on different sides) is part of
        this: force the side with ``Region.side`` there.

        regions: the scenario's regions; only obstacles with ``side`` set are used here (their
            polygons must also be obstacles of ``space``).
        s_min, s_max: first and last station [m]; may lie outside [0, path.length] (the path
            continues straight there).
        deadline: a ``time.perf_counter()`` value [s]; it is checked before the first stage, between
            stages and after every :data:`~busplan.planning.corridor_cuts.TIMED_GROUP` blocks of stations
            (~25 m at h = 0.1 m) of the foot-point search.

        Raises :class:`SettingsError` for s_min ≥ s_max or non-finite stations,
        :class:`ScenarioError` for a region side other than "left", "right" or None, and
        :class:`TimeLimitError` once the deadline has passed (the message names the stage and the
        stations done).
        """
        clock = Deadline(deadline, float(s_min))
        clock.check("start", float(s_min))
        stations = _station_grid(s_min, s_max, settings.spacing)
        sides = _side_regions(regions)
        frame = Frame.of(path, stations, settings.lateral_range, settings.singular_margin)
        lo_cap, hi_cap = _side_caps(sides, frame, len(stations))
        clock.check("side regions", float(s_min))
        # BODY, WHEELS; one region for both where no space is sweepable (allowed space is then
        # drivable space, to the coordinate): the WHEELS bounds are then the BODY bounds (the wheel
        # interval is the drivable one inside the chosen body interval: the same one)
        geoms = _regions(space)
        ring, edges = _boundary_edges(geoms, path, frame, settings, clock)
        clock.check("edge feet", float(s_max))
        intervals = station_intervals(geoms, ring, edges, frame)
        st_lo, st_hi = _choose_intervals(intervals[0], intervals[-1], lo_cap, hi_cap)
        clock.check("station intervals", float(s_max))
        k = len(geoms)
        cl, cu = _cell_bounds(ring, edges, frame, st_lo[:k], st_hi[:k], settings.singular_margin)
        if k == 1:
            cl, cu = np.repeat(cl, 2, axis=0), np.repeat(cu, 2, axis=0)
        m, pad = _window_cells(settings.window, frame.h)
        bounds = {
            kind: _kind_bounds(st_lo[i], st_hi[i], cl[i], cu[i], m, pad)
            for i, kind in enumerate((CorridorKind.BODY, CorridorKind.WHEELS))
        }
        return cls(_frozen(stations), settings, bounds, m, pad, space)

    # ------------------------------------------------------------------ queries
    def lower(self, kind: CorridorKind) -> FloatArray:
        """Raw lower (right) bound per station [m], +inf where closed (read-only)."""
        return self._b[kind].lower

    def upper(self, kind: CorridorKind) -> FloatArray:
        """Raw upper (left) bound per station [m], −inf where closed (read-only)."""
        return self._b[kind].upper

    def cell_bounds(self, kind: CorridorKind) -> tuple[FloatArray, FloatArray]:
        """Conservative (lower, upper) per cell [s_j, s_{j+1}] [m], before windowing (read-only)."""
        b = self._b[kind]
        return b.cell_lower, b.cell_upper

    def bounds(self, kind: CorridorKind, s: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(lower, upper) [m] at stations ``s`` [m] (any shape): the tightest cell bound over the cells
        meeting [s − w, s + w], cell index ⌊(s − s_min)/h⌋ with s clipped to [s_min, s_max] (so
        queries outside the grid get the end cells' bounds). O(1) per point, no Python loop.

        Raises :class:`GeometryError` if any s is NaN."""
        s = _query_stations(s)
        b = self._b[kind]
        h = self.spacing
        x = np.clip((s - self.s_min) / h, 0.0, np.nextafter(float(self.n_cells), 0.0))
        q = self.settings.window / h
        a = np.floor(x - q).astype(np.intp) + self._pad
        c = np.floor(x + q).astype(np.intp) + (self._pad - self._m + 1)
        lower = np.maximum(b.win_lower[a], b.win_lower[c])
        upper = np.minimum(b.win_upper[a], b.win_upper[c])
        return lower, upper

    def bounds_around(self, kind: CorridorKind, s: ArrayLike, delta: float) -> tuple[FloatArray, FloatArray]:
        """:meth:`bounds_between` s − δ and s + δ [m] (any shape of s): the bounds valid for every
        station within δ of s.

        Raises :class:`GeometryError` if any s is NaN."""
        s = _query_stations(s)
        return self.bounds_between(kind, s - delta, s + delta)

    def bounds_between(self, kind: CorridorKind, a: ArrayLike, b: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The tightest cell bounds over the cells meeting [a − w, b + w] [m], a ≤ b elementwise (any
        one shape), stations clipped to [s_min, s_max] as in :meth:`bounds`: the bounds valid for every
        station in [a, b], in one compiled pass (:func:`_range_bounds`); equal to :meth:`bounds` where
        a = b.

        Raises :class:`GeometryError` if any a or b is NaN, or a > b somewhere."""
        a, b = np.broadcast_arrays(_query_stations(a), _query_stations(b))
        if np.any(a > b):
            raise GeometryError("corridor query ranges need a ≤ b")
        kb = self._b[kind]
        flat_a, flat_b = np.ascontiguousarray(a).ravel(), np.ascontiguousarray(b).ravel()
        lower, upper = np.empty_like(flat_a), np.empty_like(flat_a)
        h = self.spacing
        _range_bounds(
            kb.win_lower, kb.win_upper, self.s_min, h, np.nextafter(float(self.n_cells), 0.0),
            self.settings.window / h, self._pad, self._m, flat_a, flat_b, lower, upper,
        )  # fmt: skip
        return lower.reshape(a.shape), upper.reshape(a.shape)


# ---------------------------------------------------------------------- construction steps
def _station_grid(s_min: float, s_max: float, spacing: float) -> FloatArray:
    """The stations s_min = s_0 < … < s_n = s_max [m] of the corridor grid: n = ⌈(s_max − s_min)/h − 1e-9⌉
    ≥ 1 equal cells of the largest width ≤ h = ``spacing`` [m] that divides [s_min, s_max].

    Raises :class:`SettingsError` unless s_min < s_max, both finite."""
    if not (np.isfinite(s_min) and np.isfinite(s_max) and s_min < s_max):
        raise SettingsError(f"corridor stations need finite s_min < s_max, got [{s_min!r}, {s_max!r}] m")
    n = max(1, int(np.ceil((s_max - s_min) / spacing - 1e-9)))
    return np.linspace(float(s_min), float(s_max), n + 1)


def _regions(space: LabelledSpace) -> tuple[BaseGeometry, ...]:
    """The regions the normals are cut with: (allowed, drivable) for BODY and WHEELS, or (allowed,)
    alone when the two are the same geometry to the coordinate (no sweepable space), which serves both
    kinds."""
    allowed, drivable = space.allowed, space.drivable
    if allowed is drivable or shapely.equals_exact(allowed, drivable, tolerance=0.0):
        return (allowed,)
    return (allowed, drivable)


def _side_caps(sides: Sequence[Region], frame: Frame, n_stations: int) -> tuple[FloatArray, FloatArray]:
    """The limits the obstacles with a side put on the body interval, per station [m]: (lo_cap, hi_cap).

    An obstacle with side="left" (it must stay on the bus's left) crossing a station's normal segment
    caps the interval's t_hi at its smallest t there; side="right" caps t_lo at its largest t. Without
    such an obstacle: (−inf, +inf)."""
    lo_cap = np.full(n_stations, -np.inf)
    hi_cap = np.full(n_stations, np.inf)
    for region in sides:
        st, t = segment_cuts(region.polygon, frame)
        if region.side == "left":
            scatter_min(hi_cap, st, t)
        else:
            scatter_max(lo_cap, st, t)
    return lo_cap, hi_cap


def _boundary_edges(
    geoms: tuple[BaseGeometry, BaseGeometry],
    path: ReferencePath,
    frame: Frame,
    settings: CorridorSettings,
    clock: Deadline,
) -> tuple[Boundary, Edges]:
    """Step 1 of :meth:`Corridors.build`, normal segments: the boundary rings of ``geoms`` (allowed
    space for BODY, drivable space for WHEELS) in edges of length ≤ EDGE·h [m], and the edges mapped to
    (s, t) by the exact projections of their ends, one per branch of the path within reach, ready to
    cut the normals (:func:`~busplan.planning.corridor_cuts.station_intervals`).

    At each station s_j the segment {γ(s_j) + t·n(s_j)}, t ∈ [−R_r, R_l], with R = lateral_range on the
    outside of the curve and min(R, μ/|κ(s_j)|) on the inside (left if κ > 0, right if κ < 0), is cut
    with ``space.allowed`` (BODY) and ``space.drivable`` (WHEELS), all stations at once: its crossings
    with the region's boundary edges split it, and each piece is kept iff its midpoint is inside the
    region. The boundary rings (exteriors and holes) are split into edges of length ≤ EDGE·h, and each
    vertex v gets its foot points on the path, one per stretch of the path within reach (so a road that
    comes back near itself sees the vertex in each branch): the bracket [s_j, s_{j+1}) with
    d_j(v) ≥ 0 > d_{j+1}(v), d_j(v) = (v − γ(s_j))·τ(s_j), then the exact projection (``to_road``).
    Since d_j decreases with j wherever κ·e < 1, an edge can cross only the normals between its ends'
    brackets; a crossing is interpolated from the d_j of the edge's ends, exact to rounding (details in
    :mod:`busplan.planning.corridor_cuts`). The kept pieces give disjoint intervals [t_lo, t_hi] [m]
    (pieces closer than 1e-9 m are merged). Where the region reaches the end of the segment the bound
    is that end (finite). The deadline is checked during the foot-point search.
    """
    R, mu = settings.lateral_range, settings.singular_margin
    max_edge = EDGE * frame.h
    ring = Boundary.of(geoms, max_edge)
    feet = find_feet(ring, frame, path, R + 2.0 * max_edge, mu, clock)
    return ring, edge_feet(ring, feet, frame, path, max_edge, R, mu)


def _choose_intervals(
    body: tuple[NDArray[np.intp], FloatArray, FloatArray],
    wheels: tuple[NDArray[np.intp], FloatArray, FloatArray],
    lo_cap: FloatArray,
    hi_cap: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Step 2 of :meth:`Corridors.build`, the "side" rule: per station the chosen (lower, upper) [m] of
    the body (row 0) and the wheels (row 1), (+inf, −inf) where closed; shape (2, n + 1) each. ``body``
    and ``wheels``: the allowed and drivable intervals (station, t_lo, t_hi) of the normals [m]
    (:func:`~busplan.planning.corridor_cuts.station_intervals`).

    BODY: the interval containing t = 0 (the reference), if any; otherwise (something on the
    reference) the interval nearest to 0, distance d = max(t_lo, −t_hi); ties (within 1e-9 m) go to the
    wider interval, then to the left one. Only intervals within the side caps (:func:`_side_caps`, to
    ``TOL``) are admitted; if none is, the station is closed.

    WHEELS: among the drivable intervals clipped to the chosen body interval (those that overlap it),
    the one containing, else nearest to, the body's held point clip(0, body t_lo, body t_hi); closed
    where the body is closed. (Clipping, not a containment test: where a drivable edge is also the
    allowed edge, the two are computed apart and may differ by ~1e-8 m either way.)"""
    (st, lo, hi), (st_w, lo_w, hi_w) = body, wheels
    n_stations = len(lo_cap)
    zero = np.zeros(n_stations)
    ok = (hi <= hi_cap[st] + TOL) & (lo >= lo_cap[st] - TOL)
    body_lo, body_hi = _choose(st, lo, hi, ok, zero, n_stations)
    open_ = body_lo <= body_hi
    held = np.clip(zero, np.where(open_, body_lo, 0.0), np.where(open_, body_hi, 0.0))
    # the wheelbase is part of the body: drivable intervals are clipped to the body's, so that a
    # drivable edge on the body's edge, computed ~1e-8 m apart, neither pokes out nor is rejected
    lo_w, hi_w = np.maximum(lo_w, body_lo[st_w]), np.minimum(hi_w, body_hi[st_w])
    ok = open_[st_w] & (lo_w < hi_w)
    wheel_lo, wheel_hi = _choose(st_w, lo_w, hi_w, ok, held, n_stations)
    return np.stack([body_lo, wheel_lo]), np.stack([body_hi, wheel_hi])


def _cell_bounds(
    ring: Boundary, edges: Edges, frame: Frame, st_lo: FloatArray, st_hi: FloatArray, mu: float
) -> tuple[FloatArray, FloatArray]:
    """Step 3 of :meth:`Corridors.build`: the (lower, upper) [m] of every open cell (s_j, s_{j+1}), shape
    (2, n) each (rows BODY, WHEELS), (+inf, −inf) where closed.

    The bound starts as the tightest of the cell's two stations, [max(lo_j, lo_{j+1}), min(hi_j,
    hi_{j+1})], and is then cleared of every piece of the region's boundary inside it: the edges of step
    1, mapped to (s, t) by the exact projections of their ends (both in the same branch), are cut at
    their exact crossings with the cell ends' normals. A piece with t-range [a, b] (widened by δ below)
    that enters the cell interval tightens it: reaching the upper bound → upper = a − δ; reaching the
    lower bound → lower = b + δ; reaching both (something crosses the corridor between the stations) →
    the cell is closed; reaching neither (an island in the cell) → the side of the interval's midpoint
    it lies on. The cell interval then holds no boundary point, so it is free. δ bounds the bend of a
    straight edge in (s, t): with q = 1 − κt, δ = 2|κ| (q_max² Δs² + 2 Δt²) / (8 q_min) for a piece of
    extents Δs, Δt (0 on straight roads; 1.3e-4 m for Δs = 0.1 m at κ = 0.05 1/m), on one side only
    where the image is concave or convex (:func:`clear_cells`)."""
    cl = np.maximum(st_lo[:, :-1], st_lo[:, 1:])
    cu = np.minimum(st_hi[:, :-1], st_hi[:, 1:])
    clear_cells(ring, edges, frame, cl, cu, mu)
    closed = cl > cu
    cl[closed], cu[closed] = np.inf, -np.inf
    return cl, cu


def _window_cells(window: float, h: float) -> tuple[int, int]:
    """The cells m in the shortest window [s − w, s + w] (w = ``window`` [m], cells of h [m]):
    m = ⌊2w/h + 1e-9⌋ + 1, and the padding ⌈w/h⌉ + 2 of the sliding arrays at each end."""
    q = window / h
    m = int(np.floor(q + q + 1e-9)) + 1  # cells in the shortest window
    pad = int(np.ceil(q)) + 2
    return m, pad


def _kind_bounds(
    lower: FloatArray, upper: FloatArray, cell_lower: FloatArray, cell_upper: FloatArray, m: int, pad: int
) -> _KindBounds:
    """Step 4 of :meth:`Corridors.build`, for one kind: its station and cell bounds [m], read-only, and
    the padded sliding max of the cell lower bounds and min of the upper bounds over m cells
    (numpy's sliding_window_view, :func:`_sliding`), so that :meth:`Corridors.bounds` is O(1)."""
    return _KindBounds(
        lower=_frozen(lower),
        upper=_frozen(upper),
        cell_lower=_frozen(cell_lower),
        cell_upper=_frozen(cell_upper),
        win_lower=_sliding(cell_lower, m, pad, -np.inf, np.max),
        win_upper=_sliding(cell_upper, m, pad, np.inf, np.min),
    )


@kernel("R1, R1, f8, f8, f8, f8, i8, i8, F1, F1, F1, F1")
def _range_bounds(
    win_lower: FloatArray,
    win_upper: FloatArray,
    s_min: float,
    h: float,
    top: float,
    q: float,
    pad: int,
    m: int,
    a: FloatArray,
    b: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
) -> None:
    """:meth:`Corridors.bounds_between`, point by point: the windowed queries of :meth:`Corridors.bounds`
    at the cell coordinates x_a, x_a + 1, … up to x_b (x = clip((s − s_min)/h, 0, top)), whose cells
    ⌊x − q⌋ … ⌊x + q⌋ (windows starting at ⌊x − q⌋ + pad and ⌊x + q⌋ + pad − m + 1 of the padded
    sliding max/min) join into every cell from ⌊x_a − q⌋ to ⌊x_b + q⌋."""
    for k in range(a.shape[0]):
        x = min(max((a[k] - s_min) / h, 0.0), top)
        xb = min(max((b[k] - s_min) / h, 0.0), top)
        lo, hi = -math.inf, math.inf
        while True:
            i = math.floor(x - q) + pad
            j = math.floor(x + q) + pad - m + 1
            lo = max(lo, win_lower[i], win_lower[j])
            hi = min(hi, win_upper[i], win_upper[j])
            if x >= xb:
                break
            x = min(x + 1.0, xb)
        lower[k], upper[k] = lo, hi


# ---------------------------------------------------------------------- helpers
def _query_stations(s: ArrayLike) -> FloatArray:
    """Corridor query stations as floats; :class:`GeometryError` if any is NaN."""
    out = np.asarray(s, dtype=float)
    if np.isnan(out).any():
        where = np.argwhere(np.isnan(out))[0].tolist()
        raise GeometryError(f"corridor query stations must be numbers, got NaN at index {where}")
    return out


def _frozen(a: FloatArray) -> FloatArray:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


def _side_regions(regions: Sequence[Region]) -> list[Region]:
    out = []
    for i, r in enumerate(regions):
        if r.side is None:
            continue
        if r.side not in ("left", "right"):
            name = f" ({r.name!r})" if r.name else ""
            raise ScenarioError(
                f"side must be 'left', 'right' or absent, got {r.side!r}", field=f"regions[{i}]{name}.side"
            )
        if r.label == Label.OBSTACLE:
            out.append(r)
    return out


def _choose(
    st: NDArray[np.intp], lo: FloatArray, hi: FloatArray, ok: NDArray[np.bool_], held: FloatArray, n: int
) -> tuple[FloatArray, FloatArray]:
    """Per station, the admissible interval containing or nearest to ``held`` (ties: wider, then left).

    Returns (lower, upper) per station, (+inf, −inf) where no interval is admissible."""
    lower, upper = np.full(n, np.inf), np.full(n, -np.inf)
    if len(st) == 0:
        return lower, upper
    h = held[st]
    dist = np.round(np.maximum(np.maximum(lo - h, h - hi), 0.0) / TOL)
    width = np.round((hi - lo) / TOL)
    order = np.lexsort((-lo, -width, dist, ~ok, st))
    s_sorted = st[order]
    best = order[np.r_[True, s_sorted[1:] != s_sorted[:-1]]]
    best = best[ok[best]]
    lower[st[best]], upper[st[best]] = lo[best], hi[best]
    return lower, upper


def _sliding(
    cell: FloatArray, m: int, pad: int, neutral: float, reduce: Callable[..., FloatArray]
) -> FloatArray:
    """Padded array W with W[i] = the max/min (``reduce``) of cells i − pad .. i − pad + m − 1
    (``neutral`` beyond both ends)."""
    padded = np.concatenate([np.full(pad, neutral), cell, np.full(pad + m - 1, neutral)])
    return _frozen(reduce(np.lib.stride_tricks.sliding_window_view(padded, m), axis=1))
