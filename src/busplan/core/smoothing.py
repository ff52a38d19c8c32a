"""Smoothing a recorded trace into a reference path within a stated deviation.

A recorded drive (GPS, odometry) is dense and noisy: a path through every point zig-zags. The
smoothed reference is the smoothest curve, in the sense of least curvature variation, that stays
within ``tolerance`` of every given point. It is a penalised cubic B-spline (a P-spline, Eilers and
Marx 1996) in a parameter u close to arc length, with uniform knots every ``spacing`` metres:

    minimise  Σ_i |γ(u_i) − p_i|² + λ·c_λ·Σ_j |Δ³ c_j|²    over the coefficients c_j ∈ R²,

where Δ³ is the third difference of neighbouring coefficients (for uniform knots it is h³ times
γ''' on each knot interval, so the penalty is ∫|γ'''|² du up to a constant: for a unit-speed curve
|γ'''|² = κ'² + κ⁴, the curvature's variation) and c_λ = mean diag(BᵀB)/20 makes λ dimensionless. The
normal equations (BᵀB + λ c_λ DᵀD) c = Bᵀp are banded (7 diagonals), solved by
``scipy.linalg.solveh_banded`` in O(number of knots); the design matrix B is
``scipy.interpolate.BSpline.design_matrix``.

λ is the largest (to 1 % in log λ, at most :data:`MAX_LAMBDA`) for which every residual across the
curve, |(γ(u_i) − p_i)·n(u_i)|, is ≤ target, found by bisection (along the curve a residual is a
matter of the point's parameter, which the next pass corrects; where the first passes find no such
λ they go on with the smallest, and only the last pass refuses). The parameter u_i is first the
chord length along the points thinned to at least max(spacing, 10·tolerance) apart (so that noise
along the track does not lengthen it), at the point's projection onto that polyline; then,
:data:`PASSES` − 1 times, the station of the point's foot on the previous pass's curve. The last
curve is sampled every min(spacing/2, :data:`SAMPLE_STEP`) over the data's parameter range and built
into a :class:`ReferencePath`; the deviation then reported is exact: the distance from each point to
that reference path (its |e_y| at the normal projection, or the distance to the end point for a
point beyond an end). If it exceeds the tolerance (the first-order measure across the curve, or the
resampling, moved it), the target is lowered by the excess and the fit repeated (at most 4 times).

The curve cannot follow features shorter than a few knot intervals: choose ``spacing`` below a fifth
of the shortest curve's length. A trace whose points scatter across the track by more than
2·tolerance has no such curve: :class:`GeometryError`, naming the scatter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import BSpline
from scipy.linalg import LinAlgError, solveh_banded

from busplan.core.errors import GeometryError
from busplan.core.geometry import MAX_COORDINATE, ReferencePath

FloatArray = NDArray[np.float64]

#: Most knot intervals a smoothed trace may have (the fit's banded system is that size).
MAX_KNOTS = 1_000_000

#: Default knot and resampling spacing [m].
DEFAULT_SPACING = 0.5
#: Largest step of the samples of the smoothed curve that become the reference's waypoints [m].
SAMPLE_STEP = 0.25
#: Fits, each in the parameter of the one before (the first in thinned chord length).
PASSES = 3
#: Bisection range of log10 λ (λ dimensionless, see the module docstring).
MIN_LOG_LAMBDA, MAX_LOG_LAMBDA = -8.0, 12.0
#: The smoothest curve considered: λ = 10**MAX_LOG_LAMBDA gives a quadratic in u.
MAX_LAMBDA = 10.0**MAX_LOG_LAMBDA
#: Bisection stops when the bracket of log10 λ is this narrow.
LOG_LAMBDA_RESOLUTION = 0.01
#: Values of ``smoothing`` [m] tried, smallest first, when a raw trace is refused.
SUGGESTIONS = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0)

_THIRD_DIFFERENCE = np.array([1.0, -3.0, 3.0, -1.0])


@dataclass(frozen=True)
class SmoothedTrace:
    """A trace smoothed into a reference path.

    path: the reference path; points: its waypoints (the samples of the curve every
    min(spacing/2, SAMPLE_STEP)), (M, 2) [m]; tolerance, spacing: as asked [m]; max_deviation: the
    largest distance from a given point to ``path`` [m] (≤ tolerance); worst: the index of that
    point; input_points: how many points were given; lam: the dimensionless λ of the last fit."""

    path: ReferencePath
    points: FloatArray
    tolerance: float
    spacing: float
    max_deviation: float
    worst: int
    input_points: int
    lam: float


def smooth_trace(
    xy: ArrayLike,
    tolerance: float,
    *,
    spacing: float = DEFAULT_SPACING,
    max_curvature: float = 1.0,
) -> SmoothedTrace:
    """The smoothest reference path within ``tolerance`` [m] of every point of ``xy`` (N×2, metres,
    driving order), with knots and waypoints every ``spacing`` [m] (module docstring).

    max_curvature: passed to :meth:`ReferencePath.from_points` [1/m].

    Raises :class:`GeometryError` for bad arguments, fewer than 4 distinct points, non-finite points,
    points that scatter too widely for the tolerance, or a smoothed curve that the reference path
    still refuses (a cusp where the trace reverses).
    """
    p = _checked(xy, tolerance, spacing)
    thin = max(spacing, 10.0 * tolerance)
    u = _thinned_chord(p, thin)
    target = tolerance * (1.0 - 1e-3)
    for _ in range(4):
        for k in range(PASSES):
            fit = _Fit(u, p, spacing)
            lam, coef, worst_residual = fit.smoothest(target)
            if worst_residual > target and k == PASSES - 1:
                raise fit.scatter_error(tolerance, worst_residual)
            curve = BSpline(fit.knots, coef, 3)
            n = max(math.ceil((fit.hi - fit.lo) / min(0.5 * spacing, SAMPLE_STEP)), 1)
            u_grid = np.linspace(fit.lo, fit.hi, n + 1)
            points = np.asarray(curve(u_grid))
            try:
                path = ReferencePath.from_points(points, max_curvature=max_curvature)
            except GeometryError:
                if worst_residual > target:  # an earlier pass's closest fit zig-zags: the scatter
                    raise fit.scatter_error(tolerance, worst_residual) from None
                raise
            stations = np.linspace(0.0, path.length, n + 1)
            s, dev = _deviations(path, p, np.interp(u, u_grid, stations))
            u = s
        worst = int(np.argmax(dev))
        if dev[worst] <= tolerance:
            return SmoothedTrace(path, points, tolerance, spacing, float(dev[worst]), worst, len(p), lam)
        target *= tolerance / float(dev[worst]) * (1.0 - 1e-3)
    raise GeometryError(  # 4 rounds, each lowering the target by the excess, have always sufficed
        f"the smoothed trace keeps a deviation of {dev[worst]:.4g} m > smoothing {tolerance:g} m "
        f"at point {worst}; choose a smaller spacing"
    )


def suggest_smoothing(xy: ArrayLike, *, max_curvature: float = 1.0, above: float = 0.0) -> float | None:
    """The smallest value of :data:`SUGGESTIONS` above ``above`` [m] with which :func:`smooth_trace`
    (default spacing) gives a reference path that passes its checks, or None."""
    for tolerance in SUGGESTIONS:
        if tolerance <= above:
            continue
        try:
            smooth_trace(xy, tolerance, max_curvature=max_curvature)
        except GeometryError:
            continue
        return tolerance
    return None


def spacing_problem(xy: FloatArray, spacing: float) -> str | None:
    """Why knots every ``spacing`` [m] do not suit the polyline ``xy`` (N×2, finite), or None: fewer
    than four knot intervals along it (the fit needs two inner knots), or more than
    :data:`MAX_KNOTS`."""
    extent = float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0
    if extent < 4.0 * spacing:
        return (
            f"the trace spans {extent:.3g} m, less than four knot intervals of {spacing:g} m; a "
            "smoothed reference needs a longer trace or a smaller spacing"
        )
    if extent / spacing <= MAX_KNOTS:
        return None
    return (
        f"spacing {spacing:g} m gives {extent / spacing:.3g} knot intervals along the trace's "
        f"{extent:.6g} m, more than {MAX_KNOTS:,}; choose a larger spacing"
    )


# ---------------------------------------------------------------------- steps
def _checked(xy: ArrayLike, tolerance: float, spacing: float) -> FloatArray:
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise GeometryError(f"smoothing must be a positive distance in metres, got {tolerance!r}")
    if not (math.isfinite(spacing) and spacing > 0):
        raise GeometryError(f"spacing must be a positive distance in metres, got {spacing!r}")
    try:
        p = np.asarray(xy, dtype=float)
    except (TypeError, ValueError):
        raise GeometryError("the trace must be a list of [x, y] points") from None
    if p.ndim != 2 or p.shape[1] != 2:
        raise GeometryError(f"the trace must have shape (N, 2), got {p.shape}")
    bad = ~np.isfinite(p).all(axis=1)
    if bad.any():
        raise GeometryError(f"trace point {int(np.argmax(bad))} is not finite: {p[np.argmax(bad)].tolist()}")
    far = (np.abs(p) > MAX_COORDINATE).any(axis=1) if p.size else np.zeros(0, dtype=bool)
    if far.any():
        i = int(np.argmax(far))
        raise GeometryError(
            f"trace point {i} {p[i].tolist()} lies more than {MAX_COORDINATE:g} m from the origin in x or y: "
            "coordinates are metres in a local frame"
        )
    problem = spacing_problem(p, spacing)
    if problem:
        raise GeometryError(problem)
    distinct = 1 + int(np.count_nonzero(np.hypot(*np.diff(p, axis=0).T) > 0.0)) if len(p) else 0
    if distinct < 4:
        raise GeometryError(f"smoothing needs at least 4 distinct points, got {distinct}")
    return p


def _thinned_chord(p: FloatArray, min_gap: float) -> FloatArray:
    """A parameter for every point: the chord length along the polyline of the points kept at least
    ``min_gap`` [m] from the previously kept one (the first and last always kept), at the point's
    projection onto the segment between the kept points before and after it (clipped to the segment):
    points where the recording stood still get one parameter, not a spread of them."""
    kept = [0]
    last = p[0]
    for i in range(1, len(p)):
        if math.hypot(p[i, 0] - last[0], p[i, 1] - last[1]) >= min_gap:
            kept.append(i)
            last = p[i]
    if kept[-1] != len(p) - 1:
        kept.append(len(p) - 1)
    k = np.asarray(kept)
    seg = np.diff(p[k], axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    chord = np.concatenate([[0.0], np.cumsum(length)])
    if chord[-1] <= 0.0:
        raise GeometryError("the trace does not move: all its points are within one spot")
    j = np.clip(np.searchsorted(k, np.arange(len(p)), side="right") - 1, 0, len(k) - 2)
    safe = np.maximum(length[j], 1e-300)
    along = ((p - p[k[j]]) * seg[j]).sum(axis=1) / safe
    return chord[j] + np.clip(along, 0.0, length[j])


def _deviations(path: ReferencePath, p: FloatArray, hint: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(foot station s_i [m], distance from p_i to the path [m]); beyond an end, the distance to the
    end point (the path's straight extension is not part of it)."""
    s, e = path.to_road(p, hint)
    beyond = np.maximum(-s, 0.0) + np.maximum(s - path.length, 0.0)
    return s, np.hypot(beyond, e)


