"""Planning speed on a suite of varied ~100 m scenarios (issue 23): cold plans and warm replans,
and where their time goes.

    .venv/bin/python benchmarks/bench_suite.py [--repeat 7] [--spacing 0.5] [--json results/bench-suite.json]
        [--only NAME ...] [--no-warm]
    .venv/bin/python benchmarks/bench_suite.py --lengths [100 250 500 1000 2000]

The scenarios are generated here with the generators of ``examples/make_examples.py``, sized to
about 100 m: right turns with a low-curb strip and on a wide junction without one, a narrow U-road
and a narrow curved lane at their geometric limit, an S-curve with a parked car (the tight
passage), a long straight past three stopped vehicles, a bus-stop approach and departure, the
articulated bus's junction turn, and the 18 m bus's turning circle.

**Cold**: the median of ``--repeat`` fresh ``busplan.plan`` calls after one call that is not
counted (kernels loaded, the scenario's labelled space built once, as in a planning process), with
the split: corridors (``build_corridors``, timed on its own), judge (``busplan.verify`` as the
planner calls it, timed on its own), body points and the rest of the geometry (rollouts,
projections, body offsets: the planner's geometry time less the two), assembly and QP (the
planner's own timing), and the SQP iterations.

**Warm**: the online planner's replans over a 60 m window along a closed-loop drive
(``benchmarks/bench_online.py``'s machinery: a replan every ``--spacing`` m), median and 99th
percentile of the planner call.

**Length series** (``--lengths``): a 5 m road whose curvature varies as 0.04·sin(2πs/120 m) [1/m]
(``examples/make_examples.py``'s ``sine_road``), planned at each length in a fresh process: the
median of 3 cold plans after one not counted, the time per 100 m, the QP's share, and the
process's peak resident memory over its resident memory before the first plan.

Times are wall-clock on a shared machine: run it with nothing else running for figures to quote.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import busplan
from busplan.planning.planner import build_corridors, resolve_settings
from busplan.world.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_online import bench as online_bench  # noqa: E402


def _examples() -> Any:
    spec = importlib.util.spec_from_file_location("make_examples", ROOT / "examples" / "make_examples.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def suite() -> list[tuple[str, str, str, float, Callable[[Any], str]]]:
    """(name, what, vehicle preset, room behind the start [m], generator) of every scenario."""

    def three_vehicles(m: Any) -> str:
        text = m.straight_stopped_vehicle(length=100.0, obstacle_x=(20.0, 28.0))
        for k, (x0, x1, y0, y1) in enumerate(((50.0, 58.0, 1.6, 5.0), (78.0, 86.0, -3.0, -0.6))):
            text += "\n" + m.polygon(
                "obstacle", [(x0, y0), (x1, y0), (x1, y1), (x0, y1)], f"stopped vehicle {k + 2}"
            )
        return text

    return [
        ("right-turn-curb", "right turn, 12 m radius, a low curb the overhang sweeps", "citybus-12m", 5.0,
         lambda m: m.right_turn(approach=40.0, exit_length=45.0)),
        ("junction-right-turn", "right turn on a wide junction, no curb swept", "citybus-12m", 5.0,
         lambda m: m.junction_right_turn(approach=45.0)),
        ("u-road", "narrow U-road (5.6 m) around 15 m, no sweepable space", "citybus-12m", 5.0,
         lambda m: m.u_road(straight=30.0)),
        ("narrow-curve", "3.7 m lane on a 25 m, 120° curve with curbs: near its limit", "citybus-12m", 5.0,
         lambda m: m.turn(half_width=1.85, angle_deg=120.0)),
        ("s-curve-parked-car", "S-curve past a parked car (the tight passage, longer)", "citybus-12m", 5.0,
         lambda m: m.tight_passage(straight=35.0)),
        ("straight-three-vehicles", "100 m straight past three stopped vehicles", "citybus-12m", 5.0,
         three_vehicles),
        ("bus-stop", "kerbside stop between parked cars, approach and departure", "citybus-12m", 12.0,
         lambda m: m.kerbside_stop()),
        ("articulated-junction", "the 18 m bus's right turn at a junction", "articulated-18m", 12.0,
         lambda m: m.junction_right_turn(approach=45.0)),
        ("articulated-turning-circle", "the 18 m bus's EU turning circle", "articulated-18m", 12.0,
         lambda m: m.turning_circle()),
    ]  # fmt: skip


def judge_time(sc: busplan.Scenario, p: busplan.Plan, cfg: Any) -> float:
    """The judge as the planner calls it on the plan's path (both sections of an articulated bus) [s]."""
    if p.path is None:
        return 0.0
    t0 = time.perf_counter()
    busplan.verify(
        sc, p.path.x, p.path.y, p.path.heading, articulation=p.path.articulation,
        sweepable_is_obstacle=cfg.sweepable_is_obstacle, require_wheels_in_drivable=cfg.wheelbase_constraint,
        spacing=cfg.judge_spacing, report=cfg.judge_report,
    )  # fmt: skip
    return time.perf_counter() - t0


