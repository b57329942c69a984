"""Fits of a plant with a set of effects, through the calibration engine.

**Fitting copy.** The fits see the rows of the recording chosen by the plant
(:meth:`~exo_opt.diagnosis.plant.Plant.fitting_rows`): about ``fit_samples`` of them — a
uniform decimation plus, for plants with memory, every turning point of the input and the
rows a delayed input needs after it, so play and stick/slip stay exact on the kept rows —
and the plant's smooth chain is built over those rows from the full-rate input (a delay
interpolates the full-rate series, not the decimated one).

**One engine problem per effect set.** For an effect set E the measurement model is the
plant's smooth CasADi chain ŷ_c(θ) with θ = (free nominal parameters, parameters of E); the
calibration engine (:class:`~exo_opt.calibration.CalibrationProblem`) sets it up once and
re-solves it for every start, blocked fold and block bootstrap (only rows and warm starts
change). For a plant whose smooth chain takes the recorded data as arguments
(:meth:`~exo_opt.diagnosis.plant.Plant.smooth_template`), the set-up problem is kept on the
plant and rebound to every later recording whose fitting copy has the same shape (padded to
:data:`PAD_ROWS`), so a second recording of a protocol builds nothing. It solves the
weighted MAP problem

    min_θ  ½ Σ_c Σ_k ((ŷ_c(θ)_k − y_ck)/σ_c)²  +  ½ Σ_j ((θ_j − off_j)/σ_p,j)²,  lower ≤ θ ≤ upper

with σ_c the channel's noise floor and the effect priors centred on "off", by a bounded
Levenberg–Marquardt on one CasADi function of the weighted residual and its exact Jacobian
(``FitSettings.solver = "lm"``, the default: building an IPOPT NLP for a 2000-row series cost
more than all its solves) or by IPOPT with the Gauss–Newton Hessian (``"ipopt"``). Every fit is then evaluated with the plant's *exact* simulation at
the full sample rate: residuals e_c = y_c − ŷ_c, weighted RSS χ² = Σ (e_c/σ_c)², effective
sample count (the plant's, :meth:`~exo_opt.diagnosis.plant.Plant.effective_samples`: by
default AR(1) at its ``residual_spacing``, 1 for white sensor noise,
:func:`exo_opt.signals.residuals.effective_samples`; the rigid-body plant counts from the
residual's long-run variance at the sandwich's bandwidth) and BIC with it.

**Standard errors** (``FitSettings.covariance``): by default the heteroskedasticity- and
autocorrelation-consistent sandwich B⁻¹ Ω̂ B⁻¹ — bread B = JᵀJ + P⁻¹ (Gauss–Newton Hessian
of the MAP objective with the priors' information), meat Ω̂ the Newey–West (Bartlett) long-run
covariance of the full-rate score contributions s_t = J_tᵀ r_t
(:meth:`Fitter.sandwich_standard_errors`); or ("ar1") the engine's identifiability analysis
(Gauss–Newton covariance with the prior, scaled by the residual variance) inflated by one
factor √(N/N_eff) for autocorrelated residuals (:meth:`Fitter.scaled_standard_errors`).

**Score (Lagrange-multiplier) statistic** of a candidate c at a fitted model E: with r the
weighted exact residuals of E on the fitting rows and J the weighted Jacobian of the smooth
chain of E ∪ {c} at (θ̂_E, c at a tenth of its small magnitude — "off" itself is a kink of
memory effects, see :func:`_probe`; when E ∪ {c} keeps E's fitting rows, J is E's own Jacobian
beside central differences of the exact simulation in c's parameters, so no model of
E ∪ {c} is built to test c, :meth:`Fitter._score_jacobian`),
LM = g_cᵀ[(JᵀJ)⁻¹]_cc g_c / ĉ, g = Jᵀr, computed as the
drop of ‖r‖² when a Gauss–Newton step may use c's columns besides the nuisance ones (the same
at the restricted optimum; bounded when c is nearly collinear with them), and ĉ the residual
variance after the step that adds c, inflated by N/N_eff for autocorrelation and never below
1 (r is in noise-floor units); LM ~ χ²(dim c) when c is absent and the residual is white.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from exo_opt import effects as fx
from exo_opt.signals import residuals as rs
from exo_opt.calibration import CalibrationProblem, Channel, MeasurementModel, ParameterBlock, SolverSettings
from exo_opt.signals.recording import Recording as EngineRecording
from exo_opt.calibration.identifiability import analyze
from exo_opt.errors import DataError, InvalidValue, UnknownName
from exo_opt.diagnosis.plant import Plant, Recording, canonical


def quadrature_weights(rows: np.ndarray, n: int) -> np.ndarray:
    """w_k = √(share of the recording's time that fitting row k stands for × n_fit/n): the
    cells end half-way to the neighbouring rows, so Σ_k w_k² (·)_k ≈ (n_fit/n) Σ_all (·)
    and rows kept densely around turning points (for the memory) do not outweigh the rest."""
    rows = np.asarray(rows, dtype=float)
    edges = np.concatenate([[0.0], 0.5 * (rows[1:] + rows[:-1]), [float(n)]])
    cell = np.diff(edges)
    return np.sqrt(cell * rows.size / n)


class EffectModel(MeasurementModel):
    """Measurement model of a plant with an effect set on the fitting rows (engine adapter):
    symbolic = the plant's smooth chain, predict = its exact full-rate simulation at the rows.

    With a ``template`` (the plant's :meth:`~exo_opt.diagnosis.plant.Plant.smooth_template`)
    the recorded data enter as the model's inputs — row ``w`` the quadrature weights, rows
    ``u0 …`` the plant's input matrix (``inputs``: their values, (1 + m) × rows) — so the
    symbolic part, and the engine problem built on it, serve any recording of that shape."""

    pointwise = False
    symbol = "SX"
    expandable = True

    def __init__(self, plant: Plant, names: list[str], rec: Recording, rows: np.ndarray,
                 weights: np.ndarray | None = None, template: ca.Function | None = None,
                 inputs: np.ndarray | None = None):
        if template is not None and not template.is_a("SXFunction"):
            self.symbol = "MX"  # the scans kept (FitSettings.compile: the engine generates C)
        self.plant = plant
        self.names = canonical(names)
        self.effects = [fx.create(n) for n in self.names]
        self.rec = rec
        self.rows = np.asarray(rows, dtype=int)
        self.weights = np.ones(self.rows.size) if weights is None else np.asarray(weights, dtype=float)
        self.template = template
        self.input_values = inputs
        self.inputs = [] if template is None else ["w"] + [f"u{j}" for j in range(template.size1_in(1))]
        self.outputs = list(plant.channels)
        self.name = f"{plant.name} + {', '.join(self.names) or 'nothing'}"
        self._f = template if template is not None else plant.smooth(rec, self.effects, self.rows)
        self._jac = None

    def parameter_defaults(self):
        return self.plant.parameter_defaults(self.effects)

    def parameter_names(self) -> list[str]:
        return [d.name for d in self.parameter_defaults()]

    def symbolic(self, theta, U, A, Z):
        if self.template is not None:
            U = ca.DM(self.input_values) if U is None else U  # None: this model's own recording
            outs, w = self._f(theta, U[1:, :]), U[0, :]
        else:
            outs, w = self._f(theta), ca.DM(self.weights).T
        outs = outs if isinstance(outs, (list, tuple)) else [outs]
        return ca.vertcat(*[w * ca.reshape(o, 1, -1) for o in outs]), ca.SX.zeros(0, 1)

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """∂(w ŷ)/∂θ of the smooth chain at the fitting rows (quadrature weights w), rows
        channel-major (c, k)."""
        if self._jac is None:
            th = (ca.MX if self.symbol == "MX" else ca.SX).sym("theta", self._f.size1_in(0))
            Y, _ = self.symbolic(th, None, None, None)
            self._jac = ca.Function("dydtheta", [th], [ca.jacobian(ca.vec(Y[:, : self.rows.size].T), th)])
        return np.array(self._jac(theta))

    def predict(self, theta, U=None):
        nominal = np.asarray(theta)[: len(self.plant.nominal_defaults())]
        sim = self.plant.simulate(self.rec, with_values(self.names, self.parameter_names(), theta), nominal=nominal)
        out = np.vstack([self.weights * sim[c][self.rows] for c in self.outputs])
        n = self.rows.size if self.input_values is None else self.input_values.shape[1]
        return np.pad(out, ((0, 0), (0, n - self.rows.size)))


PAD_ROWS = 64
"""Fitting copies of plants with a smooth template are padded (weight 0) to a multiple of
this many rows, so recordings whose fitting rows differ by a few turning points share one
built effect model."""

SHARED_MODELS = 64
"""Built effect models (templates and set-up engine problems) a plant keeps at most."""

WINDOW_MOVES = 8
"""Times a solve may move to another fitting window before it is taken where it stopped
(:meth:`Fitter._solve_in_windows`; a delay crosses the 30 ms range in 5 moves of 3 samples)."""


def prior_terms(plant: Plant, names: list[str]):
    """θ components of an effect set with their priors: (defaults, finite-prior mask, prior σ
    (1 where none), prior weights 1/σ (0 where none), prior means) [SI]."""
    defaults = plant.parameter_defaults([fx.create(n) for n in canonical(names)])
    finite = np.array([np.isfinite(d.std) and d.std > 0 for d in defaults])
    std = np.array([d.std if f else 1.0 for d, f in zip(defaults, finite)])
    return defaults, finite, std, np.where(finite, 1.0 / std, 0.0), np.array([d.nominal for d in defaults])


def with_values(names: list[str], param_names: list[str], theta: np.ndarray) -> list[fx.Effect]:
    """Effect objects with values taken from a θ vector (components ``effect.param``)."""
    vals = dict(zip(param_names, np.asarray(theta, dtype=float)))
    out = []
    for n in names:
        cls = fx.effect_class(n)
        out.append(cls(**{p.name: float(np.clip(vals.get(f"{n}.{p.name}", p.off), p.lower, p.upper))
                          for p in cls.parameters}))
    return out


PROBE = 0.1
"""The score test's Jacobian is taken at the candidate's parameters PROBE × their typical
small magnitude away from "off", inside the physical range."""


def _probe(theta: np.ndarray, names: list[str], candidate: str) -> np.ndarray:
    """θ with the candidate at a tenth of a small instance of it (:data:`PROBE`).

    "Off" is a kink for memory effects (a zero-width play has no direction to remember; a
    delay is interpolated from whole samples), so the derivative there depends on how the
    kink is smoothed; a tenth of the effect's small magnitude is past the smoothing corners
    and far below anything the data could show, so the Jacobian there is the one-sided
    derivative of a small effect."""
    th = np.array(theta, dtype=float)
    cls = fx.effect_class(candidate)
    for q in cls.parameters:
        k = names.index(f"{candidate}.{q.name}")
        th[k] = q.off + PROBE * (q.small - q.off)
    return th


class Deferred(Mapping):
    """A read-only mapping computed on first access — a fit's standard errors and intervals:
    most fits of a search are only compared by χ², and the sandwich costs a Jacobian. Pickles
    as the plain dict."""

    def __init__(self, compute):
        self._compute, self._data = compute, None

    def _get(self) -> dict:
        if self._data is None:
            self._data, self._compute = dict(self._compute()), None
        return self._data

    def __getitem__(self, key):
        return self._get()[key]

    def __iter__(self):
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())

    def __repr__(self) -> str:
        return repr(self._get())

    def __reduce__(self):
        return (dict, (self._get(),))


def intervals_95(theta: dict[str, float], se: dict[str, float]) -> dict[str, tuple[float, float]]:
    """95 % intervals θ ± 1.96·se of the components with a standard error [SI]."""
    return {k: (theta[k] - 1.96 * v, theta[k] + 1.96 * v) for k, v in se.items()}


@dataclass
class Fit:
    """One fitted effect set, evaluated exactly at the full rate.

    names: effects; theta: {component: value} [SI]; se / intervals: inflated standard errors
    and 95 % intervals; residuals: {channel: y − ŷ}; chi2: weighted RSS; n_eff: effective
    samples (all channels); bic; success / iterations / time_s of the solve.
    """

    names: list[str]
    theta: dict[str, float]
    se: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    residuals: dict[str, np.ndarray]
    chi2: float
    n: int
    n_eff: float
    n_params: int
    success: bool = True
    iterations: int = 0
    time_s: float = 0.0

    def rms(self) -> dict[str, float]:
        return {c: float(np.sqrt(np.mean(e ** 2))) for c, e in self.residuals.items()}

    def bic(self, n_eff: float | None = None) -> float:
        """BIC with autocorrelated residuals: n_eff log(χ²/n) + p log n_eff (per-sample χ²)."""
        ne = self.n_eff if n_eff is None else n_eff
        return rs.gaussian_ic(self.chi2, ne, self.n_params, "bic", n=self.n)

    def values(self, name: str) -> dict[str, float]:
        return {k.split(".", 1)[1]: v for k, v in self.theta.items() if k.split(".", 1)[0] == name}

    def effects(self) -> list[fx.Effect]:
        return with_values(self.names, list(self.theta), np.array(list(self.theta.values())))

    def nominal_vector(self, plant: Plant) -> np.ndarray:
        return np.array([self.theta.get(d.name, d.nominal) for d in plant.nominal_defaults()])


COVARIANCES = ("sandwich", "ar1")
SOLVERS = ("lm", "ipopt")
LM_TOL = 1e-10
"""Relative cost / step / gradient tolerance of the ``lm`` fits (the MAP optimum to ≈ 1e-6 of
its parameters, as IPOPT's ``tol = 1e-7`` reaches it)."""


@dataclass
class FitSettings:
    """fit_samples: about this many rows in the fitting copy; tol / max_iter: IPOPT;
    hessian: "gauss-newton" (JᵀJ, cheap to build for long series) or "exact";
    nominal_starts: extra starts of the nominal fit drawn from the priors of the plant's
    free nominal parameters (seeded; a calibration can have symmetric minima, e.g. an
    offset that enters squared, where the nominal start is a saddle); covariance: standard
    errors of a fit, "sandwich" (autocorrelation-consistent, :meth:`Fitter.sandwich_standard_errors`)
    or "ar1" (Gauss–Newton inflated by one AR(1) factor, :meth:`Fitter.scaled_standard_errors`);
    bandwidth: Bartlett bandwidth of the sandwich [samples] (None: :meth:`Fitter.bandwidth`);
    solver: "lm" (bounded Levenberg–Marquardt on one CasADi function of the residual and its
    exact Jacobian, :class:`~exo_opt.calibration.SolverSettings` ``method``; nothing to set up
    beyond that function; it stops at a relative cost or step change of :data:`LM_TOL`) or
    "ipopt" (the NLP, with ``tol``; set-up ≈ 1 s for a 2000-row series with a delay);
    max_iter applies to either; compile: with ``lm`` and a plant with a smooth template, the
    effect models' residual, Jacobian and Gauss–Newton terms are generated as C and compiled
    (about 1.5 s per effect set and fitting-copy shape the first time, then cached on disk under
    ``$EXO_OPT_CACHE`` for every later process; solves 1.1–2.8× faster on the SEA bench; the same numbers to
    rounding): worth it for many recordings of one protocol. Without a C compiler it is off."""

    fit_samples: int = 1000
    tol: float = 1e-7
    max_iter: int = 80
    hessian: str = "gauss-newton"
    nominal_starts: int = 4
    covariance: str = "sandwich"
    bandwidth: int | None = None
    solver: str = "lm"
    compile: bool = False

    def __post_init__(self):
        if self.solver not in SOLVERS:
            raise UnknownName("fit solver", str(self.solver), SOLVERS, where="fit settings")
        if not isinstance(self.compile, bool):
            raise InvalidValue(f"fit settings: compile must be true or false, got {self.compile!r}")
        if self.covariance not in COVARIANCES:
            raise UnknownName("covariance", str(self.covariance), COVARIANCES, where="fit settings")
        if self.bandwidth is not None and (isinstance(self.bandwidth, bool) or not isinstance(self.bandwidth, int)
                                           or self.bandwidth < 0):
            raise InvalidValue(f"fit settings: bandwidth must be a whole number of samples ≥ 0, got {self.bandwidth!r}")


@dataclass
class FittingCopy:
    """The rows of the recording a set of fits sees: full-rate indices ``rows``, quadrature
    weights, which rows belong to the uniform decimation, and the weighted engine data; with a
    plant's smooth template, ``inputs`` ((1 + m) × rows of the data: weights and the plant's
    input matrix, padded with zero weight to :data:`PAD_ROWS`), also columns of ``data``."""

    rows: np.ndarray
    weights: np.ndarray
    uniform: np.ndarray
    data: EngineRecording
    inputs: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(self.rows.size)

    def select(self, train: np.ndarray | None) -> np.ndarray | None:
        """Indices of this copy's rows inside a full-rate boolean mask (None: all)."""
        return None if train is None else np.flatnonzero(np.asarray(train, dtype=bool)[self.rows])

    def interpolation(self, n: int) -> tuple:
        """The linear interpolation M (n × rows) from this copy's rows to the full-rate samples
        0 … n−1 (``np.interp``'s, ends held), as (segment start i_t, weight λ_t, diagonal and
        first off-diagonal of the tridiagonal MᵀM): sample t is (1 − λ_t)·v[i_t] + λ_t·v[i_t + 1].
        Built once per copy."""
        memo = self.__dict__.setdefault("_interp", {})
        if n not in memo:
            rows = np.asarray(self.rows, dtype=float)
            m = max(rows.size, 1)
            t = np.arange(n, dtype=float)
            if rows.size < 2:
                i, lam = np.zeros(n, dtype=int), np.zeros(n)
            else:
                i = np.clip(np.searchsorted(rows, t, side="right") - 1, 0, rows.size - 2)
                lam = np.clip((t - rows[i]) / (rows[i + 1] - rows[i]), 0.0, 1.0)
            j = np.minimum(i + 1, m - 1)
            diag = np.bincount(i, (1 - lam) ** 2, minlength=m) + np.bincount(j, lam ** 2, minlength=m)
            off = np.bincount(i, (1 - lam) * lam, minlength=m)[: m - 1]
            memo[n] = (i, lam, diag, off)
        return memo[n]

    def interpolate_transposed(self, r: np.ndarray) -> np.ndarray:
        """Mᵀ r for a full-rate vector r (:meth:`interpolation`)."""
        i, lam, _, _ = self.interpolation(r.size)
        m = max(self.rows.size, 1)
        return (np.bincount(i, (1 - lam) * r, minlength=m)
                + np.bincount(np.minimum(i + 1, m - 1), lam * r, minlength=m))

    def interpolated_gram(self, J: np.ndarray, n: int) -> np.ndarray:
        """(MJ)ᵀ(MJ) = Jᵀ MᵀM J for J (rows × p) given on this copy's rows, M to n samples."""
        _, _, diag, off = self.interpolation(n)
        G = (J * diag[:, None]).T @ J
        if J.shape[0] > 1:
            C = (J[:-1] * off[:, None]).T @ J[1:]
            G = G + C + C.T
        return G


class Fitter:
    """Fits effect sets of a plant on one recording (one engine problem per set, cached).

    rec: the full recording; sigma: noise floor per channel [channel units]; universe: the
    candidate effects. Every set is fitted on the rows the plant keeps for it
    (:meth:`~exo_opt.diagnosis.plant.Plant.fitting_rows`, one uniform decimation for all;
    e.g. the SEA adds the rows after each turning point only to sets with a delay); folds
    and bootstraps are full-rate masks, so every copy sees the same time spans.
    """

    def __init__(self, plant: Plant, rec: Recording, sigma: dict[str, float],
                 settings: FitSettings | None = None, universe: list[str] | None = None):
        self.plant = plant
        self.rec = rec
        self.sigma = dict(sigma)
        self.settings = settings or FitSettings()
        self.universe = canonical(universe if universe is not None else plant.candidates)
        self.dt = float(np.median(np.diff(rec.t))) if len(rec) > 1 else 1.0
        self.decimate = self._decimation()
        self._copies: dict[tuple, FittingCopy] = {}
        self._copy_of: dict[tuple, tuple] = {}               # effect set -> key of its copy
        self._models: dict[tuple, EffectModel] = {}
        self._problems: dict[tuple, CalibrationProblem] = {}
        self._setups: dict[tuple, CalibrationProblem] = {}  # set-up problems, shared by with_recording
        self._score_cache: dict[tuple, np.ndarray] = {}       # nuisance Jacobians of the score test
        self._scores: dict[tuple, tuple] = {}                 # full-rate score contributions of fits
        self._fits: dict[tuple, Fit] = {}                     # fits by their arguments
        self._solves: dict[tuple, tuple] = {}                 # solves by (set, start, training rows)
        self._sims: dict[tuple, dict] = {}                    # exact simulations by effect values
        self._windowed: dict[tuple, tuple] = {}               # effect set -> (effects, fitted in windows?)
        self.n_solves, self.solve_time, self.setup_time = 0, 0.0, 0.0
        self.n_setups = 0                                      # engine problems this fitter set up
        self.n_simulations = 0                                 # exact full-rate simulations run

    def with_sigma(self, sigma: dict[str, float]) -> "Fitter":
        """The same fitting copies and smooth chains with other noise floors (engine problems,
        whose channel weights they set, are built anew)."""
        other = self._derived()
        other.sigma = dict(sigma)
        other._setups = {}
        return other

    def _derived(self) -> "Fitter":
        """A copy of this fitter without what depends on the noise floors or the recorded
        channels: engine problems, score Jacobians, score contributions and fits."""
        other = Fitter.__new__(Fitter)
        other.__dict__.update(self.__dict__)
        other._problems, other._score_cache, other._scores, other._fits, other._solves = {}, {}, {}, {}, {}
        return other

    def with_recording(self, rec: Recording) -> "Fitter":
        """The same fitting rows, smooth chains and engine problems on another recording with
        the same time column and inputs (e.g. a model's simulated prediction of the same
        experiment): only the recorded channels differ, and they enter the engine problems
        as parameters, so nothing is set up again (:meth:`CalibrationProblem.with_data`).
        Fits on the two are identical to fits by separate fitters."""
        for c in ["t", *self.plant.inputs]:
            if c in self.rec.columns and not np.array_equal(rec[c], self.rec[c]):
                raise DataError(f"{rec.source or 'recording'}: column '{c}' differs from the fitted recording's; "
                                "a fitter moves only to a recording of the same experiment")
        other = self._derived()
        other.rec = rec
        other._copies, other._copy_of, other._sims = {}, {}, {}
        other.n_solves, other.solve_time, other.setup_time = 0, 0.0, 0.0
        other.n_setups = other.n_simulations = 0
        return other

    def _decimation(self) -> int:
        """Uniform decimation to ``fit_samples`` rows, widened when the rows the plant adds
        for the whole candidate list (turning points, delay windows) would more than double
        that."""
        n, budget = len(self.rec), max(int(self.settings.fit_samples), 8)
        dec = max(1, int(np.ceil(n / budget)))
        rows = self.plant.fitting_rows(self.rec, dec, [fx.create(e) for e in self.universe])
        extra = rows.size - len(range(0, n, dec))
        if rows.size > 2 * budget:
            dec = max(dec, int(np.ceil(n / max(2 * budget - extra, budget // 3))))
        return dec

    def window(self, names, values) -> int | None:
        """The fitting window of an effect set at parameter values ``values`` ({component:
        value}, or an array over :meth:`active`'s components) — the plant's
        :meth:`~exo_opt.diagnosis.plant.Plant.fitting_window`; None: the set has one copy."""
        key = tuple(names)
        if key not in self._windowed:  # sets the plant never windows are asked once
            effs = [fx.create(n) for n in canonical(names)]
            self._windowed[key] = (effs, self.plant.fitting_window(effs, {}, self.dt) is not None)
        effs, windowed = self._windowed[key]
        if not windowed:
            return None
        if not isinstance(values, Mapping):
            values = dict(zip(self.active(names), np.asarray(values, dtype=float)))
        return self.plant.fitting_window(effs, values, self.dt)

    def copy(self, names, window: int | None = None) -> FittingCopy:
        """The fitting copy of an effect set (in a window of the plant's
        :meth:`~exo_opt.diagnosis.plant.Plant.fitting_window`; shared by the sets that keep the
        same rows and read the same inputs)."""
        names = tuple(canonical(names))
        window = self.window(names, {}) if window is None else window
        if (names, window) in self._copy_of:
            return self._copies[self._copy_of[(names, window)]]
        effs = [fx.create(n) for n in names]
        if window is None:
            rows = np.asarray(self.plant.fitting_rows(self.rec, self.decimate, effs), dtype=int)
            U = self.plant.smooth_inputs(self.rec, effs, rows)
            size = None
        else:
            rows = np.asarray(self.plant.fitting_rows(self.rec, self.decimate, effs, window=window), dtype=int)
            U = self.plant.smooth_inputs(self.rec, effs, rows, window=window)
            size = self.plant.window_rows_bound(self.rec, self.decimate, effs)
        key = (rows.tobytes(), None if U is None else U.shape, window)
        if key not in self._copies:
            w = quadrature_weights(rows, len(self.rec))
            cols = {c: w * self.rec[c][rows] for c in self.plant.channels}
            inputs = None
            if U is not None:
                pad = -(size or rows.size) % PAD_ROWS + (size or rows.size) - rows.size
                inputs = np.vstack([np.pad(w, (0, pad)), np.pad(np.asarray(U, dtype=float), ((0, 0), (0, pad)), mode="edge")])
                cols = {c: np.pad(v, (0, pad)) for c, v in cols.items()}
                cols.update({"w": inputs[0], **{f"u{j}": inputs[1 + j] for j in range(U.shape[0])}})
            self._copies[key] = FittingCopy(rows, w, rows % self.decimate == 0,
                                            EngineRecording(cols, self.rec.source or "recording"), inputs)
        self._copy_of[(names, window)] = key
        return self._copies[key]

    def _shared(self, key: tuple, cp: FittingCopy) -> dict:
        """The plant's built effect model of a set for data of ``cp``'s shape: the template
        and (once a fitter has set it up) the engine problem, reused by every recording of
        that shape (:meth:`~exo_opt.diagnosis.plant.Plant.smooth_template`)."""
        store = self.plant.__dict__.setdefault("_shared_models", {})
        dt = self.dt
        S = self.settings
        symbol = "MX" if self._compiled() else "SX"
        skey = (key, cp.inputs.shape, round(dt, 12), self.plant.template_key(), S.solver, S.tol, S.max_iter, S.hessian,
                symbol)
        if skey not in store:
            if len(store) >= SHARED_MODELS:
                store.pop(next(iter(store)))
            t0 = time.perf_counter()
            template = self.plant.smooth_template([fx.create(n) for n in key], dt,
                                                  (cp.inputs.shape[0] - 1, cp.inputs.shape[1]), symbol=symbol)
            store[skey] = {"template": template, "problem": None}
            self.setup_time += time.perf_counter() - t0
        return store[skey]

    def _compiled(self) -> bool:
        """Whether the effect models are generated as C (``FitSettings.compile``, ``lm``, a C compiler)."""
        from exo_opt.model.compiled import find_compiler

        return bool(self.settings.compile and self.settings.solver == "lm" and find_compiler())

    # ------------------------------------------------------------ per effect set
    def _check(self, names) -> tuple:
        names = canonical(names)
        for n in names:
            if n not in self.universe:
                raise UnknownName("candidate effect", n, self.universe, where="fit")
        return tuple(names)

    def model(self, names, window: int | None = None) -> EffectModel:
        """The smooth chain of an effect set on its fitting rows (in ``window``, default that of
        "off"; built once)."""
        key = self._check(names)
        window = self.window(key, {}) if window is None else window
        if (key, window) not in self._models:
            t0 = time.perf_counter()
            cp = self.copy(key, window)
            template = None if cp.inputs is None else self._shared(key, cp)["template"]
            self._models[(key, window)] = EffectModel(self.plant, list(key), self.rec, cp.rows, cp.weights, template,
                                                      cp.inputs)
            self.setup_time += time.perf_counter() - t0
        return self._models[(key, window)]

    def problem(self, names, window: int | None = None) -> CalibrationProblem:
        """The engine problem of an effect set (built and set up once, re-solved after; the
        copies of other windows and recordings rebind its data)."""
        key = self._check(names)
        window = self.window(key, {}) if window is None else window
        if (key, window) not in self._problems and key in self._setups:
            self._problems[(key, window)] = self._setups[key].with_data(
                self.copy(key, window).data, model=None if window is None else self.model(key, window))
        if (key, window) not in self._problems:
            model = self.model(key, window)
            t0 = time.perf_counter()
            cp = self.copy(key, window)
            channels = [Channel(c, sigma=self.sigma[c]) for c in self.plant.channels]
            shared = None if cp.inputs is None else self._shared(key, cp)
            if shared is not None and shared["problem"] is not None:
                pr = shared["problem"].with_data(cp.data, model=model, channels=channels)
            else:
                blocks = [ParameterBlock(d.name, components=[d.name]) for d in model.parameter_defaults()]
                pr = CalibrationProblem(model, blocks, channels, cp.data, name="diagnosis",
                                        settings=SolverSettings(tol=self.settings.tol if self.settings.solver == "ipopt" else LM_TOL,
                                                                max_iter=self.settings.max_iter,
                                                                hessian=self.settings.hessian, method=self.settings.solver,
                                                                extra={"ipopt.mu_strategy": "adaptive"}))
                pr.setup()
                self.n_setups += 1
                if shared is not None:
                    shared["problem"] = pr
            self._problems[(key, window)] = self._setups[key] = pr
            self.setup_time += time.perf_counter() - t0
        return self._problems[(key, window)]

    def active(self, names) -> list[str]:
        """θ components fitted for an effect set: free nominal parameters and the set's."""
        return [d.name for d in self.plant.parameter_defaults([fx.create(n) for n in canonical(names)])]

    def fit(self, names, start: dict[str, float] | None = None, train: np.ndarray | None = None,
            evaluate: bool = True, also_from: list[str] = ()) -> Fit:
        """Fit the effect set ``names`` on the fitting rows inside ``train`` (a boolean mask
        over the full-rate samples, default all), warm-started from ``start``; ``evaluate``:
        exact full-rate evaluation with standard errors (else only θ). ``also_from``: effects whose
        parameters are also started at their typical large magnitude (a second start; the
        lower MAP cost wins) — piecewise-smooth parts such as an interpolated delay have
        local minima a start at "off" can stop in. A fit is a function of these arguments:
        asked again with the same ones (e.g. a fold of the current model at the next step, or
        a competitor the search already fitted from the same start), the same Fit is returned."""
        names = list(self._check(names))
        key = (tuple(names), tuple(sorted((start or {}).items())),
               None if train is None else np.packbits(np.asarray(train, dtype=bool)).tobytes(),
               bool(evaluate), tuple(also_from))
        if key not in self._fits:
            if len(self._fits) > 64:
                self._fits.clear()
            self._fits[key] = self._fit(names, start, train, evaluate, also_from)
        return self._fits[key]

    def _fit(self, names: list[str], start, train, evaluate: bool, also_from) -> Fit:
        act = self.active(names)
        if not act:
            return self.evaluate(names, {})
        p = self.problem(names, self.window(names, dict(start or {}))).params  # the first start's window
        starts = [dict(start or {})]
        nominal = self.plant.nominal_defaults()
        if not names and nominal and self.settings.nominal_starts:
            rng = np.random.default_rng(0)
            for _ in range(self.settings.nominal_starts):
                starts.append({d.name: float(np.clip(d.nominal + (d.std if np.isfinite(d.std) else 0.0)
                                                     * rng.standard_normal(), d.lower, d.upper)) for d in nominal})
        if also_from:
            starts.append({**starts[0], **{f"{n}.{q.name}": q.large for n in also_from
                                           for q in fx.effect_class(n).parameters}})
        sols = []
        for st in starts:
            th0 = p.nominal.copy()
            for k, v in st.items():
                if k in p.names:
                    th0[p.names.index(k)] = v
            # one solve per (set, start, training rows): a later fit that shares a start with
            # an earlier one (a backward pass's cold start is the search's first) reuses it
            skey = (tuple(names), th0.tobytes(), None if train is None else np.packbits(np.asarray(train, dtype=bool)).tobytes())
            if skey not in self._solves:
                if len(self._solves) > 128:
                    self._solves.clear()
                self._solves[skey] = self._solve_in_windows(names, th0, train, p.names)
            sols.append(self._solves[skey])
        f = None
        if len({w for _, w in sols}) == 1:  # one copy: the lower MAP cost on it wins
            sol = min(sols, key=lambda x: x[0].cost)[0]
        else:  # costs on different rows do not compare: the exact full-rate MAP objective decides
            best = np.inf
            for s, _ in sols:
                th = {k: float(s.theta[p.names.index(k)]) for k in act}
                e = self.evaluate(names, th)
                obj = e.chi2 + self._prior_chi2(names, th)
                if obj < best:
                    best, sol, f = obj, s, e
        theta = {k: float(sol.theta[p.names.index(k)]) for k in act}
        if not evaluate:
            return Fit(names, theta, {}, {}, {}, np.nan, 0, np.nan, len(act), sol.success, sol.iterations, sol.time_s)
        f = f if f is not None else self.evaluate(names, theta)
        if train is None:  # computed when first read
            f.se = Deferred(lambda: self.standard_errors(f))
            f.intervals = Deferred(lambda: intervals_95(theta, f.se))
        f.success, f.iterations, f.time_s = sol.success, sol.iterations, sol.time_s
        return f

    def _solve_in_windows(self, names: list[str], th0: np.ndarray, train, names_all: list[str]) -> tuple:
        """One solve of a set from θ₀ (the engine's full θ vector) on the fitting rows inside
        ``train``, in the plant's fitting window of θ₀ (``names_all``: the components of θ₀);
        a solution that leaves its window is solved again from there in the window it moved to
        (the plant's :meth:`~exo_opt.diagnosis.plant.Plant.fitting_window`), until it stays.
        Returns (solution, window)."""
        window = self.window(names, dict(zip(names_all, th0)))
        effs = [fx.create(n) for n in canonical(names)]
        for _ in range(WINDOW_MOVES + 1):
            pr = self.problem(names, window)
            rows = self.copy(names, window).select(train)
            t0 = time.perf_counter()
            s = pr.solve(theta_start=th0[pr.params.free], rows=rows, identifiability=False)
            self.n_solves += 1
            self.solve_time += time.perf_counter() - t0
            nxt = None if window is None else self.plant.fitting_window(effs, dict(zip(names_all, s.theta)), self.dt,
                                                                         current=window)
            if nxt is None or nxt == window:
                break
            window, th0 = nxt, np.asarray(s.theta, dtype=float).copy()
        return s, window

    def _prior_chi2(self, names, theta: dict[str, float]) -> float:
        """Σ ((θ − μ)/σ_prior)² over the components of a set with a finite prior."""
        defaults, _, _, w, mu = prior_terms(self.plant, names)
        x = np.array([theta.get(d.name, d.nominal) for d in defaults])
        return float(np.sum((w * (x - mu)) ** 2))

    def _weighted_jacobian(self, names, theta: np.ndarray) -> np.ndarray:
        """Jacobian of the weighted fitting residuals w(ŷ − y)/σ (channel-major rows): the
        engine problem's own Jacobian with the ``lm`` solver (every component of θ is free
        there), else the smooth chain's (:meth:`EffectModel.jacobian`)."""
        w = self.window(names, theta)
        if self.settings.solver == "lm":
            pr = self.problem(names, w)
            if pr.params.n_free == len(theta):
                t0 = time.perf_counter()
                J = pr.weighted_jacobian(np.asarray(theta, dtype=float))[:, : self.copy(names, w).n]  # padding off
                self.setup_time += time.perf_counter() - t0
                return J.reshape(-1, J.shape[2])
        t0 = time.perf_counter()
        J = self.model(names, w).jacobian(theta)
        self.setup_time += time.perf_counter() - t0
        return J / np.repeat([self.sigma[c] for c in self.plant.channels], self.copy(names, w).n)[:, None]

    def standard_errors(self, f: Fit) -> dict[str, float]:
        """Standard errors of a full fit [SI] (``FitSettings.covariance``): the sandwich
        (:meth:`sandwich_standard_errors`, default) or the scaled Gauss–Newton one
        (:meth:`scaled_standard_errors`)."""
        if self.settings.covariance == "sandwich":
            return self.sandwich_standard_errors(f)
        return self.scaled_standard_errors(f)

    def scaled_standard_errors(self, f: Fit) -> dict[str, float]:
        """Standard errors of a full fit [SI]: the engine's identifiability analysis
        (:func:`~exo_opt.calibration.identifiability.analyze`: Gauss–Newton covariance with the
        priors) of the quadrature Jacobian scaled to the full recording (×√(N/n_fit)) with
        the full-rate residual variance χ²/N, inflated by √(N/N_eff) for autocorrelation
        (one AR(1) factor for every parameter)."""
        m = self.model(f.names, self.window(f.names, f.theta))
        names = m.parameter_names()
        th = np.array([f.theta[k] for k in names])
        J = self._weighted_jacobian(f.names, th) * np.sqrt(len(self.rec) / self.copy(f.names, self.window(f.names, th)).n)
        c_full = f.chi2 / max(f.n - len(names), 1)
        std = np.array([d.std for d in m.parameter_defaults()])
        ident = analyze(J, names, np.ones(len(names)), std, th, c_full * max(J.shape[0] - len(names), 1))
        infl = np.sqrt(max(1.0, f.n / max(f.n_eff, 1.0)))
        return {k: float(v * infl) for k, v in ident.standard_errors.items()}

    def scores(self, f: Fit) -> tuple[np.ndarray, np.ndarray, int]:
        """Full-rate score contributions of a fit: (S, JᵀJ, bandwidth).

        S (N × p): s_t = Σ_c J_c,t r_c,t with r_c,t = e_c,t/σ_c the weighted exact residual
        and J_c,t = ∂ŷ_c,t/∂θ / σ_c the smooth chain's Jacobian, linearly interpolated in time
        between the fitting rows (it varies on the time scale of the inputs, the rows resolve
        it; memory effects keep their turning points among the rows); JᵀJ = Σ_t,c J_c,t J_c,tᵀ;
        bandwidth [samples]: :meth:`bandwidth` of S.

        With the plant's ``scores_at_fitting_rows``, S is that of the estimator the fit
        solved, Σ_k c_k s_{t_k} over the fitting rows t_k (c_k = w_k² N/n_fit the full-rate
        samples row k stands for, w_k its quadrature weight; zero at the other rows), so the
        sandwich's variance is that of the decimated fit: for a white residual c_k ≈ d (the
        decimation) and Var ≈ d Σ_t s_t s_tᵀ, d times the full-rate value; for a residual
        correlated over more than d samples the two agree."""
        m = self.model(f.names, self.window(f.names, f.theta))
        names = m.parameter_names()
        th = np.array([f.theta[k] for k in names])
        key = (tuple(f.names), th.tobytes())
        if key in self._scores:
            return self._scores[key]
        cp = self.copy(f.names, self.window(f.names, th))
        chans = self.plant.channels
        Jw = self._weighted_jacobian(f.names, th).reshape(len(chans), cp.n, len(names)) / cp.weights[None, :, None]
        n = len(self.rec)
        t = np.arange(n, dtype=float)
        S = np.zeros((n, len(names)))
        JtJ = np.zeros((len(names), len(names)))
        for i, c in enumerate(chans):
            Jc = np.column_stack([np.interp(t, cp.rows, Jw[i, :, k]) for k in range(len(names))])
            S += Jc * (f.residuals[c] / self.sigma[c])[:, None]
            JtJ += Jc.T @ Jc
        L = self.bandwidth(S)
        if getattr(self.plant, "scores_at_fitting_rows", False):
            at = np.zeros(n)
            at[cp.rows] = cp.weights ** 2 * n / cp.n
            S = S * at[:, None]
        if len(self._scores) > 4:
            self._scores.clear()
        self._scores[key] = (S, JtJ, L)
        return self._scores[key]

    def gradient(self, f: Fit) -> tuple[np.ndarray, np.ndarray]:
        """(Σ_t s_t, JᵀJ) of :meth:`scores` without the N × p contributions: with J_c = M Jw_c
        (M the copy's interpolation, :meth:`FittingCopy.interpolation`),
        Σ_t s_t = Σ_c Jw_cᵀ Mᵀ r_c and JᵀJ = Σ_c Jw_cᵀ MᵀM Jw_c (MᵀM tridiagonal) — the same
        numbers up to rounding, for the steps that need only the gradient
        (:func:`~exo_opt.diagnosis.competitors.polish_could_matter`)."""
        m = self.model(f.names, self.window(f.names, f.theta))
        names = m.parameter_names()
        th = np.array([f.theta[k] for k in names])
        key = (tuple(f.names), th.tobytes())
        if key in self._scores or getattr(self.plant, "scores_at_fitting_rows", False):
            S, JtJ, _ = self.scores(f)
            return S.sum(axis=0), JtJ
        cp = self.copy(f.names, self.window(f.names, th))
        chans = self.plant.channels
        Jw = self._weighted_jacobian(f.names, th).reshape(len(chans), cp.n, len(names)) / cp.weights[None, :, None]
        g = np.zeros(len(names))
        JtJ = np.zeros((len(names), len(names)))
        for i, c in enumerate(chans):
            g += Jw[i].T @ cp.interpolate_transposed(f.residuals[c] / self.sigma[c])
            JtJ += cp.interpolated_gram(Jw[i], len(self.rec))
        return g, JtJ

    def bandwidth(self, S: np.ndarray) -> int:
        """Bartlett bandwidth L [samples] of the sandwich: ``FitSettings.bandwidth`` if set;
        else the plant's correlation length when its signal processing sets one
        (:meth:`~exo_opt.diagnosis.plant.Plant.correlation_samples`, e.g. one period of the
        rigid-body conditioning cut-off); else the data-dependent AR(1) plug-in rule on the
        score contributions S (:func:`~exo_opt.signals.residuals.bartlett_bandwidth`,
        Andrews 1991), which widens the window for correlated scores and leaves white ones
        to the White estimate. Never more than N/4."""
        if self.settings.bandwidth is not None:
            return int(self.settings.bandwidth)
        hint = self.plant.correlation_samples(self.rec)
        if hint is not None:
            return int(min(max(hint, 0), S.shape[0] // 4))
        return rs.bartlett_bandwidth(S)

    def sandwich_standard_errors(self, f: Fit) -> dict[str, float]:
        """Heteroskedasticity- and autocorrelation-consistent (sandwich) standard errors of a
        full fit [SI].

        The MAP estimate solves g(θ̂) = Σ_t s_t(θ̂) + P⁻¹(θ̂ − θ_off) = 0 (module docstring;
        P = diag(σ_p²) the priors, s_t the full-rate score contributions, :meth:`scores`);
        linearizing, θ̂ − θ* ≈ −B⁻¹ Σ_t s_t with the bread B = JᵀJ + P⁻¹ (Gauss–Newton
        Hessian of the objective, the priors' information in it), so

            Cov θ̂ = B⁻¹ Ω̂ B⁻¹,   Ω̂ = Newey–West long-run covariance of the s_t
            (:func:`~exo_opt.signals.residuals.long_run_covariance`, bandwidth :meth:`bandwidth`)

        and se = √diag. Each parameter sees the residual spectrum through its own regressor:
        a parameter whose Jacobian overlaps the band where the residual is correlated (e.g.
        filtered-acceleration errors for a rotor inertia) gets the wider interval, a slow
        one (friction) the narrower. White residuals and no prior give back the plain
        c·(JᵀJ)⁻¹ with c = χ²/N. A direction neither data nor prior fix has an infinite
        error, as in :func:`~exo_opt.calibration.identifiability.analyze`."""
        m = self.model(f.names, self.window(f.names, f.theta))
        names = m.parameter_names()
        if not names:
            return {}
        S, JtJ, L = self.scores(f)
        std = np.array([d.std for d in m.parameter_defaults()])
        B = JtJ + np.diag(np.where(np.isfinite(std), 1.0 / np.where(np.isfinite(std), std, 1.0) ** 2, 0.0))
        scale = np.sqrt(np.maximum(np.diag(B), 1e-300))
        Bs = B / np.outer(scale, scale)
        eh, Vh = np.linalg.eigh(Bs)
        free_dir = eh <= 1e-12 * max(eh.max(), 1e-300)
        Binv = (Vh * np.where(free_dir, 0.0, 1.0 / np.where(free_dir, 1.0, eh))) @ Vh.T / np.outer(scale, scale)
        cov = Binv @ rs.long_run_covariance(S, L) @ Binv
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
        if free_dir.any():
            se = np.where(np.any(np.abs(Vh[:, free_dir]) > 1e-6, axis=1), np.inf, se)
        return {k: float(v) for k, v in zip(names, se)}

    def simulate(self, effects: list[fx.Effect], nominal: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The plant's exact full-rate simulation of the recording with these effects (and
        nominal parameters), memoized by their values: the evidence steps ask for the same
        model more than once (a fit's evaluation, its polish's start, a held-out fold's χ²).
        The arrays are shared: read them, do not write them."""
        key = (tuple((e.name, tuple(sorted(e.values.items()))) for e in effects),
               None if nominal is None else np.asarray(nominal, dtype=float).tobytes())
        if key not in self._sims:
            if len(self._sims) >= 24:
                self._sims.pop(next(iter(self._sims)))
            self._sims[key] = self.plant.simulate(self.rec, effects, nominal=nominal)
            self.n_simulations += 1
        return self._sims[key]

    def evaluate(self, names, theta: dict[str, float]) -> Fit:
        """Exact full-rate evaluation of an effect set with parameter values ``theta``."""
        names = canonical(names)
        defaults = self.plant.parameter_defaults([fx.create(n) for n in names])
        vals = {d.name: float(theta.get(d.name, d.nominal)) for d in defaults}
        act = list(vals)
        effs = with_values(names, act, np.array([vals[k] for k in act]))
        nom = np.array([vals[d.name] for d in self.plant.nominal_defaults()])
        sim = self.simulate(effs, nom)
        res = {c: self.rec[c] - sim[c] for c in self.plant.channels}
        chi2 = float(sum(np.sum((res[c] / self.sigma[c]) ** 2) for c in res))
        n_eff = float(sum(self.plant.effective_samples(self.rec, res[c]) for c in res))
        n = int(sum(r.size for r in res.values()))
        return Fit(names, vals, {}, {}, res, chi2, n, n_eff, len(act))

    def heldout_chi2(self, theta: dict[str, float], names, rows_full: np.ndarray) -> float:
        """Weighted RSS of the exact model on the full-rate rows ``rows_full``."""
        f = self.evaluate(names, theta)
        return float(sum(np.sum((f.residuals[c][rows_full] / self.sigma[c]) ** 2) for c in f.residuals))

    # ------------------------------------------------------------------ scores
    def score(self, current: Fit, candidate: str) -> tuple[float, int]:
        """Score statistic of ``candidate``'s parameters at "off" given the fitted ``current``
        (module docstring); returns (LM, degrees of freedom)."""
        set_ = current.names + [candidate]
        defaults = self.plant.parameter_defaults([fx.create(n) for n in canonical(set_)])
        names = [d.name for d in defaults]
        th = _probe(np.array([current.theta.get(d.name, d.nominal) for d in defaults]), names, candidate)
        chans = self.plant.channels
        cp = self.copy(set_, self.window(set_, th))
        r = np.concatenate([cp.weights * current.residuals[c][cp.rows] / self.sigma[c] for c in chans])
        J = self._score_jacobian(current, set_, names, th, candidate)
        cand = [k for k, n in enumerate(names) if n.split(".", 1)[0] == candidate]
        rest = [k for k in range(len(names)) if k not in cand]
        scale = np.sqrt(np.maximum(np.sum(J ** 2, axis=0), 1e-300))
        Js = J / scale

        def step(cols):  # residual after the Gauss-Newton step on these columns
            if not cols:
                return r
            return r - Js[:, cols] @ np.linalg.lstsq(Js[:, cols], r, rcond=1e-10)[0]

        # g_cᵀ[(JᵀJ)⁻¹]_cc g_c is the drop in the residual sum of squares when the step may
        # also use the candidate's columns (exact at the restricted optimum, where the
        # nuisance gradient vanishes; bounded, and ≈ 0 for a candidate collinear with them)
        r0, r1 = step(rest), step(rest + cand)
        # residual variance after the step that adds the candidate: the noise left once it is
        # allowed, inflated by N/N_eff for autocorrelation, never below the noise floor
        ru = r1.reshape(len(chans), -1)[:, cp.uniform]
        n_eff = sum(self.plant.effective_samples(self.rec, x, self.decimate) for x in ru)
        c = max(float(np.mean(ru ** 2)) * ru.size / max(n_eff, 1.0), 1.0)
        return max(float(r0 @ r0 - r1 @ r1), 0.0) / c, len(cand)

    def _score_jacobian(self, current: Fit, set_: list[str], names: list[str], theta: np.ndarray,
                        candidate: str) -> np.ndarray:
        """Weighted Jacobian (channel-major rows of ``set_``'s fitting copy, columns ``names``)
        of the score test at ``theta`` (the candidate at its probe).

        When ``set_`` keeps the rows of ``current`` (every candidate but a first delay) and
        the fits use the ``lm`` solver, nothing is built for it: the nuisance columns are the
        fitted model's own Jacobian at θ̂ (the candidate's probe changes them by O(probe)), and
        the candidate's columns are central differences of the plant's exact simulation,

            ∂ŷ_c/∂θ_j ≈ w (ŷ_c(θ + h e_j) − ŷ_c(θ − h e_j)) / (2 h σ_c),   h = 10⁻³ |small − off|,

        exact for the piecewise-linear memory and interpolation of the exact model between its
        kinks (the probe sits past the smoothing corners, see :func:`_probe`). Otherwise the
        smooth chain of ``set_`` is built and differentiated (:meth:`_weighted_jacobian`)."""
        chans = self.plant.channels
        cp = self.copy(set_, self.window(set_, theta))
        cur = self.copy(current.names, self.window(current.names, current.theta))
        if self.settings.solver != "lm" or not np.array_equal(cp.rows, cur.rows):
            return self._weighted_jacobian(set_, theta)
        J = np.zeros((len(chans) * cp.n, len(names)))
        own = self.active(current.names)
        if own:
            key = (tuple(current.names), np.array([current.theta[k] for k in own]).tobytes())
            if key not in self._score_cache:
                if len(self._score_cache) > 4:
                    self._score_cache.clear()
                self._score_cache[key] = self._weighted_jacobian(current.names,
                                                                 np.array([current.theta[k] for k in own]))
            J[:, [names.index(k) for k in own]] = self._score_cache[key]
        cls = fx.effect_class(candidate)
        sig = np.repeat([self.sigma[c] for c in chans], cp.n)
        nom = theta[: len(self.plant.nominal_defaults())]
        for q in cls.parameters:
            k = names.index(f"{candidate}.{q.name}")
            h = 1e-3 * abs(q.small - q.off)
            sims = []
            for sgn in (1.0, -1.0):
                tv = theta.copy()
                tv[k] += sgn * h
                sim = self.simulate(with_values(canonical(set_), names, tv), nom)
                sims.append(np.concatenate([cp.weights * sim[c][cp.rows] for c in chans]))
            J[:, k] = (sims[0] - sims[1]) / (2.0 * h) / sig
        return J

    def screen(self, candidates: list[str], current: Fit) -> dict[str, tuple[float, int]]:
        """Score statistics of several candidates at ``current``: {name: (LM, dof)}."""
        return {c: self.score(current, c) for c in candidates}
