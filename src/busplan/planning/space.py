"""The planner's labelled space: the scenario's polygons combined into the space the body and the
wheels may occupy, for the corridors (docs/design.md §3).

The same semantics as :func:`busplan.world.space.labelled_space`, computed another way: seams are
closed by dilating the collection of polygons (never forming the union first), and the labelling
can be interrupted at a deadline. The judge uses the world's labelling, never this one.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence

import shapely
from shapely.geometry.base import BaseGeometry

from busplan.core.errors import TimeLimitError
from busplan.world.labels import Label, Region
from busplan.world.scenario import Scenario
from busplan.world.space import SEAM, LabelledSpace


def _unchecked(done: str) -> None:
    """A deadline check that never stops (:func:`_closed_union` without a deadline)."""


def _closed_union(
    polygons: Sequence[BaseGeometry], check: Callable[[str], None] = _unchecked
) -> BaseGeometry:
    """The union U of ``polygons`` with its seams closed: (⋃P ⊕ D) ⊖ B, D the disc of radius SEAM
    and the erosion ⊖ B by SEAM with mitred joins (corners stay sharp).

    The disc dilation distributes over unions, U ⊕ D = ⋃(P ⊕ D), and GEOS buffers a collection as
    the union of its parts' buffers, so U is never formed on its own. (A mitred dilation would not
    distribute: a part's corner near another part's edge grows a mitre spike that fills a notch of
    U by up to 0.1 mm.) GEOS inscribes the disc's arcs by chords, 8 per quarter, so convex corners
    come back cut by ≤ SEAM·(1 − cos(π/32)) ≈ 5 µm. The result is the same as that of a union formed
    first and closed afterwards (tests/test_corridors.py compares the two routes). ``check`` is
    called after each of the two buffers (:func:`label_space`'s deadline)."""
    if not polygons:
        return shapely.Polygon()
    grown = shapely.GeometryCollection(list(polygons)).buffer(SEAM)
    check("a dilation")
    closed = grown.buffer(-SEAM, join_style="mitre")
    check("an erosion")
    return closed


def label_space(
    regions: Iterable[Region], *, sweepable_is_obstacle: bool = False, deadline: float = math.inf
) -> LabelledSpace:
    """Combine labelled polygons. With ``sweepable_is_obstacle`` the sweepable regions count as
    obstacles: the binary obstacle/free labelling the paper argues against.

    Gaps narrower than 2 mm between drivable/sweepable polygons are closed first (:data:`SEAM`).

    deadline: a ``time.perf_counter()`` value, checked before the first shapely call and after each
    one (a call cannot be interrupted, so the labelling ends at most one call past the deadline);
    past it :class:`busplan.core.errors.TimeLimitError` is raised."""
    regions = list(regions)

    def check(done: str) -> None:
        if time.perf_counter() > deadline:
            raise TimeLimitError(f"time limit reached while labelling the space ({done} done)")

    def polygons(*labels: Label) -> list[BaseGeometry]:
        return [r.polygon for r in regions if r.label in labels]

    check("nothing")
    obstacles = shapely.union_all(polygons(Label.OBSTACLE))
    check("the obstacles' union")
    drivable = _closed_union(polygons(Label.DRIVABLE), check)
    drivable = drivable.difference(obstacles)
    check("drivable space")
    sweepable = [] if sweepable_is_obstacle else polygons(Label.SWEEPABLE)
    # without sweepable polygons allowed space is drivable space: the same union, made once
    allowed = drivable
    if sweepable:
        allowed = _closed_union(polygons(Label.DRIVABLE, Label.SWEEPABLE), check).difference(obstacles)
        check("allowed space")
    for g in (allowed, drivable):
        shapely.prepare(g)
    swept = shapely.union_all(polygons(Label.SWEEPABLE)) if sweepable_is_obstacle else None
    return LabelledSpace(allowed, drivable, obstacles, swept)


def scenario_space(
    scenario: Scenario, *, sweepable_is_obstacle: bool = False, deadline: float = math.inf
) -> LabelledSpace:
    """:func:`label_space` of the scenario's regions, made on the first call for this scenario object
    and labelling and kept in its memo (a replan of the same world labels it once; an interrupted
    labelling keeps nothing)."""
    key = (label_space, sweepable_is_obstacle)
    found = scenario.memo.get(key)
    if not isinstance(found, LabelledSpace):
        found = label_space(scenario.regions, sweepable_is_obstacle=sweepable_is_obstacle, deadline=deadline)
        scenario.memo[key] = found
    return found
