"""The finger controller step with the dense active-set allocation QP against the previous
implementation (OSQP) along one trajectory, from Python and as generated C."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from exo_opt.actuators import BowdenSEA
from exo_opt.control.finger import FingerControllerSpec, default_gains, finger_torque_program
from exo_opt.control.program import PythonStep
from exo_opt.errors import ProblemError

SEAS = [BowdenSEA(0.010, 0.010, 2816.0, c_r=0.02, c_l=-0.02), BowdenSEA(0.010, 0.010, 744.0, c_r=0.03, c_l=-0.01)]


def _trajectory(n=240):
    """Measurements with requests that the reaction bound makes infeasible at the peaks."""
    t = np.arange(n) * 0.002
    U = np.zeros((n, 7))
    U[:, 0] = 0.1 + 0.15 * np.sin(2 * np.pi * 1.5 * t)
    U[:, 1] = 0.02 + 0.04 * np.sin(2 * np.pi * 1.5 * t + 0.5)
    U[:, 2] = 0.25 + 0.1 * np.sin(2 * np.pi * t)
    U[:, 3] = 0.65 + 0.2 * np.sin(2 * np.pi * t)
    U[:, 5:7] = U[:, 2:4] - [0.25, 0.64] + 0.1 * np.sin(2 * np.pi * t)[:, None]
    U[n // 2, 4] = np.nan
    return U


@pytest.fixture(scope="module")
def programs(finger):
    spec = FingerControllerSpec(finger, SEAS, gains=default_gains(SEAS), zero_angles=[0.25, 0.64],
                                reaction_joints=["mcp", "pip"], reaction_max=3.0)
    dense = finger_torque_program(spec, "finger_as_test")
    osqp_prog = finger_torque_program(replace(spec, qp_solver="osqp"), "finger_os_test")
    return dense, osqp_prog


def test_auto_picks_the_active_set_and_osqp_stays_an_option(programs, finger):
    dense, osqp_prog = programs
    assert dense.qp_solver == "active_set" and osqp_prog.qp_solver == "osqp"
    with pytest.raises(ProblemError, match="unknown QP solver"):
        replace(dense, qp_solver="qpoases")


def test_step_matches_the_osqp_step_along_a_trajectory(programs):
    dense, osqp_prog = programs
    U = _trajectory()
    Yd, Yo = PythonStep(dense).run(U), PythonStep(osqp_prog).run(U)
    out = dense.outputs
    flags_d, flags_o = Yd[:, out.slice("flags")][:, 0].astype(int), Yo[:, out.slice("flags")][:, 0].astype(int)
    assert np.any(flags_d & 4)                               # infeasible requests are on the path
    assert np.count_nonzero(Yd[:, out.slice("qp_iter")]) >= 2  # rows enter and leave the (warm) active set
    assert flags_d[120] == 1                                 # NaN sample held
    # same commands and allocations within OSQP's tolerance (1e-6 N m on the QP)
    for name, tol in (("tau_f", 2e-5), ("tau_sea", 2e-5), ("phi_cmd", 1e-4)):
        sl = out.slice(name)
        assert np.nanmax(np.abs(Yd[:, sl] - Yo[:, sl])) < tol, name
    assert np.mean(flags_d == flags_o) > 0.97                # flags differ only at the edge of feasibility
    # the active-set answer is exact: a feasible request is met to rounding
    sl_f = out.slice("tau_f")
    ok = (flags_d & ~16) == 0                              # feasible, not held (saturation is fine)
    assert np.max(np.abs(Yd[ok][:, sl_f] - U[ok][:, :2])) < 1e-10


def test_generated_c_equals_the_python_step(programs):
    pytest.importorskip("casadi")
    from exo_opt.control.codegen import CStep, cached_build

    dense, _ = programs
    U = _trajectory(160)
    Yp = PythonStep(dense).run(U)
    Yc = CStep(cached_build(dense)).run(U)
    assert np.array_equal(np.isnan(Yp), np.isnan(Yc))
    assert np.nanmax(np.abs(Yp - Yc)) < 1e-12


def test_state_and_parameters_assigned_by_the_caller_are_used(programs):
    """The Python step reads bound buffers: a new ``x`` or ``par`` array must still count."""
    dense, osqp_prog = programs
    U = _trajectory(40)
    a, b = PythonStep(dense), PythonStep(osqp_prog)
    par = dense.par0.copy()
    par[dense.params.slice("tau_max")] = 0.05              # a much tighter SEA torque limit
    a.par, b.par = par.copy(), par.copy()
    Ya, Yb = a.run(U), b.run(U)
    sl = dense.outputs.slice("tau_sea")
    assert np.nanmax(np.abs(Ya[:, sl])) <= 0.05 + 1e-9
    assert np.nanmax(np.abs(Ya[:, sl] - Yb[:, sl])) < 2e-5
    a.reset()                                 # state back to x0; the QP keeps its warm start
    keep = np.ones(dense.outputs.size, bool)
    keep[dense.outputs.slice("qp_iter")] = False
    assert np.allclose(a.run(U[:5])[:, keep], PythonStep(dense, par=par).run(U[:5])[:, keep], atol=1e-10, rtol=0)
