"""The design engine: CasADi NLPs with named, explicit constraints, solved by IPOPT.

A :class:`DesignNLP` is built, printed/inspected, then solved ::

    nlp = DesignNLP("finger springs")
    k = nlp.variable("k_MCP", 100.0, 2e4, 3000.0, unit="N/m", scale=1e3)
    tau = nlp.requirement("tau_peak_MCP", 0.2, unit="N·m")
    phi = tau / (2 * k * r_s * r_m)
    nlp.subject_to("resolution_MCP", phi_min - phi, "motor angle ≥ 20° at peak torque", unit="rad")
    nlp.minimize(phi, "peak motor angle")
    sol = nlp.solve()

Constraint groups are ``g(x, r) ≤ 0`` (design requirements; vector-valued groups allowed) or,
with ``equality=True``, ``g(x, r) = 0`` (model relations: loop closure, equilibrium, lifted
auxiliary variables). Each has a name, a description and the unit of g; variables carry
bounds, units and a scale (IPOPT sees x/scale) and are flagged ``report=False`` when they are
internal (postures, multipliers) rather than part of the design. Requirements r are NLP
parameters, so one built solver re-solves any requirement set without rebuilding.

**Active constraints** are the inequality rows with |g| below tolerance or a non-zero
multiplier, reported with μ = ∂f*/∂(bound) in physical units.

**Sensitivities** of the optimum to each requirement come from the KKT system at the optimum
(parametric sensitivity; no re-solve). With the Lagrangian L = f + λᵀg + μᵀx, the active set
A (equality rows and inequality rows with λ > 0) and the bound-active variables B,

    [ H     J_Aᵀ  E_Bᵀ ] [dx/dr]       [ ∇²_xr L  ]
    [ J_A   0     0    ] [dλ/dr]  = −  [ ∂g_A/∂r  ]        H = ∇²_xx L,  J_A = ∂g_A/∂x
    [ E_B   0     0    ] [dμ/dr]       [ 0        ]

and df*/dr = ∂L/∂r (envelope theorem), which equals IPOPT's parameter multiplier −λ_p. Valid
while the active set does not change (strict complementarity);
:meth:`DesignNLP.sensitivities_by_resolve` checks it by warm-started re-solves at r ± h.

**Warm starts.** ``solve(r, warm=previous)`` starts IPOPT from a neighbouring solution
(x, λ_x, λ_g) with the barrier parameter already small (a second solver instance with IPOPT's
warm-start options, built on first use). When the neighbour was infeasible the phase-1
problem is solved first, warm-started from the neighbour's phase-1 point, and the NLP only
when it finds the requirements feasible — so sweeps cross infeasible regions cheaply.

**Infeasible requirement sets** are diagnosed by an elastic (phase-1) problem: every
inequality group gets a slack s_g ≥ 0 (g − s_g ≤ 0, slacks in the units of g divided by the
group scale; equalities stay hard: the model is not negotiable) and Σ s_g is minimized.
Groups left with positive slack are the ones that must give; the constraints active with
non-zero multipliers in that problem (including variable bounds) are what they conflict with.
Both lists are named in the result.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from exo_opt.config import format_quantity, format_range
from exo_opt.errors import ProblemError, UnknownName


@dataclass
class NLPSettings:
    """IPOPT and reporting options.

    tol: IPOPT tolerance; max_iter: IPOPT iterations; active_tol: |g|/scale below which a
    constraint is active; slack_tol: phase-1 slack above which a group is reported as
    needing relaxation; expand: SX expansion of the NLP (fast for these sizes);
    warm_mu_init, warm_bound_push: IPOPT's initial barrier parameter and bound push for
    warm-started re-solves, warm_max_iter: their iteration cap (a warm start that needs more
    is handed to the phase-1 check and a cold solve); mumps_pivot_order: MUMPS fill-reducing ordering (0 = AMD: for
    these small, dense-coupled KKT systems it halves the factorization time of the default).
    """

    tol: float = 1e-9
    max_iter: int = 300
    active_tol: float = 1e-6
    slack_tol: float = 1e-6
    expand: bool = True
    print_level: int = 0
    warm_mu_init: float = 1e-6
    warm_bound_push: float = 1e-9
    warm_max_iter: int = 25
    mumps_pivot_order: int = 0


@dataclass
class DesignVariable:
    name: str
    lower: float
    upper: float
    initial: float
    unit: str = ""
    scale: float = 1.0
    report: bool = True
    active_as: str = ""


@dataclass
class Requirement:
    name: str
    value: float
    unit: str = ""
    description: str = ""


@dataclass
class ConstraintGroup:
    name: str
    expr: ca.SX
    description: str = ""
    unit: str = ""
    scale: float = 1.0
    labels: list[str] = field(default_factory=list)
    equality: bool = False

    @property
    def size(self) -> int:
        return int(self.expr.numel())


@dataclass
class ActiveConstraint:
    """One active constraint row: name (group[row label]), value of g [unit], multiplier μ
    = −∂f*/∂g-bound in objective units per unit of g."""

    name: str
    group: str
    value: float
    multiplier: float
    unit: str = ""

    def to_json(self) -> dict:
        return {"name": self.name, "group": self.group, "value": self.value,
                "multiplier": self.multiplier, "unit": self.unit}


@dataclass
class Phase1Result:
    """Outcome of the elastic problem: groups that need slack (name, slack [unit of g]),
    the constraints they conflict with, the phase-1 point, and its raw iterate for warm starts."""

    needs_slack: list[dict]
    conflicts_with: list[dict]
    x: dict[str, float]
    w: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    iterations: int
    converged: bool

    @property
    def feasible(self) -> bool:
        return self.converged and not self.needs_slack

    def to_json(self) -> dict:
        return {"needs_slack": self.needs_slack, "conflicts_with": self.conflicts_with, "x_phase1": self.x}


@dataclass
class DesignSolution:
    """Outcome of one solve.

    status: "optimal" | "infeasible" | "not_converged"; x: variable values (SI);
    objective: f* (NaN when infeasible); constraints: group -> max_row g [unit] (≤ 0 when
    satisfied; max |g| for equalities); active: active inequality rows and bounds; conflicts
    (infeasible only): {"needs_slack": [...], "conflicts_with": [...]}; requirements: the
    requirement values used; z, lam_x, lam_g, lam_p: IPOPT's scaled iterate and multipliers.
    """

    status: str
    x: dict[str, float]
    objective: float
    constraints: dict[str, float]
    active: list[ActiveConstraint]
    requirements: dict[str, float]
    iterations: int
    time_s: float
    ipopt_status: str
    conflicts: dict | None = None
    z: np.ndarray | None = None
    lam_x: np.ndarray | None = None
    lam_g: np.ndarray | None = None
    lam_p: np.ndarray | None = None
    phase1: Phase1Result | None = None

    @property
    def ok(self) -> bool:
        return self.status == "optimal"


class BuildsNLP:
    """Mixin for design problems: ``nlp`` is the built :class:`DesignNLP`, built by the
    subclass's ``build()`` on first use (so a problem object is usable in any order)."""

    _nlp = None

    @property
    def nlp(self):
        if self._nlp is None:
            self._nlp = self.build()
        return self._nlp

    @nlp.setter
    def nlp(self, value):
        self._nlp = value


