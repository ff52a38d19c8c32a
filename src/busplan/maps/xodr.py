"""An OpenDRIVE map read with the standard library: roads, their lanes and the junctions' connections
(docs/maps.md).

A road has a reference line (:mod:`busplan.maps.xodr_geometry`), a lane offset (cubic records
o(s) = a + b ds + c ds² + d ds³, ds from the record's own station) and lane sections. In a
section starting at s₀ each lane has width records w(ds) over ds = s − s₀ − sOffset, the record with
the largest sOffset ≤ s − s₀ in force. Lanes are numbered outwards from the centre lane 0: positive
ids to the left of the reference, negative to the right. The boundary of lane i at station s is the
lane offset plus the signed sum of the widths of lanes 1..i (left) or −1..i (right), and a point
(s, t) of the road lies at the reference's point plus t times its left normal.

Only what the planner's import needs is read: ids, types, widths, road marks' types (kerbs are
road marks of type ``curb``), ``<height>`` records, lane and road links and the junctions'
connections. Elevation and superelevation are ignored: the planner works in the plane.

Every attribute is read by the typed readers of :mod:`busplan.maps.xodr_attributes`. A record that
cannot describe a road raises :class:`MapError` naming the file, the road or junction, the element's
path and the problem (:func:`load_opendrive` lists the checks).
"""

from __future__ import annotations

import bisect
import os
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from busplan.core.errors import InputFileError
from busplan.core.input_files import regular_file
from busplan.maps.errors import MapError
from busplan.maps.xodr_attributes import RecordError, integer, number, optional_text, text
from busplan.maps.xodr_geometry import MAX_LENGTH, STATION_TOLERANCE, PlanView, plan_view

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Cubic:
    """One cubic record: it starts at ``start`` [m] (a station, or an offset within a lane section)
    and gives a + b d + c d² + d d³ at the distance d past its start."""

    start: float
    a: float
    b: float
    c: float
    d: float


def cubic_at(records: tuple[Cubic, ...], x: ArrayLike) -> FloatArray:
    """The value of the record in force (the last one starting at or before x) at each x; 0 where
    there is none or no records."""
    xs = np.atleast_1d(np.asarray(x, dtype=float))
    out = np.zeros(len(xs))
    if not records:
        return out
    starts = np.array([r.start for r in records])
    which = np.searchsorted(starts, xs, side="right") - 1
    for k in np.unique(which[which >= 0]):
        r = records[int(k)]
        sel = which == k
        d = xs[sel] - r.start
        out[sel] = r.a + d * (r.b + d * (r.c + d * r.d))
    return out


@dataclass(frozen=True)
class Lane:
    """A lane of a lane section: id (positive left, negative right), type, width records (starts
    relative to the section), road marks (start relative to the section, type), height records
    (start, inner, outer) [m], and the ids of the lanes it continues from and into (None: none)."""

    id: int
    type: str
    widths: tuple[Cubic, ...]
    road_marks: tuple[tuple[float, str], ...] = ()
    heights: tuple[tuple[float, float, float], ...] = ()
    predecessor: int | None = None
    successor: int | None = None


@dataclass(frozen=True)
class LaneSection:
    """Lanes from station ``s`` [m] on: the lanes by id (the centre lane 0 has no width)."""

    s: float
    lanes: dict[int, Lane]


@dataclass(frozen=True)
class Link:
    """A road's predecessor or successor: the element's type ("road" or "junction"), its id, and for
    a road the contact point ("start" or "end")."""

    element_type: str
    element_id: str
    contact_point: str | None = None