class _Fit:
    """The banded normal equations of the P-spline for one parameterisation (module docstring)."""

    def __init__(self, u: FloatArray, p: FloatArray, spacing: float) -> None:
        self.lo, self.hi = float(u.min()), float(u.max())
        intervals = max(math.ceil((self.hi - self.lo) / spacing), 1)
        h = (self.hi - self.lo) / intervals
        # uniform knots reaching 3 intervals beyond the data: linear and quadratic curves are then in
        # the null space of the penalty (clamped end knots would bend straight lines)
        self.knots = self.lo + h * np.arange(-3, intervals + 4)
        self.knots[3], self.knots[-4] = self.lo, self.hi  # exact ends for the design matrix's range
        uc = np.clip(u, self.lo, self.hi)
        B = BSpline.design_matrix(uc, self.knots, 3).tocsr()
        m = B.shape[1]
        self.B, self.p, self.h = B, p, h
        # γ'(u) = Σ_j (c_{j+1} − c_j)/h · B_{j,2}(u) on the inner knots (uniform spacing h)
        self.B1 = BSpline.design_matrix(uc, self.knots[1:-1], 2).tocsr()
        gram = (B.T @ B).todia()
        self.gram = np.zeros((4, m))  # upper banded form: gram[3 − k, j] = (BᵀB)[j − k, j]
        for offset, row in zip(gram.offsets, gram.data, strict=True):
            if 0 <= offset <= 3:
                self.gram[3 - offset, offset:] = row[offset:]
        # DᵀD in the same banded form: each row r of D (coefficients r..r+3) adds d_a·d_b at (r+a, r+b)
        self.penalty = np.zeros((4, m))
        rows = np.arange(m - 3)
        for a in range(4):
            for b in range(a, 4):
                np.add.at(self.penalty[3 - (b - a)], rows + b, _THIRD_DIFFERENCE[a] * _THIRD_DIFFERENCE[b])
        self.rhs = np.asarray(B.T @ p)
        self.scale = float(self.gram[3].mean()) / 20.0

    def solve(self, lam: float) -> tuple[FloatArray, float]:
        """(coefficients (m, 2), max_i of the residual γ(u_i) − p_i across the curve [m]) for
        dimensionless λ: its component along the normal at u_i (the whole residual where the curve's
        speed is below 1e-9). Along the track a point's residual is a matter of its parameter, which
        the next pass corrects; across it, it is the distance to first order."""
        band = self.gram + (lam * self.scale) * self.penalty
        band[3] += 1e-12 * self.scale  # a ridge for knots no point touches (λ → 0)
        try:
            coef = solveh_banded(band, self.rhs, check_finite=False)
        except LinAlgError:
            return np.zeros_like(self.rhs), math.inf
        r = np.asarray(self.B @ coef) - self.p
        d = np.asarray(self.B1 @ (np.diff(coef, axis=0) / self.h))
        speed = np.hypot(d[:, 0], d[:, 1])
        whole = np.hypot(r[:, 0], r[:, 1])
        across = np.abs(r[:, 0] * d[:, 1] - r[:, 1] * d[:, 0]) / np.maximum(speed, 1e-300)
        return coef, float(np.where(speed > 1e-9, across, whole).max())

    def smoothest(self, target: float) -> tuple[float, FloatArray, float]:
        """(λ, coefficients, max residual [m]) of the largest λ whose max residual ≤ ``target`` [m]
        (bisection in log λ); when even the smallest λ leaves more, that smallest λ's fit (the caller
        decides whether that refuses)."""
        lo, hi = MIN_LOG_LAMBDA, MAX_LOG_LAMBDA
        coef, worst = self.solve(10.0**hi)
        if worst <= target:
            return MAX_LAMBDA, coef, worst
        coef, worst = self.solve(10.0**lo)
        if worst > target:
            return 10.0**lo, coef, worst
        while hi - lo > LOG_LAMBDA_RESOLUTION:
            mid = 0.5 * (lo + hi)
            c, w = self.solve(10.0**mid)
            if w <= target:
                lo, coef, worst = mid, c, w
            else:
                hi = mid
        return 10.0**lo, coef, worst

    def scatter_error(self, target: float, worst: float) -> GeometryError:
        """The refusal when the closest fit leaves a point ``worst`` [m] > ``target`` [m] across."""
        return GeometryError(
            f"no curve with knots every {self.spacing_text()} stays within {target:.4g} m of every "
            f"point: the points scatter by {worst:.3g} m from the closest fit; raise smoothing "
            "above that (or, for sparse points with sharp corners, lower spacing)"
        )

    def spacing_text(self) -> str:
        return f"{self.knots[5] - self.knots[4]:.3g} m"
