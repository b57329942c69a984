"""Finger SEA spring sizing (Agarwal 2015 sec. 6): choose k_MCP, k_PIP, then a catalogue spring.

Torque demand. A rehabilitation task moves the finger sinusoidally (MCP, PIP; DIP coupled to
PIP, θ_DIP = c θ_PIP) at frequency f while the device adds sinusoidal assistive torques
τ_d = A sin(2πft + φ) + μ (Agarwal eq. 18) on top of overcoming the passive tissue torque
(eq. 14, :mod:`exo_opt.human.passive_torque`). The finger-joint torques the device must apply
are τ_f = τ_d − τ_passive(θ). Through the coupled dynamics (eq. 13, configuration-dependent
Coriolis terms neglected as in the seed)

    τ_j = M_a(q) q̈_a + B_j q̇_a + J_aᵀ τ_f ,     J_a = ∂θ/∂q_a

with the closed-chain map and J_a from :class:`~exo_opt.model.kinematics.ClosedChain` (limb angles
as independent coordinates) and :class:`~exo_opt.model.statics.Statics` (τ_a = J_aᵀ τ_f by virtual
work), M_a = Tᵀ M T the closed-chain inertia from Pinocchio's CRBA projected by the tangent
map T, and B_j a viscous damping of the exo joints (Bowden cable, seed sec. 6.1).

Sizing NLP (variables k_MCP, k_PIP [N/m]; the Bowden-cable SEA of
:class:`~exo_opt.actuators.BowdenSEA` with the spring rate as the design variable:
φ_τ = τ / (2 k r_s r_m) the spring-deflection motor angle, d = τ / (2 k r_s) the spring
compression):

    minimize   Σ_j (φ_τ,j(peak) / φ_max)²                 (smaller motor angle = higher bandwidth)
    s.t.       s·|τ_j(t_i)| / (2 k_j r_s r_m) ≤ φ_max      ∀ samples  (±60°, bidirectional control)
               φ_min ≤ s·τ̂_j / (2 k_j r_s r_m)                      (≥ 20°: torque resolution)
               s·τ̂_j / (2 k_j r_s) ≤ d_max                          (spring travel in the housing)

with τ̂_j the peak demand and s a torque-scale requirement (1 = the task). Then each joint snaps
to the stiffest catalogue spring that satisfies the same constraints with its own rate and
travel (:mod:`exo_opt.design.catalogue`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from exo_opt.actuators import BowdenSEA
from exo_opt.model.closure import ClosureSolver
from exo_opt.errors import ProblemError
from exo_opt.config import format_quantity, format_range
from exo_opt.human.passive_torque import PassiveJointTorque, finger_passive_torques
from exo_opt.model.kinematics import ClosedChain
from exo_opt.model.statics import Statics
from exo_opt.model.system import System
from exo_opt.design.catalogue import SpringCatalogue
from exo_opt.design.nlp import BuildsNLP, DesignNLP, NLPSettings
from exo_opt.design.result import DesignResult

JOINTS = ("MCP", "PIP")
#: Agarwal 2015 sec. 6.2: the stiffness values chosen for the prototype [N/m]
SEED_STIFFNESS = {"MCP": 2816.0, "PIP": 744.0}


@dataclass
class FingerTask:
    """Rehabilitation task: finger motion θ_x(t) = mean_x − amplitude_x cos(2πft) [rad] and
    assistive torques τ_d,x(t) = A_x sin(2πft + φ_x) + μ_x [N·m] (Agarwal eq. 18).

    dip_ratio: θ_DIP = dip_ratio · θ_PIP (anatomical coupling); damping: viscous damping of
    the two exo joints [N·m·s/rad]; samples per period.
    """

    frequency: float = 0.5
    samples: int = 64
    motion_mean: dict = field(default_factory=lambda: {"mcp": 0.44, "pip": 0.39})
    motion_amplitude: dict = field(default_factory=lambda: {"mcp": 0.35, "pip": 0.31})
    torque_amplitude: dict = field(default_factory=lambda: {"mcp": 0.15, "pip": 0.03})
    torque_mean: dict = field(default_factory=lambda: {"mcp": 0.0, "pip": 0.0})
    torque_phase: dict = field(default_factory=lambda: {"mcp": 0.0, "pip": 0.0})
    dip_ratio: float = 2.0 / 3.0
    damping: tuple[float, float] = (0.005, 0.005)

    def validate(self) -> None:
        if not self.frequency > 0 or self.samples < 8:
            raise ProblemError(f"task needs frequency > 0 Hz and samples >= 8; got {self.frequency}, {self.samples}")


@dataclass
class SEAGeometry:
    """Pulley radii [m] (motor r_m, joint r_s), motor-angle window at peak torque [rad],
    spring travel available in the housing [m], joint-angle sensor noise [rad]."""

    r_s: float = 0.010
    r_m: float = 0.006
    phi_min: float = float(np.radians(20.0))
    phi_max: float = float(np.radians(60.0))
    max_deflection: float = 0.006
    joint_angle_noise: float = float(np.radians(0.05))
    k_bounds: tuple[float, float] = (50.0, 2.0e4)

    def actuator(self, k) -> BowdenSEA:
        """The joint's Bowden-cable SEA with spring rate k [N/m] (a number or a CasADi symbol)."""
        return BowdenSEA(self.r_m, self.r_s, k)

    def validate(self) -> None:
        if not (self.r_s > 0 and self.r_m > 0 and self.max_deflection > 0):
            raise ProblemError("pulley radii and max_deflection must be positive")
        if not 0 < self.phi_min < self.phi_max:
            raise ProblemError(f"need 0 < phi_min < phi_max; got {self.phi_min}, {self.phi_max} rad")
        if not 0 < self.k_bounds[0] < self.k_bounds[1]:
            raise ProblemError(f"k bounds {self.k_bounds} must satisfy 0 < lower < upper")


