"""The SQP planner end to end: every claim is checked by the independent Cartesian judge
(busplan.verify) or by exact geometry, never by the planner's own constraint values."""

from __future__ import annotations

import dataclasses
import gc
import json
import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import box

import busplan
from busplan import PlannerSettings, PlanStatus
from busplan.core.geometry import ReferencePath
from busplan.core.vehicle import Bus
from busplan.planning import planner
from busplan.world.scenario import Label, Region, Scenario, StartState

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
EXAMPLE_FILES = sorted(EXAMPLES.glob("*.toml"))


@cache
def planned(name: str, **kw: object) -> busplan.Plan:
    return busplan.plan(busplan.load_scenario(EXAMPLES / name), PlannerSettings(**kw) if kw else None)  # type: ignore[arg-type]


def straight_scenario(
    obstacles: tuple[Region, ...] = (), start: StartState | None = None, length: float = 60.0
) -> Scenario:
    ref = ReferencePath.from_points(np.c_[np.linspace(0, length, 31), np.zeros(31)])
    regions = (
        Region(Label.DRIVABLE, box(-10, -2.0, length + 15, 2.0), "lane"),
        Region(Label.SWEEPABLE, box(-10, -3.0, length + 15, -2.0), "curb"),
        *obstacles,
    )
    return Scenario("straight", Bus(), ref, regions, start or StartState())


def assert_limits_hold(plan: busplan.Plan) -> None:
    """|u| ≤ u_max, and |Δu| ≤ u'_max times the bus's own travel between interval middles."""
    p, bus = plan.path, plan.bus
    assert p is not None
    u = p.curvature[:-1]
    assert np.abs(u).max() <= bus.max_curvature + 1e-9
    seg = np.diff(p.distance)
    travel = 0.5 * (seg[:-1] + seg[1:])
    assert np.all(np.abs(np.diff(u)) <= bus.max_curvature_rate * travel + 1e-9)


@pytest.mark.parametrize("model", ["projection", "exact", "arc-circle"])
@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=[p.stem for p in EXAMPLE_FILES])
def test_every_bundled_example_is_solved_and_confirmed_by_the_judge(path: Path, model: str) -> None:
    """With the default partials, the fixed-station ones and the paper's arc-circle."""
    plan = planned(path.name, body_model=model)
    assert plan.status is PlanStatus.SOLVED, plan.message
    scenario = busplan.load_scenario(path)
    verdict = busplan.verify(scenario, plan.path.x, plan.path.y, plan.path.heading, spacing=0.05)
    assert verdict.safe, verdict.problems
    assert verdict.penetration <= 1e-3 and verdict.wheel_exit <= 1e-3
    assert_limits_hold(plan)
    # the front bumper reaches the end of the reference
    assert plan.path.s[-1] + plan.bus.front == pytest.approx(scenario.reference.length, abs=0.5)


def test_start_state_and_start_curvature_are_honoured() -> None:
    start = StartState(lateral_offset=0.4, heading_error=-0.03, curvature=0.01)
    plan = busplan.plan(straight_scenario(start=start))
    assert plan.status is PlanStatus.SOLVED, plan.message
    assert plan.path.e_y[0] == pytest.approx(0.4, abs=1e-9)
    assert plan.path.e_psi[0] == pytest.approx(-0.03, abs=1e-9)
    assert plan.path.curvature[0] == pytest.approx(0.01, abs=1e-9)
    assert_limits_hold(plan)


def test_the_returned_path_is_the_rolled_out_model_and_lies_on_the_station_normals() -> None:
    plan = planned("s_bend.toml")
    sc = busplan.load_scenario(EXAMPLES / "s_bend.toml")
    s_back, e_back = sc.reference.to_road(np.c_[plan.path.x, plan.path.y], plan.path.s)
    np.testing.assert_allclose(s_back, plan.path.s, atol=1e-7)
    np.testing.assert_allclose(e_back, plan.path.e_y, atol=1e-7)
    # headings are consistent with driving arcs of the stated curvature between stations
    v = busplan.verify(sc, plan.path.x, plan.path.y, plan.path.heading)
    assert v.max_heading_mismatch < 1e-6


def test_binary_labelling_makes_the_tight_passage_infeasible_with_a_diagnosis() -> None:
    three = planned("tight_passage.toml")
    assert three.status is PlanStatus.SOLVED, three.message
    assert three.verdict.max_overhang_exit > 0.1  # it needs the curb
    binary = planned("tight_passage.toml", sweepable_is_obstacle=True)
    assert binary.status is PlanStatus.INFEASIBLE, binary.message
    assert binary.diagnosis and binary.diagnosis[0].kind in ("body", "wheelbase")
    assert "s =" in binary.message
    sc = busplan.load_scenario(EXAMPLES / "tight_passage.toml")
    car = next(r for r in sc.regions if r.label is Label.OBSTACLE)
    s_car, _ = sc.reference.to_road(np.asarray(car.polygon.exterior.coords))
    d = binary.diagnosis[0]
    assert d.s_from <= s_car.max() + 12 and d.s_to >= s_car.min() - 12  # it names the right place


