"""``exo-opt design PROBLEM.toml --out DIR [--require NAME=VALUE ...]`` — solve a design problem;
``--sweep NAME=LO:HI:N [--sweep ...] [--dask ADDR | --workers N]`` — a requirement sweep.

Single solve: writes ``DIR/result.json`` (status, parameters in SI, active constraints,
sensitivities, conflicts when infeasible) and figures. Exit code 0 when the design is
optimal; 3 with a one-line message naming the conflicting constraints when the requirements
are infeasible (the result file is still written, complete).

Sweep: the full factorial of the swept requirements (``N`` values from ``LO`` to ``HI`` each,
SI units or e.g. ``20deg``; ``--require`` values held fixed) solved on the shared executor
(:mod:`exo_opt.design.sweep`); writes ``DIR/sweep.csv`` (per variant: requirement values,
status, objective, reported parameters, active constraints, conflicts, IPOPT iterations,
time), ``DIR/sweep.png`` (optimum vs requirement, infeasible region marked) and
``DIR/result.json`` (summary). Exit 0 when at least one variant is optimal, else 3.
"""

from __future__ import annotations

from exo_opt.problems.registry import available

from pathlib import Path

from exo_opt.errors import DesignInfeasible, ExoOptError



def parse_sweep(text: str):
    """``NAME=LO:HI:N`` -> SweepAxis (values in SI units, or e.g. ``20deg``)."""
    from exo_opt.model.workspace import SweepAxis
    from exo_opt.cli._common import parse_value

    form = "NAME=LO:HI:N (SI units or e.g. 20deg, N an integer >= 1)"
    if "=" not in text:
        raise ExoOptError(f"--sweep '{text}' is not {form}")
    name, rng = (s.strip() for s in text.split("=", 1))
    parts = rng.split(":")
    if not name or len(parts) != 3:
        raise ExoOptError(f"--sweep '{text}' is not {form}")
    try:
        n = int(parts[2])
    except ValueError:
        raise ExoOptError(f"--sweep '{text}': N = '{parts[2]}' is not an integer") from None
    if n < 1:
        raise ExoOptError(f"--sweep '{text}': N must be >= 1")
    lo, hi = parse_value(parts[0], f"--sweep {name} LO"), parse_value(parts[1], f"--sweep {name} HI")
    return SweepAxis(name, lo, hi, n)


def run_sweep(args, problem, fixed: dict) -> int:
    from exo_opt.design.sweep import ProblemFile, RequirementSweep
    from exo_opt.executor import Executor

    axes = [parse_sweep(s) for s in args.sweep]
    nlp = problem.nlp or problem.build()
    factory = ProblemFile(str(Path(args.problem).resolve()))
    sweep = RequirementSweep(factory, axes, fixed, chunk=args.chunk, nlp=nlp)
    if args.print:
        print(sweep)
        if args.out is None:
            return 0
    executor = Executor(workers=args.workers, dask=args.dask, progress=not args.no_progress)
    result = sweep.run(executor)
    out = Path(args.out)
    result.write(out)
    print(result.summary())
    print(f"  wrote {out / 'sweep.csv'}, {out / 'result.json'} and {len(result.figures)} figure(s)")
    if result.status == "infeasible":
        raise DesignInfeasible(f"no variant of the sweep is feasible ({result.counts()})")
    return 0


def run_population(args, problem, req: dict) -> int:
    """Robust design over a population, verified on fresh wearers on the shared executor."""
    from exo_opt.executor import Executor, check_dask

    if req:
        raise ExoOptError("--require is not supported for population designs; edit [requirements] in the problem file")
    if args.sweep:
        raise ExoOptError("--sweep is not supported for population designs")
    if args.population is not None and args.population < 1:
        raise ExoOptError(f"--population must be >= 1 wearer; got {args.population}")
    if args.verify is not None and args.verify < 1:
        raise ExoOptError(f"--verify must be >= 1 wearer; got {args.verify}")
    if args.print:
        print(problem.block())
        if args.out is None:
            return 0
    out = Path(args.out)
    if (out / "result.json").exists():
        raise ExoOptError(f"{out / 'result.json'} exists; choose a new --out directory")
    if args.dask:
        check_dask(args.dask)
    executor = Executor(workers=args.workers, dask=args.dask, progress=not args.no_progress)
    res = problem.run_population(args.population, args.seed, executor, verify=args.verify)
    res.write(out)
    print(res.summary())
    figures = res.written if hasattr(res, "written") else res.figures
    print(f"  wrote {out / 'result.json'} and {len(figures)} figure(s)")
    if res.status != "optimal":
        raise DesignInfeasible(f"robust design {res.status} ({res.robust.ipopt_status})")
    return 0


def run(args) -> int:
    from exo_opt.problems import load_problem
    from exo_opt.problems import RunOptions
    from exo_opt.cli._common import parse_assignments

    problem = load_problem(args.problem, command="design")
    if args.out is None and not args.print:
        raise ExoOptError("--out DIR is required (or --print to show the problem without solving it)")
    req = parse_assignments(args.require, "--require")
    if hasattr(problem, "run_population"):
        return run_population(args, problem, req)
    if args.population is not None or args.verify is not None:
        raise ExoOptError("--population / --verify apply to population problems "
                          "(kinds exofing_population_design, finger_population_spring_sizing)")
    if args.sweep:
        return run_sweep(args, problem, req)
    if args.dask or args.workers:
        raise ExoOptError("--dask / --workers apply to sweeps and population designs only (add --sweep NAME=LO:HI:N)")
    if args.print:
        print(problem)
        if args.out is None:
            return 0
    res = problem.run(RunOptions(progress=not args.no_progress, requirements=req))
    out = Path(args.out)
    res.write(out)
    print(res.summary())
    print(f"  wrote {out / 'result.json'} and {len(res.figures)} figure(s)")
    if res.status == "infeasible":
        raise DesignInfeasible(res.conflict_text())
    if res.status != "optimal":
        raise DesignInfeasible(f"IPOPT did not converge ({res.solution.ipopt_status})")
    return 0


def register(sub) -> None:
    p = sub.add_parser("design", help="design sizing NLPs: springs (finger, hip) and link lengths; requirement sweeps")
    p.add_argument("problem", help="problem file (kind: " + ", ".join(available("design")) + ")")
    p.add_argument("--out", help="output directory (required unless --print)")
    p.add_argument("--require", nargs="*", metavar="NAME=VALUE",
                   help="override requirement values (SI, or e.g. 20deg); see --print for the names")
    p.add_argument("--sweep", action="append", metavar="NAME=LO:HI:N",
                   help="sweep a requirement over N values from LO to HI (repeatable: full factorial)")
    p.add_argument("--dask", metavar="ADDR", help="Dask scheduler address for the sweep")
    p.add_argument("--workers", type=int, default=None, help="local worker processes for the sweep (default: one per core)")
    p.add_argument("--chunk", type=int, default=None, help="variants per sweep task (default: 4 tasks per worker)")
    p.add_argument("--population", type=int, default=None, metavar="N",
                   help="population designs: scenario wearers (default: the count the fraction and confidence need)")
    p.add_argument("--seed", type=int, default=0, help="population designs: random seed of the wearers")
    p.add_argument("--verify", type=int, default=None, metavar="N",
                   help="population designs: fresh wearers in the verification sweep (default: the problem's, 1000)")
    p.add_argument("--print", action="store_true",
                   help="print the NLP (variables, constraints, requirements); without --out only that, nothing solved")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run, out_folder="out")
