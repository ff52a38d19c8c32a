"""Closed-loop driving: a simulated bus tracks the online planner's plans to the end of the route.

**The bus** (:func:`step_bus`) is the kinematic bicycle of the rear-axle centre in the Cartesian frame,
driven by its path curvature κ with a first-order steering lag (time constant τ) and a rate limit:
    dκ/dt = clip((κ_cmd − κ)/τ, ±v·κ'_max),  |κ| ≤ κ_max,  (ẋ, ẏ, ψ̇) = v (cos ψ, sin ψ, κ)
integrated per distance step Δσ (default 0.05 m): the lag exactly (κ approaches κ_cmd by the factor
1 − exp(−Δσ/(v τ))), then the rate and curvature limits, then an exact arc of the new κ.

**The controller** (:class:`RearWheelFeedback`) is rear-wheel feedback (Samson 1992; the "rear wheel
feedback" of PythonRobotics) on the *planned* path, with the plan's curvature as feedforward:
    κ_cmd = κ_p(σ + preview)·cos e_ψ / (1 − κ_p e) + v τ κ_p'(σ) − k_e e − k_ψ e_ψ
σ, e, e_ψ: the plan's arc length at the foot of the bus's rear axle on the planned path, the bus's
signed lateral offset from it (left +) and its heading error, all in the plan's own geometry (exact
arcs between stations, :class:`PlanTrack`; the reference frame is not involved, so a kink of the
reference curvature cannot fake a heading error). The plan is a rear-axle path with a known
curvature profile, so the feedforward alone drives it exactly and the feedback only removes small
deviations: no steady-state error on arcs (pure pursuit cuts corners by ~ℓ_d²κ/2) and no front-axle
reference (Stanley's) to convert. The feedforward is the plan's piecewise-constant curvature ramped
linearly between arc midpoints (a rate-limited steering cannot step), plus v·τ times the ramp's
slope: the exact inverse of the lag, so the steering follows the ramp (within the rate limit)
without delay; with a pose delay it is read v·delay ahead. Gains: k_e = 1/16 1/m², k_ψ = 1/2 1/m
(the error dynamics e'' + k_ψ e' + k_e e = 0 are critically damped, natural length 4 m of travel).

**The loop** (:func:`drive`): replan every ``replan_spacing`` metres travelled, track the current plan
between replans, slow down to stop at the end of the current plan (|a| ≤ ``deceleration``), and stop
when the bus reaches it. The distance to go is the measured one, but never more than its last value
minus the distance driven since (while the same plan is followed), so localisation noise makes the
bus stop early, never late. The route is *completed* when the plan the bus stops at ends at the end
of the route (the front bumper at the end of the reference, within one station step), else the bus
has *stopped*. Time runs at ``speed`` (default 5 m/s) and is only a clock: planning takes no
simulated time. The pose the controller and the planner see is the true pose ``pose_delay`` seconds
old plus Gaussian noise (seeded; independent per measurement, or first-order correlated over
``noise_correlation`` metres). The true rear-axle poses are logged every ``log_spacing`` metres, and
the judge checks them.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, NamedTuple

import numpy as np
import shapely
from numpy.typing import NDArray

from busplan.core.articulation import advance
from busplan.core.errors import SettingsError
from busplan.core.model import Rollout, road_from_pose
from busplan.core.vehicle import ArticulatedBus
from busplan.judge.verify import Verdict, interpolate_poses, verify
from busplan.planning.online import OnlinePlanner, OnlineSettings, PlannerFunction, ReplanAction, ReplanRecord
from busplan.planning.planner import plan
from busplan.planning.settings import PlannerSettings
from busplan.world.scenario import Scenario, start_articulation

FloatArray = NDArray[np.float64]

DRIVE_FORMAT = "busplan-drive/1"
_END_TOLERANCE = 1e-3  # the bus has reached the end of its plan within this distance [m]


#: Upper bounds of the simulation settings (their units as in :class:`SimSettings`): far beyond a
#: bus (50 m/s, 1 m of position noise, 10 s of delay), near enough that the loop's arithmetic and
#: its delay buffer stay finite.
SIM_UPPER_BOUNDS: dict[str, float] = {
    "speed": 50.0,
    "deceleration": 20.0,
    "sim_step": 0.5,
    "replan_spacing": 100.0,
    "steering_lag": 10.0,
    "steering_rate": 100.0,
    "noise_position": 10.0,
    "noise_heading": math.pi,
    "noise_correlation": 1000.0,
    "pose_delay": 10.0,
    "lateral_gain": 100.0,
    "heading_gain": 100.0,
}


@dataclass(frozen=True)
class SimSettings:
    """Settings of the simulated bus, its controller and the loop (:func:`drive`).

    speed: cruise speed v [m/s] (default 5).
    deceleration: braking into a stop at the end of the current plan [m/s²] (default 1.5).
    sim_step: integration step Δσ of the bus, in distance travelled [m] (default 0.05).
    log_spacing: distance travelled between logged poses [m] (default 0.2, at most 0.5). The judge
        reads a path's curvature off its poses by arcs; a finer log keeps the heading mismatch of
        continuously varying curvature below its tolerance 1e-3 rad (it is ≤ κ'_max·Δ²/6: 3.3e-4 rad
        at Δ = 0.2 m and κ'_max = 0.05 1/m²).
    replan_spacing: distance travelled between replans [m] (default 0.5).
    steering_lag: time constant τ of the steering [s] (default 0.2), 0 for none.
    steering_rate: the steering's rate limit [1/m per m travelled] (default None: 0.99 of the bus's
        max_curvature_rate); the curvature is limited to 0.999 of the bus's max_curvature.
    noise_position: standard deviation of the measured x and y [m] (default 0).
    noise_heading: standard deviation of the measured heading [rad] (default 0).
    noise_correlation: correlation length of the noise [m] (default 0: independent per measurement;
        the controller measures every sim_step).
    pose_delay: age of the measured pose [s] (default 0).
    seed: seed of the noise (default 0).
    lateral_gain: k_e [1/m²] (default 1/16); heading_gain: k_ψ [1/m] (default 1/2).
    """

    speed: float = 5.0
    deceleration: float = 1.5
    sim_step: float = 0.05
    log_spacing: float = 0.2
    replan_spacing: float = 0.5
    steering_lag: float = 0.2
    steering_rate: float | None = None
    noise_position: float = 0.0
    noise_heading: float = 0.0
    noise_correlation: float = 0.0
    pose_delay: float = 0.0
    seed: int = 0
    lateral_gain: float = 1.0 / 16.0
    heading_gain: float = 0.5

    def __post_init__(self) -> None:
        def number(name: str, v: Any) -> bool:
            return not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v)

        for name in ("speed", "deceleration", "sim_step", "log_spacing", "replan_spacing"):
            v = getattr(self, name)
            if not number(name, v) or v <= 0:
                raise SettingsError(f"simulation setting {name} must be a positive number, got {v!r}")
        for name in (
            "steering_lag",
            "noise_position",
            "noise_heading",
            "noise_correlation",
            "pose_delay",
            "lateral_gain",
            "heading_gain",
        ):
            v = getattr(self, name)
            if not number(name, v) or v < 0:
                raise SettingsError(f"simulation setting {name} must be a number ≥ 0, got {v!r}")
        if self.steering_rate is not None and (not number("", self.steering_rate) or self.steering_rate <= 0):
            raise SettingsError(
                f"simulation setting steering_rate must be a positive number, got {self.steering_rate!r}"
            )
        for name, most in SIM_UPPER_BOUNDS.items():
            v = getattr(self, name)
            if v is not None and v > most:
                raise SettingsError(f"simulation setting {name} must be at most {most:g}, got {v!r}")
        if self.log_spacing > 0.5:
            raise SettingsError(f"simulation setting log_spacing must be ≤ 0.5 m, got {self.log_spacing!r}")
        if self.sim_step > self.log_spacing:
            raise SettingsError(
                f"simulation setting sim_step ({self.sim_step} m) must not exceed log_spacing "
                f"({self.log_spacing} m)"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise SettingsError(f"simulation setting seed must be an integer, got {self.seed!r}")


class DriveStatus(StrEnum):
    """completed: the bus reached the end of the route; stopped: it stopped before (no safe plan);
    collided: the judge found the driven body in obstacle space."""

    COMPLETED = "completed"
    STOPPED = "stopped"
    COLLIDED = "collided"


# ---------------------------------------------------------------------- the bus
@dataclass(frozen=True)
class BusState:
    """Rear-axle (articulated bus: middle-axle) pose (x, y [m], heading [rad]), path curvature [1/m]
    and articulation angle [rad] (0 for a rigid bus) of the simulated bus."""

    x: float
    y: float
    heading: float
    curvature: float
    articulation: float = 0.0


def step_bus(
    state: BusState, command: float, ds: float, speed: float, *, lag: float, rate: float, limit: float,
    articulated: ArticulatedBus | None = None,
) -> BusState:  # fmt: skip
    """Drive ``ds`` [m] at ``speed`` [m/s] with the curvature command ``command`` [1/m]: steering lag
    ``lag`` [s], rate limit ``rate`` [1/m per m], curvature limit ``limit`` [1/m] (module docstring).
    The rear section of an ``articulated`` bus follows with the exact articulation step over the
    arc (:func:`busplan.core.articulation.advance`)."""
    k = state.curvature
    gain = 1.0 if lag <= 0 else -math.expm1(-ds / (speed * lag))
    dk = min(max((command - k) * gain, -rate * ds), rate * ds)
    k = min(max(k + dk, -limit), limit)
    half = 0.5 * k * ds
    chord = ds * (math.sin(half) / half if abs(half) > 1e-9 else 1.0 - half * half / 6.0)
    x = state.x + chord * math.cos(state.heading + half)
    y = state.y + chord * math.sin(state.heading + half)
    phi = state.articulation
    if articulated is not None:
        phi = advance(phi, k, ds, articulated.joint_offset, articulated.rear_wheelbase)
    return BusState(x, y, state.heading + k * ds, k, phi)


# ---------------------------------------------------------------------- the planned path
class Foot(NamedTuple):
    """The point of a planned path nearest to a position: the plan's arc length σ there [m], the
    signed lateral offset of the position from it [m] (left +), and the path's heading there [rad]."""

    sigma: float
    offset: float
    heading: float


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class PlanTrack:
    """A plan's rear-axle path in its own geometry: between stations i and i+1 the exact arc of
    curvature u_i from pose i (the planner's rollout), parametrised by the path's arc length σ.

    The curvature ramp (the feedforward) runs linearly between the arcs' midpoints in σ; it continues
    from the track ``before`` it, if given (steering continuity across replans). Before its start and
    beyond its end the path continues straight along its end headings.
    """

    def __init__(self, path: Rollout, before: PlanTrack | None = None) -> None:
        self.path = path
        self.x = np.asarray(path.x, dtype=float)
        self.y = np.asarray(path.y, dtype=float)
        self.th = np.asarray(path.heading, dtype=float)
        self.sigma = np.asarray(path.distance, dtype=float) - float(path.distance[0])
        self.u = np.asarray(path.curvature[:-1], dtype=float)
        self.length = float(self.sigma[-1])
        mid: FloatArray
        ku: FloatArray
        if len(self.u):
            mid, ku = 0.5 * (self.sigma[:-1] + self.sigma[1:]), self.u
        else:
            mid, ku = np.zeros(1), np.asarray(path.curvature[:1], dtype=float)
        if before is not None:
            shift = before.locate(float(self.x[0]), float(self.y[0])).sigma
            keep = before.mid - shift < mid[0] - 1e-9
            mid = np.concatenate([(before.mid - shift)[keep][-4:], mid])
            ku = np.concatenate([before.ku[keep][-4:], ku])
        self.mid: FloatArray = mid
        self.ku: FloatArray = ku
        self._i = 0  # the interval last found nearest: the search starts there

    def _on_arc(self, i: int, px: float, py: float) -> tuple[float, float, float]:
        """Foot on arc i (σ unclipped, measured from the arc's start), lateral offset and heading."""
        c, s = math.cos(self.th[i]), math.sin(self.th[i])
        dx, dy = px - self.x[i], py - self.y[i]
        qx, qy = c * dx + s * dy, -s * dx + c * dy  # in the frame of pose i
        u = float(self.u[i]) if i < len(self.u) else 0.0
        sig = math.atan2(u * qx, 1.0 - u * qy) / u if abs(u) > 1e-12 else qx
        a = u * sig
        fx = math.sin(a) / u if abs(u) > 1e-12 else sig
        fy = (1.0 - math.cos(a)) / u if abs(u) > 1e-12 else 0.0
        off = (qy - fy) * math.cos(a) - (qx - fx) * math.sin(a)
        return sig, off, float(self.th[i]) + a

    def locate(self, px: float, py: float) -> Foot:
        """The foot of position (px, py) [m] on the path (searched near the last one found)."""
        n = len(self.u)
        if n == 0:
            sig, off, th = self._on_arc(0, px, py)
            return Foot(sig, off, th)
        best = (math.inf, 0, 0.0, 0.0, 0.0)
        for i in range(max(self._i - 2, 0), min(self._i + 4, n)):
            sig, off, th = self._on_arc(i, px, py)
            ell = float(self.sigma[i + 1] - self.sigma[i])
            outside = max(-sig, sig - ell, 0.0)
            if (i == 0 and sig < 0) or (i == n - 1 and sig > ell):
                outside = 0.0  # the straight extensions before the start and beyond the end
            score = outside + abs(off) * 1e-6
            if score < best[0]:
                best = (score, i, sig, off, th)
        _, i, sig, off, th = best
        self._i = i
        ell = float(self.sigma[i + 1] - self.sigma[i])
        if i == n - 1 and sig > ell:  # beyond the end: straight on from the last pose
            sig_e, off_e, th_e = self._straight(n, px, py)
            return Foot(self.length + sig_e, off_e, th_e)
        if i == 0 and sig < 0:
            sig_s, off_s, th_s = self._straight(0, px, py)
            return Foot(sig_s, off_s, th_s)
        return Foot(float(self.sigma[i]) + sig, off, th)

    def _straight(self, i: int, px: float, py: float) -> tuple[float, float, float]:
        c, s = math.cos(self.th[i]), math.sin(self.th[i])
        dx, dy = px - self.x[i], py - self.y[i]
        return c * dx + s * dy, -s * dx + c * dy, float(self.th[i])

    def feedforward(self, sigma: float) -> tuple[float, float]:
        """The planned curvature [1/m] at arc length σ [m], ramped linearly between arc midpoints, and
        the ramp's slope there [1/m per m] (0 beyond the first and last midpoints)."""
        k = float(np.interp(sigma, self.mid, self.ku))
        if len(self.mid) < 2 or sigma <= self.mid[0] or sigma >= self.mid[-1]:
            return k, 0.0
        i = min(int(np.searchsorted(self.mid, sigma, side="right")) - 1, len(self.mid) - 2)
        return k, float((self.ku[i + 1] - self.ku[i]) / (self.mid[i + 1] - self.mid[i]))

    def remaining(self, sigma: float) -> float:
        """Distance left to the end of the path from arc length σ [m] (< 0 beyond it)."""
        return self.length - sigma


