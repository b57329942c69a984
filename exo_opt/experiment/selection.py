"""Sample selection: choose n of K candidate samples to minimize a criterion of
I(S) = P + Σ_{k∈S} M_k (:mod:`exo_opt.experiment.fisher`, :mod:`exo_opt.experiment.criteria`).

* :func:`greedy` — add, one at a time, the candidate that most improves the criterion
  (greedy D-optimal is the FIGAROH-style baseline: its optimal configuration selection
  adds configurations by the gain in log det of the accumulated information);
* :func:`relaxed` — the convex relaxation: weights 0 ≤ λ_k ≤ 1 with Σ λ_k = n, the
  criterion of P + Σ λ_k M_k minimized by IPOPT with exact CasADi derivatives (log det and
  the inverse through a symbolic Cholesky factor); the n largest weights round it;
* :func:`exchange` — exact selection by Fedorov exchange: swap a selected sample for an
  unselected one while the criterion decreases (every swap of one selected sample is scored
  at once as a batch of n × n matrices);
* :func:`optimal` — relaxed (or greedy) start, then exchange: the designed selection.

Robust (pseudo-Bayesian) selection: M may be a stack (R, K, n_p, n_p) of the candidates'
information at R linearization points θ_j (prior draws); every function then minimizes the
mean criterion (1/R) Σ_j φ(P + Σ_{k∈S} M_jk) (T: one target matrix, or a list of R).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from exo_opt.errors import ProblemError
from exo_opt.experiment import criteria


@dataclass
class Selection:
    """Chosen candidate indices (sorted), their criterion cost, and the method's name."""

    rows: np.ndarray
    cost: float
    method: str
    weights: np.ndarray | None = None


def _stack(M: np.ndarray, T) -> tuple[np.ndarray, list]:
    """(M as (R, K, n_p, n_p), list of R target matrices)."""
    M4 = M[None] if M.ndim == 3 else M
    Ts = list(T) if isinstance(T, (list, tuple)) else [T] * M4.shape[0]
    if len(Ts) != M4.shape[0]:
        raise ValueError("one target matrix per linearization point")
    return M4, Ts


def _mean_cost(criterion: str, I4: np.ndarray, Ts: list, n_target: int) -> np.ndarray:
    """Mean over the R linearization points of the criterion of I4 (R, K, n, n) -> (K,)."""
    return np.mean([criteria.cost(criterion, I4[r], Ts[r], n_target) for r in range(I4.shape[0])], axis=0)


def design_cost(M: np.ndarray, prior: np.ndarray, rows: np.ndarray, criterion: str = "d", T=None,
                n_target: int = 1) -> float:
    """(Mean) criterion of the selection ``rows`` (M: (K, ..) or the robust stack (R, K, ..))."""
    M4, Ts = _stack(M, T)
    return float(_mean_cost(criterion, (prior + M4[:, rows].sum(axis=1))[:, None], Ts, n_target)[0])


def _check(M: np.ndarray, ok: np.ndarray, n: int) -> np.ndarray:
    idx = np.flatnonzero(ok)
    if n < 1:
        raise ProblemError(f"sample count must be >= 1, got {n}")
    if len(idx) < n:
        raise ProblemError(f"the candidate pool has {len(idx)} usable sample(s), fewer than the {n} to select")
    return idx


def greedy(M: np.ndarray, prior: np.ndarray, n: int, criterion: str = "d", ok: np.ndarray | None = None,
           T: np.ndarray | None = None, n_target: int = 1) -> Selection:
    """Greedy selection of n candidates (M: (K, n_p, n_p) per-candidate information, or the
    robust stack (R, K, n_p, n_p))."""
    M4, Ts = _stack(M, T)
    K, npar = M4.shape[1], M4.shape[2]
    ok = np.ones(K, bool) if ok is None else ok
    pool = list(_check(M4[0], ok, n))
    reg = np.array([1e-9 * max(np.trace(Mr.sum(axis=0)) / npar, 1e-300) * np.eye(npar) for Mr in M4])
    I = prior + reg  # (R, n_p, n_p)
    chosen = []
    for _ in range(n):
        c = _mean_cost(criterion, I[:, None] + M4[:, pool], Ts, n_target)
        j = int(np.argmin(c))
        chosen.append(pool.pop(j))
        I = I + M4[:, chosen[-1]]
    rows = np.sort(np.array(chosen))
    return Selection(rows, design_cost(M4, prior, rows, criterion, Ts, n_target), f"greedy {criterion.upper()}-optimal")


