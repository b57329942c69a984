"""Fixed-size controller steps: one definition, run from Python or as generated C.

A controller is a :class:`StepProgram`, a discrete-time map

    (y_k, x_{k+1}) = step(u_k, x_k, par)

with u the measurements (and setpoints) of one sample, x the controller state, par the
tunable parameters (gains, model constants, limits — recomputed from in every step, so a
gain change needs no regeneration) and y the commands plus diagnostics. All four are flat
float vectors described by a :class:`Layout` (named fields with units). A step is

    1. ``pre(u, x, par) -> (P_x, q, A_x, l, u)`` for each QP, then ``aux``   (CasADi)
    2. the QPs, solved as a *fallback chain*: QP k+1 runs only when QP k reports primal
       infeasibility (e.g. hard wrench equality, then least-violating) — by OSQP, or, for a
       program with ``qp_solver = "active_set"`` (small dense QPs), by the dense dual
       active-set method (:class:`~exo_opt.allocation.dense_qp.ActiveSetQP`, exact, warm-
       started from the previous active set); either way s reports OSQP's status values
    3. ``post(u, x, par, aux, z, s) -> (y, x_next)``                          (CasADi)
       with z the primal solution of the last QP solved and s = [OSQP status of each QP
       (−1: not run), iterations of each QP]
    4. if any measurement is NaN or infinite, steps 1-3 are skipped and
       ``safe(x, par) -> (y, x_next)`` holds a safe output and raises a flag.

Controllers without an allocation QP have no ``pre`` and an empty QP list.

:class:`PythonStep` runs a program in Python (the CasADi parts through
:mod:`exo_opt.model.compiled`, the QPs with osqp-python or the dense active-set solver);
:mod:`exo_opt.control.codegen` emits the same program as C (CasADi code generation + OSQP
embedded code generation or the dense active-set solver's source + a small glue file), built with the system compiler, whose outputs agree with :class:`PythonStep`
on the same input sequence.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from exo_opt.allocation.qp import QP
from exo_opt.model.compiled import fast_function
from exo_opt.errors import ProblemError
from exo_opt.signals.layout import Layout

#: QP solvers a program may use (see :attr:`StepProgram.qp_solver`)
QP_SOLVERS = ("osqp", "active_set")


@dataclass
class StepProgram:
    """A controller step as CasADi functions plus OSQP QPs (see module docstring).

    name: C identifier prefix; inputs/state/params/outputs: layouts; post, safe, pre:
    CasADi functions with the signatures of the module docstring; qps: set-up QPs of the
    fallback chain (all with the same number of variables); x0, par0: initial state and
    default parameters; flags: meaning of the bits of the ``flags`` output; qp_solver:
    ``"osqp"`` or ``"active_set"`` (dense, n ≤ 16 variables and m ≤ 64 rows per QP).
    """

    name: str
    inputs: Layout
    state: Layout
    params: Layout
    outputs: Layout
    post: ca.Function
    safe: ca.Function
    pre: ca.Function | None = None
    qps: list[QP] = field(default_factory=list)
    x0: np.ndarray | None = None
    par0: np.ndarray | None = None
    flags: dict[int, str] = field(default_factory=dict)
    qp_solver: str = "osqp"

    def __post_init__(self):
        if not self.name.isidentifier():
            raise ProblemError(f"controller name '{self.name}' is not a C identifier")
        self.x0 = self.state.vector() if self.x0 is None else np.asarray(self.x0, float)
        self.par0 = self.params.vector() if self.par0 is None else np.asarray(self.par0, float)
        if self.qps:
            if self.pre is None:
                raise ProblemError(f"{self.name}: QPs need a pre function")
            ns = {qp.n for qp in self.qps}
            if len(ns) != 1:
                raise ProblemError(f"{self.name}: QPs of a fallback chain need the same size, got {ns}")
            if self.pre.n_out() != 5 * len(self.qps) + 1:
                raise ProblemError(f"{self.name}: pre must return 5 arrays per QP and aux")
        if self.qp_solver not in QP_SOLVERS:
            raise ProblemError(f"{self.name}: unknown QP solver '{self.qp_solver}' (valid: {', '.join(QP_SOLVERS)})")
        if self.qp_solver == "active_set":
            from exo_opt.allocation.dense_qp import MMAX, NMAX

            for q in self.qps:
                if q.n > NMAX or q.m > MMAX:
                    raise ProblemError(f"{self.name}: QP {q.name} has {q.n} variables and {q.m} rows; the dense "
                                       f"active-set solver takes at most {NMAX} and {MMAX} (use qp_solver = 'osqp')")
        for f, n_in in ((self.post, 6), (self.safe, 2)):
            if f.n_in() != n_in or f.n_out() != 2:
                raise ProblemError(f"{self.name}: {f.name()} has the wrong signature")

    @property
    def n_z(self) -> int:
        return self.qps[0].n if self.qps else 1

    @property
    def n_aux(self) -> int:
        return self.pre.size1_out(self.pre.n_out() - 1) if self.pre is not None else 1

    @property
    def n_status(self) -> int:
        return 2 * max(len(self.qps), 1)

    def flag_names(self, flags: int) -> list[str]:
        return [name for bit, name in sorted(self.flags.items()) if int(flags) & bit]

    def describe(self) -> dict:
        return {"name": self.name, "inputs": self.inputs.describe(), "state": self.state.describe(),
                "params": self.params.describe(), "outputs": self.outputs.describe(),
                "qps": [repr(q) for q in self.qps], "qp_solver": self.qp_solver, "flags": {str(k): v for k, v in self.flags.items()}}


def symbols(program_inputs: Layout, state: Layout, params: Layout):
    """SX symbols (u, x, par) sized by the layouts."""
    return (ca.SX.sym("u", program_inputs.size), ca.SX.sym("x", state.size), ca.SX.sym("par", params.size))


class PythonStep:
    """Run a :class:`StepProgram` from Python: ``step(u) -> y`` with the state kept inside.

    par: parameter vector (default: the program's); x0: initial state. The CasADi parts run
    as compiled C through :func:`exo_opt.model.compiled.fast_function` (CasADi VM if no compiler),
    the QPs with osqp-python on fresh workspaces (same initial state as the generated C), or
    with the dense active-set solver in C when the program says ``qp_solver = "active_set"``
    (then pre, the QP chain and post run on buffers wired once, in one ctypes call per step).
    """

    def __init__(self, program: StepProgram, par: np.ndarray | None = None, x0: np.ndarray | None = None):
        self.program = program
        self.par = np.array(program.par0 if par is None else par, dtype=float)
        if self.par.shape != (program.params.size,):
            raise ProblemError(f"{program.name}: {program.params.size} parameters expected, got {self.par.size}")
        self._x0 = np.array(program.x0 if x0 is None else x0, dtype=float)
        self._pre = fast_function(program.pre) if program.pre is not None else None
        self._post = fast_function(program.post)
        self._safe = fast_function(program.safe)
        self.active_set = program.qp_solver == "active_set" and bool(program.qps)
        if self.active_set:
            from exo_opt.allocation.dense_qp import ActiveSetQP

            self.qps = [ActiveSetQP.like(qp) for qp in program.qps]
        else:
            self.qps = [qp.fresh() for qp in program.qps]
        self._z = np.zeros(program.n_z)
        self._aux = np.zeros(program.n_aux)
        self._status = np.zeros(program.n_status)
        self.x = self._x0.copy()
        self.last_qp_iterations = 0
        self._bound = self._bind() if self.active_set else None

    def _bind(self):
        """Wire the active-set step's buffers once: pre reads (u, x, par) from this object's
        buffers, each QP reads pre's outputs and writes z and the status, post reads all of
        them in place — a step is then one C call (pre, the QP chain, post) and no argument
        copies."""
        if not all(hasattr(f, "bind_input") for f in (self._pre, self._post)):
            return None                      # CasADi VM fallback: the generic path
        self._xbuf, self._parbuf = self.x, self.par
        self._ubuf = np.zeros(self.program.inputs.size)
        self._zero_u = np.zeros(self.program.inputs.size)
        pre, post = self._pre, self._post
        for i, b in enumerate((self._ubuf, self._xbuf, self.par)):
            pre.bind_input(i, b)
            post.bind_input(i, b)
        outs = pre._out
        n = len(self.qps)
        solves = [qp.bind_values(*outs[5 * k:5 * k + 5], self._z, self._status, k, n)
                  for k, qp in enumerate(self.qps)]
        post.bind_input(3, outs[-1])
        post.bind_input(4, self._z)
        post.bind_input(5, self._status)
        from exo_opt.allocation.dense_qp import program_step

        self._one_call = program_step(pre, self.qps, outs[:5 * n], self._z, self._status, post)
        return solves

    def reset(self, x0: np.ndarray | None = None) -> None:
        """Controller state back to x0 (the QP workspaces keep their warm start)."""
        self.x = np.array(self._x0 if x0 is None else x0, dtype=float)

    def step(self, u) -> np.ndarray:
        """One control step: measurements u -> outputs y (state updated)."""
        u = np.asarray(u, dtype=float)
        if self._bound is not None and u.shape == self._ubuf.shape:
            # u·0 is exactly 0 when every entry is finite and NaN otherwise (0·inf = NaN)
            if u @ self._zero_u == 0.0:
                return self._step_active_set(u)
        if not np.all(np.isfinite(u)):
            y, self.x = self._safe(self.x, self.par)
            return y
        z, st = self._z, self._status
        if self._pre is not None:
            outs = self._pre(u, self.x, self.par)
            n = len(self.qps)
            st[:] = 0.0
            st[:n] = -1.0
            for k, qp in enumerate(self.qps):
                Px, q, Ax, lo, hi = outs[5 * k: 5 * k + 5]
                qp.update_values(Px, q, Ax, lo, hi, checked=True)
                x, s, it = qp.raw_solve()
                st[k], st[n + k] = s, it
                z = x
                if s not in (3, 4):
                    break
            aux = outs[-1]
        else:
            aux = self._aux
        y, self.x = self._post(u, self.x, self.par, aux, z, st)
        return y

    def _step_active_set(self, u: np.ndarray) -> np.ndarray:
        """:meth:`step` with the dense active-set QPs on the bound buffers (see :meth:`_bind`)."""
        if self.x is not self._xbuf:          # the state was replaced (reset, or set by the caller)
            self._xbuf[:] = self.x
            self.x = self._xbuf
        if self.par is not self._parbuf:      # new parameters assigned by the caller
            self._parbuf[:] = self.par
            self.par = self._parbuf
        self._ubuf[:] = u
        if self._one_call():                  # pre, the QP chain and post in one C call
            raise ProblemError(f"{self.program.name}: a compiled step function reported an error")
        y, xn = self._post._out
        self._xbuf[:] = xn
        return y.copy()

    def run(self, U: np.ndarray) -> np.ndarray:
        """Outputs for a sequence of measurements U (N × n_u), one step per row."""
        U = np.atleast_2d(np.asarray(U, dtype=float))
        if U.shape[1] != self.program.inputs.size:
            raise ProblemError(f"{self.program.name}: inputs have {U.shape[1]} columns, "
                               f"expected {self.program.inputs.size} ({', '.join(self.program.inputs.labels())})")
        return np.array([self.step(u) for u in U])
