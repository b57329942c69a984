"""Allocation, controller and torque-map benchmarks (targets: finger control step
≤ 20 µs in Python and ≤ 3 µs as generated C; cable tension QP ≥ 1.5× faster than the fastest
competitor from Python and ≤ 2 µs per QP in C, and the generated tension controller step
≤ 2 µs; a 101×101 finger torque map ≤ 2 s).

Baselines, measured in the same run: for the tension QP every installed dense/sparse QP
solver a user would pick (:mod:`exo_opt.bench.competitors`: DAQP, proxsuite, quadprog,
OSQP in the direct form, SciPy SLSQP), warm-started, the fastest one timed against
exo_opt and all of them reported with their distance to exo_opt's solution; for the
finger step ``scipy.optimize.fsolve`` on the Pinocchio loop residual +
implicit-function-theorem Jacobian, DAQP for the allocation QP, numpy for the SEA and
backlash relations; Pinocchio RNEA statics for the reaction forces of the torque map.
C timings are loops inside C (one ctypes call runs the whole recorded sequence); the time
per step is the total divided by the steps.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from exo_opt.bench import BenchCase, Goal
from exo_opt.bench.cases_closure import _fsolve_baseline
from exo_opt.data import bundled

PROBLEMS = bundled("problems")


def _finger_problem():
    from exo_opt.problems import load_problem

    return load_problem(PROBLEMS / "finger_control.toml", allowed=["finger_control"])


def _finger_setup(n_steps: int):
    """Finger controller program (no PID: the baseline does the same work) and recorded
    measurements of a closed-loop run."""
    prob = _finger_problem()
    plant = prob.plant()
    prog = prob.program(plant, gains={"loop_gain": 0.0})
    res, _, _ = prob.simulate(duration=n_steps * prob.spec.dt, variant={"gains": {"loop_gain": 0.0}})
    return prob, plant, prog, res.inputs


class _FingerBaseline:
    """closure (fsolve) + Jacobian (IFT) + allocation (DAQP) + SBL⁻¹ (numpy), one step."""

    def __init__(self, prob, prog):
        import daqp

        from exo_opt.allocation.finger import sea_bounds

        self.daqp = daqp
        from exo_opt.model.closure import ClosureSolver

        spec = prob.controller_spec()
        sysm = spec.system
        self.sysm = sysm
        self.alloc = spec.allocation()
        self.P = self.alloc.params.unpack(self.alloc.par)
        self.sea_bounds = sea_bounds
        self.solver = ClosureSolver(sysm)
        self.close = _fsolve_baseline(sysm, self.solver, self.alloc.joints)
        self.n_ind = len(self.solver.independent)
        self.n = self.alloc.n
        self.i_act = sysm.indices(self.alloc.actuated)
        self.H = np.eye(self.n)
        self.dt = spec.dt
        self.reset()

    def reset(self):
        self.q = self.sysm.q_reference.copy()
        self.qtd_prev = None
        self.x0 = np.zeros(self.n)

    def step(self, u):
        n, P = self.n, self.P
        td, qi = u[:n], u[n:n + self.n_ind]
        self.q, J = self.close(qi, self.q)
        qa = self.q[self.i_act]
        lo, hi = self.sea_bounds(qa, P)
        # allocation min ½‖x − τ_d‖² s.t. lo ≤ Jᵀx ≤ hi by DAQP (fastest dense QP, warm-started)
        x = self.daqp.solve(self.H, -td, np.ascontiguousarray(J.T), hi, lo, primal_start=self.x0)[0]
        self.x0 = x
        tau_s = np.clip(J.T @ x, lo, hi)
        qtd = tau_s / P["ks"] + qa - P["q0"]
        rate = np.zeros(n) if self.qtd_prev is None else (qtd - self.qtd_prev) / self.dt
        self.qtd_prev = qtd
        g = 0.5 * (1 + np.tanh(0.5 * P["rho"] * rate))
        phi = qtd / P["alpha"] + P["c_r"] * g + P["c_l"] * (1 - g)
        return phi, tau_s


def _cable_setup(n_steps: int):
    from exo_opt.problems import load_problem

    prob = load_problem(PROBLEMS / "cable_tension.toml", allowed=["cable_tension"])
    _, U = prob.inputs(int(n_steps / 0.45) + 1)
    return prob, U[:n_steps]          # the producible part of the trajectory


def _cable_sequence(n_steps: int):
    """The tension problem's distribution and its recorded sequence: U rows (A column-major,
    τ), A per sample (n_j × n_c) [m], τ per sample [N·m]."""
    prob, U = _cable_setup(n_steps)
    dist = prob.distribution
    nj, nc = dist.nj, dist.nc
    As = U[:, :nj * nc].reshape(-1, nc, nj).transpose(0, 2, 1).copy()
    return prob, U, As, U[:, nj * nc:].copy()


def _cable_competitors(dist, As, taus, T, quick: bool, state: dict):
    """Every installed competitor on the sequence (ranked once per bench run: the two cable
    cases share the sequence); (fastest name, its runner, max difference [N], info rows)."""
    from exo_opt.bench.competitors import rank, tension_runners

    runners = tension_runners(dist, As, taus)
    if "cable_ranked" not in state:
        state["cable_ranked"] = rank(runners, repeats=1 if quick else 3)
    ranked = state["cable_ranked"]
    n = len(As)
    info = {"competitors [µs per QP | max |t - t(exo_opt)| N]":
            {name: f"{1e6 * t / n:.1f} | {np.max(np.abs(res - T)):.1e}" for name, t, res in ranked}}
    name, _, res = ranked[0]
    return name, runners[name], float(np.max(np.abs(res - T))), info


def cases(quick: bool) -> list[BenchCase]:
    n_steps = 100 if quick else 1000           # finger steps (the baseline's closure costs ~5 ms a step)
    n_cable = 300 if quick else 1000
    n_map = 21 if quick else 101
    state: dict = {}

    def finger_python():
        from dataclasses import replace

        from exo_opt.control.program import PythonStep

        prob, plant, prog, U = _finger_setup(n_steps)
        ps = PythonStep(prog)
        base = _FingerBaseline(prob, prog)
        sl = prog.outputs.slice("tau_sea")
        Y = ps.run(U)
        diffs = []
        for k, u in enumerate(U):
            _, ts = base.step(u)
            if k > 2:
                diffs.append(np.max(np.abs(ts - Y[k, sl])))
        po = PythonStep(replace(prog, qp_solver="osqp"))
        Yo = po.run(U)

        def run_exo():
            ps.reset()
            ps.run(U)

        def run_base():
            base.reset()
            for u in U:
                base.step(u)

        def run_osqp():
            po.reset()
            po.run(U)

        info = {"steps": len(U), "max_diff": f"{max(diffs):.1e} N m (SEA torques, after the first 3 steps)",
                "QP solver": f"{prog.qp_solver} (n={prog.qps[0].n}, m={prog.qps[0].m})",
                "mean / max active-set changes per step": f"{np.mean(Y[:, prog.outputs.slice('qp_iter')]):.2f} / "
                                                          f"{np.max(Y[:, prog.outputs.slice('qp_iter')]):.0f}",
                "previous step (OSQP allocation), µs per step": f"{1e6 * _once(run_osqp) / len(U):.1f}, max "
                f"|τ_s - τ_s(active set)| {np.max(np.abs(Yo[:, sl] - Y[:, sl])):.1e} N m"}
        info.update(_finger_qp_competitors(ps, prog, U, quick))
        return run_exo, run_base, info

    def finger_c():
        from dataclasses import replace

        from exo_opt.control.codegen import CStep, cached_build

        prob, plant, prog, U = _finger_setup(n_steps)
        cs = CStep(cached_build(prog))
        base = _FingerBaseline(prob, prog)
        Y = cs.run(U)
        sl = prog.outputs.slice("tau_sea")
        diffs = []
        for k, u in enumerate(U):
            _, ts = base.step(u)
            if k > 2:
                diffs.append(np.max(np.abs(ts - Y[k, sl])))
        co = CStep(cached_build(replace(prog, qp_solver="osqp")))
        parts = cs.time_parts(U, 10)
        info = {"steps": len(U), "timing": "loop inside the generated C, one ctypes call per pass",
                "max_diff": f"{max(diffs):.1e} N m (SEA torques, after the first 3 steps)",
                "QP solver": f"{prog.qp_solver} (dense dual active set compiled into the step)",
                "c_loop_us (clock_gettime in C)": f"{1e6 * cs.time_per_step(U, 10):.2f}",
                "stages pre / QP / post, µs (clock read between them)":
                    " / ".join(f"{1e6 * parts[k]:.2f}" for k in ("pre", "qp", "post")),
                "pre operations (CasADi)": prog.pre.n_instructions(),
                "compiler flags": "-O2 (the default build)",
                "previous generated step (OSQP embedded), c_loop_us": f"{1e6 * co.time_per_step(U, 10):.2f}"}

        def run_base():
            base.reset()
            for u in U:
                base.step(u)

        return (lambda: cs.run(U)), run_base, info

    def cable_python():
        from exo_opt.allocation.dense_qp import ActiveSetTensions

        prob, U, As, taus = _cable_sequence(n_cable)
        dist = prob.distribution
        ast = ActiveSetTensions.like(dist)
        ast.reset()
        R = [ast.solve(As[k], taus[k]) for k in range(len(U))]
        T = np.array([r.t for r in R])
        name, run_base, diff, info = _cable_competitors(dist, As, taus, T, quick, state)
        dist.reset()
        T_osqp = np.array([dist.solve(As[k], taus[k]).t for k in range(len(U))])

        def run_exo():
            ast.reset()
            for k in range(len(U)):
                ast.solve(As[k], taus[k])

        def run_osqp():
            dist.reset()
            for k in range(len(U)):
                dist.solve(As[k], taus[k])

        info.update({"steps": len(U), "baseline (fastest competitor)": name,
                     "max_diff": f"{diff:.1e} N (tensions, vs {name})",
                     "max |A t - τ| [N m]": f"{max(r.residual for r in R):.1e}",
                     "mean / max active-set changes": f"{np.mean([r.iterations for r in R]):.2f} / "
                                                      f"{max(r.iterations for r in R)}",
                     "QP": "direct form, 6 variables, 4 equality rows, box; dense dual active set in C, one "
                           "ctypes call per QP",
                     "OSQP null-space form (TensionDistribution)": f"{1e6 * _once(run_osqp) / len(U):.1f} µs per QP, "
                     f"max |t - t(active set)| {np.max(np.abs(T_osqp - T)):.1e} N"})
        return run_exo, run_base, info

    def cable_c():
        from exo_opt.allocation.dense_qp import ActiveSetTensions

        prob, U, As, taus = _cable_sequence(n_cable)
        dist = prob.distribution
        ast = ActiveSetTensions.like(dist)
        _, T = ast.time_sequence(U, 1)
        name, run_base, diff, info = _cable_competitors(dist, As, taus, T, quick, state)
        reps = 20 if quick else 100
        info.update({"steps": len(U), "baseline (fastest competitor, from Python)": name,
                     "max_diff": f"{diff:.1e} N (tensions, vs {name})",
                     "timing": "the whole sequence solved in C, one ctypes call per pass",
                     "c_loop_us (clock_gettime in C)": f"{1e6 * ast.time_sequence(U, reps)[0]:.2f}",
                     "generated controller step (cable_tension_controller_c)": "see that case"})
        return (lambda: ast.time_sequence(U, 1)), run_base, info

    def cable_controller_c():
        from exo_opt.control.cable_tension import cable_tension_program
        from exo_opt.control.codegen import CStep, cached_build

        prob, U, As, taus = _cable_sequence(n_cable)
        dist = prob.distribution
        prog = prob.program()
        cs = CStep(cached_build(prog))
        Y = cs.run(U)
        T = Y[:, prog.outputs.slice("t")]
        name, run_base, diff, info = _cable_competitors(dist, As, taus, T, quick, state)
        osqp_prog = cable_tension_program(dist, None, f"{prog.name}_osqp", qp_solver="osqp")
        co = CStep(cached_build(osqp_prog))
        To = co.run(U)[:, prog.outputs.slice("t")]
        parts = cs.time_parts(U, 10)
        qps = 1.0 + np.mean(Y[:, prog.outputs.slice("status")] == 1)     # least-violating steps run two QPs
        info.update({"steps": len(U), "baseline (fastest competitor, from Python)": name,
                     "max_diff": f"{diff:.1e} N (tensions, vs {name})",
                     "timing": "the generated controller step (pre, QP chain, post) in a loop inside C, "
                               "one ctypes call per pass; per step",
                     "QP solver": f"{prog.qp_solver} (direct form: {prog.qps[0].n} tensions, {prog.qps[0].m} rows)",
                     "QPs per step (mean)": f"{qps:.2f}",
                     "stages pre / QP / post, µs (clock read between them)":
                         " / ".join(f"{1e6 * parts[k]:.2f}" for k in ("pre", "qp", "post")),
                     "previous generated controller (OSQP null-space form), c_loop_us":
                         f"{1e6 * co.time_per_step(U, 10):.2f}, max |t - t(active set)| {np.max(np.abs(To - T)):.1e} N"})
        return (lambda: cs.run(U)), run_base, info

    def torque_map():
        from exo_opt.problems import load_problem
        from exo_opt.torque_map.result import MapAxis

        tm = load_problem(PROBLEMS / "finger_torque_map.toml", allowed=["finger_torque_map"])
        prob = tm.problem
        prob.axes = [MapAxis.linspace(a.name, float(a.values[0]), float(a.values[-1]), n_map) for a in prob.axes]
        base = _map_baseline(prob)
        info, box = {"grid": f"{n_map}x{n_map}"}, {}
        prob.run()                   # builds and compiles the map's functions (untimed, cheap)

        def run_exo():               # the facts come from the timed calls
            box["res"] = res = prob.run()
            info["valid points"] = int(res.valid.sum())

        def run_base():
            Jb, ok_b = base()
            res = box["res"]
            v = res.valid.ravel() & ok_b
            J = res["jacobian"].reshape(-1, prob.allocation.n, prob.allocation.n)
            info["max |J - J(baseline)| on common points"] = f"{np.nanmax(np.abs(J[v] - Jb[v])):.1e}"

        return run_exo, run_base, info

    return [
        BenchCase("finger_control_step_python",
                  "scipy fsolve closure + numpy IFT Jacobian + DAQP allocation + numpy SBL^-1, per step",
                  finger_python, repeats=3, unit_scale=n_steps, goal=Goal(max_s=20e-6)),
        BenchCase("finger_control_step_c", "same numpy/scipy/DAQP step as finger_control_step_python",
                  finger_c, repeats=3 if quick else 5, unit_scale=n_steps, goal=Goal(max_s=3e-6)),
        BenchCase("cable_tension_qp_python", "fastest of DAQP, proxsuite, quadprog, OSQP, SLSQP (direct form, "
                  "warm-started) from Python", cable_python, repeats=3 if quick else 7, unit_scale=n_cable,
                  goal=Goal(min_ratio=1.5)),
        BenchCase("cable_tension_qp_c", "fastest of DAQP, proxsuite, quadprog, OSQP, SLSQP from Python",
                  cable_c, repeats=3 if quick else 5, unit_scale=n_cable, goal=Goal(max_s=2e-6)),
        BenchCase("cable_tension_controller_c", "fastest of DAQP, proxsuite, quadprog, OSQP, SLSQP from Python "
                  "(the QP alone)", cable_controller_c, repeats=3 if quick else 5, unit_scale=n_cable,
                  goal=Goal(max_s=2e-6)),
        BenchCase("finger_torque_map", "per point: scipy fsolve closure + numpy Jacobian/limits + Pinocchio "
                  "RNEA statics", torque_map, repeats=1, goal=None if quick else Goal(max_s=2.0),
                  warmup=not quick,  # quick: the baseline map runs once (facts from the timed calls)
                  target="101×101 grid ≤ 2 s" + (f" — not judged in quick mode ({n_map}×{n_map}: the map's fixed "
                                                  "set-up does not amortize)" if quick else "")),
    ]


def _finger_qp_competitors(ps, prog, U, quick: bool) -> dict:
    """The finger allocation QP alone along the run (the data each step hands its QP):
    exo_opt's active-set solver (one ctypes call per QP) against every installed dense QP
    solver (the cable competitors' configuration: warm-started where possible)."""
    import warnings

    from exo_opt.allocation.dense_qp import ActiveSetQP

    qp0 = prog.qps[0]
    data = []
    ps.reset()
    for u in U:                      # the QP data of every step along the same run
        outs = ps._pre.views(u, ps.x, ps.par) if hasattr(ps._pre, "views") else ps._pre(u, ps.x, ps.par)
        data.append(tuple(np.array(v, dtype=float) for v in outs[:5]))
        ps.step(u)
    n, m = qp0.n, qp0.m
    H = [np.zeros((n, n)) for _ in data]
    A = [np.zeros((m, n)) for _ in data]
    for k, (Px, q, Ax, l, u) in enumerate(data):
        H[k][qp0.P_rows, qp0.P_cols] = Px
        H[k][qp0.P_cols, qp0.P_rows] = Px
        A[k][qp0.A_rows, qp0.A_cols] = Ax
    aqp = ActiveSetQP.like(qp0)
    x_buf, st_buf = np.zeros(n), np.zeros(2)
    solves = [aqp.bind_values(*d, x_buf, st_buf, 0, 1) for d in data]   # the step's hot path

    def exo():
        aqp.reset()
        out = np.empty((len(data), n))
        for k, solve in enumerate(solves):
            solve()
            out[k] = x_buf
        return out

    runners = {"exo_opt active set": exo}
    try:
        import daqp

        def run_daqp():
            x, out = np.zeros(n), []
            for k, (Px, q, Ax, l, u) in enumerate(data):
                x = daqp.solve(H[k], q, A[k], u, l, primal_start=x)[0]
                out.append(x)
            return np.array(out)
        runners["DAQP"] = run_daqp
    except ImportError:
        pass
    try:
        import quadprog

        def run_quadprog():
            out = []
            for k, (Px, q, Ax, l, u) in enumerate(data):
                out.append(quadprog.solve_qp(H[k], -q, np.hstack([A[k].T, -A[k].T]), np.concatenate([l, -u]))[0])
            return np.array(out)
        runners["quadprog"] = run_quadprog
    except ImportError:
        pass
    try:
        import proxsuite

        def run_proxsuite():
            qp = proxsuite.proxqp.dense.QP(n, 0, m)
            qp.settings.eps_abs = 1e-9
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            qp.init(H[0], data[0][1], None, None, A[0], data[0][3], data[0][4])
            out = []
            for k, (Px, q, Ax, l, u) in enumerate(data):
                qp.update(H=H[k], g=q, C=A[k], l=l, u=u)
                qp.solve()
                out.append(qp.results.x.copy())
            return np.array(out)
        runners["proxsuite"] = run_proxsuite
    except ImportError:
        pass
    from exo_opt.bench.competitors import rank

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ranked = rank(runners, repeats=3 if quick else 7)
    X = dict((name, res) for name, _, res in ranked)["exo_opt active set"]
    rows = {name: f"{1e6 * t / len(data):.2f} | {np.max(np.abs(res - X)):.1e}" for name, t, res in ranked}
    others = [(name, t) for name, t, _ in ranked if name != "exo_opt active set"]
    t_exo = [t for name, t, _ in ranked if name == "exo_opt active set"][0]
    out = {"allocation QP alone [µs per QP | max |τ_f - τ_f(exo_opt)| N m]": rows}
    if others:
        out["allocation QP alone: fastest competitor, ratio"] = f"{others[0][0]}, {others[0][1] / t_exo:.2f}x"
    return out


def _once(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _map_baseline(prob):
    """The same map point by point with numpy/scipy/Pinocchio (row-major, warm-started)."""
    from exo_opt.model.closure import ClosureSolver
    from exo_opt.allocation.finger import ray_interval, sea_bounds
    from exo_opt.model.statics import Statics

    alloc, sysm = prob.allocation, prob.system
    solver = ClosureSolver(sysm, independent=prob.independent)
    close = _fsolve_baseline(sysm, solver, alloc.actuated)
    statics = Statics(sysm, solver)
    P = alloc.params.unpack(alloc.par)
    grid = np.stack([m.ravel() for m in np.meshgrid(*[a.values for a in prob.axes], indexing="ij")], axis=1)
    n = alloc.n
    i_act = sysm.indices(alloc.actuated)
    ind = solver.independent

    def run():
        J_out = np.full((len(grid), n, n), np.nan)
        ok = np.zeros(len(grid), bool)
        q = sysm.q_reference.copy()
        row_start = None
        for k, g in enumerate(grid):
            if k % len(prob.axes[-1].values) == 0 and row_start is not None:
                q = row_start
            qi = q[sysm.indices(ind)].copy()
            for d, a in enumerate(prob.axes):
                qi[ind.index(a.name)] = g[d]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                qn, G = close(qi, q)
            if np.max(np.abs(sysm.loop_residual(qn))) > 1e-9 or sysm.limit_violations(qn):
                continue
            if k % len(prob.axes[-1].values) == 0:
                row_start = qn
            q = qn
            J = np.linalg.inv(G)
            lo, hi = sea_bounds(q[i_act], P)
            for j in range(n):
                ray_interval(J[j][None], lo[None], hi[None])
            if alloc.reaction_joints:
                statics.solve(q, dict(zip(alloc.joints, prob.rated)), include_springs=False)
            J_out[k], ok[k] = J, True
        return J_out, ok

    return run


__all__ = ["cases"]
