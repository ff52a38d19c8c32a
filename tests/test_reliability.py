"""Reliability (issue 7): the planner never reports a colliding path as safe, never crashes on a
valid scenario, honours its time limit, writes only finite numbers, explains infeasibility in words
a user can act on, and handles its files safely.

The invariants are checked by :func:`busplan.tools.fuzz.check_plan`, which judges every solved path again
in the Cartesian frame and recomputes curvature and curvature rate from the poses alone. Known
planner problems are strict xfails whose reason names the regression file and the expected
behaviour; removing the xfail is the test that the fix works.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given
from hypothesis import settings as hsettings
from hypothesis import strategies as st

import busplan
from busplan import PlannerSettings, PlanStatus
from busplan.core.errors import TimeLimitError
from busplan.core.vehicle import PointSet
from busplan.io.files import atomic_write
from busplan.planning.distortion import body_spec, exact_offsets
from busplan.qp.problem import QPResult, QPWorkspace
from busplan.qp.status import QPStatus
from busplan.tools import fuzz as fz
from busplan.world.scenario import load_scenario, scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
REGRESSIONS = Path(__file__).resolve().parent / "data" / "regressions"
EXAMPLE = EXAMPLES / "straight_stopped_vehicle.toml"

#: hypothesis: a fixed, small budget, the same examples on every run
BUDGET = {"deadline": None, "derandomize": True, "suppress_health_check": [HealthCheck.too_slow]}

# ---------------------------------------------------------------------- helpers
#: The CLI with the fuzz command registered (whether or not busplan.cli registers it itself).
_ENTRY = (
    "import sys\n"
    "from busplan.cli.app import app, main\n"
    "from busplan.cli.fuzz import register\n"
    "register(app)\n"
    "if __name__ == '__main__':\n"
    "    main()\n"
)


def busplan_cli(
    *args: str | Path, prelude: str = "", cwd: Path | None = None
) -> subprocess.CompletedProcess[str]:
    """Run ``busplan ARGS`` in a fresh interpreter; ``prelude`` is Python run first (to simulate
    an OS failure that cannot be produced for real, e.g. a permission error as root)."""
    code = prelude + "\n" + _ENTRY
    return subprocess.run(
        [sys.executable, "-c", code, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def violations(scenario: busplan.Scenario, settings: PlannerSettings | None = None) -> list[fz.Violation]:
    """Plan and check every invariant; settings (if given) replace the scenario's [planner] table."""
    if settings is not None:
        scenario = dataclasses.replace(scenario, planner=_as_overrides(settings))
    t0 = time.perf_counter()
    result = busplan.plan(scenario)
    return fz.check_plan(scenario, result, elapsed=time.perf_counter() - t0)


def _as_overrides(cfg: PlannerSettings) -> dict[str, Any]:
    default = PlannerSettings()
    return {
        f.name: getattr(cfg, f.name)
        for f in dataclasses.fields(cfg)
        if getattr(cfg, f.name) != getattr(default, f.name) and getattr(cfg, f.name) is not None
    }


def without_time_limit(case: fz.Case) -> busplan.Scenario:
    return dataclasses.replace(case.scenario, planner={})


# ---------------------------------------------------------------------- the generator
@hsettings(max_examples=25, **BUDGET)
@given(seed=st.integers(0, 2**31 - 1), index=st.integers(0, 10**6))
def test_generated_scenarios_are_valid_plausible_and_reproducible(seed: int, index: int) -> None:
    """Every case validates, respects the documented ranges (length 40–150 m, |κ| ≤ ~0.8·u_max,
    lane 3–5 m, waypoints every 1 m (the last gap 0.25–1.25 m), |u_0| ≤ u_max), is the same when
    drawn again, and reads back from its JSON and TOML files to the same scenario."""
    case = fz.generate_case(seed, index)
    sc, doc = case.scenario, case.document
    assert 40.0 - 0.5 <= sc.reference.length <= 150.0 + 0.5
    s = np.linspace(0.0, sc.reference.length, 2000)
    assert np.abs(sc.reference.curvature(s)).max() <= 0.8 * sc.bus.max_curvature * 1.1 + 0.01
    gaps = np.hypot(*np.diff(np.asarray(doc["reference"]["points"]), axis=0).T)
    assert np.all(np.abs(gaps[:-1] - 1.0) <= 1e-3) and 0.25 <= gaps[-1] <= 1.25 + 1e-3
    lane = next(r for r in doc["regions"] if r["name"] == "lane")["band"]
    assert 3.0 - 1e-3 <= lane["left"] - lane["right"] <= 5.0 + 1e-3
    assert abs(sc.start.curvature) <= sc.bus.max_curvature
    assert fz.generate_case(seed, index).document == doc
    with_json = json.loads(json.dumps(doc))
    assert scenario_from_dict(with_json).reference.length == sc.reference.length
    from busplan.maps.toml_writer import dumps

    with_toml = tomllib.loads(dumps(doc, digits=6))
    again = scenario_from_dict(with_toml)
    assert abs(again.reference.length - sc.reference.length) < 1e-4
    assert len(again.regions) == len(sc.regions)


