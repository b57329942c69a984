"""ExoFing multibody dynamics (ExoFing seed sec. 3.2): the eight-bar with the finger inside,
PLA links, the finger as three phalanges, Velcro straps as spring-dampers, both motors
position controlled.

Model (``urdf/exofing.urdf``, loops e_loop, b_loop, c_prism):

* **Links from geometry** (:mod:`exo_opt.dynamics.mass_properties`): every linkage member is
  a PLA bar (density ``pla_density``, rectangular cross-section ``bar_width`` × ``bar_thickness``)
  between the joint and loop points of the model file (so a changed length parameter changes
  the mass): D0-D; D-E with the A0-B0 arm and motor 2 as a point mass at B0 (it is mounted on
  D-E); B0-B; A0-A; the triangle A-B, A-C, B-C; the rocker E-A2 (the proximal cuff) on the
  proximal phalanx. The phalanges are solid cylinders of soft-tissue density between their
  joints, with the lengths of the seed's Table I (MCP-PIP 43, PIP-DIP 28, DIP-tip 25 mm: the
  seed's average index finger, its ref. 15) and the diameters ``phalanx_diameters``.
* **Straps**: the finger meets the device at the cuff pin E (four-bar 1) and at the guide C
  (the distal phalanx). In the rigid model both are loop constraints; with straps they are
  :class:`~exo_opt.dynamics.constrained.CompliantClosure`s: a lumped linear spring-damper
  K, C on each constrained translation row (seed: K = 1000 N/mm, C = 1 N/(mm/s)) and, on the
  guide's rotation row, the rotational stiffness of a strap of width w with its stiffness
  spread evenly over the width, K w²/12 (and C w²/12). The linkage pin B stays rigid.
* **Finger joints**: torsional spring-dampers at PIP and DIP (seed: 50 N·mm/deg; rest at the
  extended finger, 0 rad), damping chosen (the seed's value is missing).
* **Motors**: δ and β prescribed (position-controlled servos), motor torque = the multiplier
  of the prescribed row (:class:`~exo_opt.dynamics.constrained.ConstrainedDynamics`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from exo_opt.dynamics.constrained import CompliantClosure, ConstrainedDynamics, JointSpringDamper
from exo_opt.dynamics.mass_properties import bar, cylinder, point_mass, set_link_inertia, total
from exo_opt.dynamics.motion import OpenCloseCycles
from exo_opt.errors import ProblemError
from exo_opt.model.closure import ClosureSolver
from exo_opt.model.statics import Statics
from exo_opt.model.system import System

DEG = np.pi / 180.0
#: the seed's spring-damper values (sec. 3.2), SI
SEED_STRAP_STIFFNESS = 1000.0e3          # N/m   (1000 N/mm)
SEED_STRAP_DAMPING = 1.0e3               # N·s/m (1 N/(mm/s))
SEED_JOINT_STIFFNESS = 50e-3 / DEG       # N·m/rad (50 N·mm/deg)
#: the seed's results (sec. 3.2, Figs. 8-11 and 14)
SEED = {"peak_motor_torque_Nm": 1.2, "peak_motor_power_W": {"delta": 1.5, "beta": 2.0, "total": 3.5},
        "peak_total_power_extension_W": 1.0}


@dataclass(frozen=True)
class Materials:
    """pla_density [kg/m³]; bar_width (in the plane), bar_thickness (along z) [m] of the PLA
    links; motor2_mass [kg] (motor 2 rides on D-E); tissue_density [kg/m³]; phalanx_diameters
    [m] (proximal, middle, distal)."""

    pla_density: float = 1240.0
    bar_width: float = 0.006
    bar_thickness: float = 0.004
    motor2_mass: float = 0.020
    tissue_density: float = 1100.0
    phalanx_diameters: tuple = (0.018, 0.016, 0.014)


@dataclass(frozen=True)
class Straps:
    """stiffness [N/m], damping [N·s/m] of each lumped strap element; width [m] of the distal
    strap (its rotational stiffness K w²/12); loops: the finger–device interfaces."""

    stiffness: float = SEED_STRAP_STIFFNESS
    damping: float = SEED_STRAP_DAMPING
    width: float = 0.020
    loops: tuple = ("strap_a2", "strap_a3", "strap_a4")

    def closures(self, system: System) -> dict:
        out = {}
        for name in self.loops:
            lp = next(lp for lp in system.loops if lp.name == name)
            rot = self.width ** 2 / 12.0
            out[name] = CompliantClosure(self.stiffness, self.damping, self.stiffness * rot, self.damping * rot) \
                if any(np.linalg.norm(lp.B[3:], axis=0) > 0.5) else CompliantClosure(self.stiffness, self.damping)
        return out


@dataclass(frozen=True)
class FingerJoints:
    """Torsional spring-dampers at the finger joints: stiffness [N·m/rad], damping
    [N·m·s/rad], rest angle [rad]."""

    joints: tuple = ("pip", "dip")
    stiffness: float = SEED_JOINT_STIFFNESS
    damping: float = 1e-3 * SEED_JOINT_STIFFNESS
    rest: float = 0.0

    def elements(self, scale: float = 1.0) -> list:
        return [JointSpringDamper(j, self.stiffness, scale * self.damping, self.rest) for j in self.joints]


def _loop_point(system: System, loop: str, which: str) -> np.ndarray:
    ls = next(lp.spec for lp in system.loops if lp.name == loop)
    return np.asarray(ls.xyz1 if which == "link1" else ls.xyz2, float)


def _joint_origin(system: System, joint: str) -> np.ndarray:
    model = system.model
    if model.existJointName(joint):
        return np.array(model.jointPlacements[model.getJointId(joint)].translation)
    fid = model.getFrameId(joint, pin.FrameType.FIXED_JOINT)
    return np.array(model.frames[fid].placement.translation)


def link_geometry(system: System) -> dict:
    """Per link, its parts as ("bar" | "cylinder" | "motor", points, phalanx index) in the link
    frame, read from the model's joint and loop points [m]. The rocker E-A2 is a bar on its own
    body where the model has one (``rocker_ea2``, the strapped model), else on the proximal
    phalanx; the thimble (strapped model) is a 15 mm PLA bar along its guide."""
    o = np.zeros(3)
    jp = lambda n: _joint_origin(system, n)  # noqa: E731
    B0 = jp("beta")
    links = {f.name for f in system.model.frames}
    e_on = next(lp.spec.link2 for lp in system.loops if lp.name == "e_loop")
    geo = {
        "crank_d0d": [("bar", (o, jp("d_joint")))],
        "coupler_de": [("bar", (o, _loop_point(system, "e_loop", "link1"))), ("bar", (jp("a0_joint"), B0)),
                       ("motor", (B0,))],
        "crank_b0b": [("bar", (o, _loop_point(system, "b_loop", "link1")))],
        "rocker_a0a": [("bar", (o, jp("a_joint")))],
        "coupler_bac": [("bar", (o, _loop_point(system, "b_loop", "link2"))), ("bar", (o, jp("c_point"))),
                        ("bar", (_loop_point(system, "b_loop", "link2"), jp("c_point")))],
        "proximal": [("cylinder", (o, jp("pip")), 0)],
        "middle": [("cylinder", (o, jp("dip")), 1)],
        "distal": [("cylinder", (o, jp("tip")), 2)],
    }
    geo.setdefault(e_on, []).append(("bar", (o, _loop_point(system, "e_loop", "link2"))))
    if "thimble" in links:
        geo["thimble"] = [("bar", (np.array([-0.0075, 0, 0]), np.array([0.0075, 0, 0])))]
    return geo


def apply_materials(system: System, mat: Materials) -> dict:
    """Write the inertias from geometry into ``system``'s model; returns per link its mass [kg]
    and I_zz about its centre of mass [kg·m²], and the PLA total."""
    out, pla = {}, 0.0
    for link, parts in link_geometry(system).items():
        inertias = []
        for part in parts:
            kind, pts = part[0], part[1]
            if kind == "bar":
                inertias.append(bar(*pts, mat.bar_width, mat.bar_thickness, mat.pla_density))
                pla += inertias[-1].mass
            elif kind == "cylinder":
                inertias.append(cylinder(*pts, mat.phalanx_diameters[part[2]], mat.tissue_density))
            elif mat.motor2_mass > 0:
                inertias.append(point_mass(pts[0], mat.motor2_mass))
        I = total(inertias)
        set_link_inertia(system, link, I)
        c = np.array(I.lever)
        Izz_c = float(I.inertia[2, 2])
        out[link] = {"mass_kg": float(I.mass), "com_m": c.tolist(), "Izz_com_kgm2": Izz_c}
    out["pla_total_kg"] = pla
    return out


@dataclass
class Run:
    """A simulated motion sampled at ``t`` [s]: q, v (N×nq); motor torques [N·m] and
    mechanical powers [W] (N×2, prescribed-coordinate order); phase (+1 closing, −1 opening,
    0 rest); per compliant loop its row deflections [m | rad] and forces [N | N·m]; energy [J],
    dissipation [W], rigid-loop residual [m]; solver statistics."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    motor: np.ndarray
    power: np.ndarray
    phase: np.ndarray
    deflection: dict = field(default_factory=dict)
    force: dict = field(default_factory=dict)
    energy: np.ndarray | None = None
    dissipation: np.ndarray | None = None
    residual: np.ndarray | None = None
    stats: dict = field(default_factory=dict)


