"""Closed-loop driving: the simulated bus against closed forms, every bundled example driven to the end
and the *driven* path confirmed by the Cartesian judge, noise, forced failures, a blocked road, the
drive log and the ``busplan drive`` command."""

from __future__ import annotations

import dataclasses
import json
import math
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import typer
from PIL import Image
from shapely.geometry import box
from typer.testing import CliRunner

import busplan
from busplan.cli.drive import register
from busplan.core.model import Rollout
from busplan.planning.online import ReplanAction
from busplan.planning.plan import Diagnosis, Plan, PlanStatus, Timing
from busplan.planning.planner import plan as real_plan
from busplan.tools.simulate import (
    BusState,
    DriveResult,
    DriveStatus,
    PlanTrack,
    RearWheelFeedback,
    SimSettings,
    drive,
    step_bus,
)
from busplan.world.scenario import Label, Region, Scenario

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
EXAMPLE_FILES = sorted(EXAMPLES.glob("*.toml"))
STRAIGHT = EXAMPLES / "straight_stopped_vehicle.toml"


@cache
def driven(name: str, spacing: float, noise: float = 0.0) -> DriveResult:
    sim = SimSettings(replan_spacing=spacing, noise_position=noise, noise_heading=noise / 10, seed=7)
    return drive(busplan.load_scenario(EXAMPLES / name), sim=sim)


def assert_judged_and_logged(sc: Scenario, r: DriveResult) -> None:
    """The verdict is the judge's on the driven poses, which are ≤ 0.5 m apart."""
    d = r.driven
    again = busplan.verify(sc, d.x, d.y, d.heading)
    assert again.safe == r.verdict.safe and again.penetration == pytest.approx(r.verdict.penetration)
    assert np.all(np.hypot(np.diff(d.x), np.diff(d.y)) <= 0.5 + 1e-9)
    assert len(d.s) == len(d.x) == len(d.curvature) == len(r.tracking_error)


# ---------------------------------------------------------------------- the simulated bus
def test_constant_curvature_drives_an_exact_circle() -> None:
    """With no lag the bus stays on the circle of radius 1/κ through its start (closed form)."""
    k = 0.1
    s = BusState(0.0, 0.0, 0.0, k)
    for _ in range(400):
        s = step_bus(s, k, 0.05, 5.0, lag=0.0, rate=1.0, limit=0.2)
    assert math.hypot(s.x, s.y - 1 / k) == pytest.approx(1 / k, abs=1e-9)
    assert s.heading == pytest.approx(k * 20.0, abs=1e-12)


def test_steering_lag_is_first_order_and_the_rate_limit_holds() -> None:
    s = BusState(0.0, 0.0, 0.0, 0.0)
    v, tau, ds = 5.0, 0.2, 0.05
    for _ in range(20):  # 1 m = one time constant at 5 m/s
        s = step_bus(s, 0.01, ds, v, lag=tau, rate=1.0, limit=0.2)
    assert s.curvature == pytest.approx(0.01 * (1 - math.exp(-1.0)), rel=1e-12)
    s = BusState(0.0, 0.0, 0.0, 0.0)
    ks = []
    for _ in range(40):
        s = step_bus(s, 0.18, ds, v, lag=tau, rate=0.05, limit=0.1)
        ks.append(s.curvature)
    assert np.max(np.diff(np.r_[0.0, ks])) <= 0.05 * ds + 1e-15
    assert max(ks) == pytest.approx(0.1)


