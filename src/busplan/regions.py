"""Labelled regions → the space the body may occupy and the space the wheels may occupy.

Semantics (DESIGN.md §1, docs/scenario-format.md): space covered by no region is obstacle; where an
obstacle overlaps drivable or sweepable, obstacle wins; drivable wins over sweepable.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import maximum_filter1d, minimum_filter1d
from scipy.spatial import cKDTree
from shapely.geometry.base import BaseGeometry

from busplan.errors import ScenarioError, SettingsError
from busplan.geometry import FloatArray, ReferencePath
from busplan.scenario import Label, Region


@dataclass(frozen=True)
class LabelledSpace:
    """allowed: where the body may be (drivable ∪ sweepable, minus obstacles);
    drivable: where the wheels may be (drivable minus obstacles);
    sweepable: allowed minus drivable (where only the overhangs may go);
    obstacles: the union of obstacle polygons (unlabelled space is also obstacle)."""

    allowed: BaseGeometry
    drivable: BaseGeometry
    sweepable: BaseGeometry
    obstacles: BaseGeometry


def label_space(regions: Iterable[Region], *, sweepable_is_obstacle: bool = False) -> LabelledSpace:
    """Combine labelled polygons. With ``sweepable_is_obstacle`` the sweepable regions count as
    obstacles: the binary obstacle/free labelling the paper argues against."""
    regions = list(regions)

    def union(label: Label) -> BaseGeometry:
        return shapely.union_all([r.polygon for r in regions if r.label == label])

    obstacles = union(Label.OBSTACLE)
    drivable = union(Label.DRIVABLE).difference(obstacles)
    sweep = union(Label.SWEEPABLE).difference(obstacles).difference(drivable)
    if sweepable_is_obstacle:
        obstacles = obstacles.union(sweep)
        sweep = shapely.Polygon()
    allowed = drivable.union(sweep)
    for g in (allowed, drivable):
        shapely.prepare(g)
    return LabelledSpace(allowed=allowed, drivable=drivable, sweepable=sweep, obstacles=obstacles)


# ====================================================================== lateral corridors
class CorridorKind(StrEnum):
    """Which part of the bus a corridor bounds (DESIGN.md §4): the body vs the obstacle-free space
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


_TOL = 1e-9  # [m] merge gap / tie tolerance of interval endpoints


