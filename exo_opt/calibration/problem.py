"""Calibration problems: weighted least-squares MAP estimation solved by IPOPT.

For the selected samples k, fit channels c (measured y_ck with noise σ_c) and estimated
parameters θ (scaled x = (θ − θ₀)/s):

    min_x,Z  ½ Σ_ck w_ck² (ŷ_c(θ, U, A, Z)_k − y_ck)²  +  ½ Σ_j ((θ_j − μ_j)/σ_p,j)²
    s.t.     g(θ, U, A, Z) = 0,     lower ≤ θ ≤ upper

with w_ck = 1/σ_eff,ck, σ_eff² = σ_c² + Σ_i (∂ŷ_c/∂u_i)² σ_u,i² (input noise propagated at the
nominal θ, the effective-variance approximation to errors-in-variables). IPOPT gets exact
first and second derivatives from CasADi (``expand`` to SX when the model allows).
Recorded data, weights and the prior mean are NLP *parameters*: the solver is set up once
(:meth:`CalibrationProblem.setup`) and re-used for multi-start and Monte Carlo runs that
only change numbers (:meth:`CalibrationProblem.solve`).

Problem objects are built, then solved: ``print(problem)`` shows what will be estimated
from which channels before any solver runs.
"""

from __future__ import annotations

import time
import uuid
import warnings
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from exo_opt.errors import CompilationError
from exo_opt.errors import DataError, ProblemError
from exo_opt.calibration import compiled_nlp
from exo_opt.signals.recording import Recording, SampleSelection
from exo_opt.calibration.identifiability import Identifiability, analyze
from exo_opt.calibration.models import MeasurementModel
from exo_opt.calibration.parameters import ParameterBlock, ParameterSet

USES = ("fit", "validate")
METHODS = ("ipopt", "lm")


@dataclass
class Channel:
    """A recorded column compared with a model output.

    column: CSV column; output: model output name (default: the column name);
    use: "fit" (enters the cost) or "validate" (only compared after the fit);
    sigma: measurement noise standard deviation [SI unit of the column].
    """

    column: str
    output: str | None = None
    use: str = "fit"
    sigma: float = 1.0

    def __post_init__(self):
        self.output = self.output or self.column
        if self.use not in USES:
            raise ProblemError(f"channel '{self.column}': use '{self.use}' unknown; valid: {', '.join(USES)}")
        if not (np.isfinite(self.sigma) and self.sigma > 0):
            raise ProblemError(f"channel '{self.column}': sigma must be a positive number, got {self.sigma}")


@dataclass
class InputSignal:
    """A model input read from a column; sigma: its noise σ (0: exact) [SI]."""

    name: str
    column: str | None = None
    sigma: float = 0.0

    def __post_init__(self):
        self.column = self.column or self.name
        if not (np.isfinite(self.sigma) and self.sigma >= 0):
            raise ProblemError(f"input '{self.name}': sigma must be >= 0, got {self.sigma}")


@dataclass
class SolverSettings:
    """IPOPT settings.

    tol: IPOPT convergence tolerance; max_iter: iteration limit; expand: expand MX to SX
    when the model allows; hessian: "exact" (CasADi second derivatives) or "gauss-newton"
    (JᵀJ, only without latent constraints); print_level: IPOPT verbosity (0 silent);
    compile: for pointwise models without latent variables, evaluate the cost, gradient and
    exact Hessian through compiled per-sample C (:mod:`.compiled_nlp`; same numbers, faster);
    with method "lm" and an MX model, generate its residual, Jacobian and Gauss–Newton terms
    as C (:func:`.compiled_nlp.compiled_lm`);
    separable: with ``compile``, eliminate the parameters the residual is affine in (offsets,
    initial cable lengths) by variable projection, solving IPOPT over the others only (same
    minimizer; see :func:`.compiled_nlp.build`);
    method: "ipopt", or "lm" — for problems without constraints or latent variables, a
    bounded Levenberg–Marquardt (:func:`.gauss_newton.bounded_gauss_newton`) on one CasADi
    function of the weighted residual and its exact Jacobian (no NLP object to set up, which
    for a long series costs more than the solves; same MAP objective, same bounds; ``tol``
    is then its relative cost and step tolerance, ``max_iter`` its iteration limit).
    """

    tol: float = 1e-10
    max_iter: int = 500
    expand: bool = True
    hessian: str = "exact"
    print_level: int = 0
    extra: dict = field(default_factory=dict)
    compile: bool = True
    separable: bool = True
    method: str = "ipopt"

    def __post_init__(self):
        if self.hessian not in ("exact", "gauss-newton"):
            raise ProblemError(f"hessian '{self.hessian}' unknown; valid: exact, gauss-newton")
        if self.method not in METHODS:
            raise ProblemError(f"solver method '{self.method}' unknown; valid: {', '.join(METHODS)}")
        if self.max_iter < 1:
            raise ProblemError(f"max_iter must be >= 1, got {self.max_iter}")