def exchange(M: np.ndarray, prior: np.ndarray, rows: np.ndarray, criterion: str = "d",
             ok: np.ndarray | None = None, T: np.ndarray | None = None, n_target: int = 1,
             max_passes: int = 20, rtol: float = 1e-9) -> Selection:
    """Fedorov exchange from ``rows`` until no single swap lowers the criterion."""
    M4, Ts = _stack(M, T)
    ok = np.ones(M4.shape[1], bool) if ok is None else ok
    sel = np.array(rows, dtype=int)
    inside = np.zeros(M4.shape[1], bool)
    inside[sel] = True
    I = prior + M4[:, sel].sum(axis=1)  # (R, n_p, n_p)
    best = float(_mean_cost(criterion, I[:, None], Ts, n_target)[0])
    for _ in range(max_passes):
        improved = False
        for pos in range(len(sel)):
            out = np.flatnonzero(ok & ~inside)
            if not out.size:
                break
            Im = I - M4[:, sel[pos]]
            c = _mean_cost(criterion, Im[:, None] + M4[:, out], Ts, n_target)
            j = int(np.argmin(c))
            if c[j] < best - rtol * max(abs(best), 1.0):
                inside[sel[pos]] = False
                sel[pos] = out[j]
                inside[out[j]] = True
                I = Im + M4[:, out[j]]
                best = float(c[j])
                improved = True
        if not improved:
            break
    return Selection(np.sort(sel), best, f"exchange {criterion.upper()}-optimal")


def _chol_functions(n: int) -> ca.Function:
    """SX function I (n×n) -> (log det I, L⁻¹) through a symbolic Cholesky factor."""
    A = ca.SX.sym("I", n, n)
    L = ca.SX.zeros(n, n)
    for j in range(n):
        s = A[j, j] - sum(L[j, k] ** 2 for k in range(j))
        L[j, j] = ca.sqrt(s)
        for i in range(j + 1, n):
            L[i, j] = (A[i, j] - sum(L[i, k] * L[j, k] for k in range(j))) / L[j, j]
    Li = ca.SX.zeros(n, n)
    for i in range(n):
        Li[i, i] = 1 / L[i, i]
        for j in range(i):
            Li[i, j] = -sum(L[i, k] * Li[k, j] for k in range(j, i)) / L[i, i]
    logdet = 2 * sum(ca.log(L[i, i]) for i in range(n))
    return ca.Function("chol_logdet", [A], [logdet, Li])


#: power p of the smooth E-optimal surrogate (1/p) log tr I⁻ᵖ
E_POWER = 16


def symbolic_cost(criterion: str, I, T: np.ndarray | None = None, n_target: int = 1):
    """CasADi expression of the criterion of a symbolic information matrix I: d, a, target
    exactly; e by Kiefer's smooth φ_p surrogate (1/p) log tr I⁻ᵖ, p = :data:`E_POWER`
    (−log λ_min ≤ it ≤ −log λ_min + (log n)/p; tr I⁻ᵖ = ‖(I⁻¹)^(p/2)‖_F² by repeated squaring
    of I⁻¹ = L⁻ᵀ L⁻¹)."""
    n = I.shape[0]
    logdet, Li = _chol_functions(n)(I)
    if criterion == "d":
        return -logdet
    if criterion == "a":
        return ca.sumsqr(Li)
    if criterion == "target":
        return ca.trace(Li @ ca.DM(T) @ Li.T) / n_target
    if criterion == "e":
        Q = Li.T @ Li
        # scale by tr I⁻¹ (exactly undone below) so the powers stay in floating-point range
        c = ca.trace(Q)
        Qs = Q / c
        for _ in range(int(np.log2(E_POWER)) - 1):
            Qs = Qs @ Qs
        return (ca.log(ca.sumsqr(Qs)) / E_POWER + ca.log(c))
    raise ProblemError(f"criterion '{criterion}' has no smooth form")


