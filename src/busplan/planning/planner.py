"""The SQP planner (paper §IV-D): linearise, solve the QP, relinearise at the solution, repeat.

prepare:   stations, corridors, point sets, QP pattern and cost (once per plan)
iterate:   rollout of ū → exact step maps (A_i, B_i, G_i) → body-point offsets (exact ê_y at ŝ,
           partials from the body model) → bounds (at anchor stations that follow ŝ) → solve the
           QP (dual active-set method by default, warm-started with the last active set; or OSQP)
stop:      the estimated distance still to go to the fixed point (_remaining: the last change, or
           d·ρ/(1 − ρ) where the changes contract slowly) ≤ ε_y in e_y and ≤ ε_ψ in e_ψ, with an
           undamped step and the trust region not binding; or the iteration limit, or the time limit
judge:     the rolled-out path is measured in the Cartesian frame (busplan.verify); only a path
           the judge finds clear is ``solved``.
"""

from __future__ import annotations

import contextlib
import functools
import gc
import math
import threading
import time
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from threadpoolctl import ThreadpoolController

from busplan.core.errors import TimeLimitError
from busplan.core.kernels import CompileReport, compile_all, ensure_compiled, kernel, notify_stderr
from busplan.core.model import (
    ModelError,
    Rollout,
    StationGrid,
    discretize,
    rollout_from_states,
    rollout_states,
)
from busplan.core.vehicle import PointSet
from busplan.judge.verify import verify
from busplan.planning.corridors import CorridorKind, Corridors, CorridorSettings
from busplan.planning.distortion import BodyModel, PointOffsets, body_spec
from busplan.planning.plan import Diagnosis, IterationRecord, Plan, PlanStatus, Timing
from busplan.planning.settings import PlannerSettings
from busplan.planning.space import label_space
from busplan.qp.active_set import DualActiveSet
from busplan.qp.problem import (
    INF,
    UNPROVEN,
    ActiveRows,
    Block,
    CostWeights,
    Layout,
    QPResult,
    QPStructure,
    QPWorkspace,
    corner_block,
    cost_matrix,
    dynamics_block,
    identity_block,
    point_block,
    rate_block,
    start_block,
)
from busplan.world.scenario import Scenario, StartState

FloatArray = NDArray[np.float64]

#: Bounds are clipped to ±BIG [m] before they reach the QP solver (a closed corridor is detected before).
BIG = 1e3
#: The road-aligned frame must be regular within half the bus width plus SINGULAR_REACH [m] of the
#: reference (1 − κ e_y > 0 there); a reference path turning tighter is rejected.
SINGULAR_REACH = 1.0
#: An SQP whose changes shrink by a ratio ρ ≥ RATE_CAP per iteration is not taken as contracting
#: (see _remaining).
RATE_CAP = 0.95
#: How often an infeasible QP at a later SQP iterate sends the linearisation halfway back.
MAX_BACKOFFS = 3
#: A point reads its corridor bounds at an anchor station that follows its ŝ only when ŝ moves more
#: than this many corridor cells away (hysteresis against chattering between cell bounds; _bounds).
ANCHOR_SLACK = 0.5


@dataclass
class _Problem:
    """Everything fixed for one plan."""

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


@functools.cache
def _blas_controller() -> ThreadpoolController:
    """The process's BLAS libraries, found once per process (scanning the loaded libraries on every
    plan would cost as much as a warm replan's QP)."""
    return ThreadpoolController()


_held_lock = threading.Lock()
_held = {"count": 0, "was_enabled": False}


@contextlib.contextmanager
def _collector_held() -> Iterator[None]:
    """Python's cyclic garbage collector held off while a plan runs, and given back as it was.

    Why: numba's compiled kernels keep tens of thousands of Python objects alive, so a full
    collection of the process's objects takes far longer than a warm replan, and one falling inside
    a plan can break its time limit (docs/benchmarks.md). A plan allocates little that only the
    collector can free, so collections simply run after it. Nested
    and concurrent plans share the hold (the last one out gives it back). An application with a
    control loop can also move its long-lived objects out of the collector's way once, after the
    first plan: ``gc.freeze()`` (docs/online.md)."""
    with _held_lock:
        if _held["count"] == 0:
            _held["was_enabled"] = gc.isenabled()
            gc.disable()
        _held["count"] += 1
    try:
        yield
    finally:
        with _held_lock:
            _held["count"] -= 1
            if _held["count"] == 0 and _held["was_enabled"]:
                gc.enable()


