"""The judge's compiled test of the articulated bus's bellows (convex quadrilaterals) against a region,
checked against GEOS (shapely) on random quadrilaterals and regions."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from busplan.judge.articulated import _convex_order, bellows_clearance, bellows_depth, quads_inside
from busplan.judge.geometry import Region


def _region(rng: np.random.Generator) -> shapely.Geometry:
    """A street-like region: a 40 m × 16 m box with a curved road cut out of a kerb, less a few
    random obstacles (holes, and pieces that touch the outer boundary)."""
    base = shapely.box(0.0, 0.0, 40.0, 16.0)
    t = np.linspace(0.0, 40.0, 81)
    kerb = shapely.LineString(np.c_[t, 13.0 + 1.5 * np.sin(t / 6.0 + rng.uniform(0, 6))]).buffer(1.2)
    holes = [
        shapely.Point(rng.uniform(2, 38), rng.uniform(2, 12)).buffer(rng.uniform(0.3, 1.5), quad_segs=3)
        for _ in range(6)
    ]
    return shapely.difference(base, shapely.union_all([kerb, *holes]))


def _quads(rng: np.random.Generator, n: int) -> np.ndarray:
    """n bellows-like convex quadrilaterals, counter-clockwise: trapezoids 2.5 m wide, 0.2–1.2 m long,
    turned and placed at random, some folded to triangles (two corners equal)."""
    w = 1.27
    c = np.empty((n, 4, 2))
    for k in range(n):
        a, b = rng.uniform(0.2, 1.2), rng.uniform(-0.4, 0.4)
        pts = np.array([[0.0, -w], [a - b, -w], [a + b, w], [0.0, w]])
        if k % 7 == 0:
            pts[1] = pts[0]  # a triangle
        th = rng.uniform(-math.pi, math.pi)
        rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        c[k] = pts @ rot.T + rng.uniform([1.0, 1.0], [39.0, 15.0])
    return _convex_order(c)


@pytest.mark.parametrize("seed", range(4))
def test_quads_inside_agrees_with_geos(seed: int) -> None:
    rng = np.random.default_rng(seed)
    geom = _region(rng)
    quads = _quads(rng, 600)
    inside = quads_inside(quads, Region(geom))
    polys = shapely.polygons(quads)
    geos = shapely.contains(geom, polys)
    # never "inside" where GEOS disagrees; and on these generic cases, no less often
    assert not (inside & ~geos).any()
    assert (inside == geos).all()
    assert 0 < inside.sum() < len(quads)  # both outcomes occur


@pytest.mark.parametrize("seed", range(3))
def test_consecutive_quads_agree_with_geos(seed: int) -> None:
    """Bellows-like quadrilaterals 0.1 m apart along a winding drive through the region (so that G's
    point test runs once per run of overlapping ones that ∂G does not meet), and the same in a random
    order (no two neighbours overlap): exactly GEOS's "contains" both ways."""
    rng = np.random.default_rng(seed)
    geom = _region(rng)
    s = np.arange(0.0, 120.0, 0.1)
    cx = 20.0 + 19.0 * np.sin(s / 19.0 + rng.uniform(0, 6))
    cy = 8.0 + 7.0 * np.sin(s / 11.0 + rng.uniform(0, 6))
    th = np.arctan2(np.gradient(cy), np.gradient(cx))
    length = rng.uniform(0.4, 0.8)
    local = np.array([[-length / 2, -1.27], [length / 2, -1.27], [length / 2, 1.27], [-length / 2, 1.27]])
    rot = np.stack([np.stack([np.cos(th), -np.sin(th)], -1), np.stack([np.sin(th), np.cos(th)], -1)], -2)
    quads = np.einsum("nij,kj->nki", rot, local) + np.stack([cx, cy], -1)[:, None, :]
    region = Region(geom)
    for order in (np.arange(len(s)), rng.permutation(len(s))):
        q = np.ascontiguousarray(quads[order])
        inside = quads_inside(q, region)
        np.testing.assert_array_equal(inside, shapely.contains(geom, shapely.polygons(q)))
        assert 0 < inside.sum() < len(q)