class RearWheelFeedback:
    """κ_cmd = κ_p cos e_ψ/(1 − κ_p e) + v τ κ_p' − k_e e − k_ψ e_ψ on a :class:`PlanTrack`
    (module docstring). lateral_gain: k_e [1/m²]; heading_gain: k_ψ [1/m]; limit: |κ_cmd| ≤ limit."""

    def __init__(self, lateral_gain: float, heading_gain: float, limit: float) -> None:
        self.k_e = lateral_gain
        self.k_psi = heading_gain
        self.limit = limit

    def command(
        self, track: PlanTrack, pose: tuple[float, float, float], *, lag_distance: float, preview: float
    ) -> tuple[float, Foot]:
        """κ_cmd [1/m] for the measured rear-axle pose (x, y [m], heading [rad]), and its foot on the path.

        lag_distance: v·τ [m], the steering lag in distance travelled: the feedforward is the ramp
        plus v·τ times its slope, the exact inverse of the first-order lag, so the steering follows
        the ramp (which stays within the rate limit) without delay. preview: v·(pose delay) [m], how
        far the bus has moved since the pose was measured."""
        foot = track.locate(pose[0], pose[1])
        e, ep = foot.offset, _wrap(pose[2] - foot.heading)
        kp, slope = track.feedforward(foot.sigma + preview)
        g = max(1.0 - kp * e, 0.1)
        k = kp * math.cos(ep) / g + lag_distance * slope - self.k_e * e - self.k_psi * ep
        return min(max(k, -self.limit), self.limit), foot


