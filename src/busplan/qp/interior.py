"""A primal-dual interior-point method that predicts the active set of a long QP in linear time.

Why: the dual active-set method (:mod:`busplan.qp.active_set`) adds one row per step, and each
step costs O((n + m)·|W|) with its dense working-set columns; a cold QP of a road of length L has
|W| ∝ L active rows, so its cost grows as L³ and its memory as L². The planner's QP is an
optimal-control problem: every row involves the variables of one or two neighbouring stations, so
the Newton system of an interior-point method,

    [[P + ρI + GᵀDG, Eᵀ], [E, −δI]] [Δx; Δν] = r,    D = diag(z ./ s),

is banded, and QDLDL's AMD ordering factorises it with fill linear in L. Mehrotra's
predictor-corrector takes a number of iterations that does not grow with L (about 15–30 here), so
the whole method is O(L).

It does not replace the exact method: it stops at a moderate accuracy and returns the rows it finds
active (z_j > s_j). The active-set method then proves that set optimal in one factorisation, or
corrects it (:meth:`busplan.qp.active_set.DualActiveSet.solve` with the rows as its preferred start),
so the answer stays exact to rounding and infeasibility is still decided by the exact method.

The QP: min ½xᵀPx + qᵀx s.t. Ex = b, Gx ≤ h, with G the normalised one-sided rows (unit norm).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import qdldl
import scipy.sparse as sp
from numpy.typing import NDArray

from busplan.qp.dual_steps import symmetric_product

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class InteriorSettings:
    """Settings of :func:`predict_active_set`.

    max_iter: predictor-corrector iterations before giving up (an infeasible QP, whose iterates
    diverge, ends here too); tolerance: on the mean complementarity sᵀz/m (QP units);
    residual_tolerance: on the residuals, relative to 1 + the data's ∞-norm (looser: as sᵀz → 0
    the Newton system's conditioning grows like 1/μ and the residuals stop falling, while the
    active set, all the method is asked for, has long settled); stall: a mean complementarity below
    which the prediction is returned whatever the residuals (as not converged); regularisation: ρ
    on the Hessian block and δ on the multipliers' block of the Newton system (removed by iterative
    refinement, up to ``refinements`` steps); step_fraction: of the step to the boundary of
    s, z ≥ 0 that is taken."""

    max_iter: int = 60
    tolerance: float = 1e-9
    residual_tolerance: float = 1e-6
    stall: float = 1e-13
    regularisation: float = 1e-10
    refinements: int = 3
    step_fraction: float = 0.99


class _Pattern:
    """The Newton matrix's upper triangle for one (P, E, G) sparsity pattern (CSC, int32 indices, as
    QDLDL and :func:`~busplan.qp.dual_steps.symmetric_product` read it) and where each value goes:
    the products g_ja·g_jb of every pair of entries a ≤ b of a row j of G (scaled by d_j at each
    iteration) are summed onto the constant part P + ρI, Eᵀ, −δI."""

    def __init__(
        self, P_up: sp.csc_matrix, E: sp.csr_matrix, G: sp.csr_matrix, rho: float, delta: float
    ) -> None:
        n, me = P_up.shape[0], E.shape[0]
        size = n + me
        counts = np.diff(G.indptr)
        widest = int(counts.max(initial=0))
        first, second = [], []
        for k in range(widest):
            for j in range(k, widest):
                rows = np.flatnonzero(counts > j)
                first.append(G.indptr[rows] + k)
                second.append(G.indptr[rows] + j)
        a = np.concatenate(first).astype(np.intp) if first else np.zeros(0, np.intp)
        b = np.concatenate(second).astype(np.intp) if second else np.zeros(0, np.intp)
        ca, cb = G.indices[a], G.indices[b]
        Pc, Ec = P_up.tocoo(), E.tocoo()
        diag = np.arange(size)
        const_rows = np.concatenate([Pc.row, diag, Ec.col])
        const_cols = np.concatenate([Pc.col, diag, n + Ec.row])
        const_data = np.concatenate([Pc.data, np.where(diag < n, rho, -delta), Ec.data])
        pair_rows, pair_cols = np.minimum(ca, cb), np.maximum(ca, cb)
        K = sp.csc_matrix(
            (
                np.ones(len(const_rows) + len(a)),
                (np.concatenate([const_rows, pair_rows]), np.concatenate([const_cols, pair_cols])),
            ),
            shape=(size, size),
        )
        K.sum_duplicates()  # canonical: sorted by column, then row
        keys = np.repeat(np.arange(size, dtype=np.int64), np.diff(K.indptr)) * size + K.indices
        self.indptr = K.indptr.astype(np.int32)
        self.indices = K.indices.astype(np.int32)
        self.size, self.n = size, n
        self.base = np.bincount(
            np.searchsorted(keys, const_cols.astype(np.int64) * size + const_rows),
            weights=const_data,
            minlength=len(keys),
        )
        self.pair_slot = np.searchsorted(keys, pair_cols.astype(np.int64) * size + pair_rows)
        self.pair_a, self.pair_b = a, b
        self.pair_row = np.repeat(np.arange(G.shape[0]), counts)[a]
        # the regularisation, to be taken out of the residuals of iterative refinement
        self.reg = np.where(diag < n, rho, -delta)

    def products(self, G: sp.csr_matrix) -> sp.csr_matrix:
        """The matrix M (K's entries × G's rows) with M d = GᵀDG's contribution to K's entries."""
        values = G.data[self.pair_a] * G.data[self.pair_b]
        return sp.csr_matrix((values, (self.pair_slot, self.pair_row)), shape=(len(self.base), G.shape[0]))

    def matrix(self, M: sp.csr_matrix, d: FloatArray) -> sp.csc_matrix:
        """The Newton matrix's upper triangle for D = diag(d) (M: :meth:`products`)."""
        return sp.csc_matrix((self.base + M @ d, self.indices, self.indptr), shape=(self.size, self.size))


