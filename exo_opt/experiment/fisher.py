"""Fisher information of a calibration's MAP problem, per candidate sample.

For a :class:`~exo_opt.calibration.CalibrationProblem` with free parameters in scaled form
x = (θ − θ₀)/s (the variables the calibration NLP solves for), the weighted data residual
of sample k is r_k = W_k (ŷ(θ, u_k) − y_k), W_k = diag(1/σ_eff,ck), with the effective
variance σ_eff,ck² = σ_c² + Σ_i (∂ŷ_c/∂u_i)² σ_u,i² — the calibration's own weights
(:meth:`CalibrationProblem.effective_weights`). Its Jacobian B_k = W_k ∂ŷ/∂x (n_fit × n)
comes from the calibration engine's CasADi model (``model.symbolic``) by exact
differentiation. For models with latent per-sample variables z tied by loop equations
g(θ, u, z) = 0 (closed chains, simultaneous formulation) the implicit-function theorem gives
the derivative through the closure,

    ∂ŷ/∂x = Y_x − Y_z G_z⁻¹ G_x,

evaluated at the closed configuration z(θ₀, u_k).

The Fisher information of a design (a set S of samples, or weights λ_k) is

    I = Σ_k λ_k B_kᵀ B_k + P,       P = diag((s/σ_p)²)  (the prior, 0 where σ_p = ∞),

dimensionless in x; the predicted posterior covariance of θ is S I⁻¹ S [SI²] with
S = diag(s), the Gauss–Newton covariance the calibration reports (residual factor 1).
A quantity v(θ, u) (a validation channel at a validation pose) has predicted variance
g_vᵀ I⁻¹ g_v with g_v = ∂v/∂x [unit of v]².

The information is *local*: it depends on the θ it is linearized at. A direction that enters
the measurements only to second order at θ₀ (e.g. an offset s that enters as s², zero at the
nominal s = 0) has no information at θ₀ whatever the motion. :func:`prior_draws` gives the
linearization points of a pseudo-Bayesian (robust) design, which averages the criterion over
θ_j ~ N(θ₀, diag σ_p²) (:mod:`exo_opt.experiment.criteria`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from exo_opt.errors import ProblemError

Z95 = 1.959963984540054


def prior_draws(problem, n: int, seed: int = 0) -> np.ndarray:
    """n full parameter vectors θ_j [SI] for a pseudo-Bayesian design: the free components
    drawn from the problem's prior N(θ₀, σ_p²) (components without a prior σ stay at θ₀),
    clipped to the bounds; fixed seed (``numpy.random.default_rng(seed)``). One-line
    :class:`ProblemError` when n < 1 or no free component has a prior."""
    n = int(n)
    if n < 1:
        raise ProblemError(f"robust design: the number of prior draws must be >= 1, got {n}")
    p = problem.params
    sd = p.std[p.free]
    if not np.any(np.isfinite(sd)):
        raise ProblemError(f"{problem.name}: robust design needs a prior σ on at least one free parameter")
    rng = np.random.default_rng(seed)
    th0 = problem.theta_nominal
    out = np.repeat(th0[None, :], n, axis=0)
    for j in range(n):
        step = np.where(np.isfinite(sd), sd, 0.0) * rng.standard_normal(p.n_free)
        out[j, p.free] = p.clip(th0[p.free] + step)
    return out


def _theta_map(problem):
    """(theta_of(x) CasADi map, selection matrix) of the problem's free components."""
    p = problem.params
    sel = np.zeros((len(p.names), p.n_free))
    sel[p.free, np.arange(p.n_free)] = 1.0
    base = ca.DM(p.nominal)
    return lambda x: base + ca.DM(sel) @ (ca.DM(p.scale) * x)


def sensitivity_function(model, problem, outputs: list[str]) -> ca.Function:
    """CasADi function (x, u, a, z) -> (∂v/∂x, ∂v/∂u, v, ‖g‖∞) for the named outputs of
    ``model`` at one sample, derivatives through the loop equations when the model has latent
    variables (implicit-function theorem, see module docstring); ‖g‖∞ is the loop residual
    at z (0 for models without constraints) — the derivatives hold only where it vanishes."""
    p = problem.params
    theta_of = _theta_map(problem)
    S = ca.SX if model.symbol == "SX" else ca.MX
    x = S.sym("x", p.n_free)
    u = S.sym("u", len(model.inputs))
    a = S.sym("a", model.n_aux)
    z = S.sym("z", model.n_latent)
    Y, G = model.symbolic(theta_of(x), u, a, z)
    rows = [model.output_index(o) for o in outputs]
    v = Y[rows]
    Jx, Ju = ca.jacobian(v, x), ca.jacobian(v, u)
    res = ca.SX(1, 1) if S is ca.SX else ca.MX(1, 1)
    if G.numel():
        res = ca.mmax(ca.fabs(G))
    if model.n_latent and G.numel():
        Gz = ca.jacobian(G, z)
        Jz = ca.jacobian(v, z)
        Jx = Jx - Jz @ ca.solve(Gz, ca.jacobian(G, x))
        Ju = Ju - Jz @ ca.solve(Gz, ca.jacobian(G, u))
    return ca.Function("sensitivity", [x, u, a, z], [Jx, Ju, v, res])


