"""The SQP loop (paper §IV-D) as named steps around a small state (docs/design.md §5):

    start → [ linearise → bound → solve → accept or back off → converged? ]* → judge → Plan

- **linearise**: the exact step maps (A_i, B_i, G_i) at the rollout of ū and the body points'
  offsets (exact ê_y at ŝ, partials from the body model);
- **bound**: the rows' entries and bounds, the anchors' spans moved where ŝ left them (widened where
  a point swings back), and for a QP without a previous active set the point bounds the other rows
  imply dropped;
- **solve**: the QP, once more without the trust region if that is what makes it infeasible, and
  with every span narrowed if a widened span may be;
- **accept or back off**: the next linearisation is the rollout of the new curvature (damped if it
  leaves the frame); an infeasible QP at a later iterate sends the linearisation halfway back;
- **converged?**: the estimated distance still to go (:func:`remaining`) ≤ ε_y and ε_ψ, with an
  undamped step and the lateral trust bound not binding (d_y < r/2);
- **judge**: the Cartesian judge measures the rolled-out path; only a path it finds clear is solved.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from busplan.core.errors import TimeLimitError
from busplan.core.kernels import kernel
from busplan.core.model import ModelError, Rollout, rollout_from_states
from busplan.judge.verify import Verdict, verify
from busplan.planning.anchors import Anchors
from busplan.planning.diagnosis import diagnose
from busplan.planning.distortion import PointOffsets
from busplan.planning.plan import Diagnosis, IterationRecord, Plan, PlanStatus, Timing
from busplan.planning.prepare import Problem
from busplan.planning.rows import (
    drop_implied_bounds,
    row_bounds,
    row_values,
    set_trust,
    stop_rows,
)
from busplan.qp.problem import BlockName, QPResult, quadratic_cost
from busplan.qp.status import QPStatus
from busplan.world.scenario import Scenario

FloatArray = NDArray[np.float64]

#: An SQP whose changes shrink by a ratio ρ ≥ RATE_CAP per iteration is not taken as contracting
#: (see remaining).
RATE_CAP = 0.95
#: How often an infeasible QP at a later SQP iterate sends the linearisation halfway back.
MAX_BACKOFFS = 3
#: What :func:`iterate` says when the loop goes on or has converged.
CONVERGED, NEXT, AGAIN = "converged", "next", "again"


@dataclass
class Outcome:
    """How the loop ended when it did not converge: the plan's status, message and diagnosis."""

    status: PlanStatus
    message: str
    diagnosis: tuple[Diagnosis, ...] = ()


@dataclass
class SQPState:
    """What the loop carries from one iteration to the next.

    u_bar, z_bar, sigma_bar: the linearisation (curvature (N,) [1/m], states (N+1, 2), travel (N+1,)
    [m]); u_prev: the previous linearisation's curvature (for back-offs); anchors: where each point
    reads its corridor bounds; trust: the trust radius [m]; line: the body points are
    linearised by the fixed-station line's partials from now on (:func:`iterate`); history and
    iterates: every iteration's record and rolled-out path; stop_scale: the factor the stop rows'
    windows are widened by (1 but after an infeasible QP, :func:`widen_stop`); stop_ceiling: the
    factor of the last widened windows the SQP settled with (they are widened to less from then
    on)."""

    u_bar: FloatArray
    z_bar: FloatArray
    sigma_bar: FloatArray
    trust: float
    timing: dict[str, float]
    u_prev: FloatArray | None = None
    anchors: Anchors | None = None
    backoffs: int = 0
    line: bool = False
    stop_scale: float = 1.0
    stop_ceiling: float = math.inf
    history: list[IterationRecord] = field(default_factory=list)
    iterates: list[Rollout] = field(default_factory=list)

    def spend(self, part: str, since: float) -> float:
        """Add the time since ``since`` to ``part`` of the timing; return the clock now."""
        now = time.perf_counter()
        self.timing[part] += now - since
        return now


@dataclass
class Linearisation:
    """One iteration's QP data: the entries and bounds of every row, the offsets they came from, and
    the stretches where a corridor was too narrow."""

    values: FloatArray
    lower: FloatArray
    upper: FloatArray
    offsets: PointOffsets
    closed: list[Diagnosis]


