"""The cable tension controller step on the dense active-set QP (equality rows kept) against
the OSQP null-space controller and the direct-form ActiveSetTensions along one trajectory,
from Python and as generated C."""

from __future__ import annotations

import numpy as np
import pytest

from exo_opt import System
from exo_opt.allocation.cable import TensionDistribution
from exo_opt.allocation.dense_qp import ActiveSetTensions
from exo_opt.allocation.structure import CableStructure
from exo_opt.control.cable_tension import cable_tension_program
from exo_opt.control.program import PythonStep
from exo_opt.errors import ProblemError

from conftest import URDF


@pytest.fixture(scope="module")
def arm():
    st = CableStructure(System.from_urdf(URDF / "cable_arm.urdf"))
    dist = TensionDistribution(4, 6, joints=st.joints, cables=st.cables)
    return st, dist


def _trajectory(st, n=240):
    """Structure-matrix inputs [A (column-major), τ] of a moving arm; a window of requests
    beyond the producible set (least-violating path) and one NaN sample."""
    t = np.arange(n) * 0.002
    Q = np.array([0.2, -0.3, 0.1, 0.8]) + 0.25 * np.sin(2 * np.pi * 1.5 * t)[:, None]
    T = np.array([60, 80, 50, 70, 40, 90.0]) + 25 * np.sin(2 * np.pi * 2.0 * t[:, None] + np.arange(6))
    A = np.array([st(q) for q in Q])
    tau = np.einsum("kij,kj->ki", A, T)
    tau[100:130] *= 10.0
    U = np.hstack([A.transpose(0, 2, 1).reshape(n, -1), tau])
    U[60, -1] = np.nan
    return U, A, tau


def test_auto_picks_the_dense_direct_form(arm):
    st, dist = arm
    prog = cable_tension_program(dist, None, "cable_as_auto")
    assert prog.qp_solver == "active_set" and [(q.n, q.m) for q in prog.qps] == [(6, 10), (6, 6)]
    assert cable_tension_program(dist, None, "cable_os_auto", qp_solver="osqp").qps[0].m == 6
    with pytest.raises(ProblemError, match="unknown QP solver"):
        cable_tension_program(dist, None, "cable_bad", qp_solver="qpoases")


def test_tensions_match_osqp_and_the_direct_form_solver(arm):
    st, dist = arm
    U, A, tau = _trajectory(st)
    dense = cable_tension_program(dist, None, "cable_as_cmp")
    osqp_prog = cable_tension_program(dist, None, "cable_os_cmp", qp_solver="osqp")
    Yd, Yo = PythonStep(dense).run(U), PythonStep(osqp_prog).run(U)
    out = dense.outputs
    t_sl, st_sl, r_sl = out.slice("t"), out.slice("status"), out.slice("residual")
    status, status_o = Yd[:, st_sl][:, 0], Yo[:, st_sl][:, 0]
    assert set(np.unique(status)) == {0.0, 1.0, 4.0}          # solved, least-violating, NaN held
    assert np.mean(status == status_o) > 0.85                # OSQP: "inaccurate" (2) near t_max, edge cases
    # same tensions within OSQP's tolerance (eps 1e-6 on tensions scaled by 100 N) where both
    # solved this step and the 4 before (the rate term carries an earlier difference on, × w_r/(1+w_r))
    solved = (status == 0) & (status_o == 0)
    both = solved.copy()
    for k in range(1, 5):
        both[k:] &= solved[:-k]
    both[:4] = False
    assert both.sum() > 150
    assert np.max(np.abs(Yd[both][:, t_sl] - Yo[both][:, t_sl])) < 2e-3
    # least-violating steps: the same torque residual (the tensions along the weakly
    # regularized direction, ε = 1e-3 against W = 1e4, are within ~0.2 N of OSQP's)
    lv = (status == 1) & (status_o == 1)
    assert lv.sum() > 15
    rd, ro = Yd[lv][:, r_sl], Yo[lv][:, r_sl]
    assert np.max(np.abs(rd - ro) / np.maximum(ro, 1.0)) < 1e-6 and np.min(rd) > 1e-3
    assert np.max(np.abs(Yd[lv][:, t_sl] - Yo[lv][:, t_sl])) < 0.5
    # exact where the request is producible: A t = τ to rounding (OSQP: up to ~1e-3 N m)
    assert np.max(Yd[status == 0][:, r_sl]) < 1e-9
    assert np.max(Yo[status_o <= 2][:, r_sl]) > 1e-6
    # the direct-form tension solver (another C solver: bounds and equality rows) gives the same
    ast = ActiveSetTensions.like(dist)
    ast.reset()
    T = np.array([ast.solve(A[k], tau[k]).t for k in range(len(U)) if k != 60])
    keep = np.arange(len(U)) != 60
    assert np.max(np.abs(Yd[keep][:, t_sl] - T)) < 1e-7


