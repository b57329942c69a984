"""How much the ExoFing peak motor torque depends on the reconstructed geometry, and what the
peak is made of.

The seed's Table I gives the link lengths but not nine values the model needs; the model file
(``urdf/exofing.urdf``, header) reconstructs them from the seed's kinematics. This module
perturbs those values, measures how well the seed's kinematic statements pin them, and how
far the quasi-static peak motor torque can move while the kinematics still agree with the
seed (:func:`reconstruction_sensitivity`); and it splits a peak motor torque into the shares
of the finger springs, the finger damping, inertia and the straps (:func:`peak_decomposition`).

**Reconstructed values** p (``RECONSTRUCTED``; SI): E-A2 length L [m]; A2-A1 [m]; the angle
φ of E-A2 to the proximal phalanx axis [rad]; the angle ψ of A0-B0 to D-E [rad]; the zero ζ
of motor 2 (crank angle = ζ − β) [rad]; the guide offset h of the distal phalanx axis from C
[m]; the guide angle γ to A-C (the seed's "almost 57°") [rad]; the position (o_x, o_y) [m] of
the Fig. 3 frame, which moves point C as read in that frame and nothing else.

**Kinematic statements of the seed** y(p), with their reading tolerances σ_y
(``TARGETS``): point C at the start and at the end of the flexion, about (100, 30) mm and
(65, 70) mm in the Fig. 3 frame (numbers given to 5 mm: ±2.5 mm); the toggle of four-bar 1
"at about 34°" (±0.5°), where D-E and E-A2 align, from the closed form
|D(δ*) − A2| = |DE − L| with D(δ) = D0 + l_D0D (cos δ, sin δ).

**Quasi-static peak** τ̂(p) = max over the flexion and both motors of |τ_a|, τ_a = T_aᵀ τ_s
(virtual work, :func:`exo_opt.dynamics.exofing.quasi_static`; τ_s the PIP/DIP spring torques).

**How well the kinematics pin p.** J = ∂y/∂p and g = ∂τ̂/∂p by central differences. With a
prior box |Δp_i| ≤ b_i (plausible CAD values, ``BOX``) as σ_i = b_i, the linearized fit gives
the covariance C = (Jᵀ W J + diag(b)⁻²)⁻¹, W = diag(σ_y)⁻²; √C_ii / b_i near 1 means the
kinematics leave p_i free, near 0 that they pin it. The singular values of W^½ J diag(b) count
the combinations the kinematics pin (values > 1).

**Range of the peak.** The linear programs min / max g·Δp subject to |y(p₀) + J Δp − y_seed|
≤ σ_y (the seed's reading) and |Δp_i| ≤ b_i give the extreme geometries; each is re-evaluated
on the full nonlinear model (closure, statics, toggle), shrunk by halves until its kinematics
are within the tolerances, and its peak torque is reported."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from exo_opt.dynamics.exofing import FingerJoints, quasi_static
from exo_opt.dynamics.motion import OpenCloseCycles
from exo_opt.errors import ClosureDidNotConverge, ExoOptError
from exo_opt.model.system import System

DEG = np.pi / 180.0
#: reconstructed values: name -> (unit, prior half-range b)
RECONSTRUCTED = {
    "l_EA2": ("m", 0.005), "l_A2A1": ("m", 0.005), "phi_EA2": ("rad", 10 * DEG), "psi_B0": ("rad", 10 * DEG),
    "zeta_motor2": ("rad", 10 * DEG), "h_guide": ("m", 0.003), "gamma_guide": ("rad", 2 * DEG),
    "origin_x": ("m", 0.02), "origin_y": ("m", 0.02)}
#: the seed's kinematic statements: name -> (value, tolerance) [m | rad]
TARGETS = {"C_start_x": (0.100, 0.0025), "C_start_y": (0.030, 0.0025), "C_end_x": (0.065, 0.0025),
           "C_end_y": (0.070, 0.0025), "toggle_delta": (34.0 * DEG, 0.5 * DEG)}
_STEP = {"m": 1e-6, "rad": 0.002 * DEG}


def _Rz(a: float) -> np.ndarray:
    return pin.rpy.rpyToMatrix(0.0, 0.0, float(a))


class ExoFingGeometry:
    """Edits the reconstructed values of an ExoFing ``System`` in place (``apply``) from the
    placements it was loaded with; ``nominal`` holds those values read from the model."""

    def __init__(self, system: System):
        self.system = s = system
        m = s.model
        self._loops = {lp.name: lp for lp in s.loops}
        self._fp = {(n, w): m.frames[getattr(self._loops[n], "frame1" if w == "link1" else "frame2")].placement.copy()
                    for n, w in (("e_loop", "link2"), ("c_prism", "link1"), ("c_prism", "link2"))}
        self._jp = {j: m.jointPlacements[m.getJointId(j)].copy() for j in ("delta", "beta", "mcp", "a0_joint")}
        e2 = np.asarray(self._loops["e_loop"].spec.xyz2, float)
        a0 = self._jp["a0_joint"].translation
        b0 = self._jp["beta"].translation - a0
        c_off = np.asarray(self._loops["c_prism"].spec.xyz1, float)
        self._ac = float(np.arctan2(c_off[1], c_off[0]))
        self._a0b0 = float(np.hypot(b0[0], b0[1]))
        self.nominal = {
            "l_EA2": float(np.hypot(e2[0], e2[1])), "phi_EA2": float(np.arctan2(e2[1], e2[0])),
            "l_A2A1": float(self._jp["mcp"].translation[0] - self._jp["delta"].translation[0]),
            "psi_B0": float(np.arctan2(b0[1], b0[0])),
            "zeta_motor2": float(pin.rpy.matrixToRpy(self._jp["beta"].rotation)[2]),
            "h_guide": float(self._loops["c_prism"].spec.xyz2[1]),
            "gamma_guide": float(self._loops["c_prism"].spec.rpy1[2]) - self._ac,
            "origin_x": 0.0, "origin_y": 0.0}
        self.values = dict(self.nominal)

    def _set_loop_point(self, loop: str, which: str, xyz=None, rot=None) -> None:
        lp = self._loops[loop]
        spec = lp.spec
        fid = lp.frame1 if which == "link1" else lp.frame2
        P0 = self._fp[(loop, which)]
        off0 = pin.SE3(pin.rpy.rpyToMatrix(*(spec.rpy1 if which == "link1" else spec.rpy2)),
                       np.asarray(spec.xyz1 if which == "link1" else spec.xyz2, float))
        body = P0 * off0.inverse()
        off = pin.SE3(off0.rotation if rot is None else rot, off0.translation if xyz is None else np.asarray(xyz, float))
        fr = self.system.model.frames[fid]
        fr.placement = body * off
        self.system.model.frames[fid] = fr

    def apply(self, values: dict | None = None) -> None:
        """Write the reconstructed values (nominal where not given) into the model."""
        v = {**self.nominal, **(values or {})}
        unknown = set(v) - set(self.nominal)
        if unknown:
            from exo_opt.errors import UnknownName
            raise UnknownName("reconstructed value", sorted(unknown)[0], sorted(self.nominal))
        m = self.system.model
        self._set_loop_point("e_loop", "link2", v["l_EA2"] * np.array([np.cos(v["phi_EA2"]), np.sin(v["phi_EA2"]), 0.0]))
        jd = self._jp["delta"].copy()
        t = jd.translation.copy()
        t[0] = self._jp["mcp"].translation[0] - v["l_A2A1"]
        jd.translation = t
        m.jointPlacements[m.getJointId("delta")] = jd
        jb = pin.SE3(_Rz(v["zeta_motor2"]), self._jp["a0_joint"].translation
                     + self._a0b0 * np.array([np.cos(v["psi_B0"]), np.sin(v["psi_B0"]), 0.0]))
        m.jointPlacements[m.getJointId("beta")] = jb
        self._set_loop_point("c_prism", "link2", [0.0, v["h_guide"], 0.0])
        self._set_loop_point("c_prism", "link1", rot=_Rz(self._ac + v["gamma_guide"]))
        self.values = v

    def toggle_delta(self) -> float:
        """δ* [rad] of four-bar 1 (D-E and E-A2 aligned, folded): |D(δ*) − A2| = DE − L, the root
        between the crank angle where D is nearest to A2 and 54° (Brent). ValueError when the
        distance never falls to DE − L (no toggle)."""
        from scipy.optimize import brentq

        m = self.system.model
        D0 = np.array(m.jointPlacements[m.getJointId("delta")].translation[:2])
        A2 = np.array(self._jp["mcp"].translation[:2])
        l1 = float(m.jointPlacements[m.getJointId("d_joint")].translation[0])
        de = float(np.asarray(self._loops["e_loop"].spec.xyz1)[0])
        L = self.values["l_EA2"]
        f = lambda d: np.linalg.norm(D0 + l1 * np.array([np.cos(d), np.sin(d)]) - A2) - abs(de - L)  # noqa: E731
        d_min = float(np.arctan2(*(A2 - D0)[::-1]))       # D nearest to A2
        if f(d_min) >= 0.0:
            raise ValueError("four-bar 1 has no toggle: |D - A2| > |DE - E-A2| for every crank angle")
        return float(brentq(f, d_min, 54 * DEG, xtol=1e-13))


@dataclass(frozen=True)
class Evaluation:
    """One geometry: kinematic statements y [m | rad] (``TARGETS`` order), quasi-static peak
    motor torques [N·m] per motor and overall, finger posture at start and end [rad]."""

    targets: dict
    peak: dict
    posture: dict


def evaluate(geo: ExoFingGeometry, motion: OpenCloseCycles, joints: FingerJoints, samples: int = 41,
             values: dict | None = None) -> Evaluation:
    """Apply ``values``, close the flexion at ``samples`` points and return y(p) and τ̂(p)."""
    geo.apply(values)
    s = geo.system
    t = np.linspace(motion.lead_in, motion.lead_in + motion.stroke, samples)
    qs = quasi_static(s, motion, joints, t)
    o = np.array([geo.values["origin_x"], geo.values["origin_y"]])
    C0 = np.array(s.frame_placement(qs.q[0], "point_c").translation[:2]) + o
    C1 = np.array(s.frame_placement(qs.q[-1], "point_c").translation[:2]) + o
    y = {"C_start_x": C0[0], "C_start_y": C0[1], "C_end_x": C1[0], "C_end_y": C1[1],
         "toggle_delta": geo.toggle_delta()}
    pk = np.max(np.abs(qs.motor), axis=0)
    fi = s.indices(["mcp", "pip", "dip"])
    posture = {"start": dict(zip(("mcp", "pip", "dip"), map(float, qs.q[0, fi]))),
               "end": dict(zip(("mcp", "pip", "dip"), map(float, qs.q[-1, fi])))}
    return Evaluation({k: float(v) for k, v in y.items()},
                      {"delta": float(pk[0]), "beta": float(pk[1]), "max": float(pk.max())}, posture)


def reconstruction_sensitivity(system: System, motion: OpenCloseCycles, joints: FingerJoints,
                               samples: int = 41, seed_peak: float = 1.2) -> dict:
    """Jacobians of the seed's kinematic statements and of the quasi-static peak torque with
    respect to the reconstructed values, how well the kinematics pin each value, and the range
    of the peak over the geometries that still agree with the seed's kinematics (module
    docstring). ``seed_match``: when the lowest geometry's peak is below ``seed_peak`` [N·m], the
    geometry on the way to it (p₀ + s Δp_lowest, s by bisection) whose peak equals it.
    ``paths``: the peak at 7 evenly spaced fractions of the way from the reconstruction to each
    extreme geometry; ``peak_range_within_tolerance``: the lowest and highest peak [N·m] among all
    evaluated geometries whose kinematics are within the tolerances. ``system`` is edited and restored to its nominal geometry. SI throughout."""
    from scipy.optimize import linprog

    geo = ExoFingGeometry(system)
    names = list(RECONSTRUCTED)
    tnames = list(TARGETS)
    try:
        base = evaluate(geo, motion, joints, samples)
        J = np.zeros((len(tnames), len(names)))
        g = np.zeros(len(names))
        for j, n in enumerate(names):
            h = _STEP[RECONSTRUCTED[n][0]]
            ep = evaluate(geo, motion, joints, samples, {n: geo.nominal[n] + h})
            em = evaluate(geo, motion, joints, samples, {n: geo.nominal[n] - h})
            J[:, j] = [(ep.targets[k] - em.targets[k]) / (2 * h) for k in tnames]
            g[j] = (ep.peak["max"] - em.peak["max"]) / (2 * h)
        b = np.array([RECONSTRUCTED[n][1] for n in names])
        y0 = np.array([base.targets[k] for k in tnames])
        ys = np.array([TARGETS[k][0] for k in tnames])
        sy = np.array([TARGETS[k][1] for k in tnames])
        Wh = J / sy[:, None]
        cov = np.linalg.inv(Wh.T @ Wh + np.diag(b ** -2.0))
        sv = np.linalg.svd(Wh * b[None, :], compute_uv=False)
        # linear programs over Δp: |y0 + J Δp − ys| <= sy, |Δp| <= b
        A = np.vstack([J, -J])
        ub = np.concatenate([ys + sy - y0, -(ys - sy - y0)])
        extremes = {}
        for label, c in (("lowest", g), ("highest", -g)):
            lp = linprog(c, A_ub=A, b_ub=ub, bounds=list(zip(-b, b)), method="highs")
            dp = lp.x if lp.success else np.zeros(len(names))
            extremes[label] = _verified(geo, motion, joints, samples, names, dp, sy, ys, lp.success,
                                        float(base.peak["max"] + g @ dp))
        paths = {}
        for label, ext in extremes.items():
            if ext["peak_motor_torque"] is None:
                continue
            dp = {n: ext["values"][n] - geo.nominal[n] for n in names}
            pts = []
            for f in np.linspace(0.0, 1.0, 7):
                ev = evaluate(geo, motion, joints, samples, {n: geo.nominal[n] + f * dp[n] for n in names})
                y = np.array([ev.targets[n] for n in tnames])
                pts.append({"fraction": float(f), "peak_motor_torque": ev.peak["max"],
                            "within_tolerance": bool(np.all(np.abs(y - ys) <= sy * (1 + 1e-6)))})
            paths[label] = pts
        ok = [p["peak_motor_torque"] for pts in paths.values() for p in pts if p["within_tolerance"]]
        ok += [e["peak_motor_torque"]["max"] for e in extremes.values() if e["peak_motor_torque"] is not None]
        peak_range = [float(min(ok)), float(max(ok))]
        match = _seed_match(geo, motion, joints, samples, names, extremes["lowest"], base.peak["max"], seed_peak, sy, ys)
    finally:
        geo.apply()
    return {
        "values": {n: {"nominal": geo.nominal[n], "unit": RECONSTRUCTED[n][0], "prior_half_range": RECONSTRUCTED[n][1],
                       "pinned_std": float(np.sqrt(cov[j, j])),
                       "pinned_fraction": float(np.sqrt(cov[j, j]) / b[j]),
                       "dpeak_dvalue": float(g[j])} for j, n in enumerate(names)},
        "targets": {k: {"seed": TARGETS[k][0], "tolerance": TARGETS[k][1], "model": base.targets[k]} for k in tnames},
        "kinematic_jacobian": J.tolist(), "kinematic_singular_values": sv.tolist(),
        "pinned_combinations": int(np.sum(sv > 1.0)),
        "nominal": {"peak_motor_torque": base.peak, "posture": base.posture},
        "peak_std_linear": float(np.sqrt(g @ cov @ g)),
        "extremes": extremes, "paths": paths, "peak_range_within_tolerance": peak_range, "seed_match": match,
        "samples": samples}


def _verified(geo, motion, joints, samples, names, dp, sy, ys, ok, linear) -> dict:
    """The LP geometry p₀ + s Δp on the nonlinear model, s = 1, ½, ¼, ... until its kinematic
    statements are within the tolerances (at most 6 halvings)."""
    tn = list(TARGETS)
    for k in range(7):
        s = 0.5 ** k
        vals = {n: geo.nominal[n] + s * d for n, d in zip(names, dp)}
        try:
            ev = evaluate(geo, motion, joints, samples, vals)
        except (ClosureDidNotConverge, ExoOptError, ValueError):
            continue
        y = np.array([ev.targets[n] for n in tn])
        if np.all(np.abs(y - ys) <= sy * (1 + 1e-6)):
            return {"lp_success": bool(ok), "linear_prediction": linear, "scale": s,
                    "values": {n: float(v) for n, v in vals.items()}, "peak_motor_torque": ev.peak,
                    "targets": ev.targets, "posture": ev.posture}
    return {"lp_success": bool(ok), "linear_prediction": linear, "scale": 0.0, "values": dict(geo.nominal),
            "peak_motor_torque": None, "targets": None, "posture": None}


def _seed_match(geo, motion, joints, samples, names, lowest, nominal_peak, seed_peak, sy, ys) -> dict | None:
    """Bisection on s ∈ [0, s_lowest] for the peak = ``seed_peak`` along the lowest LP direction."""
    if lowest["peak_motor_torque"] is None or not lowest["peak_motor_torque"]["max"] < seed_peak < nominal_peak:
        return None
    dp = {n: (lowest["values"][n] - geo.nominal[n]) for n in names}
    lo, hi = 0.0, 1.0
    ev = None
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        ev = evaluate(geo, motion, joints, samples, {n: geo.nominal[n] + mid * dp[n] for n in names})
        if ev.peak["max"] > seed_peak:
            lo = mid
        else:
            hi = mid
        if abs(ev.peak["max"] - seed_peak) < 1e-4:
            break
    y = np.array([ev.targets[n] for n in TARGETS])
    return {"scale_of_lowest": mid, "values": dict(geo.values), "peak_motor_torque": ev.peak, "targets": ev.targets,
            "within_tolerance": bool(np.all(np.abs(y - ys) <= sy * (1 + 1e-6))), "posture": ev.posture}
