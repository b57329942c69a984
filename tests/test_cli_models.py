"""Command line for models: check / sweep / view / demo, and the bad-input table."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from exo_opt import System
from exo_opt.cli import main
from exo_opt.model.closure import assemble_reference
from exo_opt.errors import (
    InputFileError,
    LoopDoesNotClose,
    OutsideJointLimits,
    UnknownName,
    UnsupportedJoint,
)

from conftest import URDF

FINGER = URDF / "index_finger_exo.urdf"


def run_cli(*args):
    """Run the CLI in-process; returns (exit code, stdout, stderr)."""
    proc = subprocess.run([sys.executable, "-m", "exo_opt.cli", *map(str, args)],
                          capture_output=True, text=True)
    return proc.returncode, proc.stdout, proc.stderr


def mutate(tmp_path, old, new, name="bad.urdf"):
    text = FINGER.read_text()
    assert old in text, old
    p = tmp_path / name
    p.write_text(text.replace(old, new, 1))
    return p


# ------------------------------------------------------------------ bad input table
BAD = {
    "missing_file": (lambda t: t / "nope.urdf", InputFileError, "file not found"),
    "malformed_xml": (lambda t: mutate(t, "</robot>", "</robt>"), InputFileError, "malformed XML"),
    "loop_unknown_link": (
        lambda t: mutate(t, '<link1 link="exo_bc" xyz="0.047 0 0"', '<link1 link="exo_bx" xyz="0.047 0 0"'),
        UnknownName, "unknown link 'exo_bx'; valid: "),
    "loop_cannot_close": (
        lambda t: mutate(t, '<link1 link="exo_bc" xyz="0.047 0 0"', '<link1 link="exo_bc" xyz="0.147 0 0"'),
        LoopDoesNotClose, "loop 'mcp_loop' does not close"),
    "unsupported_joint": (
        lambda t: mutate(t, '<joint name="dip" type="revolute">', '<joint name="dip" type="continuous">'),
        UnsupportedJoint, "unsupported type 'continuous'"),
    "floating_joint": (
        lambda t: mutate(t, '<joint name="dip" type="revolute">', '<joint name="dip" type="floating">'),
        UnsupportedJoint, "unsupported type 'floating'"),
    "parameter_unknown_joint": (
        lambda t: mutate(t, '<target joint="mcp" axis="x"/>', '<target joint="mpc" axis="x"/>'),
        UnknownName, "unknown joint 'mpc'"),
    "role_unknown_joint": (
        lambda t: mutate(t, '<actuated joints="exo_mcp exo_pip"/>', '<actuated joints="exo_mcp exo_pipp"/>'),
        UnknownName, "unknown joint 'exo_pipp'"),
    "bad_loop_type": (
        lambda t: mutate(t, '<loop_joint name="dip_loop" type="revolute">', '<loop_joint name="dip_loop" type="helical">'),
        Exception, "unsupported type 'helical'"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_model_raises_typed_error(tmp_path, case):
    make, exc_type, text = BAD[case]
    path = make(tmp_path)
    with pytest.raises(exc_type) as exc:
        s = System.from_urdf(path)
        assemble_reference(s)
    assert text in str(exc.value)


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_model_cli_one_line_nonzero_exit(tmp_path, case, capsys):
    path = BAD[case][0](tmp_path)
    code = main(["check", str(path), "--samples", "5"])
    err = capsys.readouterr().err.strip()
    assert code != 0
    assert len(err.splitlines()) == 1 and err.startswith("exo-opt check: error: ")
    assert BAD[case][2] in err


def test_configuration_outside_joint_limits(tmp_path, capsys):
    code = main(["view", str(FINGER), "--config", "exo_mcp=3.0", "--html", str(tmp_path / "x.html")])
    err = capsys.readouterr().err
    assert code != 0 and "outside joint limits: exo_mcp=171.9 deg not in [-20.05 deg, 91.67 deg]" in err
    assert "give a unit, e.g. 20deg" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.html").exists()
    s = System.from_urdf(FINGER)
    with pytest.raises(OutsideJointLimits):
        s.check_limits(np.full(s.nq, 5.0))


def test_sweep_axis_outside_limits_is_rejected(tmp_path, capsys):
    code = main(["sweep", str(FINGER), "--axis", "exo_mcp:0:3:5", "--out", str(tmp_path / "s")])
    assert code != 0 and "outside joint limits" in capsys.readouterr().err
    assert not (tmp_path / "s" / "summary.json").exists()


def test_sweep_unknown_axis(tmp_path, capsys):
    code = main(["sweep", str(FINGER), "--axis", "mcp:0:1:5", "--out", str(tmp_path / "s")])
    assert code != 0 and "unknown independent coordinate 'mcp'" in capsys.readouterr().err


# ------------------------------------------------------------------------ happy paths
def test_check_prints_structure_and_closure(capsys, tmp_path):
    code = main(["check", str(FINGER), "--samples", "30", "--json", str(tmp_path / "c.json")])
    out = capsys.readouterr().out
    assert code == 0
    assert "DOF 3" in out and "loop mcp_loop: revolute exo_bc -> exo_slider" in out
    assert "redundant   exo_pip_base" in out
    rep = json.loads((tmp_path / "c.json").read_text())
    assert rep["reference_residual"] < 1e-12
    assert rep["sample"]["closed"] > 0 and rep["sample"]["max_residual"] < 1e-11


def test_sweep_writes_csv_figures_summary(tmp_path, capsys):
    out = tmp_path / "sweep"
    code = main(["sweep", str(FINGER), "--n", "13", "--out", str(out), "--no-progress"])
    assert code == 0
    for f in ("sweep.csv", "summary.json", "outputs.png", "jacobian.png", "slices.png", "mechanism.png"):
        assert (out / f).stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["points"] == 169 and summary["valid"] > 10
    data = np.genfromtxt(out / "sweep.csv", delimiter=",", names=True)
    assert "J_mcp_exo_mcp" in data.dtype.names and len(data) == 169


def test_view_writes_offline_html(tmp_path):
    code, out, err = run_cli("view", FINGER, "--config", "exo_pip=0.3", "--html", tmp_path / "v.html")
    assert code == 0, err
    html = (tmp_path / "v.html").read_text()
    assert "<html" in html.lower() and len(html) > 100_000  # three.js bundle inlined: opens offline


def test_demo_runs_every_step(tmp_path, capsys):
    code = main(["demo", "--out", str(tmp_path / "demo"), "--n", "9", "--no-progress"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "demo done" in out
    for f in ("finger_sweep/summary.json", "finger_calibration/result.json",
              "sea_testbed/recording.csv", "sea_testbed/diagnosis/diagnosis.json",
              "finger_spring_sizing/result.json", "finger_torque_map/torque_map.npz"):
        assert (tmp_path / "demo" / f).exists(), f


@pytest.mark.parametrize("path", sorted(URDF.glob("*.urdf")), ids=lambda p: p.name)
def test_check_accepts_every_bundled_model(path, capsys):
    assert main(["check", str(path), "--samples", "10"]) == 0
    assert "closure at the nominal configuration" in capsys.readouterr().out


def test_closed_stdout_pipe_ends_quietly():
    """``exo-opt check ... | head``: the reader goes away; no traceback, the SIGPIPE exit code."""
    import os

    r, w = os.pipe()
    os.close(r)
    try:
        proc = subprocess.run([sys.executable, "-m", "exo_opt.cli", "check", str(FINGER)], stdout=w,
                              stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(w)
    assert proc.returncode == 141 and "Traceback" not in proc.stderr and proc.stderr == ""
