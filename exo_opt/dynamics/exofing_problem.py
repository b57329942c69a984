"""Problem kind ``exofing_dynamics``: the ExoFing multibody simulation of the seed (sec. 3.2,
Figs. 7-11, 14), run by ``exo-opt closed-loop PROBLEM.toml --out DIR``.

Problem file keys (quantities may carry units: ``"54deg"``, ``"1000N/mm"``, ``"50N*mm/deg"``)::

    kind = "exofing_dynamics"
    model = "../urdf/exofing.urdf"                # rigid attachment (the finger closes the loops)
    strapped_model = "../dynamics_models/exofing_strapped.urdf"  # finger strapped to rocker and thimble
    link_design = "exofing_link_design.toml"     # quasi-static link design shown side by side ("" : none)
    [motion]      start, end (δ, β), speed (of δ), blend, dwell, lead_in, cycles
    [materials]   pla_density, bar_width, bar_thickness, motor2_mass, tissue_density, phalanx_diameters
    [straps]      stiffness, damping, width
    [finger]      stiffness, damping, rest          (PIP and DIP)
    [simulation]  dt, method, rtol, atol, baumgarte, damping_scales, sensitivity_cycles, periodic_tolerance

Runs (:mod:`exo_opt.dynamics.exofing`): the strapped model over all cycles; the rigid
attachment (straps replaced by the loop constraints of the model file) over the same motion;
the quasi-static rigid model (no inertia, no damping) on the same samples; the rigid
attachment with the PIP/DIP damping scaled by each of ``damping_scales`` (``sensitivity_cycles``
cycles); the link-design problem's nominal and optimized quasi-static peaks. ``seed_comparison``
holds each seed number beside the model's and the numbers that explain the difference: the
peak torque split into its sources at the peak instant and its sensitivity to the reconstructed
geometry (:mod:`exo_opt.dynamics.exofing_geometry`), the extension strokes' energy balance
(:func:`extension_energy`). Writes DIR/result.json (SI, ``units`` map),
DIR/exofing_dynamics.csv and figures.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from exo_opt.config import check_keys, number, numbers, resolve_relative
from exo_opt.control.report import ClosedLoopResult, plot_panels
from exo_opt.dynamics.constrained import ConstrainedDynamics
from exo_opt.dynamics.exofing import (SEED, FingerJoints, Materials, Run, Straps, apply_materials, closed_start,
                                      peak_decomposition, quasi_static, simulate, strapped_guess)
from exo_opt.dynamics.exofing_geometry import reconstruction_sensitivity
from exo_opt.dynamics.motion import OpenCloseCycles
from exo_opt.errors import ProblemError
from exo_opt.model.system import System
from exo_opt.problems import RunOptions

KEYS = {"kind", "name", "model", "strapped_model", "link_design", "motion", "materials", "straps", "finger", "simulation"}
MOTION_KEYS = {"start", "end", "speed", "blend", "dwell", "lead_in", "cycles"}
MAT_KEYS = {"pla_density", "bar_width", "bar_thickness", "motor2_mass", "tissue_density", "phalanx_diameters"}
STRAP_KEYS = {"stiffness", "damping", "width"}
FINGER_KEYS = {"stiffness", "damping", "rest"}
SIM_KEYS = {"dt", "method", "rtol", "atol", "baumgarte", "damping_scales", "sensitivity_cycles", "periodic_tolerance"}
METHODS = ("BDF", "Radau", "LSODA")
MOTORS = ("delta", "beta")
RIGID_INTERFACE = ("e_loop", "c_prism")   # the rigid model's finger-device closures
UNITS = {"peak_motor_torque": "N·m", "peak_motor_power": "W", "deflection_translation": "m",
         "deflection_rotation": "rad", "force_translation": "N", "force_rotation": "N·m", "time": "s",
         "mass": "kg", "stiffness_translation": "N/m", "damping_translation": "N·s/m",
         "stiffness_rotation": "N·m/rad", "damping_rotation": "N·m·s/rad", "density": "kg/m³", "length": "m",
         "angle": "rad", "speed": "rad/s", "energy": "J", "work": "J", "power": "W", "torque": "N·m",
         "dpeak_dvalue": "N·m/m | N·m/rad"}


@dataclass(frozen=True)
class SimulationSettings:
    """dt: sampling of the reported series [s]; method: ``solve_ivp`` method; rtol, atol;
    baumgarte: α [1/s]; damping_scales: factors on the PIP/DIP damping for the sensitivity;
    sensitivity_cycles: cycles simulated for each factor (rigid attachment); periodic_tolerance:
    the strapped run's later cycles are copied from the first when its state comes back to the
    start within this many integrator error scales (``exofing.simulate``, ``periodic``; 0: off)."""

    dt: float = 2e-3
    method: str = "BDF"
    rtol: float = 1e-4
    atol: float = 1e-7
    baumgarte: float = 200.0
    damping_scales: tuple = (0.1, 1.0, 10.0)
    sensitivity_cycles: int = 1
    periodic_tolerance: float = 0.0


def peaks(run: Run) -> dict:
    """Peak motor torques |τ| [N·m] per motor, and per phase (flexion = closing, extension =
    opening) the peak mechanical power magnitude |τ ω| [W] per motor and of the sum
    |P_δ| + |P_β| (a servo braking a load draws current as well: no regeneration), and the
    peak of the signed sum P_δ + P_β."""
    out = {"peak_motor_torque": {m: float(np.max(np.abs(run.motor[:, i]))) for i, m in enumerate(MOTORS)},
           "peak_motor_power": {}, "peak_signed_power": {}, "peak_motor_torque_by_phase": {}}
    none = {m: None for m in (*MOTORS, "total")}
    for name, ph in (("flexion", 1), ("extension", -1)):
        k = run.phase == ph
        if not np.any(k):                     # a run shorter than one stroke of this phase
            out["peak_motor_power"][name] = dict(none)
            out["peak_signed_power"][name] = dict(none)
            out["peak_motor_torque_by_phase"][name] = {m: None for m in MOTORS}
            continue
        P = run.power[k]
        out["peak_motor_power"][name] = {**{m: float(np.max(np.abs(P[:, i]))) for i, m in enumerate(MOTORS)},
                                         "total": float(np.max(np.abs(P).sum(axis=1)))}
        out["peak_signed_power"][name] = {**{m: float(np.max(P[:, i])) for i, m in enumerate(MOTORS)},
                                          "total": float(np.max(P.sum(axis=1)))}
        out["peak_motor_torque_by_phase"][name] = {m: float(np.max(np.abs(run.motor[k, i])))
                                                   for i, m in enumerate(MOTORS)}
    return out


def _strokes(phase: np.ndarray, which: int) -> list[slice]:
    """Index ranges of the contiguous runs of ``phase == which`` (one per stroke)."""
    k = np.flatnonzero(phase == which)
    if not len(k):
        return []
    cut = np.flatnonzero(np.diff(k) > 1)
    starts = np.concatenate([[k[0]], k[cut + 1]])
    ends = np.concatenate([k[cut], [k[-1]]])
    return [slice(int(a), int(b) + 1) for a, b in zip(starts, ends)]


def extension_energy(run: Run, system: System, finger: FingerJoints, phase: int = -1) -> dict:
    """Mechanical energy balance of each extension (opening, ``phase`` −1; +1: flexion) stroke
    [J] and the back-driven servo view of its power [W].

    Over a stroke [t_a, t_b]: motor work W_i = ∫ τ_i ω_i dt per motor; finger-spring energy
    V_f = Σ_j ½ k (θ_j − θ_0)² (PIP, DIP) — its change ΔV_f < 0 is the energy the springs return;
    the change ΔE of the whole mechanical energy (kinetic, springs, straps) and the energy
    dissipated ∫D dt (dampers), so that W_δ + W_β = ΔE + ∫D dt (``balance_residual``).
    ``positive_work``: ∫ max(τ_i ω_i, 0) dt — the work a motor does when it drives; a servo whose
    gear train is back-driven by the springs (τ ω < 0) counted as drawing nothing. Peak powers:
    ``peak_abs_power`` max Σ|P_i| (every motor draws |τω|) and ``peak_positive_power``
    max Σ max(P_i, 0) over the strokes."""
    idx = system.indices(list(finger.joints))
    Vf = 0.5 * finger.stiffness * np.sum((run.q[:, idx] - finger.rest) ** 2, axis=1)
    strokes = []
    P = run.power
    Ppos = np.maximum(P, 0.0)
    for sl in _strokes(run.phase, phase):
        t = run.t[sl]
        if len(t) < 3:
            continue
        W = [float(np.trapezoid(P[sl, i], t)) for i in range(P.shape[1])]
        Wp = [float(np.trapezoid(Ppos[sl, i], t)) for i in range(P.shape[1])]
        dE = float(run.energy[sl][-1] - run.energy[sl][0]) if run.energy is not None else float("nan")
        Dd = float(np.trapezoid(run.dissipation[sl], t)) if run.dissipation is not None else float("nan")
        strokes.append({"t_start": float(t[0]), "t_end": float(t[-1]),
                        "motor_work": {**dict(zip(MOTORS, W)), "total": float(sum(W))},
                        "positive_work": {**dict(zip(MOTORS, Wp)), "total": float(sum(Wp))},
                        "finger_spring_energy_change": float(Vf[sl][-1] - Vf[sl][0]),
                        "mechanical_energy_change": dE, "dissipated": Dd,
                        "balance_residual": float(sum(W) - dE - Dd)})
    k = run.phase == phase
    none = {m: None for m in (*MOTORS, "total")}
    if not np.any(k):
        return {"strokes": strokes, "peak_abs_power": dict(none), "peak_positive_power": dict(none)}
    return {"strokes": strokes,
            "peak_abs_power": {**{m: float(np.max(np.abs(P[k, i]))) for i, m in enumerate(MOTORS)},
                               "total": float(np.max(np.abs(P[k]).sum(axis=1)))},
            "peak_positive_power": {**{m: float(np.max(Ppos[k, i])) for i, m in enumerate(MOTORS)},
                                    "total": float(np.max(Ppos[k].sum(axis=1)))}}


def strap_peaks(run: Run, system: System) -> dict:
    """Per interface loop and row: peak |deflection| [m | rad] and |force| [N | N·m]."""
    out = {}
    for name, D in run.deflection.items():
        lp = next(lp for lp in system.loops if lp.name == name)
        F = run.force.get(name)
        rows = []
        for j, label in enumerate(lp.rows):
            rot = label.startswith("r")
            row = {"row": label, "kind": "rotation" if rot else "translation",
                   "peak_deflection": float(np.max(np.abs(D[:, j])))}
            if F is not None and np.all(np.isfinite(F[:, j])):
                row["peak_force"] = float(np.max(np.abs(F[:, j])))
            rows.append(row)
        out[name] = rows
    return out


@dataclass
class ExoFingDynamics:
    """The ``exofing_dynamics`` problem (module docstring)."""

    path: Path
    model: Path
    strapped_model: Path
    motion: OpenCloseCycles
    materials: Materials
    straps: Straps
    finger: FingerJoints
    settings: SimulationSettings
    link_design: Path | None = None
    name: str = "exofing_dynamics"

    def system(self, rigid: bool = False) -> tuple[System, dict]:
        """The rigid-attachment or the strapped model with inertias from geometry."""
        sysm = System.from_urdf(self.model if rigid else self.strapped_model)
        return sysm, apply_materials(sysm, self.materials)

    def dynamics(self, system: System, rigid: bool = False, damping_scale: float = 1.0) -> ConstrainedDynamics:
        comp = {} if rigid else self.straps.closures(system)
        return ConstrainedDynamics(system, comp, self.finger.elements(damping_scale), list(MOTORS),
                                   self.settings.baumgarte)

    def simulate(self, system: System, rigid: bool = False, damping_scale: float = 1.0,
                 motion: OpenCloseCycles | None = None, duration: float | None = None,
                 rigid_system: System | None = None) -> Run:
        """One run; the strapped model starts from the rigid model's closure at the start
        (``rigid_system``) relaxed to its static equilibrium."""
        s = self.settings
        motion = motion or self.motion
        guess = None
        if not rigid:
            rs = rigid_system or self.system(rigid=True)[0]
            guess = strapped_guess(rs, system, closed_start(rs, motion))
        return simulate(self.dynamics(system, rigid, damping_scale), motion, s.dt, s.method, s.rtol,
                        s.atol, duration, interface=RIGID_INTERFACE if rigid else self.straps.loops, q_guess=guess,
                        periodic=s.periodic_tolerance or None)

    def link_design_numbers(self) -> dict | None:
        """Nominal and optimized quasi-static peaks of the link-design problem [N·m]."""
        if self.link_design is None:
            return None
        from exo_opt.problems import load_problem

        prob = load_problem(self.link_design, ["exofing_link_design"])
        nominal = prob.nominal_report()
        res = prob.run(RunOptions(progress=False))
        return {"problem": str(self.link_design.name), "sizes": list(prob.req.sizes),
                "mcp_range": [prob.req.mcp_start, prob.req.mcp_end],
                "nominal_peak_motor_torque": nominal["peak_motor_torque"],
                "optimized_peak_motor_torque": float(res.parameters["peak_motor_torque"]),
                "optimized_status": res.status,
                "optimized_lengths": {k: float(v) for k, v in res.parameters.items() if k.startswith("l_")}}

    def run(self, options: RunOptions | None = None) -> ClosedLoopResult:
        sysm, masses = self.system()
        rsys, rmasses = self.system(rigid=True)
        dur = options.duration if options is not None and options.duration is not None else None
        strap = self.simulate(sysm, duration=dur, rigid_system=rsys)
        rigid = self.simulate(rsys, rigid=True, duration=dur)
        qs = quasi_static(rsys, self.motion, self.finger, strap.t)
        sens = {}
        one = replace(self.motion, cycles=self.settings.sensitivity_cycles)
        for f in self.settings.damping_scales:
            r = self.simulate(rsys, rigid=True, damping_scale=f, motion=one,
                              duration=None if dur is None else min(dur, one.duration))
            sens[f"{f:g}"] = {"pip_dip_damping": f * self.finger.damping, **peaks(r)}
        design = self.link_design_numbers()
        explain = self._torque_explanation(sysm, rsys, strap, rigid)
        rep = self._report(sysm, rsys, {"strapped": masses, "rigid_attachment": rmasses}, strap, rigid, qs, sens,
                           design, explain)
        series = {"exofing_dynamics": self._series(strap, rigid, qs, sysm)}
        figures = [lambda out: self._fig_torque(out, strap, rigid, qs), lambda out: self._fig_power(out, strap, rigid),
                   lambda out: self._fig_straps(out, strap, sysm), lambda out: self._fig_seed_gap(out, rep)]
        return ClosedLoopResult(rep, series, figures, self._lines(rep), units=UNITS)

    def _torque_explanation(self, sysm, rsys, strap: Run, rigid: Run) -> dict:
        """The strapped run's peak motor torque split into its sources at the peak instant (the
        rigid attachment's shares, :func:`peak_decomposition`, plus the straps' share = strapped
        − rigid torque at that instant), and the quasi-static peak's dependence on the
        reconstructed geometry (:func:`reconstruction_sensitivity`, one flexion)."""
        i, k = np.unravel_index(int(np.argmax(np.abs(strap.motor))), strap.motor.shape)[::-1]
        k = int(np.argmin(np.abs(rigid.t - strap.t[k]))) if len(rigid.t) else k
        dec = peak_decomposition(self.dynamics(rsys, rigid=True), rigid, k, self.motion)
        ks = int(np.argmin(np.abs(strap.t - rigid.t[k])))
        dec["straps"] = {m: float(strap.motor[ks, j] - rigid.motor[k, j]) for j, m in enumerate(MOTORS)}
        dec["strapped_motor"] = {m: float(strap.motor[ks, j]) for j, m in enumerate(MOTORS)}
        dec["peak_motor"] = MOTORS[int(i)]
        geo = reconstruction_sensitivity(rsys, replace(self.motion, cycles=1), self.finger,
                                         seed_peak=SEED["peak_motor_torque_Nm"])
        return {"decomposition_at_peak": dec, "geometry_sensitivity": geo}

    # ------------------------------------------------------------------ report
    def _report(self, sysm, rsys, masses, strap, rigid, qs, sens, design, explain) -> dict:
        p_strap, p_rigid, p_qs = peaks(strap), peaks(rigid), peaks(qs)
        m, st, fj = self.motion, self.straps, self.finger
        ext = extension_energy(strap, sysm, fj)
        flex = extension_energy(strap, sysm, fj, phase=1)
        geo = explain["geometry_sensitivity"]
        model_peak = max(p_strap["peak_motor_torque"].values())
        seed_cmp = {
            "peak_motor_torque": {
                "model": model_peak, "seed": SEED["peak_motor_torque_Nm"], "unit": "N·m",
                "ratio": model_peak / SEED["peak_motor_torque_Nm"], "met": False,
                "quasi_static_nominal_geometry": geo["nominal"]["peak_motor_torque"]["max"],
                "decomposition_at_peak": explain["decomposition_at_peak"],
                "geometry_sensitivity": geo,
                "explanation": "the peak is the finger springs' torque through the linkage (inertia, damping and "
                               "straps are a few per cent); the quasi-static peak depends on the reconstructed "
                               "geometry the seed does not print, and geometries that still reproduce the seed's "
                               "kinematics within its reading tolerances give the range in geometry_sensitivity."
                               "extremes, including one with the seed's value (seed_match)"},
            "peak_flexion_power": {
                "model": p_strap["peak_motor_power"]["flexion"], "seed": SEED["peak_motor_power_W"], "unit": "W",
                "ratio": {k: p_strap["peak_motor_power"]["flexion"][k] / SEED["peak_motor_power_W"][k]
                          for k in ("delta", "beta", "total")}},
            "peak_extension_power": {
                "model_abs": p_strap["peak_motor_power"]["extension"]["total"],
                "model_positive_work": ext["peak_positive_power"]["total"],
                "seed": SEED["peak_total_power_extension_W"], "unit": "W",
                "ratio_abs": p_strap["peak_motor_power"]["extension"]["total"] / SEED["peak_total_power_extension_W"],
                "ratio_positive_work": ext["peak_positive_power"]["total"] / SEED["peak_total_power_extension_W"],
                "energy_balance": ext,
                "energy_balance_flexion": flex,
                "flexion_model_positive_work": flex["peak_positive_power"]["total"],
                "explanation": "the finger springs are elastic: flexion and extension are mirror images (the "
                               "springs store in flexion what they return in extension, one motor drives while "
                               "the other brakes), so no mechanical power view gives the measured 3.5 W in "
                               "flexion and about 1 W in extension; |tau omega| matches the flexion, positive "
                               "work alone neither; the seed gives no servo electrical model"}}
        return {
            "kind": "exofing_dynamics",
            **p_strap,
            "straps": strap_peaks(strap, sysm),
            "rigid_attachment": {**p_rigid, "interface_loops": strap_peaks(rigid, rsys)},
            "quasi_static": {"seed_motion": p_qs, "link_design": design},
            "finger_damping_sensitivity": {"model": "rigid_attachment", **sens},
            "seed": SEED, "seed_comparison": seed_cmp,
            "energy": {"max_constraint_residual": float(np.max(strap.residual)),
                       "dissipated_J": float(np.trapezoid(strap.dissipation, strap.t)),
                       "motor_work_J": {mm: float(np.trapezoid(strap.power[:, i], strap.t)) for i, mm in enumerate(MOTORS)}},
            "model": {
                "file": str(self.strapped_model.name), "rigid_attachment_file": str(self.model.name),
                "masses": masses,
                "materials": {"pla_density": self.materials.pla_density, "bar_width": self.materials.bar_width,
                              "bar_thickness": self.materials.bar_thickness, "motor2_mass": self.materials.motor2_mass,
                              "tissue_density": self.materials.tissue_density,
                              "phalanx_diameters": list(self.materials.phalanx_diameters)},
                "straps": {"loops": list(st.loops), "stiffness": st.stiffness, "damping": st.damping, "width": st.width,
                           "rotation_stiffness": st.stiffness * st.width ** 2 / 12,
                           "rotation_damping": st.damping * st.width ** 2 / 12},
                "finger": {"joints": list(fj.joints), "stiffness": fj.stiffness, "damping": fj.damping, "rest": fj.rest},
                "motion": {"start": list(m.start), "end": list(m.end), "speed": m.speed, "blend": m.blend,
                           "dwell": m.dwell, "lead_in": m.lead_in, "cycles": m.cycles, "stroke_s": m.stroke,
                           "duration_s": float(strap.t[-1])}},
            "solver": {"straps": strap.stats, "rigid": rigid.stats},
        }

    def _lines(self, r: dict) -> list[str]:
        t, pw, rg = r["peak_motor_torque"], r["peak_motor_power"], r["rigid_attachment"]
        qs = r["quasi_static"]
        s = r["straps"]
        t_max = max((row["peak_deflection"] for rows in s.values() for row in rows if row["kind"] == "translation"),
                    default=0.0)
        r_max = max((row["peak_deflection"] for rows in s.values() for row in rows if row["kind"] == "rotation"),
                    default=0.0)
        f_max = max((row.get("peak_force", 0.0) for rows in s.values() for row in rows if row["kind"] == "translation"),
                    default=0.0)
        ld = qs["link_design"]
        sens = r["finger_damping_sensitivity"]
        lines = [
            f"ExoFing dynamics ({self.motion.cycles} open-close cycles, δ {np.degrees(self.motion.start[0]):.1f}° → "
            f"{np.degrees(self.motion.end[0]):.1f}° at {self.motion.speed:g} rad/s, straps K = "
            f"{self.straps.stiffness / 1e3:g} N/mm, C = {self.straps.damping / 1e3:g} N/(mm/s)): peak motor torque "
            f"δ {t['delta']:.3g} N·m, β {t['beta']:.3g} N·m (seed ≈ 1.2 N·m); peak power in flexion δ "
            f"{pw['flexion']['delta']:.3g} W, β {pw['flexion']['beta']:.3g} W, total {pw['flexion']['total']:.3g} W "
            f"(seed 1.5 W + 2 W = 3.5 W), in extension total {pw['extension']['total']:.3g} W (seed ≈ 1 W); "
            f"strap deflection up to {1e3 * t_max:.3g} mm ({np.degrees(r_max):.3g}° in rotation at the distal strap), "
            f"strap force up to {f_max:.3g} N; rigid attachment: δ {rg['peak_motor_torque']['delta']:.3g} N·m, β "
            f"{rg['peak_motor_torque']['beta']:.3g} N·m, flexion power {rg['peak_motor_power']['flexion']['total']:.3g} W; "
            f"quasi-static on the same motion: δ {qs['seed_motion']['peak_motor_torque']['delta']:.3g} N·m, β "
            f"{qs['seed_motion']['peak_motor_torque']['beta']:.3g} N·m"
            + (f"; link design (quasi-static, fingers {min(ld['sizes']):g}-{max(ld['sizes']):g} of nominal): nominal "
               f"{ld['nominal_peak_motor_torque']:.3g} N·m, optimized {ld['optimized_peak_motor_torque']:.3g} N·m"
               if ld else "")
            + "; PIP/DIP damping (rigid attachment) ×" + ", ×".join(
                f"{k}: {max(v['peak_motor_torque'].values()):.3g} N·m / {v['peak_motor_power']['flexion']['total']:.3g} W"
                for k, v in sens.items() if k != "model") + "."]
        sc = r["seed_comparison"]
        pt, pe = sc["peak_motor_torque"], sc["peak_extension_power"]
        dec, geo = pt["decomposition_at_peak"], pt["geometry_sensitivity"]
        mo = dec["peak_motor"]
        rng = geo["peak_range_within_tolerance"]
        line = (f"Peak torque {pt['model']:.3g} N·m (motor {mo}, t = {dec['t']:.3f} s) = PIP spring "
                f"{dec['pip_spring'][mo]:+.3g} + DIP spring {dec['dip_spring'][mo]:+.3g} + inertia "
                f"{dec['inertia'][mo]:+.3g} + PIP/DIP damping {dec['pip_damping'][mo] + dec['dip_damping'][mo]:+.2g} "
                f"+ straps {dec['straps'][mo]:+.3g} N·m (gravity, not modelled, would add "
                f"{dec['gravity_if_in_plane'][mo]:+.2g} N·m palm down); quasi-static peak "
                f"{geo['nominal']['peak_motor_torque']['max']:.3g} N·m changes by "
                f"{1e-3 * geo['values']['l_EA2']['dpeak_dvalue']:.3g} N·m per mm of the reconstructed E-A2; over "
                f"geometries that keep the seed's kinematics within its reading tolerances it spans "
                f"{rng[0]:.3g}-{rng[1]:.3g} N·m")
        sm = geo["seed_match"]
        if sm:
            d = {k: sm["values"][k] - geo["values"][k]["nominal"] for k in sm["values"]}
            line += (f"; the seed's {pt['seed']:g} N·m with E-A2 {1e3 * d['l_EA2']:+.2f} mm, A2-A1 "
                     f"{1e3 * d['l_A2A1']:+.2f} mm, h {1e3 * d['h_guide']:+.2f} mm, angles φ "
                     f"{np.degrees(d['phi_EA2']):+.2f}°, ψ {np.degrees(d['psi_B0']):+.2f}°, ζ "
                     f"{np.degrees(d['zeta_motor2']):+.2f}°, γ {np.degrees(d['gamma_guide']):+.2f}° (toggle "
                     f"{np.degrees(sm['targets']['toggle_delta']):.2f}°)")
        eb = pe["energy_balance"]["strokes"]
        if eb:
            e0 = eb[0]
            line += (f". Extension stroke: finger springs return {-1e3 * e0['finger_spring_energy_change']:.3g} mJ, "
                     f"motor work δ {1e3 * e0['motor_work']['delta']:+.3g} mJ, β {1e3 * e0['motor_work']['beta']:+.3g} "
                     f"mJ, dissipated {1e3 * e0['dissipated']:.3g} mJ; peak power Σ|P| {pe['model_abs']:.3g} W, "
                     f"positive work only {pe['model_positive_work']:.3g} W (seed ≈ {pe['seed']:g} W measured; in flexion "
                     f"positive work only {pe['flexion_model_positive_work']:.3g} W against the seed's 3.5 W: the "
                     f"model's strokes are mirror images, the measured asymmetry is not in it)")
        lines.append(line + ".")
        return lines

    def _series(self, strap: Run, rigid: Run, qs: Run, sysm: System) -> dict:
        cols = {"t": strap.t, "phase": strap.phase}
        for i, m in enumerate(MOTORS):
            cols[f"{m}_rad"] = strap.q[:, sysm.index(m)]
            cols[f"tau_{m}_Nm"] = strap.motor[:, i]
            cols[f"power_{m}_W"] = strap.power[:, i]
            n = min(len(rigid.t), len(strap.t))
            cols[f"tau_{m}_rigid_Nm"] = np.pad(rigid.motor[:n, i], (0, len(strap.t) - n), constant_values=np.nan)
            cols[f"tau_{m}_quasi_static_Nm"] = qs.motor[:, i]
        for name, D in strap.deflection.items():
            for j in range(D.shape[1]):
                cols[f"strap_{name}_{j}"] = D[:, j]
        return cols

    def _fig_torque(self, out, strap, rigid, qs):
        panels = [(f"motor {k} ({m}) torque", [("straps", strap.motor[:, i]), ("rigid attachment", np.interp(
            strap.t, rigid.t, rigid.motor[:, i])), ("quasi-static", qs.motor[:, i])], "N m")
            for i, (k, m) in enumerate(zip((1, 2), MOTORS))]
        panels.append(("motion phase (+1 flexion, -1 extension)", [("phase", strap.phase)], "-"))
        return plot_panels(out / "motor_torques.png", strap.t, panels, "ExoFing motor torques (cf. seed Figs. 8-9)")

    def _fig_power(self, out, strap, rigid):
        P = strap.power
        panels = [(f"motor {k} ({m}) mechanical power", [("straps", P[:, i]), ("rigid attachment", np.interp(
            strap.t, rigid.t, rigid.power[:, i]))], "W") for i, (k, m) in enumerate(zip((1, 2), MOTORS))]
        panels.append(("total", [("|P1| + |P2|", np.abs(P).sum(axis=1)), ("P1 + P2", P.sum(axis=1))], "W"))
        return plot_panels(out / "motor_powers.png", strap.t, panels, "ExoFing motor power (cf. seed Figs. 10-11, 14b)")

    def _fig_seed_gap(self, out, rep):
        """Peak torque along the way to the extreme geometries that keep the seed's kinematics,
        and the shares of the peak."""
        from exo_opt.io import savefig_atomic
        from exo_opt.model.plots import plt

        pt = rep["seed_comparison"]["peak_motor_torque"]
        geo, dec = pt["geometry_sensitivity"], pt["decomposition_at_peak"]
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.6))
        for label, pts in geo["paths"].items():
            f = np.array([p["fraction"] for p in pts])
            a1.plot(f, [p["peak_motor_torque"] for p in pts], "o-", label=f"toward the {label}-peak geometry")
        a1.axhline(pt["seed"], color="k", ls="--", lw=1, label=f"seed ≈ {pt['seed']:g} N·m")
        a1.axhline(pt["model"], color="tab:red", ls=":", lw=1, label=f"model (strapped) {pt['model']:.2f} N·m")
        if geo["seed_match"]:
            a1.plot([geo["seed_match"]["scale_of_lowest"]], [geo["seed_match"]["peak_motor_torque"]["max"]], "k*",
                    ms=10, label="seed match")
        a1.set_xlabel("fraction of the way from the reconstructed geometry [-]")
        a1.set_ylabel("quasi-static peak motor torque [N m]")
        a1.set_title("geometries within the seed's kinematic readings", fontsize=8)
        a1.grid(alpha=0.3)
        a1.legend(fontsize=7)
        mo = dec["peak_motor"]
        names = ["pip_spring", "dip_spring", "inertia", "pip_damping", "dip_damping", "straps"]
        a2.bar(range(len(names)), [dec[n][mo] for n in names])
        a2.set_xticks(range(len(names)), [n.replace("_", " ") for n in names], fontsize=7, rotation=20)
        a2.set_ylabel(f"share of motor {mo} peak torque [N m]")
        a2.set_title(f"peak {dec['strapped_motor'][mo]:.2f} N m at t = {dec['t']:.3f} s", fontsize=8)
        a2.grid(alpha=0.3, axis="y")
        fig.suptitle("ExoFing peak motor torque against the seed's 1.2 N m", fontsize=9)
        fig.tight_layout()
        path = out / "peak_torque_explanation.png"
        savefig_atomic(fig, path, dpi=110)
        plt.close(fig)
        return path

    def _fig_straps(self, out, strap, sysm):
        panels = []
        for name, D in strap.deflection.items():
            lp = next(lp for lp in sysm.loops if lp.name == name)
            series, rot = [], []
            for j, label in enumerate(lp.rows):
                if label.startswith("r"):
                    rot.append((label, np.degrees(D[:, j])))
                else:
                    series.append((label, 1e3 * D[:, j]))
            if series:
                panels.append((f"strap deflection at {name} (translation rows)", series, "mm"))
            if rot:
                panels.append((f"strap deflection at {name} (rotation rows)", rot, "deg"))
        return plot_panels(out / "strap_deflections.png", strap.t, panels, "Velcro strap deflections")


def load(path: Path, table: dict) -> ExoFingDynamics:
    where = str(path)
    check_keys(table, KEYS, where)
    model = resolve_relative(path, table.get("model", "../urdf/exofing.urdf"))
    strapped = resolve_relative(path, table.get("strapped_model", "../dynamics_models/exofing_strapped.urdf"))
    mt = table.get("motion", {})
    check_keys(mt, MOTION_KEYS, f"{where}: [motion]")
    motion = OpenCloseCycles(
        tuple(numbers(mt, "start", where, 2, ["54deg", "19.4deg"], unit="rad")),
        tuple(numbers(mt, "end", where, 2, ["34.5deg", "3.4deg"], unit="rad")),
        number(mt, "speed", where, 1.2, unit="rad/s", positive=True),
        number(mt, "blend", where, 0.04, unit="s", positive=True),
        number(mt, "dwell", where, 0.1, unit="s", nonnegative=True),
        int(mt.get("cycles", 3)), number(mt, "lead_in", where, 0.05, unit="s", nonnegative=True))
    ma = table.get("materials", {})
    check_keys(ma, MAT_KEYS, f"{where}: [materials]")
    d = Materials()
    mat = Materials(number(ma, "pla_density", where, d.pla_density, unit="kg/m^3", positive=True),
                    number(ma, "bar_width", where, d.bar_width, unit="m", positive=True),
                    number(ma, "bar_thickness", where, d.bar_thickness, unit="m", positive=True),
                    number(ma, "motor2_mass", where, d.motor2_mass, unit="kg", nonnegative=True),
                    number(ma, "tissue_density", where, d.tissue_density, unit="kg/m^3", positive=True),
                    tuple(numbers(ma, "phalanx_diameters", where, 3, list(d.phalanx_diameters), unit="m")))
    if min(mat.phalanx_diameters) <= 0:
        raise ProblemError(f"{where}: [materials] phalanx_diameters must be > 0")
    sa = table.get("straps", {})
    check_keys(sa, STRAP_KEYS, f"{where}: [straps]")
    ds = Straps()
    straps = Straps(number(sa, "stiffness", where, ds.stiffness, unit="N/m", positive=True),
                    number(sa, "damping", where, ds.damping, unit="N*s/m", nonnegative=True),
                    number(sa, "width", where, ds.width, unit="m", positive=True))
    fa = table.get("finger", {})
    check_keys(fa, FINGER_KEYS, f"{where}: [finger]")
    df = FingerJoints()
    finger = FingerJoints(df.joints, number(fa, "stiffness", where, df.stiffness, unit="N*m/rad", nonnegative=True),
                          number(fa, "damping", where, df.damping, unit="N*m*s/rad", nonnegative=True),
                          number(fa, "rest", where, df.rest, unit="rad"))
    si = table.get("simulation", {})
    check_keys(si, SIM_KEYS, f"{where}: [simulation]")
    dsim = SimulationSettings()
    method = str(si.get("method", dsim.method))
    if method not in METHODS:
        from exo_opt.errors import UnknownName
        raise UnknownName("integration method", method, list(METHODS), where=f"{where}: [simulation]")
    scales = tuple(float(x) for x in numbers(si, "damping_scales", where, None, list(dsim.damping_scales)))
    if any(x < 0 for x in scales):
        raise ProblemError(f"{where}: [simulation] damping_scales must be >= 0")
    cyc = si.get("sensitivity_cycles", dsim.sensitivity_cycles)
    if isinstance(cyc, bool) or not isinstance(cyc, int) or cyc < 1:
        raise ProblemError(f"{where}: [simulation] sensitivity_cycles must be an integer >= 1, got {cyc!r}")
    settings = SimulationSettings(number(si, "dt", where, dsim.dt, unit="s", positive=True), method,
                                  number(si, "rtol", where, dsim.rtol, positive=True),
                                  number(si, "atol", where, dsim.atol, positive=True),
                                  number(si, "baumgarte", where, dsim.baumgarte, unit="1/s", positive=True),
                                  scales, cyc,
                                  number(si, "periodic_tolerance", where, dsim.periodic_tolerance, nonnegative=True))
    ld = table.get("link_design", "exofing_link_design.toml")
    link_design = resolve_relative(path, ld) if ld else None
    if link_design is not None and not link_design.exists():
        raise ProblemError(f"{where}: link_design file {link_design} not found")
    for f in (model, strapped):
        if not Path(f).exists():
            raise ProblemError(f"{where}: model file {f} not found")
    cycles = mt.get("cycles", 3)
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
        raise ProblemError(f"{where}: [motion] cycles must be an integer >= 1, got {cycles!r}")
    return ExoFingDynamics(path, Path(model), Path(strapped), motion, mat, straps, finger, settings, link_design,
                           str(table.get("name", "exofing_dynamics")))
