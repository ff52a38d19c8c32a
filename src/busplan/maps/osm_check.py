"""A check of an OSM XML map before lanelet2 reads it (:func:`check_osm_map`).

lanelet2's C++ parser trusts the file: a dangling reference, a lanelet without a bound, a way
without nodes or a duplicate id crash it (segmentation fault), a node without a numeric ``lat``
makes the import run without end, and a ``lat='nan'`` node is dropped with a vague warning. So
:meth:`busplan.maps.lanelet2.Lanelet2Map.load` first reads the file once with
:mod:`xml.etree.ElementTree`'s parser, streamed without building a tree (time linear in the file
size, memory in the number of ids), and raises :class:`MapError` naming the file, the element
(``node 1000``, ``way 10``, ``relation 100 (lanelet)``) and the problem.

What is checked mirrors what lanelet2 (1.2.3) reads: the ``<node>``, ``<way>`` and ``<relation>``
children of the ``<osm>`` root element; elements with ``action='delete'`` are skipped by lanelet2
and here too (a reference to one is dangling). Node coordinates are the ``lat`` and ``lon``
attributes (and an ``ele`` tag): lanelet2 does not read ``local_x``/``local_y`` tags, so they do
not stand in for a missing ``lat``/``lon``. Checked:

- the XML is well-formed (else the line and column) and its root element is ``<osm>``;
- every element has an integer id (64-bit), unique among the elements of its kind (nodes, ways
  and relations count apart, as in OSM);
- a node's ``lat`` and ``lon`` are finite decimal numbers with ``|lat| ≤ 90`` and ``|lon| ≤ 180``,
  its ``ele`` tag, if any, a finite decimal number;
- a way has at least 2 ``<nd>``, each with a ``ref`` to a node of the map;
- a relation's members have a ``type`` (node, way or relation) and a ``ref`` to an element of
  that type in the map;
- a lanelet (a relation tagged ``type=lanelet``) has exactly one ``left`` and one ``right`` member,
  both ways, and at most one ``centerline`` member, a way; none of them tagged ``area=yes`` (lanelet2
  reads such a way as a polygon, and the lanelet would have an empty bound).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from xml.parsers.expat import ErrorString

from busplan.maps.errors import MapError

#: The OSM element kinds lanelet2 reads; ids are unique within a kind.
KINDS = ("node", "way", "relation")
#: Problems quoted in the message (all are counted).
MAX_SHOWN = 5
#: The lanelet members lanelet2 reads as bounds: role → (fewest, most) members, each a way.
LANELET_ROLES = {"left": (1, 1), "right": (1, 1), "centerline": (0, 1)}
#: The values of a way's ``area`` tag that make lanelet2 read the way as a polygon, not a line.
AREA_TRUE = ("yes", "true", "1")

_INT64 = 2**63
#: Bytes read at a time.
CHUNK = 1 << 20
#: The children of a top-level element that are read, and the :class:`_Element` list they go to.
_CHILDREN = {"tag": "tags", "nd": "nds", "member": "members"}


def check_osm_map(path: Path) -> set[int]:
    """Return the ids of the nodes lanelet2 will read (those not deleted) if ``path`` is well-formed
    OSM XML that passes every check of the module docstring; otherwise raise :class:`MapError`
    whose message starts with the path, then the first problem (element and what is wrong), then
    how many more there are, quoting a few."""
    scan = _Scan()
    reader = _OsmReader(path, scan)
    parser = ET.XMLParser(target=reader)
    try:
        with path.open("rb") as source:
            while chunk := source.read(CHUNK):
                parser.feed(chunk)
        parser.close()
    except ET.ParseError as exc:
        line, column = exc.position
        raise MapError(
            f"{path}: not well-formed XML at line {line}, column {column + 1}: {ErrorString(exc.code)}"
        ) from None
    scan.resolve_pending()
    if scan.count:
        raise MapError(scan.message(path))
    return scan.ids["node"]


@dataclass
class _Element:
    """A child of the ``<osm>`` root as read: its kind (``node``, ``way``, ``relation``), its
    attributes and those of its ``<tag>``, ``<nd>`` and ``<member>`` children, in file order."""

    kind: str
    attrib: dict[str, str]
    tags: list[dict[str, str]] = field(default_factory=list)
    nds: list[dict[str, str]] = field(default_factory=list)
    members: list[dict[str, str]] = field(default_factory=list)


class _OsmReader:
    """The :class:`xml.etree.ElementTree.XMLParser` target: streams the file without building a
    tree, hands each complete node, way and relation directly under the root to the scan, and
    ignores everything else (as lanelet2 does). Raises :class:`MapError` if the root is not
    ``<osm>``."""

    def __init__(self, path: Path, scan: _Scan) -> None:
        self.path = path
        self.scan = scan
        self.depth = 0
        self.current: _Element | None = None

    def start(self, tag: str, attrib: dict[str, str]) -> None:
        """An opening tag: the root (checked), a top-level element (begun) or one's child (kept)."""
        self.depth += 1
        if self.depth == 1 and tag != "osm":
            raise MapError(f"{self.path}: not an OSM map: the root element is <{tag}>, not <osm>")
        if self.depth == 2:
            self.current = _Element(tag, attrib) if tag in KINDS else None
        elif self.depth == 3 and self.current is not None:
            children = _CHILDREN.get(tag)
            if children is not None:
                getattr(self.current, children).append(attrib)

    def end(self, tag: str) -> None:
        """A closing tag: a finished top-level element goes to the scan."""
        if self.depth == 2 and self.current is not None:
            self.scan.element(self.current)
            self.current = None
        self.depth -= 1


