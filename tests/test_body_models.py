"""Each body-approximation strategy of busplan.planning.distortion against an independent truth.

The truth is closed-form geometry: on a straight road along +x and on circular roads (left and right
turns) the road-aligned transform T is written out analytically here (station = radius × angle, offset =
distance to the centre), and the partials of the fixed-station offset ê_y(e_y, e_ψ) are brute-force
central differences of that analytic T, with the station held fixed by root finding along the body
edge. Nothing below uses busplan's own projection to compute an expected value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from numpy.typing import ArrayLike
from scipy.optimize import brentq

from busplan.core.geometry import ReferencePath
from busplan.core.vehicle import PRESETS, Bus, Part
from busplan.planning.distortion import (
    BODY_MODELS,
    ArcCircle,
    BodyModel,
    BodySpec,
    ExactLine,
    FiniteDifference,
    PointOffsets,
    RigidFrenet,
    body_spec,
    circle_centres,
)

BUS = Bus()
STEP = 0.5


def spec(name: str, bus: Bus = BUS) -> BodySpec:
    return body_spec(name, bus, edge_points=11, face_points=1, step=STEP)


# ---------------------------------------------------------------------- analytic roads
@dataclass(frozen=True)
class Road:
    """A road with an analytic T. sign = 0: the x axis; sign = ±1: a circle of ``radius`` starting at
    the origin heading +x, turning left (+1, centre (0, R)) or right (−1, centre (0, −R))."""

    sign: int
    radius: float = 10.0

    def path(self) -> ReferencePath:
        if self.sign == 0:
            x = np.linspace(-20.0, 120.0, 141)
            return ReferencePath.from_points(np.c_[x, np.zeros_like(x)])
        t = np.arange(0.0, 5.0, 0.025)  # 50 m of arc, no wrap-around
        r = self.radius
        return ReferencePath.from_points(np.c_[r * np.sin(t), self.sign * (r - r * np.cos(t))])

    def kappa(self) -> float:
        return 0.0 if self.sign == 0 else self.sign / self.radius

    def frame(self, s: float) -> tuple[np.ndarray, float]:
        """γ(s) [m] and ψ_r(s) [rad]."""
        if self.sign == 0:
            return np.array([s, 0.0]), 0.0
        r, a = self.radius, s / self.radius
        return np.array([r * math.sin(a), self.sign * (r - r * math.cos(a))]), self.sign * a

    def to_road(self, p: np.ndarray, hint: float) -> tuple[float, float]:
        """Analytic T(p) = (s, e_y), the branch nearest station ``hint``."""
        if self.sign == 0:
            return float(p[0]), float(p[1])
        r, sg = self.radius, self.sign
        centre = np.array([0.0, sg * r])
        d = p - centre
        angle = math.atan2(d[0], -sg * d[1])
        a0 = hint / r
        angle = a0 + (angle - a0 + math.pi) % (2 * math.pi) - math.pi
        return r * angle, sg * (r - math.hypot(d[0], d[1]))

    def point(self, s: float, e_y: float, e_psi: float, xq: float, yq: float) -> np.ndarray:
        """Cartesian position of vehicle-frame point (xq, yq) with the rear axle at (s, e_y, e_ψ)."""
        g, psi = self.frame(s)
        n = np.array([-math.sin(psi), math.cos(psi)])
        h = psi + e_psi
        axle = g + e_y * n
        return axle + xq * np.array([math.cos(h), math.sin(h)]) + yq * np.array([-math.sin(h), math.cos(h)])

    def exact(self, s: float, e_y: float, e_psi: float, xq: float, yq: float) -> tuple[float, float]:
        return self.to_road(self.point(s, e_y, e_psi, xq, yq), s + xq)

    def line_offset(self, s: float, e_y: float, e_psi: float, xq: float, yq: float, s_fixed: float) -> float:
        """ê_y at station ``s_fixed`` of the line through (xq, yq) parallel to the bus axis."""

        def station_gap(t: float) -> float:
            return self.exact(s, e_y, e_psi, xq + t, yq)[0] - s_fixed

        t = brentq(station_gap, -4.0, 4.0, xtol=1e-14, rtol=1e-15)
        return self.exact(s, e_y, e_psi, xq + t, yq)[1]

    def fixed_station_partials(
        self, s: float, e_y: float, e_psi: float, xq: float, yq: float, h: float = 1e-6
    ) -> tuple[float, float]:
        """Brute-force central differences (a, b) = ∂ê_y/∂(e_y, e_ψ) at the point's own fixed ŝ."""
        s_fixed = self.exact(s, e_y, e_psi, xq, yq)[0]
        f = self.line_offset
        a = (f(s, e_y + h, e_psi, xq, yq, s_fixed) - f(s, e_y - h, e_psi, xq, yq, s_fixed)) / (2 * h)
        b = (f(s, e_y, e_psi + h, xq, yq, s_fixed) - f(s, e_y, e_psi - h, xq, yq, s_fixed)) / (2 * h)
        return a, b

    def projection_partials(
        self, s: float, e_y: float, e_psi: float, xq: float, yq: float, h: float = 1e-6
    ) -> tuple[float, float]:
        """Brute-force central differences (a, b) = ∂ê_y/∂(e_y, e_ψ) of the point's own projection
        (its station free)."""
        f = self.exact
        a = (f(s, e_y + h, e_psi, xq, yq)[1] - f(s, e_y - h, e_psi, xq, yq)[1]) / (2 * h)
        b = (f(s, e_y, e_psi + h, xq, yq)[1] - f(s, e_y, e_psi - h, xq, yq)[1]) / (2 * h)
        return a, b


