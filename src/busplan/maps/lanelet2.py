"""Lanelet2 maps → busplan scenarios: load, route a bus, cut the window, label it, write the document.

    >>> from busplan.maps.lanelet2 import Lanelet2Map
    >>> m = Lanelet2Map.load("tests/data/maps/lanelet2_mapping_example.osm")   # origin (49.0, 8.4)
    >>> route = m.route_between(43694, 45358)          # or m.route_along([43694, 43685, ...])
    >>> doc = m.scenario_document(route)                # the TOML structure, checked by busplan
    >>> scenario = busplan.world.scenario.scenario_from_dict(doc)

Steps (docs/maps.md):

1. check the OSM file (:func:`busplan.maps.osm_check.check_osm_map`: lanelet2 crashes or hangs on
   dangling references, missing bounds or bad coordinates), then load it with lanelet2's
   ``UtmProjector(Origin(lat, lon))`` (:meth:`Lanelet2Map.load`);
2. route with a routing graph built for the German traffic rules of a ``VehicleBus`` (``Vehicle`` on
   lanelet2 builds without it, said in :attr:`Lanelet2Map.notes`): between two lanelets
   (:meth:`~Lanelet2Map.route_between`, no lane changes) or along given ids
   (:meth:`~Lanelet2Map.route_along`, each one a successor of the one before);
3. cut the window: lanelets, lines and areas within the route's bounding box + ``window_margin``
   (:meth:`~Lanelet2Map.window`), the route's lanelets plus ``context_length`` before and after
   (plus, optionally, the lanelets beside them) as drivable;
4. label it (:func:`busplan.maps.labelling.label_map`) and join the centrelines into the reference
   (:func:`busplan.maps.reference.reference_points`);
5. assemble the scenario document and validate it with :func:`busplan.world.scenario.scenario_from_dict`.

The lanelet2 library is imported only when a map is loaded; without it, :class:`MissingDependencyError`
says how to install it.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from busplan.core.errors import GeometryError, InputFileError, ScenarioError
from busplan.core.geometry import ReferencePath
from busplan.core.input_files import regular_file
from busplan.core.vehicle import Bus
from busplan.maps.errors import INSTALL_HINT, MapError, MissingDependencyError
from busplan.maps.labelling import (
    ROAD_SUBTYPES,
    MapArea,
    MapLanelet,
    MapLine,
    MapWindow,
    label_map,
    pieces_for,
)
from busplan.maps.osm_check import check_osm_map
from busplan.maps.reference import FloatArray, arc_length, reference_points
from busplan.maps.settings import DEFAULT_ORIGIN, ImportSettings
from busplan.maps.span import cut_to_span
from busplan.world.scenario import Label, Scenario, scenario_from_dict

#: The vehicle preset written into imported scenarios.
PRESET = "citybus-12m"


def require_lanelet2() -> Any:
    """The ``lanelet2`` module, or :class:`MissingDependencyError` with the install command."""
    try:
        import lanelet2
        import lanelet2.core
        import lanelet2.io
        import lanelet2.projection
        import lanelet2.routing
        import lanelet2.traffic_rules
    except ImportError as exc:
        raise MissingDependencyError(
            f"reading Lanelet2 maps needs the lanelet2 package ({exc}); {INSTALL_HINT}"
        ) from None
    return lanelet2


def points_xy(points: Iterable[Any]) -> FloatArray:
    """Lanelet2 points → an N×2 array [m]."""
    return np.array([(p.x, p.y) for p in points], dtype=float).reshape(-1, 2)


def _tag(attributes: Any, key: str) -> str | None:
    return str(attributes[key]) if key in attributes else None


def _signed(ll: Any) -> str:
    """A lanelet id, prefixed with ``-`` when driven against its drawn direction (a two-way lanelet)."""
    return f"-{ll.id}" if ll.inverted() else str(ll.id)


@dataclass(frozen=True)
class Route:
    """Lanelets in driving order (lanelet2 ``ConstLanelet``; a two-way lanelet may be inverted)."""

    lanelets: tuple[Any, ...]

    @property
    def ids(self) -> tuple[int, ...]:
        """The lanelet ids in driving order, unsigned (:meth:`label` marks the inverted ones)."""
        return tuple(int(ll.id) for ll in self.lanelets)

    def label(self) -> str:
        """The ids joined by commas, e.g. ``43694,43685,45326`` (``-id``: driven against the drawing)."""
        return ",".join(_signed(ll) for ll in self.lanelets)

    def centrelines(self) -> list[FloatArray]:
        """The centreline of each lanelet as an n×2 array [m], in driving order."""
        return [points_xy(ll.centerline) for ll in self.lanelets]


class Lanelet2Map:
    """A Lanelet2 map loaded for bus routing. Build it with :meth:`load`."""

    def __init__(
        self, path: Path, origin: tuple[float, float], lmap: Any, rules: Any, graph: Any, notes: list[str]
    ):
        self.path = path
        self.origin = origin
        self.map = lmap
        self.rules = rules
        self.graph = graph
        self.notes = notes

    # ------------------------------------------------------------------ loading
    @classmethod
    def load(cls, path: str | os.PathLike[str], origin: tuple[float, float] = DEFAULT_ORIGIN) -> Lanelet2Map:
        """Read an OSM map, projected with ``UtmProjector(Origin(lat, lon))``, and build its bus
        routing graph. The file reaches lanelet2 only once :func:`~busplan.maps.osm_check.check_osm_map`
        has passed it (see :func:`_read_map`). Raises :class:`InputFileError` (missing file),
        :class:`MapError` (malformed OSM XML, naming the element; a node the projection drops; not a
        Lanelet2 map; no lanelets), :class:`MissingDependencyError` (no lanelet2)."""
        p = regular_file(path, "a map file")
        if not os.access(p, os.R_OK):
            raise InputFileError(f"{p}: permission denied (cannot read the file)")
        ImportSettings(origin=origin)  # validates the origin
        ll2 = require_lanelet2()
        lmap, warnings = _read_map(ll2, p, origin)
        if len(lmap.laneletLayer) == 0:
            raise MapError(f"{p}: the map has no lanelets" + (f" ({warnings[0]})" if warnings else ""))
        notes = [f"{len(warnings)} parser warning(s), e.g. {warnings[0]}"] if warnings else []
        tr = ll2.traffic_rules
        participant = getattr(tr.Participants, "VehicleBus", None)
        if participant is None:
            participant = tr.Participants.Vehicle
            notes.append(
                "this lanelet2 build has no Participants.VehicleBus; routing with Participants.Vehicle"
            )
        rules = tr.create(tr.Locations.Germany, participant)
        graph = ll2.routing.RoutingGraph(lmap, rules)
        return cls(p, origin, lmap, rules, graph, notes)

    # ------------------------------------------------------------------ routing
    def lanelet(self, lanelet_id: int) -> Any:
        """The lanelet with this id, passable by a bus, or :class:`MapError`."""
        if not self.map.laneletLayer.exists(lanelet_id):
            raise MapError(f"{self.path}: no lanelet with id {lanelet_id}")
        ll = self.map.laneletLayer[lanelet_id]
        if not (self.rules.canPass(ll) or self.rules.canPass(ll.invert())):
            raise MapError(
                f"{self.path}: lanelet {lanelet_id} ({_tag(ll.attributes, 'subtype')}) is not passable "
                "by a bus"
            )
        return ll

    def _orientations(self, signed_id: int) -> list[Any]:
        """The lanelet ``|signed_id|`` in the directions a bus may drive it (drawn direction first);
        a negative id asks for the direction against the drawing only."""
        ll = self.lanelet(abs(signed_id))
        options = [ll.invert()] if signed_id < 0 else [ll, ll.invert()]
        out = [x for x in options if self.rules.canPass(x)]
        if not out:
            raise MapError(f"{self.path}: a bus may not drive lanelet {abs(signed_id)} against its direction")
        return out

    def route_along(self, ids: Sequence[int]) -> Route:
        """The route through these lanelets, each a successor of the one before (no lane changes).
        Two-way lanelets are oriented to connect (a negative id: against the drawn direction);
        :class:`MapError` names the first gap."""
        if not ids:
            raise MapError("a route needs at least one lanelet id")
        chains: list[list[Any]] = [[o] for o in self._orientations(ids[0])]
        for k in range(1, len(ids)):
            options = self._orientations(ids[k])
            grown = []
            for chain in chains:
                nxt = {(f.id, f.inverted()) for f in self.graph.following(chain[-1], False)}
                grown += [[*chain, o] for o in options if (o.id, o.inverted()) in nxt]
            if not grown:
                succ = sorted({_signed(f) for c in chains for f in self.graph.following(c[-1], False)})
                raise MapError(
                    f"{self.path}: the route is not connected: lanelet {ids[k]} does not follow lanelet "
                    f"{ids[k - 1]} (position {k + 1} of {len(ids)}); the bus can continue from "
                    f"{ids[k - 1]} to: {', '.join(succ) if succ else 'nowhere (a dead end)'}"
                )
            chains = grown
        return Route(tuple(chains[0]))

    def route_between(self, from_id: int, to_id: int) -> Route:
        """The shortest bus route from one lanelet to another without lane changes, or :class:`MapError`."""
        best: Any = None
        for a in self._orientations(from_id):
            for b in self._orientations(to_id):
                path = self.graph.shortestPath(a, b, 0, False)
                if path is not None and (best is None or _path_length(path) < _path_length(best)):
                    best = path
        if best is None:
            raise MapError(
                f"{self.path}: no route for a bus from lanelet {from_id} to lanelet {to_id} without lane "
                "changes (check the driving directions, or give the ids with --route)"
            )
        return Route(tuple(best))

    # ------------------------------------------------------------------ the window
    def _context(self, route: Route, length: float) -> tuple[list[Any], list[Any]]:
        """Lanelets before the route's first and after its last, up to ``length`` [m] deep."""
        on_route = {ll.id for ll in route.lanelets}

        def walk(start: Any, step: Any) -> list[Any]:
            out: list[Any] = []
            frontier = [(start, 0.0)]
            while frontier:
                ll, depth = frontier.pop()
                if depth >= length:
                    continue
                for nxt in step(ll, False):
                    if nxt.id in on_route or any(nxt.id == o.id for o in out):
                        continue
                    out.append(nxt)
                    frontier.append((nxt, depth + lanelet_length(nxt)))
            return out

        return walk(route.lanelets[0], self.graph.previous), walk(route.lanelets[-1], self.graph.following)

    def beside(self, lanelet: Any) -> list[Any]:
        """The lanelets beside ``lanelet`` in the same direction, with or without a lane change
        allowed (lanelet2's left/right and adjacentLeft/adjacentRight relations, repeated)."""
        g = self.graph
        out: list[Any] = []
        frontier = [lanelet]
        while frontier:
            ll = frontier.pop()
            for step in (g.left, g.right, g.adjacentLeft, g.adjacentRight):
                other = step(ll)
                if other is not None and other.id != lanelet.id and all(other.id != o.id for o in out):
                    out.append(other)
                    frontier.append(other)
        return out

    def window(self, route: Route, settings: ImportSettings | None = None) -> MapWindow:
        """The map around ``route`` as plain data (see :class:`~busplan.maps.labelling.MapWindow`)."""
        cfg = settings or ImportSettings(origin=self.origin)
        ll2 = require_lanelet2()
        before, after = self._context(route, cfg.context_length)
        drivable: list[tuple[Any, str]] = [(ll, "route") for ll in route.lanelets]
        drivable += [(ll, "before the route") for ll in before] + [(ll, "after the route") for ll in after]
        if cfg.adjacent:
            seen = {ll.id for ll, _ in drivable}
            for ll in list(route.lanelets):
                for other in self.beside(ll):
                    if other.id not in seen:
                        drivable.append((other, "beside the route"))
                        seen.add(other.id)
        near = shapely.union_all([_lanelet_data(ll).polygon() for ll in route.lanelets])
        near = near.buffer(cfg.context_length + 1e-6)
        data = [(_lanelet_data(ll, None if role == "route" else near), role) for ll, role in drivable]
        x0, y0, x1, y1 = shapely.union_all([d.polygon() for d, _ in data]).bounds
        lo = np.array([x0, y0]) - cfg.window_margin
        hi = np.array([x1, y1]) + cfg.window_margin
        box = ll2.core.BoundingBox2d(ll2.core.BasicPoint2d(*lo), ll2.core.BasicPoint2d(*hi))
        road = [
            _lanelet_data(ll).polygon()
            for ll in self.map.laneletLayer.search(box)
            if _tag(ll.attributes, "subtype") in ROAD_SUBTYPES
        ]
        lines = [
            MapLine(int(ls.id), _tag(ls.attributes, "type"), _tag(ls.attributes, "subtype"), points_xy(ls))
            for ls in self.map.lineStringLayer.search(box)
        ]
        areas = []
        for ar in self.map.areaLayer.search(box):
            poly = Polygon(points_xy(ar.outerBoundPolygon()), [points_xy(h) for h in ar.innerBoundPolygons()])
            areas.append(MapArea(int(ar.id), _tag(ar.attributes, "subtype"), poly))
        notes = [] if before else [f"lanelet {route.lanelets[0].id} has no predecessor in the map"]
        return MapWindow(
            drivable=data,
            road=road,
            lines=lines,
            areas=areas,
            bounds=(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])),
            notes=notes,
        )

    # ------------------------------------------------------------------ the scenario
    def scenario_document(
        self, route: Route, settings: ImportSettings | None = None, *, name: str | None = None
    ) -> dict[str, Any]:
        """The scenario document (the structure of the TOML file) for a bus driving ``route``.

        Raises :class:`MapError` if the result is not a valid scenario (the message says why)."""
        return self.build(route, settings, name=name)[0]

    def build(
        self, route: Route, settings: ImportSettings | None = None, *, name: str | None = None
    ) -> tuple[dict[str, Any], Scenario, MapWindow]:
        """(document, validated scenario, window) for ``route``; see :meth:`scenario_document`."""
        cfg = settings or ImportSettings(origin=self.origin)
        window = self.window(route, cfg)
        pieces = label_map(window, cfg)
        points, sigma = reference_points(
            route.centrelines(),
            step=cfg.reference_step,
            sigma=cfg.smoothing,
            max_curvature=cfg.max_reference_curvature,
        )
        try:
            path = ReferencePath.from_points(points)
        except GeometryError as exc:
            raise MapError(f"{self.path}: route {route.label()}: the joined centrelines: {exc}") from None
        obstacles = shapely.union_all([p.geometry for p in pieces if p.label is Label.OBSTACLE])
        drivable = shapely.union_all([p.geometry for p in pieces if p.label is Label.DRIVABLE])
        allowed = shapely.union_all([drivable, *(p.geometry for p in pieces if p.label is Label.SWEEPABLE)])
        drivable, allowed = drivable.difference(obstacles), allowed.difference(obstacles)
        shapely.prepare(drivable)
        shapely.prepare(allowed)
        bus = Bus.preset(PRESET)
        try:
            cut, s0, s1 = cut_to_span(path, bus, allowed, drivable, cfg.reference_step)
        except MapError as exc:
            raise MapError(f"{self.path}: route {route.label()}: {exc}") from None
        if cut is not None:
            points = cut
            window.notes.append(
                f"the bus fits from {s0:.1f} m into the route's centreline to {path.length - s1:.1f} m "
                "before its end: the reference is cut to that"
            )
        regions = [
            {"label": label.value, "name": piece_name, "polygon": ring.tolist()}
            for label, piece_name, ring in pieces_for(pieces)
        ]
        title = name or f"lanelet2-{route.lanelets[0].id}-{route.lanelets[-1].id}"
        curbs = (
            "all curbs counted as high"
            if cfg.low_curbs_as_high
            else f"curbstone without subtype counted as {cfg.curb_without_subtype}, "
            f"low-curb strip {cfg.low_curb_strip:g} m"
        )
        doc: dict[str, Any] = {
            "name": title,
            "description": (
                f"Imported from {self.path.name} (origin {self.origin[0]:g}, {self.origin[1]:g}): bus route "
                f"along lanelets {route.label()}{' and the lanes beside it' * cfg.adjacent}; "
                f"{len(regions)} regions from the map ({curbs}; smoothing {sigma:g} m)."
            ),
            "vehicle": {"preset": PRESET},
            "reference": {"points": np.round(points, 3).tolist()},
            "regions": regions,
        }
        try:
            scenario = scenario_from_dict(doc, file=f"{self.path} route {route.label()}", default_name=title)
        except ScenarioError as exc:
            raise MapError(f"the imported scenario is not valid: {exc}") from None
        return doc, scenario, window


