"""The three labels of space and the labelled polygons scenarios are made of (docs/design.md §3)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from shapely.geometry import Polygon


class Label(StrEnum):
    """What a region of space allows (docs/design.md §3)."""

    DRIVABLE = "drivable"  # wheels allowed; the body is not penalised here
    SWEEPABLE = "sweepable"  # overhangs may sweep over it; wheels may not touch it
    OBSTACLE = "obstacle"  # nothing of the bus may touch it


@dataclass(frozen=True)
class Region:
    """A labelled simple polygon [m]. ``side`` ("left" / "right" / None), for obstacles only, forces
    the planner to pass the obstacle with the obstacle on the bus's left or right."""

    label: Label
    polygon: Polygon
    name: str = ""
    side: str | None = None
