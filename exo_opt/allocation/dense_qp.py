"""Dense dual active-set QP for the small allocation problems, in C (compiled once, ctypes).

    minimize   ½ xᵀ H x + fᵀ x
    subject to A_e x = b_e,   lo ≤ x ≤ hi          (n ≤ 16 variables, H ≻ 0)

The method is the dual active-set method of Goldfarb and Idnani (1983): start from the
minimizer on the equality rows plus the bounds active at the previous solution (warm
start; bounds with negative multipliers are dropped until the start is dual feasible), then
repeatedly take the most violated bound p and move along the primal direction
z = H⁻¹(n_p − N r), r = (NᵀH⁻¹N)⁻¹NᵀH⁻¹n_p (N: active normals) with the multipliers
u ← u − t r, u_p ← u_p + t; a step is cut where an active bound's multiplier reaches zero
(that bound leaves), and when n_p depends on the active normals only the multipliers move
(no bound can leave: primal infeasible). For the sizes of a control loop (6 cables, 4
joints: at most 6 active rows) every factorization is recomputed densely — a few hundred
flops — which is cheaper than updating one. The source is ``exo_opt/allocation/c/`` (own
code); :func:`library` compiles it once per content into ``$EXO_OPT_CACHE``.

:class:`DenseQP` is the generic solver (setup / solve with a warm-start active set);
:class:`ActiveSetQP` the same method for general inequality rows ``l ≤ A x ≤ u`` (each row
two half-spaces), with the factor of a constant Hessian kept between solves, the OSQP
shape (values in an OSQP :class:`~exo_opt.allocation.qp.QP`'s pattern order) and a fixed
iteration cap that is reported as a failure — the solver of the finger controller step;
:class:`ActiveSetTensions` is the cable tension distribution of
:class:`~exo_opt.allocation.cable.TensionDistribution` with the equality rows kept
(``A t = τ`` exact, no null-space projection) solved by this method, and the same
least-violating QP when the wrench is infeasible; its whole step (scaling, both QPs,
clipping, torque residual) is one C call.
"""

from __future__ import annotations

import ctypes
import hashlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from exo_opt.allocation.cable import TensionDistribution, TensionResult
from exo_opt.allocation.qp import QP, SolveStatus, named_vector
from exo_opt.errors import ProblemError

C_DIR = Path(__file__).resolve().parent / "c"
SOURCES = [C_DIR / "dense_qp.c", C_DIR / "tension_dqp.c", C_DIR / "dense_qp_ineq.c"]
#: the general-inequality solver alone (what generated controllers compile in) and the header it includes
INEQ_SOURCE = C_DIR / "dense_qp_ineq.c"
HEADERS = [C_DIR / "dense_chol.h"]
NMAX = 16
MMAX = 64

#: C return value → SolveStatus of :meth:`DenseQP.solve`
DQP_STATUS = {0: SolveStatus.SOLVED, 1: SolveStatus.INFEASIBLE, 2: SolveStatus.INACCURATE, 3: SolveStatus.FAILED}

_STATUS = tuple(SolveStatus(k) for k in range(5))
_dp = ctypes.POINTER(ctypes.c_double)
_ip = ctypes.POINTER(ctypes.c_int)


