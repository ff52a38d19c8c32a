"""The QP's entries and bounds at one linearisation, block by block (docs/design.md §4).

The structure (:class:`busplan.qp.problem.QPStructure`) owns where each block's entries and rows
are; this module computes what goes there: the dynamics' −A_i, −B_i, the body, wheelbase and corner
points' partials (a, b), and every row's bounds (the corridors read over each point's span of
stations, :mod:`busplan.planning.anchors`, shrunk by margins and the chord's sagitta, and shifted
by the linearisation's constant).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from busplan.core.kernels import kernel
from busplan.core.vehicle import PointSet
from busplan.planning.corridors import CorridorKind
from busplan.planning.distortion import PointOffsets
from busplan.planning.plan import Diagnosis
from busplan.planning.prepare import Problem
from busplan.planning.redundancy import cutting_order, drop_implied
from busplan.qp.problem import INF, BlockName

FloatArray = NDArray[np.float64]
#: A setter of one block's bounds: (block, lower, upper).
_Put = Callable[[BlockName, "FloatArray | float", "FloatArray | float"], None]

#: Bounds are clipped to ±BIG [m] before they reach the QP solver (a closed corridor is detected before).
BIG = 1e3


# ---------------------------------------------------------------------- entries
def stop_rows(
    prob: Problem, z_bar: FloatArray, line: bool = False, scale: float = 1.0
) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """The stop block's entries (COO order) and bounds at the linearisation z̄ (docs/design.md §13,
    :mod:`busplan.planning.docking`; ``line``: :meth:`Problem.offsets`), or None without a stop.
    ``scale`` ≥ 1 widens the windows (the position's, the heading's and the curvature's half
    widths, the gap's far end from its near one) by that factor (:func:`busplan.planning.sqp.
    widen_stop`); the gap's near end, the body's distance from the kerb, is kept."""
    d = prob.docking
    if d is None:
        return None
    i = d.index
    off = prob.door_offsets(z_bar, line)
    m = prob.layout.n_state
    zb = z_bar[i]
    values, lower, upper = [], [], []
    e_k, cos = d.kerb_at(off.s_hat[0])
    lo, hi = d.gap
    hi = lo + scale * (hi - lo)
    for j in range(len(d.px)):
        row = [off.a[0, j], off.b[0, j]] + ([off.c[0, j] if off.c is not None else 0.0] if m == 3 else [])
        const = off.e_hat[0, j] - float(np.dot(row, zb[:m]))
        if d.sign < 0:  # kerb on the right: gap = ê − e_k
            bounds = (lo / cos[j] - const + e_k[j], hi / cos[j] - const + e_k[j])
        else:  # on the left: gap = e_k − ê
            bounds = (e_k[j] - const - hi / cos[j], e_k[j] - const - lo / cos[j])
        values += row
        lower.append(bounds[0])
        upper.append(bounds[1])
    # the front door along the kerb: τ = t_k · (p_door − m), linearised in e_y, e_ψ
    path, s = prob.grid.path, prob.grid.stations[i : i + 1]
    g, t = path.position(s)[0], path.tangent(s)[0]
    th = float(prob.grid.psi[i]) + zb[1]
    c, sn = np.cos(th), np.sin(th)
    q = (d.px[0], d.py[0])
    rq = np.array([c * q[0] - sn * q[1], sn * q[0] + c * q[1]])
    tau = float(d.tangent @ (g + zb[0] * np.array([-t[1], t[0]]) + rq - d.marker))
    dy, dpsi = float(d.tangent @ np.array([-t[1], t[0]])), float(d.tangent @ np.array([-rq[1], rq[0]]))
    values += [dy, dpsi] + ([0.0] if m == 3 else [])
    base = dy * zb[0] + dpsi * zb[1] - tau
    lower.append(base - scale * d.position_tolerance)
    upper.append(base + scale * d.position_tolerance)
    values.append(1.0)  # the heading
    lower.append(d.heading - scale * d.heading_tolerance)
    upper.append(d.heading + scale * d.heading_tolerance)
    for _ in range(d.curvature_rows):
        values.append(1.0)
        lower.append(d.curvature - scale * d.curvature_tolerance)
        upper.append(d.curvature + scale * d.curvature_tolerance)
    return np.array(values), np.array(lower), np.array(upper)


def row_values(
    prob: Problem, A: FloatArray, B: FloatArray, off: PointOffsets, stop: FloatArray | None = None
) -> FloatArray:
    """The QP matrix's entries in COO order: the structure's constant ones, then per block the
    dynamics (1, −A₀₀, −A₀₁, −B₀, 1, −A₁₀, −A₁₁, −B₁ per station), the (a, b) of each body and each
    wheelbase point, and (a, b, −1, a, b, 1) per corner."""
    st = prob.structure
    vals = st.value_template()
    if stop is not None:
        vals[st.values_of(BlockName.STOP)] = stop
    nb = len(prob.body)
    nw = len(prob.wheels) if prob.wheels is not None else 0
    if prob.layout.articulated:
        return _articulated_values(prob, A, B, off, vals)
    _fill_dynamics(np.ascontiguousarray(A), np.ascontiguousarray(B), vals[st.values_of(BlockName.DYNAMICS)])
    _fill_pairs(off.a, off.b, 0, nb, vals[st.values_of(BlockName.BODY)])
    if st.has(BlockName.WHEELBASE):
        _fill_pairs(off.a, off.b, nb, nw, vals[st.values_of(BlockName.WHEELBASE)])
    if st.has(BlockName.CORNERS):
        _fill_corners(off.a, off.b, nb + nw, vals[st.values_of(BlockName.CORNERS)])
    return vals


def _articulated_values(
    prob: Problem, A: FloatArray, B: FloatArray, off: PointOffsets, vals: FloatArray
) -> FloatArray:
    """:func:`row_values` of an articulated layout: per station the three dynamics rows
    (1, −A_k0, −A_k1, −A_k2, −B_k), per point (a, b, c), per corner (a, b, c, −1) and (a, b, c, 1)."""
    st = prob.structure
    n = A.shape[0]
    dyn = np.concatenate([np.ones((n, 3, 1)), -A, -B[:, :, None]], axis=2)
    vals[st.values_of(BlockName.DYNAMICS)] = dyn.ravel()
    c = off.c if off.c is not None else np.zeros_like(off.a)
    abc = np.stack([off.a, off.b, c], axis=-1)  # (N, P, 3)
    nb = len(prob.body)
    nw = len(prob.wheels) if prob.wheels is not None else 0
    vals[st.values_of(BlockName.BODY)] = abc[:, :nb].ravel()
    if st.has(BlockName.WHEELBASE):
        vals[st.values_of(BlockName.WHEELBASE)] = abc[:, nb : nb + nw].ravel()
    if st.has(BlockName.CORNERS):
        corner = abc[:, nb + nw : nb + nw + 4]
        one = np.ones((*corner.shape[:2], 1))
        rows = np.stack([np.concatenate([corner, -one], -1), np.concatenate([corner, one], -1)], axis=2)
        vals[st.values_of(BlockName.CORNERS)] = rows.ravel()
    return vals


@kernel("F3, F2, F1")
def _fill_dynamics(A: FloatArray, B: FloatArray, out: FloatArray) -> None:
    """Per station i: 1, −A₀₀, −A₀₁, −B₀ (the e_y row), 1, −A₁₀, −A₁₁, −B₁ (the e_ψ row)."""
    q = 0
    for i in range(A.shape[0]):
        row = (1.0, -A[i, 0, 0], -A[i, 0, 1], -B[i, 0], 1.0, -A[i, 1, 0], -A[i, 1, 1], -B[i, 1])
        for v in row:
            out[q] = v
            q += 1


@kernel("F2, F2, i8, i8, F1")
def _fill_pairs(a: FloatArray, b: FloatArray, first: int, count: int, out: FloatArray) -> None:
    """Per station, per point k in first..first+count−1: a[i, k], b[i, k]."""
    q = 0
    for i in range(a.shape[0]):
        for k in range(first, first + count):
            out[q], out[q + 1] = a[i, k], b[i, k]
            q += 2


@kernel("F2, F2, i8, F1")
def _fill_corners(a: FloatArray, b: FloatArray, first: int, out: FloatArray) -> None:
    """Per station, per corner k in first..first+3: (a, b, −1) of its upper row, (a, b, 1) of its
    lower row."""
    q = 0
    for i in range(a.shape[0]):
        for k in range(first, first + 4):
            ac, bc = a[i, k], b[i, k]
            out[q], out[q + 1], out[q + 2] = ac, bc, -1.0
            out[q + 3], out[q + 4], out[q + 5] = ac, bc, 1.0
            q += 6


# ---------------------------------------------------------------------- bounds
def row_bounds(
    prob: Problem,
    z_bar: FloatArray,
    off: PointOffsets,
    reach: tuple[FloatArray, FloatArray],
    G: FloatArray,
    sigma: FloatArray,
    trust: float,
    stop: tuple[FloatArray, FloatArray] | None = None,
) -> tuple[FloatArray, FloatArray, list[Diagnosis]]:
    """l and u of every row at the linearisation z̄ (N+1, 2) with affine terms G (N, 2), the bus's
    travel σ (N+1,) [m] and trust radius ``trust`` [m]; closed corridors are reported, not solved.

    The corridor bounds of a point are the tightest over the stations ``reach`` = (from, to) (N, P)
    [m] (its anchors' span, :mod:`busplan.planning.anchors`), not those at its ŝ."""
    st = prob.structure
    lower, upper = np.empty(st.n_rows), np.empty(st.n_rows)

    def put(name: BlockName, lo: FloatArray | float, hi: FloatArray | float) -> None:
        rows = st.rows_of(name)
        lower[rows], upper[rows] = lo, hi

    g = G.ravel()
    put(BlockName.DYNAMICS, g, g)
    start = np.append(prob.z0, prob.u0)
    put(BlockName.START, start, start)
    closed = _point_bounds(prob, z_bar, off, reach, put)
    if st.has(BlockName.SLACK):
        put(BlockName.SLACK, 0.0, INF)
    lo_u, hi_u = _curvature_bounds(prob)
    put(BlockName.CURVATURE, lo_u, hi_u)
    du = _rate_bounds(prob, sigma)
    put(BlockName.RATE, -du, du)
    art = prob.articulated
    if art is not None:
        put(BlockName.ARTICULATION, -art.max_articulation, art.max_articulation)
    if stop is not None:
        put(BlockName.STOP, stop[0], stop[1])
    set_trust(prob, z_bar, trust, lower, upper)
    return lower, upper, closed


def _point_bounds(
    prob: Problem, z_bar: FloatArray, off: PointOffsets, reach: tuple[FloatArray, FloatArray], put: _Put
) -> list[Diagnosis]:
    """The body, wheelbase and corner rows' bounds, each point's the tightest over its stations
    ``reach`` (:func:`_shrink`; the corners soft, unshrunk); the stretches where a corridor is too
    narrow for its points."""
    cfg = prob.settings
    nb = len(prob.body)
    nw = len(prob.wheels) if prob.wheels is not None else 0
    shift = off.a * z_bar[1:, 0:1] + off.b * z_bar[1:, 1:2] - off.e_hat  # bound − ê + a ē_y + b ē_ψ
    if off.c is not None:
        shift += off.c * z_bar[1:, 2:3]  # + c φ̄ (articulated bus)
    kap = prob.scenario.reference.curvature(off.s_hat)
    first, last = reach
    closed: list[Diagnosis] = []

    def shrunk(kind: CorridorKind, sl: slice, pts: PointSet, margin: float | FloatArray, label: str) -> None:
        lo, hi = prob.corridors.bounds_between(kind, first[:, sl], last[:, sl])
        bad = np.empty(lo.shape, dtype=bool)
        margins = np.broadcast_to(np.asarray(margin, dtype=float), lo.shape)
        _shrink(lo, hi, pts.spacing, kap[:, sl], off.e_hat[:, sl], margins, shift[:, sl], BIG, bad)
        if bad.any():
            closed.append(_closed(kind, label, off.s_hat[:, sl][bad]))
        put(BlockName(label), lo.ravel(), hi.ravel())

    body_margin = cfg.clearance_margin + prob.body_margin[None, :]
    shrunk(CorridorKind.BODY, slice(0, nb), prob.body, body_margin, "body")
    if prob.wheels is not None:
        shrunk(CorridorKind.WHEELS, slice(nb, nb + nw), prob.wheels, cfg.wheel_margin, "wheelbase")
    if prob.corners is not None:
        sl = slice(nb + nw, nb + nw + 4)
        lo, hi = prob.corridors.bounds_between(CorridorKind.WHEELS, first[:, sl], last[:, sl])
        lo = np.clip(np.where(np.isfinite(lo), lo, -BIG), -BIG, BIG) + shift[:, sl]
        hi = np.clip(np.where(np.isfinite(hi), hi, BIG), -BIG, BIG) + shift[:, sl]
        put(
            BlockName.CORNERS,
            np.stack([np.full_like(lo, -INF), lo], axis=-1).ravel(),
            np.stack([hi, np.full_like(hi, INF)], axis=-1).ravel(),
        )
    return closed


def _closed(kind: CorridorKind, label: str, s_bad: FloatArray) -> Diagnosis:
    """The diagnosis of a corridor too narrow for the ``label`` points at stations ``s_bad`` [m]."""
    room = "obstacle-free" if kind is CorridorKind.BODY else "drivable"
    lo, hi = float(s_bad.min()), float(s_bad.max())
    return Diagnosis(
        label,
        lo,
        hi,
        f"the {label} does not fit the {room} corridor at s = {lo:.1f}–{hi:.1f} m: no free lateral "
        "interval is wide enough there",
    )


def _curvature_bounds(prob: Problem) -> tuple[FloatArray, FloatArray]:
    """±u_max [1/m] at every station, but the held prefix u_1..u_{k−1} equal to its values (u_0 is
    fixed by the start rows; repeating it would make the equality rows linearly dependent)."""
    n, umax = prob.layout.n, prob.scenario.bus.max_curvature
    lo, hi = np.full(n, -umax), np.full(n, umax)
    lo[1 : len(prob.fixed)] = hi[1 : len(prob.fixed)] = prob.fixed[1:]
    return lo, hi


def _rate_bounds(prob: Problem, sigma: FloatArray) -> FloatArray:
    """d_i = u'_max·Δσ_i·(1 − 1e-3) [1/m], Δσ_i the bus's own travel between the middles of the two
    intervals at the linearisation (inside a curve the bus travels less than Δs per station); ∞
    between two held curvatures (nothing to decide, and the travel per station of this plan may
    differ slightly from the plan that chose them)."""
    seg = np.diff(sigma)
    travel = 0.5 * (seg[:-1] + seg[1:])
    du = prob.scenario.bus.max_curvature_rate * travel * (1.0 - 1e-3)
    du[: max(len(prob.fixed) - 1, 0)] = INF
    return du


def set_trust(prob: Problem, z_bar: FloatArray, trust: float, lower: FloatArray, upper: FloatArray) -> None:
    """The trust rows' bounds, in place: |e_y − ē_y| ≤ trust [m], |e_ψ − ē_ψ| ≤ trust/10 [rad] at
    stations 1..N (±∞ when trust = ∞)."""
    rows = prob.structure.rows_of(BlockName.TRUST)
    n = prob.layout.n
    centre = np.concatenate([z_bar[1:, 0], z_bar[1:, 1]])
    radius = np.concatenate([np.full(n, trust), np.full(n, 0.1 * trust)])
    lower[rows] = centre - radius
    upper[rows] = centre + radius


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


def drop_implied_bounds(prob: Problem, off: PointOffsets, lower: FloatArray, upper: FloatArray) -> int:
    """Free, in place, the body and wheelbase bounds that the other point rows of their station
    imply (:func:`~busplan.planning.redundancy.drop_implied`): the QP's feasible set and optimum
    stay the same, with a fraction of its one-sided rows. An articulated bus's rows with c ≠ 0 (the
    rear section's, in three states) neither drop nor take part. Returns the count of bounds freed."""
    st = prob.structure
    nb = len(prob.body)
    nw = len(prob.wheels) if prob.wheels is not None else 0
    first = np.full(off.a.shape[1], -1, dtype=np.intp)
    stride = np.zeros(off.a.shape[1], dtype=np.intp)
    first[:nb], stride[:nb] = st.rows_of(BlockName.BODY).start + np.arange(nb), nb
    if st.has(BlockName.WHEELBASE):
        first[nb : nb + nw], stride[nb : nb + nw] = st.rows_of(BlockName.WHEELBASE).start + np.arange(nw), nw
    use = np.zeros(off.a.shape, dtype=bool)
    use[:, : nb + nw] = True if off.c is None else off.c[:, : nb + nw] == 0.0
    order = cutting_order(off.b)
    return int(drop_implied(off.a, off.b, use, first, stride, order, lower, upper))
