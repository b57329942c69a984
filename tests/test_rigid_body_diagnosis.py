"""The model doctor on a rigid-body plant (exo_opt.diagnosis.rigid_body*).

Recordings are made by the forward simulator (Pinocchio ABA integration, RK4, PD control,
exact friction sign, rotor inertia as armature) — a code path independent of the fit
(inverse dynamics, RNEA, on filtered and differentiated measurements, effects' smooth parts
through the calibration engine). Seeds fixed; the large clean / hidden-effect counts are a
study (examples/rigid_body_study.py), not part of this file.
"""

from __future__ import annotations

import csv
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from exo_opt import effects as fx
from exo_opt.diagnosis.rigid_body_problem import load, merge_recordings
from exo_opt.diagnosis.rigid_body_sim import problem_table, simulate_recording
from exo_opt.errors import DataError, UnknownName

from conftest import PROBLEMS, URDF

ARM = str(URDF / "arm_3dof.urdf")
JOINTS = ["shoulder_pitch", "elbow"]  # shoulder_yaw locked at 0


def _diagnose(hidden, seed, joints=JOINTS, velocity=True, **kw):
    rec = simulate_recording(ARM, joints, hidden, seed=seed, velocity_noise=1e-3 if velocity else None, **kw)
    pr = load(Path("simulated.toml"), problem_table(ARM, joints, velocity=velocity))
    return pr.diagnose(rec, pr.model([]), seed=0)


def _named(d):
    out = {j: set() for j in d.problem.joints}
    for e in d.effects():
        out[e["joint"]].add(e["name"])
    return out


def _check_estimates(d, hidden, widen=1.0):
    """Every hidden effect's true value inside its reported 95 % interval (``widen`` × its
    half-width; the measured coverage over many recordings is the study's number)."""
    for e in d.effects():
        truth = next(h for h in hidden.get(e["joint"], []) if h.name == e["effect"])
        for k, (lo, hi) in e["interval_95"].items():
            mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * widen
            assert mid - half <= truth.values[k] <= mid + half, (e["joint"], e["name"], k, truth.values[k], lo, hi)
            assert abs(mid - truth.values[k]) < 0.1 * abs(truth.values[k])  # and within 10 % of it


def test_joint_effects_exact_and_smooth_parts():
    """Each joint-torque effect: numpy exact part, CasADi smooth part, two-sided values."""
    qd = np.array([-0.5, -1e-3, 0.0, 2e-3, 0.7])
    qdd = np.array([3.0, -1.0, 0.0, 2.0, -4.0])
    th = ca.SX.sym("th")
    cases = {"viscous_friction": (0.3, 0.3 * qd), "torque_offset": (-0.2, np.full(5, -0.2)),
             "actuator_inertia": (0.01, 0.01 * qdd), "joint_coulomb_friction": (0.4, 0.4 * np.sign(qd))}
    for name, (val, expected) in cases.items():
        e = fx.create(name, **{fx.effect_class(name).parameters[0].name: val})
        assert e.stage == "joint_torque"
        np.testing.assert_allclose(e.joint_torque(qd, qdd), expected, atol=1e-15)
        kw = {"velocity_scale": 1e-4} if name == "joint_coulomb_friction" else {}
        f = ca.Function("f", [th], [e.joint_torque(ca.DM(qd), ca.DM(qdd), [th], smooth=True, **kw)])
        got = np.array(f(val)).ravel()
        np.testing.assert_allclose(got, expected, atol=1e-6 * max(1.0, abs(val)) if name != "joint_coulomb_friction"
                                   else 1e-3)
        assert not np.allclose(np.array(f(2 * val)).ravel(), expected)
    # the SEA's coulomb_friction keeps its name and stage; the joint form reports the same word
    assert fx.effect_class("coulomb_friction").stage == "friction"
    assert fx.effect_class("joint_coulomb_friction").word == "coulomb_friction"


HIDDEN_SINGLE = {"shoulder_pitch": [fx.create("joint_coulomb_friction", torque=0.08)],
                 "elbow": [fx.create("viscous_friction", coefficient=0.05)]}
