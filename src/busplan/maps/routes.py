"""Candidate bus routes that turn through intersections, found on a Lanelet2 routing graph.

The search (``busplan routes``) walks the bus routing graph's following relations (no lane changes)
from every lanelet the bus may drive, in both directions of two-way lanelets, and keeps chains that

- hold 2 to ``max_lanelets`` lanelets and pass at least one lanelet that crosses others (lanelet2's
  ``conflicting``: the lanelet lies in an intersection),
- are at least ``min_length`` [m] long and turn by at least ``min_turn`` [deg] (the total heading
  change of the smoothed reference, left positive),
- start straight: their first ``straight_start`` [m] turn by less than ``STRAIGHT_START_TURN``, so
  that the bus can start aligned with its lane,
- are minimal: dropping the first or the last lanelet would break one of the above;

then extends each by the straightest successors for at least ``lead_out`` [m], so that the bus
completes the turn before its front bumper reaches the end, and drops loops turning more than
``max_turn``. Whether the bus then fits is for the importer and the planner to say.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from busplan.maps.errors import MapError
from busplan.maps.lanelet2 import Lanelet2Map, Route, lanelet_length, points_xy
from busplan.maps.reference import arc_length, discrete_curvature, reference_points, turn_angle
from busplan.maps.settings import ImportSettings

#: Candidate routes turn by less than this [deg] over their first ``straight_start`` metres.
STRAIGHT_START_TURN = 15.0


@dataclass(frozen=True)
class RouteSearch:
    """What :func:`candidate_routes` looks for (module docstring).

    min_turn: least |turn| [deg] (default 60); max_turn: most |turn| [deg] (default 200, no loops).
    min_length: least route length [m] (default 30).
    straight_start: length [m] of the straight start (default 12, a bus length).
    lead_out: length [m] added after the turn (default 15).
    max_lanelets: most lanelets before the lead-out (default 8; mini-roundabout lanelets are short).
    limit: most candidates returned, or None for all (default 20).
    """

    min_turn: float = 60.0
    max_turn: float = 200.0
    min_length: float = 30.0
    straight_start: float = 12.0
    lead_out: float = 15.0
    max_lanelets: int = 8
    limit: int | None = 20

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_turn <= self.max_turn:
            raise MapError(f"need 0 ≤ min_turn ≤ max_turn [deg], got {self.min_turn:g} and {self.max_turn:g}")
        for name in ("min_length", "straight_start", "lead_out"):
            if not getattr(self, name) >= 0.0:
                raise MapError(f"{name} must be ≥ 0 m, got {getattr(self, name)!r}")
        if self.max_lanelets < 2:
            raise MapError(f"max_lanelets must be at least 2, got {self.max_lanelets}")
        if self.limit is not None and self.limit < 1:
            raise MapError(f"limit must be at least 1, got {self.limit}")


@dataclass(frozen=True)
class RouteCandidate:
    """A candidate bus route: the route, its length [m], the reference's max |curvature| [1/m], the
    signed turn (left positive) [deg], and how many of its lanelets cross others."""

    route: Route
    length: float
    max_curvature: float
    turn: float
    crossing: int


def describe(
    lmap: Lanelet2Map, route: Route, settings: ImportSettings, *, straight_start: float | None = None
) -> RouteCandidate | None:
    """Length, curvature and turn of ``route``'s smoothed reference; None if it is shorter than
    4 m or (with ``straight_start`` [m]) its start turns by more than ``STRAIGHT_START_TURN``."""
    pts, _ = reference_points(
        route.centrelines(),
        step=settings.reference_step,
        sigma=settings.smoothing,
        max_curvature=settings.max_reference_curvature,
    )
    if len(pts) < 4:
        return None
    if straight_start is not None:
        lead = pts[: max(int(straight_start / settings.reference_step) + 1, 3)]
        if abs(turn_angle(lead)) > math.radians(STRAIGHT_START_TURN):
            return None
    crossing = sum(1 for ll in route.lanelets if len(lmap.graph.conflicting(ll)) > 0)
    return RouteCandidate(
        route=route,
        length=float(arc_length(pts)[-1]),
        max_curvature=float(np.max(np.abs(discrete_curvature(pts)))),
        turn=math.degrees(turn_angle(pts)),
        crossing=crossing,
    )


def extend(lmap: Lanelet2Map, route: Route, length: float) -> Route:
    """``route`` followed by successors (the straightest at each branch) for at least ``length`` [m]."""
    chain = list(route.lanelets)
    added = 0.0
    while added < length:
        end = points_xy(chain[-1].centerline)
        heading = math.atan2(*(end[-1] - end[-2])[::-1])
        options = [f for f in lmap.graph.following(chain[-1], False) if all(f.id != ll.id for ll in chain)]
        if not options:
            break

        def bend(ll: Any, heading: float = heading) -> float:
            c = points_xy(ll.centerline)
            return abs(math.remainder(math.atan2(*(c[-1] - c[0])[::-1]) - heading, math.tau))

        nxt = min(options, key=bend)
        chain.append(nxt)
        added += lanelet_length(nxt)
    return Route(tuple(chain))


def candidate_routes(
    lmap: Lanelet2Map, search: RouteSearch | None = None, settings: ImportSettings | None = None
) -> list[RouteCandidate]:
    """The candidate routes of ``lmap`` (module docstring), sorted by |turn| then length."""
    cfg = search or RouteSearch()
    imp = settings or ImportSettings(origin=lmap.origin)
    qualifying = _Qualifier(lmap, cfg, imp)
    found = _minimal_candidates(lmap, qualifying, cfg.max_lanelets)
    return _lead_out(lmap, found, cfg, imp)


class _Qualifier:
    """Which lanelet chains qualify as candidates (intersection, length and turn rules); call it with a
    chain. Lanelet lengths [m] and the candidates, by route label, are computed once and cached."""

    def __init__(self, lmap: Lanelet2Map, cfg: RouteSearch, imp: ImportSettings) -> None:
        self.lmap, self.cfg, self.imp = lmap, cfg, imp
        self.crossing = {int(ll.id): len(lmap.graph.conflicting(ll)) > 0 for ll in lmap.map.laneletLayer}
        self.lengths: dict[tuple[int, bool], float] = {}
        self.cache: dict[str, RouteCandidate | None] = {}

    def __call__(self, chain: Sequence[Any]) -> RouteCandidate | None:
        """The candidate of ``chain`` if it meets the intersection, length and turn rules, else None."""
        cfg, lengths, cache = self.cfg, self.lengths, self.cache
        if len(chain) < 2 or not any(self.crossing[int(ll.id)] for ll in chain):
            return None
        keys = [(int(ll.id), bool(ll.inverted())) for ll in chain]
        for key, ll in zip(keys, chain, strict=True):
            if key not in lengths:
                lengths[key] = lanelet_length(ll)
        if sum(lengths[k] for k in keys) < cfg.min_length:
            return None
        route = Route(tuple(chain))
        label = route.label()
        if label not in cache:
            cand = describe(self.lmap, route, self.imp, straight_start=cfg.straight_start)
            ok = cand is not None and cand.length >= cfg.min_length and abs(cand.turn) >= cfg.min_turn
            cache[label] = cand if ok else None
        return cache[label]


def _minimal_candidates(
    lmap: Lanelet2Map, qualifying: _Qualifier, max_lanelets: int
) -> dict[str, RouteCandidate]:
    """The minimal qualifying chains, by route label (first found kept): a depth-first walk of the
    following relations from every passable lanelet in both directions, of chains of at most
    ``max_lanelets`` distinct lanelets, that stops at the first qualifying chain of each branch and
    keeps it if neither it without its first nor without its last lanelet qualifies."""
    found: dict[str, RouteCandidate] = {}
    starts = [x for ll in lmap.map.laneletLayer for x in (ll, ll.invert()) if lmap.rules.canPass(x)]
    for start in starts:
        stack: list[list[Any]] = [[start]]
        while stack:
            chain = stack.pop()
            cand = qualifying(chain)
            if cand is not None:  # recorded if minimal; a longer chain through it is not minimal
                if qualifying(chain[1:]) is None and qualifying(chain[:-1]) is None:
                    found.setdefault(cand.route.label(), cand)
                continue
            if len(chain) < max_lanelets:
                for nxt in lmap.graph.following(chain[-1], False):
                    if all(nxt.id != ll.id for ll in chain):
                        stack.append([*chain, nxt])
    return found


def _lead_out(
    lmap: Lanelet2Map, found: dict[str, RouteCandidate], cfg: RouteSearch, imp: ImportSettings
) -> list[RouteCandidate]:
    """The candidates ``found``, each extended by ``cfg.lead_out`` [m] where the longer route still
    turns enough, without those turning more than ``cfg.max_turn`` [deg], deduplicated by route label,
    sorted by |turn| (largest first) then length, and cut to ``cfg.limit``."""
    out: dict[str, RouteCandidate] = {}
    for cand in found.values():
        longer = describe(lmap, extend(lmap, cand.route, cfg.lead_out), imp)
        best = longer if longer is not None and abs(longer.turn) >= cfg.min_turn else cand
        if abs(best.turn) <= cfg.max_turn:
            out.setdefault(best.route.label(), best)
    ranked = sorted(out.values(), key=lambda c: (-abs(c.turn), c.length))
    return ranked if cfg.limit is None else ranked[: cfg.limit]
