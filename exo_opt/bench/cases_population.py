"""Population-design benchmarks (exo_opt.design.population).

- ``population_verify_1000``: the verification sweep of the robust ExoFing design on 1000
  fresh wearers (40 with ``--quick``) through the shared executor on 2 local worker
  processes, against the same sweep on 1 worker (in-process), same wearers and starts; the
  ratio is the speed-up from the second worker (process start-up and each worker's block
  build included).
- ``population_robust_solve_200``: build and solve the chance-constrained robust NLP over
  200 random wearers (10 with ``--quick``, timed once), per-wearer blocks mapped over the wearers;
  target ≤ 5 min. No baseline: the number is the point.
"""

from __future__ import annotations

from exo_opt.bench import BenchCase, Goal
from exo_opt.data import bundled


def _problem():
    from exo_opt.problems import load_problem

    return load_problem(bundled("problems/exofing_population_design.toml"))


def verify_setup(n: int):
    from exo_opt.design.population import VerifyTask
    from exo_opt.executor import Executor

    def setup():
        pr = _problem()
        scen = pr.population.corners()
        starts = [pr.wearer_start(w) for w in scen.wearers()]
        sol = pr.solve_robust(scen, starts, "worst_case")
        fresh = pr.population.sample(n, seed=[0, 1])
        items = [(tuple(sol.design.items()), w, sol.x[-1]) for w in fresh.wearers()]
        fn = VerifyTask(pr.source)
        two, one = Executor(workers=2, progress=False), Executor(workers=1, progress=False)
        info = {"wearers": n, "exo_opt": repr(two), "baseline": repr(one)}

        def run_two():
            recs = two.map(fn, items)
            info["served_fraction"] = sum(r["served"] for r in recs) / n
            return recs

        return run_two, (lambda: one.map(fn, items)), info
    return setup


def solve_setup(n: int):
    def setup():
        pr = _problem()
        scen = pr.population.sample(n, seed=[0, 0])
        starts = [pr.wearer_start(w) for w in scen.wearers()]
        info = {"scenarios": n}

        def run():
            pr._block = None  # the block build is part of the time measured
            sol = pr.solve_robust(scen, starts, "chance")
            info.update({"status": sol.status, "ipopt_iterations": sol.iterations, "solve_s": round(sol.time_s, 2),
                         "build_s": round(sol.build_s, 2), "peak_motor_torque_N_m": round(sol.objective, 4)})
            return sol

        return run, None, info
    return setup


def cases(quick: bool) -> list[BenchCase]:
    nv, ns = (40, 10) if quick else (1000, 200)
    nj = " — not judged in quick mode ({} {})"
    return [
        BenchCase(f"population_verify_{1000 if not quick else nv}", "the same sweep on 1 worker (in-process)",
                  verify_setup(nv), repeats=1,
                  target="scales with workers: 2 workers ≥ 1.3× faster than 1"
                         + (nj.format(nv, "wearers: start-up does not amortize") if quick else ""),
                  goal=None if quick else Goal(min_ratio=1.3)),
        BenchCase(f"population_robust_solve_{200 if not quick else ns}", "-", solve_setup(ns), repeats=1,
                  target="≤ 5 min for 200 scenarios" + (nj.format(ns, "scenarios") if quick else ""),
                  goal=None if quick else Goal(max_s=300.0), warmup=not quick),
    ]
