"""Scenarios: the bus, the reference path, the start state and the labelled regions.

This module holds the in-memory scenario (:class:`Scenario`); reading and validating scenario files
(TOML or JSON, docs/scenario-format.md) is :func:`load_scenario`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from shapely.geometry import Polygon

from busplan.geometry import ReferencePath
from busplan.vehicle import Bus


class Label(StrEnum):
    """What a region of space allows (DESIGN.md §1)."""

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


@dataclass(frozen=True)
class StartState:
    """Rear-axle start state: lateral_offset e_y [m] (left positive), heading_error e_ψ [rad],
    curvature u_0 [1/m]."""

    lateral_offset: float = 0.0
    heading_error: float = 0.0
    curvature: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """Everything a plan needs. ``planner`` holds the file's [planner] overrides (setting name →
    value), applied on top of the defaults by :func:`busplan.plan` unless settings are given."""

    name: str
    bus: Bus
    reference: ReferencePath
    regions: tuple[Region, ...]
    start: StartState = field(default_factory=StartState)
    description: str = ""
    planner: dict[str, Any] = field(default_factory=dict)
    source: str | None = None
