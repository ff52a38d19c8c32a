"""Lateral corridors along the reference path, checked against closed forms and exact shapely geometry."""

from __future__ import annotations

import math
import time
from types import SimpleNamespace

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from busplan.core.errors import GeometryError, ScenarioError, SettingsError, TimeLimitError
from busplan.core.geometry import ReferencePath
from busplan.planning import corridor_cuts
from busplan.planning import space as planner_space
from busplan.planning.corridors import CorridorKind, Corridors, CorridorSettings
from busplan.planning.space import label_space
from busplan.world import space as world_space
from busplan.world.scenario import Label, Region
from busplan.world.space import LabelledSpace

BODY, WHEELS = CorridorKind.BODY, CorridorKind.WHEELS
H = 0.1  # default grid spacing [m]


def straight_path(length: float = 100.0) -> ReferencePath:
    """The x axis from 0 to ``length``: s = x and e_y = y exactly."""
    x = np.linspace(0.0, length, 51)
    return ReferencePath.from_points(np.c_[x, np.zeros_like(x)])


def band_regions(*obstacles: Region, sweep: bool = True) -> list[Region]:
    """Drivable y ∈ [−2, 2] and (optionally) sweepable y ∈ [−3.5, −2] along x ∈ [−50, 150]."""
    regions = [Region(Label.DRIVABLE, shapely.box(-50, -2, 150, 2))]
    if sweep:
        regions.append(Region(Label.SWEEPABLE, shapely.box(-50, -3.5, 150, -2)))
    return regions + list(obstacles)


def obstacle(poly: shapely.Polygon, side: str | None = None) -> Region:
    return Region(Label.OBSTACLE, poly, side=side)


def build(regions: list[Region], s_min: float = 0.0, s_max: float = 100.0, **kw: float) -> Corridors:
    return Corridors.build(
        label_space(regions),
        straight_path(),
        regions,
        s_min=s_min,
        s_max=s_max,
        settings=CorridorSettings(**kw),
    )


# ---------------------------------------------------------------------- labelled space
def _closed_by_union(polys: list[shapely.Geometry]) -> shapely.Geometry:
    """The definition: the cascaded union, then the closing by SEAM (a disc, then mitred)."""
    u = shapely.union_all(polys)
    return u.buffer(world_space.SEAM).buffer(-world_space.SEAM, join_style="mitre")


@st.composite
def overlapping_polygons(draw: st.DrawFn) -> list[shapely.Geometry]:
    """Rotated boxes, discs and a box with a hole, overlapping or edge to edge."""
    polys: list[shapely.Geometry] = []
    for _ in range(draw(st.integers(1, 6))):
        x, y = draw(st.floats(-20, 20)), draw(st.floats(-5, 5))
        w, h = draw(st.floats(0.5, 15)), draw(st.floats(0.5, 6))
        kind = draw(st.sampled_from(["box", "disc", "holed"]))
        if kind == "disc":
            polys.append(shapely.Point(x, y).buffer(0.5 * w, quad_segs=draw(st.integers(2, 32))))
            continue
        box = shapely.box(x, y, x + w, y + h)
        if kind == "holed":
            box = box.difference(shapely.box(x + 0.25 * w, y + 0.25 * h, x + 0.75 * w, y + 0.75 * h))
        polys.append(shapely.affinity.rotate(box, draw(st.floats(0, 180)), origin=(0, 0)))
    return polys


@settings(max_examples=60, deadline=None)
@given(polys=overlapping_polygons())
def test_closed_union_of_a_collection_is_the_closing_of_the_union(polys: list[shapely.Geometry]) -> None:
    """The planner's dilated collection is the dilated union, and so is the judge's labelling (the
    world's closed union): the routes agree to the chords of the disc (≤ 5 µm; up to 20 µm where
    parts' edges nearly coincide: hypothesis found three unit boxes touching at a vertex 1e-89 m
    from the origin, where GEOS's buffer of the collection and of the union differ by 19.9 µm), and
    the result covers the union but for those chords."""
    fast, ref = planner_space._closed_union(polys), _closed_by_union(polys)
    judges = world_space.closed_union(polys)
    assert fast.is_valid and judges.is_valid
    assert shapely.hausdorff_distance(judges.boundary, ref.boundary) <= 1e-9
    assert shapely.hausdorff_distance(fast.boundary, ref.boundary) <= 2.5e-5
    assert shapely.union_all(polys).buffer(-1e-5).difference(fast).area <= 1e-12


def test_label_space_closes_seams_between_bands_and_keeps_real_gaps() -> None:
    """Bands edge to edge, their shared edge sampled at different points and off by 0.5 mm, merge;
    a 5 mm gap stays unlabelled (obstacle); obstacles are cut out; sweepable = allowed ∖ drivable."""
    lane = shapely.Polygon([(0, -2), (100, -2), (100, 2), *[(x, 2.0) for x in np.linspace(100, 0, 37)]])
    opposite = shapely.Polygon(
        [(0, 2.0005), *[(x, 2.0005) for x in np.linspace(0, 100, 51)], (100, 5), (0, 5)]
    )
    curb = shapely.box(0, -3.5, 100, -2.005)  # 5 mm gap below the lane
    van = shapely.box(40, -1, 48, 1)
    space = label_space(
        [
            Region(Label.DRIVABLE, lane),
            Region(Label.DRIVABLE, opposite),
            Region(Label.SWEEPABLE, curb),
            Region(Label.OBSTACLE, van),
        ]
    )
    expected_drivable = shapely.box(0, -2, 100, 5).difference(van)
    assert space.drivable.symmetric_difference(expected_drivable).area < 1e-6
    assert not space.allowed.contains(shapely.Point(20, -2.0025))  # the real gap
    assert space.allowed.contains(shapely.Point(20, -3.0)) and space.sweepable.contains(
        shapely.Point(20, -3.0)
    )
    assert space.obstacles.equals(van)
    binary = label_space(
        [Region(Label.DRIVABLE, lane), Region(Label.SWEEPABLE, curb)], sweepable_is_obstacle=True
    )
    assert binary.allowed.equals(binary.drivable) and binary.obstacles.contains(shapely.Point(20, -3.0))
    empty = label_space([Region(Label.OBSTACLE, van)])
    assert empty.allowed.is_empty and empty.drivable.is_empty


