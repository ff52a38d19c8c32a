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

Conventions (DESIGN.md §2): heading ψ(s) counter-clockwise from +x, unwrapped (continuous);
curvature κ(s) > 0 turning left; left normal n(s) = (−sin ψ, cos ψ); a point p has road-aligned
coordinates (s, e_y) with p = γ(s) + e_y·n(s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline
from scipy.spatial import cKDTree

from busplan.errors import GeometryError

FloatArray = NDArray[np.float64]

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(5)


@dataclass(frozen=True)
class _Table:
    """Piecewise-cubic coefficients of x(s), y(s) on a uniform grid of spacing h."""

    h: float
    knots: FloatArray  # (n+1,) stations [m]
    coef: FloatArray  # (n, 4, 2): c0 + c1 t + c2 t² + c3 t³, t = s − knot
    heading: FloatArray  # (n+1,) unwrapped heading at the knots [rad]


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
        # coefficients as one contiguous (n, 8) block: x0..x3, y0..y3 (one gather per evaluation)
        self._flat = np.ascontiguousarray(np.concatenate([table.coef[:, :, 0], table.coef[:, :, 1]], axis=1))
        c0 = table.coef[0]
        self._p0 = c0[0].copy()
        self._d0 = c0[1] / np.linalg.norm(c0[1])
        cl, tl = table.coef[-1], table.h
        self._p1 = cl[0] + tl * (cl[1] + tl * (cl[2] + tl * cl[3]))
        d1 = cl[1] + tl * (2 * cl[2] + 3 * tl * cl[3])
        self._d1 = d1 / np.linalg.norm(d1)
        self._lookup = _NearestLookup(self, extension)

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
        consecutive points, or curvature above ``max_curvature``.
        """
        try:
            pts = np.asarray(xy, dtype=float)
        except (TypeError, ValueError) as exc:
            raise GeometryError(f"reference points must be numbers: {exc}") from None
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise GeometryError(f"reference points must be an N×2 array of [x, y], got shape {pts.shape}")
        if len(pts) < 2:
            raise GeometryError(f"a reference path needs at least 2 points, got {len(pts)}")
        bad = ~np.isfinite(pts).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise GeometryError(f"reference point {i} is not finite: {pts[i].tolist()}")
        chord = np.hypot(*np.diff(pts, axis=0).T)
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
        if not (np.isfinite(max_curvature) and max_curvature > 0):
            raise GeometryError(f"max_curvature must be positive and finite, got {max_curvature}")

        t = np.concatenate([[0.0], np.cumsum(chord)])
        bc = "not-a-knot" if len(pts) >= 4 else "natural"
        spline = CubicSpline(t, pts, bc_type=bc)
        d1 = spline.derivative(1)
        # true arc length at each chord knot (Gauss-Legendre per interval, sub-divided)
        sub = 8
        tt = np.linspace(0.0, 1.0, sub + 1)
        a = (t[:-1, None] + np.diff(t)[:, None] * tt[None, :-1]).ravel()
        b = (t[:-1, None] + np.diff(t)[:, None] * tt[None, 1:]).ravel()
        mid, half = 0.5 * (a + b), 0.5 * (b - a)
        nodes = mid[:, None] + half[:, None] * _GAUSS_X[None, :]
        speed = np.linalg.norm(d1(nodes.ravel()), axis=1).reshape(nodes.shape)
        seg_len = (speed * _GAUSS_W[None, :]).sum(axis=1) * half
        s_fine = np.concatenate([[0.0], np.cumsum(seg_len)])
        t_fine = np.concatenate([a, b[-1:]])
        length = float(s_fine[-1])

        # Resample at uniform arc length: invert s(t) by Newton on the chord-length spline.
        h = min(0.1, length / 50.0)
        n = max(int(np.ceil(length / h)), 2)
        h = length / n
        s_grid = np.linspace(0.0, length, n + 1)
        t_grid = np.interp(s_grid, s_fine, t_fine)
        seg = np.clip(np.searchsorted(s_fine, s_grid, side="right") - 1, 0, len(a) - 1)
        for _ in range(4):
            # s(t) = s_fine[seg] + ∫_{a[seg]}^{t} |γ'| dt, evaluated with Gauss-Legendre
            lo = a[seg]
            mid_t, half_t = 0.5 * (lo + t_grid), 0.5 * (t_grid - lo)
            nd = mid_t[:, None] + half_t[:, None] * _GAUSS_X[None, :]
            sp = np.linalg.norm(d1(nd.ravel()), axis=1).reshape(nd.shape)
            s_now = s_fine[seg] + (sp * _GAUSS_W[None, :]).sum(axis=1) * half_t
            t_grid = t_grid - (s_now - s_grid) / np.linalg.norm(d1(t_grid), axis=1)
        xy_grid = spline(t_grid)
        tangent = d1(t_grid)
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
        # Hermite-clamped cubic in s through the resampled points with exact unit tangents at the
        # ends, so the straight extensions join with continuous heading.
        spl_s = CubicSpline(s_grid, xy_grid, bc_type=((1, tangent[0]), (1, tangent[-1])))
        coef = np.transpose(spl_s.c[::-1], (1, 0, 2)).copy()  # (n, 4, 2), low order first
        raw = np.arctan2(tangent[:, 1], tangent[:, 0])
        heading = np.unwrap(raw)
        table = _Table(h=h, knots=s_grid, coef=coef, heading=heading)
        path = cls(table, pts.copy(), extension)

        s_chk = np.linspace(0.0, length, max(4 * n, 200))
        kappa = np.abs(path.curvature(s_chk))
        worst = int(np.argmax(kappa))
        if kappa[worst] > max_curvature:
            raise GeometryError(
                f"the reference path's curvature reaches {kappa[worst]:.3g} 1/m at s = {s_chk[worst]:.2f} m "
                f"(limit {max_curvature:g} 1/m, radius {1 / max_curvature:.2g} m): the waypoints zig-zag "
                "or turn sharply between two points; add or smooth waypoints there"
            )
        return path

    # ------------------------------------------------------------------ evaluation
    def _eval(self, s: FloatArray, order: int) -> list[FloatArray]:
        """Flat arrays x, y and their derivatives (x', y', then x'', y'', ...) up to ``order``.

        Inside [0, length]: Horner on the uniform-grid cubic; outside: the straight extensions.
        """
        j = np.minimum((np.maximum(s, 0.0) * (1.0 / self._t.h)).astype(np.intp), self._n - 1)
        c = self._flat[j]
        t = s - self._t.knots[j]
        x0, x1, x2, x3, y0, y1, y2, y3 = c.T
        out = [x0 + t * (x1 + t * (x2 + t * x3)), y0 + t * (y1 + t * (y2 + t * y3))]
        if order >= 1:
            out += [x1 + t * (2.0 * x2 + 3.0 * t * x3), y1 + t * (2.0 * y2 + 3.0 * t * y3)]
        if order >= 2:
            out += [2.0 * x2 + 6.0 * t * x3, 2.0 * y2 + 6.0 * t * y3]
        if order >= 3:
            out += [6.0 * x3, 6.0 * y3]
        if s.size and (s.min() < 0.0 or s.max() > self.length):
            for base, d, mask, s_end in (
                (self._p0, self._d0, s < 0.0, 0.0),
                (self._p1, self._d1, s > self.length, self.length),
            ):
                if mask.any():
                    ds = s[mask] - s_end
                    out[0][mask] = base[0] + ds * d[0]
                    out[1][mask] = base[1] + ds * d[1]
                    if order >= 1:
                        out[2][mask] = d[0]
                        out[3][mask] = d[1]
                    for k in range(4, len(out)):
                        out[k][mask] = 0.0
        return out

    def _derivs(self, s: ArrayLike, order: int) -> tuple[FloatArray, ...]:
        """γ and its derivatives 1..order at any s, each of shape s.shape + (2,)."""
        s = np.asarray(s, dtype=float)
        flat = self._eval(s.ravel(), order)
        return tuple(
            np.stack([flat[2 * k], flat[2 * k + 1]], axis=-1).reshape(*s.shape, 2) for k in range(order + 1)
        )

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
        d = self._derivs(s, 1)[1]
        raw = np.arctan2(d[..., 1], d[..., 0])
        j = np.clip(np.rint(s / self._t.h).astype(np.intp), 0, self._n)
        base = self._t.heading[j]
        return base + (raw - base + np.pi) % (2 * np.pi) - np.pi

    def curvature(self, s: ArrayLike) -> FloatArray:
        """κ(s) = (x'y'' − y'x'')/|γ'|³ [1/m]; 0 on the extensions."""
        _, d1, d2 = self._derivs(s, 2)
        cross = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
        return cross / np.linalg.norm(d1, axis=-1) ** 3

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

        Without ``s_hint``, each point starts from the nearest dense sample of the path (global
        nearest point, including the straight extensions). With ``s_hint`` (same leading shape as
        the points, or a scalar), the projection is the foot point found by Newton's method started
        at the hint, i.e. the local projection nearest the hint: use it where the projection is
        ambiguous (a point farther from the path than the local radius of curvature, or a path that
        comes back near itself), e.g. the hint of a body point is the station of the rear axle plus
        the point's longitudinal offset.

        Newton iterates on f(s) = (γ(s) − p)·γ'(s) = 0, with f'(s) = |γ'|² + (γ − p)·γ''; the step is
        limited to 2 m so that it cannot jump to a far branch. The residual |γ(s) + e_y n(s) − p| is
        below 1e-6 m after convergence (checked by the tests).
        """
        p = np.asarray(xy, dtype=float)
        if p.shape[-1] != 2:
            raise GeometryError(f"points must have shape (..., 2), got {p.shape}")
        shape = p.shape[:-1]
        px = np.ascontiguousarray(p[..., 0]).ravel()
        py = np.ascontiguousarray(p[..., 1]).ravel()
        if s_hint is None:
            s = self._lookup.start(px, py)
        else:
            s = np.broadcast_to(np.asarray(s_hint, dtype=float), shape).ravel().copy()
        for _ in range(iterations):
            x, y, dx, dy, ddx, ddy = self._eval(s, 2)
            rx, ry = x - px, y - py
            f = rx * dx + ry * dy
            fp = dx * dx + dy * dy + rx * ddx + ry * ddy
            step = f / np.maximum(fp, 1e-3)
            np.clip(step, -2.0, 2.0, out=step)
            s -= step
            if np.abs(step).max(initial=0.0) < 1e-9:
                break
        x, y, dx, dy = self._eval(s, 1)
        e_y = (dx * (py - y) - dy * (px - x)) / np.hypot(dx, dy)
        return s.reshape(shape), e_y.reshape(shape)


class _NearestLookup:
    """Start stations for hint-less projections: a uniform Cartesian grid over a band around the path.

    Each cell (side c) of the band holds the station of the path sample nearest its centre, so a
    lookup is one index computation instead of a tree search; points outside the band fall back to a
    k-d tree over the samples. Newton's method in :meth:`ReferencePath.to_road` refines from there.
    """

    def __init__(self, path: ReferencePath, extension: float) -> None:
        step = min(0.5, max(path.length / 200.0, 1e-3))
        s = np.arange(-extension, path.length + extension + step, step)
        xy = path.position(s)
        self._s = s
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
        self._grid = np.full(self._nx * self._ny, -1, dtype=np.int64)
        self._grid[flat] = idx

    def start(self, px: FloatArray, py: FloatArray) -> FloatArray:
        """Station of a path sample near each point (px, py) [m]."""
        i = np.floor((px - self._lo[0]) / self._c).astype(np.intp)
        j = np.floor((py - self._lo[1]) / self._c).astype(np.intp)
        inside = (i >= 0) & (i < self._nx) & (j >= 0) & (j < self._ny)
        idx = np.where(inside, self._grid[np.where(inside, i * self._ny + j, 0)], -1)
        miss = idx < 0
        if miss.any():
            _, idx[miss] = self._tree.query(np.stack([px[miss], py[miss]], axis=1))
        return self._s[idx]
