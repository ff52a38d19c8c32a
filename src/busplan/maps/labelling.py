"""Map tags → labelled regions (docs/design.md §3): what lies beyond each curb, border and wall.

This module knows Lanelet2's tagging but not the lanelet2 library: it works on plain data
(:class:`MapLine`, :class:`MapArea`, :class:`MapLanelet`, coordinates in metres), so it can be tested
on hand-made geometry. :func:`line_effect` and :func:`area_effect` are the tag → label table
(docs/maps.md); :func:`label_map` builds the regions.

"Beyond" a line is its side away from the road. The road is the union of the vehicle lanelets
(subtypes in :data:`ROAD_SUBTYPES`) in the map window; the side of each segment is found by probing a
point ``PROBE`` [m] to its left and to its right. Where both sides or neither side are road, a line
has no "beyond": an obstacle line then becomes a thin band (``line_width``), a low curb nothing.

Regions, in the scenario's semantics (unlabelled space is obstacle; obstacle wins over drivable, which
wins over sweepable):

- drivable: the given lanelets (the route, its context, optionally the lanes beside it);
- sweepable, per low curb: the sweepable areas touching its far side, plus a strip of width
  ``low_curb_strip`` where the map has no area; minus all road and all obstacle areas; kept if it
  touches the drivable space (the body cannot reach it otherwise);
- obstacle: the strips beyond high curbs, road borders, walls, fences and guard rails (width
  ``obstacle_strip``, minus all road), thin bands around obstacle lines without a "beyond", and the
  obstacle areas; each only where it overlaps drivable or sweepable space, since elsewhere the
  unlabelled space is obstacle already.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import LineString, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient

from busplan.maps.settings import ImportSettings
from busplan.world.scenario import Label

FloatArray = NDArray[np.float64]

#: Lanelet subtypes that are road for vehicles: "beyond" a curb means away from these.
ROAD_SUBTYPES = ("road", "highway", "bus_lane", "play_street", "emergency_lane")
#: Line types whose far side nothing of the bus may touch (besides high curbs).
OBSTACLE_LINE_TYPES = ("road_border", "wall", "fence", "guard_rail")
#: Distance of the side probes from a line [m].
PROBE = 0.3
#: Pieces smaller than this are dropped [m²].
MIN_AREA = 1e-3
#: Merged pieces list at most this many sources in their name.
MAX_NAMES = 3
#: Coordinates are snapped to this grid [m] (the TOML files hold millimetres).
GRID = 1e-3


class LineEffect(StrEnum):
    """What a line means for the space beyond it."""

    SWEEPABLE_BEYOND = "sweepable beyond"  # a low curb: overhangs may sweep over it, wheels may not
    OBSTACLE_BEYOND = "obstacle beyond"  # a high curb, road border, wall, fence, guard rail
    NONE = "none"  # markings, virtual lines, stop lines, rails...


def line_effect(
    kind: str | None, subtype: str | None, *, curb_without_subtype: str = "high", low_as_high: bool = False
) -> LineEffect:
    """The tag → label table for line strings: ``type`` = kind, ``subtype``.

    ``curbstone``/``low`` → sweepable beyond; ``curbstone``/``high`` (and any other subtype) →
    obstacle beyond; ``curbstone`` without subtype → ``curb_without_subtype``; ``road_border``,
    ``wall``, ``fence``, ``guard_rail`` → obstacle beyond; everything else → none. With
    ``low_as_high`` every curb is obstacle beyond.
    """
    if kind == "curbstone":
        curb = subtype if subtype is not None else curb_without_subtype
        low = curb == "low" and not low_as_high
        return LineEffect.SWEEPABLE_BEYOND if low else LineEffect.OBSTACLE_BEYOND
    if kind in OBSTACLE_LINE_TYPES:
        return LineEffect.OBSTACLE_BEYOND
    return LineEffect.NONE


def area_effect(subtype: str | None, settings: ImportSettings) -> Label | None:
    """The tag → label table for areas: sweepable (beyond a low curb), obstacle, or None (ignored)."""
    if subtype in settings.sweepable_areas:
        return Label.SWEEPABLE
    if subtype in settings.obstacle_areas:
        return Label.OBSTACLE
    return None


@dataclass(frozen=True)
class MapLine:
    """A line string of the map: id, ``type`` and ``subtype`` tags, vertices (N×2) [m]."""

    id: int
    kind: str | None
    subtype: str | None
    xy: FloatArray

    @property
    def tag(self) -> str:
        """``type/subtype`` as written in the map, e.g. ``curbstone/low``."""
        return f"{self.kind}/{self.subtype}" if self.subtype else str(self.kind)


@dataclass(frozen=True)
class MapArea:
    """An area (multipolygon) of the map: id, subtype, outline [m]."""

    id: int
    subtype: str | None
    polygon: Polygon


@dataclass(frozen=True)
class MapLanelet:
    """A lanelet in driving direction: left and right bounds (N×2, M×2) [m] in driving direction."""

    id: int
    subtype: str | None
    left: FloatArray
    right: FloatArray
    inverted: bool = False
    clip: BaseGeometry | None = None

    def polygon(self) -> BaseGeometry:
        """Left bound then the right bound reversed, made valid (a lanelet may be drawn twisted), and
        cut to ``clip`` if given (the part of a long lanelet near the route)."""
        ring = np.concatenate([self.left, self.right[::-1]])
        poly = shapely.make_valid(Polygon(ring))
        return poly if self.clip is None else poly.intersection(self.clip)


@dataclass(frozen=True)
class Piece:
    """A labelled piece of space [m], named after the map element it comes from."""

    label: Label
    geometry: BaseGeometry
    name: str
    lines: tuple[int, ...] = ()
    areas: tuple[str, ...] = ()


@dataclass
class MapWindow:
    """The part of a map around a route, as plain data: the lanelets made drivable (with their roles,
    e.g. "route", "before", "after", "beside"), every vehicle lanelet's polygon, lines and areas."""

    drivable: list[tuple[MapLanelet, str]]
    road: list[BaseGeometry]
    lines: list[MapLine]
    areas: list[MapArea]
    bounds: tuple[float, float, float, float] | None = None
    notes: list[str] = field(default_factory=list)


