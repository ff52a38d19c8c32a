"""Write the bundled example scenarios (examples/*.toml), sorted simple to complex.

Run from the repository root (``.venv/bin/python examples/make_examples.py``); each scenario is written,
loaded back with :func:`busplan.world.scenario.load_scenario` and summarised. Every scenario is a function
with its numbers as keyword parameters, so they are easy to tune; the defaults are the bundled files.

All use the default bus ``citybus-12m`` (length 12 m, width 2.54 m, rear axle 2.66 m ahead of the rear
bumper). Unlabelled space is obstacle, so the regions run from s = −5 m (the rear overhang sticks out
behind s = 0) to length + 15 m.

examples/articulated/ holds the same scenarios for the ``articulated-18m`` bus (its rear bumper is
9.42 m behind the middle axle, so the regions there start at s = −12 m), and two of its own: an
urban right turn that the 12 m bus makes in its lane and the 18 m bus only by sweeping the low outer
curb, and the EU turning-circle test (docs/articulated.md).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from busplan.world.scenario import load_scenario

HERE = Path(__file__).resolve().parent
BEFORE = 5.0  # regions start at s = −BEFORE [m] (12 m for the articulated set)
PRESET = "citybus-12m"  # the vehicle of the scenarios being written
AFTER = 15.0  # regions end at s = length + AFTER [m]
STEP = 1.0  # waypoint spacing [m]

Point = tuple[float, float]


# ---------------------------------------------------------------------- reference geometry
class Route:
    """A polyline of waypoints built from straights and arcs, every ≤ STEP [m]; tracks the pose."""

    def __init__(self, x: float = 0.0, y: float = 0.0, heading: float = 0.0) -> None:
        self.points: list[Point] = [(x, y)]
        self.heading = heading  # [rad]
        self.length = 0.0  # [m]
        self.marks: dict[str, float] = {}  # named stations [m]

    @property
    def end(self) -> Point:
        return self.points[-1]

    def mark(self, name: str) -> Route:
        self.marks[name] = self.length
        return self

    def straight(self, length: float) -> Route:
        """Drive ``length`` [m] straight ahead."""
        n = max(math.ceil(length / STEP), 1)
        x0, y0 = self.end
        c, s = math.cos(self.heading), math.sin(self.heading)
        self.points += [(x0 + c * length * k / n, y0 + s * length * k / n) for k in range(1, n + 1)]
        self.length += length
        return self

    def arc(self, radius: float, angle: float) -> Route:
        """Turn by ``angle`` [rad] (> 0 left, < 0 right) on a circle of ``radius`` [m]."""
        n = max(math.ceil(radius * abs(angle) / STEP), 1)
        x0, y0 = self.end
        side = math.copysign(1.0, angle)  # centre to the left (+1) or right (−1)
        cx, cy = x0 - side * radius * math.sin(self.heading), y0 + side * radius * math.cos(self.heading)
        phi0 = math.atan2(y0 - cy, x0 - cx)
        self.points += [
            (cx + radius * math.cos(phi0 + angle * k / n), cy + radius * math.sin(phi0 + angle * k / n))
            for k in range(1, n + 1)
        ]
        self.heading += angle
        self.length += radius * abs(angle)
        return self

    def sine(self, length: float, amplitude: float, period: float) -> Route:
        """Drive ``length`` [m] with curvature κ(s) = amplitude·sin(2πs/period) [1/m] from here, the
        heading exact (its closed-form integral) and the position by the trapezoidal rule on 0.1 m
        steps, a waypoint every STEP."""
        fine = np.linspace(0.0, length, max(math.ceil(length / 0.1), 1) + 1)
        heading = self.heading + amplitude * period / (2 * math.pi) * (
            1.0 - np.cos(2 * math.pi * fine / period)
        )
        step = np.diff(fine)
        x0, y0 = self.end
        x = x0 + np.concatenate([[0.0], np.cumsum(step * 0.5 * (np.cos(heading[1:]) + np.cos(heading[:-1])))])
        y = y0 + np.concatenate([[0.0], np.cumsum(step * 0.5 * (np.sin(heading[1:]) + np.sin(heading[:-1])))])
        every = max(round(STEP / 0.1), 1)
        keep = np.unique(np.r_[np.arange(every, len(fine), every), len(fine) - 1])
        self.points += [(float(x[k]), float(y[k])) for k in keep]
        self.heading = float(heading[-1])
        self.length += length
        return self


# ---------------------------------------------------------------------- TOML writing
def _num(v: float) -> str:
    r = round(v, 4)
    return repr(0.0 if r == 0 else r)


def _pairs(points: Iterable[Point], per_line: int = 5, indent: str = "    ") -> str:
    items = [f"[{_num(x)}, {_num(y)}]" for x, y in points]
    lines = [", ".join(items[i : i + per_line]) for i in range(0, len(items), per_line)]
    return "[\n" + ",\n".join(indent + line for line in lines) + ",\n]"


def band(label: str, from_s: float, to_s: float, right: float, left: float, name: str) -> str:
    return (
        f'[[regions]]\nlabel = "{label}"\nname = "{name}"\n'
        f"band = {{ from_s = {_num(from_s)}, to_s = {_num(to_s)}, "
        f"right = {_num(right)}, left = {_num(left)} }}\n"
    )


def polygon(label: str, points: Sequence[Point], name: str, side: str | None = None) -> str:
    extra = f'side = "{side}"\n' if side else ""
    return f'[[regions]]\nlabel = "{label}"\nname = "{name}"\n{extra}polygon = {_pairs(points, 4, "  ")}\n'


def scenario(
    name: str, description: str, route: Route, regions: Sequence[str], curvature: float = 0.0
) -> str:
    head = (
        f"# Generated by examples/make_examples.py; edit the generator, not this file.\n"
        f'name = "{name}"\ndescription = "{description}"\n\n'
        f'[vehicle]\npreset = "{PRESET}"\n\n'
        f"[reference]  # lane centre, {route.length:.2f} m\npoints = {_pairs(route.points)}\n\n"
        f"[start]\nlateral_offset = 0.0\nheading_error = 0.0\ncurvature = {_num(curvature)}\n\n"
    )
    return head + "\n".join(regions)


def whole(route: Route) -> tuple[float, float]:
    """Stations [m] that cover the bus at both ends of the route."""
    return -BEFORE, route.length + AFTER


def rectangle(centre: Point, heading: float, length: float, width: float) -> list[Point]:
    """Corners of a length × width [m] rectangle centred at ``centre``, long side along ``heading`` [rad]."""
    c, s = math.cos(heading), math.sin(heading)
    a, b = length / 2, width / 2
    return [
        (centre[0] + c * u - s * v, centre[1] + s * u + c * v)
        for u, v in ((-a, -b), (a, -b), (a, b), (-a, b))
    ]


# ---------------------------------------------------------------------- the scenarios
def straight_stopped_vehicle(
    length: float = 80.0,
    obstacle_x: tuple[float, float] = (35.0, 45.0),
    obstacle_y: tuple[float, float] = (-3.0, -0.6),
) -> str:
    route = Route().straight(length)
    s0, s1 = whole(route)
    (x0, x1), (y0, y1) = obstacle_x, obstacle_y
    return scenario(
        "straight-stopped-vehicle",
        "A straight two-lane street with a vehicle stopped in the bus's lane: the bus must shift left "
        "into the opposite lane to pass it.",
        route,
        [
            band("drivable", s0, s1, -2.0, 2.0, "lane"),
            band("drivable", s0, s1, 2.0, 5.5, "opposite lane"),
            band("sweepable", s0, s1, -3.5, -2.0, "curb and sidewalk"),
            polygon("obstacle", [(x0, y0), (x1, y0), (x1, y1), (x0, y1)], "stopped vehicle"),
        ],
    )


def right_turn(
    approach: float = 25.0,
    radius: float = 12.0,
    exit_length: float = 25.0,
    inner_curb: float = 4.0,
    widening: float = 0.6,
    outer_curb: float = 4.5,
) -> str:
    """``widening`` [m]: the lane is widened on the outside of the turn (as urban corners are), since a
    12 m bus's wheelbase needs 3.83 m of a 12 m radius turn with the rear axle on the lane centre.
    ``outer_curb`` [m]: a low curb (painted island) on the outside of the turn up to this offset,
    which the front overhang sweeps (it swings out ~3.9 m from the lane centre); beyond, high curb."""
    route = Route().straight(approach).mark("arc").arc(radius, -math.pi / 2).mark("arc_end")
    route.straight(exit_length)
    s0, s1 = whole(route)
    a, b = route.marks["arc"], route.marks["arc_end"]
    return scenario(
        "right-turn",
        "A 90-degree urban right turn on a 12 m radius: the wheels stay in the (widened) lane while the "
        "front overhang sweeps the low outer curb; high curbs beyond.",
        route,
        [
            band("drivable", s0, s1, -2.0, 2.0, "lane"),
            band("drivable", a - 3.0, b + 3.0, 2.0, 2.0 + widening, "lane widening in the turn"),
            band("sweepable", a - 3.0, b + 3.0, 2.0 + widening, outer_curb, "low outer curb"),
            band("sweepable", a - 3.0, b + 3.0, -inner_curb, -2.0, "low inner curb"),
            band("sweepable", s0, a - 3.0, -2.5, -2.0, "curb strip before the turn"),
            band("sweepable", b + 3.0, s1, -2.5, -2.0, "curb strip after the turn"),
            band("drivable", s0, a, 2.0, 5.5, "opposite lane before the turn"),
            band("drivable", b, s1, 2.0, 5.5, "opposite lane after the turn"),
        ],
    )


def u_road(straight: float = 20.0, radius: float = 15.0, half_width: float = 2.8) -> str:
    route = Route().straight(straight).arc(radius, math.pi).straight(straight)
    s0, s1 = whole(route)
    return scenario(
        "u-road",
        "A 5.6 m wide U-shaped road around a 15 m radius with no sweepable space: the body needs the "
        "whole road in the turn, so the bus must take it on the inside.",
        route,
        [band("drivable", s0, s1, -half_width, half_width, "road")],
    )


def s_bend(straight: float = 15.0, radius: float = 20.0, angle_deg: float = 45.0) -> str:
    angle = math.radians(angle_deg)
    route = Route().straight(straight).arc(radius, angle).arc(radius, -angle).straight(straight)
    s0, s1 = whole(route)
    return scenario(
        "s-bend",
        "An S-bend (left then right, 20 m radius, 45 degrees each) with low curbs on both sides that the "
        "overhangs may sweep.",
        route,
        [
            band("drivable", s0, s1, -2.0, 2.0, "lane"),
            band("sweepable", s0, s1, -3.0, -2.0, "right curb"),
            band("sweepable", s0, s1, 2.0, 3.0, "left curb"),
        ],
    )


def tight_passage(
    straight: float = 20.0,
    radius: float = 40.0,
    angle_deg: float = 60.0,
    lane: tuple[float, float] = (-1.9, 1.9),
    curb_right: float = -3.4,
    obstacle_length: float = 10.0,
    obstacle_width: float = 2.5,
    obstacle_right: float = 1.2,
) -> str:
    """``obstacle_right`` [m]: the smallest lateral offset of the stopped vehicle (its closest approach
    to the lane centre). The vehicle is a rigid rectangle aligned with the road tangent in the middle
    of the arc; on the curve its corners reach nearer the lane centre than its middle, so the
    rectangle is placed for its corners to be at ``obstacle_right``."""
    angle = math.radians(angle_deg)
    route = Route().straight(straight).mark("arc").arc(radius, angle).straight(straight)
    s0, s1 = whole(route)
    # centre of the arc and the rectangle's near-edge distance from it (corners at radius − obstacle_right)
    phi = -math.pi / 2 + angle / 2  # polar angle of the arc's midpoint about the arc centre (0, radius)
    centre_x, centre_y = straight, radius
    near = math.sqrt((radius - obstacle_right) ** 2 - (obstacle_length / 2) ** 2)
    mid = near - obstacle_width / 2  # distance from the arc centre to the rectangle centre
    middle = (centre_x + mid * math.cos(phi), centre_y + mid * math.sin(phi))
    rect = rectangle(middle, angle / 2, obstacle_length, obstacle_width)
    return scenario(
        "tight-passage",
        "A left curve with a vehicle stopped on the left of the lane (after Fig. 9 of the paper): the "
        "gap beside it is wider than the bus but narrower than its body sweeps on the curve, so the "
        "front overhang must sweep the low right curb.",
        route,
        [
            band("drivable", s0, s1, lane[0], lane[1], "lane"),
            band("sweepable", s0, s1, curb_right, lane[0], "low right curb"),
            polygon("obstacle", rect, "stopped vehicle", side="left"),
        ],
    )


def turn(radius: float = 25.0, half_width: float = 1.75, curb: float = 6.0, angle_deg: float = 90.0) -> str:
    """The paper's Fig. 8 set-up: a left turn in a 3.5 m lane with sweepable space on both sides, so the
    effect of the wheelbase constraint and the overhang cost on the body's exit can be measured."""
    route = Route().straight(25.0).arc(radius, math.radians(angle_deg)).straight(25.0)
    s0, s1 = whole(route)
    return scenario(
        "turn",
        "A 90-degree left turn on a 25 m radius in a 3.5 m lane with low curbs on both sides (after "
        "Fig. 8 of the paper): how far the body leaves the lane with and without the wheelbase "
        "constraint and the overhang cost.",
        route,
        [
            band("drivable", s0, s1, -half_width, half_width, "lane"),
            band("sweepable", s0, s1, -curb, -half_width, "right curb"),
            band("sweepable", s0, s1, half_width, curb, "left curb"),
        ],
    )


