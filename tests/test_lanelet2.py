"""Lanelet2 import: the tag → label table on hand-written maps, routing and its errors, the TOML
writer, the reference smoothing, the CLI, and Karlsruhe routes imported and planned end to end."""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
import typer
from typer.testing import CliRunner

from busplan.maps.errors import MapError, MissingDependencyError
from busplan.maps.labelling import LineEffect, area_effect, far_sides, line_effect, simple_polygons
from busplan.maps.reference import discrete_curvature, reference_points, turn_angle
from busplan.maps.settings import ImportSettings
from busplan.maps.span import REACH
from busplan.maps.toml_writer import dumps, toml_string
from busplan.world.scenario import Label, Scenario, load_scenario, scenario_from_dict

lanelet2_module = pytest.importorskip("lanelet2")

from busplan.maps.lanelet2 import Lanelet2Map, parse_ids, parse_origin  # noqa: E402
from busplan.maps.osm_check import MAX_SHOWN, check_osm_map  # noqa: E402
from busplan.maps.routes import RouteSearch, candidate_routes  # noqa: E402

MAPS = Path(__file__).resolve().parent / "data" / "maps"
KARLSRUHE = MAPS / "lanelet2_mapping_example.osm"
CURBS = MAPS / "curbs.osm"
LANES = MAPS / "lanes.osm"

runner = CliRunner()


def label_at(scenario: Scenario, x: float, y: float) -> str:
    """The label that wins at (x, y) [m] among the scenario's regions, or "unlabelled"."""
    p = shapely.Point(x, y)
    for label in (Label.OBSTACLE, Label.DRIVABLE, Label.SWEEPABLE):
        if any(r.polygon.covers(p) for r in scenario.regions if r.label == label):
            return label.value
    return "unlabelled"


def imported(path: Path, ids: list[int], **settings: Any) -> Scenario:
    lmap = Lanelet2Map.load(path)
    return lmap.build(lmap.route_along(ids), ImportSettings(**settings))[1]


# ---------------------------------------------------------------------- the tag → label table
@pytest.mark.parametrize(
    ("kind", "subtype", "without", "effect"),
    [
        ("curbstone", "low", "high", LineEffect.SWEEPABLE_BEYOND),
        ("curbstone", "high", "high", LineEffect.OBSTACLE_BEYOND),
        ("curbstone", None, "high", LineEffect.OBSTACLE_BEYOND),
        ("curbstone", None, "low", LineEffect.SWEEPABLE_BEYOND),
        ("curbstone", "high", "low", LineEffect.OBSTACLE_BEYOND),
        ("road_border", None, "high", LineEffect.OBSTACLE_BEYOND),
        ("wall", None, "high", LineEffect.OBSTACLE_BEYOND),
        ("fence", None, "high", LineEffect.OBSTACLE_BEYOND),
        ("guard_rail", None, "high", LineEffect.OBSTACLE_BEYOND),
        ("line_thin", "dashed", "high", LineEffect.NONE),
        ("virtual", None, "high", LineEffect.NONE),
        ("zebra_marking", None, "high", LineEffect.NONE),
        (None, None, "high", LineEffect.NONE),
    ],
)
def test_line_tags_map_to_the_documented_effect(
    kind: str | None, subtype: str | None, without: str, effect: LineEffect
) -> None:
    assert line_effect(kind, subtype, curb_without_subtype=without) is effect


def test_low_curbs_as_high_turns_every_curb_into_an_obstacle_line() -> None:
    assert line_effect("curbstone", "low", low_as_high=True) is LineEffect.OBSTACLE_BEYOND
    assert line_effect("line_thin", "solid", low_as_high=True) is LineEffect.NONE


@pytest.mark.parametrize(
    ("subtype", "label"),
    [
        ("walkway", Label.SWEEPABLE),
        ("traffic_island", Label.SWEEPABLE),
        ("parking", Label.SWEEPABLE),
        ("building", Label.OBSTACLE),
        ("keepout", Label.OBSTACLE),
        ("vegetation", Label.OBSTACLE),
        ("something_else", None),
    ],
)
def test_area_subtypes_map_to_the_documented_label(subtype: str, label: Label | None) -> None:
    assert area_effect(subtype, ImportSettings()) is label


def test_far_side_is_away_from_the_road() -> None:
    road = shapely.box(0.0, 0.0, 10.0, 3.0)  # the road lies left of a line along +x at y = 0
    assert far_sides(np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]]), road) == ["right", "right"]
    assert far_sides(np.array([[10.0, 0.0], [0.0, 0.0]]), road) == ["left"]
    assert far_sides(np.array([[0.0, 1.5], [10.0, 1.5]]), road) == ["both"]
    assert far_sides(np.array([[0.0, -5.0], [10.0, -5.0]]), road) == ["neither"]


