"""The bus: dimensions, steering limits, presets, and the body points the planner constrains.

Vehicle frame (docs/design.md §1): origin at the rear-axle centre, x forward, y left. The body spans
x ∈ [−rear_overhang, wheelbase + front_overhang], y ∈ [−width/2, width/2]; the wheelbase part is
x ∈ [0, wheelbase]. Mirrors are not modelled (add them to ``width`` if they matter).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from enum import IntEnum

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
        for f in ("wheelbase", "width", "max_curvature", "max_curvature_rate"):
            v = getattr(self, f)
            if not _is_real(v) or not math.isfinite(v) or v <= 0:
                raise VehicleError(f"vehicle {f} must be a positive finite number, got {v!r}")
        for f in ("front_overhang", "rear_overhang"):
            v = getattr(self, f)
            if not _is_real(v) or not math.isfinite(v) or v < 0:
                raise VehicleError(f"vehicle {f} must be a finite number ≥ 0, got {v!r}")

    # ------------------------------------------------------------------ presets
    @classmethod
    def preset(cls, name: str, **overrides: float) -> Bus:
        """A named bus (see :data:`PRESETS`), with optional field overrides."""
        try:
            base = PRESETS[name]
        except KeyError:
            raise VehicleError(
                f"unknown vehicle preset {name!r}; known presets: {', '.join(sorted(PRESETS))}"
            ) from None
        values = {f.name: getattr(base, f.name) for f in fields(cls)}
        unknown = set(overrides) - set(values)
        if unknown:
            raise VehicleError(f"unknown vehicle field(s): {', '.join(sorted(unknown))}")
        values.update(overrides)
        return cls(**values)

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