def sqp_convergence(
    radius: float = 15.0,
    half_width: float = 3.5,
    van: tuple[float, float] = (-4.5, -1.0),
    van_length: float = 8.0,
) -> str:
    """The paper's Fig. 10 set-up: a van parked on the outside of a tight left turn, so the first
    linearisation (around the lane centre) is far from the solution and early SQP iterates clip it."""
    route = Route().straight(20.0).mark("arc").arc(radius, math.pi / 2).straight(20.0)
    s0, s1 = whole(route)
    mid = route.marks["arc"] + radius * math.pi / 4
    return scenario(
        "sqp-convergence",
        "A van parked on the outside of a 15 m radius left turn (after Fig. 10 of the paper): early "
        "SQP iterates clip it, the converged path clears it.",
        route,
        [
            band("drivable", s0, s1, -half_width, half_width, "road"),
            band("obstacle", mid - van_length / 2, mid + van_length / 2, van[0], van[1], "parked van"),
        ],
    )


def junction_right_turn(
    approach: float = 30.0,
    radius: float = 14.0,
    lane: tuple[float, float] = (-1.75, 1.75),
    widening: float = 1.2,
    inner_widening: float = 0.6,
    low_curb: float = 1.5,
) -> str:
    """An urban right turn from one 3.5 m lane into another, the corner widened by ``widening`` [m] on
    the outside and ``inner_widening`` [m] on the inside, a low curb (``low_curb`` [m] wide) beyond the
    outer edge and high kerbs (obstacle) beyond that and inside. Sized so that the 12 m bus's body
    stays in the lane while the 18 m bus's rear section, tracking inside, pushes the bus outwards until
    its front overhang sweeps the low curb."""
    route = Route().straight(approach).mark("arc").arc(radius, -math.pi / 2).mark("arc_end")
    route.straight(approach)
    s0, s1 = whole(route)
    a, b = route.marks["arc"], route.marks["arc_end"]
    out = lane[1] + widening
    return scenario(
        "junction-right-turn",
        "An urban right turn on a 14 m radius between 3.5 m lanes, the corner widened: the 12 m bus "
        "keeps its body in the lane, the 18 m bus only makes it by sweeping the low outer curb with its "
        "front overhang (refused when the curb counts as obstacle).",
        route,
        [
            band("drivable", s0, s1, lane[0], lane[1], "lane"),
            band("drivable", a - 6.0, b + 6.0, lane[1], out, "corner widening (outside)"),
            band("drivable", a - 6.0, b + 6.0, lane[0] - inner_widening, lane[0], "corner widening (inside)"),
            band("sweepable", a - 6.0, b + 6.0, out, out + low_curb, "low outer curb"),
        ],
    )