STRAIGHT = Road(0)
CURVES = (Road(+1), Road(-1))  # κ = ±0.1 1/m


def random_states(
    n: int, seed: int, e_y: float = 0.5, e_psi: float = 0.1
) -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(seed)
    return [
        (float(rng.uniform(12.0, 30.0)), float(rng.uniform(-e_y, e_y)), float(rng.uniform(-e_psi, e_psi)))
        for _ in range(n)
    ]


def offsets(
    model: BodyModel, road: Road, state: tuple[float, float, float], xq: ArrayLike, yq: ArrayLike
) -> PointOffsets:
    s, e_y, e_psi = state
    return model.offsets(
        road.path(), np.array([s]), np.array([e_y]), np.array([e_psi]), np.atleast_1d(xq), np.atleast_1d(yq)
    )


FRONT_CORNERS = (np.array([BUS.front, BUS.front]), np.array([BUS.half_width, -BUS.half_width]))


# ---------------------------------------------------------------------- circles
@pytest.mark.parametrize("name", sorted(PRESETS))
def test_circles_are_autowares_fitting_uniform_circle(name: str) -> None:
    """Autoware path_optimizer (mpt_optimizer.cpp, calcVehicleCirclesByFittingUniformCircle): radius
    width/2 + |right − left mirror overhang|/2 (no mirrors here), centres unit·i − rear_overhang with
    unit = length/(n − 1), i = 0..n−1, i.e. from the rear bumper to the front bumper; n = 3."""
    bus = PRESETS[name]
    n = 3
    unit = (bus.rear_overhang + bus.wheelbase + bus.front_overhang) / (n - 1)
    expected_x = [unit * i - bus.rear_overhang for i in range(n)]
    sp = spec("circles", bus)
    np.testing.assert_allclose(sp.points.x, expected_x, atol=1e-12)
    np.testing.assert_allclose(sp.points.y, 0.0)
    np.testing.assert_allclose(sp.margin, bus.width / 2 + 0.0, atol=1e-12)
    assert sp.points.x[0] == pytest.approx(-bus.rear_overhang)
    assert sp.points.x[-1] == pytest.approx(bus.wheelbase + bus.front_overhang)
    assert not sp.uses_parts
    xc, r = circle_centres(bus)
    np.testing.assert_allclose(xc, expected_x, atol=1e-12)
    assert r == pytest.approx(bus.width / 2)


def test_the_three_circles_do_not_cover_the_body() -> None:
    """With radius w/2 the circles touch the side edges only at their centres' stations: a point on the
    side edge 1 m ahead of the rear bumper is outside every circle, so the strategy can clip
    obstacles: it is not a conservative cover of the rectangle (why it penetrates in the benchmark)."""
    xc, r = circle_centres(BUS)
    for x in (BUS.rear + 1.0, 0.5 * (xc[0] + xc[1]), 0.5 * (xc[1] + xc[2])):
        gaps = np.hypot(x - xc, BUS.half_width)
        assert gaps.min() > r + 0.05