class Corridors:
    """Lateral bounds lower(s) ≤ t ≤ upper(s) [m] along the reference path, per :class:`CorridorKind`.

    A point p = γ(s) + t·n(s) satisfies the corridor at s if lower(s) ≤ t ≤ upper(s). A station
    (or cell) with no admissible interval is *closed*: lower = +inf, upper = −inf, so lower > upper.

    Build with :meth:`build`; the algorithm is in its docstring. Attributes: ``stations`` (n+1,) the
    grid s_min = s_0 < … < s_n = s_max [m]; ``spacing`` h [m], the actual grid step; ``settings``.
    """

    def __init__(
        self,
        stations: FloatArray,
        settings: CorridorSettings,
        bounds: dict[CorridorKind, _KindBounds],
        window_cells: int,
        pad: int,
    ) -> None:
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
    ) -> Corridors:
        """Cut the normals of ``path`` on stations s_min..s_max [m] with ``space``.

        1. Normal segments. At each station s_j the segment {γ(s_j) + t·n(s_j)}, t ∈ [−R_r, R_l],
           with R = lateral_range on the outside of the curve and min(R, μ/|κ(s_j)|) on the inside
           (left if κ > 0, right if κ < 0), is intersected with ``space.allowed`` (BODY) and
           ``space.drivable`` (WHEELS) — one vectorised shapely call for all stations. The pieces
           give disjoint intervals [t_lo, t_hi] (pieces closer than 1e-9 m are merged). Where the
           region reaches the end of the segment the bound is that end (finite).
        2. Choice of the interval (the "side" rule), BODY:
           - the interval containing t = 0 (the reference), if any;
           - otherwise (something on the reference) the interval nearest to 0, distance
             d = max(t_lo, −t_hi); ties (within 1e-9 m) go to the wider interval, then to the left one;
           - an obstacle region with side="left" (it must stay on the bus's left: the bus passes to
             its right) admits, at stations where its polygon crosses the normal segment, only
             intervals with t_hi ≤ its smallest t there; side="right" only intervals with t_lo ≥ its
             largest t. Among the admitted intervals the nearest to 0 is taken as above; if none is
             admitted, the station is closed.
           WHEELS: among the drivable intervals lying inside the chosen body interval, the one
           containing, else nearest to, the body's held point clip(0, body t_lo, body t_hi); closed
           where the body is closed.
        3. Cells. The bound on the cell [s_j, s_{j+1}] is the tightest of its two stations,
           [max(lo_j, lo_{j+1}), min(hi_j, hi_{j+1})], further tightened by every vertex of the
           region's boundary rings (exteriors and holes) that lies between the two normals with a
           lateral offset e strictly inside that cell interval: the vertex caps the upper bound at e
           if the obstacle material at the vertex lies towards +t (the sum of the right normals of
           its two edges, with free space on the left of every ring, points along +n), else it
           raises the lower bound to e (if that direction is along the road, e is compared with
           the interval's midpoint). Vertices are paired with cells by a k-d tree over the stations
           and the exact normal projection (``to_road`` with a hint), so a road that comes back
           near itself gets each vertex in every branch's cell.
        4. Window: :meth:`bounds` takes the tightest cell bound over [s − w, s + w], precomputed by
           a sliding max/min over cells (scipy.ndimage), so a query is O(1).

        Conservativeness: exact on straight roads (a straight edge is straight in (s, t)). On a
        curve a straight edge bends in (s, t) between two stations by up to ≈ |κ|(1 − κt)h²/8
        (7e-5 m at κ = 0.05 1/m, h = 0.1 m) and the cell bound does not include that bend. An
        obstacle thinner than h that crosses the whole corridor between two stations without a
        vertex in it is not seen.

        regions: the scenario's regions; only obstacles with ``side`` set are used here (their
            polygons must also be obstacles of ``space``).
        s_min, s_max: first and last station [m]; may lie outside [0, path.length] (the path
            continues straight there).

        Raises :class:`SettingsError` for s_min ≥ s_max or non-finite stations, and
        :class:`ScenarioError` for a region side other than "left", "right" or None.
        """
        if not (np.isfinite(s_min) and np.isfinite(s_max) and s_min < s_max):
            raise SettingsError(f"corridor stations need finite s_min < s_max, got [{s_min!r}, {s_max!r}] m")
        sides = _side_regions(regions)
        n = max(1, int(np.ceil((s_max - s_min) / settings.spacing - 1e-9)))
        stations = np.linspace(float(s_min), float(s_max), n + 1)
        p = path.position(stations)
        tau = path.tangent(stations)
        nrm = np.stack([-tau[:, 1], tau[:, 0]], axis=1)
        kappa = path.curvature(stations)
        R, mu = settings.lateral_range, settings.singular_margin
        cap = np.divide(mu, np.abs(kappa), out=np.full_like(kappa, np.inf), where=kappa != 0)
        reach_l = np.where(kappa > 0, np.minimum(R, cap), R)
        reach_r = np.where(kappa < 0, np.minimum(R, cap), R)
        seg = shapely.linestrings(np.stack([p - reach_r[:, None] * nrm, p + reach_l[:, None] * nrm], axis=1))
        frame = _Frame(stations, p, tau, nrm, seg, reach_l, reach_r)

        lo_cap = np.full(n + 1, -np.inf)
        hi_cap = np.full(n + 1, np.inf)
        for region in sides:
            st, t = _cut_points(region.polygon, frame)
            if region.side == "left":
                np.minimum.at(hi_cap, st, t)
            else:
                np.maximum.at(lo_cap, st, t)

        zero = np.zeros(n + 1)
        rings = {
            kind: _Rings.of(g)
            for kind, g in ((CorridorKind.BODY, space.allowed), (CorridorKind.WHEELS, space.drivable))
        }
        st, lo, hi = _cut_intervals(space.allowed, rings[CorridorKind.BODY], frame)
        ok = (hi <= hi_cap[st] + _TOL) & (lo >= lo_cap[st] - _TOL)
        body_lo, body_hi = _choose(st, lo, hi, ok, zero, n + 1)
        open_ = body_lo <= body_hi
        held = np.clip(zero, np.where(open_, body_lo, 0.0), np.where(open_, body_hi, 0.0))
        st, lo, hi = _cut_intervals(space.drivable, rings[CorridorKind.WHEELS], frame)
        ok = open_[st] & (lo >= body_lo[st] - _TOL) & (hi <= body_hi[st] + _TOL)
        wheel_lo, wheel_hi = _choose(st, lo, hi, ok, held, n + 1)

        q = settings.window / (frame.stations[1] - frame.stations[0])
        m = int(np.floor(q + q + 1e-9)) + 1  # cells in the shortest window
        pad = int(np.ceil(q)) + 2
        bounds = {}
        for kind, lo_st, hi_st in (
            (CorridorKind.BODY, body_lo, body_hi),
            (CorridorKind.WHEELS, wheel_lo, wheel_hi),
        ):
            cl, cu = _cells(rings[kind], path, frame, lo_st, hi_st, R)
            bounds[kind] = _KindBounds(
                lower=_frozen(lo_st),
                upper=_frozen(hi_st),
                cell_lower=_frozen(cl),
                cell_upper=_frozen(cu),
                win_lower=_sliding(cl, m, pad, -np.inf, maximum_filter1d),
                win_upper=_sliding(cu, m, pad, np.inf, minimum_filter1d),
            )
        return cls(_frozen(stations), settings, bounds, m, pad)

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
        queries outside the grid get the end cells' bounds). O(1) per point, no Python loop."""
        s = np.asarray(s, dtype=float)
        b = self._b[kind]
        h = self.spacing
        x = np.clip((s - self.s_min) / h, 0.0, np.nextafter(float(self.n_cells), 0.0))
        q = self.settings.window / h
        a = np.floor(x - q).astype(np.intp) + self._pad
        c = np.floor(x + q).astype(np.intp) + (self._pad - self._m + 1)
        lower = np.maximum(b.win_lower[a], b.win_lower[c])
        upper = np.minimum(b.win_upper[a], b.win_upper[c])
        return lower, upper