def run(
    prob: Problem,
    u_init: FloatArray | None,
    t_start: float,
    timing: dict[str, float],
    initial_trust: float = math.inf,
    warm_anchors: tuple[FloatArray, FloatArray] | None = None,
) -> Plan:
    """The SQP of ``prob`` from the initial curvature ``u_init`` (default :func:`initial_guess`),
    judged: the plan, whatever its outcome."""
    cfg = prob.settings
    deadline = t_start + cfg.time_limit if cfg.time_limit is not None else math.inf
    state = start(prob, u_init, initial_trust, timing)
    if isinstance(state, Diagnosis):
        return failed(prob.scenario, PlanStatus.INFEASIBLE, state, t_start, timing)
    outcome: Outcome | None = Outcome(
        PlanStatus.NOT_CONVERGED, f"no convergence in {cfg.max_iterations} SQP iterations"
    )
    for _ in range(cfg.max_iterations):
        step = iterate(prob, state, deadline, warm_anchors)
        if isinstance(step, Outcome):
            outcome = step
            break
        if step == CONVERGED:
            outcome = None
            break
    return finish(prob, state, outcome, t_start, deadline)


def start(
    prob: Problem, u_init: FloatArray | None, initial_trust: float, timing: dict[str, float]
) -> SQPState | Diagnosis:
    """The first linearisation: the rollout of the initial curvature (held prefix kept), or why the
    bus cannot be steered back towards the reference from its start state."""
    grid, n = prob.grid, prob.layout.n
    t0 = time.perf_counter()
    u_bar = initial_guess(prob) if u_init is None else np.asarray(u_init, dtype=float).copy()
    if u_bar.shape == (n,):
        u_bar[: len(prob.fixed)] = prob.fixed
    if u_bar.shape != (n,):
        raise ValueError(f"initial_curvature must have shape ({n},), got {u_bar.shape}")
    try:
        z_bar, sigma_bar = prob.roll(u_bar)
    except ModelError as exc:
        timing["geometry"] += time.perf_counter() - t0
        s = grid.stations
        return Diagnosis(
            "start state",
            float(s[0]),
            float(s[exc.station]),
            f"from the start state (e_y = {prob.z0[0]:.2f} m, e_psi = {prob.z0[1]:.3f} rad, curvature "
            f"{prob.u0:.3f} 1/m) the bus cannot be steered back towards the reference within its "
            f"curvature and rate limits before s = {s[exc.station]:.1f} m: start closer to the lane "
            "centre, better aligned, or with less curvature",
        )
    timing["geometry"] += time.perf_counter() - t0
    trust = float(initial_trust) if initial_trust > 0 else math.inf
    return SQPState(u_bar, z_bar, sigma_bar, trust, timing)


def iterate(
    prob: Problem, state: SQPState, deadline: float, warm_anchors: tuple[FloatArray, FloatArray] | None
) -> Outcome | str:
    """One SQP iteration: CONVERGED, NEXT (go on), AGAIN (backed off; go on), or the
    :class:`Outcome` that ends the loop."""
    t_it = t3 = time.perf_counter()
    lin: Linearisation | None = None
    while True:
        if lin is None:
            lin = linearise(prob, state, t3, warm_anchors)
        if lin.closed and state.anchors is not None and state.anchors.narrow():
            lin = None
            continue  # a span can close a corridor that the points' last ŝ alone does not (below)
        if lin.closed:
            return Outcome(PlanStatus.INFEASIBLE, lin.closed[0].text, tuple(lin.closed))
        late = hand_time(prob, state, deadline)
        if late is not None:
            return late
        t2 = time.perf_counter()
        res = solve(prob, state, lin)
        t3 = state.spend("solve", t2)
        if res.status.infeasible and state.anchors is not None and state.anchors.narrow():
            # a span widened against a swing (anchors.py) takes the tightest bounds of two places
            # and can be what makes the QP infeasible: once more with every point's bounds read at
            # its last ŝ alone, so that no refusal is owed to the spans
            lin = None
            continue
        if res.status.infeasible and prob.line_fallback and not state.line:
            # the projection's rows linearise the exact offsets, but far from the solution (a first
            # guess turned across the road) they can make a QP infeasible that the fixed-station
            # line's rows, which lean on e_ψ by 1/cos φ, do not: once more with those, and go on
            # with them, so that no refusal is owed to the choice of partials (and none to the
            # clock: out of time, not converged)
            state.line = True
            lin = None
            continue
        if not (res.status.infeasible and widen_stop(prob, state)):
            break
        restop(prob, state, lin)  # only the stop rows' bounds change: no new linearisation
    if not res.status.solved:
        state.history.append(
            IterationRecord(math.nan, math.nan, math.nan, res.status, res.iterations, t3 - t_it)
        )
        if back_off(prob, state, res):
            return AGAIN
        return failure(prob, state, res, lin)
    return accept(prob, state, res, t_it)