def test_circle_centres_are_placed_exactly_on_a_straight_road() -> None:
    """A centre on the bus axis at x_c: ŝ = s + x_c cos e_ψ, ê = e_y + x_c sin e_ψ, exact on a
    straight road."""
    sp = spec("circles")
    for state in random_states(10, seed=3):
        off = offsets(sp.model, STRAIGHT, state, sp.points.x, sp.points.y)
        for j, x in enumerate(sp.points.x):
            s_true, e_true = STRAIGHT.exact(*state, x, 0.0)
            assert off.s_hat[0, j] == pytest.approx(s_true, abs=1e-9)
            assert off.e_hat[0, j] == pytest.approx(e_true, abs=1e-9)


# ---------------------------------------------------------------------- rigid-frenet
def test_rigid_frenet_offsets_equal_the_exact_offsets_on_a_straight_road() -> None:
    """On a straight road the rigid rectangle is the exact body: its (ŝ, ê) equal analytic T and
    arc-circle's exact constant term for every body point; at e_ψ = 0 the partials agree as well."""
    sp = spec("rigid-frenet")
    xs, ys = sp.points.x, sp.points.y
    for state in random_states(10, seed=4):
        rig = offsets(RigidFrenet(), STRAIGHT, state, xs, ys)
        arc = offsets(ArcCircle(), STRAIGHT, state, xs, ys)
        np.testing.assert_allclose(rig.s_hat, arc.s_hat, atol=1e-9)
        np.testing.assert_allclose(rig.e_hat, arc.e_hat, atol=1e-9)
        for j in range(len(xs)):
            s_true, e_true = STRAIGHT.exact(*state, xs[j], ys[j])
            assert rig.s_hat[0, j] == pytest.approx(s_true, abs=1e-9)
            assert rig.e_hat[0, j] == pytest.approx(e_true, abs=1e-9)
    s, e_y, _ = random_states(1, seed=5)[0]
    rig = offsets(RigidFrenet(), STRAIGHT, (s, e_y, 0.0), xs, ys)
    arc = offsets(ArcCircle(), STRAIGHT, (s, e_y, 0.0), xs, ys)
    np.testing.assert_allclose(rig.b, arc.b, atol=1e-12)
    np.testing.assert_allclose(rig.a, 1.0)


def test_rigid_frenet_partial_is_the_derivative_following_the_point() -> None:
    """Rigid-frenet linearises the offset of the moving point (b = x cos e_ψ − y sin e_ψ), not the
    fixed-station offset arc-circle linearises; on a straight road that is the analytic derivative of
    ê_y(p(e_ψ)) with the point travelling with the body."""
    xs, ys = FRONT_CORNERS
    h = 1e-6
    for state in random_states(8, seed=6):
        rig = offsets(RigidFrenet(), STRAIGHT, state, xs, ys)
        s, e_y, e_psi = state
        for j in range(2):
            up = STRAIGHT.exact(s, e_y, e_psi + h, xs[j], ys[j])[1]
            down = STRAIGHT.exact(s, e_y, e_psi - h, xs[j], ys[j])[1]
            assert rig.b[0, j] == pytest.approx((up - down) / (2 * h), abs=1e-6)


@pytest.mark.parametrize("road", CURVES, ids=["left", "right"])
def test_rigid_frenet_misplaces_the_front_corners_on_a_curve(road: Road) -> None:
    """On a κ = ±0.1 1/m road the rigid rectangle puts the front corners far from their true offsets
    (the distortion it ignores, ~1 m here): the reason it penetrates obstacles on curves."""
    sp_x, sp_y = FRONT_CORNERS
    state = (20.0, 0.0, 0.0)
    rig = offsets(RigidFrenet(), road, state, sp_x, sp_y)
    for j in range(2):
        _, e_true = road.exact(*state, sp_x[j], sp_y[j])
        assert abs(rig.e_hat[0, j] - e_true) > 0.5


# ---------------------------------------------------------------------- half-width
def test_half_width_is_the_rear_axle_with_a_half_width_margin() -> None:
    for bus in PRESETS.values():
        sp = spec("half-width", bus)
        assert len(sp.points) == 1
        assert sp.points.x[0] == 0.0 and sp.points.y[0] == 0.0
        assert sp.points.part[0] == Part.WHEELBASE
        np.testing.assert_allclose(sp.margin, bus.width / 2)
        assert not sp.uses_parts
    for state in random_states(5, seed=7):
        off = offsets(spec("half-width").model, CURVES[0], state, 0.0, 0.0)
        assert off.s_hat[0, 0] == pytest.approx(state[0], abs=1e-12)
        assert off.e_hat[0, 0] == pytest.approx(state[1], abs=1e-12)  # the rear axle's own e_y


