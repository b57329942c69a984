"""Command line for allocation, control and torque maps: torque-map / closed-loop / codegen,
and their bad-input paths (one-line message, non-zero exit, nothing half written)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import pytest

from conftest import PROBLEMS, ROOT


def run_cli(*args, env=None):
    proc = subprocess.run([sys.executable, "-m", "exo_opt.cli", *map(str, args)], capture_output=True, text=True,
                          env={**os.environ, **(env or {})})
    return proc.returncode, proc.stdout, proc.stderr


def problem(tmp_path, name, edits=(), out="p.toml"):
    """A copy of problems/<name>.toml with regex edits and the model path made absolute."""
    text = (PROBLEMS / f"{name}.toml").read_text()
    text = text.replace('"../urdf/', f'"{ROOT / "urdf"}/')
    for old, new in edits:
        assert re.search(old, text, flags=re.M), old
        text = re.sub(old, new, text, count=1, flags=re.M)
    p = tmp_path / out
    p.write_text(text)
    return p


def test_torque_map_cli(tmp_path):
    p = problem(tmp_path, "finger_torque_map", [(r"^mcp = \[.*\]", "mcp = [0.0, 1.2, 7]"),
                                                (r"^pip = \[.*\]", "pip = [0.0, 1.5, 6]")])
    code, out, err = run_cli("torque-map", p, "--out", tmp_path / "map", "--no-progress")
    assert code == 0, err
    summary = json.loads((tmp_path / "map" / "torque_map.json").read_text())
    assert summary["grid"] == [7, 6] and summary["valid"] > 10
    assert (tmp_path / "map" / "torque_map.csv").exists() and (tmp_path / "map" / "sea_torque_unit.png").exists()
    assert "torque map: grid 7 x 6" in out


def test_closed_loop_cli_hip_and_cable(tmp_path):
    p = problem(tmp_path, "hip_sea_control", [(r"^sizes = \[.*\]", "sizes = [15.0]"), (r"^duration = 0.6", "duration = 0.3"),
                                              (r"^duration = 5.0", "duration = 1.5"), (r"^push_until = 3.0", "push_until = 0.5")])
    code, out, err = run_cli("closed-loop", p, "--out", tmp_path / "hip", "--no-progress")
    assert code == 0, err
    rep = json.loads((tmp_path / "hip" / "result.json").read_text())
    assert rep["locked_output_spectral_radius"] < 1.0
    assert rep["step_response"]["rate_limit+lowpass"]["15.0"]["overshoot_percent"] < 10.0
    units = rep["units"]
    assert rep["status"] == "ok" and units["step_response.rate_limit+lowpass.15.0.overshoot_percent"] == "%"
    assert {u for k, u in units.items() if k.endswith("rise_time_s")} == {"s"}
    assert str(tmp_path / "hip" / "result.json") == rep["files"][-1]
    assert "seed 91.6" in out
    p = problem(tmp_path, "cable_tension", out="c.toml")
    code, out, err = run_cli("closed-loop", p, "--out", tmp_path / "cable", "--duration", "0.4", "--no-progress")
    assert code == 0, err
    rep = json.loads((tmp_path / "cable" / "result.json").read_text())
    assert rep["max_residual_solved_Nm"] < 1e-4 and rep["status_counts"]["1"] > 0


def test_closed_loop_cli_finger(tmp_path):
    p = problem(tmp_path, "finger_control")
    code, out, err = run_cli("closed-loop", p, "--out", tmp_path / "f", "--duration", "0.3", "--no-progress")
    assert code == 0, err
    rep = json.loads((tmp_path / "f" / "result.json").read_text())
    assert set(rep["runs"]) == {"nominal", "ideal motor servo", "no exoskeleton damping", "feed-forward only",
                                "shipped passive coefficients"}
    assert "seed: mcp 1.6 %" in out and (tmp_path / "f" / "tracking.png").exists()


def test_codegen_cli_verifies_c_against_python(tmp_path):
    p = problem(tmp_path, "hip_sea_control")
    code, out, err = run_cli("codegen", p, "--out", tmp_path / "hip_c", "--steps", "300", "--repeats", "2")
    assert code == 0, err
    rep = json.loads((tmp_path / "hip_c" / "codegen.json").read_text())
    assert rep["verification"]["passed"] and rep["verification"]["max_abs_difference"] <= 1e-9
    assert rep["verification"]["nan_samples"] == 1
    assert (tmp_path / "hip_c" / "hip_sea_harness").exists() and rep["timing"]["c_step_us"] > 0


def test_codegen_cli_build_failure(tmp_path):
    cc = tmp_path / "badcc"
    cc.write_text("#!/bin/sh\necho 'hip_sea.c:1:1: error: this compiler is broken' >&2\nexit 1\n")
    cc.chmod(0o755)
    p = problem(tmp_path, "hip_sea_control")
    code, out, err = run_cli("codegen", p, "--out", tmp_path / "bad", env={"CC": str(cc)})
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "C compilation failed" in lines[0] and "this compiler is broken" in lines[0]
    assert not (tmp_path / "bad" / "codegen.json").exists()


@pytest.mark.parametrize("name,edits,message", [
    ("finger_torque_map", [(r"^max_condition", "colour = 1\nmax_condition")], "unknown key 'colour'; valid:"),
    ("finger_torque_map", [(r"^mcp = \[.*\]", "wrist = [0.0, 1.0, 3]")], "unknown axis 'wrist'; valid: mcp, pip"),
    ("finger_torque_map", [(r"^mcp = \[.*\]", "mcp = [1.0, 0.0, 3]")], "upper (0.0) must be above lower"),
    ("finger_control", [(r'^controller = "finger"', 'controller = "wrist"')], "controller must be 'finger' or 'exo'"),
    ("finger_control", [(r"^spring_stiffness = 744.0", "spring_stiffness = -1.0")], "spring stiffness must be positive"),
    ("cable_arm_torque_map", [(r"^pretension = 20.0", "pretension = 400.0")], "tension bounds"),
    ("hip_sea_control", [(r"^kp = 0.089", "kq = 0.089")], "unknown key 'kq'"),
])
def test_bad_problem_files(tmp_path, name, edits, message):
    p = problem(tmp_path, name, edits)
    cmd = "torque-map" if "map" in name else "closed-loop"
    code, out, err = run_cli(cmd, p, "--out", tmp_path / "o", "--no-progress")
    assert code == 2 and message in err, err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o" / "result.json").exists() and not (tmp_path / "o" / "torque_map.json").exists()


def test_wrong_kind_and_missing_file(tmp_path):
    code, _, err = run_cli("torque-map", PROBLEMS / "hip_sea_control.toml", "--out", tmp_path / "o")
    assert code == 2 and "unknown problem kind 'hip_sea_control'; valid: cable_torque_map, finger_torque_map" in err
    code, _, err = run_cli("codegen", tmp_path / "nope.toml", "--out", tmp_path / "o")
    assert code == 2 and "file not found" in err
    code, _, err = run_cli("codegen", PROBLEMS / "hip_sea_control.toml", "--out", tmp_path / "o", "--steps", "0")
    assert code == 2 and "--steps must be >= 1" in err
