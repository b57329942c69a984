"""``exo-opt diagnose PROBLEM.toml --data CSV --out DIR`` — the model doctor.

Fits the nominal model, locates where it disagrees with the recording, names the missing
effects (added, refitted and accepted only on out-of-sample evidence), and writes
``DIR/diagnosis.json`` (contract in docs/contracts.md) and figures; prints the findings in words.
"""

from __future__ import annotations

from pathlib import Path


def run(args) -> int:
    from exo_opt.problems import load_problem
    from exo_opt.problems import RunOptions

    from exo_opt.errors import ProblemError

    problem = load_problem(args.problem, command="diagnose")
    data = tuple(Path(d) for d in args.data)
    if args.model and not getattr(problem, "accepts_model", False):
        raise ProblemError(f"{args.problem}: --model applies to rigid-body plants; this plant reads its own model")
    result = problem.run(RunOptions(data=data[0], data_files=data, seed=args.seed, progress=not args.no_progress,
                                    fit_samples=args.fit_samples, model=Path(args.model) if args.model else None))
    result.write(Path(args.out))
    print(result.summary())
    t = result.diagnosis.timings
    counts = ("setup_s", "ipopt_s", "solves", "models_set_up", "simulations")
    stages = ", ".join(f"{k} {v:.2f}" for k, v in t.items() if k not in counts)
    print(f"time per stage [s]: {stages}; {t['solves']} solves {t['ipopt_s']:.2f} s, "
          f"{t.get('simulations', 0)} exact simulations, "
          f"model set-up {t['setup_s']:.2f} s ({t.get('models_set_up', 0)} effect models built)")
    print(f"wrote {Path(args.out) / 'diagnosis.json'}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("diagnose", help="name the effects a model misses in a recording")
    p.add_argument("problem", help="diagnosis problem file (TOML, kind = \"diagnosis\")")
    p.add_argument("--data", required=True, action="append",
                   help="recording (CSV with a header row, SI units); repeat it for several experiments of one "
                        "system (common effect parameters) or a recording split over files (merged on time)")
    p.add_argument("--model", default=None, help="rigid-body plant: URDF to use instead of the problem file's")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seed", type=int, default=0, help="seed of the block bootstrap")
    p.add_argument("--fit-samples", type=int, default=None, help="rows in the fitting copy (decimation)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run, out_folder="out")
