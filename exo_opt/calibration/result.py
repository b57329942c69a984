"""Calibration results: ``result.json`` (docs/contracts.md), figures and a terminal summary."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_opt.config import format_quantity, unit_label
from exo_opt.io import savefig_atomic, write_result
from exo_opt.calibration.problem import CalibrationProblem, Solution


@dataclass
class MonteCarloSummary:
    """Monte Carlo / multi-start study over starting guesses (and sample draws).

    estimates: (runs × n_free) [SI]; success: IPOPT success per run; starts: starting
    guesses; truth: reference values of the free components (None if unknown);
    tolerance: |estimate − truth| per component counted as "near truth" [SI];
    validation_rms: (runs × n_validation channels) after each run (NaN if not computed);
    restarted: runs whose first fit had an implausible χ² and were solved again from more
    starts (:class:`~exo_opt.calibration.study.MonteCarloSettings` ``restarts``); costs: the
    MAP cost ½‖r‖² of each run's kept solve.
    """

    names: list[str]
    estimates: np.ndarray
    success: np.ndarray
    starts: np.ndarray
    iterations: np.ndarray
    times: np.ndarray
    truth: np.ndarray | None
    tolerance: float
    validation_channels: list[str] = field(default_factory=list)
    validation_rms: np.ndarray | None = None
    start_spread: np.ndarray | None = None
    restarted: np.ndarray | None = None
    costs: np.ndarray | None = None

    @property
    def runs(self) -> int:
        return len(self.success)

    def near_truth(self) -> np.ndarray | None:
        if self.truth is None:
            return None
        return self.success & np.all(np.abs(self.estimates - self.truth) <= self.tolerance, axis=1)

    def to_json(self) -> dict:
        ok = self.success
        E = self.estimates[ok] if ok.any() else np.full((0, len(self.names)), np.nan)
        out = {
            "runs": int(self.runs),
            "success_rate": float(np.mean(ok)) if self.runs else 0.0,
            "mean": {n: float(np.mean(E[:, j])) if len(E) else None for j, n in enumerate(self.names)},
            "std": {n: float(np.std(E[:, j], ddof=1)) if len(E) > 1 else None for j, n in enumerate(self.names)},
            "start_std": ({n: float(v) for n, v in zip(self.names, self.start_spread)}
                          if self.start_spread is not None else None),
            "iterations_median": float(np.median(self.iterations)) if self.runs else None,
            "time_s_median": float(np.median(self.times)) if self.runs else None,
            "restarted": int(np.sum(self.restarted)) if self.restarted is not None else 0,
        }
        if self.truth is not None:
            near = self.near_truth()
            err = E - self.truth
            out["truth"] = {n: float(v) for n, v in zip(self.names, self.truth)}
            out["tolerance"] = float(self.tolerance)
            out["near_truth_rate"] = float(np.mean(near))
            out["rms_error"] = {n: float(np.sqrt(np.mean(err[:, j] ** 2))) if len(E) else None
                                for j, n in enumerate(self.names)}
            out["bias"] = {n: float(np.mean(err[:, j])) if len(E) else None for j, n in enumerate(self.names)}
        if self.validation_rms is not None and self.validation_channels:
            V = self.validation_rms[ok]
            out["validation_rms_median"] = {c: float(np.nanmedian(V[:, j])) if len(V) else None
                                            for j, c in enumerate(self.validation_channels)}
        return out


@dataclass
class CalibrationResult:
    """Outcome of one calibration run (implements the :mod:`exo_opt.problems` Result protocol).

    problem, solution: what was solved and IPOPT's answer; theta_before: the model before
    calibration (nominal); monte_carlo: optional study; extra: kind-specific sections added
    to result.json (e.g. a baseline comparison).
    """

    problem: CalibrationProblem
    solution: Solution
    theta_before: np.ndarray
    monte_carlo: MonteCarloSummary | None = None
    extra: dict = field(default_factory=dict)
    _cache: dict = field(default_factory=dict, repr=False)
    fit_checks: list = field(default_factory=list)  # goodness of fit (.fit_quality), [] if unchecked
    multistart: dict | None = None  # the extra starts tried after a failed check

    @property
    def status(self) -> str:
        """``converged``, ``converged_poor_fit`` (IPOPT converged but a goodness-of-fit check
        of :mod:`.fit_quality` failed) or ``not_converged``."""
        if not self.solution.success:
            return "not_converged"
        return "converged_poor_fit" if any(not c.passed for c in self.fit_checks) else "converged"

    @property
    def failed_checks(self) -> list:
        return [c for c in self.fit_checks if not c.passed]

    @property
    def theta(self) -> np.ndarray:
        return self.solution.theta

    @property
    def parameters(self) -> dict:
        return self.problem.params.by_block(self.theta)

    def _rms(self, which: str) -> tuple[np.ndarray, np.ndarray]:
        if which not in self._cache:
            pb = self.problem
            if which == "validation":
                ch, rec, rows = pb.validation_channels, pb.validation_data, None
            else:
                ch, rec, rows = pb.fit_channels, pb.data, self.solution.rows
            if not ch:
                self._cache[which] = (np.zeros(0), np.zeros(0))
            else:
                self._cache[which] = (pb.residual_rms(self.theta_before, rec, ch, rows),
                                      pb.residual_rms(self.theta, rec, ch, rows))
        return self._cache[which]

    def to_json(self) -> dict:
        pb, sol = self.problem, self.solution
        vb, va = self._rms("validation")
        fb, fa = self._rms("fit")
        ident = sol.identifiability.to_json() if sol.identifiability else {
            "rank": 0, "n_parameters": pb.params.n_free, "condition_number": float("inf"), "unidentifiable": []}
        out = {
            "status": self.status,
            "parameters": self.parameters,
            "validation": {"channels": [c.column for c in pb.validation_channels],
                           "rms_before": [float(v) for v in vb], "rms_after": [float(v) for v in va]},
            "identifiability": ident,
            "solver": {"name": "ipopt", "iterations": int(sol.iterations), "time_s": float(sol.time_s),
                       "return_status": sol.status, "cost": float(sol.cost),
                       "formulation": getattr(pb.model, "formulation", "direct"),
                       "eliminated": list(sol.eliminated)},
            "fit": {"channels": [c.column for c in pb.fit_channels], "rms_before": [float(v) for v in fb],
                    "rms_after": [float(v) for v in fa], "samples": int(len(sol.rows))},
            "problem": pb.name,
            "parameter_components": pb.params.components(self.theta),
            "units": self.units(),
        }
        th_true = pb.theta_truth
        if th_true is not None:
            f = pb.params.free
            out["truth_error"] = {n: float(self.theta[i] - th_true[i]) for n, i in zip(pb.params.free_names, f)}
        if self.fit_checks:
            out["fit_quality"] = {"checks": [c.to_json() for c in self.fit_checks],
                                  "failed": [c.name for c in self.failed_checks],
                                  "multistart": self.multistart}
        if self.monte_carlo is not None:
            out["monte_carlo"] = self.monte_carlo.to_json()
        out.update(self.extra)
        return out

    def parameter_units(self) -> dict[str, str]:
        """SI unit of every parameter block (of its first component) and free component."""
        pb = self.problem
        out = {b.name: pb.params.units[pb.params.block_components[b.name][0]] for b in pb.params.blocks
               if pb.params.block_components[b.name]}
        out.update({pb.params.names[i]: pb.params.units[i] for i in pb.params.free})
        return out

    def units(self) -> dict[str, str]:
        """The ``units`` map of result.json: ``"<field>.<name>": SI unit`` for the parameters,
        their components, the channels of ``validation`` / ``fit`` (RMS in the channel's
        unit) and the solver time."""
        pb = self.problem
        pu = self.parameter_units()
        out = {f"parameters.{b}": unit_label(pu[b]) for b in self.parameters if b in pu}
        out.update({f"parameter_components.{n}": unit_label(pu.get(n, "")) for n in pb.params.components(self.theta)})
        for field_, chans in (("validation", pb.validation_channels), ("fit", pb.fit_channels)):
            out.update({f"{field_}.{c.column}": unit_label(pb.model.output_unit(c.output)) for c in chans})
        out["solver.time_s"] = "s"
        if self.monte_carlo is not None:
            out["monte_carlo.time_s_median"] = "s"
        return out

    def summary(self) -> str:
        pb, sol = self.problem, self.solution
        pu = self.parameter_units()
        lines = [f"{pb.name}: {self.status} ({sol.status}, {sol.iterations} iterations, {sol.time_s * 1e3:.1f} ms)"]
        for c in self.failed_checks:
            lines.append(f"  poor fit ({c.name}): {c.text}")
        if self.multistart:
            ms = self.multistart
            lines.append(f"  multi-start after failed {', '.join(ms['failed_first'])}: {ms['starts']} more starts, "
                         + ("a better optimum kept" if ms["improved"] else "no better optimum found"))
        for name, v in self.parameters.items():
            lines.append(f"  {name:<8} = {format_quantity(v, pu.get(name), 5)}")
        fb, fa = self._rms("fit")
        for c, b, a in zip(pb.fit_channels, fb, fa):
            u = pb.model.output_unit(c.output)
            lines.append(f"  fit {c.column}: RMS {format_quantity(b, u)} -> {format_quantity(a, u)}")
        vb, va = self._rms("validation")
        for c, b, a in zip(pb.validation_channels, vb, va):
            u = pb.model.output_unit(c.output)
            lines.append(f"  validation {c.column}: RMS {format_quantity(b, u)} -> {format_quantity(a, u)}")
        idf = sol.identifiability
        if idf is not None:
            lines.append(f"  identifiability: rank {idf.rank}/{idf.n_parameters}, condition number {idf.condition_number:.3g}")
            for t in idf.unidentifiable:
                lines.append(f"    unidentifiable: {t}")
            for t in idf.poorly_identifiable:
                lines.append(f"    poorly identifiable: {t}")
            if idf.rests_on_prior:
                lines.append(f"    rests on the prior: {', '.join(idf.rests_on_prior)}")
        if self.monte_carlo is not None:
            mc = self.monte_carlo.to_json()
            s = f"  Monte Carlo: {mc['runs']} runs, success rate {mc['success_rate']:.2f}"
            if "near_truth_rate" in mc:
                free_units = {pb.params.units[i] for i in pb.params.free}
                tol = (format_quantity(mc["tolerance"], free_units.pop()) if len(free_units) == 1
                       else f"{mc['tolerance']:g} in SI units")
                s += f", near truth (±{tol}) {mc['near_truth_rate']:.2f}"
            if mc.get("restarted"):
                s += f"; {mc['restarted']} solved again from more starts (implausible χ² after the first)"
            lines.append(s)
        return "\n".join(lines)

    # ---------------------------------------------------------------- files
    def write(self, out_dir: Path) -> list[Path]:
        """result.json (atomic, last) and figures; returns the files written."""
        return write_result(self, out_dir)

    def _channel_display(self, c) -> tuple[float, str]:
        """(scale, unit) showing channel c to a person (deg, mm, ...); (1, "") if unknown."""
        from exo_opt.model.plots import screen_unit

        unit = self.problem.model.output_unit(c.output)
        return screen_unit(unit) if unit else (1.0, "")

    def residuals_figure(self):
        """Histograms of the fit residuals e = model − measured per fit channel on the fit rows,
        before (nominal) and after calibration, in degrees / millimetres (in units of the
        channel's σ when the model gives no unit). Returns the Figure."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        pb = self.problem
        U = pb.input_matrix(pb.data, self.solution.rows)
        Yb = pb.model.predict(self.theta_before, U)
        Ya = pb.model.predict(self.theta, U)
        fig, axes = plt.subplots(1, len(pb.fit_channels), figsize=(4 * len(pb.fit_channels), 3.2), squeeze=False)
        for ax, c in zip(axes[0], pb.fit_channels):
            k = pb.model.output_index(c.output)
            y = pb.data.columns[c.column][self.solution.rows]
            scale, unit = self._channel_display(c)
            if not unit:
                scale, unit = 1.0 / c.sigma, "σ"
            for Y, lab in ((Yb, "before"), (Ya, "after")):
                e = (Y[k] - y) * scale
                e = e[np.isfinite(e)]
                flat = e.size == 0 or np.ptp(e) <= 1e-9 * max(1.0, float(np.max(np.abs(e))))
                ax.hist(e, bins=1 if flat else 30, alpha=0.6, label=lab)  # one bar for an exact fit
            ax.set_title(c.column)
            ax.set_xlabel(f"{c.column} residual, model − measured [{unit}]")
            ax.set_ylabel("count")
        axes[0][0].legend()
        fig.tight_layout()
        return fig

    def traces_figure(self):
        """Measured and predicted (before / after calibration) channels against time, on the
        validation recording when there is one, in degrees / millimetres; lines break where the
        time step exceeds 1.5 × its median (data gaps). Returns the Figure."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from exo_opt.model.plots import break_gaps

        pb = self.problem
        chans = pb.validation_channels or pb.fit_channels
        rec = pb.validation_data if pb.validation_channels else pb.data
        Pb, Pa = pb.predictions(self.theta_before, rec), pb.predictions(self.theta, rec)
        t = rec.columns.get(pb.time_column) if pb.time_column else None
        t = np.arange(rec.n) if t is None else t
        fig, axes = plt.subplots(len(chans), 1, figsize=(8, 1.8 * len(chans) + 0.6), squeeze=False, sharex=True)
        for ax, c in zip(axes[:, 0], chans):
            k = pb.model.output_index(c.output)
            scale, unit = self._channel_display(c)
            tt, ym, yb, ya = break_gaps(t, rec.columns[c.column], Pb[k], Pa[k])
            ax.plot(tt, ym * scale, "k.", ms=1.5, label="measured")
            ax.plot(tt, yb * scale, "C0-", lw=0.8, label="before")
            ax.plot(tt, ya * scale, "C3-", lw=0.8, label="after")
            ax.set_ylabel(f"{c.column} [{unit}]" if unit else c.column)
        axes[0, 0].legend(loc="upper right", fontsize=7)
        axes[-1, 0].set_xlabel("time [s]" if pb.time_column else "sample [#]")
        fig.tight_layout()
        return fig

    def figures(self, out_dir: Path) -> list[Path]:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        pb, files = self.problem, []
        for name, make in (("residuals.png", self.residuals_figure), ("traces.png", self.traces_figure)):
            fig = make()
            savefig_atomic(fig, out_dir / name, dpi=110)
            plt.close(fig)
            files.append(out_dir / name)
        if self.monte_carlo is not None and self.monte_carlo.runs:
            mc = self.monte_carlo
            ref = mc.truth if mc.truth is not None else np.median(mc.estimates, axis=0)
            fig, ax = plt.subplots(figsize=(1.0 * len(mc.names) + 3, 3.5))
            units = [pb.params.units[i] for i in pb.params.free]
            if all(u == "m" for u in units):
                scale, unit = np.full(len(mc.names), 1e3), "[mm]"
            else:  # mixed units: in units of the starting spread
                sp = mc.start_spread if mc.start_spread is not None else np.ones(len(mc.names))
                scale, unit = 1.0 / np.where(sp > 0, sp, 1.0), "[start σ]"
            E = (mc.estimates - ref) * scale
            for j in range(len(mc.names)):
                ok = mc.success
                ax.plot(np.full(ok.sum(), j) + 0.08 * np.random.default_rng(j).standard_normal(ok.sum()),
                        E[ok, j], "C0.", ms=3)
                ax.plot(np.full((~ok).sum(), j), E[~ok, j], "rx", ms=4)
            S = (mc.starts - ref) * scale
            ax.boxplot([S[:, j] for j in range(len(mc.names))], positions=np.arange(len(mc.names)),
                       widths=0.5, showfliers=False)
            ax.axhline(0, color="k", lw=0.6)
            ax.set_xticks(range(len(mc.names)), mc.names, rotation=45, ha="right")
            ax.set_xlabel("parameter component")
            ax.set_ylabel("(estimate − " + ("truth" if mc.truth is not None else "median") + ") " + unit)
            ax.set_title(f"{mc.runs} runs: estimates (dots) and starting guesses (boxes)", fontsize=9)
            fig.tight_layout()
            savefig_atomic(fig, out_dir / "monte_carlo.png", dpi=110)
            plt.close(fig)
            files.append(out_dir / "monte_carlo.png")
        return files
