"""ExoFing multibody dynamics (exo_opt.dynamics.constrained / exofing / exofing_problem).

The closed-chain dynamics are checked against independent paths: Pinocchio's own constraint
dynamics (pin.constraintDynamics), the power balance without damping, the quasi-static
statics (exo_opt.model.statics, virtual work) at slow motion, and the force balance of the
finger at rest for the straps."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from exo_opt.data import bundled
from exo_opt.dynamics.constrained import ConstrainedDynamics, JointSpringDamper, pinocchio_accelerations
from exo_opt.dynamics.exofing import (FingerJoints, Materials, Straps, apply_materials, closed_start, quasi_static,
                                      simulate, strapped_guess)
from exo_opt.dynamics.motion import OpenCloseCycles
from exo_opt.model.system import System

from conftest import URDF

MOTORS = ["delta", "beta"]
SEED_MOTION = OpenCloseCycles(tuple(np.radians([54.0, 19.4])), tuple(np.radians([34.5, 3.4])), 1.2, cycles=1)


@pytest.fixture(scope="module")
def rigid():
    s = System.from_urdf(URDF / "exofing.urdf")
    apply_materials(s, Materials())
    return s


@pytest.fixture(scope="module")
def strapped():
    s = System.from_urdf(bundled("dynamics_models/exofing_strapped.urdf"))
    apply_materials(s, Materials())
    return s


def _strap_dyn(strapped, damping=1.0):
    return ConstrainedDynamics(strapped, Straps().closures(strapped), FingerJoints().elements(damping), MOTORS)


def test_masses_from_geometry(rigid):
    """PLA bars: m = ρ L w t; D0-D is 32 mm × 6 mm × 4 mm at 1240 kg/m³ = 0.952 g."""
    m = apply_materials(rigid, Materials())
    assert m["crank_d0d"]["mass_kg"] == pytest.approx(1240 * 0.032 * 0.006 * 0.004, rel=1e-12)
    assert 0.005 < m["pla_total_kg"] < 0.05          # the seed's whole PLA structure weighs 50 g
    # proximal phalanx: cylinder 43 mm × Ø18 mm of 1100 kg/m³ plus the rocker bar E-A2 (38 mm)
    cyl = 1100 * np.pi * 0.018 ** 2 / 4 * 0.043
    assert m["proximal"]["mass_kg"] == pytest.approx(cyl + 1240 * 0.038016 * 0.006 * 0.004, rel=1e-4)


def test_kkt_dynamics_agree_with_pinocchio_constraint_dynamics(strapped):
    """Same model, same state, same torques: the project's KKT accelerations and
    pin.constraintDynamics (rigid loops e_loop, b_loop as 3D point constraints) agree."""
    dyn = _strap_dyn(strapped)
    rs = System.from_urdf(URDF / "exofing.urdf")
    q = strapped_guess(rs, strapped, closed_start(rs, SEED_MOTION))
    rng = np.random.default_rng(3)
    for _ in range(3):
        v = rng.normal(scale=0.5, size=strapped.nq)
        st = dyn.evaluate(q, v, (q[dyn.i_pre], v[dyn.i_pre], rng.normal(size=2)))
        tau = np.zeros(strapped.nq)
        tau[dyn.i_pre] = st.motor
        a_pin = pinocchio_accelerations(dyn, q, v, tau)
        scale = np.max(np.abs(st.a))
        assert np.max(np.abs(a_pin - st.a)) < 1e-5 * scale
        # a wrong motor torque is seen by Pinocchio
        tau[dyn.i_pre] += 0.05
        assert np.max(np.abs(pinocchio_accelerations(dyn, q, v, tau) - st.a)) > 1e-3 * scale


def test_motor_work_equals_energy_change_without_damping(rigid):
    """Power balance without damping on the rigid-attachment model driven through the seed's
    flexion: the motor work ∫(τ_δ δ̇ + τ_β β̇) dt (τ the KKT multipliers) equals the change of
    E = ½vᵀMv + ½kθ² (CRBA and the springs), and the loops stay closed."""
    k = FingerJoints().stiffness
    dyn = ConstrainedDynamics(rigid, {}, [JointSpringDamper("pip", k), JointSpringDamper("dip", k)], MOTORS)
    run = simulate(dyn, SEED_MOTION, dt=5e-4, duration=0.2, interface=("e_loop", "c_prism"))
    P = run.power.sum(axis=1)
    work = np.concatenate([[0.0], np.cumsum(0.5 * (P[1:] + P[:-1]) * np.diff(run.t))])
    dE = run.energy - run.energy[0]
    scale = np.trapezoid(np.abs(P), run.t)
    assert scale > 1e-3                                   # J: the motors do work
    assert np.max(np.abs(work - dE)) < 2e-3 * scale
    assert np.max(np.abs(dE)) > 0.1 * scale               # the energy does change
    assert np.max(run.residual) < 1e-9                    # [m]


def test_slow_motion_matches_quasi_static_statics(rigid):
    """At 0.01 rad/s the rigid-attachment motor torques equal the virtual-work statics
    (exo_opt.model.statics) on the same closed configurations; at the seed's 1.2 rad/s they
    do not (inertia and damping)."""
    fj = FingerJoints()
    slow = OpenCloseCycles(SEED_MOTION.start, SEED_MOTION.end, 0.01, blend=0.5, dwell=0.0, cycles=1, lead_in=0.0)
    dyn = ConstrainedDynamics(rigid, {}, fj.elements(), MOTORS)
    t = np.linspace(0.0, slow.stroke, 7)
    run = simulate(dyn, slow, dt=slow.stroke / 6, duration=slow.stroke, interface=("e_loop", "c_prism"))
    qs = quasi_static(rigid, slow, fj, run.t)
    assert len(run.t) == len(t)
    assert np.max(np.abs(run.motor - qs.motor)) < 2e-4
    fast = simulate(dyn, SEED_MOTION, dt=0.02, duration=0.2)
    qf = quasi_static(rigid, SEED_MOTION, fj, fast.t)
    assert np.max(np.abs(fast.motor - qf.motor)) > 2e-3
    assert np.max(np.abs(run.deflection["e_loop"])) < 1e-9      # rigid attachment: no deflection


def test_strap_deflection_is_force_over_k_and_balances_the_finger(strapped):
    """At rest at the start of the motion (static equilibrium of the strapped model): the
    straps' generalized forces on MCP, PIP and DIP balance the finger springs (kθ), and each
    strap's stretch measured from the world positions of its two frames is |f|/K."""
    dyn = _strap_dyn(strapped)
    rs = System.from_urdf(URDF / "exofing.urdf")
    q = dyn.static_equilibrium(strapped_guess(rs, strapped, closed_start(rs, SEED_MOTION)),
                               np.asarray(SEED_MOTION.start))
    st = dyn.evaluate(q, np.zeros(strapped.nq), SEED_MOTION(0.0))
    K = Straps().stiffness
    data = strapped.model.createData()
    pin.framesForwardKinematics(strapped.model, data, q)
    for lp in strapped.loops:
        if lp.name not in st.compliant_force:
            continue
        gap = np.linalg.norm(data.oMf[lp.frame2].translation - data.oMf[lp.frame1].translation)
        f = st.compliant_force[lp.name]
        ft = np.linalg.norm([f[j] for j, row in enumerate(lp.rows) if row.startswith("t")])
        assert gap == pytest.approx(ft / K, rel=1e-6, abs=1e-12)
        assert 1e-7 < gap < 1e-3                                # µm-scale with 1000 N/mm
    # finger equilibrium: the straps' generalized forces −J_lᵀ f on MCP, PIP, DIP = (0, kθ_pip, kθ_dip)
    _, J = strapped.loop_residual_and_jacobian(q)
    f = np.concatenate([st.compliant_force[lp.name] for lp in strapped.loops if lp.name in st.compliant_force])
    Q_strap = -J[dyn.rows_comp].T @ f
    i_f = strapped.indices(["mcp", "pip", "dip"])
    k = FingerJoints().stiffness
    spring = np.array([0.0, k * q[i_f[1]], k * q[i_f[2]]])
    assert np.max(np.abs(Q_strap[i_f] - spring)) < 1e-5 * np.max(np.abs(spring))
    assert np.max(np.abs(spring)) > 0.1                          # the springs are loaded (N·m)