# ---------------------------------------------------------------------- the sensor
class PoseSensor:
    """The localisation: the true pose ``pose_delay`` seconds ago, plus (correlated) Gaussian noise."""

    def __init__(self, sim: SimSettings, state: BusState) -> None:
        self._sim = sim
        self._rng = np.random.default_rng(sim.seed)
        self._sigma = np.array([sim.noise_position, sim.noise_position, sim.noise_heading])
        self._t = [0.0]
        self._poses = [(state.x, state.y, state.heading)]
        self._noise = self._rng.standard_normal(3) * self._sigma

    def advance(self, t: float, state: BusState, ds: float) -> None:
        """The bus moved ``ds`` [m] and the clock is at ``t`` [s]."""
        self._t.append(t)
        self._poses.append((state.x, state.y, state.heading))
        ell = self._sim.noise_correlation
        a = math.exp(-ds / ell) if ell > 0 else 0.0
        self._noise = a * self._noise + math.sqrt(1.0 - a * a) * self._rng.standard_normal(3) * self._sigma

    def measure(self) -> tuple[float, float, float]:
        """The measured rear-axle pose (x [m], y [m], heading [rad])."""
        delay = self._sim.pose_delay
        if delay <= 0 or len(self._t) == 1:
            x, y, h = self._poses[-1]
        else:
            tq = self._t[-1] - delay
            j = bisect.bisect_right(self._t, tq)
            if j == 0:
                x, y, h = self._poses[0]
            elif j >= len(self._t):
                x, y, h = self._poses[-1]
            else:
                t0, t1 = self._t[j - 1], self._t[j]
                w = (tq - t0) / (t1 - t0) if t1 > t0 else 1.0
                p0, p1 = self._poses[j - 1], self._poses[j]
                x, y, h = (a + w * (b - a) for a, b in zip(p0, p1, strict=True))
        n = self._noise
        return x + float(n[0]), y + float(n[1]), h + float(n[2])


