"""Sequential design: ``design-experiment --at RESULT.json`` linearizes the information, the sweep's
closure constraints and the predicted intervals at a calibration's parameters instead of the
nominal ones; a bad result file is one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import PROBLEMS

FINGER = PROBLEMS / "finger_calibration.toml"
TRUTH = {"x_A": 0.006, "y_A": -0.034, "l_CD": 0.028, "l_AH": 0.045, "l_FG": 0.020, "l_GH": 0.017}


def _cli(argv):
    from exo_opt.cli import main

    return main(argv)


def _result(tmp_path, comps: dict, name: str = "result.json"):
    p = tmp_path / name
    p.write_text(json.dumps({"status": "converged", "parameter_components": comps}))
    return p


@pytest.fixture(scope="module")
def nominal():
    from exo_opt.problems import load_problem

    pb = load_problem(FINGER).problem()
    return dict(zip(pb.params.free_names, map(float, pb.theta_nominal[pb.params.free])))


def test_at_the_nominal_values_changes_nothing_and_elsewhere_moves_the_prediction(tmp_path, nominal, capsys):
    """--at a result holding the nominal values gives the local design's numbers; --at the
    testbed geometry (2–4 mm away) centres the intervals there and changes their widths."""
    runs = {}
    for tag, at in (("local", None), ("nominal", _result(tmp_path, nominal, "n.json")),
                    ("truth", _result(tmp_path, TRUTH, "t.json"))):
        out = tmp_path / tag
        argv = ["design-experiment", str(FINGER), "--out", str(out), "--design", "samples"]
        rc = _cli(argv + (["--at", str(at)] if at else []))
        assert rc == 0
        runs[tag] = json.loads((out / "experiment.json").read_text())
    text = capsys.readouterr().out
    assert "linearized at the calibrated parameters of" in text
    assert "linearized_at" not in runs["local"]
    for k in ("default", "designed"):
        for n in nominal:
            a, b = runs["local"]["parameters"][k][n], runs["nominal"]["parameters"][k][n]
            assert b["half_width_95"] == pytest.approx(a["half_width_95"], rel=1e-9)
    assert runs["nominal"]["criterion"]["designed"] == pytest.approx(runs["local"]["criterion"]["designed"], rel=1e-9)
    t = runs["truth"]
    assert t["linearized_at"]["parameters"] == pytest.approx(TRUTH)
    for n, v in TRUTH.items():
        lo, hi = t["parameters"]["default"][n]["interval_95"]
        assert (lo + hi) / 2 == pytest.approx(v, abs=1e-12)
    # the MCP location is better determined at the testbed geometry (predicted x_A half-width of
    # the default recording, 50 random rows, mean over the draws of the covariance: 2.03 mm at
    # the nominal, about 0.8–0.9 mm at the truth)
    hw_nom = runs["local"]["parameters"]["default"]["x_A"]["half_width_95"]
    hw_true = t["parameters"]["default"]["x_A"]["half_width_95"]
    assert hw_nom == pytest.approx(2.03e-3, rel=0.01)
    assert 0.4e-3 < hw_true < 1.2e-3


def test_sequential_sweep_closes_at_the_calibrated_geometry(tmp_path):
    """A 10 s sweep designed --at the testbed geometry: every row closes inside the joint ranges
    there (the model's numeric closure, not the NLP's latent variables)."""
    from exo_opt.problems import load_problem
    from exo_opt.signals.recording import read_csv

    out = tmp_path / "s"
    rc = _cli(["design-experiment", str(FINGER), "--out", str(out), "--duration", "10s", "--design", "sweep",
               "--at", str(_result(tmp_path, TRUTH))])
    assert rc == 0
    ex = json.loads((out / "experiment.json").read_text())
    assert ex["sweep"]["closure"]["closed"] == ex["sweep"]["closure"]["rows"] == 500
    assert "calibrated (--at)" in ex["sweep"]["closure"]["what"]
    assert ex["criterion"]["designed"] < ex["criterion"]["default"] - 0.3
    task = load_problem(FINGER)
    pb = task.problem()
    rec = read_csv(out / "trajectory.csv")
    U = np.vstack([rec.columns[c] for c in task.model.inputs])
    th = pb.theta_nominal.copy()
    for k, v in TRUTH.items():
        th[pb.params.names.index(k)] = v
    system = task.model.system
    Q, ok = task.model.close(th, U)
    assert ok.all() and np.all(Q >= system.lower - 1e-9) and np.all(Q <= system.upper + 1e-9)


BAD = {
    "missing": (None, "file not found"),
    "not json": ("{not json", "not JSON"),
    "no components": (json.dumps({"status": "converged"}), "no 'parameter_components'"),
    "unknown": (json.dumps({"parameter_components": {**TRUTH, "l_XY": 0.01}}), "unknown parameter 'l_XY'"),
    "missing value": (json.dumps({"parameter_components": {"x_A": 0.006}}), "no value for y_A"),
    "out of bounds": (json.dumps({"parameter_components": {**TRUTH, "l_CD": 5.0}}), "l_CD = 5 lies outside"),
    "not a number": (json.dumps({"parameter_components": {**TRUTH, "l_CD": "28mm"}}), "must be a finite number"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_result_file_is_one_line(case, tmp_path, capsys):
    body, msg = BAD[case]
    p = tmp_path / "r.json"
    if body is not None:
        p.write_text(body)
    out = tmp_path / "o"
    rc = _cli(["design-experiment", str(FINGER), "--out", str(out), "--design", "samples", "--at", str(p)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert msg in err[0] and str(p) in err[0]
    assert not (out / "experiment.json").exists()