def closed_start(system: System, motion: OpenCloseCycles) -> np.ndarray:
    """Rigid closure of the mechanism at the motion's start."""
    q = ClosureSolver(system).solve(np.asarray(motion.start, float), check_singular=False).q
    return q


def strapped_guess(rigid: System, strapped: System, q_rigid: np.ndarray) -> np.ndarray:
    """A configuration of the strapped model from a closed one of the rigid model: shared
    coordinates copied by name, the rocker at the MCP angle, the thimble slide at the distal
    phalanx's position along the guide (frames of the rigid model's c_prism loop)."""
    q = strapped.q_reference.copy()
    for k, name in enumerate(strapped.coordinate_names):
        if name in rigid.coordinate_names:
            q[k] = q_rigid[rigid.index(name)]
    if "rocker" in strapped.coordinate_names:
        q[strapped.index("rocker")] = q_rigid[rigid.index("mcp")]
    if "slide" in strapped.coordinate_names and rigid.model.existFrame("c_prism__1"):
        M1 = rigid.frame_placement(q_rigid, "c_prism__1")
        M2 = rigid.frame_placement(q_rigid, "c_prism__2")
        q[strapped.index("slide")] = float(M1.actInv(M2).translation[0])
    return q


def loop_rows(system: System, q: np.ndarray, loops) -> dict:
    """Residual rows r [m | -] of the named loops at each configuration of q (N×nq)."""
    k, slices = 0, {}
    for lp in system.loops:
        slices[lp.name] = slice(k, k + lp.m)
        k += lp.m
    data = system.model.createData()
    R = np.array([system.loop_residual(qk, data) for qk in np.atleast_2d(q)])
    return {name: R[:, slices[name]] for name in loops}