# ---------------------------------------------------------------------- straight road
def test_straight_band_body_reaches_sweepable_and_wheels_stay_on_drivable() -> None:
    c = build(band_regions(), s_min=-5.0, s_max=105.0)
    assert c.stations[0] == -5.0 and c.stations[-1] == 105.0
    assert np.allclose(np.diff(c.stations), H)
    for kind, (lo, hi) in ((BODY, (-3.5, 2.0)), (WHEELS, (-2.0, 2.0))):
        np.testing.assert_allclose(c.lower(kind), lo, atol=1e-9)
        np.testing.assert_allclose(c.upper(kind), hi, atol=1e-9)
        s = np.random.default_rng(0).uniform(-10.0, 110.0, 1000)  # also outside [s_min, s_max]
        lower, upper = c.bounds(kind, s)
        np.testing.assert_allclose(lower, lo, atol=1e-9)
        np.testing.assert_allclose(upper, hi, atol=1e-9)


@pytest.mark.parametrize("poke", [5e-9, -5e-9])
def test_wheel_corridor_is_clipped_to_the_body_where_their_edges_meet(poke: float) -> None:
    """Drivable and allowed space share an edge, computed separately: the drivable one a few 1e-9 m
    outside (or inside) the allowed one. The wheel corridor stays open, inside both."""
    allowed = shapely.box(-50, -3.5, 150, 2)
    drivable = shapely.box(-50, -2, 150, 2 + poke)
    space = LabelledSpace(allowed, drivable, shapely.Polygon())
    c = Corridors.build(space, straight_path(), (), s_min=0.0, s_max=100.0)
    np.testing.assert_allclose(c.upper(WHEELS), min(2.0, 2.0 + poke), atol=1e-12)
    np.testing.assert_allclose(c.lower(WHEELS), -2.0, atol=1e-12)
    assert (c.upper(WHEELS) <= c.upper(BODY)).all()
    lower, upper = c.bounds(WHEELS, np.linspace(0.0, 100.0, 500))
    assert (lower < upper).all()


