"""Sandwich intervals of the decimated fit (``Plant.scores_at_fitting_rows``, the rigid-body
plant): the workflow fits every d-th row, so with white torque noise its estimate varies d times
as much as a full-rate fit would; the reported standard error must say so. Checked against the
spread of the estimates over independent noise draws (Monte Carlo, not the formula)."""

from __future__ import annotations

import numpy as np

from exo_opt.diagnosis.fitting import Fitter, FitSettings
from exo_opt.diagnosis.plant import Recording
from exo_opt.diagnosis.rigid_body import JointPlant, acceleration_column, rigid_column, velocity_column


def _fits(scores_at_fitting_rows: bool, draws: int = 40, n: int = 2000, sigma: float = 0.02):
    t = np.arange(n) * 5e-3
    v = np.cos(2 * np.pi * 0.5 * t)
    est, se = [], []
    for seed in range(draws):
        rng = np.random.default_rng(seed)
        y = 0.05 * v + sigma * rng.standard_normal(n)  # viscous friction b = 0.05 N·m·s/rad, white noise
        rec = Recording({"t": t, "q": np.sin(2 * np.pi * 0.5 * t), "tau": y, velocity_column("j"): v,
                         acceleration_column("j"): np.zeros(n), rigid_column("j"): np.zeros(n)}, "white")
        plant = JointPlant("j", "q", "tau")
        plant.scores_at_fitting_rows = scores_at_fitting_rows
        f = Fitter(plant, rec, {"tau": sigma}, FitSettings(fit_samples=500), universe=["viscous_friction"])
        assert f.decimate == 4
        fit = f.fit(["viscous_friction"])
        est.append(fit.theta["viscous_friction.coefficient"])
        se.append(fit.se["viscous_friction.coefficient"])
    return np.array(est), np.array(se)


def test_standard_errors_of_the_decimated_fit_match_its_spread():
    est, se = _fits(True)
    assert abs(est.mean() - 0.05) < 3 * est.std() / np.sqrt(est.size)
    ratio = est.std(ddof=1) / se.mean()
    assert 0.75 < ratio < 1.35, ratio  # 40 draws: the sample std is within ±25 % of the true one
    full, se_full = _fits(False)
    assert np.allclose(full, est)  # the same fits; only their errors differ
    # the full-rate scores report the error of a fit on every row: √4 = 2 times too small
    assert 1.6 < se.mean() / se_full.mean() < 2.4
    assert est.std(ddof=1) / se_full.mean() > 1.5