@pytest.mark.parametrize("k", [0.0, 0.05, -0.08])
def test_rear_wheel_feedback_brings_an_offset_bus_onto_a_circular_plan(k: float) -> None:
    """A plan along a circle of curvature k (a straight line for 0): a bus starting 0.3 m off it
    ends on the circle (closed form) and on its heading, with the steering at k."""
    sigma = np.arange(0.0, 60.01, 0.5)
    th = k * sigma
    x = sigma * np.sinc(th / 2 / np.pi) * np.cos(th / 2)  # chord of the arc from the origin
    y = sigma * np.sinc(th / 2 / np.pi) * np.sin(th / 2)
    circle = Rollout(sigma, 0 * sigma, 0 * sigma, x, y, th, np.full_like(sigma, k), sigma)
    track, ctl = PlanTrack(circle), RearWheelFeedback(1 / 16, 0.5, 0.18)
    s = BusState(0.0, -0.3, 0.0, k)
    for _ in range(800):  # 40 m
        cmd, _ = ctl.command(track, (s.x, s.y, s.heading), lag_distance=1.0, preview=0.0)
        s = step_bus(s, cmd, 0.05, 5.0, lag=0.2, rate=0.05, limit=0.18)
    if k == 0.0:
        off, along = s.y, s.x
    else:
        off, along = 1 / k - math.copysign(math.hypot(s.x, s.y - 1 / k), k), 0.0
    assert abs(off) < 2e-3 and s.curvature == pytest.approx(k, abs=2e-4)
    foot = track.locate(s.x, s.y)
    assert abs(foot.offset - off) < 1e-9 and abs(s.heading - foot.heading) < 1e-3
    if k == 0.0:
        assert foot.sigma == pytest.approx(along)


# ---------------------------------------------------------------------- closed loop
@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=[p.stem for p in EXAMPLE_FILES])
def test_every_bundled_example_is_driven_to_the_end_and_the_driven_path_is_safe(path: Path) -> None:
    r = driven(path.name, 1.5)
    sc = busplan.load_scenario(path)
    assert r.status is DriveStatus.COMPLETED, r.message
    assert r.verdict.safe, r.verdict.problems
    assert r.max_lateral_error < 0.1
    route_end = sc.reference.length - sc.bus.front
    assert r.driven.s[-1] >= route_end - 0.5 - 0.01  # the last station of the planner's grid
    assert_judged_and_logged(sc, r)


def test_replanning_every_half_metre_tracks_within_a_centimetre() -> None:
    r = driven("u_road.toml", 0.5)
    assert r.safe, r.message
    assert r.max_lateral_error < 0.01 and len(r.replans) > 140
    assert sum(e.record.warm for e in r.replans) >= len(r.replans) - 2
    assert all(b.t_s >= a.t_s for a, b in zip(r.replans, r.replans[1:], strict=False))


def test_with_5_cm_pose_noise_the_run_completes_safely_or_stops_with_a_reason() -> None:
    r = driven("tight_passage.toml", 1.0, noise=0.05)
    assert r.status is not DriveStatus.COLLIDED, r.message
    if r.status is DriveStatus.COMPLETED:
        assert r.verdict.safe, r.verdict.problems
    else:
        assert "stopped" in r.message and ("infeasible" in r.message or "unsafe" in r.message)
    assert_judged_and_logged(busplan.load_scenario(EXAMPLES / "tight_passage.toml"), r)


def test_a_forced_planner_failure_falls_back_to_the_previous_plan() -> None:
    def failing_between_20_and_30_m(*args: Any, **kwargs: Any) -> Plan:
        if 20.0 <= kwargs.get("s_start", 0.0) < 30.0:
            scenario = args[0]
            return Plan(
                PlanStatus.NOT_CONVERGED,
                "forced failure",
                scenario.name,
                scenario.bus,
                None,
                None,
                (),
                Timing(),
                (Diagnosis("unknown", 0.0, 0.0, "forced"),),
            )
        return real_plan(*args, **kwargs)

    sc = busplan.load_scenario(STRAIGHT)
    r = drive(sc, sim=SimSettings(replan_spacing=1.0), planner=failing_between_20_and_30_m)
    kept = [e for e in r.replans if e.record.action is ReplanAction.KEEP_PREVIOUS]
    assert len(kept) >= 9 and all(e.record.status is PlanStatus.NOT_CONVERGED for e in kept)
    assert r.safe, r.message  # the previous plan (60 m long) carried the bus through
    after = [e for e in r.replans if e.record.s >= 30.0]
    assert not after[0].record.warm and after[0].record.action is ReplanAction.NEW_PLAN
    assert after[3].record.warm