def hand_time(prob: Problem, state: SQPState, deadline: float) -> Outcome | None:
    """Give the QP solver the time left before ``deadline``; the not-converged outcome if none is."""
    left = deadline - time.perf_counter()
    if left <= 0:
        message = f"time limit {prob.settings.time_limit} s reached after {len(state.history)} SQP iterations"
        return Outcome(PlanStatus.NOT_CONVERGED, message)
    if math.isfinite(left):
        prob.workspace.settings["time_limit"] = left
        prob.workspace.update_settings(time_limit=left)
    return None


def linearise(
    prob: Problem, state: SQPState, t_it: float, warm_anchors: tuple[FloatArray, FloatArray] | None
) -> Linearisation:
    """The step maps and body offsets at the linearisation (geometry), then the rows' entries and
    bounds with the anchors' spans moved where ŝ left them (:meth:`Anchors.follow`), less the point
    bounds the other rows imply when the QP has no previous active set (assembly)."""
    A, B, G, _ = prob.discretize(state.z_bar, state.u_bar)
    off = prob.offsets(state.z_bar, state.line)
    t1 = state.spend("geometry", t_it)
    cell = prob.corridors.spacing
    if state.anchors is None:
        state.anchors = Anchors.first(off.s_hat, prob.grid.stations[1:], warm_anchors, prob.settings.step)
    state.anchors.follow(off.s_hat, cell)
    stop = stop_rows(prob, state.z_bar, state.line, state.stop_scale)
    lower, upper, closed = row_bounds(
        prob,
        state.z_bar,
        off,
        state.anchors.reach(cell),
        G,
        state.sigma_bar,
        state.trust,
        None if stop is None else stop[1:],
    )
    values = row_values(prob, A, B, off, None if stop is None else stop[0])
    if not closed and prob.workspace.method == "active-set" and prob.workspace.active is None:
        # a QP without a previous active set is solved by dual steps from the empty set, whose work
        # grows with the one-sided rows; a warm one is mostly proved by the KKT shortcut, for which
        # dropping costs more than it saves (and changes the bound pattern the solver keeps); OSQP
        # carries every row either way
        drop_implied_bounds(prob, off, lower, upper)
    state.spend("assembly", t1)
    return Linearisation(values, lower, upper, off, closed)


def solve(prob: Problem, state: SQPState, lin: Linearisation) -> QPResult:
    """The QP, warm-started from the linearisation; if it is infeasible under a finite trust region,
    once more without it (the trust region may be what makes it infeasible)."""
    lay, n = prob.layout, prob.layout.n
    x_guess = np.zeros(lay.n_var)
    x_guess[lay.ey(np.arange(n + 1))] = state.z_bar[:, 0]
    x_guess[lay.ep(np.arange(n + 1))] = state.z_bar[:, 1]
    if lay.articulated:
        x_guess[lay.phi(np.arange(n + 1))] = state.z_bar[:, 2]
    x_guess[lay.u(np.arange(n))] = state.u_bar
    res = prob.workspace.solve(lin.values, lin.lower, lin.upper, x_guess)
    if res.status.infeasible and math.isfinite(state.trust):
        state.trust = math.inf
        set_trust(prob, state.z_bar, state.trust, lin.lower, lin.upper)
        res = prob.workspace.solve(lin.values, lin.lower, lin.upper, x_guess)
    return res


#: The factor each widening multiplies the stop rows' windows by, and the widest factor (a
#: 0.1 mm door position widened to 10 cm, 10⁻⁵ rad of heading to 0.6°).
STOP_WIDENING, STOP_WIDEST = 4.0, 1024.0


