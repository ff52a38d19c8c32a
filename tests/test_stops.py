"""Bus stops: the [stop] table, docking planned as constraints, the judge's own measurement against
exact geometry, refusals that say why, plan files, and the stop-length search."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
import shapely

import busplan
from busplan.core.vehicle import ArticulatedBus, Bus
from busplan.judge.verify import verify
from busplan.world.scenario import scenario_from_dict
from busplan.world.space import labelled_space

ROOT = Path(__file__).resolve().parents[1]
STOPS = ROOT / "examples" / "stops"


def cli(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "busplan.cli", *map(str, args)], capture_output=True, text=True, timeout=600
    )


def document(name: str) -> dict:
    return tomllib.loads((STOPS / f"{name}.toml").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def kerbside() -> tuple[busplan.Scenario, busplan.Plan]:
    sc = busplan.load_scenario(STOPS / "kerbside_stop.toml")
    return sc, busplan.plan(sc)


def door_centres(bus: Bus, stop, x: float, y: float, heading: float) -> list[np.ndarray]:  # type: ignore[no-untyped-def]
    """The test's own door centres on the kerb-side edge of a rigid bus."""
    c, s = math.cos(heading), math.sin(heading)
    out = []
    for d in stop.doors_of(bus):
        q = np.array([bus.front - d, stop.sign * bus.half_width])
        out.append(np.array([x + c * q[0] - s * q[1], y + s * q[0] + c * q[1]]))
    return out


# ---------------------------------------------------------------------- docking
@pytest.mark.parametrize("name", ["kerbside_stop", "layby_stop", "curved_stop"])
def test_bundled_stops_are_solved_and_docked_within_tolerance(name: str) -> None:
    sc = busplan.load_scenario(STOPS / f"{name}.toml")
    p = busplan.plan(sc)
    assert p.solved, p.message
    m = p.verdict.stop if p.verdict is not None else None
    assert m is not None and m.within
    stop = sc.stop
    assert stop is not None and p.path is not None
    # independent of the judge: the door centres' distance to the kerb line with GEOS
    k = m.index
    line = stop.line
    for gap, door in zip(
        m.gaps, door_centres(sc.bus, stop, p.path.x[k], p.path.y[k], p.path.heading[k]), strict=True
    ):
        assert stop.gap[0] <= gap <= stop.gap[1]
        assert line.distance(shapely.Point(door)) == pytest.approx(gap, abs=1e-9)
    front = door_centres(sc.bus, stop, p.path.x[k], p.path.y[k], p.path.heading[k])[0]
    along = line.project(shapely.Point(front)) - line.project(shapely.Point(stop.marker))
    assert abs(along) <= stop.position_tolerance and along == pytest.approx(m.position_error, abs=1e-9)
    assert abs(m.heading_error) <= stop.heading_tolerance
    # the platform is never swept: every station's body outside obstacle space
    space = labelled_space(sc.regions)
    for x, y, th in zip(p.path.x, p.path.y, p.path.heading, strict=True):
        body = shapely.Polygon(busplan.world.scenario.place(sc.bus.outline(), x, y, th))
        assert body.difference(space.allowed).area < 1e-9


def test_plan_goes_on_past_the_stop_or_ends_there(kerbside: tuple[busplan.Scenario, busplan.Plan]) -> None:
    sc, p = kerbside
    assert p.verdict is not None and p.verdict.stop is not None and p.path is not None
    assert p.verdict.stop.index < len(p.path.s) - 10  # it departs
    assert sc.stop is not None
    ends = dataclasses.replace(sc, stop=dataclasses.replace(sc.stop, depart=False))
    q = busplan.plan(ends)
    assert q.solved and q.path is not None and q.verdict is not None and q.verdict.stop is not None
    assert q.verdict.stop.index == len(q.path.s) - 1


def test_articulated_bus_docks_with_its_rear_door_too() -> None:
    sc = busplan.with_vehicle(busplan.load_scenario(STOPS / "layby_stop.toml"), ArticulatedBus())
    p = busplan.plan(sc)
    assert p.solved, p.message
    m = p.verdict.stop if p.verdict is not None else None
    assert m is not None and m.within and len(m.gaps) == 3
    assert all(0.0 <= g <= 0.05 for g in m.gaps)