class DesignNLP:
    """An NLP with named variables, requirements (parameters) and constraint groups."""

    def __init__(self, name: str, settings: NLPSettings | None = None):
        self.name = name
        self.settings = settings or NLPSettings()
        self.variables: list[DesignVariable] = []
        self.requirements: list[Requirement] = []
        self.groups: list[ConstraintGroup] = []
        self._z: list[ca.SX] = []
        self._r: list[ca.SX] = []
        self._f = None
        self.objective_description = ""
        self.objective_unit = ""
        self._objective_scale = 1.0
        self._solvers: dict[str, ca.Function] = {}
        self._kkt = None

    # ---------------------------------------------------------------- building
    def variable(self, name: str, lower: float, upper: float, initial: float, unit: str = "",
                 scale: float = 1.0, report: bool = True, active_as: str = "") -> ca.SX:
        """A design variable [unit] with bounds; returns its (physical) expression.

        report=False marks internal variables (postures, lifted auxiliaries) that results
        and sweeps leave out of the reported design parameters; ``active_as`` names the
        constraint an internal variable's active bound stands for (e.g. the diagonal of a
        lifted Cholesky factor at 0: a singularity margin that holds with equality).
        """
        if not lower <= upper:
            raise ProblemError(f"{self.name}: variable {name} has lower bound {lower} > upper bound {upper}")
        if any(v.name == name for v in self.variables):
            raise ProblemError(f"{self.name}: duplicate variable {name}")
        z = ca.SX.sym(name)
        self.variables.append(DesignVariable(name, float(lower), float(upper),
                                             float(np.clip(initial, lower, upper)), unit, float(scale), report,
                                             active_as))
        self._z.append(z)
        self._invalidate()
        return z * scale

    def requirement(self, name: str, value: float, unit: str = "", description: str = "") -> ca.SX:
        """A requirement (NLP parameter) with its default value; returns its symbol."""
        if any(r.name == name for r in self.requirements):
            raise ProblemError(f"{self.name}: duplicate requirement {name}")
        r = ca.SX.sym(name)
        self.requirements.append(Requirement(name, float(value), unit, description))
        self._r.append(r)
        self._invalidate()
        return r

    def subject_to(self, name: str, expr, description: str = "", unit: str = "", scale: float = 1.0,
                   labels: list[str] | None = None, equality: bool = False) -> None:
        """Constraint group ``expr ≤ 0`` (or ``expr = 0`` with ``equality``), elementwise,
        [unit]; ``scale`` normalizes it for IPOPT."""
        expr = ca.SX(expr) if not isinstance(expr, ca.SX) else expr
        expr = ca.vec(expr)
        if any(g.name == name for g in self.groups):
            raise ProblemError(f"{self.name}: duplicate constraint {name}")
        labels = list(labels or ([] if expr.numel() == 1 else [str(i) for i in range(expr.numel())]))
        self.groups.append(ConstraintGroup(name, expr, description, unit, float(scale), labels, bool(equality)))
        self._invalidate()

    def minimize(self, expr, description: str = "", unit: str = "", scale: float = 1.0) -> None:
        self._f = expr
        self.objective_description = description
        self.objective_unit = unit
        self._objective_scale = float(scale)
        self._invalidate()

    def _invalidate(self):
        self._solvers = {}
        self._kkt = None

    # ------------------------------------------------------------- inspection
    def __str__(self) -> str:
        shown = [v for v in self.variables if v.report]
        lines = [f"DesignNLP '{self.name}'",
                 f"  minimize  {self.objective_description or 'f'} [{self.objective_unit}]",
                 f"  over ({len(self.variables)} variables, {len(self.variables) - len(shown)} of them internal)"]
        for v in shown:
            lines.append(f"    {v.name:<16} in {format_range(v.lower, v.upper, v.unit, 6)}  "
                         f"(start {format_quantity(v.initial, v.unit, 6)})")
        lines.append("  subject to")
        for g in self.groups:
            lines.append(f"    {g.name:<22} {g.size:>4} row(s) {'= ' if g.equality else '≤ '}0 [{g.unit}]  {g.description}")
        if self.requirements:
            lines.append("  requirements")
            for r in self.requirements:
                lines.append(f"    {r.name:<22} = {format_quantity(r.value, r.unit, 6):<14} {r.description}")
        return "\n".join(lines)

    def variable_names(self) -> list[str]:
        return [v.name for v in self.variables]

    def reported_names(self) -> list[str]:
        """Names of the design variables results report (``report=True``)."""
        return [v.name for v in self.variables if v.report]

    def requirement_names(self) -> list[str]:
        return [r.name for r in self.requirements]

    def _g(self):
        return ca.vertcat(*[g.expr / g.scale for g in self.groups]) if self.groups else ca.SX.zeros(0)

    def _row_groups(self) -> list[tuple[int, int]]:
        out = []
        for gi, g in enumerate(self.groups):
            out += [(gi, k) for k in range(g.size)]
        return out

    def _g_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lbg = np.concatenate([np.full(g.size, 0.0 if g.equality else -np.inf) for g in self.groups]) \
            if self.groups else np.zeros(0)
        return lbg, np.zeros_like(lbg)

    def _zr(self):
        return ca.vertcat(*self._z), (ca.vertcat(*self._r) if self._r else ca.SX.zeros(0))

    def functions(self) -> ca.Function:
        """Function(z, r) -> (f, g) of the scaled NLP (for tests and baselines)."""
        if "fg" not in self._solvers:
            z, r = self._zr()
            self._solvers["fg"] = ca.Function("design_fg", [z, r], [self._f / self._objective_scale, self._g()],
                                              ["z", "r"], ["f", "g"])
        return self._solvers["fg"]

    def evaluate(self, x: dict[str, float], requirements: dict[str, float] | None = None) -> dict[str, np.ndarray]:
        """Constraint groups g [unit] at physical variable values x (no solve)."""
        fg = self.functions()
        z = [x[v.name] / v.scale for v in self.variables]
        _, g = fg(z, self._requirement_vector(requirements))
        g = np.array(g).ravel()
        out, k = {}, 0
        for grp in self.groups:
            out[grp.name] = g[k: k + grp.size] * grp.scale
            k += grp.size
        return out

    # ---------------------------------------------------------------- solving
    def _opts(self, warm: bool):
        st = self.settings
        ipopt = {"print_level": st.print_level, "tol": st.tol, "max_iter": st.max_iter,
                 "sb": "yes", "acceptable_tol": st.tol * 100, "mumps_pivot_order": st.mumps_pivot_order}
        if warm:
            ipopt.update({"warm_start_init_point": "yes", "mu_init": st.warm_mu_init, "max_iter": st.warm_max_iter,
                          "warm_start_bound_push": st.warm_bound_push,
                          "warm_start_slack_bound_push": st.warm_bound_push,
                          "warm_start_mult_bound_push": st.warm_bound_push})
        return {"expand": st.expand, "print_time": False, "ipopt": ipopt}

    def _check(self):
        if self._f is None:
            raise ProblemError(f"{self.name}: no objective (call minimize)")
        if not self.variables:
            raise ProblemError(f"{self.name}: no design variables")

    def _solver(self, kind: str) -> ca.Function:
        """IPOPT instances, built on first use: "cold", "warm" (warm-start options), and the
        phase-1 problem "phase1" / "phase1_warm"."""
        if kind in self._solvers:
            return self._solvers[kind]
        self._check()
        z, r = self._zr()
        g = self._g()
        if kind.startswith("phase1"):
            ineq = [gi for gi, grp in enumerate(self.groups) if not grp.equality]
            s = ca.SX.sym("slack", len(ineq))
            slot = {gi: k for k, gi in enumerate(ineq)}
            rows = [g[i] - s[slot[gi]] if gi in slot else g[i] for i, (gi, _) in enumerate(self._row_groups())]
            prob = {"x": ca.vertcat(z, s), "p": r, "f": ca.sum1(s), "g": ca.vertcat(*rows) if rows else ca.SX.zeros(0)}
        else:
            prob = {"x": z, "p": r, "f": self._f / self._objective_scale, "g": g}
        self._solvers[kind] = ca.nlpsol(f"design_{kind}_{id(self)}", "ipopt", prob, self._opts(kind.endswith("warm")))
        return self._solvers[kind]

    def build(self) -> "DesignNLP":
        """Create the IPOPT solver (the warm-start and phase-1 twins are built on first use)."""
        self._solver("cold")
        return self

    def _requirement_vector(self, values: dict[str, float] | None) -> np.ndarray:
        vec = np.array([rq.value for rq in self.requirements], dtype=float)
        names = self.requirement_names()
        for k, v in (values or {}).items():
            if k not in names:
                raise UnknownName("requirement", k, names, where=self.name)
            vec[names.index(k)] = float(v)
        return vec

    def _bounds(self):
        lbx = np.array([v.lower / v.scale for v in self.variables])
        ubx = np.array([v.upper / v.scale for v in self.variables])
        return lbx, ubx

    def initial_point(self, initial: dict[str, float] | None = None) -> np.ndarray:
        """Scaled start z0 from the declared initial values, overridden by ``initial`` {name: value}."""
        names = self.variable_names()
        z0 = np.array([v.initial / v.scale for v in self.variables])
        for k, v in (initial or {}).items():
            if k not in names:
                raise UnknownName("variable", k, names, where=self.name)
            z0[names.index(k)] = v / self.variables[names.index(k)].scale
        lbx, ubx = self._bounds()
        return np.clip(z0, lbx, ubx)

    def _call(self, kind: str, rvec: np.ndarray, x0: np.ndarray, lam_x0=None, lam_g0=None):
        lbx, ubx = self._bounds()
        lbg, ubg = self._g_bounds()
        kw = {"x0": x0, "p": rvec, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
        if lam_x0 is not None:
            kw.update(lam_x0=lam_x0, lam_g0=lam_g0)
        solver = self._solver(kind)
        out = solver(**kw)
        return out, solver.stats()

    def _feasible(self, g: np.ndarray) -> bool:
        if not g.size:
            return True
        lbg, _ = self._g_bounds()
        eq = np.isfinite(lbg)
        viol = np.where(eq, np.abs(g), g)
        return float(np.max(viol)) <= 100 * self.settings.tol

    def _solution(self, out, stats, rvec: np.ndarray, dt: float) -> DesignSolution:
        z = np.array(out["x"]).ravel()
        g = np.array(out["g"]).ravel()
        lam_g = np.array(out["lam_g"]).ravel()
        lam_x = np.array(out["lam_x"]).ravel()
        lbx, ubx = self._bounds()
        status = "optimal" if (stats.get("success") and self._feasible(g)) else "not_converged"
        return DesignSolution(
            status=status, x=self._x_dict(z), objective=float(out["f"]) * self._objective_scale,
            constraints=self._group_max(g), active=self._active(z, g, lam_g, lam_x, lbx, ubx),
            requirements=dict(zip(self.requirement_names(), rvec.tolist())),
            iterations=int(stats.get("iter_count", -1)), time_s=dt,
            ipopt_status=str(stats.get("return_status", "")), z=z, lam_x=lam_x, lam_g=lam_g,
            lam_p=np.array(out["lam_p"]).ravel())

    def _mark_infeasible(self, sol: DesignSolution, ph: Phase1Result) -> DesignSolution:
        sol.status = "infeasible"
        sol.conflicts = ph.to_json()
        sol.phase1 = ph
        sol.objective = float("nan")
        return sol

    def solve(self, requirements: dict[str, float] | None = None, initial: dict[str, float] | None = None,
              diagnose: bool = True, warm: DesignSolution | None = None) -> DesignSolution:
        """Solve for the given requirement values (default: their declared values).

        initial: start values {variable: value} (default: the declared ones); warm: the
        solution for a neighbouring requirement set to warm-start from (see module docstring).
        If IPOPT does not reach a feasible optimum and ``diagnose``, the phase-1 problem
        names the conflicting constraints (status "infeasible") or, when it finds the
        requirements feasible, the solve is retried from its point and reported
        "not_converged" if that fails too.
        """
        rvec = self._requirement_vector(requirements)
        z0 = self.initial_point(initial)
        n = len(z0)
        t0 = time.perf_counter()
        spent = 0
        if warm is not None and warm.phase1 is not None and diagnose:
            ph = self.phase1(rvec, warm=warm.phase1)
            spent += ph.iterations
            if not ph.feasible and ph.converged:
                sol = self._mark_infeasible(self._phase1_solution(ph, rvec), ph)
                sol.iterations, sol.time_s = spent, time.perf_counter() - t0
                return sol
            out, stats = self._call("cold", rvec, ph.w[:n] if ph.converged else z0)
            used_warm = False
        elif warm is not None and warm.z is not None and warm.lam_g is not None:
            out, stats = self._call("warm", rvec, warm.z, warm.lam_x, warm.lam_g)
            used_warm = True
        else:
            out, stats = self._call("cold", rvec, z0)
            used_warm = False
        sol = self._solution(out, stats, rvec, 0.0)
        spent += sol.iterations
        if not sol.ok and diagnose:
            ph = self.phase1(rvec, z0=sol.z)
            spent += ph.iterations
            if not ph.feasible and ph.converged:
                sol = self._mark_infeasible(sol, ph)
            elif used_warm or ph.feasible:
                sol = self._solution(*self._call("cold", rvec, ph.w[:n] if ph.feasible else z0), rvec, 0.0)
                spent += sol.iterations
        sol.iterations, sol.time_s = spent, time.perf_counter() - t0
        return sol

    def _phase1_solution(self, ph: Phase1Result, rvec: np.ndarray) -> DesignSolution:
        z = ph.w[: len(self.variables)]
        _, g = self.functions()(z, rvec)
        return DesignSolution(status="infeasible", x=dict(ph.x), objective=float("nan"),
                              constraints=self._group_max(np.array(g).ravel()), active=[],
                              requirements=dict(zip(self.requirement_names(), rvec.tolist())),
                              iterations=ph.iterations, time_s=0.0, ipopt_status="phase-1: infeasible",
                              z=z)

    def phase1(self, rvec: np.ndarray, z0: np.ndarray | None = None, warm: Phase1Result | None = None) -> Phase1Result:
        """Solve the elastic problem at requirement vector ``rvec`` from ``z0`` (or warm-started
        from a neighbouring phase-1 result)."""
        st = self.settings
        n, n_s = len(self.variables), sum(1 for g in self.groups if not g.equality)
        fg = self.functions()
        lbx, ubx = self._bounds()
        lbg, ubg = self._g_bounds()
        lbw, ubw = np.concatenate([lbx, np.zeros(n_s)]), np.concatenate([ubx, np.full(n_s, np.inf)])
        if warm is not None:
            solver = self._solver("phase1_warm")
            out = solver(x0=warm.w, p=rvec, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg, lam_x0=warm.lam_x, lam_g0=warm.lam_g)
        else:
            z0 = self.initial_point() if z0 is None else np.clip(z0, lbx, ubx)
            _, g0 = fg(z0, rvec)
            g0 = np.array(g0).ravel()
            s0, slot = np.zeros(n_s), {}
            for gi, grp in enumerate(self.groups):
                if not grp.equality:
                    slot[gi] = len(slot)
            for i, (gi, _) in enumerate(self._row_groups()):
                if gi in slot:
                    s0[slot[gi]] = max(s0[slot[gi]], float(g0[i]), 0.0)
            solver = self._solver("phase1")
            out = solver(x0=np.concatenate([z0, s0]), p=rvec, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
        stats = solver.stats()
        w = np.array(out["x"]).ravel()
        z, s = w[:n], w[n:]
        lam_gw = np.array(out["lam_g"]).ravel()
        lam_xw = np.array(out["lam_x"]).ravel()
        _, g = fg(z, rvec)
        g = np.array(g).ravel()
        ineq = [grp for grp in self.groups if not grp.equality]
        needs = [{"name": grp.name, "slack": float(s[i] * grp.scale), "unit": grp.unit,
                  "description": grp.description}
                 for i, grp in enumerate(ineq) if s[i] > st.slack_tol]
        needy = {d["name"] for d in needs}
        partners = [a.to_json() for a in self._active(z, g, lam_gw, lam_xw[:n], lbx, ubx, only_multipliers=True)
                    if a.group not in needy]
        converged = bool(stats.get("success")) or str(stats.get("return_status")) == "Solved_To_Acceptable_Level"
        return Phase1Result(needs, partners, self._x_dict(z), w, lam_xw, lam_gw,
                            int(stats.get("iter_count", -1)), converged)

    def diagnose(self, rvec: np.ndarray, z0: np.ndarray | None = None) -> dict:
        """Phase-1 (elastic) problem: which constraint groups need slack, and against what."""
        return self.phase1(rvec, z0).to_json()

    # ------------------------------------------------------------ reporting
    def _x_dict(self, z: np.ndarray) -> dict[str, float]:
        return {v.name: float(z[i] * v.scale) for i, v in enumerate(self.variables)}

    def reported(self, x: dict[str, float]) -> dict[str, float]:
        """The reported design variables of a solution's ``x``."""
        return {n: x[n] for n in self.reported_names()}

    def _group_max(self, g: np.ndarray) -> dict[str, float]:
        out, k = {}, 0
        for grp in self.groups:
            rows = g[k: k + grp.size]
            out[grp.name] = float((np.max(np.abs(rows)) if grp.equality else np.max(rows)) * grp.scale)
            k += grp.size
        return out

    def _active(self, z, g, lam_g, lam_x, lbx, ubx, only_multipliers: bool = False) -> list[ActiveConstraint]:
        st = self.settings
        act = []
        lam_scale = max(1.0, float(np.max(np.abs(lam_g), initial=0.0)))
        for i, (gi, row) in enumerate(self._row_groups()):
            grp = self.groups[gi]
            if grp.equality:
                continue
            big_lam = abs(lam_g[i]) > 1e-6 * lam_scale and lam_g[i] > 0
            near = abs(g[i]) <= st.active_tol
            if big_lam or (near and not only_multipliers):
                label = f"{grp.name}[{grp.labels[row]}]" if grp.labels else grp.name
                mult = float(lam_g[i]) * self._objective_scale / grp.scale
                act.append(ActiveConstraint(label, grp.name, float(g[i] * grp.scale), mult, grp.unit))
        for i, v in enumerate(self.variables):
            if not (v.report or v.active_as):
                continue
            for side, bound, sign in (("lower", lbx[i], -1), ("upper", ubx[i], 1)):
                if not np.isfinite(bound):
                    continue
                at = abs(z[i] - bound) <= st.active_tol * max(1.0, abs(bound))
                lam_ok = sign * lam_x[i] > 1e-9
                if (at and not only_multipliers) or (at and lam_ok):
                    mult = float(abs(lam_x[i])) * self._objective_scale / v.scale
                    if v.active_as:
                        both = np.isfinite(lbx[i]) and np.isfinite(ubx[i])
                        label = (f"{v.active_as} {'≥' if side == 'lower' else '≤'} {format_quantity(bound * v.scale, v.unit, 6)}"
                                 if both else v.active_as)
                        act.append(ActiveConstraint(label, v.active_as.split("[")[0], float(z[i] - bound) * v.scale,
                                                    mult, v.unit))
                        continue
                    act.append(ActiveConstraint(f"{v.name} {'≥' if side == 'lower' else '≤'} {format_quantity(bound * v.scale, v.unit, 6)}",
                                                f"bound:{v.name}:{side}", float(z[i] - bound) * v.scale, mult, v.unit))
        return act

    # ---------------------------------------------------------- sensitivities
    def _kkt_function(self) -> ca.Function:
        """(z, r, λ_g) -> (H, ∇²_zr L, J_g, ∂g/∂r, ∂L/∂r), reusing the Hessian and gradient
        functions IPOPT's solver already generated (only the r-derivatives are new)."""
        if self._kkt is None:
            solver = self._solver("cold")
            hess, grad, jac = (solver.get_function(n) for n in ("nlp_hess_l", "nlp_grad", "nlp_jac_g"))
            z, r = self._zr()
            lam = ca.SX.sym("lam", self._g().numel())
            _, _, gz, gr = grad(z, r, 1.0, lam)
            H = hess(z, r, 1.0, lam)
            H = H + H.T - ca.diag(ca.diag(H))
            self._kkt = ca.Function("design_kkt", [z, r, lam],
                                    [H, ca.jacobian(gz, r), jac(z, r)[1], ca.jacobian(self._g(), r), gr])
        return self._kkt

    def _kkt_derivatives(self, solution: DesignSolution) -> tuple[np.ndarray, np.ndarray, bool]:
        """(dz*/dr [n × n_r], d f_scaled*/dr [n_r], regular) from the (sparse) KKT system at
        the optimum; ``regular`` is False when its reciprocal condition number is below the
        machine epsilon (degenerate active set), and least squares are used instead."""
        from scipy import linalg, sparse

        rvec = self._requirement_vector(solution.requirements)
        H, Hzr, Jg, Jgr, Lr = (v.sparse() for v in self._kkt_function()(solution.z, rvec, solution.lam_g))
        n, nr = len(solution.z), len(rvec)
        lam_g, lam_x = solution.lam_g, solution.lam_x
        lbg, _ = self._g_bounds()
        lbx, ubx = self._bounds()
        g = np.array(self.functions()(solution.z, rvec)[1]).ravel()
        # interior-point active-set identification: a row is active when its multiplier
        # exceeds its slack (scaled units), a bound when |μ| exceeds the distance to it
        A = np.flatnonzero(np.isfinite(lbg) | (lam_g > -g))
        dist = np.where(lam_x < 0, solution.z - lbx, ubx - solution.z)
        B = np.flatnonzero(np.abs(lam_x) > dist)
        E = sparse.csr_matrix((np.ones(len(B)), (np.arange(len(B)), B)), shape=(len(B), n))
        C = sparse.vstack([sparse.csr_matrix(Jg)[A], E])
        K = sparse.bmat([[H, C.T], [C, None]], format="csc")
        rhs = -np.vstack([Hzr.toarray().reshape(n, nr), sparse.csr_matrix(Jgr)[A].toarray().reshape(len(A), nr),
                          np.zeros((len(B), nr))])
        Kd = K.toarray()
        lu, piv = linalg.lu_factor(Kd, check_finite=False)
        rcond, _ = linalg.lapack.dgecon(lu, np.linalg.norm(Kd, 1), norm="1")
        regular = bool(rcond > np.finfo(float).eps)
        sol = linalg.lu_solve((lu, piv), rhs) if regular else np.linalg.lstsq(Kd, rhs, rcond=None)[0]
        return sol[:n], Lr.toarray().ravel(), regular

    def sensitivities(self, solution: DesignSolution, names: list[str] | None = None) -> dict[str, dict]:
        """How the optimum moves with each requirement r, from the KKT system (module docstring).

        Per requirement: ``dx_dr`` {reported variable: dx*/dr}, ``elasticity`` {variable:
        (r/x*) dx*/dr} (dimensionless), ``dobjective_dr`` = ∂L/∂r and ``dobjective_dr_multiplier``
        = −λ_p from IPOPT (the same number when the solve converged), ``method`` "kkt"
        (``kkt-degenerate`` when the KKT matrix is singular and least squares were used).
        """
        all_names = self.requirement_names()
        names = names or all_names
        for n in names:
            if n not in all_names:
                raise UnknownName("requirement", n, all_names, where=self.name)
        if not solution.ok or not all_names:
            return {}
        dz, df, regular = self._kkt_derivatives(solution)
        scale = np.array([v.scale for v in self.variables])
        shown = [i for i, v in enumerate(self.variables) if v.report]
        out = {}
        for n in names:
            j = all_names.index(n)
            r0 = solution.requirements[n]
            dx = {self.variables[i].name: float(dz[i, j] * scale[i]) for i in shown}
            out[n] = {"value": r0, "dx_dr": dx, "elasticity": _elasticities(dx, solution.x, r0),
                      "dobjective_dr": float(df[j]) * self._objective_scale,
                      "dobjective_dr_multiplier": (-float(solution.lam_p[j]) * self._objective_scale
                                                   if solution.lam_p is not None else None),
                      "method": "kkt" if regular else "kkt-degenerate"}
        return out

    def sensitivities_by_resolve(self, solution: DesignSolution, names: list[str] | None = None,
                                 rel_step: float = 1e-3) -> dict[str, dict]:
        """The same quantities by central differences of warm-started re-solves at r(1 ± h)
        (a check of :meth:`sensitivities`; costs two solves per requirement)."""
        names = names or self.requirement_names()
        out = {}
        for n in names:
            r0 = solution.requirements[n]
            h = rel_step * max(abs(r0), 1e-12)
            sols = [self.solve({**solution.requirements, n: r0 + sgn * h}, warm=solution, diagnose=False)
                    for sgn in (1.0, -1.0)]
            if not all(s.ok for s in sols):
                out[n] = {"status": "re-solve failed near this requirement value"}
                continue
            dx = {v: (sols[0].x[v] - sols[1].x[v]) / (2 * h) for v in self.reported_names()}
            out[n] = {"value": r0, "dx_dr": dx, "elasticity": _elasticities(dx, solution.x, r0),
                      "dobjective_dr": (sols[0].objective - sols[1].objective) / (2 * h), "method": "re-solve"}
        return out


def _elasticities(dx: dict[str, float], x: dict[str, float], r0: float) -> dict[str, float | None]:
    return {v: (d * r0 / x[v]) if abs(x[v]) > 1e-300 else None for v, d in dx.items()}
