"""The articulated bus: its model against Cartesian integration, its linearisation against finite
differences, its body offsets against exact geometry, the judge against tampering, and plans."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from scipy.integrate import solve_ivp

import busplan
from busplan.core.articulation import (
    advance,
    articulation_rate,
    discretize_articulated,
    rollout_articulated,
)
from busplan.core.errors import VehicleError
from busplan.core.geometry import ReferencePath
from busplan.core.model import StationGrid, rollout_from_states
from busplan.core.vehicle import ArticulatedBus, Bus, vehicle_preset
from busplan.judge.articulated import rear_headings
from busplan.judge.verify import VerificationError, interpolate_poses, verify
from busplan.planning.articulated_body import articulated_offsets
from busplan.world.scenario import scenario_from_dict, with_vehicle

ROOT = Path(__file__).resolve().parents[1]
ARTICULATED = ROOT / "examples" / "articulated"
BUS = ArticulatedBus()


def curvy_path() -> ReferencePath:
    """A 120 m reference with left and right curves (radii down to ~14 m)."""
    s = np.linspace(0.0, 120.0, 241)
    heading = 0.9 * np.sin(s / 17.0) - 0.5 * np.sin(s / 9.0) * np.exp(-(((s - 60.0) / 30.0) ** 2))
    ds = np.diff(s)
    x = np.concatenate([[0.0], np.cumsum(ds * np.cos(0.5 * (heading[1:] + heading[:-1])))])
    y = np.concatenate([[0.0], np.cumsum(ds * np.sin(0.5 * (heading[1:] + heading[:-1])))])
    return ReferencePath.from_points(np.column_stack([x, y]))


# ---------------------------------------------------------------------- vehicle
def test_preset_has_the_published_dimensions() -> None:
    bus = vehicle_preset("articulated-18m")
    assert isinstance(bus, ArticulatedBus)
    assert bus.length == pytest.approx(18.125, abs=1e-9)
    assert bus.width == 2.55
    assert bus.wheelbase == 5.90
    assert bus.joint_offset + bus.rear_wheelbase == pytest.approx(5.99, abs=1e-12)


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("rear_wheelbase", 0.0, "joint must lie ahead of the rear axle"),
        ("rear_wheelbase", -1.0, "joint must lie ahead of the rear axle"),
        ("joint_offset", -0.2, "≥ 0"),
        ("width", -2.5, "positive"),
        ("max_articulation", 1.7, "(0, π/2)"),
        ("bellows", 2.0, "must not exceed joint_offset"),
    ],
)
def test_bad_dimensions_are_refused(field: str, value: float, words: str) -> None:
    with pytest.raises(VehicleError, match=field) as info:
        ArticulatedBus(**{field: value})
    assert words in str(info.value)


@pytest.mark.parametrize("kappa", [0.0, 0.05, -0.1, 0.147])
def test_steady_articulation_is_the_fixed_point(kappa: float) -> None:
    phi = BUS.steady_articulation(kappa)
    assert math.sin(phi) == pytest.approx(
        kappa * (BUS.rear_wheelbase + BUS.joint_offset * math.cos(phi)), abs=1e-14
    )
    assert articulation_rate(phi, kappa, BUS.joint_offset, BUS.rear_wheelbase) == pytest.approx(
        0.0, abs=1e-14
    )


# ---------------------------------------------------------------------- model
@pytest.mark.parametrize("u", [0.0, 0.08, -0.18, 0.35])
@pytest.mark.parametrize("phi0", [0.0, 0.6, -0.85])
def test_exact_articulation_step_matches_dense_integration(u: float, phi0: float) -> None:
    d, l2 = BUS.joint_offset, BUS.rear_wheelbase
    ref = solve_ivp(lambda s, p: articulation_rate(p, u, d, l2), (0.0, 4.0), [phi0], rtol=1e-12, atol=1e-14)
    assert advance(phi0, u, 4.0, d, l2) == pytest.approx(ref.y[0, -1], abs=1e-10)


def two_body(z0: np.ndarray, sigma: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Cartesian two-body kinematics (x, y, θ, θ₂) integrated densely over each σ interval with u_i."""
    d, l2 = BUS.joint_offset, BUS.rear_wheelbase

    def f(_s: float, q: np.ndarray, k: float) -> list[float]:
        a = q[2] - q[3]
        return [math.cos(q[2]), math.sin(q[2]), k, (math.sin(a) - d * k * math.cos(a)) / l2]

    out = [np.asarray(z0, float)]
    for i, k in enumerate(u):
        r = solve_ivp(
            f, (sigma[i], sigma[i + 1]), out[-1], args=(k,), rtol=1e-12, atol=1e-13, method="DOP853"
        )
        out.append(r.y[:, -1])
    return np.array(out)


