"""Experiment-design benchmarks: the designed experiment against greedy D-optimal selection
(the FIGAROH-style baseline: configurations added one by one by the gain in log det of the
accumulated information), measured in the same run.

* ``experiment_finger_samples_50`` — problems/finger_calibration.toml: Fisher information of
  the recording's rows through the loop closures, then the relaxed (IPOPT) + exchange
  D-optimal choice of 50 samples; baseline: the same information, greedy D-optimal.
  Target: ≤ 10 s. Info: log det of both and of the median random draw.
* ``experiment_cable_arm_trajectory_60s`` — problems/cable_arm_calibration.toml: a 60 s
  Fourier trajectory (5 harmonics, 4 joints) optimized by IPOPT under the bench limits;
  baseline: greedy D-optimal choice of the 300 fit samples from the development recording.
  Target: ≤ 60 s. Info: predicted elbow l0 95 % half-widths.
* ``experiment_cable_arm_trajectory_60s_robust8`` — the same trajectory design, pseudo-Bayesian:
  the D criterion averaged over 8 prior draws of the geometry (fixed seed); same baseline.
  Target: ≤ 60 s (quick mode: 2 draws, ``…_robust2``, not judged). Info: mean criterion over
  the draws, start → designed.
* ``experiment_finger_sweep_40s`` — problems/finger_calibration.toml: the 40 s multi-sine sweep
  (:mod:`exo_opt.experiment.sweep`; loops closed at every pose in one IPOPT NLP, then every
  sample checked by the numeric closure); baseline: greedy D-optimal choice of the 50 samples
  from the problem's own sweep. Target: ≤ 60 s. Info: −log det I default → designed, samples
  that close inside the ranges.
Each timed call is a whole design (the calibration problem is loaded once).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from exo_opt.bench import BenchCase, Goal
from exo_opt.data import bundled, development_recording

PROBLEMS = bundled("problems")


def _finger():
    from exo_opt.experiment import criteria, selection
    from exo_opt.experiment.fisher import FisherModel
    from exo_opt.problems import load_problem

    task = load_problem(PROBLEMS / "finger_calibration.toml")
    pb = task.problem()
    U = pb.input_matrix(pb.data)
    n = pb.selection.n_selected(pb.data.n)

    def design():
        fm = FisherModel(pb, task.model)
        pool = fm.pool(U)
        return fm, pool, selection.optimal(pool.M, fm.prior, n, "d", pool.ok)

    def greedy():
        fm = FisherModel(pb, task.model)
        pool = fm.pool(U)
        return selection.greedy(pool.M, fm.prior, n, "d", pool.ok)

    def setup():
        info, box = {"samples": n}, {}

        def run_design():            # the facts come from the timed calls (the random draws on this side)
            fm, pool, opt = design()
            r = np.random.default_rng(0)
            box["rand"] = np.median([criteria.cost("d", fm.prior + pool.M[r.choice(len(pool.M), n, replace=False)]
                                                   .sum(0)) for _ in range(50)])
            box["opt"] = opt.cost
            info["candidates"] = int(pool.ok.sum())

        def run_greedy():
            g = greedy()
            info["log det I designed / greedy / median random"] = \
                f"{-box['opt']:.3f} / {-g.cost:.3f} / {-box['rand']:.3f}"

        return run_design, run_greedy, info

    return setup


def _finger_sweep(duration: float = 40.0, max_iter: int = 120):
    from exo_opt.experiment import criteria, selection
    from exo_opt.experiment.design import default_weights
    from exo_opt.experiment.fisher import FisherModel
    from exo_opt.experiment.sweep import design_sweep
    from exo_opt.problems import load_problem

    task = load_problem(PROBLEMS / "finger_calibration.toml")
    pb = task.problem()
    n = pb.selection.n_selected(pb.data.n)
    U = pb.input_matrix(pb.data)

    def setup():
        info = {"samples": n, "duration [s]": duration}

        def run_design():            # the facts come from the timed call
            fm = FisherModel(pb, task.model)
            d = design_sweep(fm, list(task.synthetic.sweep), duration, task.synthetic.rate, n, "d", max_iter=max_iter)
            pool = fm.pool(d.U)
            pd = fm.pool(U)
            c_def = criteria.cost("d", fm.information(pd, default_weights(pb, pb.data.n) * pd.ok))
            c_des = criteria.cost("d", fm.information(pool, np.full(len(d.t), n / len(d.t))))
            info["-log det I default -> designed"] = f"{c_def:.3f} -> {c_des:.3f}"
            info["samples closing inside the ranges"] = f"{int(pool.ok.sum())} of {len(d.t)}"
            info["IPOPT passes / status"] = f"{d.passes} / {d.status}"

        def run_greedy():
            fm = FisherModel(pb, task.model)
            pool = fm.pool(U)
            selection.greedy(pool.M, fm.prior, n, "d", pool.ok)

        return run_design, run_greedy, info

    return setup


def _cable_arm(data: Path, robust: int = 0):
    from exo_opt.experiment import selection
    from exo_opt.experiment.design import ExperimentSettings, resolve_settings
    from exo_opt.experiment.fisher import Z95, FisherModel, prior_draws
    from exo_opt.experiment.trajectory import design_trajectory
    from exo_opt.problems import load_problem

    task = load_problem(PROBLEMS / "cable_arm_calibration.toml")
    pb = task.problem(data)
    s = resolve_settings(task, ExperimentSettings())
    n = pb.selection.n_selected(pb.data.n)
    U = pb.input_matrix(pb.data)

    def design():
        fm = FisherModel(pb, task.model)
        draws = prior_draws(pb, robust, 0) if robust else None
        return fm, design_trajectory(fm, s.limits, s.duration, n, s.criterion, harmonics=s.harmonics, thetas=draws)

    def greedy():
        fm = FisherModel(pb, task.model)
        pool = fm.pool(U)
        return fm, pool, selection.greedy(pool.M, fm.prior, n, "d", pool.ok)

    def setup():
        info, box = {}, {}
        hw = lambda fm, I: " ".join(f"{Z95 * fm.standard_errors(I)[f'l0.cable{i}'] * 1e3:.2f}"  # noqa: E731
                                    for i in (5, 6))

        def run_design():            # the facts come from the timed calls (each design runs once)
            fm, traj = box["design"] = design()
            I_t = fm.information(fm.pool(traj.U), np.full(len(traj.t), n / len(traj.t)))
            info["IPOPT iterations / status"] = f"{traj.iterations} / {traj.status}"
            if robust:
                info[f"mean criterion over {robust} prior draws, start -> designed"] = \
                    f"{traj.cost_start:.2f} -> {traj.cost:.2f}"
            info["predicted elbow l0 95% half-width trajectory [mm]"] = hw(fm, I_t)

        def run_greedy():
            fm, pool, g = greedy()
            info["predicted elbow l0 95% half-width greedy selection [mm]"] = hw(fm, fm.prior + pool.M[g.rows].sum(0))

        return run_design, run_greedy, info

    return setup


#: duration [s] and IPOPT iterations of the sweep design in quick mode (the full bench: 40 s, 120)
QUICK_SWEEP_S = 10.0
QUICK_SWEEP_ITERATIONS = 30


def cases(quick: bool) -> list[BenchCase]:
    out = [BenchCase("experiment_finger_samples_50", "greedy D-optimal selection (FIGAROH-style), same information",
                     _finger(), repeats=1 if quick else 3, goal=Goal(max_s=10.0),
                     warmup=not quick),   # quick: each design runs once (facts from the timed calls)
           BenchCase("experiment_finger_sweep_40s",
                     "greedy D-optimal selection of 50 samples from the problem's own sweep (FIGAROH-style)",
                     _finger_sweep(*((QUICK_SWEEP_S, QUICK_SWEEP_ITERATIONS) if quick else (40.0, 120))),
                     repeats=1, goal=None if quick else Goal(max_s=60.0), warmup=False,
                     target="≤ 60 s" + (f" — not judged in quick mode (a {QUICK_SWEEP_S:g} s sweep, IPOPT stopped at "
                                        f"{QUICK_SWEEP_ITERATIONS} iterations)" if quick else ""))]
    data = development_recording("cable_arm/arm_dev.csv") or bundled("recordings/cable_arm_bench.csv")
    if data.exists():
        out.append(BenchCase("experiment_cable_arm_trajectory_60s",
                             "greedy D-optimal selection of 300 recorded samples (FIGAROH-style)",
                             _cable_arm(data), repeats=1, goal=Goal(max_s=60.0),
                             warmup=not quick))   # quick: each design runs once (facts from the timed calls)
        draws = 2 if quick else 8   # quick: the same design on fewer prior draws, not judged
        out.append(BenchCase(f"experiment_cable_arm_trajectory_60s_robust{draws}",
                             "greedy D-optimal selection of 300 recorded samples (FIGAROH-style)",
                             _cable_arm(data, robust=draws), repeats=1,
                             target="≤ 60 s with 8 prior draws" + (f" — not judged in quick mode ({draws} draws)"
                                                                   if quick else ""),
                             goal=None if quick else Goal(max_s=60.0), warmup=False))
    return out