def test_generator_draws_again_when_validation_rejects() -> None:
    """Documents that validation rejects are discarded: the case records how many attempts it took,
    and across cases both first-time and repeated draws occur."""
    attempts = [fz.generate_case(7, i).attempts for i in range(12)]
    assert min(attempts) == 1 and max(attempts) > 1


# ---------------------------------------------------------------------- invariants 1, 2, 4
@hsettings(max_examples=14, **BUDGET)
@given(seed=st.integers(0, 2**31 - 1), index=st.integers(0, 10**6))
def test_random_scenarios_satisfy_every_invariant(seed: int, index: int) -> None:
    """solved ⇒ judged safe again (penetration, wheel exit ≤ 5 mm) and within the curvature and rate
    limits recomputed from the poses; plan() returns a Plan; the plan file is finite; an infeasible
    plan names a constraint kind and stations; not_converged is never verified."""
    case = fz.generate_case(seed, index)
    found = violations(without_time_limit(case))
    assert not found, [(v.kind, v.text) for v in found]


@hsettings(max_examples=12, **BUDGET)
@given(
    seed=st.integers(0, 2**31 - 1),
    step=st.sampled_from([0.25, 0.5, 1.0]),
    max_iterations=st.integers(1, 6),
    body_model=st.sampled_from(["arc-circle", "finite-difference", "lima2017", "circles", "half-width"]),
    edge_points=st.integers(2, 15),
    face_points=st.integers(0, 2),
    switches=st.tuples(st.booleans(), st.booleans(), st.booleans()),
)
def test_plan_returns_a_plan_and_never_a_false_solved_for_any_settings(
    seed: int,
    step: float,
    max_iterations: int,
    body_model: str,
    edge_points: int,
    face_points: int,
    switches: tuple[bool, bool, bool],
) -> None:
    """Whatever the settings (coarse steps, few iterations, the cruder body models of the paper's
    baselines), plan() returns a Plan with a finite plan file, and "solved" still means judged safe."""
    wheelbase, overhang, binary = switches
    cfg = PlannerSettings(
        step=step,
        max_iterations=max_iterations,
        body_model=body_model,
        edge_points=edge_points,
        face_points=face_points,
        wheelbase_constraint=wheelbase,
        overhang_cost=overhang,
        sweepable_is_obstacle=binary,
    )
    found = violations(without_time_limit(fz.generate_case(seed, 0)), cfg)
    assert not found, [(v.kind, v.text) for v in found]


def test_check_plan_catches_a_colliding_solved_path() -> None:
    """The checker is not vacuous: a solved plan shifted 1.2 m into the stopped vehicle is a false
    "solved", and a path with a curvature jump breaks the rate limit."""
    sc = load_scenario(EXAMPLE)
    good = busplan.plan(sc)
    assert good.solved and not fz.check_plan(sc, good, elapsed=0.0)
    assert good.path is not None
    moved = dataclasses.replace(good.path, y=good.path.y - 1.2)
    bad = dataclasses.replace(good, path=moved)
    kinds = {v.kind for v in fz.check_plan(sc, bad, elapsed=0.0)}
    assert "false_solved" in kinds
    h = good.path.heading.copy()
    h[40:] += 0.05  # a kink: the arcs no longer join, and the curvature jumps
    kinds = {
        v.kind
        for v in fz.check_plan(
            sc, dataclasses.replace(good, path=dataclasses.replace(good.path, heading=h)), elapsed=0.0
        )
    }
    assert "kinematics" in kinds