def test_rollout_matches_cartesian_two_body_integration_over_100_m() -> None:
    path = curvy_path()
    grid = StationGrid.build(path, 0.0, 0.5, 232)
    rng = np.random.default_rng(3)
    u = np.clip(np.cumsum(rng.normal(0.0, 0.01, grid.n)), -0.15, 0.15)
    u = path.curvature(grid.stations[:-1]) + 0.3 * u
    z, sigma = rollout_articulated(grid, [0.3, 0.02, 0.1], u, BUS.joint_offset, BUS.rear_wheelbase)
    r = rollout_from_states(grid, z, sigma, u)
    assert r.articulation is not None
    q = two_body(np.array([r.x[0], r.y[0], r.heading[0], r.heading[0] - 0.1]), sigma, u)
    assert sigma[-1] > 100.0
    assert np.max(np.hypot(q[:, 0] - r.x, q[:, 1] - r.y)) < 1e-6
    rx, ry, _ = BUS.rear_axle_pose(r.x, r.y, r.heading, r.articulation)
    qx, qy, _ = BUS.rear_axle_pose(q[:, 0], q[:, 1], q[:, 2], q[:, 2] - q[:, 3])
    assert np.max(np.hypot(rx - qx, ry - qy)) < 1e-6


def test_linearisation_matches_finite_differences_of_the_step_map() -> None:
    path = curvy_path()
    grid = StationGrid.build(path, 10.0, 0.5, 40)
    u = path.curvature(grid.stations[:-1]) + 0.02
    z, _ = rollout_articulated(grid, [0.2, -0.03, 0.25], u, BUS.joint_offset, BUS.rear_wheelbase)
    A, B, _, F = discretize_articulated(grid, z, u, BUS.joint_offset, BUS.rear_wheelbase)
    h = 1e-5
    for j in range(3):
        dz = np.zeros(3)
        dz[j] = h
        Fp = discretize_articulated(grid, z + dz, u, BUS.joint_offset, BUS.rear_wheelbase)[3]
        Fm = discretize_articulated(grid, z - dz, u, BUS.joint_offset, BUS.rear_wheelbase)[3]
        assert np.max(np.abs((Fp - Fm) / (2 * h) - A[:, :, j])) < 1e-6
    Fp = discretize_articulated(grid, z, u + h, BUS.joint_offset, BUS.rear_wheelbase)[3]
    Fm = discretize_articulated(grid, z, u - h, BUS.joint_offset, BUS.rear_wheelbase)[3]
    assert np.max(np.abs((Fp - Fm) / (2 * h) - B)) < 1e-5
    assert np.max(np.abs(F - z[1:])) < 1e-12  # F at the rollout is the rollout's next state


# ---------------------------------------------------------------------- body offsets
def fixed_s_offset(path: ReferencePath, s_hat: float, p: np.ndarray, direction: float) -> float:
    """ê at station ŝ of the line through p with heading ``direction``: exact line–normal intersection."""
    g, t = path.position(s_hat), path.tangent(s_hat)
    n = np.array([-t[1], t[0]])
    d = np.array([math.cos(direction), math.sin(direction)])
    # g + e n = p + λ d
    e, _ = np.linalg.solve(np.column_stack([n, -d]), p - g)
    return float(e)


def point_of(
    path: ReferencePath, s: float, z: np.ndarray, q: tuple[float, float], rear: bool
) -> tuple[np.ndarray, float]:
    """Cartesian point and its section's heading for a front (planning frame) or rear (joint frame) point."""
    m = path.to_cartesian(s, z[0])
    th = float(path.heading(s)) + z[1]
    if not rear:
        c, sn = math.cos(th), math.sin(th)
        return m + np.array([c * q[0] - sn * q[1], sn * q[0] + c * q[1]]), th
    j = m - BUS.joint_offset * np.array([math.cos(th), math.sin(th)])
    th2 = th - z[2]
    c, sn = math.cos(th2), math.sin(th2)
    return j + np.array([c * q[0] - sn * q[1], sn * q[0] + c * q[1]]), th2


