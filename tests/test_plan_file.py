"""Reading plan files back (busplan.io.plan_file, docs/plan-format.md): every malformed field is
refused with the file, the field with its index and the problem; `busplan verify` and `busplan report`
answer such files with exit 2 and no traceback; valid files (solved, infeasible, not_converged) pass."""

from __future__ import annotations

import copy
import json
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from busplan.core.errors import InputFileError
from busplan.io.plan_file import (
    MAX_MAGNITUDE,
    PlanFile,
    check_plan,
    read_plan,
    read_plan_path,
    read_plan_stop,
)
from busplan.planning.plan import PlanStatus

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCENARIO = EXAMPLES / "straight_stopped_vehicle.toml"

Plan = dict[str, Any]


def busplan(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "busplan.cli", *map(str, args)], capture_output=True, text=True, timeout=600
    )


@pytest.fixture(scope="module")
def made(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Plan]:
    """The straight example planned by `busplan plan`: its scenario, plan file and content."""
    d = tmp_path_factory.mktemp("plan_file")
    scenario = d / "straight.toml"
    shutil.copy(SCENARIO, scenario)
    out = d / "plan.json"
    r = busplan("plan", scenario, "-o", out)
    assert r.returncode == 0, r.stderr
    return scenario, out, json.loads(out.read_text(encoding="utf-8"))


@pytest.fixture
def plan(made: tuple[Path, Path, Plan]) -> Plan:
    """A fresh copy of the valid plan's content, to spoil."""
    return copy.deepcopy(made[2])


def write(tmp_path: Path, data: Plan, name: str = "bad.json") -> Path:
    f = tmp_path / name
    f.write_text(json.dumps(data, allow_nan=False), encoding="utf-8")
    return f


def _set(*keys: str | int, value: Any) -> Callable[[Plan], None]:
    def change(d: Plan) -> None:
        node: Any = d
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value

    return change


def _drop(*keys: str) -> Callable[[Plan], None]:
    def change(d: Plan) -> None:
        node: Any = d
        for k in keys[:-1]:
            node = node[k]
        del node[keys[-1]]

    return change


def _each_path_array(f: Callable[[list[Any]], list[Any]]) -> Callable[[Plan], None]:
    def change(d: Plan) -> None:
        for k, v in d["path"].items():
            d["path"][k] = f(v)

    return change


def _far_pose(d: Plan) -> None:
    d["path"]["x"][3] = 0.9 * MAX_MAGNITUDE  # within the bound, but the path jumps 9000 km and back


def _iterate(x: list[Any], y: list[Any]) -> Callable[[Plan], None]:
    return _set("iterates", value=[{"x": x, "y": y}])


#: (id, change of the valid plan, the field the message names, words of the problem)
MALFORMED: list[tuple[str, Callable[[Plan], None], str, str]] = [
    ("x null", _set("path", "x", 3, value=None), "path.x[3]", "expected a number, got null"),
    ("x string", _set("path", "x", 3, value="1.0"), "path.x[3]", 'expected a number, got a string "1.0"'),
    ("heading bool", _set("path", "heading", 0, value=True), "path.heading[0]", "got true"),
    ("x list", _set("path", "x", 7, value=[1.0]), "path.x[7]", "got a list"),
    ("y huge", _set("path", "y", 5, value=1e300), "path.y[5]", "1e+300 is out of range (at most 1e7"),
    ("x big integer", _set("path", "x", 3, value=10**30), "path.x[3]", "out of range (at most 1e7"),
    ("x object", _set("path", "x", value={"a": 1}), "path.x", "expected a list of numbers, got an object"),
    ("x missing", _drop("path", "x"), "path.x", "missing"),
    ("s missing", _drop("path", "s"), "path.s", "missing"),
    ("path missing", _drop("path"), "path", "missing (expected an object of arrays)"),
    ("path list", _set("path", value=[1, 2]), "path", "got a list"),
    ("x short", lambda d: d["path"].update(x=d["path"]["x"][:10]), "path", "different lengths"),
    (
        "articulation short",
        lambda d: d["path"].update(articulation_angle=[0.0] * 5),
        "path",
        "articulation_angle 5",
    ),
    ("one pose", _each_path_array(lambda v: v[:1]), "path", "a single pose; a path has at least 2"),
    ("poses identical", _each_path_array(lambda v: [v[0]] * len(v)), "path", "at one position"),
    ("empty, solved", _each_path_array(lambda v: []), "path", "empty, but a 'solved' plan has a path"),
    ("far pose", _far_pose, "path", "km long, summed between its poses (at most 200 km)"),
    ("format", _set("format", value="busplan-plan/9"), "format", "expected 'busplan-plan/1'"),
    ("status unknown", _set("status", value="great"), "status", 'got a string "great"'),
    ("status missing", _drop("status"), "status", "missing (expected one of 'solved'"),
    ("status null", _set("status", value=None), "status", "got null"),
    ("message number", _set("message", value=5), "message", "expected a string, got 5"),
    ("command list", _set("command", value=["busplan"]), "command", "expected a string, got a list"),
    ("scenario number", _set("scenario", value=7), "scenario", "expected a string, got 7"),
    ("verdict string", _set("verdict", value="safe"), "verdict", "expected an object or null, got a string"),
    ("verdict list", _set("verdict", value=[1]), "verdict", "expected an object or null, got a list"),
    ("verdict.safe missing", _drop("verdict", "safe"), "verdict.safe", "missing (expected true or false)"),
    ("verdict.safe string", _set("verdict", "safe", value="yes"), "verdict.safe", "got a string"),
    ("verdict figure", _set("verdict", "min_clearance", value="0.3"), "verdict.min_clearance", "a number"),
    ("iterates string", _set("iterates", value="no"), "iterates", 'expected a list of {"x"'),
    ("iterate number", _set("iterates", value=[3]), "iterates[0]", "got 3"),
    ("iterate x null", _iterate([0.0, None], [0.0, 1.0]), "iterates[0].x[1]", "got null"),
    ("iterate y missing", _set("iterates", value=[{"x": [0.0]}]), "iterates[0].y", "missing"),
    ("iterate lengths", _iterate([0.0, 1.0], [0.0]), "iterates[0]", "different lengths (2, 1)"),
    ("stop not object", _set("stop", value=3), "stop", "expected an object"),
    ("stop index negative", _set("stop", value={"index": -1}), "stop.index", "an integer ≥ 0, got -1"),
    ("stop index bool", _set("stop", value={"index": True}), "stop.index", "got true"),
    (
        "stop index past the path",
        _set("stop", value={"index": 10_000}),
        "stop.index",
        "not a pose of the path",
    ),
]


