"""The anchors at which the body points read their corridor bounds: spans that follow ŝ, widen where a
point swings back, and narrow again when a widened span may be what makes a QP infeasible."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import busplan
import busplan.planning.anchors as anchors_module
from busplan.planning.anchors import ANCHOR_SLACK, SPAN_CELLS, Anchors

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CELL = 0.1


def one_point(s: float) -> Anchors:
    return Anchors.first(np.array([[s]]), np.array([s]), None, 0.5)


def span(a: Anchors) -> tuple[float, float, float]:
    return float(a.lo[0, 0]), float(a.at[0, 0]), float(a.hi[0, 0])


def test_a_span_stays_while_s_hat_is_within_delta_and_moves_one_anchor_wide() -> None:
    a = one_point(10.0)
    a.follow(np.array([[10.0 + 0.9 * ANCHOR_SLACK * CELL]]), CELL)
    assert span(a) == (10.0, 10.0, 10.0)
    a.follow(np.array([[10.2]]), CELL)
    assert span(a) == (10.2, 10.2, 10.2)
    a.follow(np.array([[10.4]]), CELL)  # on in the same direction: moved, not widened
    assert span(a) == (10.4, 10.4, 10.4)
    np.testing.assert_allclose(a.reach(CELL), ([[10.4 - 0.05]], [[10.4 + 0.05]]))


def test_a_point_that_swings_back_reads_its_bounds_over_both_places() -> None:
    a = one_point(10.0)
    a.follow(np.array([[10.2]]), CELL)
    a.follow(np.array([[10.0]]), CELL)  # back: the span of both
    assert span(a) == (10.0, 10.0, 10.2)
    for s in (10.2, 10.0, 10.1, 10.25):  # the swing goes on inside the span (and its δ): it stays
        a.follow(np.array([[s]]), CELL)
        assert span(a) == (10.0, 10.0, 10.2)
    a.follow(np.array([[10.3]]), CELL)  # out of it against the last move (10.2 → 10.0): still swinging
    assert span(a) == (10.0, 10.3, 10.3)
    a.follow(np.array([[10.5]]), CELL)  # onwards, in the same direction: one anchor wide again
    assert span(a) == (10.5, 10.5, 10.5)


def test_a_swing_wider_than_the_cap_moves_the_span() -> None:
    a = one_point(10.0)
    far = 10.0 + 1.5 * SPAN_CELLS * CELL
    a.follow(np.array([[far]]), CELL)
    a.follow(np.array([[10.0]]), CELL)
    assert span(a) == (10.0, 10.0, 10.0)


def test_narrow_makes_every_span_one_anchor_wide_at_its_last_s_hat() -> None:
    a = Anchors.first(np.array([[10.0, 20.0]]), np.array([10.0]), None, 0.5)
    a.follow(np.array([[10.2, 20.3]]), CELL)
    a.follow(np.array([[10.0, 20.6]]), CELL)
    assert a.narrow()
    np.testing.assert_array_equal(a.lo, [[10.0, 20.6]])
    np.testing.assert_array_equal(a.hi, [[10.0, 20.6]])
    assert not a.narrow()


def test_a_narrowed_span_moves_to_s_hat_instead_of_widening_again() -> None:
    """After narrowing, a point whose ŝ is at the far end of its old span moves there one anchor wide
    (the SQP's retry with narrowed spans ends: no span is wide again at the same linearisation)."""
    a = one_point(10.0)
    a.follow(np.array([[10.2]]), CELL)
    a.follow(np.array([[10.0]]), CELL)
    a.follow(np.array([[10.2]]), CELL)  # within the span: it stays, at 10.0 after a move back
    assert span(a) == (10.0, 10.0, 10.2)
    assert a.narrow()
    a.follow(np.array([[10.2]]), CELL)
    assert span(a) == (10.2, 10.2, 10.2)
    assert not a.narrow()


def test_an_earlier_plans_anchors_are_taken_over_at_the_same_stations() -> None:
    s_hat = np.array([[1.0, 2.0], [1.5, 2.5], [2.0, 3.0]])
    stations = np.array([0.5, 1.0, 1.5])
    old_s = np.array([1.0, 1.5, 2.0])  # stations 1.0 and 1.5 are shared
    at = np.vstack([s_hat[1:] + 0.01, [[9.0, 9.0]]])  # the old plan's, at its stations
    stacked = np.stack([at, at - 0.1, at + 0.2], axis=-1)
    a = Anchors.first(s_hat, stations, (old_s, stacked), 0.5)
    np.testing.assert_array_equal(a.at, [[1.0, 2.0], *at[:2]])
    np.testing.assert_array_equal(a.hi[1:], at[:2] + 0.2)
    np.testing.assert_array_equal(a.lo[0], s_hat[0])
    plain = Anchors.first(s_hat, stations, (old_s, at), 0.5)  # the last ŝ alone: one anchor wide
    np.testing.assert_array_equal(plain.lo, plain.at)
    np.testing.assert_array_equal(plain.hi, plain.at)
    for bad in (stacked[:, :1], stacked[..., ::-1]):  # other points; spans not ordered
        np.testing.assert_array_equal(Anchors.first(s_hat, stations, (old_s, bad), 0.5).at, s_hat)


@pytest.fixture(scope="module")
def right_turn() -> busplan.Scenario:
    return busplan.load_scenario(EXAMPLES / "right_turn.toml")


def test_swinging_points_end_the_right_turns_oscillation_without_the_trust_region(
    right_turn: busplan.Scenario, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The bundled right turn swings body points across the curb's corner from one iterate to the
    next: with spans it converges undamped, with one-anchor spans (no widening) only once its trust
    region has been halved, in more iterations; both plans are judged clear."""
    p = busplan.plan(right_turn)
    assert p.solved and p.verified and p.trust_radius == np.inf
    assert p.anchors is not None and p.anchors.shape[-1] == 3
    at, lo, hi = np.moveaxis(p.anchors, -1, 0)
    assert np.all((lo <= at) & (at <= hi)) and np.all(hi - lo <= SPAN_CELLS * CELL + 1e-12)
    assert np.any(hi > lo)
    monkeypatch.setattr(anchors_module, "SPAN_CELLS", 0.0)
    plain = busplan.plan(right_turn)
    assert plain.solved and plain.verified and plain.trust_radius < np.inf
    assert len(p.iterations) < len(plain.iterations)


def test_a_span_that_closes_the_corridor_is_narrowed_not_refused(right_turn: busplan.Scenario) -> None:
    """Spans over the whole stretch the points cover (taken over as a replan's anchors) leave no
    corridor open: the SQP narrows them and plans on to a path the judge finds clear."""
    p = busplan.plan(right_turn)
    assert p.path is not None and p.anchors is not None
    at = p.anchors[..., 0]
    whole = np.stack([at, np.full_like(at, at.min()), np.full_like(at, at.max())], axis=-1)
    wide = busplan.plan(right_turn, warm_anchors=(p.path.s[1:], whole))
    assert wide.solved and wide.verified
