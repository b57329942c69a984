"""The ``design-experiment`` run: plan the recording of a calibration problem file.

Reads the calibration problem (its weights, priors, input noise, channels, its own recording
as the *default excitation*) and an optional ``[experiment]`` table of the problem file::

    [experiment]
    design = "trajectory" | "samples" | "sweep"   # default: trajectory when limits are given;
                                        # sweep for a closed chain given a duration
    criterion = "d" | "a" | "e" | "target"
    duration = 60.0                     # [s] trajectory length (default limits.duration_max)
    samples = 300                       # samples the calibration uses (default [samples] count)
    harmonics = 5                       # Fourier harmonics per joint
    targets = ["l5", "l6"]              # validation columns of the target criterion (default all)
    robust = 8                          # pseudo-Bayesian design over 8 prior draws of θ (default 0: local)
    robust_seed = 0                     # seed of those draws
    prediction_draws = 16               # also predict the intervals at 16 prior draws (default 0)
    [experiment.limits]                 # a bench spec's [limits]: per model input, in order
    q_min = [...]; q_max = [...]; speed_max = 1.0; duration_max = 60.0; rate = 50.0

* ``samples``: choose the fit samples from the problem's recording (the candidate pool) by
  relaxed + exchange optimal design (:mod:`.selection`); the greedy D-optimal selection
  (FIGAROH-style baseline) is reported beside it.
* ``trajectory``: a Fourier joint path (:mod:`.trajectory`) at the bench rate.
* ``sweep``: closed chains (latent dependent coordinates): the multi-sine sweep of the
  problem's synthetic recording (:mod:`.sweep`), every sample closing inside the joint ranges;
  written also as ``DIR/sweep.toml`` for ``[data.synthetic] sweep_file``.

Local or robust: by default the criterion is that of the information at the nominal θ₀
(a local design). With ``robust = R`` (``--robust R``) it is the pseudo-Bayesian criterion
(1/R) Σ_j φ(I(θ_j)), θ_j drawn from the problem's prior (:func:`.fisher.prior_draws`, fixed
seed): a direction that has no information at θ₀ (a parameter entering only to second
order there) still shapes the design. experiment.json then has a ``robust`` block with that
mean criterion and the RMS over the draws of the predicted 95 % half-widths, default vs
designed.

Sequential design (``at``, ``--at RESULT.json``): the information, the closure constraints of a
sweep and the predictions are linearized at the parameters of a calibration's result.json
(:func:`linearization_point`) instead of the nominal θ₀ — the design of the next recording once
one calibration has moved the geometry; experiment.json gets ``linearized_at``.

Predictions use the Fisher information at the nominal θ₀ (:mod:`.fisher`). The criteria take
the expected information of a random selection (count/N of the whole recording's
information); the predicted covariance of a random selection of count rows — the default
excitation's ``random`` selection, a designed trajectory or sweep — is the mean over the draws
of the posterior covariance, E_S[(P + Σ_{k∈S} B_kᵀB_k)⁻¹] (:func:`default_covariance`,
:meth:`.fisher.FisherModel.random_selection_covariance`), and that of fixed rows (designed
samples, ``all``, ``uniform``) the inverse of their information. experiment.json holds, per
free parameter, the predicted standard error and 95 % interval θ₀ ± 1.96·se [SI] for both, and
per target quantity the RMS over the validation poses of the predicted 95 % half-width [its
unit]. ``prediction_draws = R`` (``--prediction-draws R``) adds the same predictions
re-linearized at R prior draws of θ (10 / 50 / 90 %, RMS): how much they depend on the unknown
geometry.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_opt.config import format_quantity, unit_label
from exo_opt.errors import ProblemError
from exo_opt.experiment import criteria, selection
from exo_opt.experiment.fisher import Z95, FisherModel, prior_draws
from exo_opt.experiment.sweep import design_sweep, sweep_toml
from exo_opt.experiment.trajectory import Limits, design_trajectory

KEYS = {"design", "criterion", "duration", "samples", "harmonics", "targets", "limits", "robust", "robust_seed",
        "prediction_draws"}
LIMIT_KEYS = {"q_min", "q_max", "speed_max", "duration_max", "rate", "noise"}


def limits_from_table(t: dict, where: str) -> Limits:
    """:class:`Limits` from a ``[limits]`` table (bench spec layout, SI units)."""
    from exo_opt.config import check_keys

    check_keys(t, LIMIT_KEYS, where)
    for k in ("q_min", "q_max"):
        if k not in t:
            raise ProblemError(f"{where}: '{k}' missing")
    return Limits(tuple(float(v) for v in t["q_min"]), tuple(float(v) for v in t["q_max"]),
                  float(t.get("speed_max", np.inf)), float(t.get("duration_max", np.inf)),
                  float(t.get("rate", 50.0)))


@dataclass
class ExperimentSettings:
    """What to design (see module docstring); None fields take the problem file's values."""

    criterion: str | None = None
    duration: float | None = None
    samples: int | None = None
    design: str | None = None
    limits: Limits | None = None
    harmonics: int | None = None
    targets: list[str] | None = None
    robust: int | None = None
    robust_seed: int | None = None
    prediction_draws: int | None = None