def test_simple_polygons_split_holes_and_keep_the_area() -> None:
    ring = shapely.box(0, 0, 10, 10).difference(shapely.box(4, 4, 6, 6))
    parts = simple_polygons(ring)
    assert len(parts) >= 2
    polys = [shapely.Polygon(p) for p in parts]
    assert all(p.is_valid and not p.interiors for p in polys)
    assert sum(p.area for p in polys) == pytest.approx(96.0, abs=1e-6)
    assert not any(p.contains(shapely.Point(5, 5)) for p in polys)


# ---------------------------------------------------------------------- hand-written maps
@pytest.mark.parametrize(
    ("x", "y", "label", "why"),
    [
        (10.0, 0.0, "drivable", "lanelet A"),
        (30.0, 0.0, "drivable", "lanelet B"),
        (50.0, 0.0, "drivable", "lanelet C"),
        (5.0, -3.0, "sweepable", "walkway beyond A's low curb"),
        (15.0, -4.8, "sweepable", "the whole walkway counts, beyond the 2 m strip too"),
        (10.0, -3.5, "obstacle", "a fence inside the walkway"),
        (11.0, -3.5, "sweepable", "next to the fence"),
        (30.0, -3.0, "obstacle", "the same walkway, beyond B's high curb"),
        (45.0, -3.0, "sweepable", "the 2 m strip beyond C's low curb, no area mapped"),
        (45.0, -4.2, "unlabelled", "beyond the strip"),
        (55.0, -2.5, "unlabelled", "vegetation beyond C's low curb"),
        (10.0, 2.5, "unlabelled", "beyond a curbstone without subtype (high)"),
        (30.0, 2.5, "unlabelled", "beyond a road border"),
        (50.0, 2.5, "unlabelled", "beyond a high curb"),
    ],
)
def test_curbs_map_labels_each_side_by_its_tags(x: float, y: float, label: str, why: str) -> None:
    scenario = imported(CURBS, [100, 101, 102])
    assert label_at(scenario, x, y) == label, why


def test_curb_without_subtype_counted_low_is_sweepable_to_the_strip_width() -> None:
    scenario = imported(CURBS, [100, 101, 102], curb_without_subtype="low")
    assert label_at(scenario, 10.0, 2.5) == "sweepable"
    assert label_at(scenario, 10.0, 3.6) == "sweepable"
    assert label_at(scenario, 10.0, 3.9) == "unlabelled"  # 1.75 + 2.0 m strip


def test_low_curb_strip_width_is_configurable() -> None:
    scenario = imported(CURBS, [100, 101, 102], low_curb_strip=3.0)
    assert label_at(scenario, 45.0, -4.6) == "sweepable"
    assert label_at(scenario, 45.0, -4.9) == "unlabelled"


def test_low_curbs_as_high_leave_nothing_sweepable() -> None:
    scenario = imported(CURBS, [100, 101, 102], low_curbs_as_high=True)
    assert not any(r.label == Label.SWEEPABLE for r in scenario.regions)
    assert label_at(scenario, 5.0, -3.0) == "unlabelled"


def test_narrow_island_is_sweepable_but_the_oncoming_lane_beyond_it_is_not() -> None:
    scenario = imported(LANES, [200])
    assert label_at(scenario, 20.0, -2.5) == "sweepable"  # traffic island, 1.5 m wide
    assert label_at(scenario, 20.0, -3.6) == "unlabelled"  # oncoming lane, within 2 m of the curb
    assert label_at(scenario, 20.0, 3.0) == "unlabelled"  # the lane beside: not drivable by default


def test_route_context_and_adjacent_lanes_are_drivable() -> None:
    scenario = imported(LANES, [200], adjacent=True)
    assert label_at(scenario, -10.0, 0.0) == "drivable"  # lanelet before the route
    assert label_at(scenario, 50.0, 0.0) == "drivable"  # lanelet after the route
    assert label_at(scenario, 20.0, 3.0) == "drivable"  # lanelet beside, same direction
    assert label_at(scenario, 20.0, 5.4) == "unlabelled"  # beyond its wall
    ref = scenario.reference
    assert ref.length == pytest.approx(40.0, abs=0.05)  # the reference is the route alone
    assert np.allclose(ref.position(0.0), [0.0, 0.0], atol=1e-3)


def test_reference_is_cut_to_where_the_bus_fits_at_the_map_edges() -> None:
    """Lanelet A has no predecessor and C no successor: the bus starts with its rear bumper (plus the
    fit check's reach) inside A, and its front bumper stops short of C's end likewise."""
    scenario = imported(CURBS, [100, 101, 102])
    ref, bus = scenario.reference, scenario.bus
    start, end = ref.position(0.0), ref.position(ref.length)
    assert bus.rear_overhang + REACH <= start[0] <= bus.rear_overhang + REACH + 0.5
    assert 60.0 - REACH - 0.5 <= end[0] <= 60.0 - REACH
    assert abs(start[1]) < 1e-3 and abs(end[1]) < 1e-3