@dataclass
class InteriorResult:
    """What :func:`predict_active_set` found: the predicted active one-sided rows (positions in G,
    sorted), the iterations taken and whether the residuals met the tolerance."""

    active: IntArray
    iterations: int
    converged: bool


class _Newton:
    """The Newton system of one QP, [[P + GᵀDG, Eᵀ], [E, 0]] [Δx; Δν] = [r₁; r₂], factorised by QDLDL
    with ρ and δ on the diagonal (its AMD ordering and elimination tree computed at the first
    factorisation, numeric refactorisations after) and solved with iterative refinement against
    ρ = δ = 0."""

    def __init__(
        self, P_up: sp.csc_matrix, E: sp.csr_matrix, G: sp.csr_matrix, cfg: InteriorSettings
    ) -> None:
        self.pattern = _Pattern(P_up, E, G, cfg.regularisation, cfg.regularisation)
        self.M = self.pattern.products(G)
        self.n = P_up.shape[0]
        self.refinements = cfg.refinements
        self.solver: qdldl.Solver | None = None
        self._K = sp.csc_matrix((self.pattern.size, self.pattern.size))
        self._product = np.empty(self.pattern.size)

    def factor(self, d: FloatArray) -> bool:
        """Factorise the system for D = diag(d) (the predictor and the corrector of one iteration
        share it); False if QDLDL fails."""
        self._K = self.pattern.matrix(self.M, d)
        try:
            if self.solver is None:
                self.solver = qdldl.Solver(self._K, upper=True)
            else:
                self.solver.update(self._K, upper=True)
        except (RuntimeError, ValueError):
            self.solver = None
            return False
        return True

    def solve(self, r1: FloatArray, r2: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        """(Δx, Δν) with the last factorisation (:meth:`factor`); None if there is none or the answer
        is not finite."""
        K, solver = self._K, self.solver
        if solver is None:
            return None
        rhs = np.concatenate([r1, r2])
        sol = solver.solve(rhs)
        scale = 1.0 + float(np.max(np.abs(rhs)))
        for _ in range(self.refinements):
            symmetric_product(K.indptr, K.indices, K.data, sol, self._product)
            res = rhs - (self._product - self.pattern.reg * sol)
            worst = float(np.max(np.abs(res)))
            if not np.isfinite(worst):
                return None
            if worst <= 1e-12 * scale:
                break
            sol = sol + solver.solve(res)
        if not np.all(np.isfinite(sol)):
            return None
        return sol[: self.n], sol[self.n :]


class _QP(NamedTuple):
    """min ½xᵀPx + qᵀx s.t. Ex = b, Gx ≤ h, with P in full (CSR) and the transposes of E and G."""

    P: sp.csr_matrix
    q: FloatArray
    E: sp.csr_matrix
    ET: sp.csr_matrix
    b: FloatArray
    G: sp.csr_matrix
    GT: sp.csr_matrix
    h: FloatArray


class _Point(NamedTuple):
    """An iterate (x, ν, s, z) with s, z > 0 and its residuals: dual rd = Px + q + Eᵀν + Gᵀz,
    equality re = Ex − b, inequality ri = Gx + s − h."""

    x: FloatArray
    nu: FloatArray
    s: FloatArray
    z: FloatArray
    rd: FloatArray
    re: FloatArray
    ri: FloatArray

    @staticmethod
    def at(qp: _QP, x: FloatArray, nu: FloatArray, s: FloatArray, z: FloatArray) -> _Point:
        return _Point(
            x, nu, s, z, qp.P @ x + qp.q + qp.ET @ nu + qp.GT @ z, qp.E @ x - qp.b, qp.G @ x + s - qp.h
        )

    def direction(
        self, qp: _QP, newton: _Newton, rc: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None:
        """(Δx, Δν, Δs, Δz) of the Newton step for the complementarity residual rc (s∘z − σμ, plus
        Mehrotra's correction): Δs = −ri − GΔx, Δz = −(rc + z∘Δs)/s, and (Δx, Δν) from the
        reduced system with D = z/s (``newton`` factorised for it)."""
        s, z = self.s, self.z
        out = newton.solve(-self.rd - qp.GT @ ((z * self.ri - rc) / s), -self.re)
        if out is None:
            return None
        dx, dnu = out
        ds = -self.ri - qp.G @ dx
        return dx, dnu, ds, (-rc - z * ds) / s


def predict_active_set(
    P_up: sp.csc_matrix,
    q: FloatArray,
    E: sp.csr_matrix,
    b: FloatArray,
    G: sp.csr_matrix,
    h: FloatArray,
    settings: InteriorSettings | None = None,
    deadline: float = np.inf,
) -> InteriorResult | None:
    """Mehrotra's predictor-corrector on min ½xᵀPx + qᵀx s.t. Ex = b, Gx ≤ h (P_up: P's upper
    triangle, positive definite on the null space of E; G's rows of unit norm).

    Returns the rows with z_j > s_j at the last iterate (the active set the iterates approach) once
    the residuals and the mean complementarity are below their tolerances (or the latter below
    ``stall``), or None if the method does not get there within max_iter iterations or by the
    deadline (``time.perf_counter()``), or a Newton system cannot be solved (the caller then solves
    the QP without a prediction)."""
    cfg = settings or InteriorSettings()
    if G.shape[0] == 0:
        return InteriorResult(np.zeros(0, np.intp), 0, True)
    qp = _QP((P_up + sp.triu(P_up, k=1).T).tocsr(), q, E, E.T.tocsr(), b, G, G.T.tocsr(), h)
    newton = _Newton(P_up, E, G, cfg)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):  # a diverging run ends as None
        point = _start(qp, newton)
        scale = 1.0 + max(float(np.max(np.abs(v), initial=0.0)) for v in (q, h, b))
        for it in range(cfg.max_iter + 1):
            if point is None or time.perf_counter() > deadline:
                return None
            mu = float(point.s @ point.z) / len(h)
            worst = max(float(np.max(np.abs(r), initial=0.0)) for r in (point.rd, point.re, point.ri))
            met = worst <= cfg.residual_tolerance * scale
            if (met and mu <= cfg.tolerance) or mu <= cfg.stall:
                return InteriorResult(np.flatnonzero(point.z > point.s), it, met)
            point = _step(qp, newton, point, mu, cfg.step_fraction)
    return None


def _start(qp: _QP, newton: _Newton) -> _Point | None:
    """The first iterate: x the least-squares point of the rows held as equalities with weight 1
    (D = I), s = h − Gx shifted to be positive, z = 1, both then raised by half their mean
    complementarity (Mehrotra's heuristic)."""
    first = newton.solve(-qp.q + qp.GT @ qp.h, qp.b) if newton.factor(np.ones(len(qp.h))) else None
    if first is None:
        return None
    x, nu = first
    r = qp.h - qp.G @ x
    s = np.maximum(r, 0.0) + max(-1.5 * float(r.min()), 0.0) + 1e-4
    z = np.ones(len(qp.h))
    gap = float(s @ z)
    s += 0.5 * gap / float(z.sum())
    z += 0.5 * gap / float(s.sum())
    return _Point.at(qp, x, nu, s, z)


def _step(qp: _QP, newton: _Newton, p: _Point, mu: float, fraction: float) -> _Point | None:
    """One predictor-corrector step, one factorisation: the affine direction, the centring
    σ = (μ_aff/μ)³, the corrected direction, and ``fraction`` of the longest step that keeps
    s, z > 0 (at most 1)."""
    if not newton.factor(p.z / p.s):
        return None
    aff = p.direction(qp, newton, p.s * p.z)
    if aff is None:
        return None
    a_aff = min(1.0, _to_boundary(p.s, aff[2]), _to_boundary(p.z, aff[3]))
    mu_aff = float((p.s + a_aff * aff[2]) @ (p.z + a_aff * aff[3])) / len(p.s)
    sigma = (mu_aff / mu) ** 3
    step = p.direction(qp, newton, p.s * p.z + aff[2] * aff[3] - sigma * mu)
    if step is None:
        return None
    dx, dnu, ds, dz = step
    alpha = min(1.0, fraction * min(_to_boundary(p.s, ds), _to_boundary(p.z, dz)))
    x, s, z = p.x + alpha * dx, p.s + alpha * ds, p.z + alpha * dz
    if not (np.all(np.isfinite(x)) and np.all(s > 0.0) and np.all(z > 0.0)):
        return None
    return _Point.at(qp, x, p.nu + alpha * dnu, s, z)


def _to_boundary(v: FloatArray, dv: FloatArray) -> float:
    """The largest α with v + α·dv ≥ 0 (inf if dv ≥ 0)."""
    neg = dv < 0.0
    if not neg.any():
        return np.inf
    return float(np.min(-v[neg] / dv[neg]))