# ---------------------------------------------------------------------- sides of a line
def far_sides(xy: FloatArray, road: BaseGeometry) -> list[str]:
    """Per segment of the polyline ``xy``: "left" or "right" (the side away from the road), "both"
    (road on both sides) or "neither"; isolated segments take their neighbours' side."""
    a, b = xy[:-1], xy[1:]
    d = b - a
    length = np.hypot(*d.T)
    ok = length > 1e-9
    n = np.zeros_like(d)
    n[ok] = np.stack([-d[ok, 1], d[ok, 0]], axis=1) / length[ok, None]
    mid = 0.5 * (a + b)
    left_road = shapely.contains_xy(road, *(mid + PROBE * n).T)
    right_road = shapely.contains_xy(road, *(mid - PROBE * n).T)
    sides = [
        ("both" if lr and rr else "right" if lr else "left" if rr else "neither")
        for lr, rr in zip(left_road, right_road, strict=True)
    ]
    for i in range(1, len(sides) - 1):
        if sides[i - 1] == sides[i + 1] != sides[i]:
            sides[i] = sides[i - 1]
    return sides


def runs(sides: Sequence[str]) -> list[tuple[str, int, int]]:
    """Consecutive equal sides as (side, first segment, last segment + 1)."""
    out: list[tuple[str, int, int]] = []
    start = 0
    for i in range(1, len(sides) + 1):
        if i == len(sides) or sides[i] != sides[start]:
            out.append((sides[start], start, i))
            start = i
    return out


def beyond(line: MapLine, road: BaseGeometry, width: float) -> tuple[BaseGeometry, BaseGeometry]:
    """(strip, unsided): the strip of ``width`` [m] beyond ``line`` (away from the road), run by run,
    and the runs of the line that have no "beyond" (road on both sides or on neither) as a line."""
    xy = line.xy
    strips: list[BaseGeometry] = []
    unsided: list[BaseGeometry] = []
    if len(xy) >= 2:
        for side, i, j in runs(far_sides(xy, road)):
            seg = LineString(xy[i : j + 1])
            if seg.length <= 1e-9:
                continue
            if side in ("left", "right"):
                d = width if side == "left" else -width
                strips.append(seg.buffer(d, single_sided=True, join_style="mitre", mitre_limit=2.0))
            else:
                unsided.append(seg)
    return shapely.union_all(strips), shapely.union_all(unsided)


