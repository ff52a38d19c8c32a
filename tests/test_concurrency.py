"""Plans share no mutable state: the seven examples planned from 4 threads at once, and from 2
processes at once, give exactly (to the bit) the results of planning them one after the other."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import busplan

EXAMPLES = sorted((Path(__file__).resolve().parent.parent / "examples").glob("*.toml"))

Outcome = tuple[str, str, int, tuple[float, ...], tuple[float, ...], tuple[float, ...], float]


def plan_example(path: Path) -> Outcome:
    """Status, message, SQP iterations, the path (x, y, heading) and the judge's clearance of one
    example, planned in a planning session (one BLAS thread: the same arithmetic in every thread)."""
    scenario = busplan.load_scenario(path)
    with busplan.planning_session():
        p = busplan.plan(scenario)
    assert p.path is not None and p.verdict is not None
    return (
        p.status.value,
        p.message,
        len(p.iterations),
        tuple(p.path.x.tolist()),
        tuple(p.path.y.tolist()),
        tuple(p.path.heading.tolist()),
        p.verdict.min_clearance,
    )


def test_threads_and_processes_plan_exactly_as_one_after_the_other() -> None:
    """Every example solved; 4 threads planning concurrently (twice over each example, in an order
    that makes different plans overlap) and 2 spawned processes give the sequential results exactly."""
    sequential = [plan_example(p) for p in EXAMPLES]
    assert all(o[0] == "solved" for o in sequential)
    order = EXAMPLES + EXAMPLES[::-1]
    # the session of the thread that starts the workers holds for them (BLAS's thread count is set
    # from it; each worker's own session nests in it)
    with busplan.planning_session(), ThreadPoolExecutor(max_workers=4) as pool:
        threaded = list(pool.map(plan_example, order))
    assert threaded == sequential + sequential[::-1]
    with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn")) as pool:
        processes = list(pool.map(plan_example, EXAMPLES))
    assert processes == sequential