def turning_circle(
    outer: float = 12.5, inner: float = 5.3, radius: float = 7.64, behind: float = 10.0
) -> str:
    """The EU turning-circle test (Directive 96/53/EC, UN R107): the bus drives a full circle within a
    ring of ``outer`` and ``inner`` radius [m]. The reference is a circle of ``radius`` [m] (the middle
    axle's steady radius, docs/articulated.md); the bus starts ``behind`` [m] along it in a steady
    turn (the rear section on the circle), and the circle runs on until the middle axle has turned
    more than 360° when the front bumper reaches its end."""
    front = 5.90 + 2.805  # the articulated-18m's front bumper ahead of the middle axle [m]
    arc = behind + 2.0 * math.pi * radius + front + 1.0
    route = Route(0.0, -radius, 0.0).arc(radius, arc / radius)
    ring = 180

    def circle(r: float) -> list[Point]:
        return [
            (r * math.cos(2 * math.pi * k / ring), r * math.sin(2 * math.pi * k / ring)) for k in range(ring)
        ]

    text = scenario(
        "turning-circle",
        "The EU turning-circle test: a full circle inside a ring of 12.5 m outer and 5.3 m inner radius "
        "(Directive 96/53/EC, UN R107), the middle axle on a 7.64 m circle, starting in a steady turn.",
        route,
        [
            polygon("drivable", circle(outer), "ring (outer circle 12.5 m)"),
            polygon("obstacle", circle(inner), "inner circle 5.3 m"),
        ],
        curvature=1.0 / radius,
    )
    return text.replace("curvature = ", f"station = {_num(behind)}\ncurvature = ", 1)


