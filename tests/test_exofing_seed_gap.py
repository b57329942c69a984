"""Why the ExoFing model's peak motor torque (1.80 N·m) is not the seed's ≈ 1.2 N·m, and what its
extension power is made of (exo_opt.dynamics.exofing.peak_decomposition,
exo_opt.dynamics.exofing_geometry, exo_opt.dynamics.exofing_problem.extension_energy).

These tests assert the numbers that carry the explanation, each checked against a second code
path: the decomposition against the KKT multipliers and the virtual-work statics, the closed-form
toggle against the closure engine, the energy balance against the finger-spring energy of the
closed postures."""

from __future__ import annotations

import numpy as np
import pytest

from exo_opt.dynamics.constrained import ConstrainedDynamics
from exo_opt.dynamics.exofing import FingerJoints, Materials, apply_materials, peak_decomposition, simulate
from exo_opt.dynamics.exofing_geometry import TARGETS, ExoFingGeometry, evaluate, reconstruction_sensitivity
from exo_opt.dynamics.exofing_problem import extension_energy
from exo_opt.dynamics.motion import OpenCloseCycles
from exo_opt.errors import ClosureDidNotConverge
from exo_opt.model.closure import ClosureSolver
from exo_opt.model.statics import Statics
from exo_opt.model.system import System

from conftest import URDF

MOTORS = ["delta", "beta"]
DEG = np.pi / 180
SEED_MOTION = OpenCloseCycles(tuple(np.radians([54.0, 19.4])), tuple(np.radians([34.5, 3.4])), 1.2, cycles=1)


@pytest.fixture(scope="module")
def rigid_run():
    s = System.from_urdf(URDF / "exofing.urdf")
    apply_materials(s, Materials())
    dyn = ConstrainedDynamics(s, {}, FingerJoints().elements(), MOTORS)
    return dyn, simulate(dyn, SEED_MOTION, dt=2e-3)


@pytest.fixture(scope="module")
def sensitivity():
    s = System.from_urdf(URDF / "exofing.urdf")
    return s, reconstruction_sensitivity(s, SEED_MOTION, FingerJoints())


def test_peak_torque_is_the_finger_springs_through_the_linkage(rigid_run):
    """At the rigid attachment's motor-1 peak (end of flexion, δ → 34.5°): PIP spring +2.85,
    DIP spring −1.19, inertia +0.07 N·m, damping < 1 mN·m; the shares add up to the KKT motor
    torque, and the PIP share equals the virtual-work statics of the PIP spring alone."""
    dyn, run = rigid_run
    k = int(np.argmax(np.abs(run.motor[:, 0])))
    d = peak_decomposition(dyn, run, k, SEED_MOTION)
    for m in MOTORS:
        assert d["sum"][m] == pytest.approx(d["motor"][m], abs=1e-9)
    assert d["motor"]["delta"] == pytest.approx(1.73, abs=0.03)                 # N·m
    assert 2.7 < d["pip_spring"]["delta"] < 3.0
    assert -1.3 < d["dip_spring"]["delta"] < -1.1
    assert 0.04 < d["inertia"]["delta"] < 0.11
    assert abs(d["pip_damping"]["delta"]) + abs(d["dip_damping"]["delta"]) < 1e-3
    assert 0.02 < d["gravity_if_in_plane"]["delta"] < 0.06                     # not in the model
    assert np.degrees(d["configuration"]["delta"]) == pytest.approx(34.5, abs=0.2)
    # second path: statics (least-squares KKT) with the PIP spring as the only load
    s = dyn.system
    q = run.q[k]
    i = s.index("pip")
    st = Statics(s, ClosureSolver(s)).solve(q, {"pip": FingerJoints().stiffness * q[i]}, include_springs=False)
    assert st.actuator_torques[0] == pytest.approx(d["pip_spring"]["delta"], rel=1e-6)


