"""The System: a Pinocchio tree model plus loop closures, coordinate roles and placement
parameters.

Notation (Pinocchio's): ``oMf`` is the placement of frame f in the world o; ``q`` is the
tree configuration (one coordinate per 1-DOF joint, in Pinocchio order, SI units: rad or
m); ``p`` the vector of placement parameters in :attr:`System.parameter_names` order.

Loop residual. For a loop with frames 1 (on link1) and 2 (on link2) let
``R = R1ᵀ R2`` and ``Δp = p2 − p1``. The 6-vector error expressed in frame 1 is

    e(q) = [ R1ᵀ Δp ;  ½ vee(R − Rᵀ) ]      (metres ; sin of the relative angle)

and the residual keeps the rows the loop joint constrains, ``r = Bᵀ e`` with ``B`` an
orthonormal basis of the constrained directions (complement of the joint's free motion,
intersected with the plane of motion for planar mechanisms). ``e = 0`` exactly when the
two frames coincide up to the allowed motion (relative angles below π).

Jacobian with world-aligned frame Jacobians ``J_k = [Jv_k; Jω_k]``:

    ∂e_t/∂q = R1ᵀ (Jv2 − Jv1 + [Δp]× Jω1)
    ∂e_r/∂q = ½ (tr(R) I − R) R1ᵀ (Jω2 − Jω1)
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from exo_opt.errors import (
    InputFileError,
    InvalidValue,
    ModelError,
    OutsideJointLimits,
    UnknownName,
    UnsupportedJoint,
)
from exo_opt.model.urdf_ext import LoopSpec, ModelSpec, ParameterSpec, read_model_file

SUPPORTED_URDF_JOINTS = ("revolute", "prismatic", "fixed")
_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
_PRISMATIC = ("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")
_AXIS_OF = {"X": np.array([1.0, 0, 0]), "Y": np.array([0, 1.0, 0]), "Z": np.array([0, 0, 1.0])}


def skew(w: np.ndarray) -> np.ndarray:
    """Cross-product matrix [w]× of a 3-vector."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def vee(S: np.ndarray) -> np.ndarray:
    """Inverse of :func:`skew` applied to the skew part of S."""
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def joint_kind_axis(jmodel) -> tuple[str, np.ndarray]:
    """Return ("revolute"|"prismatic", unit axis in the joint frame) of a 1-DOF joint model."""
    short = jmodel.shortname()
    if short in _REVOLUTE or short in _PRISMATIC:
        kind = "revolute" if short in _REVOLUTE else "prismatic"
        if short.endswith("Unaligned"):
            axis = np.array(jmodel.extract().axis, dtype=float).reshape(3)
        else:
            axis = _AXIS_OF[short[-1]]
        return kind, axis
    raise InvalidValue(short)


@dataclass
class Loop:
    """A loop closure bound to the Pinocchio model.

    frame1 / frame2 are Pinocchio frame ids (operational frames added for the loop);
    B (6×m) maps the 6-vector error to the m constrained rows; rows are readable labels.
    """

    spec: LoopSpec
    frame1: int
    frame2: int
    B: np.ndarray
    rows: list[str]

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def m(self) -> int:
        return self.B.shape[1]


@dataclass
class Influence:
    """Translation of one placement as an affine function of the parameters.

    kind "joint": model.jointPlacements[index]; kind "frame": model.frames[index].placement.
    translation = t0 + G @ (p − p_nominal), G is 3×n_p (expressed in the parent joint frame).
    """

    kind: str
    index: int
    t0: np.ndarray
    G: np.ndarray


