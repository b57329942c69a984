"""The bundled designed-sweep problem (problems/finger_calibration_designed.toml): ``exo-opt
calibrate`` runs it end to end on the designed path of sweeps/finger_calibration_d_40s.toml, and
a sweep_file that is missing or malformed is one line naming the file, with nothing written."""

from __future__ import annotations

import json
import re
import tomllib

import numpy as np
import pytest

from conftest import PROBLEMS

DESIGNED = PROBLEMS / "finger_calibration_designed.toml"
SWEEP = PROBLEMS / "sweeps" / "finger_calibration_d_40s.toml"
SIGMA = 0.0052  # rad, the problem's sensor noise


def _cli(argv):
    from exo_opt.cli import main

    return main(argv)


def _multisine(tables: list[dict], names: list[str], t: np.ndarray) -> np.ndarray:
    """u_i(t) = center + Σ_h A_h sin(2π f_h t + φ_h), written out here from the TOML (not through
    the loader's Sweep)."""
    by = {s["name"]: s for s in tables}
    return np.array([by[n]["center"] + sum(a * np.sin(2 * np.pi * f * t + p) for a, f, p in
                                           zip(by[n]["amplitude"], by[n]["frequency"], by[n]["phase"]))
                     for n in names])


def test_bundled_problem_points_at_the_bundled_sweep():
    table = tomllib.loads(DESIGNED.read_text())
    assert (DESIGNED.parent / table["data"]["synthetic"]["sweep_file"]).resolve() == SWEEP.resolve()
    sw = tomllib.loads(SWEEP.read_text())
    assert sw["duration"] == 40.0 and sw["rate"] == 50.0
    assert [s["name"] for s in sw["sweep"]] == ["exo_mcp", "exo_pip", "exo_dip"]
    assert "design-experiment problems/finger_calibration.toml" in SWEEP.read_text().splitlines()[1]
    # the rest of the file is the Yun problem: same parameters, channels, truth and validation sweep
    base = tomllib.loads((PROBLEMS / "finger_calibration.toml").read_text())
    for k in ("model", "parameters", "inputs", "channels", "samples", "validation", "monte_carlo"):
        assert table[k] == base[k], k
    syn = dict(table["data"]["synthetic"])
    syn.pop("sweep_file")
    assert syn == base["data"]["synthetic"]


def test_calibrate_runs_the_designed_problem_on_the_designed_path(tmp_path, capsys):
    """exo-opt calibrate from the command line: converged, and the fit recording it used is the
    designed 40 s sweep (2000 rows at 50 Hz, inputs within 5 σ of the sensor noise of the
    multi-sine written in the sweep file), not the problem's own 20 s sweep."""
    from exo_opt.problems import load_problem

    out = tmp_path / "cal"
    rc = _cli(["calibrate", str(DESIGNED), "--out", str(out), "--no-progress"])
    text = capsys.readouterr().out
    assert rc == 0 and "finger_calibration_designed: converged" in text
    res = json.loads((out / "result.json").read_text())
    assert res["status"] == "converged" and res["problem"] == "finger_calibration_designed"
    v = res["validation"]
    assert v["channels"] == ["mcp", "pip"]
    # seed 0 calibrates from the nominal geometry: MCP 2.76° -> 2.47° and PIP 7.68° -> 1.61°
    # (the default sweep's single calibration ends at MCP 3.49°, worse than nominal)
    before, after = np.degrees(v["rms_before"]), np.degrees(v["rms_after"])
    assert before == pytest.approx([2.756, 7.675], abs=0.01)
    assert 2.2 < after[0] < 2.7 and 1.3 < after[1] < 1.9
    assert after[0] < before[0] and after[1] < before[1]

    task = load_problem(DESIGNED)
    pb = task.problem(None, 0)
    t = pb.data.columns["t"]
    assert pb.data.n == 2000 and t[-1] == pytest.approx(39.98)
    names = list(task.model.inputs)
    U_file = _multisine(tomllib.loads(SWEEP.read_text())["sweep"], names, t)
    U_rec = pb.input_matrix(pb.data)
    assert np.max(np.abs(U_rec - U_file)) < 5 * SIGMA
    assert np.std(U_rec - U_file) == pytest.approx(SIGMA, rel=0.1)   # only the sensor noise
    # the validation recording is the problem's own (unchanged by sweep_file)
    ref = load_problem(PROBLEMS / "finger_calibration.toml").problem(None, 0)
    assert np.array_equal(pb.validation_data.columns["t"], ref.validation_data.columns["t"])
    assert np.array_equal(pb.validation_data.columns["mcp"], ref.validation_data.columns["mcp"])
    assert ref.data.n < 1000   # the default fit recording: 20 s, rows that do not close dropped


def _variant(tmp_path, sweep_ref: str, sweep_text: str | None = None, name: str = "s.toml"):
    """A copy of the designed problem in tmp_path whose sweep_file is ``sweep_ref``."""
    text = DESIGNED.read_text().replace('"sweeps/finger_calibration_d_40s.toml"', sweep_ref)
    text = text.replace('"../urdf/', f'"{PROBLEMS.resolve().parent / "urdf"}/')
    p = tmp_path / "p.toml"
    p.write_text(text)
    if sweep_text is not None:
        (tmp_path / name).write_text(sweep_text)
    return p


BAD_SWEEPS = {
    "missing": ('"nowhere.toml"', None, "nowhere.toml does not exist"),
    "syntax": ('"s.toml"', "duration = 40.0\nrate =\n", "s.toml: malformed TOML"),
    "no sweep": ('"s.toml"', "duration = 40.0\nrate = 50.0\n", "s.toml: no [[sweep]] tables"),
    "unknown key": ('"s.toml"', "SPEED", "s.toml: unknown key 'speed'"),
    "unknown input": ('"s.toml"', "NAME", "s.toml: [[sweep]]: unknown model input 'exo_mcpx'"),
    "lengths": ('"s.toml"', "LENGTHS", "s.toml: [[sweep]] exo_mcp: amplitude, frequency and phase lists"),
    "duration": ('"s.toml"', "DURATION", "s.toml: 'duration' must be > 0"),
    "not closing": ('"s.toml"', "CENTRE", "s.toml: the sweep leaves 0 valid samples"),
    "not a path": ("5", None, "sweep_file must be a path"),
}


@pytest.mark.parametrize("case", list(BAD_SWEEPS))
def test_bad_sweep_file_is_one_line_naming_the_file(case, tmp_path, capsys):
    ref, body, msg = BAD_SWEEPS[case]
    good = SWEEP.read_text()
    body = {"SPEED": good.replace("rate = 50.0\n", "rate = 50.0\nspeed = 3\n"),
            "NAME": good.replace('name = "exo_mcp"', 'name = "exo_mcpx"'),
            "LENGTHS": re.sub(r"^frequency = \[.*\]$", "frequency = [0.025, 0.05]", good, count=1, flags=re.M),
            "DURATION": good.replace("duration = 40.0", "duration = -1.0"),
            # exo_mcp beyond its reach (about 0.69 rad): no pose closes (1 s: 50 rows, kept short)
            "CENTRE": good.replace("center = 0.217117422853886", "center = 1.5").replace("duration = 40.0",
                                                                                         "duration = 1.0"),
            }.get(body, body)
    p = _variant(tmp_path, ref, body)
    out = tmp_path / "out"
    rc = _cli(["calibrate", str(p), "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert msg in err[0] and "Traceback" not in err[0]
    assert not out.exists() or not (out / "result.json").exists()
