"""``exo-opt sweep URDF --out DIR`` — range-of-motion sweep with CSV, figures and summary."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from exo_opt.errors import ExoOptError
from exo_opt.cli._common import parse_assignments, parse_value


def parse_axis(text: str):
    from exo_opt.model.workspace import SweepAxis

    parts = text.split(":")
    if len(parts) != 4:
        raise ExoOptError(f"--axis '{text}' is not NAME:LOWER:UPPER:N (SI units or e.g. 20deg)")
    name, lo, hi, n = parts
    try:
        n_int = int(n)
    except ValueError:
        raise ExoOptError(f"--axis '{text}': N must be an integer") from None
    if n_int < 1:
        raise ExoOptError(f"--axis '{text}': N must be >= 1")
    return SweepAxis(name, parse_value(lo, "--axis"), parse_value(hi, "--axis"), n_int)


def run_sweep(system, axes, fixed, n, out: Path, html: bool, progress: bool = True):
    from exo_opt.io import write_json
    from exo_opt.model.plots import sweep_figures
    from exo_opt.model.workspace import SweepSpec, sweep

    spec = SweepSpec(axes, fixed) if axes else SweepSpec.full_range(system, n=n, fixed=fixed)
    for a in spec.axes:
        i = system.index(a.name, where="--axis")
        if a.lower < system.lower[i] - 1e-12 or a.upper > system.upper[i] + 1e-12:
            raise system.outside_limits([(a.name, a.lower if a.lower < system.lower[i] else a.upper,
                                          float(system.lower[i]), float(system.upper[i]))])
    res = sweep(system, spec, progress=progress)
    out.mkdir(parents=True, exist_ok=True)
    res.write_csv(out / "sweep.csv")
    summary = res.summary()
    summary["axes"] = [{"name": a.name, "lower": a.lower, "upper": a.upper, "n": a.n} for a in spec.axes]
    closed = {}
    for name in res.outputs:
        col = res.column(name)[res.closed]
        closed[name] = [float(np.min(col)), float(np.max(col))] if col.size else [None, None]
    summary["range_closed"] = closed  # over every closed point, limits or not [rad / m]
    limited: dict[str, int] = {}
    for k in np.flatnonzero(res.closed & ~res.in_limits):
        for n, *_ in system.limit_violations(res.Q[k]):
            limited[n] = limited.get(n, 0) + 1
    summary["outside_limits"] = dict(sorted(limited.items(), key=lambda kv: -kv[1]))  # joint: closed points
    summary["units"] = {**{f"range_of_motion_rad.{n}": system.coordinate_unit(n) for n in res.outputs},
                        **{f"range_closed.{n}": system.coordinate_unit(n) for n in res.outputs},
                        **{f"axes.{a.name}": system.coordinate_unit(a.name) for a in spec.axes}}
    files = sweep_figures(res, system, out)
    if len(spec.axes) == 1:  # the heat maps need two axes; one axis: the same figures as curves
        from exo_opt.model.sweep_lines import sweep_line_figures

        files += sweep_line_figures(res, system, out)
    if html:
        from exo_opt.model.viewer import write_html

        Q = res.Q[res.valid]
        if len(Q) > 150:
            Q = Q[np.linspace(0, len(Q) - 1, 150).astype(int)]
        write_html(system, out / "sweep.html", Q=Q)
        files.append(out / "sweep.html")
    summary["files"] = [str(f) for f in [out / "sweep.csv", *files]]
    write_json(out / "summary.json", summary)
    return res, summary


def print_summary(summary: dict) -> None:
    """The sweep in words: per limb output its range of motion over the valid points (closed
    and within every joint limit); where that range is empty or a single value, why — the
    output moves over the closed points but other joints leave their limits, or it does not
    move with the swept coordinates at all."""
    from exo_opt.config import format_quantity

    units = summary.get("units", {})
    swept = ", ".join(a["name"] for a in summary.get("axes", []))
    print(f"{summary['system']}: {summary['points']} grid points, {summary['closed']} closed, "
          f"{summary['valid']} within joint limits")
    limited = summary.get("outside_limits", {})
    if limited:
        print(f"  outside joint limits at {summary['closed'] - summary['valid']} closed point(s): "
              + ", ".join(f"{n} ({c} points)" for n, c in limited.items()))
    for k, (lo, hi) in summary["range_of_motion_rad"].items():
        u = units.get(f"range_of_motion_rad.{k}", "rad")
        q = lambda v: format_quantity(v, u, decimals=1)  # noqa: E731
        clo, chi = summary.get("range_closed", {}).get(k, [None, None])
        if summary["valid"] >= 2 and hi - lo > 1e-9:
            print(f"  {k:<6} range of motion {q(lo)} .. {q(hi)}")
        elif clo is not None and chi - clo > 1e-9:
            print(f"  {k:<6} moves {q(clo)} .. {q(chi)} over the closed points, but within every joint limit at "
                  f"{summary['valid']} point(s) only: no range of motion (--fixed or a second --axis moves the "
                  f"other coordinates)")
        elif clo is not None:
            print(f"  {k:<6} constant ({q(clo)}): it does not move with the swept coordinate(s) {swept}")
        else:
            print(f"  {k:<6} no closed configuration on the grid")
    for f in summary["files"]:
        print(f"  wrote {f}")


def run(args) -> int:
    from exo_opt.model.system import System

    system = System.from_urdf(args.urdf)
    axes = [parse_axis(a) for a in args.axis or []]
    fixed = parse_assignments(args.fixed, "--fixed")
    _, summary = run_sweep(system, axes, fixed, args.n, Path(args.out), args.html, not args.no_progress)
    print_summary(summary)
    return 0


def register(sub) -> None:
    p = sub.add_parser("sweep", help="range-of-motion sweep: limb angles and Jacobians over the exo joints")
    p.add_argument("urdf", help="model file (URDF; loops as <loop_joint>, roles and parameters in <exo_opt>)")
    p.add_argument("--axis", action="append", metavar="NAME:LO:HI:N",
                   help="swept independent coordinate (repeatable; default: actuated joints over their limits)")
    p.add_argument("--n", type=int, default=41, help="points per axis for the default sweep")
    p.add_argument("--fixed", nargs="*", metavar="NAME=VALUE", help="values of non-swept independent coordinates")
    p.add_argument("--html", action="store_true", help="also write an animated Meshcat scene")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run, out_folder="out")
