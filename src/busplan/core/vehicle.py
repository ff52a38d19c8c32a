"""The bus: dimensions, steering limits, presets, and the body points the planner constrains.

Vehicle frame (docs/design.md §1): origin at the rear-axle centre, x forward, y left. The body spans
x ∈ [−rear_overhang, wheelbase + front_overhang], y ∈ [−width/2, width/2]; the wheelbase part is
x ∈ [0, wheelbase]. Mirrors are not modelled (add them to ``width`` if they matter).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, fields
from enum import IntEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from busplan.core.errors import VehicleError


class Part(IntEnum):
    """Which part of the body a point belongs to."""

    REAR_OVERHANG = 0
    WHEELBASE = 1
    FRONT_OVERHANG = 2


@dataclass(frozen=True)
class PointSet:
    """Points in the vehicle frame, each with its part and side.

    x, y: coordinates [m]; part: :class:`Part` values; side: +1 left edge, −1 right edge, 0 on a face
    (front or rear bumper, strictly between the corners); spacing: the distance to the neighbouring
    points along the same edge [m] (used to bound what happens between points).
    """

    x: NDArray[np.float64]
    y: NDArray[np.float64]
    part: NDArray[np.int8]
    side: NDArray[np.int8]
    spacing: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.x)

    @staticmethod
    def concat(*sets: PointSet) -> PointSet:
        """The points of ``sets`` in one set, in the given order."""
        return PointSet(*(np.concatenate([getattr(p, f.name) for p in sets]) for f in fields(PointSet)))


def _is_real(v: object) -> bool:
    """A real number (Python or numpy int/float), not a bool."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_)


#: Largest value of a dimension [m] or limit [1/m, 1/m²] of a road vehicle: far beyond any bus
#: (the presets' are below 20 m, 0.2 1/m and 0.2 1/m²), near enough that the geometry stays finite.
UPPER_BOUNDS: dict[str, tuple[float, str]] = {
    **{
        name: (50.0, "m")
        for name in (
            "wheelbase",
            "rear_wheelbase",
            "width",
            "front_overhang",
            "rear_overhang",
            "joint_offset",
            "bellows",
        )
    },
    "max_curvature": (10.0, "1/m"),
    "max_curvature_rate": (1000.0, "1/m²"),
}


def _check_dimensions(
    vehicle: object,
    positive: tuple[str, ...],
    non_negative: tuple[str, ...],
    hints: dict[str, str] | None = None,
) -> None:
    """Raises :class:`VehicleError` naming the first field of ``positive`` that is not a positive
    finite number, or of ``non_negative`` that is not a finite number ≥ 0 (with its hint, if any), or
    that exceeds its bound in :data:`UPPER_BOUNDS`."""
    hints = hints or {}
    for f in positive:
        v = getattr(vehicle, f)
        if not _is_real(v) or not math.isfinite(v) or v <= 0:
            raise VehicleError(f"vehicle {f} must be a positive finite number, got {v!r}{hints.get(f, '')}")
    for f in non_negative:
        v = getattr(vehicle, f)
        if not _is_real(v) or not math.isfinite(v) or v < 0:
            raise VehicleError(f"vehicle {f} must be a finite number ≥ 0, got {v!r}{hints.get(f, '')}")
    for f in (*positive, *non_negative):
        most, unit = UPPER_BOUNDS.get(f, (math.inf, ""))
        if getattr(vehicle, f) > most:
            raise VehicleError(f"vehicle {f} must be at most {most:g} {unit}, got {getattr(vehicle, f)!r}")


def _preset_values(
    table: Mapping[str, Any], name: str, overrides: dict[str, float], what: str
) -> dict[str, Any]:
    """The fields of preset ``name`` of ``table`` with ``overrides``; :class:`VehicleError` for an
    unknown preset (``what``: how to call it) or field."""
    try:
        base = table[name]
    except KeyError:
        raise VehicleError(f"unknown {what} {name!r}; known presets: {', '.join(sorted(table))}") from None
    values = {f.name: getattr(base, f.name) for f in fields(base)}
    unknown = set(overrides) - set(values)
    if unknown:
        raise VehicleError(f"unknown vehicle field(s): {', '.join(sorted(unknown))}")
    values.update(overrides)
    return values


