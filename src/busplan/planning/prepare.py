"""Preparing one plan: the stations, corridors, point sets, QP pattern and cost, fixed for the plan's
SQP (docs/design.md §4, §5)."""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from busplan.core.articulation import discretize_articulated, rollout_articulated
from busplan.core.errors import SettingsError
from busplan.core.model import StationGrid, discretize, rollout_states
from busplan.core.vehicle import ArticulatedBus, Bus, PointSet
from busplan.planning.articulated_body import SectionPoints, articulated_offsets
from busplan.planning.corridors import Corridors, CorridorSettings
from busplan.planning.distortion import BodyModel, ExactLine, PointOffsets, body_spec
from busplan.planning.docking import Docking, build_docking, docking_pose, gap_window
from busplan.planning.plan import Diagnosis
from busplan.planning.settings import PlannerSettings
from busplan.planning.space import scenario_space
from busplan.qp.active_set import DualActiveSet
from busplan.qp.problem import (
    CostWeights,
    Layout,
    QPStructure,
    QPWorkspace,
    StopShape,
    build_structure,
    cost_matrix,
)
from busplan.world.scenario import Scenario, StartState, start_articulation

FloatArray = NDArray[np.float64]

#: The road-aligned frame must be regular within half the bus width plus SINGULAR_REACH [m] of the
#: reference (1 − κ e_y > 0 there); a reference path turning tighter is rejected.
SINGULAR_REACH = 1.0


