"""Closure benchmarks on the index-finger module (targets: ≤ 50 µs per configuration
through the Python API; ≥ 10⁴ configurations in ≤ 0.5 s batched)."""

from __future__ import annotations

import warnings

import numpy as np
from scipy.optimize import fsolve

from exo_opt.bench import BenchCase, Goal
from exo_opt.data import bundled

FINGER = bundled("urdf/index_finger_exo.urdf")


def _trajectory(system, n: int) -> np.ndarray:
    """Independent coordinates along a smooth sinusoidal sweep (a 500 Hz control stream)."""
    t = np.arange(n) / 500.0
    qi = np.zeros((n, 3))
    qi[:, 0] = 0.15 + 0.12 * np.sin(2 * np.pi * 0.5 * t)
    qi[:, 1] = 0.45 + 0.35 * np.sin(2 * np.pi * 0.35 * t + 0.4)
    qi[:, 2] = 0.10 * np.sin(2 * np.pi * 0.25 * t)
    return qi


def _fsolve_baseline(system, solver, outputs):
    """scipy fsolve on the same Pinocchio residuals (analytic Jacobian), then the IFT Jacobian."""
    i_dep, i_ind = solver.i_dep, solver.i_ind
    rows = system.indices(outputs)
    cols = np.arange(2)

    def close(qi, guess):
        q = guess.copy()
        q[i_ind] = qi

        def f(x):
            q[i_dep] = x
            return system.loop_residual(q)

        def fp(x):
            q[i_dep] = x
            return system.loop_residual_and_jacobian(q)[1][:, i_dep]

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # unreachable grid points
            q[i_dep] = fsolve(f, guess[i_dep], fprime=fp, xtol=1e-13)
        _, Jc = system.loop_residual_and_jacobian(q)
        T = -np.linalg.solve(Jc[:, i_dep], Jc[:, i_ind])
        full = np.zeros((system.nq, len(i_ind)))
        full[i_ind, np.arange(len(i_ind))] = 1
        full[i_dep] = T
        return q, full[np.ix_(rows, cols)]

    return close


def cases(quick: bool) -> list[BenchCase]:
    n_single = 200 if quick else 1000
    n_grid = 20 if quick else 100

    def setup_single():
        from exo_opt.model.closure import ClosureSolver
        from exo_opt.model.kinematics import ClosedChain
        from exo_opt.model.system import System

        system = System.from_urdf(FINGER)
        chain = ClosedChain(system, outputs=["mcp", "pip", "dip"])
        solver = ClosureSolver(system)
        traj = _trajectory(system, n_single)
        base = _fsolve_baseline(system, solver, ["mcp", "pip", "dip"])
        q0 = solver.solve(traj[0]).q

        def run_exo():
            chain.reset(q0)
            for qi in traj:
                chain.evaluate(qi)

        def run_base():
            g = q0
            for qi in traj:
                g, _ = base(qi, g)

        # accuracy: both against each other on the whole trajectory
        chain.reset(q0)
        g, worst, worst_J = q0, 0.0, 0.0
        for qi in traj:
            st = chain.evaluate(qi)
            g, Jb = base(qi, g)
            worst = max(worst, float(np.max(np.abs(st.q - g))))
            worst_J = max(worst_J, float(np.max(np.abs(st.J - Jb))))
        import time
        t0 = time.perf_counter()
        g = q0
        for qi in traj[:100]:
            r = solver.solve(qi, g)
            solver.tangent_map(r.q)
            g = r.q
        t_lm = (time.perf_counter() - t0) / 100
        info = {"configurations": n_single, "max |q - q_fsolve|": f"{worst:.1e}",
                "max |J - J_fsolve|": f"{worst_J:.1e}",
                "pinocchio LM solver + IFT per configuration": f"{t_lm * 1e6:.0f} µs",
                "fallbacks": chain.fallbacks}
        return run_exo, run_base, info

    def setup_batch():
        from exo_opt.model.system import System
        from exo_opt.model.workspace import SweepAxis, SweepSpec, sweep
        from exo_opt.model.kinematics import ClosedChain
        from exo_opt.model.closure import ClosureSolver

        system = System.from_urdf(FINGER)
        spec = SweepSpec([SweepAxis("exo_mcp", -0.05, 0.45, n_grid), SweepAxis("exo_pip", -0.3, 1.2, n_grid)])
        chain = ClosedChain(system, outputs=["mcp", "pip", "dip"])
        solver = ClosureSolver(system)
        base = _fsolve_baseline(system, solver, ["mcp", "pip", "dip"])
        res = sweep(system, spec, chain=chain)
        grid_q = np.tile(system.q_reference[solver.i_ind], (len(res.grid), 1))
        grid_q[:, :2] = res.grid

        def run_exo():
            sweep(system, spec, chain=chain)

        def run_base():
            # same serpentine continuation order as the sweep
            g = system.q_reference.copy()
            for r in range(n_grid):
                cols = range(n_grid) if r % 2 == 0 else range(n_grid - 1, -1, -1)
                for c in cols:
                    g, _ = base(grid_q[r * n_grid + c], g)

        info = {"configurations": n_grid * n_grid, "closed": int(res.closed.sum()),
                "per configuration (exo_opt)": "see exo_opt_s / configurations"}
        return run_exo, run_base, info

    return [
        BenchCase("closure_jacobian_single", "scipy.optimize.fsolve (Pinocchio residual + Jacobian) + numpy IFT",
                  setup_single, repeats=3, unit_scale=n_single, goal=Goal(max_s=50e-6)),
        BenchCase("closure_jacobian_batch_10k", "scipy.optimize.fsolve over the same grid",
                  setup_batch, repeats=3, target="10⁴ configurations ≤ 0.5 s" + (
                      f" (quick: {n_grid * n_grid} configurations at the same rate, ≤ {0.5 * n_grid ** 2 / 1e4:.2f} s)"
                      if quick else ""),
                  goal=Goal(max_s=0.5 * n_grid * n_grid / 10_000)),
    ]