@lru_cache(maxsize=None)
def library() -> ctypes.CDLL:
    """The compiled solver library (built once per source content, cached on disk)."""
    import os
    import tempfile

    from exo_opt.model.compiled import cache_dir, compile_shared

    h = hashlib.sha1()
    for s in SOURCES + HEADERS:
        h.update(s.read_bytes())
    lib = cache_dir() / f"dense_qp_{h.hexdigest()[:16]}.so"
    if not lib.exists():
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=cache_dir())
        os.close(fd)
        try:
            compile_shared([str(s) for s in SOURCES], Path(tmp))
            os.replace(tmp, lib)
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)
    cdll = ctypes.CDLL(str(lib))
    cdll.exo_dqp_solve.argtypes = [ctypes.c_int, ctypes.c_int, _dp, _dp, _dp, _dp, _dp, _dp, _dp, _ip,
                                   ctypes.c_int, ctypes.c_double, _ip]
    cdll.exo_dqp_solve.restype = ctypes.c_int
    cdll.exo_tension_solve.argtypes = [ctypes.c_int, ctypes.c_int] + [ctypes.c_void_p] * 12
    cdll.exo_tension_solve.restype = ctypes.c_int
    cdll.exo_tension_packed.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    cdll.exo_tension_packed.restype = ctypes.c_int
    cdll.exo_tension_time_run.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_long, ctypes.c_long, _dp, _dp,
                                          _dp, _dp, _dp]
    cdll.exo_tension_time_run.restype = ctypes.c_double
    vp = ctypes.c_void_p
    cdll.exo_dqpg_size.restype = ctypes.c_long
    cdll.exo_dqpg_init.argtypes = [vp, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_double]
    cdll.exo_dqpg_pattern.argtypes = [vp, ctypes.c_int, vp, vp, ctypes.c_int, vp, vp]
    cdll.exo_dqpg_reset.argtypes = [vp]
    cdll.exo_dqpg_reset.restype = None
    cdll.exo_dqpg_iterations.argtypes = [vp]
    cdll.exo_dqpg_active.argtypes = [vp]
    cdll.exo_dqpg_active.restype = vp
    for fn in (cdll.exo_dqpg_solve, cdll.exo_dqpg_solve_values):
        fn.argtypes = [vp] * 8
        fn.restype = ctypes.c_int
    cdll.exo_dqpg_solve_report.argtypes = [vp] * 10
    cdll.exo_dqpg_solve_report.restype = ctypes.c_int
    cdll.exo_dqpg_program_step.argtypes = [vp, vp, vp, ctypes.c_int, vp, vp, vp, vp]
    cdll.exo_dqpg_program_step.restype = ctypes.c_int
    return cdll


def _ptr(a: np.ndarray, kind=_dp):
    return a.ctypes.data_as(kind)


class DenseQP:
    """A dense QP with n variables and m_e equality rows (sizes fixed at construction).

    :meth:`solve` takes the data in SI units of the caller (H: n×n, f: n, A_e: m_e×n, b_e,
    lo, hi: n) and warm-starts from the active bounds of the previous solve
    (:attr:`active`: 0 free, 1 lower, 2 upper). tol: bound violation accepted [units of x];
    max_iter: active-set changes per solve.
    """

    def __init__(self, n: int, n_eq: int, tol: float = 1e-9, max_iter: int = 100):
        if not (1 <= n <= NMAX and 0 <= n_eq <= n):
            raise ProblemError(f"dense QP: need 1 <= n <= {NMAX} and 0 <= equality rows <= n, got n={n}, m_e={n_eq}")
        self.n, self.n_eq, self.tol, self.max_iter = int(n), int(n_eq), float(tol), int(max_iter)
        self.active = np.zeros(n, dtype=np.intc)
        self.iterations = 0
        self._lib = library()
        self._it = ctypes.c_int(0)

    def solve(self, H, f, A_eq, b_eq, lo, hi) -> tuple[np.ndarray, SolveStatus]:
        """(x, status) of the QP in the module docstring."""
        n, me = self.n, self.n_eq
        H = np.ascontiguousarray(H, dtype=float).reshape(n, n)
        f = np.ascontiguousarray(f, dtype=float).reshape(n)
        Ae = np.ascontiguousarray(A_eq, dtype=float).reshape(me, n) if me else np.zeros((1, n))
        be = np.ascontiguousarray(b_eq, dtype=float).reshape(me) if me else np.zeros(1)
        lo = np.ascontiguousarray(np.broadcast_to(lo, (n,)), dtype=float)
        hi = np.ascontiguousarray(np.broadcast_to(hi, (n,)), dtype=float)
        if np.any(lo > hi):
            raise ProblemError("dense QP: a lower bound is above its upper bound")
        x = np.zeros(n)
        st = self._lib.exo_dqp_solve(n, me, _ptr(H), _ptr(f), _ptr(Ae), _ptr(be), _ptr(lo), _ptr(hi), _ptr(x),
                                     _ptr(self.active, _ip), self.max_iter, self.tol, ctypes.byref(self._it))
        self.iterations = int(self._it.value)
        return x, DQP_STATUS[st]

    def reset(self) -> None:
        self.active[:] = 0