@dataclass
class Problem:
    """Everything fixed for one plan: the scenario and settings, the station grid, the corridors, the
    body, wheelbase and corner points (vehicle frame, concatenated in px, py [m]), the body model and
    its margins [m], the QP's layout, structure and workspace, the start state z0 = (e_y [m], e_ψ
    [rad]) and curvature u0 [1/m], and the held curvatures u_0..u_{k−1} [1/m]. For an articulated
    bus z0 = (e_y, e_ψ, φ) of the middle axle and ``rear`` marks the points (in px, py order) that
    lie on the rear section (joint frame); the step maps and offsets come from :meth:`roll`,
    :meth:`discretize` and :meth:`offsets`, whichever the bus."""

    scenario: Scenario
    settings: PlannerSettings
    grid: StationGrid
    corridors: Corridors
    body: PointSet
    wheels: PointSet | None
    corners: PointSet | None
    px: FloatArray
    py: FloatArray
    body_margin: FloatArray
    layout: Layout
    structure: QPStructure
    workspace: QPWorkspace
    model: BodyModel
    z0: FloatArray
    u0: float
    fixed: FloatArray  # curvatures u_0..u_{k−1} held fixed [1/m] (k ≥ 1: u_0 is the start curvature)
    pattern_key: tuple[object, ...]  # the QP pattern's key and the pattern, given back when the plan ends
    pattern: Pattern
    rear: NDArray[np.bool_] | None = None
    docking: Docking | None = None

    @property
    def articulated(self) -> ArticulatedBus | None:
        """The articulated bus of the scenario, or None for a rigid bus."""
        bus = self.scenario.bus
        return bus if isinstance(bus, ArticulatedBus) else None

    def roll(self, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The rollout of curvature u (N,) from z0: states (N+1, n_state) and travel σ (N+1,) [m]."""
        art = self.articulated
        if art is None:
            return rollout_states(self.grid, self.z0, u)
        return rollout_articulated(self.grid, self.z0, u, art.joint_offset, art.rear_wheelbase)

    def discretize(
        self, z_bar: FloatArray, u_bar: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The exact step maps' linearisation (A, B, G, F) at (z̄, ū)."""
        art = self.articulated
        if art is None:
            return discretize(self.grid, z_bar, u_bar)
        return discretize_articulated(self.grid, z_bar, u_bar, art.joint_offset, art.rear_wheelbase)

    def door_offsets(self, z_bar: FloatArray, line: bool = False) -> PointOffsets:
        """The door points' offsets (1, doors) at the stop station of the linearisation z̄ (``line``:
        see :meth:`offsets`)."""
        d = self.docking
        assert d is not None
        i = d.index
        s = self.grid.stations[i : i + 1]
        art = self.articulated
        if art is None:
            model = self._model(line)
            return model.offsets(self.grid.path, s, z_bar[i : i + 1, 0], z_bar[i : i + 1, 1], d.px, d.py)
        projection = self.line_fallback and not line
        return articulated_offsets(self.grid.path, art, s, z_bar[i : i + 1], d.px, d.py, d.rear, projection)

    def offsets(self, z_bar: FloatArray, line: bool = False) -> PointOffsets:
        """The points' offsets at stations 1..N of the linearisation z̄ (N+1, n_state); with ``line``
        the fixed-station line's partials in place of the projection's (the SQP's fallback for a QP
        the projection's rows make infeasible, :func:`busplan.planning.sqp.iterate`)."""
        s = self.grid.stations[1:]
        art = self.articulated
        if art is None or self.rear is None:
            return self._model(line).offsets(self.grid.path, s, z_bar[1:, 0], z_bar[1:, 1], self.px, self.py)
        projection = self.line_fallback and not line
        return articulated_offsets(self.grid.path, art, s, z_bar[1:], self.px, self.py, self.rear, projection)

    @property
    def line_fallback(self) -> bool:
        """Whether :meth:`offsets` with ``line`` differs from without (the default body model)."""
        return self.model.name == "projection"

    def _model(self, line: bool) -> BodyModel:
        """The body model, or with ``line`` and the projection model the fixed-station line's."""
        return ExactLine() if line and self.line_fallback else self.model


def resolve_settings(scenario: Scenario, settings: PlannerSettings | None) -> PlannerSettings:
    """Explicit settings win; otherwise the defaults with the scenario's [planner] overrides."""
    if settings is not None:
        return settings
    src = f"{scenario.source}: planner" if scenario.source else "planner"
    return PlannerSettings().with_overrides(scenario.planner, source=src)


def build_corridors(
    scenario: Scenario, settings: PlannerSettings | None = None, *, deadline: float = math.inf
) -> Corridors:
    """The body and wheel corridors of ``scenario`` over the whole reference (and 3 m beyond the bus
    at both ends), with the between-points window the planner needs for these settings.

    deadline: a ``time.perf_counter()`` value; past it the construction stops with
    :class:`busplan.core.errors.TimeLimitError`."""
    cfg = resolve_settings(scenario, settings)
    bus = scenario.bus
    if isinstance(bus, ArticulatedBus):
        pts = SectionPoints.of(bus, cfg.edge_points, cfg.face_points, cfg.wheelbase_points)
        spacing = max(float(pts.body.spacing.max()), float(pts.wheels.spacing.max()))
    else:
        spec = body_spec(
            cfg.body_model, bus, edge_points=cfg.edge_points, face_points=cfg.face_points, step=cfg.step
        )
        spacing = float(spec.points.spacing.max())
        if cfg.wheelbase_constraint and spec.uses_parts:
            spacing = max(spacing, float(bus.wheelbase_points(cfg.wheelbase_points).spacing.max()))
    window = 0.6 * max(cfg.step, spacing) + cfg.corridor_spacing
    space = scenario_space(scenario, sweepable_is_obstacle=cfg.sweepable_is_obstacle, deadline=deadline)
    return Corridors.build(
        space,
        scenario.reference,
        scenario.regions,
        s_min=bus.rear - 3.0,
        s_max=scenario.reference.length + 3.0,
        settings=CorridorSettings(
            spacing=cfg.corridor_spacing, lateral_range=cfg.lateral_range, window=window
        ),
        deadline=deadline,
    )


class ClosedError(Exception):
    """The plan cannot start: the reference, the start state or the horizon rule it out (the
    diagnosis says which)."""

    def __init__(self, diagnosis: Diagnosis) -> None:
        super().__init__(diagnosis.text)
        self.diagnosis = diagnosis


def prepare(
    scenario: Scenario,
    cfg: PlannerSettings,
    corridors: Corridors | None,
    s_start: float,
    horizon: float | None,
    start: StartState,
    fixed: FloatArray | None,
    deadline: float = math.inf,
) -> Problem:
    """The :class:`Problem` of a plan of ``scenario`` from station ``s_start`` [m] over ``horizon``
    [m] (default: until the front bumper reaches the end of the reference); raises
    :class:`ClosedError` where the plan cannot start, TimeLimitError past ``deadline``. The QP
    pattern is taken from the scenario's :class:`SolverCache`; give it back with :func:`release`."""
    n = _station_count(scenario, cfg, s_start, horizon, start)
    step, n, docking = _stop_grid(scenario, cfg, s_start, n)
    grid = StationGrid.build(scenario.reference, s_start, step, n)
    bus = scenario.bus
    rear = None
    if isinstance(bus, ArticulatedBus):
        if cfg.body_model not in ARTICULATED_MODELS:
            raise SettingsError(
                f"planner setting body_model = {cfg.body_model!r} is for the rigid bus; the articulated "
                f"bus is planned with body_model = {' or '.join(repr(m) for m in ARTICULATED_MODELS)} only"
            )
        pts = SectionPoints.of(bus, cfg.edge_points, cfg.face_points, cfg.wheelbase_points)
        spec = body_spec(cfg.body_model, _FRONT_PROXY, edge_points=2, face_points=0, step=cfg.step)
        body = pts.body
        wheels = pts.wheels if cfg.wheelbase_constraint else None
        corners = pts.corners if cfg.overhang_cost else None
        masks = [pts.body_rear, pts.wheels_rear if wheels is not None else None]
        masks.append(pts.corners_rear if corners is not None else None)
        rear = np.concatenate([m for m in masks if m is not None])
        margin = np.zeros(len(body))
    else:
        spec = body_spec(
            cfg.body_model, bus, edge_points=cfg.edge_points, face_points=cfg.face_points, step=cfg.step
        )
        body = spec.points
        wheels = (
            bus.wheelbase_points(cfg.wheelbase_points)
            if cfg.wheelbase_constraint and spec.uses_parts
            else None
        )
        corners = bus.corners() if cfg.overhang_cost and spec.uses_parts else None
        margin = spec.margin
    sets = [p for p in (body, wheels, corners) if p is not None]
    px = np.concatenate([p.x for p in sets])
    py = np.concatenate([p.y for p in sets])
    if corridors is None:
        corridors = build_corridors(scenario, cfg, deadline=deadline)
    n_corner = 4 if corners is not None else 0
    weights = CostWeights(cfg.w_center, cfg.w_smooth, cfg.w_overhang if corners is not None else 0.0)
    n_state = 3 if rear is not None else 2
    stop_shape = None
    if docking is not None:
        curv = (docking.index - 1, docking.index)[: docking.curvature_rows]
        stop_shape = StopShape(docking.index, len(docking.px), curv)
    key, pattern = qp_pattern(
        scenario, n, len(body), len(wheels) if wheels is not None else 0, n_corner, step, weights, n_state,
        stop_shape,
    )  # fmt: skip
    lay, structure, P, dual = pattern
    workspace = QPWorkspace(structure, P, _osqp_settings(cfg), method=cfg.qp_solver, dual=dual)
    z0 = np.array([start.lateral_offset, start.heading_error])
    if isinstance(bus, ArticulatedBus):
        z0 = np.append(z0, start_articulation(bus, start))
    fixed_prefix = np.array([start.curvature]) if fixed is None else np.asarray(fixed, dtype=float)[:n]
    if len(fixed_prefix) == 0 or abs(fixed_prefix[0] - start.curvature) > 1e-9:
        raise ValueError("fixed_curvature must start with the start curvature")
    return Problem(
        scenario, cfg, grid, corridors, body, wheels, corners, px, py, margin, lay, structure, workspace,
        spec.model, z0, start.curvature, fixed_prefix, key, pattern, rear, docking,
    )  # fmt: skip


def _stop_grid(
    scenario: Scenario, cfg: PlannerSettings, s_start: float, n: int
) -> tuple[float, int, Docking | None]:
    """The grid step [m], the number of intervals and the docking of a plan from ``s_start`` over
    ``n`` intervals of Δs: without a stop ahead, Δs and ``n``; with one, Δs stretched so that the
    stop station is a station (docs/design.md §13), and the plan ending there unless it departs.
    Raises :class:`ClosedError` where the stop cannot be reached."""
    stop = scenario.stop
    if stop is None:
        return cfg.step, n, None
    lo, hi = gap_window(stop, cfg.clearance_margin)
    if not lo < hi:
        raise ClosedError(
            Diagnosis(
                "stop", s_start, s_start,
                f"the stop's gap window [{stop.gap[0]:g}, {stop.gap[1]:g}] m leaves no room beyond the "
                f"planner's clearance margin ({cfg.clearance_margin:g} m from the platform) and its own",
            )
        )  # fmt: skip
    pose = docking_pose(stop, scenario.bus, scenario.reference, 0.5 * (lo + hi))
    s_end = s_start + n * cfg.step
    if pose.s < s_start - 1e-9:
        return cfg.step, n, None  # the stop lies behind this plan (e.g. a replan after it)
    if pose.s > s_end + 0.5 * cfg.step:
        raise ClosedError(
            Diagnosis(
                "stop", pose.s, pose.s,
                f"the stop (axle at s = {pose.s:.1f} m when docked) lies beyond the plan's last station "
                f"(s = {s_end:.1f} m): the reference ends too soon after the stop for the bus's front",
            )
        )  # fmt: skip
    k = round((pose.s - s_start) / cfg.step)
    if k < 2:
        raise ClosedError(
            Diagnosis(
                "stop", s_start, pose.s,
                f"the stop (axle at s = {pose.s:.2f} m when docked) is {pose.s - s_start:.2f} m ahead of the "
                "start: no room for an approach",
            )
        )  # fmt: skip
    step = (pose.s - s_start) / k
    total = math.floor((s_end - s_start) / step + 1e-9) if stop.depart else k
    return step, max(total, k), build_docking(scenario, stop, k, pose.s, pose, cfg.clearance_margin, total)


#: A stand-in rigid bus for the articulated bus's body-model slot (its model's name chooses the
#: partials; :meth:`Problem.offsets` does the work).
_FRONT_PROXY = Bus()
#: The body models the articulated bus is planned with (busplan.planning.articulated_body).
ARTICULATED_MODELS = ("projection", "exact")


def _station_count(
    scenario: Scenario, cfg: PlannerSettings, s_start: float, horizon: float | None, start: StartState
) -> int:
    """N, the number of station intervals of Δs from ``s_start`` to the end of the horizon; raises
    :class:`ClosedError` for a reference too short for the bus or turning so tightly that the
    road-aligned frame is singular near the bus, or a start curvature beyond the bus's limit."""
    bus, path = scenario.bus, scenario.reference
    s_end = path.length - bus.front
    if horizon is not None:
        s_end = min(s_end, s_start + horizon)
    n = math.floor((s_end - s_start) / cfg.step + 1e-9)
    if n < 2:
        raise ClosedError(
            Diagnosis(
                "reference",
                0.0,
                path.length,
                f"the reference path ({path.length:.1f} m) is too short for the bus ({bus.length:.1f} m): "
                f"it must be at least {bus.front + 2 * cfg.step:.1f} m so the front bumper can reach its end",
            )
        )
    kappa, s_worst = path.max_abs_curvature(max(s_start + bus.rear, 0.0), s_end + bus.front)
    reach = bus.half_width + SINGULAR_REACH
    if kappa * reach >= 1.0:
        raise ClosedError(
            Diagnosis(
                "reference",
                s_worst,
                s_worst,
                f"the reference path turns on a radius of {1 / kappa:.2f} m at "
                f"s = {s_worst:.1f} m: the road-aligned frame is singular within {reach:.2f} m of "
                "the reference there (half the bus width plus 1 m), so body points near the bus cannot be "
                "placed on it; smooth the reference",
            )
        )
    if abs(start.curvature) > bus.max_curvature + 1e-12:
        raise ClosedError(
            Diagnosis(
                "start state",
                0.0,
                0.0,
                f"the start curvature {start.curvature:.4f} 1/m exceeds the bus's max curvature "
                f"{bus.max_curvature:.4f} 1/m",
            )
        )
    return n


def _osqp_settings(cfg: PlannerSettings) -> dict[str, float | int | bool]:
    """OSQP's settings for this plan (used when OSQP is the solver, or the fallback)."""
    return {
        "verbose": False,
        "eps_abs": cfg.osqp_eps,
        "eps_rel": cfg.osqp_eps,
        "max_iter": cfg.osqp_max_iter,
        "polishing": True,
        "warm_starting": True,
        "adaptive_rho": True,
    }


#: One cached QP pattern: its layout, structure, cost matrix and active-set solver.
Pattern = tuple[Layout, QPStructure, sp.csc_matrix, DualActiveSet]


class SolverCache:
    """The QP patterns of a scenario's recent plans, kept in its memo (a replanning loop plans the
    same window size every cycle): the layout, structure and cost matrix, which are read-only, and
    an active-set solver, whose per-bound-pattern matrices and KKT shortcut are caches that change its
    results only to rounding. A plan takes a pattern and gives it back when it ends, so two plans of
    one scenario at the same time never share a solver (the second makes its own). Plans of a
    freshly loaded scenario start from nothing: their results depend on their inputs alone."""

    KEPT = 8

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._kept: OrderedDict[tuple[object, ...], Pattern] = OrderedDict()

    def take(self, key: tuple[object, ...]) -> Pattern | None:
        """The pattern kept under ``key``, now the caller's alone, or None."""
        with self._lock:
            return self._kept.pop(key, None)

    def give_back(self, key: tuple[object, ...], pattern: Pattern) -> None:
        """Keep ``pattern`` for the next plan of its shape (the oldest beyond KEPT are dropped)."""
        with self._lock:
            self._kept[key] = pattern
            while len(self._kept) > self.KEPT:
                self._kept.popitem(last=False)


def solver_cache(scenario: Scenario) -> SolverCache:
    """The :class:`SolverCache` of ``scenario`` (made on first use, kept in its memo)."""
    found = scenario.memo.get(SolverCache)
    if not isinstance(found, SolverCache):
        found = scenario.memo.setdefault(SolverCache, SolverCache())
    return found


def qp_pattern(
    scenario: Scenario, n: int, n_body: int, n_wheels: int, n_corner: int, step: float, weights: CostWeights,
    n_state: int = 2, stop: StopShape | None = None,
) -> tuple[tuple[object, ...], Pattern]:  # fmt: skip
    """The key and the pattern (layout, row structure, cost matrix, active-set solver) of a QP with n
    stations, these point counts and n_state states per station: the one an earlier plan of
    ``scenario`` gave back, or a new one. The caller gives it back with :func:`release` when its
    plan ends."""
    key = (n, n_body, n_wheels, n_corner, step, weights, n_state, stop)
    hit = solver_cache(scenario).take(key)
    if hit is not None:
        return key, hit
    lay = Layout(n, n_corner, n_state)
    structure = build_structure(lay, n_body, n_wheels, stop)
    P = cost_matrix(lay, step, weights)
    return key, (lay, structure, P, DualActiveSet(P, structure.matrix(np.zeros(structure.nnz))))


def release(prob: Problem) -> None:
    """Give the plan's QP pattern back to its scenario's cache for the next plan of the same shape."""
    solver_cache(prob.scenario).give_back(prob.pattern_key, prob.pattern)
