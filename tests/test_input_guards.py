"""Input that a reader would take but no plan can hold: files that are not regular files, JSON and
TOML numbers and nesting beyond what a float or the parser can hold, coordinates and lengths beyond
a local frame, spacings and point counts that would need arrays of terabytes, and outputs that
would replace a user's file. Each is refused with a message naming the file, the field or option
and the problem; on the command line with exit status 2 and no traceback."""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from busplan.cli.app import app
from busplan.core.errors import GeometryError, InputFileError, ScenarioError, SettingsError
from busplan.core.geometry import MAX_COORDINATE, MAX_LENGTH, ReferencePath
from busplan.core.input_files import MAX_INTEGER_DIGITS, parse_json, regular_file
from busplan.planning.online import OnlineSettings
from busplan.planning.settings import MAX_POINTS, PlannerSettings, check_sizes
from busplan.world.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "straight_stopped_vehicle.toml"
runner = CliRunner()

SCENARIO = """[reference]
points = [[0.0, 0.0], [{far}, 0.0]]

[[regions]]
label = "drivable"
band = {{ right = -2.0, left = 2.0 }}
"""


def _cli(*args: object) -> tuple[int, str]:
    r = runner.invoke(app, [str(a) for a in args])
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    assert "Traceback" not in r.stderr
    return r.exit_code, r.stderr