@pytest.mark.parametrize(
    ("change", "field", "words"), [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED]
)
def test_a_malformed_plan_file_is_refused_naming_file_field_and_index(
    plan: Plan, tmp_path: Path, change: Callable[[Plan], None], field: str, words: str
) -> None:
    change(plan)
    bad = write(tmp_path, plan)
    with pytest.raises(InputFileError) as info:
        read_plan(bad)
    message = str(info.value)
    assert message.startswith(f"{bad}: {field}: "), message
    assert words in message, message


@pytest.mark.parametrize(
    ("text", "field", "words"),
    [
        ('"y": [', "path.y[0]", "not a finite number (inf)"),  # 1e999 parses as infinity
    ],
)
def test_an_overflowing_number_in_the_text_names_its_field(
    made: tuple[Path, Path, Plan], tmp_path: Path, text: str, field: str, words: str
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(made[2]).replace(text, text + "1e999, ", 1), encoding="utf-8")
    with pytest.raises(InputFileError) as info:
        read_plan(bad)
    assert str(info.value).startswith(f"{bad}: {field}: {words}"), str(info.value)


def test_integers_beyond_any_float_and_infinities_are_out_of_range(plan: Plan) -> None:
    """check_plan meets what read_json may let through: an integer that no float holds, inf."""
    spoiled = copy.deepcopy(plan)
    spoiled["path"]["x"][3] = 10**400
    with pytest.raises(
        InputFileError, match=r"^p\.json: path\.x\[3\]: an integer of more than 20 digits is out"
    ):
        check_plan(spoiled, "p.json")
    spoiled["path"]["x"][3] = float("inf")
    with pytest.raises(InputFileError, match=r"^p\.json: path\.x\[3\]: not a finite number \(inf\)"):
        check_plan(spoiled, "p.json")
    spoiled = copy.deepcopy(plan)
    spoiled["verdict"]["penetration"] = 10**400
    with pytest.raises(InputFileError, match=r"^p\.json: verdict\.penetration: .* is out of range"):
        check_plan(spoiled, "p.json")


@pytest.mark.parametrize(
    ("text", "where"),
    [
        (lambda t: t[: t.rindex("}")] + ', "path": {}}', "duplicate key 'path'"),
        (lambda t: t.replace('"path": {', '"path": {"x": [], ', 1), "path: duplicate key 'x'"),
        (
            lambda t: t.replace('"verdict": {', '"verdict": {"safe": false, ', 1),
            "verdict: duplicate key 'safe'",
        ),
    ],
    ids=["top level", "in path", "in verdict"],
)
def test_a_repeated_key_is_refused_with_where_it_is(
    made: tuple[Path, Path, Plan], tmp_path: Path, text: Callable[[str], str], where: str
) -> None:
    bad = tmp_path / "dup.json"
    bad.write_text(text(json.dumps(made[2])), encoding="utf-8")
    with pytest.raises(InputFileError) as info:
        read_plan(bad)
    assert str(info.value) == f"{bad}: {where} (JSON keeps only the last one)"


