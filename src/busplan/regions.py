"""Labelled regions → the space the body may occupy and the space the wheels may occupy.

Semantics (DESIGN.md §1, docs/scenario-format.md): space covered by no region is obstacle; where an
obstacle overlaps drivable or sweepable, obstacle wins; drivable wins over sweepable.

:class:`Corridors` turns a :class:`LabelledSpace` into lateral bounds along the reference path
(DESIGN.md §5): per station, the interval of the normal the body (resp. the wheelbase) may occupy.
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

from busplan.errors import GeometryError, ScenarioError, SettingsError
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


#: Seams narrower than 2·SEAM [m] between touching drivable/sweepable polygons are closed. Regions
#: drawn edge to edge (e.g. a lane band beside a curb band, sampled at different stations) leave
#: slivers and pin-holes of unlabelled space along their shared edge; by the letter of the semantics
#: those would be obstacles. Obstacle polygons are subtracted afterwards and never changed.
SEAM = 1e-3


def _close_seams(g: BaseGeometry) -> BaseGeometry:
    """Morphological closing by SEAM with mitred joins (corners stay sharp)."""
    return g.buffer(SEAM, join_style="mitre").buffer(-SEAM, join_style="mitre")


def label_space(regions: Iterable[Region], *, sweepable_is_obstacle: bool = False) -> LabelledSpace:
    """Combine labelled polygons. With ``sweepable_is_obstacle`` the sweepable regions count as
    obstacles: the binary obstacle/free labelling the paper argues against.

    Gaps narrower than 2 mm between drivable/sweepable polygons are closed first (:data:`SEAM`)."""
    regions = list(regions)

    def union(label: Label) -> BaseGeometry:
        return shapely.union_all([r.polygon for r in regions if r.label == label])

    obstacles = union(Label.OBSTACLE)
    drivable_raw = union(Label.DRIVABLE)
    free_raw = drivable_raw if sweepable_is_obstacle else drivable_raw.union(union(Label.SWEEPABLE))
    drivable = _close_seams(drivable_raw).difference(obstacles)
    allowed = _close_seams(free_raw).difference(obstacles)
    sweep = allowed.difference(drivable)
    if sweepable_is_obstacle:
        obstacles = obstacles.union(union(Label.SWEEPABLE).difference(drivable))
        sweep = shapely.Polygon()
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
    ) -> Corridors:
        """Cut the normals of ``path`` on stations s_min..s_max [m] with ``space``.

        1. Normal segments. At each station s_j the segment {γ(s_j) + t·n(s_j)}, t ∈ [−R_r, R_l],
           with R = lateral_range on the outside of the curve and min(R, μ/|κ(s_j)|) on the inside
           (left if κ > 0, right if κ < 0), is cut with ``space.allowed`` (BODY) and
           ``space.drivable`` (WHEELS), all stations at once: its crossings with the region's
           boundary edges split it, and each piece is kept iff its midpoint is inside the region
           (details in ``_cut_intervals``). The kept pieces give disjoint intervals [t_lo, t_hi]
           (pieces closer than 1e-9 m are merged). Where the region reaches the end of the segment
           the bound is that end (finite).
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
        3. Cells. The bound on the open cell (s_j, s_{j+1}) × (lower, upper) starts as the tightest
           of its two stations, [max(lo_j, lo_{j+1}), min(hi_j, hi_{j+1})], and is then cleared of
           every piece of the region's boundary inside it. The boundary rings (exteriors and holes)
           are split into edges of length ≤ h/2, each edge is mapped to (s, t) by the exact
           projection of its ends (``to_road``; the ends of one edge are projected from the same
           foot point, and a k-d tree pairs each vertex with every stretch of the path within
           reach, so a road that comes back near itself sees the vertex in each branch) and cut at
           the cell ends. A piece with t-range [a, b] (widened by δ below) that enters the cell
           interval tightens it: reaching the upper bound → upper = a − δ; reaching the lower bound
           → lower = b + δ; reaching both (something crosses the corridor between the stations)
           → the cell is closed; reaching neither (an island in the cell) → the side of the
           interval's midpoint it lies on. The cell interval then holds no boundary point, so it
           is free. δ bounds the bend of a straight edge in (s, t): with q = 1 − κt,
           δ = 2|κ| (q_max² Δs² + 2 Δt²) / (8 q_min) for a piece of extents Δs, Δt (0 on straight
           roads; 2e-5 m for Δs = 0.05 m at κ = 0.05 1/m).
        4. Window: :meth:`bounds` takes the tightest cell bound over [s − w, s + w], precomputed by
           a sliding max/min over cells (scipy.ndimage), so a query is O(1).

        Conservativeness: every (s, t) with lower < t < upper returned by :meth:`bounds` is in the
        region, exactly on straight roads and to leading order in κh² on curves (the tests check
        both with shapely). Closing cells where the chosen intervals of two stations belong to
        different channels (an obstacle on the reference picked on different sides) is part of
        this: force the side with ``Region.side`` there.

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
        frame = _Frame(stations, p, tau, nrm, seg, reach_l, reach_r, kappa)

        lo_cap = np.full(n + 1, -np.inf)
        hi_cap = np.full(n + 1, np.inf)
        for region in sides:
            st, t = _cut_points(region.polygon, frame)
            if region.side == "left":
                np.minimum.at(hi_cap, st, t)
            else:
                np.maximum.at(lo_cap, st, t)

        zero = np.zeros(n + 1)
        geoms = {CorridorKind.BODY: space.allowed, CorridorKind.WHEELS: space.drivable}
        rings = {kind: _Rings.of(g) for kind, g in geoms.items()}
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
            fine = _Rings.of(geoms[kind], max_edge=0.5 * (frame.stations[1] - frame.stations[0]))
            cl, cu = _cells(fine, path, frame, lo_st, hi_st, settings)
            bounds[kind] = _KindBounds(
                lower=_frozen(lo_st),
                upper=_frozen(hi_st),
                cell_lower=_frozen(cl),
                cell_upper=_frozen(cu),
                win_lower=_sliding(cl, m, pad, -np.inf, maximum_filter1d),
                win_upper=_sliding(cu, m, pad, np.inf, minimum_filter1d),
            )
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
        s = np.asarray(s, dtype=float)
        if np.isnan(s).any():
            where = np.argwhere(np.isnan(s))[0].tolist()
            raise GeometryError(f"corridor query stations must be numbers, got NaN at index {where}")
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
    kappa: FloatArray  # (n+1,) κ(s_j) [1/m]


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

    Breakpoints on each segment are its two ends and its crossings with the boundary edges (an
    STRtree pairs the edges with 2 m pieces of the normals by bounding box; a crossing is found by
    interpolating the signed distances d = (x − γ)·τ of the edge's ends, exact to rounding; an edge
    lying on the normal adds both its ends). Each piece between consecutive breakpoints is free iff
    its midpoint lies in the interior of ``geom``; free pieces that touch are merged. Extra
    breakpoints only split pieces, so near-degenerate crossings (through a vertex, along an edge)
    are counted generously and cannot be missed.
    """
    n = len(f.stations)
    st_b, t_b = [np.arange(n), np.arange(n)], [-f.reach_r, f.reach_l]
    if len(ring.xy):
        # pair edges with ~2 m pieces of the normals (small boxes: few false pairs)
        pieces = max(1, int(np.ceil(float(np.max(f.reach_l + f.reach_r)) / 2.0)))
        u = np.linspace(0.0, 1.0, pieces + 1)
        t_ends = -f.reach_r[:, None] + u[None, :] * (f.reach_l + f.reach_r)[:, None]  # (n, pieces+1)
        ends = f.p[:, None, :] + t_ends[:, :, None] * f.nrm[:, None, :]
        sub = shapely.linestrings(np.stack([ends[:, :-1], ends[:, 1:]], axis=2).reshape(-1, 2, 2))
        j, k = ring.tree.query(sub)
        i = j // pieces
        px, py, tx, ty = f.p[i, 0], f.p[i, 1], f.tau[i, 0], f.tau[i, 1]
        Px, Py = ring.xy[k, 0] - px, ring.xy[k, 1] - py
        w = ring.nxt[k]
        Qx, Qy = ring.xy[w, 0] - px, ring.xy[w, 1] - py
        dP, dQ = Px * tx + Py * ty, Qx * tx + Qy * ty
        cross = (dP * dQ <= 0.0) & (dP != dQ)
        on = (np.abs(dP) <= _TOL) & (np.abs(dQ) <= _TOL)
        keep = cross | on
        i, dP, dQ, cross, on = i[keep], dP[keep], dQ[keep], cross[keep], on[keep]
        Px, Py, Qx, Qy, tx, ty = Px[keep], Py[keep], Qx[keep], Qy[keep], tx[keep], ty[keep]
        tP, tQ = Py * tx - Px * ty, Qy * tx - Qx * ty  # n = (−τy, τx)
        frac = dP[cross] / (dP[cross] - dQ[cross])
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
    ring: _Rings, path: ReferencePath, f: _Frame, lo: FloatArray, hi: FloatArray, settings: CorridorSettings
) -> tuple[FloatArray, FloatArray]:
    """Conservative cell bounds: both end stations, cleared of the boundary pieces inside the cell
    (step 3 of :meth:`Corridors.build`)."""
    cl = np.maximum(lo[:-1], lo[1:])
    cu = np.minimum(hi[:-1], hi[1:])
    n = len(cl)
    s0, h = f.stations[0], f.stations[1] - f.stations[0]
    R = settings.lateral_range
    v = ring.xy
    if len(v):
        # vertex feet, once per branch of the path within reach
        step = max(1, round(max(2.0, R / 3.0) / h))
        coarse = np.unique(np.r_[np.arange(0, n + 1, step), n])
        near = step * h
        pairs = cKDTree(v).sparse_distance_matrix(cKDTree(f.p[coarse]), R + near, output_type="ndarray")
        iv, jj, dist = pairs["i"].astype(np.intp), pairs["j"].astype(np.intp), pairs["v"]
        # per vertex, runs of consecutive coarse stations are one branch: keep each run's nearest
        order = np.lexsort((jj, iv))
        iv, jj, dist = iv[order], jj[order], dist[order]
        run = np.cumsum(np.r_[True, (iv[1:] != iv[:-1]) | (jj[1:] != jj[:-1] + 1)][: len(iv)])
        best = np.lexsort((dist, run))
        best = best[np.r_[True, run[best][1:] != run[best][:-1]][: len(iv)]]
        iv, J = iv[best], coarse[jj[best]]
        sv, ev = path.to_road(v[iv], s_hint=f.stations[J] + ((v[iv] - f.p[J]) * f.tau[J]).sum(axis=1))
        ok = (np.abs(sv - f.stations[J]) <= near) & (sv > s0 - near) & (sv < f.stations[-1] + near)
        iv, sv, ev = iv[ok], sv[ok], ev[ok]
        foot = np.floor((sv - s0) / h).astype(np.intp) + step + 2
        _, first = np.unique(iv * (n + 2 * step + 4) + foot, return_index=True)
        iv, sv, ev = iv[first], sv[first], ev[first]
        # the edge v → next(v), its far end projected from the same foot
        sw, ew = path.to_road(v[ring.nxt[iv]], s_hint=sv)
        ok = ~(((ev > R) & (ew > R)) | ((ev < -R) & (ew < -R)))
        iv, sv, ev, sw, ew = iv[ok], sv[ok], ev[ok], sw[ok], ew[ok]
        c0 = np.maximum(np.floor((np.minimum(sv, sw) - s0) / h).astype(np.intp), 0)
        c1 = np.minimum(np.floor((np.maximum(sv, sw) - s0) / h).astype(np.intp), n - 1)
        count = np.maximum(c1 - c0 + 1, 0)
        k = np.repeat(np.arange(len(c0)), count)
        c = c0[k] + np.arange(len(k)) - np.repeat(np.cumsum(count) - count, count)
        iv, sv, ev, sw, ew = iv[k], sv[k], ev[k], sw[k], ew[k]
        # clip each edge to its cell: u ∈ [u0, u1] along v → w, t-range [a, b] widened by δ
        ds = sw - sv
        flat = ds == 0.0
        safe = np.where(flat, 1.0, ds)
        ua, ub = (f.stations[c] - sv) / safe, (f.stations[c + 1] - sv) / safe
        u0 = np.where(flat, 0.0, np.clip(np.minimum(ua, ub), 0.0, 1.0))
        u1 = np.where(flat, 1.0, np.clip(np.maximum(ua, ub), 0.0, 1.0))
        valid = np.where(flat, (sv >= f.stations[c]) & (sv <= f.stations[c + 1]), u1 > u0)
        ta, tb = ev + u0 * (ew - ev), ev + u1 * (ew - ev)
        a, b = np.minimum(ta, tb), np.maximum(ta, tb)
        kap = np.where(np.abs(f.kappa[c]) >= np.abs(f.kappa[c + 1]), f.kappa[c], f.kappa[c + 1])
        qa, qb = 1.0 - kap * a, 1.0 - kap * b
        q_min = np.maximum(np.minimum(qa, qb), 1.0 - settings.singular_margin)
        q_max = np.maximum(qa, qb)
        delta = 2.0 * np.abs(kap) * (q_max**2 * (ds * (u1 - u0)) ** 2 + 2.0 * (b - a) ** 2) / (8.0 * q_min)
        a, b = a - delta, b + delta
        hit = valid & (b > cl[c] + _TOL) & (a < cu[c] - _TOL)
        _clear(cl, cu, c[hit], iv[hit], sv[hit], a[hit], b[hit], ring, f.stations)
    closed = cl > cu
    cl[closed], cu[closed] = np.inf, -np.inf
    return cl, cu


def _clear(
    cl: FloatArray,
    cu: FloatArray,
    c: NDArray[np.intp],
    k: NDArray[np.intp],
    sk: FloatArray,
    a: FloatArray,
    b: FloatArray,
    ring: _Rings,
    stations: FloatArray,
) -> None:
    """Tighten the cell intervals (cl, cu) in place so that no boundary piece lies inside them.

    Piece i is the part of edge k[i] (starting at the vertex with foot station sk[i]) in cell c[i],
    with t-range [a[i], b[i]]. Pieces of consecutive edges of a ring meeting at a vertex inside the
    cell form one chain (labelled by pointer doubling); a chain reaching the upper bound caps it at
    the chain's lowest t, one reaching the lower bound raises it to the highest t, one reaching both
    closes the cell, and one reaching neither is moved out on the side of the midpoint."""
    m = len(c)
    if m == 0:
        return
    V = len(ring.xy)
    key = c.astype(np.int64) * V + k
    order = np.argsort(key, kind="stable")
    skey = key[order]
    want = c.astype(np.int64) * V + ring.prev[k]
    j = np.minimum(np.searchsorted(skey, want), m - 1)
    found = (skey[j] == want) & (sk >= stations[c]) & (sk <= stations[c + 1])
    pred = np.where(found, order[j], np.arange(m))
    head, low = pred.copy(), np.arange(m)
    for _ in range(int(np.ceil(np.log2(m))) + 1):
        low = np.minimum(low, low[head])
        head = head[head]
    chain = np.where(pred[head] == head, head, low)  # chains: their head; cycles: their least member
    top = np.zeros(m, bool)
    bottom = np.zeros(m, bool)
    np.logical_or.at(top, chain, b >= cu[c] - _TOL)
    np.logical_or.at(bottom, chain, a <= cl[c] + _TOL)
    lo_t, hi_t = np.full(m, np.inf), np.full(m, -np.inf)
    np.minimum.at(lo_t, chain, a)
    np.maximum.at(hi_t, chain, b)
    g = np.unique(chain)
    cg, top, bottom, lo_t, hi_t = c[g], top[g], bottom[g], lo_t[g], hi_t[g]
    above = np.where(top | bottom, top, lo_t + hi_t > cl[cg] + cu[cg])
    cross = top & bottom
    np.minimum.at(cu, cg[above & ~cross], lo_t[above & ~cross])
    np.maximum.at(cl, cg[~above & ~cross], hi_t[~above & ~cross])
    cl[cg[cross]] = np.inf


@dataclass(frozen=True)
class _Rings:
    """The boundary of a polygonal region: xy (V, 2) ring vertices [m] (closing duplicates dropped),
    nxt / prev the next / previous vertex on the same ring (edge v → nxt[v]), tree an STRtree of the edges."""

    xy: FloatArray
    nxt: NDArray[np.intp]
    prev: NDArray[np.intp]
    tree: shapely.STRtree

    @classmethod
    def of(cls, geom: BaseGeometry, max_edge: float | None = None) -> _Rings:
        """Rings of the polygons of ``geom``, edges split to ≤ ``max_edge`` [m] if given."""
        parts = shapely.get_parts(geom)
        polys = parts[shapely.get_type_id(parts) == 3]
        if max_edge is not None:
            polys = shapely.segmentize(polys, max_edge)
        xy, ring = shapely.get_coordinates(shapely.get_rings(polys), return_index=True)
        if len(xy) == 0:
            return cls(np.zeros((0, 2)), np.zeros(0, np.intp), np.zeros(0, np.intp), shapely.STRtree([]))
        closing = np.r_[ring[1:] != ring[:-1], True]
        xy, ring = xy[~closing], ring[~closing]
        idx = np.arange(len(xy))
        start = np.maximum.accumulate(np.where(np.r_[True, ring[1:] != ring[:-1]], idx, 0))
        size = np.bincount(ring)[ring]
        nxt = start + (idx - start + 1) % size
        prev = start + (idx - start - 1) % size
        tree = shapely.STRtree(shapely.linestrings(np.stack([xy, xy[nxt]], axis=1)))
        return cls(xy=xy, nxt=nxt, prev=prev, tree=tree)


def _sliding(
    cell: FloatArray, m: int, pad: int, neutral: float, filt: Callable[..., FloatArray]
) -> FloatArray:
    """Padded array W with W[i] = the max/min (``filt``) of cells i − pad .. i − pad + m − 1."""
    padded = np.concatenate([np.full(pad, neutral), cell, np.full(pad, neutral)])
    return _frozen(filt(padded, size=m, mode="constant", cval=neutral, origin=-(m // 2)))
