"""Does the designed experiment deliver what it predicts? Record it, calibrate, compare.

Cable arm: design a 60 s trajectory (problems/cable_arm_calibration.toml, [experiment]),
record it with the calibration engine's simulator on geometries drawn like the bench cases
(never the development geometry), calibrate, and put validation RMS per cable and the elbow
l0 95 % half-widths beside those of the problem's default excitation (the joint path of the
development recording, replayed on the same geometries).

Finger: choose the 50 fit samples of the Yun protocol by optimal design, then a Monte Carlo
of fresh recordings (new sensor noise, new ruler guess as start and prior mean) on the
designed rows and on random rows; estimates' spread against the predicted standard errors.

    python examples/experiment_design_study.py arm --geometries 10 --data DEV.csv
    python examples/experiment_design_study.py arm --geometries 10 --data DEV.csv --robust 8 --samples problem
    python examples/experiment_design_study.py finger --runs 100
    python examples/experiment_design_study.py arm-bound --offsets 0 2 5 10 --data DEV.csv
    python examples/experiment_design_study.py finger-sweep --runs 100 --duration 40
    python examples/experiment_design_study.py finger-sweep --runs 30 --duration 40 --at out/finger/result.json
    python examples/experiment_design_study.py intervals --runs 150 [--problem finger_calibration] [--truth nominal]

finger-sweep: design the sweep itself (exo-opt design-experiment --duration 40s: a multi-sine
whose every sample closes inside the joint ranges), then the Yun Monte Carlo (fresh noise and
ruler guess each run, 50 random samples) on the problem's own sweep and on the designed one;
median validation RMS, the runs' spread against the predicted standard errors. ``--at
RESULT.json`` (a calibration of the problem, ``exo-opt calibrate problems/finger_calibration.toml
--out out/finger``): the sequential design, linearized at that calibrated geometry instead of the
nominal one, and the spread is also compared with the prediction at that geometry (what the
design can know).

What is compared (both Monte Carlo studies): the truth is fixed (the testbed finger); each run
draws fresh sensor noise, a ruler guess truth + N(0, σ_p²) clipped to the bounds (start and
prior mean) and, for random rows, its own 50 rows. The spread is the standard deviation of
θ̂ − θ_true of the MAP estimate: every run is solved from its ruler guess and again from the
truth, keeps the lower cost, and runs whose best cost is implausible under the noise model
(χ², ``plausible_fit``) are counted and left out. The predictions are the mean over random
50-row draws of the posterior covariance (``random_selection_covariance``) linearized at the
truth (the same random experiment), at the nominal geometry (what a design made there
predicts) and at each run's own θ̂ with its own rows (a posteriori: what the calibration reports).

intervals: the Monte Carlo against the predictions on a bundled problem's own recording (no
design step, seconds): at the file's truth, or with ``--truth nominal`` at the nominal values.

arm-bound: how narrow can the elbow l0 intervals get at all? At geometries whose only change
from the nominal is the elbow-plane offset s = P_E.y + P_F.y − P_U.y (set through P_F.y), the
best choice of 300 poses from 3000 random poses (plus the 16 corners) of the bench limits box,
by relaxed target-optimal design of the elbow l0 variance at that same geometry, and all of
those poses together: predicted 95 % half-widths of l0.cable5 / l0.cable6.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

ARM_NOISE_IMU = 0.0087     # rad, the IMUs (bench spec noise.imu)
ARM_NOISE_MOCAP = 0.0005   # m, motion capture (noise.mocap)
ARM_NOISE_MOTOR = 1e-4     # rad, encoder (the problem file's fit sigma)


def arm(geometries: int = 10, data: str | None = None, samples: list[str] = ("problem", "all"),
        seed: int = 100, design_settings: dict | None = None) -> dict:
    """Cable-arm study (module docstring); ``samples``: "problem" (the file's random 300) and
    / or "all" (every recorded sample)."""
    from exo_opt.signals.recording import SampleSelection
    from exo_opt.experiment.design import ExperimentSettings, design_experiment
    from exo_opt.experiment.study import PathInput, random_geometry, record_and_calibrate
    from exo_opt.problems import load_problem

    task = load_problem(ROOT / "problems" / "cable_arm_calibration.toml")
    data = Path(data) if data else None
    design = design_experiment(task, ExperimentSettings(**(design_settings or {})), data)
    m = task.model
    designed = PathInput(design.t, design.U, list(m.inputs))
    dev = task.problem(data)
    default = PathInput(dev.data.columns[dev.time_column], dev.input_matrix(dev.data), list(m.inputs))
    noise = {n: ARM_NOISE_IMU for n in m.inputs}
    noise.update({f"{c}.motor": ARM_NOISE_MOTOR for c in m.cables.names})
    noise.update({f"{c}.length": ARM_NOISE_MOCAP for c in m.cables.names})
    rng = np.random.default_rng(seed)
    runs = {}
    for g in range(geometries):
        theta = random_geometry(m, rng)
        for pname, path in (("designed", designed), ("default", default)):
            for smode in samples:
                sel = SampleSelection("all") if smode == "all" else None
                r = record_and_calibrate(task, theta, path, noise, seed + g, sel)
                runs.setdefault(f"{pname}/{smode}", []).append(r)
    summary = {}
    for k, rs in runs.items():
        v = np.array([[x * 1e3 for x in r["validation_rms"].values()] for r in rs])
        hw = np.array([[r["half_width_95"][f"l0.cable{i}"] * 1e3 for i in (5, 6)] for r in rs])
        summary[k] = {"validation_rms_mm_max_per_cable": v.max(axis=0).round(3).tolist(),
                      "validation_rms_mm_median_per_cable": np.median(v, axis=0).round(3).tolist(),
                      "worst_cable_rms_mm": float(v.max()),
                      "elbow_l0_half_width_mm_max": float(hw.max()),
                      "elbow_l0_half_width_mm_median": float(np.median(hw)),
                      "converged": int(sum(r["success"] for r in rs)), "runs": len(rs),
                      "samples_per_fit": rs[0]["rows"]}
    return {"geometries": geometries, "design_time_s": design.solver["time_s"], "summary": summary,
            "design": {"robust_draws": design.robust.get("draws", 0), "criterion": design.criterion,
                       "ipopt": design.solver.get("status")},
            "predicted_elbow_l0_half_width_mm": {
                "designed": [design.to_json()["parameters"]["designed"][f"l0.cable{i}"]["half_width_95"] * 1e3
                             for i in (5, 6)],
                "default": [design.to_json()["parameters"]["default"][f"l0.cable{i}"]["half_width_95"] * 1e3
                            for i in (5, 6)]}}


def arm_bound(offsets_mm=(0.0, 2.0, 5.0, 10.0), data: str | None = None, poses: int = 3000,
              samples: int = 300, seed: int = 0) -> dict:
    """Best achievable elbow l0 half-widths at given s offsets (module docstring)."""
    import itertools

    from exo_opt.experiment import criteria, selection
    from exo_opt.experiment.design import ExperimentSettings, resolve_settings
    from exo_opt.experiment.fisher import Z95, FisherModel
    from exo_opt.problems import load_problem

    task = load_problem(ROOT / "problems" / "cable_arm_calibration.toml")
    pb = task.problem(Path(data) if data else None)
    lim = resolve_settings(task, ExperimentSettings()).limits
    lo, hi = np.array(lim.lower), np.array(lim.upper)
    rng = np.random.default_rng(seed)
    U = np.hstack([lo[:, None] + (hi - lo)[:, None] * rng.random((len(lo), poses)),
                   np.array(list(itertools.product(*zip(lo, hi)))).T])
    out = {"poses": U.shape[1], "samples": samples, "half_width_95_mm": {}}
    for s_mm in offsets_mm:
        th = pb.theta_nominal.copy()
        th[pb.params.names.index("P_F.y")] += s_mm * 1e-3
        fm = FisherModel(pb, task.model, theta=th)
        g = np.zeros((2, len(fm.names)))
        g[0, fm.names.index("l0.cable5")] = g[1, fm.names.index("l0.cable6")] = 1.0
        T, nt = criteria.target_matrix(g)
        pool = fm.pool(U)
        best = selection.relaxed(pool.M, fm.prior, samples, "target", pool.ok, T, nt)
        se_best = fm.standard_errors(fm.prior + pool.M[best.rows].sum(0))
        se_all = fm.standard_errors(fm.information(pool))
        out["half_width_95_mm"][f"s={s_mm:g}mm"] = {
            f"best_{samples}": [round(Z95 * se_best[f"l0.cable{i}"] * 1e3, 2) for i in (5, 6)],
            f"all_{U.shape[1]}": [round(Z95 * se_all[f"l0.cable{i}"] * 1e3, 2) for i in (5, 6)]}
    return out


def finger(runs: int = 100, criterion: str = "d", seed: int = 0, rows=("designed", "random"),
           robust: int = 0) -> dict:
    """Finger study (module docstring); ``robust``: prior draws of the pseudo-Bayesian design."""
    from exo_opt.experiment.design import ExperimentSettings, design_experiment
    from exo_opt.experiment.fisher import FisherModel
    from exo_opt.experiment.study import monte_carlo_noise
    from exo_opt.problems import load_problem

    task = load_problem(ROOT / "problems" / "finger_calibration.toml")
    design = design_experiment(task, ExperimentSettings(criterion=criterion, design="samples", robust=robust))
    out = {"design_time_s": design.solver["time_s"], "greedy_time_s": design.baseline["time_s"],
           "criterion": {"default": design.cost_default, "designed": design.cost_designed,
                         "greedy_d": design.baseline["criterion"]}}
    pb = task.problem(None, 0)
    fm = FisherModel(pb, task.model, theta=pb.theta_truth)
    pool = fm.pool(pb.input_matrix(pb.data))
    for name, rows in [(k, v) for k, v in (("designed", design.rows), ("random", None)) if k in rows]:
        import sys

        mc = monte_carlo_noise(task, rows, runs, seed, progress=lambda r, e, v, v0: print(
            name, r, " ".join(f"{x:.6g}" for x in e), " ".join(f"{x:.6g}" for x in v),
            " ".join(f"{x:.6g}" for x in v0), file=sys.stderr, flush=True), second_start=True)
        val = np.degrees(mc["validation_rms"])
        val0 = np.degrees(mc["validation_rms_start"])
        if rows is None:  # random draws of 50 rows: the mean over draws of the covariance
            C = fm.random_selection_covariance(pool, len(design.rows))
        else:
            C = fm.covariance(fm.prior + pool.M[rows].sum(axis=0))
        pred = fm.scale * np.sqrt(np.diag(C))
        out[name] = _monte_carlo_summary(mc, val, val0, {"truth": pred})
    nominal = pb.residual_rms(pb.theta_nominal, pb.validation_data, pb.validation_channels)
    out["nominal_validation_rms_deg"] = dict(zip([c.column for c in pb.validation_channels],
                                                 np.degrees(nominal).round(3).tolist()))
    return out


def _monte_carlo_summary(mc: dict, val: np.ndarray, val0: np.ndarray, predictions: dict) -> dict:
    """Medians of the validation RMS [deg] after and at the start, the share of fits worse
    than their start, the success rate, and the estimates' spread against predicted standard
    errors [mm] of one Monte Carlo (``monte_carlo_noise(..., second_start=True)``).

    The spread is that of the MAP estimate, the thing the prediction describes: each run keeps
    the lower cost of its ruler start and a second start at the truth, and runs whose best cost
    is implausible under the noise model (``plausible_fit``: 2·cost above the 1 − 1e-4 quantile
    of χ²) are counted, not averaged in. ``spread_mm`` is the standard deviation of θ̂ − θ_true
    over those runs, ``robust_spread_mm`` 1.4826 × their median absolute deviation,
    ``spread_ruler_start_mm`` that of the ruler-start fits alone (local minima included). The
    validation RMS is that of the ruler-start fits (what a calibration without the truth gives).
    ``predictions``: {where: predicted se per free component [m]}; each gets a
    ``spread_over_predicted[_<where>]`` ratio (the first one without suffix)."""
    from exo_opt.experiment.study import plausible_fit

    err = mc["estimates_map"] - mc["truth"]
    good = plausible_fit(mc["cost"], mc["n_residuals"], err.shape[1])
    local = mc["cost_ruler_start"] > mc["cost"] * (1 + 1e-3) + 1e-6
    e = err[good]
    spread = e.std(axis=0, ddof=1) if len(e) > 1 else np.full(err.shape[1], np.nan)
    out = {"median_validation_rms_deg": dict(zip(mc["channels"], np.median(val, axis=0).round(3).tolist())),
           "median_validation_rms_at_start_deg": dict(zip(mc["channels"], np.median(val0, axis=0).round(3).tolist())),
           "worse_than_start_fraction": dict(zip(mc["channels"], (val > val0).mean(axis=0).round(3).tolist())),
           "success_rate": float(mc["success"].mean()),
           "runs": int(len(err)),
           "ruler_start_in_a_local_minimum": int(local.sum()),
           "implausible_fits_left_out": int((~good).sum()),
           "spread_mm": dict(zip(mc["names"], (spread * 1e3).round(4).tolist())),
           "robust_spread_mm": dict(zip(mc["names"], (_spread(e) * 1e3).round(4).tolist())),
           "spread_all_map_runs_mm": dict(zip(mc["names"], (err.std(axis=0, ddof=1) * 1e3).round(4).tolist())),
           "spread_ruler_start_mm": dict(zip(mc["names"], ((mc["estimates"] - mc["truth"]).std(axis=0, ddof=1)
                                                           * 1e3).round(4).tolist()))}
    for i, (where, pred) in enumerate(predictions.items()):
        suffix = "" if i == 0 else f"_{where}"
        out[f"predicted_se{suffix}_mm"] = dict(zip(mc["names"], (pred * 1e3).round(4).tolist()))
        out[f"spread_over_predicted{suffix}"] = dict(zip(mc["names"], (spread / pred).round(3).tolist()))
    return out


def _spread(x: np.ndarray) -> np.ndarray:
    """1.4826 × median absolute deviation per column (a standard deviation robust to outliers)."""
    return 1.4826 * np.median(np.abs(x - np.median(x, axis=0)), axis=0)


def _a_posteriori(pb, model, mc: dict) -> np.ndarray:
    """RMS over the plausible runs of the standard error linearized at each run's own θ̂ with
    its own rows (``posterior_standard_errors``) [m]."""
    from exo_opt.experiment.study import plausible_fit, posterior_standard_errors

    good = plausible_fit(mc["cost"], mc["n_residuals"], mc["estimates_map"].shape[1])
    U = pb.input_matrix(pb.data)
    se = posterior_standard_errors(pb, model, mc["estimates_map"][good],
                                   [U[:, r] for r, g in zip(mc["rows"], good) if g])
    return np.sqrt(np.mean(se ** 2, axis=0))


def finger_sweep(runs: int = 100, duration: float = 40.0, criterion: str = "d", seed: int = 0,
                 robust: int = 0, at: str | None = None) -> dict:
    """Finger sweep study (module docstring): default vs designed sweep, same Monte Carlo;
    ``at``: a calibration result.json to linearize the design at (sequential design)."""
    import dataclasses
    import sys

    from exo_opt.experiment.design import ExperimentSettings, design_experiment
    from exo_opt.experiment.fisher import FisherModel
    from exo_opt.experiment.study import monte_carlo_noise
    from exo_opt.problems import load_problem

    task = load_problem(ROOT / "problems" / "finger_calibration.toml")
    design = design_experiment(task, ExperimentSettings(criterion=criterion, design="sweep", duration=duration,
                                                        robust=robust), at=Path(at) if at else None)
    sw = design.sweep
    designed = dataclasses.replace(task, synthetic=dataclasses.replace(
        task.synthetic, recorded=(sw["duration"], sw["rate"], tuple(sw["inputs"]))))
    out = {"design_time_s": design.solver["total_time_s"], "ipopt": design.solver["status"],
           "criterion": {"default": design.cost_default, "designed": design.cost_designed},
           "closure": sw["closure"]}
    pb0 = task.problem(None, 0)
    nominal = pb0.residual_rms(pb0.theta_nominal, pb0.validation_data, pb0.validation_channels)
    out["nominal_validation_rms_deg"] = dict(zip([c.column for c in pb0.validation_channels],
                                                 np.degrees(nominal).round(3).tolist()))
    for name, tk in (("default", task), ("designed", designed)):
        pb = tk.problem(None, 0)
        n = pb.selection.n_selected(pb.data.n)
        preds = {}
        points = [("truth", pb.theta_truth), ("nominal", pb.theta_nominal)]
        if at:
            from exo_opt.experiment.design import linearization_point

            points.append(("design_point", linearization_point(pb, Path(at))))
        for where, th in points:
            # n random rows of the recording (mean over the draws of the posterior covariance),
            # linearized at the true geometry (the random experiment the Monte Carlo repeats), at
            # the nominal one (all a design can know) and, with --at, at the design point
            fm = FisherModel(pb, task.model, theta=th)
            pool = fm.pool(pb.input_matrix(pb.data))
            preds[where] = fm.scale * np.sqrt(np.diag(fm.random_selection_covariance(pool, n)))
        mc = monte_carlo_noise(tk, None, runs, seed, progress=lambda r, e, v, v0: print(
            name, r, " ".join(f"{x:.6g}" for x in np.degrees(v)), file=sys.stderr, flush=True), second_start=True)
        preds["a_posteriori"] = _a_posteriori(pb, task.model, mc)
        val = np.degrees(mc["validation_rms"])
        val0 = np.degrees(mc["validation_rms_start"])
        med = np.median(val, axis=0)
        out[name] = {"recorded_rows": int(pb.data.n),
                     "worse_than_nominal_in_median": dict(zip(mc["channels"], (med > np.degrees(nominal)).tolist())),
                     **_monte_carlo_summary(mc, val, val0, preds)}
    return out


def intervals(runs: int = 150, problem: str = "finger_calibration_designed", truth: str = "problem",
              seed: int = 0) -> dict:
    """Predicted intervals against the engine's Monte Carlo on a bundled problem's own recording,
    no design step (module docstring: what is compared). ``truth``: "problem" (the file's testbed
    finger) or "nominal" (the truth placed at the nominal values, where a local design is
    linearized: the prediction at its own design point)."""
    import dataclasses

    from exo_opt.experiment.fisher import FisherModel
    from exo_opt.experiment.study import monte_carlo_noise
    from exo_opt.problems import load_problem

    task = load_problem(ROOT / "problems" / f"{problem}.toml")
    if truth == "nominal":
        nominal = {d.name: d.nominal for d in task.model.parameter_defaults() if d.name in task.synthetic.truth}
        task = dataclasses.replace(task, synthetic=dataclasses.replace(task.synthetic, truth=nominal))
    pb = task.problem(None, 0)
    n = pb.selection.n_selected(pb.data.n)
    preds = {}
    for where, th in (("truth", pb.theta_truth), ("nominal", pb.theta_nominal)):
        fm = FisherModel(pb, task.model, theta=th)
        pool = fm.pool(pb.input_matrix(pb.data))
        preds[where] = fm.scale * np.sqrt(np.diag(fm.random_selection_covariance(pool, n)))
        if where == "truth":  # the inverse of the expected information (the design criteria's)
            I = fm.information(pool, np.full(pool.B.shape[0], n / pool.B.shape[0]) * pool.ok)
            preds["expected_information"] = fm.scale * np.sqrt(np.diag(fm.covariance(I)))
    mc = monte_carlo_noise(task, None, runs, seed, validation_decimate=100, second_start=True)
    preds["a_posteriori"] = _a_posteriori(pb, task.model, mc)
    val = np.degrees(mc["validation_rms"])
    return {"problem": problem, "truth": truth, "recorded_rows": int(pb.data.n),
            **_monte_carlo_summary(mc, val, np.degrees(mc["validation_rms_start"]), preds)}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("which", choices=["arm", "finger", "arm-bound", "finger-sweep", "intervals"])
    ap.add_argument("--problem", default="finger_calibration_designed",
                    help="intervals: bundled problem (problems/NAME.toml)")
    ap.add_argument("--truth", choices=["problem", "nominal"], default="problem",
                    help="intervals: the file's truth, or the truth at the nominal values")
    ap.add_argument("--duration", type=float, default=40.0, help="finger-sweep: designed sweep duration [s]")
    ap.add_argument("--offsets", nargs="+", type=float, default=[0.0, 2.0, 5.0, 10.0],
                    help="arm-bound: elbow-plane offsets s [mm]")
    ap.add_argument("--geometries", type=int, default=10)
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--data", help="the development recording (default: the problem file's)")
    ap.add_argument("--samples", nargs="+", default=["problem", "all"])
    ap.add_argument("--criterion", default="d")
    ap.add_argument("--rows", nargs="+", default=["designed", "random"], help="finger: which fit rows")
    ap.add_argument("--at", help="finger-sweep: calibration result.json to linearize the design at (sequential)")
    ap.add_argument("--robust", type=int, default=0,
                    help="pseudo-Bayesian design over this many prior draws (0: local design)")
    a = ap.parse_args(argv)
    if a.which == "arm-bound":
        out = arm_bound(a.offsets, a.data)
    elif a.which == "intervals":
        out = intervals(a.runs, a.problem, a.truth)
    elif a.which == "finger-sweep":
        out = finger_sweep(a.runs, a.duration, a.criterion, robust=a.robust, at=a.at)
    elif a.which == "arm":
        out = arm(a.geometries, a.data, a.samples, design_settings={"robust": a.robust, "criterion": a.criterion})
    else:
        out = finger(a.runs, a.criterion, rows=a.rows, robust=a.robust)
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