def test_reconstructed_geometry_leaves_the_peak_torque_open(sensitivity):
    """The seed's kinematic statements (C at start and end ±2.5 mm, toggle 34 ± 0.5°) hold for
    the model and pin five combinations of the nine reconstructed values, but leave φ, h and γ
    free; the quasi-static peak changes by ≈ 2.1 N·m per mm of E-A2, and geometries that still
    meet every kinematic statement give 0.30 N·m to 7.7 N·m — one gives the seed's 1.2 N·m with
    changes of at most 0.2 mm and 0.7°."""
    _, r = sensitivity
    for k, t in r["targets"].items():
        assert abs(t["model"] - t["seed"]) <= t["tolerance"]
    assert r["nominal"]["peak_motor_torque"]["max"] == pytest.approx(1.715, abs=0.01)
    assert 1.5e3 < r["values"]["l_EA2"]["dpeak_dvalue"] < 3.0e3                # N·m/m
    assert r["pinned_combinations"] == 5
    for free in ("phi_EA2", "h_guide", "gamma_guide"):
        assert r["values"][free]["pinned_fraction"] > 0.99
    assert r["values"]["origin_x"]["pinned_fraction"] < 0.3
    lo, hi = r["extremes"]["lowest"], r["extremes"]["highest"]
    assert 0.5 < lo["peak_motor_torque"]["max"] < 1.0
    assert 4.0 < hi["peak_motor_torque"]["max"] < 12.0
    lo_range, hi_range = r["peak_range_within_tolerance"]
    assert 0.2 < lo_range < 0.5 and hi_range == pytest.approx(hi["peak_motor_torque"]["max"])
    assert all(p["within_tolerance"] for pts in r["paths"].values() for p in pts)
    for ext in (lo, hi):
        for k, (y, tol) in TARGETS.items():
            assert abs(ext["targets"][k] - y) <= tol * (1 + 1e-6)
    m = r["seed_match"]
    assert m["within_tolerance"] and m["peak_motor_torque"]["max"] == pytest.approx(1.2, abs=2e-3)
    dv = {k: abs(v - r["values"][k]["nominal"]) for k, v in m["values"].items()}
    assert max(dv[k] for k in ("l_EA2", "l_A2A1", "h_guide")) < 2e-4              # m
    assert max(dv[k] for k in ("phi_EA2", "psi_B0", "zeta_motor2", "gamma_guide")) < 0.7 * DEG


def test_closed_form_toggle_is_where_the_closure_engine_fails(sensitivity):
    """The seed-match geometry written into a model: the closure engine still closes 0.1° above
    the closed-form toggle δ* and fails 0.1° below it; re-applying the nominal values gives the
    nominal peak back exactly."""
    s, r = sensitivity
    geo = ExoFingGeometry(s)
    m = r["seed_match"]
    geo.apply(m["values"])
    d_star = geo.toggle_delta()
    assert d_star == pytest.approx(m["targets"]["toggle_delta"], abs=1e-9)
    solver = ClosureSolver(s)
    beta = np.radians(3.4)
    q = solver.solve_path(np.column_stack([np.linspace(np.radians(54), d_star + 0.1 * DEG, 30),
                                           np.linspace(np.radians(19.4), beta, 30)]))[0][-1]
    assert np.max(np.abs(s.loop_residual(q))) < 1e-9
    with pytest.raises(ClosureDidNotConverge):
        solver.solve([d_star - 0.1 * DEG, beta], q)
    ev = evaluate(geo, SEED_MOTION, FingerJoints(), values=m["values"])
    assert ev.peak["max"] == pytest.approx(m["peak_motor_torque"]["max"], abs=1e-9)
    back = evaluate(geo, SEED_MOTION, FingerJoints(), values={})
    assert back.peak["max"] == pytest.approx(r["nominal"]["peak_motor_torque"]["max"], abs=1e-12)


def test_extension_returns_the_spring_energy_and_the_motors_trade_power(rigid_run):
    """Energy balance of the extension stroke (rigid attachment, seed's motion): the motor work
    W_δ + W_β equals the change of mechanical energy plus the dissipation (within 1 % of |W_δ|);
    the net work ≈ the finger-spring energy returned, ½k Σ(θ_start² − θ_end²) of the closed
    postures (≈ 57 mJ); motor 1 drives (+0.40 J) while motor 2 brakes (−0.46 J), so Σ|P| peaks at
    ≈ 3.3 W while the positive work alone peaks at ≈ 1.6 W (the seed measured ≈ 1 W)."""
    dyn, run = rigid_run
    e = extension_energy(run, dyn.system, FingerJoints())
    assert len(e["strokes"]) == 1
    st = e["strokes"][0]
    W = st["motor_work"]
    assert abs(st["balance_residual"]) < 0.01 * abs(W["delta"])
    s = dyn.system
    fj = FingerJoints()
    closed = ClosureSolver(s)
    q0 = closed.solve(np.asarray(SEED_MOTION.start)).q
    q1 = closed.solve_path(np.column_stack([np.linspace(SEED_MOTION.start[0], SEED_MOTION.end[0], 30),
                                            np.linspace(SEED_MOTION.start[1], SEED_MOTION.end[1], 30)]), q0)[0][-1]
    idx = s.indices(list(fj.joints))
    returned = 0.5 * fj.stiffness * float(np.sum(q1[idx] ** 2) - np.sum(q0[idx] ** 2))    # J
    assert 0.050 < returned < 0.065
    assert st["finger_spring_energy_change"] == pytest.approx(-returned, rel=0.01)
    assert W["total"] == pytest.approx(-returned, rel=0.05)
    assert 0.3 < W["delta"] < 0.5 and -0.55 < W["beta"] < -0.35
    assert st["positive_work"]["beta"] < 0.05 * abs(W["beta"])
    assert 3.0 < e["peak_abs_power"]["total"] < 3.5
    assert 1.4 < e["peak_positive_power"]["total"] < 1.8


