"""The compiled pieces of the dual active-set loop against independent truths: SciPy's own SuperLU
solve, and a fresh Cholesky factorisation of the reduced matrix."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import busplan.qp.dual_steps as ds
from busplan.qp.active_set import COLD_CAP, DualActiveSet, _equality_optimum, _lu_parts, _Shortcut
from busplan.qp.dual_steps import _remove, lu_solve, symmetric_product


@pytest.mark.parametrize("seed", range(5))
def test_lu_solve_matches_superlu(seed: int) -> None:
    """Pr K Pc = L U read back from SuperLU's factors solves K x = b as SuperLU does, for an
    indefinite, unsymmetrically permuted sparse matrix."""
    rng = np.random.default_rng(seed)
    n = 80
    K = sp.random(n, n, density=0.05, random_state=rng, data_rvs=rng.standard_normal)
    K = (K + K.T + sp.diags(rng.choice([-3.0, 3.0], n))).tocsc()
    lu = spla.splu(K, permc_spec="COLAMD")
    b = rng.normal(size=n)
    out = np.empty(n)
    lu_solve(*_lu_parts(lu), b, np.empty(n), out)
    np.testing.assert_allclose(out, lu.solve(b), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(K @ out, b, atol=1e-9)


@pytest.mark.parametrize("count", [1, ds.COLUMN_BLOCK, 2 * ds.COLUMN_BLOCK + 7])
def test_solve_columns_are_the_dense_solutions_of_sparse_rows(count: int) -> None:
    """The columns K⁻¹[g_c; 0] for sparse rows g_c (some with a repeated entry, one empty), in one
    block and across several: NumPy's dense solve to rounding, and exactly what :func:`lu_solve`
    gives each column alone."""
    rng = np.random.default_rng(count)
    nk, n = 90, 60
    K = sp.random(nk, nk, density=0.05, random_state=rng, data_rvs=rng.standard_normal)
    K = (K + K.T + sp.diags(rng.choice([-3.0, 3.0], nk))).tocsc()
    parts = _lu_parts(spla.splu(K, permc_spec="COLAMD"))
    sizes = rng.integers(1, 4, size=count)
    sizes[count // 2] = 0
    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.intp)
    cols = rng.integers(0, n, size=starts[-1]).astype(np.intp)
    if starts[-1] > 1:
        cols[1] = cols[0]  # a repeated entry adds up
    vals = rng.normal(size=starts[-1])
    out = np.empty((nk, count + 3), order="F")
    ds.solve_columns(*parts, starts, cols, vals, out)
    rhs = np.zeros((nk, count))
    for c in range(count):
        np.add.at(rhs[:, c], cols[starts[c] : starts[c + 1]], vals[starts[c] : starts[c + 1]])
    np.testing.assert_allclose(out[:, :count], np.linalg.solve(K.toarray(), rhs), rtol=1e-9, atol=1e-11)
    alone = np.empty(nk)
    for c in range(count):
        lu_solve(*parts, rhs[:, c].copy(), np.empty(nk), alone)
        np.testing.assert_array_equal(out[:, c], alone)


@pytest.mark.parametrize("jd", [0, 3, 6, 7])
def test_remove_updates_the_factor_of_the_reduced_matrix(jd: int) -> None:
    """Removing a position leaves the columns, multipliers and ids shifted down and a lower factor
    of S without that row and column, equal to NumPy's Cholesky factor of the reduced S."""
    rng = np.random.default_rng(jd)
    w, cap, nk = 8, 12, 20
    B = rng.normal(size=(w, w + 3))
    S = np.zeros((cap, cap))
    S[:w, :w] = B @ B.T
    L = np.zeros((cap, cap))
    L[:w, :w] = np.linalg.cholesky(S[:w, :w])
    Hw = np.asfortranarray(rng.normal(size=(nk, cap)))
    lam = rng.uniform(size=cap)
    ids = np.arange(100, 100 + cap)
    keep = [k for k in range(w) if k != jd]
    expect_hw, expect_lam, expect_ids = Hw[:, keep].copy(), lam[keep].copy(), ids[keep].copy()
    reduced = S[np.ix_(keep, keep)].copy()
    assert _remove(Hw, S, L, lam, ids, w, jd)
    k = w - 1
    np.testing.assert_allclose(S[:k, :k], reduced)
    np.testing.assert_allclose(L[:k, :k], np.linalg.cholesky(reduced), rtol=1e-12, atol=1e-12)
    assert np.all(np.triu(L[:k, :k], 1) == 0.0) and np.all(L[:w, k] == 0.0)
    np.testing.assert_array_equal(Hw[:, :k], expect_hw)
    np.testing.assert_array_equal(lam[:k], expect_lam)
    np.testing.assert_array_equal(ids[:k], expect_ids)


