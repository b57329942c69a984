"""Measurement models: predictions of recorded channels as CasADi expressions of (θ, data).

A measurement model maps the parameter vector θ and the recorded input signals U
(n_u × N, one column per sample, CSV columns named by :attr:`MeasurementModel.inputs`)
to predicted outputs Y (n_y × N, named by :attr:`MeasurementModel.outputs`):

    Y = h(θ, U, A, Z),      0 = g(θ, U, A, Z)

* A (n_a × N) is numeric auxiliary data the model computes once per solve from the
  starting θ (e.g. the closure guesses of an unrolled Newton closure); it enters the NLP as
  a parameter.
* Z (n_z × N) are latent per-sample decision variables (e.g. the dependent coordinates of a
  closed chain in the *simultaneous* formulation) tied by the equality constraints g.

:attr:`MeasurementModel.pointwise` says whether sample k's prediction depends on column k
only (kinematic snapshots: the engine may then evaluate the selected rows alone) or on
the whole time series (dynamics, backlash memory, delays: the engine evaluates the whole
recording and selects rows in the cost).

To write a new model, subclass :class:`MeasurementModel` (define ``parameter_defaults``,
``inputs``, ``outputs``, ``symbolic`` and, if it has latent or auxiliary variables or a faster
numeric path, ``latent_guess`` / ``auxiliary`` / ``predict``), or wrap a CasADi function
with :class:`FunctionModel` (per sample) or :class:`TrajectoryModel` (whole series).
"""

from __future__ import annotations

from typing import Callable

import casadi as ca
import numpy as np

from exo_opt.errors import ClosureDidNotConverge, ProblemError, SingularConfiguration, UnknownName
from exo_opt.calibration.parameters import ParameterDefault

FORMULATIONS = ("simultaneous", "newton", "rootfinder")


