"""The planner's global step: a guide line found by dynamic programming over lateral offsets
(docs/design.md §11).

The SQP refines a path near its reference: its corridors keep, per station, the free interval that
holds the reference, and its model is linearised around it. Where the reference hugs the inside of a
tight turn or runs on the wrong side of an obstacle, that interval is not the one the bus needs and
the SQP refuses a street the bus can drive. The global step decides which part of the free space to
use, coarsely, and hands the SQP a new reference along it.

**Lattice.** Stations s_k = k·Δ (Δ ≈ ``guide_spacing``) from the start to the rear axle's goal
station, offsets e_j = e_start + j·δ (δ = ``guide_offset_step``) within ±``guide_reach`` of the
reference (short of 0.9/|κ| on the inside of a curve). A node is the rear axle at γ(s_k) + e_j n(s_k);
it is kept if it lies in drivable space at least w/2 − 5 cm from its boundary.

**Edges.** An edge joins nodes of consecutive stations whose offsets differ by at most Δ·tan 0.35.
At the midpoint of its chord, heading along the chord (the pose of the arc through both nodes, to
second order), the body rectangle must lie in allowed space and the wheelbase rectangle in drivable
space (the judge's exact rectangle geometry, :class:`busplan.judge.geometry.Rects`, on the planner's
own labelled space); the edge's cost is 0.01·|ē|·ℓ − (min(c_body, ¼) + min(c_wheels, ¼)), c the
clearances [m], ē the chord midpoint's offset from the reference and ℓ the chord's length [m]: the
guide takes clearance where the street is tight and drifts back to the reference where it is wide
(without the offset term, a guide that left its lane for a turn stayed in the next one to the end).

**Transitions.** Two consecutive edges turn by θ (the change of chord direction); κ = θ/(mean chord)
must satisfy |κ| ≤ 0.8·κ_max and costs 10·κ²·Δ; the first edge must leave the start within the
heading the curvature-rate limit allows over Δ. The DP minimises the sum over the lattice (every
path reaches the goal station or none does), the offsets are smoothed by two passes of [1, 2, 1]/4
(the start offset kept), and the guide is γ(s_k) + ê_k n(s_k), continued at the last offset to the end
of the reference so that the front bumper still ends there.

The guide is only a new reference: the SQP then plans along it with all its constraints and the
judge certifies the result in the original scenario.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray

from busplan.core.errors import GeometryError
from busplan.core.geometry import ReferencePath, wrap_angle
from busplan.core.vehicle import Bus, Vehicle
from busplan.judge.geometry import Region, rect_clearances
from busplan.planning.space import scenario_space
from busplan.world.scenario import Scenario

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_MAX_HEADING = 0.35  # largest heading of an edge against the reference [rad]
_CLEARANCE_CAP = 0.25  # clearance rewarded up to this [m]
_CURVATURE_SHARE = 0.8  # the guide's curvature limit, a share of the bus's
_CURVATURE_WEIGHT = 10.0  # cost of κ² per metre [m]
_OFFSET_WEIGHT = 0.01  # cost of the offset from the reference per metre of edge [1/m]
_NODE_SLACK = 0.05  # a node may be this much closer than w/2 to the drivable boundary [m]


@dataclass(frozen=True)
class Guide:
    """A guide line and what the search behind it found.

    reference: the new reference along the guide (None when the lattice has no path).
    reach: the last station [m] of the original reference the lattice reached.
    elapsed: wall time of the search [s].
    """

    reference: ReferencePath | None
    reach: float
    elapsed: float


class _Regions:
    """The planner's labelled space as the judge's prepared regions, made once per scenario and
    labelling (kept in the scenario's memo)."""

    def __init__(self, scenario: Scenario, sweepable_is_obstacle: bool) -> None:
        space = scenario_space(scenario, sweepable_is_obstacle=sweepable_is_obstacle)
        self.allowed = Region(space.allowed)
        # one prepared region where allowed space is drivable space (nothing sweepable)
        self.drivable = self.allowed if space.drivable is space.allowed else Region(space.drivable)


def _regions(scenario: Scenario, sweepable_is_obstacle: bool) -> _Regions:
    key = (_Regions, sweepable_is_obstacle)
    found = scenario.memo.get(key)
    if not isinstance(found, _Regions):
        found = _Regions(scenario, sweepable_is_obstacle)
        scenario.memo[key] = found
    return found


def _clearance(
    outline: FloatArray, region: Region, x: FloatArray, y: FloatArray, h: FloatArray
) -> FloatArray:
    """min(dist(rectangle, ∂G), ¼ m) [m] of rectangles inside G, −1 for the others."""
    return rect_clearances(outline, region, x, y, h, _CLEARANCE_CAP)


def _outlines(bus: Vehicle) -> tuple[FloatArray, FloatArray]:
    """The rectangles the lattice checks (vehicle frame): the wheelbase and the body of a rigid bus;
    of an articulated bus its front section's low part and body only (the rear section's pose
    depends on the path behind, which an edge does not know; the SQP along the guide checks it)."""
    if isinstance(bus, Bus):
        return bus.wheelbase_outline(), bus.outline()
    return bus.front_low_outline(), bus.front_outline()


def find_guide(
    scenario: Scenario,
    *,
    spacing: float,
    offset_step: float,
    reach: float,
    sweepable_is_obstacle: bool,
    deadline: float = math.inf,
) -> Guide:
    """The guide line of ``scenario`` (see the module docstring), or a Guide without reference and
    the station the lattice reached."""
    t0 = time.perf_counter()
    ref, bus = scenario.reference, scenario.bus
    regions = _regions(scenario, sweepable_is_obstacle)
    goal = ref.length - bus.front
    n_st = max(2, math.ceil(goal / spacing))
    s = np.linspace(0.0, goal, n_st + 1)
    step = float(s[1] - s[0])
    e0 = scenario.start.lateral_offset
    j_max = int(reach / offset_step)
    offsets = e0 + offset_step * np.arange(-j_max, j_max + 1)
    nodes = _nodes(scenario, regions, s, offsets)
    band = max(1, int(step * math.tan(_MAX_HEADING) / offset_step))
    best, back, reached = _dp(scenario, regions, s, offsets, nodes, band, deadline)
    if best is None:
        return Guide(None, float(s[reached]), time.perf_counter() - t0)
    e = offsets[_backtrack(best, back, band)]
    return Guide(_reference(ref, s, _smooth(e)), goal, time.perf_counter() - t0)


def _nodes(scenario: Scenario, regions: _Regions, s: FloatArray, offsets: FloatArray) -> NDArray[np.bool_]:
    """(stations, offsets): whether the rear axle may be there (drivable, ≥ w/2 − slack inside; on the
    inside of a curve short of 0.9/|κ|). The start node is always kept."""
    ref = scenario.reference
    ss, ee = np.meshgrid(s, offsets, indexing="ij")
    kappa = ref.curvature(s)[:, None]
    inside_ok = kappa * ee < 0.9
    p = ref.to_cartesian(ss, ee).reshape(-1, 2)
    dist = regions.drivable.segments.distance(p)
    inside = shapely.contains_xy(regions.drivable.geom, p[:, 0], p[:, 1])
    ok = (inside & (dist >= scenario.bus.half_width - _NODE_SLACK)).reshape(ss.shape) & inside_ok
    ok[0, :] = False
    ok[0, len(offsets) // 2] = True
    return ok


def _edge_poses(
    ref: ReferencePath, s: FloatArray, offsets: FloatArray, band: int
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Per edge (k, i, d) from offset i at station k to offset i + d at k + 1 (d ∈ [−band, band]):
    the chord's midpoint (x, y) [m], its direction [rad] and length [m]; arrays (K, n, 2·band + 1)."""
    ss, ee = np.meshgrid(s, offsets, indexing="ij")
    p = ref.to_cartesian(ss, ee)  # (K+1, n, 2)
    n = len(offsets)
    d = np.arange(-band, band + 1)
    j = np.clip(np.arange(n)[:, None] + d[None, :], 0, n - 1)
    a = p[:-1, :, None, :]
    b = p[1:][:, j, :]
    chord = b - a
    mid = 0.5 * (a + b)
    return (
        mid[..., 0],
        mid[..., 1],
        np.arctan2(chord[..., 1], chord[..., 0]),
        np.hypot(chord[..., 0], chord[..., 1]),
    )


def _dp(
    scenario: Scenario,
    regions: _Regions,
    s: FloatArray,
    offsets: FloatArray,
    nodes: NDArray[np.bool_],
    band: int,
    deadline: float,
) -> tuple[FloatArray | None, list[IntArray], int]:
    """Forward DP over edges. Value V_k[i, d] of the best lattice path ending with the edge from
    offset i at station k to i + d at k + 1; returns the last values (None if every path ended), the
    argmin predecessors per station and the last station reached."""
    ref, bus = scenario.reference, scenario.bus
    n, width = len(offsets), 2 * band + 1
    mx, my, ang, length = _edge_poses(ref, s, offsets, band)
    d = np.arange(-band, band + 1)
    j = np.arange(n)[:, None] + d[None, :]
    valid = nodes[:-1, :, None] & (j >= 0)[None] & (j < n)[None]
    valid &= nodes[1:][:, np.clip(j, 0, n - 1)]
    cost = np.full(valid.shape, np.inf)
    idx = np.flatnonzero(valid)
    if len(idx):
        x, y, h = mx.ravel()[idx], my.ravel()[idx], ang.ravel()[idx]
        low, whole = _outlines(bus)
        wheels = _clearance(low, regions.drivable, x, y, h)
        ok = wheels >= 0.0
        body = np.full(len(idx), -1.0)
        body[ok] = _clearance(whole, regions.allowed, x[ok], y[ok], h[ok])
        good = ok & (body >= 0.0)
        e_mid = np.broadcast_to(0.5 * (offsets[:, None] + offsets[np.clip(j, 0, n - 1)]), valid.shape)
        drift = _OFFSET_WEIGHT * np.abs(e_mid.ravel()[idx[good]]) * length.ravel()[idx[good]]
        cost.ravel()[idx[good]] = drift - (
            np.minimum(body[good], _CLEARANCE_CAP) + np.minimum(wheels[good], _CLEARANCE_CAP)
        )
    h0 = scenario.start_pose()[2]
    k_max = _CURVATURE_SHARE * bus.max_curvature
    first_turn = np.abs(wrap_angle(ang[0] - h0 - 0.5 * scenario.start.curvature * length[0]))
    allowed_turn = bus.max_curvature_rate * length[0] ** 2 / 6.0 + 0.02
    value = np.where(first_turn <= allowed_turn, cost[0], np.inf)
    back: list[IntArray] = []
    for k in range(1, len(s) - 1):
        if not np.isfinite(value).any() or time.perf_counter() > deadline:
            return None, back, k - 1
        # predecessor of edge (k, i, d2): edge (k−1, i − d1, d1), for every d1
        raw = np.arange(n)[:, None] - d[None, :]  # (n, width): offset i − d1
        src = np.clip(raw, 0, n - 1)
        prev = np.where(
            (raw >= 0) & (raw < n), value[src, np.arange(width)[None, :]], np.inf
        )  # V_{k−1}[i − d1, d1]
        prev_ang = ang[k - 1][src, np.arange(width)[None, :]]
        prev_len = length[k - 1][src, np.arange(width)[None, :]]
        turn = wrap_angle(ang[k][:, None, :] - prev_ang[:, :, None])  # (n, d1, d2)
        kappa = turn / (0.5 * (length[k][:, None, :] + prev_len[:, :, None]))
        total = prev[:, :, None] + _CURVATURE_WEIGHT * kappa**2 * length[k][:, None, :]
        total[np.abs(kappa) > k_max] = np.inf
        arg = np.argmin(total, axis=1)  # (n, d2)
        value = np.take_along_axis(total, arg[:, None, :], axis=1)[:, 0, :] + cost[k]
        back.append(arg)
    if not np.isfinite(value).any():
        return None, back, len(s) - 2
    return value, back, len(s) - 1


def _backtrack(value: FloatArray, back: list[IntArray], band: int) -> IntArray:
    """Offsets index per station of the best lattice path ending with the edge of least value."""
    flat = np.unravel_index(int(np.argmin(value)), value.shape)
    i, dd = int(flat[0]), int(flat[1])
    path = [i + dd - band, i]
    for arg in reversed(back):
        d1 = int(arg[i, dd]) - band
        i, dd = i - d1, int(arg[i, dd])
        path.append(int(i))
    return np.asarray(path[::-1])


def _smooth(e: FloatArray) -> FloatArray:
    """Two passes of [1, 2, 1]/4 over the offsets, the first (start) and last values held."""
    out = e.astype(float).copy()
    for _ in range(2):
        out[1:-1] = 0.25 * out[:-2] + 0.5 * out[1:-1] + 0.25 * out[2:]
    return out


def _reference(ref: ReferencePath, s: FloatArray, e: FloatArray) -> ReferencePath | None:
    """The guide γ(s_k) + ê_k n(s_k), continued at the last offset every Δ to the end of ``ref``."""
    step = float(s[1] - s[0])
    tail = np.arange(s[-1] + step, ref.length + step, step)
    tail = np.minimum(tail, ref.length)
    ss = np.concatenate([s, tail[tail > s[-1] + 1e-6]])
    ee = np.concatenate([e, np.full(len(ss) - len(s), e[-1])])
    try:
        return ReferencePath.from_points(ref.to_cartesian(ss, ee))
    except GeometryError:
        return None
