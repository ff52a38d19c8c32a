"""A reference path from a route's lanelet centrelines: joined, resampled, lightly smoothed.

Centrelines of consecutive lanelets meet at (nearly) the same point but with a kink: each is a
polyline, and neighbours are mapped independently. The scenario's :class:`~busplan.ReferencePath` is
a C² spline through the waypoints and rejects repeated points, cusps and curvature above 1 1/m; the
planner's road-aligned frame is valid only within 1/|κ| of the path. So the joined polyline is

1. deduplicated (points closer than ``min_gap`` to the last kept one, or that step backwards, dropped),
2. resampled every ``step`` [m] of arc length,
3. smoothed with a Gaussian G of standard deviation σ [m] along the arc length, bias-corrected by
   "twicing": p̃ = G p + G (p − G p). The ends are pinned by odd reflection (p(−k) = 2 p(0) − p(k),
   which keeps a straight end straight and in place);

and σ is doubled (up to ``max_sigma``) while the discrete curvature still exceeds ``max_curvature``.
A plain Gaussian moves a circle of radius R inwards by about σ²/(2R) (0.75 m for σ = 3 m, R = 6 m);
twicing cancels that term, leaving O(σ⁴/R³), and still removes the kinks (wavelengths ≲ σ) between
lanelets. On the Karlsruhe mini-roundabout σ = 3 m keeps the path within 0.3 m of the centrelines
and its curvature rate below 0.03 1/m².
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def dedupe(xy: ArrayLike, *, min_gap: float = 0.05) -> FloatArray:
    """Drop points within ``min_gap`` [m] of the last kept point, and points that step backwards
    (against the direction of the last kept segment by more than 90°)."""
    pts = np.asarray(xy, dtype=float)
    kept = [pts[0]]
    for p in pts[1:]:
        d = p - kept[-1]
        if math.hypot(*d) < min_gap:
            continue
        if len(kept) >= 2 and float(np.dot(d, kept[-1] - kept[-2])) < 0.0:
            continue
        kept.append(p)
    return np.asarray(kept)


def join(lines: Sequence[ArrayLike], *, min_gap: float = 0.05) -> FloatArray:
    """Concatenate polylines (each N×2 [m], in driving order) and :func:`dedupe` the result."""
    return dedupe(np.concatenate([np.asarray(line, dtype=float) for line in lines]), min_gap=min_gap)


def arc_length(xy: FloatArray) -> FloatArray:
    """Cumulative chord length at each vertex [m], starting at 0."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])


def resample(xy: FloatArray, step: float) -> FloatArray:
    """The polyline sampled at ``n + 1`` equally spaced arc lengths, spacing ≤ ``step`` [m]."""
    s = arc_length(xy)
    n = max(math.ceil(s[-1] / step - 1e-9), 1)
    t = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(t, s, xy[:, 0]), np.interp(t, s, xy[:, 1])], axis=1)


def gaussian_smooth(xy: FloatArray, sigma: float, step: float) -> FloatArray:
    """Gaussian smoothing of equally spaced points (spacing ``step`` [m]) with σ = ``sigma`` [m];
    the end points stay fixed (odd reflection about each end)."""
    n = len(xy)
    k = sigma / step
    half = min(max(math.ceil(3 * k), 1), n - 1)
    if half < 1:
        return xy.copy()
    w = np.exp(-0.5 * (np.arange(-half, half + 1) / k) ** 2)
    w /= w.sum()
    head = 2 * xy[0] - xy[half:0:-1]
    tail = 2 * xy[-1] - xy[-2 : -half - 2 : -1]
    padded = np.concatenate([head, xy, tail])
    out = np.stack([np.convolve(padded[:, j], w, mode="valid") for j in range(2)], axis=1)
    return out


def smooth(xy: FloatArray, sigma: float, step: float) -> FloatArray:
    """Twiced Gaussian smoothing G p + G (p − G p) of equally spaced points (spacing ``step`` [m])."""
    g = gaussian_smooth(xy, sigma, step)
    return g + gaussian_smooth(xy - g, sigma, step)


def discrete_curvature(xy: FloatArray) -> FloatArray:
    """Signed curvature [1/m] at the interior vertices: the inverse radius of the circle through each
    vertex and its two neighbours (Menger curvature), left turns positive. Length N − 2."""
    a, b, c = xy[:-2], xy[1:-1], xy[2:]
    ab, bc, ca = b - a, c - b, a - c
    cross = ab[:, 0] * bc[:, 1] - ab[:, 1] * bc[:, 0]
    denom = np.hypot(*ab.T) * np.hypot(*bc.T) * np.hypot(*ca.T)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(denom > 0, 2.0 * cross / denom, 0.0)


def reference_points(
    lines: Sequence[ArrayLike],
    *,
    step: float = 1.0,
    sigma: float = 3.0,
    max_curvature: float = 0.3,
    max_sigma: float = 8.0,
) -> tuple[FloatArray, float]:
    """Waypoints of a smooth reference through the joined centrelines, and the σ [m] used.

    lines: the centrelines in driving order (each N×2 [m]); step: waypoint spacing [m]; sigma: first
    smoothing σ [m]; max_curvature: σ is doubled while |κ| exceeds this [1/m], up to ``max_sigma``.
    """
    raw = resample(join(lines), step / 4.0)
    pts = resample(raw, step)
    if len(pts) < 3:
        return pts, 0.0
    s = sigma
    while True:
        out = resample(smooth(raw, s, step / 4.0), step)
        kappa = discrete_curvature(out)
        if len(kappa) == 0 or float(np.max(np.abs(kappa))) <= max_curvature or s >= max_sigma:
            return out, s
        s = min(2.0 * s, max_sigma)


def turn_angle(xy: FloatArray) -> float:
    """The signed total heading change along a polyline [rad] (left positive; a U-turn is ±π)."""
    d = np.diff(xy, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    return float(heading[-1] - heading[0])