# ---------------------------------------------------------------------- the result
@dataclass(frozen=True)
class ReplanEntry:
    """A replan as logged: simulated time t_s [s] and the planner's record."""

    t_s: float
    record: ReplanRecord

    def to_dict(self) -> dict[str, Any]:
        """The entry of a drive log's ``replans``: t_s, s, status, warm and time_s."""
        r = self.record
        return {
            "t_s": round(self.t_s, 6),
            "s": round(r.s, 6),
            "status": r.status.value if r.status is not None else None,
            "warm": r.warm,
            "time_s": round(r.time_s, 6),
        }


class DriveProgress(NamedTuple):
    """Reported after every replan: rear-axle station [m], route end [m], simulated time [s], the
    number of replans so far and the latest record."""

    s: float
    route_end: float
    t_s: float
    replans: int
    record: ReplanRecord


@dataclass(frozen=True)
class DriveResult:
    """A closed-loop drive.

    driven: the true rear-axle poses, logged every ``log_spacing`` metres (and at the end), in the
        layout of a plan's path: s, e_y, e_ψ on the reference, x, y, heading, the bus's curvature at
        the pose [1/m] and the distance travelled [m].
    time_s: simulated time of each logged pose [s]; plan_index: index into ``plans`` of the plan the
        bus was tracking on its way to each pose; plans: the paths followed, in order.
    tracking_error: lateral distance of each logged pose from the planned path it was tracking [m].
    verdict: the Cartesian judge on ``driven`` in ``world`` (the scene at the end of the drive).
    """

    status: DriveStatus
    message: str
    scenario: str
    driven: Rollout
    time_s: FloatArray
    plan_index: NDArray[np.intp]
    plans: tuple[Rollout, ...]
    replans: tuple[ReplanEntry, ...]
    tracking_error: FloatArray
    verdict: Verdict
    world: Scenario

    @property
    def safe(self) -> bool:
        """Completed and judged safe: what ``busplan drive`` exits 0 for."""
        return self.status is DriveStatus.COMPLETED and self.verdict.safe

    @property
    def max_lateral_error(self) -> float:
        """max ``tracking_error`` over the logged poses [m] (0 if none)."""
        return float(self.tracking_error.max()) if self.tracking_error.size else 0.0

    @property
    def rms_lateral_error(self) -> float:
        """sqrt(mean ``tracking_error``²) over the logged poses [m] (0 if none)."""
        e = self.tracking_error
        return float(np.sqrt(np.mean(e * e))) if e.size else 0.0

    def to_dict(self) -> dict[str, Any]:
        """The drive log (format busplan-drive/1, docs/drive-log-format.md)."""
        d = self.driven
        verdict: dict[str, Any] = self.verdict.to_dict()
        verdict.update(
            max_curvature=round(self.verdict.max_curvature, 6),
            max_curvature_rate=round(self.verdict.max_curvature_rate, 6),
            max_heading_mismatch=round(self.verdict.max_heading_mismatch, 6),
            problems=list(self.verdict.problems),
        )
        return {
            "format": DRIVE_FORMAT,
            "status": self.status.value,
            "message": self.message,
            "driven": {
                key: [round(float(v), 9) for v in arr]
                for key, arr in (
                    ("s", d.s),
                    ("x", d.x),
                    ("y", d.y),
                    ("heading", d.heading),
                    ("curvature", d.curvature),
                    *((("articulation_angle", d.articulation),) if d.articulation is not None else ()),
                )
            },
            "replans": [r.to_dict() for r in self.replans],
            "tracking": {
                "max_lateral_error": round(self.max_lateral_error, 6),
                "rms_lateral_error": round(self.rms_lateral_error, 6),
            },
            "verdict": verdict,
        }