def widen_stop(prob: Problem, state: SQPState) -> bool:
    """After an infeasible QP of a plan with a stop: solve the iteration again with the stop rows'
    windows (position, heading, the gap's far end, curvature) :data:`STOP_WIDENING` times wider,
    up to :data:`STOP_WIDEST` and below the ceiling; False when there is no stop or no wider
    windows are left.

    The stop rows are linearised at the iterate like the body rows, but their windows are narrow
    (a 1 cm door position), so a linearisation far from the docking pose can make the QP
    infeasible although the docked path exists. The SQP goes on with the widened windows until it
    settles, then holds the true windows again (:func:`accept` never ends the SQP on widened
    ones): from a settled iterate the linearisation is near a docked path, if one is near. If that
    QP is infeasible too, the windows are widened again, but to less than the ones the SQP settled
    with (the ceiling falls at every settling, so the SQP cannot cycle), and a refusal comes from a
    QP linearised at or after a settled iterate of wider windows, not at the first guess."""
    wider = state.stop_scale * STOP_WIDENING
    if prob.docking is None or wider > STOP_WIDEST or wider >= state.stop_ceiling:
        return False
    state.stop_scale = wider
    return True


def restop(prob: Problem, state: SQPState, lin: Linearisation) -> None:
    """The stop rows' bounds of ``lin`` at the present widening (:func:`widen_stop`), in place; their
    entries do not depend on it."""
    stop = stop_rows(prob, state.z_bar, state.line, state.stop_scale)
    if stop is not None:
        rows = prob.structure.rows_of(BlockName.STOP)
        lin.lower[rows], lin.upper[rows] = stop[1], stop[2]


def back_off(prob: Problem, state: SQPState, res: QPResult) -> bool:
    """After an infeasible QP at a later iterate: the linearisation halfway back to the previous one
    (at most MAX_BACKOFFS times); False when there is nothing to go back to."""
    if not res.status.infeasible or state.u_prev is None or state.backoffs >= MAX_BACKOFFS:
        return False
    state.backoffs += 1
    try:
        u_half = 0.5 * (state.u_prev + state.u_bar)
        z_half, sigma_half = prob.roll(u_half)
    except ModelError:
        return False
    state.u_bar, state.z_bar, state.sigma_bar = u_half, z_half, sigma_half
    return True


def failure(prob: Problem, state: SQPState, res: QPResult, lin: Linearisation) -> Outcome:
    """The outcome of a QP that did not solve: infeasible with the certificate's diagnosis, or not
    converged with what the solver said."""
    k = len(state.history)
    if res.status.infeasible:
        if not np.any(res.infeasibility_certificate):
            res = prob.workspace.certificate(lin.values, lin.lower, lin.upper)
        diagnosis = diagnose(prob, res, lin.offsets)
        return Outcome(
            PlanStatus.INFEASIBLE, diagnosis[0].text if diagnosis else f"the QP is {res.status}", diagnosis
        )
    if res.status is QPStatus.UNPROVEN:
        return Outcome(
            PlanStatus.NOT_CONVERGED,
            f"the QP of SQP iteration {k} is infeasible or feasible by a margin below rounding (the "
            "active-set method found it infeasible twice, without a certificate that holds, and OSQP did "
            "not decide within its budget): no path, and no diagnosis",
        )
    return Outcome(
        PlanStatus.NOT_CONVERGED, f"the QP solver stopped with status '{res.status}' at SQP iteration {k}"
    )


def accept(prob: Problem, state: SQPState, res: QPResult, t_it: float) -> Outcome | str:
    """Take the QP's solution: record the changes, make the rollout of the new curvature (damped
    while it leaves the road-aligned frame) the next linearisation, and test convergence."""
    lay, n, cfg = prob.layout, prob.layout.n, prob.settings
    x = res.x
    d_lat = float(np.max(np.abs(x[lay.ey(np.arange(n + 1))] - state.z_bar[:, 0])))
    d_head = float(np.max(np.abs(x[lay.ep(np.arange(n + 1))] - state.z_bar[:, 1])))
    cost = quadratic_cost(prob.workspace.P, x)
    t4 = time.perf_counter()
    alpha = damped_step(prob, state, x[lay.u(np.arange(n))])
    if alpha == 0.0:
        return Outcome(
            PlanStatus.NOT_CONVERGED, "the planned curvature leaves the road-aligned frame; no usable iterate"
        )
    state.spend("geometry", t4)
    last = (
        state.history[-1] if state.history and math.isfinite(state.history[-1].max_change_lateral) else None
    )
    settled = (
        remaining(d_lat, last.max_change_lateral if last else None) <= cfg.tol_lateral
        and remaining(d_head, last.max_change_heading if last else None) <= cfg.tol_heading
    )
    state.history.append(
        IterationRecord(d_lat, d_head, cost, res.status, res.iterations, time.perf_counter() - t_it)
    )
    state.iterates.append(rollout_from_states(prob.grid, state.z_bar, state.sigma_bar, state.u_bar))
    done = settled and alpha == 1.0 and d_lat < 0.5 * state.trust
    if state.stop_scale > 1.0:  # widened windows: a step towards the docking pose, not a plan
        if done:
            state.stop_ceiling, state.stop_scale = state.stop_scale, 1.0
    elif done:
        return CONVERGED
    state.trust = next_trust(state.history, state.trust)
    return NEXT


