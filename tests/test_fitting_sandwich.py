"""Sandwich (autocorrelation-consistent) standard errors of the doctor's fits
(exo_opt.diagnosis.fitting.Fitter.sandwich_standard_errors) on a forward-simulated
rigid-body recording (Pinocchio ABA integration; the fit uses RNEA on filtered signals).
The Monte-Carlo checks of the estimator itself are in test_residuals.py; the coverage over
many recordings is the study's number (examples/rigid_body_study.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from exo_opt import effects as fx
from exo_opt.diagnosis.fitting import FitSettings, Fitter
from exo_opt.diagnosis.rigid_body_problem import load
from exo_opt.diagnosis.rigid_body_sim import problem_table, simulate_recording
from exo_opt.errors import InvalidValue, UnknownName

from conftest import URDF

ARM = str(URDF / "arm_3dof.urdf")
JOINTS = ["shoulder_pitch", "elbow"]
TRUTH = 0.0505346  # viscous friction on shoulder_pitch [N·m·s/rad]


@pytest.fixture(scope="module")
def result():
    rec = simulate_recording(ARM, JOINTS, {"shoulder_pitch": [fx.create("viscous_friction", coefficient=TRUTH)]},
                             seed=11000)
    pr = load(Path("simulated.toml"), problem_table(ARM, JOINTS))
    return pr, pr.diagnose(rec, pr.model([]), seed=0)


def test_interval_is_centred_on_the_reported_estimate_and_covers_the_truth(result):
    """The final fit is polished on the full-rate simulation; its interval is taken there too
    (it used to keep the fitting copy's, centred on another value)."""
    _, d = result
    (e,) = [e for e in d.effects() if e["joint"] == "shoulder_pitch"]
    lo, hi = e["interval_95"]["coefficient"]
    est, se = e["parameters"]["coefficient"], e["standard_errors"]["coefficient"]
    assert 0.5 * (lo + hi) == pytest.approx(est, rel=1e-9)
    assert 0.5 * (hi - lo) == pytest.approx(1.96 * se, rel=1e-9)
    assert lo <= TRUTH <= hi
    assert 1e-4 < se < 2e-3  # the magnitude the spread study measures (3–8e-4 N·m·s/rad)


def test_scores_rebuild_the_quadrature_information_and_the_bandwidth_is_one_cutoff_period(result):
    """JᵀJ summed over every sample with the Jacobian interpolated between fitting rows equals
    the quadrature-weighted one of the fitting copy scaled to the recording (two different
    constructions); the window is ⌈1/(f_c Δt)⌉ samples of the conditioning cut-off."""
    pr, d = result
    jd = next(r.diagnosis for r in d.joints if r.joint == "shoulder_pitch")
    f = jd.final
    fitter = Fitter(jd.plant, jd.recording, jd.sigma, pr.settings.workflow.fit)
    S, JtJ, L = fitter.scores(f)
    names = fitter.model(f.names).parameter_names()
    Jq = fitter._weighted_jacobian(f.names, np.array([f.theta[k] for k in names]))
    quad = Jq.T @ Jq * len(jd.recording) / fitter.copy(f.names).n
    assert S.shape == (len(jd.recording), len(names))
    assert np.allclose(JtJ, quad, rtol=0.03)
    fc, dt = d.conditioning["cutoff_hz"], float(np.median(np.diff(jd.recording.t)))
    assert L == int(np.ceil(1.0 / (fc * dt)))
    # at L = 0 the sandwich is the White (heteroskedasticity-only) error; the reported one
    # differs from it, and from the AR(1)-scaled one, by how the scores are correlated
    white = Fitter(jd.plant, jd.recording, jd.sigma, FitSettings(bandwidth=0)).standard_errors(f)
    k = "viscous_friction.coefficient"
    assert white[k] > 0 and f.se[k] > 0 and abs(f.se[k] / white[k] - 1) > 0.01


def test_unknown_covariance_or_negative_bandwidth_is_a_clear_error():
    with pytest.raises(UnknownName, match="sandwich"):
        load(Path("simulated.toml"), problem_table(ARM, JOINTS, covariance="bootstrap"))
    with pytest.raises(InvalidValue, match="bandwidth"):
        FitSettings(bandwidth=-3)
