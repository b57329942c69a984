"""Design benchmarks.

- ``design_<problem>_solve``: one solve of each problem file's NLP (target ≤ 2 s each; no
  baseline: the number is the point).
- ``design_exofing_sensitivities``: the sensitivities of the ExoFing optimum to its five
  requirements from the KKT system, against central re-solves (two warm-started NLP solves
  per requirement) giving the same numbers.
- ``design_hip_sweep_1000``: 1000 hip requirement variants (torque scale × motor burst
  torque) through :class:`~exo_opt.design.sweep.RequirementSweep` on the shared executor
  (local processes; includes starting them and building each worker's solver) against a
  numpy grid search over K with the same model and constraints at 0.1 % K spacing.
"""

from __future__ import annotations


import numpy as np

from exo_opt.bench import BenchCase, Goal
from exo_opt.data import bundled



def _load(problem_file: str):
    from exo_opt.problems import load_problem

    return load_problem(bundled("problems") / problem_file)


def _solve_case(problem_file: str):
    def setup():
        nlp = _load(problem_file).build()
        sol = nlp.solve()
        return (lambda: nlp.solve()), None, {"status": sol.status, "ipopt_iterations": sol.iterations,
                                             "variables": len(nlp.variables)}
    return setup


def _sensitivity_case():
    nlp = _load("exofing_link_design.toml").build()
    sol = nlp.solve()
    kkt = nlp.sensitivities(sol)
    ref = nlp.sensitivities_by_resolve(sol)
    err = max(abs(kkt[n]["dx_dr"][v] - ref[n]["dx_dr"][v]) / max(abs(ref[n]["dx_dr"][v]), 1e-3)
              for n in ref if "dx_dr" in ref[n] for v in ref[n]["dx_dr"])
    info = {"requirements": len(kkt), "max relative difference of dx/dr (KKT vs re-solve)": f"{err:.1e}"}
    return (lambda: nlp.sensitivities(sol)), (lambda: nlp.sensitivities_by_resolve(sol)), info


def cases(quick: bool) -> list[BenchCase]:
    n_a, n_b = (10, 10) if quick else (25, 40)

    def setup_sweep():
        from exo_opt.design.sweep import ProblemFile, RequirementSweep, grid_search
        from exo_opt.executor import Executor

        factory = ProblemFile(str(bundled("problems/hip_spring_sizing.toml")))
        base = factory()
        ex = Executor(progress=False)
        sweep = RequirementSweep(factory, {"torque_scale": np.linspace(0.5, 1.5, n_a),
                                           "motor_peak_torque": np.linspace(0.35, 0.8, n_b)})
        reqs = sweep.variants()
        # grid with the resolution the NLP reaches on K (0.1 % spacing)
        K = np.geomspace(*base.k_bounds, int(np.log(base.k_bounds[1] / base.k_bounds[0]) / np.log(1.001)))
        info, box = {"variants": len(reqs), "executor": repr(ex), "grid points per variant": len(K)}, {}

        def run_sweep():             # the facts come from the timed calls
            box["out"] = out = sweep.run(ex, progress=False)
            info.update(out.counts())
            info["ipopt iterations per variant"] = round(float(np.mean([r["iterations"] for r in out.records])), 2)

        def run_grid():
            Kg, _ = grid_search(base, reqs, K)
            out = box["out"]
            ok = out.statuses() == "optimal"
            K_opt = out.values("K").ravel()
            agree = np.nanmax(np.abs(K_opt[ok] / Kg[ok] - 1)) if ok.any() else float("nan")
            info["max |K_nlp / K_grid - 1| (feasible)"] = f"{agree:.2e}"
            info["status disagreements with the grid"] = int(np.sum(ok != np.isfinite(Kg)))

        return run_sweep, run_grid, info

    return [
        BenchCase("design_finger_spring_solve", "-", _solve_case("finger_spring_sizing.toml"), repeats=5, goal=Goal(max_s=2.0)),
        BenchCase("design_hip_spring_solve", "-", _solve_case("hip_spring_sizing.toml"), repeats=5, goal=Goal(max_s=2.0)),
        BenchCase("design_finger_link_solve", "-", _solve_case("finger_link_design.toml"), repeats=3, goal=Goal(max_s=2.0)),
        BenchCase("design_exofing_link_solve", "-", _solve_case("exofing_link_design.toml"), repeats=3, goal=Goal(max_s=2.0)),
        BenchCase("design_exofing_sensitivities", "central re-solves, 2 warm-started NLP solves per requirement",
                  _sensitivity_case, repeats=1, target="sensitivities without re-solving",
                  warmup=False),   # set-up has computed both once already
        BenchCase("design_hip_sweep_1000", "numpy grid search over K, same model and constraints, 0.1 % K spacing",
                  setup_sweep, repeats=1, target="1000 variants faster than the grid search, shared executor"
                  + (f" — not judged in quick mode ({n_a * n_b} variants: the worker start-up does not amortize)"
                     if quick else ""),
                  goal=None if quick else Goal(min_ratio=1.0), warmup=not quick),   # quick: each side runs once
    ]