@dataclass
class TorqueDemand:
    """Sampled task: t [s], θ limb angles (n×3), q full configurations, τ_f finger torques
    (n×2), τ_exo exo-joint torques (n×2), with the dynamic and static parts."""

    t: np.ndarray
    theta: np.ndarray
    Q: np.ndarray
    tau_finger: np.ndarray
    tau_exo: np.ndarray
    tau_static: np.ndarray
    tau_dynamic: np.ndarray

    @property
    def peak(self) -> np.ndarray:
        return np.max(np.abs(self.tau_exo), axis=0)


def _spectral_derivative(x: np.ndarray, period: float) -> np.ndarray:
    """Derivative of periodic samples (n×m) by FFT (exact for band-limited signals)."""
    n = x.shape[0]
    w = 2j * np.pi * np.fft.fftfreq(n, d=period / n)
    return np.real(np.fft.ifft(w[:, None] * np.fft.fft(x, axis=0), axis=0))


class FingerSpringSizing(BuildsNLP):
    """Build-then-solve SEA spring sizing for the index-finger exoskeleton."""

    kind = "finger_spring_sizing"

    def __init__(self, system: System, task: FingerTask | None = None, sea: SEAGeometry | None = None,
                 catalogue: SpringCatalogue | None = None,
                 passive: dict[str, PassiveJointTorque] | None = None, name: str = "finger_spring_sizing",
                 settings: NLPSettings | None = None):
        self.system = system
        self.task = task or FingerTask()
        self.sea = sea or SEAGeometry()
        self.task.validate()
        self.sea.validate()
        self.catalogue = catalogue or SpringCatalogue.load()
        self.passive = passive or finger_passive_torques()
        self.name = name
        self.settings = settings
        for j in ("mcp", "pip"):
            if j not in self.passive:
                raise ProblemError(f"passive torque model lacks joint '{j}'")
        if len(system.roles["actuated"]) != 2 or len(system.roles["limb"]) < 2:
            raise ProblemError(f"{system.path}: needs 2 actuated joints and MCP/PIP limb joints")
        self.limb = system.roles["limb"]
        self._demand = None
        self._kin = None
        self.nlp: DesignNLP | None = None

    # ------------------------------------------------------------ torque demand
    def _kinematics(self):
        """Closed-chain map (limb angles → exo coordinates), closure solver and statics,
        built once; they read the system's current parameters at every evaluation."""
        if self._kin is None:
            sysm = self.system
            chain = ClosedChain(sysm, outputs=sysm.roles["independent"], inputs=self.limb, independent=self.limb)
            solver = ClosureSolver(sysm)
            self._kin = (chain, solver, Statics(sysm, solver))
        return self._kin

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_kin"] = None
        state["_nlp"] = None
        return state

    def torque_demand(self, p: np.ndarray | None = None) -> TorqueDemand:
        """Sample the task and push it through the coupled finger–exoskeleton model, at the
        model's parameters or at ``p`` (a wearer's geometry [m]; the model is restored after)."""
        if p is None:
            if self._demand is None:
                self._demand = self._torque_demand()
            return self._demand
        saved = self.system.p.copy()
        try:
            self.system.set_parameters(np.asarray(p, dtype=float))
            return self._torque_demand()
        finally:
            self.system.set_parameters(saved)

    def _torque_demand(self) -> TorqueDemand:
        sysm, tk = self.system, self.task
        T = 1.0 / tk.frequency
        t = np.arange(tk.samples) * T / tk.samples
        ph = 2 * np.pi * tk.frequency * t
        mcp = tk.motion_mean["mcp"] - tk.motion_amplitude["mcp"] * np.cos(ph)
        pip = tk.motion_mean["pip"] - tk.motion_amplitude["pip"] * np.cos(ph)
        theta = np.column_stack([mcp, pip, tk.dip_ratio * pip])[:, : len(self.limb)]
        exo_ind = sysm.roles["independent"]
        chain, solver, statics = self._kinematics()
        chain.reset()
        Q, Qexo, Jinv, ok = chain.evaluate_many(theta, on_error="mark")
        if not ok.all():
            bad = np.flatnonzero(~ok)[0]
            raise ProblemError(f"task posture {np.degrees(theta[bad]).round(1).tolist()} deg is not reachable "
                               f"by {sysm.name} (closure failed); reduce the motion amplitude")
        for k in range(len(t)):
            bad = sysm.limit_violations(Q[k])
            if bad:
                n, v, lo, hi = bad[0]
                u = sysm.coordinate_unit(n)
                raise ProblemError(f"task posture {np.degrees(theta[k]).round(1).tolist()} deg puts {n} = "
                                   f"{format_quantity(v, u, 3)} outside {format_range(lo, hi, u, 3)}; "
                                   "reduce the motion amplitude")
        dtheta = _spectral_derivative(theta, T)
        qd_exo = np.einsum("nij,nj->ni", Jinv, dtheta)
        qdd_exo = _spectral_derivative(qd_exo, T)
        i_act = [exo_ind.index(a) for a in sysm.roles["actuated"]]
        tau_f = np.zeros((len(t), 2))
        tau_static = np.zeros((len(t), 2))
        tau_dyn = np.zeros((len(t), 2))
        data = sysm.model.createData()
        B = np.asarray(tk.damping, dtype=float)
        for k in range(len(t)):
            q = Q[k]
            tau_p = np.array([self.passive[j].torque(theta[k, i]) for i, j in enumerate(("mcp", "pip"))])
            tau_d = np.array([tk.torque_amplitude[j] * np.sin(ph[k] + tk.torque_phase[j]) + tk.torque_mean[j]
                              for j in ("mcp", "pip")])
            tau_f[k] = tau_d - tau_p
            limb_load = {self.limb[0]: tau_f[k, 0], self.limb[1]: tau_f[k, 1]}
            tau_static[k] = statics.actuator_torques(q, limb_load)
            Tm = solver.tangent_map(q)
            M = pin.crba(sysm.model, data, q)
            M_red = Tm.T @ (0.5 * (M + M.T)) @ Tm
            tau_dyn[k] = (M_red @ qdd_exo[k])[i_act] + B * qd_exo[k, i_act]
        return TorqueDemand(t, theta, Q, tau_f, tau_static + tau_dyn, tau_static, tau_dyn)

    # --------------------------------------------------------------------- NLP
    def build(self) -> DesignNLP:
        """The sizing NLP (inspect with ``print(problem.build())``)."""
        dem = self.torque_demand()
        self.nlp = self.sizing_nlp(self.name, [float(v) for v in dem.peak],
                                   [np.abs(dem.tau_exo[:, i]) for i in range(len(JOINTS))],
                                   [f"t={tt:.3f}s" for tt in dem.t]).build()
        return self.nlp

    def sizing_nlp(self, name: str, peaks=None, samples=None, labels=None) -> DesignNLP:
        """The sizing NLP (unbuilt) for peak exo-joint torques ``peaks`` [N·m] per joint and
        the task's |τ_j(t_i)| ``samples``. ``peaks=None``: the peaks are requirements
        ``peak_MCP``, ``peak_PIP`` [N·m] (default: this model's), so one built NLP serves any
        wearer (the range constraint is then taken at the peak, where it binds)."""
        sea = self.sea
        nlp = DesignNLP(name, self.settings)
        if peaks is None:
            nominal = self.torque_demand().peak
            peaks = [nlp.requirement(f"peak_{j}", float(nominal[i]), "N·m", f"wearer's peak exo {j} torque")
                     for i, j in enumerate(JOINTS)]
            samples, labels = peaks, None
        scale = nlp.requirement("torque_scale", 1.0, "", "multiplier on the task torque demand")
        phi_min = nlp.requirement("phi_min", sea.phi_min, "rad", "motor angle at peak torque, lower bound (resolution)")
        phi_max = nlp.requirement("phi_max", sea.phi_max, "rad", "motor angle bound (bidirectional control)")
        d_max = nlp.requirement("max_deflection", sea.max_deflection, "m", "spring travel in the housing")
        obj = 0
        for i, j in enumerate(JOINTS):
            k = nlp.variable(f"k_{j}", *sea.k_bounds, initial=2000.0, unit="N/m", scale=1e3)
            act = sea.actuator(k)
            phi_peak = act.deflection_motor_angle(scale * peaks[i])
            nlp.subject_to(f"range_{j}", act.deflection_motor_angle(scale * samples[i]) - phi_max,
                           f"|φ_τ| ≤ φ_max over the task ({j})", "rad", labels=labels)
            nlp.subject_to(f"resolution_{j}", phi_min - phi_peak, f"φ_τ(peak) ≥ φ_min ({j})", "rad")
            nlp.subject_to(f"deflection_{j}", 1e3 * (act.spring_compression(scale * peaks[i]) - d_max),
                           f"spring deflection at peak ≤ max_deflection ({j})", "mm")
            obj = obj + (phi_peak / phi_max) ** 2
        nlp.minimize(obj, "Σ (peak motor angle / φ_max)² (smaller = higher SEA bandwidth)", "")
        return nlp

    def __str__(self) -> str:
        return str(self.nlp or self.build())

    # ---------------------------------------------------------------- analysis
    def _req(self, req: dict | None) -> dict:
        sea = self.sea
        base = {"torque_scale": 1.0, "phi_min": sea.phi_min, "phi_max": sea.phi_max,
                "max_deflection": sea.max_deflection}
        return {**base, **(req or {})}

    def feasible_interval(self, joint: str, req: dict | None = None) -> tuple[float, float]:
        """[k_lo, k_hi] [N/m] of one joint from the three constraints (separable per joint);
        ``req`` overrides requirement values (torque_scale, phi_min, phi_max, max_deflection)."""
        r = self._req(req)
        i = JOINTS.index(joint)
        peak = r["torque_scale"] * float(self.torque_demand().peak[i])
        sea = self.sea
        k_range = peak / (2 * sea.r_s * sea.r_m * r["phi_max"])
        k_defl = peak / (2 * sea.r_s * r["max_deflection"])
        k_res = peak / (2 * sea.r_s * sea.r_m * r["phi_min"])
        return max(k_range, k_defl), k_res

    def spring_report(self, joint: str, k: float, travel: float | None = None, req: dict | None = None) -> dict:
        """Motor angle φ_τ [rad] and spring compression [m] at peak torque, and the torque
        resolution σ_τ = 2 k r_s² σ_q [N·m] (SEA torque from the joint-angle sensor noise σ_q,
        Yun eq. 6) of spring rate k [N/m] on one joint; ``feasible`` against the sizing
        constraints with the spring's own travel."""
        r = self._req(req)
        i = JOINTS.index(joint)
        sea = self.sea
        peak = r["torque_scale"] * float(self.torque_demand().peak[i])
        act = sea.actuator(k)
        phi = float(act.deflection_motor_angle(peak))
        d = float(act.spring_compression(peak))
        limit = r["max_deflection"] if travel is None else min(travel, r["max_deflection"])
        return {"k": k, "motor_angle_at_peak": phi, "motor_angle_at_peak_deg": float(np.degrees(phi)),
                "deflection_at_peak": d, "torque_resolution": float(act.rotational_stiffness * sea.joint_angle_noise),
                "feasible": bool(r["phi_min"] - 1e-12 <= phi <= r["phi_max"] + 1e-12 and d <= limit + 1e-12)}

    def snap(self, req: dict | None = None) -> dict:
        """Stiffest catalogue spring per joint that satisfies every constraint."""
        out = {}
        for j in JOINTS:
            s = self.catalogue.select(lambda sp, j=j: self.spring_report(j, sp.rate, sp.max_deflection, req)["feasible"],
                                      lambda sp: -sp.rate)
            out[j] = None if s is None else {**s.to_json(), **self.spring_report(j, s.rate, s.max_deflection, req)}
        return out

    # --------------------------------------------------------------------- run
    def run(self, options=None) -> DesignResult:
        nlp = self.nlp or self.build()
        req = (options.requirements if options is not None else None) or None
        sol = nlp.solve(req)
        dem = self.torque_demand()
        details = {
            "torque_demand": {"peak_exo_torque": dict(zip(JOINTS, dem.peak.tolist())),
                              "peak_static_part": dict(zip(JOINTS, np.max(np.abs(dem.tau_static), axis=0).tolist())),
                              "peak_dynamic_part": dict(zip(JOINTS, np.max(np.abs(dem.tau_dynamic), axis=0).tolist())),
                              "peak_finger_torque": dict(zip(JOINTS, np.max(np.abs(dem.tau_finger), axis=0).tolist())),
                              "samples": len(dem.t), "frequency": self.task.frequency},
            "feasible_intervals": {j: dict(zip(("k_min", "k_max"), self.feasible_interval(j, req))) for j in JOINTS},
            "seed": {j: self.spring_report(j, SEED_STIFFNESS[j]) for j in JOINTS},
            "sea": {"r_s": self.sea.r_s, "r_m": self.sea.r_m, "phi_min": self.sea.phi_min,
                    "phi_max": self.sea.phi_max, "max_deflection": self.sea.max_deflection},
        }
        params = dict(sol.x)
        status = None
        notes = []
        if sol.ok:
            cat = self.snap(req)
            details["catalogue"] = {"file": self.catalogue.path, "choice": cat}
            for j in JOINTS:
                if cat[j] is None:
                    status = "infeasible"
                    sol.conflicts = {"needs_slack": [{"name": f"catalogue_{j}", "slack": None, "unit": "",
                                                      "description": f"no spring in {self.catalogue.path} satisfies range, resolution and deflection for {j}"}],
                                     "conflicts_with": []}
                else:
                    params[f"k_{j}_catalogue"] = cat[j]["rate"]
                    notes.append(f"{j}: catalogue {cat[j]['part']} {cat[j]['rate']:.0f} N/m, motor angle at peak "
                                 f"{cat[j]['motor_angle_at_peak_deg']:.1f} deg")
        sens = nlp.sensitivities(sol) if sol.ok else {}
        return DesignResult(self.kind, self.name, sol, nlp, params, sens, details,
                            [lambda d: self.figures(d, sol)], status_override=status, notes=notes,
                            parameter_units={f"k_{j}_catalogue": "N/m" for j in JOINTS})

    def figures(self, out_dir: Path, solution) -> list[Path]:
        from exo_opt.design.plots import finger_spring_figures

        return finger_spring_figures(self, solution, out_dir, JOINTS, SEED_STIFFNESS)