def sine_road(
    length: float = 1000.0, amplitude: float = 0.04, period: float = 120.0, width: float = 5.0
) -> str:
    """A road ``width`` [m] wide, all drivable, whose centre's curvature varies as
    amplitude·sin(2πs/period) [1/m] over ``length`` [m]: the length series of
    benchmarks/bench_suite.py (not a bundled example)."""
    route = Route().sine(length, amplitude, period)
    s0, s1 = whole(route)
    return scenario(
        f"sine-road-{length:g}",
        f"A {width:g} m road of sinusoidal curvature (±{amplitude:g} 1/m, period {period:g} m).",
        route,
        [band("drivable", s0, s1, -width / 2, width / 2, "road")],
    )


EXAMPLES = {
    "straight_stopped_vehicle": straight_stopped_vehicle,
    "right_turn": right_turn,
    "u_road": u_road,
    "s_bend": s_bend,
    "tight_passage": tight_passage,
    "turn": turn,
    "sqp_convergence": sqp_convergence,
}


# ---------------------------------------------------------------------- bus stops (examples/stops/)
def stop_table(kerb: Sequence[Point], marker: Point, side: str = "right", extra: str = "") -> str:
    """The [stop] table of a scenario (docs/scenario-format.md)."""
    return (
        f'[stop]\nkerb = {_pairs(kerb, 4, "  ")}\nside = "{side}"\n'
        f"marker = [{_num(marker[0])}, {_num(marker[1])}]\n{extra}\n"
    )


