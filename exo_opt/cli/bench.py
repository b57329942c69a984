"""``exo-opt bench [--json FILE] [--only NAME...] [--quick]``."""

from __future__ import annotations

import fnmatch

from exo_opt.bench import fmt_time as _fmt
from exo_opt.errors import ExoOptError


def summary(results: list[dict]) -> str:
    """One line: which cases fall short of their targets and by what."""
    short = [r for r in results if r.get("met") is False]
    judged = [r for r in results if r.get("met") is not None]
    if not short:
        return f"all {len(judged)} targets met" if judged else "no targets judged"
    return (f"{len(short)} of {len(judged)} targets missed: "
            + "; ".join(f"{r['name']} ({', '.join(r['short_by'])})" for r in short))


def run(args) -> int:
    import time

    from exo_opt.output import progress_bar

    from exo_opt.bench import OPTIONS, discover, machine_load, run_case
    from exo_opt.io import write_json

    OPTIONS["progress"] = not args.no_progress

    machine = machine_load()
    t_start = time.perf_counter()
    cases = discover(quick=args.quick)
    if args.only:
        names = [c.name for c in cases]
        sel = [c for c in cases if any(fnmatch.fnmatch(c.name, pat) for pat in args.only)]
        if not sel:
            raise ExoOptError(f"no bench case matches {' '.join(args.only)}; valid: {', '.join(names)}")
        cases = sel
    results = []
    for case in progress_bar(cases, desc="bench", unit="case", enabled=not args.no_progress):
        results.append(run_case(case))
    machine["wall_time_s"] = round(time.perf_counter() - t_start, 1)
    machine["quick"] = bool(args.quick)
    w = max(len(r["name"]) for r in results)
    la = machine["load_average"]
    print(f"machine: {machine['cores']} cores, load average {' '.join(map(str, la)) if la else '-'} "
          f"(1/5/15 min) at start")
    print(f"{'case':<{w}}  {'exo_opt':>10}  {'baseline':>10}  {'ratio':>7}  {'met':>4}  baseline / target")
    for r in results:
        ratio = f"{r['ratio']:.2f}x" if r["ratio"] else "-"
        met = {True: "yes", False: "NO", None: "-"}[r["met"]]
        print(f"{r['name']:<{w}}  {_fmt(r['exo_opt_s']):>10}  {_fmt(r['baseline_s']):>10}  {ratio:>7}  {met:>4}  "
              f"{r['baseline']}" + (f" / target {r['target']}" if r["target"] else ""))
        if r["max_diff"] is not None:
            print(f"{'':<{w}}    max difference to the baseline's solution: {r['max_diff']}")
        if r["load_average_at_start"]:
            print(f"{'':<{w}}    load average at start: {r['load_average_at_start'][0]}; case wall time "
                  f"{r['wall_s']:.1f} s (set-up and every timed run)")
        for k, v in r["info"].items():
            print(f"{'':<{w}}    {k}: {v}")
    line = summary(results)
    print(f"summary: {line}  (bench wall time {machine['wall_time_s']} s)")
    if args.json:
        write_json(args.json, {"machine": machine, "summary": line, "cases": results})
    return 0


def register(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks against baselines measured in the same run")
    p.add_argument("--json", help="write the results to this JSON file")
    p.add_argument("--only", nargs="+", metavar="NAME", help="case names or glob patterns")
    p.add_argument("--quick", action="store_true", help="every case at reduced repetitions / sizes (≤ 2 min)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run, out_files=("json",))