def test_more_active_rows_than_the_first_capacity() -> None:
    """More active bounds than twice the working set's first room (COLD_CAP; it grows twice): the
    solution of min ½‖x − c‖² s.t. x ≥ 1 with a coupling term is x = 1, and all are active."""
    n = 2 * COLD_CAP + 44
    D = sp.diags([2.0 * np.ones(n), -0.5 * np.ones(n - 1)], [0, 1], format="csc")  # upper triangle
    q = np.full(n, 1.0)  # pulls every x below its bound
    A = sp.eye(n, format="csc")
    lo, up = np.ones(n), np.full(n, np.inf)
    res = DualActiveSet(D, A).solve(A.data.copy(), lo, up, q)
    assert res.status == "solved"
    assert len(res.active_rows) == n
    np.testing.assert_allclose(res.x, 1.0, atol=1e-12)
    Pf = (D + sp.triu(D, 1).T).toarray()
    np.testing.assert_allclose(Pf @ res.x + q + res.y, 0.0, atol=1e-10)  # stationarity: y = −(P x + q)
    assert np.all(res.y <= 1e-12)  # lower bounds: y ≤ 0


def test_the_step_limit_and_the_clock_stop_the_loop() -> None:

    n = 100
    D = sp.eye(n, format="csc")
    A = sp.eye(n, format="csc")
    q, lo, up = np.ones(n), np.ones(n), np.full(n, np.inf)
    qp = DualActiveSet(D, A)
    assert qp.solve(A.data.copy(), lo, up, q, max_iter=10).status == "maximum iterations reached"
    assert qp.solve(A.data.copy(), lo, up, q, deadline=0.0).status == "run time limit reached"
    assert qp.solve(A.data.copy(), lo, up, q).iterations == n