def with_stop(text: str, stop: str) -> str:
    """``text`` with the [stop] table before its regions."""
    head, sep, regions = text.partition("[[regions]]")
    return head + stop + sep + regions


def platform_region(along: tuple[float, float], kerb_y: float) -> str:
    """The platform behind a straight kerb at y = ``kerb_y`` over x ∈ ``along`` [m], 3 m deep: an obstacle."""
    x0, x1 = along
    return polygon(
        "obstacle", [(x0, kerb_y), (x1, kerb_y), (x1, kerb_y - 3.0), (x0, kerb_y - 3.0)], "platform"
    )


def kerbside_stop(
    length: float = 110.0, marker: float = 60.0, lane: float = 3.25, parking: float = 2.2,
    behind: tuple[float, float] = (5.0, 12.0), ahead: tuple[float, float] = (75.0, 80.0),
    platform: tuple[float, float] = (46.0, 64.0),
) -> str:  # fmt: skip
    """A kerbside stop on a straight street: the bus leaves its 3.25 m lane, docks at the kerb of the
    2.2 m parking lane between two parked cars, and pulls out; the platform (obstacle) lies behind
    the kerb. ``behind``/``ahead``: the parked cars' extent along the street [m]."""
    route = Route().straight(length)
    s0, s1 = whole(route)
    half = lane / 2
    kerb_y = -(half + parking)
    car = (kerb_y + 0.125, kerb_y + 1.925)
    return with_stop(
        scenario(
            "kerbside-stop",
            "A kerbside stop on a straight street with cars parked before and after it: the bus leaves its "
            "3.25 m lane, docks within 5 cm of the platform kerb with its front door at the marker, and "
            "pulls out without its tail swinging over the platform.",
            route,
            [
                band("drivable", s0, s1, -half, half + lane, "lane and opposite lane"),
                band("drivable", s0, s1, kerb_y, -half, "parking lane"),
                platform_region(platform, kerb_y),
                polygon(
                    "obstacle",
                    [(behind[0], car[0]), (behind[1], car[0]), (behind[1], car[1]), (behind[0], car[1])],
                    "parked car behind the stop",
                ),
                polygon(
                    "obstacle",
                    [(ahead[0], car[0]), (ahead[1], car[0]), (ahead[1], car[1]), (ahead[0], car[1])],
                    "parked car after the stop",
                ),
            ],
        ),
        stop_table([(platform[0], kerb_y), (platform[1], kerb_y)], (marker, kerb_y)),
    )