def test_imported_regions_are_simple_polygons_in_millimetres() -> None:
    lmap = Lanelet2Map.load(CURBS)
    doc = lmap.scenario_document(lmap.route_along([100, 101, 102]))
    for region in doc["regions"]:
        xy = np.asarray(region["polygon"])
        assert np.allclose(xy, np.round(xy, 3), atol=1e-9)
        assert shapely.Polygon(xy).is_valid


# ---------------------------------------------------------------------- routing
def test_route_between_follows_the_routing_graph() -> None:
    lmap = Lanelet2Map.load(LANES)
    assert lmap.route_between(204, 203).ids == (204, 200, 203)


@pytest.mark.parametrize(
    ("ids", "needle"),
    [
        ([999], "no lanelet with id 999"),
        ([200, 202], "lanelet 202 does not follow lanelet 200"),
        ([200, 202], "can continue from 200 to: 203"),
        ([203, 200], "does not follow"),
        ([], "at least one lanelet"),
    ],
)
def test_bad_routes_are_map_errors_naming_the_ids(ids: list[int], needle: str) -> None:
    lmap = Lanelet2Map.load(LANES)
    with pytest.raises(MapError, match=needle):
        lmap.route_along(ids)


def test_no_route_between_opposite_lanes_is_a_map_error() -> None:
    lmap = Lanelet2Map.load(LANES)
    with pytest.raises(MapError, match="no route for a bus from lanelet 200 to lanelet 202"):
        lmap.route_between(200, 202)


def test_two_way_lanelets_are_oriented_to_connect(karlsruhe: Lanelet2Map) -> None:
    lmap = karlsruhe
    route = lmap.route_along([45338, 45302])  # 45302 is two-way; the bus leaves the roundabout on it
    assert route.label() == "45338,-45302"
    assert lmap.route_along([45338, -45302]).label() == "45338,-45302"


@pytest.mark.parametrize(("text", "ids"), [("1,2,3", [1, 2, 3]), (" 45324 , -45302", [45324, -45302])])
def test_parse_ids(text: str, ids: list[int]) -> None:
    assert parse_ids(text) == ids


@pytest.mark.parametrize("text", ["a,b", "1,,2", "1.5", "--3", "0"])
def test_parse_ids_rejects_non_integers(text: str) -> None:
    with pytest.raises(MapError):
        parse_ids(text)


def test_parse_origin() -> None:
    assert parse_origin("49.0, 8.4") == (49.0, 8.4)
    for bad in ("49.0", "a,b", "95,8", "49,200"):
        with pytest.raises(MapError):
            parse_origin(bad)


def test_missing_map_file_is_an_input_file_error(tmp_path: Path) -> None:
    with pytest.raises(OSError, match="no such file"):
        Lanelet2Map.load(tmp_path / "missing.osm")


def test_a_file_that_is_not_a_map_is_a_map_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.osm"
    bad.write_text("hello")
    with pytest.raises(MapError, match=r"bad\.osm"):
        Lanelet2Map.load(bad)


# ---------------------------------------------------------------------- TOML writer, reference
def test_toml_writer_round_trips_a_scenario_document() -> None:
    doc = {
        "name": 'bus "route" \\ 1',
        "description": "line\nbreak\ttab \u00e9",
        "vehicle": {"preset": "citybus-12m", "width": 2.5},
        "reference": {"points": [[0.0, 0.0], [1.0, -0.0], [2.0004, 0.0], [3.0, 0.0], [4.0, 0.0]]},
        "planner": {"step": 0.5, "max_iterations": 20, "overhang_cost": True},
        "regions": [
            {"label": "drivable", "name": "lane", "band": {"right": -2.0, "left": 2.0}},
            {"label": "obstacle", "polygon": [[0.0, 10.0], [1.0, 10.0], [1.0, 11.0]], "side": "left"},
        ],
    }
    back = tomllib.loads(dumps(doc, header="a comment\nsecond line"))
    doc["reference"]["points"][2][0] = 2.0  # type: ignore[index]  # rounded to 3 decimals
    assert back == doc
    scenario_from_dict(back)


def test_toml_strings_escape_control_characters() -> None:
    text = 'a\u0001b\u007fc"d'
    assert tomllib.loads(f"k = {toml_string(text)}")["k"] == text


def test_toml_writer_refuses_nan() -> None:
    with pytest.raises(ValueError, match="nan"):
        dumps({"x": math.nan})


