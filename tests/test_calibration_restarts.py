"""Implausible fits are solved again (exo_opt.calibration.fit_quality.implausible, the
Monte Carlo's ``restarts``): a converged solve from a ruler guess can stop in a local
minimum whose χ² the stated noise cannot explain. The recordings are the problem's own
synthetic ones (the engine's simulator at its truth), never the fitting code's."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from exo_opt.calibration import fit_quality as fq
from exo_opt.calibration.study import MonteCarloSettings, monte_carlo
from exo_opt.cli import main
from exo_opt.errors import ProblemError
from exo_opt.problems import load_problem

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def finger():
    task = load_problem(ROOT / "problems" / "finger_calibration.toml")
    return task, task.problem()


def test_implausible_cost_is_the_chi2_tail():
    # 2·cost against χ²(m + n_free): ν = 50 + 6, its 1 − 10⁻⁴ quantile is 104.1, its
    # 1 − 10⁻⁶ quantile 121.3
    assert not fq.implausible_cost(0.5 * 56.0, 50, 6)
    assert not fq.implausible_cost(0.5 * 103.5, 50, 6)
    assert fq.implausible_cost(0.5 * 104.8, 50, 6)
    assert fq.implausible_cost(0.5 * 122.0, 50, 6, alpha=1e-6)
    assert not fq.implausible_cost(0.5 * 120.5, 50, 6, alpha=1e-6)


def test_monte_carlo_restarts_only_the_implausible_runs_and_never_worsens_them(finger):
    task, pb = finger
    base = {**task.monte_carlo, "runs": 30}
    bare = monte_carlo(pb, MonteCarloSettings(**base, restarts=0), seed=0)
    kept = monte_carlo(pb, MonteCarloSettings(**base, restarts=8), seed=0)
    m = 50 * len(pb.fit_channels)
    flagged = np.array([fq.implausible_cost(c, m, pb.params.n_free) for c in bare.costs])
    assert not bare.restarted.any()
    assert np.array_equal(kept.restarted, flagged) and 1 <= flagged.sum() <= 10  # 2 of 30 with this seed
    # the other runs are the same solves
    assert np.array_equal(kept.estimates[~flagged], bare.estimates[~flagged])
    assert np.all(kept.costs <= bare.costs + 1e-12)
    assert np.any(kept.costs[flagged] < 0.5 * bare.costs[flagged])  # a local minimum left
    # the restarted runs end nearer the truth, in the engine's own error measure
    err = lambda mc: np.sqrt(np.mean(((mc.estimates[flagged] - mc.truth) / pb.params.scale) ** 2))  # noqa: E731
    assert err(kept) < err(bare)
    assert kept.to_json()["restarted"] == int(flagged.sum())


def test_the_summary_says_how_many_runs_were_restarted(tmp_path, capsys):
    capsys.readouterr()
    code = main(["calibrate", str(ROOT / "problems" / "finger_calibration.toml"), "--monte-carlo", "30", "--seed", "0",
                 "--out", str(tmp_path / "o"), "--no-progress"])
    out = capsys.readouterr().out
    import json

    n = json.loads((tmp_path / "o" / "result.json").read_text())["monte_carlo"]["restarted"]
    line = next(x for x in out.splitlines() if "Monte Carlo:" in x)
    assert code == 0 and n >= 1 and f"; {n} solved again from more starts" in line, out


@pytest.mark.parametrize("value", [-1, 2.5, True, "many"])
def test_bad_restarts_are_refused(value):
    with pytest.raises(ProblemError, match=r"monte_carlo.restarts must be a whole number >= 0"):
        MonteCarloSettings(restarts=value)


def test_bad_restarts_in_a_problem_file_are_one_line_errors(tmp_path, capsys):
    text = (ROOT / "problems" / "finger_calibration.toml").read_text()
    text = text.replace("[monte_carlo]\n", "[monte_carlo]\nrestarts = -2\n").replace('"../urdf/', f'"{ROOT / "urdf"}/')
    p = tmp_path / "finger.toml"
    p.write_text(text)
    capsys.readouterr()
    code = main(["calibrate", str(p), "--monte-carlo", "3", "--out", str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and re.search(r"monte_carlo.restarts must be a whole number >= 0, got -2", err[0])
    assert not (tmp_path / "o" / "result.json").exists()


def test_implausible_at_the_truth_and_away_from_it(finger):
    # the weighted fit χ² of the problem's own recording: plausible at the truth, not 3 mm
    # of l_CD away from it (the calibration's restarts are tried there)
    task, pb = finger
    rows = pb.fit_rows(np.random.default_rng(0))
    truth = np.array(pb.theta_truth, dtype=float)
    assert not fq.implausible(pb, truth, rows)
    off = truth.copy()
    off[pb.params.names.index("l_CD")] += 0.003
    assert fq.implausible(pb, off, rows)
