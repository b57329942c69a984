"""Sweep design for closed chains (exo_opt.experiment.sweep): the designed multi-sine closes at
every sample inside the joint ranges, beats the problem's own sweep on its criterion, is what a
calibration records through ``[data.synthetic] sweep_file``, and bad input is one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import PROBLEMS

FINGER = PROBLEMS / "finger_calibration.toml"


def _cli(argv):
    from exo_opt.cli import main

    return main(argv)


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    """A 10 s designed sweep of the finger problem through the command line."""
    out = tmp_path_factory.mktemp("sweep") / "d"
    rc = _cli(["design-experiment", str(FINGER), "--out", str(out), "--duration", "10s"])
    assert rc == 0
    return out, json.loads((out / "experiment.json").read_text())


def test_designed_sweep_closes_inside_the_ranges_at_every_row(designed):
    """Every row of trajectory.csv closes (the model's numeric closure, independent of the NLP's
    latent variables) with every coordinate inside its joint limits, at the problem's rate."""
    from exo_opt.problems import load_problem
    from exo_opt.signals.recording import read_csv

    out, ex = designed
    task = load_problem(FINGER)
    rec = read_csv(out / "trajectory.csv")
    assert list(rec.columns) == ["t", "exo_mcp", "exo_pip", "exo_dip"]
    t = rec.columns["t"]
    assert len(t) == 500 and np.allclose(np.diff(t), 1 / 50.0)
    U = np.vstack([rec.columns[c] for c in task.model.inputs])
    system = task.model.system
    Q, ok = task.model.close(system.p_nominal, U)
    assert ok.all()
    assert np.all(Q >= system.lower - 1e-9) and np.all(Q <= system.upper + 1e-9)
    # and the analytic sweep in experiment.json / sweep.toml is the same path
    from exo_opt.calibration.synthetic import SineInput, Sweep

    sw = ex["sweep"]
    U2 = Sweep([SineInput(**s) for s in sw["inputs"]], sw["duration"], sw["rate"]).signals(task.model.inputs)
    assert np.allclose(U2, U, atol=1e-9)
    assert sw["closure"] == {**sw["closure"], "rows": 500, "closed": 500}
    # speeds below the limit (the problem's own sweep's fastest per input)
    v = np.abs(np.gradient(U, t, axis=1)).max(axis=1)
    vmax = np.array([sw["speed_max"][n] for n in task.model.inputs])
    assert np.all(v <= 1.02 * vmax)


def test_designed_sweep_beats_the_problems_own_sweep(designed):
    """Criterion and MCP-side intervals better than the default sweep's, but not absurdly."""
    _, ex = designed
    c = ex["criterion"]
    assert c["name"] == "d"
    assert c["designed"] < c["default"] - 0.3          # log det I at least 0.3 larger
    assert c["designed"] > c["default"] - 15.0         # not an absurd gain (a singular pose would give one)
    hw = {k: {n: v["half_width_95"] for n, v in ex["parameters"][k].items()} for k in ("default", "designed")}
    assert hw["designed"]["x_A"] < hw["default"]["x_A"]
    assert hw["designed"]["l_AH"] < hw["default"]["l_AH"]
    # the redundant sensor cannot split l_FG and l_GH: prior-limited with any sweep (±1 %)
    for n in ("l_FG", "l_GH"):
        assert hw["designed"][n] == pytest.approx(hw["default"][n], rel=0.01)
    assert ex["targets"]["designed"]["mcp"] < ex["targets"]["default"]["mcp"]
    assert ex["design"] == "sweep" and ex["units"]["sweep.inputs.frequency"] == "Hz"


def test_e_optimal_sweep_raises_the_smallest_informed_eigenvalue(tmp_path):
    """--criterion e --design sweep: λ_min(I) is the prior's 1 for every sweep (l_GH − 0.833·l_FG
    enters no measurement), so E-optimality is taken over the 5 directions the data inform.
    Recomputed here from trajectory.csv (the information of 50 random rows of the designed path):
    the smallest informed eigenvalue is the second eigenvalue of I, and it beats the default's."""
    from exo_opt.experiment.fisher import FisherModel
    from exo_opt.problems import load_problem
    from exo_opt.signals.recording import read_csv

    out = tmp_path / "e"
    rc = _cli(["design-experiment", str(FINGER), "--out", str(out), "--duration", "10s", "--design", "sweep",
               "--criterion", "e"])
    assert rc == 0
    ex = json.loads((out / "experiment.json").read_text())
    c = ex["criterion"]
    assert c["name"] == "e" and c["subspace"]["dimension"] == 5 and c["subspace"]["left_out"] == ["l_GH - 0.833·l_FG"]
    task = load_problem(FINGER)
    pb = task.problem()
    fm = FisherModel(pb, task.model)
    rec = read_csv(out / "trajectory.csv")
    U = np.vstack([rec.columns[n] for n in task.model.inputs])
    pool = fm.pool(U)
    assert pool.ok.all()
    lam = np.linalg.eigvalsh(fm.information(pool, np.full(U.shape[1], 50 / U.shape[1])))
    assert lam[0] == pytest.approx(1.0, abs=1e-6)              # the prior's, whatever the sweep
    assert -c["designed"] == pytest.approx(lam[1], rel=1e-6)
    # default (the problem's own 20 s sweep): λ₂ = 5.58; the 10 s e-design: 13.7
    assert -c["default"] == pytest.approx(5.58, rel=0.01)
    assert 9.0 < -c["designed"] < 25.0


