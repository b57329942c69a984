"""``exo-opt design-experiment PROBLEM.toml --out DIR [--duration S] [--samples N] [--criterion d|a|e|target] [--robust R] [--prediction-draws R] [--design trajectory|samples|sweep] [--at RESULT.json]``.

Plans the recording of a calibration problem file (:mod:`exo_opt.experiment.design`):
writes ``DIR/trajectory.csv`` (``t`` and the model's input columns, inside the limits),
``DIR/experiment.json`` (criterion and predicted 95 % intervals, designed vs the problem's
default excitation) and figures; prints a summary. Closed chains given ``--duration`` (or
``--design sweep``): the multi-sine sweep of the synthetic recording, every sample closing
inside the joint ranges, also written as ``DIR/sweep.toml`` (``[data.synthetic] sweep_file``). ``--robust R``: pseudo-Bayesian design,
the criterion averaged over R draws of the parameters from the problem's prior (fixed seed).
``--at RESULT.json``: sequential design, linearized at the parameters of a calibration's result
instead of the nominal ones. ``--prediction-draws R``: the predicted intervals also at R prior
draws of the parameters (how much they depend on the unknown geometry). Exit 0, or 2 with one
line on user error.
"""

from __future__ import annotations

from pathlib import Path


def run(args) -> int:
    from exo_opt.errors import ProblemError
    from exo_opt.experiment.design import ExperimentSettings, design_experiment, limits_from_table
    from exo_opt.config import read_toml
    from exo_opt.problems import load_problem

    task = load_problem(args.problem, allowed=["calibration"])
    limits = None
    if args.limits:
        table = read_toml(args.limits)
        if "limits" not in table:
            raise ProblemError(f"{args.limits}: no [limits] table")
        limits = limits_from_table(table["limits"], f"{args.limits}: [limits]")
    duration = None
    if args.duration is not None:
        from exo_opt.config import parse_quantity

        duration = parse_quantity(args.duration, "s", "--duration")
        if not duration > 0:
            raise ProblemError(f"--duration must be > 0 s, got {args.duration}")
    if args.samples is not None and args.samples < 1:
        raise ProblemError(f"--samples must be >= 1, got {args.samples}")
    if args.robust is not None and args.robust < 0:
        raise ProblemError(f"--robust must be >= 0 (number of prior draws; 0: local design), got {args.robust}")
    if args.prediction_draws is not None and args.prediction_draws < 0:
        raise ProblemError(f"--prediction-draws must be >= 0 (number of prior draws; 0: none), "
                           f"got {args.prediction_draws}")
    settings = ExperimentSettings(criterion=args.criterion, duration=duration, samples=args.samples,
                                  design=args.design, limits=limits, robust=args.robust,
                                  prediction_draws=args.prediction_draws)
    out = Path(args.out)
    if (out / "experiment.json").exists():
        raise ProblemError(f"{out}: already holds an experiment.json; choose a new --out directory")
    design = design_experiment(task, settings, Path(args.data) if args.data else None, args.seed,
                               at=Path(args.at) if args.at else None)
    design.write(out)
    print(design.summary())
    print(f"wrote {out / 'trajectory.csv'} and {out / 'experiment.json'}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("design-experiment", help="design the recording that makes a calibration identifiable")
    p.add_argument("problem", help="calibration problem file (TOML)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--duration", metavar="S", help="trajectory or sweep duration (e.g. 40 or 40s) [s]")
    p.add_argument("--samples", type=int, metavar="N", help="samples the calibration uses")
    p.add_argument("--criterion", choices=["d", "a", "e", "target"], help="optimality criterion (default d)")
    p.add_argument("--design", choices=["trajectory", "samples", "sweep"],
                   help="continuous trajectory, sample selection, or the sweep of a closed chain's synthetic "
                        "recording (default: trajectory when limits are given; sweep for a closed chain "
                        "given --duration; else samples)")
    p.add_argument("--robust", type=int, metavar="R",
                   help="pseudo-Bayesian design: average the criterion over R draws of the parameters from the "
                        "problem's prior (fixed seed; default 0: local design at the nominal values)")
    p.add_argument("--prediction-draws", type=int, metavar="R",
                   help="also predict the intervals at R draws of the parameters from the prior (10/50/90 %%, "
                        "RMS): how much they depend on the unknown geometry (default 0: none)")
    p.add_argument("--limits", metavar="TOML", help="file with a [limits] table (a bench spec)")
    p.add_argument("--at", metavar="RESULT.json",
                   help="sequential design: linearize at the parameters of this calibration result.json "
                        "(exo-opt calibrate) instead of the nominal values")
    p.add_argument("--data", help="recording (CSV) replacing the problem's own data (the default excitation)")
    p.add_argument("--seed", type=int, default=0, help="seed of the problem's synthetic data")
    p.set_defaults(func=run)
