"""Cable tension controller step: joint torques → cable tensions every sample (generated C).

The :class:`~exo_opt.allocation.cable.TensionDistribution` as a
:class:`~exo_opt.control.program.StepProgram`: the tension QP, then (only when it is primary
infeasible) the least-violating QP, warm-started from the previous sample and with the
tension-rate term on the previous tensions (state). The QP solver is chosen per size
(``qp_solver = "auto"``): the dense dual active-set method with the torque equalities kept as
rows (:meth:`~exo_opt.allocation.cable.TensionDistribution.direct_qp_expr`, exact, the form of
:class:`~exo_opt.allocation.dense_qp.ActiveSetTensions`) when both QPs fit its limits (n_c ≤ 16
cables, n_j + n_c ≤ 64 rows), else OSQP on the null-space form (``"osqp"``, also on request). The structure matrix either
comes in with the measurements (``u = [A (column-major), τ]``, the structure-matrix
interface) or is computed inside from the joint angles by a
:class:`~exo_opt.allocation.structure.CableStructure` (``u = [q, τ]``).

Outputs: tensions t [N], the delivered torque A t [N·m], the torque residual ‖A t − τ‖∞,
the :class:`~exo_opt.allocation.qp.SolveStatus`, the QP iterations (ADMM iterations with
OSQP, active-set changes with the dense solver) and flags. NaN
measurements or a failed QP hold the previous tensions.
"""

from __future__ import annotations

import casadi as ca

from exo_opt.allocation.cable import TensionDistribution
from exo_opt.allocation.structure import CableStructure
from exo_opt.control.program import StepProgram
from exo_opt.errors import ProblemError
from exo_opt.signals.layout import Field, Layout

FLAG_NAN = 1
FLAG_INFEASIBLE = 2
FLAG_FAILED = 4
FLAGS = {FLAG_NAN: "nan_input_held", FLAG_INFEASIBLE: "wrench_infeasible_least_violating",
         FLAG_FAILED: "qp_failed_held"}


