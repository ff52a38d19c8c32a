"""The planner's entry point: :func:`plan` prepares a plan (:mod:`busplan.planning.prepare`) and runs
its SQP (:mod:`busplan.planning.sqp`), whose every returned path the Cartesian judge has measured
(docs/design.md §5). :func:`warm_up` readies the compiled kernels before time-limited planning.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import NDArray

from busplan.core.errors import TimeLimitError
from busplan.core.kernels import CompileReport, compile_all, ensure_compiled, notify_stderr
from busplan.judge.space import start_judged_space
from busplan.planning import sqp
from busplan.planning.corridors import Corridors
from busplan.planning.global_step import LEAST_TIME, global_step, needs_global_step, without_time
from busplan.planning.plan import Diagnosis, Plan, PlanStatus
from busplan.planning.prepare import ClosedError, build_corridors, prepare, release, resolve_settings
from busplan.planning.settings import PlannerSettings, check_sizes
from busplan.qp.problem import ActiveRows
from busplan.world.scenario import Scenario, StartState

FloatArray = NDArray[np.float64]

__all__ = ["build_corridors", "plan", "resolve_settings", "warm_up"]


def plan(
    scenario: Scenario,
    settings: PlannerSettings | None = None,
    *,
    initial_curvature: FloatArray | None = None,
    corridors: Corridors | None = None,
    s_start: float | None = None,
    horizon: float | None = None,
    start: StartState | None = None,
    fixed_curvature: FloatArray | None = None,
    warm_start: ActiveRows | None = None,
    initial_trust: float = math.inf,
    warm_anchors: tuple[FloatArray, FloatArray] | None = None,
) -> Plan:
    """Plan a path for ``scenario``; never raises for a scenario that loaded (outcomes are statuses),
    but :class:`busplan.core.errors.SettingsError` for settings that do not fit it (a spacing that
    cuts the reference into more pieces than a plan may hold: :func:`busplan.planning.settings.
    check_sizes`; a rigid-bus body model for an articulated bus).

    initial_curvature: an initial guess ū (N,) [1/m] for the first linearisation; by default a simple
        path-following controller's curvature along the reference.
    corridors: corridors built once by :func:`build_corridors` (they depend only on the scenario and
        the settings), to save rebuilding them on every plan of the same scene.
    s_start: station of the rear axle at the start [m] (default the scenario's start station, 0
        unless the file says otherwise); start: the rear-axle state there (default
        ``scenario.start``). horizon: planned length along the reference [m] (default: until the
        front bumper reaches the end of the reference).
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
    warm_anchors: (stations (M,) [m], anchors (M, P, 3) or (M, P) [m]) of an earlier plan (its
        ``path.s[1:]`` and ``anchors``): where its points read their corridor bounds (each point's
        last ŝ and the span of stations its bounds held for, or the last ŝ alone), taken over where
        they are within half a corridor cell of this plan's projections, so that a plan started from
        a converged one reads the same bounds and is at its fixed point. Like ``initial_trust`` this
        may make the SQP settle at a neighbouring fixed point of the one a cold start would reach
        (the corridor bounds are piecewise constant in s): the plan the bus already follows.

    A full plan (from the start to the end of the reference, no held curvature) that finds no safe
    path along the reference takes the global step (``PlannerSettings.global_step``,
    :mod:`busplan.planning.global_step`): the SQP along a guide line, then a bounded search; a
    refusal says what each of them found.

    Plans of one scenario object reuse their QP solver's caches (:class:`busplan.planning.prepare.
    SolverCache`), which change results only to rounding: a plan of a freshly loaded scenario
    depends on its inputs alone, whatever thread or process it runs in.
    """
    cfg = resolve_settings(scenario, settings)
    check_sizes(cfg, scenario.reference.length)
    ensure_compiled(notify_stderr)  # once per process: compiles (saying so) only what is not cached
    start_judged_space(scenario)  # a fresh scenario's judged space, made beside the plan (judge/space.py)
    t_start = time.perf_counter()
    deadline = t_start + cfg.time_limit if cfg.time_limit is not None else math.inf
    station = scenario.start.station
    s_start = station if s_start is None else float(s_start)
    first = _sqp_plan(
        scenario, cfg, initial_curvature, corridors, s_start, horizon, start, fixed_curvature, warm_start,
        initial_trust, warm_anchors, t_start,
    )  # fmt: skip
    whole = (
        s_start == station and horizon is None and fixed_curvature is None and start in (None, scenario.start)
    )
    if not (whole and needs_global_step(scenario, first, cfg)):
        return first
    if time.perf_counter() + LEAST_TIME > deadline:
        return without_time(first, t_start)
    return global_step(scenario, cfg, first, _along, t_start, deadline)


def _along(scenario: Scenario, cfg: PlannerSettings) -> Plan:
    """The SQP alone (no global step) from the scenario's start to the end of its reference."""
    return _sqp_plan(
        scenario, cfg, None, None, scenario.start.station, None, None, None, None, math.inf, None,
        time.perf_counter(),
    )  # fmt: skip


def _sqp_plan(
    scenario: Scenario,
    cfg: PlannerSettings,
    initial_curvature: FloatArray | None,
    corridors: Corridors | None,
    s_start: float,
    horizon: float | None,
    start: StartState | None,
    fixed_curvature: FloatArray | None,
    warm_start: ActiveRows | None,
    initial_trust: float,
    warm_anchors: tuple[FloatArray, FloatArray] | None,
    t_start: float,
) -> Plan:
    """The SQP of :func:`plan` (its arguments), without the global step."""
    timing = {"geometry": 0.0, "assembly": 0.0, "solve": 0.0}
    deadline = t_start + cfg.time_limit if cfg.time_limit is not None else math.inf
    try:
        begin = start or scenario.start
        prob = prepare(scenario, cfg, corridors, s_start, horizon, begin, fixed_curvature, deadline)
    except ClosedError as closed:
        return sqp.failed(scenario, PlanStatus.INFEASIBLE, closed.diagnosis, t_start, timing)
    except TimeLimitError as late:
        why = Diagnosis(
            "time limit",
            s_start,
            s_start,
            f"time limit {cfg.time_limit} s reached before the first SQP iteration ({late}); no path: "
            "build the corridors once with build_corridors and pass them to plan()",
        )
        return sqp.failed(scenario, PlanStatus.NOT_CONVERGED, why, t_start, timing)
    timing["geometry"] += time.perf_counter() - t_start
    if warm_start is not None and cfg.qp_solver == "active-set":
        rows, sides = prob.structure.locate(warm_start, prob.grid.stations, cfg.step)
        prob.workspace.prefer(rows, sides)
    try:
        return sqp.run(prob, initial_curvature, t_start, timing, initial_trust, warm_anchors)
    finally:
        release(prob)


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