def test_generated_c_equals_the_python_step(arm, tmp_path):
    from exo_opt.control.codegen import CStep, cached_build, read_outputs, run_harness, write_inputs

    st, dist = arm
    U, _, _ = _trajectory(st, 160)
    for prog in (cable_tension_program(dist, None, "cable_as_cg"), cable_tension_program(dist, st, "cable_as_geo")):
        if prog.inputs.size != U.shape[1]:       # geometry interface: u = [q, τ]
            t = np.arange(len(U)) * 0.002
            Q = np.array([0.2, -0.3, 0.1, 0.8]) + 0.25 * np.sin(2 * np.pi * 1.5 * t)[:, None]
            V = np.hstack([Q, U[:, -4:]])
        else:
            V = U
        built = cached_build(prog)
        Yp = PythonStep(prog).run(V)
        Yc = CStep(built).run(V)
        assert np.array_equal(np.isnan(Yp), np.isnan(Yc))
        assert np.nanmax(np.abs(Yp - Yc)) < 1e-10
        write_inputs(tmp_path / "in.csv", prog, V)
        run_harness(built, tmp_path / "in.csv", tmp_path / "out.csv")
        assert np.nanmax(np.abs(read_outputs(tmp_path / "out.csv") - Yp)) < 1e-9
        parts = CStep(built).time_parts(V, 1)
        assert set(parts) == {"pre", "qp", "post"} and all(v > 0 for v in parts.values())


def test_warm_start_near_a_singular_active_set_is_not_reported_solved(arm):
    """On this trajectory the warm start of sample 37 (4 torque rows + 2 tension bounds) is
    nearly singular: both dense solvers once returned 'solved' tensions missing the torque by
    0.32 N m. Every solve must now be feasible when it says solved, and agree with a cold start."""
    from exo_opt.allocation.dense_qp import ActiveSetQP
    from exo_opt.allocation.qp import SolveStatus

    st, dist = arm
    _, A, tau = _trajectory(st)
    ts, wr = dist.tension_scale, 0.1
    lo, hi = dist.lo / ts, dist.hi / ts
    warm, ast = ActiveSetQP(6, 10), ActiveSetTensions.like(dist)
    ast.reset()
    t_prev = dist.lo.copy()
    for k in range(45):
        if k == 60:
            continue
        Am = np.vstack([ts * A[k], np.eye(6)])
        l, u = np.concatenate([tau[k], lo]), np.concatenate([tau[k], hi])
        sol = warm.solve((1 + wr) * np.eye(6), -wr * t_prev / ts, Am, l, u)
        cold = ActiveSetQP(6, 10).solve((1 + wr) * np.eye(6), -wr * t_prev / ts, Am, l, u)
        assert sol.status == cold.status, k
        if sol.status == SolveStatus.SOLVED:
            viol = max(np.max(l - Am @ sol.x), np.max(Am @ sol.x - u))
            assert viol < 1e-9 and np.max(np.abs(sol.x - cold.x)) < 1e-9, k
        r = ast.solve(A[k], tau[k])
        assert r.status != SolveStatus.SOLVED or r.residual < 1e-9, k
        t_prev = r.t.copy()