# ---------------------------------------------------------------------- regular files
@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")
def test_a_fifo_or_a_device_is_refused_before_it_is_read(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    device = tmp_path / "zero.toml"
    device.symlink_to("/dev/zero")
    for path, kind in ((fifo, "a FIFO"), (device, "a device")):
        with pytest.raises(InputFileError, match=f"{path.name}: is {kind}, not a regular file"):
            load_scenario(path)
        code, err = _cli("check", path)
        assert code == 2 and f"is {kind}" in err
    trace = tmp_path / "pipe.csv"
    os.mkfifo(trace)
    code, err = _cli("import-trace", trace, "-o", tmp_path / "t.toml")
    assert code == 2 and "pipe.csv: is a FIFO" in err and not (tmp_path / "t.toml").exists()


def test_regular_file_names_a_missing_path_and_a_directory(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match=r"nothing\.toml: no such file"):
        regular_file(tmp_path / "nothing.toml")
    with pytest.raises(InputFileError, match="is a directory, not a scenario file"):
        regular_file(tmp_path, "a scenario file")
    assert regular_file(EXAMPLE) == EXAMPLE


# ---------------------------------------------------------------------- JSON and TOML numbers
def test_json_refuses_huge_integers_deep_nesting_and_nan_but_reads_the_rest() -> None:
    assert parse_json('{"a": [1, 2.5, -3]}') == {"a": [1, 2.5, -3]}
    assert parse_json("[" + "9" * MAX_INTEGER_DIGITS + "]") == [int("9" * MAX_INTEGER_DIGITS)]
    with pytest.raises(ValueError, match=f"an integer of {MAX_INTEGER_DIGITS + 1} digits is out of range"):
        parse_json("[-" + "9" * (MAX_INTEGER_DIGITS + 1) + "]")
    with pytest.raises(ValueError, match="nested too deeply"):
        parse_json("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ValueError, match="NaN is not allowed"):
        parse_json("[NaN]")
    assert math.isnan(parse_json("[NaN]", constants=True)[0])


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_a_scenario_integer_beyond_a_float_is_refused_with_its_field(tmp_path: Path, suffix: str) -> None:
    big = "1" + "0" * 400
    f = tmp_path / f"big{suffix}"
    if suffix == ".toml":
        f.write_text(SCENARIO.format(far=100.0) + f"\n[planner]\nstep = {big}\n", encoding="utf-8")
    else:
        f.write_text(
            '{"reference": {"points": [[0, 0], [100, 0]]}, "regions": [], "planner": {"step": ' + big + "}}",
            encoding="utf-8",
        )
    with pytest.raises(ScenarioError, match="an integer of 401 digits is out of range") as exc:
        load_scenario(f)
    assert f.name in str(exc.value)
    if suffix == ".toml":
        assert exc.value.field == "planner.step"
    code, err = _cli("plan", f, "-o", tmp_path / "p.json")
    assert code == 2 and "401 digits" in err


def test_deeply_nested_json_is_refused_in_scenarios_and_plan_files(tmp_path: Path) -> None:
    deep = "[" * 100_000 + "]" * 100_000
    scenario = tmp_path / "deep.json"
    scenario.write_text('{"reference": {"points": ' + deep + "}}", encoding="utf-8")
    code, err = _cli("check", scenario)
    assert code == 2 and "deep.json" in err and "nested too deeply" in err
    plan = tmp_path / "plan.json"
    plan.write_text(deep, encoding="utf-8")
    code, err = _cli("verify", EXAMPLE, plan)
    assert code == 2 and "plan.json" in err and "nested too deeply" in err


# ---------------------------------------------------------------------- sizes
def test_coordinates_beyond_a_local_frame_and_overlong_references_are_refused() -> None:
    with pytest.raises(GeometryError, match=r"reference point 1 .* more than 1e\+07 m from the origin"):
        ReferencePath.from_points([[0.0, 0.0], [2 * MAX_COORDINATE, 0.0]])
    with pytest.raises(GeometryError, match="longer than the 200000 m a reference path may be"):
        ReferencePath.from_points([[0.0, 0.0], [MAX_LENGTH * 0.6, 1.0], [0.0, 2.0]])
    assert ReferencePath.from_points([[0.0, 0.0], [100.0, 0.0]]).length == pytest.approx(100.0)


def test_a_scenario_with_far_coordinates_is_refused_naming_the_points(tmp_path: Path) -> None:
    f = tmp_path / "far.toml"
    f.write_text(SCENARIO.format(far=1e200), encoding="utf-8")
    code, err = _cli("check", f)
    assert code == 2 and "far.toml: reference.points[1][0]: 1e+200 is out of range" in err
    f.write_text(SCENARIO.format(far=5e7), encoding="utf-8")  # within the file's range, beyond a local frame
    code, err = _cli("check", f)
    assert code == 2 and "far.toml: reference.points: reference point 1" in err


def test_a_smoothing_spacing_that_needs_too_many_knots_names_the_spacing(tmp_path: Path) -> None:
    f = tmp_path / "knots.toml"
    text = SCENARIO.format(far=60.0).replace(
        "[[0.0, 0.0], [60.0, 0.0]]", "[[0, 0], [20, 1], [40, 0], [60, 1]]"
    )
    f.write_text(
        text.replace("[reference]\n", "[reference]\nsmoothing = 0.05\nspacing = 1e-9\n"), encoding="utf-8"
    )
    with pytest.raises(ScenarioError, match="knot intervals") as exc:
        load_scenario(f)
    assert exc.value.field == "reference.spacing"


def test_spacings_that_cut_the_road_into_too_many_pieces_are_refused_naming_the_setting() -> None:
    cfg = PlannerSettings()
    check_sizes(cfg, 2000.0)  # a 2 km road at the defaults holds
    with pytest.raises(SettingsError, match=r"step = 0.001 m cuts the 200.0 m reference into 2e\+05 pieces"):
        check_sizes(PlannerSettings(step=0.001), 200.0)
    with pytest.raises(SettingsError, match="judge_spacing"):
        check_sizes(PlannerSettings(judge_spacing=0.001), 5000.0)


def test_point_counts_have_an_upper_bound() -> None:
    assert PlannerSettings(edge_points=MAX_POINTS).edge_points == MAX_POINTS
    with pytest.raises(SettingsError, match=f"edge_points must be an integer from 2 to {MAX_POINTS}"):
        PlannerSettings(edge_points=10**9)


def test_the_command_line_refuses_a_tiny_step_before_planning(tmp_path: Path) -> None:
    out = tmp_path / "p.json"
    code, err = _cli("plan", EXAMPLE, "--set", "step=1e-12", "-o", out)
    assert (
        code == 2 and "planner setting step must be from 0.001 to 10 m, got 1e-12" in err and not out.exists()
    )


def test_an_online_window_shorter_than_the_least_window_is_refused() -> None:
    with pytest.raises(SettingsError, match=r"horizon .* must be at least min_window"):
        OnlineSettings(horizon=1e-9)
    assert OnlineSettings(horizon=2.0).horizon == 2.0
    code, err = _cli("drive", EXAMPLE, "-q", "--horizon", "1e-9")
    assert code == 2 and "horizon" in err
    code, err = _cli("drive", EXAMPLE, "-q", "--seed", "-1")
    assert code == 2 and "--seed" in err


# ---------------------------------------------------------------------- outputs
def test_a_default_import_name_replaces_an_earlier_import_but_not_a_users_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    trace = tmp_path / "drive.csv"
    trace.write_text("x,y\n" + "".join(f"{x},{0.002 * x * x}\n" for x in range(0, 61, 2)), encoding="utf-8")
    mine = tmp_path / "drive.toml"
    mine.write_text("# my notes\n", encoding="utf-8")
    code, err = _cli("import-trace", trace)
    assert code == 2 and "drive.toml: exists and was not written by a busplan import" in err
    assert mine.read_text(encoding="utf-8") == "# my notes\n"
    mine.unlink()
    assert _cli("import-trace", trace)[0] == 0
    first = mine.read_text(encoding="utf-8")
    assert _cli("import-trace", trace)[0] == 0  # its own earlier result: replaced
    assert mine.read_text(encoding="utf-8") == first


def test_one_file_named_for_two_outputs_is_refused_before_planning(tmp_path: Path) -> None:
    same = tmp_path / "same.png"
    code, err = _cli("plan", EXAMPLE, "-o", same, "--plot", same)
    assert code == 2 and "named for two outputs" in err and not same.exists()


def test_a_refused_stop_length_leaves_no_folder(tmp_path: Path) -> None:
    out = tmp_path / "a" / "b"
    code, err = _cli("stop-length", EXAMPLE, "--out", out)
    assert code == 2 and "needs a scenario with a [stop]" in err
    assert not (tmp_path / "a").exists()


def test_json_null_is_refused_with_its_field_not_read_as_the_default(tmp_path: Path) -> None:
    f = tmp_path / "null.json"
    f.write_text(
        '{"vehicle": {"width": null}, "reference": {"points": [[0, 0], [100, 0]]}, '
        '"regions": [{"label": "drivable", "band": {"right": -2, "left": 2}}]}',
        encoding="utf-8",
    )
    with pytest.raises(ScenarioError, match="null is not a value") as exc:
        load_scenario(f)
    assert exc.value.field == "vehicle.width"
    f.write_text(f.read_text(encoding="utf-8").replace('"width": null', '"width": 2.55'), encoding="utf-8")
    assert load_scenario(f).bus.width == 2.55


def test_vehicle_dimensions_beyond_any_road_vehicle_are_refused() -> None:
    from busplan.core.errors import VehicleError
    from busplan.core.vehicle import Bus

    with pytest.raises(VehicleError, match="wheelbase must be at most 50 m, got 1e"):
        Bus(wheelbase=1e300)
    with pytest.raises(VehicleError, match="max_curvature must be at most 10 1/m"):
        Bus(max_curvature=11.0)
    assert Bus(wheelbase=50.0).wheelbase == 50.0


def test_routes_of_an_opendrive_map_check_their_options(tmp_path: Path) -> None:
    maps = sorted((ROOT / "tests" / "data").rglob("*.xodr"))
    assert maps
    code, err = _cli("routes", maps[0], "--min-turn", "nan")
    assert code == 2 and "--min-turn" in err
    code, err = _cli("routes", maps[0], "--origin", "abc")
    assert code == 2 and "--origin" in err
    assert _cli("routes", maps[0])[0] == 0


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--min-turn", "nan"], "--min-turn: expected a heading change"),
        (["--scheduler", "not-an-address"], "--scheduler not-an-address: cannot connect"),
        (["--min-turn", "359"], "no movement turns"),
    ],
)
def test_a_refused_survey_leaves_no_directory(tmp_path: Path, options: list[str], message: str) -> None:
    pytest.importorskip("distributed")
    town = ROOT / "tests" / "data" / "maps" / "carla_Town01.xodr"
    out = tmp_path / "survey"
    code, err = _cli("survey", town, "--out", out, *options)
    assert code == 2 and message in err
    assert not out.exists()


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")
@pytest.mark.parametrize("suffix", [".osm", ".xodr"])
def test_a_map_that_is_a_fifo_is_refused(tmp_path: Path, suffix: str) -> None:
    fifo = tmp_path / f"map{suffix}"
    os.mkfifo(fifo)
    code, err = _cli("routes", fifo)
    assert code == 2 and f"map{suffix}: is a FIFO" in err


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"w_smooth": 1e308}, "w_smooth must be from 0 to 1e+09"),
        ({"osqp_max_iter": 10**21}, "osqp_max_iter must be from 1 to 1e+08"),
        ({"corridor_spacing": 1e308}, "corridor_spacing must be from 0.001 to 10 m"),
        ({"guide_offset_step": 1e-320}, "guide_offset_step must be from 0.01 to 10 m"),
        ({"guide_reach": 1e308}, "guide_reach must be from 0.001 to 1000 m"),
        ({"step": 1e308}, "step must be from 0.001 to 10 m"),
    ],
)
def test_numeric_settings_have_finite_ranges(settings: dict[str, float], message: str) -> None:
    with pytest.raises(SettingsError, match=re.escape(message)):
        PlannerSettings(**settings)  # type: ignore[arg-type]