def test_without_sweepable_space_one_region_serves_both_kinds(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without sweepable polygons allowed space is drivable space (one geometry), the normals are cut
    with it once, and both kinds' bounds equal, to the bit, those of the same region cut twice, as
    the two kinds' regions were before; with a sweepable band the two regions stay two."""
    curved = ReferencePath.from_points(np.c_[np.linspace(0, 100, 41), 4.0 * np.sin(np.linspace(0, 3, 41))])
    regions = [
        Region(Label.DRIVABLE, shapely.box(-50, -4, 150, 9)),
        obstacle(shapely.box(30, -4, 38, -1.0)),
        obstacle(shapely.Point(70, 6).buffer(1.2)),
    ]
    space = label_space(regions)
    assert space.allowed is space.drivable
    swept = label_space(band_regions())
    assert swept.allowed is not swept.drivable and not shapely.equals_exact(
        swept.allowed, swept.drivable, 0.0
    )

    cut: list[int] = []
    intervals = corridor_cuts.station_intervals

    def counting(geoms, *a):  # type: ignore[no-untyped-def]
        cut.append(len(geoms))
        return intervals(geoms, *a)

    monkeypatch.setattr("busplan.planning.corridors.station_intervals", counting)
    once = Corridors.build(space, curved, regions, s_min=0.0, s_max=100.0)
    monkeypatch.setattr("busplan.planning.corridors._regions", lambda sp: (sp.allowed, sp.drivable))
    twice = Corridors.build(space, curved, regions, s_min=0.0, s_max=100.0)
    assert cut == [1, 2]
    for kind in (CorridorKind.BODY, CorridorKind.WHEELS):
        for x, y in zip(
            (once.lower(kind), once.upper(kind), *once.cell_bounds(kind)),
            (twice.lower(kind), twice.upper(kind), *twice.cell_bounds(kind)),
            strict=True,
        ):
            np.testing.assert_array_equal(x, y)
    assert np.isfinite(once.lower(CorridorKind.BODY)).sum() > 900  # open along the road
    assert np.isinf(once.cell_bounds(CorridorKind.WHEELS)[0]).sum() < 100


def test_bounds_keep_the_query_shape() -> None:
    c = build(band_regions())
    lower, upper = c.bounds(BODY, np.full((3, 4, 5), 50.0))
    assert lower.shape == upper.shape == (3, 4, 5)


@pytest.mark.parametrize("window", [0.0, 0.3])
def test_bounds_between_are_the_tightest_over_every_cell_the_range_meets(window: float) -> None:
    """bounds_between(a, b) = the tightest cell bounds over the cells meeting [a − w, b + w] (counted
    here cell by cell from the per-cell bounds), beside obstacles and outside the grid, in the query's
    shape; bounds(s) where a = b, and bounds_around(s, δ) = bounds_between(s − δ, s + δ)."""
    c = build(
        band_regions(obstacle(shapely.box(30, -3, 34, -1)), obstacle(shapely.box(60, 1.2, 61, 3))),
        window=window,
    )
    rng = np.random.default_rng(1)
    a = rng.uniform(-10.0, 110.0, (40, 25))
    b = a + rng.uniform(0.0, 1.5, a.shape) * (rng.random(a.shape) < 0.8)
    h, n = c.spacing, len(c.stations) - 1
    top = np.nextafter(float(n), 0.0)
    first = np.floor(np.clip((a - c.s_min) / h, 0.0, top) - window / h).astype(int)
    last = np.floor(np.clip((b - c.s_min) / h, 0.0, top) + window / h).astype(int)
    for kind in (BODY, WHEELS):
        cell_lo, cell_hi = c.cell_bounds(kind)
        want_lo, want_hi = np.empty(a.shape), np.empty(a.shape)
        for idx in np.ndindex(a.shape):
            cells = slice(max(first[idx], 0), min(last[idx], n - 1) + 1)
            want_lo[idx], want_hi[idx] = cell_lo[cells].max(), cell_hi[cells].min()
        got_lo, got_hi = c.bounds_between(kind, a, b)
        assert got_lo.shape == a.shape
        np.testing.assert_array_equal(got_lo, want_lo)
        np.testing.assert_array_equal(got_hi, want_hi)
        for got, want in zip(c.bounds_between(kind, a, a), c.bounds(kind, a), strict=True):
            np.testing.assert_array_equal(got, want)
        around = c.bounds_around(kind, a, 0.25)
        for got, want in zip(around, c.bounds_between(kind, a - 0.25, a + 0.25), strict=True):
            np.testing.assert_array_equal(got, want)
    with pytest.raises(GeometryError, match="NaN"):
        c.bounds_around(BODY, np.array([1.0, np.nan]), 0.25)
    with pytest.raises(GeometryError, match="a ≤ b"):
        c.bounds_between(BODY, np.array([2.0]), np.array([1.0]))


def test_region_reaching_past_the_lateral_range_ends_at_the_segment_end() -> None:
    regions = [Region(Label.DRIVABLE, shapely.box(-50, -30, 150, 30))]
    c = build(regions, lateral_range=7.5)
    np.testing.assert_allclose(c.lower(BODY), -7.5, atol=1e-9)
    np.testing.assert_allclose(c.upper(WHEELS), 7.5, atol=1e-9)


# ---------------------------------------------------------------------- circular road
def circle_case(turn: int, R: float, a: float, b: float, lateral_range: float = 12.0) -> tuple:
    """Reference on a circle of radius R about the origin (turn=+1 counter-clockwise, −1 clockwise) and
    the annulus sector between radii R − a and R + b that covers it; returns path, space, corridors."""
    th0, th1 = -0.5 * np.pi, -0.5 * np.pi + turn * 1.2
    th = np.linspace(th0, th1, 200)
    path = ReferencePath.from_points(np.c_[R * np.cos(th), R * np.sin(th)])

    def arc(r: float) -> np.ndarray:
        # vertex angle step with sagitta r(1 − cos(dθ/2)) ≤ 1e-7 m, so chords sit on the circle
        dth = 2.0 * np.arccos(1.0 - 1e-7 / r)
        lo, hi = min(th0, th1) - 0.4, max(th0, th1) + 0.4
        t = np.linspace(lo, hi, int(np.ceil((hi - lo) / dth)) + 1)
        return np.c_[r * np.cos(t), r * np.sin(t)]

    ring = np.vstack([arc(R + b), arc(R - a)[::-1]])
    regions = [Region(Label.DRIVABLE, shapely.Polygon(ring))]
    space = label_space(regions)
    c = Corridors.build(
        space,
        path,
        regions,
        s_min=0.0,
        s_max=path.length,
        settings=CorridorSettings(lateral_range=lateral_range),
    )
    return path, space, c


@pytest.mark.parametrize("turn", [1, -1])
@pytest.mark.parametrize(("a", "b"), [(3.0, 4.0), (1.5, 2.5)])
def test_circular_road_bounds_are_the_radial_offsets_to_the_annulus(turn: int, a: float, b: float) -> None:
    """Normals of a circle are radial: the inner edge is at t = a on the inside, the outer at b outside."""
    _, _, c = circle_case(turn, R=20.0, a=a, b=b)
    inside, outside = a, b
    lo_true, hi_true = (-outside, inside) if turn > 0 else (-inside, outside)
    s = np.random.default_rng(1).uniform(c.s_min, c.s_max, 2000)
    for kind in (BODY, WHEELS):
        np.testing.assert_allclose(c.lower(kind), lo_true, atol=1e-6)
        np.testing.assert_allclose(c.upper(kind), hi_true, atol=1e-6)
        lower, upper = c.bounds(kind, s)
        np.testing.assert_allclose(lower, lo_true, atol=1e-6)
        np.testing.assert_allclose(upper, hi_true, atol=1e-6)


@pytest.mark.parametrize("turn", [1, -1])
def test_inside_of_a_curve_is_cut_at_singular_margin_over_curvature(turn: int) -> None:
    """An annulus reaching almost to the centre (a = 9.5 m, R = 10 m): the inside bound is μ/|κ| = 0.9 R."""
    path, _, c = circle_case(turn, R=10.0, a=9.5, b=2.0)
    cap = 0.9 / np.abs(path.curvature(c.stations))
    inside = c.upper(BODY) if turn > 0 else -c.lower(BODY)
    outside = -c.lower(BODY) if turn > 0 else c.upper(BODY)
    np.testing.assert_allclose(inside, cap, atol=1e-6)
    np.testing.assert_allclose(inside, 9.0, atol=1e-3)
    np.testing.assert_allclose(outside, 2.0, atol=1e-6)


# ---------------------------------------------------------------------- obstacles
def test_box_partly_in_the_lane_tightens_exactly_over_its_extent() -> None:
    """Box x ∈ [20.03, 25.07], y ∈ [0.5, 3]: the upper bound is 0.5 over the box (never looser) and 2
    more than one cell away from it."""
    x0, x1 = 20.03, 25.07
    c = build(band_regions(obstacle(shapely.box(x0, 0.5, x1, 3.0))))
    s = c.stations
    for kind, lo in ((BODY, -3.5), (WHEELS, -2.0)):
        up = c.upper(kind)
        np.testing.assert_allclose(up[(s > x0) & (s < x1)], 0.5, atol=1e-9)
        np.testing.assert_allclose(up[(s < x0) | (s > x1)], 2.0, atol=1e-9)
        q = np.linspace(0.0, 100.0, 100_001)
        lower, upper = c.bounds(kind, q)
        over = (q >= x0) & (q <= x1)
        assert np.all(upper[over] <= 0.5 + 1e-9)
        far = (q < x0 - H) | (q > x1 + H)
        np.testing.assert_allclose(upper[far], 2.0, atol=1e-9)
        np.testing.assert_allclose(lower, lo, atol=1e-9)


@pytest.mark.parametrize(
    ("tri", "kind_bound", "tip"),
    [
        ([(30.03, 2.5), (30.07, 2.5), (30.05, 0.3)], "upper", 0.3),  # from the left, tip at 0.3
        ([(30.03, -4.0), (30.07, -4.0), (30.05, -1.2)], "lower", -1.2),  # from the right
        ([(30.03, 2.5), (30.07, 2.5), (30.05, -1.0)], "upper", -1.0),  # from the left, past the midpoint
    ],
)
def test_thin_spike_between_two_stations_tightens_its_cell_to_the_tip(
    tri: list[tuple[float, float]], kind_bound: str, tip: float
) -> None:
    """The spike crosses neither normal at 30.0 and 30.1, yet the cell [30.0, 30.1] reaches its tip."""
    c = build(band_regions(obstacle(shapely.Polygon(tri))))
    j = int(np.argmin(np.abs(c.stations - 30.0)))
    assert np.all(c.upper(BODY)[j : j + 2] == 2.0) and np.all(c.lower(BODY)[j : j + 2] == -3.5)
    lower, upper = c.bounds(BODY, np.array([30.0, 30.05, 30.0999]))
    got = upper if kind_bound == "upper" else lower
    np.testing.assert_allclose(got, tip, atol=1e-9)
    other = lower if kind_bound == "upper" else upper
    np.testing.assert_allclose(other, -3.5 if kind_bound == "upper" else 2.0, atol=1e-9)
    # the neighbouring cells are untouched
    lower, upper = c.bounds(BODY, np.array([29.95, 30.15]))
    np.testing.assert_allclose(upper, 2.0, atol=1e-9)
    np.testing.assert_allclose(lower, -3.5, atol=1e-9)


def _at(c: Corridors, kind: CorridorKind, s: float) -> tuple[float, float]:
    lower, upper = c.bounds(kind, np.array([s]))
    return float(lower[0]), float(upper[0])


@pytest.mark.parametrize(
    ("y0", "y1", "sweep", "body", "wheels"),
    [
        (-0.5, 1.0, True, (-3.5, -0.5), (-2.0, -0.5)),  # right gap is nearer (0.5 m vs 1 m)
        (-1.0, 0.5, True, (0.5, 2.0), (0.5, 2.0)),  # left gap is nearer
        (-0.5, 0.5, True, (-3.5, -0.5), (-2.0, -0.5)),  # equally near: the wider (right, with sweepable)
        (-0.5, 0.5, False, (0.5, 2.0), (0.5, 2.0)),  # equally near and wide: the left one
    ],
)
def test_obstacle_on_the_centre_line_takes_the_nearest_then_wider_then_left_gap(
    y0: float, y1: float, sweep: bool, body: tuple[float, float], wheels: tuple[float, float]
) -> None:
    c = build(band_regions(obstacle(shapely.box(40.0, y0, 45.0, y1)), sweep=sweep))
    np.testing.assert_allclose(_at(c, BODY, 42.5), body, atol=1e-9)
    np.testing.assert_allclose(_at(c, WHEELS, 42.5), wheels, atol=1e-9)
    np.testing.assert_allclose(_at(c, BODY, 35.0), (-3.5 if sweep else -2.0, 2.0), atol=1e-9)


@pytest.mark.parametrize(
    ("y0", "y1", "side", "body", "wheels"),
    [
        (-0.5, 1.0, "right", (1.0, 2.0), (1.0, 2.0)),  # obstacle kept on the right: pass on its left
        (-1.0, 0.5, "left", (-3.5, -1.0), (-2.0, -1.0)),  # obstacle kept on the left: pass on its right
        (-0.5, 1.0, "left", (-3.5, -0.5), (-2.0, -0.5)),  # agrees with the default choice
    ],
)
def test_side_of_an_obstacle_forces_the_gap(
    y0: float, y1: float, side: str, body: tuple[float, float], wheels: tuple[float, float]
) -> None:
    c = build(band_regions(obstacle(shapely.box(40.0, y0, 45.0, y1), side=side)))
    np.testing.assert_allclose(_at(c, BODY, 42.5), body, atol=1e-9)
    np.testing.assert_allclose(_at(c, WHEELS, 42.5), wheels, atol=1e-9)
    np.testing.assert_allclose(_at(c, BODY, 38.0), (-3.5, 2.0), atol=1e-9)  # no effect off its extent


def test_impossible_side_closes_the_stations() -> None:
    """A kerb-side box y ∈ [−3.5, −1.5] that must stay on the bus's left leaves no gap to its right."""
    c = build(band_regions(obstacle(shapely.box(40.0, -3.5, 45.0, -1.5), side="left")))
    s = c.stations
    over = (s > 40.0) & (s < 45.0)
    away = (s < 40.0 - 1e-6) | (s > 45.0 + 1e-6)  # a normal touching an end face may close too
    for kind in (BODY, WHEELS):
        assert np.all(c.lower(kind)[over] == np.inf) and np.all(c.upper(kind)[over] == -np.inf)
        assert np.all(c.lower(kind)[away] < c.upper(kind)[away])


def test_fully_blocked_road_gives_lower_above_upper() -> None:
    c = build(band_regions(obstacle(shapely.box(60.0, -5.0, 61.0, 5.0))))
    s = c.stations
    blocked = (s > 60.0) & (s < 61.0)
    for kind in (BODY, WHEELS):
        assert np.all(c.lower(kind)[blocked] == np.inf) and np.all(c.upper(kind)[blocked] == -np.inf)
        lower, upper = c.bounds(kind, np.linspace(60.001, 60.999, 200))
        assert np.all(lower > upper)
        lower, upper = c.bounds(kind, np.array([59.0, 62.0]))
        assert np.all(lower < upper)


# ---------------------------------------------------------------------- window
def test_window_takes_the_tightest_cell_bound_over_the_interval() -> None:
    """bounds(s) = max / min of the cell bounds over every cell meeting [s − w, s + w] (brute force)."""
    regions = band_regions(
        obstacle(shapely.box(20.03, 0.5, 25.07, 3.0)),
        obstacle(shapely.Polygon([(30.03, 2.5), (30.07, 2.5), (30.05, 0.3)])),
        obstacle(shapely.box(50.0, -4.0, 50.5, -1.0).buffer(0.2)),
        obstacle(shapely.box(70.0, -5.0, 70.3, 5.0)),
    )
    for w in (0.0, 0.05, 0.37, 2.0):
        c = build(regions, s_min=-3.0, s_max=97.0, window=w)
        edges = c.stations
        q = np.random.default_rng(2).uniform(-6.0, 100.0, 3000)
        q = np.concatenate([q, [c.s_min, c.s_max], np.linspace(15.0, 35.0, 2001) + 1.234e-3])
        for kind in (BODY, WHEELS):
            cl, cu = c.cell_bounds(kind)
            qc = np.clip(q, c.s_min, c.s_max)
            meet = (edges[:-1][None, :] <= qc[:, None] + w) & (edges[1:][None, :] > qc[:, None] - w)
            # at s_max itself the last cell is the one meant
            meet[:, -1] |= qc + w >= c.s_max
            want_lo = np.where(meet, cl[None, :], -np.inf).max(axis=1)
            want_hi = np.where(meet, cu[None, :], np.inf).min(axis=1)
            lower, upper = c.bounds(kind, q)
            np.testing.assert_array_equal(lower, want_lo)
            np.testing.assert_array_equal(upper, want_hi)


# ---------------------------------------------------------------------- soundness
def _random_obstacle(draw: st.DrawFn) -> shapely.Polygon:
    cx = draw(st.floats(2.0, 28.0))
    cy = draw(st.floats(-4.0, 4.0))
    if draw(st.booleans()):
        box = shapely.box(-1, -1, 1, 1)
        box = shapely.affinity.scale(box, draw(st.floats(0.02, 2.0)), draw(st.floats(0.02, 1.5)))
        box = shapely.affinity.rotate(box, draw(st.floats(0.0, 180.0)))
        return shapely.affinity.translate(box, cx, cy)
    pts = [(cx + draw(st.floats(-1.5, 1.5)), cy + draw(st.floats(-1.5, 1.5))) for _ in range(3)]
    tri = shapely.Polygon(pts)
    return tri if tri.area > 1e-4 else shapely.box(cx, cy, cx + 0.1, cy + 0.1)


@st.composite
def straight_scenes(draw: st.DrawFn) -> list[Region]:
    polys = [_random_obstacle(draw) for _ in range(draw(st.integers(1, 4)))]
    regions = [Region(Label.DRIVABLE, shapely.box(-50, -2, 150, 2))]
    regions.append(Region(Label.SWEEPABLE, shapely.box(-50, -3.5, 150, -2)))
    return regions + [obstacle(p) for p in polys]


def _claimed_points(c: Corridors, kind: CorridorKind, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    s = rng.uniform(c.s_min, c.s_max, n)
    lower, upper = c.bounds(kind, s)
    ok = lower < upper  # closed stations are (+inf, −inf); open bounds are finite
    s, lower, upper = s[ok], lower[ok], upper[ok]
    t = lower + rng.uniform(0.0, 1.0, len(s)) * (upper - lower)
    return s, t


@settings(max_examples=25, deadline=None)
@given(regions=straight_scenes(), seed=st.integers(0, 2**31))
def test_corridor_never_claims_space_that_is_not_free(regions: list[Region], seed: int) -> None:
    """Every (s, t) strictly between the bounds maps to a point of the allowed (resp. drivable) space."""
    space = label_space(regions)
    path = straight_path(30.0)
    c = Corridors.build(space, path, regions, s_min=-2.0, s_max=32.0)
    for kind, geom in ((BODY, space.allowed), (WHEELS, space.drivable)):
        s, t = _claimed_points(c, kind, 3000, seed)
        xy = path.to_cartesian(s, t)
        inside = shapely.contains_xy(geom.buffer(1e-6), xy[:, 0], xy[:, 1])
        assert inside.all(), f"{kind}: free space claimed at (s, t) = {s[~inside][:3]}, {t[~inside][:3]}"


def test_on_a_curve_claimed_space_is_free_up_to_the_chord_bend() -> None:
    """On a curve a straight obstacle edge bends in (s, t) between stations by ≈ |κ|(1 − κt)h²/8 (a
    documented limit, leading order for edges along the road); the corridor is free up to twice that
    (here 2 · 0.05 · 1.15 · 0.01 / 8 ≈ 1.4e-4 m)."""
    R = 20.0
    th = np.linspace(-0.5 * np.pi, 0.5 * np.pi, 200)
    path = ReferencePath.from_points(np.c_[R * np.cos(th), R * np.sin(th)])
    road = shapely.Point(0, 0).buffer(R + 3.0, 256).difference(shapely.Point(0, 0).buffer(R - 3.0, 256))
    rng = np.random.default_rng(3)
    obstacles = []
    for ang in np.linspace(-1.2, 1.2, 7):
        r = R + rng.uniform(-2.5, 2.5)
        box = shapely.affinity.rotate(shapely.box(-0.8, -0.3, 0.8, 0.3), rng.uniform(0, 180))
        obstacles.append(obstacle(shapely.affinity.translate(box, r * np.cos(ang), r * np.sin(ang))))
    regions = [Region(Label.DRIVABLE, road), *obstacles]
    space: LabelledSpace = label_space(regions)
    c = Corridors.build(space, path, regions, s_min=0.0, s_max=path.length)
    s, t = _claimed_points(c, BODY, 20_000, 4)
    xy = path.to_cartesian(s, t)
    outside = ~shapely.contains_xy(space.allowed, xy[:, 0], xy[:, 1])
    depth = shapely.distance(shapely.points(xy[outside]), space.allowed)
    bend = 2.0 * (1.0 / R) * (1.0 + 3.0 / R) * H**2 / 8.0
    assert depth.max(initial=0.0) <= bend


def _clothoid(k0: float, k1: float, length: float) -> ReferencePath:
    """A road whose curvature goes linearly from k0 to k1 [1/m] over ``length`` [m] (dense points)."""
    s = np.linspace(0.0, length, 2001)
    heading = k0 * s + 0.5 * (k1 - k0) / length * s**2
    ds = np.diff(s)
    x = np.r_[0.0, np.cumsum(np.cos(0.5 * (heading[1:] + heading[:-1])) * ds)]
    y = np.r_[0.0, np.cumsum(np.sin(0.5 * (heading[1:] + heading[:-1])) * ds)]
    return ReferencePath.from_points(np.c_[x, y])


@pytest.mark.parametrize(
    ("k0", "k1", "length"),
    [
        (1 / 15, 1 / 15, 40.0),
        (-1 / 8, -1 / 8, 20.0),
        (0.0, 0.12, 40.0),
        (0.1, -0.1, 40.0),
        (-0.02, -0.2, 25.0),
    ],
)
def test_a_cell_piece_of_a_straight_edge_lies_within_its_bend_bounds(
    k0: float, k1: float, length: float
) -> None:
    """Each piece of a straight edge between two normals, from its exact crossings (or ends), widened
    by the bend bound on the sides :func:`_bulge` gives, holds the edge's image in (s, t): checked by
    projecting 400 points of the piece, on circles and on roads whose curvature changes (also
    through zero)."""
    path = _clothoid(k0, k1, length)
    stations = np.arange(2.0, length - 2.0 + 1e-9, H)
    f = corridor_cuts.Frame.of(path, stations, 12.0, 0.9)
    rng = np.random.default_rng(11)
    reach = 0.6 / max(abs(k0), abs(k1))
    checked = 0
    for _ in range(300):
        s_mid = rng.uniform(4.0, length - 4.0)
        t_mid = rng.uniform(-reach, reach)
        mid = path.to_cartesian(np.array([s_mid]), np.array([t_mid]))[0]
        angle = rng.uniform(0.0, np.pi)
        half = rng.uniform(0.02, 0.4)
        v = mid - half * np.array([np.cos(angle), np.sin(angle)])
        w = mid + half * np.array([np.cos(angle), np.sin(angle)])
        lam = np.linspace(0.0, 1.0, 4001)
        pts = v + lam[:, None] * (w - v)
        ps, pt = path.to_road(pts)
        (sv, sw), (tv, tw) = path.to_road(np.stack([v, w]))
        for c in range(int((min(sv, sw) - stations[0]) // H), int((max(sv, sw) - stations[0]) // H) + 1):
            lo_s, hi_s = stations[c], stations[c + 1]
            ends = []
            for j, edge_s in ((c, lo_s), (c + 1, hi_s)):
                if min(sv, sw) <= edge_s <= max(sv, sw):
                    found, t = corridor_cuts._normal_crossing(v[0], v[1], w[0], w[1], f.cols, j)
                    assert found
                    ends.append((edge_s, t))
            ends += [(s_end, t_end) for s_end, t_end in ((sv, tv), (sw, tw)) if lo_s <= s_end <= hi_s]
            (sa, ta), (sb, tb) = sorted(ends)[0], sorted(ends)[-1]
            a, b = min(ta, tb), max(ta, tb)
            delta = corridor_cuts._bend(f.kappa_cell[c], a, b, sb - sa, 0.9)
            below, above = corridor_cuts._bulge(f.kappa[c], f.kappa[c + 1], H, a, b, delta)
            inside = (ps >= lo_s) & (ps <= hi_s)
            if inside.sum() < 3:
                continue
            assert pt[inside].min() >= a - below - 1e-9
            assert pt[inside].max() <= b + above + 1e-9
            checked += 1
    assert checked > 300


@pytest.mark.parametrize("seed", range(12))
def test_on_roads_of_changing_curvature_space_claimed_at_the_bounds_is_free(seed: int) -> None:
    """On a road whose curvature changes linearly (|κ| ≤ 0.25 1/m, also through zero), with a lane,
    a kerb and three boxes at random angles, points just inside the bounds (1e-9 m) of both
    corridors map into their region (shapely, no buffer)."""
    rng = np.random.default_rng(seed)
    length = 30.0
    path = _clothoid(*rng.uniform(-0.25, 0.25, 2), length)
    centre = shapely.LineString(path.position(np.linspace(-5.0, length + 5.0, 801)))
    regions = [
        Region(Label.DRIVABLE, centre.buffer(2.0 + rng.uniform(0.0, 1.0), cap_style="flat"), "lane"),
        Region(Label.SWEEPABLE, centre.buffer(3.5, cap_style="flat"), "kerb"),
    ]
    for _ in range(3):
        s0, e0 = rng.uniform(3.0, length - 3.0), rng.uniform(-3.0, 3.0)
        (cx, cy), psi = path.position(s0) + e0 * path.normal(s0), float(path.heading(s0)) + rng.uniform(-1, 1)
        box = shapely.box(-rng.uniform(0.2, 1.5), -0.3, rng.uniform(0.2, 1.5), 0.3)
        box = shapely.affinity.rotate(box, psi, use_radians=True)
        regions.append(obstacle(shapely.affinity.translate(box, cx, cy)))
    space = label_space(regions)
    c = Corridors.build(space, path, regions, s_min=0.0, s_max=length)
    for kind, geom in ((BODY, space.allowed), (WHEELS, space.drivable)):
        s = rng.uniform(c.s_min, c.s_max, 20_000)
        lower, upper = c.bounds(kind, s)
        ok = lower < upper
        s, lower, upper = s[ok], lower[ok], upper[ok]
        t = np.where(rng.random(len(s)) < 0.5, lower + 1e-9, upper - 1e-9)
        xy = path.to_cartesian(s, t)
        inside = shapely.contains_xy(geom, xy[:, 0], xy[:, 1])
        assert inside.all(), f"{kind}: claimed (s, t) = {s[~inside][:3]}, {t[~inside][:3]} not free"


def test_scatter_min_and_max_are_numpys_at_with_repeats_and_nan() -> None:
    rng = np.random.default_rng(5)
    index = rng.integers(0, 40, 500)
    values = rng.normal(size=500)
    values[[3, 77]] = np.nan
    start = rng.normal(size=40)
    start[7] = np.nan
    for ours, theirs in ((corridor_cuts.scatter_min, np.minimum), (corridor_cuts.scatter_max, np.maximum)):
        got, want = start.copy(), start.copy()
        ours(got, index, values)
        with np.errstate(invalid="ignore"):
            theirs.at(want, index, values)
        np.testing.assert_array_equal(got, want)


# ---------------------------------------------------------------------- input errors
@pytest.mark.parametrize(
    "kw",
    [
        {"spacing": 0.0},
        {"lateral_range": -1.0},
        {"window": -0.1},
        {"singular_margin": 1.5},
        {"spacing": np.nan},
    ],
)
def test_invalid_settings_are_rejected(kw: dict[str, float]) -> None:
    with pytest.raises(SettingsError, match=next(iter(kw))):
        CorridorSettings(**kw)


def test_invalid_station_range_and_side_are_rejected() -> None:
    regions = band_regions()
    with pytest.raises(SettingsError, match="s_min < s_max"):
        build(regions, s_min=10.0, s_max=10.0)
    bad = band_regions(obstacle(shapely.box(40.0, -0.5, 45.0, 1.0), side="up"))
    with pytest.raises(ScenarioError, match=r"regions\[2\].*side"):
        build(bad)


def test_small_obstacle_wholly_between_two_stations_caps_the_side_it_lies_on() -> None:
    """A 6 cm box at y ∈ [0.5, 0.8] between the normals at 30.0 and 30.1 (a hole of the allowed set
    that neither normal sees) caps the upper bound of its cell at 0.5."""
    c = build(band_regions(obstacle(shapely.box(30.02, 0.5, 30.08, 0.8))))
    np.testing.assert_allclose(_at(c, BODY, 30.05), (-3.5, 0.5), atol=1e-9)
    np.testing.assert_allclose(_at(c, WHEELS, 30.05), (-2.0, 0.5), atol=1e-9)
    np.testing.assert_allclose(_at(c, BODY, 29.95), (-3.5, 2.0), atol=1e-9)


def u_turn() -> ReferencePath:
    """Branch 1 along y = 0 (x → +), a half circle of radius 5 m, branch 2 along y = 10 (x → −)."""
    th = np.linspace(-0.5 * np.pi, 0.5 * np.pi, 16)[1:-1]
    pts = np.vstack(
        [
            np.c_[np.arange(0.0, 30.01, 1.0), np.zeros(31)],
            np.c_[30.0 + 5.0 * np.cos(th), 5.0 + 5.0 * np.sin(th)],
            np.c_[np.arange(30.0, -0.01, -1.0), np.full(31, 10.0)],
        ]
    )
    return ReferencePath.from_points(pts)


def test_road_coming_back_near_itself_sees_a_vertex_in_both_branches() -> None:
    """U-turn: branch 1 along y = 0 (x → +), branch 2 along y = 10 (x → −), one open plaza around
    both. A thin spike hanging from y = 13 down to y = 6 between stations is nearer to branch 2, yet
    caps branch 1's corridor at its tip (t = 6), and the corridor there is free (shapely)."""
    path = u_turn()
    s_tip_guess = 15.05
    tip = path.position(s_tip_guess) + 6.0 * path.normal(s_tip_guess)
    spike = shapely.Polygon([(tip[0] - 0.02, 13.5), (tip[0] + 0.02, 13.5), tuple(tip)])
    regions = [Region(Label.DRIVABLE, shapely.box(-10, -3, 50, 13)), obstacle(spike)]
    space = label_space(regions)
    c = Corridors.build(space, path, regions, s_min=0.0, s_max=path.length)
    s_tip, e_tip = path.to_road(tip, s_hint=s_tip_guess)
    assert abs(float(s_tip) - s_tip_guess) < 1e-6 and abs(float(e_tip) - 6.0) < 1e-6
    j = int(np.floor((s_tip - c.s_min) / c.spacing))
    assert c.upper(BODY)[j] == pytest.approx(12.0) and c.upper(BODY)[j + 1] == pytest.approx(12.0)
    _, upper = c.bounds(BODY, np.array([s_tip]))
    assert upper[0] == pytest.approx(6.0, abs=1e-6)
    s, t = _claimed_points(c, BODY, 20_000, 5)
    xy = path.to_cartesian(s, t)
    assert shapely.contains_xy(space.allowed.buffer(1e-6), xy[:, 0], xy[:, 1]).all()


def test_nan_query_is_rejected() -> None:
    c = build(band_regions())
    with pytest.raises(GeometryError, match="NaN"):
        c.bounds(BODY, np.array([1.0, np.nan]))


def test_road_coming_back_near_itself_with_a_wide_lateral_range() -> None:
    """The U-turn plaza of the test above with R = 15 m: the stretch of path within reach of the
    spike's vertices runs from branch 1 round the turn into branch 2, yet branch 1 still sees the
    spike's tip (t = 6) and its corridor there is free (shapely)."""
    path = u_turn()
    tip = path.position(15.05) + 6.0 * path.normal(15.05)
    spike = shapely.Polygon([(tip[0] - 0.02, 13.5), (tip[0] + 0.02, 13.5), tuple(tip)])
    regions = [Region(Label.DRIVABLE, shapely.box(-10, -3, 50, 13)), obstacle(spike)]
    space = label_space(regions)
    settings_ = CorridorSettings(lateral_range=15.0, window=1.0)
    c = Corridors.build(space, path, regions, s_min=-4.0, s_max=path.length + 2.0, settings=settings_)
    s_tip = float(path.to_road(tip, s_hint=15.05)[0])
    _, upper = c.bounds(BODY, np.array([s_tip]))
    assert upper[0] == pytest.approx(6.0, abs=1e-6)
    s, t = _claimed_points(c, BODY, 20_000, 6)
    xy = path.to_cartesian(s, t)
    assert shapely.contains_xy(space.allowed.buffer(1e-6), xy[:, 0], xy[:, 1]).all()


# ---------------------------------------------------------------------- deadline
def test_a_passed_deadline_raises_and_an_infinite_one_changes_nothing() -> None:
    regions = band_regions(obstacle(shapely.box(40.0, -0.5, 45.0, 1.0)))
    space, path = label_space(regions), straight_path()
    with pytest.raises(TimeLimitError, match="time limit reached while building corridors"):
        Corridors.build(space, path, regions, s_min=0.0, s_max=100.0, deadline=time.perf_counter() - 1.0)
    a = Corridors.build(space, path, regions, s_min=0.0, s_max=100.0)
    b = Corridors.build(space, path, regions, s_min=0.0, s_max=100.0, deadline=math.inf)
    for kind in (BODY, WHEELS):
        np.testing.assert_array_equal(a.lower(kind), b.lower(kind))
        np.testing.assert_array_equal(a.upper(kind), b.upper(kind))
        for x, y in zip(a.cell_bounds(kind), b.cell_bounds(kind), strict=True):
            np.testing.assert_array_equal(x, y)


def test_the_deadline_is_checked_within_the_foot_point_search(monkeypatch: pytest.MonkeyPatch) -> None:
    """A clock that ticks once per look: the third check is the first step of the foot-point search,
    which on a 300 m road (3000 stations, twelve steps of 7-8 blocks with a deadline) reports the
    stations done so far."""
    ticks = iter(range(1, 100))
    monkeypatch.setattr(corridor_cuts, "time", SimpleNamespace(perf_counter=lambda: float(next(ticks))))
    regions = [Region(Label.DRIVABLE, shapely.box(-50, -2, 350, 2))]
    path = straight_path(300.0)
    with pytest.raises(TimeLimitError, match=r"foot points: s = 0\.00–25\.60 m done"):
        Corridors.build(label_space(regions), path, regions, s_min=0.0, s_max=300.0, deadline=2.5)


@pytest.mark.parametrize(
    ("looks", "done"),
    [
        (0, "nothing"),
        (1, "the obstacles' union"),
        (2, "a dilation"),
        (3, "an erosion"),
        (4, "drivable space"),
        (5, "a dilation"),
        (6, "an erosion"),
        (7, "allowed space"),
    ],
)
def test_the_labelling_looks_at_the_clock_after_every_shapely_call(
    monkeypatch: pytest.MonkeyPatch, looks: int, done: str
) -> None:
    """A clock that ticks once per look, and a deadline after ``looks`` looks: the labelling stops at
    the next look, one shapely call past the deadline at most, and says what it had done; with one
    look more than it takes it ends, with the labelled space of no deadline."""
    ticks = iter(range(1, 100))
    monkeypatch.setattr(planner_space, "time", SimpleNamespace(perf_counter=lambda: float(next(ticks))))
    regions = band_regions(obstacle(shapely.box(40.0, -0.5, 45.0, 1.0)))
    with pytest.raises(TimeLimitError, match=rf"labelling the space \({done} done\)"):
        label_space(regions, deadline=looks + 0.5)
    timed = label_space(regions, deadline=next(ticks) + 8.5)
    untimed = label_space(regions)
    for a, b in ((timed.allowed, untimed.allowed), (timed.drivable, untimed.drivable)):
        assert a.equals_exact(b, 0.0)


def test_a_finite_deadline_is_checked_every_few_metres_of_the_foot_search(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """With a deadline the foot-point search looks at the clock every TIMED_GROUP blocks of stations
    (140 m at h = 0.1 m: 44 blocks, 6 looks), not once per GROUP (one look), and builds the same
    corridors."""
    regions = band_regions(obstacle(shapely.box(40.0, -0.5, 45.0, 1.0)))
    space, path = label_space(regions), straight_path()
    looks: list[str] = []
    check = corridor_cuts.Deadline.check

    def counted(self: corridor_cuts.Deadline, stage: str, s_done: float) -> None:
        looks.append(stage)
        check(self, stage, s_done)

    monkeypatch.setattr(corridor_cuts.Deadline, "check", counted)
    kw = {"s_min": -5.0, "s_max": 135.0}
    untimed = Corridors.build(space, path, regions, **kw)
    assert looks.count("foot points") == 1
    looks.clear()
    timed = Corridors.build(space, path, regions, **kw, deadline=time.perf_counter() + 3600.0)
    blocks = -(-(len(timed.stations)) // corridor_cuts.BLOCK)
    assert looks.count("foot points") == -(-blocks // corridor_cuts.TIMED_GROUP) > 1
    for kind in (BODY, WHEELS):
        np.testing.assert_array_equal(untimed.lower(kind), timed.lower(kind))
        np.testing.assert_array_equal(untimed.upper(kind), timed.upper(kind))