def plan(
    scenario: Scenario,
    settings: PlannerSettings | None = None,
    *,
    initial_curvature: FloatArray | None = None,
    corridors: Corridors | None = None,
    s_start: float = 0.0,
    horizon: float | None = None,
    start: StartState | None = None,
    fixed_curvature: FloatArray | None = None,
    warm_start: ActiveRows | None = None,
    initial_trust: float = math.inf,
    warm_anchors: tuple[FloatArray, FloatArray] | None = None,
) -> Plan:
    """Plan a path for ``scenario``; never raises for a scenario that loaded (outcomes are statuses).

    initial_curvature: an initial guess ū (N,) [1/m] for the first linearisation; by default a simple
        path-following controller's curvature along the reference.
    corridors: corridors built once by :func:`build_corridors` (they depend only on the scenario and
        the settings), to save rebuilding them on every plan of the same scene.
    s_start: station of the rear axle at the start [m] (default 0); start: the rear-axle state there
        (default ``scenario.start``). horizon: planned length along the reference [m] (default: until
        the front bumper reaches the end of the reference).
    fixed_curvature: curvatures u_0..u_{k−1} [1/m] held fixed (steering continuity when replanning);
        u_0 must equal the start curvature.
    warm_start: the ``active_set`` of an earlier plan of the same scene and settings (e.g. the plan
        being followed, over a window that started earlier): the first QP's active-set method starts
        from those of its constraints that lie in this window. It changes the time of each QP, not
        its answer (the method is exact).
    initial_trust: the SQP's first trust radius [m] (|e_y − ē_y| ≤ r, |e_ψ − ē_ψ| ≤ r/10; default ∞),
        e.g. the ``trust_radius`` an earlier plan ended with: an SQP that needed its trust region to
        settle (a mode that oscillates from iterate to iterate) then does not replay the oscillation
        when it starts from that plan's path.
    warm_anchors: (stations (M,) [m], anchors (M, P) [m]) of an earlier plan (its ``path.s[1:]`` and
        ``anchors``): the stations where its points read their corridor bounds, taken over where
        they are within half a corridor cell of this plan's projections, so that a plan started from
        a converged one reads the same bounds and is at its fixed point. Like ``initial_trust`` this
        may make the SQP settle at a neighbouring fixed point of the one a cold start would reach
        (the corridor bounds are piecewise constant in s): the plan the bus already follows.
    """
    cfg = resolve_settings(scenario, settings)
    ensure_compiled(notify_stderr)  # once per process: compiles (saying so) only what is not cached
    t_start = time.perf_counter()
    timing = {"geometry": 0.0, "assembly": 0.0, "solve": 0.0}
    # The QPs' dense factorisations are small: BLAS threads only contend for the cores.
    deadline = t_start + cfg.time_limit if cfg.time_limit is not None else math.inf
    with _blas_controller().limit(limits=1, user_api="blas"), _collector_held():
        try:
            prob = _prepare(
                scenario, cfg, corridors, s_start, horizon, start or scenario.start, fixed_curvature, deadline
            )
        except _ClosedError as closed:
            return _failed(scenario, PlanStatus.INFEASIBLE, closed.diagnosis, t_start, timing)
        except TimeLimitError as late:
            why = Diagnosis(
                "time limit",
                s_start,
                s_start,
                f"time limit {cfg.time_limit} s reached before the first SQP iteration ({late}); no path: "
                "build the corridors once with build_corridors and pass them to plan()",
            )
            return _failed(scenario, PlanStatus.NOT_CONVERGED, why, t_start, timing)
        timing["geometry"] += time.perf_counter() - t_start
        if warm_start is not None and cfg.qp_solver == "active-set":
            rows, sides = prob.structure.locate(warm_start, prob.grid.stations, cfg.step)
            prob.workspace.prefer(rows, sides)
        return _sqp(prob, initial_curvature, t_start, timing, initial_trust, warm_anchors)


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


# ---------------------------------------------------------------------- preparation
class _ClosedError(Exception):
    def __init__(self, diagnosis: Diagnosis) -> None:
        super().__init__(diagnosis.text)
        self.diagnosis = diagnosis


