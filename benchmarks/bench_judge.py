"""Cartesian judge speed: ``busplan.verify`` on the planned path of the 100 m benchmark road
(bench_plan.py) and on its first 60 m (what the online planner judges on a replan), default options.
"cached" reuses one ``space`` object, as the planner and the online planner do; "cold" judges against
a freshly labelled space every time (its regions prepared anew, labelling itself not timed). Prints
medians and IQRs. Run: ``.venv/bin/python benchmarks/bench_judge.py [--repeat 30]``."""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import numpy as np

import busplan
from bench_plan import scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=30)
    args = ap.parse_args()
    sc = scenario()
    p = busplan.plan(sc)
    if p.path is None:
        raise SystemExit(f"the benchmark plan failed: {p.message}")
    x, y, h = (np.asarray(v) for v in (p.path.x, p.path.y, p.path.heading))
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    k = int(np.searchsorted(s, 60.0)) + 1
    for label, sl in ((f"full path ({s[-1]:.0f} m)", slice(None)), (f"first {s[k - 1]:.0f} m", slice(0, k))):
        for mode in ("cached", "cold"):
            times = []
            for _ in range(args.repeat):
                scene = sc if mode == "cached" else dataclasses.replace(sc)  # a copy: its own space
                t0 = time.perf_counter()
                v = busplan.verify(scene, x[sl], y[sl], h[sl])
                times.append(time.perf_counter() - t0)
            q = np.percentile(np.array(times) * 1e3, [25, 75])
            print(
                f"{label:18s} {mode:6s}: median {1e3 * statistics.median(times):6.2f} ms "
                f"(IQR {q[0]:.2f}–{q[1]:.2f}); safe={v.safe}, clearance {v.min_clearance:.3f} m, "
                f"swept {v.swept_area_outside_drivable:.3f} m²"
            )


if __name__ == "__main__":
    main()
