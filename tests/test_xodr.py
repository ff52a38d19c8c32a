"""OpenDRIVE maps read by busplan: counts of both CARLA maps, lane widths against their
polynomials, and lane edges that join across road and junction links (an independent check of the
reference lines, lane offsets and widths together)."""

from __future__ import annotations

import collections
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from busplan.maps.errors import MapError
from busplan.maps.xodr import Cubic, OpenDriveMap, Road, cubic_at, load_opendrive

MAPS = Path(__file__).resolve().parent / "data" / "maps"


@pytest.fixture(scope="module", params=["carla_Town01", "carla_Town10HD"])
def town(request: pytest.FixtureRequest) -> tuple[str, OpenDriveMap]:
    return request.param, load_opendrive(MAPS / f"{request.param}.xodr")


# counted independently, by a plain XML parse of each file
COUNTS = {
    "carla_Town01": {"roads": 122, "junctions": 12, "connections": 96, "driving": 124, "sidewalk": 88,
                     "shoulder": 88, "median": 0, "curbs": 231},
    "carla_Town10HD": {"roads": 108, "junctions": 9, "connections": 85, "driving": 168, "sidewalk": 74,
                       "shoulder": 153, "median": 4, "curbs": 263},
}  # fmt: skip


def test_counts(town: tuple[str, OpenDriveMap]) -> None:
    name, m = town
    want = COUNTS[name]
    lanes = [ln for r in m.roads.values() for sec in r.sections for ln in sec.lanes.values() if ln.id != 0]
    types = collections.Counter(ln.type for ln in lanes)
    assert len(m.roads) == want["roads"] and len(m.junctions) == want["junctions"]
    assert sum(len(j.connections) for j in m.junctions.values()) == want["connections"]
    for kind in ("driving", "sidewalk", "shoulder", "median"):
        assert types[kind] == want[kind]
    assert sum(t == "curb" for ln in lanes for _, t in ln.road_marks) == want["curbs"]


def test_cubic_records_take_the_last_one_in_force() -> None:
    recs = (Cubic(0.0, 3.0, 0.1, 0.0, 0.0), Cubic(10.0, 4.0, 0.0, 0.01, -0.001))
    x = np.array([-1.0, 0.0, 5.0, 10.0, 12.0])
    got = cubic_at(recs, x)
    want = [0.0, 3.0, 3.5, 4.0, 4.0 + 0.01 * 4 - 0.001 * 8]
    assert np.allclose(got, want, atol=1e-12)


def edge_points(road: Road, s: float, lane: int) -> np.ndarray:
    """The inner and outer boundary of ``lane`` at station ``s``, Cartesian (2, 2)."""
    inner, outer = road.boundaries([s], lane)
    return np.vstack([road.point([s], inner), road.point([s], outer)])


def mismatch(a: np.ndarray, b: np.ndarray) -> float:
    """How far apart two lanes' edge pairs are, either way round (a connecting road may order its
    lanes from the other side of the carriageway) [m]."""
    straight = np.hypot(*(a - b).T).max()
    swapped = np.hypot(*(a - b[::-1]).T).max()
    return float(min(straight, swapped))


def test_lane_edges_join_across_links(town: tuple[str, OpenDriveMap]) -> None:
    """At every road-to-road lane link and every junction lane link the two edges of the lane at its
    end meet the two edges of the lane it continues into: within 2 cm."""
    _, m = town
    worst, joins = 0.0, 0
    for road in m.roads.values():
        link = road.successor
        if link is None or link.element_type != "road" or link.element_id not in m.roads:
            continue
        nxt = m.roads[link.element_id]
        s_next = 0.0 if link.contact_point == "start" else nxt.length
        for lane in road.sections[-1].lanes.values():
            if lane.id == 0 or lane.successor is None:
                continue
            if lane.successor not in nxt.section_at(s_next).lanes:
                continue
            worst = max(
                worst,
                mismatch(edge_points(road, road.length, lane.id), edge_points(nxt, s_next, lane.successor)),
            )
            joins += 1
    for j in m.junctions.values():
        for c in j.connections:
            inc, con = m.roads.get(c.incoming_road), m.roads.get(c.connecting_road)
            if inc is None or con is None:
                continue
            s_con = 0.0 if c.contact_point == "start" else con.length
            # where the incoming road touches the junction: its end if its successor is this junction
            s_inc = inc.length if inc.successor is not None and inc.successor.element_id == j.id else 0.0
            for a_id, b_id in c.lane_links:
                if a_id not in inc.section_at(s_inc).lanes or b_id not in con.section_at(s_con).lanes:
                    continue
                worst = max(worst, mismatch(edge_points(inc, s_inc, a_id), edge_points(con, s_con, b_id)))
                joins += 1
    assert joins > 150
    assert worst < 0.02