@dataclass
class ExperimentDesign:
    """A designed experiment with its predictions (``to_json()``: experiment.json)."""

    problem_name: str
    design: str
    criterion: str
    samples: int
    columns: list[str]
    t: np.ndarray
    U: np.ndarray
    names: list[str]
    theta0: np.ndarray
    se_default: np.ndarray
    se_designed: np.ndarray
    cost_default: float
    cost_designed: float
    targets_default: dict
    targets_designed: dict
    target_units: dict
    solver: dict
    baseline: dict = field(default_factory=dict)
    rows: np.ndarray | None = None
    limits: Limits | None = None
    units: dict = field(default_factory=dict)
    prior_std: np.ndarray | None = None
    robust: dict = field(default_factory=dict)
    sweep: dict = field(default_factory=dict)
    subspace: dict = field(default_factory=dict)   # criterion e: the directions it is taken over
    linearized_at: dict = field(default_factory=dict)   # sequential design: {"file", "parameters"}
    over_prior: dict = field(default_factory=dict)   # prediction_draws: the predictions at prior draws

    def to_json(self) -> dict:
        def block(se):
            return {n: {"std": float(s), "half_width_95": float(Z95 * s),
                        "interval_95": [float(t - Z95 * s), float(t + Z95 * s)]}
                    for n, t, s in zip(self.names, self.theta0, se)}

        out = {
            "problem": self.problem_name,
            "design": self.design,
            "criterion": {"name": self.criterion, "default": self.cost_default, "designed": self.cost_designed,
                          "meaning": {"d": "-log det I", "a": "tr I^-1 (prior-scaled units)",
                                      "e": "-lambda_min(I)", "target": "mean target variance / sigma^2"}
                          [self.criterion] if not self.subspace else
                          "-lambda_min(V^T I V), V an orthonormal basis of the directions the default "
                          "excitation's data inform", **({"subspace": self.subspace} if self.subspace else {})},
            "samples": int(self.samples),
            "parameters": {"default": block(self.se_default), "designed": block(self.se_designed)},
            "rests_on_prior": {"default": self.rests_on_prior(self.se_default),
                               "designed": self.rests_on_prior(self.se_designed),
                               "what": "posterior se above 0.7 x prior sigma at the nominal (local) linearization"},
            "targets": {"default": self.targets_default, "designed": self.targets_designed,
                        "what": "RMS over the validation poses of the predicted 95 % half-width",
                        "units": self.target_units},
            "solver": self.solver,
            "units": {"parameters": self.units, "time": "s", "criterion": "1",
                      **{f"parameters.{n}": unit_label(self.units.get(n, "")) for n in self.names},
                      **{f"targets.{c}": unit_label(self.target_units.get(c, "")) for c in self.targets_default},
                      "solver.time_s": "s"},
        }
        if self.baseline:
            out["baseline"] = self.baseline
        if self.linearized_at:
            out["linearized_at"] = self.linearized_at
            out["units"].update({f"linearized_at.parameters.{n}": unit_label(self.units.get(n, ""))
                                 for n in self.names})
        if self.robust:
            out["robust"] = self.robust
            out["units"].update({f"robust.half_width_95_rms.{n}": unit_label(self.units.get(n, ""))
                                 for n in self.names})
        if self.over_prior:
            out["prediction_over_prior"] = self.over_prior
            out["units"].update({f"prediction_over_prior.half_width_95.{n}": unit_label(self.units.get(n, ""))
                                 for n in self.names})
        if self.sweep:
            out["sweep"] = self.sweep
            out["units"].update({"sweep.duration": "s", "sweep.rate": "Hz", "sweep.inputs.center": "SI (rad | m)",
                                 "sweep.inputs.amplitude": "SI (rad | m)", "sweep.inputs.frequency": "Hz",
                                 "sweep.inputs.phase": "rad", "sweep.speed_max": "SI/s (rad/s | m/s)",
                                 "sweep.limit_margin": "rad (revolute) | m (prismatic)"})
        if self.rows is not None:
            out["rows"] = [int(r) for r in self.rows]
        if self.limits is not None:
            out["limits"] = {"q_min": list(self.limits.lower), "q_max": list(self.limits.upper),
                             "speed_max": self.limits.speed_max, "duration_max": self.limits.duration_max,
                             "rate": self.limits.rate}
            out["units"].update({"limits.duration_max": "s", "limits.rate": "Hz"})
        return out

    def rests_on_prior(self, se: np.ndarray) -> list[str]:
        """Components the design leaves (almost) to the prior: se > 0.7 σ_p."""
        return [n for n, s, sp in zip(self.names, se, self.prior_std) if np.isfinite(sp) and s > 0.7 * sp]

    def summary(self) -> str:
        lines = [f"experiment design for '{self.problem_name}': {self.design}, criterion {self.criterion}, "
                 f"{self.samples} samples",
                 f"  criterion (dimensionless): default {self.cost_default:.4g} -> designed {self.cost_designed:.4g}"]
        if self.subspace:
            lines.append(f"  criterion e over the {self.subspace['dimension']} directions the data inform "
                         f"(left out, no data inform them: {'; '.join(self.subspace['left_out'])})")
        if self.linearized_at:
            lines.append(f"  linearized at the calibrated parameters of {self.linearized_at['file']} "
                         f"(intervals about them)")
        if self.robust:
            rc = self.robust["criterion"]
            lines.append(f"  robust criterion (mean over {self.robust['draws']} prior draws of θ): "
                         f"default {rc['default']:.4g} -> designed {rc['designed']:.4g}")
        if self.sweep:
            c = self.sweep["closure"]
            lines.append(f"  sweep {self.sweep['duration']:g} s at {self.sweep['rate']:g} Hz: {c['closed']} of "
                         f"{c['rows']} samples close inside the joint ranges at the "
                         f"{'calibrated (--at)' if self.linearized_at else 'nominal'} geometry")
        if self.baseline:
            lines.append(f"  greedy D-optimal baseline: criterion {self.baseline['criterion']:.4g}, "
                         f"{self.baseline['time_s']:.2f} s")
        lines.append(f"  {'parameter':<14} {'95 % half-width default':>24} {'designed':>12}"
                     + ("   (at the nominal θ₀)" if self.robust else ""))
        for n, u, a, b in zip(self.names, [self.units.get(n, "") for n in self.names], self.se_default,
                              self.se_designed):
            lines.append(f"  {n:<14} {format_quantity(Z95 * a, u):>24} {format_quantity(Z95 * b, u):>12}")
        for c in self.targets_default:
            u = self.target_units.get(c, "")
            lines.append(f"  target {c:<7} {format_quantity(self.targets_default[c], u):>24} "
                         f"{format_quantity(self.targets_designed[c], u):>12}")
        if self.over_prior:
            lines.append(f"  designed 95 % half-width over {self.over_prior['draws']} prior draws of the geometry "
                         f"(10 % / 50 % / 90 %): the intervals above hold at the linearization point only")
            for n, u in zip(self.names, [self.units.get(n, "") for n in self.names]):
                q = self.over_prior["half_width_95"]["designed"][n]
                lines.append(f"  {n:<14} {format_quantity(q['p10'], u):>12} {format_quantity(q['p50'], u):>12} "
                             f"{format_quantity(q['p90'], u):>12}")
        rest = self.rests_on_prior(self.se_designed)
        if rest:
            lines.append(f"  left to the prior by the design (local linearization): {', '.join(rest)}")
        lines.append(f"  solver: {self.solver.get('method')}, {self.solver.get('time_s', 0):.2f} s")
        return "\n".join(lines)

    def write(self, out_dir: Path) -> list[Path]:
        """trajectory.csv, experiment.json (last, atomic) and figures into ``out_dir``."""
        from exo_opt.signals.recording import Recording, write_csv
        from exo_opt.io import write_json

        out_dir = Path(out_dir)
        if (out_dir / "experiment.json").exists():
            raise ProblemError(f"{out_dir}: already holds an experiment.json; choose a new --out directory")
        out_dir.mkdir(parents=True, exist_ok=True)
        cols = {"t": self.t, **{c: u for c, u in zip(self.columns, self.U)}}
        write_csv(out_dir / "trajectory.csv", Recording(cols, "designed experiment"))
        files = self.figures(out_dir)
        if self.sweep:
            from exo_opt.io import write_text_atomic

            write_text_atomic(out_dir / "sweep.toml", sweep_toml(
                self.sweep["inputs"], self.sweep["duration"], self.sweep["rate"],
                f"Designed sweep for '{self.problem_name}' (exo-opt design-experiment, criterion {self.criterion}).\n"
                f"Use it in the problem file: [data.synthetic] sweep_file = \"<this file>\""))
            files.append(out_dir / "sweep.toml")
        write_json(out_dir / "experiment.json", self.to_json())
        return [out_dir / "trajectory.csv", *files, out_dir / "experiment.json"]

    def figures(self, out_dir: Path) -> list[Path]:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from exo_opt.io import savefig_atomic

        files = []
        n = len(self.columns)
        fig, axes = plt.subplots(n, 1, figsize=(8, 1.8 * n + 0.5), sharex=True, squeeze=False)
        for i, (ax, c) in enumerate(zip(axes[:, 0], self.columns)):
            ax.plot(self.t, np.degrees(self.U[i]), "." if self.design == "samples" else "-", ms=3)
            if self.limits is not None:
                for v in (self.limits.lower[i], self.limits.upper[i]):
                    ax.axhline(np.degrees(v), color="k", ls="--", lw=0.8)
            ax.set_ylabel(f"{c} [deg]")
        axes[-1, 0].set_xlabel("t [s]")
        fig.suptitle(f"designed {self.design} ({self.criterion})")
        fig.tight_layout()
        savefig_atomic(fig, out_dir / "motion.png")
        plt.close(fig)
        files.append(out_dir / "motion.png")
        fig, ax = plt.subplots(figsize=(max(6, 0.45 * len(self.names)), 3.5))
        k = np.arange(len(self.names))
        from exo_opt.model.plots import screen_unit

        shown = [screen_unit(self.units.get(nm) or "m") for nm in self.names]
        scale = np.array([sc for sc, _ in shown])
        ax.bar(k - 0.2, Z95 * self.se_default * scale, 0.4, label="default excitation")
        ax.bar(k + 0.2, Z95 * self.se_designed * scale, 0.4, label="designed")
        ax.set_xticks(k, self.names, rotation=60, ha="right")
        ax.set_xlabel("parameter component")
        ax.set_ylabel(f"predicted 95 % half-width [{' | '.join(dict.fromkeys(u for _, u in shown))}]")
        ax.set_yscale("log")
        ax.legend()
        fig.tight_layout()
        savefig_atomic(fig, out_dir / "intervals.png")
        plt.close(fig)
        files.append(out_dir / "intervals.png")
        return files