@pytest.mark.parametrize("name", ["tight_passage.toml", "turn.toml"])
def test_finite_difference_partials_converge_to_the_same_path(name: str) -> None:
    """The paper's arc-circle, the fixed-station closed form and finite differences of the exact T
    linearise the same exact constant term, so they converge to the same path (2 cm); the default
    partials (the projection's gradient) to a path within 2 cm of it."""
    arc = planned(name, body_model="arc-circle")
    fd = planned(name, body_model="finite-difference")
    exact = planned(name, body_model="exact")
    default = planned(name)
    for p in (arc, fd, exact, default):
        assert p.status is PlanStatus.SOLVED, p.message
    assert np.abs(arc.path.e_y - fd.path.e_y).max() < 0.02
    assert np.abs(exact.path.e_y - fd.path.e_y).max() < 0.02
    assert np.abs(default.path.e_y - exact.path.e_y).max() < 0.02


def test_an_infeasible_first_qp_falls_back_to_the_fixed_station_partials(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Fuzz case 1433 (seed 1): from the first guess, the projection's rows make the QP infeasible
    and the fixed-station line's do not. The SQP goes on with the latter, as the model "exact" would,
    and the plan is solved and judged safe; without the fallback it would be refused."""
    from busplan.planning.prepare import Problem
    from busplan.tools.fuzz import generate_case

    sc = generate_case(1, 1433).scenario
    cfg = planner.resolve_settings(sc, None)
    p = busplan.plan(sc, cfg)
    assert p.status is PlanStatus.SOLVED and p.verified, p.message
    exact = busplan.plan(sc, dataclasses.replace(cfg, body_model="exact"))
    changes = [it.max_change_lateral for it in p.iterations]
    assert changes == [it.max_change_lateral for it in exact.iterations]
    monkeypatch.setattr(Problem, "line_fallback", property(lambda self: False))
    refused = busplan.plan(sc, cfg)
    assert refused.status is PlanStatus.INFEASIBLE
    assert refused.iterations[0].qp_status.infeasible


def test_a_gap_narrower_than_the_bus_is_infeasible_never_solved() -> None:
    gate = (
        Region(Label.OBSTACLE, box(30, -5, 32, -1.2), "gate right"),
        Region(Label.OBSTACLE, box(30, 1.2, 32, 5), "gate left"),  # 2.4 m gap, bus 2.54 m
    )
    plan = busplan.plan(straight_scenario(gate))
    assert plan.status is PlanStatus.INFEASIBLE, plan.message
    assert plan.diagnosis[0].kind == "body"
    assert plan.diagnosis[0].s_to >= 25.0 and plan.diagnosis[0].s_from <= 35.0


def test_an_infeasibility_without_a_holding_certificate_ends_not_converged_in_bounded_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A QP the active-set method finds infeasible on both attempts, with rays that do not prove it
    (here: every ray rejected), goes to OSQP with a budget of UNPROVEN_OSQP_ITERATIONS and without
    the usual continuation (its ADMM ran 7 s without deciding on such a QP): its answer when it
    decides, else the plan ends as not_converged with a message saying so."""
    from busplan.qp import problem as qp

    sc = straight_scenario(start=StartState(lateral_offset=0.9))  # the body starts 0.17 m in obstacle
    assert busplan.plan(sc).status is PlanStatus.INFEASIBLE  # proven, as it stands
    monkeypatch.setattr(qp, "_proves_infeasible", lambda *args: False)
    decided = busplan.plan(sc)  # OSQP decides it within the budget: infeasible, with a diagnosis
    assert decided.status is PlanStatus.INFEASIBLE and decided.diagnosis
    budgets: list[int | None] = []

    def undecided(self: qp.QPWorkspace, *args: object, budget: int | None = None) -> qp.QPResult:
        budgets.append(budget)
        zeros = np.zeros(self.structure.n_rows)
        return qp.QPResult(
            "maximum iterations reached", np.zeros(self.structure.n_var), zeros, 2000, 0.1, zeros
        )

    monkeypatch.setattr(qp.QPWorkspace, "_solve_osqp", undecided)
    p = busplan.plan(sc)
    assert budgets == [qp.UNPROVEN_OSQP_ITERATIONS]
    assert p.status is PlanStatus.NOT_CONVERGED and p.verdict is None
    assert "infeasible or feasible by a margin below rounding" in p.message
    assert p.iterations[-1].qp_status == qp.UNPROVEN


def test_a_gap_just_wider_than_the_bus_is_passed_with_the_judge_confirming() -> None:
    half = 1.27 + 0.03  # 3 cm each side
    gate = (
        Region(Label.OBSTACLE, box(30, -5, 32, -half + 0.3), "gate right"),
        Region(Label.OBSTACLE, box(30, half + 0.3, 32, 5), "gate left"),
    )
    plan = busplan.plan(straight_scenario(gate))
    assert plan.status is PlanStatus.SOLVED, plan.message
    assert 0.0 < plan.verdict.min_clearance < 0.04


def test_plan_file_has_the_documented_keys_and_only_finite_numbers(tmp_path: Path) -> None:
    plan = planned("straight_stopped_vehicle.toml")
    data = plan.to_dict()
    text = json.dumps(data, allow_nan=False)  # raises on NaN / inf
    back = json.loads(text)
    assert set(back) == {
        "format",
        "scenario",
        "status",
        "message",
        "vehicle",
        "path",
        "verdict",
        "iterations",
        "timing",
    } | ({"iterates"} if len(plan.iterates) > 1 else set())
    assert back["format"] == "busplan-plan/1"
    assert [len(it["x"]) for it in back.get("iterates", [])] == [len(it.x) for it in plan.iterates[:-1]]
    assert set(back["path"]) == {"s", "x", "y", "heading", "curvature", "lateral_offset", "heading_error"}
    n = len(back["path"]["s"])
    assert all(len(v) == n for v in back["path"].values())
    verdict_keys = {"safe", "penetration", "min_clearance", "wheel_exit", "max_overhang_exit"}
    assert set(back["verdict"]) == verdict_keys | {"swept_area_outside_drivable"}
    assert set(back["timing"]) == {"total_s", "geometry_s", "assembly_s", "solve_s"}
    assert all(math.isfinite(it["cost"]) for it in back["iterations"])


def test_settings_reject_bad_values_and_unknown_names() -> None:
    with pytest.raises(busplan.SettingsError, match="step"):
        PlannerSettings(step=0.0)
    with pytest.raises(busplan.SettingsError, match="body_model"):
        PlannerSettings(body_model="magic")
    with pytest.raises(busplan.SettingsError, match="unknown planner setting 'stepp'"):
        PlannerSettings().with_overrides({"stepp": "0.5"}, source="--set")
    assert PlannerSettings().with_overrides({"step": "0.25", "overhang_cost": "false"}).step == 0.25


@pytest.mark.parametrize("rho", [0.3, 0.6, 0.7, 0.9])
def test_the_stopping_test_allows_for_a_slow_contraction(rho: float) -> None:
    """For steps d_k = d₀ρᵏ in one direction the fixed point is Σ_(j>k) d_j away after step k (summed
    here term by term); the estimate the convergence test uses is that sum for ρ > 0.5, and the step
    itself for ρ ≤ 0.5 (at most one step of error) and without a rate (first step, ρ ≥ 0.95)."""
    from busplan.planning.sqp import remaining as _remaining

    steps = 0.1 * rho ** np.arange(400)
    k = 5
    rest = float(steps[k + 1 :].sum())
    estimate = _remaining(float(steps[k]), float(steps[k - 1]))
    if rho > 0.5:
        assert estimate == pytest.approx(rest, rel=1e-9)
    else:
        assert estimate == float(steps[k]) >= rest
    assert _remaining(0.01, None) == 0.01 and _remaining(0.01, 0.0101) == 0.01


@pytest.mark.parametrize("enabled", [True, False])
def test_a_planning_session_holds_the_collector_and_one_blas_thread_and_gives_them_back(
    enabled: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """plan() alone leaves the process's garbage collector as it is; inside planning_session() no
    cyclic collection can fall inside a plan (also in a nested session) and BLAS runs on one thread;
    afterwards both are as the caller left them."""
    from threadpoolctl import threadpool_info

    from busplan.planning import sqp
    from busplan.planning.session import planning_session

    seen: list[bool] = []
    run = sqp.run

    def spy(*args: object, **kw: object) -> busplan.Plan:
        seen.append(gc.isenabled())
        return run(*args, **kw)  # type: ignore[arg-type]

    def blas_threads() -> list[int]:
        return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]

    monkeypatch.setattr(sqp, "run", spy)
    sc = busplan.load_scenario(EXAMPLES / "tight_passage.toml")
    was, threads = gc.isenabled(), blas_threads()
    try:
        gc.enable() if enabled else gc.disable()
        assert busplan.plan(sc).status is PlanStatus.SOLVED
        with planning_session():
            assert blas_threads() == [1] * len(threads)
            with planning_session():
                assert busplan.plan(sc).status is PlanStatus.SOLVED
            assert not gc.isenabled()
        assert gc.isenabled() is enabled
        assert blas_threads() == threads
    finally:
        gc.enable() if was else gc.disable()
    assert seen == [enabled, False]


def test_warm_up_compiles_every_recorded_kernel_signature_without_planning(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """warm_up() compiles (or loads) each kernel for each of its recorded signatures directly: no
    plan is run, and afterwards every signature has a compiled version in its dispatcher."""
    from busplan.core.kernels import all_kernels, argument_types

    calls: list[object] = []
    monkeypatch.setattr(planner, "plan", lambda *a, **k: calls.append(a))
    report = busplan.warm_up()
    kernels = all_kernels()
    assert calls == []
    assert report.versions == sum(len(k.signatures) for k in kernels) > 20
    for k in kernels:
        for sig in k.signatures:
            assert argument_types(sig) in k.dispatcher.overloads, (k, sig)
