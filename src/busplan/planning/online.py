"""Online replanning on a moving horizon (docs/online.md).

:class:`OnlinePlanner` plans a window of the reference ahead of the bus every time it is asked
(:meth:`OnlinePlanner.replan`), in the manner of Autoware's path optimizer:

- **window**: stations s_start + i·Δs up to ``horizon`` [m] ahead of the rear axle (or the end of the
  route: the front bumper at the end of the reference), with the corridors built once for the scene;
- **start**: while the bus is close to the plan it follows (lateral deviation ≤ ``reset_lateral``,
  heading deviation ≤ ``reset_heading``), the new window starts at that plan's station m at or just
  behind the rear axle, *from that plan's state there* (e_y, e_ψ, u): the tracking controller, not the
  planner, removes the bus's small deviation from the plan, so localisation noise does not enter the
  plans. Otherwise (reset) it starts at the measured pose and curvature;
- **warm start**: if, moreover, the last replan succeeded, the previous curvature shifted by m stations
  is the first linearisation (its tail extended along the reference curvature) and its first
  ``fixed_steps`` curvatures are held (steering continuity: what the bus is about to do does not
  change under it);
- **cold start**: otherwise the planner's own initial guess, with only the start curvature held. A
  warm start that fails is retried at once with the same guess and only the start curvature held
  (the planner's initial guess, a controller back to the reference, fails inside tight passages);
- **fallback**: a replan that is not ``solved`` keeps the previous plan if the part of it from the bus
  onward (its stations from the last one at or behind the rear axle) is still judged safe by
  busplan.verify in the current scene and the bus is still within the reset thresholds of it;
  otherwise the bus is sent a *stop plan*: the previous plan cut at the last station up to which that
  judgement holds (at the bus, when the bus has left the previous plan).

Plans leave room for tracking: they are made with ``limit_margin`` of the bus's curvature and
curvature-rate limits (and of an articulated bus's articulation limit) and with
``tracking_margin`` added to the clearance and wheel margins.
Each plan builds its own QP workspace (the planner's API has no workspace to hand over).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from busplan.core.errors import ScenarioError, SettingsError
from busplan.core.model import Rollout, road_from_pose
from busplan.core.vehicle import ArticulatedBus
from busplan.judge.verify import Verdict, verify
from busplan.planning.plan import Plan, PlanStatus
from busplan.planning.planner import build_corridors, plan, resolve_settings
from busplan.planning.session import planning_session
from busplan.planning.settings import PlannerSettings
from busplan.world.scenario import Scenario, StartState

FloatArray = NDArray[np.float64]

#: A planner with the signature of :func:`busplan.plan` (tests inject failing ones).
PlannerFunction = Callable[..., Plan]


@dataclass(frozen=True)
class OnlineSettings:
    """Settings of :class:`OnlinePlanner`.

    horizon: planned length ahead of the rear axle [m] (default 60).
    fixed_steps: k, curvatures u_0..u_{k−1} held from the previous plan on a warm start (default 3,
        i.e. 1.5 m at Δs = 0.5 m); 1 holds only the start curvature.
    reset_lateral: cold start when the bus is farther than this from the previous plan, measured along
        the reference normal [m] (default 0.3).
    reset_heading: cold start when the bus's heading differs from the previous plan's by more [rad]
        (default 0.1).
    tracking_margin: added to the planner's clearance_margin and wheel_margin [m] (default 0.03): the
        tracking error the plans leave room for.
    limit_margin: plans use this fraction of the bus's max_curvature and max_curvature_rate (and of
        an articulated bus's max_articulation; default 0.9), so that the tracking controller has
        steering authority left within the bus's limits.
    min_window: no replan when less route than this is left ahead of the rear axle and the current
        plan already reaches the end of the route [m] (default 2; the planner needs ≥ 2 stations).
    judge_report: the replans' judge also measures the report figures max_overhang_exit and
        swept_area_outside_drivable (default False: they are None in the replans' verdicts and not
        computed; the safety verdict is the same). It sets the planner's judge_report. The
        driven path is always judged in full.
    """

    horizon: float = 60.0
    fixed_steps: int = 3
    reset_lateral: float = 0.3
    reset_heading: float = 0.1
    tracking_margin: float = 0.03
    limit_margin: float = 0.9
    min_window: float = 2.0
    judge_report: bool = False

    def __post_init__(self) -> None:
        for name in ("horizon", "reset_lateral", "reset_heading", "min_window"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise SettingsError(f"online setting {name} must be a positive number, got {v!r}")
        for name, most in (("horizon", 10_000.0), ("min_window", 10_000.0), ("reset_lateral", 100.0),
                           ("reset_heading", math.pi), ("tracking_margin", 10.0)):  # fmt: skip
            if getattr(self, name) > most:
                raise SettingsError(
                    f"online setting {name} must be at most {most:g}, got {getattr(self, name)!r}"
                )
        if self.horizon < self.min_window:
            raise SettingsError(
                f"online setting horizon ({self.horizon:g} m) must be at least min_window "
                f"({self.min_window:g} m): a shorter window leaves nothing to plan"
            )
        v = self.tracking_margin
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
            raise SettingsError(f"online setting tracking_margin must be a number ≥ 0, got {v!r}")
        v = self.limit_margin
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v <= 1:
            raise SettingsError(f"online setting limit_margin must be in (0, 1], got {v!r}")
        k = self.fixed_steps
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise SettingsError(f"online setting fixed_steps must be an integer ≥ 1, got {k!r}")
        if not isinstance(self.judge_report, bool):
            raise SettingsError(
                f"online setting judge_report must be true or false, got {self.judge_report!r}"
            )


class ReplanAction(StrEnum):
    """What the bus follows after a replan: the new plan, the previous plan (the replan failed but
    the rest of the previous plan is still judged safe), or a stop plan (the previous plan cut at the
    last station judged safe; no path at all when there was no previous plan)."""

    NEW_PLAN = "new plan"
    KEEP_PREVIOUS = "keep previous"
    STOP = "stop"


@dataclass(frozen=True)
class ReplanRecord:
    """One call of :meth:`OnlinePlanner.replan`.

    s: station of the rear axle on the reference [m] (from the given pose).
    attempted: a plan was computed (False near the end of the route, see OnlineSettings.min_window).
    warm: the plan was warm-started from the previous plan's curvature (see the module docstring);
    reason: why cold, or why the curvature prefix was released, or "".
    status: the attempted plan's status (None when not attempted).
    action: what the bus follows now; message: one sentence for a person.
    time_s: wall time of the whole replan, fallback judgement included [s].
    attempt: the attempted plan (None when not attempted).
    """

    s: float
    attempted: bool
    warm: bool
    reason: str
    status: PlanStatus | None
    action: ReplanAction
    message: str
    time_s: float
    attempt: Plan | None


class OnlinePlanner:
    """Moving-horizon replanning for one scene (see the module docstring).

    scenario: the scene; its start state is only used by the drive that starts there.
    settings: planner settings (default: the defaults with the scenario's [planner] overrides); the
        margins of ``online`` are added to them.
    online: :class:`OnlineSettings`.
    planner: the planning function (default :func:`busplan.plan`); tests inject failing ones.

    After each :meth:`replan`, ``current`` is the plan the bus follows (None if it has none) and
    ``last`` the :class:`ReplanRecord`.
    """

    def __init__(
        self,
        scenario: Scenario,
        settings: PlannerSettings | None = None,
        online: OnlineSettings | None = None,
        *,
        planner: PlannerFunction = plan,
    ) -> None:
        self.online = online or OnlineSettings()
        base = resolve_settings(scenario, settings)
        m = self.online.tracking_margin
        self.settings = replace(
            base,
            clearance_margin=base.clearance_margin + m,
            wheel_margin=base.wheel_margin + m,
            judge_report=self.online.judge_report,
        )
        self._planner = planner
        self.current: Plan | None = None
        self.last: ReplanRecord | None = None
        self._failed = False
        self._s_hint: float | None = None
        self._set_scene(scenario)

    # ------------------------------------------------------------------ the scene
    def _set_scene(self, scenario: Scenario) -> None:
        self.scenario = scenario
        bus = scenario.bus
        f = self.online.limit_margin
        planning_bus = replace(
            bus, max_curvature=f * bus.max_curvature, max_curvature_rate=f * bus.max_curvature_rate
        )
        if isinstance(planning_bus, ArticulatedBus):
            planning_bus = replace(planning_bus, max_articulation=f * planning_bus.max_articulation)
        #: the scene as the planner sees it: the bus with the reduced steering limits, and no bus stop
        #: (docking is planned whole, by busplan.plan; a replan window does not dock)
        self.planning_scenario = replace(scenario, bus=planning_bus, stop=None)
        self.corridors = build_corridors(self.planning_scenario, self.settings)

    def update_scenario(self, scenario: Scenario) -> None:
        """The scene changed (e.g. an obstacle appeared): rebuild the corridors. The reference and the
        bus must stay the same. The current plan is kept until the next replan."""
        old = self.scenario
        if scenario.reference is not old.reference and not np.array_equal(
            scenario.reference.waypoints, old.reference.waypoints
        ):
            raise ScenarioError("an updated scene must keep the reference path of the drive")
        if scenario.bus != old.bus:
            raise ScenarioError("an updated scene must keep the bus of the drive")
        self._set_scene(scenario)

    @property
    def route_end(self) -> float:
        """Station of the rear axle when the front bumper is at the end of the reference [m]."""
        return self.scenario.reference.length - self.scenario.bus.front

    # ------------------------------------------------------------------ replanning
    def replan(
        self, pose: tuple[float, float, float], curvature: float, articulation: float | None = None
    ) -> Plan | None:
        """Plan from the measured rear-axle ``pose`` (x [m], y [m], heading [rad]) with the bus's
        current path ``curvature`` [1/m] (the start curvature of a window that starts at the pose,
        i.e. after a reset; otherwise the window starts on the plan being followed, with its
        curvature). For an articulated bus the pose is the middle axle's and ``articulation`` the
        measured articulation angle [rad] (default: the steady value of ``curvature``), used like
        the curvature. Returns the plan the bus should follow now (``current``), or None when there
        is none (the first plan failed). See ``last`` for what happened."""
        with planning_session():  # BLAS on one thread, no garbage collection inside the cycle
            return self._replan(pose, curvature, articulation)

    def _replan(
        self, pose: tuple[float, float, float], curvature: float, articulation: float | None
    ) -> Plan | None:
        """:meth:`replan` inside its planning session."""
        t0 = time.perf_counter()
        ref, step = self.scenario.reference, self.settings.step
        x, y, heading = (float(v) for v in pose)
        s_a, ey_a, ep_a = road_from_pose(ref, x, y, heading, self._s_hint)
        s_b, ey_b, ep_b = float(s_a), float(ey_a), float(ep_a)
        self._s_hint = s_b
        prev = self.current
        prev_path = prev.path if prev is not None else None
        if (
            prev_path is not None
            and prev_path.s[-1] >= self.route_end - step - 1e-6
            and self.route_end - s_b < self.online.min_window
        ):
            msg = f"s = {s_b:.2f} m: less than {self.online.min_window:g} m of route left; keeping the plan"
            return self._record(s_b, False, "", ReplanAction.KEEP_PREVIOUS, msg, t0, None)

        far = self._deviation(prev_path, s_b, ey_b, ep_b) if prev_path is not None else "no previous plan"
        attempt: Plan | None = None
        warm, reason = False, far or ("the last replan failed" if self._failed else "")
        if not far and prev_path is not None:
            m = math.floor((s_b - float(prev_path.s[0])) / step + 1e-6)
            m = min(max(m, 0), max(len(prev_path.s) - 2, 0))
            s_start = float(prev_path.s[m])
            start = _state_at(prev_path, m)
            if not self._failed:
                attempt = self._plan_warm(prev_path, m, s_b, self.online.fixed_steps)
                warm = True
                if attempt.status is not PlanStatus.SOLVED and self.online.fixed_steps > 1:
                    reason = (
                        f"the warm start was {attempt.status.value} ({attempt.message}); "
                        "retried without holding the curvature prefix"
                    )
                    attempt = self._plan_warm(prev_path, m, s_b, 1)
        else:
            umax = self.planning_scenario.bus.max_curvature
            s_start = s_b
            start = StartState(ey_b, ep_b, min(max(float(curvature), -umax), umax))
            if isinstance(self.scenario.bus, ArticulatedBus):
                phi = (
                    articulation
                    if articulation is not None
                    else self.scenario.bus.default_articulation(start.curvature)
                )
                start = replace(start, articulation_angle=float(phi))
        if attempt is None:
            attempt = self._planner(
                self.planning_scenario,
                self.settings,
                corridors=self.corridors,
                s_start=s_start,
                horizon=self._horizon(s_start, s_b),
                start=start,
            )
        if attempt.status is PlanStatus.SOLVED and attempt.path is not None:
            self.current = attempt
            self._failed = False
            msg = f"s = {s_b:.2f} m: {attempt.message}"
            return self._record(s_b, warm, reason, ReplanAction.NEW_PLAN, msg, t0, attempt)
        self._failed = True
        action, msg = self._fallback(prev, s_b, ey_b, ep_b, attempt)
        return self._record(s_b, warm, reason, action, msg, t0, attempt)

    def _record(
        self,
        s: float,
        warm: bool,
        reason: str,
        action: ReplanAction,
        message: str,
        t0: float,
        attempt: Plan | None,
    ) -> Plan | None:
        status = attempt.status if attempt is not None else None
        self.last = ReplanRecord(
            s, attempt is not None, warm, reason, status, action, message, time.perf_counter() - t0, attempt
        )
        return self.current

    def _deviation(self, prev: Rollout, s_b: float, ey_b: float, ep_b: float) -> str:
        """Why the bus at road state (s_b, ey_b, ep_b) is too far from the plan ``prev``, or ""."""
        if not prev.s[0] - self.settings.step <= s_b <= prev.s[-1]:
            return f"the bus (s = {s_b:.2f} m) is outside the previous plan"
        dev_y = ey_b - float(np.interp(s_b, prev.s, prev.e_y))
        dev_psi = ep_b - float(np.interp(s_b, prev.s, prev.e_psi))
        if abs(dev_y) > self.online.reset_lateral:
            return f"the bus deviates {dev_y:+.2f} m from the previous plan"
        if abs(dev_psi) > self.online.reset_heading:
            return f"the bus's heading deviates {dev_psi:+.3f} rad from the previous plan"
        return ""

    def _horizon(self, s_start: float, s_b: float) -> float:
        """A horizon for :func:`busplan.plan` giving ⌈(s_b + H − s_start)/Δs⌉ stations (half a step
        of slack so the planner's rounding cannot lose one)."""
        step = self.settings.step
        n = math.ceil((s_b + self.online.horizon - s_start) / step - 1e-9)
        return (n + 0.5) * step

    def _n_stations(self, s_start: float, horizon: float) -> int:
        """The planner's number of intervals for this window (its own formula)."""
        s_end = min(self.route_end, s_start + horizon)
        return math.floor((s_end - s_start) / self.settings.step + 1e-9)

    def _plan_warm(self, prev: Rollout, m: int, s_b: float, hold: int) -> Plan:
        """Plan from the previous plan's station m, its curvature shifted by m as the initial guess,
        its first ``hold`` curvatures from there held, its last QP's active set as the first QP's
        starting guess, its final trust radius and the stations its points read their bounds at."""
        s_start = float(prev.s[m])
        horizon = self._horizon(s_start, s_b)
        n = self._n_stations(s_start, horizon)
        start = _state_at(prev, m)
        guess = self._shifted_curvature(prev, m, n)
        fixed = guess[: min(hold, max(n, 1))]
        active = self.current.active_set if self.current is not None else None
        trust = self.current.trust_radius if self.current is not None else math.inf
        anchors = None
        if self.current is not None and self.current.anchors is not None and self.current.path is not None:
            anchors = (self.current.path.s[1:], self.current.anchors)
        return self._planner(
            self.planning_scenario,
            self.settings,
            corridors=self.corridors,
            s_start=s_start,
            horizon=horizon,
            start=start,
            initial_curvature=guess if n >= 2 else None,
            fixed_curvature=fixed,
            warm_start=active,
            initial_trust=trust,
            warm_anchors=anchors,
        )

    def _shifted_curvature(self, prev: Rollout, m: int, n: int) -> FloatArray:
        """The previous curvature u_m, u_{m+1}, … (n values); the tail beyond the previous plan
        follows the reference curvature, approached within the planning rate limit."""
        u = np.asarray(prev.curvature[:-1], dtype=float)[m : m + n]
        if len(u) >= n:
            return u.copy()
        bus = self.planning_scenario.bus
        step = self.settings.step
        s_tail = float(prev.s[m]) + step * np.arange(len(u), n)
        kappa = self.scenario.reference.curvature(s_tail)
        du = 0.9 * bus.max_curvature_rate * step
        tail = np.empty(len(s_tail))
        last = float(u[-1]) if len(u) else float(prev.curvature[-1])
        for i, k in enumerate(kappa.tolist()):
            last = min(max(k, last - du), last + du)
            tail[i] = min(max(last, -bus.max_curvature), bus.max_curvature)
        return np.concatenate([u, tail])

    # ------------------------------------------------------------------ fallback
    def _fallback(
        self, prev: Plan | None, s_b: float, ey_b: float, ep_b: float, attempt: Plan
    ) -> tuple[ReplanAction, str]:
        """After a failed replan: keep the previous plan, or cut it to a stop plan (module docstring).

        The previous plan is judged from the bus's position on it onward (its stations from the last
        one at or behind the rear axle), and only while the bus is still close to it (the reset
        thresholds): the tracking controller keeps the bus on it within the tracking margin, and the
        plan's own poses do not carry the localisation noise of the measured pose."""
        why = f"replan at s = {s_b:.2f} m {attempt.status.value}: {attempt.message}"
        if prev is None or prev.path is None:
            self.current = None
            return ReplanAction.STOP, f"{why}; no previous plan to fall back on: the bus stays where it is"
        path = prev.path
        first = max(int(np.searchsorted(path.s, s_b + 1e-9, side="right")) - 1, 0)
        if first >= len(path.s) - 1:
            return ReplanAction.KEEP_PREVIOUS, f"{why}; the previous plan ends here: keeping it"
        far = self._deviation(path, s_b, ey_b, ep_b)
        if far:
            self._stop(prev, first + 1, "stop now")
            return ReplanAction.STOP, f"{why}; {far}: stopping now"
        if self._judge(path, first, len(path.s)).safe:
            return (
                ReplanAction.KEEP_PREVIOUS,
                f"{why}; keeping the previous plan (judged safe from s = {path.s[first]:.2f} m to its "
                f"end at s = {path.s[-1]:.2f} m)",
            )
        # the last station j such that stations first..j are judged safe (prefix safety is
        # monotone: a longer prefix holds every sample of a shorter one)
        if not self._judge(path, first, first + 1).safe:
            self._stop(prev, first + 1, "stop now")
            return ReplanAction.STOP, f"{why}; the previous plan is unsafe where the bus is: stopping now"
        lo, hi = first, len(path.s) - 1  # safe(lo), not safe(hi)
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if self._judge(path, first, mid + 1).safe:
                lo = mid
            else:
                hi = mid
        s_stop = float(path.s[lo])
        self._stop(prev, lo + 1, f"the previous plan cut at s = {s_stop:.2f} m")
        return (
            ReplanAction.STOP,
            f"{why}; the previous plan is unsafe beyond s = {s_stop:.2f} m: stopping there "
            f"(rear axle), {s_stop - s_b:.2f} m ahead",
        )

    def _stop(self, prev: Plan, end: int, what: str) -> None:
        """Follow the first ``end`` stations of ``prev`` and stop at the last."""
        self.current = replace(prev, path=_cut(prev.path, end), message=f"stop plan: {what}", iterates=())

    def _judge(self, path: Rollout, first: int, end: int) -> Verdict:
        """The Cartesian judge (geometry) on the plan's stations first..end−1 in the current scene."""
        cfg = self.settings
        return verify(
            self.scenario,
            path.x[first:end],
            path.y[first:end],
            path.heading[first:end],
            articulation=path.articulation[first:end] if path.articulation is not None else None,
            sweepable_is_obstacle=cfg.sweepable_is_obstacle,
            require_wheels_in_drivable=cfg.wheelbase_constraint,
            check_kinematics=False,
            spacing=cfg.judge_spacing,
            report=False,
        )


def _cut(path: Rollout | None, end: int) -> Rollout | None:
    """The first ``end`` stations of a rolled-out path (the last curvature entry repeats)."""
    if path is None:
        return None
    end = max(end, 1)
    k = np.asarray(path.curvature[:end], dtype=float).copy()
    if end >= 2:
        k[-1] = k[-2]
    fields: dict[str, Any] = {
        "s": path.s[:end],
        "e_y": path.e_y[:end],
        "e_psi": path.e_psi[:end],
        "x": path.x[:end],
        "y": path.y[:end],
        "heading": path.heading[:end],
        "curvature": k,
        "distance": path.distance[:end],
        "articulation": path.articulation[:end] if path.articulation is not None else None,
    }
    return Rollout(**fields)


def _state_at(path: Rollout, m: int) -> StartState:
    """The state of a rolled-out path at its station m: e_y, e_ψ, curvature (and articulation)."""
    phi = float(path.articulation[m]) if path.articulation is not None else None
    return StartState(float(path.e_y[m]), float(path.e_psi[m]), float(path.curvature[m]), phi)