#: loop residual ‖g‖∞ above which a sample counts as not closed [SI of the loop equations]
CLOSURE_TOL = 1e-8


def _closure(model, theta: np.ndarray, U: np.ndarray):
    """(A, Z, closed) at θ: the model's closed configuration where it has one (continuation
    from sample to sample; :meth:`ClosedChainModel.closed_variables`), else its guesses."""
    closed_variables = getattr(model, "closed_variables", None)
    if closed_variables is not None and (model.n_latent or model.n_aux):
        return closed_variables(theta, U)
    return model.auxiliary(theta, U), model.latent_guess(theta, U), np.ones(U.shape[1], bool)


def _evaluate(model, problem, outputs, U: np.ndarray, theta: np.ndarray | None = None):
    """(J (N, n_out, n), Ju (N, n_out, n_u), values (N, n_out)) at θ (default θ₀) on the
    input columns U; rows of samples whose loop closure does not assemble at θ (loop residual
    above :data:`CLOSURE_TOL`) are NaN — their derivatives are undefined."""
    f = sensitivity_function(model, problem, outputs)
    N = U.shape[1]
    p = problem.params
    th = problem.theta_nominal if theta is None else np.asarray(theta, dtype=float)
    A, Z, closed = _closure(model, th, U)
    fm = f.map(N)
    x0 = np.repeat(((th[p.free] - p.nominal[p.free]) / p.scale)[:, None], N, axis=1)
    Jx, Ju, V, R = fm(x0, U, A, Z)
    no, n, nu = len(outputs), problem.params.n_free, U.shape[0]
    J = np.array(Jx).reshape(no, N, n).transpose(1, 0, 2)
    Jun = np.array(Ju).reshape(no, N, nu).transpose(1, 0, 2)
    V = np.array(V).reshape(no, N).T
    bad = ~closed | ~(np.array(R).ravel() <= CLOSURE_TOL)
    J[bad], Jun[bad], V[bad] = np.nan, np.nan, np.nan
    return J, Jun, V


def unfocused(model):
    """The model with every loop of a focused closed-chain model back in (validation outputs
    may depend on loops the fit left out); other models unchanged."""
    import copy

    if getattr(model, "_keep", None) is None:
        return model
    out = copy.copy(model)
    out._keep, out._functions, out.n_latent = None, {}, len(model.sym.i_dep)
    return out


@dataclass
class CandidatePool:
    """Per-sample information of the fit at θ₀ for candidate input columns.

    U: inputs (n_u × K) [SI]; B: weighted Jacobians (K, n_fit, n) [1] in scaled variables;
    ok: candidates where the model can be evaluated (closure assembles, finite values).
    """

    U: np.ndarray
    B: np.ndarray
    ok: np.ndarray

    @property
    def M(self) -> np.ndarray:
        """Per-sample information matrices B_kᵀ B_k (K, n, n)."""
        return np.einsum("kri,krj->kij", self.B, self.B)


