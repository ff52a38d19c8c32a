"""Smoothing recorded traces (issue 24): time, deviation and curvature error on known centrelines.

    .venv/bin/python benchmarks/bench_traces.py [--seeds 5]

Two cases, each over ``--seeds`` seeds of noise:

- **straight**: the user's case, a 1 km straight recorded every 1 cm (100,000 points) with uniform
  noise of ±2 cm in x and y, smoothed within 5 cm: the time of ``smooth_trace``, the largest
  deviation, the largest |curvature| of the result, and the ``smoothing`` value the refusal of the
  raw points suggests (with the time to find it);
- **clothoids**: the tests' 150 m centreline (straights, clothoids, a 25 m and a 40 m arc) sampled
  every 2 cm with uniform ±2 cm (smoothing 0.05 m) or clipped Gaussian σ = 1 cm (|noise| ≤ 3.5 cm,
  smoothing 0.08 m) noise: the largest deviation and the largest curvature error against the true
  curvature 5 m or more from the ends;
- **tolerance series**: the same centreline every 1 cm with Gaussian σ = 2 cm noise (unclipped, so
  0.05 m is refused), smoothed within 0.1, 0.15 and 0.2 m: the curvature error against the tolerance.

Times are wall-clock on a shared machine.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from busplan.core.smoothing import smooth_trace, suggest_smoothing
from test_traces import centreline


def straight(seeds: int) -> None:
    print("straight: 1 km every 1 cm, uniform ±2 cm noise, smoothing 0.05 m")
    print(f"{'seed':>4}  {'time [s]':>8}  {'max dev [m]':>11}  {'max |κ| [1/m]':>13}  ", end="")
    print(f"{'suggested [m]':>13}  {'[s]':>5}")
    n = 100_000
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        pts = np.column_stack([0.01 * np.arange(n), np.zeros(n)]) + rng.uniform(-0.02, 0.02, (n, 2))
        t0 = time.perf_counter()
        got = smooth_trace(pts, 0.05)
        t1 = time.perf_counter()
        suggested = suggest_smoothing(pts)
        t2 = time.perf_counter()
        s = np.linspace(0.0, got.path.length, 10_001)
        kmax = float(np.abs(got.path.curvature(s)).max())
        print(f"{seed:>4}  {t1 - t0:8.2f}  {got.max_deviation:11.4f}  {kmax:13.2e}  ", end="")
        print(f"{suggested!s:>13}  {t2 - t1:5.2f}")


def clothoids(seeds: int) -> None:
    print("\nclothoids: 150 m every 2 cm")
    print(f"{'seed':>4}  {'noise':>8}  {'smoothing [m]':>13}  {'time [s]':>8}  ", end="")
    print(f"{'max dev [m]':>11}  {'max κ error [1/m]':>17}")
    truth, s_true, k_true = centreline(0.02)
    inside = (s_true > 5.0) & (s_true < s_true[-1] - 5.0)
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        for noise, tol in (("uniform", 0.05), ("gauss", 0.08)):
            if noise == "uniform":
                pts = truth + rng.uniform(-0.02, 0.02, truth.shape)
            else:
                pts = truth + np.clip(rng.normal(0.0, 0.01, truth.shape), -0.035, 0.035)
            t0 = time.perf_counter()
            got = smooth_trace(pts, tol)
            t1 = time.perf_counter()
            s_foot, _ = got.path.to_road(truth[inside])
            err = float(np.abs(got.path.curvature(s_foot) - k_true[inside]).max())
            print(
                f"{seed:>4}  {noise:>8}  {tol:13.2f}  {t1 - t0:8.2f}  {got.max_deviation:11.4f}  {err:17.4f}"
            )


def tolerance_series(seeds: int) -> None:
    """The smoothest curve uses the deviation it is allowed: the curvature error grows with it."""
    print("\ntolerance series: the 150 m centreline every 1 cm, Gaussian σ = 2 cm (unclipped)")
    print(f"{'seed':>4}  {'smoothing [m]':>13}  {'max dev [m]':>11}  {'max κ error [1/m]':>17}")
    truth, s_true, k_true = centreline(0.01)
    inside = (s_true > 5.0) & (s_true < s_true[-1] - 5.0)
    for seed in range(seeds):
        pts = truth + np.random.default_rng(seed).normal(0.0, 0.02, truth.shape)
        for tol in (0.1, 0.15, 0.2):
            got = smooth_trace(pts, tol)
            s_foot, _ = got.path.to_road(truth[inside])
            err = float(np.abs(got.path.curvature(s_foot) - k_true[inside]).max())
            print(f"{seed:>4}  {tol:13.2f}  {got.max_deviation:11.4f}  {err:17.4f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    args = ap.parse_args()
    straight(args.seeds)
    clothoids(args.seeds)
    tolerance_series(args.seeds)


if __name__ == "__main__":
    main()