def test_smoothed_polygonal_arc_stays_on_the_circle() -> None:
    """A 90° arc of radius 12 m given as a coarse polygon (a vertex every 15°, kinks between straight
    chords) becomes a path whose curvature is close to 1/12 1/m and that stays within 0.15 m of the
    circle: the closed form, not the code's own output."""
    r = 12.0
    a = np.radians(np.arange(0.0, 90.1, 15.0))
    arc = np.stack([20.0 + r * np.sin(a), r - r * np.cos(a)], axis=1)
    lead = np.stack([np.linspace(0.0, 20.0, 5), np.zeros(5)], axis=1)
    tail = np.stack([np.full(5, 32.0), np.linspace(12.0, 32.0, 5)], axis=1)
    pts, _ = reference_points([lead, arc, tail])
    centre = np.array([20.0, r])
    in_arc = (pts[:, 0] > 22.0) & (pts[:, 1] < 10.0)
    assert np.abs(np.hypot(*(pts[in_arc] - centre).T) - r).max() < 0.15
    kappa = discrete_curvature(pts)
    assert np.abs(kappa).max() < 1.25 / r
    assert turn_angle(pts) == pytest.approx(math.pi / 2, abs=0.02)
    assert np.allclose(pts[0], [0.0, 0.0]) and np.allclose(pts[-1], [32.0, 32.0])


# ---------------------------------------------------------------------- CLI
@pytest.fixture(scope="module")
def karlsruhe() -> Lanelet2Map:
    return Lanelet2Map.load(KARLSRUHE)


@pytest.fixture(scope="module")
def cli() -> typer.Typer:
    from busplan.cli.maps import register

    app = typer.Typer(pretty_exceptions_enable=False)

    @app.callback()
    def _root() -> None:
        """busplan (test app with the map commands)."""

    register(app)
    return app


def test_cli_import_writes_a_scenario_that_loads(cli: typer.Typer, tmp_path: Path) -> None:
    out = tmp_path / "curbs.toml"
    result = runner.invoke(cli, ["import-lanelet2", str(CURBS), "--route", "100,101,102", "-o", str(out)])
    assert result.exit_code == 0, result.stderr
    assert f"wrote {out}" in result.stdout
    scenario = load_scenario(out)
    assert label_at(scenario, 5.0, -3.0) == "sweepable"
    assert "curbs.osm" in scenario.description and "100,101,102" in scenario.description


def test_cli_import_from_to(cli: typer.Typer, tmp_path: Path) -> None:
    out = tmp_path / "lanes.toml"
    result = runner.invoke(
        cli, ["import-lanelet2", str(LANES), "--from", "204", "--to", "203", "-o", str(out)]
    )
    assert result.exit_code == 0, result.stderr
    assert "route 204,200,203" in result.stdout
    load_scenario(out)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--route", "100,999"], "no lanelet with id 999"),
        (["--route", "102,100"], "does not follow"),
        (["--route", "x"], "must be integers"),
        (["--from", "102", "--to", "100"], "no route for a bus"),
        (["--from", "100"], "--from and --to go together"),
        ([], "give the route either"),
        (["--route", "100", "--from", "100", "--to", "102"], "one of the two"),
        (["--route", "100,101", "--origin", "91,8"], "origin"),
        (["--route", "100,101", "--curb-without-subtype", "medium"], "curb_without_subtype"),
    ],
)
def test_cli_import_user_errors_exit_2(
    cli: typer.Typer, tmp_path: Path, args: list[str], needle: str
) -> None:
    result = runner.invoke(cli, ["import-lanelet2", str(CURBS), *args, "-o", str(tmp_path / "x.toml")])
    assert result.exit_code == 2
    assert needle in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "x.toml").exists()


def test_cli_import_missing_map_and_overwriting_the_map_exit_2(cli: typer.Typer, tmp_path: Path) -> None:
    result = runner.invoke(cli, ["import-lanelet2", str(tmp_path / "nope.osm"), "--route", "1"])
    assert result.exit_code == 2 and "no such file" in result.stderr
    copy = tmp_path / "map.toml"
    copy.write_bytes(CURBS.read_bytes())
    result = runner.invoke(cli, ["import-lanelet2", str(copy), "--route", "100", "-o", str(copy)])
    assert result.exit_code == 2 and "refusing to overwrite" in result.stderr
    assert copy.read_bytes() == CURBS.read_bytes()


def test_cli_without_lanelet2_says_how_to_install_it(
    cli: typer.Typer, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "lanelet2", None)  # import lanelet2 → ImportError
    result = runner.invoke(
        cli, ["import-lanelet2", str(CURBS), "--route", "100", "-o", str(tmp_path / "x.toml")]
    )
    assert result.exit_code == 2
    assert "pip install 'busplan[maps]'" in result.stderr
    with pytest.raises(MissingDependencyError):
        Lanelet2Map.load(CURBS)