# ---------------------------------------------------------------------- the loop
def drive(
    scenario: Scenario,
    settings: PlannerSettings | None = None,
    online: OnlineSettings | None = None,
    sim: SimSettings | None = None,
    *,
    planner: PlannerFunction = plan,
    events: Sequence[tuple[float, Scenario]] = (),
    progress: Callable[[DriveProgress], None] | None = None,
) -> DriveResult:
    """Drive ``scenario`` from its start state to the end of the route in closed loop.

    settings, online: of the :class:`OnlinePlanner`; sim: :class:`SimSettings`; planner: the planning
    function (for tests); events: (s [m], scene) pairs: when the bus's rear axle passes station s, the
    world becomes that scene (e.g. an obstacle appears; same reference and bus) and the planner is
    told (checked at every logged pose); progress: called after every replan. The bus starts at the
    cruise speed.
    """
    sim = sim or SimSettings()
    op = OnlinePlanner(scenario, settings, online, planner=planner)
    loop = _DriveLoop(scenario, op, sim, events, progress)
    reached = loop.run()
    loop.close_log()
    return loop.result(reached)


#: A logged pose: x [m], y [m], heading [rad], curvature [1/m], t [s], distance travelled [m],
#: station s of the rear axle [m], index of the plan tracked (−1: none), articulation angle [rad].
_LogRow = tuple[float, float, float, float, float, float, float, int, float]