def test_rigid_attachment_has_no_strap_deflection_and_different_torques(rigid, strapped):
    """The first 0.1 s of the seed's motion with straps and with the rigid attachment: the
    rigid model's finger–device loops stay closed, the straps stretch by µm, and the motor
    torques differ (the straps change the finger posture)."""
    from exo_opt.dynamics.exofing_problem import RIGID_INTERFACE

    dyn_r = ConstrainedDynamics(rigid, {}, FingerJoints().elements(), MOTORS)
    r = simulate(dyn_r, SEED_MOTION, dt=0.01, duration=0.1, interface=RIGID_INTERFACE)
    q_guess = strapped_guess(rigid, strapped, closed_start(rigid, SEED_MOTION))
    s = simulate(_strap_dyn(strapped), SEED_MOTION, dt=0.01, duration=0.1, interface=Straps().loops, q_guess=q_guess)
    assert max(np.max(np.abs(d)) for d in r.deflection.values()) < 1e-9
    stretch = max(np.max(np.abs(d[:, 0])) for d in s.deflection.values())
    assert 1e-6 < stretch < 1e-3                                        # m
    assert np.max(np.abs(s.motor - r.motor)) > 5e-3                     # N·m
    assert np.max(np.abs(s.motor - r.motor)) < 0.3