def test_drive_settings_have_upper_bounds() -> None:
    from busplan.tools.simulate import SimSettings

    with pytest.raises(SettingsError, match="noise_position must be at most 10"):
        SimSettings(noise_position=1e308)
    with pytest.raises(SettingsError, match="tracking_margin must be at most 10"):
        OnlineSettings(tracking_margin=1e308)
    code, err = _cli("drive", EXAMPLE, "-q", "--pose-delay", "1e308")
    assert code == 2 and "pose_delay must be at most 10" in err


@pytest.mark.parametrize(
    ("find", "replace", "message"),
    [
        (r'(<geometry [^>]*?) x="[^"]*"', r'\1 x="1e308"', "attribute 'x' must be at most 1e+09 in size"),
        (r'<lane id="-1"', '<lane id="-99999999999999999999999"', "at most 9,223,372,036,854,775,807"),
        (r'<lane id="-1"', '<lane id="-1000"', "a side of a road has at most 100 lanes"),
    ],
)
def test_opendrive_numbers_beyond_any_map_are_refused(
    tmp_path: Path, find: str, replace: str, message: str
) -> None:
    from busplan.maps.errors import MapError
    from busplan.maps.xodr import load_opendrive

    town = (ROOT / "tests" / "data" / "maps" / "carla_Town01.xodr").read_text(encoding="utf-8")
    changed = re.sub(find, replace, town, count=1)
    assert changed != town
    bad = tmp_path / "bad.xodr"
    bad.write_text(changed, encoding="utf-8")
    with pytest.raises(MapError, match=re.escape(message)):
        load_opendrive(bad)


