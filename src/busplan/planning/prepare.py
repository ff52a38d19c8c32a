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

from busplan.core.model import StationGrid
from busplan.core.vehicle import PointSet
from busplan.planning.corridors import Corridors, CorridorSettings
from busplan.planning.distortion import BodyModel, body_spec
from busplan.planning.plan import Diagnosis
from busplan.planning.settings import PlannerSettings
from busplan.planning.space import label_space
from busplan.qp.active_set import DualActiveSet
from busplan.qp.problem import CostWeights, Layout, QPStructure, QPWorkspace, build_structure, cost_matrix
from busplan.world.scenario import Scenario, StartState

FloatArray = NDArray[np.float64]

#: The road-aligned frame must be regular within half the bus width plus SINGULAR_REACH [m] of the
#: reference (1 − κ e_y > 0 there); a reference path turning tighter is rejected.
SINGULAR_REACH = 1.0


@dataclass
class Problem:
    """Everything fixed for one plan: the scenario and settings, the station grid, the corridors, the
    body, wheelbase and corner points (vehicle frame, concatenated in px, py [m]), the body model and
    its margins [m], the QP's layout, structure and workspace, the start state z0 = (e_y [m], e_ψ
    [rad]) and curvature u0 [1/m], and the held curvatures u_0..u_{k−1} [1/m]."""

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
    spec = body_spec(
        cfg.body_model, bus, edge_points=cfg.edge_points, face_points=cfg.face_points, step=cfg.step
    )
    spacing = float(spec.points.spacing.max())
    if cfg.wheelbase_constraint and spec.uses_parts:
        spacing = max(spacing, float(bus.wheelbase_points(cfg.wheelbase_points).spacing.max()))
    window = 0.6 * max(cfg.step, spacing) + cfg.corridor_spacing
    space = label_space(scenario.regions, sweepable_is_obstacle=cfg.sweepable_is_obstacle, deadline=deadline)
    return Corridors.build(
        space,
        scenario.reference,
        scenario.regions,
        s_min=-(bus.rear_overhang + 3.0),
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
    cold: bool = True,
) -> Problem:
    """The :class:`Problem` of a plan of ``scenario`` from station ``s_start`` [m] over ``horizon``
    [m] (default: until the front bumper reaches the end of the reference); raises
    :class:`ClosedError` where the plan cannot start, TimeLimitError past ``deadline``.

    cold: the plan starts from nothing (its solver keeps nothing of earlier plans, so its result
    depends on its inputs alone); False for a plan warm-started from an earlier one."""
    n = _station_count(scenario, cfg, s_start, horizon, start)
    grid = StationGrid.build(scenario.reference, s_start, cfg.step, n)
    spec = body_spec(
        cfg.body_model, scenario.bus, edge_points=cfg.edge_points, face_points=cfg.face_points, step=cfg.step
    )
    body = spec.points
    wheels = (
        scenario.bus.wheelbase_points(cfg.wheelbase_points)
        if cfg.wheelbase_constraint and spec.uses_parts
        else None
    )
    corners = scenario.bus.corners() if cfg.overhang_cost and spec.uses_parts else None
    sets = [p for p in (body, wheels, corners) if p is not None]
    px = np.concatenate([p.x for p in sets])
    py = np.concatenate([p.y for p in sets])
    if corridors is None:
        corridors = build_corridors(scenario, cfg, deadline=deadline)
    n_corner = 4 if corners is not None else 0
    weights = CostWeights(cfg.w_center, cfg.w_smooth, cfg.w_overhang if corners is not None else 0.0)
    lay, structure, P, dual = qp_pattern(
        n, len(body), len(wheels) if wheels is not None else 0, n_corner, cfg.step, weights, cold=cold
    )
    workspace = QPWorkspace(structure, P, _osqp_settings(cfg), method=cfg.qp_solver, dual=dual)
    z0 = np.array([start.lateral_offset, start.heading_error])
    fixed_prefix = np.array([start.curvature]) if fixed is None else np.asarray(fixed, dtype=float)[:n]
    if len(fixed_prefix) == 0 or abs(fixed_prefix[0] - start.curvature) > 1e-9:
        raise ValueError("fixed_curvature must start with the start curvature")
    return Problem(
        scenario, cfg, grid, corridors, body, wheels, corners, px, py, spec.margin, lay, structure, workspace,
        spec.model, z0, start.curvature, fixed_prefix,
    )  # fmt: skip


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
    kappa, s_worst = path.max_abs_curvature(max(s_start - bus.rear_overhang, 0.0), s_end + bus.front)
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


class _Patterns(threading.local):
    """The QP patterns of this thread's recent plans (a replanning loop plans the same window size
    every cycle): the layout, structure and cost matrix, which are read-only, and an active-set
    solver, whose per-bound-pattern matrices are a cache that only this thread's plans, one at a
    time, ever use. Another thread has its own."""

    def __init__(self) -> None:
        self.kept: OrderedDict[tuple[object, ...], tuple[Layout, QPStructure, sp.csc_matrix, DualActiveSet]]
        self.kept = OrderedDict()


_PATTERNS = _Patterns()
_PATTERNS_KEPT = 8


def qp_pattern(
    n: int, n_body: int, n_wheels: int, n_corner: int, step: float, weights: CostWeights, *, cold: bool = True
) -> tuple[Layout, QPStructure, sp.csc_matrix, DualActiveSet]:
    """The layout, row structure, cost matrix and active-set solver of a QP with n stations and these
    point counts, kept per thread for the next plans of the same shape (:class:`_Patterns`). For a
    ``cold`` plan the solver starts a new problem (:meth:`DualActiveSet.new_problem`): what it kept
    from earlier plans (the KKT shortcut's elimination order) would carry their rounding into this
    one; a warm-started plan keeps it, as it continues an earlier plan."""
    key = (n, n_body, n_wheels, n_corner, step, weights)
    kept = _PATTERNS.kept
    hit = kept.get(key)
    if hit is not None:
        kept.move_to_end(key)
        if cold:
            hit[3].new_problem()
        return hit
    lay = Layout(n, n_corner)
    structure = build_structure(lay, n_body, n_wheels)
    P = cost_matrix(lay, step, weights)
    kept[key] = (lay, structure, P, DualActiveSet(P, structure.matrix(np.zeros(structure.nnz))))
    while len(kept) > _PATTERNS_KEPT:
        kept.popitem(last=False)
    return kept[key]
