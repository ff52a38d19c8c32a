"""The benchmark suite (busplan.tools.bench, busplan.cli.bench): scenario families, statistics, and a smoke
run whose bench.json must hold every strategy and every field, with a report that quotes it."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
import typer
from typer.testing import CliRunner

from busplan.cli.bench import FIGURES, register, run_bench
from busplan.core.vehicle import Bus
from busplan.planning.distortion import BODY_MODELS
from busplan.tools.bench import (
    BenchConfig,
    GateRoad,
    gate_roads,
    gate_scenario,
    route,
    speed_scenario,
    spread,
)
from busplan.world.scenario import Label

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


# ---------------------------------------------------------------------- scenario families
def test_route_builds_straights_and_arcs_of_the_given_lengths_and_turns() -> None:
    pts = route([(10.0, 0.0), (math.pi * 10.0 / 2, 0.1), (5.0, 0.0)], step=0.5)
    seg = np.hypot(*np.diff(pts, axis=0).T)
    assert seg.max() <= 0.5 + 1e-12
    # a quarter circle of radius 10 to the left after 10 m, then 5 m heading +y
    np.testing.assert_allclose(pts[-1], [20.0, 15.0], atol=1e-9)


@pytest.mark.parametrize("road", gate_roads(), ids=lambda r: r.name)
@pytest.mark.parametrize("c", [0.0, 0.05])
def test_a_gate_leaves_a_gap_of_bus_width_plus_2c_along_the_road_normal(road: GateRoad, c: float) -> None:
    """Just inside the gap's edges the normal line through the gate is free; just outside it is in a wall."""
    bus = Bus()
    sc = gate_scenario(road, c, bus)
    walls = [r.polygon for r in sc.regions if r.label is Label.OBSTACLE]
    assert len(walls) == 2
    ref = sc.reference
    s_mid = np.mean([ref.to_road(np.asarray(w.centroid.coords))[0][0] for w in walls])
    half = bus.half_width + c
    for inside, sign in ((half - 1e-4, 1), (half + 1e-4, 1), (half - 1e-4, -1), (half + 1e-4, -1)):
        p = shapely.Point(ref.to_cartesian(s_mid, road.offset + sign * inside))
        hit = any(w.covers(p) for w in walls)
        assert hit == (inside > half), (road.name, c, sign, inside)


def test_curve_lanes_leave_room_for_the_swinging_front_corner() -> None:
    bus = Bus()
    for road in gate_roads(bus=bus):
        if road.radius is not None:
            swing = math.hypot(road.radius + bus.half_width, bus.front) - road.radius
            assert road.lane >= swing + 2.0
            assert road.lane < road.radius  # the road-aligned frame stays defined in the lane


def test_the_speed_street_has_the_length_the_horizon_needs_and_parked_cars() -> None:
    bus = Bus()
    for h in (25.0, 100.0):
        sc = speed_scenario(h, bus)
        assert sc.reference.length == pytest.approx(h + bus.front + 1.0, abs=0.05)
        cars = [r for r in sc.regions if r.label is Label.OBSTACLE]
        assert len(cars) >= 1


def test_spread_gives_median_quartiles_and_range() -> None:
    s = spread([4.0, 1.0, 3.0, 2.0, 5.0])
    assert (s["median"], s["q1"], s["q3"], s["iqr"], s["min"], s["max"], s["n"]) == (3, 2, 4, 2, 1, 5, 5)


# ---------------------------------------------------------------------- smoke run
SAFETY_FIELDS = {
    "runs",
    "solved",
    "share_solved",
    "examples",
    "gates",
    "converged",
    "unsafe",
    "penetrating_runs",
    "worst_penetration",
    "worst_penetration_scenario",
    "worst_wheel_exit",
    "narrowest_gate",
    "mean_clearance",
    "mean_clearance_gates",
}
SPEED_FIELDS = {
    "strategy",
    "qp_solver",
    "horizon",
    "stations",
    "status",
    "converged_all",
    "iterations",
    "cold_s",
    "prebuilt_corridors_s",
    "corridors_s",
    "judge_s",
    "split_cold_s",
    "split_prebuilt_s",
    "per_station_ms",
    "per_station_prebuilt_ms",
}
SPREAD_FIELDS = {"median", "q1", "q3", "iqr", "min", "max", "n"}


