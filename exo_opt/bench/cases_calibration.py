"""Calibration benchmarks: one IPOPT solve of a problem file vs SciPy / the seed's method.

* ``calibration_finger_6p_50s`` — problems/finger_calibration.toml (6 finger parameters,
  50 random samples of the synthetic sweep, simultaneous closed-chain formulation) against
  ``scipy.optimize.least_squares`` with a 2-point finite-difference Jacobian on the same
  weighted residual (closures by the compiled closed-chain map). Target median ≤ 20 ms,
  ratio ≥ 10.
  Info also reports one solve of the rootfinder formulation (closure inside the cost).
* ``calibration_cable_arm_18p_300s`` — problems/cable_arm_calibration.toml on the
  development recording (18 unknowns, 300 samples): the compiled residual + exact Jacobian
  with Levenberg–Marquardt (:mod:`exo_opt.calibration.gauss_newton`; no constraints, so no
  NLP solver is needed) against ``scipy.optimize.least_squares`` trf and lm handed the same
  compiled residual and Jacobian, the faster one as baseline. Target ≤ 50 ms, ratio ≥ 2.
* ``calibration_cable_arm_ipopt_vs_fd`` — the problem's own IPOPT solve (compiled NLP,
  variable projection of the six l0) against SciPy with finite differences (information).
* ``calibration_cable_arm_seed_pinv`` — the seed's linearized pinv iteration (eq. 9-13)
  judged by accuracy (converged or not, validation RMS), not by time.
The solver is set up once (as in a Monte Carlo study); each timed call is a full solve.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from exo_opt.bench import BenchCase, Goal
from exo_opt.data import bundled, development_recording

PROBLEMS = bundled("problems")
#: the development recording of the cable arm (None when absent; the cases that need it are left out)
DEV_RECORDING = development_recording("cable_arm/arm_dev.csv")


def _problem(name: str, data: Path | None = None, **settings):
    """The problem file's calibration problem and the bench's fit rows; ``settings``
    override :class:`~exo_opt.calibration.SolverSettings` fields."""
    from exo_opt.problems import load_problem

    task = load_problem(PROBLEMS / f"{name}.toml")
    pb = task.problem(data)
    for k, v in settings.items():
        setattr(pb.settings, k, v)
    # samples the nominal model can evaluate (closure-based residuals need them; the
    # simultaneous formulation would not), drawn like the problem's own selection
    ok = np.all(np.isfinite(pb.predictions(pb.theta_nominal, pb.data)), axis=0)
    pool = np.flatnonzero(ok)
    n = pb.selection.n_selected(pb.data.n)
    rows = np.sort(np.random.default_rng(0).choice(pool, size=min(n, len(pool)), replace=False))
    pb.setup()
    return pb, rows


def _vs_scipy(name: str, data: Path | None = None):
    def setup():
        from exo_opt.calibration.baselines import scipy_least_squares

        pb, rows = _problem(name, data)
        sol = pb.solve(None, rows, identifiability=False)
        base = scipy_least_squares(pb, rows)
        info = {"iterations": sol.iterations, "status": sol.status,
                "max |θ_exo - θ_scipy|": f"{np.max(np.abs(sol.theta - base['theta'])):.2e}",
                "cost exo / scipy": f"{sol.cost:.6g} / {base['cost']:.6g}",
                "scipy function evaluations": base["iterations"],
                "eliminated by variable projection": ", ".join(sol.eliminated) or "none"}
        if sol.eliminated:  # the same solve without variable projection
            full, _ = _problem(name, data, separable=False)
            fs = full.solve(None, rows, identifiability=False)
            info["without variable projection"] = f"{fs.time_s * 1e3:.1f} ms, {fs.iterations} iterations"
        if getattr(pb.model, "formulation", None) == "simultaneous":
            info["same solve, rootfinder formulation"] = _rootfinder_time(name, data, rows)
        return (lambda: pb.solve(None, rows, identifiability=False)), (lambda: scipy_least_squares(pb, rows)), info

    return setup


def _rootfinder_time(name: str, data: Path | None, rows) -> str:
    """One solve with the closure inside the cost (casadi.rootfinder) for comparison."""
    from exo_opt.calibration.file import load
    from exo_opt.config import read_toml

    path = PROBLEMS / f"{name}.toml"
    table = read_toml(path)
    table["model"]["formulation"] = "rootfinder"
    pb = load(path, table).problem(data)
    sol = pb.solve(None, rows, identifiability=False)
    return f"{sol.time_s * 1e3:.0f} ms, {sol.iterations} iterations, cost {sol.cost:.6g}"


def _vs_seed(data: Path):
    def setup():
        from exo_opt.calibration.baselines import pinv_iteration

        pb, rows = _problem("cable_arm_calibration", data)
        sol = pb.solve(None, rows, identifiability=False)
        base = pinv_iteration(pb, rows)
        v_exo = pb.residual_rms(sol.theta, pb.validation_data, pb.validation_channels)
        v_seed = pb.residual_rms(base["theta"], pb.validation_data, pb.validation_channels)
        info = {"validation RMS exo_opt [mm]": " ".join(f"{v * 1e3:.2f}" for v in v_exo),
                "validation RMS seed pinv [mm]": " ".join(f"{v * 1e3:.2f}" for v in v_seed),
                "seed iterations / converged": f"{base['iterations']} / {base['success']}",
                "exo_opt validation RMS not worse": bool(np.all(np.asarray(v_exo) <= np.asarray(v_seed) * (1 + 1e-6))),
                "max_diff": f"{np.max(np.abs(sol.theta - base['theta'])):.1e} (θ, SI units)",
                "time ratio": "not judged: the seed iteration " + ("converges" if base["success"] else
                                                                   "does not converge") + " on this recording"}
        return (lambda: pb.solve(None, rows, identifiability=False)), None, info

    return setup


def _vs_exact_jacobian(name: str, data: Path | None, quick: bool):
    """Compiled residual/Jacobian + Levenberg–Marquardt against SciPy least_squares (trf and
    lm) handed the same compiled residual and exact Jacobian; the faster SciPy method is the
    baseline. The problem's IPOPT solve and (full runs) SciPy with finite differences are
    reported as information."""

    def setup():
        import time

        from exo_opt.calibration.baselines import scipy_least_squares
        from exo_opt.calibration.gauss_newton import levenberg_marquardt, residual_functions, scipy_exact_jacobian

        pb, rows = _problem(name, data)
        p = pb.params
        t0 = time.perf_counter()
        fns = residual_functions(pb, rows)
        t_build = time.perf_counter() - t0
        lm = levenberg_marquardt(fns)
        runs = {}
        for method in ("trf", "lm"):
            scipy_exact_jacobian(fns, method)  # warm-up
            runs[method] = scipy_exact_jacobian(fns, method)
        best = min(runs, key=lambda k: runs[k]["time_s"])
        sol = pb.solve(None, rows, identifiability=False)
        info = {"baseline (faster SciPy method)": best,
                "max_diff": f"{np.max(np.abs(lm.theta_free - runs[best]['theta_free'])):.1e} (θ, SI units)",
                "cost exo / scipy": f"{lm.cost:.9g} / {runs[best]['cost']:.9g}",
                "exo_opt r+J evaluations / residual-only evaluations / stop":
                    f"{lm.iterations} / {lm.residual_evaluations} / {lm.reason}",
                "scipy trf / lm (exact Jacobian), one run": " / ".join(
                    f"{runs[k]['time_s'] * 1e3:.1f} ms ({runs[k]['nfev']} r, {runs[k]['njev']} J)" for k in ("trf", "lm")),
                "max |θ_exo - θ_ipopt|": f"{np.max(np.abs(lm.theta_free - sol.theta[p.free])):.1e}",
                "problem's IPOPT solve (compiled NLP), one run": f"{sol.time_s * 1e3:.1f} ms, {sol.iterations} iterations",
                "residual/Jacobian compilation (once)": f"{t_build:.1f} s"}
        if not quick:
            fd = scipy_least_squares(pb, rows)
            info["scipy trf, 2-point finite differences, one run"] = f"{fd['time_s'] * 1e3:.0f} ms"
        method = best
        return (lambda: levenberg_marquardt(fns)), (lambda: scipy_exact_jacobian(fns, method)), info

    return setup


def cases(quick: bool) -> list[BenchCase]:
    reps = 3 if quick else 9
    out = [BenchCase("calibration_finger_6p_50s", "scipy least_squares, 2-point FD Jacobian, same residual",
                     _vs_scipy("finger_calibration"), repeats=reps, goal=Goal(max_s=20e-3, min_ratio=10))]
    data = DEV_RECORDING or bundled("recordings/cable_arm_bench.csv")  # the shipped recording without one
    if data.exists():
        out.append(BenchCase("calibration_cable_arm_18p_300s", "scipy least_squares (faster of trf / lm) with the "
                             "same compiled residual and exact Jacobian", _vs_exact_jacobian("cable_arm_calibration",
                                                                                              data, quick),
                             repeats=reps, goal=Goal(max_s=50e-3, min_ratio=2.0)))
        out.append(BenchCase("calibration_cable_arm_ipopt_vs_fd", "scipy least_squares, 2-point FD Jacobian, same "
                             "residual (information: the IPOPT solve)", _vs_scipy("cable_arm_calibration", data),
                             repeats=max(1, reps // 3)))
        out.append(BenchCase("calibration_cable_arm_seed_pinv", "seed linearized pinv iteration (eq. 9-13), "
                             "judged by accuracy", _vs_seed(data), repeats=1,
                             warmup=not quick,   # an accuracy case: the timed call is enough
                             goal=Goal(check=lambda i: i["exo_opt validation RMS not worse"],
                                       check_text="exo_opt validation RMS ≤ the seed's on every channel")))
    return out
