"""The dual active-set QP solver against independent truths: the KKT conditions written out here,
OSQP at tight tolerances, and Farkas' lemma for the infeasibility certificate."""

from __future__ import annotations

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from busplan.qp import active_set as active_set_module
from busplan.qp.active_set import DualActiveSet, _banded, _corrected, _factorise, _preferred, _Try
from busplan.qp.dual_steps import lu_solve


def random_qp(
    seed: int, n: int = 30, m: int = 60
) -> tuple[sp.csc_matrix, np.ndarray, sp.csc_matrix, np.ndarray, np.ndarray]:
    """A strictly convex QP with sparse rows, 4 equality rows and two-sided, one-sided and free rows,
    feasible by construction (the bounds bracket A x₀ for a random x₀)."""
    rng = np.random.default_rng(seed)
    M = sp.random(n, n, density=0.1, random_state=rng) + sp.eye(n)
    P = sp.triu((M @ M.T).tocsc(), format="csc")
    q = rng.normal(size=n)
    A = sp.random(m, n, density=0.08, random_state=rng, data_rvs=rng.standard_normal).tocsc()
    A = (A + sp.csc_matrix((rng.normal(size=m), (np.arange(m), rng.integers(0, n, m))), shape=(m, n))).tocsc()
    A.sum_duplicates()
    A.sort_indices()
    ax = A @ rng.normal(size=n)
    lower = ax - rng.uniform(0.0, 0.5, m)
    upper = ax + rng.uniform(0.0, 0.5, m)
    lower[:4] = upper[:4] = ax[:4]  # equalities
    lower[rng.random(m) < 0.2] = -np.inf
    upper[rng.random(m) < 0.2] = np.inf
    return P, q, A, lower, upper


def check_kkt(
    P: sp.csc_matrix,
    q: np.ndarray,
    A: sp.csc_matrix,
    lo: np.ndarray,
    up: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    tol: float = 1e-7,
) -> None:
    Pf = P + sp.triu(P, 1).T
    ax = A @ x
    assert np.all(ax >= lo - tol) and np.all(ax <= up + tol), "primal feasibility"
    assert np.abs(Pf @ x + q + A.T @ y).max() <= tol * (1 + np.abs(q).max()), "stationarity"
    assert np.all(y[ax < up - tol] <= tol) and np.all(y[ax > lo + tol] >= -tol), "complementarity / sign"


