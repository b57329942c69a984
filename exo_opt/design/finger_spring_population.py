"""Population-robust SEA spring sizing for the index-finger exoskeleton: one pair of springs
for many wearers.

A wearer w (finger lengths from :mod:`exo_opt.human.population`) changes the closed chain and
so the exo-joint torque demand of the task (:class:`~exo_opt.design.finger_spring.FingerSpringSizing`):
τ̂_j(w) = max_t |τ_j(t; w)| [N·m] per exo joint j ∈ {MCP, PIP}. The per-wearer block is the
sizing NLP of that module with τ̂(w) as parameters (one built
:class:`~exo_opt.design.nlp.DesignNLP`, requirements ``peak_MCP``, ``peak_PIP``):

    g_w(k) = [ s τ̂_j(w) / (2 k_j r_s r_m) − φ_max,                range: motor angle ≤ φ_max
               φ_min − s τ̂_j(w) / (2 k_j r_s r_m),                resolution: ≥ φ_min at peak
               s τ̂_j(w) / (2 k_j r_s) − d_max ]_j ≤ 0             spring travel
    f_w(k) = Σ_j (s τ̂_j(w) / (2 k_j r_s r_m φ_max))²             peak motor angle (bandwidth)

with the spring rates k = (k_MCP, k_PIP) [N/m] shared by every wearer. The block function is
mapped over the N scenario wearers with ``casadi.Function.map(N, "thread", n)`` and

* ``worst_case``:  min_{k, T} T  s.t. f_w(k) ≤ T, g_w(k) ≤ 0 for the vertices and centre of
  the population box (:meth:`~exo_opt.human.population.PopulationModel.corners`);
* ``chance``:      the same over N random wearers, N from the scenario approach
  (:func:`~exo_opt.human.population.scenario_count`, d = 3 decision variables k, T; the
  program is convex in 1/k, so the Campi–Garatti bound applies to it);
* ``expected``:    min (1/N) Σ_w f_w(k) s.t. g_w(k) ≤ 0 for the same N wearers.

A wearer whose task postures the device cannot reach at all (closure fails or an exo joint
leaves its range) is served by no spring; such scenario wearers are left out of the NLP and
counted. The single-hand design is the worst-case problem with the nominal wearer alone. Both
designs are verified on a fresh sample (stream ``[seed, 1]``): *served* ⇔ the wearer's task is
reachable and every g_w ≤ 0 (tolerance 1e-6 in the groups' units, rad and mm). The per-wearer
torque demands (closure + CRBA, a fraction of a second each) run on the shared executor
(:class:`exo_opt.executor.Executor`: local processes or Dask).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from exo_opt.design.finger_spring import JOINTS, SEED_STIFFNESS, FingerSpringSizing
from exo_opt.design.nlp import DesignNLP
from exo_opt.design.population import (FORMULATIONS, RobustSettings, ServedFractions, check_population_in_model,
                                       scenario_wearers)
from exo_opt.design.sweep import ProblemFile
from exo_opt.errors import ProblemError
from exo_opt.executor import Executor, cached
from exo_opt.human.population import Population, PopulationModel

#: a served wearer's constraint groups may exceed 0 by this much [rad or mm]
SERVED_TOL = 1e-6
REASONS = {"range": "motor angle > φ_max (spring too soft)", "resolution": "motor angle < φ_min (spring too stiff)",
           "deflection": "spring travel exceeded", "unreachable": "task not reachable (any spring)"}


@dataclass(frozen=True)
class DemandTask:
    """Picklable per-wearer peak torque demand: the problem file every worker reads."""

    problem_file: str

    def __call__(self, wearer: dict) -> dict:
        problem = cached(f"population:{self.problem_file}", ProblemFile(self.problem_file))
        return problem.wearer_demand(wearer)


@dataclass
class SpringRobustSolution:
    """One robust solve: status, design {k_MCP, k_PIP} [N/m], objective (dimensionless
    Σ (φ/φ_max)²), per-wearer objective f_w, the constraint groups active for each wearer,
    IPOPT iterations, return status and time [s]."""

    status: str
    design: dict
    objective: float
    wearer_objective: np.ndarray
    active: list
    iterations: int
    ipopt_status: str
    time_s: float


class FingerSpringPopulationDesign(FingerSpringSizing):
    """Finger SEA spring rates for a population of wearers (see module docstring)."""

    kind = "finger_population_spring_sizing"

    def __init__(self, system, population: PopulationModel, robust: RobustSettings | None = None, task=None,
                 sea=None, catalogue=None, passive=None, name: str = "finger_population_spring_sizing",
                 source: str | None = None, measured: Population | None = None):
        super().__init__(system, task, sea, catalogue, passive, name)
        check_population_in_model(system, population, name)
        self.population = population
        self.robust = robust or RobustSettings()
        self.source = source
        self.measured = measured
        self._block: DesignNLP | None = None

    def __getstate__(self):
        state = super().__getstate__()
        state["_block"] = None
        return state

    # ------------------------------------------------------------ per-wearer parts
    def block(self) -> DesignNLP:
        """The one-wearer sizing NLP with the wearer's peak torques as requirements."""
        if self._block is None:
            self._block = self.sizing_nlp(f"{self.name}:wearer").build()
        return self._block

    def wearer_parameters(self, wearer: dict) -> np.ndarray:
        """Model parameters p [m]: nominal, with the wearer's finger lengths."""
        p = self.system.p_nominal.copy()
        for n, v in wearer.items():
            p[self.system.parameter_index(n)] = float(v)
        return p

    def wearer_demand(self, wearer: dict) -> dict:
        """{"peak": [τ̂_MCP, τ̂_PIP] [N·m] or None, "reason": "ok" | "unreachable", "message"}."""
        try:
            dem = self.torque_demand(self.wearer_parameters(wearer))
        except ProblemError as exc:
            return {"peak": None, "reason": "unreachable", "message": str(exc)}
        return {"peak": [float(v) for v in dem.peak], "reason": "ok", "message": ""}

    def check_wearer(self, design: dict, demand: dict) -> dict:
        """Served or not, with the violated constraint groups, of a fixed design {k_j: N/m}
        for a wearer's demand (from :meth:`wearer_demand`)."""
        if demand["peak"] is None:
            return {"served": False, "reason": "unreachable", "violated": []}
        g = self.block().evaluate(design, {f"peak_{j}": demand["peak"][i] for i, j in enumerate(JOINTS)})
        bad = [name for name, v in g.items() if float(np.max(v)) > SERVED_TOL]
        reason = "served" if not bad else bad[0].split("_")[0]
        return {"served": not bad, "reason": reason, "violated": bad}

    # ------------------------------------------------------------ robust problem
    def solve_robust(self, peaks: np.ndarray, formulation: str) -> SpringRobustSolution:
        """Solve the robust NLP over wearers with peak demands ``peaks`` (N × 2) [N·m] in the
        formulation ``worst_case`` / ``chance`` (min max f_w) or ``expected`` (min mean f_w)."""
        if formulation not in FORMULATIONS:
            raise ProblemError(f"formulation '{formulation}' unknown; valid: {', '.join(FORMULATIONS)}")
        peaks = np.atleast_2d(np.asarray(peaks, dtype=float))
        N = peaks.shape[0]
        if N < 1:
            raise ProblemError(f"{self.name}: no scenario wearer can reach the task; nothing to size")
        blk = self.block()
        names = blk.requirement_names()
        rvec = np.array([r.value for r in blk.requirements])
        R = np.tile(rvec[:, None], (1, N))
        for i, j in enumerate(JOINTS):
            R[names.index(f"peak_{j}"), :] = peaks[:, i]
        fg = blk.functions()
        F = fg.map(N, "thread", max(1, int(self.robust.threads))) if N > 1 else fg
        Z = ca.MX.sym("Z", len(blk.variables))
        fw, G = F(ca.repmat(Z, 1, N), ca.DM(R))
        fw = ca.vec(fw)
        lbz, ubz = blk._bounds()
        lbg1, ubg1 = blk._g_bounds()
        g_parts, lbg, ubg = [ca.vec(G)], [np.tile(lbg1, N)], [np.tile(ubg1, N)]
        z0 = blk.initial_point()
        if formulation == "expected":
            x, f = Z, ca.sum1(fw) / N
            lbx, ubx, x0 = lbz, ubz, z0
        else:
            T = ca.MX.sym("T")
            x, f = ca.vertcat(Z, T), T
            g_parts.append(fw - T)
            lbg.append(np.full(N, -np.inf))
            ubg.append(np.zeros(N))
            f0 = np.array(F(ca.repmat(ca.DM(z0), 1, N), ca.DM(R))[0]).ravel()
            lbx, ubx, x0 = np.append(lbz, 0.0), np.append(ubz, np.inf), np.append(z0, float(np.max(f0)))
        lbg, ubg = np.concatenate(lbg), np.concatenate(ubg)
        rs = self.robust
        opts = {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": rs.tol, "max_iter": rs.max_iter}}
        solver = ca.nlpsol(f"{self.name}_{formulation}_{N}", "ipopt", {"x": x, "f": f, "g": ca.vertcat(*g_parts)}, opts)
        t0 = time.perf_counter()
        out = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        dt = time.perf_counter() - t0
        st = solver.stats()
        xo = np.array(out["x"]).ravel()
        go = np.array(out["g"]).ravel()
        viol = float(np.max(np.concatenate([lbg - go, go - ubg, [0.0]])))
        if st.get("success") and viol <= 1e-6:
            status = "optimal"
        elif st.get("return_status") in ("Infeasible_Problem_Detected", "Local_Infeasibility"):
            status = "infeasible"
        else:
            status = "not_converged"
        zo = xo[: len(blk.variables)]
        design = {v.name: float(zo[i] * v.scale) for i, v in enumerate(blk.variables)}
        f_o, G_o = F(ca.repmat(ca.DM(zo), 1, N), ca.DM(R))
        f_w = np.array(f_o).ravel() * blk._objective_scale
        G_o = np.array(G_o).reshape((len(lbg1), N), order="F")
        lam = np.array(out["lam_g"]).ravel()[: len(lbg1) * N].reshape((len(lbg1), N), order="F")
        scale = max(1e-12, float(np.max(np.abs(lam), initial=0.0)))
        rows = blk._row_groups()
        # active: tight (g ≈ 0) with a positive multiplier (IPOPT leaves small multipliers on
        # slack rows, so the multiplier alone does not tell)
        active = [sorted({blk.groups[gi].name for r, (gi, _) in enumerate(rows)
                          if lam[r, w] > 1e-6 * scale and G_o[r, w] > -1e-6}) for w in range(N)]
        objective = float(np.mean(f_w)) if formulation == "expected" else float(np.max(f_w))
        return SpringRobustSolution(status, design, objective, f_w, active, int(st.get("iter_count", 0)),
                                    str(st.get("return_status")), dt)

    # ------------------------------------------------------------ population run
    def scenarios(self, n: int | None, seed: int) -> tuple[Population, dict]:
        """The scenario wearers of the configured formulation (d = 2 spring rates + T)."""
        return scenario_wearers(self.population, self.robust, len(JOINTS) + 1, n, seed, self.measured)

    def _demands(self, executor: Executor | None, wearers: list, desc: str) -> list:
        if executor is None or self.source is None or len(wearers) <= 8:
            return [self.wearer_demand(w) for w in wearers]
        return executor.map(DemandTask(self.source), wearers, desc=desc)

    def run_population(self, n: int | None = None, seed: int = 0, executor: Executor | None = None,
                       verify: int | None = None) -> "SpringPopulationResult":
        """Robust and single-hand spring rates, verified on ``verify`` fresh wearers."""
        t_all = time.perf_counter()
        verify = int(verify or self.robust.verify)
        if verify < 1:
            raise ProblemError(f"verify must be >= 1 wearer; got {verify}")
        scen, info = self.scenarios(n, seed)
        scen_dem = self._demands(executor, scen.wearers(), "scenario torque demands")
        reach = [i for i, d in enumerate(scen_dem) if d["peak"] is not None]
        info["unreachable_scenarios"] = len(scen) - len(reach)
        if not reach:
            raise ProblemError(f"{self.name}: none of the {len(scen)} scenario wearers can reach the task "
                               f"({scen_dem[0]['message']})")
        robust = self.solve_robust(np.array([scen_dem[i]["peak"] for i in reach]), self.robust.formulation)
        nominal_dem = self.wearer_demand(self.population.nominal_wearer().wearer(0))
        if nominal_dem["peak"] is None:
            raise ProblemError(f"{self.name}: the nominal wearer cannot reach the task ({nominal_dem['message']})")
        nominal = self.solve_robust(np.array([nominal_dem["peak"]]), "worst_case")
        fresh = self.population.sample(verify, seed=[seed, 1])
        t_v = time.perf_counter()
        fresh_dem = self._demands(executor, fresh.wearers(), "verify: fresh wearers' torque demands")
        verify_s = time.perf_counter() - t_v
        designs = {"robust": robust, "nominal": nominal}
        records = {k: ([self.check_wearer(s.design, d) for d in fresh_dem] if s.status == "optimal" else [])
                   for k, s in designs.items()}
        seed_design = {f"k_{j}": SEED_STIFFNESS[j] for j in JOINTS}
        records["seed"] = [self.check_wearer(seed_design, d) for d in fresh_dem]
        return SpringPopulationResult(self, robust, nominal, scen, [scen_dem[i] for i in reach], reach, info, fresh,
                                      fresh_dem, records, seed, repr(executor) if executor else "serial", verify_s,
                                      time.perf_counter() - t_all)

    def run(self, options=None):
        if options is not None and options.requirements:
            raise ProblemError(f"{self.name}: --require is not supported for population designs; "
                               f"edit the problem file")
        n = getattr(options, "population", None) if options is not None else None
        seed = options.seed if options is not None else 0
        ex = options.executor if options is not None else None
        return self.run_population(n, seed, ex)


@dataclass
class SpringPopulationResult(ServedFractions):
    """Robust vs single-hand spring rates and their coverage of a fresh population."""

    problem: FingerSpringPopulationDesign
    robust: SpringRobustSolution
    nominal: SpringRobustSolution
    scenarios: Population
    scenario_demands: list
    scenario_index: list
    scenario_info: dict
    fresh: Population
    fresh_demands: list
    records: dict
    seed: int
    executor: str
    verify_s: float
    time_s: float
    reason_labels: dict = field(default_factory=lambda: dict(REASONS))
    written: list = field(default_factory=list)

    @property
    def status(self) -> str:
        return self.robust.status

    @property
    def robust_records(self) -> list:
        return self.records["robust"]

    @property
    def nominal_records(self) -> list:
        return self.records["nominal"]

    def active_wearers(self) -> list[dict]:
        """Scenario wearers whose constraints hold with a non-zero multiplier (who limits the design)."""
        out = []
        for w, act in enumerate(self.robust.active):
            if act:
                i = self.scenario_index[w]
                size = self.scenarios.size[i]
                out.append({"index": i, "lengths": self.scenarios.wearer(i),
                            "size": float(size) if np.isfinite(size) else None,
                            "peak_exo_torque": dict(zip(JOINTS, self.scenario_demands[w]["peak"])), "active": act})
        return out

    def coverage_axis(self):
        """(label, peak exo MCP torque [N·mm] per fresh wearer, per scenario wearer; NaN where
        the task is unreachable): the coverage figure's vertical axis."""
        def col(dems):
            return np.array([1e3 * d["peak"][0] if d["peak"] is not None else np.nan for d in dems])

        ys = np.full(len(self.scenarios), np.nan)
        ys[self.scenario_index] = col(self.scenario_demands)
        return "peak exo MCP torque [N·mm]", col(self.fresh_demands), ys

    def _motor_angles(self, design: dict) -> dict | None:
        """Peak motor angle φ_τ [deg] over the fresh reachable wearers: min and max per joint."""
        if not design:
            return None
        sea = self.problem.sea
        peaks = np.array([d["peak"] for d in self.fresh_demands if d["peak"] is not None])
        if peaks.size == 0:
            return None
        out = {}
        for i, j in enumerate(JOINTS):
            phi = np.degrees(peaks[:, i] / (2 * design[f"k_{j}"] * sea.r_s * sea.r_m))
            out[j] = {"min_deg": float(phi.min()), "max_deg": float(phi.max())}
        return out

    def to_json(self) -> dict:
        p, rb, nm = self.problem, self.robust, self.nominal
        pop = p.population
        seed_fraction = self._fraction(self.records["seed"])
        return {
            "status": self.status,
            "kind": p.kind,
            "problem": p.name,
            "formulation": p.robust.formulation,
            "parameters": dict(rb.design),
            "served_fraction": self.served_fraction,
            "nominal_served_fraction": self.nominal_served_fraction,
            "nominal_parameters": dict(nm.design),
            "seed_stiffness": {"parameters": {f"k_{j}": SEED_STIFFNESS[j] for j in JOINTS},
                               "served_fraction": seed_fraction, "reasons": self._reasons(self.records["seed"])},
            "objective": {"description": ("max over the scenario wearers" if p.robust.formulation != "expected"
                                          else "mean over the scenario wearers") + " of Σ (peak motor angle / φ_max)²",
                          "value": rb.objective, "unit": ""},
            "motor_angle_at_peak": {"robust": self._motor_angles(rb.design if rb.status == "optimal" else {}),
                                    "nominal": self._motor_angles(nm.design if nm.status == "optimal" else {})},
            "requirements": {"phi_min": p.sea.phi_min, "phi_max": p.sea.phi_max,
                             "max_deflection": p.sea.max_deflection, "r_s": p.sea.r_s, "r_m": p.sea.r_m,
                             "task_frequency": p.task.frequency},
            "population": {"model": {"nominal": pop.nominal, "segments": pop.segments, "size": list(pop.size),
                                     "ratio_cv": {n: pop.cv(n) for n in pop.names}, "truncate_sd": pop.truncate},
                           **self.scenario_info, "seed": self.seed},
            "active_wearers": self.active_wearers(),
            "verification": {"wearers": len(self.fresh), "seed": [self.seed, 1], "executor": self.executor,
                             "time_s": self.verify_s,
                             "unreachable": sum(d["peak"] is None for d in self.fresh_demands),
                             "robust": self._reasons(self.robust_records),
                             "nominal": self._reasons(self.nominal_records),
                             "criterion": "task reachable and, at the wearer's peak exo torques, motor angle in "
                                          "[phi_min, phi_max] and spring deflection <= max_deflection at both joints"},
            "solver": {"name": "ipopt", "iterations": rb.iterations, "time_s": rb.time_s,
                       "return_status": rb.ipopt_status, "nominal_iterations": nm.iterations},
            "time_s": self.time_s,
            "units": {"k_MCP": "N/m", "k_PIP": "N/m", "lengths": "m", "peak_exo_torque": "N·m",
                      "phi_min": "rad", "phi_max": "rad", "max_deflection": "m", "r_s": "m", "r_m": "m",
                      "task_frequency": "Hz", "motor_angle_at_peak": "deg", "time_s": "s",
                      "served_fraction": "share of wearers (0-1)"},
            "figures": [f.name for f in self._figure_paths(Path("."))],
        }

    def _figure_paths(self, out_dir: Path) -> list[Path]:
        return [out_dir / "population_coverage.png"] if (self.robust_records or self.nominal_records) else []

    def figures(self, out_dir) -> list[Path]:
        """Population coverage of the single-hand and the robust design (fresh wearers)."""
        from exo_opt.design.plots import population_coverage_figure

        if not self._figure_paths(Path(out_dir)):
            return []
        return [Path(population_coverage_figure(self, out_dir))]

    def write(self, out_dir) -> list[Path]:
        """Figures first, then result.json (atomic); ``written`` lists the figures."""
        from exo_opt.io import write_result

        files = write_result(self, out_dir)
        self.written = files[1:]
        return files

    def summary(self) -> str:
        rb, nm, p = self.robust, self.nominal, self.problem
        info = self.scenario_info
        lines = [f"{p.name} ({p.kind}, {p.robust.formulation}): {self.status}",
                 f"  scenarios {info['scenarios']} ({info['source']}; {info['unreachable_scenarios']} cannot reach "
                 f"the task); required for {p.robust.fraction:.0%} at confidence {p.robust.confidence:g}: "
                 f"{info['scenario_count_required']}"]
        for j in JOINTS:
            k = f"k_{j}"
            lines.append(f"  {k:<8} {rb.design[k]:9.1f} N/m   (single hand {nm.design[k]:9.1f} N/m, "
                         f"seed {SEED_STIFFNESS[j]:.0f} N/m)")
        fmt = lambda v: "n/a" if v is None else f"{100 * v:.1f} %"  # noqa: E731
        lines.append(f"  served on {len(self.fresh)} fresh wearers: robust {fmt(self.served_fraction)}, "
                     f"single-hand {fmt(self.nominal_served_fraction)}, seed springs "
                     f"{fmt(self._fraction(self.records['seed']))}")
        lines.append(f"  active wearers: {len(self.active_wearers())}; IPOPT {rb.iterations} iterations, "
                     f"{1e3 * rb.time_s:.0f} ms; verification {self.verify_s:.1f} s")
        return "\n".join(lines)
