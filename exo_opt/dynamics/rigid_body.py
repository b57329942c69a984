"""Rigid-body model of an open-chain URDF restricted to its actuated joints.

The model is built by Pinocchio from the URDF file; every joint not named as actuated is
locked at its neutral value (``pin.buildReducedModel``: the locked bodies' inertias are
merged into their parents). For the n actuated single-DoF joints the inverse dynamics is

    τ = M(q) q̈ + C(q, q̇) q̇ + g(q) = Y(q, q̇, q̈) π,

with π ∈ R^{10 n_b} the standard inertial parameters of the n_b moving bodies, per body
[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz] in the body (joint) frame,
the rotational inertia taken about the frame origin [kg, kg·m, kg·m²]. Y is Pinocchio's
``computeJointTorqueRegressor``; τ is RNEA (``pin.rnea``). Torques are N·m on revolute and
N on prismatic joints.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from exo_opt.errors import InputFileError, ModelError, UnknownName, UnsupportedJoint

PARAMETER_SUFFIXES = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
PARAMETER_UNITS = ("kg", "kg·m", "kg·m", "kg·m", "kg·m²", "kg·m²", "kg·m²", "kg·m²", "kg·m²", "kg·m²")


class JointTorqueModel:
    """Names, sizes and units shared by the joint-torque models (open chain here, closed chain
    in :mod:`exo_opt.dynamics.closed_chain`): a subclass sets ``model`` (Pinocchio),
    ``joints``, ``kinds`` ("revolute" | "prismatic" per joint) and ``body_links``."""

    # ------------------------------------------------------------ sizes and names
    @property
    def n(self) -> int:
        """Number of actuated joints."""
        return len(self.joints)

    @property
    def n_bodies(self) -> int:
        return len(self.bodies)

    @property
    def parameter_names(self) -> list[str]:
        """Names of π: ``<link>.<m|mx|my|mz|Ixx|Ixy|Iyy|Ixz|Iyz|Izz>`` per moving body."""
        return [f"{b}.{s}" for b in self.body_links for s in PARAMETER_SUFFIXES]

    @property
    def parameter_units(self) -> list[str]:
        return [u for _ in self.body_links for u in PARAMETER_UNITS]

    @property
    def prismatic(self) -> dict[str, bool]:
        """Whether each actuated joint is prismatic (its coordinate in m, its torque in N)."""
        return {j: k == "prismatic" for j, k in zip(self.joints, self.kinds)}

    @property
    def torque_units(self) -> list[str]:
        return ["N" if k == "prismatic" else "N·m" for k in self.kinds]

    def standard_parameters(self) -> np.ndarray:
        """π of the URDF inertials (10 per moving body; locked bodies merged)."""
        return np.concatenate([self.model.inertias[i].toDynamicParameters()
                               for i in range(1, self.model.njoints)])


class RigidBodyModel(JointTorqueModel):
    """Pinocchio model of a URDF restricted to named actuated joints (build, then evaluate).

    urdf: path of the URDF file; joints: the actuated joint names, in order (single-DoF:
    revolute, continuous or prismatic); gravity: world gravity vector [m/s²] (default
    (0, 0, -9.81); zero it for a horizontal mechanism). Loop joints in the file are not read
    (stock Pinocchio skips them): the model is the spanning tree.
    """

    def __init__(self, urdf: str | Path, joints: list[str], gravity=(0.0, 0.0, -9.81)):
        path = Path(urdf)
        if not path.exists():
            raise InputFileError(str(path), "URDF file not found")
        try:
            full = pin.buildModelFromUrdf(str(path))
        except (RuntimeError, ValueError) as exc:
            raise InputFileError(str(path), f"Pinocchio cannot read the URDF: {exc}") from None
        valid = [n for n in full.names[1:] if full.joints[full.getJointId(n)].nv > 0]
        if not joints:
            raise ModelError(f"{path}: no actuated joints given; valid: {', '.join(valid)}")
        if len(set(joints)) != len(joints):
            raise ModelError(f"{path}: actuated joints named twice: {joints}")
        for name in joints:
            if name not in valid:
                raise UnknownName("joint", name, valid, where=str(path))
            j = full.joints[full.getJointId(name)]
            if j.nv != 1:
                raise UnsupportedJoint(name, j.shortname(), ["revolute", "continuous", "prismatic"])
        lock = [full.getJointId(n) for n in full.names[1:] if n not in joints]
        self.path = path
        self.model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
        self.model.gravity.linear = np.asarray(gravity, dtype=float)
        self.data = self.model.createData()
        self.joints = list(joints)
        ids = [self.model.getJointId(n) for n in joints]
        self._iq = np.array([self.model.joints[i].idx_q for i in ids])
        self._iv = np.array([self.model.joints[i].idx_v for i in ids])
        self._nqj = np.array([self.model.joints[i].nq for i in ids])
        self.kinds = ["prismatic" if _is_prismatic(self.model.joints[i].shortname()) else "revolute"
                      for i in ids]
        self.bodies = [self.model.names[i] for i in range(1, self.model.njoints)]
        self.body_links = [_child_link(self.model, i) for i in range(1, self.model.njoints)]

    @property
    def iq(self) -> np.ndarray:
        """Indices of the actuated joints' coordinates in the Pinocchio configuration."""
        return self._iq

    @property
    def iv(self) -> np.ndarray:
        """Indices of the actuated joints' velocities in the Pinocchio tangent space."""
        return self._iv

    # ------------------------------------------------------------ evaluation
    def configuration(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio configuration vector from the n joint coordinates [rad | m]
        (continuous joints become (cos q, sin q))."""
        x = pin.neutral(self.model)
        for k, (iq, nq) in enumerate(zip(self._iq, self._nqj)):
            if nq == 2:
                x[iq], x[iq + 1] = np.cos(q[k]), np.sin(q[k])
            else:
                x[iq] = q[k]
        return x

    def _vec(self, v: np.ndarray) -> np.ndarray:
        out = np.zeros(self.model.nv)
        out[self._iv] = v
        return out

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """RNEA joint torques (N, n) [N·m | N] for states (N, n) of q [rad], q̇ [rad/s], q̈ [rad/s²]
        (a single state (n,) is treated as N = 1)."""
        q, v, a = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, v, a))
        out = np.empty((q.shape[0], self.n))
        for k in range(q.shape[0]):
            tau = pin.rnea(self.model, self.data, self.configuration(q[k]), self._vec(v[k]), self._vec(a[k]))
            out[k] = tau[self._iv]
        return out

    def regressor(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Joint-torque regressor Y (N, n, 10 n_b) with τ_k = Y[k] π for each sample k."""
        q, v, a = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, v, a))
        Y = np.empty((q.shape[0], self.n, 10 * self.n_bodies))
        for k in range(q.shape[0]):
            R = pin.computeJointTorqueRegressor(self.model, self.data, self.configuration(q[k]),
                                                self._vec(v[k]), self._vec(a[k]))
            Y[k] = R[self._iv]
        return Y

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint accelerations q̈ (n,) [rad/s²] from one state and joint torques (ABA)."""
        acc = pin.aba(self.model, self.data, self.configuration(q), self._vec(v), self._vec(tau))
        return acc[self._iv]

    def random_states(self, count: int, seed: int = 0, scale: float = 1.0) -> tuple[np.ndarray, ...]:
        """``count`` random (q, q̇, q̈) inside the joint limits (uniform; ±π where unbounded),
        velocities and accelerations normal with standard deviation ``scale`` [rad/s, rad/s²]."""
        rng = np.random.default_rng(seed)
        lo = self.model.lowerPositionLimit[self._iq]
        hi = self.model.upperPositionLimit[self._iq]
        bad = ~np.isfinite(lo) | ~np.isfinite(hi) | (hi - lo > 2 * np.pi) | (hi <= lo)
        lo, hi = np.where(bad, -np.pi, lo), np.where(bad, np.pi, hi)
        q = rng.uniform(lo, hi, size=(count, self.n))
        return q, scale * rng.standard_normal((count, self.n)), scale * rng.standard_normal((count, self.n))

    def __str__(self) -> str:
        return (f"RigidBodyModel({self.path.name}: {self.n} actuated joints {', '.join(self.joints)}; "
                f"{self.n_bodies} moving bodies, {10 * self.n_bodies} standard parameters)")


def _child_link(model, joint_id: int) -> str:
    """Name of the link a joint moves (the first BODY frame attached to it)."""
    for f in model.frames:
        if f.parentJoint == joint_id and f.type == pin.FrameType.BODY:
            return f.name
    return model.names[joint_id]


def _is_prismatic(shortname: str) -> bool:
    s = shortname.replace("JointModel", "")
    return s.startswith("P") and not s.startswith("Planar")