HIDDEN_SINGLE_2 = {"shoulder_pitch": [fx.create("torque_offset", torque=0.06)],
                   "elbow": [fx.create("actuator_inertia", inertia=0.02)]}
HIDDEN_PAIRS = {"shoulder_pitch": [fx.create("viscous_friction", coefficient=0.05),
                                   fx.create("joint_coulomb_friction", torque=0.08)],
                "elbow": [fx.create("torque_offset", torque=-0.06), fx.create("actuator_inertia", inertia=0.02)]}


# offset-inertia: the shoulder offset comes out 2.3 % (2.4 sandwich s.e.) above the truth on
# this seed; torque-offset intervals are too narrow on this plant (24 recordings: RMS of
# (estimate − truth)/s.e. 1.59, examples/rigid_body_study.py spread 24), so the check allows 1.5 × them
@pytest.mark.parametrize("hidden,seed,widen", [(HIDDEN_SINGLE, 1, 1.0), (HIDDEN_SINGLE_2, 2, 1.5),
                                               (HIDDEN_PAIRS, 3, 2.0)], ids=["friction", "offset-inertia", "pairs"])
def test_hidden_joint_effects_are_named_with_their_joint(hidden, seed, widen):
    d = _diagnose(hidden, seed)
    named = _named(d)
    j = d.to_json()
    for jn in JOINTS:
        assert named[jn] == {fx.effect_class(e.name).word for e in hidden.get(jn, [])}, (jn, named[jn])
        # what the filtered, differentiated accelerations leave: up to ~1.5 σ on the shoulder
        assert j["rms_after"][jn] < 1.6 * j["noise_floor"][jn]
        if hidden.get(jn):
            assert j["rms_after"][jn] < 0.5 * j["rms_before"][jn]
    _check_estimates(d, hidden, widen)
    for e in d.effects():
        assert e["joint"] in JOINTS and e["standard_errors"]


def test_hidden_delay_is_named():
    hidden = {"elbow": [fx.create("time_delay", delay=0.008)]}
    d = _diagnose(hidden, 4)
    named = _named(d)
    assert named == {"shoulder_pitch": set(), "elbow": {"time_delay"}}
    _check_estimates(d, hidden)


@pytest.mark.parametrize("seed,velocity", [(10, True), (11, False)], ids=["velocity-recorded", "differentiated"])
def test_clean_recordings_name_nothing(seed, velocity):
    d = _diagnose({}, seed, velocity=velocity)
    j = d.to_json()
    assert j["effects"] == [] and j["verdict"] != "ambiguous"
    assert all("effect" in u for u in j["untested"])  # no joint untested; at most an effect
    for jn in JOINTS:
        assert j["rms_after"][jn] == pytest.approx(j["rms_before"][jn])
        assert 0.7 < j["noise_floor"][jn] / 0.02 < 1.3  # the simulated torque noise, 20 mN·m


