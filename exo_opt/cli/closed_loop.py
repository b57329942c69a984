"""``exo-opt closed-loop PROBLEM.toml --out DIR`` — controllers in closed-loop simulation.

Problem kinds ``finger_control`` (finger- or exoskeleton-joint torque control with the coupled
finger–exoskeleton dynamics), ``hip_sea_control`` (hip SEA step responses and pendulum load),
``cable_tension`` (tension distribution along a trajectory) and ``hip_gait_assistance``
(gait-phase-synchronized hip assistance). Writes time-series CSV files, figures and, last,
DIR/result.json (``status``, the figures of merit, a ``units`` map, the files written); prints
the figures of merit next to the seed's.
"""

from __future__ import annotations

from exo_opt.problems.registry import available



def run(args) -> int:
    from exo_opt.errors import ProblemError
    from exo_opt.problems import load_problem
    from exo_opt.control.report import write_and_print
    from exo_opt.problems import RunOptions

    problem = load_problem(args.problem, command="closed-loop")
    if args.duration is not None and args.duration <= 0:
        raise ProblemError(f"--duration must be > 0 s, got {args.duration}")
    result = problem.run(RunOptions(progress=not args.no_progress, duration=args.duration))
    write_and_print(result, args.out)
    return 0


def register(sub) -> None:
    p = sub.add_parser("closed-loop", help="run a controller in closed-loop simulation and report tracking")
    p.add_argument("problem", help="problem file (kind " + ", ".join(available("closed-loop")) + ")")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--duration", type=float, help="simulated time [s] (default: the problem's)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run, out_folder="out")
