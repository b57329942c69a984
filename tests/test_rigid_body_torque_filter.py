"""Coulomb friction on the loop model: parallel filtering of the torque channel
(``[settings] filter_torque``, :meth:`RigidBodyProblem.condition`), stiction in the forward
simulator and static friction in the rigid-body plant.

The filter's white-noise variance ratio g² = Σ h_k² is checked against the ideal low-pass
2 f_c / f_s and against the variance of filtered random noise; the effective sample count at
the filter's spacing against N g²; the doctor's noise floor against the torque noise the
simulator added (known by construction, not estimated); the simulator's stiction against
the friction bound; and a Coulomb friction hidden on the finger exoskeleton with loops —
integrated with Pinocchio's constrained forward dynamics, fitted with the projected inverse
dynamics — is named alone.
"""

from __future__ import annotations

import numpy as np
import pytest

from exo_opt import effects as fx
from exo_opt.diagnosis.rigid_body_problem import load
from exo_opt.diagnosis.rigid_body_sim import Excitation, problem_table, simulate_recording
from exo_opt.errors import ProblemError
from exo_opt.signals import residuals as rs
from exo_opt.signals.conditioning import lowpass, lowpass_noise_gain

from conftest import URDF

TESTBED = URDF / "index_finger_exo_testbed.urdf"
JOINTS = ["exo_mcp", "exo_pip"]
EXCITATION = Excitation(amplitude=0.3, centre=(0.15, 0.35), f_min=0.3, f_max=2.0, kp=0.05, kd=1e-3)
NOISE = dict(torque_noise=2e-4, position_noise=2e-5, velocity_noise=1e-3, duration=8.0)


@pytest.mark.parametrize("fc", [5.0, 20.0])
def test_noise_gain_of_the_zero_phase_lowpass(fc):
    fs = 200.0
    g2 = lowpass_noise_gain(fs, fc)
    assert 0.8 * 2 * fc / fs < g2 < 1.0 * 2 * fc / fs  # |H|⁴ of the Butterworth sits inside the ideal band
    x = np.random.default_rng(3).standard_normal(40_000)
    y = lowpass(x, fs, fc)
    assert abs(np.var(y) / np.var(x) / g2 - 1) < 0.05
    # filtered white noise counted at the filter's spacing: N g² independent samples (the
    # lag-1 AR(1) formula would give a small fraction of it)
    n_eff = rs.effective_samples(y, 1 / g2)
    assert 0.75 * y.size * g2 < n_eff < 1.25 * y.size * g2
    assert rs.effective_samples(y) < 0.4 * y.size * g2
    assert abs(rs.effective_samples(x, 1.0) / x.size - 1) < 0.05  # white noise: unchanged


def _problem(**settings):
    from pathlib import Path

    return load(Path("simulated.toml"), problem_table(str(TESTBED), JOINTS, **settings))


def test_filter_torque_setting_is_checked():
    assert _problem().settings.filter_torque is False
    assert _problem(filter_torque=True).settings.filter_torque is True
    with pytest.raises(ProblemError, match="filter_torque"):
        _problem(filter_torque=1)


def test_noise_floor_is_that_of_the_filtered_residual():
    pr = _problem(filter_torque=True)
    rec = simulate_recording(str(TESTBED), JOINTS, {}, excitation=EXCITATION, seed=5, **NOISE)
    crec, info = pr.condition(rec, pr.model([]))
    g = np.sqrt(info["noise_gain_squared"])
    assert 0.02 < g ** 2 < 0.5 and info["residual_spacing"] == pytest.approx(1 / g ** 2)
    for j in JOINTS:
        n = info["torque_noise"][j]
        assert 0.85 * NOISE["torque_noise"] < n["raw"] < 1.15 * NOISE["torque_noise"]
        assert 0.85 * g * NOISE["torque_noise"] < n["filtered"] < 1.15 * g * NOISE["torque_noise"]
        plant = pr.plant(j, pr.model([]), info["rest_velocity"], info)
        assert plant.channel_noise == {f"tau_{j}": n["filtered"]}
        assert plant.residual_spacing == pytest.approx(1 / g ** 2)
    raw = _problem()
    _, info_raw = raw.condition(rec, raw.model([]))
    assert info_raw["residual_spacing"] == 1.0
    assert raw.plant(JOINTS[0], raw.model([]), info_raw["rest_velocity"], info_raw).channel_noise is None


def test_simulator_sticks_at_reversals_within_the_friction_bound():
    """Time-stepping Coulomb friction: at reversals the joint holds exactly still (no chatter)
    while the PD torque swings by up to 2 F_c; an explicit sign(q̇) chattered at ~0.02 rad/s."""
    fc = 1e-3
    quiet = dict(NOISE, torque_noise=0.0, position_noise=0.0, velocity_noise=0.0)
    rec = simulate_recording(str(TESTBED), JOINTS, {"exo_mcp": [fx.create("joint_coulomb_friction", torque=fc)]},
                             excitation=EXCITATION, seed=2, **quiet)
    v = rec["qd_exo_mcp"]
    still = np.abs(v) < 1e-5  # a hundredth of the velocity noise the studies record with
    assert 0.05 < still.mean() < 0.5  # stuck phases at the reversals
    # between them the joint slides: the 1e-5..2e-3 rad/s creep of a chattering sign is rare
    assert np.mean((np.abs(v) >= 1e-5) & (np.abs(v) < 2e-3)) < 0.05
    # the joint without friction is never held
    assert np.mean(np.abs(rec["qd_exo_pip"]) < 1e-5) < 0.01


def test_hidden_coulomb_friction_on_the_loop_model_is_named_alone():
    hidden = 1e-3
    rec = simulate_recording(str(TESTBED), JOINTS, {"exo_mcp": [fx.create("joint_coulomb_friction", torque=hidden)]},
                             excitation=EXCITATION, seed=2, **NOISE)
    pr = _problem()
    d = pr.diagnose(rec, pr.model([]), seed=0)
    named = [(e["joint"], e["name"]) for e in d.effects()]
    assert named == [("exo_mcp", "coulomb_friction")], named
    e = d.effects()[0]
    est = e["parameters"]["torque"]
    assert 0.85 * hidden < est < 1.15 * hidden
    lo, hi = e["interval_95"]["torque"]
    assert lo < hidden < hi and hi - lo < 0.5 * hidden
    out = d.to_json()
    assert out["verdict"] == "explained"
    assert out["rms_after"]["exo_mcp"] < 0.5 * out["rms_before"]["exo_mcp"]
    assert out["rms_after"]["exo_mcp"] < 1.3 * out["noise_floor"]["exo_mcp"]
