"""Static friction through the conditioning low-pass (:class:`JointPlant`, Coulomb friction).

Friction reaches the doctor's residual as H[f] (H the zero-phase low-pass that conditions the
kinematics), f the whole friction sequence: F_c sign(q̇) while the joint slides and the
balancing static torque, within ±F_c, while it holds still. The plant's prediction is
F_c H[sign q̇] at every row plus the static part through H — which reaches the moving rows
next to each stop. Checked here: the plant's exact prediction against ``lowpass`` of a
hand-made friction sequence (the conditioning's own filter on the whole series, not the
plant's kernel), the smooth part against the exact one, and on a forward-simulated loop
model (Pinocchio constrained dynamics with time-stepped stiction) whose joint sticks and slips
again: the doctor names the hidden Coulomb friction alone. When the plant took the static
part as zero outside the rows at rest, the filtered step to zero at each stop and back at each
release made the prediction lead the data there, and a false 1.04 ms time delay passed every
evidence test beside the friction on that recording.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from exo_opt import effects as fx
from exo_opt.diagnosis.plant import Recording
from exo_opt.diagnosis.rigid_body import (JointPlant, acceleration_column, direction_column, raw_torque_column,
                                          rest_column, rigid_column, velocity_column)
from exo_opt.diagnosis.rigid_body_problem import load
from exo_opt.diagnosis.rigid_body_sim import Excitation, problem_table, simulate_recording
from exo_opt.signals.conditioning import lowpass, lowpass_impulse_response

from conftest import URDF

FS, FC = 200.0, 20.0


def _hand_made(fc_torque=1e-3, seed=4):
    """A joint that slides (sign ±1), sticks for 30 samples with a static torque ramping from
    +0.8 F_c to −0.6 F_c, slides on, and at rest again for 20 samples; rigid-body torque zero."""
    rng = np.random.default_rng(seed)
    n = 400
    sign = np.ones(n)
    sign[200:] = -1.0
    rest = np.zeros(n, dtype=bool)
    rest[120:150] = True
    rest[280:300] = True
    static = np.zeros(n)
    static[120:150] = np.linspace(0.8, -0.6, 30) * fc_torque
    static[280:300] = -0.3 * fc_torque
    moving = np.where(rest, 0.0, sign)
    f = np.where(rest, static, fc_torque * moving)
    t = np.arange(n) / FS
    cols = {"t": t, "q": np.zeros(n), "tau": lowpass(f, FS, FC), "j:velocity": moving, "j:acceleration": np.zeros(n),
            rigid_column("j"): np.zeros(n), direction_column("j"): lowpass(moving, FS, FC),
            direction_column("j", True): lowpass(moving, FS, FC), rest_column("j"): rest.astype(float),
            raw_torque_column("j"): static + 1e-5 * rng.standard_normal(n)}
    rec = Recording(cols, "hand-made", {"conditioning": {"cutoff_hz": FC}})
    return rec, lowpass(f, FS, FC), rest


def test_static_friction_reaches_the_moving_rows_through_the_lowpass():
    fc = 1e-3
    rec, truth, rest = _hand_made(fc)
    plant = JointPlant("j", "q", "tau")
    y = plant.simulate(rec, [fx.create("joint_coulomb_friction", torque=fc)])["tau"]
    inner = slice(40, 360)  # away from the borders, where sosfiltfilt pads
    err = np.abs(y - truth)[inner]
    assert err.max() < 0.02 * fc  # raw-torque noise of 1e-5 through H, and the kernel's 1e-4 tails
    # the rows next to a stop: taking the static part as zero there misses up to half of F_c
    near = np.zeros_like(rest)
    for a, b in ((120, 150), (280, 300)):
        near[a - 6:a] = near[b:b + 6] = True
    zero_static = fc * rec[direction_column("j")]
    assert np.max(np.abs(zero_static - truth)[near]) > 0.2 * fc
    assert np.max(np.abs(y - truth)[near]) < 0.02 * fc
    # the smooth part (soft clip, tanh sign through H) agrees with the exact one
    f = plant.smooth(rec, [fx.create("joint_coulomb_friction")])
    ys = np.array(f(np.array([fc]))).ravel()
    assert np.max(np.abs(ys - y)[inner]) < 0.01 * fc
    # Σ h = 1 and symmetric: a constant through the kernel is unchanged
    h = lowpass_impulse_response(FS, FC)
    assert h.size % 2 == 1 and abs(h.sum() - 1) < 1e-3 and np.allclose(h, h[::-1], atol=1e-12)


def test_no_static_part_without_friction_and_none_without_rest_rows():
    rec, _, _ = _hand_made()
    plant = JointPlant("j", "q", "tau")
    y0 = plant.simulate(rec, [fx.create("joint_coulomb_friction", torque=0.0)])["tau"]
    assert np.max(np.abs(y0)) == 0.0
    cols = dict(rec.columns)
    cols[rest_column("j")] = np.zeros(len(rec))
    y = plant.simulate(Recording(cols, "moving", rec.meta), [fx.create("joint_coulomb_friction", torque=1e-3)])["tau"]
    assert np.allclose(y, 1e-3 * rec[direction_column("j")])


TESTBED = URDF / "index_finger_exo_testbed.urdf"
JOINTS = ["exo_mcp", "exo_pip"]
# the finger study's excitation and noise (examples/finger_exo_doctor.py); seed and friction of
# the study's recording where exo_pip sticks on 32 % of the rows and slips again
EXCITATION = Excitation(amplitude=0.25, centre=(0.05, 0.35), f_min=0.3, f_max=2.0, kp=0.05, kd=1e-3)
NOISE = dict(duration=8.0, torque_noise=2e-4, position_noise=2e-5, velocity_noise=1e-3)


# two of the study's recordings where exo_pip sticks on 14–32 % of the rows and slips again:
# Coulomb friction alone (false 1.04 ms delay with the filtered torque before) and viscous +
# Coulomb friction (false 0.69 ms delay with the raw torque before)
CASES = [(True, 11022, {"joint_coulomb_friction": ("torque", 1.22127e-3)}),
         (False, 11026, {"viscous_friction": ("coefficient", 2.31199e-3), "joint_coulomb_friction": ("torque", 8.24247e-4)})]


@pytest.mark.parametrize("filtered, seed, hidden", CASES)
def test_stick_slip_coulomb_friction_is_named_without_a_delay(filtered, seed, hidden):
    effects = [fx.create(n, **{p: v}) for n, (p, v) in hidden.items()]
    rec = simulate_recording(str(TESTBED), JOINTS, {"exo_pip": effects}, excitation=EXCITATION, seed=seed, **NOISE)
    pr = load(Path("simulated.toml"), problem_table(str(TESTBED), JOINTS, filter_torque=filtered))
    d = pr.diagnose(rec, pr.model([]), seed=0)
    assert d.conditioning["at_rest"]["exo_pip"] > 0.1
    named = sorted((e["joint"], e["effect"]) for e in d.effects())
    assert named == sorted(("exo_pip", n) for n in hidden), named
    for e in d.effects():
        p, truth = hidden[e["effect"]]
        assert 0.95 * truth < e["parameters"][p] < 1.05 * truth
