"""`busplan plan` and `busplan verify`: exit codes, files, and messages (the CLI contract)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def busplan(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "busplan.cli", *map(str, args)], capture_output=True, text=True, timeout=600
    )


@pytest.fixture(scope="module")
def solved_plan(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("plan")
    scenario = d / "straight.toml"
    shutil.copy(EXAMPLES / "straight_stopped_vehicle.toml", scenario)
    out = d / "plan.json"
    r = busplan("plan", scenario, "-o", out, "--plot", d / "plan.png")
    assert r.returncode == 0, r.stderr
    assert "solved" in r.stdout and (d / "plan.png").stat().st_size > 10_000
    return scenario, out


def test_plan_then_verify_round_trip(solved_plan: tuple[Path, Path]) -> None:
    scenario, out = solved_plan
    data = json.loads(out.read_text())
    assert data["format"] == "busplan-plan/1" and data["status"] == "solved"
    r = busplan("verify", scenario, out)
    assert r.returncode == 0, r.stderr
    assert "safe" in r.stdout


def test_verify_reports_an_unsafe_plan_with_exit_1(solved_plan: tuple[Path, Path], tmp_path: Path) -> None:
    scenario, out = solved_plan
    data = json.loads(out.read_text())
    data["path"]["y"] = [y - 1.2 for y in data["path"]["y"]]  # drive into the stopped vehicle
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    r = busplan("verify", scenario, bad)
    assert r.returncode == 1
    assert "UNSAFE" in r.stdout and "penetrat" in r.stdout


def test_infeasible_plan_exits_1_and_still_writes_the_file(tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    r = busplan("plan", EXAMPLES / "tight_passage.toml", "-o", out, "--set", "sweepable_is_obstacle=true")
    assert r.returncode == 1, r.stderr
    data = json.loads(out.read_text())
    assert data["status"] == "infeasible" and data["diagnosis"]
    assert "s =" in data["message"]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("--set", "stepp=0.5"), "unknown planner setting 'stepp'"),
        (("--set", "step=fast"), "expects a float"),
        (("--set", "step"), "KEY=VALUE"),
        (("--set", "step=-1"), "step must be a positive number"),
    ],
)
def test_bad_settings_exit_2_without_traceback(args: tuple[str, ...], needle: str, tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    r = busplan("plan", EXAMPLES / "straight_stopped_vehicle.toml", "-o", out, *args)
    assert r.returncode == 2
    assert needle in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


def test_plan_never_overwrites_its_input(tmp_path: Path) -> None:
    scenario = tmp_path / "s.toml"
    shutil.copy(EXAMPLES / "straight_stopped_vehicle.toml", scenario)
    before = scenario.read_bytes()
    r = busplan("plan", scenario, "-o", scenario)
    assert r.returncode == 2 and "refusing to overwrite" in r.stderr
    assert scenario.read_bytes() == before


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        ("{", "invalid JSON"),
        ('{"format": "other"}', "format"),
        ('{"format": "busplan-plan/1", "path": {"x": [0, 1], "y": [0], "heading": [0, 0]}}', "lengths"),
        ('{"format": "busplan-plan/1", "path": {"x": ["a"], "y": [0], "heading": [0]}}', "path.x"),
        ('{"format": "busplan-plan/1", "path": {"x": [NaN], "y": [0], "heading": [0]}}', "[0]: not a finite"),
    ],
)
def test_verify_rejects_malformed_plan_files_with_exit_2(content: str, needle: str, tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(content)
    r = busplan("verify", EXAMPLES / "straight_stopped_vehicle.toml", bad)
    assert r.returncode == 2
    assert needle in r.stderr and str(bad) in r.stderr and "Traceback" not in r.stderr


def test_verify_missing_plan_file_exits_2(tmp_path: Path) -> None:
    r = busplan("verify", EXAMPLES / "straight_stopped_vehicle.toml", tmp_path / "none.json")
    assert r.returncode == 2 and "no such file" in r.stderr