@pytest.mark.parametrize("seed", range(6))
def test_the_banded_factorisation_solves_the_kkt_system(seed: int) -> None:
    """K₀'s LU, taken in its reverse Cuthill–McKee order and read back as factors of K₀ itself, solves
    K₀ x = b as NumPy's dense solve does, and base is the equality-constrained optimum K₀⁻¹[−q; b]."""
    P, q, A, lo, up = random_qp(seed)
    D = DualActiveSet(P, A)
    for _ in range(2):  # the second solve reuses the cached pattern and order
        qp = D._problem(A.data.copy(), lo, up, q, None)
        factored = _factorise(qp)
        assert factored is not None
        factors, base = factored
        K = qp.K.toarray()
        assert not np.array_equal(_banded(qp.rows.kkt).order, np.arange(len(K)))  # a real reordering
        np.testing.assert_allclose(base, np.linalg.solve(K, np.concatenate([-q, qp.b_eq])), atol=1e-10)
        b = np.random.default_rng(seed).normal(size=len(K))
        out = np.empty(len(K))
        lu_solve(*factors, b, np.empty(len(K)), out)
        np.testing.assert_allclose(out, np.linalg.solve(K, b), rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("seed", range(8))
def test_solution_satisfies_kkt_and_matches_osqp(seed: int) -> None:
    P, q, A, lo, up = random_qp(seed)
    res = DualActiveSet(P, A).solve(A.data.copy(), lo, up, q)
    assert res.status == "solved"
    check_kkt(P, q, A, lo, up, res.x, res.y)
    solver = osqp.OSQP()
    solver.setup(
        P, q, A, lo, up, verbose=False, eps_abs=1e-10, eps_rel=1e-10, max_iter=200000, polishing=True
    )
    ref = solver.solve(raise_error=False)
    np.testing.assert_allclose(res.x, ref.x, atol=1e-6)


@pytest.mark.parametrize("seed", range(4))
def test_a_preferred_active_set_gives_the_same_optimum(seed: int) -> None:
    """A warm start from a good, a perturbed and a wrong guess changes the steps, not the answer."""
    P, q, A, lo, up = random_qp(seed)
    qp = DualActiveSet(P, A)
    cold = qp.solve(A.data.copy(), lo, up, q)
    rng = np.random.default_rng(seed)
    rows, sides = cold.active_rows, cold.active_sides
    guesses = [
        (rows, sides),
        (rows[: len(rows) // 2], sides[: len(rows) // 2]),
        (rng.integers(0, A.shape[0], 10), rng.choice([-1, 1], 10)),
    ]
    for guess in guesses:
        warm = qp.solve(A.data.copy(), lo, up, q, prefer=guess)
        assert warm.status == "solved"
        np.testing.assert_allclose(warm.x, cold.x, atol=1e-9)
    assert qp.solve(A.data.copy(), lo, up, q, prefer=guesses[0]).iterations <= 1


@pytest.mark.parametrize("seed", range(4))
def test_the_optimal_active_set_is_proved_without_a_dual_step(
    seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Preferring the optimal active set: one KKT solve on it meets every optimality condition,
    so the answer comes without the dual method (its warm start is disabled here), and its
    multipliers satisfy the KKT conditions written out here. Preferring it with one row missing
    or one extra row costs a correction, not exactness."""
    P, q, A, lo, up = random_qp(seed)
    qp = DualActiveSet(P, A)
    cold = qp.solve(A.data.copy(), lo, up, q)
    rows, sides = cold.active_rows, cold.active_sides
    with monkeypatch.context() as mp:
        mp.setattr(DualActiveSet, "_warm_start", None)  # the dual method's start: must not be reached
        warm = qp.solve(A.data.copy(), lo, up, q, prefer=(rows, sides))
    assert warm.status == "solved" and warm.iterations == 0
    check_kkt(P, q, A, lo, up, warm.x, warm.y)
    np.testing.assert_allclose(warm.x, cold.x, atol=1e-9)
    inactive = np.setdiff1d(np.flatnonzero(np.isfinite(up) & (up > lo)), rows)
    for guess in [(rows[1:], sides[1:]), (np.r_[rows, inactive[:1]], np.r_[sides, 1])]:
        again = qp.solve(A.data.copy(), lo, up, q, prefer=guess)
        assert again.status == "solved"
        check_kkt(P, q, A, lo, up, again.x, again.y)
        np.testing.assert_allclose(again.x, cold.x, atol=1e-9)


def test_dependent_preferred_rows_are_handled() -> None:
    """Two copies of an active row (a bound restated, as a held curvature at its limit restates the
    curvature bound): preferring both still gives the optimum, with the multiplier split between
    them and the KKT conditions met."""
    P, q, A, lo, up = random_qp(1)
    cold = DualActiveSet(P, A).solve(A.data.copy(), lo, up, q)
    r = int(cold.active_rows[0])
    A2 = sp.vstack([A, A[[r]]]).tocsc()
    A2.sort_indices()
    lo2, up2 = np.r_[lo, lo[r]], np.r_[up, up[r]]
    prefer = (np.r_[cold.active_rows, A.shape[0]], np.r_[cold.active_sides, cold.active_sides[0]])
    res = DualActiveSet(P, A2).solve(A2.data.copy(), lo2, up2, q, prefer=prefer)
    assert res.status == "solved"
    check_kkt(P, q, A2, lo2, up2, res.x, res.y)
    np.testing.assert_allclose(res.x, cold.x, atol=1e-8)


def test_an_infeasible_qp_comes_with_a_farkas_certificate() -> None:
    """x₁ + x₂ ≤ 1, x₁ ≥ 1, x₂ ≥ 1 (and a free third variable): no x; the returned y has Aᵀy = 0 and
    uᵀy⁺ + lᵀy⁻ < 0, which proves it (Farkas), and it involves exactly the three rows."""
    P = sp.identity(3, format="csc")
    A = sp.csc_matrix(np.array([[1.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]))
    lo = np.array([-np.inf, 1.0, 1.0, -5.0])
    up = np.array([1.0, np.inf, np.inf, 5.0])
    res = DualActiveSet(P, A).solve(A.data.copy(), lo, up, np.zeros(3))
    assert res.status == "primal infeasible"
    y = res.y
    assert np.abs(A.T @ y).max() <= 1e-12
    bound = np.sum(np.where(y > 0, up, 0.0) * np.maximum(y, 0)) + np.sum(
        np.where(y < 0, lo, 0.0) * np.minimum(y, 0)
    )
    assert bound < -1e-9
    assert np.count_nonzero(y[:3]) == 3 and y[3] == 0.0


@pytest.mark.parametrize("seed", range(4))
def test_certificates_of_random_infeasible_qps_are_valid(seed: int) -> None:
    """Random QPs made infeasible by one row whose bounds contradict the others (a row equal to the
    sum of two other rows, bounded above below their lower bounds' sum)."""
    P, q, A, lo, up = random_qp(seed)
    m = A.shape[0]
    i, j = 10, 11
    lo[[i, j]] = np.where(np.isfinite(lo[[i, j]]), lo[[i, j]], -1.0)
    up[[i, j]] = np.inf
    extra = A[[i]] + A[[j]]
    A2 = sp.vstack([A, extra]).tocsc()
    A2.sort_indices()
    lo2 = np.r_[lo, -np.inf]
    up2 = np.r_[up, lo[i] + lo[j] - 0.5]
    res = DualActiveSet(P, A2).solve(A2.data.copy(), lo2, up2, q)
    assert res.status == "primal infeasible"
    y = res.y
    assert np.abs(A2.T @ y).max() <= 1e-8 * max(1.0, np.abs(y).max())
    lo_f, up_f = np.where(np.isfinite(lo2), lo2, 0.0), np.where(np.isfinite(up2), up2, 0.0)
    assert np.all(y[~np.isfinite(up2)] <= 1e-12) and np.all(y[~np.isfinite(lo2)] >= -1e-12)
    assert np.sum(up_f * np.maximum(y, 0)) + np.sum(lo_f * np.minimum(y, 0)) < 0
    assert y[m] > 0


def test_the_warm_start_keeps_a_maximal_independent_subset_of_the_preferred_rows() -> None:
    """S = G Gᵀ for 6 rows of which two restate others (one copy, one sum): the pivoted Cholesky
    keeps 4 rows, whose S it factorises exactly, and every dropped row is in their span."""
    from busplan.qp.active_set import _independent

    rng = np.random.default_rng(0)
    G = rng.normal(size=(4, 9))
    G = np.vstack([G, G[1], G[0] + 2.0 * G[2]])
    S = G @ G.T
    keep, L = _independent(S)
    assert len(keep) == 4
    np.testing.assert_allclose(L @ L.T, S[np.ix_(keep, keep)], atol=1e-10)
    basis = G[keep]
    for j in set(range(6)) - set(keep.tolist()):
        coef, *_ = np.linalg.lstsq(basis.T, G[j], rcond=None)
        assert np.abs(basis.T @ coef - G[j]).max() < 1e-9


def test_one_solver_across_bound_patterns_and_values_equals_fresh_solvers() -> None:
    """One instance keeps per bound pattern (equalities, upper, lower rows) the matrices whose data
    each solve replaces, the last PATTERNS of them: solving a sequence that cycles through more
    patterns than that, with new values each time and a warm start from the last active set,
    gives each time what a fresh instance gives, and the KKT conditions hold."""
    from busplan.qp import active_set

    P, q, A, lo0, up0 = random_qp(11, n=24, m=50)
    solver = DualActiveSet(P, A)
    rng = np.random.default_rng(3)
    patterns = []
    for _ in range(active_set.PATTERNS + 3):
        lo, up = lo0.copy(), up0.copy()
        free = rng.random(len(lo)) < 0.15
        lo[free & (np.arange(len(lo)) >= 4)] = -np.inf
        patterns.append((lo, up))
    last = None
    for step in range(3 * len(patterns)):
        lo, up = patterns[(7 * step) % len(patterns)]
        data = A.data * (1.0 + 0.05 * rng.standard_normal(A.nnz))
        Ak = sp.csc_matrix((data, A.indices, A.indptr), shape=A.shape)
        prefer = None if last is None else (last.active_rows, last.active_sides)
        res = solver.solve(data, lo, up, q, prefer=prefer)
        fresh = DualActiveSet(P, A).solve(data.copy(), lo, up, q)
        assert res.status == fresh.status == "solved"
        np.testing.assert_allclose(res.x, fresh.x, atol=1e-8)
        check_kkt(P, q, Ak, lo, up, res.x, res.y)
        assert len(solver._rows) <= active_set.PATTERNS
        last = res


@pytest.mark.parametrize("seed", range(4))
def test_the_shortcut_keeps_its_analysis_when_other_bounds_change(seed: int) -> None:
    """A new bound pattern with the same equality rows (a free row given finite bounds, far from
    binding, as a trust region that becomes finite): the preferred optimal set is proved by a
    numeric refactorisation of the kept pattern (no new symbolic analysis) and the answer is the
    cold solve's, KKT conditions included."""
    P, q, A, lo, up = random_qp(seed)
    qp = DualActiveSet(P, A)
    cold = qp.solve(A.data.copy(), lo, up, q)
    prefer = (cold.active_rows, cold.active_sides)
    first = qp.solve(A.data.copy(), lo, up, q, prefer=prefer)
    assert first.status == "solved" and first.iterations == 0
    analysed = qp._shortcut.solver
    free = np.flatnonzero(np.isinf(lo) & np.isinf(up))
    assert len(free) > 0
    lo2, up2 = lo.copy(), up.copy()
    ax = A @ cold.x
    lo2[free], up2[free] = ax[free] - 10.0, ax[free] + 10.0  # another bound pattern, nothing binds
    again = qp.solve(A.data.copy(), lo2, up2, q, prefer=prefer)
    assert again.status == "solved" and again.iterations == 0
    assert qp._shortcut.solver is analysed  # refactorised in place, not analysed anew
    check_kkt(P, q, A, lo2, up2, again.x, again.y)
    np.testing.assert_allclose(again.x, cold.x, atol=1e-9)


def test_a_solved_answer_holds_its_equality_rows_on_a_nearly_infeasible_qp(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Fuzz case 1653 of seed 1 opens with QPs infeasible by a small margin, where a nearly dependent
    working set can blow the multipliers up until x = x₀ − H_W λ misses the dynamics rows by
    millimetres while every one-sided row holds: an answer the dual method calls solved must hold
    its equality rows and its other rows (per unit row norm) to within the loosest tolerance it
    is asked for, and the plan still be solved."""
    import busplan
    from busplan.planning.planner import resolve_settings
    from busplan.tools.fuzz import generate_case

    answers: list[tuple[str, float]] = []
    solve = DualActiveSet.solve

    def recorded(self: DualActiveSet, data: np.ndarray, lower: np.ndarray, upper: np.ndarray, *a, **k):  # type: ignore[no-untyped-def]
        res = solve(self, data, lower, upper, *a, **k)
        A = sp.csc_matrix((data, self._indices, self._indptr), shape=(self.m, self.n))
        ax = A @ res.x
        norm = np.sqrt(np.asarray(A.multiply(A).sum(axis=1)).ravel())
        norm[norm == 0.0] = 1.0
        answers.append((str(res.status), float(np.max(np.maximum(lower - ax, ax - upper) / norm))))
        return res

    monkeypatch.setattr(DualActiveSet, "solve", recorded)
    sc = generate_case(1, 1653).scenario
    plan = busplan.plan(sc, resolve_settings(sc, None))
    assert plan.status == "solved"
    assert answers
    for status, miss in answers:
        assert status != "solved" or miss <= 2e-6, (status, miss)


def chain_qp(seed: int) -> tuple[sp.csc_matrix, np.ndarray, sp.csc_matrix, np.ndarray, np.ndarray]:
    """A QP shaped like the planner's: a third-difference penalty on 40 chained variables and tight
    bounds on x_i + c_i x_(i+1) (c_i random in ±3), pulled hard against them."""
    rng = np.random.default_rng(seed)
    n = 40
    d3 = sp.diags(
        [np.ones(n - 3), -3.0 * np.ones(n - 3), 3.0 * np.ones(n - 3), -np.ones(n - 3)],
        [0, 1, 2, 3],
        shape=(n - 3, n),
    )
    P = sp.triu((10.0 * d3.T @ d3 + 1e-2 * sp.eye(n)).tocsc(), format="csc")
    c = rng.uniform(-3.0, 3.0, n - 1)
    i = np.arange(n - 1)
    A = sp.csc_matrix((np.concatenate([np.ones(n - 1), c]), (np.r_[i, i], np.r_[i, i + 1])), shape=(n - 1, n))
    A.sort_indices()
    ax = A @ (0.1 * rng.normal(size=n))
    return (
        P,
        -5.0 * rng.normal(size=n),
        A,
        ax - rng.uniform(0.0, 0.05, n - 1),
        ax + rng.uniform(0.0, 0.05, n - 1),
    )


def test_the_shortcut_changes_one_row_a_try_once_its_corrections_stop_shrinking(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """From 70 % of the optimal active set of a chained QP, the plain primal-dual corrections do not
    reach a proof in the tries allowed; with one change per try once a correction is no smaller
    than the one before, they prove the optimum the dual method finds from scratch."""
    P, q, A, lo, up = chain_qp(2)
    D = DualActiveSet(P, A)
    cold = D.solve(A.data.copy(), lo, up, q)
    assert cold.status == "solved"
    keep = np.random.default_rng(2).uniform(size=len(cold.active_rows)) < 0.7
    qp = D._problem(A.data.copy(), lo, up, q, None)
    js = _preferred((cold.active_rows[keep], cold.active_sides[keep]), qp.rows.position)
    proved, _ = D._try_preferred(qp, js)
    assert proved is not None and proved.iterations == 0
    np.testing.assert_allclose(proved.x, cold.x, atol=1e-8)
    monkeypatch.setattr(active_set_module, "_corrected", lambda t, single: _corrected(t, False))
    assert D._try_preferred(qp, js)[0] is None


def test_a_single_correction_drops_the_most_negative_multiplier_else_adds_the_most_violated_row() -> None:
    held = np.array([2, 5, 9])
    t = _Try(
        held,
        np.array([0.5, -2.0, -0.1]),
        np.array([False, True, True]),
        np.array([4, 7]),
        np.array([1e-3, 5e-3]),
    )
    np.testing.assert_array_equal(_corrected(t, False), [2, 4, 7])
    np.testing.assert_array_equal(_corrected(t, True), [2, 9])
    t = _Try(held, np.array([0.5, 2.0, 0.1]), np.zeros(3, bool), np.array([4, 7]), np.array([1e-3, 5e-3]))
    np.testing.assert_array_equal(_corrected(t, True), [2, 5, 7, 9])
    assert t.changes == 2


def slack_qp(
    seed: int, n: int = 30, k: int = 20, m: int = 60
) -> tuple[sp.csc_matrix, np.ndarray, sp.csc_matrix, np.ndarray, np.ndarray]:
    """:func:`random_qp` with k soft rows, each with its own slack σ ≥ 0 (cost σ², in no equality row,
    the last k variables): a·x − σ ≤ h, as the planner's soft corner rows."""
    P, q, A, lo, up = random_qp(seed, n, m)
    rng = np.random.default_rng(100 + seed)
    G = sp.random(k, n, density=0.1, random_state=rng, data_rvs=rng.standard_normal)
    G = (G + sp.csr_matrix((rng.normal(size=k), (np.arange(k), rng.integers(0, n, k))), shape=(k, n))).tocsr()
    soft = sp.hstack([G, -sp.eye(k)])
    bounds = sp.hstack([sp.csr_matrix((k, n)), sp.eye(k)])
    A2 = sp.vstack([sp.hstack([A, sp.csr_matrix((m, k))]), soft, bounds]).tocsc()
    A2.sum_duplicates()
    A2.sort_indices()
    x0 = rng.normal(size=n)
    h = G @ x0 - rng.uniform(0.1, 1.0, k)  # violated at x0: the slacks take up some
    P2 = sp.block_diag([P, 2.0 * sp.eye(k)], format="csc")
    lo2 = np.r_[lo, np.full(k, -np.inf), np.zeros(k)]
    up2 = np.r_[up, h, np.full(k, np.inf)]
    return P2, np.r_[q, np.zeros(k)], A2, lo2, up2


@pytest.mark.parametrize("seed", range(5))
def test_decoupled_variables_give_the_dense_primal_direction(
    seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Variables with no entry off K₀'s diagonal (slacks) are found as the trailing run, and the dual
    steps' primal direction that sums them over the active rows' own entries takes exactly the steps
    and the answer of the dense product over every variable (coupled = n)."""
    P, q, A, lo, up = slack_qp(seed)
    n = P.shape[0]
    D = DualActiveSet(P, A)
    fast = D.solve(A.data.copy(), lo, up, q)
    kkt = next(iter(D._kkt.values()))
    assert kkt.coupled == n - 20  # the 20 slacks, and nothing before them
    assert fast.status == "solved" and fast.iterations > 5
    assert np.any(fast.x[n - 20 :] > 1e-6)  # some slack works, so its rows are active
    check_kkt(P, q, A, lo, up, fast.x, fast.y)
    dense = DualActiveSet(P, A)
    original = dense._kkt_pattern
    monkeypatch.setattr(dense, "_kkt_pattern", lambda eq: original(eq)._replace(coupled=n))
    plain = dense.solve(A.data.copy(), lo, up, q)
    assert plain.iterations == fast.iterations
    np.testing.assert_array_equal(plain.x, fast.x)
