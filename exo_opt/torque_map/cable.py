"""Cable-arm torque map over the arm joint angles (cable-driven arm seed; CASPR practice).

At each grid point of the arm joints (the others held at ``fixed`` values), with the
structure matrix A(q) (τ = A t, :class:`~exo_opt.allocation.structure.CableStructure`) and
tensions bounded by t_lo = max(t_min, pretension) ≤ t ≤ t_max:

* ``structure`` A, ``lengths`` L, ``condition`` σ_max/σ_min of A, ``sigma_min`` [m];
* ``tension_unit``: tensions for 1 N·m on each joint alone (row: joint) and
  ``unit_residual`` ‖A t − τ‖∞ (non-zero where that torque is not producible: the
  least-violating tensions are reported);
* ``tension_rated``, ``rated_residual``, ``rated_status``: the same for the rated torque;
* ``torque_range``: per joint, min / max of τ_j = (A t)_j over the tension box with the
  other joint torques free (Σ_i min/max(A_ji t_lo,i, A_ji t_hi,i));
* ``achievable_torque`` (optional LP, scipy HiGHS): per joint, the torque range with the
  other joint torques held at zero — NaN where even zero torque is not producible (with a
  pretension floor, a cable set that cannot balance itself);
* ``reaction_rated``, ``reaction_rated_norm``: force transmitted through the chosen joints
  by the rated tensions [N, world frame].

Tensions are solved by the :class:`~exo_opt.allocation.cable.TensionDistribution` QPs with
the tension-rate term off (a map is static). Points where A loses rank (condition above
``max_condition``) are marked singular.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from exo_opt.allocation.cable import TensionDistribution, achievable_torque
from exo_opt.allocation.structure import CableStructure
from exo_opt.errors import ModelError, ProblemError, UnknownName
from exo_opt.torque_map.result import MapArray, MapAxis, TorqueMap


def achievable_rows(item) -> np.ndarray:
    """(n_j × 2) per-joint [min, max] torque with the other torques zero, for (A, lo, hi)."""
    A, lo, hi = item
    out = np.full((A.shape[0], 2), np.nan)
    for j in range(A.shape[0]):
        e = np.zeros(A.shape[0])
        e[j] = 1.0
        out[j, 1], out[j, 0] = achievable_torque(A, e, lo, hi)
    return out


@dataclass
class CableTorqueMapProblem:
    """Build, inspect, then :meth:`run` (see module docstring).

    structure: cable geometry of a tree model; distribution: tension QPs (limits, weights);
    axes: 1 or 2 grid axes over joints of ``structure.joints``; fixed: other joint values;
    rated_torque [N·m] per joint; reaction_joints: joints whose reaction force is mapped;
    achievable_lp: also solve the per-joint LPs; max_condition: singular threshold.
    """

    structure: CableStructure
    distribution: TensionDistribution
    axes: list[MapAxis]
    fixed: dict[str, float] = field(default_factory=dict)
    rated_torque: np.ndarray | None = None
    reaction_joints: list[str] | None = None
    achievable_lp: bool = True
    max_condition: float = 1e6

    def __post_init__(self):
        st, sysm = self.structure, self.structure.system
        if sysm.loops:
            raise ModelError(f"{sysm.path}: cable torque maps need a tree model (no <loop_joint>)")
        if (self.distribution.nj, self.distribution.nc) != (len(st.joints), len(st.cables)):
            raise ProblemError("tension distribution sizes do not match the cable structure")
        names = [a.name for a in self.axes]
        for n in names:
            if n not in st.joints:
                raise UnknownName("map axis joint", n, st.joints)
        if not 1 <= len(self.axes) <= 2:
            raise ProblemError(f"a torque map needs 1 or 2 axes, got {len(self.axes)}")
        for k in self.fixed:
            if k not in sysm.coordinate_names or k in names:
                raise UnknownName("fixed coordinate", k, [c for c in sysm.coordinate_names if c not in names])
        self.rated = (np.zeros(len(st.joints)) if self.rated_torque is None
                      else np.asarray(self.rated_torque, dtype=float).reshape(-1))
        if self.rated.shape != (len(st.joints),):
            raise ProblemError(f"rated_torque needs {len(st.joints)} values ({', '.join(st.joints)})")
        self.reaction_joints = list(self.reaction_joints or [])
        for j in self.reaction_joints:
            sysm.index(j, where="reaction_joints")

    def __repr__(self) -> str:
        ax = ", ".join(f"{a.name} {len(a.values)} pts" for a in self.axes)
        return f"CableTorqueMapProblem({self.structure.system.name}: {ax}; {self.distribution!r})"

    def run(self, progress: bool = False, executor=None) -> TorqueMap:
        """Compute the map; the per-point LPs run on ``executor``
        (:class:`exo_opt.executor.Executor`) when given, else in this process."""
        st, dist = self.structure, self.distribution
        sysm = st.system
        mesh = np.meshgrid(*[a.values for a in self.axes], indexing="ij")
        shape = mesh[0].shape
        grid = np.stack([m.ravel() for m in mesh], axis=1)
        N, nj, nc, nr = len(grid), dist.nj, dist.nc, len(self.reaction_joints)
        q0 = sysm.q_reference.copy()
        for k, v in self.fixed.items():
            q0[sysm.index(k)] = v
        idx = sysm.indices([a.name for a in self.axes])
        A_all = np.zeros((N, nj, nc))
        L_all = np.zeros((N, nc))
        t_rated = np.zeros((N, nc))
        r_rated = np.zeros(N)
        s_rated = np.zeros(N)
        t_unit = np.zeros((N, nj, nc))
        r_unit = np.zeros((N, nj))
        ach = np.full((N, nj, 2), np.nan)
        reac = np.zeros((N, nr, 3))
        in_limits = np.zeros(N, bool)
        lo, hi = dist.lo, dist.hi
        it = range(N)
        if progress:
            from exo_opt.output import progress_bar
            it = progress_bar(it, desc="cable map", unit="pt")
        for k in it:
            q = q0.copy()
            q[idx] = grid[k]
            in_limits[k] = not sysm.limit_violations(q)
            L, A, _ = st.evaluate(q)
            A_all[k], L_all[k] = A, L
            res = dist.solve(A, self.rated, t_prev=lo)
            t_rated[k], r_rated[k], s_rated[k] = res.t, res.residual, int(res.status)
            for j in range(nj):
                e = np.zeros(nj)
                e[j] = 1.0
                rj = dist.solve(A, e, t_prev=lo)
                t_unit[k, j], r_unit[k, j] = rj.t, rj.residual
            if nr:
                f = st.reaction_forces(q, res.t, self.reaction_joints)
                reac[k] = np.array([f[j] for j in self.reaction_joints])
        if self.achievable_lp:
            items = [(A_all[k], lo, hi) for k in range(N)]
            rows = executor.map(achievable_rows, items, desc="cable map LPs") if executor is not None \
                else [achievable_rows(it) for it in items]
            ach = np.array(rows)
        sv = np.linalg.svd(A_all, compute_uv=False)
        cond = sv[:, 0] / np.maximum(sv[:, -1], 1e-300)
        singular = cond > self.max_condition
        rng = np.stack([np.sum(np.minimum(A_all * lo, A_all * hi), axis=2),
                        np.sum(np.maximum(A_all * lo, A_all * hi), axis=2)], axis=2)
        J, C = st.joints, st.cables
        arrays = {
            "structure": MapArray("structure", A_all.reshape(shape + (nj, nc)), "m", "structure matrix A (tau = A t)", [J, C]),
            "lengths": MapArray("lengths", L_all.reshape(shape + (nc,)), "m", "cable lengths", [C]),
            "condition": MapArray("condition", cond.reshape(shape), "-", "condition number of A"),
            "sigma_min": MapArray("sigma_min", sv[:, -1].reshape(shape), "m", "smallest singular value of A"),
            "tension_unit": MapArray("tension_unit", t_unit.reshape(shape + (nj, nc)), "N",
                                     "tensions for 1 N m at each joint alone (row: joint)", [J, C]),
            "unit_residual": MapArray("unit_residual", r_unit.reshape(shape + (nj,)), "N m",
                                      "torque not produced for the unit torques", [J]),
            "tension_rated": MapArray("tension_rated", t_rated.reshape(shape + (nc,)), "N",
                                      "tensions for the rated torque", [C]),
            "rated_residual": MapArray("rated_residual", r_rated.reshape(shape), "N m",
                                       "torque not produced for the rated torque (max abs)"),
            "rated_status": MapArray("rated_status", s_rated.reshape(shape), "-",
                                     "SolveStatus of the rated torque (0 solved, 1 infeasible)"),
            "torque_range": MapArray("torque_range", rng.reshape(shape + (nj, 2)), "N m",
                                     "torque range per joint over the tension box, other torques free",
                                     [J, ["min", "max"]]),
        }
        if self.achievable_lp:
            arrays["achievable_torque"] = MapArray("achievable_torque", ach.reshape(shape + (nj, 2)), "N m",
                                                   "torque range per joint with the other torques zero (LP)",
                                                   [J, ["min", "max"]])
        if nr:
            arrays["reaction_rated"] = MapArray("reaction_rated", reac.reshape(shape + (nr, 3)), "N",
                                                "force through the joint for the rated tensions (world)",
                                                [self.reaction_joints, ["x", "y", "z"]])
            arrays["reaction_rated_norm"] = MapArray("reaction_rated_norm",
                                                     np.linalg.norm(reac, axis=2).reshape(shape + (nr,)), "N",
                                                     "magnitude of the reaction forces", [self.reaction_joints])
        for a in arrays.values():
            a.data[singular.reshape(shape)] = np.nan
        meta = {"rated_torque": dict(zip(J, self.rated.tolist())), "fixed": dict(self.fixed),
                "tension_bounds": {"lower": lo.tolist(), "upper": hi.tolist()},
                "max_condition": self.max_condition}
        return TorqueMap("cable", sysm.name, self.axes, arrays, np.ones(shape, bool), in_limits.reshape(shape),
                         singular.reshape(shape), meta)
