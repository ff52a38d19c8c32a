"""The QP of paper eq. 10 in sparse form, and the solver workspace of one plan.

Decision vector x = [e_y,0..N, e_ψ,0..N, u_0..N−1, σ_1..N (4 per station)] (states of the rear axle,
curvature inputs, overhang slacks of the four corners); an articulated bus's layout has φ_0..N (the
articulation angle) after e_ψ, a third state in every dynamics, start and point row, and the block
``articulation`` |φ_i| ≤ φ_max (docs/design.md §12). Rows, in a fixed order so that the sparsity
pattern never changes between SQP iterations (only values and bounds do):

    dynamics     z_{i+1} − A_i z_i − B_i u_i = G_i                      2N rows
    start        z_0 = z_start, u_0 = u_start                            3 rows
    points       lo ≤ a e_y,i + b e_ψ,i ≤ hi   (body vs obstacle-free, wheelbase vs drivable)
    corners      a e_y,i + b e_ψ,i − σ ≤ hi ;  a e_y,i + b e_ψ,i + σ ≥ lo   (drivable, soft)
    slacks       σ ≥ 0
    curvature    −u_max ≤ u_i ≤ u_max
    rate         −d_i ≤ u_i − u_{i−1} ≤ d_i   (bounds set by the planner: d_i = u'_max Δσ_i (1 − 1e-3),
                 Δσ_i the bus's own mean travel over intervals i−1 and i; ±∞ between two held
                 curvatures)
    trust        |e_y,i − ē_y,i| ≤ r, |e_ψ,i − ē_ψ,i| ≤ r/10   (r = ∞ unless the SQP tightens it)

Cost (½xᵀPx, P constant): w_center Δs Σ e_y² + w_smooth Σ (u_i − u_{i−1})²/Δs + w_overhang Δs Σ σ²,
plus a tiny regularisation on e_ψ and u. Each block is a small function returning its rows as COO triplets;
:class:`QPStructure` stacks them once and keeps the permutation to OSQP's CSC order, so an update is
one gather. :class:`QPWorkspace` solves it: with OSQP (``method="osqp"``: one workspace per plan,
set up once, matrix values and bounds updated in place, warm-started from the last solution), or by
default with the exact dual active-set method of :mod:`busplan.qp.active_set` (warm-started with the
previous SQP iteration's active set), which ends an infeasible QP with its own Farkas certificate,
checked by :func:`_proves_infeasible`, for the planner's diagnosis; OSQP is used only where the
method's second attempt (at a looser tolerance) neither solves the QP, proves it infeasible nor
reaches the time limit. busplan.qp.active_set explains why.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from busplan.qp.active_set import DualActiveSet
from busplan.qp.dual_steps import csc_order
from busplan.qp.status import QPStatus

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
INF = np.inf
#: The active-set method's tolerance (violation / row norm) on its second attempt at a QP.
LOOSE_TOLERANCE = 1e-6
#: The status of a QP that the active-set method found infeasible on both attempts, each time with a
#: Farkas ray too weak to prove it (a QP infeasible, or feasible, by a margin below rounding: the
#: ray's bound gap is short of the −1e-6 of its scale that :func:`_proves_infeasible` requires), and
#: that OSQP did not decide within :data:`UNPROVEN_OSQP_ITERATIONS`. The planner stops with
#: not_converged.
UNPROVEN = QPStatus.UNPROVEN
#: OSQP's budget of ADMM iterations on such a QP: enough to decide the QPs it decides quickly, a
#: bound on the time spent on those it does not decide at all (docs/benchmarks.md).
UNPROVEN_OSQP_ITERATIONS = 2000


@dataclass(frozen=True)
class Layout:
    """Variable indices for N station intervals, with n_corner soft corner points per station and
    n_state states per station: 2 (e_y, e_ψ) for a rigid bus, 3 (e_y, e_ψ, φ) for an articulated one."""

    n: int
    n_corner: int
    n_state: int = 2

    @property
    def n_var(self) -> int:
        """Number of variables: n_state·(N+1) states, N curvatures and n_corner·N slacks."""
        return self.n_state * (self.n + 1) + self.n + self.n_corner * self.n

    @property
    def articulated(self) -> bool:
        """Whether the states include the articulation angle φ."""
        return self.n_state == 3

    def states(self, i: IntArray | int) -> list[IntArray]:
        """The indices of the states at stations ``i``: [e_y, e_ψ] or [e_y, e_ψ, φ]."""
        out = [self.ey(i), self.ep(i)]
        if self.articulated:
            out.append(self.phi(i))
        return out

    def ey(self, i: IntArray | int) -> IntArray:
        """Index of e_y,i (i = 0..N)."""
        return np.asarray(i)

    def ep(self, i: IntArray | int) -> IntArray:
        """Index of e_ψ,i (i = 0..N)."""
        return self.n + 1 + np.asarray(i)

    def phi(self, i: IntArray | int) -> IntArray:
        """Index of φ_i (i = 0..N; articulated layouts only)."""
        return 2 * (self.n + 1) + np.asarray(i)

    def u(self, i: IntArray | int) -> IntArray:
        """Index of u_i (i = 0..N−1)."""
        return self.n_state * (self.n + 1) + np.asarray(i)

    def sigma(self, i: IntArray | int, c: IntArray | int) -> IntArray:
        """Slack of corner c at station i (i = 1..N)."""
        return self.n_state * (self.n + 1) + self.n + self.n_corner * (np.asarray(i) - 1) + np.asarray(c)


class BlockName(StrEnum):
    """The blocks of rows of the QP, in the order :func:`build_structure` stacks them."""

    DYNAMICS = "dynamics"  # z_{i+1} − A_i z_i − B_i u_i = G_i
    START = "start"  # z_0 = z_start, u_0 = u_start
    BODY = "body"  # body points vs the obstacle-free corridor
    WHEELBASE = "wheelbase"  # wheelbase points vs the drivable corridor
    CORNERS = "corners"  # the four corners vs the drivable corridor, softened by σ
    SLACK = "slack"  # σ ≥ 0
    CURVATURE = "curvature"  # |u_i| ≤ u_max (or held)
    RATE = "rate"  # |u_i − u_{i−1}| ≤ d_i
    ARTICULATION = "articulation"  # |φ_i| ≤ φ_max (articulated bus)
    STOP = "stop"  # the docking conditions at the stop station (door gaps, position, heading, curvature)
    TRUST = "trust"  # the SQP's trust region on z


@dataclass
class Block:
    """Rows of the constraint matrix: COO triplets with rows local to the block.

    station: the station each row belongs to (for diagnosis and for locating rows across windows);
    point: each row's point index within its point set (point blocks), else empty;
    values: the entries' values when they never change (COO order), None when the planner sets them
    every SQP iteration (dynamics, points, corners)."""

    name: BlockName
    n_rows: int
    rows: IntArray
    cols: IntArray
    station: IntArray
    point: IntArray = field(default_factory=lambda: np.zeros(0, np.intp))
    values: FloatArray | None = None


def dynamics_block(lay: Layout) -> Block:
    """Per station i, one row per state k: z_k,i+1 − Σ_j A_kj z_j,i − B_k u_i (the e_y row, the e_ψ
    row, and the φ row of an articulated layout); values: see QPStructure."""
    n, m = lay.n, lay.n_state
    i = np.arange(n)
    r = []
    c = []
    for k, nxt in enumerate(lay.states(i + 1)):
        row = m * i + k
        for col in (nxt, *lay.states(i), lay.u(i)):
            r.append(row)
            c.append(col)
    rows = np.stack(r, axis=1).ravel()
    cols = np.stack(c, axis=1).ravel()
    return Block(BlockName.DYNAMICS, m * n, rows, cols, np.repeat(i + 1, m))


def start_block(lay: Layout) -> Block:
    """z_0 = z_start, u_0 = u_start: n_state + 1 rows, entries 1."""
    cols = np.array([*lay.states(0), lay.u(0)])
    k = len(cols)
    return Block(BlockName.START, k, np.arange(k), cols, np.zeros(k, np.intp), values=np.ones(k))


def point_block(lay: Layout, n_points: int, name: BlockName) -> Block:
    """One row per (station 1..N, point) with entries on the states at i (e_y, e_ψ[, φ])."""
    st = np.repeat(np.arange(1, lay.n + 1), n_points)
    row = np.arange(lay.n * n_points)
    rows = np.stack([row] * lay.n_state, axis=1).ravel()
    cols = np.stack(lay.states(st), axis=1).ravel()
    return Block(name, lay.n * n_points, rows, cols, st, np.tile(np.arange(n_points), lay.n))


def corner_block(lay: Layout) -> Block:
    """Two rows per (station, corner): upper with −σ and lower with +σ."""
    nc = lay.n_corner
    st = np.repeat(np.arange(1, lay.n + 1), nc)
    cn = np.tile(np.arange(nc), lay.n)
    row_up = 2 * np.arange(lay.n * nc)
    rows, cols = [], []
    for row in (row_up, row_up + 1):
        for col in (*lay.states(st), lay.sigma(st, cn)):
            rows.append(row)
            cols.append(col)
    rows_a = np.stack(rows, axis=1).ravel()
    cols_a = np.stack(cols, axis=1).ravel()
    return Block(BlockName.CORNERS, 2 * lay.n * nc, rows_a, cols_a, np.repeat(st, 2), np.repeat(cn, 2))


def identity_block(cols: IntArray, name: BlockName, station: IntArray) -> Block:
    """One row per variable in ``cols``, entry 1 (bounds on single variables)."""
    k = len(cols)
    return Block(name, k, np.arange(k), np.asarray(cols), station, values=np.ones(k))


def rate_block(lay: Layout) -> Block:
    """u_i − u_{i−1} for i = 1..N−1: entries (1, −1)."""
    i = np.arange(1, lay.n)
    row = np.arange(lay.n - 1)
    rows = np.stack([row, row], axis=1).ravel()
    cols = np.stack([lay.u(i), lay.u(i - 1)], axis=1).ravel()
    values = np.tile([1.0, -1.0], lay.n - 1)
    return Block(BlockName.RATE, lay.n - 1, rows, cols, i, values=values)


@dataclass(frozen=True)
class StopShape:
    """Where the stop block's rows sit: the stop station, the number of doors, and the curvature
    indices the stop bounds (the interval arriving at the stop, and the one leaving it)."""

    station: int
    n_doors: int
    curvatures: tuple[int, ...]


def stop_block(lay: Layout, shape: StopShape) -> Block:
    """One row per door and one for the front door's position along the kerb, each with entries on
    the states at the stop station; one on e_ψ there (the heading); one per bounded curvature."""
    k = shape.station
    states = np.array([int(c) for c in lay.states(k)])
    m = len(states)
    n_state_rows = shape.n_doors + 1
    rows = [np.repeat(np.arange(n_state_rows), m)]
    cols = [np.tile(states, n_state_rows)]
    rows.append(np.array([n_state_rows]))
    cols.append(np.array([int(lay.ep(k))]))
    nc = len(shape.curvatures)
    rows.append(n_state_rows + 1 + np.arange(nc))
    cols.append(np.array([int(lay.u(i)) for i in shape.curvatures], dtype=np.intp))
    n_rows = n_state_rows + 1 + nc
    return Block(BlockName.STOP, n_rows, np.concatenate(rows), np.concatenate(cols), np.full(n_rows, k))


def build_structure(lay: Layout, n_body: int, n_wheels: int, stop: StopShape | None = None) -> QPStructure:
    """The QP's rows for ``lay`` with ``n_body`` body points and ``n_wheels`` wheelbase points per
    station (no wheelbase block when 0) and ``lay.n_corner`` soft corners (no corner or slack block
    when 0), and the ``stop`` block if given, stacked in :class:`BlockName` order."""
    n, nc = lay.n, lay.n_corner
    blocks = [dynamics_block(lay), start_block(lay), point_block(lay, n_body, BlockName.BODY)]
    if n_wheels:
        blocks.append(point_block(lay, n_wheels, BlockName.WHEELBASE))
    if nc:
        blocks.append(corner_block(lay))
        st = np.repeat(np.arange(1, n + 1), nc)
        blocks.append(identity_block(lay.sigma(st, np.tile(np.arange(nc), n)), BlockName.SLACK, st))
    blocks.append(identity_block(lay.u(np.arange(n)), BlockName.CURVATURE, np.arange(n)))
    blocks.append(rate_block(lay))
    st = np.arange(1, n + 1)
    if lay.articulated:
        blocks.append(identity_block(lay.phi(st), BlockName.ARTICULATION, st))
    if stop is not None:
        blocks.append(stop_block(lay, stop))
    blocks.append(identity_block(np.concatenate([lay.ey(st), lay.ep(st)]), BlockName.TRUST, np.tile(st, 2)))
    return QPStructure(blocks, lay.n_var)


@dataclass(frozen=True)
class CostWeights:
    """w_center [1/m³]: lateral offset²·Δs; w_smooth [m]: (Δu)²/Δs; w_overhang [1/m³]: σ²·Δs."""

    center: float
    smooth: float
    overhang: float
    regularisation: float = 1e-6


def cost_matrix(lay: Layout, step: float, w: CostWeights) -> sp.csc_matrix:
    """Upper-triangular P (CSC) of ½xᵀPx = J_center + J_smooth + J_overhang (+ regularisation)."""
    n = lay.n
    diag = np.zeros(lay.n_var)
    diag[lay.ey(np.arange(n + 1))] = 2.0 * w.center * step
    diag[lay.ep(np.arange(n + 1))] = 2.0 * w.regularisation
    diag[lay.u(np.arange(n))] = 2.0 * w.regularisation
    if lay.articulated:
        diag[lay.phi(np.arange(n + 1))] = 2.0 * w.regularisation
    if lay.n_corner:
        diag[lay.sigma(np.repeat(np.arange(1, n + 1), lay.n_corner), np.tile(np.arange(lay.n_corner), n))] = (
            2.0 * w.overhang * step
        )
    rows, cols, vals = [np.arange(lay.n_var)], [np.arange(lay.n_var)], [diag]
    if n >= 2:
        # (2 w_smooth/Δs)·DᵀD, D the first difference of u: 1, 2, …, 2, 1 on the diagonal, −1 beside it
        k = 2.0 * w.smooth / step
        u = lay.u(np.arange(n))
        rows += [u, u[:-1]]
        cols += [u, u[1:]]
        vals += [k * np.r_[1.0, np.full(n - 2, 2.0), 1.0], np.full(n - 1, -k)]
    # every entry is on or above the diagonal (u's indices increase with the station)
    return sp.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(lay.n_var, lay.n_var)
    )


def quadratic_cost(P: sp.spmatrix, x: FloatArray) -> float:
    """½xᵀPx of the symmetric matrix whose upper triangle is P (as :func:`cost_matrix` gives it):
    xᵀ(P x) − ½ Σ P_ii x_i², each entry above the diagonal counted for itself and its mirror."""
    return float(x @ (P @ x) - 0.5 * np.sum(P.diagonal() * x * x))


class QPStructure:
    """The stacked constraint pattern, the one owner of the QP's layout: which blocks there are, in
    which order, where each block's rows (:meth:`rows_of`, for bounds) and entries (:meth:`values_of`,
    in COO order) are, the constant entries (:meth:`value_template`), and the map from COO values to
    the CSC data order of the solvers. Read-only once built."""

    def __init__(self, blocks: list[Block], n_var: int) -> None:
        self.blocks = blocks
        self.offsets: dict[BlockName, int] = {}
        rows, cols = [], []
        off = 0
        for b in blocks:
            self.offsets[b.name] = off
            rows.append(b.rows + off)
            cols.append(b.cols)
            off += b.n_rows
        self.n_rows = off
        self.n_var = n_var
        r = np.concatenate(rows)
        c = np.concatenate(cols)
        order, indptr, _ = csc_order(r.astype(np.intp), c.astype(np.intp), n_var)  # by column, then row
        self.perm = order
        self.indices = r[order].astype(np.int64)
        self.indptr = indptr.astype(np.int64)
        self.nnz = len(r)
        self.block_slices: dict[BlockName, slice] = {}
        start = 0
        for b in blocks:
            self.block_slices[b.name] = slice(start, start + len(b.rows))
            start += len(b.rows)
        self._template = np.zeros(self.nnz)
        for b in blocks:
            if b.values is not None:
                self._template[self.block_slices[b.name]] = b.values
        self.row_station = np.concatenate([b.station for b in blocks])
        self.row_block = np.concatenate([np.full(b.n_rows, k) for k, b in enumerate(blocks)])

        # (block, station, occurrence) of every row: the k-th row of block b at station i has
        # occurrence k, a name for the row that does not depend on the number of stations
        n_st = int(self.row_station.max(initial=0)) + 1
        group = np.ascontiguousarray(self.row_block * n_st + self.row_station, np.intp)
        n_groups = len(blocks) * n_st
        order, _, _ = csc_order(np.arange(self.n_rows), group, n_groups)  # by block, station, row
        g_s = group[order]
        new_group = np.r_[True, g_s[1:] != g_s[:-1]]
        first = np.maximum.accumulate(np.where(new_group, np.arange(self.n_rows), 0))
        self.row_occurrence = np.empty(self.n_rows, np.intp)
        self.row_occurrence[order] = np.arange(self.n_rows) - first
        keys = self._keys(self.row_block, self.row_station, self.row_occurrence)
        # the keys' order is the rows' by block, station and row: occurrence counts the rows of a group
        self._key_order = order
        self._keys_sorted = keys[order]

    def _keys(self, block: IntArray, station: IntArray, occurrence: IntArray) -> IntArray:
        n_st = int(self.row_station.max(initial=0)) + 2
        n_occ = int(max(self.n_var, self.n_rows)) + 1
        return (np.asarray(block, np.int64) * n_st + station) * n_occ + occurrence

    def describe(self, rows: IntArray, sides: IntArray, stations: FloatArray) -> ActiveRows:
        """The rows of an active set by block name, station position s [m] (``stations`` of this
        QP's grid) and occurrence, so that a QP over another window can find them."""
        rows = np.asarray(rows, np.intp)
        names = np.array([b.name for b in self.blocks])
        return ActiveRows(
            names[self.row_block[rows]],
            np.asarray(stations, float)[self.row_station[rows]],
            self.row_occurrence[rows].copy(),
            np.asarray(sides, np.intp).copy(),
        )

    def locate(self, active: ActiveRows, stations: FloatArray, step: float) -> tuple[IntArray, IntArray]:
        """(rows, sides) in this QP of the rows of ``active`` (see :meth:`describe`) that exist here:
        same block, the station at the same s (within 1 % of the grid step ``step`` [m]) and the same
        occurrence. Rows beyond this QP's window are left out."""
        index = {str(b.name): k for k, b in enumerate(self.blocks)}
        block = np.array([index.get(str(name), -1) for name in active.block], np.intp)
        pos = (np.asarray(active.s) - float(stations[0])) / step
        st = np.rint(pos).astype(np.intp)
        ok = (block >= 0) & (np.abs(pos - st) < 0.01) & (st >= 0) & (st < len(stations))
        keys = self._keys(block[ok], st[ok], active.occurrence[ok])
        at = np.minimum(np.searchsorted(self._keys_sorted, keys), max(len(self._keys_sorted) - 1, 0))
        found = self._keys_sorted[at] == keys if len(self._keys_sorted) else np.zeros(len(keys), bool)
        return self._key_order[at[found]], active.side[ok][found]

    def matrix(self, values: FloatArray) -> sp.csc_matrix:
        """The CSC matrix for COO-ordered values (zeros kept as explicit entries)."""
        return sp.csc_matrix((values[self.perm], self.indices, self.indptr), shape=(self.n_rows, self.n_var))

    def has(self, name: BlockName) -> bool:
        """Whether the QP has the block ``name``."""
        return name in self.offsets

    def rows_of(self, name: BlockName) -> slice:
        """The rows of block ``name`` in the stacked matrix (where its bounds go)."""
        off = self.offsets[name]
        b = next(b for b in self.blocks if b.name == name)
        return slice(off, off + b.n_rows)

    def values_of(self, name: BlockName) -> slice:
        """The entries of block ``name`` in COO value order (where its values go)."""
        return self.block_slices[name]

    def value_template(self) -> FloatArray:
        """A fresh array of all entries in COO order: constant blocks filled, the others zero."""
        return self._template.copy()


def _proves_infeasible(
    structure: QPStructure, data: FloatArray, lower: FloatArray, upper: FloatArray, y: FloatArray
) -> bool:
    """Whether y is a Farkas certificate that l ≤ Ax ≤ u has no solution: Aᵀy = 0 (to 1e-7 of the
    scale max|y|·max|A|) and uᵀy⁺ + lᵀy⁻ < 0 (below −1e-6 of that scale), with y⁺ only on finite
    upper bounds and y⁻ only on finite lower ones. A false "infeasible" of the active-set method
    (rounding) fails this test; :meth:`QPWorkspace.solve` then tries once more at a looser tolerance,
    and OSQP decides only if that attempt does not."""
    if not np.all(np.isfinite(y)) or not np.any(y):
        return False
    A = sp.csc_matrix((data, structure.indices, structure.indptr), shape=(structure.n_rows, structure.n_var))
    scale = float(np.max(np.abs(y))) * max(float(np.max(np.abs(data), initial=0.0)), 1.0)
    pos, neg = y > 0.0, y < 0.0
    if np.any(pos & ~np.isfinite(upper)) or np.any(neg & ~np.isfinite(lower)):
        return False
    if float(np.max(np.abs(A.T @ y))) > 1e-7 * scale:
        return False
    gap = float(upper[pos] @ y[pos] + lower[neg] @ y[neg])
    return gap < -1e-6 * scale


@dataclass(frozen=True)
class ActiveRows:
    """An active set of one QP described by what its rows mean, not by their numbers (which depend
    on the number of stations): block name, the arc length s [m] of the row's station, the row's
    occurrence among its block's rows at that station, and the side (+1 upper bound, −1 lower).
    A replan over a shifted window starts its dual active-set method from it
    (:meth:`QPStructure.locate`)."""

    block: NDArray[np.str_]
    s: FloatArray
    occurrence: IntArray
    side: IntArray


@dataclass(frozen=True)
class QPResult:
    """One solve: its :class:`QPStatus`, x, y (duals in
    OSQP's sign convention: Px + q + Aᵀy = 0, y > 0 on active upper bounds, y < 0 on active lower
    bounds), iterations, solve time [s], the primal infeasibility certificate (zeros unless infeasible)
    and which solver produced the answer ("active-set" or "osqp")."""

    status: QPStatus
    x: FloatArray
    y: FloatArray
    iterations: int
    time_s: float
    infeasibility_certificate: FloatArray
    solver: str = "osqp"


class QPWorkspace:
    """The QP solver of one plan. ``method="active-set"`` (default): :class:`DualActiveSet`, warm-started
    with the previous active set; an infeasible QP comes back with its Farkas certificate, checked by
    :func:`_proves_infeasible`, for the diagnosis. OSQP only when the method's second attempt (at a
    looser tolerance) neither solves the QP, proves it infeasible nor reaches the time limit.
    ``method="osqp"``: OSQP alone
    (set up on the first solve, then updated in place and warm-started)."""

    def __init__(
        self,
        structure: QPStructure,
        P: sp.csc_matrix,
        settings: dict[str, float | int | bool],
        method: str = "active-set",
        dual: DualActiveSet | None = None,
    ) -> None:
        """dual: an active-set solver for this structure and P to use (it keeps no state between
        solves, so QPs of the same shape may share one); by default one is made on the first solve."""
        if method not in ("active-set", "osqp"):
            raise ValueError(f"QP method must be 'active-set' or 'osqp', got {method!r}")
        self.structure = structure
        self.P = P
        self.settings = settings
        self.method = method
        self._solver: Any = None  # osqp.OSQP, imported when first used
        self._dual: DualActiveSet | None = dual
        self._active: tuple[IntArray, IntArray] | None = None
        self._x: FloatArray | None = None
        self._y: FloatArray | None = None

    @property
    def active(self) -> tuple[IntArray, IntArray] | None:
        """(rows, sides) of the active set of the last QP the active-set method solved, or None."""
        return self._active

    def prefer(self, rows: IntArray, sides: IntArray) -> None:
        """Start the next active-set solve from these rows (e.g. a previous plan's, located in this QP
        by :meth:`QPStructure.locate`); a wrong guess costs time, never exactness."""
        self._active = (np.asarray(rows, np.intp), np.asarray(sides, np.intp))

    def solve(
        self, values: FloatArray, lower: FloatArray, upper: FloatArray, x_guess: FloatArray | None = None
    ) -> QPResult:
        """Solve with these constraint values and bounds. x_guess warm-starts OSQP's primal variables
        if OSQP is set up at this solve (later OSQP solves start from the previous solution and duals);
        the active-set method needs no guess (it starts from the previous active set)."""
        data = values[self.structure.perm]
        spent = 0.0
        if self.method == "active-set":
            t0 = time.perf_counter()
            if self._dual is None:
                self._dual = DualActiveSet(self.P, self.structure.matrix(np.zeros(self.structure.nnz)))
            limit = float(self.settings.get("time_limit", INF))
            max_iter = min(int(self.settings.get("max_iter", 4000)), 4000)
            res = self._dual.solve(
                data, lower, upper, prefer=self._active, max_iter=max_iter, deadline=t0 + limit
            )
            status = QPStatus.of(res.status)
            claimed = status is QPStatus.PRIMAL_INFEASIBLE
            if claimed and not _proves_infeasible(self.structure, data, lower, upper, res.y):
                status = QPStatus.NUMERICAL_FAILURE
            if status is QPStatus.NUMERICAL_FAILURE:
                # a degenerate start set (rows nearly dependent after the QP changed), or a QP
                # infeasible only by rounding (rows that must hold with equality in an exact
                # solution): once more from the empty set with the violations allowed at 1e-6 of a
                # row's norm (OSQP's own tolerance is 1e-5), before OSQP, whose ADMM needs thousands
                # of iterations here
                steps = res.iterations
                res = self._dual.solve(
                    data, lower, upper, max_iter=max_iter, deadline=t0 + limit, tolerance=LOOSE_TOLERANCE
                )
                status = QPStatus.of(res.status)
                if status is QPStatus.PRIMAL_INFEASIBLE and not _proves_infeasible(
                    self.structure, data, lower, upper, res.y
                ):
                    if claimed:  # infeasible twice, by a margin that rounding hides: see UNPROVEN
                        return self._decide_unproven(data, lower, upper, x_guess, t0, steps + res.iterations)
                    status = QPStatus.NUMERICAL_FAILURE
            spent = time.perf_counter() - t0
            if status in (QPStatus.SOLVED, QPStatus.TIME_LIMIT, QPStatus.PRIMAL_INFEASIBLE):
                if status is QPStatus.SOLVED:
                    self._active = (res.active_rows, res.active_sides)
                    self._x, self._y = res.x.copy(), res.y.copy()
                infeasible = status is QPStatus.PRIMAL_INFEASIBLE
                return QPResult(
                    status,
                    res.x,
                    np.zeros(self.structure.n_rows) if infeasible else res.y,
                    res.iterations,
                    spent,
                    res.y if infeasible else np.zeros(self.structure.n_rows),
                    "active-set",
                )
        out = self._solve_osqp(data, lower, upper, x_guess)
        return QPResult(
            out.status,
            out.x,
            out.y,
            out.iterations,
            out.time_s + spent,
            out.infeasibility_certificate,
            "osqp",
        )

    def _decide_unproven(
        self, data: FloatArray, lower: FloatArray, upper: FloatArray, x_guess: FloatArray | None, t0: float,
        steps: int,
    ) -> QPResult:  # fmt: skip
        """OSQP on a QP the active-set method found infeasible twice without a certificate that holds,
        within :data:`UNPROVEN_OSQP_ITERATIONS`: its answer if it decides (a certificate, or a
        solution), else the status :data:`UNPROVEN`."""
        out = self._solve_osqp(data, lower, upper, x_guess, budget=UNPROVEN_OSQP_ITERATIONS)
        spent = time.perf_counter() - t0
        if out.status in (QPStatus.SOLVED, QPStatus.PRIMAL_INFEASIBLE):
            return replace(out, time_s=spent, iterations=steps + out.iterations, solver="osqp")
        zeros = np.zeros(self.structure.n_rows)
        return QPResult(UNPROVEN, out.x, zeros, steps + out.iterations, spent, zeros, "active-set")

    def certificate(self, values: FloatArray, lower: FloatArray, upper: FloatArray) -> QPResult:
        """OSQP on these values and bounds, for its primal infeasibility certificate: the planner's
        fallback for an infeasible result that carries no certificate (the active-set method's
        infeasible results carry their own checked Farkas certificate)."""
        return self._solve_osqp(values[self.structure.perm], lower, upper, None)

    def _solve_osqp(
        self,
        data: FloatArray,
        lower: FloatArray,
        upper: FloatArray,
        x_guess: FloatArray | None,
        budget: int | None = None,
    ) -> QPResult:
        """OSQP on these values and bounds; ``budget``: at most this many ADMM iterations, without the
        continuation below."""
        if self._solver is None:
            import osqp

            self._solver = osqp.OSQP()
            A = sp.csc_matrix(
                (data, self.structure.indices, self.structure.indptr),
                shape=(self.structure.n_rows, self.structure.n_var),
            )
            self._solver.setup(self.P, np.zeros(self.structure.n_var), A, lower, upper, **self.settings)
            if self._x is not None and self._y is not None:
                self._solver.warm_start(x=self._x, y=self._y)
            elif x_guess is not None:
                self._solver.warm_start(x=x_guess)
        else:
            self._solver.update(Ax=data, l=lower, u=upper)
            if self._x is not None and self._y is not None:
                self._solver.warm_start(x=self._x, y=self._y)
        if budget is not None:
            self._solver.update_settings(max_iter=budget)
        res = self._solver.solve(raise_error=False)
        if budget is not None:
            self._solver.update_settings(max_iter=int(self.settings.get("max_iter", 4000)))
        status = QPStatus.of(str(res.info.status))
        iterations = int(res.info.iter)
        run_time = float(res.info.run_time)
        if (
            status in (QPStatus.SOLVED_INACCURATE, QPStatus.MAX_ITERATIONS)
            and "time_limit" not in self.settings
            and budget is None
        ):
            # OSQP stopped short of its tolerances: continue once from where it stopped, with four
            # times the iterations and polishing, before the status is reported as it is
            max_iter = int(self.settings.get("max_iter", 4000))
            self._solver.update_settings(max_iter=4 * max_iter, polishing=True)
            self._solver.warm_start(x=res.x, y=res.y)
            res = self._solver.solve(raise_error=False)
            self._solver.update_settings(max_iter=max_iter)
            status = QPStatus.of(str(res.info.status))
            iterations += int(res.info.iter)
            run_time += float(res.info.run_time)
        if status.solved:
            self._x = np.asarray(res.x).copy()
            self._y = np.asarray(res.y).copy()
        cert = getattr(res, "prim_inf_cert", None)
        return QPResult(
            status=status,
            x=np.asarray(res.x, dtype=float),
            y=np.asarray(res.y, dtype=float),
            iterations=iterations,
            time_s=run_time,
            infeasibility_certificate=(
                np.asarray(cert, dtype=float) if cert is not None else np.zeros(self.structure.n_rows)
            ),
        )

    def update_settings(self, **kwargs: float | int | bool) -> None:
        """Pass these OSQP settings (e.g. ``time_limit`` [s]) to OSQP if it is set up, else nothing;
        ``settings``, which the active-set method and OSQP's setup read, is left unchanged."""
        if self._solver is not None:
            self._solver.update_settings(**kwargs)