def test_convex_order_sorts_by_angle_about_the_centroid() -> None:
    """_convex_order gives each sample's four points sorted by their angle about the centroid, equal
    angles (a folded bellows: two equal corners) in their given order: NumPy's stable sort of the
    angles, on shuffled trapezoids and triangles."""
    rng = np.random.default_rng(11)
    pts = _quads(rng, 500)
    pts = np.take_along_axis(pts, np.argsort(rng.uniform(size=(500, 4)), axis=1)[..., None], axis=1)
    c = pts.mean(axis=1, keepdims=True)
    ang = np.arctan2(pts[..., 1] - c[..., 1], pts[..., 0] - c[..., 0])
    expect = np.take_along_axis(pts, np.argsort(ang, axis=1, kind="stable")[..., None], axis=1)
    np.testing.assert_array_equal(_convex_order(pts), expect)
    area = 0.5 * np.sum(
        expect[:, :, 0] * np.roll(expect[:, :, 1], -1, 1) - np.roll(expect[:, :, 0], -1, 1) * expect[:, :, 1],
        1,
    )
    assert np.all(area > 0.0)  # counter-clockwise


def test_quads_touching_the_boundary() -> None:
    """A quadrilateral with an edge on ∂G is inside (GEOS contains); one crossing it by 1e-6 m is not;
    a clockwise one is left to GEOS (never claimed inside)."""
    geom = shapely.box(0.0, 0.0, 10.0, 10.0)
    region = Region(geom)
    on_edge = np.array([[[0.0, 2.0], [1.0, 2.0], [1.0, 4.0], [0.0, 4.0]]])
    across = on_edge - [1e-6, 0.0]
    assert quads_inside(on_edge, region).all() and shapely.contains(geom, shapely.polygons(on_edge)).all()
    assert not quads_inside(across, region).any()
    assert not quads_inside(on_edge[:, ::-1], region).any()


def test_an_obstacle_within_a_quad_is_seen() -> None:
    """A small hole wholly inside a quadrilateral, and a thin spike of obstacle poking into it with
    no corner of the quadrilateral outside G: neither is inside (GEOS agrees)."""
    quad = _convex_order(np.array([[[2.0, 2.0], [3.0, 2.0], [3.2, 4.5], [1.8, 4.5]]]))
    box = shapely.box(0.0, 0.0, 10.0, 10.0)
    hole = shapely.difference(box, shapely.Point(2.5, 3.0).buffer(0.01))
    spike = shapely.difference(box, shapely.Polygon([(0.0, 3.0), (2.6, 3.001), (0.0, 3.002)]))
    for geom in (hole, spike):
        assert not quads_inside(quad, Region(geom)).any()
        assert not shapely.contains(geom, shapely.polygons(quad)).any()
    assert quads_inside(quad, Region(box)).all()


@pytest.mark.parametrize("seed", range(3))
def test_bellows_depth_and_clearance_match_geos(seed: int) -> None:
    rng = np.random.default_rng(10 + seed)
    geom = _region(rng)
    region = Region(geom)
    quads = _quads(rng, 300)
    polys = shapely.polygons(quads)
    geos = shapely.contains(geom, polys)
    depth, bad = bellows_depth(quads, region, 1e-6)
    assert depth.pose is not None and not geos[depth.pose]
    assert set(bad) <= set(np.flatnonzero(~geos))
    # δ = sup over the quadrilaterals of dist(p, G) is bounded below by a dense bilinear sampling of
    # each (the GEOS buffers' bound may lie above it)
    u = np.linspace(0.0, 1.0, 41)
    uu, vv = (g.ravel()[None, :, None] for g in np.meshgrid(u, u))
    c = quads[~geos]
    pts = (1 - uu) * (1 - vv) * c[:, None, 0] + uu * (1 - vv) * c[:, None, 1]
    pts = pts + uu * vv * c[:, None, 2] + (1 - uu) * vv * c[:, None, 3]
    sampled = float(shapely.distance(shapely.points(pts.reshape(-1, 2)), geom).max())
    assert sampled - 1e-9 <= depth.value <= sampled + 0.1
    kept = quads[geos]
    depth0, bad = bellows_depth(kept, region, 1e-6)
    assert depth0.value == 0.0 and bad.size == 0
    exact = float(shapely.distance(shapely.polygons(kept), geom.boundary).min())
    assert bellows_clearance(kept, region, math.inf) == pytest.approx(exact, abs=1e-12)
    assert bellows_clearance(kept, region, exact + 0.3) == pytest.approx(exact, abs=1e-12)
    assert bellows_clearance(kept, region, 0.5 * exact) == 0.5 * exact