@dataclass(frozen=True)
class Road:
    """A road: id, name, length [m], the junction it belongs to ("-1" outside junctions), its links,
    reference line, lane offset records and lane sections in station order."""

    id: str
    name: str
    length: float
    junction: str
    predecessor: Link | None
    successor: Link | None
    plan_view: PlanView
    lane_offset: tuple[Cubic, ...]
    sections: tuple[LaneSection, ...]

    def section_at(self, s: float) -> LaneSection:
        """The lane section in force at station ``s`` [m]."""
        starts = [sec.s for sec in self.sections]
        k = max(int(np.searchsorted(starts, s, side="right")) - 1, 0)
        return self.sections[k]

    def boundaries(self, s: ArrayLike, lane: int) -> tuple[FloatArray, FloatArray]:
        """The inner and outer boundary offsets t [m] (left +) of lane ``lane`` at stations ``s``, each
        in the section in force there (see the module docstring)."""
        st = np.atleast_1d(np.asarray(s, dtype=float))
        inner, outer = np.empty(len(st)), np.empty(len(st))
        base = cubic_at(self.lane_offset, st)
        sign = 1 if lane > 0 else -1
        for i, si in enumerate(st):
            sec = self.section_at(float(si))
            edge = base[i]
            lo = edge
            for k in range(1, abs(lane) + 1):
                ln = sec.lanes.get(sign * k)
                w = float(cubic_at(ln.widths, [si - sec.s])[0]) if ln is not None else 0.0
                lo, edge = edge, edge + sign * w
            inner[i], outer[i] = lo, edge
        return inner, outer

    def point(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        """Cartesian points (N, 2) [m] at stations ``s`` and lateral offsets ``t`` (left +)."""
        x, y, h = self.plan_view.evaluate(s)
        tt = np.broadcast_to(np.asarray(t, dtype=float), x.shape)
        return np.column_stack([x - tt * np.sin(h), y + tt * np.cos(h)])


@dataclass(frozen=True)
class Connection:
    """A junction's connection: the incoming road, the connecting road, the contact point on the
    connecting road ("start" or "end"), and the lane links (incoming lane → connecting lane)."""

    id: str
    incoming_road: str
    connecting_road: str
    contact_point: str
    lane_links: tuple[tuple[int, int], ...]


@dataclass(frozen=True)
class Junction:
    """A junction: id, name and its connections."""

    id: str
    name: str
    connections: tuple[Connection, ...]


@dataclass(frozen=True)
class OpenDriveMap:
    """A map: its roads and junctions by id, and the file it came from."""

    roads: dict[str, Road]
    junctions: dict[str, Junction]
    source: str = ""
    header: dict[str, str] = field(default_factory=dict)


#: Most lanes on one side of a road (a lane's id counts them from the centre lane).
MAX_LANES = 100

#: How far below 0 [m] a width record may dip before it is refused: 5 cm (a cubic tapering a lane
#: to 0 often overshoots a little; it is read as no width there).
WIDTH_TOLERANCE = 0.05

#: What a road link may name, where a link or connection may meet a road, and the sides of a lane
#: section with the sign of their lanes' ids.
LINK_TYPES = ("road", "junction")
CONTACT_POINTS = ("start", "end")
_SIDES = {"left": 1, "center": 0, "right": -1}


def load_opendrive(path: str | os.PathLike[str]) -> OpenDriveMap:
    """Read an OpenDRIVE file.

    Raises :class:`MapError` naming the file, the road or junction (its index among its kind and its
    id), the element's path and the problem, for: a missing file, malformed XML, a missing or
    unreadable attribute, a plan view that is not a valid reference line
    (:func:`busplan.maps.xodr_geometry.plan_view`), a road length that is not the plan view's length
    within STATION_TOLERANCE, a lane section starting outside the road or where another starts,
    a lane whose id does not match its side, a lane id repeated in a section, a lane other than the
    centre lane with no ``<width>``, a width below −WIDTH_TOLERANCE anywhere in its range, a
    negative sOffset, a repeated road or junction id, and a reference to a road or junction that is
    not in the file."""
    file = str(path)
    try:
        regular_file(path, "an OpenDRIVE file")
    except InputFileError as exc:  # this reader's callers catch MapError for every unreadable map
        raise MapError(str(exc)) from None
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise MapError(f"{file}: not an OpenDRIVE file: malformed XML ({exc})") from None
    if root.tag != "OpenDRIVE":
        raise MapError(f"{file}: not an OpenDRIVE file: the root element is <{root.tag}>, not <OpenDRIVE>")
    roads, road_at = _read_all(file, root.findall("road"), "road", _road)
    junctions, junction_at = _read_all(file, root.findall("junction"), "junction", _junction)
    _check_references(file, roads, road_at, junctions, junction_at)
    header = root.find("header")
    return OpenDriveMap(roads, junctions, file, dict(header.attrib) if header is not None else {})


class _HasId(Protocol):
    """A road or a junction: anything with a string id."""

    @property
    def id(self) -> str: ...


_Item = TypeVar("_Item", bound=_HasId)


def _read_all(
    file: str, elements: list[Any], tag: str, read: Callable[[Any], _Item]
) -> tuple[dict[str, _Item], dict[str, int]]:
    """The roads or junctions read from ``elements`` by ``read``, by id, and each id's index among
    them. A record error, or an id seen before, raises :class:`MapError` prefixed with the file and
    ``tag[index] (id ...)``."""
    items: dict[str, _Item] = {}
    index: dict[str, int] = {}
    for i, el in enumerate(elements):
        where = f"{file}: {tag}[{i}] (id {el.get('id')!r})"
        try:
            item = read(el)
        except ValueError as exc:  # RecordError, and anything else that could not be read
            raise MapError(f"{where}: {exc}") from None
        if item.id in items:
            raise MapError(f"{where}: duplicate {tag} id {item.id!r}: {tag}[{index[item.id]}] has it too")
        items[item.id], index[item.id] = item, i
    return items, index


def _check_references(
    file: str,
    roads: dict[str, Road],
    road_at: dict[str, int],
    junctions: dict[str, Junction],
    junction_at: dict[str, int],
) -> None:
    """Refuse a road link, a road's junction or a connection's road that names no road or junction
    of the file: :class:`MapError` naming the referring element and the missing id. (Lane links
    are not checked: a lane link into a junction names no lane by design.)"""
    for road in roads.values():
        where = f"{file}: road[{road_at[road.id]}] (id {road.id!r})"
        if road.junction != "-1" and road.junction not in junctions:
            what = f"attribute 'junction' is {road.junction!r}"
            raise MapError(f"{where}: {what}, but there is no junction {road.junction!r}")
        for end, link in (("predecessor", road.predecessor), ("successor", road.successor)):
            known = roads if link is not None and link.element_type == "road" else junctions
            if link is not None and link.element_id not in known:
                raise MapError(
                    f"{where}: link/{end}: attribute 'elementId' is {link.element_id!r}, but there is no "
                    f"{link.element_type} {link.element_id!r}"
                )
    for junction in junctions.values():
        for k, c in enumerate(junction.connections):
            where = f"{file}: junction[{junction_at[junction.id]}] (id {junction.id!r})"
            where += f": connection[{k}] (id {c.id!r})"
            for key, rid in (("incomingRoad", c.incoming_road), ("connectingRoad", c.connecting_road)):
                if rid and rid not in roads:
                    raise MapError(f"{where}: attribute {key!r} is {rid!r}, but there is no road {rid!r}")


def _cubic(el: Any, start: str, where: str) -> Cubic:
    """A cubic record: its start (``start``, required, ≥ 0) and a, b, c, d (default 0)."""
    first = number(el, start, where, minimum=0.0)
    return Cubic(first, *(number(el, k, where, default=0.0) for k in "abcd"))


def _cubics(elements: list[Any], start: str, where: str) -> list[tuple[Cubic, str]]:
    """The cubic records of ``elements`` with their paths ``where[i]``, sorted by start."""
    out = [(_cubic(e, start, f"{where}[{i}]"), f"{where}[{i}]") for i, e in enumerate(elements)]
    return sorted(out, key=lambda c: c[0].start)


def _check_widths(widths: list[tuple[Cubic, str]], span: float) -> None:
    """Refuse a width record whose width is below −WIDTH_TOLERANCE anywhere in its range (from its
    sOffset to the next record's, or to the section's end ``span`` [m] past its start): its
    minimum lies at an end of the range or where the cubic's derivative vanishes."""
    for k, (c, where) in enumerate(widths):
        end = widths[k + 1][0].start if k + 1 < len(widths) else span
        length = max(end - c.start, 0.0)
        roots = np.roots([3.0 * c.d, 2.0 * c.c, c.b])  # where the width's derivative vanishes
        inside = [float(r.real) for r in roots if abs(r.imag) < 1e-12 and 0.0 < r.real < length]
        ds = min([0.0, length, *inside], key=lambda d: c.a + d * (c.b + d * (c.c + d * c.d)))
        width = c.a + ds * (c.b + ds * (c.c + ds * c.d))
        if width < -WIDTH_TOLERANCE:
            raise RecordError(
                f"{where}: the width a + b ds + c ds² + d ds³ is {width:.4g} m at ds = {ds:g} m past its "
                "sOffset; a lane's width cannot be negative"
            )


def _link(el: Any | None, where: str) -> Link | None:
    """A road's ``<predecessor>`` or ``<successor>``: elementType road or junction, an elementId, and
    for a road a contactPoint start or end."""
    if el is None:
        return None
    kind = text(el, "elementType", where, choices=LINK_TYPES)
    target = text(el, "elementId", where)
    contact = optional_text(el, "contactPoint", where, choices=CONTACT_POINTS)
    if kind == "road" and contact is None:
        raise RecordError(
            f"{where}: attribute 'contactPoint' is missing (a link to a road needs start or end)"
        )
    return Link(kind, target, contact)


def _lane(el: Any, where: str, side: str, span: float) -> Lane:
    """A ``<lane>`` of side ``side`` of a section ``span`` [m] long: its id an integer of the side's
    sign, a ``<width>`` (except the centre lane) never below −WIDTH_TOLERANCE, offsets ≥ 0 and its
    links' ids integers."""
    lane_id = integer(el, "id", where)
    where = f"{where} (id {el.get('id')!r})"
    sign = _SIDES[side]
    if (lane_id > 0) - (lane_id < 0) != sign:
        must = {1: "positive", 0: "0", -1: "negative"}[sign]
        raise RecordError(f"{where}: a lane in <{side}> has a {must} id, got {lane_id}")
    if abs(lane_id) > MAX_LANES:
        raise RecordError(f"{where}: lane id {lane_id}: a side of a road has at most {MAX_LANES} lanes")
    widths = _cubics(el.findall("width"), "sOffset", f"{where}/width")
    if lane_id != 0 and not widths:
        raise RecordError(
            f"{where}: no <width> record; every lane but the centre lane needs one (<border> is not read)"
        )
    _check_widths(widths, span)
    marks = tuple(
        (number(m, "sOffset", f"{where}/roadMark[{k}]", default=0.0, minimum=0.0), m.get("type", "none"))
        for k, m in enumerate(el.findall("roadMark"))
    )
    heights = tuple(_height(h, f"{where}/height[{k}]") for k, h in enumerate(el.findall("height")))
    link = el.find("link")
    ends = [link.find(end) if link is not None else None for end in ("predecessor", "successor")]
    pred, succ = (integer(e, "id", f"{where}/link/{e.tag}") if e is not None else None for e in ends)
    return Lane(lane_id, el.get("type", "none"), tuple(c for c, _ in widths), marks, heights, pred, succ)


def _height(el: Any, where: str) -> tuple[float, float, float]:
    """A ``<height>`` record: (sOffset ≥ 0, inner, outer) [m], each 0 when absent."""
    offset = number(el, "sOffset", where, default=0.0, minimum=0.0)
    return offset, number(el, "inner", where, default=0.0), number(el, "outer", where, default=0.0)


def _sections(lanes: Any | None, length: float) -> tuple[LaneSection, ...]:
    """The ``<laneSection>`` elements of ``<lanes>`` in station order: at least one, each starting
    within [0, length] (+ STATION_TOLERANCE) and no two at the same s, each lane id once per section."""
    elements = lanes.findall("laneSection") if lanes is not None else []
    if not elements:
        raise RecordError("no <laneSection>")
    starts = [number(sec, "s", f"lanes/laneSection[{k}]", minimum=0.0) for k, sec in enumerate(elements)]
    out = []
    first_at: dict[float, int] = {}
    ordered = sorted(set(starts))  # the next section's start by bisection: linear in the sections
    for k, (sec, s0) in enumerate(zip(elements, starts, strict=True)):
        where = f"lanes/laneSection[{k}]"
        if s0 > length + STATION_TOLERANCE:
            raise RecordError(f"{where}: attribute 's' is {s0:g}, beyond the road's length {length:g}")
        if s0 in first_at:
            raise RecordError(
                f"{where}: attribute 's' is {s0:g}, where laneSection[{first_at[s0]}] starts too"
            )
        first_at[s0] = k
        i = bisect.bisect_right(ordered, s0)
        end = ordered[i] if i < len(ordered) else length
        by_id: dict[int, Lane] = {}
        for part in sec:
            if part.tag not in _SIDES:
                continue
            for m, lane_el in enumerate(part.findall("lane")):
                lane = _lane(lane_el, f"{where}/{part.tag}/lane[{m}]", part.tag, max(end - s0, 0.0))
                if lane.id in by_id:
                    raise RecordError(
                        f"{where}/{part.tag}/lane[{m}]: lane id {lane.id} appears twice in the section"
                    )
                by_id[lane.id] = lane
        out.append(LaneSection(s0, by_id))
    return tuple(sorted(out, key=lambda x: x.s))


def _road(el: Any) -> Road:
    """A ``<road>``: an id, a length in (0, MAX_LENGTH] equal to its plan view's within
    STATION_TOLERANCE, a valid plan view, lane offsets, lane sections (:func:`_sections`) and links."""
    road_id = text(el, "id")
    length = number(el, "length", positive=True, maximum=MAX_LENGTH)
    pv = el.find("planView")
    if pv is None:
        raise RecordError("no <planView>")
    view = plan_view(pv)
    if abs(view.length - length) > STATION_TOLERANCE:
        raise RecordError(
            f"attribute 'length' is {el.get('length')!r}, but the planView's records end at "
            f"s = {view.length:g}; they must agree within {STATION_TOLERANCE:g} m"
        )
    lanes = el.find("lanes")
    offsets = _cubics(lanes.findall("laneOffset"), "s", "lanes/laneOffset") if lanes is not None else []
    sections = _sections(lanes, length)
    link = el.find("link")
    ends = [link.find(end) if link is not None else None for end in ("predecessor", "successor")]
    return Road(
        road_id, el.get("name", ""), length, text(el, "junction", default="-1"),
        _link(ends[0], "link/predecessor"), _link(ends[1], "link/successor"),
        view, tuple(c for c, _ in offsets), sections,
    )  # fmt: skip


def _junction(el: Any) -> Junction:
    """A ``<junction>``: an id and its connections (:func:`_connection`)."""
    required = el.get("type", "default") == "default"
    conns = tuple(
        _connection(c, f"connection[{k}] (id {c.get('id')!r})", required)
        for k, c in enumerate(el.findall("connection"))
    )
    return Junction(text(el, "id"), el.get("name", ""), conns)


def _connection(c: Any, where: str, required: bool) -> Connection:
    """A junction's ``<connection>``: its roads (required in a default junction; a direct or virtual
    junction's connection may lack them and is then ignored), a contactPoint start or end (default
    start) and lane links of integer ids."""
    default = None if required else ""
    incoming = text(c, "incomingRoad", where, default=default)
    connecting = text(c, "connectingRoad", where, default=default)
    contact = text(c, "contactPoint", where, default="start", choices=CONTACT_POINTS)
    links = tuple(
        (integer(k, "from", f"{where}/laneLink[{n}]"), integer(k, "to", f"{where}/laneLink[{n}]"))
        for n, k in enumerate(c.findall("laneLink"))
    )
    return Connection(c.get("id", ""), incoming, connecting, contact, links)
