"""Output for people carries units (degrees, millimetres), result files a ``units`` map for
their parameters, and no progress-bar frames reach a pipe.

Every command runs in-process through ``exo_opt.cli.main`` with stdout / stderr captured
(pipes, not terminals): the summaries must hold the units and no ``\\r`` or cursor escape.
"""

from __future__ import annotations

import json
import math
import os
import select
from pathlib import Path

import pytest

from exo_opt.cli import main
from exo_opt.config import format_quantity, format_range, screen_unit
from exo_opt.output import progress_bar

ROOT = Path(__file__).resolve().parents[1]
FRAMES = ("\r", "\x1b[")


def terminal() -> tuple[int, int]:
    """(master, slave) of a pseudo-terminal 80 columns wide (a fresh one reports 0 columns)."""
    import fcntl
    import struct
    import termios

    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
    return master, slave


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    for text in (out, err):
        assert not any(f in text for f in FRAMES), repr(text[:200])
    return rc, out, err


# ------------------------------------------------------------------ the helper


def test_format_quantity_screen_units():
    assert format_quantity(0.0481, "rad") == "2.756 deg"
    assert format_quantity(0.008, "m") == "8 mm"
    assert format_quantity(-0.0, "rad", decimals=1) == "0.0 deg"  # never "-0.0 deg"
    assert format_quantity(0.5, "rad", decimals=1) == "28.6 deg"
    assert format_quantity(0.25, "N m") == "0.25 N·m"
    assert format_quantity([0.01, 0.02], "m") == "[10, 20] mm"
    assert format_quantity(float("nan"), "rad") == "-"
    assert format_range(-0.35, 1.6, "rad", 3) == "[-20.1 deg, 91.7 deg]"
    f, u = screen_unit("rad")
    assert u == "deg" and f == pytest.approx(180 / math.pi)
    assert screen_unit("kg") == (1.0, "kg")  # unknown units are shown as they are


# ------------------------------------------------------------------ progress bars


def test_progress_bar_off_on_a_pipe_on_on_a_terminal():
    r, w = os.pipe()
    with os.fdopen(w, "w") as pipe:
        bar = progress_bar(range(3), desc="x", stream=pipe)
        assert bar.disable
        list(bar)
    with os.fdopen(r) as f:
        assert f.read() == ""
    master, slave = terminal()
    with os.fdopen(slave, "w") as tty:
        bar = progress_bar(total=3, desc="x", stream=tty)
        assert not bar.disable
        bar.update(3)
        bar.close()
        tty.flush()
        ready, _, _ = select.select([master], [], [], 5.0)
        shown = os.read(master, 4096).decode(errors="replace") if ready else ""
    os.close(master)
    assert "\r" in shown and "x:" in shown and "/3" in shown
    assert progress_bar(range(3), enabled=False, stream=open(os.devnull, "w")).disable


# ------------------------------------------------------------------ item 4: terminal summaries


def test_check_prints_millimetres_and_rejects_negative_samples(capsys):
    rc, out, _ = run(capsys, "check", ROOT / "urdf/index_finger_exo.urdf", "--samples", "3")
    assert rc == 0
    assert "x_A      +8 mm in [-2 mm, 10 mm]" in out
    assert "+0.008 m" not in out
    rc, out, err = run(capsys, "check", ROOT / "urdf/index_finger_exo.urdf", "--samples", "-5")
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and "positive integer" in err and "sample of -5" not in err


def test_joint_limit_error_names_the_range_with_units(capsys, tmp_path):
    rc, _, err = run(capsys, "view", ROOT / "urdf/index_finger_exo.urdf", "--config", "exo_mcp=20",
                     "--html", tmp_path / "f.html")
    assert rc != 0 and err.count("\n") == 1
    assert "exo_mcp=1146 deg not in [-20.05 deg, 91.67 deg]" in err
    assert "give a unit, e.g. 20deg" in err
    assert not (tmp_path / "f.html").exists()


