"""Goodness of fit of a converged calibration: is the optimum a good one?

IPOPT's "converged" only says a local optimum satisfies the KKT conditions. Three checks say
whether it is a *good* fit (:func:`assess`); a failed one makes the status
``converged_poor_fit`` and names the check:

``chi2``
    Weighted residual χ² = Σ_k Σ_c (w_ck (ŷ_ck − y_ck))² over the N fit residuals, with
    w = 1/σ_eff (channel σ and propagated input noise, as in the NLP). With correct σ and
    model it follows a χ² law with ν = N − n_free degrees of freedom: mean ν, standard
    deviation √(2ν). The check fails when χ² > ``chi2_factor`` · ν + ``chi2_z`` · √(2ν),
    i.e. the residual RMS is more than √chi2_factor times σ beyond the statistical spread
    (model error or σ far too small: the fitted parameters soak up what the model misses).
``fit_vs_nominal``
    The weighted χ² after the fit exceeds the one at the nominal start (a solve that ends
    worse than where it started has found the wrong local minimum, typically in the
    simultaneous formulation where the start is infeasible).
``validation_vs_nominal``
    The validation error Σ_c (RMS_c/σ_c)² after the fit exceeds ``VALIDATION_FACTOR`` × its
    value at the nominal parameters (the fit generalises worse than not calibrating at all;
    the worst channel is named).

When ``fit_vs_nominal`` or ``validation_vs_nominal`` fails a local minimum is the likely
cause, so :func:`multistart` tries more starting guesses and keeps the best successful
solve by weighted fit χ²; the checks are then repeated on it. The same restarts are tried
when the fit's χ² is implausible under its own noise model (:func:`implausible`: above the
1 − 10⁻⁴ quantile of χ²(ν)) even if it passes the ``chi2`` check's model-error allowance: a
converged solve from a ruler guess can stop in a local minimum whose χ² no model error of
the synthetic problem explains (the finger's Yun protocol, 50 samples: 7 of 60 Monte Carlo
runs, docs/calibration.md). A model that misses an effect keeps its χ², and the restarts find no
better solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CHI2_FACTOR = 4.0  # χ²/ν above 4: residual RMS 2x the stated σ
CHI2_Z = 5.0  # plus five standard deviations of the χ² law
VALIDATION_FACTOR = 1.1  # validation RMS 10 % worse than nominal
LOCAL_MINIMUM_CHECKS = ("fit_vs_nominal", "validation_vs_nominal")
MULTISTART = 8  # extra starts tried when a local minimum is the likely cause
IMPLAUSIBLE_ALPHA = 1e-4  # χ² above its 1 − α quantile: the restarts are tried


@dataclass
class FitCheck:
    """One goodness-of-fit check: name, passed, the measured value and its limit, a sentence."""

    name: str
    passed: bool
    value: float
    limit: float
    text: str

    def to_json(self) -> dict:
        return {"name": self.name, "passed": bool(self.passed), "value": float(self.value),
                "limit": float(self.limit), "text": self.text}


def weighted_chi2(problem, theta: np.ndarray, rows: np.ndarray) -> tuple[float, int]:
    """(Σ (w (ŷ − y))² over the fit channels and rows, number of finite residuals) at θ [-]."""
    rec = problem.data
    Yhat = problem.predictions(theta, rec)
    U = problem.input_matrix(rec)
    W = _weights(problem, U)
    total, n = 0.0, 0
    for i, c in enumerate(problem.fit_channels):
        e = (Yhat[problem.model.output_index(c.output)] - rec.columns[c.column])[rows] * W[i, rows]
        e = e[np.isfinite(e)]
        total += float(np.sum(e ** 2))
        n += int(e.size)
    return total, n


def _weights(problem, U: np.ndarray) -> np.ndarray:
    cache = problem.__dict__.setdefault("_fit_quality_w", {})
    key = id(problem.data)
    if key not in cache:
        cache.clear()
        cache[key] = problem.effective_weights(U)
    return cache[key]


def assess(problem, theta: np.ndarray, theta_before: np.ndarray, rows: np.ndarray,
           validation_before: np.ndarray, validation_after: np.ndarray) -> list[FitCheck]:
    """The three checks of the module docstring for the solution θ (fit on ``rows``)."""
    chi2, n = weighted_chi2(problem, theta, rows)
    chi2_0, _ = weighted_chi2(problem, theta_before, rows)
    nu = max(n - problem.params.n_free, 1)
    limit = CHI2_FACTOR * nu + CHI2_Z * np.sqrt(2.0 * nu)
    checks = [FitCheck(
        "chi2", bool(chi2 <= limit), chi2, limit,
        f"weighted residual chi2 {chi2:.4g} for {nu} degrees of freedom (chi2/dof {chi2 / nu:.3g}; "
        f"limit {limit:.4g}: {CHI2_FACTOR:g}x dof + {CHI2_Z:g} sd)")]
    checks.append(FitCheck(
        "fit_vs_nominal", bool(chi2 <= chi2_0 * (1 + 1e-9) + 1e-12), chi2, chi2_0,
        f"weighted fit chi2 {chi2:.4g} after vs {chi2_0:.4g} at the nominal start"))
    V = [(c.column, c.sigma, b, a) for c, b, a in zip(problem.validation_channels, validation_before, validation_after)
         if np.isfinite(a) and np.isfinite(b) and c.sigma > 0]
    if V:
        before = sum((b / s) ** 2 for _, s, b, _ in V)
        after = sum((a / s) ** 2 for _, s, _, a in V)
        ratio = after / before if before > 0 else (np.inf if after > 0 else 1.0)
        col, _, b, a = max(V, key=lambda v: v[3] / v[2] if v[2] > 0 else np.inf)
        checks.append(FitCheck(
            "validation_vs_nominal", bool(ratio <= VALIDATION_FACTOR), ratio, VALIDATION_FACTOR,
            f"validation sum of (RMS/sigma)^2 {after:.4g} after vs {before:.4g} at the nominal (x{ratio:.3g}, "
            f"limit x{VALIDATION_FACTOR:g}); worst channel {col}: RMS {a:.4g} vs {b:.4g}"))
    return checks


def failed(checks: list[FitCheck]) -> list[FitCheck]:
    return [c for c in checks if not c.passed]


def local_minimum_likely(checks: list[FitCheck]) -> bool:
    return any(c.name in LOCAL_MINIMUM_CHECKS for c in failed(checks))


def implausible_cost(cost: float, n_residuals: int, n_free: int, alpha: float = IMPLAUSIBLE_ALPHA) -> bool:
    """The same test on a solve's MAP cost ½‖r‖² (data and prior residuals, as the solver
    reports it) without evaluating the model again: 2·cost above the 1 − α quantile of
    χ²(n_residuals + n_free) (a MAP has 2·cost ≈ n_residuals: the n_free prior residuals
    and the n_free fitted directions about cancel)."""
    from scipy.stats import chi2 as chi2_law

    return bool(2.0 * cost > chi2_law.ppf(1.0 - alpha, max(int(n_residuals) + int(n_free), 1)))


def implausible(problem, theta: np.ndarray, rows: np.ndarray, alpha: float = IMPLAUSIBLE_ALPHA) -> bool:
    """Whether the weighted fit χ² at θ (:func:`weighted_chi2`) lies above the 1 − α quantile
    of χ²(ν), ν = residuals − free parameters: more misfit than the stated noise allows."""
    from scipy.stats import chi2 as chi2_law

    chi2, n = weighted_chi2(problem, theta, rows)
    nu = max(n - problem.params.n_free, 1)
    return bool(chi2 > chi2_law.ppf(1.0 - alpha, nu))