def relaxed(M: np.ndarray, prior: np.ndarray, n: int, criterion: str = "d", ok: np.ndarray | None = None,
            T: np.ndarray | None = None, n_target: int = 1, print_level: int = 0) -> Selection:
    """Convex relaxation solved by IPOPT; rows = the n largest weights."""
    M4, Ts = _stack(M, T)
    ok = np.ones(M4.shape[1], bool) if ok is None else ok
    idx = _check(M4[0], ok, n)
    K, npar = len(idx), M4.shape[2]
    lam = ca.SX.sym("lam", K)
    f = 0
    for Mr, Tr in zip(M4, Ts):
        Mflat = ca.DM(Mr[idx].reshape(K, -1).T)  # (n_p², K)
        I = ca.DM(prior) + ca.reshape(Mflat @ lam, npar, npar)
        f = f + symbolic_cost(criterion, I, Tr, n_target) / M4.shape[0]
    opts = {"ipopt.print_level": print_level, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-8,
            "ipopt.max_iter": 200, "error_on_fail": False}
    # the exact Hessian Mᵀ ∇²f(I) M is dense K × K: quasi-Newton (exact gradient) instead
    opts["ipopt.hessian_approximation"] = "limited-memory"
    solver = ca.nlpsol("relaxed_design", "ipopt", {"x": lam, "f": f, "g": ca.sum1(lam)}, opts)
    sol = solver(x0=np.full(K, n / K), lbx=0.0, ubx=1.0, lbg=n, ubg=n)
    w = np.clip(np.array(sol["x"]).ravel(), 0.0, 1.0)
    rows = np.sort(idx[np.argsort(-w, kind="stable")[:n]])
    weights = np.zeros(M4.shape[1])
    weights[idx] = w
    return Selection(rows, design_cost(M4, prior, rows, criterion, Ts, n_target),
                     f"relaxed {criterion.upper()}-optimal (IPOPT), rounded", weights)


def optimal(M: np.ndarray, prior: np.ndarray, n: int, criterion: str = "d", ok: np.ndarray | None = None,
            T: np.ndarray | None = None, n_target: int = 1) -> Selection:
    """The designed selection: relaxed start (greedy for ``e``), then exchange."""
    start = greedy(M, prior, n, criterion, ok, T, n_target) if criterion == "e" else \
        relaxed(M, prior, n, criterion, ok, T, n_target)
    out = exchange(M, prior, start.rows, criterion, ok, T, n_target)
    out.method = f"{start.method} + exchange"
    out.weights = start.weights
    return out


def designed_rows(problem) -> np.ndarray:
    """Rows of ``problem.data`` for ``[samples] selection = "designed"``: the optimal design
    (criterion ``problem.selection.criterion``, ``count`` rows after decimation) from the
    recording's rows at the nominal θ₀ (only the inputs are used, never the measurements);
    with ``[samples] robust = R`` the pseudo-Bayesian design over R prior draws (seed 0),
    candidates the rows usable at θ₀, as ``design-experiment --robust R``."""
    from exo_opt.experiment.fisher import FisherModel, prior_draws

    sel = problem.selection
    crit = criteria.check(sel.criterion)
    fisher = FisherModel(problem)
    base = np.arange(0, problem.data.n, sel.decimate)
    pool = fisher.pool(problem.input_matrix(problem.data, base))
    T, n_t = None, 1
    if crit == "target":
        if not problem.validation_channels:
            raise ProblemError(f"{problem.name}: the target criterion needs validation channels")
        U_val = problem.input_matrix(problem.validation_data)
        U_val = U_val[:, np.linspace(0, U_val.shape[1] - 1, min(200, U_val.shape[1])).round().astype(int)]
        T, n_t = criteria.target_matrix(fisher.target_sensitivities(U_val, problem.validation_channels))
    M = pool.M
    if sel.robust:
        fishers = [FisherModel(problem, theta=th) for th in prior_draws(problem, sel.robust, 0)]
        M = np.stack([f.pool(pool.U).M for f in fishers])
        if crit == "target":
            Ts = []
            for f in fishers:
                Tj, nj = criteria.target_matrix(f.target_sensitivities(U_val, problem.validation_channels))
                Ts.append(Tj / max(nj, 1))
            T, n_t = Ts, 1
    prior = fisher.prior
    if crit == "e":   # over the directions the recording informs (criteria module docstring)
        V = criteria.informed_basis(pool.M[pool.ok].sum(axis=0))
        M, prior = criteria.reduce(M, V), criteria.reduce(prior, V)
    out = optimal(M, prior, int(sel.count), crit, pool.ok, T, n_t)
    return base[out.rows]