# ---------------------------------------------------------------------- helpers
@dataclass(frozen=True)
class _Frame:
    stations: FloatArray  # (n+1,)
    p: FloatArray  # (n+1, 2) γ(s_j)
    tau: FloatArray  # (n+1, 2) unit tangents
    nrm: FloatArray  # (n+1, 2) left normals
    seg: NDArray[np.object_]  # (n+1,) normal segments (shapely LineStrings)
    reach_l: FloatArray  # (n+1,) left end t of each segment [m]
    reach_r: FloatArray  # (n+1,) right end −t of each segment [m]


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


def _cut_points(geom: BaseGeometry, f: _Frame) -> tuple[NDArray[np.intp], FloatArray]:
    """Station index and lateral offset t [m] of every coordinate of normal-segment ∩ geom."""
    xy, st = shapely.get_coordinates(shapely.intersection(f.seg, geom), return_index=True)
    return st, ((xy - f.p[st]) * f.nrm[st]).sum(axis=1)


def _cut_intervals(
    geom: BaseGeometry, ring: _Rings, f: _Frame
) -> tuple[NDArray[np.intp], FloatArray, FloatArray]:
    """Disjoint free intervals [lo, hi] [m] of the normal segments in ``geom``, sorted by (station, lo).

    Breakpoints on each segment are its two ends and its crossings with the boundary edges (bounding
    boxes paired by an STRtree, crossings by interpolating the signed distances d = (x − γ)·τ of the
    edge's ends, exact to rounding; an edge lying on the normal adds both its ends). Each piece
    between consecutive breakpoints is free iff its midpoint lies in the interior of ``geom``; free
    pieces that touch are merged. Extra breakpoints only split pieces, so near-degenerate crossings
    (through a vertex, along an edge) are counted generously and cannot be missed.
    """
    n = len(f.stations)
    st_b, t_b = [np.arange(n), np.arange(n)], [-f.reach_r, f.reach_l]
    if len(ring.xy):
        i, k = ring.tree.query(f.seg)
        P, Q = ring.xy[k], ring.xy[ring.nxt[k]]
        p, tau, nrm = f.p[i], f.tau[i], f.nrm[i]
        dP, dQ = ((P - p) * tau).sum(axis=1), ((Q - p) * tau).sum(axis=1)
        tP, tQ = ((P - p) * nrm).sum(axis=1), ((Q - p) * nrm).sum(axis=1)
        cross = (dP * dQ <= 0.0) & (dP != dQ)
        frac = dP[cross] / (dP[cross] - dQ[cross])
        on = (np.abs(dP) <= _TOL) & (np.abs(dQ) <= _TOL)
        st_b += [i[cross], i[on], i[on]]
        t_b += [tP[cross] + frac * (tQ[cross] - tP[cross]), tP[on], tQ[on]]
    st, t = np.concatenate(st_b), np.concatenate(t_b)
    inside = (t >= -f.reach_r[st]) & (t <= f.reach_l[st])
    st, t = st[inside], t[inside]
    order = np.lexsort((t, st))
    st, t = st[order], t[order]
    same = (st[1:] == st[:-1]) & (t[1:] - t[:-1] > 1e-12)
    st, lo, hi = st[:-1][same], t[:-1][same], t[1:][same]
    mid = 0.5 * (lo + hi)
    xy = f.p[st] + mid[:, None] * f.nrm[st]
    free = shapely.contains_xy(geom, xy[:, 0], xy[:, 1])
    st, lo, hi = st[free], lo[free], hi[free]
    if len(st) == 0:
        return st, lo, hi
    new = np.r_[True, (st[1:] != st[:-1]) | (lo[1:] > hi[:-1] + _TOL)]
    g = np.flatnonzero(new)
    return st[g], lo[g], np.maximum.reduceat(hi, g)


