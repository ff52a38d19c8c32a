"""The QP layer: the cost matrix against its dense formula, and active sets carried between QPs of
different windows by what their rows mean."""

from __future__ import annotations

import numpy as np
import pytest

from busplan.qp.problem import (
    CostWeights,
    Layout,
    QPStructure,
    corner_block,
    cost_matrix,
    dynamics_block,
    identity_block,
    point_block,
    quadratic_cost,
    rate_block,
    start_block,
)


@pytest.mark.parametrize(("n", "corners"), [(1, 4), (2, 0), (7, 4), (40, 4)])
def test_cost_matrix_is_the_documented_quadratic_form(n: int, corners: int) -> None:
    lay, step, w = Layout(n, corners), 0.5, CostWeights(1.5, 200.0, 20.0)
    P = cost_matrix(lay, step, w).toarray()
    full = np.zeros((lay.n_var, lay.n_var))
    st = np.arange(n + 1)
    full[lay.ey(st), lay.ey(st)] = 2 * w.center * step
    full[lay.ep(st), lay.ep(st)] = 2 * w.regularisation
    u = lay.u(np.arange(n))
    full[u, u] = 2 * w.regularisation
    if corners:
        sig = lay.sigma(np.repeat(np.arange(1, n + 1), corners), np.tile(np.arange(corners), n))
        full[sig, sig] = 2 * w.overhang * step
    D = np.diff(np.eye(n), axis=0)  # (u_i − u_{i−1}) for i = 1..n−1
    full[np.ix_(u, u)] += 2 * w.smooth / step * D.T @ D
    np.testing.assert_allclose(P, np.triu(full), rtol=0, atol=1e-12)
    x = np.random.default_rng(0).normal(size=lay.n_var)
    cost = w.center * step * np.sum(x[lay.ey(st)] ** 2) + w.smooth / step * np.sum(np.diff(x[u]) ** 2)
    cost += w.regularisation * (np.sum(x[lay.ep(st)] ** 2) + np.sum(x[u] ** 2))
    if corners:
        cost += w.overhang * step * np.sum(x[sig] ** 2)
    Ps = P + np.triu(P, 1).T
    assert 0.5 * x @ Ps @ x == pytest.approx(cost, rel=1e-12)
    # the objective the SQP records, from the sparse upper triangle (the smoothing term's entries
    # beside the diagonal count twice)
    assert quadratic_cost(cost_matrix(lay, step, w), x) == pytest.approx(cost, rel=1e-12)


def structure(n: int) -> QPStructure:
    lay = Layout(n, 4)
    st = np.repeat(np.arange(1, n + 1), 4)
    blocks = [
        dynamics_block(lay),
        start_block(lay),
        point_block(lay, 6, "body"),
        corner_block(lay),
        identity_block(lay.sigma(st, np.tile(np.arange(4), n)), "slack", st),
        identity_block(lay.u(np.arange(n)), "curvature", np.arange(n)),
        rate_block(lay),
        identity_block(
            np.concatenate([lay.ey(np.arange(1, n + 1)), lay.ep(np.arange(1, n + 1))]),
            "trust",
            np.tile(np.arange(1, n + 1), 2),
        ),
    ]
    return QPStructure(blocks, lay.n_var)


def test_an_active_set_found_again_in_a_shifted_window() -> None:
    """Rows described in a QP whose stations start at s = 10 m are found in a QP over s = 12–..., at
    the same block, station and occurrence; rows before the new window are dropped."""
    step = 0.5
    old, new = structure(30), structure(26)
    s_old = 10.0 + step * np.arange(31)
    s_new = 12.0 + step * np.arange(27)
    rng = np.random.default_rng(1)
    rows = np.unique(rng.choice(old.n_rows, 80, replace=False))
    sides = rng.choice([-1, 1], len(rows))
    desc = old.describe(rows, sides, s_old)
    found, found_sides = new.locate(desc, s_new, step)
    names_old = np.array([b.name for b in old.blocks])[old.row_block[rows]]
    names_new = np.array([b.name for b in new.blocks])[new.row_block[found]]
    exists = {  # (block, s, occurrence) of every row of the new QP
        (new.blocks[b].name, float(s_new[st]), int(o))
        for b, st, o in zip(new.row_block, new.row_station, new.row_occurrence, strict=True)
    }
    expect = [
        (names_old[k], s_old[old.row_station[r]], old.row_occurrence[r], sides[k])
        for k, r in enumerate(rows)
        if (names_old[k], float(s_old[old.row_station[r]]), int(old.row_occurrence[r])) in exists
    ]
    got = [
        (names_new[k], s_new[new.row_station[r]], new.row_occurrence[r], found_sides[k])
        for k, r in enumerate(found)
    ]
    assert sorted(got) == sorted(expect)
    assert len(got) < len(rows)  # the first four stations of the old window are gone
    # the same structure and stations give the rows back exactly
    same, same_sides = old.locate(desc, s_old, step)
    order = np.argsort(same)
    assert np.array_equal(same[order], rows) and np.array_equal(same_sides[order], sides)


def test_only_a_valid_farkas_certificate_proves_infeasibility() -> None:
    """x₁ + x₂ ≤ 1, x₁ ≥ 1, x₂ ≥ 1: y = (1, −1, −1) proves it; a y with Aᵀy ≠ 0, a y that leans on
    an infinite bound, or bounds that make the system feasible do not."""
    import scipy.sparse as sp

    from busplan.qp.problem import Block, _proves_infeasible

    blocks = [Block("rows", 3, np.array([0, 0, 1, 2]), np.array([0, 1, 0, 1]), np.zeros(3, np.intp))]
    st = QPStructure(blocks, 2)
    A = sp.csc_matrix(np.array([[1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]))
    data = st.matrix(np.ones(4)).data
    assert np.allclose(st.matrix(np.ones(4)).toarray(), A.toarray())
    lo, up = np.array([-np.inf, 1.0, 1.0]), np.array([1.0, np.inf, np.inf])
    y = np.array([1.0, -1.0, -1.0])
    assert _proves_infeasible(st, data, lo, up, y)
    assert not _proves_infeasible(st, data, lo, up, np.array([1.0, -1.0, -0.5]))  # Aᵀy ≠ 0
    assert not _proves_infeasible(st, data, lo, up, -y)  # leans on infinite bounds
    assert not _proves_infeasible(st, data, lo, np.array([2.5, np.inf, np.inf]), y)  # feasible
    assert not _proves_infeasible(st, data, lo, up, np.zeros(3))
