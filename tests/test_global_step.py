"""The global step and the witness search (issue 17): a reference on the wrong line is no reason to
refuse, a refusal says what was searched, and the witness search finds known-feasible paths and none
where a closed-form argument rules every path out.

Feasibility is shown independently of the planner: by a closed-form path (a straight line) that the
judge calls safe. Infeasibility by a gap narrower than the bus.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import busplan
from busplan import PlannerSettings, PlanStatus
from busplan.judge.verify import verify
from busplan.tools import fuzz as fz
from busplan.tools.witness import find_witness
from busplan.world.scenario import Scenario, scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def _island_document(reference_side: float) -> dict[str, Any]:
    """A straight 10 m wide road (y ∈ [−5, 5]) with an island at x ∈ [30, 42], y ∈ [1.5, 3.2]: the
    gap on its left (1.8 m) is narrower than the bus (2.54 m), the right side is wide open. The
    reference runs along y = 0 until x = 15, then swerves to y = ``reference_side`` past the island
    and back to y = 0 by x = 60."""
    x = np.arange(0.0, 81.0, 1.0)
    y = np.where(
        x < 15, 0.0, np.where(x > 57, 0.0, reference_side * np.sin(np.pi * np.clip((x - 15) / 42, 0, 1)) ** 2)
    )
    return {
        "name": "island",
        "reference": {"points": np.stack([x, y], axis=1).tolist()},
        "regions": [
            {"label": "drivable", "polygon": [[-10, -5], [95, -5], [95, 5], [-10, 5]]},
            {"label": "obstacle", "polygon": [[30, 1.5], [42, 1.5], [42, 3.2], [30, 3.2]]},
        ],
    }


def _straight_poses(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The closed-form witness: the straight line y = 0 from the start to where the front bumper
    reaches x = 80, every 0.1 m."""
    x = np.arange(0.0, 80.0 - scenario.bus.front + 1e-9, 0.1)
    return x, np.zeros_like(x), np.zeros_like(x)


def _gate_document() -> dict[str, Any]:
    """A straight road closed by a gate 2.4 m wide (x ∈ [30, 31]), narrower than the bus's 2.54 m:
    no path of the body passes it, whatever the steering."""
    return {
        "name": "gate",
        "reference": {"points": [[float(x), 0.0] for x in range(0, 71)]},
        "regions": [
            {"label": "drivable", "polygon": [[-10, -4], [85, -4], [85, 4], [-10, 4]]},
            {"label": "obstacle", "polygon": [[30, 1.2], [31, 1.2], [31, 4.5], [30, 4.5]]},
            {"label": "obstacle", "polygon": [[30, -4.5], [31, -4.5], [31, -1.2], [30, -1.2]]},
        ],
    }


def test_the_closed_form_witness_of_the_island_road_is_safe() -> None:
    """The straight line past the island on its wide side is a safe path (so any refusal is false)."""
    sc = scenario_from_dict(_island_document(4.0))
    v = verify(sc, *_straight_poses(sc))
    assert v.safe and v.min_clearance > 0.2


def test_a_reference_on_the_wrong_side_of_an_obstacle_is_planned_on_the_other() -> None:
    """The reference passes the island through a gap the bus does not fit: the SQP alone refuses,
    the planner (with its global step) plans past the island's other side, judged safe again."""
    sc = scenario_from_dict(_island_document(4.0))
    alone = busplan.plan(sc, PlannerSettings(global_step=False))
    assert alone.status is PlanStatus.INFEASIBLE
    result = busplan.plan(scenario_from_dict(_island_document(4.0)))
    assert result.status is PlanStatus.SOLVED, result.message
    assert result.path is not None
    beside = (result.path.x > 29.0) & (result.path.x < 43.0)
    assert np.all(result.path.y[beside] < 1.5 - sc.bus.half_width)  # passes on the island's right
    assert not fz.check_plan(sc, result, elapsed=0.0)  # judged again at 0.05 m, kinematics recomputed
    # stations and offsets are those of the original reference: the path ends where the front
    # bumper reaches the end of it
    assert result.path.s[-1] == pytest.approx(sc.reference.length - sc.bus.front, abs=0.6)


def test_a_plan_along_a_reference_on_the_right_line_does_not_take_the_global_step() -> None:
    """Where the reference is on a good line the SQP solves it alone: the global step is not taken
    (the message says nothing of a guide or a search)."""
    result = busplan.plan(scenario_from_dict(_island_document(-2.0)))
    assert result.status is PlanStatus.SOLVED
    assert "guide" not in result.message and "search" not in result.message


def test_a_time_limit_too_short_for_the_global_step_gives_no_answer_not_a_refusal() -> None:
    """With a time limit that leaves no time for the global step, the SQP's certificate along a
    reference on the wrong line is not reported as infeasible: the plan is not_converged and says
    why; it carries no path the judge did not see."""
    sc = scenario_from_dict(_island_document(4.0))
    assert busplan.plan(sc, PlannerSettings(global_step=False)).status is PlanStatus.INFEASIBLE
    result = busplan.plan(sc, PlannerSettings(time_limit=0.25))
    assert result.status is PlanStatus.NOT_CONVERGED, result.message
    # (the time limit is below the global step's least time, so this holds on any machine; on one so
    # slow that the SQP itself hits the limit, the message says that instead)
    assert "global step" in result.message or result.message.startswith("time limit")
    assert result.verdict is None and not result.verified
    assert not fz.check_plan(sc, result, elapsed=0.0)