def test_scenario_numbers_beyond_any_frame_and_lone_surrogates_are_refused_with_their_field(
    tmp_path: Path,
) -> None:
    f = tmp_path / "odd.json"
    doc = (
        '{{"name": {name}, "reference": {{"points": [[0, 0], [100, 0]]}}, '
        '"regions": [{{"label": "drivable", "polygon": [[-10, -3], [110, -3], [110, {y}], [-10, 3]]}}]}}'
    )
    f.write_text(doc.format(name='"\\ud800"', y=3), encoding="utf-8")
    with pytest.raises(ScenarioError, match="not Unicode text: a lone surrogate") as exc:
        load_scenario(f)
    assert exc.value.field == "name"
    f.write_text(doc.format(name='"ok"', y="1e300"), encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"1e\+300 is out of range") as exc:
        load_scenario(f)
    assert exc.value.field == "regions[0].polygon[2][1]"


@pytest.mark.parametrize(
    ("text", "char"), [("evil\\u001b[2Jname", "\\x1b"), ("a\\rb", "\\r"), ("x\\u009by", "\\x9b")]
)
def test_control_characters_in_scenario_text_are_refused_but_tabs_and_newlines_kept(
    tmp_path: Path, text: str, char: str
) -> None:
    f = tmp_path / "ctl.toml"
    body = '[reference]\npoints = [[0.0, 0.0], [50.0, 0.0]]\n[[regions]]\nlabel = "drivable"\n'
    body += 'name = "{region}"\nband = {{ right = -2.0, left = 2.0 }}\n'
    f.write_text(f'name = "{text}"\n' + body.format(region="lane"), encoding="utf-8")
    with pytest.raises(ScenarioError, match=f"a control character '{re.escape(char)}'") as exc:
        load_scenario(f)
    assert exc.value.field == "name"
    f.write_text('description = "two\\tcolumns\\nand lines"\n' + body.format(region=text), encoding="utf-8")
    with pytest.raises(ScenarioError, match="control character") as exc:
        load_scenario(f)
    assert exc.value.field == "regions[0].name"
    f.write_text('description = "two\\tcolumns\\nand lines"\n' + body.format(region="lane"), encoding="utf-8")
    assert load_scenario(f).description == "two\tcolumns\nand lines"
    f.write_text(f'name = "{text}"\n' + body.format(region="lane"), encoding="utf-8")
    code, err = _cli("check", f)
    assert code == 2 and "control character" in err and not re.search("[\x1b\r\x9b]", err)