@dataclass(frozen=True)
class _Reference:
    """``item`` of ``owner`` (e.g. ``nd #2`` of ``way 10``) refers to the ``kind`` with id ``ref``,
    not seen yet when it was read."""

    owner: str
    item: str
    kind: str
    ref: int


class _Scan:
    """What one pass over the map has seen: the ids of each kind (deleted elements apart), the
    references to ids not seen yet, and the problems (:attr:`count` of them, the first
    :data:`MAX_SHOWN` worded)."""

    def __init__(self) -> None:
        self.ids: dict[str, set[int]] = {kind: set() for kind in KINDS}
        self.deleted: dict[str, set[int]] = {kind: set() for kind in KINDS}
        self.seen = dict.fromkeys(KINDS, 0)
        self.pending: list[_Reference] = []
        self.areas: set[int] = set()
        self.bounds: list[_Reference] = []
        self.problems: list[str] = []
        self.count = 0

    def problem(self, text: str) -> None:
        """Count a problem; its text is kept if fewer than :data:`MAX_SHOWN` are."""
        self.count += 1
        if len(self.problems) < MAX_SHOWN:
            self.problems.append(text)

    def element(self, elem: _Element) -> None:
        """Check a node, way or relation: its id (recorded for the references), then its content
        by kind; a deleted one is skipped, as lanelet2 skips it, but its id is noted."""
        kind = elem.kind
        self.seen[kind] += 1
        ident = _integer(elem.attrib.get("id"))
        if elem.attrib.get("action") == "delete":
            if isinstance(ident, int):
                self.deleted[kind].add(ident)
            return
        if kind == "node":
            self.node(elem, self.register(kind, elem, ident))
        elif kind == "way":
            self.way(elem, self.register(kind, elem, ident))
            if isinstance(ident, int) and _tags(elem.tags).get("area") in AREA_TRUE:
                self.areas.add(ident)
        else:
            relation_type = _tags(elem.tags).get("type")
            self.relation(elem, self.register(kind, elem, ident, relation_type), relation_type)

    def register(self, kind: str, elem: _Element, ident: int | str, relation_type: str | None = None) -> str:
        """Record the element's id and return its name for messages: ``way 10``, ``relation 100
        (lanelet)``, or ``node #3 in the file`` when the id is missing or invalid (a problem)."""
        if isinstance(ident, str):
            name = f"{kind} #{self.seen[kind]} in the file"
            self.problem(f"{name}: {_attribute_problem('id', elem.attrib.get('id'), ident)}")
            return name
        name = f"{kind} {ident}" + ("" if relation_type is None else f" ({relation_type[:40]})")
        if ident in self.ids[kind]:
            self.problem(f"{name}: duplicate id: an earlier {kind} has id {ident}")
        self.ids[kind].add(ident)
        return name

    def node(self, elem: _Element, name: str) -> None:
        """A node's ``lat``, ``lon`` and ``ele`` (see :func:`_node_problems`)."""
        for text in _node_problems(elem):
            self.problem(f"{name}: {text}")

    def way(self, elem: _Element, name: str) -> None:
        """A way's node references: at least 2, each to a node of the map."""
        nds = elem.nds
        if len(nds) < 2:
            self.problem(f"{name}: has {_count(len(nds), 'node reference')} (<nd>); a way needs at least 2")
        for i, nd in enumerate(nds, 1):
            self.refer(name, f"nd #{i}", "node", nd.get("ref"))

    def relation(self, elem: _Element, name: str, relation_type: str | None) -> None:
        """A relation's members (type and reference) and, for a lanelet, its bounds (their number
        and type here, whether they are areas in :meth:`resolve_pending`)."""
        roles: dict[str, list[str]] = {}
        lanelet = relation_type == "lanelet"
        for i, member in enumerate(elem.members, 1):
            role, kind = member.get("role", ""), member.get("type")
            item = f"member #{i} (role {_shown(role)})"
            roles.setdefault(role, []).append(kind or "")
            if kind in KINDS:
                target = self.refer(name, item, kind, member.get("ref"))
                if lanelet and kind == "way" and role in LANELET_ROLES and target is not None:
                    self.bounds.append(_Reference(name, item, kind, target))
            elif kind is None:
                self.problem(f"{name}: {item}: no 'type' attribute (node, way or relation)")
            else:
                self.problem(f"{name}: {item}: type {_shown(kind)} is not node, way or relation")
        if lanelet:
            for text in _lanelet_problems(roles):
                self.problem(f"{name}: {text}")

    def refer(self, owner: str, item: str, kind: str, ref: str | None) -> int | None:
        """Check a reference's ``ref`` attribute and return the id it refers to (``None``: a
        problem); one to an id not seen yet is kept for :meth:`resolve_pending` (elements may come
        in any order)."""
        target = _integer(ref)
        if isinstance(target, str):
            self.problem(f"{owner}: {item}: {_attribute_problem('ref', ref, target)}")
            return None
        if target not in self.ids[kind]:
            self.pending.append(_Reference(owner, item, kind, target))
        return target

    def resolve_pending(self) -> None:
        """After the whole file: a problem for each kept reference whose target never came, and
        for each lanelet bound that is an area."""
        for r in self.pending:
            if r.ref not in self.ids[r.kind]:
                why = "is deleted (action='delete')" if r.ref in self.deleted[r.kind] else "is not in the map"
                self.problem(f"{r.owner}: {r.item} refers to {r.kind} {r.ref}, which {why}")
        for r in self.bounds:
            if r.ref in self.areas:
                self.problem(
                    f"{r.owner}: {r.item} refers to way {r.ref}, which is tagged as an area (area=yes, "
                    "true or 1): lanelet2 reads it as a polygon, not as a bound"
                )
        self.pending.clear()
        self.bounds.clear()

    def message(self, path: Path) -> str:
        """The error message: path, first problem, and the count and a few of the others."""
        text = f"{path}: {self.problems[0]}"
        if self.count > 1:
            quoted = "; ".join(self.problems[1:])
            more = "; ..." if self.count > len(self.problems) else ""
            text += f" (and {_count(self.count - 1, 'more problem')}: {quoted}{more})"
        return text


