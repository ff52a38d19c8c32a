"""The judge's own view of a scenario's space: the world's labelling of the scenario's polygons
(:func:`busplan.world.space.labelled_space`, never the planner's) and the judge's prepared regions of
it, made once per scenario object and kept in the scenario's memo.
"""

from __future__ import annotations

from functools import cached_property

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


def judged_space(scenario: Scenario) -> JudgedSpace:
    """The judge's space of ``scenario``, made on the first call for this scenario object and kept in
    its memo (two threads judging at once may both make it; either result is the same)."""
    found = scenario.memo.get(JudgedSpace)
    if not isinstance(found, JudgedSpace):
        found = JudgedSpace(scenario)
        scenario.memo[JudgedSpace] = found
    return found
