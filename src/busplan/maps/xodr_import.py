"""A turning movement of an OpenDRIVE map as a scenario document (docs/maps.md).

- **Reference**: the lane centres of the movement, from ``approach`` m before the junction on the
  incoming lane, through the connecting lane, to ``depart`` m after it on the outgoing lane (each
  within its own road), joined and smoothed like a Lanelet2 route's centrelines
  (:func:`busplan.maps.reference.reference_points`) and cut to where the bus fits
  (:func:`busplan.maps.span.cut_to_span`).
- **Regions**: every lane of every road within ``window`` m of the route, as a polygon between its
  inner and outer edges sampled every ``sample`` m, labelled by its type (:class:`XodrSettings`):
  the movement's driving lanes drivable, the other driving lanes ``other_lanes``; shoulder,
  parking, biking and border lanes sweepable (flat, the wheels may not enter them, the overhangs
  may); a sidewalk a sweepable strip ``kerb_strip`` m wide beyond each kerb (:func:`kerb_edges`)
  no higher than ``max_kerb_height`` and obstacle elsewhere; a lane of type ``none`` (OpenDRIVE's
  space without content) no region at all, so that where it overlaps a junction's driving lanes
  they stay drivable (unlabelled space is obstacle anyway); every other type (median, restricted,
  unknown) obstacle; the gaps between a junction's lanes (:func:`junction_gaps`)
  ``junction_gaps``. Binary labelling is the planner's ``sweepable_is_obstacle``.

A road is sampled at most :data:`MAX_ROAD_SAMPLES` times (its length / ``sample``), and the
reference at most as often (its length / a quarter of ``reference_step``). A setting that would
give more raises :class:`MapError` naming the road and the setting, before anything is allocated.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from difflib import get_close_matches
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from busplan.core.errors import GeometryError, VehicleError
from busplan.core.geometry import ReferencePath
from busplan.core.vehicle import Bus, Vehicle, vehicle_preset
from busplan.maps.errors import MapError
from busplan.maps.reference import reference_points
from busplan.maps.span import cut_to_span, fit_vehicle
from busplan.maps.xodr import Lane, LaneSection, OpenDriveMap, Road
from busplan.maps.xodr_routes import Movement

FloatArray = NDArray[np.float64]


#: Lane types labelled drivable and sweepable by default (every other type but sidewalk and none is
#: obstacle).
DRIVABLE_LANES = ("driving",)
SWEEPABLE_LANES = ("shoulder", "parking", "biking", "border")


#: The lane types of OpenDRIVE 1.4 to 1.8 (its e_laneType), which ``drivable`` and ``sweepable``
#: may name. ``sidewalk`` is labelled by the kerb settings and ``none`` gives no region, so neither
#: may be named.
LANE_TYPES = (
    "shoulder", "border", "driving", "stop", "none", "restricted", "parking", "median", "biking",
    "sidewalk", "curb", "exit", "entry", "onRamp", "offRamp", "connectingRamp", "bidirectional",
    "special1", "special2", "special3", "roadWorks", "tram", "rail", "bus", "taxi", "HOV", "mwyEntry",
    "mwyExit", "walking", "slipLane",
)  # fmt: skip

#: The most points one road's lane edges may be sampled at (length / ``sample``), and the raw
#: reference (length / (``reference_step`` / 4)): 100,000, a 50 km road at the default 0.5 m.
#: The longest road of the CARLA test maps (309 m) gives 618. This bounds memory (a few MB per
#: road) and time, since a road's lane boundaries are evaluated station by station.
MAX_ROAD_SAMPLES = 100_000

#: Spacing [m] of the points that decide whether a road lies within ``window`` of the route.
WINDOW_STEP = 2.0

#: What the gaps of a junction may be labelled.
GAP_LABELS = ("sweepable", "drivable", "obstacle", "unlabelled")
_POSITIVE = ("gap_width", "approach", "depart", "window", "sample", "reference_step", "smoothing")
#: The range [m] of each length setting: far beyond any junction's, and narrow enough that the
#: samples and shapes built from them stay finite (a 1e-320 reference step overflowed).
_RANGES: dict[str, tuple[float, float]] = {
    "gap_width": (1e-3, 100.0),
    "approach": (1e-3, 10_000.0),
    "depart": (1e-3, 10_000.0),
    "window": (1e-3, 10_000.0),
    "sample": (1e-3, 100.0),
    "reference_step": (1e-3, 100.0),
    "smoothing": (1e-4, 100.0),
    "kerb_strip": (0.0, 100.0),
    "max_kerb_height": (0.0, 100.0),
}


@dataclass(frozen=True)
class XodrSettings:
    """How an OpenDRIVE movement becomes a scenario (docs/maps.md has the table).

    drivable: lane types labelled drivable (default driving); this and ``sweepable`` name OpenDRIVE
        lane types (:data:`LANE_TYPES`), not ``none`` or ``sidewalk``.
    sweepable: lane types labelled sweepable: flat, the wheels stay out, the overhangs may pass
        (default shoulder, parking, biking, border).
    kerb_strip: width [m] of the sweepable strip of a sidewalk beyond each low kerb; the rest of the
        sidewalk is obstacle; 0 makes every sidewalk obstacle (default 1.0).
    max_kerb_height: a kerb whose ``<height>`` records rise above this [m] is too high for the
        overhangs: its strip is obstacle too; a kerb without records is assumed low (default 0.20).
    other_lanes: the label of the drivable lanes not on the movement: "drivable" (default: the bus
        may use every lane, as a bus turning from a narrow street does), "sweepable" (the wheels keep
        to the movement's own lanes, the overhangs may pass over the others) or "obstacle".
    junction_gaps: the label of a junction's gaps, the paved space between its lanes that no lane
        covers (:func:`junction_gaps`): "sweepable" (default: the wheels stay in the lanes, the
        overhangs may pass), "drivable", "obstacle", or "unlabelled" (no region: obstacle too).
    gap_width: seams between lanes up to this wide [m] are closed before the gaps are found (1.0).
    approach / depart: lane length before and after the junction in the reference [m] (default 40).
    window: roads within this distance of the route give regions [m] (default 30).
    sample: spacing of the lane edges' points [m] (default 0.5); a road may give at most
        :data:`MAX_ROAD_SAMPLES` of them.
    reference_step, smoothing, max_reference_curvature: as for the Lanelet2 import (1.0 m, 3.0 m,
        0.3 1/m).
    """

    drivable: tuple[str, ...] = DRIVABLE_LANES
    sweepable: tuple[str, ...] = SWEEPABLE_LANES
    kerb_strip: float = 1.0
    max_kerb_height: float = 0.20
    other_lanes: str = "drivable"
    junction_gaps: str = "sweepable"
    gap_width: float = 1.0
    approach: float = 40.0
    depart: float = 40.0
    window: float = 30.0
    sample: float = 0.5
    reference_step: float = 1.0
    smoothing: float = 3.0
    max_reference_curvature: float = 0.3

    def __post_init__(self) -> None:
        """Lengths positive (``kerb_strip``, ``max_kerb_height`` ≥ 0), the curvature in (0, 1] 1/m, lane
        types OpenDRIVE's (not none or sidewalk), none both drivable and sweepable; the first violation
        raises :class:`MapError`."""
        for name, least in [(n, 0.0) for n in _POSITIVE] + [("kerb_strip", None), ("max_kerb_height", None)]:
            value = getattr(self, name)
            ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
            if not ok or (value <= 0.0 if least is not None else value < 0.0):
                what = "a positive number of metres" if least is not None else "a number of metres ≥ 0"
                raise MapError(f"{name} must be {what}, got {value!r}")
        for name, (lo, hi) in _RANGES.items():
            if not lo <= getattr(self, name) <= hi:
                raise MapError(f"{name} must be from {lo:g} to {hi:g} m, got {getattr(self, name)!r}")
        curvature = self.max_reference_curvature
        if not (math.isfinite(curvature) and 0 < curvature <= 1.0):
            raise MapError(f"max_reference_curvature must be in (0, 1] 1/m, got {curvature!r}")
        if self.other_lanes not in GAP_LABELS[:3]:
            raise MapError(f"other_lanes must be drivable, sweepable or obstacle, got {self.other_lanes!r}")
        if self.junction_gaps not in GAP_LABELS:
            raise MapError(
                f"junction_gaps must be one of {', '.join(GAP_LABELS)}, got {self.junction_gaps!r}"
            )
        for name in ("drivable", "sweepable"):
            _check_lane_types(name, getattr(self, name))
        both = set(self.drivable) & set(self.sweepable)
        if both:
            raise MapError(f"lane types cannot be both drivable and sweepable: {', '.join(sorted(both))}")
        if "sidewalk" in set(self.drivable) | set(self.sweepable):
            raise MapError(
                "sidewalk is labelled by kerb_strip and max_kerb_height, not as a drivable or sweepable type"
            )

    def with_overrides(self, overrides: dict[str, str], *, source: str = "--set") -> XodrSettings:
        """A copy with fields given as text (``--set key=value``): numbers, or comma-separated lane
        types for ``drivable`` and ``sweepable`` (empty: none). Unknown keys and unreadable values
        raise :class:`MapError` naming ``source``."""
        known = {f.name for f in fields(self)}
        values: dict[str, Any] = {}
        for key, raw in overrides.items():
            if key not in known:
                raise MapError(f"{source}: unknown import setting {key!r}; known: {', '.join(sorted(known))}")
            if isinstance(getattr(self, key), tuple):
                values[key] = tuple(t.strip() for t in raw.split(",") if t.strip())
                continue
            if isinstance(getattr(self, key), str):
                values[key] = raw.strip()
                continue
            try:
                values[key] = float(raw)
            except ValueError:
                raise MapError(f"{source}: {key} expects a number, got {raw!r}") from None
        try:
            return replace(self, **values)
        except MapError as exc:
            raise MapError(f"{source}: {exc}") from None


def _check_lane_types(name: str, types: tuple[str, ...]) -> None:
    """Refuse a lane type that OpenDRIVE does not define (:data:`LANE_TYPES`), or ``none``, which
    gives no region: :class:`MapError` naming the setting, the type and, when one is close, the type
    meant. (``sidewalk`` is refused by the caller, with its own reason.)"""
    for t in types:
        if t == "none":
            raise MapError(f"{name}: lane type 'none' gives no region (OpenDRIVE's space without content)")
        if t not in LANE_TYPES:
            close = get_close_matches(t, LANE_TYPES, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise MapError(
                f"{name}: unknown lane type {t!r}; {hint}OpenDRIVE's lane types are {', '.join(LANE_TYPES)}"
            )


def _sample_count(road: Road, span: float, step: float) -> int:
    """The number of intervals of at most ``step`` [m] (the setting ``sample``) in ``span`` [m] of
    ``road``, at least 1. Guarantees at most :data:`MAX_ROAD_SAMPLES`; more raises :class:`MapError`
    naming the road, the setting and the least value that would do."""
    n = max(math.ceil(abs(span) / step), 1)
    if n > MAX_ROAD_SAMPLES:
        least = abs(span) / MAX_ROAD_SAMPLES
        raise MapError(
            f"road {road.id!r}: {abs(span):g} m sampled every {step:g} m (import setting sample) would "
            f"be {n:,} points, more than the {MAX_ROAD_SAMPLES:,} a road may give; "
            f"set sample to at least {least:.3g} m"
        )
    return n


def _stations(road: Road, s_from: float, s_to: float, step: float) -> FloatArray:
    """Stations [m] from ``s_from`` to ``s_to`` at most ``step`` (the setting ``sample``) apart, ends
    included; at most MAX_ROAD_SAMPLES + 1 of them (:func:`_sample_count`)."""
    n = _sample_count(road, s_to - s_from, step)
    return np.asarray(np.linspace(s_from, s_to, n + 1), dtype=float)


def _window_stations(road: Road) -> FloatArray:
    """Stations [m] along the whole road every WINDOW_STEP, or further apart on a road so long that
    there would be more than MAX_ROAD_SAMPLES of them (no setting to blame: a road near enough to the
    route is sampled at ``sample`` anyway, and that is checked)."""
    n = min(max(math.ceil(road.length / WINDOW_STEP), 1), MAX_ROAD_SAMPLES)
    return np.asarray(np.linspace(0.0, road.length, n + 1), dtype=float)


def _check_reference_sampling(lines: list[FloatArray], step: float) -> None:
    """Refuse a reference of the joined ``lines`` that, resampled every ``step`` / 4 [m] (as
    :func:`busplan.maps.reference.reference_points` does), would have more than MAX_ROAD_SAMPLES
    points: :class:`MapError` naming the setting reference_step and the least value that would do."""
    length = sum(float(np.sum(np.hypot(*np.diff(line, axis=0).T))) for line in lines if len(line) > 1)
    n = math.ceil(length / (step / 4.0))
    if n > MAX_ROAD_SAMPLES:
        least = 4.0 * length / MAX_ROAD_SAMPLES
        raise MapError(
            f"the reference ({length:.1f} m) resampled every {step / 4.0:g} m (a quarter of the import "
            f"setting reference_step = {step:g} m) would be {n:,} points, more than {MAX_ROAD_SAMPLES:,}; "
            f"set reference_step to at least {least:.3g} m"
        )


def lane_centre(road: Road, lane: int, s: FloatArray) -> FloatArray:
    """The lane's centre line (N, 2) [m] at stations s."""
    inner, outer = road.boundaries(s, lane)
    return road.point(s, 0.5 * (inner + outer))


def movement_lines(odr: OpenDriveMap, mv: Movement, cfg: XodrSettings) -> list[FloatArray]:
    """The incoming, connecting and outgoing lane centres in driving order."""
    inc, con, out = (odr.roads[r] for r, _ in (mv.incoming, mv.connecting, mv.outgoing))
    (_, a), (_, b), (_, c) = mv.incoming, mv.connecting, mv.outgoing
    at_end = inc.successor is not None and inc.successor.element_id == mv.junction
    s_inc = inc.length if at_end else 0.0
    s_back = max(s_inc - cfg.approach, 0.0) if at_end else min(cfg.approach, inc.length)
    forward = b < 0
    s_in, s_out = (0.0, con.length) if forward else (con.length, 0.0)
    leave = con.successor if forward else con.predecessor
    assert leave is not None
    s_leave = 0.0 if leave.contact_point == "start" else out.length
    s_far = min(cfg.depart, out.length) if s_leave == 0.0 else max(out.length - cfg.depart, 0.0)
    step = cfg.sample
    return [
        lane_centre(inc, a, _stations(inc, s_back, s_inc, step)),
        lane_centre(con, b, _stations(con, s_in, s_out, step)),
        lane_centre(out, c, _stations(out, s_leave, s_far, step)),
    ]


def lane_polygons(
    road: Road, cfg: XodrSettings, route: frozenset[tuple[str, int]] = frozenset()
) -> list[tuple[str, str, Any]]:
    """(label, name, polygon) of every lane of ``road`` (module docstring); a drivable lane not in
    ``route`` (road id, lane id) is labelled ``cfg.other_lanes``. :class:`MapError` naming the road
    and the setting when ``cfg.sample`` would sample the road more than MAX_ROAD_SAMPLES times."""
    out: list[tuple[str, str, Any]] = []
    _sample_count(road, road.length, cfg.sample)
    for k, sec in enumerate(road.sections):
        end = road.sections[k + 1].s if k + 1 < len(road.sections) else road.length
        s = _stations(road, sec.s, end, cfg.sample)
        for lane in sec.lanes.values():
            if lane.id == 0 or lane.type == "none":  # "none": space without content, left unlabelled
                continue
            inner, outer = road.boundaries(s, lane.id)
            if float(np.max(np.abs(outer - inner))) < 0.05:
                continue
            name = f"road {road.id} lane {lane.id} ({lane.type})"

            def ring(t0: FloatArray, t1: FloatArray, s: FloatArray = s) -> Any:
                poly = shapely.Polygon(np.vstack([road.point(s, t0), road.point(s[::-1], t1[::-1])]))
                return poly if poly.is_valid else shapely.make_valid(poly)

            if lane.type in cfg.drivable:
                own = cfg.other_lanes == "drivable" or (road.id, lane.id) in route
                out.append(("drivable" if own else cfg.other_lanes, name, ring(inner, outer)))
            elif lane.type in cfg.sweepable:
                out.append(("sweepable", name, ring(inner, outer)))
            elif lane.type == "sidewalk":
                out += _sidewalk(sec, lane, name, inner, outer, cfg, ring)
            else:
                out.append(("obstacle", name, ring(inner, outer)))
    return out


def kerb_edges(sec: LaneSection, lane: Lane) -> tuple[bool, bool]:
    """Whether the inner and the outer edge of sidewalk ``lane`` is its kerb: an edge is a kerb where
    a lane of another type lies beyond it (towards the centre lane, the inner neighbour of lane ±1 is
    lane ∓1 across it). A sidewalk with no such neighbour (a lone sidewalk road) has its kerb at the
    inner edge. On the CARLA maps an ordinary road's sidewalk is its outermost lane, kerb inside; a
    junction's corner sidewalk is a road of its own whose reference line runs along the shoulder,
    kerb outside."""
    sign = 1 if lane.id > 0 else -1
    inner = sec.lanes.get(lane.id - sign) if abs(lane.id) > 1 else sec.lanes.get(-lane.id)
    outer = sec.lanes.get(lane.id + sign)
    at_inner, at_outer = (n is not None and n.type != "sidewalk" for n in (inner, outer))
    return (at_inner or not at_outer), at_outer


def kerb_height(lane: Lane, outer: bool) -> float:
    """The largest height [m] of ``lane``'s ``<height>`` records at its inner or outer edge above the
    road surface (0: no records, a kerb of unknown, assumed low height)."""
    return max((h[2] if outer else h[1] for h in lane.heights), default=0.0)


def _sidewalk(
    sec: LaneSection,
    lane: Lane,
    name: str,
    inner: FloatArray,
    outer: FloatArray,
    cfg: XodrSettings,
    ring: Callable[[FloatArray, FloatArray], Any],
) -> list[tuple[str, str, Any]]:
    """A sidewalk's regions: a sweepable strip ``kerb_strip`` wide beyond each low kerb (one no higher
    than ``max_kerb_height``), obstacle elsewhere."""
    sign = 1.0 if lane.id > 0 else -1.0
    width = np.abs(outer - inner)
    low = [cfg.kerb_strip > 0 and kerb_height(lane, o) <= cfg.max_kerb_height for o in (False, True)]
    edges = [k and lo for k, lo in zip(kerb_edges(sec, lane), low, strict=True)]
    lo = inner + sign * np.minimum(cfg.kerb_strip, width) if edges[0] else inner
    hi = outer - sign * np.minimum(cfg.kerb_strip, np.abs(outer - lo)) if edges[1] else outer
    out = []
    if edges[0]:
        out.append(("sweepable", name + " kerb strip", ring(inner, lo)))
    if edges[1]:
        out.append(("sweepable", name + " kerb strip", ring(hi, outer)))
    if float(np.max(np.abs(hi - lo))) > 0.05:
        out.append(("obstacle", name, ring(lo, hi)))
    return out


def junction_gaps(lanes: list[Any], junctions: list[list[Any]], width: float) -> list[Any]:
    """The gaps of a junction no lane covers: the holes of the union of ``lanes`` (its seams up to
    ``width`` [m] wide closed first) that lie within the convex hull of one junction's lanes
    (``junctions``: the lane polygons of each junction's roads). A hole outside every junction, such
    as a city block ringed by sidewalks, is no gap. Polygons of more than 0.01 m²."""
    union = shapely.union_all(lanes)
    half = 0.5 * width
    closed = union.buffer(half, join_style="mitre").buffer(-half, join_style="mitre") if half > 0 else union
    filled = shapely.union_all([shapely.Polygon(p.exterior) for p in shapely.get_parts(closed) if p.area > 0])
    out: list[Any] = []
    for group in junctions:
        hull = shapely.union_all(group).convex_hull
        gaps = filled.intersection(hull).difference(union)
        out += [
            g for g in shapely.get_parts(gaps)
            if g.geom_type == "Polygon" and g.area > 0.01 and g.intersection(hull).area > 0.99 * g.area
        ]  # fmt: skip
    return out


def _aligned(vehicle: Vehicle) -> Bus:
    """The rigid bus that stands for ``vehicle`` where the reference may start. An articulated bus
    is its front section with the straight rear section as rear overhang (its body in allowed
    space); its planning point, the middle axle, is the rigid bus's rear axle. Its rear wheels are
    then checked by the scenario's own start check (:func:`busplan.maps.span.fit_vehicle` moves
    the start on until it passes), since the rear section bends with the lane."""
    if isinstance(vehicle, Bus):
        return vehicle
    rear = vehicle.joint_offset + vehicle.rear_wheelbase + vehicle.rear_overhang
    bus = Bus(
        wheelbase=vehicle.wheelbase,
        front_overhang=vehicle.front_overhang,
        rear_overhang=rear,
        width=vehicle.width,
        max_curvature=vehicle.max_curvature,
        max_curvature_rate=vehicle.max_curvature_rate,
        name=vehicle.name,
    )
    return bus


def _rings(geom: Any) -> list[list[list[float]]]:
    """The exterior rings of a region polygon's parts, snapped to a 1 mm grid (GEOS keeps every
    part valid while it snaps: a lane whose outer edge folds over itself on a tight corner, or a
    thin gap, loses nothing but its slivers), as lists of [x, y], each a simple polygon of more
    than 1e-4 m²."""
    out = []
    for part in shapely.get_parts(shapely.set_precision(shapely.make_valid(geom), 1e-3)):
        if part.geom_type != "Polygon" or part.area <= 1e-4:
            continue
        ring = np.round(np.asarray(part.exterior.coords)[:-1], 3)
        if shapely.Polygon(ring).is_valid:
            out.append(ring.tolist())
    return out


def movement_document(
    odr: OpenDriveMap, mv: Movement, cfg: XodrSettings | None = None, *, preset: str = "citybus-12m"
) -> dict[str, Any]:
    """The scenario document of movement ``mv``; :class:`MapError` when it is not a valid scenario."""
    cfg = cfg or XodrSettings()
    try:
        lines = movement_lines(odr, mv, cfg)
        _check_reference_sampling(lines, cfg.reference_step)
    except MapError as exc:
        raise MapError(f"{odr.source}: movement {mv.label()}: {exc}") from None
    points, sigma = reference_points(
        lines, step=cfg.reference_step, sigma=cfg.smoothing, max_curvature=cfg.max_reference_curvature
    )
    try:
        path = ReferencePath.from_points(points)
    except GeometryError as exc:
        raise MapError(f"{odr.source}: movement {mv.label()}: the joined lane centres: {exc}") from None
    route = shapely.LineString(points)
    pieces = []
    hulls: dict[str, list[Any]] = {}
    for road in odr.roads.values():
        x, y, _ = road.plan_view.evaluate(_window_stations(road))
        if float(shapely.distance(route, shapely.MultiPoint(np.column_stack([x, y])))) > cfg.window:
            continue
        try:
            lanes = lane_polygons(road, cfg, frozenset((mv.incoming, mv.connecting, mv.outgoing)))
        except MapError as exc:
            raise MapError(f"{odr.source}: {exc}") from None
        pieces += lanes
        if road.junction != "-1":
            hulls.setdefault(road.junction, []).extend(g for _, _, g in lanes)
    if cfg.junction_gaps != "unlabelled":
        gaps = junction_gaps([g for _, _, g in pieces], list(hulls.values()), cfg.gap_width)
        pieces += [(cfg.junction_gaps, f"junction gap {k + 1}", g) for k, g in enumerate(gaps)]
    by = {
        lab: shapely.union_all([g for label, _, g in pieces if label == lab])
        for lab in ("drivable", "sweepable", "obstacle")
    }
    obstacle = by["obstacle"]
    drivable = by["drivable"].difference(obstacle)
    allowed = shapely.union_all([by["drivable"], by["sweepable"]]).difference(obstacle)
    try:
        vehicle = vehicle_preset(preset)
    except VehicleError as exc:
        raise MapError(f"--vehicle: {exc}") from None
    try:
        cut, _, _ = cut_to_span(
            path, _aligned(vehicle), allowed, drivable, cfg.reference_step,
            widen="label more lane types drivable or sweepable (--set drivable=... or sweepable=...)",
        )  # fmt: skip
    except MapError as exc:
        raise MapError(f"{odr.source}: movement {mv.label()}: {exc}") from None
    regions = [
        {"label": label, "name": name, "polygon": ring}
        for label, name, geom in pieces
        for ring in _rings(geom)
    ]
    title = f"xodr-{mv.label().replace('>', '-').replace(':', '_')}"
    doc: dict[str, Any] = {
        "name": title,
        "description": (
            f"Imported from {odr.source}: junction {mv.junction}, movement {mv.label()} ({mv.turn:+.0f}°); "
            f"sidewalk kerb strip {cfg.kerb_strip:g} m sweepable; smoothing {sigma:g} m."
        ),
        "vehicle": {"preset": preset},
        "reference": {"points": np.round(points if cut is None else cut, 3).tolist()},
        "regions": regions,
    }
    # an articulated bus's rear section bends with the lane behind the start: the start moves on
    # until the scenario's own check of both sections passes
    return fit_vehicle(doc, preset, spacing=cfg.reference_step)