class MeasurementModel:
    """Base class (see module docstring). Subclasses set the attributes below."""

    name: str = "model"
    inputs: list[str] = []
    outputs: list[str] = []
    pointwise: bool = True
    n_latent: int = 0
    n_aux: int = 0
    expandable: bool = True  # SX graph: IPOPT callbacks may be expanded
    symbol: str = "SX"
    angle_inputs: list[str] = []
    angle_outputs: list[str] = []
    output_units: dict[str, str] = {}  # SI unit per output (default: rad for angle outputs)

    def parameter_defaults(self) -> list[ParameterDefault]:
        raise NotImplementedError

    def output_unit(self, name: str) -> str:
        """SI unit of output ``name`` (``rad``, ``m``, ``N m``, ...; "" when not declared)."""
        return self.output_units.get(name) or ("rad" if name in self.angle_outputs else "")

    def symbolic(self, theta, U, A, Z):
        """(Y, G): predictions (n_y × N) and equality constraints (any shape, flattened)."""
        raise NotImplementedError

    def auxiliary(self, theta: np.ndarray, U: np.ndarray) -> np.ndarray:
        return np.zeros((self.n_aux, U.shape[1]))

    def latent_guess(self, theta: np.ndarray, U: np.ndarray) -> np.ndarray:
        return np.zeros((self.n_latent, U.shape[1]))

    def focus(self, fit_outputs: list[str]) -> "MeasurementModel":
        """The model an NLP fitting only ``fit_outputs`` needs (default: this one). Models with
        latent variables may drop those, and their constraints, that no fit output depends on."""
        return self

    def predict(self, theta: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Numeric predictions (n_y × N); NaN columns where the model cannot be evaluated."""
        if self.n_latent:
            raise NotImplementedError(f"{type(self).__name__} must implement predict()")
        N = U.shape[1]
        key = ("_pred", N)
        f = self.__dict__.get("_pred_cache", {}).get(key)
        if f is None:
            S = ca.SX if self.symbol == "SX" else ca.MX
            th = S.sym("theta", len(self.parameter_defaults()))
            Us = S.sym("U", len(self.inputs), N)
            As = S.sym("A", self.n_aux, N)
            Y, _ = self.symbolic(th, Us, As, S.zeros(0, N))
            f = ca.Function("predict", [th, Us, As], [Y])
            self.__dict__.setdefault("_pred_cache", {})[key] = f
        A = self.auxiliary(theta, U)
        return np.array(f(theta, U, A)).reshape(len(self.outputs), N)

    def output_index(self, name: str, where: str = "") -> int:
        if name not in self.outputs:
            raise UnknownName("model output", name, self.outputs, where=where or self.name)
        return self.outputs.index(name)

    _transient: tuple = ()  # attributes rebuilt after unpickling (compiled / symbolic parts)

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("_pred_cache", None)
        for k in self._transient:
            state[k] = {} if isinstance(state.get(k), dict) else None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        if "sym" in self._transient:
            from exo_opt.model.symbolic import SymbolicSystem

            self.sym = SymbolicSystem(self.system, self.inputs)


class FunctionModel(MeasurementModel):
    """Per-sample model from a CasADi function ``h(theta, u) -> y`` (mapped over samples).

    parameters: the θ components (name, nominal, bounds, prior σ) the function expects, in order.
    """

    def __init__(self, function: ca.Function, parameters: list[ParameterDefault],
                 inputs: list[str], outputs: list[str], name: str = "function"):
        self.function = function
        self._params = list(parameters)
        self.inputs, self.outputs, self.name = list(inputs), list(outputs), name
        if function.size1_in(0) != len(parameters) or function.size1_in(1) != len(inputs) \
                or function.size1_out(0) != len(outputs):
            raise ProblemError(f"{name}: function shapes ({function.size1_in(0)}, {function.size1_in(1)}) -> "
                               f"{function.size1_out(0)} do not match {len(parameters)} parameters, "
                               f"{len(inputs)} inputs, {len(outputs)} outputs")
        self.symbol = "SX" if function.is_a("SXFunction") else "MX"
        self.expandable = self.symbol == "SX"

    def parameter_defaults(self):
        return list(self._params)

    def symbolic(self, theta, U, A, Z):
        N = U.shape[1]
        Y = self.function.map(N)(ca.repmat(theta, 1, N), U)
        return Y, (ca.SX if isinstance(theta, ca.SX) else ca.MX).zeros(0, 1)


class TrajectoryModel(MeasurementModel):
    """Whole-recording model: ``build(theta, U) -> Y`` builds CasADi expressions for any N.

    Use for time series with memory (backlash, delays, dynamics): ``build`` may use
    ``mapaccum`` or explicit recursions. ``pointwise`` is False, so sample selection acts on
    the cost, not on the evaluation.
    """

    pointwise = False

    def __init__(self, build: Callable, parameters: list[ParameterDefault], inputs: list[str],
                 outputs: list[str], name: str = "trajectory", symbol: str = "SX"):
        self.build = build
        self._params = list(parameters)
        self.inputs, self.outputs, self.name, self.symbol = list(inputs), list(outputs), name, symbol
        self.expandable = symbol == "SX"

    def parameter_defaults(self):
        return list(self._params)

    def symbolic(self, theta, U, A, Z):
        Y = self.build(theta, U)
        return Y, (ca.SX if self.symbol == "SX" else ca.MX).zeros(0, 1)


def system_parameter_defaults(system) -> list[ParameterDefault]:
    """Placement parameters of a System as θ components (nominal, bounds, prior σ from the model file)."""
    return [ParameterDefault(n, float(system.p_nominal[k]), float(system.p_lower[k]),
                             float(system.p_upper[k]), float(system.p_std[k]),
                             system.parameters[k].unit or "m")
            for k, n in enumerate(system.parameter_names)]


class ClosedChainModel(MeasurementModel):
    """Coordinates of a closed chain predicted from measured independent coordinates.

    θ = the System's placement parameters; inputs U = the independent coordinates
    (measured, e.g. exoskeleton joint sensors); outputs = any tree coordinates of the closed
    configuration q = closure(U, θ) — e.g. Yun's redundant sensor z (``exo_pip_base``) for
    the fit and the finger joints (``mcp``, ``pip``) for validation.

    formulation:
      ``simultaneous`` — per-sample dependent coordinates are NLP variables Z with the loop
        equations r(q, θ) = 0 as constraints (exact, sparse, no inner solver);
      ``newton`` — a fixed number of unrolled Newton steps from the closure at the starting θ
        (auxiliary data), all SX;
      ``rootfinder`` — ``casadi.rootfinder`` inside the cost (implicit-function derivatives, MX).
    """

    _transient = ("_chain", "_functions", "sym")

    def __init__(self, system, inputs: list[str] | None = None, outputs: list[str] | None = None,
                 formulation: str = "simultaneous", newton_iterations: int = 6):
        from exo_opt.model.symbolic import SymbolicSystem

        if formulation not in FORMULATIONS:
            raise ProblemError(f"closed-chain formulation '{formulation}' unknown; valid: {', '.join(FORMULATIONS)}")
        self.system = system
        self.name = f"closed chain of {system.name}"
        self.inputs = list(inputs or system.roles["independent"])
        for n in self.inputs:
            system.index(n, where="measurement inputs")
        self.outputs = list(outputs or (system.roles["redundant"] + system.roles["limb"]))
        for n in self.outputs:
            system.index(n, where="measurement outputs")
        self.formulation = formulation
        self.newton_iterations = int(newton_iterations)
        self.sym = SymbolicSystem(system, self.inputs)
        n_dep = len(self.sym.i_dep)
        if system.m != n_dep:
            raise ProblemError(f"{system.path}: inputs {', '.join(self.inputs)} leave {n_dep} dependent "
                               f"coordinates for {system.m} loop constraint rows")
        self.n_latent = n_dep if formulation == "simultaneous" else 0
        self.n_aux = system.nq if formulation in ("newton", "rootfinder") else 0
        self.symbol = "MX" if formulation == "rootfinder" else "SX"
        self.expandable = formulation != "rootfinder"
        rev = {n for k, n in enumerate(system.coordinate_names) if system.joint_kinds[k] == "revolute"}
        self.angle_inputs = [n for n in self.inputs if n in rev]
        self.angle_outputs = [n for n in self.outputs if n in rev]
        self.output_units = {n: system.coordinate_unit(n) for n in self.outputs}
        self._out_rows = system.indices(self.outputs).tolist()
        self._keep = None  # (latent indices, constraint rows) after focus()
        self._chain = None
        self._functions = {}

    def parameter_defaults(self):
        return system_parameter_defaults(self.system)

    # ---------------------------------------------------------------- symbolic
    def _per_sample(self) -> ca.Function:
        f = self._functions.get("sample")
        if f is not None:
            return f
        sym, n_p = self.sym, len(self.system.parameter_names)
        if self.formulation == "simultaneous":
            th = ca.SX.sym("theta", n_p)
            u = ca.SX.sym("u", len(self.inputs))
            z = ca.SX.sym("z", self.n_latent)
            if self._keep is None:
                q = sym._assemble(u, z)
                f = ca.Function("chain_sample", [th, u, z], [q[self._out_rows], sym.residual_expr(q, th)])
            else:  # dropped latents are NaN: outputs that need them must not be fitted
                cols, rows = self._keep
                zf = ca.SX(np.full(len(sym.i_dep), np.nan))
                for k, c in enumerate(cols):
                    zf[c] = z[k]
                q = sym._assemble(u, zf)
                f = ca.Function("chain_sample", [th, u, z], [q[self._out_rows], sym.residual_expr(q, th)[rows]])
        elif self.formulation == "newton":
            nw = sym.newton_closure_function(self.newton_iterations)
            th = ca.SX.sym("theta", n_p)
            u = ca.SX.sym("u", len(self.inputs))
            a = ca.SX.sym("a", self.system.nq)
            q, _ = nw(u, th, a)
            f = ca.Function("chain_sample", [th, u, a], [q[self._out_rows]])
        else:
            cf = sym.closure_function()
            th = ca.MX.sym("theta", n_p)
            u = ca.MX.sym("u", len(self.inputs))
            a = ca.MX.sym("a", self.system.nq)
            q = cf(u, th, a)
            f = ca.Function("chain_sample", [th, u, a], [q[self._out_rows]])
        self._functions["sample"] = f
        return f

    def symbolic(self, theta, U, A, Z):
        N = U.shape[1]
        f = self._per_sample().map(N)
        TH = ca.repmat(theta, 1, N)
        if self.formulation == "simultaneous":
            Y, G = f(TH, U, Z)
            return Y, ca.vec(G)
        Y = f(TH, U, A)
        return Y, (ca.SX if self.symbol == "SX" else ca.MX).zeros(0, 1)

    def focus(self, fit_outputs: list[str]) -> "ClosedChainModel":
        """Drop the loops no fit output depends on (simultaneous formulation).

        Per sample, the loop equations g(q, θ) = 0 in the dependent coordinates z are put in
        block-triangular form (``Sparsity.btf``). The blocks kept are those holding a z that
        a fit output depends on, closed under "a kept block's equations involve z of block b".
        The other blocks only determine coordinates downstream of the fit (e.g. the DIP chain
        when only PIP-side sensors are fitted): for any θ they are solved alongside and leave
        the optimum unchanged, so their variables and constraints are left out of the NLP.
        Returns ``self`` when nothing can be dropped."""
        import copy

        if self.formulation != "simultaneous" or self._keep is not None:
            return self
        f = self._per_sample()
        th = ca.SX.sym("th", f.size1_in(0))
        u = ca.SX.sym("u", f.size1_in(1))
        z = ca.SX.sym("z", f.size1_in(2))
        Y, G = f(th, u, z)
        fit = [self.output_index(n) for n in fit_outputs]
        need = {int(c) for c in np.flatnonzero(np.array(ca.DM(ca.jacobian(Y[fit], z).sparsity(), 1)).any(axis=0))}
        sp = ca.jacobian(G, z).sparsity()
        nb, rowperm, colperm, rowblock, colblock, _, _ = sp.btf()
        blocks = [(list(rowperm[rowblock[b]:rowblock[b + 1]]), list(colperm[colblock[b]:colblock[b + 1]]))
                  for b in range(nb)]
        if any(len(r) != len(c) for r, c in blocks):
            return self
        pattern = np.array(ca.DM(sp, 1)) > 0
        block_of = {c: b for b, (_, cols) in enumerate(blocks) for c in cols}
        keep = {block_of[c] for c in need}
        while True:
            more = {block_of[c] for b in keep for r in blocks[b][0] for c in np.flatnonzero(pattern[r])} - keep
            if not more:
                break
            keep |= more
        cols = sorted(c for b in keep for c in blocks[b][1])
        rows = sorted(r for b in keep for r in blocks[b][0])
        if len(cols) == self.n_latent:
            return self
        out = copy.copy(self)
        out._functions = {}
        out._keep = (cols, rows)
        out.n_latent = len(cols)
        return out

    # ----------------------------------------------------------------- numeric
    @property
    def chain(self):
        if self._chain is None:
            from exo_opt.model.kinematics import ClosedChain

            from exo_opt.model.closure import ClosureSettings

            self._chain = ClosedChain(self.system, outputs=self.outputs, inputs=self.inputs,
                                      independent=self.inputs)
            # samples outside the workspace of a trial geometry are common in calibration:
            # give up on them quickly (the compiled Newton path handles all the others)
            self._chain.solver.settings = ClosureSettings(max_iter=12)
        return self._chain

    def close(self, theta: np.ndarray, U: np.ndarray, robust: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Closed configurations (N × nq, NaN where the closure fails) and an ok mask.

        Samples are closed in order, each warm-started from the previous one (continuation
        along the recording); after a sample that does not assemble, the next one starts
        again from the reference configuration, so a gap never carries the chain over to
        another assembly mode. ``robust=False`` skips the Pinocchio fallback of
        :meth:`~exo_opt.model.kinematics.ClosedChain.evaluate` (continuation only): samples
        outside the workspace fail fast, at the price of the rare sample only that solver closes.
        """
        ch = self.chain
        theta = np.asarray(theta, dtype=float)
        N = U.shape[1]
        Q = np.full((N, self.system.nq), np.nan)
        ok = np.zeros(N, dtype=bool)
        ch.reset()
        for k in range(N):
            try:
                Q[k] = ch.evaluate(U[:, k], theta, robust=robust).q
                ok[k] = True
            except (ClosureDidNotConverge, SingularConfiguration):
                ch.reset()
        return Q, ok

    def admissible(self, theta: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Samples whose closure assembles with inputs and outputs inside the joint limits."""
        Q, ok = self.close(theta, U)
        idx = self.system.indices(list(dict.fromkeys(self.inputs + self.outputs)))
        lo, hi = self.system.lower[idx], self.system.upper[idx]
        inside = np.all((Q[:, idx] >= lo - 1e-9) & (Q[:, idx] <= hi + 1e-9), axis=1)
        return ok & inside

    def predict(self, theta, U):
        Q, ok = self.close(theta, U)
        Y = Q[:, self._out_rows].T.copy()
        Y[:, ~ok] = np.nan
        return Y

    def _guesses(self, theta, U) -> np.ndarray:
        Q, ok = self.close(theta, U)
        if not ok.all() and not np.array_equal(np.asarray(theta, float), self.system.p_nominal):
            Qn, okn = self.close(self.system.p_nominal, U)
            Q[~ok & okn] = Qn[~ok & okn]
            ok = ok | okn
        Q[~ok] = self.system.q_reference
        return Q

    def auxiliary(self, theta, U):
        if not self.n_aux:
            return np.zeros((0, U.shape[1]))
        return self._guesses(theta, U).T

    def latent_guess(self, theta, U):
        if not self.n_latent:
            return np.zeros((0, U.shape[1]))
        Z = self._guesses(theta, U)[:, self.sym.i_dep].T
        return Z if self._keep is None else Z[self._keep[0]]

    def closed_variables(self, theta, U, robust: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, Z, ok): auxiliary data and latent variables of the closed configuration at θ
        for the input columns U, and which samples close (elsewhere A, Z hold the reference
        configuration, which does not satisfy the loop equations). One pass of :meth:`close`
        (continuation only unless ``robust``), for work that needs the closure at θ itself
        (e.g. the Fisher information of an experiment design) rather than a start."""
        Q, ok = self.close(theta, U, robust=robust)
        Q[~ok] = self.system.q_reference
        A = Q.T if self.n_aux else np.zeros((0, U.shape[1]))
        if not self.n_latent:
            return A, np.zeros((0, U.shape[1])), ok
        Z = Q[:, self.sym.i_dep].T
        return A, (Z if self._keep is None else Z[self._keep[0]]), ok


class CableModel(MeasurementModel):
    """Cable lengths and motor angles of a cable-driven System (see :mod:`exo_opt.model.cables`).

    θ = the System's placement parameters, then ``l0.<cable>`` (length at θ_motor = 0,
    nominal from the model file / reference configuration) and ``r.<cable>`` (winch radius;
    usually fixed). Inputs: the joint coordinates (e.g. IMU angles). Outputs per cable:
    ``<cable>.length`` = L(q, p) and ``<cable>.motor`` = (L(q, p) − l0)/r, the motor angle the
    winch must show (seed eq. 7-8).
    """

    _transient = ("_f", "sym")

    def __init__(self, system, inputs: list[str] | None = None):
        from exo_opt.model.cables import CableSet
        from exo_opt.model.symbolic import SymbolicSystem

        if system.loops:
            raise ProblemError(f"{system.path}: the cable model needs a tree (no loop joints)")
        self.system = system
        self.cables = CableSet(system)
        if not self.cables.cables:
            raise ProblemError(f"{system.path}: no <cable> elements in the <exo_opt> block")
        self.name = f"cables of {system.name}"
        self.inputs = list(inputs or system.coordinate_names)
        if sorted(self.inputs) != sorted(system.coordinate_names):
            raise ProblemError(f"cable model inputs must be all coordinates: {', '.join(system.coordinate_names)}")
        self.outputs = [f"{c}.length" for c in self.cables.names] + [f"{c}.motor" for c in self.cables.names]
        self.sym = SymbolicSystem(system, self.inputs)
        rev = {n for k, n in enumerate(system.coordinate_names) if system.joint_kinds[k] == "revolute"}
        self.angle_inputs = [n for n in self.inputs if n in rev]
        self.angle_outputs = []  # winch angles may turn several times: no degree check
        self.output_units = {n: "m" if n.endswith(".length") else "rad" for n in self.outputs}
        self._order = [system.coordinate_names.index(n) for n in self.inputs]
        self._f = None

    def parameter_defaults(self):
        l0 = self.cables.nominal_l0()
        out = system_parameter_defaults(self.system)
        out += [ParameterDefault(f"l0.{c}", float(v), 0.0, np.inf, np.inf, "m") for c, v in zip(self.cables.names, l0)]
        out += [ParameterDefault(f"r.{c}", float(r), 0.0, np.inf, np.inf, "m")
                for c, r in zip(self.cables.names, self.cables.winch_radii)]
        return out

    def _sample(self) -> ca.Function:
        if self._f is None:
            n_p, n_c = len(self.system.parameter_names), len(self.cables.names)
            th = ca.SX.sym("theta", n_p + 2 * n_c)
            u = ca.SX.sym("u", len(self.inputs))
            q = ca.SX.zeros(self.system.nq)
            for k, i in enumerate(self._order):
                q[i] = u[k]
            L = self.cables.length_expr(self.sym, q, th[:n_p])
            l0, r = th[n_p:n_p + n_c], th[n_p + n_c:]
            self._f = ca.Function("cable_sample", [th, u], [ca.vertcat(L, (L - l0) / r)])
        return self._f

    def symbolic(self, theta, U, A, Z):
        N = U.shape[1]
        Y = self._sample().map(N)(ca.repmat(theta, 1, N), U)
        return Y, ca.SX.zeros(0, 1)
