"""The judge's own view of a scenario's space: the world's labelling of the scenario's polygons
(:func:`busplan.world.space.labelled_space`, never the planner's) and the judge's prepared regions of
it, made once per scenario object and kept in the scenario's memo.

A plan of a scenario whose judged space is not made yet starts making it in a background thread
(:func:`start_judged_space`) while it plans: the labelling is GEOS's work, which runs without the
interpreter's lock, so on a second core it costs the plan nothing, and a plan with a time limit
does not wait for it past its deadline (GEOS cannot be interrupted; on a freshly generated road the
labelling can take tens of milliseconds).
"""

from __future__ import annotations

import math
import threading
import time
from functools import cached_property

from busplan.core.errors import TimeLimitError
from busplan.judge.geometry import Region
from busplan.world.scenario import Scenario
from busplan.world.space import LabelledSpace, labelled_space


class JudgedSpace:
    """A scenario's labelled space and the judge's regions of it.

    space: the labelled space of the scenario's regions (sweepable counted as sweepable).
    allowed, drivable, binary_allowed: the judge's prepared regions of ``space.allowed``,
    ``space.drivable`` and, for the binary labelling, of the drivable space as the allowed one;
    each prepared on first use.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.space: LabelledSpace = labelled_space(scenario.regions)

    @cached_property
    def allowed(self) -> Region:
        """The judge's region of ``space.allowed`` (where the body may be)."""
        return Region(self.space.allowed)

    @cached_property
    def drivable(self) -> Region:
        """The judge's region of ``space.drivable`` (where the wheels may be)."""
        return Region(self.space.drivable)

    def allowed_for(self, sweepable_is_obstacle: bool) -> Region:
        """The region the body must stay in: drivable space under the binary labelling, else allowed."""
        return self.drivable if sweepable_is_obstacle else self.allowed


class _Making:
    """A judged space being made in a background thread: the result, or the exception it raised."""

    def __init__(self, scenario: Scenario) -> None:
        self.done = threading.Event()
        self.result: JudgedSpace | None = None
        self.error: BaseException | None = None
        self._scenario = scenario

    def run(self) -> None:
        try:
            self.result = JudgedSpace(self._scenario)
            self._scenario.memo[JudgedSpace] = self.result
        except BaseException as exc:  # handed to whoever waits for it
            self.error = exc
        finally:
            del self._scenario
            self.done.set()


def start_judged_space(scenario: Scenario) -> None:
    """Start making the judge's space of ``scenario`` in a daemon thread, unless it is made or being
    made already; :func:`judged_space` then waits for it."""
    memo = scenario.memo
    if JudgedSpace in memo or _Making in memo:
        return
    making = _Making(scenario)
    if memo.setdefault(_Making, making) is making:
        threading.Thread(target=making.run, name="busplan-judged-space", daemon=True).start()


def judged_space(scenario: Scenario, deadline: float = math.inf) -> JudgedSpace:
    """The judge's space of ``scenario``, made on the first call for this scenario object (or by the
    thread :func:`start_judged_space` started, waited for) and kept in its memo (two threads judging
    at once may both make it; either result is the same). Raises :class:`TimeLimitError` if that
    thread has not finished by ``deadline`` (a ``time.perf_counter()`` value), and what it raised if it
    failed."""
    found = scenario.memo.get(JudgedSpace)
    if isinstance(found, JudgedSpace):
        return found
    making = scenario.memo.get(_Making)
    if isinstance(making, _Making):
        left = deadline - time.perf_counter()
        if not making.done.wait(None if math.isinf(left) else max(left, 0.0)):
            raise TimeLimitError("time limit reached while the judge's labelled space was being made")
        if making.error is not None:
            raise making.error
        assert making.result is not None
        return making.result
    made = JudgedSpace(scenario)
    scenario.memo[JudgedSpace] = made
    return made
