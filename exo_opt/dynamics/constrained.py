"""Forward dynamics of closed chains: a URDF tree with ``<loop_joint>`` closures.

The tree (Pinocchio model of a :class:`~exo_opt.model.system.System`, coordinates q, v = q̇)
obeys

    M(q) v̇ + h(q, v) = Q(q, v) + Aᵀ λ

with M the joint-space inertia (CRBA), h the Coriolis, centrifugal and gravity terms (RNEA at
v̇ = 0) and Q the generalized forces of the passive elements:

* joint spring-dampers  Q_j = −k (q_j − q_j0) − c v_j                     [N·m or N]
* compliant closures    Q = −J_lᵀ (K r_l + C ṙ_l),  ṙ_l = J_l v            (a loop whose
  constrained rows r_l (m, dimensionless for rotations: the sine of the relative angle) are
  held by springs K and dampers C instead of a rigid constraint — a strap, a bushing);
* external generalized forces (e.g. motor torques).

The rigid rows A are those of the rigid loops (J_c = ∂r/∂q, :meth:`System.loop_residual_and_jacobian`)
and, for coordinates whose motion is prescribed (position-controlled motors), the unit rows
S_a. Their accelerations are imposed with Baumgarte stabilization (gain α [1/s]):

    J_c v̇ = −J̇_c v − 2α J_c v − α² r_c
    v̇_a  = a*(t) − 2α (v_a − v*(t)) − α² (q_a − q*(t))

and the KKT system [[M, −Aᵀ], [A, 0]] [v̇; λ] = [Q − h; γ] gives the accelerations and the
multipliers: λ of a prescribed row is the generalized force the actuator must apply
(motor torque [N·m]), λ of a loop row the constraint force in that row (frame-1 components,
N or N·m). J̇_c v is the second difference of r along v (:meth:`ConstrainedDynamics.loop_terms`).

Energy E = ½ vᵀ M v + V_gravity + ½ Σ k (q − q0)² + ½ Σ K r² obeys
dE/dt = Σ λ_a v_a − Σ c v² − Σ C ṙ² (+ the small work of the Baumgarte terms), which the
tests use as an independent check; :func:`pinocchio_accelerations` computes v̇ through
Pinocchio's own constraint dynamics (``pin.constraintDynamics``) for point (revolute) loops.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from exo_opt.errors import ModelError, ProblemError, UnknownName
from exo_opt.model.system import System


@dataclass(frozen=True)
class CompliantClosure:
    """Spring-damper realisation of a loop's constrained rows.

    stiffness [N/m], damping [N·s/m] of the translation rows; rotation_stiffness [N·m/rad],
    rotation_damping [N·m·s/rad] of the rotation rows.
    """

    stiffness: float
    damping: float
    rotation_stiffness: float = 0.0
    rotation_damping: float = 0.0


@dataclass(frozen=True)
class JointSpringDamper:
    """Torsional (or linear) spring-damper on one tree joint: Q = −k (q − rest) − c q̇.

    stiffness [N·m/rad], damping [N·m·s/rad], rest [rad] (N/m, N·s/m, m for prismatic joints).
    """

    joint: str
    stiffness: float
    damping: float = 0.0
    rest: float = 0.0


@dataclass
class DynamicsState:
    """One evaluation of the dynamics at (t, q, v).

    a: v̇; motor: prescribed-coordinate forces λ_a [N·m]; loop_forces: rigid-row multipliers;
    compliant_deflection / compliant_rate / compliant_force: per compliant loop, its rows r
    [m | -], ṙ [m/s | 1/s] and the spring-damper force K r + C ṙ [N | N·m] the loop's link2
    pushes back with; energy [J]; dissipation [W] (dampers); residual: ‖r_c‖∞ of the rigid loops.
    """

    a: np.ndarray
    motor: np.ndarray
    loop_forces: np.ndarray
    compliant_deflection: dict
    compliant_rate: dict
    compliant_force: dict
    energy: float
    dissipation: float
    residual: float


@dataclass
class ConstrainedDynamics:
    """Closed-chain forward dynamics of a :class:`System` (see module docstring).

    compliant: {loop name: CompliantClosure} — the other loops are rigid; joints: joint
    spring-dampers; prescribed: coordinates driven by a position-controlled input
    (their forces are the multipliers); baumgarte: α [1/s]; gravity: world gravity [m/s²]
    (None: zero, the mechanism in a horizontal plane).
    """

    system: System
    compliant: dict = field(default_factory=dict)
    joints: list = field(default_factory=list)
    prescribed: list = field(default_factory=list)
    baumgarte: float = 200.0
    gravity: tuple | None = None

    def __post_init__(self):
        sysm = self.system
        names = [lp.name for lp in sysm.loops]
        for n in self.compliant:
            if n not in names:
                raise UnknownName("loop", n, names, where="compliant closures")
        self.i_pre = sysm.indices(self.prescribed) if self.prescribed else np.zeros(0, int)
        self.i_joint = [sysm.index(j.joint, where="joint spring-dampers") for j in self.joints]
        rows_rigid, rows_comp, k_rows, c_rows, self._comp_slices = [], [], [], [], {}
        k = 0
        for lp in sysm.loops:
            idx = list(range(k, k + lp.m))
            k += lp.m
            if lp.name in self.compliant:
                cc = self.compliant[lp.name]
                start = len(rows_comp)
                rows_comp += idx
                for col in range(lp.m):
                    rot = np.linalg.norm(lp.B[3:, col]) > 0.5
                    k_rows.append(cc.rotation_stiffness if rot else cc.stiffness)
                    c_rows.append(cc.rotation_damping if rot else cc.damping)
                self._comp_slices[lp.name] = slice(start, len(rows_comp))
            else:
                rows_rigid += idx
        self.rows_rigid = np.array(rows_rigid, int)
        self.rows_comp = np.array(rows_comp, int)
        self.K = np.array(k_rows, float)
        self.C = np.array(c_rows, float)
        self.n_rigid = len(rows_rigid) + len(self.i_pre)
        if self.n_rigid > sysm.nq:
            raise ModelError(f"{sysm.path}: {self.n_rigid} rigid rows for {sysm.nq} coordinates")
        self.data = sysm.model.createData()
        self._g = np.zeros(3) if self.gravity is None else np.asarray(self.gravity, float)

    # ----------------------------------------------------------------- pieces
    def _with_gravity(self):
        model = self.system.model
        saved = model.gravity.copy()
        model.gravity = pin.Motion(self._g, np.zeros(3))
        return saved

    def loop_terms(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """r(q), J_c(q) and J̇_c v (all loop rows) [m | -, per coordinate, m/s² | 1/s²].

        J̇_c v = vᵀ∇²r v is the second central difference of r along the unit direction
        u = v/‖v‖: ‖v‖² (r(q + h u) − 2 r(q) + r(q − h u)) / h², h = 10⁻⁴ (truncation O(h²))."""
        sysm = self.system
        r, J = sysm.loop_residual_and_jacobian(q, self.data)
        if not len(r):
            return r, J, r
        nv = float(np.linalg.norm(v))
        if nv == 0.0:
            return r, J, np.zeros_like(r)
        h, u = 1e-4, v / nv
        rp = sysm.loop_residual(q + h * u, self.data)
        rm = sysm.loop_residual(q - h * u, self.data)
        return r, J, nv * nv * (rp - 2 * r + rm) / (h * h)

    def passive_forces(self, q: np.ndarray, v: np.ndarray, r: np.ndarray, J: np.ndarray):
        """Q of the joint and closure spring-dampers, potential energy [J], dissipation [W],
        and the compliant rows (r, ṙ, force)."""
        Q = np.zeros(self.system.nq)
        V, D = 0.0, 0.0
        for j, i in zip(self.joints, self.i_joint):
            Q[i] -= j.stiffness * (q[i] - j.rest) + j.damping * v[i]
            V += 0.5 * j.stiffness * (q[i] - j.rest) ** 2
            D += j.damping * v[i] ** 2
        rc = r[self.rows_comp] if len(self.rows_comp) else np.zeros(0)
        Jcomp = J[self.rows_comp] if len(self.rows_comp) else np.zeros((0, self.system.nq))
        rdot = Jcomp @ v
        f = self.K * rc + self.C * rdot
        Q -= Jcomp.T @ f
        V += 0.5 * float(np.sum(self.K * rc ** 2))
        D += float(np.sum(self.C * rdot ** 2))
        return Q, V, D, rc, rdot, f

    def evaluate(self, q: np.ndarray, v: np.ndarray, reference=None, tau: np.ndarray | None = None) -> DynamicsState:
        """Accelerations and multipliers at (q, v). reference: (q*, v*, a*) of the prescribed
        coordinates at this time; tau: external generalized forces (nq,) [N·m | N]."""
        sysm, model, data = self.system, self.system.model, self.data
        q = np.asarray(q, float)
        v = np.asarray(v, float)
        r, J, jdv = self.loop_terms(q, v)
        saved = self._with_gravity()
        try:
            M = pin.crba(model, data, q)
            M = np.triu(M) + np.triu(M, 1).T
            h = pin.rnea(model, data, q, v, np.zeros(sysm.nq))
            V_g = float(pin.computePotentialEnergy(model, data, q))
        finally:
            model.gravity = saved
        Q, V, D, rc, rdot, f = self.passive_forces(q, v, r, J)
        if tau is not None:
            Q = Q + np.asarray(tau, float)
        rows = [J[self.rows_rigid]] if len(self.rows_rigid) else []
        gam = [-jdv[self.rows_rigid] - 2 * self.baumgarte * (J[self.rows_rigid] @ v)
               - self.baumgarte ** 2 * r[self.rows_rigid]] if len(self.rows_rigid) else []
        if len(self.i_pre):
            if reference is None:
                raise ProblemError("prescribed coordinates need a reference (q*, v*, a*)")
            qs, vs, as_ = (np.asarray(x, float) for x in reference)
            S = np.zeros((len(self.i_pre), sysm.nq))
            S[np.arange(len(self.i_pre)), self.i_pre] = 1.0
            rows.append(S)
            gam.append(as_ - 2 * self.baumgarte * (v[self.i_pre] - vs) - self.baumgarte ** 2 * (q[self.i_pre] - qs))
        n = sysm.nq
        if rows:
            A = np.vstack(rows)
            m = A.shape[0]
            K = np.zeros((n + m, n + m))
            K[:n, :n] = M
            K[:n, n:] = -A.T
            K[n:, :n] = A
            x = np.linalg.solve(K, np.concatenate([Q - h, np.concatenate(gam)]))
            a, lam = x[:n], x[n:]
        else:
            a, lam = np.linalg.solve(M, Q - h), np.zeros(0)
        nr = len(self.rows_rigid)
        defl = {name: rc[s] for name, s in self._comp_slices.items()}
        rate = {name: rdot[s] for name, s in self._comp_slices.items()}
        force = {name: f[s] for name, s in self._comp_slices.items()}
        energy = 0.5 * float(v @ M @ v) + V_g + V
        res = float(np.max(np.abs(r[self.rows_rigid]))) if nr else 0.0
        return DynamicsState(a, lam[nr:], lam[:nr], defl, rate, force, energy, D, res)

    def static_equilibrium(self, q0: np.ndarray, q_prescribed: np.ndarray) -> np.ndarray:
        """Configuration at rest (v = 0) with the prescribed coordinates at ``q_prescribed``,
        from ``q0``: the free coordinates such that the KKT accelerations at v = 0 vanish
        (static equilibrium with the rigid rows closed; least squares, finite-difference
        Jacobian)."""
        from scipy.optimize import least_squares

        sysm = self.system
        q0 = np.asarray(q0, float).copy()
        q0[self.i_pre] = q_prescribed
        free = np.array([k for k in range(sysm.nq) if k not in set(self.i_pre)], int)
        zero = np.zeros(sysm.nq)

        def fun(x):
            q = q0.copy()
            q[free] = x
            # at rest (v = 0, rigid rows closed) the KKT accelerations vanish iff q is an equilibrium
            return self.evaluate(q, zero, (q_prescribed, np.zeros(len(self.i_pre)), np.zeros(len(self.i_pre)))).a[free]

        sol = least_squares(fun, q0[free], xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=400)
        q = q0.copy()
        q[free] = sol.x
        return q


def loop_constraints(model: pin.Model, system: System, alpha: float = 20.0, skip: tuple = ()) -> tuple:
    """Pinocchio constraint models and data of a system's revolute loop joints (all but those
    named in ``skip``), for ``pin.constraintDynamics``: each a 3D point constraint between its
    two frames (``RigidConstraintModel`` CONTACT_3D; the joint's rotation stays free, as in a
    planar mechanism), with Baumgarte gains K_p = α², K_d = 2α [1/s², 1/s] pulling an
    integrated state's drift back. Returns (models, datas); call
    ``pin.initConstraintDynamics(model, data, models, datas)`` before use."""
    models = pin.StdVec_RigidConstraintModel()
    for lp in system.loops:
        if lp.name in skip:
            continue
        if lp.spec.type != "revolute":
            raise ModelError(f"loop '{lp.name}': only revolute loops map to a Pinocchio point constraint here")
        f1, f2 = model.frames[lp.frame1], model.frames[lp.frame2]
        cm = pin.RigidConstraintModel(pin.ContactType.CONTACT_3D, model, f1.parentJoint, f1.placement,
                                      f2.parentJoint, f2.placement, pin.ReferenceFrame.LOCAL)
        bp = cm.m_baumgarte_parameters
        bp.Kp, bp.Kd = alpha ** 2, 2.0 * alpha
        cm.setBaumgarteCorrectorParameters(bp)
        models.append(cm)
    datas = pin.StdVec_RigidConstraintData()
    for cm in models:
        datas.append(cm.createData())
    return models, datas


def pinocchio_accelerations(dyn: ConstrainedDynamics, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                            mu: float = 1e-12) -> np.ndarray:
    """v̇ from Pinocchio's constraint dynamics (``pin.constraintDynamics``) for the same model:
    every rigid loop of ``dyn`` must be a revolute loop of a planar mechanism, modelled as a 3D
    point constraint (``RigidConstraintModel`` CONTACT_3D, Baumgarte gains α, 2α); passive
    forces of ``dyn`` plus ``tau`` (the prescribed coordinates' forces included) as torque.
    An independent path for :meth:`ConstrainedDynamics.evaluate`."""
    sysm, model = dyn.system, dyn.system.model
    models, datas = loop_constraints(model, sysm, dyn.baumgarte, skip=tuple(dyn.compliant))
    data = model.createData()
    r, J = sysm.loop_residual_and_jacobian(q, dyn.data)
    Q, *_ = dyn.passive_forces(q, v, r, J)
    saved = dyn._with_gravity()
    try:
        pin.initConstraintDynamics(model, data, models, datas)
        settings = pin.ProximalSettings(1e-14, mu, 20)
        a = pin.constraintDynamics(model, data, np.asarray(q, float), np.asarray(v, float), Q + tau, models, datas,
                                   settings)
    finally:
        model.gravity = saved
    return np.array(a)