def _prepare(
    scenario: Scenario,
    cfg: PlannerSettings,
    corridors: Corridors | None,
    s_start: float,
    horizon: float | None,
    start: StartState,
    fixed: FloatArray | None,
    deadline: float = math.inf,
) -> _Problem:
    bus = scenario.bus
    path = scenario.reference
    s_end = path.length - bus.front
    if horizon is not None:
        s_end = min(s_end, s_start + horizon)
    n = math.floor((s_end - s_start) / cfg.step + 1e-9)
    if n < 2:
        raise _ClosedError(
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
        raise _ClosedError(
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
        raise _ClosedError(
            Diagnosis(
                "start state",
                0.0,
                0.0,
                f"the start curvature {start.curvature:.4f} 1/m exceeds the bus's max curvature "
                f"{bus.max_curvature:.4f} 1/m",
            )
        )
    grid = StationGrid.build(path, s_start, cfg.step, n)

    spec = body_spec(
        cfg.body_model, bus, edge_points=cfg.edge_points, face_points=cfg.face_points, step=cfg.step
    )
    body = spec.points
    wheels = (
        bus.wheelbase_points(cfg.wheelbase_points) if cfg.wheelbase_constraint and spec.uses_parts else None
    )
    corners = bus.corners() if cfg.overhang_cost and spec.uses_parts else None
    sets = [p for p in (body, wheels, corners) if p is not None]
    px = np.concatenate([p.x for p in sets])
    py = np.concatenate([p.y for p in sets])

    if corridors is None:
        corridors = build_corridors(scenario, cfg, deadline=deadline)

    n_corner = 4 if corners is not None else 0
    weights = CostWeights(cfg.w_center, cfg.w_smooth, cfg.w_overhang if corners is not None else 0.0)
    lay, structure, P, dual = _qp_pattern(
        n, len(body), len(wheels) if wheels is not None else 0, n_corner, cfg.step, weights
    )
    osqp_settings: dict[str, float | int | bool] = {
        "verbose": False,
        "eps_abs": cfg.osqp_eps,
        "eps_rel": cfg.osqp_eps,
        "max_iter": cfg.osqp_max_iter,
        "polishing": True,
        "warm_starting": True,
        "adaptive_rho": True,
    }
    workspace = QPWorkspace(structure, P, osqp_settings, method=cfg.qp_solver, dual=dual)
    model = spec.model
    z0 = np.array([start.lateral_offset, start.heading_error])
    fixed_prefix = np.array([start.curvature]) if fixed is None else np.asarray(fixed, dtype=float)[:n]
    if len(fixed_prefix) == 0 or abs(fixed_prefix[0] - start.curvature) > 1e-9:
        raise ValueError("fixed_curvature must start with the start curvature")
    return _Problem(
        scenario, cfg, grid, corridors, body, wheels, corners, px, py, spec.margin, lay, structure, workspace,
        model, z0, start.curvature, fixed_prefix,
    )  # fmt: skip


#: The QP patterns of recent plans (a replanning loop plans the same window size every cycle).
_PATTERNS: OrderedDict[tuple[object, ...], tuple[Layout, QPStructure, sp.csc_matrix, DualActiveSet]] = (
    OrderedDict()
)
_PATTERNS_KEPT = 8


def _qp_pattern(
    n: int, n_body: int, n_wheels: int, n_corner: int, step: float, weights: CostWeights
) -> tuple[Layout, QPStructure, sp.csc_matrix, DualActiveSet]:
    """The layout, row structure, cost matrix and (stateless) active-set solver of a QP with n
    stations and these point counts. They depend on nothing else, so the last few are kept and
    shared (read-only) by later plans of the same shape; every plan has its own QPWorkspace."""
    key = (n, n_body, n_wheels, n_corner, step, weights)
    hit = _PATTERNS.get(key)
    if hit is not None:
        _PATTERNS.move_to_end(key)
        return hit
    lay = Layout(n, n_corner)
    blocks: list[Block] = [dynamics_block(lay), start_block(lay), point_block(lay, n_body, "body")]
    if n_wheels:
        blocks.append(point_block(lay, n_wheels, "wheelbase"))
    if n_corner:
        blocks.append(corner_block(lay))
        st = np.repeat(np.arange(1, n + 1), n_corner)
        blocks.append(identity_block(lay.sigma(st, np.tile(np.arange(n_corner), n)), "slack", st))
    blocks.append(identity_block(lay.u(np.arange(n)), "curvature", np.arange(n)))
    blocks.append(rate_block(lay))
    st = np.arange(1, n + 1)
    blocks.append(identity_block(np.concatenate([lay.ey(st), lay.ep(st)]), "trust", np.tile(st, 2)))
    structure = QPStructure(blocks, lay.n_var)
    P = cost_matrix(lay, step, weights)
    dual = DualActiveSet(P, structure.matrix(np.zeros(structure.nnz)))
    _PATTERNS[key] = (lay, structure, P, dual)
    while len(_PATTERNS) > _PATTERNS_KEPT:
        _PATTERNS.popitem(last=False)
    return _PATTERNS[key]


def _remaining(change: float, previous: float | None) -> float:
    """The distance still to go to the SQP's fixed point, estimated from the last two changes.

    An SQP that converges linearly with ratio ρ = d_k/d_(k−1) < 1 is still Σ_(j≥1) ρʲ d_k =
    d_k ρ/(1 − ρ) from its fixed point after a change d_k: 2.3 d_k at ρ = 0.7, so a slowly
    contracting SQP stopped by the plain test d_k ≤ ε can be several ε from its fixed point. The
    convergence test is applied to max(d_k, d_k ρ/(1 − ρ)), which is d_k itself for ρ ≤ 0.5 (the
    usual, fast contraction) and when there is no rate to speak of (first iteration, ρ ≥ RATE_CAP:
    the plain test, as an SQP that is not contracting should not be stopped by an extrapolation).
    """
    if previous is None or not previous > 0.0:
        return change
    rho = change / previous
    if rho >= RATE_CAP:
        return change
    return change * max(1.0, rho / (1.0 - rho))


# ---------------------------------------------------------------------- initial guess
def initial_guess(prob: _Problem) -> FloatArray:
    """Curvature of a path-following controller that steers the bus from its start state onto the
    reference: u = κ cos e_ψ/(1 − κ e_y) − k_1 e_y − k_2 e_ψ (critically damped over ~8 m), within
    the curvature and rate limits, starting from u_0."""
    grid, bus = prob.grid, prob.scenario.bus
    u = np.empty(grid.n)
    _track(
        grid.kappa_at_stations, float(prob.z0[0]), float(prob.z0[1]), float(prob.u0),
        np.ascontiguousarray(prob.fixed, dtype=np.float64), grid.step, bus.max_curvature_rate * grid.step,
        bus.max_curvature, u,
    )  # fmt: skip
    return u


@kernel("F1, f8, f8, f8, F1, f8, f8, f8, F1")
def _track(
    kap: FloatArray, ey: float, ep: float, prev: float, fixed: FloatArray, h: float, du: float, umax: float,
    u: FloatArray,
) -> None:  # fmt: skip
    """:func:`initial_guess` station by station (gains k₁ = 1/64 1/m², k₂ = 1/4 1/m); the first
    len(fixed) curvatures are the fixed ones."""
    k1, k2 = 1.0 / 64.0, 2.0 / 8.0
    for i in range(u.shape[0]):
        k = kap[i]
        g = max(1.0 - k * ey, 0.05)
        want = k * math.cos(ep) / g - k1 * ey - k2 * ep
        ui = fixed[i] if i < fixed.shape[0] else min(max(want, prev - du, -umax), prev + du, umax)
        u[i] = ui
        prev = ui
        ey += h * g * math.tan(ep)
        ep += h * (g * ui / math.cos(ep) - k)


# ---------------------------------------------------------------------- one QP's values
def _row_values(prob: _Problem, A: FloatArray, B: FloatArray, off: PointOffsets) -> FloatArray:
    """The QP matrix's values in its pattern's order (:func:`_fill_values`)."""
    lay, st = prob.layout, prob.structure
    nb = len(prob.body)
    nw = len(prob.wheels) if prob.wheels is not None else 0
    nc = 4 if prob.corners is not None else 0
    size = 8 * lay.n + 3 + 2 * lay.n * (nb + nw) + 6 * lay.n * nc + 4 * lay.n * (nc > 0) + lay.n
    size += 2 * (lay.n - 1) + 2 * lay.n
    if size != st.nnz:  # an internal invariant, not user input
        raise RuntimeError(f"QP value count {size} does not match the pattern ({st.nnz})")
    vals = np.empty(size)
    _fill_values(np.ascontiguousarray(A), np.ascontiguousarray(B), off.a, off.b, nb, nw, nc, vals)
    return vals


@kernel("F3, F2, F2, F2, i8, i8, i8, F1")
def _fill_values(
    A: FloatArray, B: FloatArray, a: FloatArray, b: FloatArray, nb: int, nw: int, nc: int, vals: FloatArray
) -> None:
    """The QP rows' values in the pattern of :func:`busplan.qp.problem.build_structure`: per station the
    dynamics [1, −A₀₀, −A₀₁, −B₀, 1, −A₁₀, −A₁₁, −B₁]; the 3 start rows; (a, b) of each body point,
    then of each wheelbase point; per corner (a, b, −1, a, b, 1) and the 4n slack bounds; the n
    curvature bounds; the n − 1 rate rows (1, −1); the 2n trust rows (all 1)."""
    n = A.shape[0]
    q = 0
    for i in range(n):
        row = (1.0, -A[i, 0, 0], -A[i, 0, 1], -B[i, 0], 1.0, -A[i, 1, 0], -A[i, 1, 1], -B[i, 1])
        for v in row:
            vals[q] = v
            q += 1
    for _ in range(3):
        vals[q] = 1.0
        q += 1
    for first, count in ((0, nb), (nb, nw)):
        for i in range(n):
            for k in range(first, first + count):
                vals[q], vals[q + 1] = a[i, k], b[i, k]
                q += 2
    if nc:
        for i in range(n):
            for k in range(nb + nw, nb + nw + nc):
                ac, bc = a[i, k], b[i, k]
                vals[q], vals[q + 1], vals[q + 2] = ac, bc, -1.0
                vals[q + 3], vals[q + 4], vals[q + 5] = ac, bc, 1.0
                q += 6
        for _ in range(4 * n):
            vals[q] = 1.0
            q += 1
    for _ in range(n):
        vals[q] = 1.0
        q += 1
    for _ in range(n - 1):
        vals[q], vals[q + 1] = 1.0, -1.0
        q += 2
    for _ in range(2 * n):
        vals[q] = 1.0
        q += 1


@kernel(
    "F2, F2, F1, A2, A2, RA2, A2, f8, B2",
    "F2, F2, F1, F2, F2, RA2, F2, f8, B2",
)
def _shrink(
    lo: FloatArray,
    hi: FloatArray,
    spacing: FloatArray,
    kappa: FloatArray,
    e_hat: FloatArray,
    margin: FloatArray,
    shift: FloatArray,
    big: float,
    bad: NDArray[np.bool_],
) -> None:
    """The rows' bounds from the corridor bounds (lo, hi) (N, P) [m] of P points, in place: each
    shrunk by its margin (N, P) [m] and by the sagitta of the straight edge to its neighbour
    (``spacing`` (P,) [m]) in the road-aligned frame, clipped to ±big, hi raised to lo where they
    cross (``bad``, reported by the caller), then shifted by the linearisation's constant (N, P).

    Sagitta: a chord of length c at distance d = (1 − κ ê_y)/|κ| (≥ 0.05/|κ|) from the centre of
    curvature bows towards the centre by c²/(8d): towards +e_y in a left turn (the upper bound is
    at risk), towards −e_y in a right turn (the lower bound)."""
    for i in range(lo.shape[0]):
        for k in range(lo.shape[1]):
            kap = kappa[i, k]
            g = max(1.0 - kap * e_hat[i, k], 0.05)
            bow = spacing[k] * spacing[k] / 8.0 * abs(kap) / g
            a = lo[i, k] + margin[i, k] + (bow if kap < 0.0 else 0.0)
            b = hi[i, k] - margin[i, k] - (bow if kap > 0.0 else 0.0)
            bad[i, k] = not (a <= b)
            a = min(max(a, -big), big)
            b = min(max(b, -big), big)
            b = max(b, a)
            lo[i, k] = a + shift[i, k]
            hi[i, k] = b + shift[i, k]


def _anchored_bounds(
    corridors: Corridors, kind: CorridorKind, anchor: FloatArray, delta: float
) -> tuple[FloatArray, FloatArray]:
    """The corridor bounds valid for every station within ``delta`` [m] of ``anchor``: the tightest of
    the bounds at anchor − δ, anchor and anchor + δ (their windows of half-width w ≥ δ/2 overlap, so
    together they cover [anchor − δ − w, anchor + δ + w])."""
    return corridors.bounds_around(kind, anchor, delta)


def _bounds(
    prob: _Problem, z_bar: FloatArray, off: PointOffsets, anchor: FloatArray
) -> tuple[FloatArray, FloatArray, list[Diagnosis]]:
    """l and u of every row at the linearisation z̄; closed corridors are reported, not solved.

    The corridor bounds of a point are read at its anchor station (:func:`_anchored_bounds`), not at
    its ŝ: the bounds are piecewise constant in s, and read at ŝ they would jump as ŝ crosses a cell
    end between two SQP iterations, so that the QP solutions chatter by millimetres around a fixed
    point they never reach. The anchor stays while ŝ is within δ of it (the caller moves it)."""
    delta = ANCHOR_SLACK * prob.corridors.spacing
    cfg, lay = prob.settings, prob.layout
    n = lay.n
    path = prob.scenario.reference
    bus = prob.scenario.bus
    ey, ep = z_bar[1:, 0:1], z_bar[1:, 1:2]
    shift = off.a * ey + off.b * ep - off.e_hat  # row value = a e_y + b e_ψ ; bound − ê + a ē + b ē_ψ
    kap = path.curvature(off.s_hat)
    nb = len(prob.body)
    nw = len(prob.wheels) if prob.wheels is not None else 0
    closed: list[Diagnosis] = []

    def point_bounds(
        kind: CorridorKind, sl: slice, pts: PointSet, margin: float | FloatArray, label: str
    ) -> tuple[FloatArray, FloatArray]:
        lo, hi = _anchored_bounds(prob.corridors, kind, anchor[:, sl], delta)
        bad = np.empty(lo.shape, dtype=bool)
        margins = np.broadcast_to(np.asarray(margin, dtype=float), lo.shape)
        _shrink(lo, hi, pts.spacing, kap[:, sl], off.e_hat[:, sl], margins, shift[:, sl], BIG, bad)
        if bad.any():
            s_bad = off.s_hat[:, sl][bad]
            closed.append(
                Diagnosis(
                    label,
                    float(s_bad.min()),
                    float(s_bad.max()),
                    f"the {label} does not fit the "
                    f"{'obstacle-free' if kind is CorridorKind.BODY else 'drivable'} corridor at "
                    f"s = {s_bad.min():.1f}–{s_bad.max():.1f} m: no free lateral interval is wide "
                    "enough there",
                )
            )
        return lo, hi

    # rows after the dynamics (whose bounds, = G, the caller puts in front): start, points, ...
    ls: list[FloatArray] = [prob.z0, np.array([prob.u0])]
    us: list[FloatArray] = [prob.z0, np.array([prob.u0])]
    lo, hi = point_bounds(
        CorridorKind.BODY, slice(0, nb), prob.body, cfg.clearance_margin + prob.body_margin[None, :], "body"
    )
    ls.append(lo.ravel())
    us.append(hi.ravel())
    if prob.wheels is not None:
        lo, hi = point_bounds(
            CorridorKind.WHEELS, slice(nb, nb + nw), prob.wheels, cfg.wheel_margin, "wheelbase"
        )
        ls.append(lo.ravel())
        us.append(hi.ravel())
    if prob.corners is not None:
        sl = slice(nb + nw, nb + nw + 4)
        lo, hi = _anchored_bounds(prob.corridors, CorridorKind.WHEELS, anchor[:, sl], delta)
        lo = np.clip(np.where(np.isfinite(lo), lo, -BIG), -BIG, BIG) + shift[:, sl]
        hi = np.clip(np.where(np.isfinite(hi), hi, BIG), -BIG, BIG) + shift[:, sl]
        lc = np.stack([np.full_like(lo, -INF), lo], axis=-1).ravel()
        uc = np.stack([hi, np.full_like(hi, INF)], axis=-1).ravel()
        ls.append(lc)
        us.append(uc)
        ls.append(np.zeros(4 * n))
        us.append(np.full(4 * n, INF))
    umax = bus.max_curvature
    lu, uu = np.full(n, -umax), np.full(n, umax)
    # the held prefix u_1..u_{k−1} (u_0 is fixed by the start rows; repeating it would make the
    # equality rows linearly dependent)
    lu[1 : len(prob.fixed)] = uu[1 : len(prob.fixed)] = prob.fixed[1:]
    ls.append(lu)
    us.append(uu)
    du = bus.max_curvature_rate * cfg.step
    ls.append(np.full(n - 1, -du))
    us.append(np.full(n - 1, du))
    ls.append(np.full(2 * n, -INF))
    us.append(np.full(2 * n, INF))
    return np.concatenate(ls), np.concatenate(us), closed


# ---------------------------------------------------------------------- the SQP loop
def _sqp(
    prob: _Problem,
    u_init: FloatArray | None,
    t_start: float,
    timing: dict[str, float],
    initial_trust: float = math.inf,
    warm_anchors: tuple[FloatArray, FloatArray] | None = None,
) -> Plan:
    cfg, lay, grid = prob.settings, prob.layout, prob.grid
    n = lay.n
    s = grid.stations
    deadline = t_start + cfg.time_limit if cfg.time_limit is not None else math.inf
    t0 = time.perf_counter()
    u_bar = initial_guess(prob) if u_init is None else np.asarray(u_init, dtype=float).copy()
    if u_bar.shape == (n,):
        u_bar[: len(prob.fixed)] = prob.fixed
    if u_bar.shape != (n,):
        raise ValueError(f"initial_curvature must have shape ({n},), got {u_bar.shape}")
    try:
        z_bar, sigma_bar = rollout_states(grid, prob.z0, u_bar)
    except ModelError as exc:
        timing["geometry"] += time.perf_counter() - t0
        diag = Diagnosis(
            "start state",
            float(s[0]),
            float(s[exc.station]),
            f"from the start state (e_y = {prob.z0[0]:.2f} m, e_psi = {prob.z0[1]:.3f} rad, curvature "
            f"{prob.u0:.3f} 1/m) the bus cannot be steered back towards the reference within its "
            f"curvature and rate limits before s = {s[exc.station]:.1f} m: start closer to the lane "
            "centre, better aligned, or with less curvature",
        )
        return _failed(prob.scenario, PlanStatus.INFEASIBLE, diag, t_start, timing)
    timing["geometry"] += time.perf_counter() - t0

    history: list[IterationRecord] = []
    iterates: list[Rollout] = []
    anchor: FloatArray | None = None  # where each point reads its corridor bounds (see _bounds)
    # trust radius on |z − z̄| [m or rad], tightened when the SQP oscillates
    trust = float(initial_trust) if initial_trust > 0 else math.inf
    u_prev: FloatArray | None = None  # the previous linearisation's curvature (for back-offs)
    backoffs = 0
    converged = False
    status_msg = ""
    diagnosis: tuple[Diagnosis, ...] = ()
    status: PlanStatus | None = None
    for _ in range(cfg.max_iterations):
        t_it = time.perf_counter()
        A, B, G, _ = discretize(grid, z_bar, u_bar)
        off = prob.model.offsets(grid.path, s[1:], z_bar[1:, 0], z_bar[1:, 1], prob.px, prob.py)
        t1 = time.perf_counter()
        timing["geometry"] += t1 - t_it
        if anchor is None:
            anchor = _first_anchors(off.s_hat, s[1:], warm_anchors, cfg.step)
        moved = np.abs(off.s_hat - anchor) > ANCHOR_SLACK * prob.corridors.spacing
        anchor[moved] = off.s_hat[moved]
        lower, upper, closed = _bounds(prob, z_bar, off, anchor)
        g = G.ravel()
        lower = np.concatenate([g, lower])
        upper = np.concatenate([g, upper])
        _limit_rate_per_distance(prob, sigma_bar, lower, upper)
        _trust_region(prob, z_bar, trust, lower, upper)
        values = _row_values(prob, A, B, off)
        t2 = time.perf_counter()
        timing["assembly"] += t2 - t1
        if closed:
            status, diagnosis = PlanStatus.INFEASIBLE, tuple(closed)
            status_msg = closed[0].text
            break
        remaining = deadline - time.perf_counter()
        if remaining <= 0:
            status_msg = f"time limit {cfg.time_limit} s reached after {len(history)} SQP iterations"
            status = PlanStatus.NOT_CONVERGED
            break
        if math.isfinite(remaining):
            prob.workspace.settings["time_limit"] = remaining
            prob.workspace.update_settings(time_limit=remaining)
        x_guess = np.zeros(lay.n_var)
        x_guess[lay.ey(np.arange(n + 1))] = z_bar[:, 0]
        x_guess[lay.ep(np.arange(n + 1))] = z_bar[:, 1]
        x_guess[lay.u(np.arange(n))] = u_bar
        res = prob.workspace.solve(values, lower, upper, x_guess)
        if "infeasible" in res.status and math.isfinite(trust):
            trust = math.inf  # the trust region may be what makes it infeasible: retry without
            _trust_region(prob, z_bar, trust, lower, upper)
            res = prob.workspace.solve(values, lower, upper, x_guess)
        t3 = time.perf_counter()
        timing["solve"] += t3 - t2
        if res.status not in ("solved", "solved inaccurate"):
            rec = IterationRecord(math.nan, math.nan, math.nan, res.status, res.iterations, t3 - t_it)
            history.append(rec)
            if "infeasible" in res.status and u_prev is not None and backoffs < MAX_BACKOFFS:
                # the linearisation at the last iterate may be what is infeasible: go back halfway
                backoffs += 1
                try:
                    u_half = 0.5 * (u_prev + u_bar)
                    z_half, sigma_half = rollout_states(grid, prob.z0, u_half)
                    u_bar, z_bar, sigma_bar = u_half, z_half, sigma_half
                    continue
                except ModelError:
                    pass
            if "infeasible" in res.status:
                status = PlanStatus.INFEASIBLE
                if not np.any(res.infeasibility_certificate):
                    res = prob.workspace.certificate(values, lower, upper)
                diagnosis = _diagnose(prob, res, off)
                status_msg = diagnosis[0].text if diagnosis else f"the QP is {res.status}"
            elif res.status == UNPROVEN:
                status = PlanStatus.NOT_CONVERGED
                status_msg = (
                    f"the QP of SQP iteration {len(history)} is infeasible or feasible by a margin below "
                    "rounding (the active-set method found it infeasible twice, without a certificate "
                    "that holds, and OSQP did not decide within its budget): no path, and no diagnosis"
                )
            else:
                status = PlanStatus.NOT_CONVERGED
                status_msg = (
                    f"the QP solver stopped with status '{res.status}' at SQP iteration {len(history)}"
                )
            break
        x = res.x
        ey_new = x[lay.ey(np.arange(n + 1))]
        ep_new = x[lay.ep(np.arange(n + 1))]
        u_new = x[lay.u(np.arange(n))]
        d_lat = float(np.max(np.abs(ey_new - z_bar[:, 0])))
        d_head = float(np.max(np.abs(ep_new - z_bar[:, 1])))
        cost = float(0.5 * x @ (prob.workspace.P @ x))
        t4 = time.perf_counter()
        # next linearisation: the rollout of the new curvature (damped if it leaves the frame)
        alpha = 1.0
        for _attempt in range(5):
            try:
                u_try = u_bar + alpha * (u_new - u_bar)
                z_try, sigma_try = rollout_states(grid, prob.z0, u_try)
                break
            except ModelError:
                alpha *= 0.5
        else:
            status = PlanStatus.NOT_CONVERGED
            status_msg = "the planned curvature leaves the road-aligned frame; no usable iterate"
            break
        u_prev = u_bar
        u_bar, z_bar, sigma_bar = u_try, z_try, sigma_try
        timing["geometry"] += time.perf_counter() - t4
        last = history[-1] if history and math.isfinite(history[-1].max_change_lateral) else None
        settled = (
            _remaining(d_lat, last.max_change_lateral if last else None) <= cfg.tol_lateral
            and _remaining(d_head, last.max_change_heading if last else None) <= cfg.tol_heading
        )
        history.append(
            IterationRecord(d_lat, d_head, cost, res.status, res.iterations, time.perf_counter() - t_it)
        )
        iterates.append(rollout_from_states(grid, z_bar, sigma_bar, u_bar))
        if settled and alpha == 1.0 and d_lat < 0.5 * trust:
            converged = True
            break
        trust = _next_trust(history, trust)
    else:
        status = PlanStatus.NOT_CONVERGED
        status_msg = f"no convergence in {cfg.max_iterations} SQP iterations"

    path = iterates[-1] if iterates else None
    verdict = None
    verified = False
    if converged and time.perf_counter() > deadline:
        # no time left to judge the converged path: it is returned, but never as solved
        converged = False
        status = PlanStatus.NOT_CONVERGED
        status_msg = (
            f"converged in {len(history)} SQP iterations, but the time limit {cfg.time_limit} s was "
            "reached before the Cartesian judge could check the path: not verified"
        )
    if converged and path is not None:
        t5 = time.perf_counter()
        try:
            verdict = verify(
                prob.scenario,
                path.x,
                path.y,
                path.heading,
                sweepable_is_obstacle=cfg.sweepable_is_obstacle,
                require_wheels_in_drivable=cfg.wheelbase_constraint,
                spacing=cfg.judge_spacing,
                deadline=deadline,
                report=cfg.judge_report,
            )
            verified = True
        except TimeLimitError as late:
            converged = False
            status = PlanStatus.NOT_CONVERGED
            status_msg = (
                f"converged in {len(history)} SQP iterations, but the time limit {cfg.time_limit} s was "
                f"reached while the Cartesian judge checked the path ({late}): not verified"
            )
        timing["geometry"] += time.perf_counter() - t5
    if verdict is not None:
        if verdict.safe:
            status = PlanStatus.SOLVED
            status_msg = (
                f"converged in {len(history)} SQP iterations; clearance {verdict.min_clearance:.3f} m"
            )
            inexact = [k + 1 for k, it in enumerate(history) if it.qp_status == "solved inaccurate"]
            if inexact:
                status_msg += (
                    f" (OSQP reported 'solved inaccurate' at SQP iteration(s) "
                    f"{', '.join(map(str, inexact))}; the judge checked the path)"
                )
        else:
            status = PlanStatus.UNSAFE
            status_msg = "converged, but the Cartesian judge rejects the path: " + "; ".join(verdict.problems)
    elif status is None:
        status = PlanStatus.NOT_CONVERGED
    total = time.perf_counter() - t_start
    return Plan(
        status=status,
        message=status_msg,
        scenario=prob.scenario.name,
        bus=prob.scenario.bus,
        path=path,
        verdict=verdict,
        iterations=tuple(history),
        timing=Timing(total, timing["geometry"], timing["assembly"], timing["solve"]),
        diagnosis=diagnosis,
        iterates=tuple(iterates),
        verified=verified,
        trust_radius=trust,
        anchors=anchor,
        active_set=(
            prob.structure.describe(*prob.workspace.active, grid.stations)
            if prob.workspace.active is not None
            else None
        ),
    )


def _first_anchors(
    s_hat: FloatArray, stations: FloatArray, warm: tuple[FloatArray, FloatArray] | None, step: float
) -> FloatArray:
    """The anchors of the first iteration: the points' projections, or an earlier plan's anchors at
    the same stations (same points; the caller's hysteresis resets those more than δ away)."""
    anchor = s_hat.copy()
    if warm is None:
        return anchor
    old_s, old_anchor = np.asarray(warm[0], float), np.asarray(warm[1], float)
    if old_anchor.ndim != 2 or old_anchor.shape[1] != s_hat.shape[1] or len(old_s) != len(old_anchor):
        return anchor
    if len(old_s) == 0:
        return anchor
    j = np.rint((stations - old_s[0]) / step).astype(np.intp)
    ok = (j >= 0) & (j < len(old_s))
    ok[ok] &= np.abs(old_s[j[ok]] - stations[ok]) < 0.01 * step
    anchor[ok] = old_anchor[j[ok]]
    return anchor


def _limit_rate_per_distance(prob: _Problem, sigma: FloatArray, lower: FloatArray, upper: FloatArray) -> None:
    """|u_i − u_{i−1}| ≤ u'_max·Δσ_i, Δσ_i the bus's own travel between the middles of the two
    intervals at the linearisation (inside a curve the bus travels less than Δs per station)."""
    rows = prob.structure.rows_of("rate")
    seg = np.diff(sigma)
    travel = 0.5 * (seg[:-1] + seg[1:])
    du = prob.scenario.bus.max_curvature_rate * travel * (1.0 - 1e-3)
    # between two held curvatures there is nothing to decide (and the travel per station of this
    # plan may differ slightly from the plan that chose them): no rate row there
    k = len(prob.fixed)
    du[: max(k - 1, 0)] = INF
    lower[rows] = -du
    upper[rows] = du


def _trust_region(
    prob: _Problem, z_bar: FloatArray, trust: float, lower: FloatArray, upper: FloatArray
) -> None:
    """|e_y − ē_y| ≤ trust [m], |e_ψ − ē_ψ| ≤ trust/10 [rad] at stations 1..N (±∞ when trust = ∞)."""
    rows = prob.structure.rows_of("trust")
    n = prob.layout.n
    centre = np.concatenate([z_bar[1:, 0], z_bar[1:, 1]])
    radius = np.concatenate([np.full(n, trust), np.full(n, 0.1 * trust)])
    lower[rows] = centre - radius
    upper[rows] = centre + radius


def _next_trust(history: list[IterationRecord], trust: float) -> float:
    """Halve the trust radius when the lateral change stops shrinking (the SQP oscillates)."""
    if len(history) < 2:
        return trust
    now, before = history[-1].max_change_lateral, history[-2].max_change_lateral
    if now > 0.7 * before:
        return max(min(trust, now) * 0.5, 1e-3)
    return trust


def _diagnose(prob: _Problem, res: QPResult, off: PointOffsets) -> tuple[Diagnosis, ...]:
    """Read the QP's primal infeasibility certificate (the active-set method's checked Farkas
    certificate, or OSQP's where that method gave none): the rows with a non-zero multiplier are the
    constraints that cannot hold together. Group them by kind and station range."""
    y = res.infeasibility_certificate
    st = prob.structure
    if not np.any(np.isfinite(y)) or np.max(np.abs(y)) == 0:
        return (Diagnosis("unknown", 0.0, 0.0, f"the QP is {res.status}"),)
    ya = np.abs(np.nan_to_num(y))
    active = ya > 1e-3 * ya.max()
    words = {
        "body": "the body does not fit the obstacle-free corridor",
        "wheelbase": "the wheelbase does not fit the drivable corridor",
        "curvature": "the curvature limit of the bus",
        "rate": "the curvature rate limit of the bus",
        "start": "the start state (its offset, heading and curvature cannot be unwound within the limits)",
        "dynamics": "the vehicle model",
        "corners": "the corner overhang rows",
        "slack": "the overhang slacks",
        "trust": "the SQP trust region",
    }
    s = prob.grid.stations
    out: list[Diagnosis] = []
    nb = len(prob.body)
    nw = len(prob.wheels) if prob.wheels is not None else 0
    for k, b in enumerate(st.blocks):
        rows = np.flatnonzero(active & (st.row_block == k))
        if len(rows) == 0 or b.name in ("dynamics", "slack", "trust", "corners"):
            continue
        # the rows that carry 90 % of this block's weight in the certificate: where it binds
        order = rows[np.argsort(-ya[rows])]
        mass = np.cumsum(ya[order])
        rows = order[: int(np.searchsorted(mass, 0.9 * mass[-1])) + 1]
        local = rows - st.offsets[b.name]
        if b.name in ("body", "wheelbase"):
            npts = nb if b.name == "body" else nw
            first = 0 if b.name == "body" else nb
            i_st = local // npts
            j_pt = local % npts
            where = off.s_hat[i_st, first + j_pt]  # rows are sorted by weight: where[0] binds most
        else:
            where = s[b.station[local]]
        lo, hi, peak = float(where.min()), float(where.max()), float(where[0])
        text = f"{words[b.name]} at s = {lo:.1f}–{hi:.1f} m (most binding at s = {peak:.1f} m)"
        if b.name == "start":
            text = (
                f"the start state (e_y = {prob.z0[0]:.2f} m, e_psi = {prob.z0[1]:.3f} rad, curvature "
                f"{prob.u0:.3f} 1/m) cannot be unwound within the bus's curvature and rate limits"
            )
        out.append(Diagnosis(b.name, lo, hi, text))

    # the geometric reasons first, unless the start state carries much of the certificate's weight
    # or the geometry little of it (shares outside the dynamics rows, which take part in every one)
    def share(*names: str) -> float:
        rows = np.isin(st.row_block, [k for k, b in enumerate(st.blocks) if b.name in names])
        return float(ya[rows].sum())

    total = max(ya.sum() - share("dynamics"), 1e-300)
    rank = {"body": 0, "wheelbase": 1, "curvature": 2, "rate": 3, "start": 4}
    if share("start") >= 0.3 * total or share("body", "wheelbase") < 0.05 * total:
        rank["start"] = -1
    out.sort(key=lambda d: rank.get(d.kind, 5))
    if len(out) > 1 and out[-1].kind == "start":
        out.pop()
    if out and out[0].kind == "start":
        lead, geometric = out[0], [d for d in out if d.kind in ("body", "wheelbase")]
        text = lead.text
        if geometric:
            what = {"body": "the body leaves the obstacle-free", "wheelbase": "the wheels leave the drivable"}
            g = geometric[0]
            text += f" before s = {g.s_from:.1f} m, where {what[g.kind]} corridor"
        text += ": start closer to the lane centre, better aligned, or with less curvature"
        out[0] = Diagnosis(lead.kind, lead.s_from, lead.s_to, text)
    if not out:
        out.append(Diagnosis("unknown", 0.0, 0.0, f"the QP is {res.status}"))
    return tuple(out)


def _failed(
    scenario: Scenario, status: PlanStatus, diag: Diagnosis, t_start: float, timing: dict[str, float]
) -> Plan:
    return Plan(
        status=status,
        message=diag.text,
        scenario=scenario.name,
        bus=scenario.bus,
        path=None,
        verdict=None,
        iterations=(),
        timing=Timing(time.perf_counter() - t_start, timing["geometry"], timing["assembly"], timing["solve"]),
        diagnosis=(diag,),
    )


# ---------------------------------------------------------------------- start-up


def warm_up() -> CompileReport:
    """Compile (the first run after an install) or load (later runs) all of the planner's compiled
    kernels now, and import the modules a plan imports on first use, so that the first real plan of
    the process pays for neither. Call it at start-up before time-limited planning (``busplan fuzz``
    does, in every worker); plain ``plan()`` calls work without it (a process whose kernels are not
    compiled yet says so on stderr before compiling them). Returns what was done (see
    :class:`busplan.core.kernels.CompileReport`)."""
    import osqp  # noqa: F401  (the fallback QP solver, imported when first used)
    import scipy.spatial  # noqa: F401  (corridors and the judge's distances, imported when first used)

    return compile_all(notify_stderr)
