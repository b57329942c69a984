"""Predicted intervals of a design against the spread the calibration engine delivers.

The prediction (``FisherModel.random_selection_covariance``: the mean over random draws of
the fit rows of the posterior covariance, linearized through the loop closures) is held
against a Monte Carlo of a different code path: the calibration engine's simulator records
the designed sweep of ``finger_calibration_designed.toml`` at the testbed finger's true
geometry, and the engine's MAP solver fits fresh noise and a fresh ruler guess (prior mean)
each run.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from conftest import PROBLEMS

INFORMED = ("x_A", "y_A", "l_CD", "l_AH")   # the components the redundant sensor determines


@pytest.fixture(scope="module")
def designed():
    from exo_opt.problems import load_problem

    task = load_problem(PROBLEMS / "finger_calibration_designed.toml")
    return task, task.problem(None, 0)


def test_random_selection_covariance_is_the_mean_over_every_subset(designed):
    """On a pool of 8 rows, 3 drawn: the estimate over many draws equals the exact mean of
    (P + Σ_S M)⁻¹ over all 56 subsets (±2 %), lies above the inverse of the expected information
    (Jensen), and with every row drawn it is that inverse exactly."""
    from exo_opt.experiment.fisher import FisherModel

    task, pb = designed
    fm = FisherModel(pb, task.model, theta=pb.theta_truth)
    pool = fm.pool(pb.input_matrix(pb.data)[:, ::250])
    assert pool.ok.all() and pool.B.shape[0] == 8
    M = pool.M
    exact = np.mean([np.linalg.inv(fm.prior + M[list(S)].sum(axis=0)) for S in itertools.combinations(range(8), 3)],
                    axis=0)
    est = fm.random_selection_covariance(pool, 3, draws=4000, seed=1)
    d = np.sqrt(np.diag(exact))
    assert np.allclose(np.sqrt(np.diag(est)), d, rtol=0.02)
    assert not np.allclose(np.sqrt(np.diag(est)), 1.1 * d, rtol=0.02)
    naive = fm.covariance(fm.information(pool, np.full(8, 3 / 8)))
    assert np.linalg.eigvalsh(exact - naive).min() > -1e-12
    assert np.max(np.diag(exact) / np.diag(naive)) > 1.05          # the draws matter here
    assert np.allclose(fm.random_selection_covariance(pool, 8), fm.covariance(fm.prior + M.sum(axis=0)))


def test_predicted_se_matches_the_engines_monte_carlo_spread(designed):
    """150 recordings of the designed sweep at the true geometry (seed 0): the standard
    deviation of θ̂ − θ_true over the MAP fits with plausible residuals is within 30 % of the
    predicted se linearized at the truth for every component the data determine (seed's
    values 0.97–1.15), and the same spread against the prediction linearized at the nominal
    geometry misses (x_A 0.53, l_CD 2.31): the test can tell the two apart."""
    from exo_opt.experiment.fisher import FisherModel
    from exo_opt.experiment.study import monte_carlo_noise, plausible_fit

    task, pb = designed
    mc = monte_carlo_noise(task, None, 150, seed=0, validation_decimate=100, second_start=True)
    good = plausible_fit(mc["cost"], mc["n_residuals"], len(mc["names"]))
    assert good.mean() > 0.95
    err = (mc["estimates_map"] - mc["truth"])[good]
    spread = err.std(axis=0, ddof=1)
    n = pb.selection.n_selected(pb.data.n)
    ratio = {}
    for where, th in (("truth", pb.theta_truth), ("nominal", pb.theta_nominal)):
        fm = FisherModel(pb, task.model, theta=th)
        se = fm.scale * np.sqrt(np.diag(fm.random_selection_covariance(fm.pool(pb.input_matrix(pb.data)), n)))
        ratio[where] = dict(zip(mc["names"], spread / se))
    for name in INFORMED:
        assert 0.77 < ratio["truth"][name] < 1.3, (name, ratio["truth"][name])
    assert ratio["nominal"]["x_A"] < 0.77 and ratio["nominal"]["l_CD"] > 1.3
    # the ruler start alone ends in a local minimum in a tenth of the runs or so: the second
    # start is what makes the spread that of the MAP estimate
    assert 0.02 < np.mean(mc["cost_ruler_start"] > 1.001 * mc["cost"]) < 0.3


def test_prediction_over_prior_draws_shows_how_much_the_intervals_depend_on_the_geometry(tmp_path, capsys):
    """--prediction-draws R: the designed and default half-widths at R prior draws (10/50/90 %,
    RMS). On the finger the MCP-side intervals change several-fold over the prior's geometries
    (x_A p90/p10 > 3) while the prior-limited l_FG stays near its prior (p90/p10 < 1.5);
    without the option there is no such block; a negative count is a one-line error."""
    import json

    from exo_opt.cli import main

    out = tmp_path / "pd"
    assert main(["design-experiment", str(PROBLEMS / "finger_calibration.toml"), "--out", str(out),
                 "--design", "samples", "--prediction-draws", "8"]) == 0
    ex = json.loads((out / "experiment.json").read_text())
    blk = ex["prediction_over_prior"]
    assert blk["draws"] == 8 and ex["units"]["prediction_over_prior.half_width_95.x_A"] == "m"
    for k in ("default", "designed"):
        for q in blk["half_width_95"][k].values():
            assert 0 < q["p10"] <= q["p50"] <= q["p90"] and q["rms"] >= q["p10"]
    d = blk["half_width_95"]["designed"]
    assert d["x_A"]["p90"] > 3 * d["x_A"]["p10"]
    assert d["l_FG"]["p90"] < 1.5 * d["l_FG"]["p10"]
    assert "prior draws of the geometry" in capsys.readouterr().out
    assert main(["design-experiment", str(PROBLEMS / "finger_calibration.toml"), "--out", str(tmp_path / "plain"),
                 "--design", "samples"]) == 0
    assert "prediction_over_prior" not in json.loads((tmp_path / "plain" / "experiment.json").read_text())
    rc = main(["design-experiment", str(PROBLEMS / "finger_calibration.toml"), "--out", str(tmp_path / "bad"),
               "--design", "samples", "--prediction-draws", "-2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--prediction-draws" in err[0]
    assert not (tmp_path / "bad").exists()


def test_intervals_study_example_runs():
    """examples/experiment_design_study.py intervals is a fixture: two runs on the designed
    problem at its truth, every prediction reported."""
    import importlib.util

    from conftest import ROOT

    spec = importlib.util.spec_from_file_location("study", ROOT / "examples" / "experiment_design_study.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = mod.intervals(runs=2)
    assert out["runs"] == 2 and out["truth"] == "problem" and out["recorded_rows"] == 2000
    for k in ("spread_over_predicted", "spread_over_predicted_nominal", "spread_over_predicted_a_posteriori",
              "spread_over_predicted_expected_information"):
        assert set(out[k]) == set(INFORMED) | {"l_FG", "l_GH"}
    # the testbed finger is better determined on x_A than the nominal geometry (0.33 vs 0.71 mm)
    assert out["predicted_se_mm"]["x_A"] < 0.6 * out["predicted_se_nominal_mm"]["x_A"]