@pytest.mark.parametrize(
    ("name", "tolerance", "heading", "vehicle"),
    [
        ("kerbside_stop", 0.01, None, None),
        ("kerbside_stop", 0.002, None, None),
        ("layby_stop", 0.0001, 0.0001, None),
        ("layby_stop", 0.01, None, "articulated-18m"),
    ],
)
def test_a_tight_door_position_is_planned_not_refused(
    name: str, tolerance: float, heading: float | None, vehicle: str | None
) -> None:
    """A first linearisation far from the docking pose made the QP of a 1 cm (or 2 mm) door position
    infeasible, and the plan was refused although the docked path exists (the 5 cm plan's front
    door already lies 6.8 mm from the marker): the stop rows are widened until the SQP settles,
    then the true windows are held again (a 0.1 mm position with 10⁻⁴ rad needs 1024× at first)."""
    doc = document(name)
    doc["stop"]["position_tolerance"] = tolerance
    if heading is not None:
        doc["stop"]["heading_tolerance"] = heading
    if vehicle is not None:
        doc["vehicle"] = {"preset": vehicle}
    sc = scenario_from_dict(doc)
    p = busplan.plan(sc)
    assert p.solved, p.message
    m = p.verdict.stop if p.verdict is not None else None
    assert m is not None and m.within and abs(m.position_error) <= tolerance
    assert heading is None or abs(m.heading_error) <= heading
    # the same docking seen by GEOS, independent of the judge (rigid bus: the front door's centre)
    if vehicle is None:
        assert sc.stop is not None and p.path is not None
        k = m.index
        front = door_centres(sc.bus, sc.stop, p.path.x[k], p.path.y[k], p.path.heading[k])[0]
        line = sc.stop.line
        along = line.project(shapely.Point(front)) - line.project(shapely.Point(sc.stop.marker))
        assert abs(along) <= tolerance


# ---------------------------------------------------------------------- the judge
def test_judge_refuses_a_stop_pose_off_the_marker(kerbside: tuple[busplan.Scenario, busplan.Plan]) -> None:
    sc, p = kerbside
    assert p.path is not None and p.verdict is not None and p.verdict.stop is not None
    k = p.verdict.stop.index
    v = verify(sc, p.path.x, p.path.y, p.path.heading, stop_index=k + 2)  # 1 m further on
    assert not v.safe and v.stop is not None and not v.stop.within
    assert any("from the marker" in q for q in v.problems)
    shifted = verify(sc, p.path.x, p.path.y + 0.04, p.path.heading, stop_index=k)  # 4 cm off the kerb
    assert not shifted.safe and any("outside the gap" in q for q in shifted.problems)


def test_a_path_into_the_platform_is_unsafe(kerbside: tuple[busplan.Scenario, busplan.Plan]) -> None:
    sc, p = kerbside
    assert p.path is not None and p.verdict is not None and p.verdict.stop is not None
    v = verify(sc, p.path.x, p.path.y - 0.05, p.path.heading, stop_index=p.verdict.stop.index)
    assert not v.safe and v.penetration > 0.005


# ---------------------------------------------------------------------- refusals
def test_parked_car_too_close_behind_is_refused_with_the_stop_named() -> None:
    doc = document("kerbside_stop")
    car = next(r for r in doc["regions"] if r["name"] == "parked car behind the stop")
    car["polygon"] = [[28.0, p[1]] if i in (0, 3) else [35.0, p[1]] for i, p in enumerate(car["polygon"])]
    sc = scenario_from_dict(doc)
    p = busplan.plan(sc)
    assert p.status is busplan.PlanStatus.INFEASIBLE
    kinds = {d.kind for d in p.diagnosis}
    assert "stop" in kinds or "body" in kinds
    assert any("s = " in d.text for d in p.diagnosis)