def section_points(rear: bool) -> tuple[list[tuple[float, float]], np.ndarray, np.ndarray]:
    """Three body points (x, y) [m] of the rear section (in its joint frame) or the front one, and
    their x and y as arrays."""
    qs = (
        [(-7.6, 1.275), (-5.0, -1.275), (0.5, 1.275)]
        if rear
        else [(8.7, 1.275), (-2.3, -1.275), (3.0, 1.275)]
    )
    return qs, np.array([q[0] for q in qs]), np.array([q[1] for q in qs])


@pytest.mark.parametrize("rear", [False, True])
def test_offset_partials_match_the_exact_fixed_station_offset(rear: bool) -> None:
    path = curvy_path()
    s = np.array([30.0, 55.0, 80.0])
    z = np.array([[0.4, 0.05, 0.3], [-0.3, -0.08, -0.5], [0.1, 0.1, 0.7]])
    qs, px, py = section_points(rear)
    off = articulated_offsets(path, BUS, s, z, px, py, np.full(3, rear), projection=False)
    assert off.c is not None
    h = 1e-6
    for i in range(3):
        for k, q in enumerate(qs):
            p0, _th0 = point_of(path, s[i], z[i], q, rear)
            s0, e0 = path.to_road(p0[None, :], np.array([off.s_hat[i, k]]))
            assert off.s_hat[i, k] == pytest.approx(float(s0[0]), abs=1e-7)
            assert off.e_hat[i, k] == pytest.approx(float(e0[0]), abs=1e-7)
            for j, got in enumerate((off.a[i, k], off.b[i, k], off.c[i, k])):
                dz = np.zeros(3)
                dz[j] = h
                pp, tp = point_of(path, s[i], z[i] + dz, q, rear)
                pm, tm = point_of(path, s[i], z[i] - dz, q, rear)
                want = (
                    fixed_s_offset(path, off.s_hat[i, k], pp, tp)
                    - fixed_s_offset(path, off.s_hat[i, k], pm, tm)
                ) / (2 * h)
                assert got == pytest.approx(want, abs=1e-5), (i, k, j)
        if not rear:
            assert np.all(off.c[i] == 0.0)


@pytest.mark.parametrize("rear", [False, True])
def test_offset_partials_are_the_gradient_of_the_projection(rear: bool) -> None:
    """The default partials (a, b, c) against central differences of the point's own projection, its
    station free, of the Cartesian point built here (point_of), at states turned against the road."""
    path = curvy_path()
    s = np.array([30.0, 55.0, 80.0])
    z = np.array([[0.4, 0.25, 0.3], [-0.3, -0.3, -0.5], [0.1, 0.1, 0.7]])
    qs, px, py = section_points(rear)
    off = articulated_offsets(path, BUS, s, z, px, py, np.full(3, rear))
    line = articulated_offsets(path, BUS, s, z, px, py, np.full(3, rear), projection=False)
    assert off.c is not None and line.c is not None
    assert np.array_equal(off.e_hat, line.e_hat)
    h = 1e-6
    for i in range(3):
        for k, q in enumerate(qs):
            for j, got in enumerate((off.a[i, k], off.b[i, k], off.c[i, k])):
                dz = np.zeros(3)
                dz[j] = h
                pp, _ = point_of(path, s[i], z[i] + dz, q, rear)
                pm, _ = point_of(path, s[i], z[i] - dz, q, rear)
                hint = np.array([off.s_hat[i, k]])
                e_plus, e_minus = path.to_road(pp[None, :], hint)[1][0], path.to_road(pm[None, :], hint)[1][0]
                want = (e_plus - e_minus) / (2 * h)
                assert got == pytest.approx(float(want), abs=1e-5), (i, k, j)
    assert np.max(np.abs(off.b - line.b)) > 0.1  # turned against the road: not the fixed-station line's


