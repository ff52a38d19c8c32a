"""Labelled space: where the body and the wheels of the bus may be, from a scenario's polygons.

Semantics (docs/design.md §3, docs/scenario-format.md): space covered by no region is obstacle; where
an obstacle overlaps drivable or sweepable space, obstacle wins; drivable wins over sweepable.

:func:`labelled_space` is the labelling of the Cartesian judge and of the scenario checks: the union
of each label's polygons, formed first, then closed (dilated and eroded by :data:`SEAM`), then the
obstacles subtracted. The planner labels space its own way (:mod:`busplan.planning.space`), so that
a fault in one labelling is not repeated by the judge of its plans.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cached_property

import shapely
from shapely.geometry.base import BaseGeometry

from busplan.world.labels import Label, Region


@dataclass(frozen=True, eq=False)
class LabelledSpace:
    """allowed: where the body may be (drivable ∪ sweepable, minus obstacles);
    drivable: where the wheels may be (drivable minus obstacles);
    sweepable: allowed minus drivable (where only the overhangs may go);
    obstacles: the union of obstacle polygons (unlabelled space is also obstacle).

    ``sweepable`` and ``obstacles`` are computed on first use (the corridors need neither). Two
    labellings make one: the judge's and the scenario checks' (:func:`labelled_space`), and the
    planner's (:func:`busplan.planning.space.label_space`), computed apart on purpose."""

    allowed: BaseGeometry
    drivable: BaseGeometry
    obstacle_union: BaseGeometry = field(repr=False)  # the obstacle polygons
    swept_as_obstacle: BaseGeometry | None = field(default=None, repr=False)  # sweepable union, if obstacle

    @cached_property
    def sweepable(self) -> BaseGeometry:
        """allowed − drivable; empty under the binary labelling (``swept_as_obstacle`` given)."""
        if self.swept_as_obstacle is not None:
            return shapely.Polygon()
        return self.allowed.difference(self.drivable)

    @cached_property
    def obstacles(self) -> BaseGeometry:
        """The obstacle polygons' union; under the binary labelling with the sweepable union outside
        the drivable space added."""
        if self.swept_as_obstacle is None:
            return self.obstacle_union
        return self.obstacle_union.union(self.swept_as_obstacle.difference(self.drivable))


#: Seams narrower than 2·SEAM [m] between touching drivable/sweepable polygons are closed. Regions
#: drawn edge to edge (e.g. a lane band beside a curb band, sampled at different stations) leave
#: slivers and pin-holes of unlabelled space along their shared edge; by the letter of the semantics
#: those would be obstacles. Obstacle polygons are subtracted afterwards and never changed.
SEAM = 1e-3


def closed_union(polygons: Iterable[BaseGeometry]) -> BaseGeometry:
    """(⋃P ⊕ D) ⊖ B: the union of ``polygons`` formed first, then dilated by the disc D of radius
    :data:`SEAM` and eroded by SEAM with mitred joins (corners stay sharp): gaps narrower than 2·SEAM
    close, wider ones stay."""
    union = shapely.union_all(list(polygons))
    if union.is_empty:
        return shapely.Polygon()
    return union.buffer(SEAM).buffer(-SEAM, join_style="mitre")


def labelled_space(regions: Iterable[Region], *, sweepable_is_obstacle: bool = False) -> LabelledSpace:
    """The labelled space of ``regions``: allowed = closed(drivable ∪ sweepable) − obstacles,
    drivable = closed(drivable) − obstacles. With ``sweepable_is_obstacle`` the sweepable regions
    count as obstacles (allowed = drivable): the binary labelling the paper argues against."""
    regions = list(regions)

    def polygons(*labels: Label) -> list[BaseGeometry]:
        return [r.polygon for r in regions if r.label in labels]

    obstacles = shapely.union_all(polygons(Label.OBSTACLE))
    drivable = closed_union(polygons(Label.DRIVABLE)).difference(obstacles)
    free = (Label.DRIVABLE,) if sweepable_is_obstacle else (Label.DRIVABLE, Label.SWEEPABLE)
    allowed = closed_union(polygons(*free)).difference(obstacles)
    for g in (allowed, drivable):
        shapely.prepare(g)
    swept = shapely.union_all(polygons(Label.SWEEPABLE)) if sweepable_is_obstacle else None
    return LabelledSpace(allowed, drivable, obstacles, swept)