# ---------------------------------------------------------------------- invariant 3: time limit
@hsettings(max_examples=8, **BUDGET)
@given(seed=st.integers(0, 2**31 - 1), limit=st.floats(0.005, 0.4))
def test_a_time_limited_plan_is_unverified_unless_it_is_solved(seed: int, limit: float) -> None:
    """With a time limit: not_converged carries no verdict and is not verified; solved is verified.
    (That it returns in time is the next test.)"""
    sc = without_time_limit(fz.generate_case(seed, 1))
    found = violations(sc, PlannerSettings(time_limit=limit))
    assert not [v for v in found if v.kind != "time_limit"], [(v.kind, v.text) for v in found]


def test_time_limit_is_honoured_before_the_first_iteration() -> None:
    """tests/data/regressions/time-limit-corridors.json: time_limit = 0.005 s on a 146 m road whose
    corridors take longer; the corridor construction checks the deadline, and the plan returns
    not_converged and unverified, without a path, in a fraction of the time of the full plan (a
    relative bound: no absolute wall-clock limit on a shared machine; `busplan fuzz` measures the
    absolute overruns)."""
    sc = load_scenario(REGRESSIONS / "time-limit-corridors.json")
    t0 = time.perf_counter()
    result = busplan.plan(sc)
    limited = time.perf_counter() - t0
    assert result.status is PlanStatus.NOT_CONVERGED and not result.verified and result.path is None
    assert "before the first SQP iteration" in result.message and "corridors" in result.message
    t0 = time.perf_counter()
    full = busplan.plan(sc, dataclasses.replace(PlannerSettings(), time_limit=None))
    unlimited = time.perf_counter() - t0
    assert full.iterations and limited < 0.5 * unlimited, f"{limited:.3f} s vs {unlimited:.3f} s"


def test_the_judge_stops_at_the_planners_deadline(monkeypatch: pytest.MonkeyPatch) -> None:
    """The planner passes its deadline to the Cartesian judge, which checks it between its stages: a
    judge stage that runs past the limit ends the plan as not_converged and unverified (never solved,
    never a verdict), and the message says why. Without a time limit the same plan is solved."""
    judge = sys.modules["busplan.judge.verify"]  # the module (busplan.verify is also the function)
    real = judge.max_depth

    def slow_max_depth(*args: Any, **kwargs: Any) -> Any:
        time.sleep(0.6)  # one stage of the judge that takes longer than the time left
        return real(*args, **kwargs)

    monkeypatch.setattr(judge, "max_depth", slow_max_depth)
    sc = load_scenario(EXAMPLE)
    result = busplan.plan(sc, PlannerSettings(time_limit=0.5))
    assert result.status is PlanStatus.NOT_CONVERGED, result.message
    assert not result.verified and result.verdict is None and result.path is not None
    assert "judge" in result.message and "not verified" in result.message
    assert busplan.plan(sc, PlannerSettings()).status is PlanStatus.SOLVED


def test_the_judge_refuses_a_deadline_already_past() -> None:
    sc = load_scenario(EXAMPLE)
    p = busplan.plan(sc)
    assert p.path is not None
    with pytest.raises(TimeLimitError, match="judge"):
        busplan.verify(sc, p.path.x, p.path.y, p.path.heading, deadline=time.perf_counter() - 1.0)


