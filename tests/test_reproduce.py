"""The paper's qualitative claims hold on the bundled scenarios (issue 5). The exact numbers depend on
geometry the paper does not give; the claims are checked with the Cartesian judge's measurements."""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

from typer.testing import CliRunner

from busplan.cli.app import app
from busplan.cli.reproduce import table
from busplan.tools import reproduce


@cache
def results() -> dict[str, dict[str, Any]]:
    return reproduce.run_all()


def test_arc_circle_uses_the_u_road_much_better_than_lima2017() -> None:
    u = results()["u_road"]
    assert u["arc_circle_status"] == "solved" and u["lima2017_status"] == "solved"
    arc, lima = u["arc_circle_min_corner_distance"], u["lima2017_min_corner_distance"]
    assert 0.0 <= arc < lima / 3


def test_wheelbase_constraint_and_overhang_cost_reduce_exit_and_swept_area() -> None:
    t = results()["turn"]
    runs = [t["none"], t["wheelbase"], t["wheelbase_overhang"]]
    assert all(r["status"] == "solved" for r in runs)
    exits = [r["max_exit"] for r in runs]
    areas = [r["swept_area_outside"] for r in runs]
    assert exits[0] > exits[1] > exits[2] > 0
    assert areas[0] > areas[1] > areas[2] > 0
    assert t["none"]["wheel_exit"] > 0.05 and t["wheelbase"]["wheel_exit"] <= 1e-3


def test_closed_form_lane_width_approximates_the_exact_wheelbase_sweep() -> None:
    """Lima 2017's W = (l² + 4w² + 4ρw)/(4(ρ + w)) is the first-order form of the exact half-width a
    lane needs so the wheelbase of a bus on radius ρ fits: with the inner edge at ρ − w, the outer front
    wheel reaches sqrt((ρ + w)² + l²), so 2W = sqrt((ρ + w)² + l²) − (ρ − w)."""
    from busplan.core.vehicle import Bus

    bus = Bus()
    w, ell = bus.half_width, bus.wheelbase
    for rho in (10.0, 25.0, 60.0):
        exact = 0.5 * (((rho + w) ** 2 + ell**2) ** 0.5 - (rho - w))
        est = reproduce.steady_turn_estimate(bus, rho, 0.0)["min_lane_half_width"]
        assert est >= exact - 1e-12  # first order in l/ρ, from above
        assert est - exact < 0.05 * (ell / rho) ** 2 * ell


def test_tight_passage_needs_three_labels() -> None:
    tp = results()["tight_passage"]
    assert tp["with_sweepable"] == "solved"
    assert tp["binary_labelling"] == "infeasible"
    assert "s =" in tp["binary_diagnosis"]
    assert tp["max_overhang_exit"] > 0.1


def test_early_sqp_iterates_clip_the_obstacle_and_the_last_does_not() -> None:
    sq = results()["sqp_convergence"]
    assert sq["status"] == "solved"
    pen = sq["front_right_corner_penetration"]
    assert pen[0] > 0.05 and pen[-1] == 0.0
    assert sq["body_penetration"][-1] == 0.0


def test_reproduce_command_writes_results_figures_and_table(tmp_path: Path, monkeypatch: Any) -> None:
    monkeypatch.setattr(reproduce, "run_all", lambda progress=None: results())
    r = CliRunner().invoke(app, ["reproduce", "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    data = json.loads((tmp_path / "results.json").read_text())
    assert set(data) == {"u_road", "turn", "tight_passage", "sqp_convergence"}
    assert data["u_road"]["paper"] == {"lima2017": 0.51, "arc_circle": 0.06}
    for name in ("u_road", "turn", "tight_passage", "sqp_convergence"):
        assert (tmp_path / f"reproduce_{name}.png").stat().st_size > 10_000
        assert (tmp_path / f"reproduce_{name}.svg").exists()
    assert (tmp_path / "table.md").read_text() == table(data)