def test_reference_ending_at_the_stop_is_refused() -> None:
    doc = document("kerbside_stop")
    doc["reference"]["points"] = [[0.0, 0.0], [58.0, 0.0]]  # the docked front bumper would be at 61.2 m
    p = busplan.plan(scenario_from_dict(doc))
    assert p.status is busplan.PlanStatus.INFEASIBLE
    assert p.diagnosis[0].kind == "stop" and "beyond the plan's last station" in p.diagnosis[0].text


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("change", "where", "words"),
    [
        (lambda s: s.update(marker=[60.0, -3.0]), "stop.marker", "from the kerb"),
        (
            lambda s: s.update(kerb=[[500.0, 500.0], [520.0, 500.0]], marker=[510.0, 500.0]),
            "stop.kerb",
            "outside every region",
        ),
        (
            lambda s: s.update(kerb=[[46.0, -3.825], [64.0, -3.825], [50.0, -3.825]]),
            "stop.kerb",
            "turns by 180.0°",
        ),
        (lambda s: s.update(kerb=[[40.0, -3.825], [64.0, -3.825], [60.0, -1.0]]), "stop.kerb", "at most 90°"),
        (
            lambda s: s.update(
                kerb=[[40.0, -3.825], [64.0, -3.825], [64.0, -10.0], [58.0, -10.0], [58.0, 0.0]]
            ),
            "stop.kerb",
            "crosses or overlaps itself",
        ),
        (lambda s: s.update(doors=[1.2, 14.0]), "stop.doors[1]", "outside the body"),
        (lambda s: s.update(gap=[0.05, 0.01]), "stop.gap", "low < high"),
        (lambda s: s.update(side="left"), "stop.side", "on the right"),
        (lambda s: s.update(heading_tolerance=0.0), "stop.heading_tolerance", "> 0"),
        (lambda s: s.update(position_tolerance=1e-320), "stop.position_tolerance", "at least 0.0001 m"),
        (lambda s: s.update(heading_tolerance=1e-6), "stop.heading_tolerance", "at least 1e-05 rad"),
    ],
)
def test_bad_stop_tables_name_the_field(change, where: str, words: str) -> None:  # type: ignore[no-untyped-def]
    doc = document("kerbside_stop")
    change(doc["stop"])
    with pytest.raises(busplan.ScenarioError) as info:
        scenario_from_dict(doc, file="stop.toml")
    assert info.value.field == where and words in str(info.value)


def test_check_exits_2_for_a_marker_off_the_kerb(tmp_path: Path) -> None:
    text = (
        (STOPS / "kerbside_stop.toml")
        .read_text(encoding="utf-8")
        .replace("marker = [60.0, -3.825]", "marker = [60.0, -3.0]")
    )
    bad = tmp_path / "bad.toml"
    bad.write_text(text, encoding="utf-8")
    r = cli("check", bad)
    assert r.returncode == 2 and "stop.marker" in r.stderr and "Traceback" not in r.stderr


# ---------------------------------------------------------------------- files and commands
def test_plan_file_stop_block_and_verify(tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    scenario = STOPS / "kerbside_stop.toml"
    assert cli("plan", scenario, "-o", out).returncode == 0
    doc = json.loads(out.read_text())
    stop = doc["stop"]
    assert set(stop) >= {
        "index",
        "station",
        "door_gaps",
        "position_error",
        "heading_error",
        "within_tolerance",
    }
    assert stop["within_tolerance"] and len(stop["door_gaps"]) == 2
    assert cli("verify", scenario, out).returncode == 0
    doc["stop"]["index"] += 2
    out.write_text(json.dumps(doc))
    r = cli("verify", scenario, out)
    assert r.returncode == 1 and "at the stop" in r.stdout
    del doc["stop"]
    out.write_text(json.dumps(doc))
    r = cli("verify", scenario, out)
    assert r.returncode == 2 and "stop.index: missing" in r.stderr


def test_stop_length_finds_the_shortest_clear_kerb(tmp_path: Path) -> None:
    from busplan.tools.stop_length import RESOLUTION, stop_length

    sc = busplan.load_scenario(STOPS / "kerbside_stop.toml")
    result = stop_length(sc)
    assert result.plan.solved
    tried = {w: [(d, ok) for ww, d, ok in result.tried if ww == w] for w in ("behind", "ahead")}
    # the bisection's bracket: a distance 0.1 m shorter was tried and failed
    for which, value in (("behind", result.behind), ("ahead", result.ahead)):
        fails = [d for d, ok in tried[which] if not ok]
        assert fails and value - max(fails) <= RESOLUTION + 1e-9
    r = cli("stop-length", STOPS / "kerbside_stop.toml", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / "stop-length.json").read_text())
    assert report["clear_length_m"] == pytest.approx(result.clear_length, abs=1e-3)
    assert (tmp_path / "stop-length.png").stat().st_size > 10_000
