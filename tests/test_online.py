"""OnlinePlanner: warm starts continue the previous plan exactly, deviations reset, failures fall back
to the previous plan or to a stop plan, and every safety claim is confirmed by the Cartesian judge."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from shapely.geometry import box

import busplan
from busplan.core.geometry import ReferencePath
from busplan.core.model import Rollout
from busplan.core.vehicle import Bus
from busplan.planning.online import OnlinePlanner, OnlineSettings, ReplanAction
from busplan.planning.plan import Diagnosis, Plan, PlanStatus, Timing
from busplan.planning.planner import plan as real_plan
from busplan.planning.settings import PlannerSettings
from busplan.world.scenario import Label, Region, Scenario, StartState


def straight(obstacles: tuple[Region, ...] = (), length: float = 60.0) -> Scenario:
    ref = ReferencePath.from_points(np.c_[np.linspace(0, length, 31), np.zeros(31)])
    regions = (
        Region(Label.DRIVABLE, box(-10, -2.5, length + 15, 2.5), "lane"),
        Region(Label.SWEEPABLE, box(-10, -3.5, length + 15, -2.5), "curb"),
        *obstacles,
    )
    return Scenario("straight", Bus(), ref, regions, StartState())


def pose_at(path: Rollout, i: int) -> tuple[float, float, float]:
    return float(path.x[i]), float(path.y[i]), float(path.heading[i])


def failing(*args: Any, **kwargs: Any) -> Plan:
    """A planner that never finds a path (what a timeout or an infeasible QP returns)."""
    scenario = args[0]
    return Plan(
        status=PlanStatus.INFEASIBLE,
        message="forced failure",
        scenario=scenario.name,
        bus=scenario.bus,
        path=None,
        verdict=None,
        iterations=(),
        timing=Timing(),
        diagnosis=(Diagnosis("unknown", 0.0, 0.0, "forced failure"),),
    )


def judge_safe(scenario: Scenario, path: Rollout, end: int) -> bool:
    return busplan.verify(
        scenario, path.x[:end], path.y[:end], path.heading[:end], check_kinematics=False
    ).safe


def test_warm_replan_starts_on_the_previous_plan_and_holds_its_first_curvatures() -> None:
    sc = busplan.load_scenario("examples/right_turn.toml")
    op = OnlinePlanner(sc, online=OnlineSettings(fixed_steps=3))
    first = op.replan(sc.start_pose(), 0.0)
    assert first is not None and first.path is not None and op.last is not None and not op.last.warm
    p0 = first.path
    i = 20  # the bus drove 10 m exactly along the plan
    second = op.replan(pose_at(p0, i), float(p0.curvature[i]))
    rec = op.last
    assert rec is not None and rec.warm and rec.action is ReplanAction.NEW_PLAN
    assert second is not None and second.solved and second.path is not None
    p1 = second.path
    assert p1.s[0] == pytest.approx(p0.s[i])
    # held curvatures, and hence the same poses for the first k stations (exact arcs)
    np.testing.assert_allclose(p1.curvature[:3], p0.curvature[i : i + 3], atol=1e-12)
    np.testing.assert_allclose(p1.x[:4], p0.x[i : i + 4], atol=1e-9)
    np.testing.assert_allclose(p1.y[:4], p0.y[i : i + 4], atol=1e-9)
    # the window reaches the horizon ahead of the rear axle, or the end of the route
    assert p1.s[-1] >= min(p0.s[i] + 60.0, op.route_end - op.settings.step) - 1e-6


def test_replans_leave_out_the_report_figures_unless_asked() -> None:
    """Replans judge safety only (OnlineSettings.judge_report = False): the verdict's report figures
    are None and the same plan judged in full is safe with the same clearance; asked for, they are
    measured."""
    sc = busplan.load_scenario("examples/right_turn.toml")
    p = OnlinePlanner(sc).replan(sc.start_pose(), 0.0)
    assert p is not None and p.solved and p.verdict is not None and p.path is not None
    assert p.verdict.max_overhang_exit is None and p.verdict.swept_area_outside_drivable is None
    cfg = OnlinePlanner(sc).settings
    full = busplan.verify(
        sc, p.path.x, p.path.y, p.path.heading, spacing=cfg.judge_spacing, sweepable_is_obstacle=False
    )
    assert full.safe and full.min_clearance == pytest.approx(p.verdict.min_clearance, abs=1e-9)
    q = OnlinePlanner(sc, online=OnlineSettings(judge_report=True)).replan(sc.start_pose(), 0.0)
    assert q is not None and q.verdict is not None and q.verdict.max_overhang_exit is not None


def test_plans_keep_the_margins_for_tracking() -> None:
    """Plans use 90 % of the steering limits and keep the tracking margin from obstacles."""
    sc = busplan.load_scenario("examples/tight_passage.toml")
    op = OnlinePlanner(sc, online=OnlineSettings(tracking_margin=0.04, limit_margin=0.9))
    p = op.replan(sc.start_pose(), 0.0)
    assert p is not None and p.path is not None and p.verdict is not None
    v = busplan.verify(sc, p.path.x, p.path.y, p.path.heading)
    assert v.safe and v.min_clearance >= 0.04 + PlannerSettings().clearance_margin - 2e-3
    assert v.max_curvature_rate <= 0.9 * sc.bus.max_curvature_rate + 1e-6


def test_a_bus_off_the_plan_resets_to_a_cold_start_from_its_measured_pose() -> None:
    sc = straight()
    op = OnlinePlanner(sc)
    p0 = op.replan(sc.start_pose(), 0.0)
    assert p0 is not None and p0.path is not None
    x, y, h = pose_at(p0.path, 10)
    p1 = op.replan((x, y + 0.5, h), 0.0)
    rec = op.last
    assert rec is not None and not rec.warm and "deviates" in rec.reason
    assert p1 is not None and p1.path is not None
    assert p1.path.e_y[0] == pytest.approx(y + 0.5, abs=1e-6)  # starts where the bus is


def test_a_failed_replan_keeps_the_previous_plan_while_it_is_safe_then_resets() -> None:
    sc = straight()
    calls: list[dict[str, Any]] = []

    def sometimes_failing(*args: Any, **kwargs: Any) -> Plan:
        calls.append(kwargs)
        return failing(*args, **kwargs) if len(calls) in (2, 3) else real_plan(*args, **kwargs)

    op = OnlinePlanner(sc, planner=sometimes_failing)
    p0 = op.replan(sc.start_pose(), 0.0)
    assert p0 is not None and p0.path is not None
    kept = op.replan(pose_at(p0.path, 4), float(p0.path.curvature[4]))
    rec = op.last
    assert (
        rec is not None and rec.action is ReplanAction.KEEP_PREVIOUS and rec.status is PlanStatus.INFEASIBLE
    )
    assert kept is p0 and "keeping the previous plan" in rec.message
    # the warm attempt failed and was retried at once without the held prefix: two calls
    assert len(calls) == 3 and len(calls[1]["fixed_curvature"]) == 3
    assert len(calls[2]["fixed_curvature"]) == 1 and calls[2]["initial_curvature"] is not None
    after = op.replan(pose_at(p0.path, 6), float(p0.path.curvature[6]))
    rec = op.last
    assert rec is not None and not rec.warm and rec.reason == "the last replan failed"
    assert after is not None and after is not p0 and after.solved


def test_an_obstacle_appearing_ahead_gives_a_stop_plan_at_the_last_safe_station() -> None:
    sc = straight()
    op = OnlinePlanner(sc)
    p0 = op.replan(sc.start_pose(), 0.0)
    assert p0 is not None and p0.path is not None
    wall = Region(Label.OBSTACLE, box(40.0, -4.0, 41.0, 4.0), "fallen tree")
    blocked = dataclasses.replace(sc, regions=(*sc.regions, wall))
    op.update_scenario(blocked)
    stop = op.replan(pose_at(p0.path, 4), float(p0.path.curvature[4]))
    rec = op.last
    assert rec is not None and rec.action is ReplanAction.STOP and "stopping there" in rec.message
    assert stop is not None and stop.path is not None
    end = len(stop.path.s)
    # the judge, in the new scene: the stop plan is clear, one more station of the old plan is not
    assert judge_safe(blocked, stop.path, end)
    assert not judge_safe(blocked, p0.path, end + 1)
    assert stop.path.x[-1] + sc.bus.front < 40.0


def test_without_any_plan_the_bus_is_told_to_stay() -> None:
    sc = straight()
    op = OnlinePlanner(sc, planner=failing)
    assert op.replan(sc.start_pose(), 0.0) is None
    rec = op.last
    assert rec is not None and rec.action is ReplanAction.STOP and "no previous plan" in rec.message


def test_settings_and_scene_updates_are_validated() -> None:
    with pytest.raises(busplan.SettingsError, match="horizon"):
        OnlineSettings(horizon=-1.0)
    with pytest.raises(busplan.SettingsError, match="limit_margin"):
        OnlineSettings(limit_margin=1.5)
    with pytest.raises(busplan.SettingsError, match="fixed_steps"):
        OnlineSettings(fixed_steps=0)
    with pytest.raises(busplan.SettingsError, match="judge_report"):
        OnlineSettings(judge_report="no")  # type: ignore[arg-type]
    with pytest.raises(busplan.SettingsError, match="judge_report"):
        PlannerSettings(judge_report=1)  # type: ignore[arg-type]
    op = OnlinePlanner(straight())
    with pytest.raises(busplan.ScenarioError, match="reference"):
        op.update_scenario(straight(length=70.0))


@pytest.mark.parametrize("name", ["sqp_convergence", "right_turn"])
def test_a_warm_replan_converges_in_one_or_two_iterations(name: str) -> None:
    """Along a drive, every warm replan (previous curvature, active set, trust radius and bound
    anchors carried over) converges in ≤ 2 SQP iterations, is solved, keeps the held prefix, and is
    confirmed by the judge. (Both examples made warm plans replay the SQP's oscillation before: 5
    iterations each; cold plans of the same windows take 3–7.)"""
    from busplan.tools.simulate import SimSettings, drive

    sc = busplan.load_scenario(f"examples/{name}.toml")
    calls: list[tuple[dict[str, Any], Plan]] = []

    def spy(*args: Any, **kwargs: Any) -> Plan:
        p = real_plan(*args, **kwargs)
        calls.append((kwargs, p))
        return p

    drive(sc, sim=dataclasses.replace(SimSettings(), replan_spacing=2.0), planner=spy)
    warm = [(k, p) for k, p in calls if k.get("warm_start") is not None]
    assert len(warm) >= 8
    for kwargs, p in warm:
        assert p.solved and len(p.iterations) <= 2, (kwargs["s_start"], p.message)
        assert p.verified and p.verdict is not None and p.verdict.safe and p.path is not None
        held = np.asarray(kwargs["fixed_curvature"])
        np.testing.assert_allclose(p.path.curvature[: len(held)], held, atol=1e-9)