def test_a_symbolic_link_loop_is_refused_as_an_input_and_as_an_output(tmp_path: Path) -> None:
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.symlink_to(b)
    b.symlink_to(a)
    code, err = _cli("check", a)
    assert code == 2 and "a.toml" in err
    code, err = _cli("plan", EXAMPLE, "-o", a)
    assert code == 2 and "a symbolic link that loops" in err


def test_nan_in_a_plan_file_is_refused_with_its_field(tmp_path: Path) -> None:
    out = tmp_path / "p.json"
    assert _cli("plan", EXAMPLE, "-o", out)[0] == 0
    text = out.read_text(encoding="utf-8")
    bad = tmp_path / "bad.json"
    bad.write_text(re.sub(r'("x": \[\s*)0\.0', r"\1NaN", text, count=1), encoding="utf-8")
    assert "NaN" in bad.read_text(encoding="utf-8")
    code, err = _cli("verify", EXAMPLE, bad)
    assert code == 2 and "path.x[0]: not a finite number (nan)" in err


def test_map_import_settings_have_finite_ranges() -> None:
    from busplan.maps.errors import MapError
    from busplan.maps.lanelet2 import parse_ids
    from busplan.maps.settings import ImportSettings
    from busplan.maps.xodr_import import XodrSettings

    with pytest.raises(MapError, match="low_curb_strip must be from 0 to 100 m"):
        ImportSettings(low_curb_strip=1e308)
    with pytest.raises(MapError, match=r"reference_step must be from 0\.001 to 100 m"):
        XodrSettings(reference_step=1e-320)
    with pytest.raises(MapError, match="does not fit in 64 bits"):
        parse_ids("100," + "9" * 20)


def test_routes_options_of_lanelet2_are_refused_for_an_opendrive_map() -> None:
    town = ROOT / "tests" / "data" / "maps" / "carla_Town01.xodr"
    code, err = _cli("routes", town, "--min-length", "5")
    assert code == 2 and "--min-length and --max-lanelets shape Lanelet2 routes" in err


def test_a_path_far_from_the_scenario_is_judged_unsafe_not_a_crash() -> None:
    import numpy as np

    import busplan

    sc = load_scenario(EXAMPLE)
    x = np.linspace(9e6, 9e6 + 20.0, 41)
    verdict = busplan.verify(sc, x, np.zeros_like(x), np.zeros_like(x))
    assert not verdict.safe and verdict.penetration > 8e6