class _DriveLoop:
    """The state of one closed-loop drive (:func:`drive`): the true bus and its sensor, the online
    planner, the scene (changed by the pending events), the clock and the logs.

    Use once: :meth:`run`, then :meth:`close_log`, then :meth:`result`.
    """

    def __init__(
        self,
        scenario: Scenario,
        op: OnlinePlanner,
        sim: SimSettings,
        events: Sequence[tuple[float, Scenario]],
        progress: Callable[[DriveProgress], None] | None,
    ) -> None:
        self.op, self.sim, self.progress = op, sim, progress
        self.ref, bus, self.step = scenario.reference, scenario.bus, op.settings.step
        self.pending = sorted(events, key=lambda e: e[0])
        self.world = scenario
        self.rate = sim.steering_rate if sim.steering_rate is not None else 0.99 * bus.max_curvature_rate
        self.limit = 0.999 * bus.max_curvature
        self.controller = RearWheelFeedback(sim.lateral_gain, sim.heading_gain, self.limit)
        x0, y0, h0 = scenario.start_pose()
        self.articulated = bus if isinstance(bus, ArticulatedBus) else None
        phi0 = start_articulation(bus, scenario.start)
        self.state = BusState(x0, y0, h0, float(scenario.start.curvature), phi0)
        self.sensor = PoseSensor(sim, self.state)
        self.replans: list[ReplanEntry] = []
        self.log: list[_LogRow] = []
        self.plans: list[Rollout] = []
        self.t = self.travelled = 0.0  # simulated time [s], distance travelled [m]
        self.s_true = scenario.start.station  # station of the rear axle at the last logged pose [m]
        self.to_go = math.inf  # odometry's bound on the distance to the end of the plan [m]
        self.stop_reason = ""
        self.track: PlanTrack | None = None  # the plan being followed

    def replan(self) -> Rollout | None:
        """Replan from the measured pose; log the attempt and report progress (if attempted). Returns
        the path to follow (the previous one if it was kept), None if the planner has none."""
        phi = self.state.articulation if self.articulated is not None else None
        current = self.op.replan(self.sensor.measure(), self.state.curvature, phi)
        rec = self.op.last
        if rec is not None and rec.attempted:
            self.replans.append(ReplanEntry(self.t, rec))
            if self.progress is not None:
                self.progress(DriveProgress(rec.s, self.op.route_end, self.t, len(self.replans), rec))
        return current.path if current is not None else None

    def record(self) -> None:
        """Log the true pose now, with its station on the reference (searched from the last one)."""
        st = self.state
        self.s_true = float(road_from_pose(self.ref, st.x, st.y, st.heading, self.s_true)[0])
        row = (st.x, st.y, st.heading, st.curvature, self.t, self.travelled, self.s_true)
        self.log.append((*row, len(self.plans) - 1, st.articulation))

    def _no_plan_reason(self) -> str:
        """Why the planner has no plan to follow: its last record's message."""
        rec = self.op.last
        return rec.message if rec is not None else "no plan"

    def run(self) -> bool:
        """Take up the first plan and drive, following the plans, until the bus reaches the end of the
        one it follows (returns True) or stops for another reason in :attr:`stop_reason` (False)."""
        path = self.replan()
        if path is None:
            self.stop_reason = self._no_plan_reason()
        else:
            self.plans.append(path)
        self.record()
        self.track = PlanTrack(path) if path is not None else None
        return self._follow(self.track) if self.track is not None else False

    def _follow(self, track: PlanTrack) -> bool:
        """The loop of :meth:`run` from the first plan ``track`` on: apply the due events, measure,
        stop at the end of the plan (True) or after too long a travel (False), else advance one step,
        log every ``log_spacing`` [m] and replan every ``replan_spacing`` [m] (False if no plan)."""
        sim = self.sim
        next_log, next_replan = sim.log_spacing, sim.replan_spacing
        max_travel = 3.0 * self.ref.length + 10.0
        while True:
            self._apply_events()
            measured = self.sensor.measure()
            foot = track.locate(measured[0], measured[1])
            # distance to go: measured, but never more than odometry allows since the plan was taken up,
            # so that localisation noise makes the bus stop early, never late
            remaining = min(track.remaining(foot.sigma), self.to_go)
            if remaining <= _END_TOLERANCE:
                return True
            if self.travelled > max_travel:
                self.stop_reason = (
                    f"the bus travelled {self.travelled:.0f} m without reaching the end of its plan"
                )
                return False
            self._advance(track, measured, remaining)
            if self.travelled >= next_log - 1e-9:
                self.record()
                next_log += sim.log_spacing
            if self.travelled >= next_replan - 1e-9:
                next_replan += sim.replan_spacing
                new = self._replan_on_the_way(track)
                if new is None:
                    return False
                track = self.track = new

    def _apply_events(self) -> None:
        """Switch the world (and tell the planner) for every pending event whose station [m] the rear
        axle has passed at the last logged pose."""
        while self.pending and self.s_true >= self.pending[0][0]:
            self.world = self.pending.pop(0)[1]
            self.op.update_scenario(self.world)

    def _advance(self, track: PlanTrack, measured: tuple[float, float, float], remaining: float) -> None:
        """Move the bus one step of at most ``sim_step`` [m] (never past ``remaining`` [m]) at the
        cruise speed, braking to stop at the end of the plan (≥ 0.05 m/s), steered by the controller on
        the ``measured`` pose; advance the clock, the odometry and the sensor."""
        sim = self.sim
        ds = min(sim.sim_step, remaining)
        v = min(sim.speed, math.sqrt(2.0 * sim.deceleration * max(remaining - 0.5 * ds, 0.0)))
        v = max(v, 0.05)
        command, _ = self.controller.command(
            track, measured, lag_distance=v * sim.steering_lag, preview=v * sim.pose_delay
        )
        self.state = step_bus(
            self.state, command, ds, v, lag=sim.steering_lag, rate=self.rate, limit=self.limit,
            articulated=self.articulated,
        )  # fmt: skip
        self.travelled += ds
        self.to_go = remaining - ds
        self.t += ds / v
        self.sensor.advance(self.t, self.state, ds)

    def _replan_on_the_way(self, track: PlanTrack) -> PlanTrack | None:
        """Replan while driving: the track to follow next (``track`` if the plan was kept; a new plan
        resets the odometry bound), or None, with :attr:`stop_reason` set, if the planner has none."""
        new = self.replan()
        if new is None:
            self.stop_reason = self._no_plan_reason()
            return None
        if new is track.path:
            return track
        self.plans.append(new)
        follow = PlanTrack(new, before=track)
        self.to_go = math.inf
        return follow

    def close_log(self) -> None:
        """Log the final pose if the bus moved since the last one, replacing the last logged pose by it
        if that would leave a very short last arc (which overstates the curvature rate)."""
        log, sim = self.log, self.sim
        if log and self.travelled > log[-1][5] + 1e-9:
            last = self.travelled - log[-1][5]
            if len(log) >= 2 and last < 0.5 * sim.log_spacing and sim.log_spacing + last <= 0.5:
                log.pop()  # a very short last arc overstates the curvature rate (docs/drive-log-format.md)
            self.record()

    def result(self, reached: bool) -> DriveResult:
        """The drive's result: completed if the bus ``reached`` the end of a plan that ends at the end of
        the route (within one station step), else stopped with the reason (:func:`_result` judges it)."""
        track = self.track
        completed = reached and track is not None and track.path.s[-1] >= self.op.route_end - self.step - 1e-6
        if reached and not completed:
            self.stop_reason = _stop_reason(self.replans, track)
        return _result(self.world, self.op, self.log, self.plans, self.replans, completed, self.stop_reason)


