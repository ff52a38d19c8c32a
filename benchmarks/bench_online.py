"""Benchmark of online replanning: warm replans along a closed-loop drive vs cold plans of the same
windows, and where the time of a replan goes.

For every scenario (default: all bundled examples) the bus is driven to the end of the route with
``busplan.tools.simulate.drive`` (60 m horizon, Δs = 0.5 m, a replan every ``--spacing`` m, default 0.5).
Every planner call of the drive is recorded; then each window that was planned warm is planned again
cold, from the same start state and station, without the previous plan's curvature, held prefix,
active set, trust radius or bound anchors.

Reported per scenario and over all of them (wall times in ms, median and 99th percentile; the CPU
time of the process as well, which a busy machine inflates less):
- ``replan``: the whole :meth:`OnlinePlanner.replan` (what the loop waits for);
- ``warm`` / ``cold``: the planner call alone, warm-started and cold, on the same windows, and the
  ratio of the medians;
- the split of a warm plan (medians): SQP iterations, ``judge`` (busplan.verify of the returned
  path, timed again separately with the planner's arguments), ``geometry − judge`` (rollouts,
  projections, body offsets, QP setup: the planner's "geometry" timing minus the judge), ``assembly``
  and ``solve`` (the planner's own timing).

Run: ``.venv/bin/python benchmarks/bench_online.py [--scenario FILE ...] [--spacing M] [--json OUT]``.
Targets (issue 8): warm median ≤ 10 ms and p99 ≤ 25 ms; warm ≥ 2× faster than cold. The machine is
shared: run it on an idle machine for README figures.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from busplan.judge.verify import verify
from busplan.planning.plan import Plan
from busplan.planning.planner import plan
from busplan.tools.simulate import SimSettings, drive
from busplan.world.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Stats:
    replan: list[float] = field(default_factory=list)
    warm: list[float] = field(default_factory=list)
    cold: list[float] = field(default_factory=list)
    warm_cpu: list[float] = field(default_factory=list)
    cold_cpu: list[float] = field(default_factory=list)
    cold_failed: list[int] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    cold_iterations: list[int] = field(default_factory=list)
    judge: list[float] = field(default_factory=list)
    geometry: list[float] = field(default_factory=list)
    assembly: list[float] = field(default_factory=list)
    solve: list[float] = field(default_factory=list)
    warm_share: float = 0.0

    def extend(self, other: Stats) -> None:
        for f in fields(self):
            if isinstance(getattr(self, f.name), list):
                getattr(self, f.name).extend(getattr(other, f.name))


def ms(values: list[float], q: float) -> float:
    return 1e3 * float(np.percentile(values, q)) if values else float("nan")


def judge_time(scenario: Scenario, p: Plan, settings: Any) -> float:
    """The judge as the planner calls it (its own space of the scenario, kept per scenario object)."""
    if p.path is None:
        return 0.0
    t0 = time.perf_counter()
    verify(
        scenario,
        p.path.x,
        p.path.y,
        p.path.heading,
        articulation=p.path.articulation,
        sweepable_is_obstacle=settings.sweepable_is_obstacle,
        require_wheels_in_drivable=settings.wheelbase_constraint,
        spacing=settings.judge_spacing,
        report=settings.judge_report,
    )
    return time.perf_counter() - t0


def bench(path: Path, spacing: float) -> Stats:
    sc = load_scenario(path)
    calls: list[tuple[tuple[Any, ...], dict[str, Any], Plan, float]] = []

    def spy(*args: Any, **kwargs: Any) -> Plan:
        c0 = time.process_time()
        p = plan(*args, **kwargs)
        calls.append((args, kwargs, p, time.process_time() - c0))
        return p

    result = drive(sc, sim=SimSettings(replan_spacing=spacing), planner=spy)
    st = Stats(replan=[e.record.time_s for e in result.replans])
    st.warm_share = sum(e.record.warm for e in result.replans) / max(len(result.replans), 1)
    for args, kwargs, p, cpu in calls:
        if kwargs.get("initial_curvature") is None or not p.solved:
            continue  # cold or failed calls: not a warm window
        st.warm.append(p.timing.total_s)
        st.warm_cpu.append(cpu)
        st.iterations.append(len(p.iterations))
        j = judge_time(args[0], p, args[1])
        st.judge.append(j)
        st.geometry.append(max(p.timing.geometry_s - j, 0.0))
        st.assembly.append(p.timing.assembly_s)
        st.solve.append(p.timing.solve_s)
        warm_only = ("initial_curvature", "fixed_curvature", "warm_start", "initial_trust", "warm_anchors")
        cold_kwargs = {k: v for k, v in kwargs.items() if k not in warm_only}
        c0 = time.process_time()
        c = plan(*args, **cold_kwargs)
        st.cold_cpu.append(time.process_time() - c0)
        st.cold.append(c.timing.total_s)
        st.cold_failed.append(int(not c.solved))
        st.cold_iterations.append(len(c.iterations))
    print(f"  {sc.name}: {result.status.value}, {len(result.replans)} replans, {len(st.warm)} warm windows")
    return st


def row(name: str, st: Stats) -> dict[str, Any]:
    warm50, cold50 = ms(st.warm, 50), ms(st.cold, 50)
    return {
        "scenario": name,
        "replans": len(st.replan),
        "replan_median_ms": ms(st.replan, 50),
        "replan_p99_ms": ms(st.replan, 99),
        "warm_median_ms": warm50,
        "warm_p99_ms": ms(st.warm, 99),
        "cold_median_ms": cold50,
        "cold_p99_ms": ms(st.cold, 99),
        "speedup": cold50 / warm50 if warm50 > 0 else float("nan"),
        "warm_cpu_median_ms": ms(st.warm_cpu, 50),
        "warm_cpu_p99_ms": ms(st.warm_cpu, 99),
        "cold_cpu_median_ms": ms(st.cold_cpu, 50),
        "cold_cpu_p99_ms": ms(st.cold_cpu, 99),
        "cold_not_solved": int(sum(st.cold_failed)),
        "sqp_iterations_warm": float(np.median(st.iterations)) if st.iterations else float("nan"),
        "sqp_iterations_cold": float(np.median(st.cold_iterations)) if st.cold_iterations else float("nan"),
        "judge_ms": ms(st.judge, 50),
        "geometry_ms": ms(st.geometry, 50),
        "assembly_ms": ms(st.assembly, 50),
        "solve_ms": ms(st.solve, 50),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--scenario", type=Path, action="append", help="scenario file (repeatable)")
    ap.add_argument("--spacing", type=float, default=0.5, help="distance between replans [m]")
    ap.add_argument("--json", type=Path, help="also write the table as JSON")
    args = ap.parse_args()
    files = args.scenario or sorted((ROOT / "examples").glob("*.toml"))
    rows = []
    total = Stats()
    for f in files:
        st = bench(f, args.spacing)
        total.extend(st)
        rows.append(row(f.stem, st))
    rows.append(row("all", total))
    head = (
        "| scenario | replans | replan median / p99 | warm median / p99 | cold median / p99 | cold/warm | "
        "warm CPU median / p99 | cold CPU median / p99 | SQP it. warm / cold | judge | geometry | "
        "assembly | solve |"
    )
    print()
    print(head)
    print("|" + "---|" * 13)
    for r in rows:
        print(
            f"| {r['scenario']} | {r['replans']} | {r['replan_median_ms']:.1f} / {r['replan_p99_ms']:.1f} | "
            f"{r['warm_median_ms']:.1f} / {r['warm_p99_ms']:.1f} | {r['cold_median_ms']:.1f} / "
            f"{r['cold_p99_ms']:.1f} | {r['speedup']:.2f}× | {r['warm_cpu_median_ms']:.1f} / "
            f"{r['warm_cpu_p99_ms']:.1f} | {r['cold_cpu_median_ms']:.1f} / {r['cold_cpu_p99_ms']:.1f} | "
            f"{r['sqp_iterations_warm']:.0f} / {r['sqp_iterations_cold']:.0f} | {r['judge_ms']:.1f} | "
            f"{r['geometry_ms']:.1f} | {r['assembly_ms']:.1f} | {r['solve_ms']:.1f} |"
        )
    print(
        "\n(ms; wall time, and CPU time of the process; judge, geometry (without the judge), assembly "
        "and solve are medians of warm plans, wall time)"
    )
    failed = sum(r["cold_not_solved"] for r in rows[:-1])
    if failed:
        print(f"{failed} cold plans of warm windows were not solved (their time is included)")
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