def test_missing_and_malformed_files_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(MapError, match="no such file"):
        load_opendrive(tmp_path / "none.xodr")
    bad = tmp_path / "bad.xodr"
    bad.write_text("<OpenDRIVE><road id='1' length='x'></road></OpenDRIVE>", encoding="utf-8")
    with pytest.raises(MapError, match=r"bad.xodr: road\[0\] \(id '1'\)"):
        load_opendrive(bad)
    bad.write_text("<OpenDRIVE><road", encoding="utf-8")
    with pytest.raises(MapError, match="malformed XML"):
        load_opendrive(bad)


def lane_centre(road: Road, s: float, lane: int) -> np.ndarray:
    inner, outer = road.boundaries([s], lane)
    return road.point([s], 0.5 * (inner + outer))[0]


def test_turning_movements_join_and_turn_as_their_connecting_lanes(town: tuple[str, OpenDriveMap]) -> None:
    """Every driving movement: the lanes' centres meet where one road hands over to the next (2 cm),
    and the turn equals the connecting lane's own heading change (1°)."""
    from busplan.maps.xodr_routes import turning_movements

    name, m = town
    moves = turning_movements(m)
    assert len(moves) == {"carla_Town01": 72, "carla_Town10HD": 82}[name]
    for mv in moves:
        inc, con, out = (m.roads[r] for r, _ in (mv.incoming, mv.connecting, mv.outgoing))
        (_, a), (_, b), (_, c) = mv.incoming, mv.connecting, mv.outgoing
        j = mv.junction
        s_inc = inc.length if inc.successor is not None and inc.successor.element_id == j else 0.0
        forward = b < 0  # the connecting lane runs along its reference
        s_in, s_out = (0.0, con.length) if forward else (con.length, 0.0)
        leave = con.successor if forward else con.predecessor
        assert leave is not None
        s_leave = 0.0 if leave.contact_point == "start" else out.length
        assert np.hypot(*(lane_centre(inc, s_inc, a) - lane_centre(con, s_in, b))) < 0.02
        assert np.hypot(*(lane_centre(con, s_out, b) - lane_centre(out, s_leave, c))) < 0.02
        h = con.plan_view.evaluate([s_in, s_out])[2]
        own = math.degrees(math.remainder(float(h[1] - h[0]), 2 * math.pi))  # h + π both ways if backwards
        assert abs(math.remainder(math.radians(own - mv.turn), 2 * math.pi)) < math.radians(1.0)
        assert m.roads[mv.connecting[0]].junction == j


