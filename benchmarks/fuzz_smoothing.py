"""Random traces smoothed: every result within its tolerance (exact geometry), and the refusals.

    .venv/bin/python benchmarks/fuzz_smoothing.py [--n 300] [--seed 42]

Each case is a random road of 1–5 pieces of constant curvature (|κ| ≤ 0.15 1/m, 5–60 m each),
sampled every 0.01, 0.05, 0.2, 1 or 3 m, with uniform noise of 0, 0.5, 2 or 5 cm in x and y; one in
five has a stop in it (50 more points at one spot). It is smoothed with a tolerance of 0.01–0.3 m
and a spacing of 0.25–2 m. A result counts as wrong when a point is farther from the reference path
than the tolerance (shapely, on a 2 cm polyline of the path) or the stated deviation exceeds it, or
when anything but a ``GeometryError`` is raised. Refusals of cases whose noise is below tolerance/√2
(each such case could in principle be smoothed) are listed with their message.
"""

from __future__ import annotations

import argparse
import math
import traceback

import numpy as np
import shapely

from busplan.core.errors import GeometryError
from busplan.core.smoothing import smooth_trace


def case(rng: np.random.Generator) -> tuple[np.ndarray, float, float, float, float]:
    """(points, noise [m], tolerance [m], spacing [m], max |κ| [1/m]) of one random trace."""
    ds = float(rng.choice([0.01, 0.05, 0.2, 1.0, 3.0]))
    pieces = []
    for _ in range(int(rng.integers(1, 6))):
        length, kappa = rng.uniform(5, 60), rng.choice([0.0, rng.uniform(-0.15, 0.15)])
        pieces.append(np.full(max(int(length / ds), 1), kappa))
    k = np.concatenate(pieces)
    psi = np.concatenate([[0.0], np.cumsum(k * ds)])[:-1]
    pts = np.column_stack([np.cumsum(np.cos(psi)) * ds, np.cumsum(np.sin(psi)) * ds])
    noise = float(rng.choice([0.0, 0.005, 0.02, 0.05]))
    pts = pts + rng.uniform(-noise, noise, pts.shape)
    if rng.random() < 0.2:  # the recording stands still for a while
        i = int(rng.integers(0, len(pts)))
        still = np.repeat(pts[i : i + 1], 50, axis=0) + rng.normal(0.0, noise / 3 + 1e-4, (50, 2))
        pts = np.insert(pts, i, still, axis=0)
    tol = float(rng.choice([0.01, 0.03, 0.05, 0.1, 0.3]))
    spacing = float(rng.choice([0.25, 0.5, 1.0, 2.0]))
    return pts, noise, tol, spacing, float(np.abs(k).max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--seed", type=int, default=42)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    ok = refused = wrong = 0
    for i in range(args.n):
        pts, noise, tol, spacing, kmax = case(rng)
        what = f"case {i}: noise {noise} m, tolerance {tol} m, spacing {spacing} m, max |κ| {kmax:.3f} 1/m"
        try:
            got = smooth_trace(pts, tol, spacing=spacing)
        except GeometryError as exc:
            refused += 1
            if noise * math.sqrt(2.0) < tol:
                print(f"refused {what}: {str(exc)[:140]}")
            continue
        except Exception:
            wrong += 1
            print(f"WRONG (raised) {what}\n{traceback.format_exc()}")
            continue
        s = np.linspace(0.0, got.path.length, max(math.ceil(got.path.length / 0.02), 2) + 1)
        dist = shapely.distance(shapely.points(pts), shapely.LineString(got.path.position(s))).max()
        if dist > tol + 1e-4 or got.max_deviation > tol:
            wrong += 1
            print(f"WRONG (deviation {dist:.4f} m, stated {got.max_deviation:.4f} m) {what}")
        else:
            ok += 1
    print(f"{args.n} traces: {ok} smoothed within their tolerance, {refused} refused, {wrong} wrong")


if __name__ == "__main__":
    main()
