"""Cable tension distribution: joint torques → cable tensions (CASPR/CAREX practice).

With cable lengths l(q) (n_c cables, n_j joints) and tensions t ≥ 0 pulling the attachment
points together, virtual work gives the joint torques τ = A(q) t with the *structure
matrix* A = −(∂l/∂q)ᵀ (n_j × n_c). A redundantly actuated arm (n_c > n_j) has a family of
tensions for each τ; the distribution picks

    minimize   ½ ‖t‖² + ½ w_r ‖t − t_prev‖²          (tension-rate term: continuity)
    subject to A t = τ,     t_lo ≤ t ≤ t_hi,   t_lo = max(t_min, pretension)

(the seed arm keeps every cable at 20 N in its human-in-charge mode, hence the pretension
floor). The equality is eliminated the null-space way (CASPR practice): with the pseudo-
inverse A⁺ = Aᵀ(AAᵀ)⁻¹, the particular solution t_p = A⁺τ and the null-space projector
P_N = I − A⁺A, every t = t_p + P_N w satisfies A t = τ exactly, and (P_N symmetric,
idempotent, P_N t_p = 0) the QP in w has box constraints only:

    minimize   ½ wᵀ((1 + w_r) P_N + ε I) w − w_r t_prevᵀ P_N w
    subject to t_lo − t_p ≤ P_N w ≤ t_hi − t_p

(about three times fewer ADMM iterations than with the equality rows). When no tension within the bounds produces τ (infeasible wrench), OSQP reports primal
infeasibility and a second QP returns the *least-violating* tensions

    minimize   ½ W ‖A t − τ‖² + ½ ε ‖t‖² + ½ w_r ‖t − t_prev‖²    subject to  t_lo ≤ t ≤ t_hi,

flagged :attr:`~exo_opt.allocation.qp.SolveStatus.INFEASIBLE` with its torque residual.
Both QPs are set up once and updated with values only (setup / update / solve).

The geometry enters only through a :class:`StructureMatrix` (``__call__(q) -> A`` and a
symbolic ``expr(q)`` for generated code), so any cable model can be plugged in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import casadi as ca
import numpy as np

from exo_opt.errors import ProblemError
from exo_opt.signals.layout import Field, Layout
from exo_opt.allocation.qp import QP, QPSettings, SolveStatus, named_vector, status_from_osqp


# Variables are scaled to O(1) by construction (qp_expr), so Ruiz equilibration on every
# matrix update is not needed (it would dominate the step time).
CABLE_QP = QPSettings(eps_abs=1e-6, eps_rel=1e-6, max_iter=2000, scaling=0, check_termination=5)


class StructureMatrix(Protocol):
    """τ = A(q) t: joints (n_j names), cables (n_c names), numeric and symbolic A."""

    joints: list[str]
    cables: list[str]

    def __call__(self, q: np.ndarray) -> np.ndarray: ...

    def expr(self, q): ...


@dataclass
class TensionLimits:
    """t_min, t_max [N] (per cable or scalar), pretension floor [N] (seed: 20 N)."""

    t_min: float | list = 0.0
    t_max: float | list = 300.0
    pretension: float = 20.0

    def bounds(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        lo = np.maximum(np.broadcast_to(np.asarray(self.t_min, float), (n,)), self.pretension)
        hi = np.broadcast_to(np.asarray(self.t_max, float), (n,)).astype(float)
        if np.any(lo > hi):
            raise ProblemError(f"tension bounds: lower {lo.tolist()} above upper {hi.tolist()}")
        return lo.copy(), hi.copy()


@dataclass
class TensionResult:
    """t: tensions [N]; status; residual: ‖A t − τ‖∞ [N·m]; tau: the torque delivered A t;
    iterations of the QP(s); used_fallback: the least-violating QP produced t."""

    t: np.ndarray
    status: SolveStatus
    residual: float
    tau: np.ndarray
    iterations: int
    used_fallback: bool


class TensionDistribution:
    """The two tension QPs for n_j joints and n_c cables (build, then :meth:`solve` per step).

    limits: :class:`TensionLimits`; rate_weight w_r [-]; fallback_weight W of the
    least-violating QP (relative to the tension terms, in the scaled variables) [1/(N·m)²];
    regularization ε [-]; tension_scale: unit of the QP variables [N]. The QP data come from one CasADi
    expression (:meth:`qp_expr`), compiled for :meth:`solve` and generated as C by the
    tension controller.
    """

    def __init__(self, n_joints: int, n_cables: int, limits: TensionLimits | None = None,
                 rate_weight: float = 0.1, fallback_weight: float = 1e4, regularization: float = 1e-3,
                 settings: QPSettings | None = None, joints: list[str] | None = None,
                 cables: list[str] | None = None, tension_scale: float = 100.0):
        from exo_opt.model.compiled import fast_function

        if n_cables <= n_joints:
            raise ProblemError(f"tension distribution needs more cables than joints ({n_cables} <= {n_joints})")
        self.nj, self.nc = int(n_joints), int(n_cables)
        self.joints = list(joints or [f"q{i + 1}" for i in range(n_joints)])
        self.cables = list(cables or [f"t{i + 1}" for i in range(n_cables)])
        self.limits = limits or TensionLimits()
        self.lo, self.hi = self.limits.bounds(self.nc)
        nj, nc = self.nj, self.nc
        self.params = Layout([
            Field("t_min", nc, self.limits.t_min, "N", labels=self.cables, doc="lower tension bound"),
            Field("t_max", nc, self.limits.t_max, "N", labels=self.cables, doc="upper tension bound"),
            Field("pretension", 1, self.limits.pretension, "N", doc="pretension floor"),
            Field("w_rate", 1, rate_weight, "-", doc="tension-rate weight"),
            Field("w_fallback", 1, fallback_weight, "N^2/(N m)^2", doc="torque-residual weight (fallback)"),
            Field("eps", 1, regularization, "-", doc="tension regularization (fallback)"),
            Field("t_scale", 1, tension_scale, "N", doc="tension unit of the QP variables"),
        ], "tension parameter")
        self.par = self.params.vector()
        self.tension_scale = float(tension_scale)
        self.settings = settings or CABLE_QP
        self.primary = QP(nc, nc, self.settings, name="cable tensions (null space)")
        self.fallback = QP(nc, nc, self.settings, P_pattern=np.ones((nc, nc), bool),
                           A_pattern=np.eye(nc, dtype=bool), name="least-violating cable tensions")
        #: the primary QP with its equality rows (patterns only; the dense active-set form)
        self.direct = QP(nc, nj + nc, self.settings, P_pattern=np.eye(nc, dtype=bool),
                         A_pattern=np.vstack([np.ones((nj, nc), bool), np.eye(nc, dtype=bool)]),
                         name="cable tensions (equality rows)")
        As, ts, tp, ps = (ca.SX.sym("A", nj, nc), ca.SX.sym("tau", nj), ca.SX.sym("t_prev", nc),
                          ca.SX.sym("par", self.params.size))
        self.qp_function = ca.Function("tension_qps", [As, ts, tp, ps], self.qp_expr(As, ts, tp, self.params.split(ps)))
        data = self.qp_function(As, ts, tp, ps)
        self._primary_data = fast_function(ca.Function("tension_qp", [As, ts, tp, ps], data[:5] + data[10:]))
        self._fallback_data = fast_function(ca.Function("tension_qp_fallback", [As, ts, tp, ps], data[5:10]))
        rng = np.random.default_rng(0)  # a generic full-rank structure for the setup data
        A0 = 0.05 * np.hstack([np.eye(nj), -np.ones((nj, nc - nj)) / nj]) + 0.005 * rng.standard_normal((nj, nc))
        self.t_prev = self.lo.copy()
        self.primary.setup_values(*self._primary_data(A0, np.zeros(nj), self.t_prev, self.par)[:5])
        self.fallback.setup_values(*self._fallback_data(A0, np.zeros(nj), self.t_prev, self.par))

    # ---------------------------------------------------------------- QP data
    def qp_expr(self, A, tau, t_prev, P: dict) -> list:
        """Both QPs' data in pattern order as CasADi expressions, [Px, q, Ax, l, u] of the
        null-space primary QP, the same of the fallback QP, then t_p and P_N (module
        docstring); tensions in the scaled unit z = t / t_scale (the rows and bounds are
        then O(1) and OSQP needs no equilibration)."""
        nc = self.nc
        ts = P["t_scale"]
        lo = ca.fmax(P["t_min"], P["pretension"]) / ts
        hi = P["t_max"] / ts
        As, zp = A * ts, t_prev / ts
        Ap = As.T @ ca.solve(As @ As.T, ca.DM.eye(self.nj))
        tp = Ap @ tau
        PN = ca.DM.eye(nc) - Ap @ As
        prim = [(1 + P["w_rate"]) * PN + P["eps"] * ca.DM.eye(nc), -P["w_rate"] * (PN @ zp), PN, lo - tp, hi - tp]
        Pf = P["w_fallback"] * (As.T @ As) + (P["eps"] + P["w_rate"]) * ca.DM.eye(nc)
        fb = [Pf, -P["w_fallback"] * (As.T @ tau) - P["w_rate"] * zp, ca.DM.eye(nc), lo, hi]
        out = []
        for qp, (Pm, qv, Am, l, u) in ((self.primary, prim), (self.fallback, fb)):
            out += [ca.vertcat(*[Pm[int(i), int(j)] for i, j in zip(qp.P_rows, qp.P_cols)]), qv,
                    ca.vertcat(*[Am[int(i), int(j)] for i, j in zip(qp.A_rows, qp.A_cols)]), l, u]
        return out + [tp, ca.vec(PN)]

    def direct_qp_expr(self, A, tau, t_prev, P: dict) -> list:
        """The primary QP written with its equality rows, in the scaled tensions z = t / t_s
        and in the pattern order of :attr:`direct` — for an exact (active-set) solver, which
        needs neither the null-space projection nor its regularization:

            minimize   ½ (1 + w_r) ‖z‖² − w_r z_prevᵀ z
            subject to (t_s A) z = τ,   t_lo / t_s ≤ z ≤ t_hi / t_s

        (rows: the n_j torque equalities, then the n_c tension bounds). Returns
        [Px, q, Ax, l, u]; the least-violating QP is the one of :meth:`qp_expr`."""
        nc = self.nc
        ts = P["t_scale"]
        lo = ca.fmax(P["t_min"], P["pretension"]) / ts
        hi = P["t_max"] / ts
        As = A * ts
        Pm = (1 + P["w_rate"]) * ca.DM.eye(nc)
        Am = ca.vertcat(As, ca.DM.eye(nc))
        qp = self.direct
        return [ca.vertcat(*[Pm[int(i), int(j)] for i, j in zip(qp.P_rows, qp.P_cols)]), -P["w_rate"] * t_prev / ts,
                ca.vertcat(*[Am[int(i), int(j)] for i, j in zip(qp.A_rows, qp.A_cols)]),
                ca.vertcat(tau, lo), ca.vertcat(tau, hi)]

    # ------------------------------------------------------------------ solve
    def solve(self, A: np.ndarray, tau, t_prev: np.ndarray | None = None) -> TensionResult:
        """Tensions for joint torques ``tau`` (array in :attr:`joints` order or dict) with
        structure matrix A (n_j × n_c); warm start and rate term from the previous solve."""
        A = np.asarray(A, dtype=float)
        if A.shape != (self.nj, self.nc):
            raise ProblemError(f"structure matrix is {A.shape}, expected ({self.nj}, {self.nc})")
        if not (isinstance(tau, np.ndarray) and tau.shape == (self.nj,)):
            tau = named_vector(tau, self.joints, "joint")
        tp = self.t_prev if t_prev is None else np.asarray(t_prev, dtype=float)
        if not np.isfinite(A.sum() + tau.sum()):  # NaN / inf anywhere
            return TensionResult(tp.copy(), SolveStatus.INVALID_INPUT, float("nan"), A @ tp, 0, False)
        d = self._primary_data(A, tau, tp, self.par)
        self.primary.update_values(*d[:5], checked=True)
        w, st, it = self.primary.raw_solve()
        x = d[5] + d[6].reshape(self.nc, self.nc) @ w
        status, used_fb = status_from_osqp(st), False
        if status == SolveStatus.INFEASIBLE:
            self.fallback.update_values(*self._fallback_data(A, tau, tp, self.par), checked=True)
            x, st2, it2 = self.fallback.raw_solve()
            it += it2
            used_fb = True
            status = SolveStatus.INFEASIBLE if status_from_osqp(st2) in (SolveStatus.SOLVED, SolveStatus.INACCURATE) \
                else SolveStatus.FAILED
        t = np.minimum(np.maximum(x * self.tension_scale if status != SolveStatus.FAILED else tp, self.lo), self.hi)
        At = A @ t
        self.t_prev = t
        return TensionResult(t, status, float(np.max(np.abs(At - tau))), At, int(it), used_fb)

    def reset(self) -> None:
        self.t_prev = self.lo.copy()

    def __repr__(self) -> str:
        return (f"TensionDistribution({self.nj} joints, {self.nc} cables, t in [{self.lo.min():g}, "
                f"{self.hi.max():g}] N; {self.primary!r}; {self.fallback!r})")


def achievable_torque(A: np.ndarray, direction: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[float, float]:
    """Largest s ≥ 0 with A t = s·d for some lo ≤ t ≤ hi, and the largest in −d (returned
    negative): an LP per sign (scipy HiGHS). NaN when even s = 0 is infeasible."""
    from scipy.optimize import linprog

    nc = A.shape[1]
    d = np.asarray(direction, dtype=float)
    out = []
    for sign in (1.0, -1.0):
        c = np.zeros(nc + 1)
        c[-1] = -1.0
        Aeq = np.hstack([A, -sign * d[:, None]])
        res = linprog(c, A_eq=Aeq, b_eq=np.zeros(A.shape[0]),
                      bounds=[*zip(lo, hi), (0, None)], method="highs")
        out.append(sign * float(res.x[-1]) if res.status == 0 else (np.inf * sign if res.status == 3 else np.nan))
    return out[0], out[1]
