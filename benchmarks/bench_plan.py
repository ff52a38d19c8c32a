"""Planning speed (issue 4): a 100 m road with a 90° turn and a stopped vehicle, Δs = 0.5 m, default
K/M. Prints the median time of a cold plan (a fresh ``busplan.plan`` call, corridors and the judge's
safety verdict included) and of a plan with corridors built beforehand, the split geometry /
assembly / QP, SQP iterations, and the time of reading the verdict's report figures afterwards
(max body exit, swept area: measured on first read), for both QP solvers. Run:
``.venv/bin/python benchmarks/bench_plan.py [--repeat 20] [--body-model arc-circle]
[--solvers active-set]``."""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import time

import numpy as np
from shapely.geometry import Polygon

import busplan
from busplan.planning.planner import build_corridors
from busplan.world.scenario import Label, Region, Scenario, band_polygon


def scenario() -> Scenario:
    pts = [(x, 0.0) for x in np.arange(0.0, 30.0, 1.0)]
    r = 15.0
    for a in np.linspace(0.0, math.pi / 2, 25):
        pts.append((30.0 + r * math.sin(a), r - r * math.cos(a)))
    pts += [(45.0, 15.0 + y) for y in np.arange(1.0, 47.0, 1.0)]
    ref = busplan.ReferencePath.from_points(np.array(pts))
    L = ref.length
    van = ref.to_cartesian(np.array([75.0, 83.0, 83.0, 75.0]), np.array([-3.0, -3.0, -0.9, -0.9]))
    regions = (
        Region(Label.DRIVABLE, band_polygon(ref, -5.0, L + 15.0, -2.0, 2.0), "lane"),
        Region(Label.DRIVABLE, band_polygon(ref, -5.0, L + 15.0, 2.0, 4.5), "opposite lane"),
        Region(Label.SWEEPABLE, band_polygon(ref, -5.0, L + 15.0, -3.5, -2.0), "curb"),
        Region(Label.OBSTACLE, Polygon(van), "stopped vehicle"),
    )
    return Scenario("bench-100m-turn", busplan.Bus(), ref, regions)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20)
    default = busplan.PlannerSettings().body_model
    ap.add_argument("--body-model", default=default, help=f"planner setting body_model (default {default})")
    ap.add_argument("--solvers", default="active-set,osqp", help="comma-separated QP solvers")
    args = ap.parse_args()
    sc = scenario()
    print(f"{sc.name}: reference {sc.reference.length:.1f} m; {platform.processor() or platform.machine()}")
    for solver in args.solvers.split(","):
        cfg = busplan.PlannerSettings(qp_solver=solver, body_model=args.body_model)
        corridors = build_corridors(sc, cfg)
        runs: tuple[tuple[str, dict[str, object]], ...] = (
            ("cold (corridors included)", {}),
            ("corridors prebuilt", {"corridors": corridors}),
        )
        for label, kw in runs:
            times, splits, its, status, report = [], [], [], set(), []
            for _ in range(args.repeat if solver == "active-set" else max(3, args.repeat // 5)):
                t0 = time.perf_counter()
                with busplan.planning_session():  # BLAS on one thread, no collection: as a planning loop
                    p = busplan.plan(sc, cfg, **kw)  # type: ignore[arg-type]
                times.append(time.perf_counter() - t0)
                if p.verdict is not None:  # the report figures, measured when first read
                    t0 = time.perf_counter()
                    _ = p.verdict.swept_area_outside_drivable
                    report.append(time.perf_counter() - t0)
                t = p.timing
                splits.append((t.geometry_s, t.assembly_s, t.solve_s))
                its.append(len(p.iterations))
                status.add(p.status.value)
            g, a, s = (1e3 * statistics.median(x) for x in zip(*splits, strict=True))
            q = np.percentile(np.array(times) * 1e3, [25, 75])
            print(
                f"  {solver:10s} {label:26s}: median {1e3 * statistics.median(times):6.1f} ms "
                f"(IQR {q[0]:.1f}–{q[1]:.1f}; geometry {g:.1f}, assembly {a:.1f}, QP {s:.1f}); "
                f"SQP iterations {statistics.median(its):.0f}; {sorted(status)}"
                + (
                    f"; reading the report figures after: {1e3 * statistics.median(report):.1f} ms"
                    if report
                    else ""
                )
            )


if __name__ == "__main__":
    main()