@dataclass
class Solution:
    """One IPOPT solve.

    theta: full parameter vector [SI]; success: IPOPT reported success; status: IPOPT
    return status; iterations; time_s wall time of the solve; cost: final objective;
    rows: recording rows used; Z: latent values; x0: starting θ of the free components.
    """

    theta: np.ndarray
    success: bool
    status: str
    iterations: int
    time_s: float
    cost: float
    rows: np.ndarray
    theta_start: np.ndarray
    Z: np.ndarray | None = None
    A: np.ndarray | None = None
    identifiability: Identifiability | None = None
    eliminated: list[str] = field(default_factory=list)


class CalibrationProblem:
    """A calibration: model + parameter blocks + channels + data + sample selection.

    model: a :class:`~exo_opt.calibration.models.MeasurementModel`;
    blocks: parameters to estimate; channels: fit / validation channels;
    data: the fit recording; validation_data: recording for validation channels (default:
    ``data``, all rows); inputs: model inputs with their columns and noise (default: the
    model's input names as columns, exact); selection: rows of ``data`` in the fit;
    fixed: values of non-estimated θ components; truth: known θ components (synthetic
    data) for reporting; settings: IPOPT settings.
    """

    def __init__(self, model: MeasurementModel, blocks: list[ParameterBlock], channels: list[Channel],
                 data: Recording, validation_data: Recording | None = None,
                 inputs: list[InputSignal] | None = None, selection: SampleSelection | None = None,
                 fixed: dict[str, float] | None = None, truth: dict[str, float] | None = None,
                 settings: SolverSettings | None = None, time_column: str | None = None,
                 name: str = "calibration", strict_columns: bool = False):
        self.name = name
        self.model = model
        self.params = ParameterSet.resolve(model.parameter_defaults(), blocks, fixed)
        self.channels = list(channels)
        self.fit_channels = [c for c in self.channels if c.use == "fit"]
        self.validation_channels = [c for c in self.channels if c.use == "validate"]
        if not self.fit_channels:
            raise ProblemError(f"{name}: no fit channel (use = \"fit\")")
        for c in self.channels:
            model.output_index(c.output, where=f"channel '{c.column}'")
        # the NLP needs only what the fit channels depend on (predictions stay complete)
        self.model = model = model.focus([c.output for c in self.fit_channels])
        given = {s.name: s for s in (inputs or [])}
        for n in given:
            if n not in model.inputs:
                from exo_opt.errors import UnknownName

                raise UnknownName("model input", n, model.inputs, where=name)
        self.inputs = [given.get(n, InputSignal(n)) for n in model.inputs]
        self.data = data
        self.validation_data = validation_data if validation_data is not None else data
        self.selection = selection or SampleSelection()
        self.settings = settings or SolverSettings()
        self.time_column = time_column
        self.truth = dict(truth or {})
        for k in self.truth:
            if k not in self.params.names:
                from exo_opt.errors import UnknownName

                raise UnknownName("parameter", k, self.params.names, where="truth")
        self.token = uuid.uuid4().hex
        self._check_data(strict_columns)
        self._nlp = None

    # ------------------------------------------------------------- inspection
    def __repr__(self) -> str:
        return self.describe()

    def describe(self) -> str:
        p = self.params
        n_rows = self.selection.n_selected(self.data.n)
        lines = [f"calibration problem '{self.name}': {self.model.name}",
                 f"  estimate {p.n_free} of {len(p.names)} parameters in blocks "
                 f"{', '.join(b.name for b in p.blocks)}",
                 *p.describe(),
                 f"  inputs: " + ", ".join(f"{s.name}<-{s.column}" + (f" (σ {s.sigma:g})" if s.sigma else "")
                                          for s in self.inputs),
                 f"  fit channels: " + ", ".join(f"{c.column} (σ {c.sigma:g})" for c in self.fit_channels),
                 f"  validation channels: " + (", ".join(c.column for c in self.validation_channels) or "none"),
                 f"  samples: {n_rows} of {self.data.n} rows ({self.selection.mode}), "
                 f"{n_rows * len(self.fit_channels)} residuals",
                 f"  formulation: {getattr(self.model, 'formulation', 'direct')}, "
                 f"{self.model.n_latent} latent variables per sample"]
        return "\n".join(lines)

    @property
    def theta_nominal(self) -> np.ndarray:
        return self.params.nominal.copy()

    @property
    def theta_truth(self) -> np.ndarray | None:
        if not self.truth:
            return None
        th = self.params.nominal.copy()
        for k, v in self.truth.items():
            th[self.params.names.index(k)] = v
        return th

    def _check_data(self, strict: bool) -> None:
        angle_cols = [s.column for s in self.inputs if s.name in self.model.angle_inputs]
        fit_cols = [c.column for c in self.fit_channels]
        angle_cols += [c.column for c in self.channels if c.output in self.model.angle_outputs]
        needed = [s.column for s in self.inputs] + fit_cols
        n_sel = self.selection.n_selected(self.data.n)
        self.data.check(needed, time=self.time_column if self.time_column in self.data.columns or strict else None,
                        angles=[a for a in angle_cols if a in needed], strict=False)
        if self.time_column and self.time_column not in self.data.columns:
            raise DataError(f"{self.data.source}: missing time column '{self.time_column}'; present: "
                            f"{', '.join(self.data.names)}")
        if strict:
            allowed = needed + [c.column for c in self.validation_channels] + [self.time_column]
            extra = [n for n in self.data.names if n not in allowed]
            if extra:
                raise DataError(f"{self.data.source}: unexpected column(s) {', '.join(extra)}; expected: "
                                f"{', '.join(a for a in allowed if a)}")
        if self.selection.mode != "all" and self.selection.count > len(range(0, self.data.n, self.selection.decimate)):
            raise DataError(f"{self.data.source}: {self.data.n} rows (decimated by {self.selection.decimate}), "
                            f"cannot select {self.selection.count} samples")
        n_res = n_sel * len(self.fit_channels)
        if n_res < self.params.n_free:
            raise DataError(f"{self.data.source}: {n_sel} sample(s) x {len(self.fit_channels)} fit channel(s) = "
                            f"{n_res} residuals for {self.params.n_free} unknown parameters; need at least "
                            f"{self.params.n_free}")
        if self.validation_channels:
            vneed = [s.column for s in self.inputs] + [c.column for c in self.validation_channels]
            vang = [a for a in angle_cols if a in vneed]
            self.validation_data.check(vneed, angles=vang)

    # ------------------------------------------------------------------ setup
    def _n_eval(self) -> int:
        """Number of samples the NLP evaluates (selected rows for pointwise models, all otherwise)."""
        return self.selection.n_selected(self.data.n) if self.model.pointwise else self.data.n

    def setup(self) -> None:
        """Build the NLP and the IPOPT solver once (data enter as parameters)."""
        if self._nlp is not None:
            return
        m, p = self.model, self.params
        S = ca.SX if m.symbol == "SX" else ca.MX
        N, nu, ny = self._n_eval(), len(m.inputs), len(self.fit_channels)
        x = S.sym("x", p.n_free)
        Z = S.sym("Z", m.n_latent, N)
        U = S.sym("U", nu, N)
        A = S.sym("A", m.n_aux, N)
        Y = S.sym("Y", ny, N)
        W = S.sym("W", ny, N)
        mu = S.sym("mu", p.n_free)
        base = ca.DM(p.nominal)
        sel = np.zeros((len(p.names), p.n_free))
        sel[p.free, np.arange(p.n_free)] = 1.0
        theta = base + ca.DM(sel) @ (ca.DM(p.scale) * x)
        Yhat, G = m.symbolic(theta, U, A, Z)
        rows = [m.output_index(c.output) for c in self.fit_channels]
        r_data = ca.vec(W * (Yhat[rows, :] - Y))
        prior = np.isfinite(p.std[p.free])
        pw = np.where(prior, p.scale / np.where(prior, p.std[p.free], 1.0), 0.0)
        r_prior = ca.DM(pw) * (x - mu)
        f = 0.5 * ca.sumsqr(r_data) + 0.5 * ca.sumsqr(r_prior)
        xz = ca.vertcat(x, ca.vec(Z))
        par = ca.vertcat(ca.vec(U), ca.vec(A), ca.vec(Y), ca.vec(W), mu)
        g = ca.vec(G) if G.numel() else S.zeros(0, 1)
        lbx = np.concatenate([(p.lower[p.free] - p.nominal[p.free]) / p.scale, np.full(Z.numel(), -np.inf)])
        ubx = np.concatenate([(p.upper[p.free] - p.nominal[p.free]) / p.scale, np.full(Z.numel(), np.inf)])

        def jac():  # built on first use (identifiability): a Jacobian of a long series costs set-up time
            return ca.Function("calib_jac", [x, ca.vec(Z), par],
                               [ca.jacobian(r_data, x),
                                ca.jacobian(r_data, ca.vec(Z)) if Z.numel() else S.zeros(r_data.shape[0], 0),
                                ca.jacobian(g, x) if g.numel() else S.zeros(0, p.n_free),
                                ca.jacobian(g, ca.vec(Z)) if (g.numel() and Z.numel()) else S.zeros(g.numel(), Z.numel()),
                                r_data])
        self.compiled = False
        self.compiled_now = False  # compiled by this set-up (not found in the cache)
        self.eliminated: list[str] = []
        if self.settings.method == "lm":
            if g.numel() or Z.numel():
                raise ProblemError(f"{self.name}: solver method 'lm' needs a problem without constraints or latent "
                                   "variables; valid for this one: ipopt")
            J = ca.jacobian(r_data, x)
            # the data parts are separate arguments: U and Y stay the same for every row
            # selection of a trajectory model, only the weights W change (see _lm_data)
            data = [ca.vec(U), ca.vec(A), ca.vec(Y), ca.vec(W)]
            rj = ca.Function("calib_lm_rj", [x, *data], [r_data, J])
            # the Gauss-Newton terms (½‖r‖², Jᵀr, JᵀJ) reduced inside CasADi: only n_θ² numbers
            # come back to numpy per iteration, not the n_r × n_θ Jacobian
            xm, dm = ca.MX.sym("x", p.n_free), [ca.MX.sym(f"d{k}", d.numel()) for k, d in enumerate(data)]
            rm, Jm = rj(xm, *dm)
            gn = ca.Function("calib_lm_gn", [xm, *dm], [0.5 * ca.dot(rm, rm), ca.mtimes(Jm.T, rm), ca.mtimes(Jm.T, Jm)])
            if self.settings.compile and compiled_nlp.lm_eligible(m):
                try:
                    rj, gn = compiled_nlp.compiled_lm(rj, gn, on_build=lambda: setattr(self, "compiled_now", True))
                    self.compiled = True
                except CompilationError as err:  # a compiler or cache failure: the same numbers, slower
                    warnings.warn(f"{self.name}: the lm functions stay on CasADi's virtual machine ({err})")
            lm = {"rj": rj, "gn": gn, "prior": pw}
            self._nlp = {"solver": None, "lm": lm, "lbx": lbx, "ubx": ubx, "ng": 0, "N": N, "rows": rows, "nz": 0,
                         "projected": None, "jac_builder": jac}
            return
        opts = {"ipopt.print_level": self.settings.print_level, "print_time": False,
                "ipopt.tol": self.settings.tol, "ipopt.max_iter": self.settings.max_iter,
                "ipopt.sb": "yes", "ipopt.acceptable_tol": max(self.settings.tol * 100, 1e-9),
                "error_on_fail": False}
        if self.settings.expand and m.expandable and m.symbol == "MX":
            opts["expand"] = True
        if self.settings.hessian == "gauss-newton" and g.numel() == 0:
            Jr = ca.jacobian(ca.vertcat(r_data, r_prior), xz)
            sig = S.sym("sigma")
            lam = S.sym("lam", 0)
            opts["hess_lag"] = ca.Function("nlp_hess_l", [xz, par, sig, lam],
                                           [ca.triu(sig * (Jr.T @ Jr))],
                                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        opts.update(self.settings.extra)
        solver_name = f"calib_{self.name}".replace(" ", "_").replace("-", "_")
        solver = projected = None
        if (self.settings.compile and self.settings.hessian == "exact" and g.numel() == 0
                and m.pointwise and compiled_nlp.eligible(m)):
            theta_of = lambda xs: base + ca.DM(sel) @ (ca.DM(p.scale) * xs)  # noqa: E731
            lin = compiled_nlp.affine_parameters(m, theta_of, p.n_free, rows) if self.settings.separable else []
            lin = lin if 0 < len(lin) < p.n_free else []
            def full():
                return compiled_nlp.build(m, theta_of, p.n_free, rows, N, pw, opts, solver_name)[0]

            try:
                if lin:  # the full solver is only needed as a fallback: built on first use
                    projected = compiled_nlp.build(m, theta_of, p.n_free, rows, N, pw,
                                                   {"calc_lam_p": False, **opts}, solver_name + "_vp", lin)
                    projected = (*projected, np.setdiff1d(np.arange(p.n_free), lin), np.array(lin))
                    self.eliminated = [p.free_names[i] for i in lin]
                    solver = full
                else:
                    solver = full()
                self.compiled = True
            except CompilationError as exc:
                warnings.warn(f"{exc}; evaluating the calibration NLP with the CasADi virtual machine",
                              RuntimeWarning)
        elif (self.settings.compile and self.settings.hessian == "exact" and m.n_latent
              and compiled_nlp.eligible_latent(m)):
            try:
                solver = compiled_nlp.build_latent(m, lambda xs: base + ca.DM(sel) @ (ca.DM(p.scale) * xs),
                                                   p.n_free, rows, N, pw, opts, solver_name)
                self.compiled = True
            except CompilationError as exc:
                warnings.warn(f"{exc}; evaluating the calibration NLP with the CasADi virtual machine",
                              RuntimeWarning)
        if solver is None:
            solver = ca.nlpsol(solver_name, "ipopt", {"x": xz, "p": par, "f": f, "g": g}, opts)
        self._nlp = {"solver": solver, "lbx": lbx, "ubx": ubx, "ng": g.numel(), "N": N, "jac_builder": jac,
                     "rows": rows, "nz": Z.numel(), "projected": projected}

    def with_data(self, data: Recording, model: MeasurementModel | None = None,
                  channels: list[Channel] | None = None) -> "CalibrationProblem":
        """The same problem on another recording with the same columns and length (e.g. a
        simulated prediction of the same experiment, or another recording of a model whose
        data all enter as inputs): the NLP and its solver, built once by :meth:`setup`, are
        shared — the data enter them as parameters — so no set-up is repeated. The validation
        data follow the fit data when they were the same.

        model: a measurement model with the same symbolic part and parameters (e.g. the
        same effect model bound to the other recording, for its numeric predictions);
        channels: the same outputs with other noise σ (they enter the fit weights, which are
        parameters of the NLP too)."""
        if data.n != self.data.n:
            raise DataError(f"{data.source}: {data.n} rows, the problem was set up for {self.data.n}")
        other = object.__new__(type(self))  # not copy.copy: __getstate__ drops the built NLP
        other.__dict__.update(self.__dict__)
        same = self.validation_data is self.data
        other.data = data
        if same:
            other.validation_data = data
        if model is not None:
            if [d.name for d in model.parameter_defaults()] != self.params.names:
                raise ProblemError(f"{self.name}: the new model's parameters differ from the problem's")
            other.model = model.focus([c.output for c in self.fit_channels])
        if channels is not None:
            if [(c.output, c.use) for c in channels] != [(c.output, c.use) for c in self.channels]:
                raise ProblemError(f"{self.name}: the new channels must have the problem's outputs and uses")
            other.channels = list(channels)
            other.fit_channels = [c for c in other.channels if c.use == "fit"]
            other.validation_channels = [c for c in other.channels if c.use == "validate"]
        other.__dict__.pop("_prep", None)
        other.__dict__.pop("_dm", None)
        other.__dict__.pop("_pred", None)
        other.token = uuid.uuid4().hex
        other._check_data(False)
        return other

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_nlp"] = None
        state.pop("_pred", None)
        state.pop("_prep", None)
        state.pop("_dm", None)
        return state

    # ------------------------------------------------------------------ data
    def input_matrix(self, rec: Recording, rows: np.ndarray | None = None) -> np.ndarray:
        return rec.matrix([s.column for s in self.inputs], rows)

    def effective_weights(self, U: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        """w_ck = 1/σ_eff,ck with input noise propagated by central differences at θ (default nominal)."""
        theta = self.theta_nominal if theta is None else theta
        sig = np.array([c.sigma for c in self.fit_channels])[:, None] * np.ones((1, U.shape[1]))
        var = sig ** 2
        rows = [self.model.output_index(c.output) for c in self.fit_channels]
        for i, s in enumerate(self.inputs):
            if s.sigma <= 0:
                continue
            h = 1e-6
            Up, Um = U.copy(), U.copy()
            Up[i] += h
            Um[i] -= h
            d = (self.model.predict(theta, Up)[rows] - self.model.predict(theta, Um)[rows]) / (2 * h)
            var = var + np.nan_to_num(d, nan=0.0) ** 2 * s.sigma ** 2
        return 1.0 / np.sqrt(var)

    def _prepare(self, rows: np.ndarray, theta_start: np.ndarray):
        """Data, weights, auxiliary data and latent guesses of a solve (memoized per rows / start)."""
        m = self.model
        cache = self.__dict__.setdefault("_prep", {})
        key = rows.tobytes()
        if key not in cache:
            if len(cache) > 4:
                cache.clear()
            U_all = self.input_matrix(self.data, rows if m.pointwise else None)
            Y_all = self.data.matrix([c.column for c in self.fit_channels], rows if m.pointwise else None)
            if m.pointwise:
                W = self.effective_weights(U_all)
            else:
                W = np.zeros_like(Y_all)
                W[:, rows] = self.effective_weights(U_all)[:, rows]
            cache[key] = (U_all, Y_all, W, {})
        U_all, Y_all, W, starts = cache[key]
        skey = theta_start.tobytes()
        if skey not in starts:
            if len(starts) > 4:
                starts.clear()
            starts[skey] = (m.auxiliary(theta_start, U_all), m.latent_guess(theta_start, U_all))
        return (U_all, Y_all, W, *starts[skey])

    @staticmethod
    def _par(U_all: np.ndarray, A: np.ndarray, Y_all: np.ndarray, W: np.ndarray, mu: np.ndarray) -> np.ndarray:
        """The NLP's parameter vector (U, A, Y, W, μ), column-major as the symbols are."""
        return np.concatenate([U_all.ravel(order="F"), A.ravel(order="F"), Y_all.ravel(order="F"),
                               W.ravel(order="F"), mu])

    def _lm_data(self, rows: np.ndarray, U_all: np.ndarray, Y_all: np.ndarray, W: np.ndarray,
                 A: np.ndarray) -> list:
        """The data arguments (U, A, Y, W) of the ``lm`` functions as CasADi DMs (the arrays
        :meth:`_prepare` gives for ``rows``), each converted once (a 40 000-entry conversion costs
        milliseconds, more than a Gauss–Newton iteration): for a trajectory model U and Y once
        per recording and columns — kept on the recording, so the problems of several models
        fitted to one recording share them — (once per rows for a pointwise one), W once per
        rows, A per start."""
        cache = self.__dict__.setdefault("_dm", {})
        if len(cache) > 16:
            cache.clear()
        shared = cache if self.model.pointwise else self.data.__dict__.setdefault("_lm_dm", {})
        same = rows.tobytes() if self.model.pointwise else b""
        cols = (tuple(s.column for s in self.inputs), tuple(c.column for c in self.fit_channels))

        def dm(store, name, key, arr):
            if (name, key) not in store:  # from a list: CasADi converts it 20–40 % faster than an array
                store[(name, key)] = ca.DM(arr.ravel(order="F").tolist())
            return store[(name, key)]

        return [dm(shared, "U", (cols, same), U_all), dm(cache, "A", rows.tobytes() + A.tobytes(), A),
                dm(shared, "Y", (cols, same), Y_all), dm(cache, "W", rows.tobytes(), W)]

    def fit_rows(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """Rows of the fit: the selection's draw, or for ``designed`` the optimal design's rows
        (computed once per problem; independent of ``rng``)."""
        if self.selection.mode == "designed":
            if getattr(self, "_designed_rows", None) is None:
                from exo_opt.experiment.selection import designed_rows

                self._designed_rows = designed_rows(self)
            return self._designed_rows
        return self.selection.select(self.data.n, rng)

    # ------------------------------------------------------------------ solve
    def solve(self, theta_start: np.ndarray | None = None, rows: np.ndarray | None = None,
              prior_mean: np.ndarray | None = None, identifiability: bool = True) -> Solution:
        """One IPOPT solve from ``theta_start`` (free components; default nominal) on ``rows``."""
        self.setup()
        nlp, p, m = self._nlp, self.params, self.model
        rows = self.fit_rows() if rows is None else np.asarray(rows)
        th0 = p.nominal[p.free] if theta_start is None else p.clip(np.asarray(theta_start, dtype=float))
        theta_full0 = p.full(th0)
        U_all, Y_all, W, A, Z0 = self._prepare(rows, theta_full0)
        mu = ((p.nominal[p.free] if prior_mean is None else prior_mean) - p.nominal[p.free]) / p.scale
        x0 = np.concatenate([(th0 - p.nominal[p.free]) / p.scale, Z0.ravel(order="F")])
        t0 = time.perf_counter()
        if "lm" in nlp:
            sol, st, xs, projected = self._lm(x0, self._lm_data(rows, U_all, Y_all, W, A), mu)
        else:
            sol, st, xs, projected = self._ipopt(x0, self._par(U_all, A, Y_all, W, mu))
        elapsed = time.perf_counter() - t0
        theta = p.full(p.nominal[p.free] + p.scale * xs[: p.n_free])
        Z = xs[p.n_free:].reshape((m.n_latent, -1), order="F") if nlp["nz"] else None
        success = bool(st.get("success", False)) and np.all(np.isfinite(xs))
        out = Solution(theta, success, str(st.get("return_status", "unknown")), int(st.get("iter_count", -1)),
                       elapsed, float(sol["f"]), rows, th0, Z, A,
                       eliminated=list(self.eliminated) if projected else [])
        if identifiability:
            out.identifiability = self.identifiability(xs, self._par(U_all, A, Y_all, W, mu), theta)
        return out

    def _lm(self, x0: np.ndarray, data: list, mu: np.ndarray):
        """Solve by the bounded Levenberg–Marquardt of :mod:`.gauss_newton` (``method = "lm"``):
        r = (r_data(x), pw ∘ (x − μ)) in the scaled unknowns, the data part and its exact
        Jacobian from one CasADi function (data arguments of :meth:`_lm_data`), the prior rows
        added here. Returns what :meth:`_ipopt` returns (a solution dict, stats, x, projected = False)."""
        from exo_opt.calibration.gauss_newton import bounded_gauss_newton

        lm, nlp = self._nlp["lm"], self._nlp
        pw = lm["prior"]
        P2 = pw ** 2

        def terms(xv):
            c, g, H = lm["gn"](xv, *data)
            rp = pw * (xv - mu)
            return (float(c) + 0.5 * float(rp @ rp), np.asarray(g, float).ravel() + pw * rp,
                    np.asarray(H, float) + np.diag(P2))

        tol = self.settings.tol
        xs, cost, it, converged, reason, _ = bounded_gauss_newton(
            terms, None, x0, nlp["lbx"], nlp["ubx"], xtol=tol, ftol=tol, gtol=tol, max_iter=self.settings.max_iter)
        ok = converged and bool(np.all(np.isfinite(xs)))
        return ({"f": cost}, {"success": ok, "return_status": reason, "iter_count": it}, xs, False)

    def _ipopt(self, x0: np.ndarray, par: np.ndarray):
        """Run IPOPT: the variable-projection solver when the model has parameters it can
        eliminate (see :func:`.compiled_nlp.build`), unless their optimum leaves their bounds,
        in which case the full problem is solved, warm-started from the projected solution."""
        nlp = self._nlp
        if nlp["projected"] is not None:
            solver, complete, full_gradient, keep, lin = nlp["projected"]
            g0 = np.max(np.abs(np.array(full_gradient(x0, par))))
            scale = min(1.0, 100.0 / g0) if np.isfinite(g0) and g0 > 0 else 1.0
            sol = solver(x0=x0[keep], p=np.append(par, scale), lbx=nlp["lbx"][keep], ubx=nlp["ubx"][keep])
            sol = {**sol, "f": sol["f"] / scale}
            st = solver.stats()
            xs = np.array(complete(sol["x"], par)).ravel()
            inside = np.all((xs[lin] >= nlp["lbx"][lin]) & (xs[lin] <= nlp["ubx"][lin]))
            if inside and st.get("success", False) and np.all(np.isfinite(xs)):
                return sol, st, xs, True
            x0 = np.clip(np.where(np.isfinite(xs), xs, x0), nlp["lbx"], nlp["ubx"])
        if not isinstance(nlp["solver"], ca.Function):
            nlp["solver"] = nlp["solver"]()
        sol = nlp["solver"](x0=x0, p=par, lbx=nlp["lbx"], ubx=nlp["ubx"], lbg=0, ubg=0)
        return sol, nlp["solver"].stats(), np.array(sol["x"]).ravel(), False

    def weighted_jacobian(self, theta_free: np.ndarray) -> np.ndarray:
        """∂(w ∘ ŷ_c)/∂θ_f on every row of the fit data at the free parameters θ_f [SI], with
        w = 1/σ_eff the channels' fit weights: an array (fit channels, rows, free parameters).
        The same CasADi Jacobian the ``lm`` solve and the identifiability report evaluate (no
        second symbolic derivative). Models with latent variables: :meth:`identifiability`."""
        self.setup()
        p, nlp = self.params, self._nlp
        if nlp["nz"]:
            raise ProblemError(f"{self.name}: the weighted Jacobian of a model with latent variables needs the "
                               "closure's sensitivities; use the identifiability report")
        th = p.clip(np.asarray(theta_free, dtype=float))
        every = np.arange(self.data.n)
        U_all, Y_all, W, A, _ = self._prepare(every, p.full(th))
        xs = (th - p.nominal[p.free]) / p.scale
        if "lm" in nlp:
            Jx = np.asarray(nlp["lm"]["rj"](xs, *self._lm_data(every, U_all, Y_all, W, A))[1], dtype=float)
        else:
            par = self._par(U_all, A, Y_all, W, np.zeros(p.n_free))
            if "jac" not in nlp:
                nlp["jac"] = nlp.pop("jac_builder")()
            Jx = np.asarray(nlp["jac"](xs, np.zeros((0, 1)), par)[0], dtype=float)
        ny = len(self.fit_channels)
        return (Jx.reshape(-1, ny, p.n_free) / p.scale).transpose(1, 0, 2)

    def identifiability(self, xs: np.ndarray, par: np.ndarray, theta: np.ndarray) -> Identifiability:
        """Report from the reduced weighted Jacobian at the solution (see :mod:`.identifiability`)."""
        p, nlp = self.params, self._nlp
        x = xs[: p.n_free]
        Z = xs[p.n_free:]
        if "jac" not in nlp:
            nlp["jac"] = nlp.pop("jac_builder")()
        Jx, Jz, Gx, Gz, r = (np.array(ca.DM(v)) for v in nlp["jac"](x, Z.reshape((-1, 1)) if Z.size else
                                                                     np.zeros((0, 1)), par))
        Jx = Jx.reshape(-1, p.n_free)
        if Z.size and Gz.size:
            import scipy.sparse.linalg as spla
            from scipy import sparse

            dZ = -spla.spsolve(sparse.csc_matrix(Gz), sparse.csc_matrix(Gx.reshape(Gz.shape[0], -1)))
            dZ = dZ.toarray() if sparse.issparse(dZ) else np.asarray(dZ).reshape(Gz.shape[1], -1)
            J = Jx + Jz.reshape(Jx.shape[0], -1) @ dZ
        else:
            J = Jx
        chi2 = float(np.sum(np.asarray(r) ** 2))
        return analyze(J, p.free_names, p.scale, p.std[p.free], theta[p.free], chi2)

    # ------------------------------------------------------------- evaluation
    def residual_rms(self, theta: np.ndarray, rec: Recording | None = None, channels=None,
                     rows: np.ndarray | None = None) -> np.ndarray:
        """RMS of (prediction − measurement) per channel on a recording [channel units] (NaN-safe)."""
        rec = rec or self.data
        channels = channels or self.fit_channels
        Yhat = self.predictions(theta, rec)
        out = []
        for c in channels:
            e = Yhat[self.model.output_index(c.output)] - rec.columns[c.column]
            if rows is not None:
                e = e[rows]
            e = e[np.isfinite(e)]
            out.append(float(np.sqrt(np.mean(e ** 2))) if e.size else float("nan"))
        return np.array(out)

    def predictions(self, theta: np.ndarray, rec: Recording) -> np.ndarray:
        """Model outputs (n_y × N) on a whole recording at θ (memoized: figures and RMS share them)."""
        key = (np.asarray(theta, dtype=float).tobytes(), id(rec))
        cache = self.__dict__.setdefault("_pred", {})
        if key not in cache:
            if len(cache) > 8:
                cache.clear()
            cache[key] = self.model.predict(theta, self.input_matrix(rec))
        return cache[key]
