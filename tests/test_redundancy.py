"""The point rows a station's other rows imply: dropped only when implied, and the plan unchanged."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog
from shapely.geometry import Polygon, box

import busplan
from busplan.planning import sqp
from busplan.planning.redundancy import redundant_bounds

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def random_station(rng: np.random.Generator, p: int) -> tuple[np.ndarray, ...]:
    """One station's rows l ≤ a e_y + b e_ψ ≤ u like a bus's: a near 1, b from the rear to the front
    bumper [m], the bounds a corridor of a few metres with a wall that varies along the body."""
    a = rng.uniform(0.8, 1.2, p)
    b = np.sort(rng.uniform(-3.5, 9.0, p))
    centre = rng.normal(0.0, 0.3, p)
    lo = centre - rng.uniform(0.5, 2.5, p)
    hi = centre + rng.uniform(0.5, 2.5, p)
    return a, b, lo, hi


Plane = tuple[float, float, float]


def halfplanes(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> list[Plane]:
    """(g_y, g_ψ, h) of every finite one-sided bound, g·v ≤ h."""
    out = [(float(x), float(y), float(u)) for x, y, u in zip(a, b, hi, strict=True) if np.isfinite(u)]
    out += [(-float(x), -float(y), -float(e)) for x, y, e in zip(a, b, lo, strict=True) if np.isfinite(e)]
    return out


def polygon(planes: list[Plane], reach: float = 1e3) -> Polygon:
    """∩ of the half-planes within a box, by shapely (an independent construction)."""
    poly = box(-reach, -reach, reach, reach)
    for gy, gp, h in planes:
        # the half-plane as a large polygon: the line's points ± a far offset along the normal side
        n = np.array([gy, gp]) / np.hypot(gy, gp)
        t = np.array([-n[1], n[0]])
        foot = n * h / np.hypot(gy, gp)
        far = 10 * reach
        poly = poly.intersection(
            Polygon([foot + far * t, foot - far * t, foot - far * t - far * n, foot + far * t - far * n])
        )
    return poly


@pytest.mark.parametrize("seed", range(20))
def test_every_dropped_bound_is_implied_and_the_polygon_is_the_same(seed: int) -> None:
    """Each dropped bound: the LP max of its row over the other rows stays below it. The polygon of
    the rows kept is the polygon of all rows (shapely, symmetric difference of zero area), and a
    bound the LP finds 1 mm inside is dropped (the test finds what it should, not only nothing)."""
    rng = np.random.default_rng(seed)
    p = int(rng.integers(6, 40))
    a, b, lo, hi = random_station(rng, p)
    drop_lo, drop_hi = redundant_bounds(a[None], b[None], lo[None], hi[None], np.ones((1, p), bool))
    drop_lo, drop_hi = drop_lo[0], drop_hi[0]
    every = halfplanes(a, b, lo, hi)
    kept = halfplanes(a, b, np.where(drop_lo, -np.inf, lo), np.where(drop_hi, np.inf, hi))
    full = polygon(every)
    assert not full.is_empty
    assert full.symmetric_difference(polygon(kept)).area <= 1e-9 * full.area
    for k in range(p):
        for sign, bound, dropped in ((1.0, hi[k], drop_hi[k]), (-1.0, lo[k], drop_lo[k])):
            others = [pl for pl in every if pl != (sign * a[k], sign * b[k], sign * bound)]
            lp = linprog(
                -sign * np.array([a[k], b[k]]),
                A_ub=np.array([pl[:2] for pl in others]),
                b_ub=np.array([pl[2] for pl in others]),
                bounds=[(None, None), (None, None)],
            )
            assert lp.status == 0
            reach = -lp.fun  # max of the row (in its own sign) over the other rows
            slack = sign * bound - reach
            if dropped:
                assert slack > 0.0
            elif slack > 1e-3:
                pytest.fail(f"bound {k} ({'upper' if sign > 0 else 'lower'}) is {slack:.4f} inside, kept")


def test_a_station_whose_rows_leave_a_direction_free_keeps_them_all() -> None:
    """All points with one b: the strips are parallel, the polygon unbounded along them."""
    p = 5
    a, b = np.ones((1, p)), np.full((1, p), 2.0)
    lo, hi = -np.arange(1.0, p + 1.0)[None], np.arange(1.0, p + 1.0)[None]
    drop_lo, drop_hi = redundant_bounds(a, b, lo, hi, np.ones((1, p), bool))
    assert not drop_lo.any() and not drop_hi.any()


def test_an_empty_station_keeps_its_rows_and_unused_rows_neither_drop_nor_cut() -> None:
    """Contradictory rows (e_y ≤ −1 and e_y ≥ 1) keep everything: the QP must see them to prove
    infeasibility. A row marked unused stays, and does not make another row redundant."""
    a, b = np.ones((1, 3)), np.array([[0.0, 0.0, 5.0]])
    lo, hi = np.array([[1.0, -10.0, -10.0]]), np.array([[10.0, -1.0, 10.0]])
    drop_lo, drop_hi = redundant_bounds(a, b, lo, hi, np.ones((1, 3), bool))
    assert not drop_lo.any() and not drop_hi.any()
    b = np.array([[0.0, 1.0, 5.0]])
    # rows 0 and 2 bound a parallelogram; row 1 (b = 1, far outside) is implied, unless unused
    lo, hi = np.array([[-1.0, -5.0, -1.0]]), np.array([[1.0, 5.0, 1.0]])
    drop_lo, drop_hi = redundant_bounds(a, b, lo, hi, np.ones((1, 3), bool))
    assert drop_lo[0].tolist() == [False, True, False] and drop_hi[0].tolist() == [False, True, False]
    drop_lo, drop_hi = redundant_bounds(a, b, lo, hi, np.array([[True, False, True]]))
    assert not drop_lo.any() and not drop_hi.any()
    drop_lo, drop_hi = redundant_bounds(a, b, lo, hi, np.array([[False, True, True]]))
    assert not drop_lo[0, 0] and not drop_hi[0, 0]


@pytest.mark.parametrize("name", ["right_turn.toml", "tight_passage.toml", "u_road.toml"])
def test_the_plan_is_the_one_without_dropping(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Dropping implied bounds leaves the feasible set, so every SQP iterate and the path are those
    of the planner that keeps every row (to the QP's rounding), and it does drop most of them."""
    scenario = busplan.load_scenario(EXAMPLES / name)
    freed: list[int] = []
    real = sqp.drop_implied_bounds

    def counting(*args: object) -> int:
        freed.append(real(*args))  # type: ignore[arg-type]
        return freed[-1]

    monkeypatch.setattr(sqp, "drop_implied_bounds", counting)
    dropping = busplan.plan(scenario)
    monkeypatch.setattr(sqp, "drop_implied_bounds", lambda *args: 0)
    keeping = busplan.plan(scenario)
    assert dropping.status is keeping.status is busplan.PlanStatus.SOLVED
    assert len(dropping.iterations) == len(keeping.iterations)
    assert np.max(np.abs(dropping.path.y - keeping.path.y)) <= 1e-6
    assert np.max(np.abs(dropping.path.x - keeping.path.x)) <= 1e-6
    for mine, theirs in zip(dropping.iterations, keeping.iterations, strict=True):
        assert mine.cost == pytest.approx(theirs.cost, rel=1e-7, abs=1e-9)
    assert min(freed) > 0