@pytest.fixture(scope="module")
def smoke(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """The quick run restricted to one example, one gate and one horizon (with the OSQP variant)."""
    out = tmp_path_factory.mktemp("bench")
    roads = {r.name: r for r in gate_roads()}
    cfg = BenchConfig(
        examples=(EXAMPLES / "straight_stopped_vehicle.toml",),
        roads=(roads["straight-offset"],),
        clearances=(0.1,),
        horizons=(25.0,),
        repeats=1,
        long_repeats=1,
        osqp_horizons=(25.0,),
        memory_length=30.0,
        memory_solvers=("active-set",),
        quick=True,
    )
    messages: list[str] = []
    run_bench(cfg, out, out / "docs" / "benchmarks.md", messages.append)
    assert any(m.startswith("safety:") for m in messages) and any(m.startswith("speed:") for m in messages)
    return out, json.loads((out / "bench.json").read_text())


def test_bench_json_has_every_strategy_and_every_field(smoke: tuple[Path, dict[str, Any]]) -> None:
    _, r = smoke
    assert r["format"] == "busplan-bench/1"
    assert r["strategies"] == list(BODY_MODELS)
    m = r["machine"]
    assert m["cpu"] and m["cores"] >= 1 and m["python"]
    assert set(m["versions"]) >= {"numpy", "scipy", "osqp", "shapely"}
    assert all(m["versions"][k] for k in ("numpy", "scipy", "osqp", "shapely"))
    summary = r["safety"]["summary"]
    assert set(summary) == set(BODY_MODELS)
    for s in BODY_MODELS:
        assert set(summary[s]) >= SAFETY_FIELDS, s
        assert set(summary[s]["narrowest_gate"]) == {"straight-offset"}
        assert summary[s]["runs"] == 2  # one example, one gate
    runs = r["safety"]["runs"]
    assert {x["strategy"] for x in runs} == set(BODY_MODELS)
    for x in runs:  # every converged path was judged by the benchmark itself
        assert (x["judge"] is not None) == (x["status"] in ("solved", "unsafe"))
    results = r["speed"]["results"]
    assert {(x["strategy"], x["qp_solver"]) for x in results} == {(s, "active-set") for s in BODY_MODELS} | {
        ("arc-circle", "osqp")
    }
    for x in results:
        assert set(x) >= SPEED_FIELDS
        for key in ("cold_s", "prebuilt_corridors_s", "corridors_s", "iterations"):
            assert set(x[key]) == SPREAD_FIELDS
        assert set(x["split_prebuilt_s"]) == {"geometry", "assembly", "solve"}
        assert x["stations"] == 50  # 25 m at Δs = 0.5 m
        assert x["cold_s"]["median"] > 0
    t = r["speed"]["targets"]
    assert {"cold_100m_met", "speedup_met", "speedup_vs_finite_difference"} <= set(t)
    assert "25" in t["speedup_vs_finite_difference"]
    mem = r["memory"]
    assert [x["qp_solver"] for x in mem["runs"]] == ["active-set"]
    for x in mem["runs"]:
        assert x["status"] == "solved" and x["stations"] == 60
        assert 0 < x["rss_before_plan_mb"] <= x["peak_rss_mb"]
    assert isinstance(mem["met"], bool)


def test_the_report_quotes_the_runs_numbers_and_has_its_figures(smoke: tuple[Path, dict[str, Any]]) -> None:
    out, r = smoke
    text = (out / "docs" / "benchmarks.md").read_text()
    for name in FIGURES.values():
        assert (out / "docs" / "figures" / name).stat().st_size > 1000
        assert f"figures/{name}" in text
    arc = next(
        x for x in r["speed"]["results"] if x["strategy"] == "arc-circle" and x["qp_solver"] == "active-set"
    )
    assert f"{1e3 * arc['cold_s']['median']:.1f}" in text
    assert r["machine"]["cpu"] in text
    for s in BODY_MODELS:
        assert f"`{s}`" in text
    assert "### The expectations, checked" in text


def test_the_bench_command_refuses_an_out_path_that_is_a_file(tmp_path: Path) -> None:
    app = typer.Typer()

    @app.callback()
    def _root() -> None:
        """test app"""

    register(app)
    target = tmp_path / "file"
    target.write_text("x")
    result = CliRunner().invoke(app, ["bench", "--quick", "--out", str(target)])
    assert result.exit_code == 2
    assert "must be a directory" in result.output
    helptext = CliRunner().invoke(app, ["bench", "--help"]).output
    assert "--quick" in helptext and "--out" in helptext and "--docs" in helptext