def test_simulate_summary_effects_in_degrees(capsys, tmp_path):
    rc, out, _ = run(capsys, "simulate", ROOT / "problems/sea_testbed.toml", "--effect", "backlash=3deg",
                     "--duration", "0.5", "--out", tmp_path / "rec.csv")
    assert rc == 0
    assert "backlash (c_r = 3 deg, c_l = -3 deg)" in out
    assert "0.0523599" not in out
    rc, out, err = run(capsys, "simulate", ROOT / "problems/sea_testbed.toml", "--effect", "backlash=3",
                       "--out", tmp_path / "bad.csv")
    assert rc != 0 and err.count("\n") == 1 and not (tmp_path / "bad.csv").exists()
    assert "c_r = 171.9 deg outside [0 deg, 28.65 deg]" in err and "give a unit, e.g. 3deg" in err


# ------------------------------------------------------------------ item 2: units maps


def _units_cover_parameters(data: dict) -> None:
    units = data["units"]
    for name in data["parameters"]:
        assert units.get(f"parameters.{name}"), f"no unit for parameter {name}: {units}"


def test_calibrate_summary_and_result_units(capsys, tmp_path):
    rc, out, _ = run(capsys, "calibrate", ROOT / "problems/hip_spring_stiffness.toml", "--out", tmp_path / "k")
    assert rc == 0
    assert "N·m/rad" in out and "fit torque: RMS" in out and " N·m -> " in out
    data = json.loads((tmp_path / "k/result.json").read_text())
    _units_cover_parameters(data)
    assert data["units"]["parameters.K"] == "N·m/rad" and data["units"]["parameters.tau0"] == "N·m"
    assert data["units"]["fit.torque"] == "N·m"
    assert {"status", "parameters", "validation", "identifiability", "solver"} <= set(data)  # contract kept


def test_design_summary_units_and_print_without_out(capsys, tmp_path):
    rc, out, _ = run(capsys, "design", ROOT / "problems/finger_spring_sizing.toml", "--out", tmp_path / "d")
    assert rc == 0
    k_mcp = next(line.split() for line in out.splitlines() if line.split()[:1] == ["k_MCP"])
    assert k_mcp[2] == "N/m" and float(k_mcp[1]) == pytest.approx(5201, rel=0.01)  # the seed's 5201 N/m
    assert "k_PIP_catalogue" in out
    data = json.loads((tmp_path / "d/result.json").read_text())
    _units_cover_parameters(data)
    assert data["units"]["parameters.k_MCP"] == "N/m" and data["units"]["parameters.k_PIP_catalogue"] == "N/m"
    assert data["units"]["requirements.phi_min"] == "rad" and data["units"]["solver.time_s"] == "s"
    rc, out, _ = run(capsys, "design", ROOT / "problems/finger_spring_sizing.toml", "--print")
    assert rc == 0 and "DesignNLP" in out and "[50 N/m, 20000 N/m]" in out
    assert "deg" in out  # requirements in degrees
    rc, _, err = run(capsys, "design", ROOT / "problems/finger_spring_sizing.toml")
    assert rc == 2 and "--out" in err and err.count("\n") == 1


def test_design_experiment_units(capsys, tmp_path):
    rc, out, _ = run(capsys, "design-experiment", ROOT / "problems/finger_calibration.toml", "--out", tmp_path / "e")
    assert rc == 0
    assert "x_A" in out and " mm" in out and "target mcp" in out and " deg" in out
    data = json.loads((tmp_path / "e/experiment.json").read_text())
    names = data["parameters"]["designed"]
    assert names and all(data["units"][f"parameters.{n}"] == "m" for n in names)
    assert data["units"]["parameters"] == {n: "m" for n in names}  # the earlier form is kept


# ------------------------------------------------------------------ item 5: sweep


