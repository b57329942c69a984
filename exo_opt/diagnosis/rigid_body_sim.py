"""Forward simulation of a URDF chain, open or with loop joints, with hidden joint effects
(test recordings).

A code path independent of the one the doctor fits with (which evaluates inverse dynamics,
RNEA, on filtered and differentiated measurements): the motion is *integrated* from the
forward dynamics, Pinocchio's articulated-body algorithm, with classic RK4 at ``dt_sim``:

    q̈ = ABA(q, q̇, τ_cmd − τ_f(q̇)),   rotor inertia I_a as ``model.armature`` (inside ABA),
    τ_f = b q̇ + f_c                    (the effects' exact parts),

with the Coulomb torque f_c held over each step and chosen by time stepping (Moreau): the
torque that would stop the joint within the step, projected onto |f_c| ≤ F_c — F_c sign(q̇)
while the joint slides, the balancing torque while the applied torque cannot overcome F_c
(stiction at q̇ = 0: the Euler estimate of that torque, then two corrections so that the RK4
step itself ends at rest; an explicit sign(q̇) would instead chatter around zero velocity on
small inertias and leave a false mean velocity with a reduced mean friction);

on a model with loop joints the whole tree state (q, q̇) is integrated with the tree
acceleration of Pinocchio's constrained dynamics, ``pin.constraintDynamics``, each loop joint
a 3D rigid constraint between its two frames with Baumgarte stabilization of the drift (the
KKT system of the tree and its loop forces, not the projected equations Tᵀ RNEA the fit
uses), the controller acting on the independent joints without gravity feed-forward;

driven by a PD controller with gravity feed-forward tracking a multi-sine reference,
τ_cmd = g(q) + K_p (q_r − q) + K_d (q̇_r − q̇). The recorded torque is the command, with
a torque offset τ_0 added and a delay T_d applied (τ_rec(t) = τ_cmd(t − T_d) + τ_0), plus
white noise; positions (and velocities, if asked) are recorded with white noise.

:func:`simulate_recording` returns a :class:`~exo_opt.diagnosis.plant.Recording` with
columns ``t``, ``q_<joint>`` [rad], ``qd_<joint>`` [rad/s] (optional), ``tau_<joint>`` [N·m].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_opt import effects as fx
from exo_opt.diagnosis.plant import Recording


@dataclass(frozen=True)
class Excitation:
    """Multi-sine reference per joint: ``n_sines`` sines with frequencies drawn in
    [f_min, f_max] [Hz], total amplitude ``amplitude`` [rad] around ``centre`` [rad] (one
    value, or one per joint); PD gains kp [N·m/rad], kd [N·m·s/rad]."""

    amplitude: float = 0.8
    centre: tuple = (0.0,)
    f_min: float = 0.15
    f_max: float = 0.8
    n_sines: int = 3
    kp: float = 80.0
    kd: float = 6.0


def simulate_recording(urdf: str, joints: list[str], hidden: dict[str, list[fx.Effect]] | None = None,
                       duration: float = 15.0, rate: float = 200.0, dt_sim: float = 2.5e-3,
                       torque_noise: float = 0.02, position_noise: float = 2e-5,
                       velocity_noise: float | None = 1e-3, excitation: Excitation = Excitation(),
                       seed: int = 0) -> Recording:
    """Recording of the chain ``joints`` of ``urdf`` (others locked at neutral) with the
    effects ``hidden[joint]`` (see module docstring). duration [s], rate [Hz], dt_sim [s],
    noise σ: torque [N·m], position [rad], velocity [rad/s] (None: no velocity column)."""
    import pinocchio as pin

    from exo_opt.dynamics.closed_chain import ClosedChainModel, rigid_body_model
    from exo_opt.dynamics.constrained import loop_constraints

    rb = rigid_body_model(urdf, joints)
    loops = isinstance(rb, ClosedChainModel)
    model = rb.model.copy()
    data = model.createData()
    iv = rb.system.indices(joints) if loops else rb.iv
    hidden = {j: list(v) for j, v in (hidden or {}).items()}
    nj = len(joints)
    visc, coul, off, delay = np.zeros(nj), np.zeros(nj), np.zeros(nj), np.zeros(nj)
    for i, j in enumerate(joints):
        for e in hidden.get(j, []):
            if e.name == "viscous_friction":
                visc[i] = e.values["coefficient"]
            elif e.name == "joint_coulomb_friction":
                coul[i] = e.values["torque"]
            elif e.name == "torque_offset":
                off[i] = e.values["torque"]
            elif e.name == "actuator_inertia":
                model.armature[iv[i]] += e.values["inertia"]
            elif e.name == "time_delay":
                delay[i] = e.values["delay"]
            else:
                raise ValueError(f"the rigid-body simulator does not host {e.name}")
    rng = np.random.default_rng(seed)
    ex = excitation
    f = rng.uniform(ex.f_min, ex.f_max, (nj, ex.n_sines))
    ph = rng.uniform(0, 2 * np.pi, (nj, ex.n_sines))
    amp = np.full((nj, ex.n_sines), ex.amplitude / ex.n_sines)
    centre = np.broadcast_to(np.asarray(ex.centre, dtype=float), (nj,))
    ramp_t = 1.0

    n_steps = int(round(duration / dt_sim))
    tg = 0.5 * dt_sim * np.arange(2 * n_steps + 1)  # every RK4 stage time
    w = 2 * np.pi * f
    s = np.clip(tg / ramp_t, 0, 1)[:, None]
    g, dg = s * s * (3 - 2 * s), 6 * s * (1 - s) / ramp_t  # smooth start from rest
    x = np.einsum("js,tjs->tj", amp, np.sin(w[None] * tg[:, None, None] + ph[None])) - np.sum(amp * np.sin(ph), axis=1)
    xd = np.einsum("js,tjs->tj", amp * w, np.cos(w[None] * tg[:, None, None] + ph[None]))
    QR, VR = centre + g * x, g * xd + dg * x

    def ref(t):
        k = int(round(2 * t / dt_sim))
        return QR[k], VR[k]

    if loops:
        cms, cds = loop_constraints(model, rb.system)
        pin.initConstraintDynamics(model, data, cms, cds)
        prox = pin.ProximalSettings(1e-12, 1e-10, 20)

        def command(t, q, v):  # PD on the independent joints (no gravity feed-forward here)
            qr, vr = ref(t)
            return ex.kp * (qr - q[iv]) + ex.kd * (vr - v[iv])

        def accel(t, q, v, fric):  # q, v: tree state; fric: Coulomb torque on the independent joints
            tt = np.zeros(model.nv)
            tt[iv] = command(t, q, v) - visc * v[iv] - fric
            return pin.constraintDynamics(model, data, q, v, tt, cms, cds, prox)
        sel = iv
    else:
        qf, vf = pin.neutral(model), np.zeros(model.nv)
        whole = (model.nq == nj and model.nv == nj and np.array_equal(rb.iq, np.arange(nj))
                 and np.array_equal(rb.iv, np.arange(nj)))

        def full(q, v):
            if whole:
                return q, v
            qq, vv = qf.copy(), vf.copy()
            qq[rb.iq], vv[rb.iv] = q, v
            return qq, vv

        def command(t, q, v):
            qr, vr = ref(t)
            qq, _ = full(q, v)
            g = pin.computeGeneralizedGravity(model, data, qq)[rb.iv]
            return g + ex.kp * (qr - q) + ex.kd * (vr - v)

        def accel(t, q, v, fric):
            tau = command(t, q, v) - visc * v - fric
            qq, vv = full(q, v)
            if whole:
                return pin.aba(model, data, qq, vv, tau)
            tt = np.zeros(model.nv)
            tt[rb.iv] = tau
            return pin.aba(model, data, qq, vv, tt)[rb.iv]
        sel = np.arange(nj)

    sliding = np.flatnonzero(coul > 0)

    def coulomb(t, q, v, h):
        """Coulomb torque held over the step (time-stepping, Moreau): the torque f that stops
        the joints within the step, A f = v/h + a₀ (A = ∂q̈/∂τ on the joints with friction, a₀
        the acceleration without it), projected joint by joint onto |f_i| ≤ F_c,i (projected
        Gauss–Seidel): a sliding joint feels F_c sign(v), a joint whose applied torque F_c
        can hold sticks at v = 0 with the balancing torque."""
        f = np.zeros(nj)
        if sliding.size == 0:
            return f, None
        a0 = accel(t, q, v, f)[sel]
        A = np.empty((sliding.size, sliding.size))
        for c, i in enumerate(sliding):
            e = np.zeros(nj)
            e[i] = -1.0
            A[:, c] = (accel(t, q, v, e)[sel] - a0)[sliding]
        rhs = v[sel][sliding] / h + a0[sliding]
        fs = np.zeros(sliding.size)
        for _ in range(1 if sliding.size == 1 else 30):
            for c, i in enumerate(sliding):
                x = (rhs[c] - A[c] @ fs + A[c, c] * fs[c]) / A[c, c]
                fs[c] = np.clip(x, -coul[i], coul[i])
        f[sliding] = fs
        return f, A

    def rk4(t, q, v, h, fr):
        k1v, k1a = v, accel(t, q, v, fr)
        k2v, k2a = v + 0.5 * h * k1a, accel(t + 0.5 * h, q + 0.5 * h * k1v, v + 0.5 * h * k1a, fr)
        k3v, k3a = v + 0.5 * h * k2a, accel(t + 0.5 * h, q + 0.5 * h * k2v, v + 0.5 * h * k2a, fr)
        k4v, k4a = v + h * k3a, accel(t + h, q + h * k3v, v + h * k3a, fr)
        return q + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v), v + h / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)

    every = max(1, int(round(1.0 / (rate * dt_sim))))
    q, v = ref(0.0)[0].copy(), np.zeros(nj)
    if loops:  # integrate the tree state from the closed start
        q, v = rb.close(q), np.zeros(model.nv)
    T, Q, V, U = [], [], [], []
    for k in range(n_steps + 1):
        t = k * dt_sim
        if k % every == 0:
            T.append(t)
            Q.append(q[iv].copy() if loops else q.copy())
            V.append(v[iv].copy() if loops else v.copy())
            U.append(command(t, q, v))
        if k == n_steps:
            break
        h = dt_sim
        fr, A = coulomb(t, q, v, h)
        q1, v1 = rk4(t, q, v, h, fr)
        held = sliding[np.abs(fr[sliding]) < coul[sliding]] if A is not None else sliding[:0]
        for _ in range(2 if held.size else 0):  # held joints: correct the torque so the RK4 step ends at rest
            k = np.searchsorted(sliding, held)
            fr = fr.copy()
            fr[held] += np.linalg.solve(A[np.ix_(k, k)], v1[sel][held] / h)
            fr[held] = np.clip(fr[held], -coul[held], coul[held])
            q1, v1 = rk4(t, q, v, h, fr)
        q, v = q1, v1
    t = np.array(T)
    Q, V, U = np.array(Q), np.array(V), np.array(U)
    cols = {"t": t}
    for i, j in enumerate(joints):
        tau = np.interp(t - delay[i], t, U[:, i], left=U[0, i]) + off[i]
        cols[f"q_{j}"] = Q[:, i] + position_noise * rng.standard_normal(t.size)
        if velocity_noise is not None:
            cols[f"qd_{j}"] = V[:, i] + velocity_noise * rng.standard_normal(t.size)
        cols[f"tau_{j}"] = tau + torque_noise * rng.standard_normal(t.size)
    return Recording(cols, f"forward simulation of {urdf} (seed {seed})",
                     {"hidden": {j: [repr(e) for e in v] for j, v in hidden.items()}})


def problem_table(urdf: str, joints: list[str], velocity: bool = True, **settings) -> dict:
    """The problem-file table of a recording made by :func:`simulate_recording`."""
    cols = {"time": "t", "position": {j: f"q_{j}" for j in joints}, "torque": {j: f"tau_{j}" for j in joints}}
    if velocity:
        cols["velocity"] = {j: f"qd_{j}" for j in joints}
    return {"kind": "diagnosis", "name": "simulated", "model": str(urdf), "plant": "rigid_body", "joints": list(joints),
            "columns": cols, "settings": dict(settings)}
