"""An exact dual active-set QP solver (Goldfarb–Idnani) for the planner's QPs.

Why a second solver next to OSQP: the smoothness term Σ(Δu)² makes the QP's reduced Hessian very
ill-conditioned (e_y relates to u through two integrations, so the penalty acts like a third
difference of e_y), and OSQP's first-order ADMM then needs thousands of iterations, whatever its
step size, relaxation, scaling or tolerance (docs/benchmarks.md, "Measurements behind design
choices"). A dual active-set method starts from the unconstrained (equality-only) optimum and adds
the most violated row one at a time, so its work grows with the number of active rows, not with
conditioning, and its answer is exact to rounding. Later SQP iterations and replans start from the
previous active set; where it is still the optimal one, one factorisation of the KKT system with
those rows held proves it, without a dual step (docs/design.md §6). An
infeasible QP ends with the method's own Farkas certificate. The planner uses it by default
(``qp_solver="active-set"``); OSQP remains the reference solver (``qp_solver="osqp"``) and takes
over when this method fails numerically.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import qdldl
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray
from scipy.sparse.csgraph import reverse_cuthill_mckee

from busplan.qp.dual_steps import (
    DONE,
    FAILURE,
    FULL,
    INFEASIBLE,
    MAX_ITER,
    LUParts,
    bound_kinds,
    csc_order,
    dual_steps,
    equality_residual,
    gather_columns,
    kkt_residual,
    one_sided_pattern,
    one_sided_rows,
    row_l1,
    row_slacks,
    solve_columns,
    split_triangle,
    violated_rows,
)
from busplan.qp.interior import InteriorResult, predict_active_set
from busplan.qp.status import QPStatus

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
INF = np.inf


@dataclass(frozen=True)
class ActiveSetResult:
    """Outcome of :meth:`DualActiveSet.solve`: a :class:`QPStatus` (solved, primal infeasible, maximum
    iterations reached, run time limit reached or numerical failure); x, y as in :class:`QPResult` (when
    primal infeasible, y is the certificate: multipliers y with Σ y_i a_i = 0 over the rows, y ≥ 0 on
    upper and ≤ 0 on lower bounds of the inequality rows involved, that no x can satisfy); the
    active set as (row, side) with side +1 (upper bound) or −1 (lower bound); iterations = steps
    (each adds or drops one constraint)."""

    status: QPStatus
    x: FloatArray
    y: FloatArray
    iterations: int
    active_rows: IntArray
    active_sides: IntArray


class _ActiveSet:
    """The working set W of :class:`DualActiveSet`: for each active constraint gᵀx ≤ h its position
    among the one-sided rows (ids), its column K₀⁻¹[g; 0] (Hw), its multiplier λ ≥ 0, and
    S = G_W H G_Wᵀ with its Cholesky factor L; the first ``w`` entries are in use, the arrays have
    room for ``cap`` (:mod:`busplan.qp.dual_steps` updates them in place)."""

    def __init__(self, nk: int, cap: int = 64) -> None:
        self.w = 0
        self.ids = np.empty(cap, dtype=np.intp)
        self.Hw = np.empty((nk, cap), order="F")
        self.S = np.zeros((cap, cap))
        self.L = np.zeros((cap, cap))
        self.lam = np.zeros(cap)

    def __len__(self) -> int:
        return self.w

    @property
    def cap(self) -> int:
        return len(self.ids)

    @property
    def idx(self) -> IntArray:
        """The active rows' positions among the one-sided rows."""
        return self.ids[: self.w]

    def solve_s(self, b: FloatArray) -> FloatArray:
        """S⁻¹b."""
        out, _ = sla.lapack.dpotrs(self.L[: self.w, : self.w], b, lower=1)
        return np.asarray(out)

    def grow(self) -> None:
        """Double the capacity, keeping the contents."""
        w, cap = self.w, 2 * self.cap
        grown_hw = np.empty((self.Hw.shape[0], cap), order="F")
        grown_hw[:, :w] = self.Hw[:, :w]
        self.Hw = grown_hw
        for name in ("S", "L"):
            grown = np.zeros((cap, cap))
            grown[:w, :w] = getattr(self, name)[:w, :w]
            setattr(self, name, grown)
        self.lam = np.concatenate([self.lam[:w], np.zeros(cap - w)])
        self.ids = np.concatenate([self.ids[:w], np.empty(cap - w, dtype=np.intp)])

    def adopt(self, idx: IntArray, Hw: FloatArray, S: FloatArray, L: FloatArray) -> None:
        """Replace the whole set by rows idx whose columns are Hw[:, :len(idx)] (Hw, Fortran order,
        becomes the set's own array; its width is the capacity); multipliers to be filled in by the
        caller."""
        w = len(idx)
        cap = Hw.shape[1]
        self.w = w
        self.ids = np.empty(cap, dtype=np.intp)
        self.ids[:w] = idx
        self.Hw = Hw
        self.S = np.zeros((cap, cap))
        self.S[:w, :w] = S
        self.L = np.zeros((cap, cap))
        self.L[:w, :w] = L
        self.lam = np.zeros(cap)

    def drop(self, pos: list[int]) -> bool:
        """Remove the constraints at these positions; False if S lost positive definiteness. The
        columns and the factor before the first removed position stay where they are."""
        w = self.w
        keep = np.setdiff1d(np.arange(w), pos)
        first = int(min(pos))
        k = len(keep)
        self.ids[:k] = self.ids[keep]
        self.w = k
        gather_columns(self.Hw, keep)  # in place: the columns before ``first`` stay
        self.S[:k, :k] = self.S[np.ix_(keep, keep)]
        self.lam[:k] = self.lam[keep]
        return self.refactor(first)

    def refactor(self, start: int = 0) -> bool:
        """Cholesky factor of S from row ``start`` on (the rows before it are unchanged):
        L₂₁ = S₂₁L₁₁⁻ᵀ, L₂₂L₂₂ᵀ = S₂₂ − L₂₁L₂₁ᵀ."""
        k = self.w
        if start >= k:
            return True
        try:
            if start == 0:
                self.L[:k, :k] = np.linalg.cholesky(self.S[:k, :k])
                return True
            l21 = sla.solve_triangular(self.L[:start, :start], self.S[start:k, :start].T, lower=True).T
            self.L[start:k, :start] = l21
            self.L[start:k, start:k] = np.linalg.cholesky(self.S[start:k, start:k] - l21 @ l21.T)
        except np.linalg.LinAlgError:
            return False
        return True