def layby_stop(
    length: float = 120.0,
    lane: float = 3.25,
    depth: float = 3.0,
    entry: tuple[float, float] = (15.0, 35.0),
    exit_: tuple[float, float] = (85.0, 100.0),
    marker: float = 80.0,
    platform: tuple[float, float] = (66.0, 82.0),
) -> str:
    """A stop in a lay-by: a bay ``depth`` [m] deep beside the lane, an entry taper over ``entry`` and
    an exit taper over ``exit_`` (stations [m]); the platform behind the bay's kerb."""
    route = Route().straight(length)
    s0, s1 = whole(route)
    half = lane / 2
    kerb_y = -(half + depth)
    bay = [(entry[0], -half), (entry[1], kerb_y), (exit_[0], kerb_y), (exit_[1], -half)]
    return with_stop(
        scenario(
            "layby-stop",
            "A stop in a 3 m deep lay-by with entry and exit tapers: the bus leaves its lane along the entry "
            "taper, docks within 5 cm of the platform kerb, and leaves along the exit taper.",
            route,
            [
                band("drivable", s0, s1, -half, half + lane, "lane and opposite lane"),
                polygon("drivable", bay, "lay-by with its tapers"),
                platform_region(platform, kerb_y),
            ],
        ),
        stop_table([(platform[0], kerb_y), (platform[1], kerb_y)], (marker, kerb_y)),
    )


def curved_stop(
    kerb_radius: float = 60.0, lane: float = 3.25, stop_lane: float = 2.0, angle_deg: float = 70.0
) -> str:
    """A stop on a curved kerb: a right-hand curve whose inside kerb has radius ``kerb_radius`` [m],
    with a ``stop_lane`` [m] wide kerbside lane. A straight 12 m body cannot follow a 60 m arc within
    5 cm at two doors 5.4 m apart (docs/bus-stops.md), so this stop allows a 10 cm gap and 3°."""
    centre = kerb_radius + stop_lane + lane / 2  # the lane centre's radius
    angle = math.radians(angle_deg)
    route = Route().straight(20.0).mark("arc").arc(centre, -angle).mark("arc_end").straight(20.0)
    s0, s1 = whole(route)
    half = lane / 2
    cx, cy = 20.0, -centre  # the centre of the arc
    phis = np.linspace(math.radians(90.0) - math.radians(18.0), math.radians(90.0) - math.radians(34.0), 17)
    kerb = [(cx + kerb_radius * math.cos(p), cy + kerb_radius * math.sin(p)) for p in phis]
    outer = [
        (cx + (kerb_radius - 3.0) * math.cos(p), cy + (kerb_radius - 3.0) * math.sin(p)) for p in phis[::-1]
    ]
    pm = math.radians(90.0) - math.radians(31.0)
    marker = (cx + kerb_radius * math.cos(pm), cy + kerb_radius * math.sin(pm))
    return with_stop(
        scenario(
            "curved-stop",
            "A stop on the inside kerb of a right-hand curve (kerb radius 60 m): the bus docks along the "
            "arc, its doors within 10 cm of the kerb (a straight body cannot keep both within 7 cm on this "
            "arc), and pulls out.",
            route,
            [
                band("drivable", s0, s1, -half, half + lane, "lane and opposite lane"),
                band("drivable", s0, s1, -half - stop_lane, -half, "kerbside lane"),
                polygon("obstacle", kerb + outer, "platform"),
            ],
        ),
        stop_table(kerb, marker, extra="gap = [0.0, 0.10]\nheading_tolerance = 0.0524  # 3°"),
    )


STOP_EXAMPLES = {"kerbside_stop": kerbside_stop, "layby_stop": layby_stop, "curved_stop": curved_stop}

#: The articulated set: every example, and two of its own.
ARTICULATED_EXAMPLES = {
    **EXAMPLES,
    "junction_right_turn": junction_right_turn,
    "turning_circle": turning_circle,
}