# ---------------------------------------------------------------------- judge
def test_judge_integrates_the_rear_heading_like_dense_integration() -> None:
    path = curvy_path()
    grid = StationGrid.build(path, 0.0, 0.5, 120)
    u = path.curvature(grid.stations[:-1])
    z, sigma = rollout_articulated(grid, [0.0, 0.0, 0.0], u, BUS.joint_offset, BUS.rear_wheelbase)
    r = rollout_from_states(grid, z, sigma, u)
    _x, _y, th, s, k = interpolate_poses(r.x, r.y, r.heading, 0.1)
    first = np.searchsorted(s, sigma[:1] - 1e-9)
    th2, _ = rear_headings(BUS, th, s, k, first, np.zeros(1))
    q = two_body(np.array([r.x[0], r.y[0], r.heading[0], r.heading[0]]), sigma, u)
    at = np.searchsorted(s, sigma - 1e-9)
    assert np.max(np.abs(th2[at] - q[:, 3])) < 1e-8


@pytest.fixture(scope="module")
def right_turn() -> tuple[busplan.Scenario, busplan.Plan]:
    sc = busplan.load_scenario(ARTICULATED / "right_turn.toml")
    return sc, busplan.plan(sc)


def test_articulated_right_turn_is_solved_and_judged(
    right_turn: tuple[busplan.Scenario, busplan.Plan],
) -> None:
    _sc, p = right_turn
    assert p.solved and p.verified and p.path is not None and p.path.articulation is not None
    v = p.verdict
    assert v is not None and v.max_articulation is not None
    assert v.max_articulation <= BUS.max_articulation
    assert np.max(np.abs(p.path.articulation)) <= BUS.max_articulation + 1e-9
    # the overhang sweeps the low outer curb, the wheels stay in the lane
    assert v.max_overhang_exit is not None and v.max_overhang_exit > 0.1 and v.wheel_exit <= 1e-3


def exact_judgement(sc: busplan.Scenario, p: busplan.Plan) -> tuple[float, float]:
    """(largest area of a body part in obstacle space, of a low part outside drivable) at the plan's
    own stations, with shapely: an independent check of the planner and its judge."""
    from busplan.world.space import labelled_space

    space = labelled_space(sc.regions)
    assert p.path is not None and p.path.articulation is not None
    body = low = 0.0
    for x, y, th, phi in zip(p.path.x, p.path.y, p.path.heading, p.path.articulation, strict=True):
        o = BUS.outlines_at(x, y, th, phi)
        for xy in (o.front, o.rear, o.bellows):
            body = max(body, shapely.Polygon(xy).difference(space.allowed).area)
        for xy in (o.front_low, o.rear_low, o.bellows):
            low = max(low, shapely.Polygon(xy).difference(space.drivable).area)
    return body, low


def test_solved_articulated_plan_is_clear_by_exact_geometry(
    right_turn: tuple[busplan.Scenario, busplan.Plan],
) -> None:
    body, low = exact_judgement(*right_turn)
    assert body < 1e-6 and low < 1e-6


