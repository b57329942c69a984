"""Link-length design NLPs on closed chains (one engine, two problems).

Decision variables: a subset of the model's placement parameters (link lengths, within
printable / adjustable bounds) and, per evaluated posture k, internal unknowns tied to them by
equalities (:mod:`exo_opt.design.linkage`):

    r(q_k, p) = 0                                   loop closure (the full tree configuration q_k)
    [S_a, J_cᵀ](q_k, p) (τ_k, λ_k) + Q(q_k) = 0     quasi-static equilibrium (actuator torques τ_k,
                                                    loop forces λ_k)
    J_sᵀJ_s(q_k, p) − σ² I − L_k D_k L_kᵀ = 0       distance from singularity σ_min(J_s) ≥ σ

so every posture-wise quantity is an explicit, sparse expression (no symbolic determinant or
linear solve) and IPOPT sees the mechanism's structure.

* :class:`ExoFingLinkDesign` (ExoFing sec. 3.2): for fingers of 80–120 % of nominal, along the
  flexion (MCP from ``mcp_start`` to ``mcp_end`` at Chebyshev–Lobatto fractions, which put
  samples at both ends of the motion where the toggle and the spring torques peak), the
  mechanism closes, reaches a PIP+DIP flexion range ``pip_dip_rom``, keeps
  σ_min(J_s) ≥ ``sigma_min`` (away from the four-bar toggle) and minimizes the peak motor
  torque against torsional springs (50 N·mm/deg) at PIP and DIP. After the solve,
  :meth:`ExoFingLinkDesign.dense_check` closes the optimized mechanism between the samples
  (independent coordinates interpolated) with the closure engine and reports σ_min and the
  peak torque there.
* :class:`FingerLinkDesign` (Agarwal 2015 sec. 3.4, adjustable links): for a given finger,
  maximize the MCP + PIP range of motion between an extended and a flexed posture, each within
  every joint limit, with MCP and PIP reaction forces under the task load below ``force_max``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from exo_opt.model.closure import ClosureSolver
from exo_opt.errors import ClosureError, ProblemError, UnknownName
from exo_opt.model.system import System
from exo_opt.design.linkage import SymbolicStatics
from exo_opt.design.nlp import BuildsNLP, DesignNLP, NLPSettings
from exo_opt.design.result import DesignResult


class _LinkDesignBase(BuildsNLP):
    """Shared machinery: design parameters as variables, postures as closed configurations."""

    kind = ""

    def __init__(self, system: System, design: list[str], bounds: dict | None = None,
                 name: str = "", settings: NLPSettings | None = None):
        self.system = system
        for n in design:
            if n not in system.parameter_names:
                raise UnknownName("parameter", n, system.parameter_names, where=f"{name}: design")
        self.design = list(design)
        self.bounds = {n: (float(system.p_lower[system.parameter_index(n)]), float(system.p_upper[system.parameter_index(n)]))
                       for n in design}
        for n, b in (bounds or {}).items():
            if n not in self.design:
                raise UnknownName("design parameter", n, self.design, where=f"{name}: bounds")
            if not b[0] < b[1]:
                raise ProblemError(f"{name}: bounds of {n} must satisfy lower < upper; got {b}")
            self.bounds[n] = (float(b[0]), float(b[1]))
        self.name = name
        self.settings = settings or NLPSettings(tol=1e-8, max_iter=500)
        self.statics = SymbolicStatics(system)
        self.nlp: DesignNLP | None = None

    def _parameters(self, nlp: DesignNLP):
        """p as a list of SX: nominal values with the design variables substituted."""
        sysm = self.system
        p = [ca.SX(v) for v in sysm.p_nominal]
        for n in self.design:
            lo, hi = self.bounds[n]
            p[sysm.parameter_index(n)] = nlp.variable(
                n, lo, hi, initial=float(np.clip(sysm.p_nominal[sysm.parameter_index(n)], lo, hi)), unit="m", scale=0.01)
        return p

    def parameter_values(self, design: dict[str, float] | None = None, extra: dict[str, float] | None = None) -> np.ndarray:
        """Numeric p: nominal, with design values and extra (e.g. finger size) substituted."""
        sysm = self.system
        p = sysm.p_nominal.copy()
        for n, v in {**(design or {}), **(extra or {})}.items():
            if n in sysm.parameter_names:
                p[sysm.parameter_index(n)] = v
        return p

    def _posture(self, nlp: DesignNLP, tag: str, p_list, q0: np.ndarray, free: set[int] | None = None):
        """Configuration variables q (nq) with closure equalities and joint-limit bounds."""
        sysm = self.system
        q = []
        for k, nm in enumerate(sysm.coordinate_names):
            lo, hi = float(sysm.lower[k]), float(sysm.upper[k])
            limit = f"joint_limit[{tag}.{nm}]"
            if free and k in free:
                lo, hi, limit = -np.pi, np.pi, ""
            prismatic = sysm.joint_kinds[k] == "prismatic"
            q.append(nlp.variable(f"q[{tag}].{nm}", lo, hi, initial=float(q0[k]), unit="m" if prismatic else "rad",
                                  scale=0.01 if prismatic else 1.0, report=False, active_as=limit))
        q = ca.vertcat(*q)
        p = ca.vertcat(*p_list)
        nlp.subject_to(f"closure[{tag}]", self.statics.residual(q, p), "loop residual = 0", "m|rad",
                       scale=1e-3, equality=True)
        return q, p

    def _equilibrium(self, nlp: DesignNLP, tag: str, q, p, load, start: np.ndarray):
        """Actuator torques τ [N·m] and loop forces λ as unknowns of the equilibrium equality."""
        n_a = len(self.statics.i_act)
        xs = []
        for i, v0 in enumerate(start):
            nm = f"tau[{tag}].{i}" if i < n_a else f"lambda[{tag}].{i - n_a}"
            xs.append(nlp.variable(nm, -np.inf, np.inf, initial=float(v0), scale=max(abs(float(v0)), 1e-2), report=False))
        x = ca.vertcat(*xs)
        nlp.subject_to(f"equilibrium[{tag}]", self.statics.equilibrium_residual(q, p, load, x),
                       "S_aᵀτ + J_cᵀλ + Q = 0", "N·m|N", scale=1e-2, equality=True)
        return x[:n_a], x[n_a:]

    def _margin(self, nlp: DesignNLP, tag: str, q, p, sigma, start: np.ndarray):
        """σ_min(J_s) ≥ sigma through the lifted LDLᵀ factors (equality + pivots d ≥ 0)."""
        piv = set(self.statics.pivot_index())
        l_vars = [nlp.variable(f"{'d' if i in piv else 'L'}[{tag}].{i}", 0.0 if i in piv else -np.inf, np.inf,
                               initial=float(v0), scale=0.1, report=False,
                               active_as=f"singularity[{tag}]" if i in piv else "")
                  for i, v0 in enumerate(start)]
        Js = self.statics.scaled_dependent_jacobian(q, p)
        nlp.subject_to(f"singularity[{tag}]", self.statics.margin_residual(Js, sigma, ca.vertcat(*l_vars)),
                       "J_sᵀJ_s − σ²I = L D Lᵀ, D ≥ 0 (σ_min(J_s) ≥ sigma_min)", "", scale=1e-2, equality=True)

    def sigma_min(self, q: np.ndarray, p: np.ndarray) -> float:
        """Smallest singular value of the scaled dependent Jacobian J_s at numeric q, p."""
        return float(np.linalg.svd(np.array(self.statics.scaled_dependent_jacobian(q, p)), compute_uv=False)[-1])

    def _close(self, q_ind: np.ndarray, guess: np.ndarray, p: np.ndarray, solver: ClosureSolver | None = None) -> np.ndarray:
        sysm = self.system
        saved = sysm.p.copy()
        try:
            sysm.set_parameters(p)
            return (solver or ClosureSolver(sysm)).solve(q_ind, guess, check_singular=False).q
        finally:
            sysm.set_parameters(saved)

    def design_values(self, sol) -> dict[str, float]:
        return {n: sol.x[n] for n in self.design}

    def joint_load(self, torques: dict[int, object]):
        """Generalized load Q = −τ at the given tree coordinates {index: τ [N·m]} (CasADi when
        any τ is symbolic, numpy otherwise); the equilibrium is S_aᵀτ_a + J_cᵀλ = −Q."""
        symbolic = any(isinstance(v, (ca.SX, ca.MX)) for v in torques.values())
        load = ca.SX.zeros(self.system.nq) if symbolic else np.zeros(self.system.nq)
        for i, v in torques.items():
            load[i] = -v
        return load

    def __str__(self) -> str:
        return str(self.nlp or self.build())


def lobatto(n: int) -> np.ndarray:
    """Chebyshev–Gauss–Lobatto fractions (1 − cos(πk/(n−1)))/2, k = 0..n−1, in [0, 1]."""
    return 0.5 * (1.0 - np.cos(np.pi * np.arange(n) / (n - 1)))


@dataclass
class ExoFingRequirements:
    """mcp_start, mcp_end [rad]: MCP flexion range to cover; pip_dip_rom [rad]: increase of
    θ_PIP + θ_DIP (= θ_FT − θ_MCP, the fingertip orientation relative to the proximal phalanx)
    over the motion; sigma_min: bound on σ_min of the scaled dependent Jacobian (distance
    from singularity, dimensionless); spring [N·m/rad] at PIP and DIP (50 N·mm/deg =
    2.865 N·m/rad); sizes: finger size factors; samples per size; input_path: the seed's
    (δ, β) start and end [rad] used for the initial postures."""

    mcp_start: float = 0.15
    mcp_end: float = 1.20
    pip_dip_rom: float = 0.35
    sigma_min: float = 0.05
    spring: float = 50e-3 * 180.0 / np.pi
    sizes: list[float] = field(default_factory=lambda: [0.8, 1.0, 1.2])
    samples: int = 4
    input_path: tuple = ((0.9425, 0.3386), (0.6021, 0.0593))


class ExoFingLinkDesign(_LinkDesignBase):
    kind = "exofing_link_design"

    def __init__(self, system: System, design: list[str] | None = None, req: ExoFingRequirements | None = None,
                 bounds: dict | None = None, finger: tuple[str, ...] = ("l_prox", "l_mid"),
                 name: str = "exofing_link_design", settings: NLPSettings | None = None):
        super().__init__(system, design or ["l_D0D", "l_DE", "l_EA2", "l_B0B", "l_A0A", "l_AB"], bounds, name, settings)
        self.req = req or ExoFingRequirements()
        for n in finger:
            if n not in system.parameter_names:
                raise UnknownName("parameter", n, system.parameter_names, where=f"{name}: finger")
        self.finger = list(finger)
        for s in self.req.sizes:
            if not 0.8 - 1e-9 <= s <= 1.2 + 1e-9:
                raise ProblemError(f"{name}: finger size {s} outside 0.8–1.2 of nominal")
        if self.req.samples < 2:
            raise ProblemError(f"{name}: samples must be >= 2")
        if not self.req.mcp_start < self.req.mcp_end:
            raise ProblemError(f"{name}: need mcp_start < mcp_end; got {self.req.mcp_start}, {self.req.mcp_end} rad")
        self.i_mcp, self.i_pip, self.i_dip = (int(i) for i in system.indices(["mcp", "pip", "dip"]))

    def size_parameters(self, s: float) -> dict[str, float]:
        """Finger-length parameters [m] of finger size factor s."""
        sysm = self.system
        return {n: s * float(sysm.p_nominal[sysm.parameter_index(n)]) for n in self.finger}

    def mcp_targets(self, req: dict | None = None) -> np.ndarray:
        """MCP angle [rad] of each sample along the flexion (Lobatto fractions)."""
        r = {"mcp_start": self.req.mcp_start, "mcp_end": self.req.mcp_end, **(req or {})}
        return r["mcp_start"] + lobatto(self.req.samples) * (r["mcp_end"] - r["mcp_start"])

    def initial_postures(self, size: float, n_path: int = 24, p: np.ndarray | None = None) -> np.ndarray:
        """Closed configurations of the nominal design at the MCP targets: the seed's input path
        closed densely, then re-closed at the (δ, β) whose MCP matches each target. ``p``
        (numeric parameters) replaces the nominal design with finger size ``size``."""
        sysm = self.system
        if p is None:
            p = self.parameter_values(extra=self.size_parameters(size))
        (d0, b0), (d1, b1) = self.req.input_path
        guess = sysm.q_reference.copy()
        path_q = []
        solver = ClosureSolver(sysm)
        try:
            for t in np.linspace(0.0, 1.0, n_path):
                guess = self._close(np.array([d0 + t * (d1 - d0), b0 + t * (b1 - b0)]), guess, p, solver)
                path_q.append(guess.copy())
        except ClosureError:
            raise ProblemError(f"{self.name}: the nominal design does not close for finger size {size} "
                               f"along the input path; no initial guess") from None
        path_q = np.array(path_q)
        mcp = path_q[:, self.i_mcp]
        i_ind = solver.i_ind
        Q = []
        for target in self.mcp_targets():
            k = int(np.clip(np.searchsorted(mcp, target), 1, n_path - 1))
            w = float(np.clip((target - mcp[k - 1]) / (mcp[k] - mcp[k - 1]), -0.5, 1.5))
            qi = (1 - w) * path_q[k - 1, i_ind] + w * path_q[k, i_ind]
            Q.append(self._close(qi, path_q[k], p, solver))
        return np.array(Q)

    def _load(self, q, k_s):
        """Torsional springs at PIP and DIP: τ = k_s θ."""
        return self.joint_load({self.i_pip: k_s * q[self.i_pip], self.i_dip: k_s * q[self.i_dip]})

    def motion_requirements(self, nlp: DesignNLP) -> tuple:
        """The requirement parameters of the flexion task, in this order: MCP start and end
        [rad], PIP+DIP range [rad], smallest σ_min(J_s) [-], PIP/DIP spring [N·m/rad]."""
        rq = self.req
        return (nlp.requirement("mcp_start", rq.mcp_start, "rad", "MCP flexion at the start of the motion"),
                nlp.requirement("mcp_end", rq.mcp_end, "rad", "MCP flexion to reach"),
                nlp.requirement("pip_dip_rom", rq.pip_dip_rom, "rad", "PIP+DIP flexion range to reach"),
                nlp.requirement("sigma_min", rq.sigma_min, "", "distance from singularity σ_min(J_s)"),
                nlp.requirement("spring", rq.spring, "N·m/rad", "torsional spring at PIP and DIP"))

    def build(self) -> DesignNLP:
        sysm, rq = self.system, self.req
        nlp = DesignNLP(self.name, self.settings)
        mcp_start, mcp_end, pd_rom, sigma, k_s = self.motion_requirements(nlp)
        free = {k for k, nm in enumerate(sysm.coordinate_names) if nm not in sysm.roles["limb"]}
        fractions = lobatto(rq.samples)
        starts = {s: self.initial_postures(s) for s in rq.sizes}
        p_list = self._parameters(nlp)
        taus, peak_guess = [], 0.0
        for s in rq.sizes:
            pl = list(p_list)
            for n, v in self.size_parameters(s).items():
                pl[sysm.parameter_index(n)] = ca.SX(v)
            p_num = self.parameter_values(extra=self.size_parameters(s))
            fts = []
            for k, q0 in enumerate(starts[s]):
                tag = f"{s:g}:{k}"
                q, p = self._posture(nlp, tag, pl, q0, free)
                nlp.subject_to(f"mcp_path[{tag}]", q[self.i_mcp] - (mcp_start + fractions[k] * (mcp_end - mcp_start)),
                               "MCP on the flexion path", "rad", scale=1e-2, equality=True)
                self._margin(nlp, tag, q, p, sigma,
                             self.statics.margin_start(np.array(self.statics.scaled_dependent_jacobian(q0, p_num)), rq.sigma_min))
                x0 = self.statics.equilibrium_numeric(q0, p_num, self._load(q0, rq.spring))
                tau, _ = self._equilibrium(nlp, tag, q, p, self._load(q, k_s), x0)
                taus.append(tau)
                fts.append(q[self.i_pip] + q[self.i_dip])
                peak_guess = max(peak_guess, float(np.max(np.abs(x0[: len(self.statics.i_act)]))))
            nlp.subject_to(f"pip_dip_rom[{s:g}]", pd_rom - (fts[-1] - fts[0]), "PIP+DIP flexion range ≥ pip_dip_rom", "rad")
        t = nlp.variable("peak_motor_torque", 0.0, 100.0, initial=peak_guess, unit="N·m", scale=0.1)
        tau = ca.vertcat(*taus)
        labels = [f"{s:g}:{k}.{a}" for s in rq.sizes for k in range(rq.samples) for a in sysm.roles["actuated"]]
        nlp.subject_to("motor_torque+", tau - t, "motor torque ≤ peak", "N·m", scale=0.1, labels=labels)
        nlp.subject_to("motor_torque-", -tau - t, "−motor torque ≤ peak", "N·m", scale=0.1, labels=labels)
        nlp.minimize(t, "peak motor torque over sizes and flexion (quasi-static, PIP/DIP springs)", "N·m", scale=0.1)
        self.nlp = nlp.build()
        return self.nlp

    def _torque_and_margin(self, q: np.ndarray, p: np.ndarray) -> tuple[float, float]:
        x = self.statics.equilibrium_numeric(q, p, self._load(q, self.req.spring))
        return float(np.max(np.abs(x[: len(self.statics.i_act)]))), self.sigma_min(q, p)

    def nominal_report(self) -> dict:
        """Peak motor torque [N·m] and min σ_min(J_s) of the nominal (seed) design on the
        initial postures."""
        peak, smin = 0.0, np.inf
        for s in self.req.sizes:
            p = self.parameter_values(extra=self.size_parameters(s))
            for q in self.initial_postures(s):
                t, sg = self._torque_and_margin(q, p)
                peak, smin = max(peak, t), min(smin, sg)
        return {"peak_motor_torque": peak, "min_sigma": smin}

    def postures(self, sol) -> dict[float, np.ndarray]:
        """Optimized configurations per finger size (samples × nq)."""
        names = self.system.coordinate_names
        return {s: np.array([[sol.x[f"q[{s:g}:{k}].{c}"] for c in names] for k in range(self.req.samples)])
                for s in self.req.sizes}

    def dense_check(self, sol, between: int = 6) -> dict:
        """Close the optimized mechanism between the samples (independent coordinates linearly
        interpolated, ``between`` points per interval) with the closure engine; per size the
        min σ_min(J_s), the peak motor torque [N·m] and whether every point closed."""
        sysm = self.system
        solver = ClosureSolver(sysm)
        out = {}
        for s, Q in self.postures(sol).items():
            p = self.parameter_values(self.design_values(sol), self.size_parameters(s))
            peak, smin, closed, guess = 0.0, np.inf, True, Q[0]
            for k in range(len(Q) - 1):
                for w in np.linspace(0.0, 1.0, between, endpoint=False)[1:]:
                    qi = (1 - w) * Q[k, solver.i_ind] + w * Q[k + 1, solver.i_ind]
                    try:
                        guess = self._close(qi, guess, p, solver)
                    except ClosureError:
                        closed = False
                        continue
                    t, sg = self._torque_and_margin(guess, p)
                    peak, smin = max(peak, t), min(smin, sg)
            for q in Q:
                t, sg = self._torque_and_margin(q, p)
                peak, smin = max(peak, t), min(smin, sg)
            out[f"{s:g}"] = {"min_sigma": smin, "peak_motor_torque": peak, "closed": closed}
        return out

    def run(self, options=None) -> DesignResult:
        nlp = self.nlp or self.build()
        req = (options.requirements if options is not None else None) or None
        sol = nlp.solve(req)
        details = {"nominal_design": {**{n: float(self.system.p_nominal[self.system.parameter_index(n)]) for n in self.design},
                                      **self.nominal_report()},
                   "sizes": self.req.sizes, "samples": self.req.samples,
                   "mcp_targets": self.mcp_targets(sol.requirements).tolist()}
        notes = []
        if sol.ok:
            details["postures"] = {f"{s:g}": Q.tolist() for s, Q in self.postures(sol).items()}
            details["between_samples"] = chk = self.dense_check(sol)
            sigma = sol.requirements["sigma_min"]
            for s, v in chk.items():
                if not v["closed"]:
                    notes.append(f"size {s}: the optimized mechanism does not close everywhere between the samples")
                elif v["min_sigma"] < sigma * (1 - 1e-3):
                    notes.append(f"size {s}: between the samples σ_min drops to {v['min_sigma']:.4f} < sigma_min "
                                 f"{sigma:.4f}; use more samples")
        params = {**self.design_values(sol), "peak_motor_torque": sol.x["peak_motor_torque"]}
        sens = nlp.sensitivities(sol)
        return DesignResult(self.kind, self.name, sol, nlp, params, sens, details,
                            [lambda d: self.figures(d, sol)], notes=notes)

    def figures(self, out_dir, sol):
        from exo_opt.design.plots import linkage_figures

        return linkage_figures(self, sol, out_dir)


@dataclass
class FingerLinkRequirements:
    """Finger load at the two postures [N·m] (MCP, PIP), reaction-force bound [N] at MCP and
    PIP, DIP/PIP coupling ratio."""

    tau_mcp: float = 0.2
    tau_pip: float = 0.05
    force_max: float = 12.5
    dip_ratio: float = 2.0 / 3.0


class FingerLinkDesign(_LinkDesignBase):
    kind = "finger_link_design"
    POSTURES = ("extended", "flexed")

    def __init__(self, system: System, design: list[str] | None = None, req: FingerLinkRequirements | None = None,
                 bounds: dict | None = None, reaction_loops: dict | None = None,
                 name: str = "finger_link_design", settings: NLPSettings | None = None):
        super().__init__(system, design or ["l_BC", "l_CE", "l_EF"], bounds, name, settings)
        self.req = req or FingerLinkRequirements()
        self.reaction_loops = reaction_loops or {"mcp": "mcp_loop", "pip": "pip_loop"}
        names = [lp.name for lp in system.loops]
        for j, lp in self.reaction_loops.items():
            if lp not in names:
                raise UnknownName("loop", lp, names, where=f"{name}: reaction_loops.{j}")

    def initial_postures(self) -> dict[str, np.ndarray]:
        sysm = self.system
        solver = ClosureSolver(sysm, independent=sysm.roles["limb"])
        out = {}
        for tag, th in (("extended", [0.05, 0.05]), ("flexed", [0.9, 0.6])):
            qi = np.array([th[0], th[1], self.req.dip_ratio * th[1]])
            out[tag] = solver.solve(qi, sysm.q_reference, check_singular=False).q
        return out

    def _load(self, tm, tp):
        """Finger loads τ_MCP, τ_PIP [N·m]."""
        i_mcp, i_pip = (int(i) for i in self.system.indices(["mcp", "pip"]))
        return self.joint_load({i_mcp: tm, i_pip: tp})

    def build(self) -> DesignNLP:
        sysm, rq = self.system, self.req
        nlp = DesignNLP(self.name, self.settings)
        tm = nlp.requirement("tau_mcp", rq.tau_mcp, "N·m", "finger MCP load")
        tp = nlp.requirement("tau_pip", rq.tau_pip, "N·m", "finger PIP load")
        fmax = nlp.requirement("force_max", rq.force_max, "N", "MCP/PIP reaction-force bound")
        p_list = self._parameters(nlp)
        i_mcp, i_pip, i_dip = (int(i) for i in sysm.indices(["mcp", "pip", "dip"]))
        Q0 = self.initial_postures()
        qs = {}
        for tag in self.POSTURES:
            q, p = self._posture(nlp, tag, p_list, Q0[tag])
            qs[tag] = q
            nlp.subject_to(f"dip_coupling[{tag}]", q[i_dip] - rq.dip_ratio * q[i_pip], "θ_DIP = ratio θ_PIP", "rad",
                           scale=1e-2, equality=True)
            x0 = self.statics.equilibrium_numeric(Q0[tag], sysm.p_nominal, self._load(rq.tau_mcp, rq.tau_pip))
            _, lam = self._equilibrium(nlp, tag, q, p, self._load(tm, tp), x0)
            forces = self.statics.loop_forces(lam)
            for j, lp in self.reaction_loops.items():
                nlp.subject_to(f"reaction_{j}[{tag}]", forces[lp] - fmax, f"{j.upper()} reaction force ≤ force_max", "N", scale=1.0)
        rom = (qs["flexed"][i_mcp] - qs["extended"][i_mcp]) + (qs["flexed"][i_pip] - qs["extended"][i_pip])
        nlp.minimize(-rom, "−(MCP ROM + PIP ROM)", "rad")
        self.nlp = nlp.build()
        return self.nlp

    def run(self, options=None) -> DesignResult:
        nlp = self.nlp or self.build()
        req = (options.requirements if options is not None else None) or None
        sol = nlp.solve(req)
        sysm = self.system
        params = self.design_values(sol)
        details = {}
        if sol.ok:
            for tag in self.POSTURES:
                details[tag] = {j: sol.x[f"q[{tag}].{j}"] for j in ("mcp", "pip", "dip")}
            details["rom"] = {j: details["flexed"][j] - details["extended"][j] for j in ("mcp", "pip")}
            params.update({f"rom_{j}": v for j, v in details["rom"].items()})
        details["nominal_design"] = {n: float(sysm.p_nominal[sysm.parameter_index(n)]) for n in self.design}
        sens = nlp.sensitivities(sol)
        return DesignResult(self.kind, self.name, sol, nlp, params, sens, details,
                            [lambda d: self.figures(d, sol)],
                            parameter_units={f"rom_{j}": "rad" for j in ("mcp", "pip")})

    def figures(self, out_dir, sol):
        from exo_opt.design.plots import linkage_figures

        return linkage_figures(self, sol, out_dir)