def _experiment_table(task) -> dict:
    from exo_opt.config import check_keys

    t = task.experiment
    if not isinstance(t, dict):
        raise ProblemError(f"{task.path}: 'experiment' must be a table")
    check_keys(t, KEYS, f"{task.path}: [experiment]")
    return t


def resolve_settings(task, settings: ExperimentSettings) -> ExperimentSettings:
    """Command-line settings over the problem file's ``[experiment]`` table over defaults."""
    t = _experiment_table(task)
    limits = settings.limits
    if limits is None and "limits" in t:
        limits = limits_from_table(t["limits"], f"{task.path}: [experiment.limits]")
    duration = settings.duration if settings.duration is not None else t.get("duration")
    closed_chain = bool(getattr(task.model, "n_latent", 0))
    design = settings.design or t.get("design") or ("trajectory" if limits is not None and not closed_chain else
                                                    "sweep" if closed_chain and duration is not None else "samples")
    if design not in ("trajectory", "samples", "sweep"):
        raise ProblemError(f"{task.path}: [experiment] design '{design}' unknown; valid: trajectory, samples, sweep")
    if design == "sweep":
        if task.synthetic is None or not task.synthetic.sweep:
            raise ProblemError(f"{task.path}: a sweep design needs [data.synthetic] with [[data.synthetic.sweep]] "
                               f"inputs (the sweep to improve)")
        duration = task.synthetic.duration if duration is None else duration
        from exo_opt.config import parse_quantity

        duration = parse_quantity(duration, "s", "duration")
        if not duration > 0:
            raise ProblemError(f"{task.path}: the sweep duration must be > 0 s, got {duration:g} s")
    if design == "trajectory" and limits is None:
        raise ProblemError(f"{task.path}: a trajectory design needs limits ([experiment.limits] or --limits)")
    if design == "trajectory" and duration is None:
        duration = limits.duration_max
        if not np.isfinite(duration):
            raise ProblemError(f"{task.path}: give a trajectory duration ([experiment] duration or --duration)")
    if design == "trajectory":
        limits.check(list(task.model.inputs), float(duration))
    robust = settings.robust if settings.robust is not None else t.get("robust", 0)
    rseed = settings.robust_seed if settings.robust_seed is not None else t.get("robust_seed", 0)
    pdraws = settings.prediction_draws if settings.prediction_draws is not None else t.get("prediction_draws", 0)
    for key, v in (("robust", robust), ("robust_seed", rseed), ("prediction_draws", pdraws)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ProblemError(f"{task.path}: [experiment] {key} must be an integer >= 0 "
                               f"(number of prior draws / their seed), got {v!r}")
    return ExperimentSettings(criteria.check(settings.criterion or t.get("criterion", "d")),
                              None if duration is None else float(duration),
                              settings.samples if settings.samples is not None else t.get("samples"),
                              design, limits, _harmonics(settings.harmonics or t.get("harmonics"), design),
                              settings.targets or t.get("targets"), int(robust), int(rseed), int(pdraws))


def _harmonics(h, design: str) -> int | None:
    if h is None:
        return None if design == "sweep" else 5
    if isinstance(h, bool) or not isinstance(h, (int, np.integer)) or h < 1:
        raise ProblemError(f"[experiment] harmonics must be an integer >= 1, got {h!r}")
    return int(h)


def _targets(problem, names: list[str] | None):
    chans = problem.validation_channels
    if names is None:
        return chans
    from exo_opt.errors import UnknownName

    valid = [c.column for c in chans]
    for n in names:
        if n not in valid:
            raise UnknownName("target (validation column)", n, valid, where="[experiment] targets")
    return [c for c in chans if c.column in names]


def default_weights(problem, n_rows: int) -> np.ndarray:
    """Expected selection weight of each row under the problem's own sample selection."""
    sel = problem.selection
    base = np.arange(0, n_rows, sel.decimate)
    w = np.zeros(n_rows)
    if sel.mode in ("all",):
        w[base] = 1.0
    elif sel.mode == "uniform":
        w[base[np.unique(np.linspace(0, len(base) - 1, sel.count).round().astype(int))]] = 1.0
    else:  # random or designed: count of the rows, each equally likely
        w[base] = min(sel.count, len(base)) / len(base)
    return w


def default_covariance(problem, fisher, pool) -> np.ndarray:
    """Predicted covariance of the scaled variables for the problem's own selection from its
    recording (``pool``): a ``random`` (or ``designed``, here as random) selection of count rows
    gives E_S[(P + Σ_{k∈S} B_kᵀB_k)⁻¹] over the draws S
    (:meth:`~.fisher.FisherModel.random_selection_covariance`); ``all`` / ``uniform`` fit fixed
    rows, I⁻¹ of those [1]."""
    sel = problem.selection
    N = pool.B.shape[0]
    if sel.mode in ("all", "uniform"):
        return fisher.covariance(fisher.information(pool, default_weights(problem, N) * pool.ok))
    base = np.arange(0, N, sel.decimate)
    return fisher.random_selection_covariance(pool, min(sel.count, len(base)), base)


def _over_prior(problem, task, s, n: int, U_def: np.ndarray, U_out: np.ndarray, rows) -> dict:
    """The predicted 95 % half-widths re-linearized at R = ``prediction_draws`` geometries θ_j drawn
    from the prior (:func:`.fisher.prior_draws`, seed ``robust_seed``), default and designed:
    per free component the 10 / 50 / 90 % points and the RMS over the draws [SI]. The designed
    recording at θ_j keeps the rows whose loops close there (what the simulator records); a
    designed sample selection keeps its rows. The RMS is the prior-averaged prediction
    √(E_θ se²(θ)), the spread a population of subjects drawn from the prior would show."""
    p = problem.params
    hw = {"default": [], "designed": []}
    for th in prior_draws(problem, s.prediction_draws, s.robust_seed):
        fj = FisherModel(problem, task.model, theta=th)
        pj = fj.pool(U_def)
        hw["default"].append(Z95 * p.scale * np.sqrt(np.maximum(np.diag(default_covariance(problem, fj, pj)), 0)))
        if rows is not None:
            C = fj.covariance(fj.prior + pj.M[rows].sum(axis=0))
        else:
            pt = fj.pool(U_out)
            C = fj.random_selection_covariance(pt, n, rows=np.flatnonzero(pt.ok))
        hw["designed"].append(Z95 * p.scale * np.sqrt(np.maximum(np.diag(C), 0)))

    def table(h):
        h = np.array(h)
        q = np.percentile(h, [10, 50, 90], axis=0)
        return {nm: {"p10": float(q[0, i]), "p50": float(q[1, i]), "p90": float(q[2, i]),
                     "rms": float(np.sqrt(np.mean(h[:, i] ** 2)))} for i, nm in enumerate(p.free_names)}

    return {"draws": int(s.prediction_draws), "seed": int(s.robust_seed),
            "what": "predicted 95 % half-width linearized at draws of the parameters from the prior "
                    "N(theta0, sigma_p^2): 10/50/90 % points and RMS over the draws (the prior-averaged "
                    "prediction); the design's own intervals hold at its linearization point only",
            "half_width_95": {k: table(v) for k, v in hw.items()}}


def _path_information(task, fisher, U: np.ndarray, n: int, what: str):
    """(pool, I) of a designed continuous recording U (n_u × N): every sample must be inside
    the model's valid region (else a one-line ProblemError naming how many are not), and I is
    the expected information of n of its N samples drawn at random, P + (n/N) Σ_k B_kᵀB_k."""
    pool = fisher.pool(U)
    if not pool.ok.all():
        raise ProblemError(f"{task.path}: the designed {what} leaves the model's valid region at "
                           f"{int((~pool.ok).sum())} sample(s)")
    N = U.shape[1]
    return pool, fisher.information(pool, np.full(N, min(n, N) / N))


def linearization_point(problem, path: Path) -> np.ndarray:
    """The full θ [SI] of a calibration result.json (``exo-opt calibrate``): the problem's nominal
    θ₀ with every free component replaced by the file's ``parameter_components`` value. A
    missing or malformed file, an unknown component, a free component without a value, or a
    value outside its bounds is a one-line error naming the file."""
    import json

    from exo_opt.errors import InputFileError, UnknownName

    path = Path(path)
    if not path.is_file():
        raise InputFileError(str(path), "file not found (expected the result.json of exo-opt calibrate)")
    try:
        res = json.loads(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise InputFileError(str(path), f"not JSON ({type(exc).__name__}); expected the result.json of "
                                        f"exo-opt calibrate") from None
    comps = res.get("parameter_components") if isinstance(res, dict) else None
    if not isinstance(comps, dict) or not comps:
        raise InputFileError(str(path), "no 'parameter_components' table; expected the result.json of "
                                        "exo-opt calibrate")
    p = problem.params
    th = np.array(problem.theta_nominal, float).copy()
    for k, v in comps.items():
        if k not in p.names:
            raise UnknownName("parameter", k, list(p.free_names), where=str(path))
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise ProblemError(f"{path}: parameter_components {k} must be a finite number, got {v!r}")
        i = p.names.index(k)
        if not p.lower[i] <= v <= p.upper[i]:
            raise ProblemError(f"{path}: {k} = {v:g} lies outside its bounds [{p.lower[i]:g}, {p.upper[i]:g}] "
                               f"{p.units[i]} of {problem.name}")
        th[i] = float(v)
    missing = [n for n in p.free_names if n not in comps]
    if missing:
        raise ProblemError(f"{path}: no value for {', '.join(missing)} (free parameters of {problem.name})")
    return th


def design_experiment(task, settings: ExperimentSettings | None = None, data: Path | None = None,
                      seed: int = 0, at: Path | None = None) -> ExperimentDesign:
    """Design the experiment of a loaded calibration problem file (module docstring); ``at``: a
    calibration result.json to linearize at (sequential design) instead of the nominal θ₀."""
    t_start = time.perf_counter()
    s = resolve_settings(task, settings or ExperimentSettings())
    problem = task.problem(data, seed)
    theta_lin = linearization_point(problem, at) if at is not None else None
    fisher = FisherModel(problem, task.model, theta=theta_lin)
    p = problem.params
    n = int(s.samples if s.samples is not None else problem.selection.n_selected(problem.data.n))
    if n < 1:
        raise ProblemError(f"sample count must be >= 1, got {n}")
    U_def = problem.input_matrix(problem.data)
    pool_def = fisher.pool(U_def)
    I_def = fisher.information(pool_def, default_weights(problem, problem.data.n) * pool_def.ok)
    targets = _targets(problem, s.targets)
    U_val = problem.input_matrix(problem.validation_data)
    U_val = U_val[:, np.linspace(0, U_val.shape[1] - 1, min(200, U_val.shape[1])).round().astype(int)]
    T, n_t = (criteria.target_matrix(fisher.target_sensitivities(U_val, targets)) if targets else (None, 1))
    if s.criterion == "target" and not targets:
        raise ProblemError(f"{task.path}: the target criterion needs validation channels (use = \"validate\")")
    # criterion e: over the directions the default excitation informs (criteria module docstring)
    V_e = criteria.informed_basis(I_def - fisher.prior) if s.criterion == "e" else None

    def crit_cost(I, Tm=T, nt=n_t) -> float:
        return float(criteria.cost(s.criterion, criteria.reduce(I, V_e), Tm, nt))

    cost_def = crit_cost(I_def)
    columns = [inp.column for inp in problem.inputs]
    baseline, rows, sweep_block = {}, None, {}
    # robust (pseudo-Bayesian) design: the same information at prior draws θ_j
    draws = prior_draws(problem, s.robust, s.robust_seed) if s.robust else None
    fishers = [FisherModel(problem, task.model, theta=th) for th in draws] if s.robust else []
    Ts = []
    for fj in fishers:
        if targets:
            Tj, nj = criteria.target_matrix(fj.target_sensitivities(U_val, targets))
            Ts.append(Tj / max(nj, 1))
        else:
            Ts.append(None)
    if s.design == "samples":
        usable = pool_def.ok.copy()
        M_design, T_design, n_design = pool_def.M, T, n_t
        if s.robust:
            # a recorded pose whose loops do not close at a draw θ_j adds no information there
            # (its B_k is zero); the candidates are the poses usable at θ₀
            pools = [fj.pool(U_def) for fj in fishers]
            M_design, T_design, n_design = np.stack([pj.M for pj in pools]), Ts, 1
        M_design, prior_design = criteria.reduce(M_design, V_e), criteria.reduce(fisher.prior, V_e)
        if n > int(usable.sum()):
            raise ProblemError(f"{task.path}: the candidate pool (the recording, {int(usable.sum())} usable "
                               f"rows) is smaller than the {n} samples to select")
        t0 = time.perf_counter()
        sel = selection.optimal(M_design, prior_design, n, s.criterion, usable, T_design, n_design)
        t_design = time.perf_counter() - t0
        t0 = time.perf_counter()
        greedy = selection.greedy(pool_def.M, fisher.prior, n, "d", pool_def.ok)
        t_greedy = time.perf_counter() - t0
        I_g = fisher.prior + pool_def.M[greedy.rows].sum(axis=0)
        baseline = {"method": greedy.method + " (FIGAROH-style)", "time_s": t_greedy,
                    "criterion": crit_cost(I_g),
                    "half_width_95": {nm: float(Z95 * v) for nm, v in
                                      zip(p.free_names, np.sqrt(np.maximum(np.diag(fisher.covariance(I_g)), 0)) * p.scale)}}
        rows = sel.rows
        I_des = fisher.prior + pool_def.M[rows].sum(axis=0)
        cov_des = fisher.covariance(I_des)
        tcol = problem.time_column if problem.time_column in problem.data.columns else None
        t_out = problem.data.columns[tcol][rows] if tcol else rows.astype(float)
        U_out = U_def[:, rows]
        solver = {"method": sel.method, "time_s": t_design}
    elif s.design == "sweep":
        t0 = time.perf_counter()
        syn = task.synthetic
        n_rows = int(round(s.duration * syn.rate))
        if n > n_rows:
            raise ProblemError(f"{task.path}: a {s.duration:g} s sweep at {syn.rate:g} Hz has {n_rows} samples, "
                               f"fewer than the {n} the calibration draws from it")
        sw = design_sweep(fisher, list(syn.sweep), s.duration, syn.rate, n, s.criterion, harmonics=s.harmonics,
                          T=Ts if s.robust else T, n_target=1 if s.robust else n_t, thetas=draws,
                          speed_max=(s.limits.speed_max if s.limits is not None and np.isfinite(s.limits.speed_max)
                                     else None), basis=V_e)
        t_design = time.perf_counter() - t0
        pool, I_des = _path_information(task, fisher, sw.U, n, "sweep")
        cov_des = fisher.random_selection_covariance(pool, n)
        t_out, U_out = sw.t, sw.U
        H = sw.path.a.shape[1]
        solver = {"method": f"IPOPT, multi-sine sweep on {H} harmonics of 1/T, loops closed at every pose "
                            f"(simultaneous), exact gradients, limited-memory Hessian",
                  "time_s": t_design, "iterations": sw.iterations, "status": sw.status, "success": sw.success,
                  "criterion_start": sw.cost_start, "passes": sw.passes}
        sys_ = task.model.system
        idx = [sys_.index(nm) for nm in task.model.inputs]
        s.limits = Limits(tuple(float(sys_.lower[i]) for i in idx), tuple(float(sys_.upper[i]) for i in idx),
                          float(np.max(sw.speed_max)) if np.all(np.isfinite(sw.speed_max)) else np.inf,
                          float(s.duration), float(syn.rate))
        sweep_block = {"duration": float(s.duration), "rate": float(syn.rate), "harmonics": int(H),
                       "inputs": sw.sweep,
                       "speed_max": dict(zip(task.model.inputs, map(float, sw.speed_max))),
                       "reach_margin": sw.reach_margin, "limit_margin": sw.limit_margin,
                       "closure": {"rows": int(len(sw.t)), "closed": int(pool.ok.sum()),
                                   "what": "samples of the designed sweep whose loops close with every joint inside "
                                           f"its range at the {'calibrated (--at)' if theta_lin is not None else 'nominal'} "
                                           "geometry (the model's numeric closure)"},
                       "what": "u_i(t) = center + sum_h amplitude_h sin(2 pi frequency_h t + phase_h); "
                               "[data.synthetic] sweep_file = sweep.toml records it"}
    else:
        if s.samples is not None and n < 1:
            raise ProblemError("sample count must be >= 1")
        t0 = time.perf_counter()
        traj = design_trajectory(fisher, s.limits, s.duration, n, s.criterion, harmonics=s.harmonics,
                                 T=Ts if s.robust else T, n_target=1 if s.robust else n_t,
                                 thetas=draws, basis=V_e)
        t_design = time.perf_counter() - t0
        pool, I_des = _path_information(task, fisher, traj.U, n, "path")
        cov_des = fisher.random_selection_covariance(pool, n)
        t_out, U_out = traj.t, traj.U
        solver = {"method": f"IPOPT, Fourier path, {s.harmonics} harmonics", "time_s": t_design,
                  "iterations": traj.iterations, "status": traj.status, "success": traj.success,
                  "criterion_start": traj.cost_start}
    cost_des = crit_cost(I_des)
    robust = {}
    if s.robust:
        w_def = default_weights(problem, problem.data.n)
        I_def_r, I_des_r, C_def_r, C_des_r = [], [], [], []
        for fj in fishers:
            pj = fj.pool(U_def)
            I_def_r.append(fj.information(pj, w_def * pj.ok))
            C_def_r.append(default_covariance(problem, fj, pj))
            if s.design == "samples":
                I_des_r.append(fj.prior + pj.M[rows].sum(axis=0))
                C_des_r.append(fj.covariance(I_des_r[-1]))
            else:
                pt = fj.pool(U_out)
                I_des_r.append(fj.information(pt, np.full(len(t_out), min(n, len(t_out)) / len(t_out)) * pt.ok))
                C_des_r.append(fj.random_selection_covariance(pt, n))

        def mean_cost(Is):
            return float(np.mean([crit_cost(I, Tj, 1) for I, Tj in zip(Is, Ts)]))

        def hw_rms(Cs):
            se = np.array([p.scale * np.sqrt(np.maximum(np.diag(C), 0.0)) for C in Cs])
            return {nm: float(Z95 * v) for nm, v in zip(p.free_names, np.sqrt(np.mean(se ** 2, axis=0)))}

        robust = {"draws": int(s.robust), "seed": int(s.robust_seed),
                  "what": "criterion averaged over draws of theta from the prior N(theta0, sigma_p^2) "
                          "(pseudo-Bayesian design); half-widths: RMS over the draws of the predicted 95 % "
                          "half-width, each at its own theta",
                  "criterion": {"default": mean_cost(I_def_r), "designed": mean_cost(I_des_r)},
                  "half_width_95_rms": {"default": hw_rms(C_def_r), "designed": hw_rms(C_des_r)}}
        solver["robust_draws"] = int(s.robust)
    cov_def = default_covariance(problem, fisher, pool_def)
    se = lambda C: p.scale * np.sqrt(np.maximum(np.diag(C), 0.0))  # noqa: E731
    over_prior = {}
    if s.prediction_draws:
        over_prior = _over_prior(problem, task, s, n, U_def, U_out, rows if s.design == "samples" else None)
    tgt = lambda C: {k: Z95 * v for k, v in fisher.target_stds(C, U_val, targets).items()}  # noqa: E731
    units = {d.name: (d.unit or "m") for d in problem.model.parameter_defaults()}
    tunits = {c.column: ("rad" if c.output in problem.model.angle_outputs or c.output in
                         getattr(task.model, "angle_outputs", []) else "m") for c in targets}
    solver["total_time_s"] = time.perf_counter() - t_start
    subspace = {}
    if V_e is not None:
        from exo_opt.calibration.identifiability import combination_text, rref

        null = criteria.uninformed(I_def - fisher.prior)
        subspace = {"dimension": int(V_e.shape[1]), "of": int(p.n_free),
                    "left_out": [combination_text(r, list(p.free_names)) for r in rref((null * p.scale[:, None]).T)],
                    "what": "parameter combinations no data of the default excitation inform (eigenvalue of its "
                            "data information below 1e-9 x the largest); they keep the prior whatever the design"}
    design = ExperimentDesign(task.name, s.design, s.criterion, n, columns, np.asarray(t_out, float), U_out,
                            list(p.free_names), fisher.theta[p.free], se(cov_def), se(cov_des), cost_def,
                            cost_des, tgt(cov_def) if targets else {}, tgt(cov_des) if targets else {}, tunits,
                            solver, baseline, rows, s.limits if s.design in ("trajectory", "sweep") else None,
                            {nm: units.get(nm, "") for nm in p.free_names}, p.std[p.free].copy(), robust,
                            sweep_block, subspace)
    design.over_prior = over_prior
    if theta_lin is not None:
        design.linearized_at = {"file": str(at), "parameters": dict(zip(p.free_names, map(float, theta_lin[p.free]))),
                                "what": "information, closure constraints and predicted intervals linearized at "
                                        "these calibrated parameters instead of the nominal ones"}
    return design