def test_one_axis_sweep_message_and_figures(capsys, tmp_path):
    out_dir = tmp_path / "sw"
    rc, out, _ = run(capsys, "sweep", ROOT / "urdf/index_finger_exo.urdf", "--axis", "exo_mcp:0deg:90deg:10",
                     "--out", out_dir)
    assert rc == 0
    assert "not swept" not in out
    mcp = next(line for line in out.splitlines() if line.strip().startswith("mcp"))
    assert "moves 0.0 deg .. " in mcp and "joint limit" in mcp
    assert "outside joint limits" in out and "pip" in out
    for f in ("sweep.csv", "outputs.png", "jacobian.png", "slices.png"):
        assert (out_dir / f).is_file(), f
    summary = json.loads((out_dir / "summary.json").read_text())
    lo, hi = summary["range_closed"]["mcp"]
    assert hi - lo > 0.5  # the closed points move mcp by tens of degrees
    assert summary["units"]["range_closed.mcp"] == "rad"


def test_closed_loop_json_units(capsys, tmp_path):
    rc, out, _ = run(capsys, "closed-loop", ROOT / "problems/cable_tension.toml", "--out", tmp_path / "c")
    assert rc == 0 and " N" in out
    data = json.loads((tmp_path / "c/result.json").read_text())
    assert data["units"]["tension_range_N"] == "N" and data["units"]["max_residual_solved_Nm"] == "N·m"
    assert "status" in data and "files" in data


def test_units_by_name_reads_the_key_suffixes():
    from exo_opt.control.report import units_by_name

    report = {"runs": {"a": {"mcp": {"rms_Nm": 1.0, "normalized_rms_percent": 2.0}, "samples": 3}},
              "bandwidth_hz": {"0.5": 3.0}, "duration_s": 1.0, "speed_rad_s": 2.0, "flags": {"x": 1}}
    u = units_by_name(report)
    assert u == {"runs.a.mcp.rms_Nm": "N·m", "runs.a.mcp.normalized_rms_percent": "%", "bandwidth_hz": "Hz",
                 "duration_s": "s", "speed_rad_s": "rad/s"}


def test_diagnosis_units_map_covers_effect_parameters_and_channels():
    from types import SimpleNamespace

    from exo_opt import effects as fx
    from exo_opt.calibration.parameters import ParameterDefault
    from exo_opt.diagnosis.report import units

    plant = SimpleNamespace(channels=["q", "tau"], channel_units={"q": "rad", "tau": "N m"},
                            nominal_defaults=lambda: [ParameterDefault("k", 1.0, 0.0, 2.0, 1.0, "N m/rad")])
    theta = {"k": 1.0, "backlash.c_r": 0.05, "backlash.c_l": -0.05}
    d = SimpleNamespace(plant=plant, final=SimpleNamespace(names=["backlash"], theta=theta),
                        timings={"search": 1.0, "solves": 3})
    u = units(d)
    for p in fx.effect_class("backlash").parameters:
        assert u[f"effects.backlash.{p.name}"] == "rad"
    assert u["rms_before.q"] == "rad" and u["rms_after.tau"] == "N·m" and u["noise_floor.tau"] == "N·m"
    assert u["nominal_parameters.k"] == "N·m/rad"
    assert u["timings_s.search"] == "s" and "timings_s.solves" not in u


def test_sweep_bar_on_a_terminal_only(tmp_path):
    """stderr a terminal: the bar is drawn there; stdout a pipe: result lines without frames."""
    import subprocess
    import sys

    master, slave = terminal()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "exo_opt.cli", "sweep", str(ROOT / "urdf/index_finger_exo.urdf"),
                             "--n", "9", "--out", str(tmp_path / "s")], stdout=subprocess.PIPE, stderr=slave,
                            env=env, text=True)
    os.close(slave)
    shown = b""
    while True:
        ready, _, _ = select.select([master], [], [], 120.0)
        if not ready:
            break
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the child closed its terminal
            break
        if not chunk:
            break
        shown += chunk
    out, _ = proc.communicate(timeout=120)
    os.close(master)
    assert proc.returncode == 0
    assert b"sweep:" in shown and b"\r" in shown
    assert "range of motion" in out and "\r" not in out and "\x1b[" not in out
