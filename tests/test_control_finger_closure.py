"""The controller step's closure: block-triangular solves, the warm closure with the tangent
and its time derivative from one factorization (checked against Pinocchio and finite
differences), and the holding logic after a jump of the measured angles."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from exo_opt.actuators import BowdenSEA
from exo_opt.control.finger import FLAG_CLOSURE, FingerControllerSpec, default_gains, finger_torque_program
from exo_opt.control.program import PythonStep
from exo_opt.model.closure import ClosureSolver
from exo_opt.model.symbolic import SymbolicSystem, block_solve

SEAS = [BowdenSEA(0.010, 0.010, 2816.0, c_r=0.02, c_l=-0.02), BowdenSEA(0.010, 0.010, 744.0, c_r=0.03, c_l=-0.01)]


@pytest.fixture(scope="module")
def sym(finger):
    return SymbolicSystem(finger)


def _pattern(rng, n, blocks, lower=True):
    """A random block-triangular pattern (dense diagonal blocks, some off-diagonal entries),
    rows and columns shuffled so the block structure is hidden."""
    S = np.zeros((n, n), bool)
    edges = np.cumsum([0, *blocks])
    for k in range(len(blocks)):
        a, b = edges[k], edges[k + 1]
        S[a:b, a:b] = True
        for l in range(k):
            c, d = edges[l], edges[l + 1]
            S[a:b, c:d] = rng.random((b - a, d - c)) < 0.5
    if not lower:
        S = S.T
    pr, pc = rng.permutation(n), rng.permutation(n)
    return S[np.ix_(pr, pc)]


@pytest.mark.parametrize("blocks, lower", [((2, 2, 2), True), ((1, 3, 2, 1), False), ((6,), True)])
def test_block_solve_equals_a_dense_solve(blocks, lower):
    rng = np.random.default_rng(7)
    n = sum(blocks)
    S = _pattern(rng, n, blocks, lower)
    sp = ca.sparsify(ca.DM(S.astype(float))).sparsity()
    A, B = ca.SX.sym("A", sp), ca.SX.sym("B", n, 3)
    f = ca.Function("f", [A, B], [block_solve(A, B)])
    for _ in range(3):
        An = np.where(S, rng.standard_normal((n, n)), 0.0)
        Bn = rng.standard_normal((n, 3))
        X = np.array(f(ca.DM(sp, An.T[S.T]), Bn))
        assert np.allclose(An @ X, Bn, atol=1e-10, rtol=0)
    dense = ca.Function("g", [A, B], [ca.solve(A, B)])
    if len(blocks) > 1:       # the point of it: fewer operations than the dense QR
        assert f.n_instructions() < 0.6 * dense.n_instructions()


def test_warm_closure_against_pinocchio_and_finite_differences(finger, sym):
    """q, T from the Pinocchio closure (another code path); Ṫ by central differences of
    Pinocchio's tangent map along a closed path; ρ is the residual of the last linearization."""
    cs = ClosureSolver(finger)
    w = sym.warm_closure_function(3)
    qi0 = finger.q_reference[sym.i_ind] + np.array([0.1, 0.2, 0.05])
    q0 = cs.solve(qi0, finger.q_reference).q
    qi_dot = np.array([1.5, -2.0, 0.7])                       # rad/s
    dt = 0.002
    qi1 = qi0 + dt * qi_dot                                   # one 500 Hz step
    q, rho, T, Tdot, rho0 = (np.array(v) for v in w(qi1, finger.p, q0, qi_dot))
    q_ref = cs.solve(qi1, q0).q
    assert np.max(np.abs(q.ravel() - q_ref)) < 1e-12
    assert rho.item() < 1e-12 and rho0.item() > 1e-6            # converged from a guess that was not
    assert np.max(np.abs(T - cs.tangent_map(q_ref))) < 1e-10
    h = 1e-5

    def tangent(s):
        return cs.tangent_map(cs.solve(qi1 + s * qi_dot, q_ref).q)

    Tdot_fd = (tangent(h) - tangent(-h)) / (2 * h)
    assert np.max(np.abs(Tdot - Tdot_fd)) < 1e-6 * max(1.0, np.max(np.abs(Tdot_fd)))
    assert np.max(np.abs(Tdot_fd)) > 0.1                       # a real, non-zero rate
    # the restricted variant returns only the asked columns of Ṫ
    w2 = sym.warm_closure_function(3, tdot_columns=[0, 1])
    Tdot2 = np.array(w2(qi1, finger.p, q0, qi_dot)[3])
    assert np.allclose(Tdot2[:, :2], Tdot[:, :2], atol=1e-13, rtol=0) and not np.any(Tdot2[:, 2])