def _choose(
    st: NDArray[np.intp], lo: FloatArray, hi: FloatArray, ok: NDArray[np.bool_], held: FloatArray, n: int
) -> tuple[FloatArray, FloatArray]:
    """Per station, the admissible interval containing or nearest to ``held`` (ties: wider, then left).

    Returns (lower, upper) per station, (+inf, −inf) where no interval is admissible."""
    lower, upper = np.full(n, np.inf), np.full(n, -np.inf)
    if len(st) == 0:
        return lower, upper
    h = held[st]
    dist = np.round(np.maximum(np.maximum(lo - h, h - hi), 0.0) / _TOL)
    width = np.round((hi - lo) / _TOL)
    order = np.lexsort((-lo, -width, dist, ~ok, st))
    s_sorted = st[order]
    best = order[np.r_[True, s_sorted[1:] != s_sorted[:-1]]]
    best = best[ok[best]]
    lower[st[best]], upper[st[best]] = lo[best], hi[best]
    return lower, upper


def _cells(
    ring: _Rings, path: ReferencePath, f: _Frame, lo: FloatArray, hi: FloatArray, reach: float
) -> tuple[FloatArray, FloatArray]:
    """Conservative cell bounds: both end stations, then the boundary vertices inside the cell.

    Vertex → cell pairs: a k-d tree pairs each vertex with the stations every ~2 m within
    reach + 2 m; the vertex is projected locally from each (``to_road`` with the hint
    s_J + (v − γ(s_J))·τ(s_J)) and kept where the foot point stays within 2 m of that station, so a
    vertex is found in every branch of a path that comes back near itself."""
    cl = np.maximum(lo[:-1], lo[1:])
    cu = np.minimum(hi[:-1], hi[1:])
    n = len(cl)
    h = f.stations[1] - f.stations[0]
    v = ring.xy
    if len(v):
        step = max(1, round(2.0 / h))
        coarse = np.unique(np.r_[np.arange(0, n + 1, step), n])
        reach_j = step * h
        pairs = cKDTree(v).sparse_distance_matrix(
            cKDTree(f.p[coarse]), reach + reach_j, output_type="ndarray"
        )
        iv, J = pairs["i"].astype(np.intp), coarse[pairs["j"].astype(np.intp)]
        hint = f.stations[J] + ((v[iv] - f.p[J]) * f.tau[J]).sum(axis=1)
        s, e = path.to_road(v[iv], s_hint=hint)
        c = np.floor((s - f.stations[0]) / h).astype(np.intp)
        ok = (np.abs(s - f.stations[J]) <= reach_j) & (c >= 0) & (c < n)
        iv, c, e = iv[ok], c[ok], e[ok]
        keep = (e > cl[c]) & (e < cu[c])  # strictly inside the open cell's interval
        iv, c, e = iv[keep], c[keep], e[keep]
        side = (ring.into[iv] * f.nrm[c]).sum(axis=1)
        along = np.abs(side) <= 1e-9 * np.linalg.norm(ring.into[iv], axis=1)
        side = np.where(along, e - 0.5 * (cl[c] + cu[c]), side)
        up = side > 0
        np.minimum.at(cu, c[up], e[up])
        np.maximum.at(cl, c[~up], e[~up])
    closed = cl > cu
    cl[closed], cu[closed] = np.inf, -np.inf
    return cl, cu