def simulate(dyn: ConstrainedDynamics, motion: OpenCloseCycles, dt: float = 2e-3, method: str = "BDF",
             rtol: float = 1e-4, atol: float = 1e-7, duration: float | None = None, interface=(),
             q_guess: np.ndarray | None = None, periodic: float | None = None) -> Run:
    """Run the closed-chain dynamics along the prescribed motion, sampled every ``dt`` [s].

    With free coordinates left (compliant closures), ``scipy`` ``solve_ivp`` integrates from
    rest at the static equilibrium of the motion's start (implicit ``BDF`` by default — the
    straps are stiff — with a finite-difference Jacobian, piecewise between the times where the
    prescribed acceleration jumps). When the rigid rows fix every coordinate (rigid loops and
    prescribed inputs, 0 DOF) the motion is kinematic: q(t) closes the loops at q*(t),
    v = T v* (tangent map), and the KKT system gives accelerations and forces. ``interface``:
    loops whose rows are reported as deflections in both cases; q_guess: starting guess of the
    start configuration (default: the rigid closure of ``dyn.system`` at the motion's start).

    ``periodic`` (integrated runs of several :class:`OpenCloseCycles`): the first cycle is
    integrated, sampled also at the times of the later cycles shifted back by whole cycles
    (period 2 (stroke + dwell)); if the state y at the end of that cycle equals the state at
    the start of its first stroke to within ``periodic`` times the integrator's error scale,
    |Δy_i| ≤ periodic (atol + rtol |y_i|) for every i, the later cycles are those samples (the
    motion is periodic and the system has come back to rest); otherwise they are integrated.
    ``stats["periodicity"]`` reports the check."""
    sysm = dyn.system
    n = sysm.nq
    T = motion.duration if duration is None else float(duration)
    t_eval = np.arange(0.0, T + 0.5 * dt, dt)
    nfev = [0]
    stats = {"jacobians": 0}
    if dyn.n_rigid == n and not dyn.compliant:
        solver = ClosureSolver(sysm, independent=list(dyn.prescribed))
        guess, Q, V = None, [], []
        for t in t_eval:
            qs, vs, _ = motion(t)
            guess = solver.solve(qs, guess, check_singular=False).q
            Q.append(guess)
            V.append(solver.tangent_map(guess) @ vs)
        sol = type("Sol", (), {"t": t_eval, "y": np.hstack([np.array(Q), np.array(V)]).T})
        method = "kinematic (0 DOF: closure + tangent map + KKT)"
    else:
        from scipy.integrate import solve_ivp

        q0 = closed_start(sysm, motion) if q_guess is None else np.asarray(q_guess, float)
        if dyn.compliant:
            q0 = dyn.static_equilibrium(q0, np.asarray(motion.start, float))

        def rhs(t, y):
            nfev[0] += 1
            return np.concatenate([y[n:], dyn.evaluate(y[:n], y[n:], motion(t)).a])

        def jac(t, y):
            J = np.zeros((2 * n, 2 * n))
            J[:n, n:] = np.eye(n)
            h, ref = 1e-7, motion(t)
            a0 = dyn.evaluate(y[:n], y[n:], ref).a
            for k in range(2 * n):
                e = np.zeros(2 * n)
                e[k] = h
                J[n:, k] = (dyn.evaluate(y[:n] + e[:n], y[n:] + e[n:], ref).a - a0) / h
            nfev[0] += 2 * n + 1
            stats["jacobians"] += 1
            return J

        def integrate(y, t_from, t_to, times):
            """States at ``times`` (sorted, in [t_from, t_to]) and at t_to, integrating piecewise
            between the breakpoints of the motion."""
            edges = [t_from] + [b for b in motion.breakpoints() if t_from < b < t_to] + [t_to]
            ts, ys = [], []
            for k, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
                if b - a < 1e-12:
                    continue
                last = k == len(edges) - 2
                inside = times[(times >= a) & ((times <= b) if last else (times < b))]
                sol = solve_ivp(rhs, (a, b), y, method=method, t_eval=np.unique(np.concatenate([inside, [b]])),
                                rtol=rtol, atol=atol, jac=jac if method in ("Radau", "BDF") else None)
                if not sol.success:
                    raise ProblemError(f"dynamics integration failed at t = {a:.4f} s: {sol.message}")
                y = sol.y[:, -1]
                keep = np.isin(sol.t, inside)
                ts.append(sol.t[keep])
                ys.append(sol.y[:, keep])
            return np.concatenate(ts), np.concatenate(ys, axis=1), y

        y0 = np.concatenate([q0, np.zeros(n)])
        period = 2.0 * (motion.stroke + motion.dwell) if isinstance(motion, OpenCloseCycles) else None
        T1 = motion.lead_in + period if period else T
        if periodic and period and T > T1 + 1e-12:
            # one cycle, sampled also at the phase-equivalent times of the later cycles
            t_eval = t_eval[t_eval <= T + 1e-12]
            later = t_eval[t_eval > T1]
            src = motion.lead_in + np.mod(later - motion.lead_in, period)
            times = np.unique(np.concatenate([t_eval[t_eval <= T1], src, [motion.lead_in]]))
            first = t_eval[t_eval <= T1]
            tt, yy, y1 = integrate(y0, 0.0, T1, times)
            ref = yy[:, int(np.argmin(np.abs(tt - motion.lead_in)))]
            gap = np.abs(y1 - ref) / (atol + rtol * np.abs(ref))
            stats["periodicity"] = {"cycle_s": period, "max_state_change_over_tolerance": float(np.max(gap)),
                                    "max_position_change": float(np.max(np.abs(y1[:n] - ref[:n]))),
                                    "max_speed_at_cycle_end": float(np.max(np.abs(y1[n:])))}
            if np.max(gap) <= periodic:
                pos = {float(t): j for j, t in enumerate(tt)}
                cols = [pos[float(t)] for t in first] + [int(np.argmin(np.abs(tt - x))) for x in src]
                stats["periodicity"]["later_cycles"] = "copied from the first (periodic within the tolerance)"
                sol = type("Sol", (), {"t": t_eval[:len(cols)], "y": yy[:, cols]})
            else:
                stats["periodicity"]["later_cycles"] = "integrated (not periodic within the tolerance)"
                t2, y2, _ = integrate(y1, T1, T, t_eval[t_eval > T1])
                keep = np.isin(tt, first)
                sol = type("Sol", (), {"t": np.concatenate([tt[keep], t2]),
                                       "y": np.concatenate([yy[:, keep], y2], axis=1)})
        else:
            tt, yy, _ = integrate(y0, 0.0, T, t_eval)
            sol = type("Sol", (), {"t": tt, "y": yy})
    Y = sol.y.T
    motor, energy, diss, res = [], [], [], []
    force = {k: [] for k in interface}
    for t, y in zip(sol.t, Y):
        st = dyn.evaluate(y[:n], y[n:], motion(t))
        motor.append(st.motor)
        energy.append(st.energy)
        diss.append(st.dissipation)
        res.append(st.residual)
        for k in interface:
            force[k].append(st.compliant_force[k] if k in st.compliant_force else np.full(
                next(lp.m for lp in sysm.loops if lp.name == k), np.nan))
    motor = np.array(motor)
    V = Y[:, n:]
    power = motor * V[:, dyn.i_pre]
    phase = np.array([motion.phase(t) for t in sol.t])
    defl = loop_rows(sysm, Y[:, :n], interface)
    return Run(sol.t, Y[:, :n], V, motor, power, phase, defl, {k: np.array(v) for k, v in force.items()},
               np.array(energy), np.array(diss), np.array(res),
               {"method": method, "rhs_evaluations": nfev[0], "samples": int(sol.t.size), "rtol": rtol,
                "atol": atol, **stats})


