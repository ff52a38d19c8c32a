"""A bus stop: the platform kerb, where the front door must stop, the doors, and the docking
tolerances (docs/bus-stops.md, docs/scenario-format.md ``[stop]``).

The platform behind the kerb is an ordinary obstacle region of the scenario; the stop adds the
docking conditions at one pose of the plan:

- every door's centre, on the body side facing the kerb, lies ``gap`` = [g₀, g₁] [m] from the kerb
  (perpendicular distance, on the road side);
- the front door's centre lies within ``position_tolerance`` [m] of the marker along the kerb;
- the bus's heading (the front section's) lies within ``heading_tolerance`` [rad] of the kerb's
  direction at the marker.

Geometry here is the world's: the planner and the judge each build their own measures on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import shapely
from numpy.typing import NDArray

from busplan.core.vehicle import ArticulatedBus, Vehicle

FloatArray = NDArray[np.float64]

#: The default door centres [m behind the front bumper] of the presets (docs/bus-stops.md).
PRESET_DOORS: dict[str, tuple[float, ...]] = {
    "citybus-12m": (1.2, 6.6),
    "citaro-12m": (1.2, 6.3),
    "aashto-city-bus": (1.2, 6.6),
    "articulated-18m": (1.2, 6.6, 12.6),
}
#: The default allowed gap between the body side and the kerb at every door [m].
DEFAULT_GAP = (0.0, 0.05)
#: The default heading tolerance from the kerb's direction [rad] (0.5°).
DEFAULT_HEADING_TOLERANCE = math.radians(0.5)
#: How far the marker may lie from the kerb polyline [m].
MARKER_ON_KERB = 0.01
#: The sharpest corner a kerb polyline may turn by at a point [rad]: a platform edge that turns
#: further (or folds back on itself) has no direction of travel to dock along.
KERB_MAX_TURN = math.radians(90.0)


def default_doors(bus: Vehicle) -> tuple[float, ...]:
    """The preset's doors of ``bus`` (by its name), else a front door 1.2 m behind the bumper and one
    at the middle of the body [m behind the front bumper]."""
    return PRESET_DOORS.get(bus.name, (1.2, round(0.5 * bus.length, 3)))


@dataclass(frozen=True)
class Stop:
    """The stop of a scenario.

    kerb: the platform edge, (K, 2) [m], ordered in the direction of travel; side: the doors' side,
    "right" or "left"; marker: the point on the kerb where the front door's centre must stop [m];
    doors: door centres [m behind the front bumper], the first the front door (None: the bus's
    defaults, :func:`default_doors`); position_tolerance: along the kerb [m]; gap: (g₀, g₁) [m];
    heading_tolerance [rad]; depart: whether the plan goes on past the stop to the end of the
    reference (else it ends at the stop)."""

    kerb: FloatArray
    side: Literal["right", "left"]
    marker: tuple[float, float]
    doors: tuple[float, ...] | None = None
    position_tolerance: float = 0.05
    gap: tuple[float, float] = DEFAULT_GAP
    heading_tolerance: float = DEFAULT_HEADING_TOLERANCE
    depart: bool = True

    @property
    def sign(self) -> float:
        """−1 for a kerb on the right (doors on the right side, y = −w/2), +1 on the left."""
        return -1.0 if self.side == "right" else 1.0

    @property
    def line(self) -> shapely.LineString:
        """The kerb as a GEOS line."""
        return shapely.LineString(self.kerb)

    def marker_along(self) -> float:
        """The marker's arc length along the kerb [m]."""
        return float(shapely.line_locate_point(self.line, shapely.Point(self.marker)))

    def direction_at(self, along: float) -> float:
        """The kerb's direction [rad] at arc length ``along`` [m] (of the segment holding it)."""
        seg = np.diff(self.kerb, axis=0)
        lengths = np.hypot(seg[:, 0], seg[:, 1])
        k = int(np.clip(np.searchsorted(np.cumsum(lengths), along), 0, len(seg) - 1))
        return math.atan2(float(seg[k, 1]), float(seg[k, 0]))

    def doors_of(self, bus: Vehicle) -> tuple[float, ...]:
        """The door centres of ``bus`` at this stop [m behind the front bumper]."""
        return self.doors if self.doors is not None else default_doors(bus)

    def door_points(self, bus: Vehicle) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """The door centres on the kerb-side body edge: x (P,), y (P,) in the planning frame of a
        rigid bus or the front section, or in the joint frame for doors on an articulated bus's rear
        section (``rear`` mask) [m]."""
        x = bus.front - np.asarray(self.doors_of(bus), dtype=float)
        y = np.full(len(x), self.sign * bus.half_width)
        rear = np.zeros(len(x), bool)
        if isinstance(bus, ArticulatedBus):
            rear = x < bus.front_end
            x = np.where(rear, x + bus.joint_offset, x)
        return x, y, rear
