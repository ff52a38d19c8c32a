"""The interior-point prediction of a long QP's active set (busplan.qp.interior): the exact
optimum it leads to equals the dual method's from the empty set, on random QPs and on a long
planning problem, its iteration count does not grow with the road, and an infeasible QP still ends
with the exact method's certificate."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from shapely.geometry import LineString

import busplan
from busplan.core.geometry import ReferencePath
from busplan.core.vehicle import Bus
from busplan.qp import active_set
from busplan.qp.active_set import DualActiveSet
from busplan.world.scenario import Label, Region, Scenario, StartState
from test_active_set import check_kkt, random_qp


@pytest.mark.parametrize("seed", range(8))
def test_the_prediction_is_proved_optimal_and_equals_the_dual_methods_optimum(
    seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    P, q, A, lo, up = random_qp(seed, n=60, m=150)
    exact = DualActiveSet(P, A).solve(A.data.copy(), lo, up, q)
    assert exact.status == "solved" and exact.iterations > 0
    monkeypatch.setattr(active_set, "INTERIOR_FROM", 0)
    solver = DualActiveSet(P, A)
    res = solver.solve(A.data.copy(), lo, up, q)
    assert solver.interior is not None and solver.interior.converged
    assert res.status == "solved"
    assert res.iterations == 0  # proved by the shortcut's tries: no dual step was needed
    check_kkt(P, q, A, lo, up, res.x, res.y)
    np.testing.assert_allclose(res.x, exact.x, atol=1e-8)
    # every row with a clearly positive multiplier in the exact answer was predicted active
    strong = {(int(r), int(s)) for r, s in zip(exact.active_rows, exact.active_sides, strict=True)
              if abs(exact.y[r]) > 1e-6}  # fmt: skip
    assert strong <= set(zip(res.active_rows.tolist(), res.active_sides.tolist(), strict=True))


def test_an_infeasible_qp_still_gets_the_exact_methods_certificate(monkeypatch: pytest.MonkeyPatch) -> None:
    P = sp.triu(sp.eye(2, format="csc"), format="csc")
    A = sp.csc_matrix(np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]))
    lo = np.array([1.0, -np.inf, 1.0])
    up = np.array([np.inf, 1.0, np.inf])  # x₀ ≥ 1, x₁ ≥ 1, x₀ + x₁ ≤ 1
    monkeypatch.setattr(active_set, "INTERIOR_FROM", 0)
    solver = DualActiveSet(P, A)
    res = solver.solve(A.data.copy(), lo, up, np.zeros(2))
    assert res.status == "primal infeasible"
    assert solver.interior is None  # no active set predicted: the iterates do not converge
    y = res.y
    assert np.abs(A.T @ y).max() <= 1e-9
    assert float(up[y > 0] @ y[y > 0] + lo[y < 0] @ y[y < 0]) < 0.0  # Farkas: uᵀy⁺ + lᵀy⁻ < 0


def sine_road(length: float) -> Scenario:
    """A road 5 m wide whose centreline's curvature is 0.04·sin(2πs/120 m) [1/m], from s = 0 to
    ``length`` [m], its drivable band 10 m longer at each end."""
    s = np.arange(-10.0, length + 20.0, 0.25)
    period, amplitude = 120.0, 0.04
    heading = -amplitude * period / (2 * np.pi) * np.cos(2 * np.pi * s / period)
    # the centreline by the trapezoidal rule on a 0.25 m grid (chord error ≪ the 5 mm margins)
    step = np.diff(s)
    x = np.concatenate([[0.0], np.cumsum(step * 0.5 * (np.cos(heading[1:]) + np.cos(heading[:-1])))])
    y = np.concatenate([[0.0], np.cumsum(step * 0.5 * (np.sin(heading[1:]) + np.sin(heading[:-1])))])
    x0, y0 = np.interp(0.0, s, x), np.interp(0.0, s, y)
    centre = np.c_[x - x0, y - y0]
    inside = (s >= 0.0) & (s <= length)
    ref = ReferencePath.from_points(centre[inside][::4])
    road = LineString(centre).buffer(2.5, cap_style="flat")
    return Scenario(f"sine-{length:g}", Bus(), ref, (Region(Label.DRIVABLE, road, "road"),), StartState())


def test_a_long_plan_is_the_same_with_and_without_the_prediction(monkeypatch: pytest.MonkeyPatch) -> None:
    sc = sine_road(400.0)
    seen: list[DualActiveSet] = []
    original = active_set.DualActiveSet.solve

    def recording(self: DualActiveSet, *args: object, **kw: object) -> active_set.ActiveSetResult:
        seen.append(self)
        return original(self, *args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(active_set.DualActiveSet, "solve", recording)
    predicted = busplan.plan(sc)
    assert seen[0].n >= active_set.INTERIOR_FROM and seen[0].interior is not None
    assert predicted.iterations[0].qp_iterations == 0  # the first QP: proved from the prediction
    monkeypatch.setattr(active_set, "INTERIOR_FROM", 10**9)
    dual = busplan.plan(sc)
    assert dual.iterations[0].qp_iterations > 100
    assert predicted.status == dual.status == busplan.PlanStatus.SOLVED
    assert predicted.path is not None and dual.path is not None
    np.testing.assert_allclose(predicted.path.x, dual.path.x, atol=1e-7)
    np.testing.assert_allclose(predicted.path.y, dual.path.y, atol=1e-7)
    assert len(predicted.iterations) == len(dual.iterations)


def test_the_iterations_do_not_grow_with_the_road(monkeypatch: pytest.MonkeyPatch) -> None:
    """What makes the method linear in the road's length: a number of iterations that does not grow
    with it (each costs one banded factorisation)."""
    counts = {}
    original = active_set.DualActiveSet._predicted

    def recording(self: DualActiveSet, *args: object) -> object:
        out = original(self, *args)  # type: ignore[arg-type]
        counts.setdefault(length, self.interior.iterations if self.interior else None)
        return out

    monkeypatch.setattr(active_set.DualActiveSet, "_predicted", recording)
    for length in (300.0, 1200.0):
        assert busplan.plan(sine_road(length)).status == busplan.PlanStatus.SOLVED
    assert counts[300.0] is not None and counts[1200.0] is not None
    assert counts[1200.0] <= counts[300.0] + 3