def test_bad_inputs(tmp_path):
    table = problem_table(ARM, ["shoulder_pitch", "wrist"])
    with pytest.raises(UnknownName, match="unknown joint 'wrist'; valid: shoulder_yaw, shoulder_pitch, elbow"):
        load(Path("x.toml"), table)
    # positions in degrees
    rec = simulate_recording(ARM, JOINTS, {}, duration=4.0, seed=5)
    rec.columns["q_elbow"] = np.degrees(rec.columns["q_elbow"])
    pr = load(Path("x.toml"), problem_table(ARM, JOINTS))
    with pytest.raises(DataError, match="'q_elbow' of elbow .* looks like degrees"):
        pr.diagnose(rec, pr.model([]))
    # files merged on exact time stamps
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    for p, dt in ((a, 0.01), (b, 0.0101)):
        with open(p, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t", "x" if p == a else "y"])
            for k in range(20):
                w.writerow([k * dt, k])
    with pytest.raises(DataError, match="time stamps differ from .*a.csv .*row 3: t = 0.0101 s vs 0.01 s"):
        merge_recordings([a, b], "t")
    with pytest.raises(DataError, match="column 'x' is also in"):
        merge_recordings([a, a], "t")


def test_too_short_and_no_motion_are_untested():
    rec = simulate_recording(ARM, JOINTS, {}, duration=0.8, seed=6)
    pr = load(Path("x.toml"), problem_table(ARM, JOINTS))
    d = pr.diagnose(rec, pr.model([]))
    j = d.to_json()
    assert j["effects"] == [] and {u["joint"] for u in j["untested"]} == set(JOINTS)
    assert all("too short" in u["reason"] for u in j["untested"])
    from exo_opt.diagnosis.rigid_body_sim import Excitation

    rec = simulate_recording(ARM, JOINTS, {}, duration=6.0, seed=7, excitation=Excitation(amplitude=0.8))
    rec.columns["q_elbow"] = np.zeros(len(rec))  # the elbow never moves in this recording
    rec.columns["qd_elbow"] = np.zeros(len(rec))
    d = pr.diagnose(rec, pr.model([]))
    u = {x["joint"]: x["reason"] for x in d.to_json()["untested"] if "effect" not in x}
    assert list(u) == ["elbow"] and u["elbow"].startswith("no motion: the joint moves over 0 rad")


def test_cli_merges_files_and_fails_in_one_line(tmp_path, capsys):
    from exo_opt.cli import main
    from exo_opt.signals.recording import Recording, write_csv

    rec = simulate_recording(ARM, JOINTS, {"elbow": [fx.create("viscous_friction", coefficient=0.05)]},
                             duration=8.0, seed=8)
    cols = rec.columns
    pos = {k: v for k, v in cols.items() if k == "t" or k.startswith("q")}
    eff = {k: v for k, v in cols.items() if k == "t" or k.startswith("tau")}
    eff["tau_elbow"] = eff["tau_elbow"] / 2.0  # recorded in half units; the problem's scale restores it
    write_csv(tmp_path / "pos.csv", Recording(pos, "pos"))
    write_csv(tmp_path / "eff.csv", Recording(eff, "eff"))
    prob = tmp_path / "arm.toml"
    prob.write_text(
        f'kind = "diagnosis"\nplant = "rigid_body"\nmodel = "{ARM}"\njoints = ["shoulder_pitch", "elbow"]\n'
        '[columns]\ntime = "t"\nposition = { shoulder_pitch = "q_shoulder_pitch", elbow = "q_elbow" }\n'
        'velocity = { shoulder_pitch = "qd_shoulder_pitch", elbow = "qd_elbow" }\n'
        'torque = { shoulder_pitch = "tau_shoulder_pitch", elbow = "tau_elbow" }\nscale = { tau_elbow = 2.0 }\n')
    out = tmp_path / "out"
    assert main(["diagnose", str(prob), "--data", str(tmp_path / "pos.csv"), "--data", str(tmp_path / "eff.csv"),
                 "--out", str(out), "--no-progress"]) == 0
    import json

    res = json.loads((out / "diagnosis.json").read_text())
    assert [(e["name"], e["joint"]) for e in res["effects"]] == [("viscous_friction", "elbow")]
    assert set(res["rms_before"]) == set(JOINTS) and res["verdict"] in ("explained", "unexplained")
    assert (out / "figures" / "residual_vs_velocity_elbow.png").is_file()
    assert (out / "figures" / "signature_viscous_friction_elbow.png").is_file()
    capsys.readouterr()
    bad = dict(eff, t=eff["t"] + 1e-6)
    write_csv(tmp_path / "eff2.csv", Recording(bad, "eff2"))
    rc = main(["diagnose", str(prob), "--data", str(tmp_path / "pos.csv"), "--data", str(tmp_path / "eff2.csv"),
               "--out", str(tmp_path / "out2"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert rc != 0 and len(err.splitlines()) == 1 and "time stamps differ" in err and "Traceback" not in err


def test_problem_files_load():
    from exo_opt.problems import load_problem

    pr = load_problem(PROBLEMS / "tiago_arm_diagnosis.toml")
    assert pr.model_path is None and pr.model_beside_data == "tiago_48_schunk.urdf"
    assert pr.columns["scale"]["- arm_3_joint_effort"] == pytest.approx(100 * -0.087)
    pr = load_problem(PROBLEMS / "arm_3dof_diagnosis.toml")
    assert pr.joints == ["shoulder_yaw", "shoulder_pitch", "elbow"]