def test_cli_import_with_plot_plans_and_draws_over_the_map(cli: typer.Typer, tmp_path: Path) -> None:
    out, fig = tmp_path / "curbs.toml", tmp_path / "curbs.png"
    args = ["import-lanelet2", str(CURBS), "--route", "100,101,102", "-o", str(out), "--plot", str(fig)]
    result = runner.invoke(cli, args)
    assert result.exit_code == 0, result.stderr
    assert "planned: solved" in result.stdout
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out.read_text().startswith("# Imported by: busplan import-lanelet2 curbs.osm --route 100,101,102")


def test_cli_routes_on_a_map_without_intersections_says_so(cli: typer.Typer) -> None:
    result = runner.invoke(cli, ["routes", str(CURBS)])
    assert result.exit_code == 0, result.stderr
    assert "no route" in result.stdout


def test_cli_routes_lists_turning_routes(cli: typer.Typer, karlsruhe: Lanelet2Map) -> None:
    result = runner.invoke(cli, ["routes", str(KARLSRUHE), "--min-turn", "80", "--limit", "5"])
    assert result.exit_code == 0, result.stderr
    rows = [line for line in result.stdout.splitlines()[1:] if line.strip()]
    assert len(rows) == 5
    for row in rows:
        length, kappa, turn, ids = row.split(maxsplit=3)
        assert float(length) >= 30.0 and abs(float(turn)) >= 80.0 and float(kappa) > 0
        assert karlsruhe.route_along(parse_ids(ids)).label() == ids  # a valid --route


# ---------------------------------------------------------------------- malformed OSM maps
NODE_1000_LATLON = " lat='49.00001574146' lon='8.39999981091' />"
LEFT_OF_100, RIGHT_OF_100 = (
    "<member type='way' ref='10' role='left' />",
    "<member type='way' ref='11' role='right' />",
)
OUTER_OF_120 = "<member type='way' ref='20' role='outer' />"