# ---------------------------------------------------------------------- helpers
def _read_map(ll2: Any, path: Path, origin: tuple[float, float]) -> tuple[Any, list[str]]:
    """The lanelet2 map read from ``path`` with ``UtmProjector(Origin(*origin))``, and lanelet2's
    parser warnings without its header line. Guarantees: lanelet2 sees the file only after
    :func:`check_osm_map` passed it, and every node of the file is a point of the map (see
    :func:`_check_projected`); :class:`MapError` otherwise."""
    node_ids = check_osm_map(path)
    projector = ll2.projection.UtmProjector(ll2.io.Origin(origin[0], origin[1]))
    try:
        lmap, errors = ll2.io.loadRobust(str(path), projector)
    except RuntimeError as exc:
        raise MapError(f"{path}: not a readable Lanelet2 OSM map: {exc}") from None
    lines = [str(e).strip() for e in errors]
    warnings = [w.removeprefix("- ") for w in lines if w and not (w.startswith("Errors") and w.endswith(":"))]
    _check_projected(path, origin, lmap, node_ids, warnings)
    return lmap, warnings


def _check_projected(
    path: Path, origin: tuple[float, float], lmap: Any, node_ids: set[int], warnings: list[str]
) -> None:
    """Return only if each of ``node_ids`` is a point of ``lmap``. lanelet2 drops a node its UTM
    projector cannot project (too far from the origin's zone) and builds the ways through it with a
    dummy point instead; :class:`MapError` names the first such node, with lanelet2's reason."""
    if len(lmap.pointLayer) >= len(node_ids):
        return
    dropped = sorted(i for i in node_ids if not lmap.pointLayer.exists(i))
    if not dropped:
        return
    first = dropped[0]
    prefix = f"Error parsing primitive {first}: "
    reason = next((w.removeprefix(prefix) for w in warnings if w.startswith(prefix)), "dropped by lanelet2")
    count = "" if len(dropped) == 1 else f"; {len(dropped)} such nodes in all"
    raise MapError(
        f"{path}: node {first} cannot be projected from the origin {origin[0]:g}, {origin[1]:g} "
        f"({reason}){count}; give an origin near the map (--origin LAT,LON)"
    )


