"""The bounded path search: a safe path found by searching over poses, certified by the judge
(docs/design.md §11).

The planner's last resort before it refuses (:func:`busplan.planning.planner.plan`, with a small
budget) and the engine of the witness search that audits refusals (:mod:`busplan.tools.witness`,
with a large one). It shares nothing with the SQP but the vehicle and the Cartesian judge: no
road-aligned model, no corridors, no body points, no QP. It drives the rear axle forward in the
Cartesian frame along clothoid pieces and keeps the pieces whose body and wheelbase the judge's own
exact rectangle geometry finds clear; a path that reaches the end is handed to
:func:`busplan.judge.verify.verify`, and only a path the judge calls safe is returned.

**Motion.** A state is the rear-axle pose and path curvature (x, y [m], ψ [rad], κ [1/m]). A piece
drives ``piece_length`` ℓ at a constant curvature rate σ ∈ {−σ_max, −σ_max/2, 0, σ_max/2, σ_max}
(``rates`` choices): over each substep h (``substep``) the curvature is held at
κ_k = clip(κ + σ·h·(k+1), ±κ_max) and the pose moves along the exact arc of that curvature,
chord 2 sin(κh/2)/κ in direction ψ + κh/2. The judge interpolates consecutive poses by the arcs
that join them, so it measures exactly these curvatures, and |Δκ|/h ≤ σ_max: every path the search
makes satisfies the bus's curvature and curvature-rate limits by construction (with 0.1 % to spare
for rounding). The first arc keeps the start curvature.

**Clearance.** At every ``check_every``-th substep (and at each piece's end) the wheelbase rectangle
must lie in drivable space and the body rectangle in allowed space, each at least ``margin`` away
from the region's boundary (exact rectangle–segment distances, :func:`busplan.judge.geometry.
rect_clearances`, capped at ``clearance_cap``, ¼ m by default); a layer in which no child keeps the
margin is expanded again with ``min_margin``. The margin covers the motion between checked poses in
practice, not in theory: the judge's verdict on the whole path, sampled every 0.1 m, is what makes a
path found.

**Search** (a beam search over arc-length layers, like a Hybrid A* that expands breadth first).
Layer k holds states reached after k pieces. Every state is expanded by every rate; the clear
children are projected onto the reference (station s, offset e, heading error e_ψ) and binned by
(s, e, e_ψ, κ) (``bins``); each bin keeps its best child by score s + min(clearance, ¼ m) (body
and wheelbase), and each lateral-offset bin keeps its ``beam``/(number of lateral bins) best, so
that the outer and the inner line of a turn both survive however far behind in station one is. A
child whose rear axle passes the goal station (the planner's end: the front bumper at the end of the
reference) ends the search of the round: its path, cut at the goal, goes to the judge. A round fails
when a layer is empty (every child hits something) or its candidates are all unsafe; the next round
doubles the beam (and doubles the margin after a round whose candidates the judge refused), until a
path is found, the beam reaches ``max_beam`` or the time ``budget`` is spent. With ``fine``, the
rounds are then run again with pieces of half the length, two more rate choices, every substep
checked and a quarter of the margin.

Finding nothing proves nothing about the street: the search is bounded. The result says how
far along the reference the search got and how long it ran.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from busplan.core.errors import SettingsError
from busplan.core.geometry import ReferencePath, wrap_angle
from busplan.core.model import Rollout, road_from_pose
from busplan.core.vehicle import Bus
from busplan.judge.geometry import Region, rect_clearances
from busplan.judge.space import judged_space
from busplan.judge.verify import Verdict, verify
from busplan.world.scenario import Scenario

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: The search keeps this share below the bus's curvature and rate limits, so that the limits still
#: hold for the judge after a path's poses are rounded (plan files keep 1e-9 m).
_LIMIT_SHARE = 1e-3


@dataclass(frozen=True)
class SearchSettings:
    """How the path search looks (see the module docstring).

    budget: wall time for the whole search [s] (default 30).
    piece_length: arc length ℓ of one piece [m] (default 1).
    substep: integration step h, the spacing of the returned poses [m] (default 0.1).
    check_every: substeps between clearance checks [-] (default 2; each piece's end is checked too).
    rates: number of curvature-rate choices, odd ≥ 3, spread evenly over [−σ_max, σ_max] (default 5).
    beam: states kept per layer in the first round (default 300); each round doubles it.
    max_beam: the last round's beam (default 4800).
    margin: clearance required at the checked poses [m] (default 0.01).
    min_margin: the clearance required in a layer none of whose children keeps ``margin`` (a tight
        spot, e.g. a start pose close to a kerb) [m] (default 0.0025).
    clearance_cap: clearance measured up to this [m] (default 0.25, what the score rewards).
    bins: bin sizes (station [m], lateral offset [m], heading error [rad], curvature [1/m]) of the
        duplicate detection (default (0.5, 0.1, 0.03, 0.02)).
    fine: once the rounds up to ``max_beam`` have failed, run them again with pieces of half the
        length, two more rate choices, every substep checked and a quarter of the margin (default
        True).
    """

    budget: float = 30.0
    piece_length: float = 1.0
    substep: float = 0.1
    check_every: int = 2
    rates: int = 5
    beam: int = 300
    max_beam: int = 4800
    margin: float = 0.01
    min_margin: float = 0.0025
    clearance_cap: float = 0.25
    bins: tuple[float, float, float, float] = (0.5, 0.1, 0.03, 0.02)
    fine: bool = True

    def __post_init__(self) -> None:
        positive = {
            "budget": self.budget,
            "piece_length": self.piece_length,
            "substep": self.substep,
            "margin": self.margin,
            "clearance_cap": self.clearance_cap,
        }
        positive["min_margin"] = self.min_margin
        for name, value in positive.items():
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise SettingsError(f"SearchSettings.{name} must be a positive finite number, got {value!r}")
        if self.piece_length < self.substep:
            raise SettingsError("SearchSettings.piece_length must be at least one substep")
        if self.rates < 3 or self.rates % 2 == 0:
            raise SettingsError(f"SearchSettings.rates must be odd and ≥ 3, got {self.rates!r}")
        if self.check_every < 1 or self.beam < 1 or self.max_beam < self.beam:
            raise SettingsError("SearchSettings: check_every ≥ 1, beam ≥ 1 and max_beam ≥ beam are required")
        if len(self.bins) != 4 or not all(b > 0 for b in self.bins):
            raise SettingsError(f"SearchSettings.bins must be four positive sizes, got {self.bins!r}")


@dataclass(frozen=True)
class SearchResult:
    """The outcome of a path search.

    found: a path the judge calls safe was found.
    x, y, heading, curvature: its rear-axle poses every ``substep`` [m, m, rad, 1/m] (empty if none).
    verdict: the judge's verdict on it (None if none reached the goal).
    reach: the farthest station [m] of the reference any state reached (the goal if found).
    goal: the goal station [m] (the planner's end of the reference).
    rounds: rounds run; elapsed: wall time [s]; candidates: paths handed to the judge.
    reason: a sentence: what was found, or why the search stopped.
    """

    found: bool
    x: FloatArray
    y: FloatArray
    heading: FloatArray
    curvature: FloatArray
    verdict: Verdict | None
    reach: float
    goal: float
    rounds: int
    elapsed: float
    candidates: int
    reason: str
    stations: FloatArray = field(default_factory=lambda: np.empty(0), repr=False)

    def rollout(self, reference: ReferencePath) -> Rollout:
        """The path as a :class:`~busplan.core.model.Rollout` in ``reference``'s frame: stations,
        lateral offsets and heading errors of the poses (exact projections), their curvature and the
        arc length travelled [m]."""
        s, e_y, e_psi = road_from_pose(reference, self.x, self.y, self.heading, self.stations)
        travelled = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(self.x), np.diff(self.y)))])[
            : len(self.x)
        ]
        return Rollout(s, e_y, e_psi, self.x, self.y, self.heading, self.curvature, travelled)


class _Layer(NamedTuple):
    """States after k pieces (n,) and the substep poses (n, K) that led to them from their parents."""

    x: FloatArray
    y: FloatArray
    psi: FloatArray
    kappa: FloatArray
    s: FloatArray  # station [m] of the state's projection onto the reference
    e: FloatArray  # its lateral offset [m]
    clear: FloatArray  # min clearance over the piece's checked poses, capped at ¼ m [m]
    parent: IntArray
    px: FloatArray  # (n, K) substep positions, headings and curvatures of the piece
    py: FloatArray
    ppsi: FloatArray
    pkappa: FloatArray


class _Space:
    """The judge's regions of a scenario, and the clearance of bus rectangles in them."""

    def __init__(self, scenario: Scenario, sweepable_is_obstacle: bool, cap: float) -> None:
        js = judged_space(scenario)
        self.allowed: Region = js.allowed_for(sweepable_is_obstacle)
        self.drivable: Region = js.drivable
        bus = scenario.bus
        if not isinstance(bus, Bus):
            raise ValueError("the bounded search models a rigid bus; an articulated bus cannot be searched")
        self.body = bus.outline()
        self.wheels = bus.wheelbase_outline()
        self.cap = cap

    def clearance(
        self, outline: FloatArray, region: Region, x: FloatArray, y: FloatArray, h: FloatArray
    ) -> FloatArray:
        """min(dist(rectangle, ∂G), cap) [m] for rectangles inside G, −1 for the others."""
        return rect_clearances(outline, region, x, y, h, self.cap)

    def pose_clearance(self, x: FloatArray, y: FloatArray, h: FloatArray, margin: float) -> FloatArray:
        """min(body clearance, wheelbase clearance) per pose [m]; −1 where the wheelbase is not clear
        by ``margin`` (the body is then not measured)."""
        wheels = self.clearance(self.wheels, self.drivable, x, y, h)
        out = np.full(len(x), -1.0)
        ok = wheels >= margin
        out[ok] = np.minimum(wheels[ok], self.clearance(self.body, self.allowed, x[ok], y[ok], h[ok]))
        return out


def goal_station(scenario: Scenario) -> float:
    """Where a path ends: the rear-axle station at which the front bumper reaches the end of the
    reference [m] (the planner's default horizon)."""
    return scenario.reference.length - scenario.bus.front


def search_path(
    scenario: Scenario, settings: SearchSettings | None = None, *, sweepable_is_obstacle: bool = False
) -> SearchResult:
    """Look for a path from the scenario's start to its goal station that the judge calls safe
    (with ``sweepable_is_obstacle``: under the binary labelling). Never raises for a loaded scenario."""
    cfg = settings or SearchSettings()
    t0 = time.perf_counter()
    deadline = t0 + cfg.budget
    space = _Space(scenario, sweepable_is_obstacle, cfg.clearance_cap)
    goal = goal_station(scenario)
    x0, y0, h0 = scenario.start_pose()
    state = _Search(scenario, space, cfg, goal, deadline)
    state.binary = sweepable_is_obstacle
    start_clear = space.pose_clearance(np.array([x0]), np.array([y0]), np.array([h0]), 0.0)[0]
    if start_clear < 0.0:
        return state.result(None, t0, "the bus at its start pose is not clear (body or wheelbase)")
    for piece, rates, check_every, margin in _phases(cfg):
        state.set_phase(piece, rates, check_every)
        beam = cfg.beam
        while True:
            found = state.run_round(beam, margin)
            if found is not None:
                return state.result(found, t0, "")
            if time.perf_counter() >= deadline:
                return state.result(None, t0, f"budget of {cfg.budget:g} s spent")
            if beam >= cfg.max_beam:
                break
            if state.refused_last:
                margin *= 2.0  # the judge refused near misses: keep farther away
            beam = min(2 * beam, cfg.max_beam)
    return state.result(None, t0, f"no round up to a beam of {cfg.max_beam} states reached the goal safely")


def _phases(cfg: SearchSettings) -> list[tuple[float, int, int, float]]:
    """(piece length [m], rate choices, check spacing [substeps], margin [m]) of each phase: the
    settings, then (if ``fine``) half the pieces, two more rates, every substep, a quarter margin."""
    first = (cfg.piece_length, cfg.rates, cfg.check_every, cfg.margin)
    if not cfg.fine:
        return [first]
    half = max(cfg.substep, 0.5 * cfg.piece_length)
    return [first, (half, cfg.rates + 2, 1, 0.25 * cfg.margin)]


class _Search:
    """One scenario's search: the rounds share the space, the rates and the bookkeeping."""

    def __init__(self, scenario: Scenario, space: _Space, cfg: SearchSettings, goal: float, deadline: float):
        self.scenario, self.space, self.cfg, self.goal, self.deadline = scenario, space, cfg, goal, deadline
        self.ref: ReferencePath = scenario.reference
        self.k_max = scenario.bus.max_curvature * (1.0 - _LIMIT_SHARE)
        self.set_phase(cfg.piece_length, cfg.rates, cfg.check_every)
        self.reach = 0.0
        self.rounds = 0
        self.candidates = 0
        self.refused_last = False
        self.last_verdict: Verdict | None = None
        self.binary = False

    def set_phase(self, piece_length: float, rates: int, check_every: int) -> None:
        """Pieces of ``piece_length`` [m] (a whole number of substeps), ``rates`` curvature-rate
        choices, clearance checked every ``check_every`` substeps and at each piece's end."""
        bus = self.scenario.bus
        self.piece = piece_length
        self.rates = np.linspace(-1.0, 1.0, rates) * bus.max_curvature_rate * (1.0 - _LIMIT_SHARE)
        self.n_sub = max(1, round(piece_length / self.cfg.substep))
        self.h = piece_length / self.n_sub
        checks = list(range(check_every - 1, self.n_sub, check_every))
        if not checks or checks[-1] != self.n_sub - 1:
            checks.append(self.n_sub - 1)
        self.checks = np.asarray(checks)

    # ------------------------------------------------------------------ one round
    def run_round(self, beam: int, margin: float) -> tuple[FloatArray, ...] | None:
        """Search layer by layer with this beam and margin; the path the judge called safe, or None."""
        self.rounds += 1
        self.refused_last = False
        layers = [self._root()]
        while time.perf_counter() < self.deadline:
            children, done = self._expand(layers[-1], margin)
            if len(children.x) == 0 and margin > self.cfg.min_margin and self._time_left():
                children, done = self._expand(layers[-1], self.cfg.min_margin)  # a tight spot: look closer
            if len(children.x) == 0:
                return None
            if len(done) and self._time_left():
                path = self._try_goals(layers, children, done)
                if path is not None:
                    return path
            children = self._prune(children, beam)
            layers.append(children)
        return None

    def _time_left(self) -> bool:
        """Whether the budget has time left (checked before each further expansion or judgement, so
        that the search overruns its deadline by at most one of them)."""
        return time.perf_counter() < self.deadline

    def _root(self) -> _Layer:
        x0, y0, h0 = self.scenario.start_pose()
        k0 = float(self.scenario.start.curvature)  # the start's own (the later arcs are clipped)
        empty = np.empty((1, 0))
        e0 = self.scenario.start.lateral_offset
        x, y, psi, kappa, s, e, clear = (np.array([v]) for v in (x0, y0, h0, k0, 0.0, e0, 0.25))
        return _Layer(x, y, psi, kappa, s, e, clear, np.array([-1]), empty, empty, empty, empty)

    def _expand(self, layer: _Layer, margin: float) -> tuple[_Layer, IntArray]:
        """Every state × every rate, integrated over a piece; the clear children, and which of them
        reach the goal station."""
        n, m, K, h = len(layer.x), len(self.rates), self.n_sub, self.h
        parent = np.repeat(np.arange(n), m)
        first = len(layer.parent) == 1 and layer.parent[0] < 0
        steps = np.arange(K) + (0.0 if first else 1.0)
        kappa = layer.kappa[parent, None] + np.tile(self.rates, n)[:, None] * h * steps[None, :]
        kappa = np.clip(kappa, -self.k_max, self.k_max)
        if first:  # the first arc keeps the start curvature itself, even at the bus's limit
            kappa[:, 0] = layer.kappa[0]
        turn = kappa * h
        psi_start = layer.psi[parent, None] + np.concatenate(
            [np.zeros((n * m, 1)), np.cumsum(turn, axis=1)[:, :-1]], axis=1
        )
        chord = h * np.sinc(turn / (2.0 * np.pi))
        mid = psi_start + 0.5 * turn
        px = layer.x[parent, None] + np.cumsum(chord * np.cos(mid), axis=1)
        py = layer.y[parent, None] + np.cumsum(chord * np.sin(mid), axis=1)
        ppsi = psi_start + turn
        c = self.checks
        clear = self.space.pose_clearance(px[:, c].ravel(), py[:, c].ravel(), ppsi[:, c].ravel(), margin)
        least = clear.reshape(n * m, len(c)).min(axis=1)
        keep = np.flatnonzero(least >= margin)
        px, py, ppsi, kappa = px[keep], py[keep], ppsi[keep], kappa[keep]
        s_hint = layer.s[parent[keep]] + self.n_sub * self.h
        s, e = (
            self.ref.to_road(np.stack([px[:, -1], py[:, -1]], axis=1), s_hint)
            if len(keep)
            else (s_hint, s_hint)
        )
        if len(keep):
            self.reach = max(self.reach, float(min(s.max(), self.goal)))
        ends = (px[:, -1], py[:, -1], ppsi[:, -1], kappa[:, -1], s, e, np.minimum(least[keep], 0.25))
        children = _Layer(*ends, parent[keep], px, py, ppsi, kappa)
        return children, np.flatnonzero(s >= self.goal)

    def _prune(self, layer: _Layer, beam: int) -> _Layer:
        """One child per (s, e, e_ψ, κ) bin, then the best beam/(lateral bins) per lateral bin."""
        s, e = layer.s, layer.e
        epsi = wrap_angle(layer.psi - self.ref.heading(s))
        score = s + layer.clear
        bs, be, bp, bk = self.cfg.bins
        key = np.stack(
            [np.floor(s / bs), np.round(e / be), np.round(epsi / bp), np.round(layer.kappa / bk)], axis=1
        ).astype(np.int64)
        order = np.argsort(-score, kind="stable")
        _, first = np.unique(key[order], axis=0, return_index=True)
        best = order[np.sort(first)]
        lateral = key[best, 1]
        lanes = np.unique(lateral)
        per_lane = max(2, beam // max(len(lanes), 1))
        rank = np.empty(len(best), np.intp)
        o = np.lexsort((-score[best], lateral))
        sorted_lanes = lateral[o]
        starts = np.searchsorted(sorted_lanes, sorted_lanes, side="left")
        rank[o] = np.arange(len(o)) - starts
        kept = np.sort(best[rank < per_lane])
        return _Layer._make(a[kept] for a in layer)

    # ------------------------------------------------------------------ goals
    def _try_goals(
        self, layers: list[_Layer], children: _Layer, done: IntArray
    ) -> tuple[FloatArray, ...] | None:
        """Hand the paths of the children that reach the goal to the judge, best clearance first."""
        order = done[np.argsort(-children.clear[done], kind="stable")]
        for i in order[:3]:
            path = self._path(layers, children, int(i))
            self.candidates += 1
            verdict = verify(self.scenario, path[0], path[1], path[2], sweepable_is_obstacle=self.binary)
            self.last_verdict = verdict
            if verdict.safe:
                return (*path, np.asarray([verdict], dtype=object))
            self.refused_last = True
        return None

    def _path(self, layers: list[_Layer], children: _Layer, i: int) -> tuple[FloatArray, ...]:
        """The poses from the start to child i, cut at the first substep past the goal station."""
        pieces = [(children.px[i], children.py[i], children.ppsi[i], children.pkappa[i])]
        j = int(children.parent[i])
        for layer in reversed(layers[1:]):
            pieces.append((layer.px[j], layer.py[j], layer.ppsi[j], layer.pkappa[j]))
            j = int(layer.parent[j])
        root = layers[0]
        pieces.append((root.x, root.y, root.psi, root.kappa))
        x, y, psi, kappa = (np.concatenate([p[k] for p in reversed(pieces)]) for k in range(4))
        # kappa[k] is the curvature of the arc ending at pose k; the arc leaving pose k has kappa[k+1]
        kappa = np.append(kappa[1:], kappa[-1])
        s, _ = self.ref.to_road(np.stack([x, y], axis=1), np.linspace(0.0, self.goal + 1.0, len(x)))
        past = np.flatnonzero(s >= self.goal)
        end = int(past[0]) + 1 if len(past) else len(x)
        return x[:end], y[:end], psi[:end], kappa[:end], s[:end]

    # ------------------------------------------------------------------ result
    def result(self, found: tuple[FloatArray, ...] | None, t0: float, reason: str) -> SearchResult:
        """The :class:`SearchResult` of the search so far."""
        elapsed = time.perf_counter() - t0
        if found is None:
            e = np.empty(0)
            text = (
                f"no safe path found by the search: {reason}; it reached s = {self.reach:.1f} m of "
                f"{self.goal:.1f} m in {elapsed:.1f} s ({self.rounds} rounds, {self.candidates} paths judged)"
            )
            figures = (self.reach, self.goal, self.rounds, elapsed, self.candidates, text)
            return SearchResult(False, e, e, e, e, self.last_verdict, *figures)
        x, y, psi, kappa, s, verdicts = found
        verdict = verdicts[0]
        text = (
            f"safe path found by the search in {elapsed:.1f} s (round {self.rounds}, {self.candidates} paths "
            f"judged): the judge calls it safe, clearance {verdict.min_clearance:.3f} m"
        )
        return SearchResult(True, x, y, psi, kappa, verdict, self.goal, self.goal, self.rounds, elapsed,
                       self.candidates, text, s)  # fmt: skip
