"""Labelled regions → the space the body may occupy and the space the wheels may occupy.

Semantics (DESIGN.md §1, docs/scenario-format.md): space covered by no region is obstacle; where an
obstacle overlaps drivable or sweepable, obstacle wins; drivable wins over sweepable.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import shapely
from shapely.geometry.base import BaseGeometry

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