class FisherModel:
    """Fisher information of a calibration problem's MAP estimate (module docstring).

    problem: the :class:`~exo_opt.calibration.CalibrationProblem` (weights, priors, scaling);
    full_model: the unfocused measurement model, for target quantities a focused fit model
    leaves out (default: the problem's model); theta: the full parameter vector the design
    is linearized at [SI] (default the nominal θ₀, a local design).
    """

    def __init__(self, problem, full_model=None, theta: np.ndarray | None = None):
        self.theta = problem.theta_nominal if theta is None else np.asarray(theta, dtype=float)
        self.problem = problem
        self.params = problem.params
        if self.params.n_free == 0:
            raise ProblemError(f"{problem.name}: no free parameters to design an experiment for")
        self.model = problem.model
        self.full_model = full_model or unfocused(problem.model)
        self.fit_outputs = [c.output for c in problem.fit_channels]
        p = self.params
        prior = np.isfinite(p.std[p.free])
        self.prior = np.diag(np.where(prior, (p.scale / np.where(prior, p.std[p.free], 1.0)) ** 2, 0.0))
        self.scale = p.scale.copy()
        self.names = list(p.free_names)

    def pool(self, U: np.ndarray) -> CandidatePool:
        """Weighted fit Jacobians B_k at θ for input columns U (n_u × K)."""
        U = np.asarray(U, dtype=float)
        J, Ju, V = _evaluate(self.model, self.problem, self.fit_outputs, U, self.theta)
        ok = np.all(np.isfinite(V), axis=1) & np.all(np.isfinite(J), axis=(1, 2)) & np.all(np.isfinite(Ju), axis=(1, 2))
        W = self.weights(np.nan_to_num(Ju))
        B = np.where(ok[:, None, None], np.nan_to_num(J) * W[:, :, None], 0.0)
        return CandidatePool(U, B, ok)

    def weights(self, Ju: np.ndarray) -> np.ndarray:
        """w_kc = 1/σ_eff,kc from the exact input sensitivities Ju (K, n_fit, n_u): the
        calibration's effective variance σ_c² + Σ_i (∂ŷ_c/∂u_i)² σ_u,i² [1/unit]."""
        sig_c = np.array([c.sigma for c in self.problem.fit_channels])
        sig_u = np.array([s.sigma for s in self.problem.inputs])
        return 1.0 / np.sqrt(sig_c[None, :] ** 2 + np.einsum("kci,i->kc", Ju ** 2, sig_u ** 2))

    def information(self, pool: CandidatePool, weights: np.ndarray | None = None) -> np.ndarray:
        """I = Σ_k λ_k B_kᵀ B_k + P (λ = 1 for every candidate by default) [1]."""
        lam = np.ones(pool.B.shape[0]) if weights is None else np.asarray(weights, dtype=float)
        return np.einsum("k,kri,krj->ij", lam, pool.B, pool.B) + self.prior

    def target_sensitivities(self, U: np.ndarray, channels) -> np.ndarray:
        """g = ∂v/∂x (K·n_c, n) of validation channels at validation poses U, each row divided
        by the channel's σ (so target variances of different units add up) [1]."""
        J, _, V = _evaluate(self.full_model, self.problem, [c.output for c in channels], np.asarray(U, float),
                             self.theta)
        ok = np.all(np.isfinite(V), axis=1)
        J = J[ok] / np.array([c.sigma for c in channels])[None, :, None]
        return J.reshape(-1, J.shape[-1])

    def target_stds(self, cov_x: np.ndarray, U: np.ndarray, channels) -> dict[str, float]:
        """RMS over the poses U of the predicted standard deviation of each channel [its unit]."""
        J, _, V = _evaluate(self.full_model, self.problem, [c.output for c in channels], np.asarray(U, float),
                             self.theta)
        ok = np.all(np.isfinite(V), axis=1)
        var = np.einsum("kci,ij,kcj->kc", J[ok], cov_x, J[ok])
        return {c.column: float(np.sqrt(np.mean(var[:, i]))) for i, c in enumerate(channels)}

    def covariance(self, info: np.ndarray) -> np.ndarray:
        """Posterior covariance of the scaled variables, I⁻¹ (pseudo-inverse if singular)."""
        return np.linalg.pinv(info, hermitian=True)

    def random_selection_covariance(self, pool: CandidatePool, n: int, rows: np.ndarray | None = None,
                                    draws: int = 500, seed: int = 0) -> np.ndarray:
        """Expected posterior covariance of the scaled variables when the calibration fits n rows
        drawn at random without replacement from ``rows`` (default every candidate):

            C = E_S[(P + Σ_{k∈S} B_kᵀB_k)⁻¹],   S uniform among the n-subsets of the rows,

        estimated over ``draws`` subsets (fixed seed; exact when n ≥ the number of rows). Each
        calibration's interval comes from its own draw S, so this is the variance a random
        selection delivers; by Jensen's inequality for the matrix inverse it is ≥ the inverse of
        the expected information (P + (n/N) Σ_k B_kᵀB_k)⁻¹ used by the design criteria (on the
        finger's 50 of 755–2000 rows: standard errors 6–13 % larger). Rows whose loops do not
        close (``pool.ok`` false) can be drawn and add no information [1]."""
        rows = np.arange(pool.B.shape[0]) if rows is None else np.asarray(rows, dtype=int)
        M = pool.M[rows] * pool.ok[rows, None, None]
        n = int(n)
        if n >= len(rows):
            return self.covariance(self.prior + M.sum(axis=0))
        rng = np.random.default_rng(seed)
        S = np.argsort(rng.random((int(draws), len(rows))), axis=1)[:, :n]
        W = np.zeros((len(S), len(rows)))     # W[j, k] = 1 when draw j holds row k
        np.put_along_axis(W, S, 1.0, axis=1)
        d = self.prior.shape[0]
        info = self.prior[None] + (W @ M.reshape(len(rows), d * d)).reshape(len(S), d, d)
        try:
            return np.linalg.inv(info).mean(axis=0)
        except np.linalg.LinAlgError:
            return np.mean([self.covariance(I) for I in info], axis=0)

    def standard_errors(self, info: np.ndarray) -> dict[str, float]:
        """Predicted standard errors s·√diag(I⁻¹) per free component [SI]."""
        se = self.scale * np.sqrt(np.maximum(np.diag(self.covariance(info)), 0.0))
        return dict(zip(self.names, map(float, se)))