def test_judge_refuses_tampered_articulation(right_turn: tuple[busplan.Scenario, busplan.Plan]) -> None:
    sc, p = right_turn
    assert p.path is not None and p.path.articulation is not None
    phi = p.path.articulation.copy()
    phi[len(phi) // 2] += 0.01
    v = verify(sc, p.path.x, p.path.y, p.path.heading, articulation=phi)
    assert not v.safe and any("articulation of pose" in q for q in v.problems)
    with pytest.raises(VerificationError, match="articulation"):
        verify(sc, p.path.x, p.path.y, p.path.heading)


def test_judge_finds_the_rear_section_in_an_obstacle(
    right_turn: tuple[busplan.Scenario, busplan.Plan],
) -> None:
    _sc, p = right_turn
    assert p.path is not None and p.path.articulation is not None
    k = len(p.path.x) // 2
    rx, ry, _ = BUS.rear_axle_pose(p.path.x[k], p.path.y[k], p.path.heading[k], p.path.articulation[k])
    bollard = {
        "label": "obstacle",
        "polygon": [[rx - 0.2, ry - 0.2], [rx + 0.2, ry - 0.2], [rx + 0.2, ry + 0.2], [rx - 0.2, ry + 0.2]],
    }
    doc = json.loads(json.dumps(scenario_dict(ARTICULATED / "right_turn.toml")))
    doc["regions"].append(bollard)
    sc2 = scenario_from_dict(doc)
    v = verify(sc2, p.path.x, p.path.y, p.path.heading, articulation=p.path.articulation)
    assert not v.safe and any(q.startswith("rear section body penetrates") for q in v.problems)
    assert v.penetration > 0.1


def scenario_dict(path: Path) -> dict:
    import tomllib

    return tomllib.loads(path.read_text(encoding="utf-8"))


def test_judge_refuses_an_articulation_beyond_the_limit() -> None:
    sc = busplan.load_scenario(ARTICULATED / "right_turn.toml")
    tight = dataclasses.replace(sc, bus=dataclasses.replace(BUS, max_articulation=0.3))
    p = busplan.plan(sc)
    assert p.path is not None and p.path.articulation is not None
    v = verify(tight, p.path.x, p.path.y, p.path.heading, articulation=p.path.articulation)
    assert not v.safe and any("exceeds the bus's max_articulation" in q for q in v.problems)


# ---------------------------------------------------------------------- scenarios
def minimal(vehicle: dict, start: dict | None = None) -> dict:
    return {
        "vehicle": vehicle,
        "reference": {"points": [[0.0, 0.0], [60.0, 0.0]]},
        "start": start or {},
        "regions": [{"label": "drivable", "band": {"from_s": -15.0, "right": -2.0, "left": 2.0}}],
    }


def test_scenario_fields_by_name() -> None:
    v = {"kind": "articulated", "front_overhang": 2.8, "wheelbase": 5.9, "joint_offset": 1.8,
         "rear_wheelbase": 4.2, "rear_overhang": 3.4, "width": 2.55, "max_articulation": 0.8}  # fmt: skip
    sc = scenario_from_dict(minimal(v))
    assert (
        isinstance(sc.bus, ArticulatedBus) and sc.bus.max_articulation == 0.8 and sc.bus.rear_wheelbase == 4.2
    )


@pytest.mark.parametrize(
    ("vehicle", "start", "where", "words"),
    [
        ({"kind": "articulated", "wheelbase": 5.9}, None, "vehicle.front_overhang", "missing"),
        (
            {"preset": "articulated-18m", "rear_wheelbase": -1.0},
            None,
            "vehicle.rear_wheelbase",
            "ahead of the rear axle",
        ),
        ({"preset": "articulated-18m", "joint_offset": -1.0}, None, "vehicle.joint_offset", "≥ 0"),
        ({"preset": "citybus-12m", "joint_offset": 1.0}, None, "vehicle.joint_offset", "articulated bus"),
        ({"preset": "citybus-12m", "kind": "articulated"}, None, "vehicle.kind", "does not match"),
        (
            {"preset": "articulated-18m"},
            {"articulation_angle": 1.2},
            "start.articulation_angle",
            "outside the bus's limit",
        ),
        ({"preset": "citybus-12m"}, {"articulation_angle": 0.1}, "start.articulation_angle", "rigid"),
    ],
)
def test_bad_articulated_scenarios_name_the_field(
    vehicle: dict, start: dict | None, where: str, words: str
) -> None:
    with pytest.raises(busplan.ScenarioError) as info:
        scenario_from_dict(minimal(vehicle, start), file="x.toml")
    assert info.value.field == where and words in str(info.value)


def test_start_with_the_rear_section_in_an_obstacle_is_refused() -> None:
    doc = minimal({"preset": "articulated-18m"})
    doc["regions"][0]["band"]["from_s"] = -5.0  # enough for the 12 m bus, not for the 18 m one
    with pytest.raises(busplan.ScenarioError, match="rear section body") as info:
        scenario_from_dict(doc, file="x.toml")
    assert info.value.field == "start"
    scenario_from_dict(minimal({"preset": "citybus-12m"}) | {"regions": doc["regions"]})
    with pytest.raises(busplan.ScenarioError, match="rear section"):
        with_vehicle(
            scenario_from_dict(minimal({"preset": "citybus-12m"}) | {"regions": doc["regions"]}), BUS
        )


def test_default_start_articulation_is_the_steady_value() -> None:
    sc = busplan.load_scenario(ARTICULATED / "right_turn.toml")
    curved = dataclasses.replace(sc, start=dataclasses.replace(sc.start, curvature=0.05))
    from busplan.world.scenario import start_articulation

    assert start_articulation(curved.bus, curved.start) == pytest.approx(BUS.steady_articulation(0.05))
    assert start_articulation(Bus(), curved.start) == 0.0


# ---------------------------------------------------------------------- results
def radius_window(bus: ArticulatedBus, inner: float = 5.3, outer: float = 12.5) -> tuple[float, float]:
    """The steady middle-axle radii [m] whose swept ring lies within [inner, outer] (docs/articulated.md):
    the rear axle's inner side R₂ − w/2 ≥ inner with R₂² = R² + d² − L₂², the front outer corner
    √((R + w/2)² + (L₁ + f)²) ≤ outer."""
    w, d, l2, front = bus.half_width, bus.joint_offset, bus.rear_wheelbase, bus.front
    return math.sqrt((inner + w) ** 2 + l2**2 - d**2), math.sqrt(outer**2 - front**2) - w


def test_eu_turning_circle_inside_the_closed_form_window() -> None:
    lo, hi = radius_window(BUS)
    assert lo == pytest.approx(7.586, abs=1e-3) and hi == pytest.approx(7.696, abs=1e-3)
    sc = busplan.load_scenario(ARTICULATED / "turning_circle.toml")
    p = busplan.plan(sc)
    assert p.solved and p.path is not None and p.path.articulation is not None
    r = np.hypot(p.path.x, p.path.y)
    assert lo <= r.min() and r.max() <= hi
    assert np.unwrap(p.path.heading)[-1] - p.path.heading[0] >= 2 * math.pi
    centre = shapely.Point(0.0, 0.0)
    for x, y, th, phi in zip(p.path.x, p.path.y, p.path.heading, p.path.articulation, strict=True):
        o = BUS.outlines_at(x, y, th, phi)
        for xy in (o.front, o.rear, o.bellows):
            assert np.hypot(xy[:, 0], xy[:, 1]).max() <= 12.5
            assert shapely.Polygon(xy).distance(centre) >= 5.3


def test_junction_turn_needs_the_curb_only_for_the_18_m_bus() -> None:
    sc = busplan.load_scenario(ARTICULATED / "junction_right_turn.toml")
    binary = busplan.PlannerSettings(sweepable_is_obstacle=True)
    rigid = with_vehicle(sc, Bus())
    assert busplan.plan(rigid, binary).solved  # the 12 m bus keeps its body in the lane
    p = busplan.plan(sc)
    assert p.solved and p.verdict is not None and p.verdict.max_overhang_exit is not None
    assert p.verdict.max_overhang_exit > 0.1  # the 18 m bus sweeps the low curb...
    refused = busplan.plan(sc, binary)
    assert refused.status is busplan.PlanStatus.INFEASIBLE  # ...and cannot without it
    assert refused.diagnosis and refused.diagnosis[0].kind == "body"


# ---------------------------------------------------------------------- command line, drive
def cli(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "busplan.cli", *map(str, args)], capture_output=True, text=True, timeout=600
    )


