"""Checking a design by simulation: record it with the project's simulator, calibrate, compare.

* :class:`PathInput` — an explicit input path (t, U) with the interface of
  :class:`~exo_opt.calibration.synthetic.Sweep`, so the calibration engine's synthetic recorder
  (:func:`~exo_opt.calibration.synthetic.simulate`) records any designed trajectory.
* :func:`random_geometry` — a subject's geometry drawn like the cable-arm bench cases
  (:func:`exo_opt.diagnosis.cases.cable_arm_case`: joint centres σ 5 mm, cuff attachments
  σ 3 mm, zero lengths σ 2 mm about the model file's nominal).
* :func:`record_and_calibrate` — record a path on a geometry (sensor noise per column),
  calibrate with the problem file's settings (optionally another sample selection) and
  return validation RMS per channel [channel unit] and the 95 % half-widths [SI].
* :func:`monte_carlo_noise` — repeated recordings (fresh sensor noise and prior draw each
  run) calibrated on fixed rows: the spread of the estimates, to hold against the predicted
  standard errors; :func:`plausible_fit` tells the fits that reached a MAP with plausible
  residuals from those stuck in a local minimum.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exo_opt.signals.recording import SampleSelection, write_csv
from exo_opt.calibration.synthetic import simulate
from exo_opt.errors import ProblemError


@dataclass
class PathInput:
    """Recorded inputs u(t) given sample by sample: t (N,) [s], U (n_u, N) [SI], names."""

    t: np.ndarray
    U: np.ndarray
    names: list[str]

    def time(self) -> np.ndarray:
        return np.asarray(self.t, float)

    def signals(self, names: list[str], t=None, phase_shift: float = 0.0) -> np.ndarray:
        return np.vstack([self.U[self.names.index(n)] for n in names])


GEOMETRY_SIGMA = {"P_S": 5e-3, "P_E": 5e-3, "P_U": 3e-3, "P_F": 3e-3, "l0": 2e-3}


def random_geometry(model, rng: np.random.Generator, sigma: dict | None = None) -> np.ndarray:
    """Full θ of ``model`` with the components of each block in ``sigma`` perturbed by
    N(0, σ²) [m] (default :data:`GEOMETRY_SIGMA`)."""
    sigma = GEOMETRY_SIGMA if sigma is None else sigma
    theta = []
    for d in model.parameter_defaults():
        sd = sigma.get(d.name.split(".", 1)[0])
        theta.append(d.nominal + (sd * rng.standard_normal() if sd else 0.0))
    return np.array(theta)


def record(task, theta: np.ndarray, path: PathInput, noise: dict[str, float], rng: np.random.Generator,
           columns: dict[str, str]):
    """A recording of ``path`` on geometry θ (the engine's simulator), columns renamed by
    ``columns`` ({model name: CSV column}); noise by model name [SI]."""
    rec = simulate(task.model, theta, path, noise, rng)
    rec.columns = {columns.get(k, k): v for k, v in rec.columns.items()}
    return rec


def problem_columns(task) -> dict[str, str]:
    """{model input / output name: CSV column} of a calibration problem file."""
    cols = {s.name: s.column for s in task.inputs}
    cols.update({c.output: c.column for c in task.channels})
    return cols


def record_and_calibrate(task, theta: np.ndarray, path: PathInput, noise: dict[str, float], seed: int,
                         selection: SampleSelection | None = None, validation: PathInput | None = None) -> dict:
    """Record ``path`` on θ, calibrate with the problem file's settings; returns validation
    RMS per channel on the same recording (and on ``validation``'s recording when given),
    the 95 % half-widths per free parameter [SI], |θ̂ − θ| and the solver status."""
    rng = np.random.default_rng(seed)
    cols = problem_columns(task)
    rec = record(task, theta, path, noise, rng, cols)
    with tempfile.TemporaryDirectory() as tmp:
        csv = Path(tmp) / "rec.csv"
        write_csv(csv, rec)
        pb = task.problem(csv)
    if selection is not None:
        pb.selection = selection
    rows = pb.fit_rows(np.random.default_rng(seed))
    sol = pb.solve(None, rows)
    p = pb.params
    out = {"success": bool(sol.success),
           "validation_rms": dict(zip([c.column for c in pb.validation_channels],
                                      pb.residual_rms(sol.theta, pb.validation_data, pb.validation_channels))),
           "half_width_95": {n: float(hi - lo) / 2 for n, (lo, hi) in sol.identifiability.intervals.items()},
           "error": dict(zip(p.free_names, np.abs(sol.theta[p.free] - theta[p.free]))),
           "rows": len(rows)}
    if validation is not None:
        vrec = record(task, theta, validation, noise, np.random.default_rng(seed + 7919), cols)
        out["independent_validation_rms"] = dict(zip([c.column for c in pb.validation_channels],
                                                     pb.residual_rms(sol.theta, vrec, pb.validation_channels)))
    return out


def monte_carlo_noise(task, rows: np.ndarray | None, runs: int, seed: int = 0,
                      validation_decimate: int = 10, progress=None, second_start: bool = False) -> dict:
    """Synthetic problem files: ``runs`` recordings of the problem's sweep (its ``sweep_file``
    when given) on its truth, each
    with fresh sensor noise (the noise-free closure is computed once; the noise of
    ``[data.synthetic] noise`` is drawn per run), calibrated from truth + N(0, σ_p²) with that
    start as prior mean (Yun's protocol) on ``rows`` (None: the problem's own selection, drawn
    per run). The validation sweep is decimated by ``validation_decimate``; ``progress(r,
    estimate, validation RMS, start RMS)`` is called after each run. One problem is set
    up once; each run replaces its recordings (data enter the NLP as parameters).
    ``second_start``: each run is solved a second time from the truth (same data, rows and
    prior mean) and ``estimates_map`` keeps the one of lower MAP cost — a study of the MAP
    estimate's spread needs the MAP, and a start at the ruler guess can end in a local minimum
    that the solver reports as converged (``cost_ruler_start`` > ``cost``). ``estimates``, the
    validation RMS and the success flags stay those of the ruler start alone (what a user's
    calibration delivers; no truth is known there). Returns estimates (runs, n) [SI], validation
    RMS per run and channel [channel unit], the RMS at each run's start, success flags,
    ``estimates_map`` [SI] with its MAP ``cost`` (½ of the weighted squared residuals, data and
    prior) and that of the ruler start, the number of weighted fit residuals per run, the fit
    rows and prior means [SI] per run."""
    from exo_opt.signals.recording import Recording

    syn, vsyn = task.synthetic, task.validation_synthetic
    if syn is None:
        raise ProblemError(f"{task.path}: the study needs [data.synthetic]")
    noise = dict(syn.noise)
    theta = task._theta_with(syn.truth)
    rng0 = np.random.default_rng(syn.seed + seed)
    clean = simulate(task.model, theta, task._fit_sweep(), {}, rng0)
    clean_v = simulate(task.model, theta, task._sweep(vsyn.duration if vsyn else None), {}, rng0,
                       phase_shift=vsyn.phase_shift if vsyn else 1.0)
    clean_v = clean_v.rows(np.arange(0, clean_v.n, validation_decimate))
    pb = task.problem(None, seed)
    p = pb.params
    truth = pb.theta_truth[p.free]
    sd = np.where(np.isfinite(p.std[p.free]), p.std[p.free], p.scale)
    rng = np.random.default_rng(seed + 1)

    def noisy(rec):
        return Recording({k: v + noise.get(k, 0.0) * rng.standard_normal(v.shape) if noise.get(k, 0.0) > 0 else v
                          for k, v in rec.columns.items()}, "<synthetic>")

    est, val, val0, ok, cost, cost0, used, means, est_map = [], [], [], [], [], [], [], [], []
    for r in range(runs):
        pb.data, pb.validation_data = noisy(clean), noisy(clean_v)
        pb.__dict__.pop("_prep", None)
        pb.__dict__.pop("_pred", None)
        start = p.clip(truth + sd * rng.standard_normal(p.n_free))
        fit_rows = pb.selection.select(pb.data.n, rng) if rows is None else rows
        sol = pb.solve(start, fit_rows, prior_mean=start, identifiability=False)
        cost0.append(float(sol.cost))
        best = sol
        if second_start:
            alt = pb.solve(truth, fit_rows, prior_mean=start, identifiability=False)
            if alt.cost < sol.cost:
                best = alt
        cost.append(float(best.cost))
        est_map.append(best.theta[p.free])
        used.append(np.asarray(fit_rows))
        means.append(start)
        est.append(sol.theta[p.free])
        ok.append(sol.success)
        val.append(pb.residual_rms(sol.theta, pb.validation_data, pb.validation_channels))
        val0.append(pb.residual_rms(p.full(start), pb.validation_data, pb.validation_channels))
        if progress is not None:
            progress(r, est[-1], val[-1], val0[-1])
    return {"names": p.free_names, "estimates": np.array(est), "validation_rms": np.array(val),
            "validation_rms_start": np.array(val0), "success": np.array(ok),
            "channels": [c.column for c in pb.validation_channels], "truth": truth,
            "estimates_map": np.array(est_map), "cost": np.array(cost), "cost_ruler_start": np.array(cost0),
            "rows": used,
            "prior_mean": np.array(means), "n_residuals": np.array([len(u) * len(pb.fit_channels) for u in used])}


def plausible_fit(cost: np.ndarray, n_residuals: np.ndarray, n_free: int, alpha: float = 1e-4) -> np.ndarray:
    """Fits whose MAP cost is plausible under the noise model: 2·cost ≤ the 1 − α quantile of
    χ²(m + n_free), m weighted fit residuals and n_free prior residuals (a converged MAP has
    2·cost ≈ m). Needs no truth: a user would reject the others on their own residuals."""
    from scipy.stats import chi2

    return 2.0 * np.asarray(cost) <= chi2.ppf(1.0 - alpha, np.asarray(n_residuals) + n_free)


def posterior_standard_errors(problem, full_model, thetas: np.ndarray, inputs: list[np.ndarray]) -> np.ndarray:
    """Per run r, the predicted standard errors [SI] of the free components linearized at that
    run's own θ_r (free components, (runs, n) [SI]) with its own fit inputs U_r (n_u × n_r):
    s·√diag((P + Σ_k B_kᵀB_k)⁻¹) — the a-posteriori prediction (the calibration's own
    Gauss–Newton interval of that run), to hold against the spread of θ̂ − θ_true."""
    from exo_opt.experiment.fisher import FisherModel

    p = problem.params
    out = []
    for th_free, U in zip(np.asarray(thetas, float), inputs):
        th = np.array(problem.theta_nominal, float)
        th[p.free] = th_free
        fm = FisherModel(problem, full_model, theta=th)
        pool = fm.pool(np.asarray(U, float))
        out.append(fm.scale * np.sqrt(np.maximum(np.diag(fm.covariance(fm.information(pool))), 0.0)))
    return np.array(out)