def test_an_obstacle_appearing_on_the_road_makes_the_bus_stop_before_it() -> None:
    sc = busplan.load_scenario(STRAIGHT)
    wall = Region(Label.OBSTACLE, box(55.0, -6.0, 56.0, 8.0), "fallen tree")
    blocked = dataclasses.replace(sc, regions=(*sc.regions, wall))
    r = drive(sc, sim=SimSettings(replan_spacing=1.0), events=[(10.0, blocked)])
    assert r.status is DriveStatus.STOPPED and not r.safe
    assert "infeasible" in r.message and "stopping there" in r.message
    assert r.verdict.safe  # judged in the scene with the obstacle: no contact
    front = r.driven.x[-1] + sc.bus.front * math.cos(r.driven.heading[-1])
    assert 50.0 < front < 55.0
    assert any(e.record.action is ReplanAction.STOP for e in r.replans)


def test_the_drive_log_has_exactly_the_documented_keys() -> None:
    r = driven("straight_stopped_vehicle.toml", 1.5)
    log = json.loads(json.dumps(r.to_dict(), allow_nan=False))
    assert list(log) == ["format", "status", "message", "driven", "replans", "tracking", "verdict"]
    assert log["format"] == "busplan-drive/1" and log["status"] == "completed"
    assert list(log["driven"]) == ["s", "x", "y", "heading", "curvature"]
    assert len({len(v) for v in log["driven"].values()}) == 1
    assert set(log["replans"][0]) == {"t_s", "s", "status", "warm", "time_s"}
    assert set(log["tracking"]) == {"max_lateral_error", "rms_lateral_error"}
    assert log["verdict"]["safe"] is True and log["verdict"]["problems"] == []


def test_simulation_settings_are_validated() -> None:
    with pytest.raises(busplan.SettingsError, match="log_spacing"):
        SimSettings(log_spacing=0.8)
    with pytest.raises(busplan.SettingsError, match="speed"):
        SimSettings(speed=0.0)
    with pytest.raises(busplan.SettingsError, match="noise_position"):
        SimSettings(noise_position=-0.1)


# ---------------------------------------------------------------------- the command
def cli() -> typer.Typer:
    app = typer.Typer(add_completion=False)

    @app.callback()
    def _root() -> None:
        """busplan"""

    register(app)
    return app


def test_drive_command_writes_the_log_and_the_animation(tmp_path: Path) -> None:
    log, gif = tmp_path / "log.json", tmp_path / "drive.gif"
    r = CliRunner().invoke(
        cli(), ["drive", str(STRAIGHT), "-o", str(log), "--animate", str(gif), "--replan-every", "2"]
    )
    assert r.exit_code == 0, r.output
    assert "completed" in r.stdout and "replans" in r.stderr  # progress goes to stderr
    data = json.loads(log.read_text())
    assert data["status"] == "completed" and data["verdict"]["safe"]
    with Image.open(gif) as im:
        assert im.format == "GIF" and getattr(im, "n_frames", 1) > 20
    assert not list(tmp_path.glob(".*.tmp")) and not list(tmp_path.glob(".drive.*"))


def test_drive_command_exit_codes(tmp_path: Path) -> None:
    blocked = tmp_path / "blocked.toml"
    blocked.write_text(
        STRAIGHT.read_text()
        + '\n[[regions]]\nlabel = "obstacle"\nname = "wall"\n'
        + "polygon = [[30, -6], [31, -6], [31, 8], [30, 8]]\n"
    )
    log = tmp_path / "log.json"
    r = CliRunner().invoke(cli(), ["drive", str(blocked), "-o", str(log), "-q"])
    assert r.exit_code == 1, r.output
    data = json.loads(log.read_text())
    assert data["status"] == "stopped" and "no previous plan" in data["message"]
    r = CliRunner().invoke(cli(), ["drive", str(tmp_path / "missing.toml")])
    assert r.exit_code == 2 and "error:" in r.stderr
    r = CliRunner().invoke(cli(), ["drive", str(STRAIGHT), "--animate", str(tmp_path / "a.png")])
    assert r.exit_code == 2 and ".gif" in r.stderr
    r = CliRunner().invoke(cli(), ["drive", str(STRAIGHT), "--speed", "-1"])
    assert r.exit_code == 2 and "speed" in r.stderr
