"""Population-robust ExoFing link design: one mechanism for many wearers.

The per-wearer block is the ExoFing link NLP of :mod:`exo_opt.design.links` for one finger,
with the design link lengths d and the wearer's finger lengths w as *parameters*: for
posture k = 1..K along the flexion (Chebyshev–Lobatto MCP targets)

    r(q_k, d, w) = 0,   MCP(q_k) = target_k                          closure, flexion path
    [S_a, J_cᵀ] (τ_k, λ_k) + Q(q_k) = 0                              equilibrium (PIP/DIP springs)
    J_sᵀJ_s − σ² I = L_k D_k L_kᵀ,  D_k ≥ 0                          σ_min(J_s) ≥ sigma_min
    (θ_PIP + θ_DIP)_K − (θ_PIP + θ_DIP)_1 ≥ pip_dip_rom               finger ROM
    |τ_k| ≤ t ≤ torque_max                                            peak motor torque t [N·m]

with the wearer's unknowns z = (q_k, τ_k, λ_k, L_k, D_k, t). The same block (a
:class:`~exo_opt.design.nlp.DesignNLP`, one compiled IPOPT instance) verifies a fixed design on
a wearer: *served* ⇔ the block is feasible (IPOPT optimal) and its minimal t ≤ torque_max.

The robust problems share d across N wearers, each with its own z_i (scenario decomposition):
the block's constraint function is mapped over the wearers with ``casadi.Function.map(N,
"thread", n)`` so the per-wearer blocks evaluate (with their derivatives) in parallel, and
the NLP is assembled in MX without expanding N copies:

* ``worst_case``:  min_{d, z_i, T}  T   s.t. block_i(d, z_i) and t_i ≤ T for every wearer of the
  population box's vertices (hand size at both ends, every segment ratio at ±truncate SD) and
  its centre;
* ``chance``:      the same over N random wearers, N the scenario count of the fraction ε and
  confidence 1 − β (Campi & Garatti 2008; :func:`exo_opt.human.population.scenario_count`);
  the design then fails a fresh wearer with probability ≤ 1 − fraction at that confidence
  (the guarantee is for convex programs; this NLP is not convex, so the verification sweep on
  a fresh sample is what is reported);
* ``expected``:    min (1/N) Σ t_i over the same N wearers, every block met.

The single-hand design is the worst-case problem with the nominal wearer alone. Both are
verified on a fresh sample (a different random stream than the scenarios) through the shared
executor (:class:`exo_opt.executor.Executor`: local processes or Dask).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import casadi as ca
import numpy as np

from exo_opt.errors import ProblemError
from exo_opt.executor import Executor, cached
from exo_opt.human.population import Population, PopulationModel, scenario_count
from exo_opt.design.links import ExoFingLinkDesign, ExoFingRequirements, lobatto
from exo_opt.design.nlp import DesignNLP, NLPSettings

FORMULATIONS = ("worst_case", "chance", "expected")


@dataclass(frozen=True)
class RobustSettings:
    """formulation: one of FORMULATIONS; fraction: wearers to serve (0 < fraction < 1);
    confidence: of the scenario bound (0 < confidence < 1); torque_max: peak motor torque a
    wearer may need [N·m]; verify: fresh wearers in the verification sweep; threads: CasADi
    map threads for the per-wearer blocks; tol, max_iter: IPOPT."""

    formulation: str = "chance"
    fraction: float = 0.95
    confidence: float = 0.99
    torque_max: float = 1.5
    verify: int = 1000
    threads: int = 2
    tol: float = 1e-7
    max_iter: int = 400
    expand: bool = True

    def __post_init__(self):
        if self.formulation not in FORMULATIONS:
            raise ProblemError(f"formulation '{self.formulation}' unknown; valid: {', '.join(FORMULATIONS)}")
        if not 0 < self.fraction < 1:
            raise ProblemError(f"fraction must be in (0, 1) (a share of wearers); got {self.fraction:g}")
        if not 0 < self.confidence < 1:
            raise ProblemError(f"confidence must be in (0, 1); got {self.confidence:g}")
        if not self.torque_max > 0:
            raise ProblemError(f"torque_max must be positive [N·m]; got {self.torque_max:g}")
        if self.verify < 1:
            raise ProblemError(f"verify must be >= 1 wearer; got {self.verify}")


def check_population_in_model(system, population: PopulationModel, name: str) -> None:
    """Refuse a population whose box (:meth:`PopulationModel.corners`) leaves the model's
    admissible lengths [m] of any wearer parameter (ProblemError naming it, in mm)."""
    corners = population.corners()
    for n in population.names:
        lo, hi = system.p_lower[system.parameter_index(n)], system.p_upper[system.parameter_index(n)]
        v = corners.lengths[:, population.names.index(n)]
        if v.min() < lo - 1e-12 or v.max() > hi + 1e-12:
            raise ProblemError(f"{name}: population {n} spans {v.min() * 1e3:.1f}–{v.max() * 1e3:.1f} mm, "
                               f"outside the model's {lo * 1e3:.1f}–{hi * 1e3:.1f} mm")


def scenario_wearers(population: PopulationModel, robust: RobustSettings, n_decisions: int, n: int | None,
                     seed: int, measured: Population | None = None) -> tuple[Population, dict]:
    """The scenario wearers of a robust formulation and how their number was chosen.

    Measured hands when given; for ``worst_case`` without ``n`` the box vertices and centre;
    otherwise ``n`` (default: :func:`scenario_count` of fraction, confidence and
    ``n_decisions``) random wearers from the stream ``[seed, 0]`` (verification uses
    ``[seed, 1]``). ``info`` carries the count required and the confidence the scenarios imply.
    """
    from scipy.stats import binom

    rs = robust
    info = {"formulation": rs.formulation, "fraction": rs.fraction, "confidence": rs.confidence}
    d = int(n_decisions)
    required = scenario_count(rs.fraction, rs.confidence, d)
    info["scenario_count_required"] = required
    info["decision_variables"] = d
    if measured is not None:
        pop = measured
        info["source"] = "measured hands (CSV)"
    elif rs.formulation == "worst_case" and n is None:
        pop = population.corners()
        info["source"] = "vertices of the population box and its centre"
    else:
        N = required if n is None else int(n)
        if N < 1:
            raise ProblemError(f"--population must be >= 1 wearer; got {N}")
        pop = population.sample(N, seed=[seed, 0])
        info["source"] = f"random wearers, seed [{seed}, 0]"
    info["scenarios"] = len(pop)
    info["implied_confidence"] = float(1.0 - binom.cdf(d - 1, len(pop), 1.0 - rs.fraction))
    return pop, info


@dataclass
class RobustSolution:
    """Outcome of one robust solve: status, design {name: m}, objective [N·m], per-wearer
    peak torque t_i [N·m], per-wearer block solutions (physical x dicts), the active
    constraints of each wearer, IPOPT iterations and time [s]."""

    status: str
    design: dict
    objective: float
    peak_torque: np.ndarray
    x: list
    active: list
    iterations: int
    time_s: float
    ipopt_status: str
    build_s: float = 0.0


@dataclass(frozen=True)
class VerifyTask:
    """Picklable per-wearer verification: the problem file every worker reads; items are
    (design items, wearer, start)."""

    problem_file: str

    def __call__(self, item):
        problem = cached(f"population:{self.problem_file}", _Factory(self.problem_file))
        design, wearer, start = item
        return problem.verify_wearer(dict(design), wearer, start)


@dataclass(frozen=True)
class StartTask:
    """Picklable per-wearer initial postures (nominal design closed along the seed's path)."""

    problem_file: str

    def __call__(self, wearer):
        problem = cached(f"population:{self.problem_file}", _Factory(self.problem_file))
        return problem.wearer_start(wearer)


@dataclass(frozen=True)
class _Factory:
    path: str

    def __call__(self):
        from exo_opt.problems import load_problem

        return load_problem(Path(self.path), command="design")


class ExoFingPopulationDesign(ExoFingLinkDesign):
    """ExoFing link lengths for a population of wearers (see module docstring)."""

    kind = "exofing_population_design"

    def __init__(self, system, population: PopulationModel, robust: RobustSettings | None = None,
                 design: list[str] | None = None, req: ExoFingRequirements | None = None,
                 bounds: dict | None = None, name: str = "exofing_population_design",
                 source: str | None = None, measured: Population | None = None):
        req = req or ExoFingRequirements()
        super().__init__(system, design, req, bounds, tuple(population.names), name,
                         NLPSettings(tol=1e-8, max_iter=300))
        self.population = population
        self.robust = robust or RobustSettings()
        self.source = source
        self.measured = measured
        check_population_in_model(system, population, name)
        self._block: DesignNLP | None = None

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_block"] = None
        state["_nlp"] = None
        return state

    # ------------------------------------------------------------ per-wearer block
    def block(self) -> DesignNLP:
        """The one-wearer NLP (design and finger lengths as requirements), built once."""
        if self._block is None:
            self._block = self._build_block().build()
        return self._block

    def _build_block(self) -> DesignNLP:
        sysm, rq = self.system, self.req
        nlp = DesignNLP(f"{self.name}:wearer", self.settings)
        p_list = [ca.SX(v) for v in sysm.p_nominal]
        for n in self.design:
            p_list[sysm.parameter_index(n)] = nlp.requirement(n, float(sysm.p_nominal[sysm.parameter_index(n)]), "m",
                                                              "design link length")
        for n in self.finger:
            p_list[sysm.parameter_index(n)] = nlp.requirement(n, float(sysm.p_nominal[sysm.parameter_index(n)]), "m",
                                                              "wearer's finger length")
        mcp_start, mcp_end, pd_rom, sigma, k_s = self.motion_requirements(nlp)
        free = {k for k, nm in enumerate(sysm.coordinate_names) if nm not in sysm.roles["limb"]}
        fractions = lobatto(rq.samples)
        p_num = self.parameter_values()
        start = self.initial_postures(1.0)
        taus, fts, peak = [], [], 0.0
        for k, q0 in enumerate(start):
            tag = f"w:{k}"
            q, p = self._posture(nlp, tag, p_list, q0, free)
            nlp.subject_to(f"mcp_path[{k}]", q[self.i_mcp] - (mcp_start + fractions[k] * (mcp_end - mcp_start)),
                           "MCP on the flexion path", "rad", scale=1e-2, equality=True)
            self._margin(nlp, tag, q, p, sigma,
                         self.statics.margin_start(np.array(self.statics.scaled_dependent_jacobian(q0, p_num)),
                                                   rq.sigma_min))
            x0 = self.statics.equilibrium_numeric(q0, p_num, self._load(q0, rq.spring))
            tau, _ = self._equilibrium(nlp, tag, q, p, self._load(q, k_s), x0)
            taus.append(tau)
            fts.append(q[self.i_pip] + q[self.i_dip])
            peak = max(peak, float(np.max(np.abs(x0[: len(self.statics.i_act)]))))
        nlp.subject_to("pip_dip_rom", pd_rom - (fts[-1] - fts[0]), "PIP+DIP flexion range ≥ pip_dip_rom", "rad")
        t = nlp.variable("peak_motor_torque", 0.0, 100.0, initial=peak, unit="N·m", scale=0.1)
        tau = ca.vertcat(*taus)
        labels = [f"{k}.{a}" for k in range(rq.samples) for a in sysm.roles["actuated"]]
        nlp.subject_to("motor_torque+", tau - t, "motor torque ≤ peak", "N·m", scale=0.1, labels=labels)
        nlp.subject_to("motor_torque-", -tau - t, "−motor torque ≤ peak", "N·m", scale=0.1, labels=labels)
        nlp.minimize(t, "peak motor torque of the wearer over the flexion (quasi-static)", "N·m", scale=0.1)
        return nlp

    def wearer_parameters(self, design: dict | None, wearer: dict) -> np.ndarray:
        """Numeric p of the model: nominal, design lengths and the wearer's finger lengths [m]."""
        return self.parameter_values(design, wearer)

    def wearer_start(self, wearer: dict) -> np.ndarray:
        """Initial postures (samples × nq) of a wearer: the nominal design closed along the
        seed's input path at the MCP targets."""
        s = float(np.mean([wearer[n] / self.system.p_nominal[self.system.parameter_index(n)] for n in self.finger]))
        return self.initial_postures(s, p=self.wearer_parameters(None, wearer))

    def block_start(self, Q: np.ndarray, p: np.ndarray) -> dict:
        """Block variable values {name: physical} at closed postures Q (samples × nq) and p."""
        sysm, st = self.system, self.statics
        piv, n_a = set(st.pivot_index()), len(st.i_act)
        x, peak = {}, 0.0
        for k, q in enumerate(Q):
            tag = f"w:{k}"
            x.update({f"q[{tag}].{c}": float(v) for c, v in zip(sysm.coordinate_names, q)})
            m = st.margin_start(np.array(st.scaled_dependent_jacobian(q, p)), self.req.sigma_min)
            x.update({f"{'d' if i in piv else 'L'}[{tag}].{i}": float(v) for i, v in enumerate(m)})
            e = st.equilibrium_numeric(q, p, self._load(q, self.req.spring))
            x.update({(f"tau[{tag}].{i}" if i < n_a else f"lambda[{tag}].{i - n_a}"): float(v) for i, v in enumerate(e)})
            peak = max(peak, float(np.max(np.abs(e[:n_a]))))
        x["peak_motor_torque"] = peak
        return x

    def _requirements_of(self, design: dict, wearer: dict) -> dict:
        return {**design, **wearer}

    def verify_wearer(self, design: dict, wearer: dict, start: dict) -> dict:
        """Solve the block for a fixed design and one wearer from ``start`` (block x dict);
        {"served", "status", "peak_motor_torque" [N·m], "iterations"}."""
        blk = self.block()
        sol = blk.solve(self._requirements_of(design, wearer), initial=start, diagnose=False)
        t = float(sol.x["peak_motor_torque"]) if sol.ok else float("nan")
        served = bool(sol.ok and t <= self.robust.torque_max * (1 + 1e-6))
        reason = "served" if served else ("torque" if sol.ok else sol.status)
        return {"served": served, "status": sol.status, "reason": reason, "peak_motor_torque": t,
                "iterations": sol.iterations}

    # ------------------------------------------------------------ robust problem
    def solve_robust(self, wearers: Population, starts: list[np.ndarray], formulation: str) -> RobustSolution:
        """Solve the robust NLP over ``wearers`` (starts: their initial postures) with the
        formulation ``worst_case`` / ``chance`` (min max t_i) or ``expected`` (min mean t_i)."""
        if formulation not in FORMULATIONS:
            raise ProblemError(f"formulation '{formulation}' unknown; valid: {', '.join(FORMULATIONS)}")
        t_build = time.perf_counter()
        blk = self.block()
        rs = self.robust
        N = len(wearers)
        fg = blk.functions()
        nz = len(blk.variables)
        names = blk.requirement_names()
        req_vec = np.array([r.value for r in blk.requirements])
        nd = len(self.design)
        d_scale = 0.01
        D = ca.MX.sym("D", nd)
        Z = ca.MX.sym("Z", nz, N)
        # per-wearer copies of the design tied by consensus equalities: the Hessian of the
        # Lagrangian stays block diagonal (one block per wearer) whatever N
        Dw = ca.MX.sym("Dw", nd, N)
        rows = []
        for j, n in enumerate(names):
            if n in self.design:
                rows.append(Dw[self.design.index(n), :] * d_scale)
            elif n in self.finger:
                rows.append(ca.DM(wearers.lengths[:, wearers.names.index(n)]).T)
            else:
                rows.append(ca.DM(np.full((1, N), req_vec[j])))
        R = ca.vertcat(*rows)
        F = fg.map(N, "thread", max(1, int(rs.threads))) if N > 1 else fg
        _, G = F(Z, R)
        it = blk.variable_names().index("peak_motor_torque")
        t_scale = blk.variables[it].scale
        t_vec = Z[it, :].T * t_scale
        lbz, ubz = blk._bounds()
        ubz = ubz.copy()
        ubz[it] = min(ubz[it], rs.torque_max / t_scale)
        lbg1, ubg1 = blk._g_bounds()
        dlo = np.array([self.bounds[n][0] for n in self.design]) / d_scale
        dhi = np.array([self.bounds[n][1] for n in self.design]) / d_scale
        g_parts = [ca.vec(G), ca.vec(Dw - ca.repmat(D, 1, N))]
        lbg, ubg = [np.tile(lbg1, N), np.zeros(nd * N)], [np.tile(ubg1, N), np.zeros(nd * N)]
        if formulation == "expected":
            x = ca.vertcat(D, ca.vec(Z), ca.vec(Dw))
            f = ca.sum1(t_vec) / N / t_scale
            lbx = np.concatenate([dlo, np.tile(lbz, N), np.tile(dlo, N)])
            ubx = np.concatenate([dhi, np.tile(ubz, N), np.tile(dhi, N)])
            off = nd
        else:
            T = ca.MX.sym("T")
            x = ca.vertcat(D, T, ca.vec(Z), ca.vec(Dw))
            f = T
            g_parts.append((t_vec - T * t_scale) / t_scale)
            lbg.append(np.full(N, -np.inf))
            ubg.append(np.zeros(N))
            lbx = np.concatenate([dlo, [0.0], np.tile(lbz, N), np.tile(dlo, N)])
            ubx = np.concatenate([dhi, [rs.torque_max / t_scale], np.tile(ubz, N), np.tile(dhi, N)])
            off = nd + 1
        g = ca.vertcat(*g_parts)
        opts = {"print_time": False, "expand": bool(self.robust.expand), "ipopt": {"print_level": 0, "sb": "yes", "tol": rs.tol, "max_iter": rs.max_iter,
                                                "acceptable_tol": rs.tol * 100, "mumps_pivot_order": 0}}
        solver = ca.nlpsol(f"{self.name}_{formulation}_{N}", "ipopt", {"x": x, "f": f, "g": g}, opts)
        z0 = np.column_stack([blk.initial_point(self.block_start(Q, self.wearer_parameters(None, wearers.wearer(i))))
                              for i, Q in enumerate(starts)])
        d0 = np.clip([self.system.p_nominal[self.system.parameter_index(n)] / d_scale for n in self.design], dlo, dhi)
        t0 = float(np.max(z0[it, :]) * t_scale)
        x0 = np.concatenate([d0, [] if formulation == "expected" else [min(t0, rs.torque_max) / t_scale], z0.ravel(order="F"),
                             np.tile(d0, N)])
        build_s = time.perf_counter() - t_build
        t_solve = time.perf_counter()
        out = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))
        dt = time.perf_counter() - t_solve
        st = solver.stats()
        xo = np.array(out["x"]).ravel()
        go = np.array(out["g"]).ravel()
        lam_g = np.array(out["lam_g"]).ravel()
        lam_x = np.array(out["lam_x"]).ravel()
        viol = max(float(np.max(np.maximum(np.concatenate(lbg) - go, 0), initial=0)),
                   float(np.max(np.maximum(go - np.concatenate(ubg), 0), initial=0)))
        if st.get("success"):
            status = "optimal"
        elif st.get("return_status") in ("Infeasible_Problem_Detected", "Local_Infeasibility"):
            status = "infeasible"
        else:
            status = "not_converged"
        if status == "optimal" and viol > 1e-5:
            status = "not_converged"
        design = {n: float(xo[j] * d_scale) for j, n in enumerate(self.design)}
        Zo = xo[off: off + nz * N].reshape((nz, N), order="F")
        xs = [blk._x_dict(Zo[:, i]) for i in range(N)]
        peak = Zo[it, :] * t_scale
        objective = float(np.mean(peak)) if formulation == "expected" else float(xo[nd] * t_scale)
        ng = len(lbg1)
        active = self._active_wearers(blk, lam_g[: ng * N].reshape((ng, N), order="F"),
                                      lam_g[(ng + nd) * N:] if formulation != "expected" else None,
                                      lam_x[off: off + nz * N].reshape((nz, N), order="F"), peak)
        return RobustSolution(status, design, objective, peak, xs, active, int(st.get("iter_count", 0)), dt,
                              str(st.get("return_status")), build_s)

    def _active_wearers(self, blk: DesignNLP, lam_g: np.ndarray, lam_t, lam_z: np.ndarray, peak) -> list:
        """Per wearer, the inequality groups (and singularity pivots, torque bound) holding with
        a non-zero multiplier: who limits the design."""
        rows = blk._row_groups()
        scale = max(1e-12, float(np.max(np.abs(lam_g), initial=0.0)), float(np.max(np.abs(lam_z), initial=0.0)),
                    float(np.max(np.abs(lam_t), initial=0.0)) if lam_t is not None else 0.0)
        piv = [i for i, v in enumerate(blk.variables) if v.active_as.startswith("singularity")]
        it = blk.variable_names().index("peak_motor_torque")
        out = []
        for i in range(lam_g.shape[1]):
            names = set()
            for r, (gi, _) in enumerate(rows):
                grp = blk.groups[gi]
                if not grp.equality and lam_g[r, i] > 1e-6 * scale and grp.name not in ("motor_torque+", "motor_torque-"):
                    names.add(grp.name)
            if any(lam_z[k, i] < -1e-6 * scale for k in piv):
                names.add("singularity")
            if lam_t is not None and lam_t[i] > 1e-6 * scale:
                names.add("peak_motor_torque")
            if lam_z[it, i] > 1e-6 * scale:
                names.add("torque_max")
            out.append(sorted(names))
        return out

    # ------------------------------------------------------------ population run
    def scenarios(self, n: int | None, seed: int) -> tuple[Population, dict]:
        """The scenario wearers of the configured formulation and how their number was chosen."""
        return scenario_wearers(self.population, self.robust, len(self.design) + 1, n, seed, self.measured)

    def _map(self, executor: Executor | None, fn, items, desc: str):
        if executor is None or self.source is None:
            return [fn(it) for it in items]
        return executor.map(fn, items, desc=desc)

    def run_population(self, n: int | None = None, seed: int = 0, executor: Executor | None = None,
                       verify: int | None = None) -> "PopulationResult":
        """Robust and single-hand designs, verified on ``verify`` fresh wearers."""
        t_all = time.perf_counter()
        rs = self.robust
        verify = int(verify or rs.verify)
        scen, info = self.scenarios(n, seed)
        # initial postures cost a fraction of a second per wearer: in this process for a
        # handful of wearers, on the executor (process start-up paid) for more
        starts_task = StartTask(self.source) if self.source else self.wearer_start
        starts = self._map(executor if len(scen) > 8 else None, starts_task, scen.wearers(), "initial postures")
        robust = self.solve_robust(scen, starts, rs.formulation)
        nominal_pop = self.population.nominal_wearer()
        nominal = self.solve_robust(nominal_pop, [self.wearer_start(nominal_pop.wearer(0))], "worst_case")
        fresh = self.population.sample(verify, seed=[seed, 1])
        lengths = scen.lengths / scen.lengths.mean(axis=0)
        items_r, items_n = [], []
        d_r, d_n = tuple(robust.design.items()), tuple(nominal.design.items())
        for i in range(len(fresh)):
            w = fresh.wearer(i)
            k = int(np.argmin(np.sum((lengths - fresh.lengths[i] / scen.lengths.mean(axis=0)) ** 2, axis=1)))
            items_r.append((d_r, w, robust.x[k]))
            items_n.append((d_n, w, nominal.x[0]))
        items = (items_r if robust.status == "optimal" else []) + (items_n if nominal.status == "optimal" else [])
        t_v = time.perf_counter()
        fn = VerifyTask(self.source) if self.source else partial(_verify_local, self)
        recs = self._map(executor, fn, items, "verify robust and single-hand designs")
        rec_r = recs[: len(items_r)] if robust.status == "optimal" else []
        rec_n = recs[len(rec_r):]
        verify_s = time.perf_counter() - t_v
        return PopulationResult(self, robust, nominal, scen, info, fresh, rec_r, rec_n, seed,
                                repr(executor) if executor else "serial", verify_s, time.perf_counter() - t_all)

    def run(self, options=None):
        n = getattr(options, "population", None) if options is not None else None
        seed = options.seed if options is not None else 0
        ex = options.executor if options is not None else None
        if options is not None and options.requirements:
            raise ProblemError(f"{self.name}: --require is not supported for population designs; "
                               f"edit [requirements] in the problem file")
        return self.run_population(n, seed, ex)


