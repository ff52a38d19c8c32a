"""The judge's space made beside a plan (busplan.judge.space): the same space, made once, waited for
until a deadline, its failure handed on, and a time-limited plan that does not wait for it."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
import shapely

import busplan
import busplan.judge.space as judge_space
from busplan.core.errors import TimeLimitError
from busplan.judge.space import JudgedSpace, judged_space, start_judged_space
from busplan.world.space import labelled_space

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _scenario() -> busplan.Scenario:
    return busplan.load_scenario(EXAMPLES / "right_turn.toml")


def _held(monkeypatch: pytest.MonkeyPatch) -> tuple[threading.Event, list[int]]:
    """Make the judge's labelling wait for the returned event; the list counts the labellings."""
    gate, calls = threading.Event(), []

    def held_labelling(regions: object, **kw: bool) -> object:
        calls.append(1)
        assert gate.wait(30.0)
        return labelled_space(regions, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(judge_space, "labelled_space", held_labelling)
    return gate, calls


def test_the_space_made_in_the_background_is_the_one_made_in_place() -> None:
    """The thread's space is kept in the memo and equals the space made directly."""
    sc = _scenario()
    start_judged_space(sc)
    start_judged_space(sc)  # made or being made: no second thread
    made = judged_space(sc)
    assert judged_space(sc) is made and sc.memo[JudgedSpace] is made
    direct = JudgedSpace(_scenario())
    for a, b in ((made.space.allowed, direct.space.allowed), (made.space.drivable, direct.space.drivable)):
        assert shapely.equals_exact(a, b, tolerance=0.0)


def test_a_deadline_passed_before_the_space_is_made_is_a_time_limit(monkeypatch: pytest.MonkeyPatch) -> None:
    """While the thread works, a caller with a deadline gets TimeLimitError at the deadline; later
    callers get the space, made once."""
    gate, calls = _held(monkeypatch)
    sc = _scenario()
    start_judged_space(sc)
    with pytest.raises(TimeLimitError, match="labelled space"):
        judged_space(sc, deadline=time.perf_counter())
    gate.set()
    made = judged_space(sc)
    start_judged_space(sc)
    assert judged_space(sc) is made and len(calls) == 1


def test_the_thread_s_failure_reaches_the_caller(monkeypatch: pytest.MonkeyPatch) -> None:
    """An exception of the background labelling is raised where the space is asked for."""

    def broken(regions: object, **kw: bool) -> object:
        raise ValueError("no such polygon")

    monkeypatch.setattr(judge_space, "labelled_space", broken)
    sc = _scenario()
    start_judged_space(sc)
    with pytest.raises(ValueError, match="no such polygon"):
        judged_space(sc)


def test_a_time_limited_plan_does_not_wait_for_the_judge_s_space(monkeypatch: pytest.MonkeyPatch) -> None:
    """A plan with a time limit whose judge's space is still being made at its deadline returns, not
    verified, while the space is still being made; once it is made, the same plan is judged."""
    gate, _ = _held(monkeypatch)
    sc = _scenario()
    cfg = busplan.PlannerSettings(time_limit=1.0)
    try:
        late = busplan.plan(sc, cfg)
        assert not sc.memo[judge_space._Making].done.is_set()
    finally:
        gate.set()
    assert late.status is busplan.PlanStatus.NOT_CONVERGED and not late.verified
    assert "judge" in late.message and "labelled space" in late.message
    judged = busplan.plan(sc, cfg)
    assert judged.status is busplan.PlanStatus.SOLVED and judged.verified
