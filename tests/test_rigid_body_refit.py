"""``[settings] nominal = "refit"``: the doctor re-identifies the link inertials first.

The recording is forward-simulated (Pinocchio ABA) on a *true* arm whose forearm and hand
load are 30 % heavier than the URDF the problem file names; the doctor runs on the URDF. With
the URDF trusted the inertial error reaches the residual and the doctor names effects that are
not there (or misses the one that is); re-identified first, it names the hidden viscous
friction alone and its estimate is close to the truth.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from exo_opt import effects as fx
from exo_opt.diagnosis.rigid_body_problem import load
from exo_opt.diagnosis.rigid_body_sim import problem_table, simulate_recording
from exo_opt.errors import ProblemError

from conftest import URDF

ARM = URDF / "arm_3dof.urdf"
JOINTS = ["shoulder_pitch", "elbow"]
VISCOUS = 0.05  # N·m·s/rad on the elbow


def _heavier_forearm(tmp: Path, factor: float = 1.3) -> str:
    text = ARM.read_text()
    start = text.index('<link name="forearm">')
    head, tail = text[:start], text[start:]
    tail = re.sub(r'<mass value="([0-9.]+)"/>', lambda m: f'<mass value="{float(m.group(1)) * factor:g}"/>', tail, count=1)
    tail = re.sub(r'(i[xyz]{2})="([0-9.]+)"', lambda m: f'{m.group(1)}="{float(m.group(2)) * factor:g}"', tail, count=6)
    out = tmp / "arm_true.urdf"
    out.write_text(head + tail)
    return str(out)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    true_urdf = _heavier_forearm(tmp_path_factory.mktemp("urdf"))
    return simulate_recording(true_urdf, JOINTS, {"elbow": [fx.create("viscous_friction", coefficient=VISCOUS)]}, seed=3)


def _run(rec, nominal):
    pr = load(Path("simulated.toml"), problem_table(str(ARM), JOINTS, nominal=nominal))
    return pr.diagnose(rec, pr.model([]), seed=0)


def test_refit_names_the_hidden_friction_and_recovers_it(recording):
    d = _run(recording, "refit")
    named = sorted((e["joint"], e["name"]) for e in d.effects())
    assert named == [("elbow", "viscous_friction")]
    est = next(e for e in d.effects() if e["name"] == "viscous_friction")["parameters"]["coefficient"]
    assert abs(est - VISCOUS) < 0.1 * VISCOUS
    refit = d.conditioning["refit"]
    assert refit["refitted"] and refit["joints"] == JOINTS
    for j in JOINTS:  # the refitted inertials explain more than the URDF's
        assert refit["rms_refit"][j] < refit["rms_urdf"][j]
    assert refit["min_pseudo_inertia_eigenvalue"] > 0


def test_trusted_urdf_with_wrong_inertials_does_not_give_the_true_answer(recording):
    d = _run(recording, "trusted")
    named = sorted((e["joint"], e["name"]) for e in d.effects())
    est = [e["parameters"].get("coefficient") for e in d.effects() if e["name"] == "viscous_friction"]
    wrong_set = named != [("elbow", "viscous_friction")]
    wrong_value = not est or abs(est[0] - VISCOUS) > 0.1 * VISCOUS
    assert wrong_set or wrong_value


def test_unknown_nominal_mode_is_one_line():
    with pytest.raises(ProblemError, match=r"nominal = 'guess' is not valid; valid: 'trusted'.*'refit'"):
        load(Path("x.toml"), problem_table(str(ARM), JOINTS, nominal="guess"))