def _verify_local(problem, item):
    design, wearer, start = item
    return problem.verify_wearer(dict(design), wearer, start)


class ServedFractions:
    """Shares of fresh wearers served by the robust and the nominal design, from the
    verification records (``robust_records`` / ``nominal_records``: dicts with ``served``
    and ``reason``) of a population result."""

    @staticmethod
    def _fraction(records) -> float | None:
        return float(np.mean([r["served"] for r in records])) if records else None

    @property
    def served_fraction(self) -> float | None:
        return self._fraction(self.robust_records)

    @property
    def nominal_served_fraction(self) -> float | None:
        return self._fraction(self.nominal_records)

    @staticmethod
    def _reasons(records) -> dict:
        out: dict[str, int] = {}
        for r in records:
            out[r["reason"]] = out.get(r["reason"], 0) + 1
        return out


@dataclass
class PopulationResult(ServedFractions):
    """Robust vs single-hand design and their coverage of a fresh population."""

    problem: ExoFingPopulationDesign
    robust: RobustSolution
    nominal: RobustSolution
    scenarios: Population
    scenario_info: dict
    fresh: Population
    robust_records: list
    nominal_records: list
    seed: int
    executor: str
    verify_s: float
    time_s: float
    figures: list = field(default_factory=list)

    @property
    def status(self) -> str:
        return self.robust.status

    def active_wearers(self) -> list[dict]:
        out = []
        for i, act in enumerate(self.robust.active):
            if act:
                out.append({"index": i, "lengths": self.scenarios.wearer(i),
                            "size": None if not np.isfinite(self.scenarios.size[i]) else float(self.scenarios.size[i]),
                            "peak_motor_torque": float(self.robust.peak_torque[i]), "active": act})
        return out

    def to_json(self) -> dict:
        p = self.problem
        rb, nm = self.robust, self.nominal
        return {
            "status": self.status,
            "kind": p.kind,
            "problem": p.name,
            "formulation": p.robust.formulation,
            "parameters": {**rb.design, "peak_motor_torque": float(np.max(rb.peak_torque)) if rb.x else None},
            "served_fraction": self.served_fraction,
            "nominal_served_fraction": self.nominal_served_fraction,
            "nominal_parameters": {**nm.design, "peak_motor_torque": float(np.max(nm.peak_torque)) if nm.x else None},
            "objective": {"description": "peak motor torque over the scenario wearers" if p.robust.formulation != "expected"
                          else "mean over the scenario wearers of each wearer's peak motor torque",
                          "value": rb.objective, "unit": "N·m"},
            "requirements": {"mcp_start": p.req.mcp_start, "mcp_end": p.req.mcp_end, "pip_dip_rom": p.req.pip_dip_rom,
                             "sigma_min": p.req.sigma_min, "spring": p.req.spring, "samples": p.req.samples,
                             "torque_max": p.robust.torque_max},
            "population": {"model": {"nominal": p.population.nominal, "segments": p.population.segments,
                                     "size": list(p.population.size), "ratio_cv": {n: p.population.cv(n) for n in p.population.names},
                                     "truncate_sd": p.population.truncate},
                           **self.scenario_info, "seed": self.seed},
            "active_wearers": self.active_wearers(),
            "verification": {"wearers": len(self.fresh), "seed": [self.seed, 1], "executor": self.executor,
                             "time_s": self.verify_s,
                             "robust": self._reasons(self.robust_records),
                             "nominal": self._reasons(self.nominal_records),
                             "criterion": "block feasible (closure, flexion path, ROM, σ_min ≥ sigma_min at every "
                                          "sample) and peak motor torque ≤ torque_max"},
            "units": {**{f"parameters.{k}": "m" for k in rb.design}, "parameters.peak_motor_torque": "N·m",
                      **{f"nominal_parameters.{k}": "m" for k in nm.design}, "nominal_parameters.peak_motor_torque": "N·m",
                      "served_fraction": "1", "nominal_served_fraction": "1", "objective.value": "N·m",
                      "requirements.mcp_start": "rad", "requirements.mcp_end": "rad",
                      "requirements.pip_dip_rom": "rad", "requirements.sigma_min": "1",
                      "requirements.spring": "N·m/rad", "requirements.torque_max": "N·m",
                      "verification.time_s": "s", "solver.time_s": "s", "solver.build_s": "s", "time_s": "s"},
            "solver": {"name": "ipopt", "iterations": rb.iterations, "time_s": rb.time_s, "build_s": rb.build_s,
                       "return_status": rb.ipopt_status, "nominal_iterations": nm.iterations},
            "time_s": self.time_s,
            "figures": self.figures,
        }

    def write(self, out_dir) -> None:
        """Figures first, then result.json (atomic)."""
        from exo_opt.io import write_json

        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        if self.robust_records or self.nominal_records:
            from exo_opt.design.plots import population_coverage_figure

            self.figures = [Path(population_coverage_figure(self, out_dir)).name]
        write_json(out_dir / "result.json", self.to_json())

    def summary(self) -> str:
        rb = self.robust
        lines = [f"{self.problem.name} ({self.problem.kind}, {self.problem.robust.formulation}): {self.status}",
                 f"  scenarios {len(self.scenarios)} ({self.scenario_info['source']}); "
                 f"required for {self.problem.robust.fraction:.0%} at confidence "
                 f"{self.problem.robust.confidence:g}: {self.scenario_info['scenario_count_required']}"]
        for k, v in rb.design.items():
            lines.append(f"  {k:<24} {v * 1e3:8.2f} mm   (single hand {self.nominal.design[k] * 1e3:8.2f} mm)")
        if rb.x:
            lines.append(f"  peak motor torque        {np.max(rb.peak_torque):8.3f} N·m (limit {self.problem.robust.torque_max:g} N·m)")
        sf, nf = self.served_fraction, self.nominal_served_fraction
        if sf is not None or nf is not None:
            fmt = lambda v: "n/a" if v is None else f"{100 * v:.1f} %"  # noqa: E731
            lines.append(f"  served on {len(self.fresh)} fresh wearers: robust {fmt(sf)}, single-hand {fmt(nf)}")
        lines.append(f"  active wearers: {len(self.active_wearers())}; IPOPT {rb.iterations} iterations, "
                     f"{rb.time_s:.1f} s (+ {rb.build_s:.1f} s set-up); verification {self.verify_s:.1f} s")
        return "\n".join(lines)
