"""Rigid-body dynamics of loop models (exo_opt.dynamics.closed_chain) and the doctor on them.

The projected inverse dynamics τ_a = Tᵀ RNEA(q, T q̇_a, T q̈_a + Ṫ q̇_a) is checked against
Pinocchio's constrained forward dynamics (``pin.constraintDynamics``: the KKT system of the
tree with its loop forces), a different algorithm; the test recordings of the finger
exoskeleton testbed (urdf/index_finger_exo_testbed.urdf, two loops) are integrated with that
constrained dynamics, and the doctor and the identification fit them with the projected one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from exo_opt import effects as fx
from exo_opt.diagnosis.rigid_body_problem import load
from exo_opt.diagnosis.rigid_body_sim import Excitation, problem_table, simulate_recording
from exo_opt.dynamics.closed_chain import ClosedChainModel, rigid_body_model
from exo_opt.dynamics.constrained import loop_constraints
from exo_opt.dynamics.rigid_body import RigidBodyModel
from exo_opt.errors import ModelError, UnknownName

from conftest import URDF

TESTBED = URDF / "index_finger_exo_testbed.urdf"
JOINTS = ["exo_mcp", "exo_pip"]
# the testbed's inertias are 1e-5..1e-4 kg·m²: gains, effects and noise scaled to them
EXCITATION = Excitation(amplitude=0.3, centre=(0.15, 0.35), f_min=0.3, f_max=2.0, kp=0.05, kd=1e-3)
NOISE = dict(torque_noise=2e-4, position_noise=2e-5, velocity_noise=1e-3, duration=8.0)


@pytest.fixture(scope="module")
def model():
    return ClosedChainModel(TESTBED)


def test_projected_inverse_dynamics_matches_pinocchio_constraint_dynamics(model):
    q, v, a = model.random_states(8, seed=2)
    tau = model.inverse_dynamics(q, v, a)
    m, d = model.model, model.model.createData()
    cms, cds = loop_constraints(m, model.system)
    pin.initConstraintDynamics(m, d, cms, cds)
    prox = pin.ProximalSettings(1e-12, 1e-10, 20)
    ia = model.system.indices(JOINTS)
    for k in range(len(q)):
        qt, vt, at, _ = model.tree_state(q[k], v[k], a[k])
        tt = np.zeros(m.nv)
        tt[ia] = tau[k]
        acc = pin.constraintDynamics(m, d, qt, vt, tt, cms, cds, prox)
        assert np.allclose(acc[ia], a[k], rtol=1e-6, atol=1e-6)
        assert np.allclose(acc, at, atol=1e-6)  # the whole tree moves as the closure says
    assert np.ptp(tau) > 1e-4  # not a trivial (zero-torque) check


def test_regressor_forward_dynamics_and_model_choice(model):
    q, v, a = model.random_states(5, seed=3)
    Y = model.regressor(q, v, a)
    assert np.allclose(np.einsum("nkp,p->nk", Y, model.standard_parameters()), model.inverse_dynamics(q, v, a),
                       atol=1e-12)
    for k in range(5):
        tau = model.inverse_dynamics(q[k], v[k], a[k])[0]
        assert np.allclose(model.forward_dynamics(q[k], v[k], tau), a[k], atol=1e-8)
    assert isinstance(rigid_body_model(TESTBED, JOINTS), ClosedChainModel)
    assert isinstance(rigid_body_model(URDF / "arm_3dof.urdf", ["elbow"]), RigidBodyModel)
    with pytest.raises(UnknownName):
        ClosedChainModel(TESTBED, ["exo_mcp", "nope"])
    with pytest.raises(ModelError, match="independent coordinates"):
        ClosedChainModel(TESTBED, ["exo_mcp"])


def _diagnose(rec):
    pr = load(Path("simulated.toml"), problem_table(str(TESTBED), JOINTS))
    return pr.diagnose(rec, pr.model([]), seed=0)


@pytest.fixture(scope="module")
def viscous_diagnosis():
    rec = simulate_recording(str(TESTBED), JOINTS, {"exo_mcp": [fx.create("viscous_friction", coefficient=2e-3)]},
                             excitation=EXCITATION, seed=1, **NOISE)
    return _diagnose(rec)


def test_doctor_on_the_loop_model_clean(model):
    d = _diagnose(simulate_recording(str(TESTBED), JOINTS, {}, excitation=EXCITATION, seed=1, **NOISE))
    assert d.effects() == [] and d.verdict == "explained"


def test_doctor_on_the_loop_model_names_hidden_friction(viscous_diagnosis):
    d = viscous_diagnosis
    named = [(e["joint"], e["name"]) for e in d.effects()]
    assert named == [("exo_mcp", "viscous_friction")]
    est = d.effects()[0]["parameters"]["coefficient"]
    assert abs(est - 2e-3) < 0.05 * 2e-3
    rms = d.to_json()
    assert rms["rms_after"]["exo_mcp"] < 0.2 * rms["rms_before"]["exo_mcp"]


def test_identification_on_the_loop_model(viscous_diagnosis, model):
    from exo_opt.dynamics.identification import FrictionModel, identify, make_setup

    crec = viscous_diagnosis.recording  # conditioned: filtered, differentiated, trimmed
    cols = lambda f: np.column_stack([crec[f(j)] for j in JOINTS])  # noqa: E731
    from exo_opt.diagnosis.rigid_body import acceleration_column, velocity_column

    q, v, a = cols(lambda j: f"q_{j}"), cols(velocity_column), cols(acceleration_column)
    tau = cols(lambda j: f"tau_{j}")
    half = len(q) // 2
    setup = make_setup(model, FrictionModel(terms=("viscous",)), structural_samples=60)
    ident = identify(setup, (q[:half], v[:half], a[:half], tau[:half]), (q[half:], v[half:], a[half:], tau[half:]))
    val = ident.rms["validation"]
    assert np.all(val["ours"] < 1.5 * 2e-4)        # out of sample at the noise (0.2 mN·m)
    assert val["nominal"][0] > 5 * val["ours"][0]  # the URDF alone misses the friction
    visc = ident.x[setup.names.index("exo_mcp.viscous")]
    assert abs(visc - 2e-3) < 0.05 * 2e-3
    assert np.min(ident.min_eigenvalues()) > 0
