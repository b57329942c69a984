"""Running a calibration: single solve, multi-start and Monte Carlo through the executor.

Monte Carlo (Yun sec. V protocol): run r starts from ``center + N(0, diag(spread²))`` (center:
the truth when known, else the nominal; spread: the prior σ, or ``MonteCarloSettings.spread``),
clipped to the bounds, with a fresh random draw of the fit samples when ``resample``. The
prior mean of run r is its own start (``prior_mean = "start"``, as when a ruler measurement
is both the guess and the prior) or the nominal. Multi-start keeps the lowest-cost
successful solve among ``starts`` perturbed starts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_opt.errors import ProblemError
from exo_opt.executor import Executor, cached
from exo_opt.calibration.problem import CalibrationProblem
from exo_opt.calibration.result import CalibrationResult, MonteCarloSummary


@dataclass
class MonteCarloSettings:
    """runs: number of runs; spread: start σ per free component (None: prior σ / scale) [SI];
    center: "truth" | "nominal"; resample: new random sample draw per run;
    prior_mean: "start" | "nominal"; tolerance: |estimate − truth| counted near truth [SI];
    validate: compute validation RMS per run; restarts: a run whose fit χ² is implausible
    (:func:`~exo_opt.calibration.fit_quality.implausible`) is solved again from up to this
    many starts around its own (its start spread, seeded per run) until one is plausible, and
    keeps the lowest cost, as a calibration does (0: the bare protocol, one solve per run)."""

    runs: int = 100
    spread: object = None
    center: str = "truth"
    resample: bool = True
    prior_mean: str = "start"
    tolerance: float = 1e-3
    validate: bool = True
    restarts: int = 8

    def __post_init__(self):
        if self.center not in ("truth", "nominal"):
            raise ProblemError(f"monte_carlo.center '{self.center}' unknown; valid: truth, nominal")
        if self.prior_mean not in ("start", "nominal"):
            raise ProblemError(f"monte_carlo.prior_mean '{self.prior_mean}' unknown; valid: start, nominal")
        if self.runs < 1:
            raise ProblemError(f"monte_carlo.runs must be >= 1, got {self.runs}")
        if isinstance(self.restarts, bool) or not isinstance(self.restarts, (int, np.integer)) or self.restarts < 0:
            raise ProblemError(f"monte_carlo.restarts must be a whole number >= 0, got {self.restarts!r}")


def _spread(problem: CalibrationProblem, spread) -> np.ndarray:
    p = problem.params
    if spread is None:
        return np.where(np.isfinite(p.std[p.free]), p.std[p.free], p.scale)
    s = np.atleast_1d(np.asarray(spread, dtype=float))
    return np.full(p.n_free, s[0]) if s.size == 1 else s


def _perturbed_solves(problem: CalibrationProblem, center: np.ndarray, spread: np.ndarray, rng, n: int,
                      rows, prior_mean=None, identifiability: bool = True):
    """Solves from ``n`` starts center + spread·N(0, I) [SI, free components], clipped to
    the bounds, drawn and solved one at a time (a caller may stop early)."""
    p = problem.params
    for _ in range(n):
        start = p.clip(np.asarray(center, dtype=float) + spread * rng.standard_normal(p.n_free))
        yield problem.solve(start, rows, prior_mean, identifiability=identifiability)


def _task(args) -> dict:
    problem, start, rows, prior_mean, validate, restarts = args
    pb = cached(problem.token, lambda: problem)
    sol = pb.solve(start, rows, prior_mean, identifiability=False)
    restarted = False
    if restarts[0] > 0 and sol.success:
        from exo_opt.calibration import fit_quality as fq

        m = len(rows) * len(pb.fit_channels)
        if fq.implausible_cost(sol.cost, m, pb.params.n_free):
            # what a calibration does with such a fit (calibrate's goodness of fit): more
            # starts around the same guess, the same objective (data, rows, prior mean)
            restarted = True
            n, spread, seed = restarts
            for alt in _perturbed_solves(pb, start, spread, np.random.default_rng(seed), n, rows, prior_mean,
                                         identifiability=False):
                if alt.success and alt.cost < sol.cost:
                    sol = alt
                    if not fq.implausible_cost(sol.cost, m, pb.params.n_free):
                        break
    out = {"theta": sol.theta[pb.params.free], "success": sol.success, "iterations": sol.iterations,
           "time_s": sol.time_s, "cost": sol.cost, "restarted": restarted}
    if validate and pb.validation_channels:
        out["validation"] = pb.residual_rms(sol.theta, pb.validation_data, pb.validation_channels)
    return out


def monte_carlo(problem: CalibrationProblem, settings: MonteCarloSettings, seed: int = 0,
                executor: Executor | None = None) -> MonteCarloSummary:
    """Monte Carlo study of the calibration (see module docstring)."""
    p = problem.params
    rng = np.random.default_rng(seed)
    truth = problem.theta_truth
    center = truth[p.free] if (settings.center == "truth" and truth is not None) else p.nominal[p.free]
    spread = _spread(problem, settings.spread)
    tasks = []
    fixed_rows = problem.fit_rows(np.random.default_rng(seed))
    for r in range(settings.runs):
        start = p.clip(center + spread * rng.standard_normal(p.n_free))
        rows = problem.fit_rows(rng) if settings.resample else fixed_rows
        pm = start if settings.prior_mean == "start" else None
        tasks.append((problem, start, rows, pm, settings.validate, (int(settings.restarts), spread, [seed, r, 1931])))
    executor = executor or Executor(workers=1)
    res = executor.map(_task, tasks, desc="monte carlo")
    nv = len(problem.validation_channels)
    return MonteCarloSummary(
        names=p.free_names,
        estimates=np.array([r["theta"] for r in res]),
        success=np.array([r["success"] for r in res], dtype=bool),
        starts=np.array([t[1] for t in tasks]),
        iterations=np.array([r["iterations"] for r in res]),
        times=np.array([r["time_s"] for r in res]),
        truth=truth[p.free] if truth is not None else None,
        tolerance=settings.tolerance,
        validation_channels=[c.column for c in problem.validation_channels],
        validation_rms=np.array([r.get("validation", np.full(nv, np.nan)) for r in res]) if nv else None,
        start_spread=spread,
        restarted=np.array([r.get("restarted", False) for r in res], dtype=bool),
        costs=np.array([r["cost"] for r in res], dtype=float),
    )


def calibrate(problem: CalibrationProblem, seed: int = 0, starts: int = 1,
              monte_carlo_settings: MonteCarloSettings | None = None,
              executor: Executor | None = None) -> CalibrationResult:
    """Solve from the nominal (plus ``starts − 1`` perturbed starts), analyse identifiability,
    optionally run a Monte Carlo study; returns a :class:`CalibrationResult`."""
    rng = np.random.default_rng(seed)
    rows = problem.fit_rows(np.random.default_rng(seed))
    best = problem.solve(None, rows)
    p = problem.params
    spread = _spread(problem, None)
    for sol in _perturbed_solves(problem, p.nominal[p.free], spread, rng, max(starts, 1) - 1, rows):
        if sol.success and (not best.success or sol.cost < best.cost):
            best = sol
    checks, rescue = _goodness_of_fit(problem, best, rows, spread, seed)
    if rescue is not None:
        best = rescue["solution"]
    mc = None
    if monte_carlo_settings is not None:
        mc = monte_carlo(problem, monte_carlo_settings, seed, executor)
    res = CalibrationResult(problem, best, problem.theta_nominal, mc)
    res.fit_checks = checks
    res.multistart = None if rescue is None else {k: v for k, v in rescue.items() if k != "solution"}
    return res


def _goodness_of_fit(problem: CalibrationProblem, best, rows, spread, seed: int):
    """Goodness-of-fit checks of ``best`` (:mod:`.fit_quality`); where a local minimum is
    the likely cause, ``MULTISTART`` more solves from starts drawn with the prior spread
    around the nominal, keeping the successful one with the lowest weighted fit χ².
    Returns (checks of the kept solution, multistart record or None)."""
    from exo_opt.calibration import fit_quality as fq

    if not best.success:
        return [], None

    def checks_of(sol):
        vb = problem.residual_rms(problem.theta_nominal, problem.validation_data, problem.validation_channels) \
            if problem.validation_channels else np.zeros(0)
        va = problem.residual_rms(sol.theta, problem.validation_data, problem.validation_channels) \
            if problem.validation_channels else np.zeros(0)
        return fq.assess(problem, sol.theta, problem.theta_nominal, rows, vb, va)

    checks = checks_of(best)
    if not (fq.local_minimum_likely(checks) or fq.implausible(problem, best.theta, rows)):
        return checks, None
    p = problem.params
    rng = np.random.default_rng([seed, 1931])
    first = [c.name for c in fq.failed(checks)] or ["implausible_chi2"]
    kept, kept_chi2 = best, fq.weighted_chi2(problem, best.theta, rows)[0]
    for sol in _perturbed_solves(problem, p.nominal[p.free], spread, rng, fq.MULTISTART, rows):
        if sol.success:
            chi2 = fq.weighted_chi2(problem, sol.theta, rows)[0]
            if chi2 < kept_chi2:
                kept, kept_chi2 = sol, chi2
    if kept is not best:
        checks = checks_of(kept)
    return checks, {"starts": fq.MULTISTART, "failed_first": first, "improved": kept is not best,
                    "solution": kept}
