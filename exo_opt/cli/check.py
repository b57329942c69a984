"""``exo-opt check URDF`` — load a model and report its structure and loop closure."""

from __future__ import annotations

import numpy as np

from exo_opt.config import format_quantity, format_range


def run(args) -> int:
    import contextlib
    import sys

    from exo_opt.errors import ExoOptError
    from exo_opt.io import write_json

    if args.samples < 1:
        raise ExoOptError(f"--samples {args.samples}: expected a positive integer (configurations to close)")
    if args.json == "-":  # the JSON report goes to standard output, the text to stderr
        with contextlib.redirect_stdout(sys.stderr):
            report = _run(args)
    else:
        report = _run(args)
    if args.json:
        write_json(args.json, report, allow_stdout=True)
    return 0


def _run(args) -> dict:
    from exo_opt.model.closure import ClosureSolver, assemble_reference
    from exo_opt.model.kinematics import ClosedChain
    from exo_opt.model.system import System
    from exo_opt.errors import ClosureDidNotConverge, SingularConfiguration

    system = System.from_urdf(args.urdf)
    s = system.summary()
    ref = assemble_reference(system)
    print(f"model {s['name']} ({s['file']})")
    print(f"  tree coordinates {s['tree_coordinates']}, loops {len(s['loops'])} "
          f"({s['constraint_rows']} constraint rows), DOF {s['dof']}")
    for lp in s["loops"]:
        print(f"  loop {lp['name']}: {lp['type']} {lp['link1']} -> {lp['link2']}, {lp['rows']} rows")
    for role in ("actuated", "sensed", "redundant", "independent", "limb", "passive"):
        print(f"  {role:<11} {' '.join(s[role]) or '-'}")
    if s["parameters"]:
        print(f"  parameters ({len(s['parameters'])}):")
        for p in s["parameters"]:
            print(f"    {p['name']:<8} {format_quantity(p['nominal'], p['unit'], signed=True)} in "
                  f"{format_range(p['lower'], p['upper'], p['unit'])} σ {format_quantity(p['std'], p['unit'], 3)}"
                  f" ({p['side']}) -> {', '.join(p['targets'])}")
    for sp in s["springs"]:
        u = system.coordinate_unit(sp["joint"])
        print(f"  spring on {sp['joint']}: {format_quantity(sp['stiffness'], 'N m/rad' if u == 'rad' else 'N/m')}"
              f" (rest {format_quantity(sp['rest'], u)})")
    report = {"model": s, "reference_residual": ref.residual}
    print(f"  closure at the nominal configuration: residual {ref.residual:.2e} (m; rad for angular rows) "
          f"({ref.iterations} iterations, condition {ref.condition_number:.3g})")
    if system.loops:
        solver = ClosureSolver(system)
        chain = ClosedChain(system)
        rng = np.random.default_rng(args.seed)
        i_ind = solver.i_ind
        lo, hi = system.lower[i_ind], system.upper[i_ind]
        closed, worst, n_lim = 0, 0.0, 0
        q0 = ref.q[i_ind]
        for _ in range(args.samples):
            qi = q0 + args.spread * (rng.uniform(lo, hi) - q0)
            try:
                st = chain.evaluate(qi, guess=ref.q)
            except (ClosureDidNotConverge, SingularConfiguration):
                continue
            closed += 1
            worst = max(worst, float(np.max(np.abs(system.loop_residual(st.q)))))
            n_lim += not system.limit_violations(st.q)
        print(f"  sample of {args.samples} configurations: {closed} closed "
              f"(max loop residual {worst:.2e}; m, rad for angular rows), {n_lim} within all joint limits")
        report["sample"] = {"n": args.samples, "closed": closed, "max_residual": worst, "within_limits": n_lim}
    return report


def register(sub) -> None:
    p = sub.add_parser("check", help="load a model, print its structure and check loop closure")
    p.add_argument("urdf", help="URDF file (with <loop_joint>/<exo_opt> extensions)")
    p.add_argument("--samples", type=int, default=200, help="random configurations to close")
    p.add_argument("--spread", type=float, default=0.5,
                   help="fraction of the independent joints' ranges sampled around the nominal")
    p.add_argument("--seed", type=int, default=0, help="seed of the random configurations sampled for the closure check")
    p.add_argument("--json", help="write the report as JSON to this file (- for standard output)")
    p.set_defaults(func=run, out_files=("json",), stdout_files=("json",))
