"""The reference path γ(s) and the road-aligned (Frenet) transform T.

A :class:`ReferencePath` is a smooth planar curve parametrised by its arc length s [m], extended by
straight lines along the end tangents before s = 0 and after s = length, so that every body point of a
bus standing at either end still has road-aligned coordinates.

Construction (``from_points``): the waypoints are interpolated by a not-a-knot cubic spline in the
chord-length parameter, which passes through every waypoint and is C2. Chord length is close to, but
not, arc length, so the curve is then sampled densely (every ``h`` ≤ 0.1 m of true arc length, computed
by 5-point Gauss–Legendre quadrature) and re-interpolated by a cubic spline in s. The re-interpolated
curve has unit speed to ~1e-9 and reproduces the first spline to far below a micrometre. Effect on
curvature: an interpolating spline follows the waypoints exactly, so noisy or sparse waypoints with
sharp corners give curvature peaks between them; such paths are rejected above
``max_curvature`` (default 1 1/m, far beyond what a bus can steer) with the station of the peak.
Supply waypoints every few metres along a lane centre, or smooth them first.

Conventions (docs/design.md §1): heading ψ(s) counter-clockwise from +x, unwrapped (continuous);
curvature κ(s) > 0 turning left; left normal n(s) = (−sin ψ, cos ψ); a point p has road-aligned
coordinates (s, e_y) with p = γ(s) + e_y·n(s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from busplan.core.cubic_spline import CubicSpline
from busplan.core.errors import GeometryError
from busplan.core.kernels import active as kernels_active
from busplan.core.kernels import kernel

FloatArray = NDArray[np.float64]

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(5)
#: Largest |x| or |y| of a reference point [m]: a local frame, not geographic or projected coordinates.
MAX_COORDINATE = 1e7
#: Longest polyline through the reference points [m] (its table holds a cubic every ≤ 0.1 m).
MAX_LENGTH = 200_000.0
_MAX_ITERATIONS = 60  # Newton iterations of to_road, in all (points that converge stop earlier)


@dataclass(frozen=True)
class _Table:
    """Piecewise-cubic coefficients of x(s), y(s) on a uniform grid of spacing h."""

    h: float
    knots: FloatArray  # (n+1,) stations [m]
    coef: FloatArray  # (n, 4, 2): c0 + c1 t + c2 t² + c3 t³, t = s − knot
    heading: FloatArray  # (n+1,) unwrapped heading at the knots [rad]


#: Spacing [m] of the table behind :meth:`ReferencePath.max_abs_curvature`.
CURVATURE_SPACING = 0.01


class ReferencePath:
    """A C2 reference path parametrised by arc length, with its road-aligned transform.

    Build one with :meth:`from_points`. All evaluation methods are vectorised over numpy arrays of s
    and return arrays of the same shape. Outside [0, length] the path continues straight along its
    end tangents (curvature 0 there).
    """

    def __init__(self, table: _Table, waypoints: FloatArray, extension: float) -> None:
        self._t = table
        self._n = len(table.knots) - 1
        self.length = float(table.knots[-1])
        self.waypoints = waypoints
        self.extension = extension
        # coefficients and knots as one contiguous (9, n) block: rows x0..x3, y0..y3, knot (one gather
        # per evaluation, and each gathered row is a contiguous array)
        self._tab = np.ascontiguousarray(
            np.concatenate([table.coef[:, :, 0].T, table.coef[:, :, 1].T, table.knots[None, :-1]], axis=0)
        )
        c0 = table.coef[0]
        self._p0 = c0[0].copy()
        self._d0 = c0[1] / np.linalg.norm(c0[1])
        cl, tl = table.coef[-1], table.h
        self._p1 = cl[0] + tl * (cl[1] + tl * (cl[2] + tl * cl[3]))
        d1 = cl[1] + tl * (2 * cl[2] + 3 * tl * cl[3])
        self._d1 = d1 / np.linalg.norm(d1)
        # the straight extensions as plain numbers for the compiled kernels (an array argument of a
        # compiled function called per point costs a reference count each call)
        self._ends = tuple(float(v) for v in np.concatenate([self._p0, self._d0, self._p1, self._d1]))

    @cached_property
    def _lookup(self) -> _NearestLookup:
        """The start-station lookup of :meth:`to_road`, built on its first use."""
        return _NearestLookup(self, self.extension)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_points(
        cls,
        xy: ArrayLike,
        *,
        max_curvature: float = 1.0,
        extension: float = 30.0,
    ) -> ReferencePath:
        """Build the path through waypoints ``xy`` (N×2, metres, driving order).

        max_curvature: largest |κ| accepted, in [1/m]; a larger peak means the waypoints zig-zag.
        extension: length of the straight extensions searched by :meth:`to_road` without a hint [m].

        Raises :class:`GeometryError` for fewer than 2 distinct points, NaN/inf, repeated
        consecutive points, waypoints that double back (a cusp), or curvature above ``max_curvature``.

        Steps (the method is in the module docstring): check the waypoints (:func:`_checked_waypoints`),
        interpolate them in the chord-length parameter t (:func:`_chord_spline`), integrate the true arc
        length s(t) (:func:`_arc_length_at`), invert it on a uniform grid of s (:func:`_uniform_grid`,
        :func:`_invert_arc_length`), re-interpolate in s (:func:`_arc_length_table`), and reject sharp
        turns (:func:`_check_curvature`, :func:`_check_heading_jumps`).
        """
        pts, chord = _checked_waypoints(xy)
        if not (np.isfinite(max_curvature) and max_curvature > 0):
            raise GeometryError(f"max_curvature must be positive and finite, got {max_curvature}")
        spline, t = _chord_spline(pts, chord)
        fine = _arc_length_at(spline, t)
        length = float(fine.s[-1])
        h, n, s_grid = _uniform_grid(length)
        t_grid = _invert_arc_length(spline, fine, s_grid)
        table = _arc_length_table(spline, t_grid, s_grid, h)
        path = cls(table, pts.copy(), extension)
        _check_curvature(path, length, n, max_curvature)
        _check_heading_jumps(table, max_curvature)
        return path

    # ------------------------------------------------------------------ evaluation
    def _eval(self, s: FloatArray, order: int) -> FloatArray:
        """x, y and their derivatives (x', y', then x'', y'', ...) up to ``order`` (≤ 3) at flat
        stations s, as the columns of one (N, 2·order + 2) array.

        Inside [0, length]: Horner on the uniform-grid cubic of s's cell; outside: the straight
        extensions; NaN rows at NaN stations. Two implementations give the same numbers to the bit
        (the same expressions in the same order): numpy (:meth:`_eval_arrays`) in a process that has
        not started planning, so that reading a scenario needs no compiled kernel, and the compiled
        :func:`_spline_rows` once it has (:func:`busplan.core.kernels.active`), which is faster on the
        planner's many small calls.
        """
        s = np.ascontiguousarray(s, dtype=np.float64)
        if not kernels_active():
            return self._eval_arrays(s, order)
        out = np.empty((len(s), 2 * order + 2))
        _spline_rows(self._tab, self._t.h, self.length, self._ends, s, out)
        return out

    def _eval_arrays(self, s: FloatArray, order: int) -> FloatArray:
        """:meth:`_eval` with numpy."""
        tab, e = self._tab, self._ends
        cols = 2 * order + 2
        out = np.empty((cols, len(s)))
        inside = s.size == 0 or (s.min() >= 0.0 and s.max() <= self.length)  # False with a NaN
        j = (np.nan_to_num(np.clip(s, 0.0, self.length)) / self._t.h).astype(np.intp)
        np.minimum(j, tab.shape[1] - 1, out=j)
        t = s - tab[8, j]
        c = tab[:8, j]
        for col in range(2):
            c0, c1, c2, c3 = c[4 * col : 4 * col + 4]
            out[col] = c0 + t * (c1 + t * (c2 + t * c3))
            if order >= 1:
                out[2 + col] = c1 + t * (2.0 * c2 + 3.0 * t * c3)
            if order >= 2:
                out[4 + col] = 2.0 * c2 + 6.0 * t * c3
            if order >= 3:
                out[6 + col] = 6.0 * c3
        if not inside:
            for mask, base, ds in ((s < 0.0, 0, s), (s > self.length, 4, s - self.length)):
                if mask.any():
                    ext = np.zeros((cols, int(mask.sum())))
                    ext[0] = e[base] + ds[mask] * e[base + 2]
                    ext[1] = e[base + 1] + ds[mask] * e[base + 3]
                    if order >= 1:
                        ext[2], ext[3] = e[base + 2], e[base + 3]
                    out[:, mask] = ext
            out[:, np.isnan(s)] = np.nan
        return out.T

    def _derivs(self, s: ArrayLike, order: int) -> tuple[FloatArray, ...]:
        """γ and its derivatives 1..order at any s, each of shape s.shape + (2,) (views)."""
        s = np.asarray(s, dtype=float)
        flat = self._eval(s.ravel(), order)
        return tuple(flat[:, 2 * k : 2 * k + 2].reshape(*s.shape, 2) for k in range(order + 1))

    def position(self, s: ArrayLike) -> FloatArray:
        """γ(s): Cartesian position [m], shape (..., 2)."""
        return self._derivs(s, 0)[0]

    def tangent(self, s: ArrayLike) -> FloatArray:
        """Unit tangent γ'(s)/|γ'(s)|, shape (..., 2)."""
        d = self._derivs(s, 1)[1]
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def normal(self, s: ArrayLike) -> FloatArray:
        """Left unit normal n(s) = (−sin ψ, cos ψ), shape (..., 2)."""
        t = self.tangent(s)
        return np.stack([-t[..., 1], t[..., 0]], axis=-1)

    def heading(self, s: ArrayLike) -> FloatArray:
        """ψ(s) [rad], continuous (unwrapped) along the path; constant on the extensions."""
        s = np.asarray(s, dtype=float)
        r = self._eval(s.ravel(), 1)
        raw = np.arctan2(r[:, 3], r[:, 2]).reshape(s.shape)
        j = np.clip(np.rint(s / self._t.h).astype(np.intp), 0, self._n)
        base = self._t.heading[j]
        return base + (raw - base + np.pi) % (2 * np.pi) - np.pi

    def curvature(self, s: ArrayLike) -> FloatArray:
        """κ(s) = (x'y'' − y'x'')/|γ'|³ [1/m], with |γ'|³ as q·√q, q = |γ'|²; 0 on the extensions
        (numpy or compiled, the same numbers to the bit, as :meth:`_eval`)."""
        s = np.asarray(s, dtype=float)
        if kernels_active():
            out = np.empty(s.size)
            _curvatures(self._tab, self._t.h, self.length, self._ends, np.ascontiguousarray(s.ravel()), out)
            return out.reshape(s.shape)
        r = self._eval_arrays(np.ascontiguousarray(s.ravel()), 2)
        dx, dy, ddx, ddy = r[:, 2], r[:, 3], r[:, 4], r[:, 5]
        q = dx * dx + dy * dy
        return ((dx * ddy - dy * ddx) / (q * np.sqrt(q))).reshape(s.shape)

    def max_abs_curvature(self, s0: float, s1: float) -> tuple[float, float]:
        """(max |κ(s)| [1/m], the s where it is [m]) over s in [s0, s1] ∩ [0, length], from a table of
        κ at :data:`CURVATURE_SPACING` computed once per path (|κ| varies smoothly within a spline
        piece). (0, s0) for an empty range."""
        s_tab, k_tab = self._curvature_table
        lo, hi = int(np.searchsorted(s_tab, s0, side="left")), int(np.searchsorted(s_tab, s1, side="right"))
        if hi <= lo:
            return 0.0, float(s0)
        j = lo + int(np.argmax(k_tab[lo:hi]))
        return float(k_tab[j]), float(s_tab[j])

    @cached_property
    def _curvature_table(self) -> tuple[FloatArray, FloatArray]:
        n = max(math.ceil(self.length / CURVATURE_SPACING), 1)
        s = np.linspace(0.0, self.length, n + 1)
        return s, np.abs(self.curvature(s))

    def curvature_derivative(self, s: ArrayLike) -> FloatArray:
        """dκ/ds [1/m²]; 0 on the extensions."""
        _, d1, d2, d3 = self._derivs(s, 3)
        cross = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
        dcross = d1[..., 0] * d3[..., 1] - d1[..., 1] * d3[..., 0]
        sp2 = (d1 * d1).sum(axis=-1)
        dot = (d1 * d2).sum(axis=-1)
        return dcross / sp2**1.5 - 3.0 * cross * dot / sp2**2.5

    # ------------------------------------------------------------------ transforms
    def to_cartesian(self, s: ArrayLike, e_y: ArrayLike) -> FloatArray:
        """T⁻¹: the point γ(s) + e_y·n(s) [m], shape (..., 2)."""
        s = np.asarray(s, dtype=float)
        e = np.asarray(e_y, dtype=float)
        s, e = np.broadcast_arrays(s, e)
        p, d = self._derivs(s, 1)
        t = d / np.linalg.norm(d, axis=-1, keepdims=True)
        return p + e[..., None] * np.stack([-t[..., 1], t[..., 0]], axis=-1)

    def to_road(
        self, xy: ArrayLike, s_hint: ArrayLike | None = None, *, iterations: int = 6
    ) -> tuple[FloatArray, FloatArray]:
        """T: exact normal projection of points ``xy`` (..., 2) onto the path → (s, e_y) [m].

        Without ``s_hint``, each point starts from a station near its global nearest point on the
        path (including the straight extensions), read from a precomputed grid. With ``s_hint`` (same
        leading shape as the points, or a scalar) [m], the projection is the foot point found by
        Newton's method started at the hint, i.e. the local projection nearest the hint: use it where
        the projection is ambiguous (a point farther from the path than the local radius of
        curvature, or a path that comes back near itself), e.g. the hint of a body point is the
        station of the rear axle plus the point's longitudinal offset.

        Newton iterates on f(s) = (γ(s) − p)·γ'(s) = 0, with f'(s) = |γ'|² + (γ − p)·γ''; the step is
        limited to 2 m so that it cannot jump to a far branch (except along a straight extension,
        where the step is exact). Each point stops once its step is below 1e-9 m; ``iterations`` is
        the budget of most points, and the few still moving then (a hint far from the foot point)
        continue, up to 60 steps in all (compiled: :func:`_foot`).
        Points farther from the path than its local radius of curvature may not converge (the
        distance along the path has no sharp minimum there). The residual |γ(s) + e_y n(s) − p| is
        below 1e-6 m after convergence (checked by the tests).

        Raises :class:`GeometryError` for points of the wrong shape, non-finite points or hints, or
        hints whose shape does not match the points.
        """
        s, e_y, _ = self.to_road_with_tangent(xy, s_hint, iterations=iterations)
        return s, e_y

    def to_road_with_tangent(
        self, xy: ArrayLike, s_hint: ArrayLike | None = None, *, iterations: int = 6
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`to_road` → (s, e_y) [m] and the unit tangent of the path at each foot point
        (..., 2), from the same evaluation (e.g. cos of a heading relative to the road there is a
        dot product with it, with no angle to unwrap)."""
        p = np.asarray(xy, dtype=float)
        if p.ndim == 0 or p.shape[-1] != 2:
            raise GeometryError(f"points must have shape (..., 2), got {p.shape}")
        finite = np.isfinite(p).all(axis=-1)
        if not finite.all():
            where = tuple(int(i) for i in np.argwhere(~finite)[0])
            raise GeometryError(f"point {where} is not finite: {p[where].tolist()}")
        shape = p.shape[:-1]
        px = np.ascontiguousarray(p[..., 0]).ravel()
        py = np.ascontiguousarray(p[..., 1]).ravel()
        if s_hint is None:
            s = self._lookup.start(px, py)
        else:
            try:
                s = np.broadcast_to(np.asarray(s_hint, dtype=float), shape).ravel().copy()
            except (TypeError, ValueError):
                raise GeometryError(
                    f"s_hint must be numbers broadcastable to the points' leading shape {shape}, "
                    f"got {np.shape(s_hint)}"
                ) from None
            if not np.isfinite(s).all():
                raise GeometryError("s_hint must be finite")
        s, e_y, tangent = self._project(px, py, s, iterations, max(_MAX_ITERATIONS - iterations, 0))
        return s.reshape(shape), e_y.reshape(shape), tangent.reshape(*shape, 2)

    def body_feet(
        self, s: ArrayLike, e_y: ArrayLike, e_psi: ArrayLike, px: ArrayLike, py: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """T of vehicle-frame points (px, py) (P,) [m] with the rear axle at road states
        (s, e_y, e_ψ) (N,) → (ŝ, ê_y, cos φ, sin φ), each (N, P): the exact projection of every
        point, started at the hint s + x_q cos e_ψ − y_q sin e_ψ (the point's own stretch of road
        where the path comes back near itself), and φ the bus's heading relative to the road at ŝ.
        One compiled pass (:func:`_body_feet`); equal to rounding to :meth:`to_road_with_tangent`
        of the Cartesian points.

        Raises :class:`GeometryError` for non-finite states or points."""
        arrays = [np.ascontiguousarray(v, dtype=np.float64).ravel() for v in (s, e_y, e_psi, px, py)]
        for name, a in zip(("s", "e_y", "e_psi", "px", "py"), arrays, strict=True):
            if not np.isfinite(a).all():
                raise GeometryError(f"{name} must be finite")
        s_, ey, ep, qx, qy = arrays
        if not (len(s_) == len(ey) == len(ep) and len(qx) == len(qy)):
            raise GeometryError("s, e_y, e_psi must have one length and px, py another")
        out = [np.empty((len(s_), len(qx))) for _ in range(4)]
        _body_feet(
            self._tab, self._t.h, self.length, self._ends,
            s_, ey, ep, qx, qy, _MAX_ITERATIONS, *out,
        )  # fmt: skip
        return out[0], out[1], out[2], out[3]

    def section_feet(
        self, s: ArrayLike, e_y: ArrayLike, e_psi: ArrayLike, phi: ArrayLike, joint_offset: float,
        px: ArrayLike, py: ArrayLike,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:  # fmt: skip
        """T of rear-section points (px, py) (P,) [m] of an articulated bus, in the joint frame (x along
        the rear section), with the middle axle at road states (s, e_y, e_ψ) (N,), articulation φ (N,)
        [rad] and the joint ``joint_offset`` d [m] behind the middle axle → (ŝ, ê_y, cos φ_loc,
        sin φ_loc), each (N, P): the joint J = M − d t(θ) projected from s − d cos e_ψ, each point at
        p = J + R(θ − φ) q projected from the hint ŝ_J + x_q cos(θ − φ − ψ(ŝ_J)) − y_q sin(…), and
        φ_loc the rear section's heading relative to the road at ŝ. One compiled pass
        (:func:`_section_feet`); equal to rounding to :meth:`to_road_with_tangent` of the Cartesian
        points.

        Raises :class:`GeometryError` for non-finite states, points or offset."""
        arrays = [np.ascontiguousarray(v, dtype=np.float64).ravel() for v in (s, e_y, e_psi, phi, px, py)]
        for name, a in zip(("s", "e_y", "e_psi", "phi", "px", "py"), arrays, strict=True):
            if not np.isfinite(a).all():
                raise GeometryError(f"{name} must be finite")
        if not math.isfinite(joint_offset):
            raise GeometryError("joint_offset must be finite")
        s_, ey, ep, ph, qx, qy = arrays
        if not (len(s_) == len(ey) == len(ep) == len(ph) and len(qx) == len(qy)):
            raise GeometryError("s, e_y, e_psi, phi must have one length and px, py another")
        out = [np.empty((len(s_), len(qx))) for _ in range(4)]
        _section_feet(
            self._tab, self._t.h, self.length, self._ends,
            s_, ey, ep, ph, float(joint_offset), qx, qy, _MAX_ITERATIONS, *out,
        )  # fmt: skip
        return out[0], out[1], out[2], out[3]

    def _project(
        self, px: FloatArray, py: FloatArray, s: FloatArray, iterations: int, more: int = 0
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Newton's method for the foot points of (px, py) from stations s (updated in place) →
        (s, e_y, unit tangent (N, 2)).

        Each point takes up to ``iterations + more`` steps and stops once its step is below 1e-9 m
        (:func:`_newton_feet`, compiled).
        """
        e_y = np.empty_like(s)
        tangent = np.empty((len(s), 2))
        _newton_feet(
            self._tab, self._t.h, self.length, self._ends,
            px, py, s, e_y, tangent, iterations + more,
        )  # fmt: skip
        return s, e_y, tangent


# ---------------------------------------------------------------------- construction steps
def wrap_angle(a: ArrayLike) -> FloatArray:
    """Angles [rad] wrapped to [−π, π): (a + π) mod 2π − π."""
    return np.mod(np.asarray(a, dtype=float) + np.pi, 2.0 * np.pi) - np.pi


def _checked_waypoints(xy: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Step 1 of :meth:`ReferencePath.from_points`: the waypoints as an (N, 2) float array [m] and the
    chord lengths |p_{i+1} − p_i| (N − 1,) [m] between consecutive ones.

    Guarantees N ≥ 2, every coordinate finite and within :data:`MAX_COORDINATE`, a polyline no longer
    than :data:`MAX_LENGTH` and every chord > 1e-9·max(extent, 1 m) (no repeated consecutive point);
    otherwise raises :class:`GeometryError` naming the first offending point.
    """
    try:
        pts = np.asarray(xy, dtype=float)
    except (TypeError, ValueError) as exc:
        raise GeometryError(f"reference points must be numbers: {exc}") from None
    if pts.size == 0:
        raise GeometryError("a reference path needs at least 2 points, got 0")
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise GeometryError(f"reference points must be an N×2 array of [x, y], got shape {pts.shape}")
    if len(pts) < 2:
        raise GeometryError(f"a reference path needs at least 2 points, got {len(pts)}")
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise GeometryError(f"reference point {i} is not finite: {pts[i].tolist()}")
    far = (np.abs(pts) > MAX_COORDINATE).any(axis=1)
    if far.any():
        i = int(np.flatnonzero(far)[0])
        raise GeometryError(
            f"reference point {i} {pts[i].tolist()} lies more than {MAX_COORDINATE:g} m from the origin in x "
            "or y: coordinates are metres in a local frame (convert geographic input first)"
        )
    chord = np.hypot(*np.diff(pts, axis=0).T)
    if float(chord.sum()) > MAX_LENGTH:
        raise GeometryError(
            f"the reference points span {float(chord.sum()):.6g} m, longer than the {MAX_LENGTH:g} m a "
            "reference path may be (it is sampled every 0.1 m); split the route"
        )
    scale = max(float(np.ptp(pts, axis=0).max()), 1.0)
    rep = chord <= 1e-9 * scale
    if rep.all():
        raise GeometryError("a reference path needs at least 2 distinct points; all points coincide")
    if rep.any():
        i = int(np.flatnonzero(rep)[0])
        raise GeometryError(
            f"reference points {i} and {i + 1} coincide at {pts[i].tolist()}: "
            "a repeated point leaves no direction; remove it"
        )
    return pts, chord


def _chord_spline(pts: FloatArray, chord: FloatArray) -> tuple[CubicSpline, FloatArray]:
    """Step 2: the C2 cubic spline γ(t) through the waypoints in the chord-length parameter t [m]
    (not-a-knot from 4 points, natural below), and its knots t_i = Σ_{k<i} chord_k (N,) [m]."""
    t = np.concatenate([[0.0], np.cumsum(chord)])
    bc = "not-a-knot" if len(pts) >= 4 else "natural"
    return CubicSpline.interpolate(t, pts, bc), t


def _speed(spline: CubicSpline, u: FloatArray) -> FloatArray:
    """|γ'(u)| of the chord-length spline at the parameters u (any shape) [m/m]."""
    return np.linalg.norm(spline(u.ravel(), 1), axis=1).reshape(u.shape)


class _FineArcLength(NamedTuple):
    """The chord-length spline's knot intervals cut into 8 equal sub-intervals [a_k, b_k] of t [m],
    and the true arc length s at their ends."""

    a: FloatArray  # (8(N − 1),) start of each sub-interval in t [m]
    s: FloatArray  # (8(N − 1) + 1,) arc length s(t) at a_0, a_1, ..., and at the last b [m]
    t: FloatArray  # (8(N − 1) + 1,) the parameters a_0, a_1, ..., b_last themselves [m]


def _arc_length_at(spline: CubicSpline, t: FloatArray) -> _FineArcLength:
    """Step 3: the true arc length s(t) = ∫_0^t |γ'(u)| du [m] at the ends of 8 sub-intervals of every
    knot interval, by 5-point Gauss–Legendre quadrature on each (s increases strictly with t while the
    spline moves; s(t_end) is the path length)."""
    sub = 8
    tt = np.linspace(0.0, 1.0, sub + 1)
    a = (t[:-1, None] + np.diff(t)[:, None] * tt[None, :-1]).ravel()
    b = (t[:-1, None] + np.diff(t)[:, None] * tt[None, 1:]).ravel()
    mid, half = 0.5 * (a + b), 0.5 * (b - a)
    nodes = mid[:, None] + half[:, None] * _GAUSS_X[None, :]
    speed = _speed(spline, nodes)
    seg_len = (speed * _GAUSS_W[None, :]).sum(axis=1) * half
    s_fine = np.concatenate([[0.0], np.cumsum(seg_len)])
    t_fine = np.concatenate([a, b[-1:]])
    return _FineArcLength(a, s_fine, t_fine)


def _uniform_grid(length: float) -> tuple[float, int, FloatArray]:
    """Step 4: the uniform station grid of the path: spacing h = length/n ≤ min(0.1, length/50) [m],
    n ≥ 2 cells, and the n + 1 stations s_j = j·h from 0 to ``length`` [m]."""
    h = min(0.1, length / 50.0)
    n = max(int(np.ceil(length / h)), 2)
    h = length / n
    return h, n, np.linspace(0.0, length, n + 1)


def _invert_arc_length(spline: CubicSpline, fine: _FineArcLength, s_grid: FloatArray) -> FloatArray:
    """Step 5: the chord-length parameters t_j [m] with s(t_j) = s_j at the stations ``s_grid`` [m]:
    linear interpolation of the fine table, then 4 Newton steps t ← t − (s(t) − s_j)/|γ'(t)|, s(t)
    from the sub-interval's start by 5-point Gauss–Legendre. NaN/inf where the spline stalls (|γ'| = 0,
    caught by :func:`_arc_length_table`)."""
    a, s_fine = fine.a, fine.s
    t_grid = np.interp(s_grid, s_fine, fine.t)
    seg = np.clip(np.searchsorted(s_fine, s_grid, side="right") - 1, 0, len(a) - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        for _ in range(4):
            # s(t) = s_fine[seg] + ∫_{a[seg]}^{t} |γ'| dt, evaluated with Gauss-Legendre
            lo = a[seg]
            mid_t, half_t = 0.5 * (lo + t_grid), 0.5 * (t_grid - lo)
            nd = mid_t[:, None] + half_t[:, None] * _GAUSS_X[None, :]
            sp = _speed(spline, nd)
            s_now = s_fine[seg] + (sp * _GAUSS_W[None, :]).sum(axis=1) * half_t
            t_grid = t_grid - (s_now - s_grid) / np.linalg.norm(spline(t_grid, 1), axis=1)
    return t_grid


def _arc_length_table(spline: CubicSpline, t_grid: FloatArray, s_grid: FloatArray, h: float) -> _Table:
    """Step 6: the path's table in arc length: the points γ(t_j) re-interpolated by a cubic in s, clamped
    to the exact unit tangents at both ends (so the straight extensions join with continuous heading),
    and the unwrapped heading ψ_j = atan2 of the unit tangent [rad] at the stations.

    Raises :class:`GeometryError` where |γ'(t_j)| ≤ 1e-6 or is not finite: the waypoints double back (a
    cusp)."""
    tangent = spline(t_grid, 1)
    speed = np.linalg.norm(tangent, axis=1)
    stalled = ~(np.isfinite(speed) & (speed > 1e-6))
    if stalled.any():
        # the interpolating spline stops (speed 0) where the waypoints turn back on themselves
        i = int(np.flatnonzero(stalled)[0])
        raise GeometryError(
            f"the reference path reverses direction (a cusp) near s = {s_grid[i]:.2f} m: "
            "the waypoints double back on themselves; a path must run one way"
        )
    xy_grid = spline(t_grid)
    tangent /= speed[:, None]
    # Hermite-clamped cubic in s through the resampled points with exact unit tangents at the
    # ends, so the straight extensions join with continuous heading.
    spl_s = CubicSpline.interpolate(s_grid, xy_grid, "clamped", (tangent[0], tangent[-1]))
    coef = spl_s.coef  # (n, 4, 2), low order first
    raw = np.arctan2(tangent[:, 1], tangent[:, 0])
    heading = np.unwrap(raw)
    return _Table(h=h, knots=s_grid, coef=coef, heading=heading)


def _check_curvature(path: ReferencePath, length: float, n: int, max_curvature: float) -> None:
    """Step 7: |κ(s)| ≤ ``max_curvature`` [1/m] at max(4n, 200) evenly spaced stations of [0, length] [m];
    otherwise raises :class:`GeometryError` with the station of the peak."""
    s_chk = np.linspace(0.0, length, max(4 * n, 200))
    kappa = np.abs(path.curvature(s_chk))
    worst = int(np.argmax(kappa))
    if kappa[worst] > max_curvature:
        raise GeometryError(
            f"the reference path's curvature reaches {kappa[worst]:.3g} 1/m at s = {s_chk[worst]:.2f} m "
            f"(limit {max_curvature:g} 1/m, radius {1 / max_curvature:.2g} m): the waypoints zig-zag "
            "or turn sharply between two points; add or smooth waypoints there"
        )


def _check_heading_jumps(table: _Table, max_curvature: float) -> None:
    """Step 8: |ψ_{j+1} − ψ_j| ≤ 1.5·max_curvature·h + 1e-9 [rad] between neighbouring stations;
    otherwise raises :class:`GeometryError` (a cusp above π/2, else a sharp turn).

    |ψ(s + h) − ψ(s)| ≤ h·max|κ|: a larger jump between neighbouring samples is a turn too sharp for the
    curvature samples of :func:`_check_curvature` to see, e.g. collinear waypoints that fold back (κ = 0
    everywhere but at the fold)."""
    h, s_grid = table.h, table.knots
    jump = np.abs(np.diff(table.heading))
    worst_jump = int(np.argmax(jump))
    if jump[worst_jump] > 1.5 * max_curvature * h + 1e-9:
        what = "reverses direction (a cusp)" if jump[worst_jump] > 0.5 * np.pi else "turns sharply"
        raise GeometryError(
            f"the reference path {what} near s = {s_grid[worst_jump]:.2f} m: its heading changes by "
            f"{jump[worst_jump]:.3g} rad within {h:.3g} m (limit {max_curvature:g} 1/m); "
            "the waypoints double back or zig-zag there; remove or smooth them"
        )


@kernel()
def _foot(
    tab: FloatArray,
    h: float,
    length: float,
    ends: tuple[float, ...],
    qx: float,
    qy: float,
    sk: float,
    max_steps: int,
) -> tuple[float, float, float, float]:
    """The foot point of (qx, qy) on the path by Newton's method on f(s) = (γ(s) − q)·γ'(s) from
    station sk → (s, e_y, unit tangent x, y there).

    f'(s) = |γ'|² + (γ − q)·γ'' (floored at 1e-3); a step is limited to 2 m except along a straight
    extension, where Newton is exact. tab is the (9, n) coefficient block of
    :class:`ReferencePath` (x0..x3, y0..y3, knot), h its spacing; ends the start point, start unit
    tangent, end point and end unit tangent (x, y each) of the straight extensions.
    e_y = (γ(s) − q) × γ'(s) / |γ'(s)| at the final station (or at the one before, when the last
    step was below 1e-9 m: e_y is stationary in s at the foot point)."""
    e = tx = ty = 0.0
    for it in range(max_steps + 1):
        x, y, dx, dy, ddx, ddy, _, _ = _spline_point(tab, h, length, ends, sk)
        rx, ry = x - qx, y - qy
        speed = math.sqrt(dx * dx + dy * dy)
        e, tx, ty = (rx * dy - ry * dx) / speed, dx / speed, dy / speed
        if it == max_steps:
            break
        step = (rx * dx + ry * dy) / max(dx * dx + dy * dy + rx * ddx + ry * ddy, 1e-3)
        if abs(step) < 1e-9:
            break
        if abs(step) > 2.0:
            ahead = sk - step
            along = (sk < 0.0 and ahead < 0.0) or (sk > length and ahead > length)
            if not along:
                step = 2.0 if step > 0.0 else -2.0
        sk -= step
    return sk, e, tx, ty


@kernel("F2, f8, f8, ENDS, F1, F1, F1, F1, F2, i8")
def _newton_feet(
    tab: FloatArray,
    h: float,
    length: float,
    ends: tuple[float, ...],
    px: FloatArray,
    py: FloatArray,
    s: FloatArray,
    e_y: FloatArray,
    tangent: FloatArray,
    max_steps: int,
) -> None:
    """:func:`_foot` of every point (px, py) from stations s (overwritten) → s, e_y and the unit
    tangent (N, 2) (written)."""
    for k in range(px.shape[0]):
        s[k], e_y[k], tangent[k, 0], tangent[k, 1] = _foot(
            tab, h, length, ends, px[k], py[k], s[k], max_steps
        )


@kernel()
def _place_points(
    tab: FloatArray, h: float, length: float, ends: tuple[float, ...], ox: float, oy: float, c: float,
    sn: float, base: float, ch: float, sh: float, px: FloatArray, py: FloatArray, max_steps: int, i: int,
    s_hat: FloatArray, e_hat: FloatArray, cos_phi: FloatArray, sin_phi: FloatArray,
) -> None:  # fmt: skip
    """Row i of :func:`_body_feet` and :func:`_section_feet`: each point q of a section with origin
    (ox, oy) and heading (c, sn) = (cos θ, sin θ) at p = o + R(θ) q, projected from the hint
    base + x_q ch − y_q sh (:func:`_foot`); cos φ = (c, sn)·τ(ŝ), sin φ = τ(ŝ) × (c, sn)."""
    for k in range(px.shape[0]):
        qx = ox + c * px[k] - sn * py[k]
        qy = oy + sn * px[k] + c * py[k]
        s_k, e_k, tx, ty = _foot(tab, h, length, ends, qx, qy, base + px[k] * ch - py[k] * sh, max_steps)
        s_hat[i, k], e_hat[i, k] = s_k, e_k
        cos_phi[i, k], sin_phi[i, k] = c * tx + sn * ty, sn * tx - c * ty


@kernel()
def _axle_pose(
    tab: FloatArray, h: float, length: float, ends: tuple[float, ...], s: float, e_y: float, e_psi: float
) -> tuple[float, float, float, float, float, float]:
    """The axle at γ(s) + e_y n(s) with heading θ = ψ(s) + e_ψ: (x, y [m], cos θ, sin θ, cos e_ψ,
    sin e_ψ), from the unit tangent (cos ψ, sin ψ) so that no angle is unwrapped."""
    gx, gy, dx, dy, _, _, _, _ = _spline_point(tab, h, length, ends, s)
    speed = math.sqrt(dx * dx + dy * dy)
    cx, cy = dx / speed, dy / speed  # (cos ψ, sin ψ)
    ce, se = math.cos(e_psi), math.sin(e_psi)
    return gx - e_y * cy, gy + e_y * cx, cx * ce - cy * se, cy * ce + cx * se, ce, se


@kernel("F2, f8, f8, ENDS, F1, F1, F1, F1, F1, i8, F2, F2, F2, F2")
def _body_feet(
    tab: FloatArray,
    h: float,
    length: float,
    ends: tuple[float, ...],
    s: FloatArray,
    e_y: FloatArray,
    e_psi: FloatArray,
    px: FloatArray,
    py: FloatArray,
    max_steps: int,
    s_hat: FloatArray,
    e_hat: FloatArray,
    cos_phi: FloatArray,
    sin_phi: FloatArray,
) -> None:
    """:meth:`ReferencePath.body_feet`, station by station: the rear axle at γ(s_i) + e_y,i n(s_i)
    with heading θ_i = ψ(s_i) + e_ψ,i ((cos ψ, sin ψ) the unit tangent, so no angle is unwrapped),
    each point q at p = rear axle + R(θ_i) q, projected from the hint s_i + x_q cos e_ψ − y_q sin e_ψ;
    cos φ = (cos θ_i, sin θ_i)·τ(ŝ), sin φ = τ(ŝ) × (cos θ_i, sin θ_i)."""
    for i in range(s.shape[0]):
        ax, ay, c, sn, ce, se = _axle_pose(tab, h, length, ends, s[i], e_y[i], e_psi[i])
        _place_points(
            tab, h, length, ends, ax, ay, c, sn, s[i], ce, se, px, py, max_steps, i, s_hat, e_hat, cos_phi,
            sin_phi,
        )  # fmt: skip


@kernel("F2, f8, f8, ENDS, F1, F1, F1, F1, f8, F1, F1, i8, F2, F2, F2, F2")
def _section_feet(
    tab: FloatArray,
    h: float,
    length: float,
    ends: tuple[float, ...],
    s: FloatArray,
    e_y: FloatArray,
    e_psi: FloatArray,
    phi: FloatArray,
    d: float,
    px: FloatArray,
    py: FloatArray,
    max_steps: int,
    s_hat: FloatArray,
    e_hat: FloatArray,
    cos_phi: FloatArray,
    sin_phi: FloatArray,
) -> None:
    """:meth:`ReferencePath.section_feet`, station by station: the middle axle M = γ(s_i) + e_y,i n(s_i)
    with heading θ_i = ψ(s_i) + e_ψ,i, the joint J = M − d (cos θ_i, sin θ_i) and its foot s_J
    (from s_i − d cos e_ψ,i), the rear section's heading θ₂ = θ_i − φ_i; each point q at
    p = J + R(θ₂) q, projected from the hint s_J + x_q cos(θ₂ − ψ(s_J)) − y_q sin(θ₂ − ψ(s_J));
    cos φ = (cos θ₂, sin θ₂)·τ(ŝ), sin φ = τ(ŝ) × (cos θ₂, sin θ₂)."""
    for i in range(s.shape[0]):
        mx, my, c, sn, ce, _ = _axle_pose(tab, h, length, ends, s[i], e_y[i], e_psi[i])
        jx, jy = mx - d * c, my - d * sn
        sj, _, tx, ty = _foot(tab, h, length, ends, jx, jy, s[i] - d * ce, max_steps)
        cp, sp = math.cos(phi[i]), math.sin(phi[i])
        c2, s2 = c * cp + sn * sp, sn * cp - c * sp  # (cos θ₂, sin θ₂)
        cj, sjn = c2 * tx + s2 * ty, s2 * tx - c2 * ty  # cos, sin of θ₂ − ψ(s_J)
        _place_points(
            tab, h, length, ends, jx, jy, c2, s2, sj, cj, sjn, px, py, max_steps, i, s_hat, e_hat, cos_phi,
            sin_phi,
        )  # fmt: skip


@kernel("F2, f8, f8, ENDS, f8")
def _spline_point(
    tab: FloatArray, h: float, length: float, ends: tuple[float, ...], sk: float
) -> tuple[float, float, float, float, float, float, float, float]:
    """γ and its first three derivatives at one station: (x, y, x', y', x'', y'', x⁽³⁾, y⁽³⁾). Horner
    on the cubic of s's grid cell (tab, h, ends as in :func:`_foot`); the straight extensions
    outside [0, length]; NaN at a NaN station (never an index from it)."""
    if math.isnan(sk):
        return math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan
    if sk < 0.0:
        return ends[0] + sk * ends[2], ends[1] + sk * ends[3], ends[2], ends[3], 0.0, 0.0, 0.0, 0.0
    if sk > length:
        ds = sk - length
        return ends[4] + ds * ends[6], ends[5] + ds * ends[7], ends[6], ends[7], 0.0, 0.0, 0.0, 0.0
    j = min(int(sk / h), tab.shape[1] - 1)
    t = sk - tab[8, j]
    x0, x1, x2, x3 = tab[0, j], tab[1, j], tab[2, j], tab[3, j]
    y0, y1, y2, y3 = tab[4, j], tab[5, j], tab[6, j], tab[7, j]
    return (
        x0 + t * (x1 + t * (x2 + t * x3)),
        y0 + t * (y1 + t * (y2 + t * y3)),
        x1 + t * (2.0 * x2 + 3.0 * t * x3),
        y1 + t * (2.0 * y2 + 3.0 * t * y3),
        2.0 * x2 + 6.0 * t * x3,
        2.0 * y2 + 6.0 * t * y3,
        6.0 * x3,
        6.0 * y3,
    )


@kernel("F2, f8, f8, ENDS, F1, F2")
def _spline_rows(
    tab: FloatArray,
    h: float,
    length: float,
    ends: tuple[float, ...],
    s: FloatArray,
    out: FloatArray,
) -> None:
    """γ and its derivatives at stations s into the columns of ``out`` (one row per station): x, y,
    then x', y', x'', y'', x⁽³⁾, y⁽³⁾ as far as its columns go (:func:`_spline_point` per station)."""
    cols = out.shape[1]
    for k in range(s.shape[0]):
        v = _spline_point(tab, h, length, ends, s[k])
        for c in range(cols):
            out[k, c] = v[c]


@kernel("F2, f8, f8, ENDS, F1, F1")
def _curvatures(
    tab: FloatArray, h: float, length: float, ends: tuple[float, ...], s: FloatArray, out: FloatArray
) -> None:
    """κ = (x'y'' − y'x'')/(q·√q), q = x'² + y'², at stations s (:func:`_spline_point` per station)."""
    for k in range(s.shape[0]):
        _, _, dx, dy, ddx, ddy, _, _ = _spline_point(tab, h, length, ends, s[k])
        q = dx * dx + dy * dy
        out[k] = (dx * ddy - dy * ddx) / (q * math.sqrt(q))


class _NearestLookup:
    """Start stations for hint-less projections: a uniform Cartesian grid over a band around the path.

    Each cell (side c) of the band holds the foot station s_c of its centre q (the projection nearest
    the path sample closest to q) and the gradient ∇s = t(s_c)/(1 − κ(s_c) e_c) of the foot station
    with respect to the point, so a point p in the cell starts at s_c + ∇s·(p − q), within a few
    centimetres of its foot point: one index computation instead of a tree search, and two fewer
    Newton steps. Cells whose centre is near a centre of curvature (1 − κ e_c < 0.25) or whose foot
    point is not close to the nearest sample keep the nearest sample's station and no gradient.
    Points outside the band fall back to a k-d tree over the samples. Newton's method in
    :meth:`ReferencePath.to_road` refines from there.
    """

    def __init__(self, path: ReferencePath, extension: float) -> None:
        step = min(0.5, max(path.length / 200.0, 1e-3))
        s = np.arange(-extension, path.length + extension + step, step)
        xy = path.position(s)
        self._s = s
        from scipy.spatial import cKDTree  # not at import: reading a scenario does not need it

        self._tree = cKDTree(xy)
        band = 15.0
        lo = xy.min(axis=0) - band
        hi = xy.max(axis=0) + band
        area = float(np.prod(hi - lo))
        self._c = c = max(1.0, float(np.sqrt(area / 400_000.0)), step)
        self._lo = lo
        self._nx = int(np.ceil((hi[0] - lo[0]) / c)) + 1
        self._ny = int(np.ceil((hi[1] - lo[1]) / c)) + 1
        offs = np.arange(-band, band + 0.5 * c, 0.5 * c)
        nrm = path.normal(s)
        cand = xy[:, None, :] + offs[None, :, None] * nrm[:, None, :]
        ij = np.floor((cand.reshape(-1, 2) - lo) / c).astype(np.intp)
        flat = np.unique(ij[:, 0] * self._ny + ij[:, 1])
        centres = lo + (np.stack([flat // self._ny, flat % self._ny], axis=1) + 0.5) * c
        _, idx = self._tree.query(centres)
        s_near = s[idx]
        qx, qy = np.ascontiguousarray(centres[:, 0]), np.ascontiguousarray(centres[:, 1])
        s_c, e_c, _ = path._project(qx, qy, s_near.copy(), 4)
        _, _, dx, dy, ddx, ddy = path._eval(s_c, 2).T
        speed = np.hypot(dx, dy)
        stretch = 1.0 - (dx * ddy - dy * ddx) / speed**3 * e_c  # 1 − κ e_c
        ok = np.isfinite(s_c) & (np.abs(s_c - s_near) <= 2.0 * step) & (stretch >= 0.25)
        gain = np.where(ok, 1.0 / (np.where(ok, stretch, 1.0) * speed), 0.0)
        # rows: start station, gradient x, gradient y, centre x, centre y
        self._cell = np.ascontiguousarray(np.stack([np.where(ok, s_c, s_near), gain * dx, gain * dy, qx, qy]))
        self._grid = np.full(self._nx * self._ny, -1, dtype=np.intp)
        self._grid[flat] = np.arange(len(flat))

    def start(self, px: FloatArray, py: FloatArray) -> FloatArray:
        """Start stations near the foot points of (px, py) [m] (finite points)."""
        # clip before the integer cast so that far points cannot overflow it
        i = np.clip(np.floor((px - self._lo[0]) / self._c), -1, self._nx).astype(np.intp)
        j = np.clip(np.floor((py - self._lo[1]) / self._c), -1, self._ny).astype(np.intp)
        inside = (i >= 0) & (i < self._nx) & (j >= 0) & (j < self._ny)
        k = np.where(inside, self._grid[np.where(inside, i * self._ny + j, 0)], -1)
        s_c, gx, gy, qx, qy = np.take(self._cell, k, axis=1)
        s0 = s_c + gx * (px - qx) + gy * (py - qy)
        miss = k < 0
        if miss.any():
            _, idx = self._tree.query(np.stack([px[miss], py[miss]], axis=1))
            s0[miss] = self._s[idx]
        return s0