def test_symmetric_product_of_an_upper_triangle() -> None:
    rng = np.random.default_rng(3)
    M = sp.random(40, 40, density=0.1, random_state=rng, data_rvs=rng.standard_normal)
    M = (M + M.T + sp.eye(40)).tocsc()
    up = sp.triu(M, format="csc")
    v = rng.normal(size=40)
    out = np.empty(40)
    symmetric_product(up.indptr, up.indices, up.data, v, out)
    np.testing.assert_allclose(out, M @ v, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("seed", range(6))
def test_screening_does_not_change_the_steps(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Rows far inside their bounds are updated only when x has moved far enough to reach them. On
    random QPs whose rows lie from millimetres to metres inside their bounds, the answer and the
    step count equal those of the unscreened loop (the outer function run as Python with a
    screening distance of 0, which brings every row up to date at every step)."""
    rng = np.random.default_rng(seed)
    n, m = 40, 120
    M = sp.random(n, n, density=0.1, random_state=rng) + sp.eye(n)
    P = sp.triu((M @ M.T).tocsc(), format="csc")
    q = 5.0 * rng.normal(size=n)
    A = sp.random(m, n, density=0.05, random_state=rng, data_rvs=rng.standard_normal).tocsc()
    A = (A + sp.csc_matrix((rng.normal(size=m), (np.arange(m), rng.integers(0, n, m))), shape=(m, n))).tocsc()
    A.sum_duplicates()
    A.sort_indices()
    ax = A @ rng.normal(size=n)
    lo, up = ax - rng.uniform(0.0, 3.0, m), ax + rng.uniform(0.0, 3.0, m)
    screened = DualActiveSet(P, A).solve(A.data.copy(), lo, up, q)
    monkeypatch.setattr(ds, "SCREEN", 0.0)  # read by the Python form only: every row refreshed each step
    monkeypatch.setattr("busplan.qp.active_set.dual_steps", ds.dual_steps.py_func)
    plain = DualActiveSet(P, A).solve(A.data.copy(), lo, up, q)
    assert screened.status == plain.status == "solved"
    assert screened.iterations == plain.iterations > 5
    np.testing.assert_allclose(screened.x, plain.x, atol=1e-10)


def kkt_system(
    seed: int,
) -> tuple[np.ndarray, sp.csr_matrix, np.ndarray, np.ndarray, np.ndarray, np.ndarray, sp.csc_matrix]:
    """A strictly convex equality-constrained QP (30 variables, 4 equality rows) and 40 sparse rows
    that may be held as equalities: (A dense, A as CSR, q, b_eq, h, K₀ dense, K₀'s upper triangle
    with −10⁻¹² on the multipliers' diagonal, as the shortcut factorises it)."""
    rng = np.random.default_rng(seed)
    n, n_eq, rows = 30, 4, 40
    M = rng.normal(size=(n, n))
    P = M @ M.T + n * np.eye(n)
    E = rng.normal(size=(n_eq, n))
    A = rng.normal(size=(rows, n)) * (rng.random((rows, n)) < 0.15)
    A[np.arange(rows), rng.integers(0, n, rows)] = 1.0
    R = sp.csr_matrix(A)
    q, b_eq, h = rng.normal(size=n), rng.normal(size=n_eq), rng.normal(size=rows)
    K = np.block([[P, E.T], [E, np.zeros((n_eq, n_eq))]])
    K_up = sp.triu(sp.csc_matrix(K + np.diag(np.r_[np.zeros(n), np.full(n_eq, -1e-12)])), format="csc")
    return A, R, q, b_eq, h, K, K_up


def test_the_kept_kkt_pattern_gives_the_exact_equality_optimum() -> None:
    """A sequence of row sets J (growing, shrinking, growing again, with either sign) through one
    _Shortcut: each answer equals the dense KKT solve of exactly those rows held as equalities (rows
    of the kept pattern outside J must have no effect; λ comes in J's order), and a set inside the
    pattern is refactorised, not re-analysed, whatever the signs. A row named twice is refused."""
    A, R, q, b_eq, h, K, K_up = kkt_system(7)
    n_eq = K.shape[0] - A.shape[1]
    shortcut, key = _Shortcut(), b"qp"
    steps = [
        ([9, 1, 5], [1, 1, -1], False),
        ([1, 9], [-1, 1], True),
        ([20, 1, 2, 9], [1, 1, 1, -1], False),
        ([2, 20], [-1, -1], True),
    ]
    for js, signs, reused in steps:
        j, sg = np.array(js), np.array(signs, dtype=float)
        before = shortcut.solver
        sol = _equality_optimum(shortcut, key, K_up, R, j, sg, h[j], q, b_eq)
        assert (shortcut.solver is before) is reused  # refactorised in place, or analysed anew
        assert sol is not None
        G = sg[:, None] * A[j]
        KKT = np.block([[K, np.r_[G.T, np.zeros((n_eq, len(j)))]], [G, np.zeros((len(j), n_eq + len(j)))]])
        want = np.linalg.solve(KKT, np.r_[-q, b_eq, h[j]])
        np.testing.assert_allclose(np.concatenate(sol), want, atol=1e-9)
        assert set(js) <= set(shortcut.rows.tolist())
    twice = np.array([3, 3])
    assert _equality_optimum(shortcut, key, K_up, R, twice, np.array([1.0, -1.0]), h[twice], q, b_eq) is None


def test_a_new_kept_pattern_takes_the_rows_a_later_try_may_hold() -> None:
    """When a try needs a new pattern, the rows passed as ``extra`` (the last try's violated rows)
    join it unheld: a later try that holds some of them is refactorised in the same pattern, not
    analysed anew, and its answer is still that of exactly its own rows (dense KKT solve)."""
    A, R, q, b_eq, h, K, K_up = kkt_system(11)
    n_eq = K.shape[0] - A.shape[1]
    shortcut, key = _Shortcut(), b"qp"
    first = np.array([4, 8])
    assert (
        _equality_optimum(shortcut, key, K_up, R, first, np.ones(2), h[first], q, b_eq, np.array([30, 33, 8]))
        is not None
    )
    assert set(shortcut.rows.tolist()) == {4, 8, 30, 33}
    analysed = shortcut.solver
    for js in ([4, 8, 33], [30, 8], [33, 30, 4]):
        j = np.array(js)
        sol = _equality_optimum(shortcut, key, K_up, R, j, np.ones(len(j)), h[j], q, b_eq, np.array([1, 2]))
        assert shortcut.solver is analysed  # the same pattern: no new analysis, the extra rows unused
        assert sol is not None
        KKT = np.block(
            [[K, np.r_[A[j].T, np.zeros((n_eq, len(j)))]], [A[j], np.zeros((len(j), n_eq + len(j)))]]
        )
        np.testing.assert_allclose(
            np.concatenate(sol), np.linalg.solve(KKT, np.r_[-q, b_eq, h[j]]), atol=1e-9
        )
    outside = np.array([4, 12])  # a row outside the pattern: a new one, with this call's extra rows
    assert (
        _equality_optimum(shortcut, key, K_up, R, outside, np.ones(2), h[outside], q, b_eq, np.array([1, 2]))
        is not None
    )
    assert shortcut.solver is not analysed
    assert {1, 2, 4, 12} <= set(shortcut.rows.tolist())


@pytest.mark.parametrize("seed", range(4))
def test_gather_columns_in_place_equals_fancy_indexing(seed: int) -> None:
    """Permutations with cycles, subsets with dropped columns, and the identity: A[:, :m] = A[:, keep]."""
    rng = np.random.default_rng(seed)
    for _ in range(300):
        ncol = int(rng.integers(1, 14))
        m = int(rng.integers(0, ncol + 1))
        keep = rng.permutation(ncol)[:m].astype(np.intp)
        A = np.asfortranarray(rng.normal(size=(7, ncol)))
        want = A[:, keep].copy()
        ds.gather_columns(A, keep)
        np.testing.assert_array_equal(A[:, :m], want)


@pytest.mark.parametrize("lower", [True, False])
def test_split_triangle_equals_scipy_tril_triu(lower: bool) -> None:
    """The strict triangle and the diagonal of a triangular CSC matrix with unsorted indices and a
    missing diagonal entry, against scipy.sparse.tril/triu and .diagonal()."""
    rng = np.random.default_rng(5)
    n = 40
    M = sp.random(n, n, density=0.2, random_state=rng, data_rvs=rng.standard_normal) + sp.eye(n)
    T = (sp.tril(M) if lower else sp.triu(M)).tolil()
    T[17, 17] = 0.0
    T = T.tocsc()
    T.eliminate_zeros()
    order = rng.permutation(T.nnz)  # unsort within columns
    cols = np.repeat(np.arange(n), np.diff(T.indptr))
    by_col = np.lexsort((order, cols))
    indices, data = T.indices[by_col], T.data[by_col]
    p, i, x, d = ds.split_triangle(T.indptr, indices, data, lower)
    got = sp.csc_matrix((x, i, p), shape=(n, n)).toarray()
    want = (sp.tril(T, -1) if lower else sp.triu(T, 1)).toarray()
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(d, T.diagonal())


def test_bound_kinds_and_one_sided_rows_equal_their_numpy_definitions() -> None:
    """Row kinds (equality within 1e-12·(1 + |l|), upper, lower, both, free) and the normalised
    one-sided rows with their bounds, against the same quantities written with NumPy and SciPy."""
    rng = np.random.default_rng(9)
    m, n = 60, 25
    A = sp.random(m, n, density=0.15, random_state=rng, data_rvs=rng.standard_normal, format="csc")
    A = A.tolil()
    A[7, :] = 0.0  # an empty row: its norm counts as 1
    A = A.tocsc()
    A.eliminate_zeros()
    lower, upper = rng.normal(size=m), rng.normal(size=m) + 3.0
    upper[rng.random(m) < 0.2], lower[rng.random(m) < 0.2] = np.inf, -np.inf
    lower[:12] = rng.normal(size=12)
    upper[:10] = lower[:10]  # equalities
    upper[10] = lower[10] + 5e-13  # equal within the tolerance
    upper[11] = lower[11] + 1e-9  # not
    kinds = np.empty(m, dtype=np.uint8)
    ds.bound_kinds(lower, upper, kinds)
    eq = np.isfinite(lower) & np.isfinite(upper) & (upper - lower <= 1e-12 * (1.0 + np.abs(lower)))
    up, lo = np.flatnonzero(~eq & (upper < np.inf)), np.flatnonzero(~eq & (lower > -np.inf))
    np.testing.assert_array_equal(kinds == 1, eq)
    np.testing.assert_array_equal(np.flatnonzero(kinds & 2), up)
    np.testing.assert_array_equal(np.flatnonzero(kinds & 4), lo)
    assert kinds[10] == 1 and kinds[11] != 1

    R = A.tocsr()
    by_row = sp.csc_matrix((np.arange(1.0, A.nnz + 1.0), A.indices, A.indptr), shape=A.shape).tocsr()
    perm = np.rint(by_row.data).astype(np.intp) - 1
    crow = np.concatenate([up, lo])
    csgn = np.concatenate([np.ones(len(up)), -np.ones(len(lo))])
    counts = np.diff(R.indptr)[crow]
    g_indptr = np.concatenate([[0], np.cumsum(counts)])
    g_row = np.repeat(np.arange(len(crow)), counts)
    src = R.indptr[:-1][crow][g_row] + (np.arange(len(g_row)) - g_indptr[:-1][g_row])
    out = [np.empty(A.nnz), *(np.empty(len(crow)) for _ in range(3)), np.empty(len(src))]
    ds.one_sided_rows(A.data, perm, R.indptr, crow, csgn, len(up), lower, upper, src, g_row, *out)
    r_data, gnorm, h, h_norm, g_data = out
    np.testing.assert_array_equal(r_data, R.data)
    norms = np.sqrt(np.asarray(R.multiply(R).sum(axis=1)).ravel())[crow]
    norms[norms == 0.0] = 1.0
    np.testing.assert_allclose(gnorm, norms, rtol=1e-15)
    np.testing.assert_array_equal(h, csgn * np.r_[upper[up], lower[lo]])
    np.testing.assert_allclose(h_norm, h / norms, rtol=1e-15)
    G = sp.csr_matrix((g_data, R.indices[src], g_indptr), shape=(len(crow), n)).toarray()
    np.testing.assert_allclose(G, (R.toarray()[crow] * (csgn / norms)[:, None]), rtol=1e-15, atol=0)


def test_kkt_residual_is_rhs_minus_the_symmetric_product() -> None:
    """rhs − (M + diag(0, back)) v and its max-norm against dense NumPy, and NaN reported as NaN."""
    rng = np.random.default_rng(4)
    size, n = 30, 18
    M = sp.random(size, size, density=0.2, random_state=rng, data_rvs=rng.standard_normal)
    M = (M + M.T + sp.eye(size)).toarray()
    up = sp.triu(sp.csc_matrix(M), format="csc")
    v, rhs, back = rng.normal(size=size), rng.normal(size=size), rng.normal(size=size - n)
    out = np.empty(size)
    worst = ds.kkt_residual(up.indptr, up.indices, up.data, v, back, n, rhs, out)
    want = rhs - (M + np.diag(np.r_[np.zeros(n), back])) @ v
    np.testing.assert_allclose(out, want, rtol=1e-13, atol=1e-13)
    assert worst == pytest.approx(np.abs(want).max(), rel=1e-13)
    v[3] = np.nan
    assert np.isnan(ds.kkt_residual(up.indptr, up.indices, up.data, v, back, n, rhs, out))


def test_row_slacks_equal_the_sparse_product() -> None:
    """g_jᵀx − h_j against SciPy's CSR product, to the bit (the same order of summation)."""
    rng = np.random.default_rng(8)
    G = sp.random(50, 20, density=0.2, random_state=rng, data_rvs=rng.standard_normal, format="csr")
    x, h = rng.normal(size=20), rng.normal(size=50)
    np.testing.assert_array_equal(ds.row_slacks(G.indptr, G.indices, G.data, x, h), G @ x - h)


@pytest.mark.parametrize("move", [0.0, 1e-4, 0.05, 3.0])
def test_violated_rows_are_those_of_the_full_product(move: float) -> None:
    """The screened search finds exactly the rows that the full product finds violated (less the held
    ones), and their slacks to the bit, whatever x's move since the reference slacks, with rows placed
    just inside, at and just outside their bounds."""
    rng = np.random.default_rng(int(move * 1e4) + 3)
    m, n, tol = 400, 60, 1e-9
    G = sp.random(m, n, density=0.05, random_state=rng, data_rvs=rng.standard_normal, format="csr")
    x_ref = rng.normal(size=n)
    x = x_ref + move * rng.uniform(-1.0, 1.0, size=n)
    h = G @ x + rng.choice([-1.0, 1.0], size=m) * rng.choice([0.0, 1e-10, 2e-9, 1e-3, 0.1, 1.0], size=m)
    ref = ds.row_slacks(G.indptr, G.indices, G.data, x_ref, h)
    held = rng.uniform(size=m) < 0.1
    l1 = ds.row_l1(G.indptr, G.data)
    shift = float(np.max(np.abs(x - x_ref)))
    found, excess = ds.violated_rows(G.indptr, G.indices, G.data, x, h, l1, ref, shift, tol, held)
    full = G @ x - h  # SciPy's product (row_slacks sums in the same order)
    expect = np.flatnonzero((full > tol) & ~held)
    assert len(expect) > 0
    np.testing.assert_array_equal(found, expect)
    np.testing.assert_array_equal(excess, full[expect])


def test_equality_residual_is_the_largest_normalised_miss() -> None:
    """max |a_rᵀx − b| / ‖a_r‖ over chosen rows against NumPy, an empty row counting with norm 1, and
    NaN when a residual is NaN."""
    rng = np.random.default_rng(11)
    A = sp.random(40, 15, density=0.2, random_state=rng, data_rvs=rng.standard_normal, format="csr")
    A = sp.vstack([A, sp.csr_matrix((1, 15))]).tocsr()  # row 40 is empty
    rows = np.array([0, 3, 7, 40, 22], dtype=np.intp)
    x, b = rng.normal(size=15), rng.normal(size=len(rows))
    dense = A.toarray()[rows]
    norm = np.linalg.norm(dense, axis=1)
    norm[norm == 0.0] = 1.0
    want = np.max(np.abs(dense @ x - b) / norm)
    got = ds.equality_residual(A.indptr, A.indices, A.data, rows, x, b)
    assert got == pytest.approx(want, rel=1e-12)
    x[int(A.indices[A.indptr[0]])] = np.nan
    assert np.isnan(ds.equality_residual(A.indptr, A.indices, A.data, rows, x, b))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_csc_order_is_the_lexicographic_order_and_finds_repeated_entries(seed: int) -> None:
    """csc_order sorts by column, then row (numpy's lexsort is the truth), gives the CSC column
    pointers, and tells whether an entry is given twice."""
    rng = np.random.default_rng(seed)
    n_rows, n_cols = 300, 40
    key = rng.choice(n_rows * n_cols, size=2000, replace=False)
    rows, cols = (key % n_rows).astype(np.intp), (key // n_rows).astype(np.intp)
    order, indptr, distinct = ds.csc_order(rows, cols, n_cols)
    assert distinct
    np.testing.assert_array_equal(order, np.lexsort((rows, cols)))
    np.testing.assert_array_equal(indptr, np.r_[0, np.cumsum(np.bincount(cols, minlength=n_cols))])
    ref = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_rows, n_cols)).tocsc()
    np.testing.assert_array_equal(rows[order], ref.indices)
    twice = np.r_[rows, rows[7]], np.r_[cols, cols[7]]
    assert not ds.csc_order(twice[0], twice[1], n_cols)[2]
    assert ds.csc_order(np.zeros(0, np.intp), np.zeros(0, np.intp), 3)[2]


def test_bucket_order_is_a_stable_sort_by_key() -> None:
    """core.buckets.bucket_order: the items of each bucket in their given order (numpy's stable
    argsort is the truth), and the buckets' starts."""
    from busplan.core.buckets import bucket_order

    key = np.random.default_rng(3).integers(0, 17, size=500).astype(np.intp)
    start, order = bucket_order(key, 20)
    np.testing.assert_array_equal(order, np.argsort(key, kind="stable"))
    np.testing.assert_array_equal(start, np.r_[0, np.cumsum(np.bincount(key, minlength=20))])