#: Regression files with an expectation of their own, and the strict-xfail reason while it fails.
#: Every other file in tests/data/regressions (e.g. a case saved by `busplan fuzz`) is replayed
#: with the full invariant check.
def _regular_where_the_body_is(path: Path) -> None:
    """A reference kink tighter than the bus can turn (radius 2.46 m, the bus needs 5.6 m) in a wide
    plaza: the reference check passes (the frame is regular within half the bus width + 1 m of it),
    and the corridors end at t = 0.9/|κ| on the inside, so the planner keeps every body point it
    constrains where the frame is regular: 1 − κ(ŝ)ê_y ≥ 0.1 at the converged path (the plan is
    then as valid as any other, and the Cartesian judge confirms it)."""
    sc = load_scenario(path)
    result = busplan.plan(sc)
    assert result.status is PlanStatus.SOLVED and result.path is not None, result.message
    cfg = PlannerSettings()
    spec = body_spec(
        cfg.body_model, sc.bus, edge_points=cfg.edge_points, face_points=cfg.face_points, step=cfg.step
    )
    pts = PointSet.concat(spec.points, sc.bus.wheelbase_points(cfg.wheelbase_points))
    p = result.path
    s_hat, e_hat = exact_offsets(sc.reference, p.s[1:], p.e_y[1:], p.e_psi[1:], pts.x, pts.y)
    regular = 1.0 - sc.reference.curvature(s_hat) * e_hat
    assert regular.min() >= 0.1 - 1e-3, f"1 − κ ê_y = {regular.min():.3f}"
    assert not fz.check_plan(sc, result, elapsed=0.0)


def _names_the_start_state(path: Path) -> None:
    sc = load_scenario(path)
    result = busplan.plan(sc)
    assert result.status is PlanStatus.INFEASIBLE
    text = result.message.lower()
    assert "start" in text and ("heading" in text or "curvature" in text), result.message
    assert "initial guess" not in text, result.message


def _names_the_gate_quickly(path: Path) -> None:
    """The first QP's own certificate names the gate: one SQP iteration, primal infeasible (no
    second solver, no search of the constraints; once 12 s with OSQP's certificate)."""
    sc = load_scenario(path)
    result = busplan.plan(sc)
    assert result.status is PlanStatus.INFEASIBLE
    first = result.diagnosis[0]
    assert first.kind == "body" and first.s_from >= 60.0 and first.s_to <= 75.0, first.text
    assert [it.qp_status for it in result.iterations] == ["primal infeasible"], result.iterations


def _solved_and_safe(path: Path) -> None:
    sc = load_scenario(path)
    result = busplan.plan(sc)
    assert result.status is PlanStatus.SOLVED, result.message
    assert not fz.check_plan(sc, result, elapsed=0.0)


def _full_check(path: Path) -> None:
    """Every invariant but the absolute time-limit overrun: that is a wall-clock figure on a shared
    machine, measured by `busplan fuzz`; the suite bounds it relative to the full plan (above)."""
    found = [v for v in violations(load_scenario(path)) if v.kind != "time_limit"]
    assert not found, [(v.kind, v.text) for v in found]


SPECIAL = {
    "singular-frame-kink.json": (_regular_where_the_body_is, None),
    # fixed: the start state is named when the geometry carries little of the certificate
    "start-unrecoverable.json": (_names_the_start_state, None),
    # fixed: the active-set method's own Farkas certificate names the gate (was OSQP's, ~12 s)
    "narrow-gate-on-curve.json": (_names_the_gate_quickly, None),
    # fixed by the exact partials (distortion.ExactLine, the default body model): solved and safe
    "unsafe-front-corner-curve-exit.json": (_solved_and_safe, None),
    "start-initial-guess-fails.json": (_names_the_start_state, None),
    # fixed: the SQP's stopping test allows for its contraction rate (planner._remaining)
    "unsafe-slow-convergence.json": (_solved_and_safe, None),
}


def _regression_params() -> list[Any]:
    out = []
    for path in sorted(REGRESSIONS.glob("*.json")) + sorted(REGRESSIONS.glob("*.toml")):
        check, reason = SPECIAL.get(path.name, (_full_check, None))
        marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
        out.append(pytest.param(path, check, marks=marks, id=path.stem))
    return out


@pytest.mark.parametrize(("path", "check"), _regression_params())
def test_regression_scenario(path: Path, check: Any) -> None:
    check(path)


def test_every_regression_file_is_a_valid_scenario() -> None:
    files = sorted(REGRESSIONS.glob("*.json")) + sorted(REGRESSIONS.glob("*.toml"))
    assert files
    for path in files:
        assert load_scenario(path).description, f"{path.name}: say in its description what it shows"