def test_calibration_records_the_designed_sweep_from_a_sweep_file(designed):
    """[data.synthetic] sweep_file: the fit recording follows the designed path (inputs within
    5 σ of the sensor noise), the validation recording keeps the problem's own sweep."""
    from exo_opt.calibration.file import load
    from exo_opt.config import read_toml
    from exo_opt.signals.recording import read_csv

    out, _ = designed
    table = read_toml(FINGER)
    table["data"]["synthetic"]["sweep_file"] = str(out / "sweep.toml")
    task = load(FINGER, table)
    pb = task.problem()
    ref = load(FINGER, read_toml(FINGER)).problem()
    path = read_csv(out / "trajectory.csv")
    t = pb.data.columns["t"]
    assert pb.data.n >= 0.9 * 500 and t[-1] <= 10.0
    k = np.round(t * 50).astype(int)
    for c in ("exo_mcp", "exo_pip"):
        assert np.max(np.abs(pb.data.columns[c] - path.columns[c][k])) < 5 * 0.0052
    assert np.array_equal(pb.validation_data.columns["t"], ref.validation_data.columns["t"])
    sol = pb.solve(None, pb.fit_rows(np.random.default_rng(0)))
    assert sol.success


def test_sweep_design_bad_input_is_one_line(tmp_path, capsys):
    # --duration 0 or negative
    for d in ("0", "-5s"):
        rc = _cli(["design-experiment", str(FINGER), "--out", str(tmp_path / f"o{d}"), f"--duration={d}"])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and "--duration must be > 0" in err[0]
    # a sweep design needs a synthetic sweep (the cable arm has none)
    rc = _cli(["design-experiment", str(PROBLEMS / "cable_arm_calibration.toml"), "--out", str(tmp_path / "c"),
               "--design", "sweep", "--duration", "10"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "needs [data.synthetic]" in err[0]
    # a candidate pool smaller than the sample count
    rc = _cli(["design-experiment", str(FINGER), "--out", str(tmp_path / "p"), "--design", "samples",
               "--samples", "5000"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and "smaller than the 5000 samples" in err[-1]
    rc = _cli(["design-experiment", str(FINGER), "--out", str(tmp_path / "q"), "--duration", "1s",
               "--samples", "60"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "has 50 samples, fewer than the 60" in err[0]
    # joint ranges no sweep can satisfy: margins wider than a range
    from exo_opt.errors import ProblemError
    from exo_opt.experiment.fisher import FisherModel
    from exo_opt.experiment.sweep import design_sweep
    from exo_opt.problems import load_problem

    task = load_problem(FINGER)
    pb = task.problem()
    fm = FisherModel(pb, task.model)
    with pytest.raises(ProblemError, match="no sweep can satisfy the range"):
        design_sweep(fm, list(task.synthetic.sweep), 10.0, 50.0, 50, limit_margin={"revolute": 1.2, "prismatic": 0.0})
    # a sweep centred where the loops cannot close (exo_mcp beyond its reach of about 0.69 rad)
    base = [dict(s) for s in task.synthetic.sweep]
    base[0]["center"] = 1.2
    with pytest.raises(ProblemError, match="no feasible sweep"):
        design_sweep(fm, base, 10.0, 50.0, 50)


def test_finger_sweep_study_example_runs():
    """examples/experiment_design_study.py finger-sweep is a fixture: a 10 s design and two
    Monte Carlo runs on each sweep."""
    import importlib.util

    from conftest import ROOT

    spec = importlib.util.spec_from_file_location("study", ROOT / "examples" / "experiment_design_study.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = mod.finger_sweep(runs=2, duration=10.0)
    assert out["criterion"]["designed"] < out["criterion"]["default"]
    assert out["closure"]["closed"] == out["closure"]["rows"] == 500
    for k in ("default", "designed"):
        d = out[k]
        assert d["success_rate"] == 1.0 and set(d["median_validation_rms_deg"]) == {"mcp", "pip"}
        assert 0.0 < d["median_validation_rms_deg"]["mcp"] < 10.0
        assert set(d["spread_over_predicted"]) == {"x_A", "y_A", "l_CD", "l_AH", "l_FG", "l_GH"}
    assert out["designed"]["recorded_rows"] > 0.9 * 500
