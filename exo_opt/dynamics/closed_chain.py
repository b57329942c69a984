"""Rigid-body dynamics of a URDF mechanism with loop joints, on its independent coordinates.

A closed chain (tree coordinates q ∈ R^{n_t} of the spanning tree, loop-closure rows
r(q) = 0, see :class:`exo_opt.model.system.System`) with n independent (actuated)
coordinates q_a is reduced to them by the closure (:class:`exo_opt.model.closure.ClosureSolver`):

    q = φ(q_a),   q̇ = T(q) q̇_a,   q̈ = T q̈_a + Ṫ q̇_a,

T = ∂φ/∂q_a the tangent map (implicit-function theorem on r), Ṫ q̇_a its rate along the
motion (central difference of T along q̇ = T q̇_a, second order). By virtual work the
torques on the independent coordinates are the tree's inverse dynamics projected by Tᵀ
(the loop forces do no work along the closed motion; Agarwal 2015 eq. 13):

    τ_a = Tᵀ RNEA(q, q̇, q̈) = Tᵀ Y_tree(q, q̇, q̈) π = Y(q_a, q̇_a, q̈_a) π,

with π the standard inertial parameters of every moving tree body (10 per body, as
:mod:`exo_opt.dynamics.rigid_body`), so the identification and the doctor run on loop models
unchanged. The reduced forward dynamics is M_a q̈_a = τ_a − h_a with M_a = Tᵀ M T and
h_a = Tᵀ(RNEA(q, q̇, Ṫ q̇_a)) — the same equations solved for q̈_a; the constrained dynamics
of Pinocchio (``pin.constraintDynamics``, the loop frames as 6D/3D rigid constraints) is the
independent path the tests compare it with. Passive joint springs of the model file are not
included (add them as effects).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from exo_opt.dynamics.rigid_body import JointTorqueModel, _child_link, _is_prismatic
from exo_opt.errors import (ClosureDidNotConverge, InputFileError, ModelError, SingularConfiguration,
                            UnknownName)


class ClosedChainModel(JointTorqueModel):
    """Rigid-body model of a closed-chain URDF on named independent joints.

    urdf: a URDF with ``<loop_joint>`` elements (a file without loops works too); joints: the
    independent single-DoF joints, in order, whose count completes the mechanism's degrees of
    freedom (default: the file's declared independent joints); gravity [m/s²]. Same interface
    as :class:`exo_opt.dynamics.rigid_body.RigidBodyModel` (``inverse_dynamics``,
    ``regressor``, ``forward_dynamics``, ``random_states``, names and units).
    """

    CONTINUATION = 0.05  # [rad | m]: largest step of q_a closed from the previous solution

    def __init__(self, urdf: str | Path, joints: list[str] | None = None, gravity=(0.0, 0.0, -9.81)):
        from exo_opt.model.closure import ClosureSolver
        from exo_opt.model.system import System

        path = Path(urdf)
        if not path.exists():
            raise InputFileError(str(path), "URDF file not found")
        self.system = System.from_urdf(path)
        valid = list(self.system.coordinate_names)
        joints = list(joints) if joints else list(self.system.roles["independent"])
        if len(set(joints)) != len(joints):
            raise ModelError(f"{path}: independent joints named twice: {joints}")
        for name in joints:
            if name not in valid:
                raise UnknownName("joint", name, valid, where=str(path))
        self.solver = ClosureSolver(self.system, independent=joints)
        self.path = path
        self.model = self.system.model
        self.model.gravity.linear = np.asarray(gravity, dtype=float)
        self.data = self.model.createData()
        self.joints = joints
        self._ia = self.system.indices(joints)
        self.kinds = ["prismatic" if _is_prismatic(self.model.joints[self.model.getJointId(n)].shortname())
                      else "revolute" for n in joints]
        self.bodies = [self.model.names[i] for i in range(1, self.model.njoints)]
        self.body_links = [_child_link(self.model, i) for i in range(1, self.model.njoints)]
        self._q_last = self.system.q_reference.copy()

    # ------------------------------------------------------------ kinematics
    def close(self, q_a: np.ndarray) -> np.ndarray:
        """Tree configuration q [rad | m] closing the loops at independent coordinates q_a:
        continued from the previous call when q_a is within ``CONTINUATION`` of it in every
        coordinate (a recording closes fast and stays on its assembly branch); else solved
        from the reference configuration (the branch the model file assembles in), directly
        or, if that does not converge, in steps of at most ``CONTINUATION``."""
        q_a = np.asarray(q_a, dtype=float)
        ref = self.system.q_reference
        q = None
        if np.max(np.abs(self._q_last[self._ia] - q_a)) <= self.CONTINUATION:
            q = self._try(q_a, self._q_last)
        if q is None:
            q = self._try(q_a, ref)
        if q is None:
            q0 = ref[self._ia]
            steps = max(1, int(np.ceil(np.max(np.abs(q0 - q_a)) / self.CONTINUATION)))
            q = ref
            for k in range(1, steps + 1):
                q = self.solver.solve(q0 + (q_a - q0) * k / steps, q_guess=q).q
        self._q_last = q
        return q

    def _try(self, q_a, guess):
        try:
            return self.solver.solve(q_a, q_guess=guess).q
        except ClosureDidNotConverge:
            return None

    def tree_state(self, q_a, v_a, a_a) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈, T) of the tree for one independent state (see module docstring)."""
        q = self.close(q_a)
        T = self.solver.tangent_map(q)
        v = T @ v_a
        h = 1e-6 / max(1.0, float(np.linalg.norm(v)))
        Tdot = (self.solver.tangent_map(q + h * v) - self.solver.tangent_map(q - h * v)) / (2 * h)
        return q, v, T @ a_a + Tdot @ v_a, T

    # ------------------------------------------------------------ dynamics
    def _states(self, q, v, a):
        q, v, a = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, v, a))
        if q.shape[1] != self.n:
            raise ModelError(f"{self.path}: states have {q.shape[1]} columns, the model {self.n} independent joints")
        return q, v, a

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """τ_a = Tᵀ RNEA (N, n) [N·m | N] for independent states (N, n) of q_a, q̇_a, q̈_a."""
        q, v, a = self._states(q, v, a)
        out = np.empty((q.shape[0], self.n))
        for k in range(q.shape[0]):
            qt, vt, at, T = self.tree_state(q[k], v[k], a[k])
            out[k] = T.T @ pin.rnea(self.model, self.data, qt, vt, at)
        return out

    def regressor(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Y = Tᵀ Y_tree (N, n, 10 n_b) with τ_a,k = Y[k] π."""
        q, v, a = self._states(q, v, a)
        Y = np.empty((q.shape[0], self.n, 10 * self.n_bodies))
        for k in range(q.shape[0]):
            qt, vt, at, T = self.tree_state(q[k], v[k], a[k])
            Y[k] = T.T @ pin.computeJointTorqueRegressor(self.model, self.data, qt, vt, at)
        return Y

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈_a (n,) from one independent state and independent-joint torques: M_a q̈_a = τ − h_a."""
        qt, vt, at0, T = self.tree_state(q, v, np.zeros(self.n))
        M = pin.crba(self.model, self.data, qt)
        M = np.triu(M) + np.triu(M, 1).T
        h = T.T @ pin.rnea(self.model, self.data, qt, vt, at0)
        return np.linalg.solve(T.T @ M @ T, np.asarray(tau, dtype=float) - h)

    def random_states(self, count: int, seed: int = 0, scale: float = 1.0) -> tuple[np.ndarray, ...]:
        """``count`` random closed states: q_a uniform over the middle half of the independent
        joints' limits (configurations that close; others are drawn again), q̇_a and q̈_a normal
        with standard deviation ``scale``."""
        rng = np.random.default_rng(seed)
        lo, hi = self.system.lower[self._ia], self.system.upper[self._ia]
        ok = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
        mid = np.where(ok, 0.5 * (lo + hi), self.system.q_reference[self._ia])
        half = np.where(ok, 0.25 * (hi - lo), 0.3)
        qs = []
        tries = 0
        while len(qs) < count and tries < 20 * count:
            tries += 1
            qa = mid + half * rng.uniform(-1, 1, self.n)
            try:
                self.solver.solve(qa, q_guess=self.system.q_reference)
            except (ClosureDidNotConverge, SingularConfiguration):  # does not close: draw again
                continue
            qs.append(qa)
        if len(qs) < count:
            raise ModelError(f"{self.path}: only {len(qs)} of {count} random configurations close")
        return np.array(qs), scale * rng.standard_normal((count, self.n)), scale * rng.standard_normal((count, self.n))

    def __str__(self) -> str:
        return (f"ClosedChainModel({self.path.name}: {self.n} independent joints {', '.join(self.joints)}; "
                f"{len(self.system.loops)} loops, {self.n_bodies} moving bodies)")


def rigid_body_model(urdf: str | Path, joints: list[str], gravity=(0.0, 0.0, -9.81)):
    """The dynamics model of a URDF on the joints ``joints``: a :class:`ClosedChainModel`
    when the file has ``<loop_joint>`` elements (``joints`` its independent coordinates), else
    a :class:`~exo_opt.dynamics.rigid_body.RigidBodyModel` (the other joints locked)."""
    from exo_opt.dynamics.rigid_body import RigidBodyModel
    from exo_opt.model.urdf_ext import read_model_file

    path = Path(urdf)
    if path.exists() and read_model_file(path).loops:
        return ClosedChainModel(path, joints, gravity)
    return RigidBodyModel(path, joints, gravity)