# ---------------------------------------------------------------------- infeasibility diagnosis
STRAIGHT = [[float(x), 0.0] for x in range(61)]


def _curve() -> list[list[float]]:
    s = np.array([0.0, 20.0, 23.0, 38.7, 41.7, 66.7])
    k = np.array([0.0, 0.0, 0.1, 0.1, 0.0, 0.0])
    return fz.integrate_profile(s, k).round(6).tolist()


def test_diagnosis_names_a_gap_narrower_than_the_bus() -> None:
    """Two posts leave 2.4 m for a 2.54 m bus at s = 30 m: infeasible, the body against the
    obstacle-free corridor, at stations around the gap."""
    doc = {
        "reference": {"points": STRAIGHT},
        "regions": [
            {"label": "drivable", "band": {"right": -2.0, "left": 2.0}},
            {"label": "obstacle", "band": {"from_s": 29.8, "to_s": 30.2, "right": 1.2, "left": 2.5}},
            {"label": "obstacle", "band": {"from_s": 29.8, "to_s": 30.2, "right": -2.5, "left": -1.2}},
        ],
    }
    result = busplan.plan(scenario_from_dict(doc))
    assert result.status is PlanStatus.INFEASIBLE
    first = result.diagnosis[0]
    assert first.kind == "body" and "obstacle" in first.text
    assert first.s_from - 3.0 <= 30.0 <= first.s_to + 3.0 and first.s_to - first.s_from < 10.0
    assert "s = " in result.message and not fz.check_plan(scenario_from_dict(doc), result, elapsed=0.0)


def test_diagnosis_names_a_lane_too_narrow_for_the_wheelbase_on_a_curve() -> None:
    """A 3.2 m lane on a 10 m radius curve, low curbs beside it: the body may sweep the curbs but the
    wheels need sqrt((ρ + w)² + L²) − (ρ − w) ≈ 4 m; infeasible, the wheelbase, in the curve."""
    doc = {
        "reference": {"points": _curve()},
        "regions": [
            {"label": "drivable", "band": {"right": -1.6, "left": 1.6}},
            {"label": "sweepable", "band": {"right": -4.5, "left": -1.6}},
            {"label": "sweepable", "band": {"right": 1.6, "left": 4.5}},
        ],
    }
    result = busplan.plan(scenario_from_dict(doc))
    assert result.status is PlanStatus.INFEASIBLE
    first = result.diagnosis[0]
    assert first.kind == "wheelbase" and "drivable" in first.text
    assert first.s_from >= 15.0 and first.s_to <= 50.0, first


def test_diagnosis_of_a_too_short_reference_and_a_start_curvature_beyond_the_limit() -> None:
    """Two start-state problems found before any QP: both say what is wrong and by how much."""
    short = busplan.plan(
        scenario_from_dict(
            {
                "reference": {"points": [[0.0, 0.0], [10.0, 0.0]]},
                "regions": [{"label": "drivable", "band": {"right": -2.0, "left": 2.0}}],
            }
        )
    )
    assert short.status is PlanStatus.INFEASIBLE and short.diagnosis[0].kind == "reference"
    assert "too short" in short.message
    sc = scenario_from_dict(
        {
            "reference": {"points": STRAIGHT},
            "start": {"curvature": 0.2},
            "regions": [{"label": "drivable", "band": {"right": -3.0, "left": 3.0}}],
        }
    )
    over = busplan.plan(sc)
    assert over.status is PlanStatus.INFEASIBLE and over.diagnosis[0].kind == "start state"
    assert "0.2000" in over.message and "max curvature" in over.message


# ---------------------------------------------------------------------- numerics
def test_osqp_maximum_iterations_is_reported_not_trusted() -> None:
    """OSQP stopped by its iteration limit: not_converged, unverified, and the message says so."""
    sc = load_scenario(EXAMPLES / "tight_passage.toml")
    result = busplan.plan(sc, PlannerSettings(qp_solver="osqp", osqp_max_iter=50, global_step=False))
    assert result.status is PlanStatus.NOT_CONVERGED and not result.verified and result.verdict is None
    assert "maximum iterations" in result.message
    assert not fz.check_plan(sc, result, elapsed=0.0)