def test_seed_power_reproduced_peak_torque_missed(rigid):
    """Seed comparison on one flexion of the rigid-attachment model (the strapped run of the
    problem file gives 3.30 W and 1.80 N·m; docs/dynamics.md). The total flexion power
    |P₁| + |P₂| is compared with the seed's 3.5 W (±20 %: the seed's value passes, 2 W or 5 W
    would not). The peak torque does NOT reproduce the seed's ≈ 1.2 N·m: the model gives
    1.73 N·m (rigid) — quasi-static 1.66 N·m — because the geometry values the seed does not
    print were reconstructed from its kinematics, not its torques, and the peak sits 0.5° from
    the reconstructed four-bar-1 toggle; this pins what the model gives (the explanation with
    numbers — shares of the peak, its sensitivity to the reconstructed geometry, a geometry
    within the seed's kinematic readings that gives 1.2 N·m — is tests/test_exofing_seed_gap.py)."""
    from exo_opt.dynamics.exofing_problem import peaks

    dyn = ConstrainedDynamics(rigid, {}, FingerJoints().elements(), MOTORS)
    end = SEED_MOTION.lead_in + SEED_MOTION.stroke + 0.5 * SEED_MOTION.dwell
    run = simulate(dyn, SEED_MOTION, dt=2e-3, duration=end)
    p = peaks(run)
    total = p["peak_motor_power"]["flexion"]["total"]
    assert 0.8 * 3.5 <= total <= 1.2 * 3.5                              # W, seed 3.5 W
    assert total == pytest.approx(3.22, abs=0.05)
    tau = max(p["peak_motor_torque"].values())
    assert tau == pytest.approx(1.73, abs=0.03)                         # N·m (seed ≈ 1.2: missed)


def test_problem_file_reads_the_seed_values_and_refuses_bad_input(tmp_path):
    from exo_opt.errors import ExoOptError
    from exo_opt.problems import load_problem

    from conftest import PROBLEMS

    p = load_problem(PROBLEMS / "exofing_dynamics.toml", command="closed-loop")
    assert p.straps.stiffness == pytest.approx(1e6) and p.straps.damping == pytest.approx(1e3)
    assert p.finger.stiffness == pytest.approx(50e-3 * 180 / np.pi)
    assert p.motion.speed == 1.2 and p.motion.cycles == 3
    assert np.degrees(p.motion.start[0]) == pytest.approx(54.0) and np.degrees(p.motion.end[0]) == pytest.approx(34.5)
    text = (PROBLEMS / "exofing_dynamics.toml").read_text().replace('"../', f'"{PROBLEMS.resolve().parent}/')
    for bad, msg in (('stiffness = "1000N/mm"', "stifness"), ('stiffness = "1000N/mm"', "1000deg"),
                     ('method = "BDF"', "Euler")):
        f = tmp_path / "bad.toml"
        new = bad.replace("stiffness", "stifness") if msg == "stifness" else bad.replace(bad.split('"')[1], msg)
        f.write_text(text.replace(bad, new))
        with pytest.raises(ExoOptError, match=msg):
            load_problem(f, command="closed-loop")
