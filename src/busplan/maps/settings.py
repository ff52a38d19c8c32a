"""Settings of the map import: one frozen dataclass, every field with its unit and default."""

from __future__ import annotations

import math
from dataclasses import dataclass

from busplan.maps.errors import MapError

#: Projection origin of the bundled Karlsruhe map (lanelet2_mapping_example.osm): latitude, longitude [deg].
DEFAULT_ORIGIN = (49.0, 8.4)
#: Area subtypes the overhangs may sweep when they lie beyond a low curb (ground-level, paved).
SWEEPABLE_AREAS = ("walkway", "traffic_island", "parking", "exit", "freespace")
#: Area subtypes nothing of the bus may touch.
OBSTACLE_AREAS = ("building", "keepout", "vegetation")
CURB_KINDS = ("high", "low")


#: The range [m] of each length setting: far beyond any map's strips and steps, and narrow enough
#: that the shapes built from them stay finite (a 1e308 m curb strip broke GEOS).
LENGTH_RANGES: dict[str, tuple[float, float]] = {
    "low_curb_strip": (0.0, 100.0),
    "obstacle_strip": (0.0, 100.0),
    "line_width": (0.0, 10.0),
    "reference_step": (1e-3, 100.0),
    "smoothing": (1e-4, 100.0),
    "context_length": (0.0, 10_000.0),
    "window_margin": (0.0, 10_000.0),
}


@dataclass(frozen=True)
class ImportSettings:
    """How a Lanelet2 map becomes a scenario.

    origin: (latitude, longitude) [deg] of the UTM projection origin the map is loaded with
        (:meth:`Lanelet2Map.load <busplan.maps.lanelet2.Lanelet2Map.load>` takes it); default
        (49.0, 8.4), the bundled Karlsruhe map's.
    low_curb_strip: width [m] of the sweepable strip beyond a low curb where the map has no area
        there (default 2.0).
    obstacle_strip: width [m] of the obstacle strip beyond a high curb, road border, wall, fence or
        guard rail; it matters only where it overlaps sweepable space (default 3.0).
    line_width: full width [m] of the obstacle band around a wall, fence, guard rail or high curb that
        has road on both sides or on neither, so that no side can be called "beyond" (default 0.1).
    curb_without_subtype: how a ``curbstone`` without subtype counts: "high" (default) or "low".
    low_curbs_as_high: count every low curb as high, so nothing is sweepable: the binary labelling
        (default False).
    adjacent: also make the lanelets beside the route (same direction) drivable (default False).
    context_length: length [m] of the lanelets before and after the route that are made drivable too,
        so that the overhangs have room at both ends (default 10).
    window_margin: the map is read only within the route's bounding box grown by this [m] (default 25).
    reference_step: spacing of the reference waypoints [m] (default 1.0).
    smoothing: standard deviation σ [m] of the (bias-corrected) Gaussian that smooths the joined
        centrelines (default 3.0); it is doubled (up to 8 m) while the path still turns sharper than
        ``max_reference_curvature``.
    max_reference_curvature: the joined centreline is smoothed until its curvature stays below this
        [1/m] (default 0.3; the scenario format's limit is 1).
    sweepable_areas / obstacle_areas: area subtypes counted as sweepable beyond a low curb, and as
        obstacle everywhere; other subtypes are ignored.
    """

    origin: tuple[float, float] = DEFAULT_ORIGIN
    low_curb_strip: float = 2.0
    obstacle_strip: float = 3.0
    line_width: float = 0.1
    curb_without_subtype: str = "high"
    low_curbs_as_high: bool = False
    adjacent: bool = False
    context_length: float = 10.0
    window_margin: float = 25.0
    reference_step: float = 1.0
    smoothing: float = 3.0
    max_reference_curvature: float = 0.3
    sweepable_areas: tuple[str, ...] = SWEEPABLE_AREAS
    obstacle_areas: tuple[str, ...] = OBSTACLE_AREAS

    def __post_init__(self) -> None:
        lat, lon = self.origin
        if not (math.isfinite(lat) and -90.0 < lat < 90.0 and math.isfinite(lon) and -180.0 <= lon <= 180.0):
            raise MapError(
                f"origin must be (latitude, longitude) in degrees, latitude in (-90, 90) and longitude in "
                f"[-180, 180], got {self.origin}"
            )
        for name in ("low_curb_strip", "obstacle_strip", "line_width", "reference_step", "smoothing"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise MapError(f"{name} must be a positive number of metres, got {value!r}")
        for name in ("context_length", "window_margin"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise MapError(f"{name} must be a number of metres ≥ 0, got {value!r}")
        for name, (lo, hi) in LENGTH_RANGES.items():
            value = getattr(self, name)
            if not lo <= value <= hi:
                raise MapError(f"{name} must be from {lo:g} to {hi:g} m, got {value!r}")
        if not (math.isfinite(self.max_reference_curvature) and 0 < self.max_reference_curvature <= 1.0):
            raise MapError(
                f"max_reference_curvature must be in (0, 1] 1/m, got {self.max_reference_curvature!r}"
            )
        if self.curb_without_subtype not in CURB_KINDS:
            raise MapError(f"curb_without_subtype must be 'high' or 'low', got {self.curb_without_subtype!r}")
        both = set(self.sweepable_areas) & set(self.obstacle_areas)
        if both:
            raise MapError(f"area subtypes cannot be both sweepable and obstacle: {', '.join(sorted(both))}")