#: Malformed variants of curbs.osm, each made by text substitution (old → new, first occurrence):
#: name → (substitutions, text the error message must contain: the element and the problem).
MALFORMED_OSM: dict[str, tuple[tuple[tuple[str, str], ...], str]] = {
    "nd to a missing node": (
        (("<nd ref='1000' />", "<nd ref='999999' />"),),
        "way 10: nd #1 refers to node 999999, which is not in the map",
    ),
    "member to a missing way": (
        ((LEFT_OF_100, "<member type='way' ref='777' role='left' />"),),
        "relation 100 (lanelet): member #1 (role 'left') refers to way 777, which is not in the map",
    ),
    "member to a missing relation": (
        ((OUTER_OF_120, "<member type='relation' ref='4242' role='outer' />"),),
        "relation 120 (multipolygon): member #1 (role 'outer') refers to relation 4242, which is not in the "
        "map",
    ),
    "nd to a deleted node": (
        (("<node id='1000' visible", "<node id='1000' action='delete' visible"),),
        "way 10: nd #1 refers to node 1000, which is deleted (action='delete')",
    ),
    "nd without ref": ((("<nd ref='1000' />", "<nd />"),), "way 10: nd #1: no 'ref' attribute"),
    "member without type": (
        ((OUTER_OF_120, "<member ref='20' role='outer' />"),),
        "relation 120 (multipolygon): member #1 (role 'outer'): no 'type' attribute",
    ),
    "lanelet without right bound": (((RIGHT_OF_100, ""),), "relation 100 (lanelet): has no 'right' member"),
    "lanelet without left bound": (((LEFT_OF_100, ""),), "relation 100 (lanelet): has no 'left' member"),
    "lanelet with two left bounds": (
        ((LEFT_OF_100, LEFT_OF_100 + "<member type='way' ref='22' role='left' />"),),
        "relation 100 (lanelet): has 2 'left' members",
    ),
    "lanelet bound a relation": (
        ((RIGHT_OF_100, "<member type='relation' ref='121' role='right' />"),),
        "relation 100 (lanelet): its 'right' member is a relation, not a way",
    ),
    "lanelet bound an area": (
        (
            (
                "<way id='10' visible='true' version='1'>",
                "<way id='10' visible='true' version='1'><tag k='area' v='yes' />",
            ),
        ),
        "relation 100 (lanelet): member #1 (role 'left') refers to way 10, which is tagged as an area",
    ),
    "way without nd": (
        (("    <nd ref='1000' />\n    <nd ref='1001' />\n    <nd ref='1002' />\n", ""),),
        "way 10: has no node reference (<nd>); a way needs at least 2",
    ),
    "way with one nd": (
        (("    <nd ref='1018' />\n    <nd ref='1019' />\n", "    <nd ref='1018' />\n"),),
        "way 22: has 1 node reference (<nd>); a way needs at least 2",
    ),
    "duplicate node id": ((("<node id='1001'", "<node id='1000'"),), "node 1000: duplicate id"),
    "duplicate way id": ((("<way id='11' ", "<way id='10' "),), "way 10: duplicate id"),
    "duplicate relation id": (
        (("<relation id='121' ", "<relation id='120' "),),
        "relation 120 (multipolygon): duplicate id",
    ),
    "node without id": ((("<node id='1019' ", "<node "),), "node #20 in the file: no 'id' attribute"),
    "way id not an integer": (
        (("<way id='22' ", "<way id='x22' "),),
        "way #9 in the file: id 'x22' is not an integer",
    ),
    "lat not a number": (((" lat='49.00001574146'", " lat='abc'"),), "node 1000: lat 'abc' is not a number"),
    "lat with trailing text": (
        ((" lat='49.00001574146'", " lat='49.00001574146xyz'"),),
        "node 1000: lat '49.00001574146xyz' is not a number",
    ),
    "no lat": (((" lat='49.00001574146'", ""),), "node 1000: no 'lat' attribute"),
    "lat nan": (((" lat='49.00001574146'", " lat='nan'"),), "node 1000: lat 'nan' is not finite"),
    "lat overflowing": (((" lat='49.00001574146'", " lat='1e999'"),), "node 1000: lat '1e999' is not finite"),
    "lat out of range": (
        ((" lat='49.00001574146'", " lat='95.0'"),),
        "node 1000: lat '95.0' is out of range (|lat| ≤ 90°)",
    ),
    "lon inf": (((" lon='8.39999981091'", " lon='inf'"),), "node 1000: lon 'inf' is not finite"),
    "lon out of range": (
        ((" lon='8.39999981091'", " lon='200'"),),
        "node 1000: lon '200' is out of range (|lon| ≤ 180°)",
    ),
    "lon outside the origin's UTM zone": (
        ((" lon='8.39999981091'", " lon='179.9'"),),
        "node 1000 cannot be projected from the origin 49, 8.4 (Longitude 179.9d more than 60d from center",
    ),
    "lat outside the origin's UTM zone": (
        ((" lat='49.00001574146'", " lat='-89.9'"),),
        "node 1000 cannot be projected from the origin 49, 8.4 (Latitude -89.9, longitude 8.4 out of legal",
    ),
    "local x/y instead of lat/lon": (
        ((NODE_1000_LATLON, "><tag k='local_x' v='0.0' /><tag k='local_y' v='1.75' /></node>"),),
        "node 1000: no 'lat' attribute (lanelet2 projects lat/lon; it does not read the local_x/local_y "
        "tags)",
    ),
    "ele not a number": (
        ((NODE_1000_LATLON, NODE_1000_LATLON[:-3] + "><tag k='ele' v='abc' /></node>"),),
        "node 1000: tag ele='abc' is not a number",
    ),
    "XML not well-formed": (
        (('<tag k="type" v="fence" />', '<tag k="type" v="fence" >'),),
        "not well-formed XML at line 81, column 5: mismatched tag",
    ),
    "XML truncated": ((("</osm>", ""),), "not well-formed XML at line 122, column 1: no element found"),
    "root not osm": (
        (("<osm ", "<kml "), ("</osm>", "</kml>")),
        "not an OSM map: the root element is <kml>, not <osm>",
    ),
}


def malformed_curbs(tmp_path: Path, substitutions: tuple[tuple[str, str], ...]) -> Path:
    """curbs.osm with each substitution applied once (each ``old`` text must occur), as bad.osm."""
    text = CURBS.read_text(encoding="utf-8")
    for old, new in substitutions:
        assert old in text, old
        text = text.replace(old, new, 1)
    bad = tmp_path / "bad.osm"
    bad.write_text(text, encoding="utf-8")
    return bad


@pytest.mark.parametrize("command", ["import-lanelet2", "routes"])
@pytest.mark.parametrize("case", list(MALFORMED_OSM))
def test_cli_malformed_osm_exits_2_naming_the_element(
    cli: typer.Typer, tmp_path: Path, case: str, command: str
) -> None:
    """Each bad map is refused: exit 2, the file and the element named, no traceback, nothing
    written. The malformed ones are refused before lanelet2 reads them (it would crash the test
    process or run without end); a node outside the origin's UTM zone after (lanelet2 drops it)."""
    substitutions, needle = MALFORMED_OSM[case]
    bad = malformed_curbs(tmp_path, substitutions)
    out = tmp_path / "x.toml"
    args = [command, str(bad)] + (["--route", "100,101,102", "-o", str(out)] if command != "routes" else [])
    result = runner.invoke(cli, args)
    assert result.exit_code == 2, result.output
    assert f"error: {bad}: " in result.stderr and needle in result.stderr, result.stderr
    assert "Traceback" not in result.stderr
    assert not out.exists()