def test_osqp_solved_inaccurate_is_retried_or_reported(monkeypatch: pytest.MonkeyPatch) -> None:
    real = QPWorkspace._solve_osqp

    def inaccurate(self: QPWorkspace, *args: Any) -> QPResult:
        res = real(self, *args)
        solved = res.status is QPStatus.SOLVED
        return dataclasses.replace(res, status=QPStatus.SOLVED_INACCURATE) if solved else res

    monkeypatch.setattr(QPWorkspace, "_solve_osqp", inaccurate)
    sc = load_scenario(EXAMPLE)
    result = busplan.plan(sc, PlannerSettings(qp_solver="osqp"))
    assert not fz.check_plan(sc, result, elapsed=0.0)  # safety holds regardless
    assert "inaccurate" in result.message, result.message


def _straight_with_vehicle(length: float) -> busplan.Scenario:
    n = int(length) + 1
    return scenario_from_dict(
        {
            "reference": {"points": [[float(x), 0.0] for x in np.linspace(0.0, length, n)]},
            "regions": [
                {"label": "drivable", "band": {"right": -2.0, "left": 2.0}},
                {"label": "sweepable", "band": {"right": -3.0, "left": -2.0}},
                {"label": "obstacle", "polygon": [[15.0, -3.0], [19.0, -3.0], [19.0, -0.8], [15.0, -0.8]]},
            ],
        }
    )


@pytest.mark.parametrize(("solver", "long"), [("active-set", 2000.0), ("osqp", 400.0)])
def test_tolerances_mean_the_same_on_short_and_long_roads(solver: str, long: float) -> None:
    """The same stopped vehicle 15 m ahead on a 60 m and on a long road: both solved, and the path
    past the vehicle agrees within 2 mm (the SQP tolerance is 10 mm), so no tolerance grows with
    the number of stations."""
    cfg = PlannerSettings(qp_solver=solver)
    short, far = (busplan.plan(_straight_with_vehicle(L), cfg) for L in (60.0, long))
    assert short.solved and far.solved, (short.message, far.message)
    assert short.path is not None and far.path is not None
    k = int(30.0 / cfg.step)
    assert np.abs(short.path.e_y[:k] - far.path.e_y[:k]).max() <= 2e-3
    assert abs(short.verdict.min_clearance - far.verdict.min_clearance) <= 2e-3  # type: ignore[union-attr]


