"""Finger-joint and exoskeleton-joint torque controllers with Bowden-cable SEAs
(Agarwal 2015 sec. 5.1-5.2, eq. 7-11; Yun sec. IV, eq. 5-10).

Both run at a fixed rate (500 Hz in the seed) as :class:`~exo_opt.control.program.StepProgram` s.

**Finger-joint controller** (one step; J = ∂θ_f/∂q_a, J̇ its time derivative):

1. closure of the loops from the measured independent exoskeleton angles (unrolled Newton
   from the previous step's configuration, block-triangular solves of the dependent-joint
   Jacobian, :meth:`~exo_opt.model.symbolic.SymbolicSystem.warm_closure_function`), J from the
   implicit function theorem and J̇ = Σ_k ∂J/∂q_k q̇_k with q̇ = T q̇_i (q̇_i: filtered
   derivative), both from the factorization of the last Newton step;
2. allocation QP (:class:`~exo_opt.allocation.finger.FingerAllocation`): desired finger
   torques τ_d → closest feasible τ_f* under SEA torque, motor-angle and (optional)
   reaction-force limits; SEA torques τ_s* = Jᵀ τ_f* (Yun eq. 10);
3. feed-forward motor angle: q̃_d = τ_s*/k_s + q_a − q0 (eq. 7), φ_ff = SBL⁻¹(q̃_d) (eq. 9,
   with q̃̇_d from a filtered derivative);
4. SEA torque estimate from the backlash play on the measured motor angle (eq. 5-6),
   τ_s = k_s (q̃ − (q_a − q0)), finger torque estimate ŷ = J⁻ᵀ τ_s (Agarwal eq. 9);
5. PID on the finger torque error mapped to the exoskeleton joints (Agarwal eq. 11):

       τ_fe = τ_f* − ŷ,   e = Jᵀ τ_fe,   ė = J̇ᵀ τ_fe + Jᵀ τ̇_fe,
       φ = φ_ff + K_p e + K_d ė + K_i ∫e dt

   (Agarwal writes the feed-forward as (1/r_m)(Jᵀ K⁻¹ y_d/(2 r_j) + r_j(Θ_r − Θ_r0));
   with several SEAs of different stiffness the stiffness must act on the SEA torque,
   K⁻¹ Jᵀ y_d, which is what step 3 does); the command is clipped to the motor window
   (integration frozen while clipped).

**Exoskeleton-joint controller** (Agarwal eq. 7-8): the same SEA stages with τ_s* = the
desired exoskeleton torques clipped to the SEA box, e = τ_s* − τ_s, ė filtered.

Safety: NaN measurements hold the last command (flag); a closure that does not converge or
a (near) singular J holds the last command (flags) while the closure guess moves on when the
Newton steps made progress (residual below 1e-3 or halved), so a jump of the measured angles
is recovered over a few steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca

from exo_opt.allocation.finger import FINGER_QP, FingerAllocation, SEALimits, sea_bounds
from exo_opt.allocation.qp import QPSettings
from exo_opt.model.symbolic import SymbolicSystem
from exo_opt.model.system import System
from exo_opt.actuators.bowden_sea import BowdenSEA, sigmoid
from exo_opt.control.discrete import filtered_derivative
from exo_opt.control.program import StepProgram
from exo_opt.signals.layout import Field, Layout

FLAG_NAN = 1
FLAG_CLOSURE = 2
FLAG_INFEASIBLE = 4
FLAG_QP = 8
FLAG_SATURATED = 16
FLAG_SINGULAR = 32
FLAGS = {FLAG_NAN: "nan_input_held", FLAG_CLOSURE: "closure_failed_held",
         FLAG_INFEASIBLE: "request_infeasible_closest_feasible", FLAG_QP: "qp_not_solved",
         FLAG_SATURATED: "motor_command_saturated", FLAG_SINGULAR: "singular_jacobian_held"}


@dataclass
class PIDGains:
    """Per-SEA gains on the exoskeleton-joint torque error e [N·m]: kp [rad/(N·m)],
    kd [rad·s/(N·m)], ki [rad/(N·m·s)]; integral_max: clamp of ∫e dt [N·m·s];
    f_filter: cutoff of the derivative filters (velocities, q̃̇_d, τ̇) [Hz]."""

    kp: list[float] | float = 0.0
    kd: list[float] | float = 0.0
    ki: list[float] | float = 0.0
    integral_max: list[float] | float = 0.05
    f_filter: float = 20.0


@dataclass
class FingerControllerSpec:
    """Everything a finger (or exoskeleton-joint) torque controller is built from.

    system: the coupled model; seas: one BowdenSEA per actuated joint; limits: SEALimits (one
    or per SEA); gains: PIDGains; dt: sample time [s]; joints: controlled finger joints
    (default: first limb joints); reaction_joints/reaction_max [N]: optional QP bounds;
    zero_angles: exoskeleton angles at motor zero (default: the reference configuration);
    newton_iterations: Newton steps per control step before the residual check and the
    Jacobians (one more step, from the same factorization, refines the configuration);
    closure_tol: residual above which the step holds [m, rad]; qp: OSQP settings; qp_solver: ``"auto"`` (the dense active-set
    solver when the allocation QP is small — it always is without a large reaction-force
    set), ``"active_set"`` or ``"osqp"``.
    """

    system: System
    seas: list[BowdenSEA]
    limits: SEALimits | list[SEALimits] = field(default_factory=SEALimits)
    gains: PIDGains = field(default_factory=PIDGains)
    dt: float = 0.002
    joints: list[str] | None = None
    reaction_joints: list[str] | None = None
    reaction_max: float | None = None
    zero_angles: list[float] | None = None
    newton_iterations: int = 3
    closure_tol: float = 1e-9
    qp: QPSettings = field(default_factory=lambda: FINGER_QP)
    qp_solver: str = "auto"

    def allocation(self) -> FingerAllocation:
        return FingerAllocation(self.system, self.seas, self.limits, self.joints, self.reaction_joints,
                                self.reaction_max, settings=self.qp, zero_angles=self.zero_angles)


def _gain_fields(n: int, g: PIDGains, dt: float) -> list[Field]:
    return [
        Field("dt", 1, dt, "s", doc="sample time"),
        Field("kp", n, g.kp, "rad/(N m)", doc="proportional gain"),
        Field("kd", n, g.kd, "rad s/(N m)", doc="derivative gain"),
        Field("ki", n, g.ki, "rad/(N m s)", doc="integral gain"),
        Field("i_max", n, g.integral_max, "N m s", doc="integral clamp"),
        Field("f_filter", 1, g.f_filter, "Hz", doc="derivative filter cutoff"),
    ]


def _sea_state(n: int) -> list[Field]:
    return [
        Field("qt", n, 0.0, "rad", doc="backlash play state q~"),
        Field("qtd_fd", n, 0.0, "rad", doc="filter state of dq~_d/dt"),
        Field("err_fd", n, 0.0, "N m", doc="filter state of the torque-error derivative"),
        Field("integ", n, 0.0, "N m s", doc="integral of e"),
        Field("u_prev", n, 0.0, "rad", doc="last motor command"),
        Field("init", 1, 0.0, "-", doc="1 after the first valid step"),
    ]


def _sea_feedback(P, X, tau_s_ref, q_a, phi, first, err_for_derivative, e_of, fd):
    """Shared SEA stages: feed-forward SBL⁻¹, play-based torque estimate and PID.

    err_for_derivative(tau_s_est) -> the torque error whose derivative is filtered;
    e_of(tau_s_est, err, err_dot) -> (e, ė) the exoskeleton-joint error and its rate.
    Returns a dict of the new command, estimates and state parts.
    """
    dt = P["dt"][0]
    d = q_a - P["q0"]
    q_tilde_d = tau_s_ref / P["ks"] + d
    s_q = ca.if_else(first, fd.rest_state(q_tilde_d), X["qtd_fd"])
    qtd_dot, qtd_fd = fd.step_channels(s_q, q_tilde_d)
    phi_ff = q_tilde_d / P["alpha"] + P["c_r"] * sigmoid(qtd_dot, P["rho"]) \
        + P["c_l"] * (1 - sigmoid(qtd_dot, P["rho"]))
    lo_b, hi_b = P["alpha"] * (phi - P["c_r"]), P["alpha"] * (phi - P["c_l"])
    qt_prev = ca.if_else(first, 0.5 * (lo_b + hi_b), X["qt"])
    q_tilde = ca.fmin(ca.fmax(qt_prev, lo_b), hi_b)
    tau_s_est = P["ks"] * (q_tilde - d)
    err = err_for_derivative(tau_s_est)
    s_e = ca.if_else(first, fd.rest_state(err), X["err_fd"])
    err_dot, err_fd = fd.step_channels(s_e, err)
    e, edot = e_of(tau_s_est, err, err_dot)
    integ_try = ca.fmin(ca.fmax(X["integ"] + e * dt, -P["i_max"]), P["i_max"])
    u_raw = phi_ff + P["kp"] * e + P["kd"] * edot + P["ki"] * integ_try
    u_cmd = ca.fmin(ca.fmax(u_raw, P["phi_min"]), P["phi_max"])
    sat = u_cmd != u_raw
    integ = ca.if_else(sat, X["integ"], integ_try)
    return {"u": u_cmd, "sat": ca.mmax(sat), "tau_s_est": tau_s_est, "q_tilde": q_tilde, "qtd_fd": qtd_fd,
            "err_fd": err_fd, "integ": integ, "phi_ff": phi_ff}


class _Builder:
    """Layouts and symbols shared by the two controllers."""

    def __init__(self, spec: FingerControllerSpec, finger: bool):
        self.spec = spec
        sysm = spec.system
        self.system = sysm
        self.alloc = spec.allocation()
        self.n = self.alloc.n
        n = self.n
        self.finger = finger
        g = spec.gains
        gf = _gain_fields(n, g, spec.dt)
        alloc_fields = self.alloc.params.fields
        self.sym = SymbolicSystem(sysm)
        self.i_act = sysm.indices(self.alloc.actuated)
        if finger:
            self.params = Layout([Field("p", len(sysm.parameter_names), sysm.p, "SI",
                                        labels=list(sysm.parameter_names), doc="geometry parameters"),
                                  *gf, *alloc_fields], "finger controller parameter")
        else:
            self.params = Layout([*gf, *[f for f in alloc_fields if f.name not in ("weight", "reaction_max")]],
                                 "exoskeleton-joint controller parameter")


def finger_torque_program(spec: FingerControllerSpec, name: str = "finger_ctrl") -> StepProgram:
    """The finger-joint torque controller (module docstring) as a StepProgram."""
    B = _Builder(spec, finger=True)
    sysm, n, alloc, sym = B.system, B.n, B.alloc, B.sym
    ind = sym.independent
    n_ind = len(ind)
    act_names, joints = alloc.actuated, alloc.joints
    inputs = Layout([
        Field("tau_d", n, 0.0, "N m", labels=joints, doc="desired finger-joint torques"),
        Field("q_ind", n_ind, sysm.q_reference[sym.i_ind], "rad", labels=ind, doc="measured independent angles"),
        Field("phi", n, 0.0, "rad", labels=act_names, doc="measured motor angles"),
    ], "finger controller input")
    state = Layout([
        Field("q", sysm.nq, sysm.q_reference, "rad|m", labels=list(sysm.coordinate_names), doc="last closed configuration"),
        Field("qi_fd", n_ind, 0.0, "rad", doc="filter state of dq_ind/dt"),
        *_sea_state(n),
    ], "finger controller state")
    outputs = Layout([
        Field("phi_cmd", n, 0.0, "rad", labels=act_names, doc="motor angle commands"),
        Field("tau_f", n, 0.0, "N m", labels=joints, doc="allocated finger torques"),
        Field("tau_sea", n, 0.0, "N m", labels=act_names, doc="allocated SEA torques"),
        Field("tau_f_est", n, 0.0, "N m", labels=joints, doc="SEA-based finger torque estimate"),
        Field("theta", n, 0.0, "rad", labels=joints, doc="estimated finger joint angles"),
        Field("residual", 1, 0.0, "m|rad", doc="closure residual"),
        Field("qp_iter", 1, 0.0, "-", doc="QP iterations"),
        Field("status", 1, 0.0, "-", doc="allocation SolveStatus"),
        Field("flags", 1, 0.0, "-", doc="bit mask, see FLAGS"),
    ], "finger controller output")
    params = B.params
    u, x, p = ca.SX.sym("u", inputs.size), ca.SX.sym("x", state.size), ca.SX.sym("par", params.size)
    U, X, P = inputs.split(u), state.split(x), params.split(p)
    first = X["init"][0] < 0.5
    fd = filtered_derivative(P["f_filter"][0], P["dt"][0])
    geo = P["p"]

    # --- pre: kinematics, Jacobians, QP data
    rows = sysm.indices(joints).tolist()
    cols = [ind.index(a) for a in act_names]
    s_qi = ca.if_else(first, fd.rest_state(U["q_ind"]), X["qi_fd"])
    qi_dot, qi_fd = fd.step_channels(s_qi, U["q_ind"])
    # Newton from the previous configuration; T and dT/dt (q̇ = T q̇_i) from the last step's
    # factorization of the dependent-joint Jacobian
    closure = sym.warm_closure_function(spec.newton_iterations, tdot_columns=cols)
    q, res, T, Tdot, res0 = closure(U["q_ind"], geo, X["q"], qi_dot)
    J, Jdot = T[rows, cols], Tdot[rows, cols]
    q_a = q[B.i_act.tolist()]
    lo, hi = sea_bounds(q_a, P)
    R = alloc.reactions.expr(q, geo) if alloc.reactions is not None else None
    Pm, qv, A, l, ub = alloc.qp_expr(J, R, U["tau_d"], lo, hi, P)
    qp_vals = alloc.qp_values(Pm, qv, A, l, ub)
    aux = ca.vertcat(q, res, ca.vec(J), ca.vec(Jdot), lo, hi, qi_fd, res0)
    pre = ca.Function(f"{name}_pre", [u, x, p], [*qp_vals, aux], ["u", "x", "par"],
                      ["Px", "qv", "Ax", "l", "ub", "aux"], {"cse": True})

    # --- post
    a = ca.SX.sym("aux", aux.shape[0])
    z, s = ca.SX.sym("z", n), ca.SX.sym("s", 2)
    k = 0

    def take(m):
        nonlocal k
        v = a[k:k + m]
        k += m
        return v

    q_p, res_p = take(sysm.nq), take(1)[0]
    J_p, Jdot_p = ca.reshape(take(n * n), n, n), ca.reshape(take(n * n), n, n)
    lo_p, hi_p, qi_fd_p, res0_p = take(n), take(n), take(n_ind), take(1)[0]
    osqp_st = s[0]
    st = ca.if_else(osqp_st == 1, 0, ca.if_else(ca.logic_or(osqp_st == 2, osqp_st == 7), 2,
                                                ca.if_else(ca.logic_or(osqp_st == 3, osqp_st == 4), 1, 3)))
    qp_ok = ca.logic_or(st == 0, st == 2)
    td = U["tau_d"]
    tau_s_fb = ca.fmin(ca.fmax(J_p.T @ td, lo_p), hi_p)
    tau_s = ca.if_else(qp_ok, ca.fmin(ca.fmax(J_p.T @ z, lo_p), hi_p), tau_s_fb)
    tau_f = ca.solve(J_p.T, tau_s)
    viol = ca.mmax(ca.fabs(tau_f - td))
    tol = 1e-6 + 1e-4 * ca.mmax(ca.fabs(td))
    infeasible = ca.logic_or(st == 1, viol > tol)
    status = ca.if_else(st == 3, 3, ca.if_else(infeasible, 1, st))
    q_a_p = q_p[B.i_act.tolist()]

    def e_of(tau_s_est, err, err_dot):
        # err = τ_fe (finger torque error), err_dot its filtered derivative (eq. 11)
        return J_p.T @ err, Jdot_p.T @ err + J_p.T @ err_dot

    stages = _sea_feedback(P, X, tau_s, q_a_p, U["phi"], first,
                           lambda tse: tau_f - ca.solve(J_p.T, tse), e_of, fd)
    tau_f_est = ca.solve(J_p.T, stages["tau_s_est"])
    closure_bad = res_p > spec.closure_tol
    singular = ca.fabs(ca.det(J_p)) < 1e-6
    hold = ca.logic_or(closure_bad, singular)
    u_hold = X["u_prev"]
    u_cmd = ca.if_else(hold, u_hold, stages["u"])
    flags = (FLAG_CLOSURE * closure_bad + FLAG_SINGULAR * singular
             + ca.if_else(hold, 0, FLAG_INFEASIBLE * infeasible + FLAG_QP * (st == 3)
                          + FLAG_SATURATED * stages["sat"]))
    x_good = state.join({"q": q_p, "qi_fd": qi_fd_p, "qt": stages["q_tilde"], "qtd_fd": stages["qtd_fd"],
                         "err_fd": stages["err_fd"], "integ": stages["integ"], "u_prev": u_cmd, "init": 1})
    # holding: keep every state but move the closure guess on when the Newton steps got
    # close (residual < 1e-3) or at least halved the residual of the guess — the next step
    # continues from there, so a large jump is recovered within a few steps; a diverging
    # iteration is dropped
    q_keep = ca.if_else(ca.logic_or(res_p < 1e-3, res_p < 0.5 * res0_p), q_p, X["q"])
    x_hold = state.join({**X, "q": q_keep, "u_prev": u_hold})
    x_next = ca.if_else(hold, x_hold, x_good)
    y = outputs.join({"phi_cmd": u_cmd, "tau_f": tau_f, "tau_sea": tau_s, "tau_f_est": tau_f_est,
                      "theta": q_p[rows], "residual": res_p, "qp_iter": s[1], "status": status, "flags": flags})
    post = ca.Function(f"{name}_post", [u, x, p, a, z, s], [y, x_next], ["u", "x", "par", "aux", "z", "s"],
                       ["y", "x_next"], {"cse": True})
    y_safe = outputs.join({"phi_cmd": X["u_prev"], "tau_f": ca.DM.zeros(n), "tau_sea": ca.DM.zeros(n),
                           "tau_f_est": ca.DM.zeros(n), "theta": X["q"][rows], "residual": 0, "qp_iter": 0,
                           "status": 4, "flags": FLAG_NAN})
    safe = ca.Function(f"{name}_safe", [x, p], [y_safe, x], ["x", "par"], ["y", "x_next"])
    par0 = params.vector()
    return StepProgram(name, inputs, state, params, outputs, post, safe, pre=pre, qps=[alloc.qp],
                       par0=par0, flags=dict(FLAGS), qp_solver=_qp_solver(spec.qp_solver, alloc.qp))


def _qp_solver(choice: str, qp) -> str:
    """The program's QP solver for a spec's choice (``auto``: dense active set if it fits)."""
    from exo_opt.allocation.dense_qp import MMAX, NMAX

    if choice == "auto":
        return "active_set" if qp.n <= NMAX and qp.m <= MMAX else "osqp"
    return choice


def exo_torque_program(spec: FingerControllerSpec, name: str = "exo_ctrl") -> StepProgram:
    """The exoskeleton-joint torque controller (Agarwal eq. 7-8) as a StepProgram."""
    B = _Builder(spec, finger=False)
    n = B.n
    act = B.alloc.actuated
    inputs = Layout([
        Field("tau_d", n, 0.0, "N m", labels=act, doc="desired exoskeleton-joint torques"),
        Field("q_a", n, 0.0, "rad", labels=act, doc="measured exoskeleton joint angles"),
        Field("phi", n, 0.0, "rad", labels=act, doc="measured motor angles"),
    ], "exoskeleton-joint controller input")
    state = Layout(_sea_state(n), "exoskeleton-joint controller state")
    outputs = Layout([
        Field("phi_cmd", n, 0.0, "rad", labels=act, doc="motor angle commands"),
        Field("tau_sea", n, 0.0, "N m", labels=act, doc="SEA torque reference (clipped to limits)"),
        Field("tau_est", n, 0.0, "N m", labels=act, doc="SEA torque estimate"),
        Field("flags", 1, 0.0, "-", doc="bit mask, see FLAGS"),
    ], "exoskeleton-joint controller output")
    params = B.params
    u, x, p = ca.SX.sym("u", inputs.size), ca.SX.sym("x", state.size), ca.SX.sym("par", params.size)
    U, X, P = inputs.split(u), state.split(x), params.split(p)
    first = X["init"][0] < 0.5
    fd = filtered_derivative(P["f_filter"][0], P["dt"][0])
    lo, hi = sea_bounds(U["q_a"], P)
    tau_s = ca.fmin(ca.fmax(U["tau_d"], lo), hi)
    infeasible = ca.mmax(tau_s != U["tau_d"])

    def e_of(tau_s_est, err, err_dot):
        return err, err_dot

    st = _sea_feedback(P, X, tau_s, U["q_a"], U["phi"], first, lambda tse: tau_s - tse, e_of, fd)
    flags = FLAG_INFEASIBLE * infeasible + FLAG_SATURATED * st["sat"]
    x_next = state.join({"qt": st["q_tilde"], "qtd_fd": st["qtd_fd"], "err_fd": st["err_fd"],
                         "integ": st["integ"], "u_prev": st["u"], "init": 1})
    y = outputs.join({"phi_cmd": st["u"], "tau_sea": tau_s, "tau_est": st["tau_s_est"], "flags": flags})
    aux, z, s = ca.SX.sym("aux", 1), ca.SX.sym("z", 1), ca.SX.sym("s", 2)
    post = ca.Function(f"{name}_post", [u, x, p, aux, z, s], [y, x_next], ["u", "x", "par", "aux", "z", "s"],
                       ["y", "x_next"])
    y_safe = outputs.join({"phi_cmd": X["u_prev"], "tau_sea": ca.DM.zeros(n), "tau_est": ca.DM.zeros(n),
                           "flags": FLAG_NAN})
    safe = ca.Function(f"{name}_safe", [x, p], [y_safe, x], ["x", "par"], ["y", "x_next"])
    return StepProgram(name, inputs, state, params, outputs, post, safe, par0=params.vector(), flags=dict(FLAGS))


def default_gains(seas: list[BowdenSEA], loop_gain: float = 0.5, f_integral: float = 2.0,
                  f_derivative: float = 0.0) -> PIDGains:
    """Gains from a normalized design: K_p = g / (k_s α) (torque-loop gain g per step of the
    motor position servo), K_i = 2π f_i K_p, K_d = K_p / (2π f_d) (0: none)."""
    kp = [loop_gain / (s.rotational_stiffness * s.alpha) for s in seas]
    ki = [2 * math.pi * f_integral * k for k in kp]
    kd = [k / (2 * math.pi * f_derivative) if f_derivative > 0 else 0.0 for k in kp]
    return PIDGains(kp, kd, ki)