@pytest.mark.parametrize("command", ["import-lanelet2", "routes"])
def test_busplan_process_refuses_a_dangling_reference_instead_of_crashing(
    tmp_path: Path, command: str
) -> None:
    """The real command in its own process (lanelet2 used to end it with SIGSEGV, exit 139)."""
    substitutions, needle = MALFORMED_OSM["nd to a missing node"]
    bad = malformed_curbs(tmp_path, substitutions)
    extra = ["--route", "100,101,102", "-o", str(tmp_path / "x.toml")] if command != "routes" else []
    done = subprocess.run(
        [sys.executable, "-m", "busplan.cli", command, str(bad), *extra],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 2, done.stderr
    assert needle in done.stderr and "Traceback" not in done.stderr


def test_osm_check_counts_every_problem_and_quotes_the_first_few(tmp_path: Path) -> None:
    text = CURBS.read_text(encoding="utf-8").replace(" lat='", " lat='x")
    bad = tmp_path / "bad.osm"
    bad.write_text(text, encoding="utf-8")
    with pytest.raises(MapError) as info:
        check_osm_map(bad)
    message = str(info.value)
    assert message.startswith(
        f"{bad}: node 1000: lat 'x49.00001574146' is not a number (and 19 more problems: "
    )
    assert message.count("is not a number") == MAX_SHOWN and message.endswith("; ...)")


def test_osm_check_passes_the_bundled_maps_in_any_element_order(tmp_path: Path) -> None:
    """The bundled maps pass; so does curbs.osm with its nodes moved after the ways and relations
    (references may point forward), and lanelet2 reads it to the same lanelets."""
    for path in (CURBS, LANES, KARLSRUHE):
        check_osm_map(path)
    lines = CURBS.read_text(encoding="utf-8").splitlines(keepends=True)
    nodes = [line for line in lines if line.lstrip().startswith("<node ")]
    body = [line for line in lines[2:-1] if line not in nodes]
    moved = tmp_path / "nodes_last.osm"
    moved.write_text("".join([*lines[:2], *body, *nodes, lines[-1]]), encoding="utf-8")
    check_osm_map(moved)
    ids = sorted(ll.id for ll in Lanelet2Map.load(moved).map.laneletLayer)
    assert ids == sorted(ll.id for ll in Lanelet2Map.load(CURBS).map.laneletLayer) == [100, 101, 102]


# ---------------------------------------------------------------------- the Karlsruhe map, end to end
#: Routes through intersections of the bundled Karlsruhe map that turn, as listed by
#: `busplan routes` (figures in docs/maps.md): name → (ids, import settings, |turn| of the imported
#: reference [deg] at least).
KARLSRUHE_ROUTES: dict[str, tuple[str, dict[str, Any], float]] = {
    "miniroundabout-west-south": ("45350,45348,45346,45318,45314,45316,45320,-43672,-43685,-43694", {}, 80.0),
    "miniroundabout-north-west": (
        "45298,45300,45302,45306,45308,45312,-45318,-45346,-45348,-45350",
        {},
        80.0,
    ),
    "tjunction-south-east": ("45290,45292,45304", {}, 80.0),
    "roundabout-east-northwest": (
        "4971743209403573582,6994307814782407283,4667234218878130709,2981562299451081503,"
        "9191509550669907524,3592489247503589951,1230696026783469716,738566528952162269,984250743551948171",
        {},
        90.0,
    ),
    "roundabout-two-lanes": (
        "137834999382935054,4838042488308346637,4828442271883631201,4189184195328241898,"
        "6051755935835805602,4388755663905652130,5499728065004547155,6923355182620813640,3196075855580673794",
        {"adjacent": True},
        150.0,
    ),
    # refused by the SQP along their references, planned by the global step (issue 17)
    "sharp-right-45088": ("45088,45090,45092,45096,45144,45146,45148,45150", {}, 100.0),
    "miniroundabout-south-east": ("43694,43685,43672,45326,45324,45328,45356,45358,45360", {}, 100.0),
    "miniroundabout-east-south": ("45332,45338,-45302,-45300,-45298,45296,45304", {}, 100.0),
}
#: Routes the SQP alone refuses although a safe path exists.
FALSE_REFUSALS_OF_THE_SQP = ("sharp-right-45088", "miniroundabout-south-east", "miniroundabout-east-south")
#: The route whose turn needs the overhang to sweep a low curb (the mini-roundabout's south-west corner).
SWEEP_ROUTE = "miniroundabout-west-south"


def karlsruhe_scenario(lmap: Lanelet2Map, name: str, **extra: Any) -> Scenario:
    ids, settings, _ = KARLSRUHE_ROUTES[name]
    _, scenario, _ = lmap.build(
        lmap.route_along(parse_ids(ids)),
        ImportSettings(**{**settings, **extra}),
        name=name,
    )
    return scenario


def test_the_tested_routes_are_candidates_of_the_routes_search(karlsruhe: Lanelet2Map) -> None:
    labels = {c.route.label() for c in candidate_routes(karlsruhe, RouteSearch(min_turn=60.0, limit=None))}
    for name, (ids, _, _) in KARLSRUHE_ROUTES.items():
        assert ids in labels, name


@pytest.mark.parametrize("name", list(KARLSRUHE_ROUTES))
def test_karlsruhe_route_turns_and_plans_to_a_judged_safe_path(karlsruhe: Lanelet2Map, name: str) -> None:
    """Imported, the route still turns (the reference is not cut before the turn); planned, the
    Cartesian judge confirms the path."""
    import busplan

    scenario = karlsruhe_scenario(karlsruhe, name)
    ref = scenario.reference
    turn = math.degrees(turn_angle(ref.position(np.linspace(0.0, ref.length, 400))))
    assert abs(turn) >= KARLSRUHE_ROUTES[name][2]
    plan = busplan.plan(scenario)
    assert plan.status == busplan.PlanStatus.SOLVED, plan.message
    assert plan.verified and plan.verdict is not None and plan.verdict.safe
    assert plan.verdict.wheel_exit <= 1e-6


@pytest.mark.parametrize("name", FALSE_REFUSALS_OF_THE_SQP)
def test_routes_the_sqp_alone_refuses_are_planned_by_the_global_step(
    karlsruhe: Lanelet2Map, name: str
) -> None:
    """Without the global step the planner refuses these routes (its corridors follow a reference on
    the wrong line); with it the path is solved and judged safe again at half the spacing, with the
    kinematics recomputed from the poses."""
    import busplan
    from busplan.tools import fuzz as fz

    scenario = karlsruhe_scenario(karlsruhe, name)
    alone = busplan.plan(scenario, busplan.PlannerSettings(global_step=False))
    assert alone.status is not busplan.PlanStatus.SOLVED
    plan = busplan.plan(scenario)
    assert plan.status is busplan.PlanStatus.SOLVED, plan.message
    assert not fz.check_plan(scenario, plan, elapsed=0.0)


def test_sweep_route_binary_labelling_is_refused_by_the_sqp_but_not_by_the_planner(
    karlsruhe: Lanelet2Map,
) -> None:
    """With three labels the SQP's plan sweeps beyond the drivable lanelets (over a low curb). Counting
    sweepable space as obstacle (or low curbs as high) the SQP along the reference finds no path, yet
    one exists: the planner's global step finds a path the judge calls safe under that labelling, so
    its body never leaves drivable space (this turn was once reported as possible only by sweeping)."""
    import busplan
    from busplan.judge.verify import verify

    scenario = karlsruhe_scenario(karlsruhe, SWEEP_ROUTE)
    assert {r.label for r in scenario.regions} == set(Label)
    plan = busplan.plan(scenario)
    assert plan.status == busplan.PlanStatus.SOLVED, plan.message
    assert plan.verdict is not None and plan.verdict.max_overhang_exit > 0.01

    sqp_only = busplan.PlannerSettings(sweepable_is_obstacle=True, global_step=False)
    assert busplan.plan(scenario, sqp_only).status != busplan.PlanStatus.SOLVED
    binary = busplan.plan(scenario, busplan.PlannerSettings(sweepable_is_obstacle=True))
    assert binary.status == busplan.PlanStatus.SOLVED, binary.message
    assert binary.path is not None
    v = verify(scenario, binary.path.x, binary.path.y, binary.path.heading, sweepable_is_obstacle=True)
    assert v.safe and v.max_overhang_exit is not None and v.max_overhang_exit <= 1e-3
    high = karlsruhe_scenario(karlsruhe, SWEEP_ROUTE, low_curbs_as_high=True)
    assert not any(r.label == Label.SWEEPABLE for r in high.regions)
    assert busplan.plan(high, busplan.PlannerSettings(global_step=False)).status != busplan.PlanStatus.SOLVED
    assert busplan.plan(high).status == busplan.PlanStatus.SOLVED


def test_import_reads_only_the_window_around_the_route(karlsruhe: Lanelet2Map) -> None:
    """The window holds the route's neighbourhood, not the 3 km map."""
    ids = KARLSRUHE_ROUTES["tjunction-south-east"][0]
    _, _, window = karlsruhe.build(karlsruhe.route_along(parse_ids(ids)))
    assert window.bounds is not None
    x0, y0, x1, y1 = window.bounds
    assert x1 - x0 < 150.0 and y1 - y0 < 150.0
    assert len(window.lines) < len(karlsruhe.map.lineStringLayer) / 5