def test_routes_command_lists_the_turning_movements() -> None:
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-m", "busplan.cli", "routes", str(MAPS / "carla_Town01.xodr"), "--limit", "100"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    rows = [line for line in r.stdout.splitlines()[1:] if ">" in line]
    assert len(rows) == 48  # the 24 left and 24 right turns (≥ 60°)
    assert all(abs(int(line.split()[1])) == 90 for line in rows)
    bad = subprocess.run(
        [sys.executable, "-m", "busplan.cli", "routes", "missing.xodr"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert (
        bad.returncode == 2 and "missing.xodr: no such file" in bad.stderr and "Traceback" not in bad.stderr
    )


def test_imported_movements_plan_and_label_the_lanes() -> None:
    import busplan
    from busplan.maps.xodr_import import movement_document
    from busplan.maps.xodr_routes import turning_movements
    from busplan.world.scenario import scenario_from_dict

    town10 = load_opendrive(MAPS / "carla_Town10HD.xodr")
    mv = next(m for m in turning_movements(town10) if m.label() == "9:1>152:1>11:1")
    doc = movement_document(town10, mv)
    names = {r["name"] for r in doc["regions"]}
    assert any("(sidewalk) kerb strip" in n for n in names) and any("(shoulder)" in n for n in names)
    labels = {r["name"]: r["label"] for r in doc["regions"]}
    assert all(labels[n] == "sweepable" for n in names if "kerb strip" in n or "(shoulder)" in n)
    assert all(labels[n] == "obstacle" for n in names if n.endswith("(sidewalk)"))
    sc = scenario_from_dict(doc)
    p = busplan.plan(sc)
    assert p.solved and p.verdict is not None and p.verdict.max_overhang_exit is not None
    assert p.verdict.max_overhang_exit > 0.1  # the SQP's path sweeps the shoulder beyond the lane


def test_import_command_writes_a_scenario_that_names_its_command(tmp_path: Path) -> None:
    import subprocess
    import sys

    out = tmp_path / "turn.toml"
    cmd = [sys.executable, "-m", "busplan.cli"]
    town01 = str(MAPS / "carla_Town01.xodr")
    r = subprocess.run(
        [*cmd, "import-opendrive", town01, "--route", "0:-1>46:-1>16:-1", "-o", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert out.read_text(encoding="utf-8").startswith(
        "# Generated by: busplan import-opendrive carla_Town01.xodr --route '0:-1>46:-1>16:-1'"
    )
    plan = subprocess.run([*cmd, "plan", str(out)], capture_output=True, text=True, timeout=300)
    assert plan.returncode == 0, plan.stdout + plan.stderr
    bad = subprocess.run(
        [*cmd, "import-opendrive", str(MAPS / "carla_Town01.xodr"), "--route", "1:1>2:2>3:3"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert bad.returncode == 2 and "no such movement" in bad.stderr and "Traceback" not in bad.stderr
    typo = subprocess.run(
        [*cmd, "import-opendrive", town01, "--route", "0:-1>46:-1>16:-1", "-o", str(tmp_path / "b.toml"),
         "--set", "kerb_stripe=1"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert typo.returncode == 2 and "--set: unknown import setting 'kerb_stripe'" in typo.stderr
    assert "Traceback" not in typo.stderr and not (tmp_path / "b.toml").exists()
    bogus = subprocess.run(
        [*cmd, "import-opendrive", town01, "--route", "0:-1>46:-1>16:-1", "-o", str(tmp_path / "c.toml"),
         "--vehicle", "bogus"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert bogus.returncode == 2 and "--vehicle: unknown vehicle preset 'bogus'" in bogus.stderr


def test_an_articulated_bus_imports_and_plans_a_town01_turn() -> None:
    """``--vehicle articulated-18m``: the reference is cut where the 18 m bus fits, its rear
    section's wheels in drivable space at the start (Town10HD's 9:1>179:1>12:-1 once started with
    them off the lane), and the turn is planned and judged for both sections."""
    import busplan

    sc = _scenario_for("carla_Town01", "0:-1>46:-1>16:-1", "articulated-18m")
    assert sc.bus.name == "articulated-18m"
    p = busplan.plan(sc)
    assert p.solved and p.path is not None and p.path.articulation is not None
    bent = _scenario_for("carla_Town10HD", "9:1>179:1>12:-1", "articulated-18m")
    assert bent.bus.name == "articulated-18m"  # valid: the scenario's start check passed


def test_lanes_of_type_none_do_not_block_a_junction() -> None:
    """Town10HD's connecting road 254 has a lane of type ``none`` over the path of the left turn
    19:-1>296:-1>15:-1; labelled obstacle it refused the turn ("no free lateral interval"). Such a
    lane gives no region, and the turn is solved."""
    import busplan
    from busplan.maps.xodr_import import movement_document
    from busplan.maps.xodr_routes import turning_movements
    from busplan.world.scenario import scenario_from_dict

    town10 = load_opendrive(MAPS / "carla_Town10HD.xodr")
    mv = next(m for m in turning_movements(town10) if m.label() == "19:-1>296:-1>15:-1")
    doc = movement_document(town10, mv)
    assert not any("(none)" in r["name"] for r in doc["regions"])
    assert busplan.plan(scenario_from_dict(doc)).solved


def test_a_sidewalk_kerb_strip_lies_along_the_road_side_and_a_high_kerb_has_none() -> None:
    """An ordinary road's sidewalk is its outermost lane, kerb on its inner edge; Town10HD's corner
    sidewalk 718 (junction 664) is a road of its own, lanes 1 sidewalk and 2 shoulder, kerb on the
    sidewalk's outer edge. Either way the strip shares its kerb edge with the shoulder and the
    obstacle part does not touch the shoulder. A ``<height>`` above max_kerb_height leaves no strip."""
    import dataclasses

    import shapely

    from busplan.maps.xodr_import import XodrSettings, lane_polygons

    town10 = load_opendrive(MAPS / "carla_Town10HD.xodr")
    corner = town10.roads["718"]

    def outer_sidewalk(road: Road) -> bool:
        return any(ln.type == "sidewalk" and abs(ln.id) > 1 for ln in road.sections[0].lanes.values())

    ordinary = next(r for r in town10.roads.values() if r.junction == "-1" and outer_sidewalk(r))
    cfg = XodrSettings()
    for road in (corner, ordinary):
        regions = lane_polygons(road, cfg)
        shoulder = shapely.union_all([g for _, n, g in regions if "(shoulder)" in n])
        strips = [g for lab, n, g in regions if "kerb strip" in n]
        rest = [g for lab, n, g in regions if n.endswith("(sidewalk)")]
        assert strips and rest and all(lab == "obstacle" for lab, n, _ in regions if n.endswith("(sidewalk)"))
        for strip in strips:  # the strip runs along the shoulder: its kerb edge touches it all along
            assert strip.buffer(0.05).intersection(shoulder).area > 0.04 * strip.length / 2
        assert all(g.distance(shoulder) > 0.9 for g in rest)  # 1 m of strip between them
    lanes = dict(corner.sections[0].lanes)
    lanes[1] = dataclasses.replace(lanes[1], heights=((0.0, 0.0, 0.25),))  # a 25 cm kerb at the outer edge
    high = dataclasses.replace(corner, sections=(dataclasses.replace(corner.sections[0], lanes=lanes),))
    regions = lane_polygons(high, cfg)
    assert not any("kerb strip" in n for _, n, _ in regions)
    assert any(lab == "obstacle" and n.endswith("(sidewalk)") for lab, n, _ in regions)
    assert any("kerb strip" in n for _, n, _ in lane_polygons(high, XodrSettings(max_kerb_height=0.3)))
    assert not any("kerb strip" in n for _, n, _ in lane_polygons(corner, XodrSettings(kerb_strip=0.0)))


def test_import_settings_are_checked_and_set_by_name() -> None:
    from busplan.maps.xodr_import import XodrSettings

    cfg = XodrSettings().with_overrides({"sweepable": "shoulder, border", "kerb_strip": "0.5"})
    assert cfg.sweepable == ("shoulder", "border") and cfg.kerb_strip == 0.5
    for bad, words in [
        ({"kerb_stripe": "1"}, "unknown import setting 'kerb_stripe'"),
        ({"window": "-3"}, "window must be a positive number"),
        ({"max_kerb_height": "x"}, "max_kerb_height expects a number"),
        ({"sweepable": "driving"}, "both drivable and sweepable: driving"),
    ]:
        with pytest.raises(MapError, match=words):
            XodrSettings().with_overrides(bad)


def test_junction_gaps_fill_the_junction_and_leave_city_blocks_unlabelled() -> None:
    """In Town10HD's junction 664 no lane covers the wedges between the connecting lanes and the
    corners between them and the corner sidewalks; unlabelled, they refused the right turn
    11:1>712:1>1:2, which a witness search showed possible. As gaps (sweepable) they leave the
    junction's labelled space without holes, while the city block behind the corner stays
    unlabelled; the turn is then solved."""
    import shapely

    import busplan
    from busplan.maps.xodr_import import XodrSettings, movement_document
    from busplan.maps.xodr_routes import turning_movements
    from busplan.world.scenario import scenario_from_dict

    town10 = load_opendrive(MAPS / "carla_Town10HD.xodr")
    mv = next(m for m in turning_movements(town10) if m.label() == "11:1>712:1>1:2")
    doc = movement_document(town10, mv)
    gaps = [r for r in doc["regions"] if r["name"].startswith("junction gap")]
    assert gaps and all(r["label"] == "sweepable" for r in gaps)
    regions = [shapely.Polygon(r["polygon"]) for r in doc["regions"]]
    union = shapely.union_all(regions)
    junction = shapely.box(87.5, -80.0, 97.0, -60.0)  # the corner side of junction 664
    inside = union.intersection(junction)
    assert junction.area - inside.area < 0.05  # at most seams of the 1 mm rounding
    assert not union.contains(shapely.Point(75.0, -90.0))  # the block behind the corner sidewalk
    none = movement_document(town10, mv, XodrSettings(junction_gaps="unlabelled"))
    assert not any(r["name"].startswith("junction gap") for r in none["regions"])
    assert busplan.plan(scenario_from_dict(doc)).solved


def _scenario(town: str, label: str, **sets: str) -> Any:
    return _scenario_for(town, label, "citybus-12m", **sets)


def _scenario_for(town: str, label: str, preset: str, **sets: str) -> Any:
    from busplan.maps.xodr_import import XodrSettings, movement_document
    from busplan.maps.xodr_routes import turning_movements
    from busplan.world.scenario import scenario_from_dict

    odr = load_opendrive(MAPS / f"{town}.xodr")
    mv = next(m for m in turning_movements(odr) if m.label() == label)
    return scenario_from_dict(movement_document(odr, mv, XodrSettings().with_overrides(sets), preset=preset))


def test_with_the_wheels_in_their_own_lanes_a_town01_left_turn_needs_the_kerb_strip() -> None:
    """Town01's junction 87, left turn 5:-1>102:-1>24:1 with ``other_lanes = sweepable`` (the wheels
    keep to the movement's lanes, as against oncoming traffic): the front overhang swings over the
    outgoing road's kerb strip. Without kerb strips, and with binary labelling, it is refused
    (the witness search finds no path either: benchmarks/opendrive_turns.py)."""
    import shapely

    import busplan
    from busplan.judge.verify import body_polygons, interpolate_poses

    sc = _scenario("carla_Town01", "5:-1>102:-1>24:1", other_lanes="sweepable")
    p = busplan.plan(sc)
    assert p.solved and p.path is not None
    x, y, h, _, _ = interpolate_poses(p.path.x, p.path.y, p.path.heading, 0.1)
    body = shapely.union_all(body_polygons(sc.bus, x, y, h))
    strips = shapely.union_all([r.polygon for r in sc.regions if "kerb strip" in r.name])
    assert body.intersection(strips).area > 1.0  # m²
    bare = _scenario("carla_Town01", "5:-1>102:-1>24:1", other_lanes="sweepable", kerb_strip="0")
    assert busplan.plan(bare).status is busplan.PlanStatus.INFEASIBLE
    binary = busplan.plan(sc, busplan.PlannerSettings(sweepable_is_obstacle=True))
    assert binary.status is busplan.PlanStatus.INFEASIBLE


def test_a_guide_line_for_a_turn_returns_to_its_lane() -> None:
    """Town10HD's right turn 11:1>712:1>1:2 swings out into the oncoming lane; the SQP along the
    lane centre refuses it and the guide line finds it. The guide's offset term brings the bus back
    to its lane once the street is wide (it ended 6.1 m off, two lanes over, without it)."""
    import busplan

    p = busplan.plan(_scenario("carla_Town10HD", "11:1>712:1>1:2"))
    assert p.solved and p.path is not None and "guide line" in p.message
    assert abs(float(p.path.e_y[-1])) < 1.0


def test_the_bounded_search_finds_a_binary_turn_the_witness_found() -> None:
    """Town10HD's left turn 9:1>152:1>11:1 with binary labelling: the guide line gives no safe path,
    and the search's rounds up to a beam of 600 found none, though the witness search found one in
    3 s. The planner's rounds now go to 2,400, and find it."""
    import busplan

    sc = _scenario("carla_Town10HD", "9:1>152:1>11:1")
    p = busplan.plan(sc, busplan.PlannerSettings(sweepable_is_obstacle=True))
    assert p.solved and "by the search" in p.message
    assert p.verdict is not None and p.verdict.max_overhang_exit == 0.0


def test_fit_vehicle_moves_the_start_until_the_rear_section_stands_in_its_lane() -> None:
    """A Karlsruhe route imported for the rigid bus starts where the 12 m bus fits; for the 18 m
    bus its rear section reaches behind into unlabelled space, and :func:`fit_vehicle` starts the
    reference later (by whole metres, at most 10) until the scenario's own start check passes; a
    document already valid is left as it is."""
    pytest.importorskip("lanelet2")
    import numpy as np

    from busplan.maps.lanelet2 import Lanelet2Map
    from busplan.maps.settings import ImportSettings
    from busplan.maps.span import fit_vehicle
    from busplan.world.scenario import scenario_from_dict

    lmap = Lanelet2Map.load(MAPS / "lanelet2_mapping_example.osm")
    route = lmap.route_along([-45304, -45296, 45298])
    doc, rigid, _ = lmap.build(route, ImportSettings())
    with pytest.raises(Exception, match="start"):
        scenario_from_dict({**doc, "vehicle": {"preset": "articulated-18m"}})
    fitted = fit_vehicle(doc, "articulated-18m")
    sc = scenario_from_dict(fitted)
    moved = float(
        np.hypot(*(sc.reference.position(np.array([0.0]))[0] - rigid.reference.position(np.array([0.0]))[0]))
    )
    assert sc.bus.name == "articulated-18m" and 0.5 < moved <= 10.5
    assert fit_vehicle(doc, "citybus-12m")["reference"] == doc["reference"]


# Malformed variants of Town01, each one text substitution (the first occurrence of ``old``):
# id, old, new, what the message must say. The first road is road[0] (id '0'), 36.36 m long, one
# line, lanes 3, 2, 1 (sidewalk, shoulder, driving) on the left; the first junction is junction[0]
# (id '26'); road[1] (id '1') has the first arc, its geometry[1].
ROAD0 = r"carla_Town01\.xodr: road\[0\] \(id '0'\): "
GEOM0 = ROAD0 + r"planView/geometry\[0\]"
LANE3 = ROAD0 + r"lanes/laneSection\[0\]/left/lane\[0\] \(id '3'\)"
CONN0 = r"carla_Town01\.xodr: junction\[0\] \(id '26'\): connection\[0\] \(id '0'\)"
GEOM_LENGTH = 'hdg="3.1410614169049995e+0" length="3.6360000000000007e+1"'
ROAD_LENGTH = '<road name="Road 0" length="3.6360000000000007e+1"'
WIDTH3 = '<width sOffset="0.0000000000000000e+0" a="4.0000000000000009e+0"'
PRED0 = '<predecessor elementType="road" elementId="11" contactPoint="start"/>'
LINE = "<line/>"
CONTACT0 = 'connectingRoad="27" contactPoint="end"'
SECOND = '<geometry s="{s}" x="0" y="0" hdg="0" length="{length}"><line/></geometry>'
MALFORMED = [
    ("geom-length-negative", GEOM_LENGTH, 'hdg="3.1410614169049995e+0" length="-36.36"',
     GEOM0 + r": attribute 'length' must be > 0, got '-36.36'"),
    ("geom-length-zero", GEOM_LENGTH, 'hdg="3.1410614169049995e+0" length="0"',
     GEOM0 + r": attribute 'length' must be > 0, got '0'"),
    ("geom-length-huge", GEOM_LENGTH, 'hdg="3.1410614169049995e+0" length="1e8"',
     GEOM0 + r": attribute 'length' must be ≤ 1e\+07, got '1e8'"),
    ("geom-length-absurd", GEOM_LENGTH, 'hdg="3.1410614169049995e+0" length="1e308"',
     GEOM0 + r": attribute 'length' must be at most 1e\+09 in size, got '1e308'"),
    ("geom-length-missing", GEOM_LENGTH, 'hdg="3.1410614169049995e+0"',
     GEOM0 + r": attribute 'length' is missing"),
    ("geom-x-nan", 'x="3.8458999633789063e+2"', 'x="nan"',
     GEOM0 + r": attribute 'x' must be finite, got 'nan'"),
    ("geom-hdg-text", 'hdg="3.1410614169049995e+0"', 'hdg="east"',
     GEOM0 + r": attribute 'hdg' must be a number, got 'east'"),
    ("geom-first-s", '<geometry s="0.0000000000000000e+0"', '<geometry s="5"',
     GEOM0 + r": attribute 's' is 5; the first record must start at s = 0"),
    ("geom-overlap", "</geometry>", "</geometry>" + SECOND.format(s=10, length=26.36),
     ROAD0 + r"planView/geometry\[1\]: attribute 's' is 10, but geometry\[0\] ends at s = 36\.36 "
     r".*overlap by 26\.36 m"),
    ("geom-gap", "</geometry>", "</geometry>" + SECOND.format(s=40, length=1),
     ROAD0 + r"planView/geometry\[1\]: attribute 's' is 40, .*leave a gap of 3\.64 m"),
    ("geom-unknown", LINE, "<clothoid/>", GEOM0 + r": unknown geometry 'clothoid'"),
    ("spiral-missing", LINE, '<spiral curvStart="0"/>', GEOM0 + r"/spiral: attribute 'curvEnd' is missing"),
    ("spiral-tight", LINE, '<spiral curvStart="0" curvEnd="500"/>',
     GEOM0 + r"/spiral: attribute 'curvEnd' is '500' 1/m, a radius of 0\.002 m; a road bends at most 100"),
    ("arc-tight", '<arc curvature="2.0000000000000000e-3"/>', '<arc curvature="-1e5"/>',
     r"road\[1\] \(id '1'\): planView/geometry\[1\]/arc: attribute 'curvature' is '-1e5' 1/m"),
    ("param-poly3-range", LINE,
     '<paramPoly3 aU="0" bU="36.36" cU="0" dU="0" aV="0" bV="0" cV="0" dV="0" pRange="weird"/>',
     GEOM0 + r"/paramPoly3: attribute 'pRange' must be one of normalized, arcLength, got 'weird'"),
    ("no-plan-view", "<planView>", "<planVue>", None),  # needs the closing tag renamed too
    ("road-length-negative", ROAD_LENGTH, '<road name="Road 0" length="-36.36"',
     ROAD0 + r"attribute 'length' must be > 0, got '-36.36'"),
    ("road-length-text", ROAD_LENGTH, '<road name="Road 0" length="abc"',
     ROAD0 + r"attribute 'length' must be a number, got 'abc'"),
    ("road-length-mismatch", ROAD_LENGTH, '<road name="Road 0" length="40"',
     ROAD0 + r"attribute 'length' is '40', but the planView's records end at s = 36\.36"),
    ("road-id-duplicate", 'length="1.5754999999999998e+2" id="1"', 'length="1.5754999999999998e+2" id="0"',
     r"road\[1\] \(id '0'\): duplicate road id '0': road\[0\] has it too"),
    ("section-s-negative", '<laneSection s="0.0000000000000000e+0">', '<laneSection s="-5">',
     ROAD0 + r"lanes/laneSection\[0\]: attribute 's' must be ≥ 0, got '-5'"),
    ("section-s-beyond", '<laneSection s="0.0000000000000000e+0">', '<laneSection s="100">',
     ROAD0 + r"lanes/laneSection\[0\]: attribute 's' is 100, beyond the road's length 36\.36"),
    ("lane-id-text", '<lane id="3" type="sidewalk"', '<lane id="x" type="sidewalk"',
     ROAD0 + r"lanes/laneSection\[0\]/left/lane\[0\]: attribute 'id' must be an integer, got 'x'"),
    ("lane-id-missing", '<lane id="3" type="sidewalk"', '<lane type="sidewalk"',
     ROAD0 + r"lanes/laneSection\[0\]/left/lane\[0\]: attribute 'id' is missing"),
    ("lane-id-side", '<lane id="3" type="sidewalk"', '<lane id="-3" type="sidewalk"',
     ROAD0 + r"lanes/laneSection\[0\]/left/lane\[0\] \(id '-3'\): a lane in <left> has a positive id, "
     r"got -3"),
    ("lane-id-twice", '<lane id="2" type="shoulder"', '<lane id="3" type="shoulder"',
     ROAD0 + r"lanes/laneSection\[0\]/left/lane\[1\]: lane id 3 appears twice in the section"),
    ("width-negative", WIDTH3, '<width sOffset="0.0000000000000000e+0" a="-4"',
     LANE3 + r"/width\[0\]: the width a \+ b ds \+ c ds² \+ d ds³ is -4 m at ds = 0 m"),
    ("width-dips-negative", WIDTH3 + ' b="0.0000000000000000e+0" c="0.0000000000000000e+0"',
     '<width sOffset="0" a="1" b="-1" c="0.05"',  # least at ds = 10 m: 1 − 10 + 5
     LANE3 + r"/width\[0\]: the width .* is -4 m at ds = 10 m past its sOffset"),
    ("width-offset-negative", WIDTH3, '<width sOffset="-1" a="4"',
     LANE3 + r"/width\[0\]: attribute 'sOffset' must be ≥ 0, got '-1'"),
    ("width-missing", WIDTH3, '<widthless sOffset="0" a="4"', LANE3 + r": no <width> record"),
    ("road-mark-offset-text", '<roadMark sOffset="0.0000000000000000e+0" type="none"',
     '<roadMark sOffset="x" type="none"',
     LANE3 + r"/roadMark\[0\]: attribute 'sOffset' must be a number, got 'x'"),
    ("height-text", '<roadMark sOffset="0.0000000000000000e+0" type="none"',
     '<height sOffset="0" inner="x" outer="0.1"/><roadMark sOffset="0" type="none"',
     LANE3 + r"/height\[0\]: attribute 'inner' must be a number, got 'x'"),
    ("lane-link-text", '<predecessor id="-3"/>', '<predecessor id="minus three"/>',
     LANE3 + r"/link/predecessor: attribute 'id' must be an integer, got 'minus three'"),
    ("road-link-dangling", PRED0, PRED0.replace('"11"', '"999"'),
     ROAD0 + r"link/predecessor: attribute 'elementId' is '999', but there is no road '999'"),
    ("road-link-type", PRED0, PRED0.replace('"road"', '"lane"'),
     ROAD0 + r"link/predecessor: attribute 'elementType' must be one of road, junction, got 'lane'"),
    ("road-link-contact-missing", PRED0, PRED0.replace(' contactPoint="start"', ""),
     ROAD0 + r"link/predecessor: attribute 'contactPoint' is missing"),
    ("junction-link-dangling", '<successor elementType="junction" elementId="26"/>',
     '<successor elementType="junction" elementId="999"/>',
     ROAD0 + r"link/successor: attribute 'elementId' is '999', but there is no junction '999'"),
    ("connection-road-dangling", 'connectingRoad="27"', 'connectingRoad="999"',
     CONN0 + r": attribute 'connectingRoad' is '999', but there is no road '999'"),
    ("connection-road-missing", ' incomingRoad="1"', "", CONN0 + r": attribute 'incomingRoad' is missing"),
    ("connection-contact", CONTACT0, CONTACT0.replace('"end"', '"middle"'),
     CONN0 + r": attribute 'contactPoint' must be one of start, end, got 'middle'"),
    ("lane-link-from-text", '<laneLink from="', '<laneLink from="a" was="',
     CONN0 + r"/laneLink\[0\]: attribute 'from' must be an integer, got 'a'"),
    ("lane-link-from-missing", '<laneLink from="', '<laneLink was="',
     CONN0 + r"/laneLink\[0\]: attribute 'from' is missing"),
]  # fmt: skip


def malformed_town01(tmp_path: Path, old: str, new: str) -> Path:
    """Town01 with the first ``old`` replaced by ``new``, written to ``tmp_path``."""
    text = (MAPS / "carla_Town01.xodr").read_text(encoding="utf-8")
    assert old in text, old
    bad = tmp_path / "carla_Town01.xodr"
    bad.write_text(text.replace(old, new, 1), encoding="utf-8")
    return bad


@pytest.mark.parametrize(("old", "new", "words"), [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED])
def test_a_malformed_record_is_refused_naming_the_file_the_element_and_the_problem(
    tmp_path: Path, old: str, new: str, words: str | None
) -> None:
    bad = malformed_town01(tmp_path, old, new)
    if words is None:  # no <planView>: rename the closing tag too
        bad.write_text(
            bad.read_text(encoding="utf-8").replace("</planView>", "</planVue>", 1), encoding="utf-8"
        )
        words = ROAD0 + "no <planView>"
    with pytest.raises(MapError, match=words):
        load_opendrive(bad)


def test_a_map_within_the_tolerances_loads(tmp_path: Path) -> None:
    """A record 5 mm after the previous one's end (STATION_TOLERANCE is 5 cm), a road 5 mm longer
    than its plan view and a width dipping to −0.5 mm (WIDTH_TOLERANCE is 5 cm) are rounding."""
    gap = '</geometry><geometry s="36.365" x="0" y="0" hdg="0" length="1"><line/></geometry>'
    bad = malformed_town01(tmp_path, "</geometry>", gap)
    text = bad.read_text(encoding="utf-8").replace(ROAD_LENGTH, '<road name="Road 0" length="37.37"', 1)
    bad.write_text(text.replace(WIDTH3, '<width sOffset="0" a="-0.0005"', 1), encoding="utf-8")
    road = load_opendrive(bad).roads["0"]
    assert len(road.plan_view.records) == 2 and road.length == 37.37


def test_a_setting_that_samples_a_road_too_finely_is_refused_naming_the_road_and_the_setting(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The settings' own range refuses a sample below 1 mm; the cap on a road's samples (shrunk here
    to 1,000, so that a 36 m road reaches it at 1 cm) names the road and the least sample."""
    import busplan.maps.xodr_import as xi
    from busplan.maps.xodr_routes import turning_movements

    with pytest.raises(MapError, match=r"sample must be from 0\.001 to 100 m, got 1e-09"):
        xi.XodrSettings(sample=1e-9)
    with pytest.raises(MapError, match=r"reference_step must be from 0\.001 to 100 m"):
        xi.XodrSettings(reference_step=1e-9)
    monkeypatch.setattr(xi, "MAX_ROAD_SAMPLES", 1000)
    town01 = load_opendrive(MAPS / "carla_Town01.xodr")
    mv = next(m for m in turning_movements(town01) if m.label() == "0:-1>46:-1>16:-1")
    words = r"carla_Town01\.xodr: movement 0:-1>46:-1>16:-1: road '0': 36\.36 m sampled every 0\.01 m "
    words += r"\(import setting sample\) would be .* more than the 1,000"
    with pytest.raises(MapError, match=words + r".*set sample to at least 0\.0364 m"):
        xi.movement_document(town01, mv, xi.XodrSettings(sample=0.01))
    with pytest.raises(MapError, match=r"movement 0:-1>46:-1>16:-1: the reference .* reference_step"):
        xi.movement_document(town01, mv, xi.XodrSettings(reference_step=0.001))


def test_lane_type_settings_must_be_opendrive_lane_types() -> None:
    from busplan.maps.xodr_import import XodrSettings

    assert XodrSettings().with_overrides({"sweepable": "shoulder,curb,HOV"}).sweepable == (
        "shoulder",
        "curb",
        "HOV",
    )
    for bad, words in [
        (
            {"sweepable": "bogus_type"},
            r"--set: sweepable: unknown lane type 'bogus_type'; OpenDRIVE's lane types",
        ),
        ({"drivable": "drivng"}, r"drivable: unknown lane type 'drivng'; did you mean 'driving'\?"),
        ({"sweepable": "none"}, r"sweepable: lane type 'none' gives no region"),
    ]:
        with pytest.raises(MapError, match=words):
            XodrSettings().with_overrides(bad)


def test_the_cli_refuses_a_malformed_map_with_exit_2_and_no_traceback(tmp_path: Path) -> None:
    import subprocess
    import sys

    bad = malformed_town01(tmp_path, '<laneLink from="', '<laneLink from="a" was="')
    cmd = [sys.executable, "-m", "busplan.cli"]
    words = "/laneLink[0]: attribute 'from' must be an integer, got 'a'"
    for args in (
        ["routes", str(bad)],
        ["import-opendrive", str(bad), "--route", "0:-1>46:-1>16:-1", "-o", str(tmp_path / "x.toml")],
    ):
        r = subprocess.run([*cmd, *args], capture_output=True, text=True, timeout=300)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert (
            r.stderr.startswith(f"error: {bad}: junction[0] (id '26'): connection[0] (id '0')")
            and words in r.stderr
        )
    assert not (tmp_path / "x.toml").exists()
    town01 = str(MAPS / "carla_Town01.xodr")
    r = subprocess.run(
        [*cmd, "import-opendrive", town01, "--route", "0:-1>46:-1>16:-1", "-o", str(tmp_path / "y.toml"),
         "--set", "sample=1e-9"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 2 and "Traceback" not in r.stderr and "sample must be from 0.001" in r.stderr
    assert not (tmp_path / "y.toml").exists()