def test_periodic_cycles_copied_only_when_the_state_returns():
    """Two short open-close cycles of the strapped model, the second copied from the first
    (``periodic`` = 1) and integrated (a tolerance of 10⁻³⁰ that no state meets): the check
    reports the state back at its start after the rest (< 1 error scale), and both runs agree
    at the integrator's tolerance (rtol 10⁻³ here, to keep the test short): within 1.5 % of the
    peak sample by sample (the step history differs in the second cycle; 0.23 % at the problem
    file's rtol 10⁻⁴) and 0.1 % in the peak torque."""
    from exo_opt.data import bundled
    from exo_opt.dynamics.exofing import Straps, closed_start, strapped_guess

    rs = System.from_urdf(URDF / "exofing.urdf")
    s = System.from_urdf(bundled("dynamics_models/exofing_strapped.urdf"))
    apply_materials(s, Materials())
    dyn = ConstrainedDynamics(s, Straps().closures(s), FingerJoints().elements(), MOTORS)
    short = OpenCloseCycles(tuple(np.radians([54.0, 19.4])), tuple(np.radians([50.0, 16.0])), 1.2, blend=0.02,
                            dwell=0.05, cycles=2, lead_in=0.02)
    g = strapped_guess(rs, s, closed_start(rs, short))
    fast = dict(dt=5e-3, rtol=1e-3, atol=1e-6, interface=Straps().loops, q_guess=g)
    copied = simulate(dyn, short, periodic=1.0, **fast)
    full = simulate(dyn, short, periodic=1e-30, **fast)
    per = copied.stats["periodicity"]
    assert per["later_cycles"].startswith("copied") and per["max_state_change_over_tolerance"] < 1.0
    assert full.stats["periodicity"]["later_cycles"].startswith("integrated")
    assert np.array_equal(full.t, copied.t) and full.t[-1] > short.lead_in + 2 * (short.stroke + short.dwell) - 5e-3
    scale = np.max(np.abs(full.motor))
    assert np.max(np.abs(full.motor - copied.motor)) < 1.5e-2 * scale
    assert np.max(np.abs(full.motor - copied.motor)) > 0.0                 # the second cycle was integrated
    assert np.max(np.abs(full.motor[:, 0])) == pytest.approx(np.max(np.abs(copied.motor[:, 0])), rel=1e-3)


def test_flexion_stores_what_the_extension_returns(rigid_run):
    """The flexion stroke's balance is the mirror of the extension's: the finger springs store
    the energy the extension returns (same magnitude within 1 %), the net motor work is positive,
    and motor 2 drives while motor 1 brakes."""
    dyn, run = rigid_run
    fl = extension_energy(run, dyn.system, FingerJoints(), phase=1)["strokes"][0]
    ex = extension_energy(run, dyn.system, FingerJoints())["strokes"][0]
    assert fl["finger_spring_energy_change"] == pytest.approx(-ex["finger_spring_energy_change"], rel=0.01)
    assert fl["finger_spring_energy_change"] > 0.05
    assert fl["motor_work"]["total"] == pytest.approx(fl["finger_spring_energy_change"], rel=0.05)
    assert fl["motor_work"]["beta"] > 0.3 and fl["motor_work"]["delta"] < -0.3
    assert abs(fl["balance_residual"]) < 0.01 * abs(fl["motor_work"]["beta"])
