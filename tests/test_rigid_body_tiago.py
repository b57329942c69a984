"""The rigid-body doctor on a real recording: the TIAGo arm excitation run ("TIAGo
identification recording, FIGAROH examples (Apache-2.0)"; the development copy in
../shared/data/real/tiago — skipped when absent)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import PROBLEMS, SHARED

ARM = ["arm_1_joint", "arm_2_joint", "arm_3_joint", "arm_4_joint"]
WRISTS = ["arm_5_joint", "arm_6_joint", "arm_7_joint"]
DATA = SHARED / "data" / "real" / "tiago"


@pytest.fixture(scope="module")
def tiago():
    if not (DATA / "effort.csv").is_file():
        pytest.skip(f"TIAGo recording not present at {DATA}")
    from exo_opt.problems import load_problem

    problem = load_problem(PROBLEMS / "tiago_arm_diagnosis.toml")
    files = [DATA / "position.csv", DATA / "velocity.csv", DATA / "effort.csv"]
    model = problem.model(files)
    return problem, model, problem.read(files)


def test_friction_named_and_residual_halved(tiago):
    problem, model, rec = tiago
    j = problem.diagnose(rec, model).to_json()
    named = {k: {e["name"] for e in j["effects"] if e["joint"] == k} for k in ARM}
    for k in ARM:
        assert {"viscous_friction", "coulomb_friction"} <= named[k], (k, named[k])
        ratio = j["rms_after"][k] / j["rms_before"][k]
        assert 0.2 < ratio <= 0.5, (k, ratio)
        assert 2.0 < j["rms_before"][k] < 10.0  # the README's first look: 2.5–8.7 N·m
    untestable = {u["joint"]: u["reason"] for u in j["untested"] if "effect" not in u}
    assert set(untestable) == set(WRISTS)
    assert all("quantized" in r or "flat" in r for r in untestable.values())
    assert not any(e["joint"] in WRISTS for e in j["effects"])
    for e in j["effects"]:
        if e["name"] in ("viscous_friction", "coulomb_friction"):
            assert list(e["parameters"].values())[0] > 0


@pytest.mark.parametrize("filter_torque", [False, True])
def test_out_of_sample_improvement(tiago, filter_torque):
    """Fit on the first half of the run, predict the second half with the named effects.
    With the filtered torque the half run's residual is slow model error; counted by its
    lag-1 autocorrelation it left 3.4 effective samples on arm_2 and the doctor named
    nothing there; the long-run count keeps at least one sample per cut-off period."""
    from dataclasses import replace

    from exo_opt import effects as fx
    from exo_opt.diagnosis.plant import Recording
    from exo_opt.diagnosis.rigid_body import rigid_column

    problem, model, rec = tiago
    problem = replace(problem, settings=replace(problem.settings, filter_torque=filter_torque))
    t_mid = 0.5 * (rec.t[0] + rec.t[-1])
    first, second = (Recording({k: v[m] for k, v in rec.columns.items()}, rec.source)
                     for m in (rec.t < t_mid, rec.t >= t_mid))
    d = problem.diagnose(first, model)
    crec, _ = problem.condition(second, model)
    for r in d.joints:
        if r.joint not in ARM:
            continue
        effs = r.diagnosis.final.effects()
        assert any(e.name == "joint_coulomb_friction" for e in effs)
        f = r.diagnosis.final
        assert f.n / (r.plant.correlation_samples(d.recording) + 1) <= f.n_eff <= f.n / r.plant.residual_spacing
        y = crec[r.plant.torque]
        before = np.sqrt(np.mean((y - crec[rigid_column(r.joint)]) ** 2))
        after = np.sqrt(np.mean((y - r.plant.simulate(crec, effs)[r.plant.torque]) ** 2))
        assert after / before < 0.6, (r.joint, after / before)
        print(f"{r.joint}: second-half RMS {before:.3g} -> {after:.3g} N·m (ratio {after / before:.3f}); "
              f"effects {[fx.effect_class(e.name).word for e in effs]}")