# ---------------------------------------------------------------------- files
def test_atomic_write_leaves_the_old_file_when_the_writer_is_interrupted(tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    out.write_text('{"old": true}\n')

    def half(fh: Any) -> None:
        fh.write(b'{"new": ')
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(out, half)
    assert out.read_text() == '{"old": true}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"], "a temporary file was left"


def test_cli_plan_interrupted_before_the_rename_leaves_the_old_plan(tmp_path: Path) -> None:
    """The plan file is written next to its target and renamed: interrupting the rename (the last
    step) leaves the previous plan intact and no temporary file."""
    scenario = tmp_path / "s.toml"
    shutil.copy(EXAMPLE, scenario)
    out = tmp_path / "plan.json"
    out.write_text('{"previous": "plan"}\n')
    prelude = "import os\ndef _stop(*a, **k):\n    raise KeyboardInterrupt\nos.replace = _stop\n"
    r = busplan_cli("plan", scenario, "-o", out, prelude=prelude)
    assert r.returncode != 0
    assert out.read_text() == '{"previous": "plan"}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json", "s.toml"]


def test_cli_never_overwrites_an_input_file(tmp_path: Path) -> None:
    """-o or --plot naming the scenario, a hard link or a symlink to it: exit 2, the file untouched."""
    scenario = tmp_path / "s.toml"
    shutil.copy(EXAMPLE, scenario)
    before = digest(scenario)
    (tmp_path / "link.png").symlink_to(scenario)
    os.link(scenario, tmp_path / "hard.json")
    for args in (
        ("plan", scenario, "-o", scenario),
        ("plan", scenario, "-o", tmp_path / "plan.json", "--plot", tmp_path / "hard.json"),
        ("show", scenario, "-o", tmp_path / "link.png"),
    ):
        r = busplan_cli(*args)
        assert r.returncode == 2, (args, r.stderr)
        assert "refusing to overwrite" in r.stderr and "Traceback" not in r.stderr
        assert digest(scenario) == before
    assert not (tmp_path / "plan.json").exists()


def test_cli_missing_or_directory_input_is_a_clear_error(tmp_path: Path) -> None:
    """A missing path, a directory, or a path through a file: exit 2 with `error: PATH: why`."""
    (tmp_path / "file.toml").write_text("x = 1\n")
    for args, words in (
        (("check", tmp_path / "missing.toml"), "no such file"),
        (("check", tmp_path), "is a directory"),
        (("check", tmp_path / "file.toml" / "inner.toml"), "Not a directory"),
        (("plan", tmp_path / "missing.toml", "-o", tmp_path / "p.json"), "no such file"),
        (("show", tmp_path, "-o", tmp_path / "fig.png"), "is a directory"),
        (("verify", EXAMPLE, tmp_path / "none.json"), "no such file"),
    ):
        r = busplan_cli(*args)
        assert r.returncode == 2, (args, r.stderr)
        assert r.stderr.startswith("error: ") and words in r.stderr and "Traceback" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.toml"]


def _nobody_can_run_python() -> bool:
    if os.geteuid() != 0 or shutil.which("runuser") is None:
        return False
    r = subprocess.run(["runuser", "-u", "nobody", "--", sys.executable, "-c", "pass"], capture_output=True)
    return r.returncode == 0


NOBODY = pytest.mark.skipif(
    not _nobody_can_run_python(),
    reason="needs root and `runuser -u nobody` able to run this interpreter (here the virtualenv's "
    "Python lives under /root, which nobody cannot enter); as root, chmod does not make a file "
    "unreadable, so the simulated-permission tests below stand in",
)


@NOBODY
def test_cli_unreadable_input_as_nobody(tmp_path: Path) -> None:  # pragma: no cover - environment
    scenario = tmp_path / "s.toml"
    shutil.copy(EXAMPLE, scenario)
    scenario.chmod(0o600)
    tmp_path.chmod(0o755)
    r = subprocess.run(
        ["runuser", "-u", "nobody", "--", sys.executable, "-m", "busplan.cli", "check", str(scenario)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "permission denied" in r.stderr


def test_cli_unreadable_input_is_a_clear_error(tmp_path: Path) -> None:
    """As root no file is unreadable, so the read is made to fail as it would for another user."""
    scenario = tmp_path / "s.toml"
    shutil.copy(EXAMPLE, scenario)
    prelude = (
        "import pathlib\n"
        f"_target = {str(scenario)!r}\n"
        "_read = pathlib.Path.read_bytes\n"
        "def _denied(self):\n"
        "    if str(self) == _target:\n"
        "        raise PermissionError(13, 'Permission denied', str(self))\n"
        "    return _read(self)\n"
        "pathlib.Path.read_bytes = _denied\n"
    )
    r = busplan_cli("plan", scenario, "-o", tmp_path / "plan.json", prelude=prelude)
    assert r.returncode == 2, r.stderr
    assert "permission denied" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "plan.json").exists()


def test_cli_unwritable_output_is_a_clear_error(tmp_path: Path) -> None:
    """A missing output directory, an output that is a directory, and a directory the process may
    not write into (simulated: root may write anywhere): exit 2, nothing written."""
    scenario = tmp_path / "s.toml"
    shutil.copy(EXAMPLE, scenario)
    for out, words in ((tmp_path / "nodir" / "plan.json", "does not exist"), (tmp_path, "is a directory")):
        r = busplan_cli("plan", scenario, "-o", out)
        assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr, (out, r.stderr)
    prelude = (
        "import tempfile\n"
        "def _denied(*a, **k):\n"
        "    raise PermissionError(13, 'Permission denied')\n"
        "tempfile.mkstemp = _denied\n"
    )
    r = busplan_cli("plan", scenario, "-o", tmp_path / "plan.json", prelude=prelude)
    assert r.returncode == 2 and "cannot write" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "plan.json").exists()


def test_cli_exit_2_writes_nothing(tmp_path: Path) -> None:
    """Exit 2 (a user error) writes nothing: every output path is checked before planning."""
    r = busplan_cli("plan", EXAMPLE, "-o", tmp_path / "ok.json", "--plot", tmp_path / "nodir" / "fig.png")
    assert r.returncode == 2
    assert not (tmp_path / "ok.json").exists()


def test_plan_file_permissions_follow_the_umask(tmp_path: Path) -> None:
    """The atomic write (a private temporary file, renamed) still gives the plan file the mode a
    plain open() would: 0666 less the umask."""
    r = busplan_cli("plan", EXAMPLE, "-o", tmp_path / "plan.json", prelude="import os\nos.umask(0o022)\n")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "plan.json").stat().st_mode & 0o777 == 0o644


