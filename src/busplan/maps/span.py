"""Where on an imported reference the bus can start and stop.

The planner starts the bus on the reference at s = 0, aligned with it (e_y = e_ψ = 0), and its front
bumper reaches the reference's end. Its corridors are sampled over a window of about ±0.8 m of
station and keep a small clearance, so the bus must fit with some room:

- at the start, with its rear axle at station s, the body grown by ``reach`` [m] fore and aft and by
  ``margin`` [m] to each side must lie in the allowed space, and the wheelbase part (grown likewise)
  in the drivable space;
- at the end s, the front overhang (aligned with the reference at s, from s − front_overhang to
  s + ``reach``, as wide as the body plus the margins) must lie in the allowed space. The rest of the
  bus is the planner's business: in a curve it is not aligned with the reference.

:func:`usable_span` finds the first such start and the last such end; the importer cuts the
reference to that span (a route that begins on a wedge-shaped lanelet, inside a roundabout, or at
the edge of the map starts a little later).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from busplan.core.errors import ScenarioError
from busplan.core.geometry import ReferencePath
from busplan.core.vehicle import Bus
from busplan.maps.errors import MapError
from busplan.world.scenario import place, scenario_from_dict

#: Longitudinal room beyond the bumpers [m] and lateral room beside the body [m] of the fit check.
REACH = 1.0
MARGIN = 0.05
#: The reference is cut by at most this much [m] at either end; beyond, the route is refused.
MAX_CUT = 15.0


def _rectangle(x0: float, x1: float, half: float) -> list[tuple[float, float]]:
    return [(x0, -half), (x1, -half), (x1, half), (x0, half)]


def fits(
    bus: Bus,
    pose: tuple[float, float, float],
    allowed: BaseGeometry,
    drivable: BaseGeometry,
    *,
    reach: float = REACH,
    margin: float = MARGIN,
) -> bool:
    """Does the bus at ``pose`` (rear axle x [m], y [m], heading [rad]) fit, with room (module doc)?"""
    x, y, heading = pose
    half = bus.width / 2.0 + margin
    body = _rectangle(-bus.rear_overhang - reach, bus.wheelbase + bus.front_overhang + reach, half)
    wheels = _rectangle(-reach, bus.wheelbase + reach, half)
    return bool(
        allowed.covers(Polygon(place(body, x, y, heading)))
        and drivable.covers(Polygon(place(wheels, x, y, heading)))
    )


def front_fits(
    bus: Bus,
    pose: tuple[float, float, float],
    allowed: BaseGeometry,
    *,
    reach: float = REACH,
    margin: float = MARGIN,
) -> bool:
    """Does the front overhang fit with room, the front bumper at ``pose`` (x [m], y [m], heading
    [rad])?"""
    x, y, heading = pose
    box = _rectangle(-bus.front_overhang, reach, bus.width / 2.0 + margin)
    return bool(allowed.covers(Polygon(place(box, x, y, heading))))


def usable_span(
    path: ReferencePath,
    bus: Bus,
    allowed: BaseGeometry,
    drivable: BaseGeometry,
    *,
    step: float = 0.5,
    max_cut: float = MAX_CUT,
    widen: str = "make the lanes beside it drivable (--adjacent)",
) -> tuple[float, float]:
    """(s_start, s_end) [m]: the first station where the bus fits with its rear axle on the
    reference, and the last station where its front overhang fits (module docstring).

    Raises :class:`MapError` if no start and end at least a bus length apart exist within
    ``max_cut`` [m] of the reference's ends (cutting more would drop the part of the route that
    matters, typically the turn); ``widen`` ends the message: how the caller's map reader widens
    the drivable space."""
    front = bus.wheelbase + bus.front_overhang
    length = path.length

    def pose(s: float) -> tuple[float, float, float]:
        p = path.position(s)
        return float(p[0]), float(p[1]), float(path.heading(s))

    stations = np.arange(0.0, min(max_cut, length) + 1e-9, step)
    start = next(
        (float(s) for s in stations if s + front <= length and fits(bus, pose(s), allowed, drivable)), None
    )
    if start is None:
        raise MapError(
            f"the bus ({bus.length:.1f} m × {bus.width:.2f} m) does not fit aligned with the reference "
            f"anywhere in the route's first {max_cut:g} m with its wheels in the drivable lanelets (the "
            f"lane is too narrow or curved there); start the route a lanelet earlier, or {widen}"
        )
    end = None
    for s in length - stations:
        if s - front < start + bus.length:
            break
        if front_fits(bus, pose(float(s)), allowed):
            end = float(s)
            break
    if end is None:
        raise MapError(
            f"the route is too short or ends too narrow for the bus: starting at s = {start:.1f} m of "
            f"{length:.1f} m, its front bumper finds no room to stop a bus length further on and within "
            f"{max_cut:g} m of the end; extend the route by a lanelet"
        )
    return start, end


def cut_to_span(
    path: ReferencePath,
    bus: Bus,
    allowed: BaseGeometry,
    drivable: BaseGeometry,
    spacing: float,
    *,
    ahead: float = 0.0,
    widen: str = "make the lanes beside it drivable (--adjacent)",
) -> tuple[NDArray[np.float64] | None, float, float]:
    """The reference cut to its :func:`usable_span`: its points every ≤ ``spacing`` [m] between the
    span's start plus ``ahead`` [m] (a vehicle whose planning point lies that far ahead of the rear
    axle that ``bus`` stands for) and its end (None when that is the whole path), and the span
    (s_start, s_end) [m]. Raises :class:`MapError` as :func:`usable_span` does (``widen``: its
    message's advice)."""
    s0, s1 = usable_span(path, bus, allowed, drivable, widen=widen)
    start = s0 + ahead
    if start + bus.front_overhang >= s1:
        raise MapError(f"the route is too short for the bus: it fits from s = {s0:.1f} m to {s1:.1f} m only")
    if start <= 0.0 and s1 >= path.length:
        return None, s0, s1
    n = max(math.ceil((s1 - start) / spacing - 1e-9), 2)
    return path.position(np.linspace(start, s1, n + 1)), s0, s1


#: How far [m] a reference's start may move on, a metre at a time, until the vehicle's start pose is
#: valid (an articulated bus's rear section, behind the start, needs room the import did not check).
MAX_START_SHIFT = 10.0


def fit_vehicle(doc: dict[str, Any], preset: str, *, spacing: float = 1.0) -> dict[str, Any]:
    """``doc`` (a scenario document) for the vehicle ``preset``: its ``[vehicle]`` set to the preset
    and, where the scenario's own check refuses the start pose, its reference started 1, 2, … up to
    :data:`MAX_START_SHIFT` m later (resampled every ≤ ``spacing`` m) until the check passes. A
    valid document is returned as it is, with the preset set. Raises :class:`MapError` with the
    check's message when no start within the shift passes, or for an error that is not about the
    start."""
    out = {**doc, "vehicle": {"preset": preset}}
    path = ReferencePath.from_points(np.asarray(doc["reference"]["points"], dtype=float))
    for shift in np.arange(0.0, MAX_START_SHIFT + 0.5, 1.0):
        if shift > 0.0:
            n = max(math.ceil((path.length - shift) / spacing - 1e-9), 2)
            pts = path.position(np.linspace(float(shift), path.length, n + 1))
            out["reference"] = {**doc["reference"], "points": np.round(pts, 3).tolist()}
        try:
            scenario_from_dict(out)
            return out
        except ScenarioError as exc:
            if shift >= MAX_START_SHIFT or "start" not in str(exc):
                raise MapError(f"the imported scenario is not valid for {preset}: {exc}") from None
    raise AssertionError("unreachable")  # the loop returns or raises