def _constrained_basis(jtype: str, axis: np.ndarray, plane_n1: np.ndarray | None) -> tuple[np.ndarray, list[str]]:
    """Orthonormal basis (6×m) of the constrained error directions, with row labels."""
    eye = np.eye(3)

    def complement(vecs: list[np.ndarray]) -> np.ndarray:
        if not vecs:
            return eye.copy()
        A = np.array(vecs).T
        u, s, _ = np.linalg.svd(A, full_matrices=True)
        r = int(np.sum(s > 1e-9))
        return u[:, r:]

    if jtype == "revolute":
        Tc, Wc = eye.copy(), complement([axis])
    elif jtype == "prismatic":
        Tc, Wc = complement([axis]), eye.copy()
    elif jtype == "fixed":
        Tc, Wc = eye.copy(), eye.copy()
    elif jtype == "spherical":
        Tc, Wc = eye.copy(), np.zeros((3, 0))
    else:  # pragma: no cover - filtered at parse time
        raise ModelError(f"unsupported loop type {jtype}")

    if plane_n1 is not None:
        n = plane_n1 / np.linalg.norm(plane_n1)
        # translations in the plane: span(Tc) ∩ n⊥
        if Tc.shape[1]:
            c = n @ Tc
            if np.linalg.norm(c) > 1e-9:
                _, _, vt = np.linalg.svd(c.reshape(1, -1))
                Tc = Tc @ vt[1:].T
        # rotation about the normal only, if constrained
        if Wc.shape[1] and np.linalg.norm(Wc.T @ n) > 1 - 1e-9:
            Wc = n.reshape(3, 1)
        else:
            Wc = np.zeros((3, 0))
    B = np.zeros((6, Tc.shape[1] + Wc.shape[1]))
    B[:3, : Tc.shape[1]] = Tc
    B[3:, Tc.shape[1]:] = Wc
    rows = []
    for k in range(Tc.shape[1]):
        rows.append("t·[" + " ".join(f"{v:.3g}" for v in Tc[:, k]) + "]")
    for k in range(Wc.shape[1]):
        rows.append("r·[" + " ".join(f"{v:.3g}" for v in Wc[:, k]) + "]")
    return B, rows