def test_warm_closure_equals_newton_then_tangent(finger, sym):
    """Same ρ, T and Ṫ as the plain unrolled Newton followed by the tangent map (the previous
    form of the step), with fewer operations."""
    it = 2
    w = sym.warm_closure_function(it)
    nw = sym.newton_closure_function(it)
    qs, ps, qd = ca.SX.sym("q", finger.nq), ca.SX.sym("p", len(finger.p)), ca.SX.sym("qd", len(sym.i_ind))
    Ts = sym.tangent_function(qs, ps)
    Tdot_f = ca.Function("td", [qs, ps, qd], [ca.jtimes(Ts, qs, Ts @ qd)])
    cs = ClosureSolver(finger)
    qi0 = finger.q_reference[sym.i_ind]
    q0 = cs.solve(qi0, finger.q_reference).q
    qi1 = qi0 + np.array([0.004, -0.006, 0.003])
    q_n, r_n = nw(qi1, finger.p, q0)
    q_w, r_w, T_w, Tdot_w, _ = w(qi1, finger.p, q0, np.array([1.0, 2.0, -1.0]))
    assert abs(float(r_n) - float(r_w)) < 1e-15
    assert np.max(np.abs(np.array(T_w) - np.array(sym.tangent_function(q_n, finger.p)))) < 1e-12
    assert np.max(np.abs(np.array(Tdot_w) - np.array(Tdot_f(q_n, finger.p, [1.0, 2.0, -1.0])))) < 1e-11
    # one further Newton step: the returned configuration is closer than the plain Newton's
    q_ref = cs.solve(qi1, q0).q
    assert np.max(np.abs(np.array(q_w).ravel() - q_ref)) <= np.max(np.abs(np.array(q_n).ravel() - q_ref)) + 1e-15
    qi_s, g_s = ca.SX.sym("qi", len(sym.i_ind)), ca.SX.sym("g", finger.nq)
    q_s, r_s = nw(qi_s, ps, g_s)
    plain = ca.Function("plain", [qi_s, ps, g_s, qd], [q_s, r_s, sym.tangent_function(q_s, ps),
                                                      Tdot_f(q_s, ps, qd)], {"cse": True})
    assert w.n_instructions() < 0.8 * plain.n_instructions()        # 4190 vs 5563 here


def _jump_inputs(jump: float, n: int = 60):
    t = np.arange(n) * 0.002
    U = np.zeros((n, 7))
    U[:, 0] = 0.1 + 0.1 * np.sin(2 * np.pi * 0.5 * t)
    U[:, 1] = 0.02 + 0.03 * np.sin(2 * np.pi * 0.5 * t + 0.5)
    U[:, 2] = 0.25 + 0.1 * np.sin(2 * np.pi * 0.5 * t)
    U[:, 3] = 0.65 + 0.2 * np.sin(2 * np.pi * 0.5 * t)
    U[:, 5:7] = U[:, 2:4] - [0.25, 0.64]
    U[n // 2:, 2] += jump                     # both actuated angles jump at one sample
    U[n // 2:, 3] -= jump
    return U


@pytest.mark.parametrize("iterations, max_held", [(3, 1), (2, 3)])
def test_a_jump_is_held_then_recovered_within_a_few_steps(finger, iterations, max_held):
    """A 0.36 rad jump needs more Newton steps than one control step has: the step holds the
    command (closure flag) while the guess moves on, then tracks the exact closure again."""
    spec = FingerControllerSpec(finger, SEAS, gains=default_gains(SEAS), zero_angles=[0.25, 0.64],
                                newton_iterations=iterations)
    prog = finger_torque_program(spec, f"finger_jump_{iterations}")
    U = _jump_inputs(0.36)
    Y = PythonStep(prog).run(U)
    out = prog.outputs
    flags = Y[:, out.slice("flags")][:, 0].astype(int)
    held = np.nonzero(flags[30:] & FLAG_CLOSURE)[0]
    assert 1 <= len(held) <= max_held and np.array_equal(held, np.arange(len(held)))   # held, then never again
    phi = Y[:, out.slice("phi_cmd")]
    assert np.array_equal(phi[30 + held], np.repeat(phi[29:30], len(held), axis=0))    # the command is held
    k = 30 + len(held)
    Q, ok = ClosureSolver(finger).solve_path(np.linspace(U[29, 2:5], U[k, 2:5], 40), finger.q_reference)
    q_ref = Q[-1]                             # exact closure by continuation across the jump
    theta = Y[k, out.slice("theta")]
    assert np.max(np.abs(theta - q_ref[finger.indices(["mcp", "pip"])])) < 1e-9
    assert Y[k, out.slice("residual")][0] < 1e-9


def test_an_unreachable_jump_keeps_holding(finger):
    """Angles the loops cannot close at: the step keeps holding (no NaN, no command jump)."""
    spec = FingerControllerSpec(finger, SEAS, gains=default_gains(SEAS), zero_angles=[0.25, 0.64])
    prog = finger_torque_program(spec, "finger_unreachable")
    Y = PythonStep(prog).run(_jump_inputs(0.6, 45))
    flags = Y[30:, prog.outputs.slice("flags")][:, 0].astype(int)
    assert np.all(flags & FLAG_CLOSURE)
    phi = Y[:, prog.outputs.slice("phi_cmd")]
    assert np.all(np.isfinite(Y[:, prog.outputs.slice("theta")])) and np.all(phi[30:] == phi[29])