def quasi_static(system: System, motion: OpenCloseCycles, joints: FingerJoints, t: np.ndarray) -> Run:
    """Motor torques of the rigid model without inertia or damping along the same motion:
    the loops closed at q*(t) (:class:`ClosureSolver`) and the static equilibrium with the
    finger-joint springs (:class:`Statics`, virtual work / multipliers); power τ·v*."""
    solver = ClosureSolver(system)
    statics = Statics(system, solver)
    idx = system.indices(list(joints.joints))
    guess, Q, motor, V = None, [], [], []
    for tk in t:
        qs, vs, _ = motion(tk)
        guess = solver.solve(qs, guess, check_singular=False).q
        tau_f = {j: joints.stiffness * (guess[i] - joints.rest) for j, i in zip(joints.joints, idx)}
        motor.append(statics.solve(guess, tau_f, include_springs=False).actuator_torques)
        Q.append(guess)
        V.append(vs)
    motor, V = np.array(motor), np.array(V)
    return Run(np.asarray(t), np.array(Q), np.zeros((len(t), system.nq)), motor, motor * V,
               np.array([motion.phase(x) for x in t]))


def peak_decomposition(dyn: ConstrainedDynamics, run: Run, k: int, motion: OpenCloseCycles,
                       gravity: tuple = (0.0, 9.81, 0.0)) -> dict:
    """Split the motor torques of a 0-DOF run (rigid loops, both inputs prescribed) at sample
    ``k`` into its sources [N·m]. On the closed chain the motor torques are
    τ_a = Tᵀ (M v̇ + C(q, v) v − Q),  T = ∂q/∂q_a (tangent map: J_c T = 0, S_a T = I),
    so with Q = −Σ_j e_j (k_j (q_j − q_j0) + c_j q̇_j) each term is a share: ``inertia``
    Tᵀ(M v̇ + C v), per finger joint its ``spring`` Tᵀe_j k_j(q_j − q_j0) and ``damping``
    Tᵀe_j c_j q̇_j; ``sum`` of the shares against the run's ``motor``. ``gravity_if_in_plane``:
    Tᵀ g(q) with world gravity ``gravity`` [m/s²] in the model plane (palm down by default:
    +y toward the palm) — the model has none, so it is not in the sum."""
    sysm, model = dyn.system, dyn.system.model
    if dyn.compliant or dyn.n_rigid != sysm.nq:
        raise ProblemError("peak_decomposition needs a 0-DOF model (rigid loops and prescribed inputs fix every "
                           f"coordinate); {sysm.path} has compliant loops or free coordinates")
    q, v = run.q[k], run.v[k]
    st = dyn.evaluate(q, v, motion(run.t[k]))
    T = ClosureSolver(sysm, independent=list(dyn.prescribed)).tangent_map(q)
    data = model.createData()
    saved = model.gravity.copy()
    try:
        model.gravity = pin.Motion(np.zeros(3), np.zeros(3))
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        Cv = pin.rnea(model, data, q, v, np.zeros(sysm.nq))
        model.gravity = pin.Motion(np.asarray(gravity, float), np.zeros(3))
        g = pin.computeGeneralizedGravity(model, data, q)
    finally:
        model.gravity = saved
    shares = {"inertia": T.T @ (M @ st.a + Cv)}
    for j in dyn.joints:
        i = sysm.index(j.joint)
        shares[f"{j.joint}_spring"] = T[i] * j.stiffness * (q[i] - j.rest)
        shares[f"{j.joint}_damping"] = T[i] * j.damping * v[i]
    total = sum(shares.values())
    motors = list(dyn.prescribed)
    out = {name: dict(zip(motors, map(float, val))) for name, val in shares.items()}
    out["sum"] = dict(zip(motors, map(float, total)))
    out["motor"] = dict(zip(motors, map(float, st.motor)))
    out["gravity_if_in_plane"] = dict(zip(motors, map(float, T.T @ g)))
    out["t"] = float(run.t[k])
    out["configuration"] = {n: float(q[sysm.index(n)]) for n in ("delta", "beta", "mcp", "pip", "dip")
                            if n in sysm.coordinate_names}
    return out