def test_toml_integers_too_long_for_python_or_beyond_any_frame_are_refused(tmp_path: Path) -> None:
    f = tmp_path / "long.toml"
    f.write_text(SCENARIO.format(far=100.0) + "\n[planner]\nstep = 1" + "0" * 5000 + "\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match="an integer literal too long to read"):
        load_scenario(f)
    f.write_text(SCENARIO.format(far=10**20), encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"1e\+20 is out of range") as exc:
        load_scenario(f)
    assert exc.value.field == "reference.points[1][0]"


# ---------------------------------------------------------------------- empty paths
def _path_parameters() -> list[tuple[str, str, object]]:
    """(command, parameter, its typer info) of every path argument and option of the app."""
    import typing

    found = []
    for command in app.registered_commands:
        assert command.callback is not None
        hints = typing.get_type_hints(command.callback, include_extras=True)
        for name, hint in hints.items():
            args = typing.get_args(hint)
            if name != "return" and args and Path in (typing.get_args(args[0]) or (args[0],)):
                found.append((command.name or command.callback.__name__, name, args[1]))
    return found


def test_every_path_argument_and_option_refuses_an_empty_path() -> None:
    from busplan.cli.common import nonempty_path, output_file

    params = _path_parameters()
    assert len(params) >= 30  # every command's files and directories
    parsers = {(c, n): getattr(info, "parser", None) for c, n, info in params}
    assert not [k for k, p in parsers.items() if p not in (nonempty_path, output_file)]
    # the files a command writes refuse a trailing separator too
    assert (
        parsers[("plan", "output")]
        is parsers[("show", "output")]
        is parsers[("drive", "animate")]
        is output_file
    )


def test_a_file_to_write_named_with_a_trailing_separator_is_refused(tmp_path: Path) -> None:
    existing = tmp_path / "p.json"
    existing.write_text("mine", encoding="utf-8")
    r = runner.invoke(app, ["plan", str(EXAMPLE), "-o", f"{existing}/"])
    assert r.exit_code == 2 and "ends with a path separator" in r.output
    assert existing.read_text(encoding="utf-8") == "mine"


@pytest.mark.parametrize(
    "args",
    [
        ["reproduce", "--out", ""],
        ["fuzz", "--n", "1", "--out", ""],
        ["plan", EXAMPLE, "-o", ""],
        ["plan", EXAMPLE, "--plot", ""],
        ["stop-length", EXAMPLE, "--out", ""],
        ["check", ""],
    ],
)
def test_an_empty_path_is_a_usage_error_and_the_current_directory_is_untouched(
    args: list[object], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    r = runner.invoke(app, [str(a) for a in args])
    assert r.exit_code == 2 and "an empty path" in r.output
    assert list(tmp_path.iterdir()) == []


def test_a_scenario_name_on_the_command_line_may_hold_no_control_character(tmp_path: Path) -> None:
    osm = ROOT / "tests" / "data" / "maps" / "curbs.osm"
    out = tmp_path / "x.toml"
    args = ["import-lanelet2", osm, "--route", "100,101,102", "-o", out, "--name"]
    r = runner.invoke(app, [str(a) for a in [*args, "a\x1b]0;title\x07b"]])
    assert r.exit_code == 2 and "a control character '\\x1b'" in r.output and not out.exists()


@pytest.mark.skipif(os.name != "posix", reason="file names of raw bytes are a POSIX matter")
def test_import_trace_refuses_a_file_name_that_is_not_utf8(tmp_path: Path) -> None:
    trace = Path(os.fsdecode(os.path.join(os.fsencode(tmp_path), b"tr\xff.csv")))
    try:
        trace.write_text("x,y\n0,0\n50,0\n100,0\n", encoding="utf-8")
    except (OSError, UnicodeEncodeError):
        pytest.skip("this file system takes no such name")
    out = tmp_path / "t.toml"
    code, err = _cli("import-trace", trace, "-o", out)
    assert code == 2 and "is not UTF-8 text" in err and not out.exists()
