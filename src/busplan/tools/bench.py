"""The benchmark suite (issue 6): safety, conservativeness, speed and memory of the body models.

Three measurements, each a function returning plain data (written as ``bench.json`` by :func:`run`):

1. **Safety and conservativeness** (:func:`run_safety`): every strategy of
   :data:`busplan.planning.distortion.BODY_MODELS` plans every bundled example and a generated family of gates
   (:func:`gate_scenario`: two obstacle walls leaving a gap of bus width + 2c, on straight roads and on
   left curves). Every converged path, also one the planner itself calls ``unsafe``, is judged again
   here by :func:`busplan.verify` at a finer pose spacing than the planner's own judge.
2. **Speed** (:func:`run_speed`): cold plans (a fresh :func:`busplan.plan` call, corridors built inside)
   and plans with prebuilt corridors, over horizons of 25–500 m on a road of 90° turns and parked cars
   (:func:`speed_scenario`), repeated and summarised by median, quartiles, min and max.
3. **Memory** (:func:`run_memory`): the peak resident set size of one 1 km plan, measured in a child
   process so that nothing else the benchmark did is counted.

Scenarios are built in code (no files), so the suite is self-contained; times are wall-clock
(``time.perf_counter``) on whatever else the machine is doing, which :func:`machine_info` records.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import platform
import resource
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from busplan.core.geometry import ReferencePath
from busplan.core.vehicle import ArticulatedBus, Bus, Vehicle
from busplan.judge.verify import verify
from busplan.planning.distortion import BODY_MODELS
from busplan.planning.plan import Plan, PlanStatus
from busplan.planning.planner import build_corridors, resolve_settings
from busplan.planning.planner import plan as run_plan
from busplan.planning.session import planning_session
from busplan.planning.settings import PlannerSettings
from busplan.world.scenario import Label, Region, Scenario, StartState, band_polygon, load_scenario

FORMAT = "busplan-bench/1"
Progress = Callable[[str], None]
#: Statuses of a plan that converged (the strategy believes its path is fine; the judge may disagree).
CONVERGED = (PlanStatus.SOLVED, PlanStatus.UNSAFE)


# ====================================================================== scenario families
def route(pieces: Sequence[tuple[float, float]], step: float = 1.0) -> np.ndarray:
    """Waypoints (N×2) [m] every ≤ ``step`` of a road from (0, 0) heading +x, built of pieces
    (length [m], curvature [1/m]): straights (κ = 0) and circular arcs (κ > 0 turns left)."""
    x = y = heading = 0.0
    points = [(0.0, 0.0)]
    for length, kappa in pieces:
        n = max(math.ceil(length / step), 1)
        for k in range(1, n + 1):
            s = length * k / n
            if kappa == 0.0:
                points.append((x + s * math.cos(heading), y + s * math.sin(heading)))
            else:
                turn = kappa * s
                points.append(
                    (
                        x + (math.sin(heading + turn) - math.sin(heading)) / kappa,
                        y - (math.cos(heading + turn) - math.cos(heading)) / kappa,
                    )
                )
        x, y = points[-1]
        heading += kappa * length
    return np.asarray(points, dtype=float)


@dataclass(frozen=True)
class GateRoad:
    """A road of the gate family. radius: of the left curve the gate stands on [m], None for a straight
    road; offset: lateral offset of the gap's centre from the lane centre [m] (left positive);
    lane: half-width of the drivable lane [m] (also where the gate's walls end)."""

    name: str
    radius: float | None
    offset: float
    lane: float


#: Gate walls' depth along the road [m]. The judge's penetration is a depth (the distance of the
#: deepest body point to free space), so it is capped by half of this.
GATE_DEPTH = 1.0
GATE_STRAIGHT = 30.0  # gate station on a straight road [m] (road length 60 m)
CURVE_APPROACH = 15.0  # straight before the curve [m]
GATE_INTO_CURVE = 20.0  # gate station after the start of the curve [m]
CURVE_LENGTH = 40.0  # arc length of the curve [m], then 20 m straight


def curve_lane(radius: float, bus: Bus) -> float:
    """Lane half-width [m] for a gate on a curve of ``radius``: the steady-turn swing of the outer front
    corner, sqrt((ρ + w/2)² + (L + f)²) − ρ, plus 2.5 m so that the bus can also straighten through
    the gate (its rear axle then runs up to sqrt(ρ² + (L + f)²) − ρ outside the lane centre)."""
    swing = math.hypot(radius + bus.half_width, bus.front) - radius
    return round(swing + 2.5, 2)


def gate_roads(radii: Sequence[float] = (15.0, 25.0, 50.0), bus: Bus | None = None) -> tuple[GateRoad, ...]:
    """The straight roads (gap centred, and gap 1 m left of the lane centre so that the bus must yaw
    to reach it) and the left curves of the given radii [m] (gap centred on the arc)."""
    bus = bus or Bus()
    straights = (GateRoad("straight", None, 0.0, 3.0), GateRoad("straight-offset", None, 1.0, 3.0))
    return straights + tuple(GateRoad(f"curve-R{r:g}", r, 0.0, curve_lane(r, bus)) for r in radii)


def gate_scenario(road: GateRoad, c: float, bus: Bus | None = None) -> Scenario:
    """Two obstacle walls GATE_DEPTH deep along the road, bounded by road normals, leaving a gap of
    width ``bus.width + 2c`` [m] centred ``road.offset`` from the lane centre; the lane (drivable, no
    sweepable space, so every strategy's body corridor is the whole free space) is ±``road.lane``."""
    bus = bus or Bus()
    if road.radius is None:
        pieces = [(2 * GATE_STRAIGHT, 0.0)]
        s_gate = GATE_STRAIGHT
    else:
        pieces = [(CURVE_APPROACH, 0.0), (CURVE_LENGTH, 1.0 / road.radius), (20.0, 0.0)]
        s_gate = CURVE_APPROACH + GATE_INTO_CURVE
    ref = ReferencePath.from_points(route(pieces))
    half = bus.half_width + c
    far = road.lane + 1.0
    s0, s1 = s_gate - GATE_DEPTH / 2, s_gate + GATE_DEPTH / 2
    regions = (
        Region(Label.DRIVABLE, band_polygon(ref, -10.0, ref.length + 15.0, -road.lane, road.lane), "lane"),
        Region(Label.OBSTACLE, band_polygon(ref, s0, s1, road.offset + half, far), "gate left wall"),
        Region(Label.OBSTACLE, band_polygon(ref, s0, s1, -far, road.offset - half), "gate right wall"),
    )
    return Scenario(f"gate-{road.name}-c{c:g}", bus, ref, regions, StartState())


#: One period of the speed road: (length [m], curvature [1/m]); the turn alternates left / right.
SPEED_STRAIGHT = 26.0
SPEED_RADIUS = 20.0
SPEED_EXIT = 8.0
SPEED_CAR = (16.0, 23.0)  # stations of the parked car within the period's straight [m]


def speed_scenario(horizon: float, bus: Vehicle | None = None) -> Scenario:
    """A street for planning ``horizon`` [m] of rear-axle travel: periods of a 26 m straight with a car
    parked on the right half of the lane (e ∈ [−2.6, −1.0] m, s = 16–23 m: the bus must move ≥ 0.28 m
    left), a 90° turn of radius 20 m (left and right alternately) and an 8 m straight; lane ±2 m, an
    opposite lane to +5.5 m (drivable), a low curb to −4 m (sweepable), from 15 m behind the start
    (the 18 m bus's rear is 9.4 m behind its middle axle). The reference ends where the front bumper
    is at the end of the horizon (+1 m), so N = horizon/Δs for every strategy."""
    bus = bus or Bus()
    total = horizon + bus.front + 1.0
    pieces: list[tuple[float, float]] = []
    cars: list[tuple[float, float]] = []
    s, k = 0.0, 0
    period = SPEED_STRAIGHT + SPEED_RADIUS * math.pi / 2 + SPEED_EXIT
    while s < total:
        turn = (1.0 if k % 2 == 0 else -1.0) / SPEED_RADIUS
        pieces += [(SPEED_STRAIGHT, 0.0), (SPEED_RADIUS * math.pi / 2, turn), (SPEED_EXIT, 0.0)]
        cars.append((s + SPEED_CAR[0], s + SPEED_CAR[1]))
        s += period
        k += 1
    long_road = ReferencePath.from_points(route(pieces))
    ref = ReferencePath.from_points(long_road.position(np.linspace(0.0, total, math.ceil(total) + 1)))
    end = ref.length + 15.0
    regions = [
        Region(Label.DRIVABLE, band_polygon(ref, -15.0, end, -2.0, 2.0), "lane"),
        Region(Label.DRIVABLE, band_polygon(ref, -15.0, end, 2.0, 5.5), "opposite lane"),
        Region(Label.SWEEPABLE, band_polygon(ref, -15.0, end, -4.0, -2.0), "low curb"),
    ]
    regions += [
        Region(Label.OBSTACLE, band_polygon(ref, a, b, -2.6, -1.0), "parked car")
        for a, b in cars
        if a < total
    ]
    return Scenario(f"street-{horizon:g}m", bus, ref, tuple(regions), StartState())


# ====================================================================== configuration
EXAMPLES_DIR = Path(__file__).resolve().parents[3] / "examples"


@dataclass(frozen=True)
class BenchConfig:
    """What to run. strategies: body models; examples: scenario files; roads × clearances: the gate
    family (c [m]); horizons [m] of the speed runs, each ``repeats`` times (``long_repeats`` at
    horizons ≥ 500 m and for the OSQP runs), with ``qp_solver="osqp"`` for arc-circle at
    ``osqp_horizons``; memory_length: planned length of the memory run [m] (0 to skip), once per QP
    solver of ``memory_solvers``; step: Δs [m]; judge_spacing: pose spacing of the benchmark's own
    judge [m]."""

    strategies: tuple[str, ...] = BODY_MODELS
    examples: tuple[Path, ...] = ()
    roads: tuple[GateRoad, ...] = field(default_factory=gate_roads)
    clearances: tuple[float, ...] = (0.0, 0.01, 0.025, 0.05, 0.1, 0.2, 0.3, 0.5)
    horizons: tuple[float, ...] = (25.0, 50.0, 100.0, 200.0, 500.0)
    repeats: int = 5
    long_repeats: int = 3
    osqp_horizons: tuple[float, ...] = (100.0,)
    memory_length: float = 1000.0
    memory_solvers: tuple[str, ...] = ("active-set", "osqp")
    step: float = 0.5
    judge_spacing: float = 0.05
    quick: bool = False

    @classmethod
    def full(cls, examples_dir: Path = EXAMPLES_DIR) -> BenchConfig:
        """The full run: the defaults, with every ``*.toml`` scenario in ``examples_dir`` (sorted)."""
        return cls(examples=tuple(sorted(examples_dir.glob("*.toml"))))

    @classmethod
    def quick_run(cls, examples_dir: Path = EXAMPLES_DIR) -> BenchConfig:
        """A smoke run (< 1 min): one example, four gates, two horizons, two repeats, no OSQP comparison,
        a 100 m memory plan."""
        roads = {r.name: r for r in gate_roads()}
        return cls(
            examples=tuple(p for p in [examples_dir / "straight_stopped_vehicle.toml"] if p.exists()),
            roads=(roads["straight-offset"], roads["curve-R50"]),
            clearances=(0.05, 0.3),
            horizons=(25.0, 100.0),
            repeats=2,
            long_repeats=1,
            osqp_horizons=(),
            memory_length=100.0,
            memory_solvers=("active-set",),
            quick=True,
        )

    def settings(self, strategy: str, **overrides: Any) -> PlannerSettings:
        """Planner settings with this config's Δs, body model ``strategy`` and ``overrides``."""
        return PlannerSettings(step=self.step, body_model=strategy, **overrides)

    def to_dict(self) -> dict[str, Any]:
        """The config as JSON data: the fields, examples by file name, and the planner's default
        clearance_margin [m]."""
        d = asdict(self)
        d["examples"] = [p.name for p in self.examples]
        d["clearance_margin"] = PlannerSettings().clearance_margin
        return d


# ====================================================================== machine
def machine_info() -> dict[str, Any]:
    """CPU model and cores (from /proc/cpuinfo where available), OS, Python and library versions, load."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions: dict[str, str | None] = {}
    for lib in ("busplan", "numpy", "scipy", "osqp", "shapely"):
        try:
            versions[lib] = metadata.version(lib)
        except metadata.PackageNotFoundError:
            versions[lib] = None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "versions": versions,
        "load_average": [round(v, 2) for v in os.getloadavg()] if hasattr(os, "getloadavg") else None,
    }


# ====================================================================== statistics
def spread(samples: Sequence[float]) -> dict[str, float | int]:
    """median, quartiles q1/q3, IQR, min, max and count of ``samples`` (in their unit)."""
    a = np.asarray(samples, dtype=float)
    q1, med, q3 = (float(v) for v in np.percentile(a, [25, 50, 75]))
    return {
        "median": med,
        "q1": q1,
        "q3": q3,
        "iqr": q3 - q1,
        "min": float(a.min()),
        "max": float(a.max()),
        "n": len(a),
    }


# ====================================================================== 1. safety
def judge_plan(
    scenario: Scenario, plan: Plan, spacing: float, *, sweepable_is_obstacle: bool = False
) -> dict[str, Any] | None:
    """The benchmark's own Cartesian verdict on a converged plan's path (None if it did not converge):
    penetration, clearance, wheel exit, body exit [m] and swept area outside drivable [m²]; the
    wheels are always required in drivable space, poses are sampled every ``spacing`` [m]."""
    if plan.status not in CONVERGED or plan.path is None:
        return None
    p = plan.path
    v = verify(scenario, p.x, p.y, p.heading, spacing=spacing, sweepable_is_obstacle=sweepable_is_obstacle)
    return {
        "safe": bool(v.safe),
        "penetration": float(v.penetration),
        "min_clearance": float(v.min_clearance),
        "wheel_exit": float(v.wheel_exit),
        "max_overhang_exit": v.max_overhang_exit,
        "swept_area_outside_drivable": v.swept_area_outside_drivable,
        "worst_penetration_at": list(v.worst_penetration_at) if v.worst_penetration_at else None,
    }


def _safety_run(
    scenario: Scenario, settings: PlannerSettings, cfg: BenchConfig, meta: dict[str, Any]
) -> dict[str, Any]:
    with planning_session():
        t0 = time.perf_counter()
        plan = run_plan(scenario, settings)
        elapsed = time.perf_counter() - t0
    return {
        **meta,
        "scenario": scenario.name,
        "strategy": settings.body_model,
        "status": plan.status.value,
        "converged": plan.status in CONVERGED,
        "iterations": len(plan.iterations),
        "time_s": elapsed,
        "message": plan.message,
        "judge": judge_plan(
            scenario, plan, cfg.judge_spacing, sweepable_is_obstacle=settings.sweepable_is_obstacle
        ),
    }


def run_safety(cfg: BenchConfig, progress: Progress) -> dict[str, Any]:
    """Every strategy on every example and every gate; per-run records and per-strategy summaries."""
    runs: list[dict[str, Any]] = []
    for path in cfg.examples:
        sc = load_scenario(path)
        base = resolve_settings(sc, None)
        for strategy in cfg.strategies:
            settings = replace(base, step=cfg.step, body_model=strategy)
            runs.append(_safety_run(sc, settings, cfg, {"family": "example", "road": sc.name, "c": None}))
        progress(f"safety: example {sc.name}: " + _statuses(runs[-len(cfg.strategies) :]))
    for road in cfg.roads:
        for c in cfg.clearances:
            sc = gate_scenario(road, c)
            meta = {"family": "gate", "road": road.name, "radius": road.radius, "offset": road.offset, "c": c}
            for strategy in cfg.strategies:
                runs.append(_safety_run(sc, cfg.settings(strategy), cfg, meta))
            progress(f"safety: {sc.name}: " + _statuses(runs[-len(cfg.strategies) :]))
    width = Bus().width
    summary = {
        s: summarise_strategy([r for r in runs if r["strategy"] == s], cfg, width) for s in cfg.strategies
    }
    return {
        "gate_depth": GATE_DEPTH,
        "bus_width": width,
        "roads": [asdict(r) for r in cfg.roads],
        "runs": runs,
        "summary": summary,
    }


def _statuses(runs: Sequence[dict[str, Any]]) -> str:
    return ", ".join(f"{r['strategy']} {r['status']}" for r in runs)


def summarise_strategy(runs: Sequence[dict[str, Any]], cfg: BenchConfig, width: float) -> dict[str, Any]:
    """Share solved, worst judged penetration over every converged path, penetrating runs, the narrowest
    gate passed (solved) and the narrowest it believed passable (converged) per road, mean clearance."""
    converged = [r for r in runs if r["judge"] is not None]
    solved = [r for r in runs if r["status"] == PlanStatus.SOLVED.value]
    worst = max(converged, key=lambda r: r["judge"]["penetration"], default=None)
    penetrating = [r for r in converged if r["judge"]["penetration"] > 1e-3]

    def share(family: str) -> dict[str, Any]:
        rs = [r for r in runs if r["family"] == family]
        n_solved = sum(r["status"] == PlanStatus.SOLVED.value for r in rs)
        return {"runs": len(rs), "solved": n_solved, "share": n_solved / len(rs) if rs else None}

    narrowest: dict[str, Any] = {}
    for road in cfg.roads:
        rs = [r for r in runs if r["family"] == "gate" and r["road"] == road.name]
        passed = [r["c"] for r in rs if r["status"] == PlanStatus.SOLVED.value]
        believed = [r["c"] for r in rs if r["converged"]]
        c_min = min(passed) if passed else None
        narrowest[road.name] = {
            "c": c_min,
            "gap_over_width": (width + 2 * c_min) / width if c_min is not None else None,
            "believed_c": min(believed) if believed else None,
            "passed": sorted(passed),
        }
    return {
        "runs": len(runs),
        "solved": len(solved),
        "share_solved": len(solved) / len(runs) if runs else None,
        "examples": share("example"),
        "gates": share("gate"),
        "converged": len(converged),
        "unsafe": sum(r["status"] == PlanStatus.UNSAFE.value for r in runs),
        "penetrating_runs": len(penetrating),
        "worst_penetration": worst["judge"]["penetration"] if worst else None,
        "worst_penetration_scenario": worst["scenario"] if worst else None,
        "worst_wheel_exit": max((r["judge"]["wheel_exit"] for r in converged), default=None),
        "narrowest_gate": narrowest,
        "mean_clearance": (float(np.mean([r["judge"]["min_clearance"] for r in solved])) if solved else None),
        "mean_clearance_gates": _mean([r["judge"]["min_clearance"] for r in solved if r["family"] == "gate"]),
    }


def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if values else None


# ====================================================================== 2. speed
def _timed_plan(
    scenario: Scenario, settings: PlannerSettings, horizon: float, **kw: Any
) -> tuple[Plan, float]:
    with planning_session():
        t0 = time.perf_counter()
        plan = run_plan(scenario, settings, horizon=horizon, **kw)
        return plan, time.perf_counter() - t0


def run_speed(cfg: BenchConfig, progress: Progress) -> dict[str, Any]:
    """Per (strategy, horizon): cold and prebuilt-corridor times, corridor build and judge times, the
    geometry / assembly / solve split, SQP iterations and cost per station; arc-circle with OSQP."""
    variants = [(s, "active-set") for s in cfg.strategies]
    if "arc-circle" in cfg.strategies:
        variants += [("arc-circle", "osqp")]
    warm_up = speed_scenario(25.0)
    for strategy, solver in variants:  # imports, caches and allocators, not timed
        run_plan(warm_up, cfg.settings(strategy, qp_solver=solver), horizon=25.0)
    samples: dict[tuple[str, str, float], dict[str, list[Any]]] = {}
    scenarios = {h: speed_scenario(h) for h in cfg.horizons}
    for h in cfg.horizons:
        todo = [(s, q) for s, q in variants if q == "active-set" or h in cfg.osqp_horizons]
        repeats = cfg.repeats if h < 500 else cfg.long_repeats
        for rep in range(max(repeats, cfg.long_repeats)):  # interleaved across strategies
            for strategy, solver in todo:
                if rep >= (cfg.long_repeats if solver == "osqp" else repeats):
                    continue
                settings = cfg.settings(strategy, qp_solver=solver)
                sc = scenarios[h]
                rec = samples.setdefault((strategy, solver, h), {k: [] for k in _SAMPLE_KEYS})
                cold, t_cold = _timed_plan(sc, settings, h)
                t0 = time.perf_counter()
                corridors = build_corridors(sc, settings)
                t_corr = time.perf_counter() - t0
                warm, t_warm = _timed_plan(sc, settings, h, corridors=corridors)
                for key, value in (("cold", t_cold), ("warm", t_warm), ("corridors", t_corr)):
                    rec[key].append(value)
                rec["plans"].append(cold)
                rec["warm_plans"].append(warm)
            progress(f"speed: {h:g} m, repeat {rep + 1}/{repeats} done")
    results = []
    for (strategy, solver, h), rec in samples.items():
        results.append(_speed_result(strategy, solver, h, rec, scenarios[h], cfg))
    return {
        "step": cfg.step,
        "horizons": list(cfg.horizons),
        "scenario": "street: 26 m straights with a parked car, alternating 90° turns of radius 20 m",
        "results": results,
        "targets": speed_targets(results, samples),
    }


_SAMPLE_KEYS = ("cold", "warm", "corridors", "plans", "warm_plans")


def _speed_result(
    strategy: str, solver: str, h: float, rec: dict[str, list[Any]], sc: Scenario, cfg: BenchConfig
) -> dict[str, Any]:
    plans: list[Plan] = rec["plans"]
    warm: list[Plan] = rec["warm_plans"]
    first = plans[0]
    n = len(first.path.s) - 1 if first.path is not None else round(h / cfg.step)
    judge_s = None
    if first.path is not None and first.status in CONVERGED:
        t0 = time.perf_counter()
        p = first.path
        verify(sc, p.x, p.y, p.heading, spacing=PlannerSettings().judge_spacing)
        judge_s = time.perf_counter() - t0
    cold = spread(rec["cold"])
    return {
        "strategy": strategy,
        "qp_solver": solver,
        "horizon": h,
        "stations": n,
        "status": sorted({p.status.value for p in plans}),
        "converged_all": all(p.status in CONVERGED for p in plans + warm),
        "iterations": spread([len(p.iterations) for p in plans]),
        "cold_s": cold,
        "prebuilt_corridors_s": spread(rec["warm"]),
        "corridors_s": spread(rec["corridors"]),
        "judge_s": judge_s,
        "split_cold_s": {k: spread([getattr(p.timing, f"{k}_s") for p in plans])["median"] for k in _SPLIT},
        "split_prebuilt_s": {
            k: spread([getattr(p.timing, f"{k}_s") for p in warm])["median"] for k in _SPLIT
        },
        "per_station_ms": 1e3 * cold["median"] / n,
        "per_station_prebuilt_ms": 1e3 * spread(rec["warm"])["median"] / n,
    }


_SPLIT = ("geometry", "assembly", "solve")


def speed_targets(
    results: Sequence[dict[str, Any]], samples: dict[Any, dict[str, list[Any]]]
) -> dict[str, Any]:
    """Arc-circle ≤ 30 ms cold at 100 m; ≥ 3× faster than finite-difference at the same result (both
    solved and max |Δe_y| ≤ 2 cm between their paths), per horizon."""
    by = {(r["strategy"], r["qp_solver"], r["horizon"]): r for r in results}
    out: dict[str, Any] = {
        "cold_100m_target_ms": 30.0,
        "speedup_target": 3.0,
        "same_result_tolerance_m": 0.02,
    }
    arc100 = by.get(("arc-circle", "active-set", 100.0))
    out["cold_100m_ms"] = 1e3 * arc100["cold_s"]["median"] if arc100 else None
    out["prebuilt_100m_ms"] = 1e3 * arc100["prebuilt_corridors_s"]["median"] if arc100 else None
    out["cold_100m_met"] = bool(arc100 and out["cold_100m_ms"] <= 30.0)
    speedups = {}
    for (strategy, solver, h), arc in by.items():
        fd = by.get(("finite-difference", "active-set", h))
        if strategy != "arc-circle" or solver != "active-set" or fd is None:
            continue
        pa = samples[("arc-circle", "active-set", h)]["plans"][0]
        pf = samples[("finite-difference", "active-set", h)]["plans"][0]
        both = pa.solved and pf.solved and pa.path is not None and pf.path is not None
        diff = float(np.max(np.abs(pa.path.e_y - pf.path.e_y))) if both else None
        ratio = fd["cold_s"]["median"] / arc["cold_s"]["median"]
        ratio_prebuilt = fd["prebuilt_corridors_s"]["median"] / arc["prebuilt_corridors_s"]["median"]
        same = diff is not None and diff <= 0.02
        speedups[f"{h:g}"] = {
            "cold": ratio,
            "prebuilt": ratio_prebuilt,
            "max_lateral_difference_m": diff,
            "same_result": same,
            "met": bool(same and ratio >= 3.0),
        }
    out["speedup_vs_finite_difference"] = speedups
    out["speedup_met"] = bool(speedups) and all(v["met"] for v in speedups.values())
    return out


# ====================================================================== articulated
#: The articulated bus's cold 100 m plan may take at most this many times the rigid bus's.
ARTICULATED_RATIO_TARGET = 2.0


def run_articulated(cfg: BenchConfig, progress: Progress, horizon: float = 100.0) -> dict[str, Any]:
    """Cold plans of ``citybus-12m`` and ``articulated-18m`` over the same ``horizon`` [m] of the speed
    street (the default body model "projection", which the articulated bus takes), alternating, ``repeats``
    pairs (at least 9): medians, the split, SQP iterations and the time ratio against
    :data:`ARTICULATED_RATIO_TARGET`."""
    settings = cfg.settings("projection")
    buses: dict[str, Vehicle] = {"citybus-12m": Bus(), "articulated-18m": ArticulatedBus()}
    scenarios = {name: speed_scenario(horizon, bus) for name, bus in buses.items()}
    for sc in scenarios.values():  # imports, caches and allocators, not timed
        run_plan(speed_scenario(25.0, sc.bus), settings, horizon=25.0)
    times: dict[str, list[float]] = {name: [] for name in buses}
    plans: dict[str, list[Plan]] = {name: [] for name in buses}
    for rep in range(max(cfg.repeats, 9)):
        for name, sc in scenarios.items():
            fresh = replace(sc)  # a fresh scenario object: nothing cached from the last plan
            p, t = _timed_plan(fresh, settings, horizon)
            times[name].append(t)
            plans[name].append(p)
        progress(f"articulated: repeat {rep + 1} done")
    out: dict[str, Any] = {"horizon": horizon, "body_model": "projection", "buses": {}}
    for name in buses:
        ps = plans[name]
        out["buses"][name] = {
            "status": sorted({p.status.value for p in ps}),
            "cold_s": spread(times[name]),
            "iterations": spread([len(p.iterations) for p in ps]),
            "split_s": {k: spread([getattr(p.timing, f"{k}_s") for p in ps])["median"] for k in _SPLIT},
        }
    ratio = times_ratio(times["articulated-18m"], times["citybus-12m"])
    out["ratio"] = ratio
    out["target"] = ARTICULATED_RATIO_TARGET
    out["met"] = ratio <= ARTICULATED_RATIO_TARGET
    return out


def times_ratio(a: Sequence[float], b: Sequence[float]) -> float:
    """median(a) / median(b)."""
    return float(np.median(a) / np.median(b))


# ====================================================================== 3. memory
def memory_child(length: float, step: float, qp_solver: str = "active-set") -> None:
    """Run in a child process: plan ``length`` [m] of the speed street with arc-circle and print a JSON
    line with the RSS before the plan and the peak RSS of the process [MB]."""
    sc = speed_scenario(length)
    before = _proc_status()
    t0 = time.perf_counter()
    plan = run_plan(sc, PlannerSettings(step=step, qp_solver=qp_solver), horizon=length)
    elapsed = time.perf_counter() - t0
    after = _proc_status()
    out = {
        "qp_solver": qp_solver,
        "status": plan.status.value,
        "stations": len(plan.path.s) - 1 if plan.path is not None else None,
        "time_s": elapsed,
        "solve_s": plan.timing.solve_s,
        "rss_before_plan_mb": before.get("VmRSS"),
        "peak_rss_mb": after.get("VmHWM"),
        "ru_maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }
    print(json.dumps(out))


def _proc_status() -> dict[str, float]:
    """VmRSS and VmHWM of this process [MB] from /proc/self/status (empty where there is no /proc)."""
    out: dict[str, float] = {}
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            key, _, value = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                out[key] = float(value.split()[0]) / 1024.0
    except OSError:
        pass
    return out


def run_memory(cfg: BenchConfig, progress: Progress) -> dict[str, Any]:
    """Peak RSS of one plan of ``cfg.memory_length`` m, each QP solver of ``cfg.memory_solvers`` in
    its own fresh child process (target ≤ 300 MB for the default solver, the first)."""
    if cfg.memory_length <= 0 or not cfg.memory_solvers:
        return {"skipped": True}
    runs = []
    for solver in cfg.memory_solvers:
        progress(f"memory: planning {cfg.memory_length:g} m ({solver}) in a child process")
        before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        args = f"{cfg.memory_length!r}, {cfg.step!r}, {solver!r}"
        code = f"import busplan.tools.bench as b; b.memory_child({args})"
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
        after = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        if proc.returncode != 0:
            raise RuntimeError(
                f"the memory child failed (exit {proc.returncode}): {proc.stderr.strip()[-2000:]}"
            )
        child = json.loads(proc.stdout.strip().splitlines()[-1])
        if child["peak_rss_mb"] is None:
            child["peak_rss_mb"] = child["ru_maxrss_mb"]
        # RUSAGE_CHILDREN is the largest child so far: it names this child only if it grew
        child["rusage_children_mb"] = after / 1024.0 if after > before else None
        runs.append(child)
    return {
        "length_m": cfg.memory_length,
        "step": cfg.step,
        "strategy": "arc-circle",
        "target_mb": 300.0,
        "runs": runs,
        "met": bool(runs[0]["peak_rss_mb"] <= 300.0),
    }


# ====================================================================== everything
def run(cfg: BenchConfig, progress: Progress | None = None) -> dict[str, Any]:
    """Run the three measurements and return the bench.json content (format busplan-bench/1)."""
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    machine = machine_info()
    safety = run_safety(cfg, say)
    speed = run_speed(cfg, say)
    articulated = run_articulated(cfg, say)
    memory = run_memory(cfg, say)
    machine["load_average_end"] = (
        [round(v, 2) for v in os.getloadavg()] if hasattr(os, "getloadavg") else None
    )
    return {
        "format": FORMAT,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "command": "busplan bench" + (" --quick" if cfg.quick else ""),
        "quick": cfg.quick,
        "duration_s": time.perf_counter() - t0,
        "machine": machine,
        "config": cfg.to_dict(),
        "strategies": list(cfg.strategies),
        "safety": safety,
        "speed": speed,
        "articulated": articulated,
        "memory": memory,
    }
