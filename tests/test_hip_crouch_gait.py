"""Hip assistance in simulated crouch gait (De Groof sec. II-G, Fig. 16: 16 N·m of extension
in LR + MidSt at 2 km/h): the crouch transformation of the walking recording, and the
closed-loop case of problems/hip_crouch_gait_assistance.toml."""

from __future__ import annotations

import json

import numpy as np
import pytest

from exo_opt.cli import main
from exo_opt.control.hip_gait import SEED_CROUCH_ASSISTANCE_NM
from exo_opt.human.gait_recording import GaitRecordingSpec, knee_range, synthesize

from conftest import PROBLEMS

CROUCH = PROBLEMS / "hip_crouch_gait_assistance.toml"


def test_crouch_transformation_of_the_recording():
    """Same seed and timing: the hip offset shifts the hip angle only; the knee offset scales
    the knee's share of the shank rate, ω_s = θ̇_hip − s θ̇_knee with s = (range − Δ_k)/range,
    θ̇_knee recovered from the normal recording as θ̇_hip − ω_s."""
    base = dict(stride_time=1.5, strides=4, change_at=None, gyro_noise=0.0)
    normal = synthesize(GaitRecordingSpec(**base))
    hip_only = synthesize(GaitRecordingSpec(**base, hip_offset=np.radians(15.0)))
    assert np.allclose(hip_only.hip_angle - normal.hip_angle, np.radians(15.0), atol=1e-12)
    assert np.array_equal(hip_only.omega, normal.omega) and hip_only.events == normal.events
    crouch = synthesize(GaitRecordingSpec(**base, knee_offset=np.radians(25.0), hip_offset=np.radians(15.0)))
    lo, hi = knee_range()
    assert np.degrees(lo) == pytest.approx(5.0, abs=2.0) and np.degrees(hi) == pytest.approx(62.0, abs=3.0)
    s = (hi - lo - np.radians(25.0)) / (hi - lo)
    knee_rate = normal.hip_velocity - normal.omega_true
    assert np.allclose(crouch.omega_true, normal.hip_velocity - s * knee_rate, atol=1e-9)
    # a smaller knee range: the shank swings slower (peak rate down by a clearly visible amount)
    ratio = np.max(np.abs(crouch.omega_true)) / np.max(np.abs(normal.omega_true))
    assert 0.5 < ratio < 0.9
    assert crouch.events == normal.events and np.array_equal(crouch.phase, normal.phase)


def test_crouch_case_tracks_the_seeds_16_Nm_and_detects_the_events(tmp_path, capsys):
    text = CROUCH.read_text().replace("strides = 14", "strides = 7")
    p = tmp_path / "crouch.toml"
    p.write_text(text)
    rc = main(["closed-loop", str(p), "--out", str(tmp_path / "o"), "--no-progress"])
    out = capsys.readouterr().out
    assert rc == 0
    r = json.loads((tmp_path / "o" / "result.json").read_text())
    assert r["status"] == "ok" and r["recording"]["gait"] == "crouch"
    assert r["seed_assistance_Nm"] == SEED_CROUCH_ASSISTANCE_NM == 16.0
    units = r["units"]
    assert units["phase_error_rms"] == "% of the stride"
    assert {u for k, u in units.items() if k.endswith("mean_torque_Nm")} == {"N·m"}
    sc = r["schemes"]["extension 16 N m in LR + MidSt"]
    g = sc["gait_events"]
    # 7 strides x 7 phases after the first swing: most events found, none invented; the
    # detector's thresholds were set for normal gait and find MidSt about 0.1 s late here
    assert g["false"] == 0 and 35 <= g["detected"] <= 49 and g["missed"] <= 8
    assert 0.05 < sc["gait_event_errors_per_phase_s"]["MidSt"]["mean_error_s"] < 0.2
    assert abs(sc["gait_event_errors_per_phase_s"]["LR"]["mean_error_s"]) < 0.05
    a = sc["assistance"]
    assert a["setpoint_Nm"] == -16.0 and a["mean_torque_Nm"] == pytest.approx(-16.0, abs=0.3)
    assert 0.0 < a["tracking_error_rms_Nm"] < 0.5 and not sc["torque_bound_disabled"]
    assert "crouch gait" in out


def test_a_knee_offset_beyond_the_knee_range_is_a_one_line_error(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(CROUCH.read_text().replace('knee_offset = "25deg"', 'knee_offset = "80deg"'))
    rc = main(["closed-loop", str(p), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "knee_offset must be in [0," in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o" / "result.json").exists()