class System:
    """A closed-chain mechanism: Pinocchio model + loops + roles + placement parameters.

    Build with :meth:`from_urdf`. The Pinocchio ``model`` always reflects the current
    parameter vector (:meth:`set_parameters`); the nominal one is restored with
    ``set_parameters(system.p_nominal)``.
    """

    def __init__(self, spec: ModelSpec, model: pin.Model):
        self.spec = spec
        self.name = spec.name
        self.path = spec.path
        self.model = model
        self._validate_joints()
        self.coordinate_names: list[str] = [model.names[j] for j in range(1, model.njoints)]
        self.nq = model.nq
        self.joint_kinds: list[str] = []
        self.joint_axes: list[np.ndarray] = []
        for j in range(1, model.njoints):
            kind, axis = joint_kind_axis(model.joints[j])
            self.joint_kinds.append(kind)
            self.joint_axes.append(axis)
        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)
        self._link_frame = {}
        for fid, fr in enumerate(model.frames):
            if fr.type == pin.FrameType.BODY:
                self._link_frame[fr.name] = fid
        self.roles = self._roles()
        self.q_reference = self._reference_configuration()
        self.loops = self._bind_loops()
        self.parameters: list[ParameterSpec] = list(spec.parameters)
        self.parameter_names = [p.name for p in self.parameters]
        if len(set(self.parameter_names)) != len(self.parameter_names):
            raise ModelError(f"{spec.path}: duplicate parameter names")
        self.p_nominal = np.array([p.nominal for p in self.parameters], dtype=float)
        self.p_lower = np.array([min(p.lower, p.upper) for p in self.parameters], dtype=float)
        self.p_upper = np.array([max(p.lower, p.upper) for p in self.parameters], dtype=float)
        self.p_std = np.array([p.std for p in self.parameters], dtype=float)
        self.influences = self._influences()
        self._nominal_model = copy.deepcopy(model)
        self.p = self.p_nominal.copy()
        self.data = model.createData()
        self.springs = list(spec.springs)
        for s in self.springs:
            self.index(s.joint)
        self.m = sum(lp.m for lp in self.loops)
        self.length_scale = self._length_scale()

    # ----------------------------------------------------------------- loading
    @classmethod
    def from_urdf(cls, path: str | Path) -> "System":
        """Load a URDF (with optional ``<loop_joint>``/``<exo_opt>`` extensions).

        Raises typed errors for missing files, malformed XML, unknown links/joints in
        loops or parameters and unsupported joint types.
        """
        spec = read_model_file(path)
        for name, jtype in spec.joints.items():
            if jtype not in SUPPORTED_URDF_JOINTS:
                raise UnsupportedJoint(name, jtype, SUPPORTED_URDF_JOINTS)
        try:
            model = pin.buildModelFromXML(spec.xml)
        except (RuntimeError, ValueError) as exc:
            raise InputFileError(spec.path, f"Pinocchio cannot build the model: {exc}") from None
        return cls(spec, model)

    def _validate_joints(self) -> None:
        for j in range(1, self.model.njoints):
            jm = self.model.joints[j]
            name = self.model.names[j]
            if jm.nq != 1 or jm.nv != 1:
                raise UnsupportedJoint(name, jm.shortname(), SUPPORTED_URDF_JOINTS)
            try:
                joint_kind_axis(jm)
            except ValueError:
                raise UnsupportedJoint(name, jm.shortname(), SUPPORTED_URDF_JOINTS) from None

    def _roles(self) -> dict[str, list[str]]:
        valid = self.coordinate_names
        roles = {}
        for role in ("actuated", "sensed", "redundant", "independent", "limb"):
            names = getattr(self.spec, role)
            for n in names:
                if n not in valid:
                    raise UnknownName("joint", n, valid, where=f"{self.spec.path}: <{role}>")
            roles[role] = list(names)
        if not roles["independent"]:
            roles["independent"] = list(roles["actuated"])
        roles["passive"] = [n for n in valid if n not in roles["actuated"]]
        return roles

    def _reference_configuration(self) -> np.ndarray:
        q = np.zeros(self.nq)
        q = np.clip(q, self.lower, self.upper)
        cfg = self.spec.configurations.get("nominal", {})
        for k, v in cfg.items():
            q[self.index(k, where="<configuration nominal>")] = v
        return q

    def _link_frame_id(self, link: str, where: str) -> int:
        if link not in self._link_frame:
            raise UnknownName("link", link, sorted(self._link_frame), where=where)
        return self._link_frame[link]

    def _bind_loops(self) -> list[Loop]:
        """Add the two frames of every loop, then one forward-kinematics pass for the
        planar constraint bases (linear in the number of loops)."""
        model = self.model
        frames = []
        for ls in self.spec.loops:
            where = f"{self.spec.path}: loop_joint '{ls.name}'"
            fids = []
            for link, xyz, rpy, tag in ((ls.link1, ls.xyz1, ls.rpy1, "1"), (ls.link2, ls.xyz2, ls.rpy2, "2")):
                lf = self._link_frame_id(link, where)
                body = model.frames[lf]
                offset = pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.asarray(xyz, dtype=float))
                frame = pin.Frame(f"{ls.name}__{tag}", body.parentJoint, lf,
                                  body.placement * offset, pin.FrameType.OP_FRAME)
                fids.append(model.addFrame(frame, False))
            if ls.link1 == ls.link2:
                raise ModelError(f"{where}: link1 and link2 are the same link '{ls.link1}'")
            frames.append(fids)
        data = model.createData()
        pin.framesForwardKinematics(model, data, self.q_reference)
        loops = []
        for ls, fids in zip(self.spec.loops, frames):
            n1 = None
            if self.spec.plane is not None:
                n1 = data.oMf[fids[0]].rotation.T @ self.spec.plane
            B, rows = _constrained_basis(ls.type, ls.axis, n1)
            loops.append(Loop(ls, fids[0], fids[1], B, rows))
        return loops

    def _influences(self) -> list[Influence]:
        """Affine map p -> translations of joint / frame placements (shared by both engines)."""
        model = self.model
        npar = len(self.parameters)
        acc: dict[tuple[str, int], np.ndarray] = {}
        urdf_joints = self.spec.joints
        loop_by_name = {lp.name: lp for lp in self.loops}

        def add(kind, index, col, vec):
            key = (kind, index)
            if key not in acc:
                acc[key] = np.zeros((3, npar))
            acc[key][:, col] += vec

        children_frames: dict[int, list[int]] = {}
        for fid, fr in enumerate(model.frames):
            children_frames.setdefault(fr.parentFrame, []).append(fid)

        for col, par in enumerate(self.parameters):
            for t in par.targets:
                where = f"{self.spec.path}: parameter '{par.name}'"
                e = np.zeros(3)
                e[t.axis] = t.scale
                if t.kind == "loop":
                    if t.name not in loop_by_name:
                        raise UnknownName("loop", t.name, sorted(loop_by_name), where=where)
                    lp = loop_by_name[t.name]
                    fid = lp.frame1 if t.frame == "link1" else lp.frame2
                    link = lp.spec.link1 if t.frame == "link1" else lp.spec.link2
                    R = model.frames[self._link_frame[link]].placement.rotation
                    add("frame", fid, col, R @ e)
                    continue
                if t.name not in urdf_joints:
                    raise UnknownName("joint", t.name, sorted(urdf_joints), where=where)
                if model.existJointName(t.name):
                    jid = model.getJointId(t.name)
                    # origin is expressed in the parent link frame
                    parent_link_frame = self._parent_link_frame_of_joint(jid)
                    R = model.frames[parent_link_frame].placement.rotation
                    add("joint", jid, col, R @ e)
                else:
                    fid = model.getFrameId(t.name, pin.FrameType.FIXED_JOINT)
                    R = model.frames[model.frames[fid].parentFrame].placement.rotation
                    # the fixed joint frame and everything rigidly attached below it; movable
                    # joints met on the way get their joint placement shifted instead
                    pj = model.frames[fid].parentJoint
                    stack = [fid]
                    while stack:
                        f = stack.pop()
                        fr = model.frames[f]
                        if fr.type == pin.FrameType.JOINT and fr.parentJoint != pj:
                            add("joint", fr.parentJoint, col, R @ e)
                            continue
                        add("frame", f, col, R @ e)
                        stack.extend(c for c in children_frames.get(f, []) if c != f)
        out = []
        for (kind, index), G in acc.items():
            pl = model.jointPlacements[index] if kind == "joint" else model.frames[index].placement
            out.append(Influence(kind, index, np.array(pl.translation, dtype=float), G))
        return out

    def _parent_link_frame_of_joint(self, jid: int) -> int:
        """Frame id of the BODY frame of the link a movable joint hangs from."""
        model = self.model
        jframe = model.getFrameId(model.names[jid], pin.FrameType.JOINT)
        return model.frames[jframe].parentFrame

    def _length_scale(self) -> float:
        norms = [np.linalg.norm(self.model.jointPlacements[j].translation) for j in range(1, self.model.njoints)]
        norms = [n for n in norms if n > 1e-9]
        return float(np.median(norms)) if norms else 1.0

    # ------------------------------------------------------------- parameters
    def parameter_index(self, name: str) -> int:
        if name not in self.parameter_names:
            raise UnknownName("parameter", name, self.parameter_names, where=self.path)
        return self.parameter_names.index(name)

    def parameter_vector(self, values: dict[str, float] | None = None) -> np.ndarray:
        """Nominal parameter vector with the given named values replaced."""
        p = self.p_nominal.copy()
        for k, v in (values or {}).items():
            p[self.parameter_index(k)] = float(v)
        return p

    def set_parameters(self, p: np.ndarray | dict) -> None:
        """Write parameter values into the Pinocchio model placements (in place)."""
        if isinstance(p, dict):
            p = self.parameter_vector(p)
        p = np.asarray(p, dtype=float).reshape(-1)
        if p.shape[0] != len(self.parameters):
            raise ModelError(f"expected {len(self.parameters)} parameters, got {p.shape[0]}")
        dp = p - self.p_nominal
        for inf in self.influences:
            t = inf.t0 + inf.G @ dp
            if inf.kind == "joint":
                self.model.jointPlacements[inf.index].translation = t
            else:
                fr = self.model.frames[inf.index]
                pl = fr.placement
                pl.translation = t
                fr.placement = pl
                self.model.frames[inf.index] = fr
        self.p = p.copy()

    # ------------------------------------------------------------ coordinates
    def index(self, name: str, where: str = "") -> int:
        """Index of a tree coordinate in q."""
        try:
            return self.coordinate_names.index(name)
        except ValueError:
            raise UnknownName("joint", name, self.coordinate_names, where=where or self.path) from None

    def indices(self, names) -> np.ndarray:
        return np.array([self.index(n) for n in names], dtype=int)

    def limit_violations(self, q: np.ndarray, tol: float = 1e-9) -> list[tuple[str, float, float, float]]:
        bad = []
        for i, v in enumerate(q):
            if v < self.lower[i] - tol or v > self.upper[i] + tol:
                bad.append((self.coordinate_names[i], float(v), float(self.lower[i]), float(self.upper[i])))
        return bad

    def check_limits(self, q: np.ndarray, names=None, tol: float = 1e-9) -> None:
        """Raise :class:`OutsideJointLimits` if q (or only the named coordinates) is out of range."""
        bad = self.limit_violations(q, tol)
        if names is not None:
            bad = [b for b in bad if b[0] in set(names)]
        if bad:
            raise self.outside_limits(bad)

    def coordinate_unit(self, name: str) -> str:
        """SI unit of a tree coordinate: ``m`` for prismatic joints, else ``rad``."""
        return "m" if self.joint_kinds[self.index(name)] == "prismatic" else "rad"

    def outside_limits(self, violations) -> OutsideJointLimits:
        """The error for ``violations`` (name, value, lower, upper) [SI], printed in degrees /
        millimetres: ``exo_mcp=1146 deg not in [-20.1 deg, 91.7 deg] (give a unit, e.g. 20deg;
        plain numbers are SI)``."""
        from exo_opt.config import format_quantity, format_range

        shown, units = [], set()
        for n, v, lo, hi in violations:
            u = self.coordinate_unit(n)
            units.add(u)
            val = format_quantity(v, u)
            shown.append(f"{n}={val} not in {format_range(lo, hi, u)}")
        ex = " or ".join({"rad": "20deg", "m": "3mm"}[u] for u in sorted(units, reverse=True))
        return OutsideJointLimits(violations, shown, f"(give a unit, e.g. {ex}; plain numbers are SI)")

    # --------------------------------------------------------------- kinematics
    @staticmethod
    def _loop_error(lp: Loop, data):
        """(e (6,), R, Δp, R1) of one loop from the frame placements in data."""
        M1, M2 = data.oMf[lp.frame1], data.oMf[lp.frame2]
        R1 = M1.rotation
        dp = M2.translation - M1.translation
        R = R1.T @ M2.rotation
        return np.concatenate([R1.T @ dp, 0.5 * vee(R - R.T)]), R, dp, R1

    def loop_errors(self, q: np.ndarray, data=None):
        """Per loop: (e (6,), R, Δp, R1) after forward kinematics at q."""
        data = data or self.data
        pin.framesForwardKinematics(self.model, data, q)
        return [self._loop_error(lp, data) for lp in self.loops]

    def loop_residual(self, q: np.ndarray, data=None) -> np.ndarray:
        """Stacked constrained rows r(q) of all loops (m,) [m and dimensionless]."""
        if not self.loops:
            return np.zeros(0)
        errs = self.loop_errors(q, data)
        return np.concatenate([lp.B.T @ e for lp, (e, *_rest) in zip(self.loops, errs)])

    def loop_residual_and_jacobian(self, q: np.ndarray, data=None) -> tuple[np.ndarray, np.ndarray]:
        """r(q) and ∂r/∂q (m×nq) from Pinocchio frame Jacobians (see module docstring)."""
        data = data or self.data
        if not self.loops:
            return np.zeros(0), np.zeros((0, self.nq))
        model = self.model
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        rs, Js = [], []
        for lp in self.loops:
            e, R, dp, R1 = self._loop_error(lp, data)
            J1 = pin.getFrameJacobian(model, data, lp.frame1, pin.LOCAL_WORLD_ALIGNED)
            J2 = pin.getFrameJacobian(model, data, lp.frame2, pin.LOCAL_WORLD_ALIGNED)
            Je = np.empty((6, self.nq))
            Je[:3] = R1.T @ (J2[:3] - J1[:3] + skew(dp) @ J1[3:])
            Je[3:] = 0.5 * (np.trace(R) * np.eye(3) - R) @ (R1.T @ (J2[3:] - J1[3:]))
            rs.append(lp.B.T @ e)
            Js.append(lp.B.T @ Je)
        return np.concatenate(rs), np.vstack(Js)

    def frame_placement(self, q: np.ndarray, frame: str) -> pin.SE3:
        """oMf of a named frame (link, joint or loop frame) at q."""
        if not self.model.existFrame(frame):
            raise UnknownName("frame", frame, [f.name for f in self.model.frames], where=self.path)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.model.getFrameId(frame)]

    def frame_names(self) -> list[str]:
        return [f.name for f in self.model.frames]

    def joint_positions(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World positions [m] of every joint origin at q."""
        pin.forwardKinematics(self.model, self.data, q)
        return {self.model.names[j]: np.array(self.data.oMi[j].translation) for j in range(1, self.model.njoints)}

    def spring_torques(self, q: np.ndarray) -> np.ndarray:
        """Generalized forces of the declared springs, −k (q − rest), in tree coordinates."""
        tau = np.zeros(self.nq)
        for s in self.springs:
            i = self.index(s.joint)
            tau[i] -= s.stiffness * (q[i] - s.rest)
        return tau

    def summary(self) -> dict:
        """Plain description of the system for printing / JSON."""
        return {
            "name": self.name,
            "file": self.path,
            "tree_coordinates": self.nq,
            "loops": [{"name": lp.name, "type": lp.spec.type, "link1": lp.spec.link1,
                       "link2": lp.spec.link2, "rows": lp.m} for lp in self.loops],
            "constraint_rows": self.m,
            "dof": self.nq - self.m,
            "actuated": self.roles["actuated"],
            "sensed": self.roles["sensed"],
            "redundant": self.roles["redundant"],
            "independent": self.roles["independent"],
            "limb": self.roles["limb"],
            "passive": self.roles["passive"],
            "parameters": [{"name": p.name, "nominal": p.nominal, "lower": p.lower,
                            "upper": p.upper, "std": p.std, "unit": p.unit, "side": p.side,
                            "targets": [t.label() for t in p.targets]} for p in self.parameters],
            "springs": [{"joint": s.joint, "stiffness": s.stiffness, "rest": s.rest} for s in self.springs],
        }