@dataclass(frozen=True)
class Bus:
    """A rigid bus with a kinematic-bicycle steering model.

    wheelbase: rear axle to front axle L [m] (> 0).
    front_overhang: front axle to front bumper [m] (≥ 0).
    rear_overhang: rear bumper to rear axle [m] (≥ 0).
    width: body width w [m] (> 0).
    max_curvature: u_max, the largest |u| = |tan φ|/L of the rear axle's path [1/m] (> 0).
    max_curvature_rate: the largest |du/ds| [1/m per m travelled] (> 0); the planner enforces
        |u_i − u_{i−1}| ≤ max_curvature_rate·Δσ_i·(1 − 1e-3), Δσ_i the bus's own mean travel over
        intervals i−1 and i (no such row between two held curvatures).
    name: a label for reports.
    """

    wheelbase: float = 6.0
    front_overhang: float = 3.34
    rear_overhang: float = 2.66
    width: float = 2.54
    max_curvature: float = 0.18
    max_curvature_rate: float = 0.05
    name: str = "citybus-12m"

    def __post_init__(self) -> None:
        _check_dimensions(
            self,
            ("wheelbase", "width", "max_curvature", "max_curvature_rate"),
            ("front_overhang", "rear_overhang"),
        )

    # ------------------------------------------------------------------ presets
    @classmethod
    def preset(cls, name: str, **overrides: float) -> Bus:
        """A named bus (see :data:`PRESETS`), with optional field overrides."""
        return cls(**_preset_values(PRESETS, name, overrides, "vehicle preset"))

    # ------------------------------------------------------------------ derived dimensions
    @property
    def length(self) -> float:
        """Bumper to bumper [m]."""
        return self.rear_overhang + self.wheelbase + self.front_overhang

    @property
    def front(self) -> float:
        """x of the front bumper in the vehicle frame [m]."""
        return self.wheelbase + self.front_overhang

    @property
    def rear(self) -> float:
        """x of the rear bumper in the vehicle frame [m] (≤ 0)."""
        return -self.rear_overhang

    @property
    def half_width(self) -> float:
        """w/2, the body's half width [m]."""
        return 0.5 * self.width

    def as_dict(self) -> dict[str, float]:
        """The six dimensions and limits, as written in plan files."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self) if f.name != "name"}

    # ------------------------------------------------------------------ point sets
    def _edges(self, x0: float, x1: float, n: int, part_of: NDArray[np.int8] | None = None) -> PointSet:
        if n < 2:
            raise VehicleError(f"an edge needs at least 2 points (its two ends), got {n}")
        x = np.linspace(x0, x1, n)
        spacing = np.full(2 * n, (x1 - x0) / (n - 1))
        xs = np.concatenate([x, x])
        ys = np.concatenate([np.full(n, self.half_width), np.full(n, -self.half_width)])
        side = np.concatenate([np.ones(n, np.int8), -np.ones(n, np.int8)])
        return PointSet(xs, ys, self.part_of(xs), side, spacing)

    def part_of(self, x: NDArray[np.float64]) -> NDArray[np.int8]:
        """The :class:`Part` of vehicle-frame abscissae x [m] (axle stations count as wheelbase)."""
        part = np.full(np.shape(x), Part.WHEELBASE, dtype=np.int8)
        part[np.asarray(x) < 0.0] = Part.REAR_OVERHANG
        part[np.asarray(x) > self.wheelbase] = Part.FRONT_OVERHANG
        return part

    def edge_points(self, k: int) -> PointSet:
        """K equispaced points along each side edge, bumper to bumper, corners included (2K points)."""
        return self._edges(self.rear, self.front, k)

    def wheelbase_points(self, m: int) -> PointSet:
        """M equispaced points along each side of the wheelbase part x ∈ [0, L] (2M points)."""
        pts = self._edges(0.0, self.wheelbase, m)
        return PointSet(pts.x, pts.y, np.full(len(pts), Part.WHEELBASE, np.int8), pts.side, pts.spacing)

    def corners(self) -> PointSet:
        """The 4 body corners: front-left, front-right, rear-left, rear-right."""
        x = np.array([self.front, self.front, self.rear, self.rear])
        y = np.array([self.half_width, -self.half_width, self.half_width, -self.half_width])
        side = np.array([1, -1, 1, -1], np.int8)
        return PointSet(x, y, self.part_of(x), side, np.zeros(4))

    def face_points(self, n: int) -> PointSet:
        """n equispaced interior points on each of the front and rear faces (2n points; corners excluded)."""
        if n < 0:
            raise VehicleError(f"the number of face points must be ≥ 0, got {n}")
        y = np.linspace(-self.half_width, self.half_width, n + 2)[1:-1]
        x = np.concatenate([np.full(n, self.front), np.full(n, self.rear)])
        yy = np.concatenate([y, y])
        spacing = np.full(2 * n, self.width / (n + 1))
        return PointSet(x, yy, self.part_of(x), np.zeros(2 * n, np.int8), spacing)

    def outline(self) -> NDArray[np.float64]:
        """Body rectangle corners in the vehicle frame, counter-clockwise (4×2) [m]."""
        w = self.half_width
        return np.array([[self.rear, -w], [self.front, -w], [self.front, w], [self.rear, w]])

    def wheelbase_outline(self) -> NDArray[np.float64]:
        """Wheelbase rectangle x ∈ [0, L], |y| ≤ w/2, counter-clockwise (4×2) [m]."""
        w = self.half_width
        return np.array([[0.0, -w], [self.wheelbase, -w], [self.wheelbase, w], [0.0, w]])


#: Named buses. ``citybus-12m`` is the Scania prototype of Oliveira et al. (ITSC 2019), with the
#: limits of that paper's experiments. ``citaro-12m``: Mercedes-Benz Citaro (O 530) 12 m solo bus,
#: manufacturer's data sheet dimensions (wheelbase 5.845 m, front overhang 2.705 m, rear overhang
#: 3.40 m, width 2.55 m). ``aashto-city-bus``: the CITY-BUS design vehicle of the AASHTO "Green Book"
#: (A Policy on Geometric Design of Highways and Streets, 2018, Table 2-1, design vehicle
#: dimensions): its metric values, wheelbase 7.6 m, overhangs 2.1 m front / 2.4 m rear, width 2.6 m,
#: rounded from the U.S. customary 25 ft, 7 ft / 8 ft, 8.5 ft. The last two use the citybus limits.
PRESETS: dict[str, Bus] = {
    "citybus-12m": Bus(),
    "citaro-12m": Bus(
        wheelbase=5.845, front_overhang=2.705, rear_overhang=3.40, width=2.55, name="citaro-12m"
    ),
    "aashto-city-bus": Bus(
        wheelbase=7.6, front_overhang=2.1, rear_overhang=2.4, width=2.6, name="aashto-city-bus"
    ),
}


@dataclass(frozen=True)
class ArticulatedBus:
    """A two-section articulated bus: a front section steered like a kinematic bicycle (front axle,
    middle axle) and a rear section (trailer) hinged to it behind the middle axle, with its own rigid
    rear axle (a pusher or puller alike: the kinematics do not depend on which axle drives).

    Planning frame (docs/articulated.md): origin at the middle-axle centre, x forward, y left; the
    planner's state is the middle axle's road-aligned pose and the articulation angle
    φ = θ_front − θ_rear [rad] (positive when the front section has turned left of the rear one).

    wheelbase: front axle to middle axle L₁ [m] (> 0).
    front_overhang: front axle to front bumper [m] (≥ 0).
    joint_offset: middle axle to the joint d [m] (≥ 0; the joint lies behind the middle axle).
    rear_wheelbase: joint to rear axle L₂ [m] (> 0: the joint lies ahead of the rear axle).
    rear_overhang: rear axle to rear bumper [m] (≥ 0).
    width: body width of both sections w [m] (> 0).
    bellows: how far the front section's body reaches behind the joint and the rear section's body
        ahead of it [m] (≥ 0, at most d and L₂); the bellows joins the two ends.
    max_curvature: the largest |u| of the middle axle's path [1/m] (> 0).
    max_curvature_rate: the largest |du/ds| [1/m²] (> 0), enforced as for :class:`Bus`.
    max_articulation: φ_max, the largest |φ| [rad] (0 < φ_max < π/2).
    name: a label for reports.
    """

    wheelbase: float = 5.90
    front_overhang: float = 2.805
    joint_offset: float = 1.80
    rear_wheelbase: float = 4.19
    rear_overhang: float = 3.43
    width: float = 2.55
    bellows: float = 0.5
    max_curvature: float = 0.18
    max_curvature_rate: float = 0.05
    max_articulation: float = 0.9
    name: str = "articulated-18m"

    kind = "articulated"

    def __post_init__(self) -> None:
        _check_dimensions(
            self,
            ("wheelbase", "rear_wheelbase", "width", "max_curvature", "max_curvature_rate"),
            ("front_overhang", "rear_overhang", "joint_offset", "bellows"),
            {"rear_wheelbase": " (the joint must lie ahead of the rear axle)"},
        )
        v = self.max_articulation
        if not _is_real(v) or not math.isfinite(v) or not 0 < v < 0.5 * math.pi:
            raise VehicleError(f"vehicle max_articulation must be in (0, π/2) rad, got {v!r}")
        if self.bellows > min(self.joint_offset, self.rear_wheelbase) + 1e-12:
            raise VehicleError(
                f"vehicle bellows ({self.bellows:g} m) must not exceed joint_offset "
                f"({self.joint_offset:g} m) or rear_wheelbase ({self.rear_wheelbase:g} m): a section's "
                "body would reach past an axle"
            )

    @classmethod
    def preset(cls, name: str, **overrides: float) -> ArticulatedBus:
        """A named articulated bus (see :data:`ARTICULATED_PRESETS`), with optional field overrides."""
        return cls(**_preset_values(ARTICULATED_PRESETS, name, overrides, "articulated preset"))

    # ------------------------------------------------------------------ derived dimensions
    @property
    def length(self) -> float:
        """Bumper to bumper, straight [m]."""
        return (
            self.front_overhang
            + self.wheelbase
            + self.joint_offset
            + self.rear_wheelbase
            + self.rear_overhang
        )

    @property
    def front(self) -> float:
        """x of the front bumper in the planning frame [m]."""
        return self.wheelbase + self.front_overhang

    @property
    def rear(self) -> float:
        """x of the rear bumper in the planning frame with the bus straight [m] (< 0)."""
        return -(self.joint_offset + self.rear_wheelbase + self.rear_overhang)

    @property
    def half_width(self) -> float:
        """w/2 [m]."""
        return 0.5 * self.width

    def as_dict(self) -> dict[str, float | str]:
        """The dimensions and limits, as written in plan files (with ``kind``)."""
        out: dict[str, float | str] = {"kind": self.kind}
        out.update({f.name: float(getattr(self, f.name)) for f in fields(self) if f.name != "name"})
        return out

    def steady_articulation(self, curvature: float) -> float:
        """φ* [rad] of a steady turn of the middle axle on curvature κ [1/m]: the root of
        sin φ = κ (L₂ + d cos φ) (dφ/ds = 0, docs/articulated.md), φ* = atan(κd) + asin(κL₂ / √(1 + κ²d²));
        NaN when no such φ exists (|κ| L₂ > √(1 + κ²d²))."""
        k = float(curvature)
        r = math.hypot(1.0, k * self.joint_offset)
        x = k * self.rear_wheelbase / r
        if abs(x) > 1.0:
            return math.nan
        return math.atan(k * self.joint_offset) + math.asin(x)

    def default_articulation(self, curvature: float) -> float:
        """The start articulation φ_0 [rad] when none is given: the steady value of the start
        curvature (0 on a straight), clipped to ±φ_max (its sign times φ_max where no steady value
        exists)."""
        phi = self.steady_articulation(curvature)
        if not math.isfinite(phi):
            return math.copysign(self.max_articulation, curvature)
        return max(-self.max_articulation, min(self.max_articulation, phi))

    # ------------------------------------------------------------------ the two sections' outlines
    # Front section: planning frame (middle axle). Rear section: its own frame, origin at the joint,
    # x forward along the rear section.
    @property
    def front_end(self) -> float:
        """x of the front section's rear face in the planning frame [m] (−(d + bellows))."""
        return -(self.joint_offset + self.bellows)

    def front_outline(self) -> NDArray[np.float64]:
        """The front section's body, planning frame, counter-clockwise (4×2) [m]."""
        return _rectangle(self.front_end, self.front, self.half_width)

    def front_low_outline(self) -> NDArray[np.float64]:
        """The front section's low part (behind the front axle), planning frame (4×2) [m]."""
        return _rectangle(self.front_end, self.wheelbase, self.half_width)

    def rear_outline(self) -> NDArray[np.float64]:
        """The rear section's body in its joint frame, counter-clockwise (4×2) [m]."""
        return _rectangle(-(self.rear_wheelbase + self.rear_overhang), self.bellows, self.half_width)

    def rear_low_outline(self) -> NDArray[np.float64]:
        """The rear section's low part (ahead of the rear axle), joint frame (4×2) [m]."""
        return _rectangle(-self.rear_wheelbase, self.bellows, self.half_width)

    def rear_axle_pose(
        self,
        x: NDArray[np.float64],
        y: NDArray[np.float64],
        heading: NDArray[np.float64],
        phi: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """The rear axle's pose (x [m], y [m], heading θ − φ [rad]) for middle-axle poses (x, y, θ)
        and articulation angles φ: J = M − d t(θ), R = J − L₂ t(θ − φ)."""
        x, y, th, ph = (np.asarray(v, dtype=float) for v in (x, y, heading, phi))
        th2 = th - ph
        jx, jy = x - self.joint_offset * np.cos(th), y - self.joint_offset * np.sin(th)
        return jx - self.rear_wheelbase * np.cos(th2), jy - self.rear_wheelbase * np.sin(th2), th2

    def outlines_at(self, x: float, y: float, heading: float, articulation: float) -> ArticulatedOutlines:
        """The parts' Cartesian outlines with the middle axle at (x, y) [m], ``heading`` [rad] and
        articulation φ [rad]."""
        c, s = math.cos(heading), math.sin(heading)
        jx, jy = x - self.joint_offset * c, y - self.joint_offset * s
        rh = heading - articulation

        def at(outline: NDArray[np.float64], ox: float, oy: float, th: float) -> NDArray[np.float64]:
            ct, st = math.cos(th), math.sin(th)
            return np.column_stack(
                [ox + ct * outline[:, 0] - st * outline[:, 1], oy + st * outline[:, 0] + ct * outline[:, 1]]
            )

        front, rear = at(self.front_outline(), x, y, heading), at(self.rear_outline(), jx, jy, rh)
        ends = np.concatenate([front[[0, 3]], rear[[1, 2]]])
        centre = ends.mean(axis=0)
        bellows = ends[np.argsort(np.arctan2(ends[:, 1] - centre[1], ends[:, 0] - centre[0]))]
        return ArticulatedOutlines(
            front,
            rear,
            at(self.front_low_outline(), x, y, heading),
            at(self.rear_low_outline(), jx, jy, rh),
            bellows,
        )

    # ------------------------------------------------------------------ point sets
    def _section_edges(self, x0: float, x1: float, n: int, low: float, high: float) -> PointSet:
        """n points per side edge over x ∈ [x0, x1]; parts: below ``low`` rear overhang, above
        ``high`` front overhang."""
        if n < 2:
            raise VehicleError(f"an edge needs at least 2 points (its two ends), got {n}")
        x = np.linspace(x0, x1, n)
        xs = np.concatenate([x, x])
        ys = np.concatenate([np.full(n, self.half_width), np.full(n, -self.half_width)])
        side = np.concatenate([np.ones(n, np.int8), -np.ones(n, np.int8)])
        part = np.full(2 * n, Part.WHEELBASE, np.int8)
        part[xs < low] = Part.REAR_OVERHANG
        part[xs > high] = Part.FRONT_OVERHANG
        return PointSet(xs, ys, part, side, np.full(2 * n, (x1 - x0) / (n - 1)))

    def section_points(self, k: int, faces: int) -> tuple[PointSet, PointSet]:
        """Body points (front section in the planning frame, rear section in its joint frame): each
        side edge with points at most the rigid bus's spacing for ``k`` points over 12 m, plus
        ``faces`` interior points on the front and on the rear face."""
        spacing = 12.0 / max(k - 1, 1)
        f_len = self.front - self.front_end
        r0 = -(self.rear_wheelbase + self.rear_overhang)
        r_len = self.bellows - r0
        front = self._section_edges(
            self.front_end, self.front, max(2, math.ceil(f_len / spacing) + 1), -math.inf, self.wheelbase
        )
        rear = self._section_edges(
            r0, self.bellows, max(2, math.ceil(r_len / spacing) + 1), -self.rear_wheelbase, math.inf
        )
        if faces > 0:
            y = np.linspace(-self.half_width, self.half_width, faces + 2)[1:-1]
            gap = np.full(faces, self.width / (faces + 1))
            zero = np.zeros(faces, np.int8)
            front = PointSet.concat(
                front,
                PointSet(
                    np.full(faces, self.front), y, np.full(faces, Part.FRONT_OVERHANG, np.int8), zero, gap
                ),
            )
            rear = PointSet.concat(
                rear, PointSet(np.full(faces, r0), y, np.full(faces, Part.REAR_OVERHANG, np.int8), zero, gap)
            )
        return front, rear

    def low_points(self, m: int) -> tuple[PointSet, PointSet]:
        """Points of the low parts that must stay in drivable space: the front section from its rear
        face to the front axle, the rear section from its front face to the rear axle (≈ the
        spacing of ``m`` points over the rigid bus's 6 m wheelbase, each side)."""
        spacing = 6.0 / max(m - 1, 1)
        f_len = self.wheelbase - self.front_end
        r_len = self.bellows + self.rear_wheelbase
        front = self._section_edges(
            self.front_end, self.wheelbase, max(2, math.ceil(f_len / spacing) + 1), -math.inf, math.inf
        )
        rear = self._section_edges(
            -self.rear_wheelbase, self.bellows, max(2, math.ceil(r_len / spacing) + 1), -math.inf, math.inf
        )
        return front, rear

    def overhang_corners(self) -> tuple[PointSet, PointSet]:
        """The front section's two front corners (planning frame) and the rear section's two rear
        corners (joint frame), each (left, right)."""
        w = self.half_width
        side = np.array([1, -1], np.int8)
        r0 = -(self.rear_wheelbase + self.rear_overhang)
        front = PointSet(
            np.full(2, self.front),
            np.array([w, -w]),
            np.full(2, Part.FRONT_OVERHANG, np.int8),
            side,
            np.zeros(2),
        )
        rear = PointSet(
            np.full(2, r0), np.array([w, -w]), np.full(2, Part.REAR_OVERHANG, np.int8), side, np.zeros(2)
        )
        return front, rear


@dataclass(frozen=True)
class ArticulatedOutlines:
    """An articulated bus's parts at one pose, Cartesian, counter-clockwise (4×2 each) [m]: the two
    sections' bodies and low parts, and the bellows (the convex hull of the front section's rear
    corners and the rear section's front corners)."""

    front: NDArray[np.float64]
    rear: NDArray[np.float64]
    front_low: NDArray[np.float64]
    rear_low: NDArray[np.float64]
    bellows: NDArray[np.float64]


def _rectangle(x0: float, x1: float, half_width: float) -> NDArray[np.float64]:
    """The rectangle x ∈ [x0, x1], |y| ≤ half_width, counter-clockwise (4×2) [m]."""
    w = half_width
    return np.array([[x0, -w], [x1, -w], [x1, w], [x0, w]])


#: Named articulated buses. ``articulated-18m``: after the Mercedes-Benz Citaro G (O 530 G), an 18 m
#: pusher articulated city bus; length 18.125 m, width 2.55 m, wheelbases 5.90 m and 5.99 m (the
#: manufacturer's technical data sheet). The published second wheelbase (middle axle → rear axle,
#: 5.99 m) is split at an assumed joint 1.80 m behind the middle axle (rear-section wheelbase 4.19 m);
#: the front overhang 2.805 m and rear overhang 3.43 m make up the length. docs/articulated.md gives
#: the sources and what is assumed.
ARTICULATED_PRESETS: dict[str, ArticulatedBus] = {"articulated-18m": ArticulatedBus()}

#: Any vehicle the planner takes.
Vehicle = Bus | ArticulatedBus


def vehicle_preset(name: str) -> Vehicle:
    """The rigid (:data:`PRESETS`) or articulated (:data:`ARTICULATED_PRESETS`) bus named ``name``."""
    if name in ARTICULATED_PRESETS:
        return ARTICULATED_PRESETS[name]
    if name in PRESETS:
        return PRESETS[name]
    known = ", ".join(sorted([*PRESETS, *ARTICULATED_PRESETS]))
    raise VehicleError(f"unknown vehicle preset {name!r}; known presets: {known}")