def damped_step(prob: Problem, state: SQPState, u_new: FloatArray) -> float:
    """Move the linearisation to the rollout of ū + α(u_new − ū), α = 1, ½, … (5 tries) until it
    stays in the road-aligned frame; the α taken, or 0 when none did (the state is then unchanged)."""
    alpha = 1.0
    for _attempt in range(5):
        try:
            u_try = state.u_bar + alpha * (u_new - state.u_bar)
            z_try, sigma_try = prob.roll(u_try)
        except ModelError:
            alpha *= 0.5
            continue
        state.u_prev = state.u_bar
        state.u_bar, state.z_bar, state.sigma_bar = u_try, z_try, sigma_try
        return alpha
    return 0.0


def finish(prob: Problem, state: SQPState, outcome: Outcome | None, t_start: float, deadline: float) -> Plan:
    """The plan: a converged path (``outcome`` None) is judged and solved or unsafe; otherwise the
    outcome's status, with the last iterate as the path."""
    path = state.iterates[-1] if state.iterates else None
    verdict, verified = None, False
    if outcome is None and path is not None:
        verdict, late = judge(prob, state, path, deadline)
        verified = verdict is not None
        if late is not None:
            outcome = Outcome(PlanStatus.NOT_CONVERGED, late)
    if verdict is not None:
        outcome = _judged(state, verdict)
    elif outcome is None:
        outcome = Outcome(PlanStatus.NOT_CONVERGED, "")
    t = state.timing
    return Plan(
        status=outcome.status,
        message=outcome.message,
        scenario=prob.scenario.name,
        bus=prob.scenario.bus,
        path=path,
        verdict=verdict,
        iterations=tuple(state.history),
        timing=Timing(time.perf_counter() - t_start, t["geometry"], t["assembly"], t["solve"]),
        diagnosis=outcome.diagnosis,
        iterates=tuple(state.iterates),
        verified=verified,
        trust_radius=state.trust,
        anchors=state.anchors.stacked() if state.anchors is not None else None,
        active_set=(
            prob.structure.describe(*prob.workspace.active, prob.grid.stations)
            if prob.workspace.active is not None
            else None
        ),
    )


def judge(
    prob: Problem, state: SQPState, path: Rollout, deadline: float
) -> tuple[Verdict | None, str | None]:
    """The Cartesian judge on the converged path, unless the time limit leaves no time for it: the
    verdict, or None and why the path is not verified."""
    cfg, k = prob.settings, len(state.history)
    if time.perf_counter() > deadline:
        return None, (
            f"converged in {k} SQP iterations, but the time limit {cfg.time_limit} s was reached before "
            "the Cartesian judge could check the path: not verified"
        )
    t5 = time.perf_counter()
    try:
        verdict = verify(
            prob.scenario,
            path.x,
            path.y,
            path.heading,
            articulation=path.articulation,
            stop_index=prob.docking.index if prob.docking is not None else None,
            sweepable_is_obstacle=cfg.sweepable_is_obstacle,
            require_wheels_in_drivable=cfg.wheelbase_constraint,
            spacing=cfg.judge_spacing,
            deadline=deadline,
            report=cfg.judge_report,
        )
    except TimeLimitError as late:
        state.spend("geometry", t5)
        return None, (
            f"converged in {k} SQP iterations, but the time limit {cfg.time_limit} s was reached while "
            f"the Cartesian judge checked the path ({late}): not verified"
        )
    state.spend("geometry", t5)
    return verdict, None