def test_plan_file_carries_the_articulation_and_verify_reads_it(tmp_path: Path) -> None:
    scenario = ARTICULATED / "junction_right_turn.toml"
    out = tmp_path / "plan.json"
    r = cli("plan", scenario, "-o", out)
    assert r.returncode == 0, r.stderr
    assert "max articulation" in r.stdout
    doc = json.loads(out.read_text())
    assert doc["vehicle"]["kind"] == "articulated" and doc["vehicle"]["joint_offset"] == 1.8
    path = doc["path"]
    n = len(path["x"])
    for key in ("articulation_angle", "rear_x", "rear_y", "rear_heading"):
        assert len(path[key]) == n
    rx, ry, _ = BUS.rear_axle_pose(
        np.array(path["x"]),
        np.array(path["y"]),
        np.array(path["heading"]),
        np.array(path["articulation_angle"]),
    )
    assert np.max(np.hypot(rx - path["rear_x"], ry - path["rear_y"])) < 1e-8
    assert cli("verify", scenario, out).returncode == 0
    # a tampered articulation is unsafe (exit 1); a missing one, or one for a rigid bus, is bad input (exit 2)
    path["articulation_angle"][n // 2] += 0.02
    out.write_text(json.dumps(doc))
    r = cli("verify", scenario, out)
    assert r.returncode == 1 and "articulation of pose" in r.stdout
    del path["articulation_angle"]
    out.write_text(json.dumps(doc))
    r = cli("verify", scenario, out)
    assert (
        r.returncode == 2 and "path.articulation_angle: missing" in r.stderr and "Traceback" not in r.stderr
    )
    r = cli("verify", scenario, out, "--vehicle", "citybus-12m")
    assert r.returncode in (0, 1)  # a rigid bus's judgement of the same poses


def test_vehicle_option_checks_the_start_for_the_new_bus(tmp_path: Path) -> None:
    r = cli(
        "plan",
        ROOT / "examples" / "right_turn.toml",
        "--vehicle",
        "articulated-18m",
        "-o",
        tmp_path / "p.json",
    )
    assert r.returncode == 2 and "start: the bus rear section body" in r.stderr
    assert not (tmp_path / "p.json").exists()
    r = cli("plan", ROOT / "examples" / "right_turn.toml", "--vehicle", "trolleybus-24m")
    assert r.returncode == 2 and "unknown vehicle preset 'trolleybus-24m'" in r.stderr


def test_drive_tracks_the_articulated_bus() -> None:
    from busplan.tools.simulate import drive

    sc = busplan.load_scenario(ARTICULATED / "s_bend.toml")
    r = drive(sc)
    assert r.safe, r.message
    assert r.driven.articulation is not None and r.verdict.max_articulation is not None
    assert r.max_lateral_error < 0.05
    assert "articulation_angle" in r.to_dict()["driven"]
    assert sum(e.record.warm for e in r.replans) >= len(r.replans) - 1


def test_online_planner_starts_from_the_measured_articulation() -> None:
    sc = busplan.load_scenario(ARTICULATED / "straight_stopped_vehicle.toml")
    op = busplan.OnlinePlanner(sc)
    p = op.replan(sc.start_pose(), 0.0, 0.05)
    assert p is not None and p.path is not None and p.path.articulation is not None
    assert p.path.articulation[0] == pytest.approx(0.05)
    # the next replan starts on the plan being followed, from its articulation there
    q = op.replan(
        (float(p.path.x[4]), float(p.path.y[4]), float(p.path.heading[4])), float(p.path.curvature[4])
    )
    assert q is not None and q.path is not None and q.path.articulation is not None
    assert q.path.articulation[0] == pytest.approx(p.path.articulation[4], abs=1e-9)


def test_bellows_clearance_is_the_exact_distance(right_turn: tuple[busplan.Scenario, busplan.Plan]) -> None:
    from busplan.judge.articulated import Sections, bellows_clearance
    from busplan.judge.geometry import Region
    from busplan.world.space import labelled_space

    sc, p = right_turn
    assert p.path is not None and p.path.articulation is not None
    allowed = labelled_space(sc.regions).allowed
    region, boundary = Region(allowed), allowed.boundary
    x, y, th = p.path.x, p.path.y, p.path.heading
    sec = Sections.at(BUS, x, y, th, th - p.path.articulation)
    polys = sec.bellows_polygons(np.arange(len(x)))
    exact = float(min(shapely.distance(q, boundary) for q in polys))
    assert bellows_clearance(sec.bellows, region, math.inf) == pytest.approx(exact, abs=1e-12)
    assert bellows_clearance(sec.bellows, region, exact + 0.05) == pytest.approx(exact, abs=1e-12)
    assert bellows_clearance(sec.bellows, region, 0.5 * exact) == 0.5 * exact
    # the bellows are the convex hull of the sections' end corners
    for k in (0, len(x) // 2, len(x) - 1):
        o = BUS.outlines_at(x[k], y[k], th[k], p.path.articulation[k])
        assert shapely.Polygon(sec.bellows[k]).equals_exact(shapely.Polygon(o.bellows), 1e-9)
        hull = shapely.MultiPoint(np.concatenate([o.front[[0, 3]], o.rear[[1, 2]]])).convex_hull
        assert abs(hull.area - shapely.Polygon(o.bellows).area) < 1e-9