def test_a_refusal_says_what_was_searched_and_claims_no_proof() -> None:
    """In the closed-form infeasible gate the planner refuses; the message says that the refusal is
    about its corridors and bounded search, not a proof, and the diagnosis lists the guide and the
    search with how long it ran."""
    result = busplan.plan(scenario_from_dict(_gate_document()), PlannerSettings(search_budget=0.5))
    assert result.status is PlanStatus.INFEASIBLE
    assert "not a proof" in result.message
    kinds = [d.kind for d in result.diagnosis]
    assert kinds[0] in fz.DIAGNOSIS_KINDS and "guide" in kinds and "search" in kinds
    search = next(d for d in result.diagnosis if d.kind == "search")
    assert " s (" in search.text and search.s_to < 31.0  # how long, and it stopped at the gate
    assert not fz.check_plan(scenario_from_dict(_gate_document()), result, elapsed=0.0)


def test_the_witness_finds_a_known_feasible_path() -> None:
    """On the island road (reference on the wrong side) and on the bundled stopped-vehicle example
    the witness search finds a path, and the judge, at half the spacing, calls it safe; its curvature
    and rate, recomputed from the poses, are within the bus's limits."""
    for sc in (
        scenario_from_dict(_island_document(4.0)),
        busplan.load_scenario(EXAMPLES / "straight_stopped_vehicle.toml"),
    ):
        report = find_witness(sc, budget=20.0)
        assert report.found, report.result.reason
        r = report.result
        v = verify(sc, r.x, r.y, r.heading, spacing=0.05)
        assert v.safe, v.problems
        assert not fz.kinematic_violations(report.plan, sc)
        assert r.stations[-1] >= r.goal


def test_the_witness_finds_none_in_a_gate_narrower_than_the_bus() -> None:
    """No path passes a 2.4 m gate with a 2.54 m bus: the witness search finds none and says how far
    it got (not past the gate)."""
    report = find_witness(scenario_from_dict(_gate_document()), budget=10.0)
    assert not report.found
    assert report.result.reach < 31.0
    assert report.plan.status is PlanStatus.INFEASIBLE and report.plan.path is None


def test_witness_command_writes_a_plan_file_verify_accepts(tmp_path: Path) -> None:
    """busplan witness: exit 0 with a witness (the file verifies safe), 1 without (the file is still
    written, with an empty path), 2 for a bad budget; nothing else is written."""
    road = tmp_path / "island.toml"
    gate = tmp_path / "gate.toml"
    from busplan.maps.toml_writer import dumps

    road.write_text(dumps(_island_document(4.0)), encoding="utf-8")
    gate.write_text(dumps(_gate_document()), encoding="utf-8")
    cli = [sys.executable, "-m", "busplan.cli"]

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([*cli, *args], capture_output=True, text=True, timeout=300)

    found = run("witness", str(road), "-o", str(tmp_path / "w.json"), "--budget", "20")
    assert found.returncode == 0, found.stdout + found.stderr
    assert "witness found" in found.stdout
    data = json.loads((tmp_path / "w.json").read_text())
    assert data["format"] == "busplan-plan/1" and data["status"] == "solved" and data["witness"]["found"]
    checked = run("verify", str(road), str(tmp_path / "w.json"))
    assert checked.returncode == 0, checked.stdout
    none = run("witness", str(gate), "-o", str(tmp_path / "g.json"), "--budget", "3")
    assert none.returncode == 1 and "no witness" in none.stdout
    assert json.loads((tmp_path / "g.json").read_text())["path"]["x"] == []
    bad = run("witness", str(gate), "--budget", "0")
    assert bad.returncode == 2 and "--budget" in bad.stderr and "Traceback" not in bad.stderr


def test_rect_clearances_match_shapely() -> None:
    """The capped clearance of bus rectangles in a region (the guide's and the search's test) equals
    shapely's distance from the rectangle to the region's boundary where the rectangle lies inside,
    and is −1 exactly where it does not."""
    import shapely

    from busplan.core.vehicle import Bus
    from busplan.judge.geometry import Region, rect_clearances
    from busplan.judge.verify import body_polygons

    geom = shapely.Polygon([(0, -4), (60, -4), (60, 4), (40, 4), (35, 1.8), (30, 4), (0, 4)])
    region = Region(geom)
    bus = Bus()
    rng = np.random.default_rng(7)
    x, y, h = rng.uniform(-5, 55, 400), rng.uniform(-3, 3, 400), rng.uniform(-0.4, 0.4, 400)
    got = rect_clearances(bus.outline(), region, x, y, h, 0.5)
    polys = body_polygons(bus, x, y, h)
    inside = np.array([geom.contains(p) for p in polys])
    want = np.array([min(geom.exterior.distance(p), 0.5) for p in polys])
    assert inside.any() and (~inside).any()
    np.testing.assert_array_equal(got < 0, ~inside)
    np.testing.assert_allclose(got[inside], want[inside], atol=1e-9)