# ---------------------------------------------------------------------- regions
def label_map(window: MapWindow, settings: ImportSettings) -> list[Piece]:
    """The labelled pieces of a map window (see the module docstring), drivable first."""
    drivable = [
        Piece(Label.DRIVABLE, ll.polygon(), f"lanelet {ll.id} ({role})") for ll, role in window.drivable
    ]
    space_d = shapely.union_all([p.geometry for p in drivable])
    road = shapely.union_all([*window.road, space_d])
    shapely.prepare(road)
    frame = shapely.box(*window.bounds) if window.bounds is not None else None

    all_areas = shapely.union_all([a.polygon for a in window.areas])
    sweep_areas = [a for a in window.areas if area_effect(a.subtype, settings) is Label.SWEEPABLE]
    obstacle_areas = [a for a in window.areas if area_effect(a.subtype, settings) is Label.OBSTACLE]
    blocked = shapely.union_all([road, *(a.polygon for a in obstacle_areas)])
    touch_d = space_d.buffer(0.05)

    sweepable: list[Piece] = []
    obstacle_geoms: list[tuple[BaseGeometry, str]] = []
    for line in window.lines:
        effect = line_effect(
            line.kind,
            line.subtype,
            curb_without_subtype=settings.curb_without_subtype,
            low_as_high=settings.low_curbs_as_high,
        )
        if effect is LineEffect.SWEEPABLE_BEYOND:
            strip, _ = beyond(line, road, settings.low_curb_strip)
            if strip.is_empty:
                continue
            touching = [a for a in sweep_areas if a.polygon.intersection(strip).area > 0.05]
            zone = shapely.union_all([strip.difference(all_areas), *(a.polygon for a in touching)])
            zone = zone.difference(blocked)
            if frame is not None:
                zone = zone.intersection(frame)
            if zone.area > MIN_AREA and zone.intersects(touch_d):
                areas = tuple(f"{a.subtype} {a.id}" for a in touching)
                sweepable.append(
                    Piece(Label.SWEEPABLE, zone, f"beyond {line.tag} {line.id}", (line.id,), areas)
                )
        elif effect is LineEffect.OBSTACLE_BEYOND:
            strip, unsided = beyond(line, road, settings.obstacle_strip)
            band = unsided.buffer(settings.line_width / 2.0, cap_style="flat")
            obstacle_geoms.append(
                (shapely.union_all([strip.difference(road), band]), f"beyond {line.tag} {line.id}")
            )
    obstacle_geoms += [(a.polygon, f"{a.subtype} {a.id}") for a in obstacle_areas]

    sweepable = _merged(sweepable)
    allowed = shapely.union_all([space_d, *(p.geometry for p in sweepable)])
    shapely.prepare(allowed)
    obstacles = []
    for geom, name in obstacle_geoms:
        if geom.is_empty or not allowed.intersects(geom):
            continue
        part = geom.intersection(allowed)
        if part.area > MIN_AREA:
            obstacles.append(Piece(Label.OBSTACLE, part, name))
    return drivable + sweepable + obstacles


def _merged(pieces: list[Piece]) -> list[Piece]:
    """Overlapping sweepable pieces merged: one per connected part of their union, named after the
    low curbs (at most ``MAX_NAMES`` listed) and the areas it comes from."""
    if not pieces:
        return []
    union = shapely.union_all([p.geometry for p in pieces])
    out = []
    for part in polygons_of(union):
        parts = [p for p in pieces if p.geometry.intersects(part)]
        lines = tuple(dict.fromkeys(i for p in parts for i in p.lines))
        areas = tuple(dict.fromkeys(a for p in parts for a in p.areas))
        more = f" (+{len(lines) - MAX_NAMES})" if len(lines) > MAX_NAMES else ""
        name = "beyond low curb" + ("s " if len(lines) > 1 else " ") + ", ".join(map(str, lines[:MAX_NAMES]))
        name += more + (f"; {', '.join(areas)}" if areas else "")
        out.append(Piece(Label.SWEEPABLE, part, name, lines, areas))
    return out


# ---------------------------------------------------------------------- simple polygons
def _split_holes(poly: Polygon) -> list[Polygon]:
    """A polygon with holes → polygons without holes covering the same area, by cutting through
    the first hole with a vertical line and recursing."""
    if not poly.interiors:
        return [poly]
    hole = Polygon(poly.interiors[0])
    x = hole.representative_point().x
    _, y0, _, y1 = poly.bounds
    left = shapely.box(poly.bounds[0] - 1.0, y0 - 1.0, x, y1 + 1.0)
    right = shapely.box(x, y0 - 1.0, poly.bounds[2] + 1.0, y1 + 1.0)
    out: list[Polygon] = []
    for half in (poly.intersection(left), poly.intersection(right)):
        for part in polygons_of(half):
            out += _split_holes(part)
    return out


def polygons_of(geom: BaseGeometry) -> list[Polygon]:
    """The polygons inside any geometry (collections exploded; lines and points dropped)."""
    if geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    out: list[Polygon] = []
    for g in getattr(geom, "geoms", []):
        out += polygons_of(g)
    return out


def simple_polygons(
    geom: BaseGeometry, *, grid: float = GRID, min_area: float = MIN_AREA
) -> list[FloatArray]:
    """The outlines (N×2, counter-clockwise, not closed) of simple polygons covering ``geom``,
    snapped to ``grid`` [m] (validity kept), holes split away, pieces below ``min_area`` [m²] dropped."""
    snapped = shapely.set_precision(shapely.make_valid(geom), grid)
    out: list[FloatArray] = []
    for poly in polygons_of(snapped):
        for part in _split_holes(poly):
            part = shapely.set_precision(part, grid)
            for p in polygons_of(part):
                if p.area < min_area or p.interiors:
                    continue
                ring = np.asarray(orient(p, 1.0).exterior.coords)[:-1]
                if len(ring) >= 3:
                    out.append(np.round(np.round(ring / grid) * grid, 9))
    return out


def pieces_for(pieces: Iterable[Piece]) -> list[tuple[Label, str, FloatArray]]:
    """Each piece as simple polygons: (label, name, outline N×2)."""
    return [(p.label, p.name, ring) for p in pieces for ring in simple_polygons(p.geometry)]
