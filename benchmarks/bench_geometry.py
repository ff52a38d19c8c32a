"""Benchmark of the road-aligned transform T (ReferencePath.to_road) and of path construction.

The path: 200 m built from a curvature profile of straights, clothoids and arcs with max |κ| = 0.2 1/m
(radius 5 m: the tightest a 12 m bus is asked to follow), sampled as waypoints every 1 m. Four S-bends
keep the heading within ±1.5 rad, so every point within ±3 m of the path has a unique projection and
the timings measure the transform, not the ambiguity.

Timed, each over ``--repeat`` runs (median, quartiles, min, max):
- ``to_road`` of ``--points`` points within ±3 m of the path, without hints (global nearest start);
- the same with hints (true station + uniform noise of ±1 m), as the planner's body points use it;
- ``ReferencePath.from_points`` on the 201 waypoints.
The answers are checked against the stations and offsets the points were made from.

Run: ``.venv/bin/python benchmarks/bench_geometry.py [--points N] [--repeat R]``. Target: a
median ≤ 3 ms for 10,000 points without hints on a 2-core machine (the transform T: docs/design.md §1).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from busplan.core.geometry import ReferencePath

KAPPA_MAX = 0.2  # [1/m]


def curvature_profile(total: float = 200.0) -> list[tuple[float, float, float]]:
    """Pieces (length [m], κ at start, κ at end [1/m]) with κ linear in s on each (clothoid or arc)."""

    def bend(sign: float) -> list[tuple[float, float, float]]:
        k = sign * KAPPA_MAX
        return [(5.0, 0.0, k), (2.5, k, k), (5.0, k, 0.0)]  # turns by 1.5 rad

    pieces = [(10.0, 0.0, 0.0)]
    for sign in (1.0, -1.0, -1.0, 1.0, 1.0, -1.0, -1.0, 1.0):
        pieces += [*bend(sign), (10.0, 0.0, 0.0)]
    used = sum(p[0] for p in pieces)
    pieces[-1] = (pieces[-1][0] + total - used, 0.0, 0.0)
    return pieces


def integrate_profile(pieces: list[tuple[float, float, float]], ds: float = 1e-3) -> np.ndarray:
    """Positions every ds [m] of the curve with the given curvature profile (midpoint rule, exact ψ)."""
    kappa = np.concatenate(
        [np.linspace(k0, k1, round(length / ds), endpoint=False) for length, k0, k1 in pieces]
    )
    psi = np.concatenate([[0.0], np.cumsum(kappa) * ds])
    mid = 0.5 * (psi[1:] + psi[:-1])
    steps = np.stack([np.cos(mid), np.sin(mid)], axis=1) * ds
    return np.concatenate([[[0.0, 0.0]], np.cumsum(steps, axis=0)])


def timed(fn: Callable[[], object], repeat: int) -> np.ndarray:
    """Wall times [s] of ``repeat`` calls (after one warm-up call)."""
    fn()
    out = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t0
    return out


def report(label: str, times: np.ndarray) -> float:
    q1, med, q3 = np.percentile(times, [25, 50, 75]) * 1e3
    print(
        f"{label:<34} median {med:7.3f} ms   IQR [{q1:.3f}, {q3:.3f}]   "
        f"min {times.min() * 1e3:.3f}   max {times.max() * 1e3:.3f}   (n = {len(times)})"
    )
    return float(med)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=10_000)
    parser.add_argument("--repeat", type=int, default=50)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()

    dense = integrate_profile(curvature_profile())
    waypoints = dense[::1000]  # every 1 m
    path = ReferencePath.from_points(waypoints)
    s_chk = np.linspace(0.0, path.length, 20_001)
    print(
        f"path: {path.length:.3f} m from {len(waypoints)} waypoints, "
        f"max |κ| = {np.abs(path.curvature(s_chk)).max():.4f} 1/m"
    )

    rng = np.random.default_rng(args.seed)
    s_true = rng.uniform(0.0, path.length, args.points)
    e_true = rng.uniform(-3.0, 3.0, args.points)
    pts = path.to_cartesian(s_true, e_true)
    hint = s_true + rng.uniform(-1.0, 1.0, args.points)

    for label, h in (("no hints", None), ("hints", hint)):
        s, e = path.to_road(pts, h)
        residual = np.linalg.norm(path.to_cartesian(s, e) - pts, axis=1).max()
        print(
            f"check ({label}): max |Δs| = {np.abs(s - s_true).max():.2e} m, "
            f"max |Δe_y| = {np.abs(e - e_true).max():.2e} m, max residual = {residual:.2e} m"
        )

    med = report(f"to_road, {args.points} pts, no hints", timed(lambda: path.to_road(pts), args.repeat))
    report(f"to_road, {args.points} pts, hints", timed(lambda: path.to_road(pts, hint), args.repeat))
    report("from_points, 201 waypoints", timed(lambda: ReferencePath.from_points(waypoints), args.repeat))
    print(f"target: median ≤ 3 ms without hints -> {'met' if med <= 3.0 else 'NOT met'}")


if __name__ == "__main__":
    main()