def _lanelet_data(ll: Any, clip: BaseGeometry | None = None) -> MapLanelet:
    return MapLanelet(
        id=int(ll.id),
        subtype=_tag(ll.attributes, "subtype"),
        left=points_xy(ll.leftBound),
        right=points_xy(ll.rightBound),
        inverted=bool(ll.inverted()),
        clip=clip,
    )


def lanelet_length(ll: Any) -> float:
    """Length of a lanelet's centreline [m]."""
    return float(arc_length(points_xy(ll.centerline))[-1])


def _path_length(path: Iterable[Any]) -> float:
    return sum(lanelet_length(ll) for ll in path)


def parse_ids(text: str) -> list[int]:
    """``"45324,45328,-45302"`` → [45324, 45328, -45302] (a minus sign: against the drawn direction);
    :class:`MapError` for anything else."""
    ids = []
    for part in text.split(","):
        item = part.strip()
        if not item.lstrip("-").isdigit() or item.count("-") > 1 or item.strip("-") == "0":
            raise MapError(f"lanelet ids must be integers separated by commas, got {item!r} in {text!r}")
        if abs(int(item)) >= 2**63:
            raise MapError(f"lanelet id {item} does not fit in 64 bits (no map has such an id), in {text!r}")
        ids.append(int(item))
    return ids


def parse_origin(text: str) -> tuple[float, float]:
    """``"49.0,8.4"`` → (49.0, 8.4): latitude, longitude [deg]."""
    parts = text.split(",")
    try:
        lat, lon = (float(p) for p in parts)
    except ValueError:
        raise MapError(f"--origin expects LAT,LON in degrees, e.g. 49.0,8.4; got {text!r}") from None
    return ImportSettings(origin=(lat, lon)).origin