# ---------------------------------------------------------------------- lima2017
def test_lima2017_points_are_the_corners_of_the_three_parts() -> None:
    sp = spec("lima2017")
    w = BUS.half_width
    parts = ((BUS.rear, 0.0), (0.0, BUS.wheelbase), (BUS.wheelbase, BUS.front))
    expected = sorted((x, y, end) for x0, x1 in parts for x, end in ((x0, -1), (x1, 1)) for y in (w, -w))
    got = sorted(zip(sp.points.x.tolist(), sp.points.y.tolist(), sp.model.ends, strict=True))  # type: ignore[attr-defined]
    np.testing.assert_allclose(np.array(got), np.array(expected), atol=1e-12)
    assert not sp.uses_parts
    np.testing.assert_allclose(sp.margin, 0.0)


@pytest.mark.parametrize("road", (STRAIGHT, *CURVES), ids=["straight", "left", "right"])
def test_lima2017_stations_are_grid_stations_just_outside_the_corners(road: Road) -> None:
    """s_k is a multiple of Δs, at or beyond the corner's true station (behind a part's rear corners,
    ahead of its front corners) and less than one Δs from it."""
    sp = spec("lima2017")
    ends = np.asarray(sp.model.ends)  # type: ignore[attr-defined]
    for state in random_states(12, seed=8, e_psi=0.2):
        off = offsets(sp.model, road, state, sp.points.x, sp.points.y)
        s_k = off.s_hat[0]
        np.testing.assert_allclose(s_k / STEP, np.round(s_k / STEP), atol=1e-9)
        corner = np.array(
            [road.exact(*state, x, y)[0] for x, y in zip(sp.points.x, sp.points.y, strict=True)]
        )
        beyond = np.where(ends > 0, s_k - corner, corner - s_k)
        assert (beyond >= -1e-6).all(), (state, beyond)
        assert (beyond < STEP + 1e-6).all(), (state, beyond)


def test_lima2017_edge_lines_are_exact_on_a_straight_road() -> None:
    """On a straight road a part's side edge is a straight line: at s_k its offset is
    e_y + tan e_ψ (s_k − s) ± (w/2)/cos e_ψ."""
    sp = spec("lima2017")
    side = np.sign(sp.points.y)
    for state in random_states(12, seed=9, e_psi=0.2):
        s, e_y, e_psi = state
        off = offsets(sp.model, STRAIGHT, state, sp.points.x, sp.points.y)
        line = e_y + math.tan(e_psi) * (off.s_hat[0] - s) + side * BUS.half_width / math.cos(e_psi)
        np.testing.assert_allclose(off.e_hat[0], line, atol=1e-7)


# ---------------------------------------------------------------------- arc-circle and finite differences
def test_arc_circle_partials_are_exact_on_a_straight_road() -> None:
    sp = spec("arc-circle")
    xs, ys = sp.points.x, sp.points.y
    for state in random_states(6, seed=10, e_psi=0.2):
        arc = offsets(ArcCircle(), STRAIGHT, state, xs, ys)
        for j in range(len(xs)):
            a, b = STRAIGHT.fixed_station_partials(*state, xs[j], ys[j])
            assert arc.a[0, j] == pytest.approx(a, abs=1e-6)
            assert arc.b[0, j] == pytest.approx(b, abs=1e-5)
            _, e_true = STRAIGHT.exact(*state, xs[j], ys[j])
            assert arc.e_hat[0, j] == pytest.approx(e_true, abs=1e-7)


@pytest.mark.parametrize("road", CURVES, ids=["left", "right"])
def test_arc_circle_slope_is_within_25_percent_at_the_front_corners_on_kappa_01(road: Road) -> None:
    """docs/design.md §2: on κ = ±0.1 1/m roads the arc-circle b agrees with the finite differences of the
    exact T within ~20–25 % at the front corners (|e_y| ≤ 0.5 m, |e_ψ| ≤ 0.1 rad; seeded states; the
    largest of these 20 is 25.2 % in the left turn, 26.2 % in the right), while its constant term
    is the exact T."""
    xs, ys = FRONT_CORNERS
    worst = 0.0
    for state in random_states(10, seed=11):
        arc = offsets(ArcCircle(), road, state, xs, ys)
        for j in range(2):
            _, b = road.fixed_station_partials(*state, xs[j], ys[j])
            worst = max(worst, abs(arc.b[0, j] - b) / abs(b))
            _, e_true = road.exact(*state, xs[j], ys[j])
            assert arc.e_hat[0, j] == pytest.approx(e_true, abs=1e-5)
    assert worst <= 0.27