def cold(sc: busplan.Scenario, repeat: int) -> dict[str, Any]:
    """The median cold plan and its split [ms]."""
    cfg = resolve_settings(sc, None)
    busplan.plan(sc, cfg)  # not counted: the labelled space of the scenario is built once per process
    rows = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        p = busplan.plan(sc, cfg)
        total = time.perf_counter() - t0
        c0 = time.perf_counter()
        build_corridors(sc, cfg)
        corridors = time.perf_counter() - c0
        judge = judge_time(sc, p, cfg)
        t = p.timing
        rows.append(
            {"total": total, "corridors": corridors, "judge": judge,
             "body points and rest": max(t.geometry_s - corridors - judge, 0.0), "assembly": t.assembly_s,
             "QP": t.solve_s, "iterations": len(p.iterations), "status": p.status.value}
        )  # fmt: skip
    out: dict[str, Any] = {
        k: 1e3 * statistics.median(r[k] for r in rows) for k in rows[0] if k not in ("iterations", "status")
    }
    out["iterations"] = statistics.median(r["iterations"] for r in rows)
    out["status"] = rows[0]["status"]
    return out


def one_length(length: float, repeat: int = 3) -> dict[str, Any]:
    """The length series' row for one length (run in a fresh process: its peak memory is its own)."""
    m = _examples()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "sine.toml"
        path.write_text(m.sine_road(length), encoding="utf-8")
        sc = load_scenario(path)
        base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        first = busplan.plan(sc)  # not counted (the labelled space is built once per process)
        times, solves = [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            p = busplan.plan(sc)
            times.append(time.perf_counter() - t0)
            solves.append(p.timing.solve_s)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    total = statistics.median(times)
    return {
        "length_m": length, "status": first.status.value, "plan_s": total,
        "per_100m_s": total * 100.0 / length,
        "qp_share": statistics.median(solves) / total, "sqp_iterations": len(first.iterations),
        "peak_extra_mb": (peak - base) / 1024.0, "peak_rss_mb": peak / 1024.0,
    }  # fmt: skip


def lengths(series: list[float]) -> list[dict[str, Any]]:
    """Each length in a fresh interpreter (``--one-length``); rows printed as they come."""
    rows = []
    for length in series:
        out = subprocess.run(
            [sys.executable, __file__, "--one-length", str(length)],
            check=True,
            capture_output=True,
            text=True,
        )
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        print(json.dumps(rows[-1]), flush=True)
    return rows


def length_table(rows: list[dict[str, Any]]) -> str:
    """The markdown table of the length series."""
    lines = [
        "| length [m] | status | plan [s] | per 100 m [ms] | QP share | SQP its | peak memory [MB] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['length_m']:g} | {r['status']} | {r['plan_s']:.3f} | {1e3 * r['per_100m_s']:.1f} "
            f"| {100 * r['qp_share']:.0f} % | {r['sqp_iterations']} | {r['peak_extra_mb']:.0f} |"
        )
    return "\n".join(lines)


def main() -> None:
    """Generate, time and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--spacing", type=float, default=0.5, help="replan spacing of the warm drive [m]")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--only", nargs="*", default=None)
    parser.add_argument("--no-warm", action="store_true", help="cold plans only")
    parser.add_argument("--lengths", nargs="*", type=float, default=None, help="the length series [m]")
    parser.add_argument("--one-length", type=float, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    busplan.warm_up()
    if args.one_length is not None:
        print(json.dumps(one_length(args.one_length)))
        return
    if args.lengths is not None:
        rows = lengths(args.lengths or [100.0, 250.0, 500.0, 1000.0, 2000.0])
        print(f"\n{platform.processor() or platform.machine()}, median of 3 cold plans per length")
        print(length_table(rows))
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(rows, indent=1), encoding="utf-8")
        return
    m = _examples()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, what, preset, before, make in suite():
            if args.only and name not in args.only:
                continue
            m.PRESET, m.BEFORE = preset, before
            path = Path(tmp) / f"{name}.toml"
            path.write_text(make(m), encoding="utf-8")
            sc = load_scenario(path)
            row: dict[str, Any] = {"scenario": name, "what": what, "length_m": round(sc.reference.length, 1)}
            row.update(cold(sc, args.repeat))
            if not args.no_warm:
                st = online_bench(path, args.spacing)
                row["warm_median"] = 1e3 * statistics.median(st.warm) if st.warm else math.nan
                row["warm_p99"] = (
                    1e3 * float(sorted(st.warm)[max(int(0.99 * len(st.warm)) - 1, 0)])
                    if st.warm
                    else math.nan
                )
                row["warm_windows"] = len(st.warm)
            results.append(row)
            print(json.dumps(row), flush=True)
    machine = platform.processor() or platform.machine()
    print(f"\n{machine}, {len(results)} scenarios, median of {args.repeat} cold plans")
    print(table(results))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=1), encoding="utf-8")


def table(rows: list[dict[str, Any]]) -> str:
    """The markdown table of the rows [ms]."""
    lines = [
        "| scenario | length [m] | status | cold [ms] | corridors | body points, rest | assembly | QP "
        "| judge | SQP its | warm median [ms] | warm p99 [ms] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        warm = (f"{r['warm_median']:.1f} | {r['warm_p99']:.1f}") if "warm_median" in r else "– | –"
        lines.append(
            f"| {r['scenario']} | {r['length_m']} | {r['status']} | {r['total']:.1f} | {r['corridors']:.1f} "
            f"| {r['body points and rest']:.1f} | {r['assembly']:.1f} | {r['QP']:.1f} | {r['judge']:.1f} "
            f"| {r['iterations']:g} | {warm} |"
        )
    cold_median = statistics.median(r["total"] for r in rows)
    warm = [r["warm_median"] for r in rows if "warm_median" in r]
    warm_cell = f"{statistics.median(warm):.1f} | " if warm else "– | "
    lines.append(f"| **median over the suite** | | | **{cold_median:.1f}** | | | | | | | {warm_cell}|")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
