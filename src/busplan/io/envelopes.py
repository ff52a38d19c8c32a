"""The swept envelopes of a plan: the union of the body, and of the tyres, along the path.

The body envelope is the union of the body's outline (each section and the bellows of an articulated
bus) at poses every :data:`ENVELOPE_SPACING` of arc length of the planning axle's path, interpolated
as the judge samples it (:func:`busplan.judge.verify.interpolate_poses`: circular arcs between
neighbouring poses); the tyre envelope is the union of the wheelbase rectangles (the low parts that
must stay on drivable space) at the same poses. Between samples the continuous sweep differs from
the union by less than a millimetre for a 12 m bus at 5 cm.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from busplan.core.vehicle import ArticulatedBus
from busplan.judge.geometry import outline_at
from busplan.judge.verify import interpolate_poses
from busplan.world.scenario import Scenario, body_outlines, low_outlines

FloatArray = NDArray[np.float64]

#: Spacing of the body samples that make the envelopes [m].
ENVELOPE_SPACING = 0.05


@dataclass(frozen=True)
class Envelopes:
    """body, tyre: the envelopes as shapely (multi)polygons in the scenario's frame [m]."""

    body: Any
    tyre: Any


def outlines(scenario: Scenario, x: float, y: float, h: float, phi: float, low: bool) -> list[FloatArray]:
    """The outlines (each (k, 2) [m]) of the body (``low`` False: every section and the bellows) or
    of the tyres' wheelbase parts (``low`` True), the planning axle at (x, y) with heading h [rad] and
    articulation φ [rad]."""
    parts = low_outlines if low else body_outlines
    return [xy for name, xy in parts(scenario.bus, x, y, h, phi) if name != "bellows" or not low]


def path_distance(x: FloatArray, y: FloatArray) -> FloatArray:
    """Cumulative chord length along the poses (N,) [m]."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])


def envelopes(
    scenario: Scenario,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    articulation: FloatArray | None = None,
    *,
    spacing: float = ENVELOPE_SPACING,
) -> Envelopes:
    """The body and tyre envelopes of the poses (x, y [m], heading [rad], articulation φ [rad] or
    None for 0) of ``scenario``'s bus (module docstring); empty polygons for no poses."""
    if len(x) == 0:
        return Envelopes(shapely.Polygon(), shapely.Polygon())
    phi = np.zeros(len(x)) if articulation is None else np.asarray(articulation, dtype=float)
    dx, dy, dh, dist, _ = interpolate_poses(x, y, heading, spacing)
    bus = scenario.bus
    if not isinstance(bus, ArticulatedBus):  # one outline per sample, placed all at once
        body = shapely.polygons(outline_at(bus.outline(), dx, dy, dh))
        tyre = shapely.polygons(outline_at(bus.wheelbase_outline(), dx, dy, dh))
        return Envelopes(shapely.union_all(body), shapely.union_all(tyre))
    phis = np.interp(dist, path_distance(x, y), phi)
    body_parts, tyre_parts = (
        [o for k in range(len(dx)) for o in outlines(scenario, dx[k], dy[k], dh[k], phis[k], low)]
        for low in (False, True)
    )
    return Envelopes(shapely.union_all(_polygons(body_parts)), shapely.union_all(_polygons(tyre_parts)))


def _polygons(rings: list[FloatArray]) -> Any:
    """GEOS polygons of the outlines, made in one call per vertex count (a flat array)."""
    out = np.empty(len(rings), dtype=object)
    sizes = np.array([len(r) for r in rings])
    for size in np.unique(sizes):
        which = np.flatnonzero(sizes == size)
        out[which] = shapely.polygons(np.stack([rings[i] for i in which]))
    return out