def _judged(state: SQPState, verdict: Verdict) -> Outcome:
    """Solved when the judge finds the path safe (noting QPs OSQP solved inaccurately), else unsafe."""
    if not verdict.safe:
        return Outcome(
            PlanStatus.UNSAFE,
            "converged, but the Cartesian judge rejects the path: " + "; ".join(verdict.problems),
        )
    message = f"converged in {len(state.history)} SQP iterations; clearance {verdict.min_clearance:.3f} m"
    inexact = [k + 1 for k, it in enumerate(state.history) if it.qp_status == QPStatus.SOLVED_INACCURATE]
    if inexact:
        message += (
            f" (OSQP reported 'solved inaccurate' at SQP iteration(s) {', '.join(map(str, inexact))}; "
            "the judge checked the path)"
        )
    return Outcome(PlanStatus.SOLVED, message)


def failed(
    scenario: Scenario, status: PlanStatus, diag: Diagnosis, t_start: float, timing: dict[str, float]
) -> Plan:
    """A plan that ended before its SQP: no path, one diagnosis."""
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


# ---------------------------------------------------------------------- small steps
def remaining(change: float, previous: float | None) -> float:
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


def initial_guess(prob: Problem) -> FloatArray:
    """Curvature of a path-following controller that steers the bus from its start state onto the
    reference: u = κ cos e_ψ/(1 − κ e_y) − k_1 (e_y − e_t) − k_2 e_ψ (critically damped over ~8 m),
    within the curvature and rate limits, starting from u_0. The target offset e_t is 0, but for a
    stop (:func:`stop_target`)."""
    grid, bus = prob.grid, prob.scenario.bus
    u = np.empty(grid.n)
    _track(
        grid.kappa_at_stations, float(prob.z0[0]), float(prob.z0[1]), float(prob.u0),
        np.ascontiguousarray(prob.fixed, dtype=np.float64), grid.step, bus.max_curvature_rate * grid.step,
        bus.max_curvature, stop_target(prob), u,
    )  # fmt: skip
    return u


#: How far ahead of the stop station the initial guess's target reaches the docking offset [m]
#: (the controller settles over ~8 m), and over how long it moves there and back [m].
STOP_LEAD, STOP_RAMP = 8.0, 20.0


def stop_target(prob: Problem) -> FloatArray:
    """The initial guess's target offset e_t at every station [m]: 0, and with a stop a smooth step
    (3x² − 2x³) to the docking offset over STOP_RAMP m ending STOP_LEAD m before the stop station,
    held to the stop, and back to 0 over STOP_RAMP m after it."""
    s = prob.grid.stations
    target = np.zeros(len(s))
    d = prob.docking
    if d is None:
        return target
    e_dock = float(np.interp(d.s, d.kerb_s, d.kerb_e)) - d.sign * (
        0.5 * sum(d.gap) + prob.scenario.bus.half_width
    )

    def step(x: FloatArray) -> FloatArray:
        c = np.clip(x, 0.0, 1.0)
        return c * c * (3.0 - 2.0 * c)

    up = step((s - (d.s - STOP_LEAD - STOP_RAMP)) / STOP_RAMP)
    down = step((s - d.s) / STOP_RAMP)
    return np.asarray(e_dock * up * (1.0 - down), dtype=np.float64)


@kernel("F1, f8, f8, f8, F1, f8, f8, f8, F1, F1")
def _track(
    kap: FloatArray, ey: float, ep: float, prev: float, fixed: FloatArray, h: float, du: float, umax: float,
    target: FloatArray, u: FloatArray,
) -> None:  # fmt: skip
    """:func:`initial_guess` station by station (gains k₁ = 1/64 1/m², k₂ = 1/4 1/m) towards the
    target offsets; the first len(fixed) curvatures are the fixed ones."""
    k1, k2 = 1.0 / 64.0, 2.0 / 8.0
    for i in range(u.shape[0]):
        k = kap[i]
        g = max(1.0 - k * ey, 0.05)
        want = k * math.cos(ep) / g - k1 * (ey - target[i]) - k2 * ep
        ui = fixed[i] if i < fixed.shape[0] else min(max(want, prev - du, -umax), prev + du, umax)
        u[i] = ui
        prev = ui
        ey += h * g * math.tan(ep)
        ep += h * (g * ui / math.cos(ep) - k)


def next_trust(history: list[IterationRecord], trust: float) -> float:
    """Halve the trust radius when the lateral change stops shrinking (the SQP oscillates)."""
    if len(history) < 2:
        return trust
    now, before = history[-1].max_change_lateral, history[-2].max_change_lateral
    if now > 0.7 * before:
        return max(min(trust, now) * 0.5, 1e-3)
    return trust
