"""Dense dual active-set QP with general inequality rows (``ActiveSetQP``, C).

References from other code paths: DAQP (another dual active-set implementation) and OSQP
(ADMM, polished, tight tolerances) on the same random QPs, and the KKT conditions checked
directly with the returned multipliers.
"""

from __future__ import annotations

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from exo_opt.allocation.dense_qp import ActiveSetQP, ActiveSetSettings
from exo_opt.allocation.qp import QP, SolveStatus
from exo_opt.errors import ProblemError

INF = 1e30


def _random_feasible(rng, n, m, p_eq=0.1):
    """H ≻ 0, rows around a known feasible point; some one-sided, some equalities."""
    M = rng.standard_normal((n, n))
    H = M @ M.T + 0.3 * np.eye(n)
    f = 3.0 * rng.standard_normal(n)
    A = rng.standard_normal((m, n))
    s = A @ (0.3 * rng.standard_normal(n))
    l, u = s - rng.uniform(0.05, 1.0, m), s + rng.uniform(0.05, 1.0, m)
    kind = rng.integers(0, 4, m)
    l[kind == 1], u[kind == 2] = -INF, INF
    eq = rng.uniform(size=m) < p_eq
    l[eq] = u[eq] = s[eq]
    return H, f, A, l, u


def _kkt(H, f, A, l, u, x, y):
    """Largest violation of stationarity, primal feasibility, multiplier sign and
    complementarity (OSQP's sign: y > 0 at the upper bound, < 0 at the lower)."""
    s = A @ x
    stat = np.max(np.abs(H @ x + f + A.T @ y))
    prim = max(np.max(l - s, initial=0.0), np.max(s - u, initial=0.0))
    up, lo = np.maximum(y, 0.0), np.maximum(-y, 0.0)
    comp = max(np.max(up * np.abs(np.minimum(u, 1e6) - s), initial=0.0),
               np.max(lo * np.abs(s - np.maximum(l, -1e6)), initial=0.0))
    return max(stat, prim, comp)


def _osqp(H, f, A, l, u):
    s = osqp.OSQP()
    s.setup(sp.csc_matrix(np.triu(H)), f, sp.csc_matrix(A), l, u, eps_abs=1e-12, eps_rel=1e-12, max_iter=200000,
            polishing=True, verbose=False)
    return s.solve(raise_error=False)


@pytest.mark.parametrize("n,m", [(2, 2), (2, 10), (4, 12), (6, 4), (8, 20), (16, 40)])
def test_random_feasible_qps_match_daqp_and_osqp(n, m):
    daqp = pytest.importorskip("daqp")
    rng = np.random.default_rng(1000 + 37 * n + m)
    qp = ActiveSetQP(n, m)
    active = 0
    for _ in range(25):
        H, f, A, l, u = _random_feasible(rng, n, m)
        r = qp.solve(H, f, A, l, u)
        assert r.status == SolveStatus.SOLVED
        assert _kkt(H, f, A, l, u, r.x, r.y) < 1e-8
        sense = np.where(l == u, 5, 0).astype(np.int32)
        xd, _, exitflag, _ = daqp.solve(H, f, A, u, l, sense)
        assert exitflag >= 1
        assert np.max(np.abs(r.x - xd)) < 1e-8
        ro = _osqp(H, f, A, l, u)
        if ro.info.status_polish == 1:          # polished: OSQP's exact active-set answer
            assert np.max(np.abs(r.x - ro.x)) < 1e-8
        else:
            assert np.max(np.abs(r.x - ro.x)) < 1e-6
        active += int(np.count_nonzero(qp.active))
    assert active > 5                           # rows are really active


def test_warm_start_and_kept_hessian_factor():
    rng = np.random.default_rng(7)
    H, f, A, l, u = _random_feasible(rng, 5, 12, p_eq=0.0)
    qp = ActiveSetQP(5, 12)
    r1 = qp.solve(H, f, A, l, u)
    assert r1.iterations > 0 and np.count_nonzero(qp.active) > 0
    r2 = qp.solve(H, f, A, l, u)                # same data: the previous active set is optimal
    assert r2.iterations == 0
    assert np.allclose(r1.x, r2.x, atol=1e-13, rtol=0)
    # a new Hessian must be factorized again (not the kept factor of the old one)
    H2 = H + np.diag(rng.uniform(1.0, 3.0, 5))
    r3 = qp.solve(H2, f, A, l, u)
    assert _kkt(H2, f, A, l, u, r3.x, r3.y) < 1e-8
    assert np.max(np.abs(r3.x - r1.x)) > 1e-3
    qp.reset()
    assert not np.any(qp.active)


