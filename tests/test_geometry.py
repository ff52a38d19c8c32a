"""ReferencePath: arc length, heading, curvature and the road-aligned transform T, against closed forms.

Truths used here, none of them the code's own recorded output: lines, circles and clothoids (Fresnel
integrals) in closed form; finite differences of the path's own position and curvature; brute-force
nearest points on densely sampled paths; the definition p = γ(s) + e_y·n(s) checked with a
finite-difference tangent.

Tolerances on waypoint-interpolated curves. The path interpolates the waypoints with a cubic spline,
so its error is that of cubic spline interpolation. With h the waypoint spacing and M4 = max|γ''''|
(for a circle of radius r, M4 = 1/r³ and, with φ = h/r the angle per waypoint interval, the bounds are
scale-free), the classical bounds for the clamped cubic spline (Hall & Meyer 1976) are
    |γ − s| ≤ 5/384 h⁴ M4,  |γ' − s'| ≤ 1/24 h³ M4,  |γ'' − s''| ≤ 3/8 h² M4,  |γ''' − s'''| ≲ h M4.
Curvature error ≈ |γ'' − s''| (unit speed), heading error ≈ |γ' − s'|, and dκ/ds error ≈ |γ''' − s'''|,
which is only O(h): the third derivative of a cubic spline is piecewise constant and jumps at every
waypoint, so dκ/ds is the least accurate quantity (≈ 40 % of c for a clothoid κ = c·s sampled every
metre with κ up to 0.2 1/m). These bounds are used as tolerances in the interior (≥ 4 waypoint intervals
from either end). Near the ends the not-a-knot boundary condition, not the clamped one, governs: the
curvature error there reaches ≈ 0.7 φ² on circles (vs ≈ 0.09 φ² in the interior), so the tests over the
whole path use looser constants (φ² for curvature, φ³/4 for heading, 0.05 r φ⁴ for positions), each
≥ 1.4× the largest error measured over r ∈ {5, 15, 50} m and spacings 0.5–5 m.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from scipy.special import fresnel

from busplan.core.errors import BusplanError, GeometryError
from busplan.core.geometry import ReferencePath

Array = NDArray[np.float64]


# ---------------------------------------------------------------------------------------- helpers
def arc_waypoints(r: float, sign: float, spacing: float, span: float = 1.5 * np.pi) -> tuple[Array, float]:
    """Waypoints on a circle of radius r [m] from the origin heading +x, turning left (sign +1) or right
    (−1) through ``span`` [rad], about ``spacing`` [m] apart; also the angle φ per interval [rad]."""
    n = max(round(r * span / spacing), 3)
    th = np.linspace(0.0, span, n + 1)
    return np.stack([r * np.sin(th), sign * r * (1.0 - np.cos(th))], axis=1), span / n


def circle_point(r: float, sign: float, s: Array, e: Array) -> Array:
    """The point at arc length s and left offset e of the exact circle of :func:`arc_waypoints`."""
    th = s / r
    rho = r - sign * e  # distance from the centre (0, sign·r)
    return np.stack([rho * np.sin(th), sign * (r - rho * np.cos(th))], axis=-1)


def clothoid_waypoints(c: float, length: float, spacing: float) -> tuple[Array, float]:
    """Waypoints of the clothoid κ(s) = c·s from the origin heading +x (Fresnel integrals), spacing h."""
    sw = np.linspace(0.0, length, round(length / spacing) + 1)
    a = np.sqrt(np.pi / abs(c))
    big_s, big_c = fresnel(sw / a)  # scipy returns (S, C), ∫ sin/cos(π t²/2) dt
    return a * np.stack([big_c, np.sign(c) * big_s], axis=1), float(sw[1])


def integrate_curvature(knots: list[float], seg: float, spacing: float, max_turn: float | None) -> Array:
    """Waypoints every ``spacing`` [m] of the curve whose κ [1/m] is linear between ``knots`` placed
    ``seg`` [m] apart (midpoint rule on 1 cm steps). With ``max_turn`` [rad], κ is scaled so that the
    heading stays within a range of max_turn (which bounds how near the curve can come to itself)."""
    ds = 0.01
    length = seg * (len(knots) - 1)
    s = np.arange(0.0, length + 0.5 * ds, ds)
    kappa = np.interp(s, seg * np.arange(len(knots)), knots)
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * ds)])
    spread = float(np.ptp(psi))
    if max_turn is not None and spread > max_turn:
        psi *= max_turn / spread
    mid = 0.5 * (psi[1:] + psi[:-1])
    xy = np.concatenate([[[0.0, 0.0]], np.cumsum(np.stack([np.cos(mid), np.sin(mid)], 1) * ds, axis=0)])
    step = round(spacing / ds)
    idx = list(range(0, len(s), step))
    if idx[-1] != len(s) - 1:  # end exactly at the end: move the last waypoint there, or add one
        if len(s) - 1 - idx[-1] < step // 2:
            idx.pop()
        idx.append(len(s) - 1)
    return xy[idx]


def hairpin(r: float = 4.0, leg: float = 20.0) -> Array:
    """Up along x = 0 for ``leg`` m, a left half-circle of radius r, down along x = 2r: a U-turn."""
    up = np.stack([np.zeros(round(leg) + 1), np.linspace(-leg, 0.0, round(leg) + 1)], axis=1)
    th = np.linspace(0.0, np.pi, max(round(np.pi * r), 3) + 1)[1:-1]
    arc = np.stack([r - r * np.cos(th), r * np.sin(th)], axis=1)
    down = np.stack([np.full(round(leg) + 1, 2 * r), np.linspace(0.0, -leg, round(leg) + 1)], axis=1)
    return np.concatenate([up, arc, down])


def max_abs_curvature(path: ReferencePath) -> float:
    return float(np.abs(path.curvature(np.linspace(0.0, path.length, 20_001))).max())


def fd_tangent(path: ReferencePath, s: Array, d: float = 1e-6) -> Array:
    """Unit tangent from central differences of position only."""
    t = (path.position(s + d) - path.position(s - d)) / (2 * d)
    return t / np.linalg.norm(t, axis=-1, keepdims=True)


def assert_projection(path: ReferencePath, p: Array, s: Array, e: Array, tol: float = 1e-6) -> None:
    """(s, e) is a normal projection of p: p = γ(s) + e·n(s) with n the left normal of a
    finite-difference tangent (independent of heading/normal/to_road), and the residual of
    to_cartesian is below tol [m]."""
    t = fd_tangent(path, s)
    n = np.stack([-t[..., 1], t[..., 0]], axis=-1)
    fd_residual = np.linalg.norm(path.position(s) + e[..., None] * n - p, axis=-1)
    assert fd_residual.max(initial=0.0) < 1e-5  # FD tangent: ~1e-9 rad error, times |e| ≤ 20 m
    residual = np.linalg.norm(path.to_cartesian(s, e) - p, axis=-1)
    assert residual.max(initial=0.0) < tol


def wrap(a: Array) -> Array:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


# ---------------------------------------------------------------------------------------- lines
@pytest.mark.parametrize("angle", [0.0, 0.7, np.pi / 2, 2.5, np.pi, -2.0])
def test_straight_line_has_exact_length_heading_and_zero_curvature(angle: float) -> None:
    """Collinear waypoints (irregular spacing): length = distance, ψ = direction, κ = dκ/ds = 0 to
    round-off (≈ 1e-13 1/m for oblique lines), positions on the line, extensions included."""
    d = np.array([np.cos(angle), np.sin(angle)])
    start = np.array([3.0, -7.0])
    t = np.array([0.0, 1.0, 1.5, 3.0, 4.0, 6.5, 8.0, 9.0, 11.0, 12.0])
    path = ReferencePath.from_points(start + t[:, None] * d)
    assert path.length == pytest.approx(12.0, abs=1e-9)
    s = np.linspace(-10.0, 22.0, 321)
    np.testing.assert_allclose(path.position(s), start + s[:, None] * d, atol=1e-9)
    assert np.abs(wrap(path.heading(s) - angle)).max() < 1e-12
    assert np.ptp(path.heading(s)) < 1e-12
    assert np.abs(path.curvature(s)).max() < 1e-9
    assert np.abs(path.curvature_derivative(s)).max() < 1e-8
    np.testing.assert_allclose(path.tangent(s), np.broadcast_to(d, (len(s), 2)), atol=1e-12)
    np.testing.assert_allclose(path.normal(s), np.broadcast_to([-d[1], d[0]], (len(s), 2)), atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1.1, -2.8])
def test_straight_line_to_road_recovers_known_offsets(angle: float) -> None:
    """Points at known (s, e_y), left positive, before, on and past the segment, with and without hints."""
    d = np.array([np.cos(angle), np.sin(angle)])
    n = np.array([-d[1], d[0]])
    start = np.array([-1.0, 2.0])
    path = ReferencePath.from_points(start + np.arange(21.0)[:, None] * d)
    s, e = np.meshgrid(np.linspace(-25.0, 45.0, 15), np.linspace(-6.0, 6.0, 7))
    p = start + s[..., None] * d + e[..., None] * n
    for hint in (None, s + 0.7):
        s_r, e_r = path.to_road(p, hint)
        assert s_r.shape == s.shape
        np.testing.assert_allclose(s_r, s, atol=1e-9)
        np.testing.assert_allclose(e_r, e, atol=1e-9)
    np.testing.assert_allclose(path.to_cartesian(s, e), p, atol=1e-9)


# ---------------------------------------------------------------------------------------- circles
CIRCLES = [(r, sign, h) for r in (5.0, 15.0, 50.0) for sign in (1.0, -1.0) for h in (1.0, 2.5)]


@pytest.mark.parametrize(("r", "sign", "spacing"), CIRCLES)
def test_circle_length_curvature_and_heading(r: float, sign: float, spacing: float) -> None:
    """A 270° arc from waypoints every ~1 m (or 2.5 m): length ≈ rθ, κ ≈ ±1/r, ψ ≈ ±s/r, γ on the circle.
    Interior (≥ 4 intervals from the ends): spline bounds (module docstring); whole path, including the
    not-a-knot ends: the looser constants."""
    pts, phi = arc_waypoints(r, sign, spacing)
    path = ReferencePath.from_points(pts)
    span = 1.5 * np.pi
    assert abs(path.length - r * span) <= 0.05 * phi**4 * r * span + 1e-9
    s = np.linspace(0.0, path.length, 10_001)
    inner = (s >= 4 * r * phi) & (s <= path.length - 4 * r * phi)
    kappa_err = np.abs(path.curvature(s) * r * sign - 1.0)
    heading_err = np.abs(path.heading(s) - sign * s / r)  # unwrapped: no 2π allowance
    radial_err = np.abs(np.linalg.norm(path.position(s) - [0.0, sign * r], axis=1) - r)
    assert kappa_err[inner].max() <= 3 / 8 * phi**2
    assert heading_err[inner].max() <= phi**3 / 24 + 1e-12
    assert radial_err[inner].max() <= 5 / 384 * r * phi**4 + 1e-9
    assert kappa_err.max() <= phi**2
    assert heading_err.max() <= phi**3 / 4 + 1e-12
    assert radial_err.max() <= 0.05 * r * phi**4 + 1e-9
    # the spline interpolates: both end waypoints are on the path exactly
    np.testing.assert_allclose(path.position(np.array([0.0, path.length])), pts[[0, -1]], atol=1e-9)


@pytest.mark.parametrize(("r", "sign", "spacing"), CIRCLES)
def test_circle_to_road_recovers_points_of_the_exact_circle(r: float, sign: float, spacing: float) -> None:
    """Points at known (s, e_y) of the exact circle, |e_y| ≤ 0.8 r: to_road returns them to within the
    path's own deviation from the circle, and every answer is a normal projection of its point (residual
    < 1e-6 m). e_y: the radial deviation of the path (0.05 r φ⁴); s: its tangential drift plus |e_y|
    times its heading error, divided by the stretch 1 − κ e_y of the normal coordinates: 0.25 (r φ⁴ +
    |e_y| φ³)/(1 − κ e_y) (measured ≤ 0.16 (r φ⁴ + |e_y| φ³)/(1 − κ e_y))."""
    pts, phi = arc_waypoints(r, sign, spacing)
    path = ReferencePath.from_points(pts)
    rng = np.random.default_rng(int(r * 10 + sign + spacing))
    s = rng.uniform(0.0, r * 1.5 * np.pi, 2000)
    e = rng.uniform(-0.8 * r, 0.8 * r, 2000)
    p = circle_point(r, sign, s, e)
    for hint in (None, s + rng.uniform(-1.0, 1.0, s.shape)):
        s_r, e_r = path.to_road(p, hint)
        stretch = 1.0 - sign * e / r
        assert np.all(np.abs(s_r - s) <= 0.25 * (r * phi**4 + np.abs(e) * phi**3) / stretch + 1e-9)
        assert np.all(np.abs(e_r - e) <= 0.05 * r * phi**4 + 1e-9)
        assert_projection(path, p, s_r, e_r)


@pytest.mark.parametrize(("r", "sign"), [(5.0, 1.0), (15.0, -1.0), (50.0, 1.0)])
def test_circle_round_trip_through_the_path(r: float, sign: float) -> None:
    """to_road(to_cartesian(s, e)) == (s, e) to 1e-9 for |e| ≤ 0.8/κ_max on the interpolated circle."""
    path = ReferencePath.from_points(arc_waypoints(r, sign, 1.0)[0])
    rng = np.random.default_rng(7)
    s = rng.uniform(0.0, path.length, 3000)
    e = rng.uniform(-0.8, 0.8, 3000) / max_abs_curvature(path)
    p = path.to_cartesian(s, e)
    s_r, e_r = path.to_road(p)
    np.testing.assert_allclose(s_r, s, atol=1e-9)
    np.testing.assert_allclose(e_r, e, atol=1e-9)
    assert_projection(path, p, s_r, e_r)


# ---------------------------------------------------------------------------------------- clothoid
@pytest.mark.parametrize("c", [0.005, -0.005, 0.01])
@pytest.mark.parametrize("spacing", [0.5, 1.0, 2.0])
def test_clothoid_curvature_and_its_derivative_match_closed_form(c: float, spacing: float) -> None:
    """κ(s) = c·s up to |κ| = 0.2 1/m: κ, dκ/ds = c and ψ = c s²/2 within the spline bounds (module
    docstring: 3/8 h² M4, h M4, h³ M4/24 in the interior; h² M4, 2 h M4, h³ M4/4 over the whole path),
    M4 = max|γ''''| = max sqrt(9 κ² c² + κ⁶) for a clothoid."""
    length = 0.2 / abs(c)
    pts, h = clothoid_waypoints(c, length, spacing)
    path = ReferencePath.from_points(pts)
    assert path.length == pytest.approx(length, abs=h**4 * 0.05 + 1e-9)
    s = np.linspace(0.0, path.length, 8001)
    k = c * s
    m4 = float(np.sqrt(9 * k**2 * c**2 + k**6).max())
    inner = (s >= 4 * h) & (s <= path.length - 4 * h)
    k_err = np.abs(path.curvature(s) - c * s)
    dk_err = np.abs(path.curvature_derivative(s) - c)
    h_err = np.abs(path.heading(s) - c * s**2 / 2)
    assert k_err[inner].max() <= 3 / 8 * h**2 * m4
    assert dk_err[inner].max() <= h * m4
    assert h_err[inner].max() <= h**3 * m4 / 24
    assert k_err.max() <= h**2 * m4
    assert dk_err.max() <= 2 * h * m4
    assert h_err.max() <= h**3 * m4 / 4


# ---------------------------------------------------------------------------------------- derivatives
def _test_paths() -> list[ReferencePath]:
    return [
        ReferencePath.from_points(integrate_curvature([0.0, 0.15, -0.2, 0.05, 0.2], 12.0, 1.0, None)),
        ReferencePath.from_points(clothoid_waypoints(0.005, 40.0, 1.0)[0]),
        ReferencePath.from_points(hairpin()),
        ReferencePath.from_points(arc_waypoints(10.0, 1.0, 1.0, span=5 * np.pi)[0]),  # 2.5 turns
    ]


@pytest.mark.parametrize("path", _test_paths())
def test_curvature_derivative_matches_finite_differences_of_curvature(path: ReferencePath) -> None:
    """dκ/ds vs one-sided differences of κ (δ = 1e-5 m). dκ/ds of the C2 cubic jumps at its knots, so of
    the left and right differences the one that does not straddle a knot must match (≤ 1e-6 1/m²)."""
    s = np.random.default_rng(3).uniform(0.0, path.length, 2000)
    d = 1e-5
    dk = path.curvature_derivative(s)
    k0 = path.curvature(s)
    left = (k0 - path.curvature(s - d)) / d
    right = (path.curvature(s + d) - k0) / d
    assert np.minimum(np.abs(left - dk), np.abs(right - dk)).max() < 1e-6
    assert np.abs(path.curvature(s[:100] + 1e-4) - k0[:100]).max() < 1e-3  # κ itself is continuous


@pytest.mark.parametrize("path", _test_paths())
def test_max_abs_curvature_over_a_range_matches_dense_evaluation(path: ReferencePath) -> None:
    """The tabled max |κ| over [s0, s1] vs |κ| at 200,001 points of the range: the table's maximum is
    one of the values (never above the truth) and short of it by at most the table spacing (1 cm) times
    max |dκ/ds| (κ is C1 between knots); its s lies in the range. Outside the path: none."""
    rng = np.random.default_rng(5)
    bound = float(np.abs(path.curvature_derivative(np.linspace(0, path.length, 20001))).max())
    for _ in range(5):
        s0, s1 = np.sort(rng.uniform(-5.0, path.length + 5.0, 2))
        k, at = path.max_abs_curvature(s0, s1)
        dense = np.abs(path.curvature(np.linspace(max(s0, 0.0), min(s1, path.length), 200001))).max()
        assert dense - 0.01 * bound - 1e-12 <= k <= dense + 1e-12
        assert max(s0, 0.0) - 1e-12 <= at <= min(s1, path.length) + 1e-12
        assert abs(abs(float(path.curvature(at))) - k) <= 1e-12
    assert path.max_abs_curvature(path.length + 1.0, path.length + 2.0)[0] == 0.0


@pytest.mark.parametrize("path", _test_paths())
def test_heading_tangent_normal_and_curvature_agree_with_position_differences(path: ReferencePath) -> None:
    """ψ = atan2 of the finite-difference tangent (mod 2π, 1e-6 rad); tangent = (cos ψ, sin ψ) and
    normal = (−sin ψ, cos ψ); κ = dψ/ds by central differences of the unwrapped ψ."""
    s = np.random.default_rng(4).uniform(-5.0, path.length + 5.0, 2000)
    t_fd = fd_tangent(path, s)
    psi = path.heading(s)
    assert np.abs(wrap(psi - np.arctan2(t_fd[:, 1], t_fd[:, 0]))).max() < 1e-6
    np.testing.assert_allclose(path.tangent(s), np.stack([np.cos(psi), np.sin(psi)], 1), atol=1e-12)
    np.testing.assert_allclose(path.normal(s), np.stack([-np.sin(psi), np.cos(psi)], 1), atol=1e-12)
    d = 1e-5
    inside = s[(s > d) & (s < path.length - d)]
    dpsi = (path.heading(inside + d) - path.heading(inside - d)) / (2 * d)
    np.testing.assert_allclose(dpsi, path.curvature(inside), atol=1e-6)


def test_heading_is_unwrapped_across_pi_and_through_several_turns() -> None:
    """A circle of radius 10 m driven 2.5 times (left), then right: ψ is continuous (steps ≤ κ Δs) and
    ψ(L) − ψ(0) equals the total turning ±5π (within the heading bound φ³/4 at each end), not a value
    wrapped to (−π, π]."""
    for sign in (1.0, -1.0):
        pts, phi = arc_waypoints(10.0, sign, 1.0, span=5 * np.pi)
        path = ReferencePath.from_points(pts)
        s = np.linspace(-3.0, path.length + 3.0, 50_001)
        psi = path.heading(s)
        assert np.abs(np.diff(psi)).max() <= 1.01 * np.diff(s)[0] / 10.0
        assert psi[-1] - psi[0] == pytest.approx(sign * 5 * np.pi, abs=2 * phi**3 / 4)
        s_on = np.clip(s, 0.0, path.length)
        assert np.abs(psi - sign * s_on / 10.0).max() <= phi**3 / 4 + np.abs(path.length - 50 * np.pi) / 10


# ---------------------------------------------------------------------------------------- T and T⁻¹
@st.composite
def smooth_paths(draw: st.DrawFn, max_turn: float | None) -> ReferencePath:
    knots = draw(st.lists(st.floats(-0.2, 0.2), min_size=2, max_size=7))
    seg = draw(st.floats(4.0, 15.0))
    spacing = draw(st.sampled_from([0.5, 1.0, 1.5, 2.0]))
    return ReferencePath.from_points(integrate_curvature(knots, seg, spacing, max_turn))


FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(path=smooth_paths(max_turn=1.5), seed=st.integers(0, 2**32 - 1))
def test_round_trips_without_hints_on_random_smooth_paths(path: ReferencePath, seed: int) -> None:
    """Random κ profiles (|κ| ≤ 0.2 1/m) whose heading stays within 1.5 rad (< π/2: no two tangents are
    perpendicular to one chord, so the path with its extensions has reach 1/κ_max and every point with
    |e_y| < 1/κ_max has one nearest point). Points at random (s, e_y), |e_y| < 0.8/κ_max, also on the
    extensions: to_road(to_cartesian(s, e)) == (s, e), and for random points p in the band (found by brute
    force on a 2 cm sampling) to_cartesian(to_road(p)) == p with the brute-force nearest distance."""
    rng = np.random.default_rng(seed)
    e_max = 0.8 / max(max_abs_curvature(path), 0.04)  # at most 20 m
    s = rng.uniform(-5.0, path.length + 5.0, 64)
    e = rng.uniform(-e_max, e_max, 64)
    s_r, e_r = path.to_road(path.to_cartesian(s, e))
    np.testing.assert_allclose(s_r, s, atol=1e-7)
    np.testing.assert_allclose(e_r, e, atol=1e-7)

    dense = path.position(np.arange(-30.0, path.length + 30.0, 0.02))
    lo, hi = dense.min(axis=0) - e_max, dense.max(axis=0) + e_max
    p = rng.uniform(lo, hi, (400, 2))
    dist = np.sqrt(((p[:, None, :] - dense[None, :, :]) ** 2).sum(axis=-1)).min(axis=1)
    p = p[dist < e_max][:64]
    dist = dist[dist < e_max][:64]
    s_r, e_r = path.to_road(p)
    assert_projection(path, p, s_r, e_r)
    assert np.all(np.abs(e_r) <= dist + 1e-6)  # the nearest point, not just a foot point


@FAST
@given(path=smooth_paths(max_turn=None), seed=st.integers(0, 2**32 - 1))
def test_round_trips_with_hints_on_random_paths_that_may_loop(path: ReferencePath, seed: int) -> None:
    """Random κ profiles (|κ| ≤ 0.2 1/m) that may turn through loops: with a hint within ±1 m of the true
    station (as the planner gives its body points), to_road(to_cartesian(s, e)) == (s, e) for
    |e_y| < 0.8/κ_max, and the answer is a normal projection (residual < 1e-6 m)."""
    rng = np.random.default_rng(seed)
    e_max = 0.8 / max(max_abs_curvature(path), 0.04)  # at most 20 m
    s = rng.uniform(-5.0, path.length + 5.0, 64)
    e = rng.uniform(-e_max, e_max, 64)
    p = path.to_cartesian(s, e)
    s_r, e_r = path.to_road(p, s + rng.uniform(-1.0, 1.0, 64))
    np.testing.assert_allclose(s_r, s, atol=1e-7)
    np.testing.assert_allclose(e_r, e, atol=1e-7)
    assert_projection(path, p, s_r, e_r)


def _assert_feet(
    path: ReferencePath,
    p: np.ndarray,
    hint: np.ndarray,
    heading: np.ndarray,
    feet: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> None:
    """``feet`` = (ŝ, ê, cos φ, sin φ) of the points p (N, P, 2) with the body heading ``heading``
    (N,) against their hinted projections (to_road_with_tangent), the headings' differences with
    ψ(ŝ), and the projection's own conditions."""
    s_hat, e_hat, cos_phi, sin_phi = feet
    s_ref, e_ref, _ = path.to_road_with_tangent(p, hint)
    np.testing.assert_allclose(s_hat, s_ref, atol=1e-9)
    np.testing.assert_allclose(e_hat, e_ref, atol=1e-9)
    np.testing.assert_allclose(cos_phi, np.cos(heading[:, None] - path.heading(s_hat)), atol=1e-9)
    np.testing.assert_allclose(sin_phi, np.sin(heading[:, None] - path.heading(s_hat)), atol=1e-9)
    assert_projection(path, p.reshape(-1, 2), s_hat.ravel(), e_hat.ravel())


@FAST
@given(path=smooth_paths(max_turn=None), seed=st.integers(0, 2**32 - 1))
def test_body_feet_are_the_projections_of_the_body_points(path: ReferencePath, seed: int) -> None:
    """body_feet(s, e_y, e_ψ, points) against the same computed step by step: the rear axle's
    Cartesian pose (to_cartesian, heading), the points rotated onto it, their hinted projections
    (to_road_with_tangent) and cos φ = cos(θ − ψ(ŝ)) from the headings, also on the extensions."""
    rng = np.random.default_rng(seed)
    n = 30
    s = rng.uniform(-5.0, path.length + 5.0, n)
    e_y = rng.uniform(-1.5, 1.5, n)
    e_psi = rng.uniform(-0.4, 0.4, n)
    px = np.array([-2.7, 0.0, 3.0, 6.0, 9.3, -2.7, 9.3])
    py = np.array([1.27, 1.27, -1.27, 1.27, -1.27, -1.27, 0.0])
    s_hat, e_hat, cos_phi, sin_phi = path.body_feet(s, e_y, e_psi, px, py)
    xy = path.to_cartesian(s, e_y)
    th = path.heading(s) + e_psi
    c, sn = np.cos(th)[:, None], np.sin(th)[:, None]
    p = np.stack([xy[:, :1] + c * px - sn * py, xy[:, 1:] + sn * px + c * py], axis=-1)
    hint = s[:, None] + px * np.cos(e_psi)[:, None] - py * np.sin(e_psi)[:, None]
    _assert_feet(path, p, hint, th, (s_hat, e_hat, cos_phi, sin_phi))


@FAST
@given(path=smooth_paths(max_turn=None), seed=st.integers(0, 2**32 - 1))
def test_section_feet_are_the_projections_of_the_rear_section_points(path: ReferencePath, seed: int) -> None:
    """section_feet(s, e_y, e_ψ, φ, d, points) against the same computed step by step: the middle
    axle's Cartesian pose, the joint d behind it, its hinted projection, the rear section's points
    rotated onto the joint at θ − φ, their hinted projections (to_road_with_tangent) and
    cos φ_loc = cos(θ − φ − ψ(ŝ)) from the headings, also on the extensions."""
    rng = np.random.default_rng(seed)
    n, d = 30, 1.6
    s = rng.uniform(-5.0, path.length + 5.0, n)
    e_y = rng.uniform(-1.5, 1.5, n)
    e_psi = rng.uniform(-0.4, 0.4, n)
    phi = rng.uniform(-0.6, 0.6, n)
    px = np.array([-0.5, -3.0, -6.0, -9.0, -0.5, -9.0])
    py = np.array([1.27, -1.27, 1.27, -1.27, -1.27, 0.0])
    s_hat, e_hat, cos_phi, sin_phi = path.section_feet(s, e_y, e_psi, phi, d, px, py)
    xy = path.to_cartesian(s, e_y)
    th = path.heading(s) + e_psi
    joint = xy - d * np.stack([np.cos(th), np.sin(th)], axis=-1)
    s_j, _, tangent = path.to_road_with_tangent(joint, s - d * np.cos(e_psi))
    th2 = th - phi
    c, sn = np.cos(th2)[:, None], np.sin(th2)[:, None]
    p = np.stack([joint[:, :1] + c * px - sn * py, joint[:, 1:] + sn * px + c * py], axis=-1)
    rel = th2 - np.arctan2(tangent[:, 1], tangent[:, 0])
    hint = s_j[:, None] + px * np.cos(rel)[:, None] - py * np.sin(rel)[:, None]
    _assert_feet(path, p, hint, th2, (s_hat, e_hat, cos_phi, sin_phi))


def test_section_feet_reject_non_finite_states() -> None:
    path = ReferencePath.from_points([(0.0, 0.0), (10.0, 0.0), (20.0, 2.0)])
    with pytest.raises(GeometryError, match="phi must be finite"):
        path.section_feet([1.0], [0.0], [0.0], [np.inf], 1.6, [0.0], [1.0])


def test_body_feet_reject_non_finite_states() -> None:
    path = ReferencePath.from_points([(0.0, 0.0), (10.0, 0.0), (20.0, 2.0)])
    with pytest.raises(GeometryError, match="e_y must be finite"):
        path.body_feet([1.0], [np.nan], [0.0], [0.0], [1.0])


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_points_beyond_the_ends_project_onto_the_straight_extensions(sign: float) -> None:
    """Beyond both ends the path is the tangent line: a point γ(0) + σ t(0) + e n(0), σ < 0 (or past the
    end, σ > 0), on the outer side of the turn, projects to (σ, e) [or (L + σ, e)] to 1e-9, also far
    beyond the 30 m searched without hints; γ is straight there, κ = 0 and ψ constant."""
    pts, _ = arc_waypoints(15.0, sign, 1.0)
    path = ReferencePath.from_points(pts)
    length = path.length
    sigma = np.array([1e-3, 0.5, 5.0, 29.0, 31.0, 50.0, 120.0])
    e = -sign * np.array([0.0, 0.5, 2.0, 3.0, 1.0, 4.0, 2.5])  # outside of the turn
    for s_end, direction in ((0.0, -1.0), (length, 1.0)):
        base = path.position(s_end)
        t, n = path.tangent(s_end), path.normal(s_end)
        # the tangent at the end continues the path: a finite difference from inside agrees
        np.testing.assert_allclose(fd_tangent(path, np.array(s_end - direction * 1e-5)), t, atol=1e-6)
        p = base + (direction * sigma)[:, None] * t + e[:, None] * n
        expected = s_end + direction * sigma
        for hint in (None, np.full(sigma.shape, s_end)):
            s_r, e_r = path.to_road(p, hint)
            np.testing.assert_allclose(s_r, expected, atol=1e-9)
            np.testing.assert_allclose(e_r, e, atol=1e-9)
        np.testing.assert_allclose(
            path.position(expected), base + (direction * sigma)[:, None] * t, atol=1e-9
        )
        assert np.all(path.curvature(expected) == 0.0)
        assert np.all(path.curvature_derivative(expected) == 0.0)
        np.testing.assert_allclose(path.heading(expected), path.heading(s_end), atol=1e-12)
    np.testing.assert_allclose(path.position(np.array([0.0, length])), pts[[0, -1]], atol=1e-9)


def test_hint_selects_the_branch_nearest_to_it_on_a_hairpin() -> None:
    """U-turn: up x = 0, half-circle r = 4, down x = 8. The point (3, −10) lies 3 m from the up branch
    (station 10, on its right) and 5 m from the down branch (station L − 10, on its right too). Without a
    hint: the nearer branch; with a hint on either branch: that branch, even the farther one."""
    path = ReferencePath.from_points(hairpin())
    length = path.length
    assert length == pytest.approx(40.0 + 4.0 * np.pi, abs=1e-2)
    up, down = (10.0, -3.0), (length - 10.0, -5.0)
    p = np.array([3.0, -10.0])
    cases = [(None, up), (0.0, up), (14.0, up), (length - 14.0, down), (length - 2.0, down), (length, down)]
    for hint, (s_exp, e_exp) in cases:
        s_r, e_r = path.to_road(p, hint)
        assert s_r.shape == ()
        assert float(s_r) == pytest.approx(s_exp, abs=1e-6), hint
        assert float(e_r) == pytest.approx(e_exp, abs=1e-6), hint
    # midway between the branches: each hint keeps its own branch (4 m either way)
    s_r, e_r = path.to_road(np.array([[4.0, -10.0], [4.0, -10.0]]), np.array([8.0, length - 8.0]))
    np.testing.assert_allclose(s_r, [10.0, length - 10.0], atol=1e-6)
    np.testing.assert_allclose(e_r, [-4.0, -4.0], atol=1e-6)
    # a hint far from the foot point still converges to it (Newton's steps are limited to 2 m)
    s_r, e_r = path.to_road(p, length + 25.0)
    assert float(s_r) == pytest.approx(length - 10.0, abs=1e-6)


# ---------------------------------------------------------------------------------------- bad input
ZIGZAG = np.stack([np.arange(20.0), np.where(np.arange(20) % 2 == 0, 1.0, -1.0)], axis=1)
BAD_POINTS: dict[str, tuple[Any, str]] = {
    "no points": (np.empty((0, 2)), "at least 2 points, got 0"),
    "empty list": ([], "at least 2 points, got 0"),
    "one point": ([[1.0, 2.0]], "at least 2 points, got 1"),
    "all equal": ([[1.0, 1.0]] * 4, "all points coincide"),
    "nan": ([[0.0, 0.0], [1.0, np.nan], [2.0, 0.0]], "point 1 is not finite"),
    "inf": ([[0.0, 0.0], [1.0, 0.0], [np.inf, 0.0]], "point 2 is not finite"),
    "repeated": ([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [2.0, 0.0]], "points 1 and 2 coincide"),
    "flat": ([0.0, 1.0, 2.0, 3.0], "N×2"),
    "three columns": ([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], "N×2"),
    "3-d": (np.zeros((2, 2, 2)), "N×2"),
    "text": ([["a", "b"], [1.0, 2.0]], "must be numbers"),
    "zig-zag": (ZIGZAG, "zig-zag"),
    "folds back": ([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [2.0, 0.0], [1.0, 0.0]], "reverses"),
    "turns back": ([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]], "reverses"),
}


@pytest.mark.parametrize("name", list(BAD_POINTS))
def test_bad_waypoints_raise_geometry_error_naming_the_problem(name: str) -> None:
    pts, fragment = BAD_POINTS[name]
    with pytest.raises(GeometryError, match=fragment) as info:
        ReferencePath.from_points(pts)
    assert isinstance(info.value, BusplanError)
    assert isinstance(info.value, ValueError)


def test_zigzag_message_gives_the_curvature_and_the_limit() -> None:
    with pytest.raises(GeometryError, match=r"curvature reaches .* 1/m at s = .* \(limit 1 1/m"):
        ReferencePath.from_points(ZIGZAG)
    # the same zig-zag at 10 m spacing turns gently enough
    ReferencePath.from_points(ZIGZAG * [10.0, 1.0])


@pytest.mark.parametrize("value", [0.0, -1.0, np.nan, np.inf])
def test_invalid_max_curvature_is_rejected(value: float) -> None:
    with pytest.raises(GeometryError, match="max_curvature"):
        ReferencePath.from_points([[0.0, 0.0], [1.0, 0.0]], max_curvature=value)


def test_max_curvature_limit_is_applied() -> None:
    pts, _ = arc_waypoints(5.0, 1.0, 1.0)
    with pytest.raises(GeometryError, match=r"limit 0\.1 1/m"):
        ReferencePath.from_points(pts, max_curvature=0.1)
    ReferencePath.from_points(pts, max_curvature=0.25)


def test_bad_points_for_to_road_raise_geometry_error() -> None:
    path = ReferencePath.from_points([[0.0, 0.0], [10.0, 0.0]])
    with pytest.raises(GeometryError, match=r"point \(1,\) is not finite"):
        path.to_road([[1.0, 1.0], [np.nan, 0.0]])
    with pytest.raises(GeometryError, match="shape"):
        path.to_road([1.0, 2.0, 3.0])
    with pytest.raises(GeometryError, match="shape"):
        path.to_road(5.0)
    with pytest.raises(GeometryError, match="s_hint"):
        path.to_road([[1.0, 1.0], [2.0, 0.0]], [1.0, 2.0, 3.0])
    with pytest.raises(GeometryError, match="s_hint must be finite"):
        path.to_road([[1.0, 1.0]], [np.inf])


def test_shapes_are_preserved() -> None:
    """Evaluation is vectorised: s of any shape gives arrays of that shape (+ (2,) for points)."""
    path = ReferencePath.from_points(arc_waypoints(15.0, 1.0, 1.0)[0])
    s = np.linspace(0.0, 20.0, 12).reshape(3, 4)
    assert path.position(s).shape == (3, 4, 2)
    assert path.heading(s).shape == (3, 4)
    assert path.curvature(s).shape == (3, 4)
    assert path.to_cartesian(s, 0.5).shape == (3, 4, 2)
    s_r, e_r = path.to_road(path.to_cartesian(s, 0.5))
    assert s_r.shape == e_r.shape == (3, 4)
    np.testing.assert_allclose(s_r, s, atol=1e-9)
    assert path.to_road(np.empty((0, 2)))[0].shape == (0,)


def test_nan_stations_evaluate_to_nan() -> None:
    """The compiled evaluation never turns a NaN station into a table index: NaN in, NaN out."""
    path = ReferencePath.from_points([(0.0, 0.0), (10.0, 0.0), (20.0, 3.0)])
    s = np.array([np.nan, 5.0, -np.inf, np.inf])
    p = path.position(s)
    assert np.isnan(p[0]).all() and np.isfinite(p[1]).all()
    assert np.isnan(path.curvature(s)[0]) and np.isnan(path.tangent(s)[0]).all()


def test_array_evaluation_equals_the_compiled_evaluation_to_the_bit() -> None:
    """ReferencePath's two evaluations, numpy (before a process plans) and compiled (once it does),
    give the same positions, derivatives and curvatures to the bit: inside the path, on both
    straight extensions, at the ends, and NaN everywhere at NaN stations."""
    from busplan.core.geometry import _curvatures, _spline_point, _spline_rows

    for path in _test_paths():
        s = np.concatenate(
            [
                np.linspace(-7.0, path.length + 7.0, 501),
                [0.0, path.length, np.nextafter(path.length, 0.0), np.nan],
            ]
        )
        numpy_rows = path._eval_arrays(s, 3)
        compiled_rows = np.empty((len(s), 8))
        _spline_rows(path._tab, path._t.h, path.length, path._ends, s, compiled_rows)
        np.testing.assert_array_equal(numpy_rows, compiled_rows)
        for k in (0, 250, 500):
            assert tuple(numpy_rows[k]) == _spline_point(path._tab, path._t.h, path.length, path._ends, s[k])
        assert np.isnan(numpy_rows[-1]).all()
        dx, dy, ddx, ddy = numpy_rows[:, 2], numpy_rows[:, 3], numpy_rows[:, 4], numpy_rows[:, 5]
        q = dx * dx + dy * dy
        numpy_kappa = (dx * ddy - dy * ddx) / (q * np.sqrt(q))
        compiled_kappa = np.empty(len(s))
        _curvatures(path._tab, path._t.h, path.length, path._ends, s, compiled_kappa)
        np.testing.assert_array_equal(numpy_kappa, compiled_kappa)
        np.testing.assert_array_equal(path.curvature(s), compiled_kappa)