class ActiveSetTensions(TensionDistribution):
    """:class:`~exo_opt.allocation.cable.TensionDistribution` (same parameters, bounds and
    result) solved by the dense active-set method in C (module docstring).

    The primary QP is the one of the cable module written with its equality rows,
    ``min ½‖t‖² + ½ w_r‖t − t_prev‖²  s.t.  A t = τ, t_lo ≤ t ≤ t_hi`` (no regularization
    needed), in the scaled tensions t / t_scale; the least-violating QP is the same as
    there. Warm start: the active bounds of the previous sample.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        P = self.params.unpack(self.par)
        self._par = np.array([P["w_rate"][0], P["w_fallback"][0], P["eps"][0], P["t_scale"][0]])
        self._lib = library()
        nj, nc = self.nj, self.nc
        # one packed double and one int buffer (layout in tension_dqp.c); named views into them
        self._d = np.zeros(nj * nc + nj + nc + 4 + 4 * nc + nj + 1)
        self._i = np.zeros(3 + 2 * nc, np.intc)
        self._i[:2] = nj, nc
        o = np.cumsum([0, nj * nc, nj, nc, 4, nc, nc, nc, nj, 1])
        d = self._d
        self._A, self._tau, self._tp = d[o[0]:o[1]].reshape(nj, nc), d[o[1]:o[2]], d[o[2]:o[3]]
        d[o[3]:o[4]], d[o[4]:o[5]], d[o[5]:o[6]] = self._par, self.lo, self.hi
        self._t, self._tau_out, self._res = d[o[6]:o[7]], d[o[7]:o[8]], d[o[8]:o[9]]
        self._ws0, self._ws1, self._it = self._i[2:2 + nc], self._i[2 + nc:2 + 2 * nc], self._i[2 + 2 * nc:]
        self._tp[:] = self.lo
        self._solve = self._lib.exo_tension_packed
        self._args = (ctypes.c_void_p(self._d.ctypes.data), ctypes.c_void_p(self._i.ctypes.data))

    @classmethod
    def like(cls, dist: TensionDistribution) -> "ActiveSetTensions":
        """The same distribution (sizes, names, limits, weights) with this solver."""
        P = dist.params.unpack(dist.par)
        return cls(dist.nj, dist.nc, dist.limits, rate_weight=float(P["w_rate"][0]),
                   fallback_weight=float(P["w_fallback"][0]), regularization=float(P["eps"][0]),
                   joints=dist.joints, cables=dist.cables, tension_scale=dist.tension_scale)

    def solve(self, A: np.ndarray, tau, t_prev: np.ndarray | None = None) -> TensionResult:
        """Tensions [N] for joint torques ``tau`` [N·m] with structure matrix A (n_j × n_c) [m]."""
        if not (isinstance(A, np.ndarray) and A.shape == (self.nj, self.nc)):
            A = np.asarray(A, dtype=float)
            if A.shape != (self.nj, self.nc):
                raise ProblemError(f"structure matrix is {A.shape}, expected ({self.nj}, {self.nc})")
        if not (isinstance(tau, np.ndarray) and tau.shape == (self.nj,)):
            tau = named_vector(tau, self.joints, "joint")
        if t_prev is not None:
            self._tp[:] = t_prev
        self._A[:] = A
        self._tau[:] = tau
        st = self._solve(*self._args)  # NaN / inf input: status INVALID_INPUT, t_prev held
        t = self._t.copy()
        self.t_prev = t
        return TensionResult(t, _STATUS[st], float(self._res[0]), self._tau_out.copy(), int(self._it[0]), st == 1)

    def reset(self) -> None:
        super().reset()
        self._tp[:] = self.lo
        self._ws0[:] = 0
        self._ws1[:] = 0

    def time_sequence(self, U: np.ndarray, repeats: int = 10) -> tuple[float, np.ndarray]:
        """(seconds per QP, tensions [N] of the last pass) for the sequence U (rows: A
        column-major, then τ — the tension controller's inputs), solved and timed in C from
        t_prev = t_lo."""
        U = np.ascontiguousarray(np.atleast_2d(U), dtype=float)
        if U.shape[1] != self.nj * self.nc + self.nj:
            raise ProblemError(f"tension sequence: {self.nj * self.nc + self.nj} columns expected, got {U.shape[1]}")
        T = np.zeros((U.shape[0], self.nc))
        par = np.ascontiguousarray(self._par)
        s = self._lib.exo_tension_time_run(self.nj, self.nc, U.shape[0], int(repeats), _ptr(U), _ptr(par),
                                           _ptr(self.lo), _ptr(self.hi), _ptr(T))
        return float(s), T

    def __repr__(self) -> str:
        return (f"ActiveSetTensions({self.nj} joints, {self.nc} cables, t in [{self.lo.min():g}, "
                f"{self.hi.max():g}] N; dense dual active set in C)")


class _Call(ctypes.Structure):
    _fields_ = [("fn", ctypes.c_void_p), ("arg", ctypes.c_void_p), ("res", ctypes.c_void_p), ("iw", ctypes.c_void_p),
                ("w", ctypes.c_void_p)]


def program_step(pre, qps: list["ActiveSetQP"], data: list[np.ndarray], z: np.ndarray, status: np.ndarray, post):
    """A zero-argument controller step in one C call: ``pre`` and ``post`` are compiled
    functions on bound buffers (:meth:`~exo_opt.model.compiled.CompiledFunction.c_call`),
    ``data`` the five QP arrays per QP (pre's outputs), z and status the buffers post reads.
    Returns 0, or -1 if a generated function reports an error."""
    lib = library()
    calls = (_Call(*pre.c_call()), _Call(*post.c_call()))
    works = (ctypes.c_void_p * len(qps))(*[q.work_address for q in qps])
    ptrs = (ctypes.c_void_p * len(data))(*[d.ctypes.data for d in data])
    y = np.zeros(MMAX)
    args = (ctypes.addressof(calls[0]), ctypes.addressof(works), ctypes.addressof(ptrs), len(qps), z.ctypes.data,
            y.ctypes.data, status.ctypes.data, ctypes.addressof(calls[1]))
    fn = lib.exo_dqpg_program_step

    def step(_keep=(pre, post, qps, data, z, status, calls, works, ptrs, y)) -> int:  # the buffers live with it
        return fn(*args)

    return step


#: C status of :class:`ActiveSetQP` → SolveStatus
DQPG_STATUS = {0: SolveStatus.SOLVED, 1: SolveStatus.INFEASIBLE, 2: SolveStatus.FAILED, 3: SolveStatus.FAILED,
               4: SolveStatus.INVALID_INPUT}
#: C status of :class:`ActiveSetQP` → the OSQP status value a :class:`~exo_opt.control.program.StepProgram`
#: reports for its QPs (solved 1, primal infeasible 3, iteration cap / failure / bad data: unsolved 11)
DQPG_OSQP_STATUS = {0: 1, 1: 3, 2: 11, 3: 11, 4: 11}


@dataclass(frozen=True)
class ActiveSetSettings:
    """Settings of :class:`ActiveSetQP`: max_iter: active-set changes per solve (a fixed cap
    that bounds the worst-case time; reaching it is a failure, not an approximate answer);
    tol: violation of a row accepted at the solution [units of that row]."""

    max_iter: int = 50
    tol: float = 1e-9


@dataclass
class ActiveSetSolution:
    """x: primal solution; y: row multipliers (OSQP's sign: Hx + f + Aᵀy = 0, y > 0 at an
    upper bound); status; code: the C status (0 solved, 1 infeasible, 2 iteration cap,
    3 H not positive definite / dependent equalities, 4 invalid data); iterations: active-set
    changes."""

    x: np.ndarray
    y: np.ndarray
    status: SolveStatus
    code: int
    iterations: int


class ActiveSetQP:
    """Dense QP with general inequality rows, solved by the dual active-set method in C:

        minimize   ½ xᵀ H x + fᵀ x
        subject to l ≤ A x ≤ u        (n ≤ 16 variables, m ≤ 64 rows, H ≻ 0)

    Goldfarb–Idnani (1983) on the 2m half-spaces a_iᵀx ≥ l_i and −a_iᵀx ≥ −u_i (a row with
    l_i = u_i is an equality, always active; a bound beyond ±1e19 is absent): from the
    minimizer on the rows active at the previous solve (warm start, dropped until dual
    feasible) add the most violated half-space, stepping along z = H⁻¹n_p − H⁻¹N r and
    dropping a row whose multiplier reaches zero; n_p dependent on the active normals with
    no row to drop means primal infeasible. H⁻¹ (Cholesky) is computed only when H changes
    (compared entry by entry), so a constant Hessian is factorized once. The shape is
    OSQP's: built with fixed sizes (optionally the sparsity patterns of an OSQP
    :class:`~exo_opt.allocation.qp.QP`, for values in its order), then :meth:`solve` /
    :meth:`solve_values` per step; :attr:`active` is the warm start (0 inactive, 1 lower,
    2 upper, 3 equality).
    """

    def __init__(self, n: int, m: int, settings: ActiveSetSettings | None = None, name: str = "qp"):
        if not (1 <= n <= NMAX and 0 <= m <= MMAX):
            raise ProblemError(f"{name}: the dense active-set QP needs 1 <= n <= {NMAX} variables and "
                               f"0 <= m <= {MMAX} rows, got n={n}, m={m}")
        self.n, self.m, self.name = int(n), int(m), name
        self.settings = settings or ActiveSetSettings()
        self._lib = library()
        self._work = np.zeros(int(self._lib.exo_dqpg_size()) // 8 + 1)
        self._wp = self._work.ctypes.data
        if self._lib.exo_dqpg_init(self._wp, self.n, self.m, int(self.settings.max_iter), float(self.settings.tol)):
            raise ProblemError(f"{name}: invalid active-set settings {self.settings}")
        active = ctypes.cast(self._lib.exo_dqpg_active(self._wp), _ip)
        self.active = np.ctypeslib.as_array(active, shape=(MMAX,))[:self.m]
        self.x = np.zeros(self.n)
        self.y = np.zeros(max(self.m, 1))
        self._px, self._py = self.x.ctypes.data, self.y.ctypes.data
        self.pattern = None

    @classmethod
    def like(cls, qp: QP, settings: ActiveSetSettings | None = None) -> "ActiveSetQP":
        """The same problem as an OSQP :class:`~exo_opt.allocation.qp.QP` (sizes and patterns)."""
        self = cls(qp.n, qp.m, settings, name=qp.name)
        self.pattern = tuple(np.ascontiguousarray(v, dtype=np.int64) for v in (qp.P_rows, qp.P_cols, qp.A_rows,
                                                                                 qp.A_cols))
        Pr, Pc, Ar, Ac = self.pattern
        if self._lib.exo_dqpg_pattern(self._wp, len(Pr), Pr.ctypes.data, Pc.ctypes.data, len(Ar), Ar.ctypes.data,
                                      Ac.ctypes.data):
            raise ProblemError(f"{qp.name}: sparsity pattern does not fit {qp.n} variables and {qp.m} rows")
        return self

    def _result(self, code: int) -> ActiveSetSolution:
        return ActiveSetSolution(self.x.copy(), self.y[:self.m].copy(), DQPG_STATUS[code], code, self.iterations)

    def solve(self, H, f, A, l, u) -> ActiveSetSolution:
        """Solve with dense data: H (n×n) [1/units² of the objective], f (n), A (m×n), l, u (m)."""
        n, m = self.n, self.m
        H = np.ascontiguousarray(H, dtype=float).reshape(n, n)
        f = np.ascontiguousarray(f, dtype=float).reshape(n)
        A = np.ascontiguousarray(A, dtype=float).reshape(m, n) if m else np.zeros((1, n))
        l = np.ascontiguousarray(np.broadcast_to(l, (m,)), dtype=float)
        u = np.ascontiguousarray(np.broadcast_to(u, (m,)), dtype=float)
        if np.any(l > u):
            k = int(np.flatnonzero(l > u)[0])
            raise ProblemError(f"{self.name}: lower bound above upper bound in row {k} ({l[k]:.6g} > {u[k]:.6g})")
        code = self._lib.exo_dqpg_solve(self._wp, H.ctypes.data, f.ctypes.data, A.ctypes.data, l.ctypes.data,
                                        u.ctypes.data, self._px, self._py)
        return self._result(code)

    def solve_values(self, Px, q, Ax, l, u) -> ActiveSetSolution:
        """Solve with P (upper triangle) and A as values in the pattern order of :meth:`like`."""
        if self.pattern is None:
            raise ProblemError(f"{self.name}: values in pattern order need a QP built with ActiveSetQP.like")
        Px, q, Ax, l, u = (np.ascontiguousarray(v, dtype=float).reshape(-1) for v in (Px, q, Ax, l, u))
        for nm, v, size in (("P", Px, len(self.pattern[0])), ("q", q, self.n), ("A", Ax, len(self.pattern[2])),
                            ("l", l, self.m), ("u", u, self.m)):
            if v.shape != (size,):
                raise ProblemError(f"{self.name}: {nm} has {v.size} values, expected {size}")
        return self._result(self.raw_solve_values(Px, q, Ax, l, u))

    def raw_solve_values(self, Px, q, Ax, l, u) -> int:
        """C status of a solve with contiguous float64 arrays in pattern order (no checks,
        no copies: the hot path of a controller step); the solution is in :attr:`x`."""
        return self._lib.exo_dqpg_solve_values(self._wp, Px.ctypes.data, q.ctypes.data, Ax.ctypes.data,
                                               l.ctypes.data, u.ctypes.data, self._px, self._py)

    def bind_values(self, Px, q, Ax, l, u, x: np.ndarray, status: np.ndarray, k: int, n_qp: int):
        """A zero-argument solve on fixed float64 buffers (pattern order) for a controller
        step: the solution goes to ``x``, the OSQP status value (solved 1, primal infeasible 3,
        otherwise unsolved 11) to ``status[k]`` and the iterations to ``status[n_qp + k]``;
        returns the C status. The buffers must stay alive with the callable (it holds them)."""
        for v in (Px, q, Ax, l, u, x, status):
            if not (isinstance(v, np.ndarray) and v.dtype == np.float64 and v.flags.c_contiguous):
                raise ProblemError(f"{self.name}: bound QP data must be contiguous float64 arrays")
        if x.size != self.n or not 0 <= k < n_qp or status.size < 2 * n_qp:
            raise ProblemError(f"{self.name}: bound solution or status buffer has the wrong size")
        fn = self._lib.exo_dqpg_solve_report
        args = (self._wp, Px.ctypes.data, q.ctypes.data, Ax.ctypes.data, l.ctypes.data, u.ctypes.data,
                x.ctypes.data, self._py, status.ctypes.data + 8 * k, status.ctypes.data + 8 * (n_qp + k))

        def solve(_keep=(Px, q, Ax, l, u, x, status)) -> int:   # _keep: the buffers live with the callable
            return fn(*args)

        return solve

    def update_values(self, Px, q, Ax, l, u, checked: bool = False) -> None:
        """The data of the next :meth:`raw_solve` in pattern order (the interface of
        :meth:`QP.update_values <exo_opt.allocation.qp.QP.update_values>`)."""
        self._data = tuple(np.ascontiguousarray(v, dtype=float).reshape(-1) for v in (Px, q, Ax, l, u))

    def raw_solve(self) -> tuple[np.ndarray, int, int]:
        """(x, OSQP status value, iterations) of the data of :meth:`update_values` (the
        interface of :meth:`QP.raw_solve <exo_opt.allocation.qp.QP.raw_solve>`)."""
        code = self.raw_solve_values(*self._data)
        return self.x.copy(), DQPG_OSQP_STATUS[code], self.iterations

    @property
    def work_address(self) -> int:
        """Address of the C workspace (for :func:`program_step`)."""
        return self._wp

    @property
    def iterations(self) -> int:
        return int(self._lib.exo_dqpg_iterations(self._wp))

    def reset(self) -> None:
        """Forget the warm start and the factor of H."""
        self._lib.exo_dqpg_reset(self._wp)

    def __repr__(self) -> str:
        return f"ActiveSetQP({self.name}: n={self.n}, m={self.m}; dense dual active set in C)"


__all__ = ["DenseQP", "ActiveSetTensions", "ActiveSetQP", "ActiveSetSettings", "ActiveSetSolution", "library",
           "DQP_STATUS", "DQPG_STATUS", "DQPG_OSQP_STATUS", "INEQ_SOURCE", "program_step"]