def test_pattern_values_match_dense_data():
    """Values in an OSQP QP's pattern order (what a controller's pre function emits)."""
    rng = np.random.default_rng(3)
    H, f, A, l, u = _random_feasible(rng, 3, 6, p_eq=0.0)
    osqp_qp = QP(3, 6, name="pattern").setup(H, f, A, l, u)
    qp = ActiveSetQP.like(osqp_qp)
    r = qp.solve_values(osqp_qp.P_values(H), f, osqp_qp.A_values(A), l, u)
    ref = ActiveSetQP(3, 6).solve(H, f, A, l, u)
    assert np.allclose(r.x, ref.x, atol=1e-13, rtol=0)


def test_degenerate_rows_are_solved():
    """Repeated rows, a vertex with more active rows than variables, and equality rows."""
    H, f = np.eye(2), np.array([-2.0, -2.0])
    # x1 ≤ 1 three times (repeated), x2 ≤ 1, x1 + x2 ≤ 2 (through the same vertex (1, 1))
    A = np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    r = ActiveSetQP(2, 5).solve(H, f, A, -INF, [1.0, 1.0, 1.0, 1.0, 2.0])
    assert r.status == SolveStatus.SOLVED
    assert np.allclose(r.x, [1.0, 1.0], atol=1e-12)
    assert _kkt(H, f, A, np.full(5, -INF), np.array([1, 1, 1, 1, 2.0]), r.x, r.y) < 1e-10
    # equality row x1 + x2 = 1 with a box row 0.8 ≤ x1: x = (0.8, 0.2)
    A = np.array([[1.0, 1.0], [1.0, 0.0]])
    r = ActiveSetQP(2, 2).solve(H, np.array([0.0, -1.0]), A, [1.0, 0.8], [1.0, INF])
    assert r.status == SolveStatus.SOLVED
    assert np.allclose(r.x, [0.8, 0.2], atol=1e-12)


def test_infeasible_and_bad_problems_are_flagged():
    H, f = np.eye(2), np.zeros(2)
    # x1 ≥ 1 and x1 + 0·x2 ≤ 0 through two rows: no point satisfies both
    A = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    r = ActiveSetQP(2, 3).solve(H, f, A, [1.0, -INF, -1.0], [INF, 0.0, 1.0])
    assert r.status == SolveStatus.INFEASIBLE and r.code == 1
    # the same rows as a contradictory pair of equalities
    r = ActiveSetQP(2, 2).solve(H, f, np.array([[1.0, 1.0], [2.0, 2.0]]), [1.0, 3.0], [1.0, 3.0])
    assert r.status == SolveStatus.FAILED and r.code == 3
    # H not positive definite
    r = ActiveSetQP(2, 1).solve(np.diag([1.0, -1.0]), f, np.ones((1, 2)), -1.0, 1.0)
    assert r.status == SolveStatus.FAILED
    # NaN data
    r = ActiveSetQP(2, 1).solve(H, [np.nan, 0.0], np.ones((1, 2)), -1.0, 1.0)
    assert r.status == SolveStatus.INVALID_INPUT
    with pytest.raises(ProblemError, match="lower bound above upper bound"):
        ActiveSetQP(2, 1).solve(H, f, np.ones((1, 2)), 1.0, 0.0)
    with pytest.raises(ProblemError, match="at most|needs 1 <= n"):
        ActiveSetQP(17, 2)


def test_iteration_cap_is_a_failure_not_an_answer():
    rng = np.random.default_rng(11)
    H, f, A, l, u = _random_feasible(rng, 8, 30, p_eq=0.0)
    full = ActiveSetQP(8, 30).solve(H, f, A, l, u)
    assert full.status == SolveStatus.SOLVED and full.iterations > 2
    capped = ActiveSetQP(8, 30, ActiveSetSettings(max_iter=1)).solve(H, f, A, l, u)
    assert capped.code == 2 and capped.status == SolveStatus.FAILED
