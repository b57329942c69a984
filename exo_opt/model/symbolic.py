"""CasADi transcription of a :class:`~exo_opt.model.system.System`.

The pin 4.1 wheel ships no ``pinocchio.casadi``; this module rebuilds the same kinematics
symbolically from the Pinocchio model (joint placements, joint types and axes, frames)
with the placement parameters p as CasADi symbols:

    oMj = oM_parent(j) · jM(p) · X_J(q_j),     oMf = oMj(f) · fM(p)

where jM(p), fM(p) carry the affine parameter influences of the System (one source for
both engines). From it: frame placements, loop residuals r(q, p) (same definition as
:meth:`System.loop_residual`), the closed-chain map q = f(q_i, p) through
``casadi.rootfinder`` (Newton, implicit-function-theorem derivatives of any order) or a
fixed number of unrolled Newton steps, and the tangent map T = ∂q/∂q_i.

Everything here is model-agnostic: it works for any URDF the System loads. Agreement with
Pinocchio is checked in tests on random configurations and parameter values.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from exo_opt.model.system import System


def _rodrigues(axis: np.ndarray, angle):
    K = ca.DM([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return ca.DM.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * (K @ K)


def _vee_skew(R):
    """½ vee(R − Rᵀ)."""
    return 0.5 * ca.vertcat(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1])


def block_solve(A, B):
    """X = A⁻¹ B for a square SX matrix A, exploiting its block-triangular structure.

    The structural block triangular form of A (Dulmage–Mendelsohn, ``Sparsity.btf``) permutes
    A into diagonal blocks A_kk with A_kl = 0 on one side of the diagonal; then
    X_k = A_kk⁻¹ (B_k − Σ_l A_kl X_l) block by block (substitution), each A_kk by CasADi's
    dense symbolic QR (``casadi.solve``), 1×1 blocks by a division. Exact algebra — the
    factorization of A is the set of factorizations of its diagonal blocks (det A = Π det A_kk) —
    with far fewer operations than a dense QR of A when the blocks are small (a loop-closure
    Jacobian whose loops share few coordinates: 2×2 blocks). One call with several right-hand
    columns shares the factorization between them. Falls back to ``casadi.solve`` when A has a
    single block or is structurally singular.
    """
    n = A.shape[0]
    sp = A.sparsity()
    if n == 0:
        return B
    nb, rp, cp, rb, cb, *_ = sp.btf()
    blocks = [(list(rp[rb[k]:rb[k + 1]]), list(cp[cb[k]:cb[k + 1]])) for k in range(nb)]
    if nb <= 1 or any(len(r) != len(c) or not r for r, c in blocks) or sum(len(r) for r, _ in blocks) != n:
        return ca.solve(A, B)
    col_block = np.empty(n, dtype=int)
    for k, (_, c) in enumerate(blocks):
        col_block[c] = k
    rows_nz, cols_nz = sp.get_triplet()
    deps = [set() for _ in range(nb)]
    row_block = np.empty(n, dtype=int)
    for k, (r, _) in enumerate(blocks):
        row_block[r] = k
    for i, j in zip(rows_nz, cols_nz):
        if col_block[j] != row_block[i]:
            deps[row_block[i]].add(int(col_block[j]))
    if all(all(d < k for d in deps[k]) for k in range(nb)):
        order = range(nb)
    elif all(all(d > k for d in deps[k]) for k in range(nb)):
        order = range(nb - 1, -1, -1)
    else:                                      # not triangular (cannot happen for a btf)
        return ca.solve(A, B)
    X = [None] * n                             # solution rows, by column index of A
    for k in order:
        r, c = blocks[k]
        rhs = B[r, :]
        others = [j for l in sorted(deps[k]) for j in blocks[l][1]]
        if others:
            rhs = rhs - A[r, others] @ ca.vertcat(*[X[j] for j in others])
        Xk = rhs / A[r[0], c[0]] if len(r) == 1 else ca.solve(A[r, c], rhs)
        for a, j in enumerate(c):
            X[j] = Xk[a, :]
    return ca.vertcat(*X)


class SymbolicSystem:
    """Symbolic (CasADi SX) view of a System.

    Attributes q (nq), p (n_p) are the SX symbols used by the expression builders.
    ``independent`` selects the independent coordinates for the closed-chain map
    (default: the system's declared ones).
    """

    def __init__(self, system: System, independent: list[str] | None = None):
        self.system = system
        self.independent = list(independent if independent is not None else system.roles["independent"])
        self.i_ind = system.indices(self.independent)
        self.i_dep = np.array([k for k in range(system.nq) if k not in set(self.i_ind)], dtype=int)
        self.q = ca.SX.sym("q", system.nq)
        self.p = ca.SX.sym("p", len(system.parameter_names))
        model = system.model
        # nominal placements (translations re-derived from influences when p is symbolic)
        nominal = system._nominal_model
        self._joint_M = [(np.array(nominal.jointPlacements[j].rotation), np.array(nominal.jointPlacements[j].translation))
                         for j in range(model.njoints)]
        self._frame_M = [(np.array(f.placement.rotation), np.array(f.placement.translation)) for f in nominal.frames]
        self._frame_parent = [f.parentJoint for f in model.frames]
        self._joint_infl = {inf.index: inf for inf in system.influences if inf.kind == "joint"}
        self._frame_infl = {inf.index: inf for inf in system.influences if inf.kind == "frame"}

    # ---------------------------------------------------------------- geometry
    def _translation(self, infl, t_nominal, p):
        if infl is None:
            return ca.DM(t_nominal)
        dp = p - ca.DM(self.system.p_nominal)
        return ca.DM(infl.t0) + ca.DM(infl.G) @ dp

    def joint_placements(self, q, p) -> list[tuple]:
        """[(R, t)] world placement of every joint (index 0 = universe) as CasADi expressions."""
        sysm, model = self.system, self.system.model
        out = [(ca.DM.eye(3), ca.DM.zeros(3))]
        for j in range(1, model.njoints):
            Rp, tp = out[model.parents[j]]
            RM, tM0 = self._joint_M[j]
            tM = self._translation(self._joint_infl.get(j), tM0, p)
            k = j - 1
            qj = q[model.joints[j].idx_q]
            if sysm.joint_kinds[k] == "revolute":
                RJ = _rodrigues(sysm.joint_axes[k], qj)
                tJ = ca.DM.zeros(3)
            else:
                RJ = ca.DM.eye(3)
                tJ = ca.DM(sysm.joint_axes[k]) * qj
            R = Rp @ ca.DM(RM) @ RJ
            t = tp + Rp @ (tM + ca.DM(RM) @ tJ)
            out.append((R, t))
        return out

    def frame_placement(self, frame_id: int, joints, p) -> tuple:
        """(R, t) world placement of a Pinocchio frame given joint placements."""
        Rj, tj = joints[self._frame_parent[frame_id]]
        RF, tF0 = self._frame_M[frame_id]
        tF = self._translation(self._frame_infl.get(frame_id), tF0, p)
        return Rj @ ca.DM(RF), tj + Rj @ tF

    def residual_expr(self, q, p):
        """Stacked loop residual r(q, p) (same rows as System.loop_residual)."""
        joints = self.joint_placements(q, p)
        rows = []
        for lp in self.system.loops:
            R1, t1 = self.frame_placement(lp.frame1, joints, p)
            R2, t2 = self.frame_placement(lp.frame2, joints, p)
            R = R1.T @ R2
            e = ca.vertcat(R1.T @ (t2 - t1), _vee_skew(R))
            rows.append(ca.DM(lp.B.T) @ e)
        return ca.vertcat(*rows) if rows else ca.SX.zeros(0)

    # ---------------------------------------------------------------- functions
    def frame_placement_function(self, frames: list[str]) -> ca.Function:
        """Function fk(q, p) -> (t_1, R_1, t_2, R_2, ...) for the named frames."""
        model = self.system.model
        ids = []
        for f in frames:
            if not model.existFrame(f):
                from exo_opt.errors import UnknownName
                raise UnknownName("frame", f, self.system.frame_names())
            ids.append(model.getFrameId(f))
        joints = self.joint_placements(self.q, self.p)
        outs, names = [], []
        for f, fid in zip(frames, ids):
            R, t = self.frame_placement(fid, joints, self.p)
            outs += [t, R]
            names += [f"t_{f}", f"R_{f}"]
        return ca.Function("fk", [self.q, self.p], outs, ["q", "p"], names)

    @cached_property
    def residual_function(self) -> ca.Function:
        """Function loop_residual(q, p) -> r."""
        r = self.residual_expr(self.q, self.p)
        return ca.Function("loop_residual", [self.q, self.p], [r], ["q", "p"], ["r"])

    def _split(self):
        qi = ca.SX.sym("q_ind", len(self.i_ind))
        qd = ca.SX.sym("q_dep", len(self.i_dep))
        q = ca.SX.zeros(self.system.nq)
        for k, i in enumerate(self.i_ind):
            q[int(i)] = qi[k]
        for k, i in enumerate(self.i_dep):
            q[int(i)] = qd[k]
        return qi, qd, q

    def _assemble(self, qi, qd):
        q = [None] * self.system.nq
        for k, i in enumerate(self.i_ind):
            q[int(i)] = qi[k]
        for k, i in enumerate(self.i_dep):
            q[int(i)] = qd[k]
        return ca.vertcat(*q)

    @cached_property
    def _dep_residual(self) -> ca.Function:
        qi, qd, q = self._split()
        r = self.residual_expr(q, self.p)
        return ca.Function("G", [qd, ca.vertcat(qi, self.p)], [r])

    def closure_function(self, tol: float = 1e-13, max_iter: int = 50) -> ca.Function:
        """Function closure(q_ind, p, q_guess) -> q (full) via ``casadi.rootfinder`` (Newton).

        Derivatives w.r.t. q_ind and p follow from the implicit function theorem
        (CasADi handles them), so the function can sit inside NLPs.
        """
        rf = ca.rootfinder("closure_root", "newton", self._dep_residual,
                           {"abstol": tol, "max_iter": max_iter, "error_on_fail": False})
        qi = ca.MX.sym("q_ind", len(self.i_ind))
        p = ca.MX.sym("p", self.p.shape[0])
        guess = ca.MX.sym("q_guess", self.system.nq)
        qd = rf(guess[self.i_dep.tolist()], ca.vertcat(qi, p))
        return ca.Function("closure", [qi, p, guess], [self._assemble(qi, qd)],
                           ["q_ind", "p", "q_guess"], ["q"])

    def newton_closure_function(self, iterations: int = 6) -> ca.Function:
        """Function closure_newton(q_ind, p, q_guess) -> (q, ‖r‖∞) with a fixed number of
        unrolled Newton steps (branch-free, code-generation friendly).

        Accuracy: quadratic convergence from a warm start; from a guess within the basin
        (the previous control step) 3-4 steps reach ~1e-14. The returned residual says
        whether the caller must fall back to the robust solver.
        """
        qi = ca.SX.sym("q_ind", len(self.i_ind))
        guess = ca.SX.sym("q_guess", self.system.nq)
        qd = guess[self.i_dep.tolist()]
        G = self._dep_residual
        qd_s = ca.SX.sym("qd", len(self.i_dep))
        a_s = ca.SX.sym("a", len(self.i_ind) + self.p.shape[0])
        g = G(qd_s, a_s)
        step = ca.Function("newton_step", [qd_s, a_s], [qd_s - ca.solve(ca.jacobian(g, qd_s), g)])
        a = ca.vertcat(qi, self.p)
        for _ in range(iterations):
            qd = step(qd, a)
        r = G(qd, a)
        res = ca.mmax(ca.fabs(r)) if r.shape[0] else ca.SX(0)
        return ca.Function("closure_newton", [qi, self.p, guess], [self._assemble(qi, qd), res],
                           ["q_ind", "p", "q_guess"], ["q", "residual"])

    def warm_closure_function(self, iterations: int = 3, tdot_columns: list[int] | None = None) -> ca.Function:
        """Function closure_warm(q_ind, p, q_guess, qi_dot) -> (q, ρ, T, Ṫ, ρ₀): the closure of a
        controller step warm-started from the previous step's configuration, with the tangent
        map and its time derivative from one factorization of the dependent-joint Jacobian.

        ``iterations`` ≥ 1 unrolled Newton steps on the dependent coordinates q_d reach q*,

            q_d ← q_d − J_d⁻¹ r(q),   J = ∂r/∂q = [J_d  J_i],

        each J_d solved by :func:`block_solve` (the loop structure of J_d). At q* the residual
        and Jacobian are evaluated once and J_d factored once for three uses: the residual
        ρ = ‖r(q*)‖∞ [m, rad], the tangent T = ∂q/∂q_i (T_i = I, T_d = −J_d⁻¹ J_i), one more
        Newton step to the returned q (error O(ρ²)), and, with q̇ = T q̇_i (q̇_i: qi_dot
        [rad/s]), the time derivative of T from differentiating J T = 0 along q̇,

            Ṫ_d = −J_d⁻¹ (J̇ T),   J̇ = Σ_k ∂J/∂q_k q̇_k,   Ṫ_i = 0        [1/s].

        So ρ, T and Ṫ are exactly those of ``iterations`` plain Newton steps followed by
        :attr:`tangent_function` (the guard ρ ≤ tol certifies the point of the Jacobians), the
        configuration is one step better, and the separate tangent evaluation and every dense
        QR factorization of J_d are saved. ρ₀ = ‖r‖∞ at the guess (its dependent coordinates
        with the new q_ind) tells whether the steps made progress. ``tdot_columns`` (indices
        into q_ind) limits Ṫ to those columns (the others are 0).
        """
        if iterations < 1:
            raise ValueError("warm_closure_function needs at least one Newton step")
        nq, ni, nd = self.system.nq, len(self.i_ind), len(self.i_dep)
        dep, ind = self.i_dep.tolist(), self.i_ind.tolist()
        tc = list(range(ni)) if tdot_columns is None else [int(c) for c in tdot_columns]
        qs, ps = ca.SX.sym("q", nq), ca.SX.sym("p", self.p.shape[0])
        qdot_s, seeds = ca.SX.sym("qdot", nq), ca.SX.sym("seeds", nq, len(tc))
        r = self.residual_expr(qs, ps)
        Jr = ca.jacobian(r, qs)
        lin = ca.Function("closure_linearization", [qs, ps], [r, Jr[:, dep], Jr[:, ind]])
        jdot_t = ca.Function("closure_jdot_t", [qs, ps, qdot_s, seeds], [ca.jtimes(Jr, qs, qdot_s) @ seeds])
        qi = ca.SX.sym("q_ind", ni)
        guess = ca.SX.sym("q_guess", nq)
        qi_dot = ca.SX.sym("qi_dot", ni)
        qd = guess[dep]
        for it in range(iterations + 1):
            q_star = self._assemble(qi, qd)
            rk, Jd, Ji = lin(q_star, self.p)
            if it == 0:
                r0 = rk
            if it < iterations:
                qd = qd - block_solve(Jd, rk)
        T = ca.SX.zeros(nq, ni)
        Tdot = ca.SX.zeros(nq, ni)
        for k, i in enumerate(ind):
            T[i, k] = 1
        if nd:
            sol = block_solve(Jd, ca.horzcat(rk, Ji))        # one factorization: step and tangent
            qd = qd - sol[:, 0]
            for k, i in enumerate(dep):
                T[i, :] = -sol[k, 1:]
            Tdd = -block_solve(Jd, jdot_t(q_star, self.p, T @ qi_dot, T[:, tc]))
            for k, i in enumerate(dep):
                for a, c in enumerate(tc):
                    Tdot[i, c] = Tdd[k, a]
        q = self._assemble(qi, qd)
        res = ca.mmax(ca.fabs(rk)) if rk.shape[0] else ca.SX(0)
        res0 = ca.mmax(ca.fabs(r0)) if r0.shape[0] else ca.SX(0)
        return ca.Function("closure_warm", [qi, self.p, guess, qi_dot], [q, res, T, Tdot, res0],
                           ["q_ind", "p", "q_guess", "qi_dot"], ["q", "residual", "T", "Tdot", "residual_guess"])

    @cached_property
    def tangent_function(self) -> ca.Function:
        """Function tangent(q, p) -> T (nq × n_ind), q̇ = T q̇_i at a closed configuration."""
        r = self.residual_expr(self.q, self.p)
        J = ca.jacobian(r, self.q)
        Jd = J[:, self.i_dep.tolist()]
        Ji = J[:, self.i_ind.tolist()]
        n, ni = self.system.nq, len(self.i_ind)
        T = ca.SX.zeros(n, ni)
        for k, i in enumerate(self.i_ind):
            T[int(i), k] = 1
        if len(self.i_dep):
            Td = -ca.solve(Jd, Ji)
            for k, i in enumerate(self.i_dep):
                T[int(i), :] = Td[k, :]
        return ca.Function("tangent", [self.q, self.p], [T], ["q", "p"], ["T"])

    def closed_chain_function(self, outputs: list[str], inputs: list[str] | None = None,
                              iterations: int = 6) -> ca.Function:
        """Function f(q_ind, p, q_guess) -> (q, θ, J, residual): the closed-chain map θ = f(q_i, p)
        of the named output coordinates and its Jacobian J = ∂θ/∂q_inputs, with unrolled Newton.
        """
        newton = self.newton_closure_function(iterations)
        rows = self.system.indices(outputs).tolist()
        inputs = inputs or self.independent
        cols = [self.independent.index(n) for n in inputs]
        qi = ca.SX.sym("q_ind", len(self.i_ind))
        guess = ca.SX.sym("q_guess", self.system.nq)
        q, res = newton(qi, self.p, guess)
        T = self.tangent_function(q, self.p)
        theta = q[rows]
        J = T[rows, cols]
        return ca.Function("closed_chain", [qi, self.p, guess], [q, theta, J, res],
                           ["q_ind", "p", "q_guess"], ["q", "theta", "J", "residual"])