def _node_problems(elem: _Element) -> Iterator[str]:
    """What is wrong with a node's coordinates: ``lat`` and ``lon`` missing, not finite decimal
    numbers or out of range (±90°, ±180°), an ``ele`` tag that is not a finite decimal number."""
    for key, limit in (("lat", 90.0), ("lon", 180.0)):
        text = elem.attrib.get(key)
        value = _finite(text)
        if isinstance(value, str):
            local = text is None and any(t.get("k") in ("local_x", "local_y") for t in elem.tags)
            hint = " (lanelet2 projects lat/lon; it does not read the local_x/local_y tags)" if local else ""
            yield _attribute_problem(key, text, value) + hint
        elif abs(value) > limit:
            yield f"{key} {_shown(str(text))} is out of range (|{key}| ≤ {limit:g}°)"
    for tag in elem.tags:
        ele = tag.get("v", "")
        if tag.get("k") == "ele" and isinstance(problem := _finite(ele), str):
            yield f"tag ele={_shown(ele)} is {problem}"


def _lanelet_problems(roles: dict[str, list[str]]) -> Iterator[str]:
    """What is wrong with a lanelet's bounds, given the member types under each role: not exactly
    one ``left`` and one ``right`` member, more than one ``centerline``, or a node or relation
    among them (a member of another type is a problem of its own)."""
    for role, (fewest, most) in LANELET_ROLES.items():
        kinds = roles.get(role, [])
        if not fewest <= len(kinds) <= most:
            need = "exactly one 'left' and one 'right'" if most == fewest else f"at most one {role!r}"
            yield f"has {_count(len(kinds), repr(role) + ' member')}; a lanelet needs {need} way member"
        elif kinds and kinds[0] in ("node", "relation"):
            yield f"its {role!r} member is a {kinds[0]}, not a way"


def _tags(tags: list[dict[str, str]]) -> dict[str, str]:
    """An element's ``<tag k v>`` children as a dict; of repeated keys the last counts, as in lanelet2."""
    return {tag.get("k", ""): tag.get("v", "") for tag in tags}


def _integer(text: str | None) -> int | str:
    """``text`` as a 64-bit integer id (ASCII digits, a sign, surrounding blanks), or the problem
    with it (``missing``, ``not an integer``, ``outside the 64-bit range``)."""
    if text is None:
        return "missing"
    try:
        value = int(text) if text.isascii() and "_" not in text else None
    except ValueError:
        value = None
    if value is None:
        return "not an integer"
    return value if -_INT64 <= value < _INT64 else "outside the 64-bit range"


def _finite(text: str | None) -> float | str:
    """``text`` as a finite decimal number (ASCII, surrounding blanks allowed), or the problem with
    it (``missing``, ``not a number``, ``not finite``)."""
    if text is None:
        return "missing"
    try:
        value = float(text) if text.isascii() and "_" not in text else None
    except ValueError:
        value = None
    if value is None:
        return "not a number"
    return value if math.isfinite(value) else "not finite"


def _attribute_problem(key: str, text: str | None, problem: str) -> str:
    """``no 'lat' attribute``, or ``lat 'abc' is not a number``."""
    return f"no {key!r} attribute" if text is None else f"{key} {_shown(text)} is {problem}"


def _count(n: int, noun: str) -> str:
    """``no 'left' member``, ``1 node reference``, ``2 more problems``."""
    return f"{n or 'no'} {noun}{'' if n <= 1 else 's'}"


def _shown(text: str) -> str:
    """``text`` quoted for a message, cut to 40 characters."""
    return repr(text if len(text) <= 40 else text[:37] + "...")