class DualActiveSet:
    """Goldfarb–Idnani dual active-set method for min ½xᵀPx + qᵀx s.t. l ≤ Ax ≤ u, with A in the
    fixed sparsity pattern of a :class:`QPStructure`.

    Why not ADMM here: the optimum has a handful of active rows among thousands, and many inactive
    rows lie within millimetres of their bounds (a bus side running along a wall); OSQP spends
    thousands of iterations sorting them out, whatever ρ. A dual method starts from the minimiser
    subject only to the equalities (rows with l = u: dynamics, start) and adds the most violated
    constraint at a time, dropping any whose multiplier would turn negative, so its work grows with
    the number of active constraints, not with the conditioning. Exact to rounding: the answer is the
    equality-constrained optimum on the final active set.

    Linear algebra: K₀ = [[P, Eᵀ], [E, 0]] (E: the equality rows) is factorised once per solve (sparse
    LU); with the active rows G_W (signed so that each reads gᵀx ≤ h) the Schur complement
    S = G_W H G_Wᵀ (H = x-block of K₀⁻¹) is small and dense, its Cholesky factor grown by one row per
    added constraint. One step costs one sparse solve with K₀ plus O((n + m)·1 + n·|W|).
    """

    def __init__(self, P: sp.csc_matrix, pattern: sp.csc_matrix, tolerance: float = 1e-9) -> None:
        """P: upper-triangular cost matrix (n×n, CSC); pattern: a CSC matrix (m×n) with A's sparsity
        pattern, canonical (sorted, no duplicates; e.g. :meth:`QPStructure.matrix`); tolerance: on
        a row's violation divided by the row's Euclidean norm. A variable without cost that no
        equality row involves (σ when w_overhang = 0) gets a cost 10⁻⁸·max(diag P)·x², which makes
        its value unique (the smallest feasible) and leaves the others alone."""
        self.m, self.n = pattern.shape
        Pc = P.tocoo()
        if np.any(Pc.row > Pc.col):
            raise ValueError("P must be upper-triangular")
        off = Pc.row != Pc.col  # mirror the strictly upper entries
        self.P_full = sp.csc_matrix(
            (
                np.concatenate([Pc.data, Pc.data[off]]),
                (np.concatenate([Pc.row, Pc.col[off]]), np.concatenate([Pc.col, Pc.row[off]])),
            ),
            shape=P.shape,
        )
        self.P_full.eliminate_zeros()
        diag = self.P_full.diagonal()
        self._costless = diag <= 0.0
        self._reg = 1e-8 * max(float(diag.max(initial=0.0)), 1.0)
        self.tolerance = tolerance
        self._indices = np.asarray(pattern.indices, dtype=np.intp)
        self._indptr = np.asarray(pattern.indptr, dtype=np.intp)
        self._cols = np.repeat(np.arange(self.n), np.diff(self._indptr))
        # the permutation from CSC data to CSR data (fixed with the pattern): by row, then column
        self._csr_perm, csr_indptr, _ = csc_order(self._cols, self._indices, self.m)
        # A by rows, its data replaced by each solve (one matrix, not one per solve)
        self._R = sp.csr_matrix(
            (np.zeros(len(self._indices)), self._cols[self._csr_perm], csr_indptr), shape=pattern.shape
        )
        self._rows: dict[bytes, _Rows] = {}
        self._kkt: dict[bytes, _KKTPattern] = {}
        self._shortcut = _Shortcut()
        #: the last interior-point prediction (:meth:`_predicted`), None if there was none or it failed
        self.interior: InteriorResult | None = None

    def _kkt_pattern(self, eq: NDArray[np.bool_]) -> _KKTPattern:
        """K₀'s patterns for this set of equality rows (cached): see :class:`_KKTPattern`."""
        key = eq.tobytes()
        if key not in self._kkt:
            eq_rows = np.flatnonzero(eq)
            sel = np.flatnonzero(eq[self._indices])
            er = self.n + np.searchsorted(eq_rows, self._indices[sel])
            ec = self._cols[sel]
            in_eq = np.zeros(self.n, bool)
            in_eq[ec] = True
            reg = np.flatnonzero(self._costless & ~in_eq)
            Pc = self.P_full.tocoo()  # keeps P_full's data order
            nnz_p, ne, nk = self.P_full.nnz, len(sel), self.n + len(eq_rows)
            src = np.concatenate(
                [
                    np.arange(nnz_p),
                    nnz_p + np.arange(ne),
                    nnz_p + np.arange(ne),
                    np.full(len(reg), nnz_p + ne),
                ]
            )
            rows = np.concatenate([Pc.row, er, ec, reg])
            cols = np.concatenate([Pc.col, ec, er, reg])
            K, at = _csc_pattern(rows, cols, nk)
            # the upper triangle, with −δ on the multipliers' diagonal (source nnz_p + ne + 1)
            upper = rows <= cols
            mult = np.arange(self.n, nk)
            K_up, at_up = _csc_pattern(
                np.concatenate([rows[upper], mult]), np.concatenate([cols[upper], mult]), nk
            )
            src_up = np.concatenate([src[upper], np.full(len(mult), nnz_p + ne + 1)])
            # the variables with no entry off K₀'s diagonal, and the first of the trailing run of them
            alone = np.bincount(cols[rows != cols], minlength=nk)[: self.n] == 0
            tied = np.flatnonzero(~alone)
            self._kkt[key] = _KKTPattern(
                eq_rows,
                sel,
                K,
                src[at],
                K_up,
                src_up[at_up],
                [],
                int(tied[-1]) + 1 if len(tied) else 0,
            )
        return self._kkt[key]

    def _rows_of(self, key: bytes, code: NDArray[np.uint8]) -> _Rows:
        """The :class:`_Rows` of the bound pattern ``code`` (:func:`~busplan.qp.dual_steps.bound_kinds`;
        cached, the last :data:`PATTERNS`)."""
        eq = code == 1
        R = self._R
        crow, n_up, g_indptr, g_row, src, index = one_sided_pattern(code, R.indptr)
        rows = _Rows(
            kkt=self._kkt_pattern(eq),
            up=crow[:n_up],
            lo=crow[n_up:],
            crow=crow,
            csgn=np.concatenate([np.ones(n_up), -np.ones(len(crow) - n_up)]),
            src=src,
            g_row=g_row,
            Gs=sp.csr_matrix((np.zeros(len(src)), R.indices[src], g_indptr), shape=(len(crow), self.n)),
            position=index,
        )
        while len(self._rows) >= PATTERNS:
            del self._rows[next(iter(self._rows))]
        self._rows[key] = rows
        return rows

    def solve(
        self,
        data: FloatArray,
        lower: FloatArray,
        upper: FloatArray,
        q: FloatArray | None = None,
        *,
        prefer: tuple[IntArray, IntArray] | None = None,
        max_iter: int = 4000,
        deadline: float = INF,
        tolerance: float | None = None,
    ) -> ActiveSetResult:
        """Solve for A with CSC data ``data`` (in the pattern's order) and bounds l, u.

        prefer: (rows, sides) of a previous active set. First, up to :data:`FAST_ROUNDS` times, the
        QP is solved with exactly those rows held as equalities (:func:`_equality_optimum`, one
        factorisation each), correcting the set by the signs of the multipliers and the violated
        rows; a solution that meets every optimality condition is returned as it is (0 steps).
        Otherwise the preferred rows start the dual method as active rows (dropping, in rounds, those
        whose multipliers come out negative), a valid start of the method, so the answer stays
        exact; its steps then only fix what changed.
        tolerance: on a row's violation / ‖row‖ for this solve (default: the instance's).

        Steps: this solve's rows and K₀ (:meth:`_problem`), the preferred set's tries
        (:meth:`_try_preferred`), K₀'s factorisation (:func:`_factorise`), the dual method
        (:meth:`_dual_method`)."""
        qp = self._problem(data, lower, upper, q, tolerance)
        # the working set is made before the factorisation, as the unsplit solve made it: the heap layout
        # this gives the compiled steps' arrays measured 5-10 % faster steps in benchmarks/bench_plan.py
        W = _ActiveSet(qp.K.shape[0], COLD_CAP)
        js = _preferred(prefer, qp.rows.position) if prefer is not None else np.zeros(0, np.intp)
        x = np.zeros(self.n)
        if len(js):
            # js itself, not the tries' corrections (they may wander), is the better start of the dual method
            proved, x = self._try_preferred(qp, js)
            if proved is not None:
                return proved
        if self.n >= INTERIOR_FROM:
            # a long QP: the dual method's steps cost O(n·|W|) each, so first the interior-point method's
            # prediction, proved (or corrected) by the same tries
            predicted = self._predicted(qp, deadline)
            if len(predicted):
                proved, x_pred = self._try_preferred(qp, predicted)
                if proved is not None:
                    return proved
                if not len(js):
                    js, x = predicted, x_pred
        if qp.K.shape[0] * len(js) * 8 > WARM_BYTES:  # a warm start this large would not fit:
            js = np.zeros(0, np.intp)  # the dual method from the empty set
        factored = _factorise(qp)
        if factored is None:
            return qp.result(QPStatus.NUMERICAL_FAILURE, x)
        factors, base = factored
        return self._dual_method(qp, W, js, factors, base, max_iter, deadline)

    def _problem(
        self,
        data: FloatArray,
        lower: FloatArray,
        upper: FloatArray,
        q: FloatArray | None,
        tolerance: float | None,
    ) -> _Problem:
        """One solve's QP in the solver's own terms (:class:`_Problem`): the bound pattern's rows
        (:meth:`_rows_of`, cached), K₀'s values put into its kept pattern, A's rows (``self._R``) and
        the normalised one-sided rows (``rows.Gs``) with this solve's data, norms and bounds."""
        n, m = self.n, self.m
        qv = np.zeros(n) if q is None else np.asarray(q, dtype=float)
        data, lower, upper = (np.ascontiguousarray(v, dtype=np.float64) for v in (data, lower, upper))
        kinds = np.empty(m, dtype=np.uint8)
        bound_kinds(lower, upper, kinds)
        key = kinds.tobytes()
        rows = self._rows.get(key)
        if rows is None:
            rows = self._rows_of(key, kinds)
        kkt, crow = rows.kkt, rows.crow
        values = np.concatenate([self.P_full.data, data[kkt.sel], [self._reg, -REGULARISATION]])
        K = kkt.full
        K.data = values[kkt.gather]
        # one-sided constraints g_jᵀx ≤ h_j: the upper bounds (g = a_i), then the lower ones (g = −a_i),
        # and the normalised rows g_j/‖g_j‖ as one CSR matrix: violations and their changes in one product
        R, Gs = self._R, rows.Gs
        R.data, Gs.data = np.empty(len(data)), np.empty(len(rows.src))
        gnorm, h, h_norm = np.empty(len(crow)), np.empty(len(crow)), np.empty(len(crow))
        one_sided_rows(
            data, self._csr_perm, R.indptr, crow, rows.csgn, len(rows.up), lower, upper, rows.src,
            rows.g_row, R.data, gnorm, h, h_norm, Gs.data,
        )  # fmt: skip
        tol = self.tolerance if tolerance is None else tolerance
        b_eq = 0.5 * (lower[kkt.eq_rows] + upper[kkt.eq_rows])
        return _Problem(n, m, key, rows, values, K, R, qv, b_eq, gnorm, h, h_norm, tol, [])

    def _predicted(self, qp: _Problem, deadline: float) -> IntArray:
        """The active rows the interior-point method predicts for this QP
        (:func:`~busplan.qp.interior.predict_active_set`; none if the method fails)."""
        n = qp.n
        K = qp.K
        P_up = sp.triu(K[:n, :n]).tocsc()
        E = K[n:, :n].tocsr()
        out = predict_active_set(P_up, qp.qv, E, qp.b_eq, qp.rows.Gs, qp.h_norm, deadline=deadline)
        self.interior = out
        return np.zeros(0, np.intp) if out is None else out.active

    def _try_preferred(self, qp: _Problem, js: IntArray) -> tuple[ActiveSetResult | None, FloatArray]:
        """The primal-dual active-set shortcut: up to :data:`FAST_ROUNDS` times, the QP with the rows
        js held as equalities (:func:`_equality_optimum`), then js corrected (:func:`_corrected`).
        Returns (the "solved" result, 0 steps, once a try meets every optimality condition, else
        None; the last try's x, zeros if none succeeded).

        The corrections are those of the primal-dual active-set method (every row with λ < 0
        dropped, every violated one added), which can cycle or hold dependent rows: once a
        correction is no smaller than the one before (from try :data:`SINGLE_FROM` on), and when a
        try's system is singular (the tries then go back to the last one that was not), one change
        per try (the most negative λ dropped, else the most violated row added).

        The first try evaluates every row; a later one only those that the first try's slacks and
        x's move since then do not prove satisfied (:func:`~busplan.qp.dual_steps.violated_rows`:
        the same rows are found violated)."""
        kkt, Gs = qp.rows.kkt, qp.rows.Gs
        K_up = kkt.upper
        K_up.data = qp.values[kkt.gather_upper]
        x = np.zeros(qp.n)
        ref: tuple[FloatArray, FloatArray] | None = None  # the first try's x and slacks
        held = np.zeros(len(qp.h), bool)
        last: _Try | None = None  # the last try whose system was not singular
        single = False
        for k in range(FAST_ROUNDS):
            sol = _equality_optimum(
                self._shortcut, kkt.eq_rows.tobytes(), K_up, qp.R, qp.rows.crow[js], qp.rows.csgn[js],
                qp.h[js], qp.qv, qp.b_eq, None if last is None else qp.rows.crow[last.violated],
            )  # fmt: skip
            if sol is None:
                if last is None or single:
                    break
                single = True
                js = _corrected(last, single)
                continue
            x, nu, lam = sol
            negative = lam < -1e-10 * max(1.0, float(np.max(np.abs(lam), initial=0.0)))
            held[js] = True
            if ref is None:  # the first try's slacks: every row, and the later tries' reference
                sn = row_slacks(Gs.indptr, Gs.indices, Gs.data, x, qp.h_norm)
                violated = np.flatnonzero((sn > qp.tol) & ~held)
                excess = sn[violated]
                ref = (x, sn)
            else:  # a try moves x little: only the rows near their bounds are evaluated
                shift = float(np.max(np.abs(x - ref[0]), initial=0.0))
                violated, excess = violated_rows(
                    Gs.indptr, Gs.indices, Gs.data, x, qp.h_norm, qp.l1(), ref[1], shift, qp.tol, held
                )
            held[js] = False
            if not negative.any() and not len(violated):
                y = qp.multipliers(nu, js, np.maximum(lam, 0.0))
                return qp.result(QPStatus.SOLVED, x, js, iterations=0, y=y), x
            now = _Try(js, lam, negative, violated, excess)
            single = single or (k >= SINGLE_FROM and last is not None and now.changes >= last.changes)
            js, last = _corrected(now, single), now
        return None, x

    def _dual_method(
        self,
        qp: _Problem,
        W: _ActiveSet,
        js: IntArray,
        factors: LUParts,
        base: FloatArray,
        max_iter: int,
        deadline: float,
    ) -> ActiveSetResult:
        """Goldfarb–Idnani in the empty working set W, started from the preferred rows js
        (:meth:`_warm_start`; none: from the equality-constrained optimum base = K₀⁻¹[−q; b]): up to 3
        rounds of compiled steps until no row is violated by more than tol (:meth:`_Steps.run`), each
        followed by the optimum on W recomputed from scratch (:meth:`_Problem.refit`,
        :meth:`_Problem.primal`: no drift), accepted once no row is violated by more than 100·tol;
        "numerical failure" if 3 rounds do not get there, the answer is not finite or it misses an
        equality row by more than 100·tol (per unit row norm). K₀'s factors: ``factors``
        (:func:`_factorise`)."""
        active = np.zeros(len(qp.h), bool)
        if len(js):
            self._warm_start(W, js, qp, factors, base)
            active[W.idx] = True
        full, x, sn = qp.primal(W, base, active)
        steps = _Steps(factors, W, qp)
        for _round in range(3):
            stop = steps.run(qp, W, active, sn, max_iter, deadline)
            if stop is not None:
                return qp.result(stop[0], x, W.idx, steps.iterations, stop[1])
            qp.refit(W, base)
            full, x, sn = qp.primal(W, base, active)
            if np.max(sn, initial=-INF) <= 100 * qp.tol:
                break
        else:
            return qp.result(QPStatus.NUMERICAL_FAILURE, x, W.idx, steps.iterations)
        if not np.all(np.isfinite(full)):
            return qp.result(QPStatus.NUMERICAL_FAILURE, x, W.idx, steps.iterations)
        # x = x₀ − H_W λ holds the equality rows only as far as λ is moderate: multipliers blown up by
        # a nearly dependent working set (a QP infeasible by a margin near rounding) carry the
        # columns' rounding into them
        eq_rows = qp.rows.kkt.eq_rows
        if not equality_residual(qp.R.indptr, qp.R.indices, qp.R.data, eq_rows, x, qp.b_eq) <= 100 * qp.tol:
            return qp.result(QPStatus.NUMERICAL_FAILURE, x, W.idx, steps.iterations)
        y = qp.multipliers(full[qp.n :], W.idx, W.lam[: len(W)])
        return qp.result(QPStatus.SOLVED, x, W.idx, steps.iterations, y)

    @staticmethod
    def _warm_start(W: _ActiveSet, js: IntArray, qp: _Problem, factors: LUParts, base: FloatArray) -> None:
        """Make the preferred constraints active with their equality-constrained multipliers; drop
        those with λ < 0 in rounds. Rows dependent on the others are left out (:func:`_independent`);
        W stays empty if none is left. K₀'s factors: ``factors`` (:func:`_lu_parts`)."""
        nk, k = len(base), len(js)
        R, rows = qp.R, qp.rows.crow[js]
        first = R.indptr[rows].astype(np.intp)
        counts = R.indptr[rows + 1] - first
        starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.intp)
        at = np.repeat(first - starts[:-1], counts) + np.arange(starts[-1])
        cols_all = R.indices[at].astype(np.intp)
        vals_all = R.data[at] * np.repeat(qp.rows.csgn[js], counts)
        GJ = sp.csr_matrix((vals_all, cols_all, starts), shape=(k, nk))
        # the columns K₀⁻¹[g_j; 0], solved straight into the working set's array (one nk × cap array)
        Hw = np.empty((nk, max(64, k + max(32, k // 4))), order="F")  # room for the dual steps to add
        f = factors
        solve_columns(
            f.Lp, f.Li, f.Lx, f.Ld, f.Up, f.Ui, f.Ux, f.Ud, f.perm_r, f.perm_c, starts, cols_all, vals_all, Hw
        )  # fmt: skip
        S = np.asarray(GJ @ Hw[:, :k])  # G_J H G_Jᵀ
        S = 0.5 * (S + S.T)
        keep, L = _independent(S)
        if not len(keep):
            return
        gather_columns(Hw, keep)
        W.adopt(js[keep], Hw, S[np.ix_(keep, keep)], L)
        gx = np.bincount(np.repeat(np.arange(k), counts), weights=vals_all * base[cols_all], minlength=k)
        while len(W):
            lam = W.solve_s(gx[keep] - qp.h[js[keep]])
            if np.all(lam >= 0.0) and np.all(np.isfinite(lam)):
                W.lam[: len(W)] = lam
                return
            bad = [int(k) for k in np.flatnonzero(~(lam >= 0.0))]
            keep = np.delete(keep, bad)
            if not W.drop(bad):
                break
        W.w = 0


#: Rows the compiled loop adds between two looks at the clock (so a deadline is seen within a few
#: steps).
STEPS_PER_CALL = 16


def _lu_parts(lu: spla.SuperLU, inverse: IntArray | None = None) -> LUParts:
    """SuperLU's factors Pr K Pc = L U split as :func:`busplan.qp.dual_steps.lu_solve` reads them;
    with ``inverse`` (the inverse of ``order``) those of K' = K[order][:, order], read as factors
    of K: Kx = b is K'x' = b' with x' = x[order], b' = b[order], so both permutations are taken
    through ``inverse``."""
    L, U = lu.L, lu.U
    Lp, Li, Lx, Ld = split_triangle(L.indptr, L.indices, L.data, True)
    Up, Ui, Ux, Ud = split_triangle(U.indptr, U.indices, U.data, False)
    perm_r, perm_c = lu.perm_r, lu.perm_c
    Ld, Ud = 1.0 / Ld, 1.0 / Ud
    if inverse is not None:
        perm_r, perm_c = perm_r[inverse], perm_c[inverse]
    return LUParts(Lp, Li, Lx, Ld, Up, Ui, Ux, Ud, perm_r, perm_c)


#: A preferred row whose part of S = G H Gᵀ outside the span of the rows before it is below this
#: fraction of its own diagonal is (numerically) dependent on them and left out of a warm start.
DEPENDENCE = 1e-10


def _independent(S: FloatArray) -> tuple[IntArray, FloatArray]:
    """A maximal well-conditioned subset of rows for a warm start, and its Cholesky factor.

    S: G_J H G_Jᵀ (k×k, symmetric positive semidefinite). Dependent rows occur where a preferred
    bound restates an equality (a held curvature at its limit) or another preferred row. Pivoted
    Cholesky (LAPACK dpstrf) of the unit-diagonal D^(-1/2) S D^(-1/2) stops at the first pivot
    below :data:`DEPENDENCE`, which picks the subset in one O(k³) factorisation (instead of adding
    the rows one at a time with a rank test each). Returns (positions into S in pivot order,
    lower-triangular L with L Lᵀ = S[keep][:, keep])."""
    d = np.diag(S).copy()
    ok = np.flatnonzero(d > 0.0)
    if not len(ok):
        return ok, np.zeros((0, 0))
    r = np.sqrt(d[ok])
    unit = S[np.ix_(ok, ok)] / np.outer(r, r)
    c, piv, rank, info = sla.lapack.dpstrf(unit, tol=DEPENDENCE, lower=1)
    if info < 0:
        return ok[:0], np.zeros((0, 0))
    sel = np.asarray(piv[:rank], dtype=np.intp) - 1
    L = r[sel, None] * np.tril(c[:rank, :rank])
    return ok[sel], L


def _preferred(prefer: tuple[IntArray, IntArray], index: IntArray) -> IntArray:
    """Positions among the one-sided constraints of the preferred (row, side) pairs that exist as
    inequalities here (sorted, unique); ``index`` (2, m): the position of each row's upper bound
    (row 0) and lower bound (row 1), −1 where it has none."""
    m = index.shape[1]
    rows, sides = np.asarray(prefer[0], dtype=np.intp), np.asarray(prefer[1])
    ok = (rows >= 0) & (rows < m)
    js = index[(sides[ok] < 0).astype(np.intp), rows[ok]]
    return np.unique(js[js >= 0])


class _Try(NamedTuple):
    """One try of the KKT shortcut (:meth:`DualActiveSet._try_preferred`): the rows held (positions
    among the one-sided rows), their multipliers λ and which are negative, the violated rows and
    their slacks (normalised units)."""

    held: IntArray
    lam: FloatArray
    negative: NDArray[np.bool_]
    violated: IntArray
    excess: FloatArray

    @property
    def changes(self) -> int:
        """How many rows the full correction would change."""
        return int(self.negative.sum()) + len(self.violated)


def _corrected(t: _Try, single: bool) -> IntArray:
    """The rows the next try holds (sorted): the rows with λ < 0 dropped and the violated ones added,
    or with ``single`` one change only, the most negative λ dropped, else the most violated row
    added."""
    if not single:
        return np.union1d(t.held[~t.negative], t.violated)
    if t.negative.any():
        return np.delete(t.held, int(np.argmin(t.lam)))
    return np.union1d(t.held, t.violated[int(np.argmax(t.excess))])


#: A kept pattern of the shortcut (:class:`_Shortcut`) serves a try holding k rows while it has at
#: most ROOM_FACTOR·k + ROOM_ROWS rows.
ROOM_FACTOR, ROOM_ROWS = 4, 256
#: Regularisation δ of the multipliers' diagonal block in :func:`_equality_optimum`'s LDLᵀ
#: factorisation (QP units). With −δ there the KKT matrix is quasi-definite (P is positive
#: definite), so QDLDL factorises it without pivoting whatever the equality or preferred rows
#: (dependent ones included); iterative refinement against δ = 0 then removes δ's effect.
REGULARISATION = 1e-12
#: Steps of iterative refinement allowed (QDLDL does not pivot: on an ill-conditioned KKT matrix
#: its first solve can be off by 1e-3 of the right-hand side; each step gains 3-5 digits).
REFINEMENTS = 4
#: Tries of the preferred active set (each corrected by the last one's signs and violations) before
#: the dual method takes over, started from the preferred set itself.
FAST_ROUNDS = 16
#: The try (counted from 0) from which a correction of the shortcut no smaller than the one before
#: makes the later tries change one row each (:meth:`DualActiveSet._try_preferred`).
SINGLE_FROM = 4


class _Banded(NamedTuple):
    """K₀ in the reverse Cuthill–McKee order of its pattern, the matrix SuperLU factorises
    (:func:`_factorise`): K' = K₀[order][:, order] (``permuted``, its data replaced by each
    factorisation), the gather of its values and the order's ``inverse``."""

    order: IntArray
    inverse: IntArray
    permuted: sp.csc_matrix
    gather: IntArray


def _banded(kkt: _KKTPattern) -> _Banded:
    """K₀'s banded order for this pattern (made once, kept in ``kkt.banded``)."""
    if not kkt.banded:
        K = kkt.full
        # K₀'s pattern is symmetric: its CSC arrays are also its CSR arrays
        by_row = sp.csr_matrix((K.data, K.indices, K.indptr), shape=K.shape)
        order = np.asarray(reverse_cuthill_mckee(by_row, symmetric_mode=True), dtype=np.intp)
        inverse = np.empty_like(order)
        inverse[order] = np.arange(len(order))
        col = np.repeat(np.arange(K.shape[1]), np.diff(K.indptr))
        K_perm, at = _csc_pattern(inverse[K.indices], inverse[col], K.shape[0])
        kkt.banded.append(_Banded(order, inverse, K_perm, kkt.gather[at]))
    return kkt.banded[0]


def _csc_pattern(rows: IntArray, cols: IntArray, size: int) -> tuple[sp.csc_matrix, IntArray]:
    """The canonical CSC matrix (size × size, zero data) of the distinct entries (rows, cols), and
    for each of its entries the position of that entry in the given lists. Raises ValueError if an
    entry is given twice."""
    rows = np.ascontiguousarray(rows, np.intp)
    at, indptr, distinct = csc_order(rows, np.ascontiguousarray(cols, np.intp), size)
    if not distinct:
        raise ValueError("the QP pattern has duplicate entries")
    indices = rows[at]
    return sp.csc_matrix((np.zeros(len(at)), indices, indptr), shape=(size, size)), at


class _KKTPattern(NamedTuple):
    """K₀ = [[P, Eᵀ], [E, 0]] for one set of equality rows E: the rows, their entries in A's CSC
    data (sel), K₀'s full pattern and the upper triangle with −δ on the multipliers' diagonal (the
    matrix QDLDL factorises), each with the gather from the values [P data, A data of the equality
    rows, the costless variables' regularisation, −δ], and K₀ in its banded order once a solve has
    needed its LU (:class:`_Banded`; most solves of a warm SQP never do), and ``coupled``: the
    variables from this index on have no entry off K₀'s diagonal (the dual steps' primal direction
    treats them apart, :func:`~busplan.qp.dual_steps._primal_direction`). Each solve puts its values
    into ``full`` and ``upper`` (their data is replaced, the patterns stay)."""

    eq_rows: IntArray
    sel: IntArray
    full: sp.csc_matrix
    gather: IntArray
    upper: sp.csc_matrix
    gather_upper: IntArray
    banded: list[_Banded]  # K₀ in its banded order, made by the first factorisation (:func:`_banded`)
    coupled: int


class _Rows(NamedTuple):
    """What one bound pattern of the rows (which are equalities, which have an upper or a lower
    bound) fixes in :meth:`DualActiveSet.solve`: K₀'s pattern, the one-sided rows (uppers ``up``,
    then lowers ``lo``) with their rows of A and signs, the positions in A's CSR data of their
    entries and each entry's one-sided row, the normalised rows' matrix (its data replaced by
    each solve) and each (side, row)'s position (for :func:`_preferred`)."""

    kkt: _KKTPattern
    up: IntArray
    lo: IntArray
    crow: IntArray
    csgn: FloatArray
    src: IntArray
    g_row: IntArray
    Gs: sp.csr_matrix
    position: IntArray


class _Problem(NamedTuple):
    """One solve of :meth:`DualActiveSet.solve` in the solver's terms: n variables, m rows; the
    bound pattern (key, rows: :class:`_Rows`, whose Gs holds this solve's normalised one-sided rows
    g_j/‖g_j‖); K₀'s source values (values) and K₀ itself (K, CSC); A by rows (R, CSR); the linear
    cost qv, the equality rows' right-hand side b_eq; for each one-sided row g_jᵀx ≤ h_j its norm
    ‖g_j‖ (gnorm), h_j and h_j/‖g_j‖ (h_norm); the tolerance on violation/‖g‖ (tol); the normalised
    rows' ‖g_j‖₁, once asked for (:meth:`l1`)."""

    n: int
    m: int
    key: bytes
    rows: _Rows
    values: FloatArray
    K: sp.csc_matrix
    R: sp.csr_matrix
    qv: FloatArray
    b_eq: FloatArray
    gnorm: FloatArray
    h: FloatArray
    h_norm: FloatArray
    tol: float
    l1_kept: list[FloatArray]

    def l1(self) -> FloatArray:
        """‖g_j‖₁ of each normalised one-sided row (:func:`~busplan.qp.dual_steps.row_l1`), computed
        at the first call of this solve: the shortcut's later tries and the dual steps share it."""
        if not self.l1_kept:
            Gs = self.rows.Gs
            self.l1_kept.append(row_l1(Gs.indptr, Gs.data))
        return self.l1_kept[0]

    def result(
        self,
        status: QPStatus,
        x: FloatArray,
        wa: IntArray | None = None,
        iterations: int = 0,
        y: FloatArray | None = None,
    ) -> ActiveSetResult:
        """The :class:`ActiveSetResult` with the active one-sided rows wa (default none) as (row, side)
        and y (default zeros)."""
        wa = np.zeros(0, np.intp) if wa is None else wa
        y_out = np.zeros(self.m) if y is None else y
        crow, csgn = self.rows.crow, self.rows.csgn
        return ActiveSetResult(status, x, y_out, iterations, crow[wa], csgn[wa].astype(np.intp))

    def multipliers(self, nu: FloatArray, wa: IntArray, lam: FloatArray) -> FloatArray:
        """The rows' multipliers y (length m): ν on the equality rows, ±λ_j added on the row of each
        active one-sided row wa[j] (+ for an upper bound, − for a lower one)."""
        y = np.zeros(self.m)
        y[self.rows.kkt.eq_rows] = nu
        np.add.at(y, self.rows.crow[wa], self.rows.csgn[wa] * lam)
        return y

    def primal(
        self, W: _ActiveSet, base: FloatArray, active: NDArray[np.bool_]
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(full, x, sn) for W's multipliers λ: full = base − Hw λ = K₀⁻¹[−q − G_Wᵀλ; b] (x, then the
        equality multipliers), x = full[:n] (a copy), and each one-sided row's violation
        sn_j = (g_jᵀx − h_j)/‖g_j‖ (> 0: violated; 0 on the ``active`` rows)."""
        w = len(W)
        full = base - W.Hw[:, :w] @ W.lam[:w]
        x = full[: self.n].copy()
        Gs = self.rows.Gs
        sn = row_slacks(Gs.indptr, Gs.indices, Gs.data, x, self.h_norm)
        sn[active] = 0.0
        return full, x, sn

    def refit(self, W: _ActiveSet, base: FloatArray) -> None:
        """W's multipliers from scratch, λ = S⁻¹(G_W base[:n] − h_W): those that make every active
        row hold with equality at x = (base − Hw λ)[:n] (no drift from the steps' updates)."""
        w = len(W)
        wa = W.idx
        crow, csgn = self.rows.crow, self.rows.csgn
        if w:
            W.lam[:w] = W.solve_s(csgn[wa] * (self.R @ base[: self.n])[crow[wa]] - self.h[wa])

    def farkas_ray(self, W: _ActiveSet, hp: FloatArray, vv: FloatArray, p: int) -> FloatArray:
        """The certificate of infeasibility when the dual step adding row p is unbounded: the dual ray
        λ_p = 1, λ_W = −vv (≥ 0), with the equality multipliers' rate, leaves x unchanged and raises
        the dual objective without bound, so g_p and the working set cannot hold together; returned
        as row multipliers (length m, as y)."""
        n, w, wa = self.n, len(W), W.idx
        crow, csgn = self.rows.crow, self.rows.csgn
        ray = np.zeros(self.m)
        ray[self.rows.kkt.eq_rows] = W.Hw[n:, :w] @ vv[:w] - hp[n:]
        np.add.at(ray, crow[wa], csgn[wa] * -vv[:w])
        ray[crow[p]] += csgn[p]
        return ray


class _Steps:
    """The compiled dual steps of one solve (:func:`~busplan.qp.dual_steps.dual_steps`) and what
    persists between their calls: K₀'s LU factors as :func:`~busplan.qp.dual_steps.lu_solve` reads
    them, info = [|W|, steps so far, row added last], the work arrays hp (K₀'s size) and vv (W's
    capacity; hp and vv hold the Farkas ray's parts after an infeasible step) and the rows' ‖g_j‖₁."""

    def __init__(self, factors: LUParts, W: _ActiveSet, qp: _Problem) -> None:
        self.factors = factors
        self.info = np.array([len(W), 0, -1], dtype=np.intp)
        self.hp = np.empty(qp.K.shape[0])
        self.vv = np.empty(W.cap)
        self.l1 = qp.l1()

    @property
    def iterations(self) -> int:
        """Steps taken so far (each adds or drops one constraint)."""
        return int(self.info[1])

    def run(
        self,
        qp: _Problem,
        W: _ActiveSet,
        active: NDArray[np.bool_],
        sn: FloatArray,
        max_iter: int,
        deadline: float,
    ) -> tuple[QPStatus, FloatArray | None] | None:
        """Steps, :data:`STEPS_PER_CALL` rows at a time with a look at the clock in between, until no
        row is violated by more than tol (returns None; W, active and sn current) or the method
        stops: (status, y) for "run time limit reached", "maximum iterations reached", "numerical
        failure" (y None) or "primal infeasible" (y the Farkas ray: :meth:`_Problem.farkas_ray`).
        W's arrays grow when full."""
        Gs, f, info = qp.rows.Gs, self.factors, self.info
        while True:
            if time.perf_counter() > deadline:
                return QPStatus.TIME_LIMIT, None
            code = dual_steps(
                f.Lp, f.Li, f.Lx, f.Ld, f.Up, f.Ui, f.Ux, f.Ud, f.perm_r, f.perm_c,
                Gs.indptr, Gs.indices, Gs.data, qp.gnorm, sn, active,
                W.Hw, W.S, W.L, W.lam, W.ids, info, qp.n, qp.tol, max_iter, STEPS_PER_CALL, self.hp,
                self.vv, self.l1, qp.rows.kkt.coupled,
            )  # fmt: skip
            W.w = int(info[0])
            if code == DONE:
                return None
            if code == FULL:
                W.grow()
                self.vv = np.empty(W.cap)
            elif code == MAX_ITER:
                return QPStatus.MAX_ITERATIONS, None
            elif code == FAILURE:
                return QPStatus.NUMERICAL_FAILURE, None
            elif code == INFEASIBLE:
                return QPStatus.PRIMAL_INFEASIBLE, qp.farkas_ray(W, self.hp, self.vv, int(info[2]))


def _factorise(qp: _Problem) -> tuple[LUParts, FloatArray] | None:
    """K₀'s sparse LU in the reverse Cuthill–McKee order of its pattern (:func:`_banded`; SuperLU with
    partial pivoting: Pr K' Pc = L U for K' = K₀[order][:, order], in which the stations' variables and
    multipliers form a narrow band), as :func:`busplan.qp.dual_steps.lu_solve` reads it for K₀
    itself, and the equality-constrained optimum base = K₀⁻¹[−q; b] (x, then the equality
    multipliers); None if K₀ is singular (dependent equality rows) or base is not finite (P singular
    on the equalities' null space, e.g. a zero weight)."""
    band = _banded(qp.rows.kkt)
    K = band.permuted
    K.data = qp.values[band.gather]
    try:
        lu = spla.splu(K, permc_spec="NATURAL")
    except RuntimeError:
        return None
    rhs = np.concatenate([-qp.qv, qp.b_eq])
    base = np.empty_like(rhs)
    base[band.order] = lu.solve(rhs[band.order])
    if not np.all(np.isfinite(base)):
        return None
    return _lu_parts(lu, band.inverse), base


#: Variables from which a solve without preferred rows, or whose preferred rows were not proved,
#: tries the interior-point method's predicted active set (:mod:`busplan.qp.interior`) before the
#: dual method.
INTERIOR_FROM = 3000

#: Largest working-set columns (bytes: K₀'s size × preferred rows × 8) a warm start of the dual
#: method may allocate; a larger preferred set (a long QP's) is not used as its start.
WARM_BYTES = 256 * 2**20

#: Room for active rows a solve starts with (doubled when full, which copies the columns): enough
#: for the first QP of a cold 100 m plan.
COLD_CAP = 128

#: Bound patterns kept per :class:`DualActiveSet` (an SQP uses one or two; a replan's held prefix
#: of curvatures changes its equality rows).
PATTERNS = 8


class _Shortcut:
    """The KKT matrix of :func:`_equality_optimum` in a pattern kept across tries, SQP iterations
    and replans, so that QDLDL's symbolic analysis (AMD ordering, elimination tree: most of a
    factorisation's work) is done once per pattern and each try only refactorises numerically.

    The pattern holds K₀ (identified by ``key``: its equality rows) and a set U of rows of A, a
    superset of the rows J held in every try so far: a row of U outside J gets zero couplings and
    −1 on its diagonal, so its multiplier is exactly 0 and the system is exactly that of J. U is a
    set of rows of A, not of one bound pattern's one-sided rows, so it survives a change of bounds
    that leaves K₀ as it was (a trust region that becomes finite, a corridor cell that closes). U
    grows when a try brings a row outside it, taking with it the rows the caller names as likely
    next (the last try's violated rows), and starts again from J (and those rows) when it would
    exceed ROOM_FACTOR·|J| + ROOM_ROWS rows (a long run of replans). Rows held as −1 cost a
    refactorisation little; a new analysis costs several refactorisations."""

    def __init__(self) -> None:
        self.key = b""
        self.rows = np.zeros(0, np.intp)  # U, rows of A, sorted
        self.solver: qdldl.Solver | None = None
        self._member = np.zeros(0, bool)  # which rows of A are in U
        self._up = sp.csc_matrix((0, 0))  # the augmented matrix in U's pattern (data replaced per try)

    def matrix(
        self,
        key: bytes,
        K_up: sp.csc_matrix,
        R: sp.csr_matrix,
        rows: IntArray,
        sign: FloatArray,
        extra: IntArray,
    ) -> tuple[sp.csc_matrix, NDArray[np.bool_], bool]:
        """(the augmented upper triangle with the rows ``rows`` of A (sorted, distinct) held as
        equalities, each times its ``sign``; which rows of U they are; whether the pattern is the one
        factorised before). A new pattern also takes the rows ``extra`` of A (rows a later try may
        hold), room permitting."""
        room = ROOM_FACTOR * len(rows) + ROOM_ROWS
        known = key == self.key and self.solver is not None and len(self._member) == R.shape[0]
        same = known and bool(self._member[rows].all()) and len(self.rows) <= room
        if not same:
            union = np.union1d(np.union1d(self.rows, rows) if known else rows, extra)
            if len(union) > room:
                union = np.union1d(rows, extra)
                if len(union) > room:
                    union = rows.copy()
            self.key, self.rows, self.solver = key, union, None
            self._member = np.zeros(R.shape[0], bool)
            self._member[union] = True
            self._layout(K_up, R)
        enabled = np.zeros(len(self.rows), bool)
        signed = np.zeros(len(self.rows))
        at = np.searchsorted(self.rows, rows)
        enabled[at] = True
        signed[at] = sign
        data = np.empty(self._nnz)
        data[: K_up.nnz] = K_up.data
        data[self._g_slots] = R.data[self._pos] * signed[self._row]
        data[self._d_slots] = np.where(enabled, -REGULARISATION, -1.0)
        self._up.data = data
        return self._up, enabled, same

    def _layout(self, K_up: sp.csc_matrix, R: sp.csr_matrix) -> None:
        nk, rows = K_up.shape[0], self.rows
        k = len(rows)
        counts = np.diff(R.indptr)[rows]
        g_indptr = np.concatenate([[0], np.cumsum(counts)])
        self._pos = np.repeat(R.indptr[rows] - g_indptr[:-1], counts) + np.arange(g_indptr[-1])
        self._row = np.repeat(np.arange(k), counts)
        # column nk + i: row i's entries of A, then its diagonal
        col_start = K_up.nnz + g_indptr[:-1] + np.arange(k)
        self._g_slots = np.repeat(col_start - g_indptr[:-1], counts) + np.arange(g_indptr[-1])
        self._d_slots = col_start + counts
        self._nnz = K_up.nnz + g_indptr[-1] + k
        self._indices = np.empty(self._nnz, dtype=np.intp)
        self._indices[: K_up.nnz] = K_up.indices
        self._indices[self._g_slots] = R.indices[self._pos]
        self._indices[self._d_slots] = nk + np.arange(k)
        indptr = np.concatenate([K_up.indptr, K_up.nnz + g_indptr[1:] + np.arange(1, k + 1)])
        size = nk + k
        self._up = sp.csc_matrix((np.zeros(self._nnz), self._indices, indptr), shape=(size, size))

    def factor(self, up: sp.csc_matrix, same: bool) -> qdldl.Solver | None:
        """QDLDL's factors of ``up``: a numeric refactorisation when the pattern is the one analysed."""
        try:
            if same and self.solver is not None:
                self.solver.update(up, upper=True)
            else:
                self.solver = qdldl.Solver(up, upper=True)
        except (RuntimeError, ValueError):
            self.solver = None
        return self.solver


def _equality_optimum(
    shortcut: _Shortcut,
    key: bytes,
    K_up: sp.csc_matrix,
    R: sp.csr_matrix,
    rows: IntArray,
    sign: FloatArray,
    h: FloatArray,
    q: FloatArray,
    b_eq: FloatArray,
    extra: IntArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """(x, ν, λ) of min ½xᵀPx + qᵀx s.t. Ex = b, g_jᵀx = h_j for the one-sided rows j of J held as
    equalities (g_j = sign_j·a_(rows_j), a_i the rows of A), in one factorisation of
        [[P, Eᵀ, G_Jᵀ], [E, −δI, 0], [G_J, 0, −δI]] [x; ν; λ] = [−q; b; h_J]   (δ: REGULARISATION),
    refined against δ = 0 to a residual ≤ 1e-11·(1 + ‖rhs‖∞); λ in the order of ``rows``; None if
    it cannot be, or if J names a row of A twice. K_up: K₀'s upper triangle with −δ on the
    multipliers' diagonal; R: A by rows (this solve's data); shortcut, key: the kept pattern and
    K₀'s identity (:class:`_Shortcut`).

    If λ ≥ 0 and x satisfies every other row, (x, ν, λ) meets all optimality conditions of the QP,
    and x is its unique minimiser (P is positive definite): this is how a replan whose active set
    did not change is solved by one factorisation, instead of the dual method's warm start, which
    needs a solve per preferred row."""
    order = np.argsort(rows, kind="stable")
    rows_sorted = rows[order]
    if len(rows_sorted) > 1 and np.any(rows_sorted[1:] == rows_sorted[:-1]):
        return None
    nk = K_up.shape[0]
    n = R.shape[1]
    up, enabled, same = shortcut.matrix(
        key, K_up, R, rows_sorted, sign[order], np.zeros(0, np.intp) if extra is None else extra
    )
    ldl = shortcut.factor(up, same)
    if ldl is None:
        return None
    res = np.empty(up.shape[0])
    # the regularisation put back: the multipliers of E and of J (the other rows' −1 is exact)
    back = np.concatenate([np.full(nk - n, REGULARISATION), np.where(enabled, REGULARISATION, 0.0)])
    h_rows = np.zeros(len(enabled))
    h_rows[enabled] = h[order]
    rhs = np.concatenate([-q, b_eq, h_rows])
    scale = 1.0 + float(np.max(np.abs(rhs), initial=0.0))
    sol = ldl.solve(rhs)
    for _ in range(REFINEMENTS + 1):
        # res = rhs − (the unregularised augmented matrix) sol
        worst = kkt_residual(up.indptr, up.indices, up.data, sol, back, n, rhs, res)
        if not math.isfinite(worst):
            return None
        if worst <= 1e-11 * scale:
            lam = np.empty(len(rows))
            lam[order] = sol[nk:][enabled]
            return sol[:n], sol[n:nk], lam
        sol = sol + ldl.solve(res)
    return None