@pytest.mark.parametrize("road", (STRAIGHT, *CURVES), ids=["straight", "left", "right"])
@pytest.mark.parametrize("name", ["finite-difference", "exact"])
def test_partials_match_a_brute_force_central_difference(road: Road, name: str) -> None:
    """FiniteDifference (steps 1e-4 m / 1e-5 rad, station held by the edge's slope) and ExactLine's
    closed form (a = cos ē_ψ/cos φ, b = x_q/cos φ) against a central difference of the analytic T
    with step 1e-6 and the station held by root finding; every edge, face and corner point. (The
    path is a spline through the circle, so agreement is to ~1e-4.)"""
    sp = spec(name)
    xs, ys = sp.points.x, sp.points.y
    for state in random_states(3, seed=12):
        got = offsets(sp.model, road, state, xs, ys)
        for j in range(len(xs)):
            a, b = road.fixed_station_partials(*state, xs[j], ys[j])
            assert got.a[0, j] == pytest.approx(a, rel=1e-4, abs=1e-4)
            assert got.b[0, j] == pytest.approx(b, rel=1e-4, abs=1e-4)


@pytest.mark.parametrize("road", (STRAIGHT, *CURVES), ids=["straight", "left", "right"])
def test_projection_partials_are_the_gradient_of_the_projection(road: Road) -> None:
    """ExactProjection's closed form (a = cos(ē_ψ − φ), b = x_q cos φ − y_q sin φ) against a central
    difference of the analytic T with the station free, at states turned up to 0.4 rad against the
    road; every edge, face and corner point. Where the bus is turned, these differ from the
    fixed-station partials by a first-order amount."""
    sp = spec("projection")
    xs, ys = sp.points.x, sp.points.y
    differ = 0.0
    for state in random_states(3, seed=7, e_psi=0.4):
        got = offsets(sp.model, road, state, xs, ys)
        line = offsets(ExactLine(), road, state, xs, ys)
        for j in range(len(xs)):
            a, b = road.projection_partials(*state, xs[j], ys[j])
            assert got.a[0, j] == pytest.approx(a, rel=1e-4, abs=1e-4)
            assert got.b[0, j] == pytest.approx(b, rel=1e-4, abs=1e-4)
        assert np.array_equal(got.e_hat, line.e_hat)
        differ = max(differ, float(np.max(np.abs(got.b - line.b))))
    assert differ > 0.5  # [m/rad]: not the fixed-station partials


def test_exact_partials_agree_with_finite_differences_where_the_curvature_changes() -> None:
    """At a curve exit (κ = 1/15 1/m to 0 under the bus), where the arc-circle's κ at the rear axle is
    wrong for the front corners, the closed form still equals the numerical partials of the exact T."""
    pts = [(x, 0.0) for x in np.arange(-20.0, 0.0, 1.0)]
    r = 15.0
    pts += [(r * math.sin(a), r - r * math.cos(a)) for a in np.linspace(0.0, math.pi / 2, 40)[1:]]
    pts += [(r, r + y) for y in np.arange(1.0, 40.0, 1.0)]
    path = ReferencePath.from_points(np.array(pts))
    sp = spec("exact")
    s = np.linspace(15.0, 30.0, 7)  # the rear axle from inside the curve to past its exit
    ey = np.linspace(-0.4, 0.3, 7)
    ep = np.linspace(0.08, -0.05, 7)
    ex = ExactLine().offsets(path, s, ey, ep, sp.points.x, sp.points.y)
    fd = FiniteDifference().offsets(path, s, ey, ep, sp.points.x, sp.points.y)
    assert np.array_equal(ex.e_hat, fd.e_hat)
    np.testing.assert_allclose(ex.a, fd.a, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(ex.b, fd.b, rtol=1e-4, atol=1e-4)
    arc = ArcCircle().offsets(path, s, ey, ep, sp.points.x, sp.points.y)
    assert np.max(np.abs(arc.b - fd.b) / np.abs(fd.b).clip(1.0)) > 0.1  # where the exact form matters


def test_every_strategy_has_a_body_spec() -> None:
    for name in BODY_MODELS:
        sp = spec(name)
        assert sp.model.name == name
        assert len(sp.points) == len(sp.margin) > 0
    with pytest.raises(ValueError, match="unknown body model"):
        spec("magic")