def cable_tension_program(dist: TensionDistribution, structure: CableStructure | None = None,
                          name: str = "cable_tension", qp_solver: str = "auto") -> StepProgram:
    """The tension distribution as a step program (see module docstring); qp_solver:
    ``"auto"``, ``"active_set"`` or ``"osqp"``."""
    from exo_opt.allocation.dense_qp import MMAX, NMAX
    from exo_opt.control.program import QP_SOLVERS

    nj, nc = dist.nj, dist.nc
    if qp_solver not in ("auto", *QP_SOLVERS):
        raise ProblemError(f"{name}: unknown QP solver '{qp_solver}' (valid: auto, {', '.join(QP_SOLVERS)})")
    if qp_solver == "auto":
        qp_solver = "active_set" if nc <= NMAX and nj + nc <= MMAX else "osqp"
    direct = qp_solver == "active_set"
    if structure is not None:
        sysm = structure.system
        u_fields = [Field("q", sysm.nq, 0.0, "rad", labels=list(sysm.coordinate_names), doc="joint angles")]
        par_fields = [Field("p", len(sysm.parameter_names), sysm.p, "SI", labels=list(sysm.parameter_names),
                            doc="geometry parameters"), *dist.params.fields]
    else:
        u_fields = [Field("A", nj * nc, 0.0, "m", labels=[f"{j},{c}" for c in dist.cables for j in dist.joints],
                          doc="structure matrix, column-major")]
        par_fields = list(dist.params.fields)
    inputs = Layout([*u_fields, Field("tau", nj, 0.0, "N m", labels=dist.joints, doc="desired joint torques")],
                    "tension input")
    state = Layout([Field("t_prev", nc, dist.lo, "N", labels=dist.cables, doc="previous tensions")], "tension state")
    params = Layout(par_fields, "tension parameter")
    outputs = Layout([
        Field("t", nc, 0.0, "N", labels=dist.cables, doc="cable tensions"),
        Field("tau_out", nj, 0.0, "N m", labels=dist.joints, doc="delivered joint torques A t"),
        Field("residual", 1, 0.0, "N m", doc="max |A t - tau|"),
        Field("status", 1, 0.0, "-", doc="SolveStatus"),
        Field("qp_iter", 1, 0.0, "-", doc="QP iterations (ADMM or active-set changes)"),
        Field("flags", 1, 0.0, "-", doc="bit mask, see FLAGS"),
    ], "tension output")
    u, x, p = ca.SX.sym("u", inputs.size), ca.SX.sym("x", state.size), ca.SX.sym("par", params.size)
    U, X, P = inputs.split(u), state.split(x), params.split(p)
    A = structure.expr(U["q"], P["p"]) if structure is not None else ca.reshape(U["A"], nj, nc)
    data = dist.qp_expr(A, U["tau"], X["t_prev"], P)
    tp, pn = data[10], data[11]
    if direct:                                 # z = t / t_scale in both QPs
        data = dist.direct_qp_expr(A, U["tau"], X["t_prev"], P) + data[5:10]
        tp, pn = ca.DM.zeros(nc), ca.DM.zeros(nc * nc)
    aux = ca.vertcat(tp, pn, ca.vec(A))
    pre = ca.Function(f"{name}_pre", [u, x, p], [*data[:10], aux], ["u", "x", "par"],
                      ["Px0", "q0", "Ax0", "l0", "u0", "Px1", "q1", "Ax1", "l1", "u1", "aux"], {"cse": True})
    a, z, s = ca.SX.sym("aux", aux.shape[0]), ca.SX.sym("z", nc), ca.SX.sym("s", 4)
    tp_a, PN_a, A_a = a[:nc], ca.reshape(a[nc:nc + nc * nc], nc, nc), ca.reshape(a[nc + nc * nc:], nj, nc)
    st0, st1 = s[0], s[1]
    prim_inf = ca.logic_or(st0 == 3, st0 == 4)
    ok0 = ca.logic_or(ca.logic_or(st0 == 1, st0 == 2), st0 == 7)
    ok1 = ca.logic_or(ca.logic_or(st1 == 1, st1 == 2), st1 == 7)
    ts = P["t_scale"][0]
    lo, hi = ca.fmax(P["t_min"], P["pretension"]), P["t_max"]
    t_raw = ts * z if direct else ca.if_else(prim_inf, ts * z, ts * (tp_a + PN_a @ z))
    failed = ca.if_else(prim_inf, ca.logic_not(ok1), ca.logic_not(ok0))
    t = ca.if_else(failed, X["t_prev"], ca.fmin(ca.fmax(t_raw, lo), hi))
    tau_out = A_a @ t
    residual = ca.mmax(ca.fabs(tau_out - U["tau"]))
    status = ca.if_else(failed, 3, ca.if_else(prim_inf, 1, ca.if_else(st0 == 1, 0, 2)))
    flags = FLAG_INFEASIBLE * ca.logic_and(prim_inf, ca.logic_not(failed)) + FLAG_FAILED * failed
    y = outputs.join({"t": t, "tau_out": tau_out, "residual": residual, "status": status,
                      "qp_iter": s[2] + s[3], "flags": flags})
    post = ca.Function(f"{name}_post", [u, x, p, a, z, s], [y, state.join({"t_prev": t})],
                       ["u", "x", "par", "aux", "z", "s"], ["y", "x_next"], {"cse": True})
    y_safe = outputs.join({"t": X["t_prev"], "tau_out": ca.DM.zeros(nj), "residual": 0, "status": 4,
                           "qp_iter": 0, "flags": FLAG_NAN})
    safe = ca.Function(f"{name}_safe", [x, p], [y_safe, x], ["x", "par"], ["y", "x_next"])
    par0 = params.vector()
    return StepProgram(name, inputs, state, params, outputs, post, safe, pre=pre,
                       qps=[dist.direct if direct else dist.primary, dist.fallback], par0=par0, flags=dict(FLAGS),
                       qp_solver=qp_solver)