# ---------------------------------------------------------------------- the campaign
def test_campaign_reports_counts_violations_and_replayable_case_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A small campaign (one case made to violate): report.json and report.md, a status count per
    case, the violating case's scenario saved and replayable with `busplan plan`."""
    real = fz.check_plan

    def one_violation(
        scenario: busplan.Scenario, result: busplan.Plan, *, elapsed: float
    ) -> list[fz.Violation]:
        found = real(scenario, result, elapsed=elapsed)
        return (
            [*found, fz.Violation("false_solved", "planted")] if scenario.name.endswith("000001") else found
        )

    monkeypatch.setattr(fz, "check_plan", one_violation)
    seen: list[int] = []
    report = fz.run_campaign(3, 5, tmp_path / "out", progress=lambda done, *_: seen.append(done))
    assert seen == [1, 2, 3] and report["complete"] and report["cases_run"] == 3
    assert sum(report["status_counts"].values()) == 3
    planted = [v for v in report["violations"] if v["text"] == "planted"]
    assert len(planted) == 1 and planted[0]["case"] == 1 and report["false_solved"] >= 1
    assert json.loads((tmp_path / "out" / "report.json").read_text()) == json.loads(json.dumps(report))
    assert 'false "solved"' in (tmp_path / "out" / "report.md").read_text()
    assert len((tmp_path / "out" / "cases.jsonl").read_text().splitlines()) == 3
    case = tmp_path / "out" / "case-000001.json"
    r = busplan_cli("plan", case)
    assert r.returncode in (0, 1) and r.stdout.startswith("fuzz-s5-000001: "), r.stderr


def test_campaign_records_crashes_and_hangs(monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(scenario: busplan.Scenario) -> busplan.Plan:
        raise ZeroDivisionError("planted")

    monkeypatch.setattr(fz, "run_plan", boom)
    res = fz.run_case(0, 0)
    assert res.status == "crash" and res.violations[0].kind == "crash" and "ZeroDivisionError" in res.message

    def stuck(scenario: busplan.Scenario) -> busplan.Plan:
        time.sleep(5.0)
        raise AssertionError("not interrupted")

    monkeypatch.setattr(fz, "run_plan", stuck)
    monkeypatch.setattr(fz, "HANG_LIMIT", 0.2)
    t0 = time.perf_counter()
    res = fz.run_case(0, 0)
    assert res.status == "hang" and time.perf_counter() - t0 < 5.0  # interrupted, not slept out


def test_fuzz_cli_out_errors_exit_2(tmp_path: Path) -> None:
    afile = tmp_path / "file"
    afile.write_text("x")
    for out in (afile, afile / "sub"):
        r = busplan_cli("fuzz", "--n", "1", "--out", out)
        assert r.returncode == 2 and r.stderr.startswith("error: ") and "Traceback" not in r.stderr, r.stderr


def test_fuzz_cli_runs_a_small_campaign(tmp_path: Path) -> None:
    r = busplan_cli("fuzz", "--n", "2", "--seed", "3", "--out", tmp_path / "fz")
    assert r.returncode in (0, 1), r.stderr
    assert "fuzz 2/2" in r.stderr and "2 scenarios" in r.stdout
    report = json.loads((tmp_path / "fz" / "report.json").read_text())
    assert report["cases_run"] == 2 and report["command"].startswith("busplan fuzz --n 2 --seed 3")
    assert (r.returncode == 1) == bool(report["violations"])
