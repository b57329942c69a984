"""Closed-loop result writer (exo_opt.control.report): result.json last, with status and a
units map derived from the report's keys."""

from __future__ import annotations

import json

import numpy as np

from exo_opt.control.report import ClosedLoopResult, units_by_name


def test_units_come_from_key_suffixes_at_any_depth():
    rep = {"peak_torque_Nm": 1.0, "runs": {"a": {"rise_time_s": 0.1, "peak_power_W": 3.0,
                                                  "overshoot_percent": 2.0, "phase_error_rms": 1.0}},
           "spectral_radius": 0.5, "s": 1}
    u = units_by_name(rep)
    assert u == {"peak_torque_Nm": "N·m", "runs.a.rise_time_s": "s", "runs.a.peak_power_W": "W",
                 "runs.a.overshoot_percent": "%"}


def test_result_json_is_written_last_with_status_units_and_files(tmp_path):
    res = ClosedLoopResult({"rms_Nm": 0.5}, {"series": {"t": np.arange(3.0), "tau": np.zeros(3)}}, [], ["line"],
                           units={"t": "s"})
    res.write(tmp_path)
    rep = json.loads((tmp_path / "result.json").read_text())
    assert rep["status"] == "ok" and rep["rms_Nm"] == 0.5 and rep["units"] == {"rms_Nm": "N·m", "t": "s"}
    assert rep["files"] == [str(tmp_path / "series.csv"), str(tmp_path / "result.json")]
    assert not (tmp_path / "closed_loop.json").exists()