def _stop_reason(replans: list[ReplanEntry], track: PlanTrack | None) -> str:
    where = f"at the end of its plan (s = {track.path.s[-1]:.2f} m)" if track is not None else ""
    for entry in reversed(replans):
        if entry.record.action is ReplanAction.STOP:
            return f"the bus stopped {where}: {entry.record.message}"
    failed = [e for e in replans if e.record.action is not ReplanAction.NEW_PLAN]
    if failed:
        return f"the bus stopped {where}: {failed[-1].record.message}"
    return f"the bus stopped {where}"


def _result(
    world: Scenario,
    op: OnlinePlanner,
    log: list[_LogRow],
    plans: list[Rollout],
    replans: list[ReplanEntry],
    completed: bool,
    stop_reason: str,
) -> DriveResult:
    arr = np.array(log, dtype=float).reshape(-1, 9)
    x, y, h, k, t, dist, s = (arr[:, i] for i in range(7))
    plan_index = arr[:, 7].astype(np.intp)
    phi = arr[:, 8] if isinstance(world.bus, ArticulatedBus) else None
    _, e_y, e_psi = road_from_pose(world.reference, x, y, h, s)
    driven = Rollout(s, e_y, e_psi, x, y, h, k, dist, phi)
    cfg = op.settings
    verdict = verify(
        world,
        x,
        y,
        h,
        articulation=phi,
        sweepable_is_obstacle=cfg.sweepable_is_obstacle,
        require_wheels_in_drivable=cfg.wheelbase_constraint,
        spacing=cfg.judge_spacing,
    )
    error = _tracking_error(x, y, plan_index, plans)
    failed = sum(1 for r in replans if r.record.action is not ReplanAction.NEW_PLAN)
    warm = sum(1 for r in replans if r.record.warm)
    summary = f"{len(replans)} replans ({warm} warm, {failed} failed)"
    if verdict.penetration > 1e-3:
        status = DriveStatus.COLLIDED
        message = f"the driven body enters obstacle space: {'; '.join(verdict.problems)}; {summary}"
    elif completed:
        status = DriveStatus.COMPLETED
        message = f"reached the end of the route (s = {s[-1]:.2f} m) in {t[-1]:.1f} s; {summary}"
    else:
        status = DriveStatus.STOPPED
        message = f"{stop_reason}; {summary}"
    if status is not DriveStatus.COLLIDED and not verdict.safe:
        message += "; the judge rejects the driven path: " + "; ".join(verdict.problems)
    return DriveResult(
        status,
        message,
        world.name,
        driven,
        t,
        plan_index,
        tuple(plans),
        tuple(replans),
        error,
        verdict,
        world,
    )


def _tracking_error(
    x: FloatArray, y: FloatArray, plan_index: NDArray[np.intp], plans: list[Rollout]
) -> FloatArray:
    """Lateral distance [m] of each pose from the planned path it was tracking: the distance to the
    path (arc-interpolated at 2 cm), extended straight by 5 m beyond both ends so that a bus a little
    short of or past the end of its plan is measured sideways, not along it."""
    out = np.zeros(len(x))
    for j in np.unique(plan_index):
        if j < 0:
            continue
        p = plans[int(j)]
        sel = plan_index == j
        px, py, ph, *_ = interpolate_poses(p.x, p.y, p.heading, 0.02)
        back = (px[0] - 5.0 * math.cos(ph[0]), py[0] - 5.0 * math.sin(ph[0]))
        ahead = (px[-1] + 5.0 * math.cos(ph[-1]), py[-1] + 5.0 * math.sin(ph[-1]))
        line = shapely.LineString(np.vstack([back, np.column_stack([px, py]), ahead]))
        out[sel] = shapely.distance(line, shapely.points(np.column_stack([x[sel], y[sel]])))
    return out