#: Origin of the recorded example's GPX track (lat, lon) [deg]: Stockholm.
TRACE_ORIGIN = (59.3293, 18.0686)


def recorded_turn(folder: Path, radius: float = 20.0, half_width: float = 2.0, kerb: float = 1.5) -> Path:
    """A right turn as a GPS recording would give it: a GPX track every 0.1 m along 30 m straight, a
    90° arc of ``radius`` [m] and 30 m straight, with uniform noise of ±2 cm (seed 24) in x and y,
    and its scenario: the track smoothed within 5 cm, a lane of ±``half_width`` [m] and a low kerb
    strip of ``kerb`` [m] on both sides (sweepable). Writes ``recorded_turn.gpx`` and returns the
    scenario's path."""
    from busplan.world.traces import unproject

    s = np.arange(0.0, 60.0 + radius * math.pi / 2 + 1e-9, 0.1)
    a, b = 30.0, 30.0 + radius * math.pi / 2
    phi = np.clip((s - a) / radius, 0.0, math.pi / 2)
    x = np.where(s < a, s, a + radius * np.sin(phi))
    y = np.where(s < a, 0.0, -radius * (1.0 - np.cos(phi)))
    after = s > b
    x = np.where(after, a + radius, x)
    y = np.where(after, -radius - (s - b), y)
    rng = np.random.default_rng(24)
    xy = np.column_stack([x, y]) + rng.uniform(-0.02, 0.02, (len(s), 2))
    ll = unproject(xy, TRACE_ORIGIN)
    points = "".join(f'      <trkpt lat="{la:.9f}" lon="{lo:.9f}"/>\n' for la, lo in ll)
    (folder / "recorded_turn.gpx").write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<gpx version="1.1" creator="examples/make_examples.py" xmlns="http://www.topografix.com/GPX/1/1">\n'
        "  <trk>\n    <name>recorded right turn</name>\n    <trkseg>\n"
        f"{points}    </trkseg>\n  </trk>\n</gpx>\n",
        encoding="utf-8",
    )
    path = folder / "recorded_turn.toml"
    end = float(s[-1]) + AFTER
    path.write_text(
        "# Generated by examples/make_examples.py; edit the generator, not this file.\n"
        'name = "recorded-turn"\n'
        f'description = "A {radius:g} m right turn recorded as a GPS track every 0.1 m with 2 cm of noise, '
        'smoothed within 5 cm: the wheels stay in the lane, the overhangs may sweep the low kerbs."\n\n'
        f'[vehicle]\npreset = "{PRESET}"\n\n'
        f'[reference]\nfile = "recorded_turn.gpx"\norigin = [{TRACE_ORIGIN[0]}, {TRACE_ORIGIN[1]}]\n'
        "smoothing = 0.05\n\n"
        + band("drivable", -BEFORE, end, -half_width, half_width, "lane")
        + "\n"
        + band("sweepable", -BEFORE, end, -half_width - kerb, -half_width, "right kerb")
        + "\n"
        + band("sweepable", -BEFORE, end, half_width, half_width + kerb, "left kerb"),
        encoding="utf-8",
    )
    return path


def main(argv: Sequence[str] | None = None) -> None:
    global BEFORE, PRESET
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE, help="output directory (default: examples/)")
    args = parser.parse_args(argv)
    for folder, preset, before, examples in (
        (args.out, "citybus-12m", 5.0, EXAMPLES),
        (args.out / "articulated", "articulated-18m", 12.0, ARTICULATED_EXAMPLES),
        (args.out / "stops", "citybus-12m", 12.0, STOP_EXAMPLES),
    ):
        PRESET, BEFORE = preset, before
        folder.mkdir(exist_ok=True)
        for stem, make in examples.items():
            path = folder / f"{stem}.toml"
            path.write_text(make(), encoding="utf-8")
            sc = load_scenario(path)
            summary = f"{sc.reference.length:.2f} m, {len(sc.regions)} regions"
            print(f"{path}: {sc.name}: {summary} — {sc.description}")
    PRESET, BEFORE = "citybus-12m", 5.0
    (args.out / "traces").mkdir(exist_ok=True)
    path = recorded_turn(args.out / "traces")
    sc = load_scenario(path)
    print(f"{path}: {sc.name}: {sc.reference.length:.2f} m, {len(sc.regions)} regions — {sc.description}")


if __name__ == "__main__":
    main()