@dataclass(frozen=True)
class _Rings:
    """The boundary of a polygonal region, rings oriented with the region on their left.

    xy: (V, 2) ring vertices [m] (closing duplicates dropped); nxt: index of the next vertex on the
    same ring (edge v → nxt); into: per vertex, the sum of the right normals of its two edges, which
    points out of the region (into the obstacle side); tree: STRtree of the edges."""

    xy: FloatArray
    nxt: NDArray[np.intp]
    into: FloatArray
    tree: shapely.STRtree

    @classmethod
    def of(cls, geom: BaseGeometry) -> _Rings:
        parts = shapely.get_parts(geom)
        polys = shapely.orient_polygons(parts[shapely.get_type_id(parts) == 3])  # exterior CCW, holes CW
        xy, ring = shapely.get_coordinates(shapely.get_rings(polys), return_index=True)
        closing = np.r_[ring[1:] != ring[:-1], True] if len(xy) else np.zeros(0, bool)
        xy, ring = xy[~closing], ring[~closing]
        idx = np.arange(len(xy))
        start = (
            np.maximum.accumulate(np.where(np.r_[True, ring[1:] != ring[:-1]], idx, 0)) if len(xy) else idx
        )
        size = np.bincount(ring)[ring] if len(xy) else idx
        prev = start + (idx - start - 1) % np.maximum(size, 1)
        nxt = start + (idx - start + 1) % np.maximum(size, 1)

        def unit(d: FloatArray) -> FloatArray:
            norm = np.linalg.norm(d, axis=1, keepdims=True)
            return np.divide(d, norm, out=np.zeros_like(d), where=norm > 0)

        d_in, d_out = unit(xy - xy[prev]), unit(xy[nxt] - xy)
        into = np.stack([d_in[:, 1] + d_out[:, 1], -d_in[:, 0] - d_out[:, 0]], axis=1)
        tree = shapely.STRtree(shapely.linestrings(np.stack([xy, xy[nxt]], axis=1)) if len(xy) else [])
        return cls(xy=xy, nxt=nxt, into=into, tree=tree)


def _sliding(
    cell: FloatArray, m: int, pad: int, neutral: float, filt: Callable[..., FloatArray]
) -> FloatArray:
    """Padded array W with W[i] = the max/min (``filt``) of cells i − pad .. i − pad + m − 1."""
    padded = np.concatenate([np.full(pad, neutral), cell, np.full(pad, neutral)])
    return _frozen(filt(padded, size=m, mode="constant", cval=neutral, origin=-(m // 2)))