def test_the_valid_plan_reads_back_typed(made: tuple[Path, Path, Plan]) -> None:
    _, out, data = made
    p = read_plan(out)
    assert isinstance(p, PlanFile) and p.source == str(out)
    assert p.status is PlanStatus.SOLVED and p.message == data["message"] and p.scenario == data["scenario"]
    assert len(p.path) == len(data["path"]["x"]) > 2 and p.path.articulation_angle is None
    assert p.path.x.dtype == np.float64 and np.array_equal(p.path.s, data["path"]["s"])
    assert p.verdict is not None and p.verdict.safe is True
    assert p.verdict.min_clearance == data["verdict"]["min_clearance"]
    assert len(p.iterates) == len(data.get("iterates", [])) and p.command == data["command"]
    x, _, _, phi = read_plan_path(out)
    assert np.array_equal(x, data["path"]["x"]) and phi is None
    assert read_plan_stop(out) is None


@pytest.mark.parametrize(
    "change",
    [
        _set("extra", value={"anything": [1, None]}),  # the format does not declare its keys strict
        _set("path", "comment", value="keys beside the arrays are left alone"),
        _drop("iterates"),
        _drop("verdict"),
        _drop("message"),
        _set("verdict", "max_overhang_exit", value=None),  # judge_report false
        _set("command", value=None),
        _set("stop", value=None),
        _set("path", "x", 0, value=0),  # an integer is a number
        _set("iterations", value="unread"),  # not read by verify or report: not checked
        _set("path", "s", 1, value=-5.0),  # a searched path's stations are projections: they may step back
    ],
    ids=["unknown key", "unknown path key", "no iterates", "no verdict", "no message",
         "null figure", "null command", "null stop", "integer", "unread key", "station back"],
)  # fmt: skip
def test_lenient_where_the_format_is(plan: Plan, change: Callable[[Plan], None]) -> None:
    change(plan)
    assert len(check_plan(plan, "p.json").path) > 2


@pytest.mark.parametrize("status", ["infeasible", "not_converged"])
def test_a_plan_without_a_path_is_valid_when_its_status_says_so(
    plan: Plan, tmp_path: Path, status: str
) -> None:
    plan.update(status=status, verdict=None)
    plan.pop("iterates", None)
    for k in plan["path"]:
        plan["path"][k] = []
    f = write(tmp_path, plan, "pathless.json")
    p = read_plan(f)
    assert p.status.value == status and len(p.path) == 0 and p.verdict is None
    with pytest.raises(InputFileError, match=f"path: empty .*its status is '{status}'"):
        read_plan_path(f)  # nothing to verify


def test_the_report_checks_a_plan_given_as_a_dict() -> None:
    import busplan
    from busplan.viz.report import report_html

    pytest.importorskip("bokeh")
    sc = busplan.load_scenario(EXAMPLES / "tight_passage.toml")
    plan = {
        "format": "busplan-plan/1", "scenario": sc.name, "status": "infeasible", "message": "no path",
        "verdict": "safe",
        "path": {k: [] for k in ("s", "x", "y", "heading", "curvature", "lateral_offset", "heading_error")},
    }  # fmt: skip
    with pytest.raises(InputFileError, match=r"verdict: expected an object or null, got a string"):
        report_html(sc, plan)


# ------------------------------------------------------------------------------------------ CLI
CLI_IDS = {
    "x null",
    "y huge",
    "x big integer",
    "status unknown",
    "one pose",
    "poses identical",
    "verdict string",
}
REPORT_IDS = {
    "verdict string",
    "verdict list",
    "iterates string",
    "iterate x null",
    "x big integer",
    "status unknown",
}
CLI_CASES = [("verify", *m) for m in MALFORMED if m[0] in CLI_IDS]
CLI_CASES += [("report", *m) for m in MALFORMED if m[0] in REPORT_IDS]


@pytest.mark.parametrize(
    ("command", "change", "field", "words"),
    [(c, *m[1:]) for c, *m in CLI_CASES],
    ids=[f"{c}-{m[0]}" for c, *m in CLI_CASES],
)
def test_verify_and_report_refuse_a_malformed_plan_with_exit_2(
    made: tuple[Path, Path, Plan],
    tmp_path: Path,
    command: str,
    change: Callable[[Plan], None],
    field: str,
    words: str,
) -> None:
    scenario, _, data = made
    spoiled = copy.deepcopy(data)
    change(spoiled)
    bad = write(tmp_path, spoiled)
    html = tmp_path / "r.html"
    r = busplan(command, scenario, bad, *(["-o", html] if command == "report" else []))
    assert r.returncode == 2, r.stdout + r.stderr
    assert f"{bad}: {field}: " in r.stderr and words in r.stderr and "Traceback" not in r.stderr
    assert r.stdout == "" and not html.exists()


def test_verify_and_report_still_take_the_valid_plan(made: tuple[Path, Path, Plan], tmp_path: Path) -> None:
    scenario, out, _ = made
    r = busplan("verify", scenario, out)
    assert r.returncode == 0 and "safe" in r.stdout, r.stderr
    html = tmp_path / "r.html"
    r = busplan("report", scenario, out, "-o", html)
    assert r.returncode == 0 and html.stat().st_size > 100_000, r.stderr
