"""The bench's pass/fail judgement, summary line and JSON fields (tiny synthetic cases; no
timing is asserted)."""

from __future__ import annotations

import json

import pytest

from exo_opt.bench import BenchCase, Goal, fmt_time, machine_load, run_case
from exo_opt.cli.bench import summary


def test_goal_judges_time_ratio_and_checks():
    g = Goal(max_s=2e-6, min_ratio=1.5)
    assert g.evaluate(1e-6, 2.0, {}) == (True, [])
    ok, why = g.evaluate(3e-6, 1.2, {})
    assert not ok and len(why) == 2 and "3.00 µs > 2.00 µs" in why[0] and "1.20 < 1.5" in why[1]
    ok, why = Goal(min_ratio=2).evaluate(1.0, None, {})
    assert not ok and why == ["no ratio"]
    c = Goal(check=lambda i: i["rate"] <= 0.05, check_text="rate ≤ 5 %")
    assert c.evaluate(1.0, None, {"rate": 0.01})[0]
    assert not c.evaluate(1.0, None, {"rate": 0.2})[0]
    assert not c.evaluate(1.0, None, {})[0]          # a missing fact is a miss, not a crash
    assert g.text() == "≤ 2.00 µs, ratio ≥ 1.5"


def test_run_case_reports_target_met_difference_and_load():
    def setup():
        return (lambda: sum(range(10))), (lambda: sum(range(2000))), {"max_diff": "0 N", "n": 3}

    r = run_case(BenchCase("toy", "python sum", setup, repeats=3, goal=Goal(min_ratio=1e-9)))
    assert r["met"] is True and r["target"] == "ratio ≥ 1e-09"
    assert r["max_diff"] == "0 N" and "max_diff" not in r["info"] and r["info"]["n"] == 3
    assert r["ratio"] == pytest.approx(r["baseline_s"] / r["exo_opt_s"])
    assert set(r) >= {"name", "exo_opt_s", "baseline", "baseline_s", "ratio", "target", "met"}
    json.dumps(r)
    r = run_case(BenchCase("toy2", "-", lambda: ((lambda: None), None, {}), repeats=2))
    assert r["met"] is None and r["ratio"] is None and r["baseline_s"] is None


def test_summary_names_what_falls_short():
    rows = [{"name": "a", "met": True, "short_by": []}, {"name": "b", "met": False, "short_by": ["ratio 1.0 < 2"]},
            {"name": "c", "met": None, "short_by": []}]
    assert summary(rows) == "1 of 2 targets missed: b (ratio 1.0 < 2)"
    assert summary(rows[:1]) == "all 1 targets met"


def test_machine_load_and_time_format():
    m = machine_load()
    assert m["cores"] >= 1 and (m["load_average"] is None or len(m["load_average"]) == 3)
    assert fmt_time(1.5e-6) == "1.50 µs" and fmt_time(2.5e-3) == "2.50 ms" and fmt_time(3.0) == "3.00 s"


def test_unknown_case_name_is_a_one_line_error(capsys):
    from exo_opt.cli import main

    code = main(["bench", "--only", "no_such_case_*", "--no-progress"])
    err = capsys.readouterr().err
    assert code != 0 and "no bench case matches" in err and "Traceback" not in err


def test_warmup_off_times_each_side_exactly_repeats_times_and_wall_time_is_reported():
    calls = {"exo": 0, "base": 0}

    def setup():
        def exo():
            calls["exo"] += 1

        def base():
            calls["base"] += 1
        return exo, base, {}

    r = run_case(BenchCase("toy3", "-", setup, repeats=2, warmup=False))
    assert calls == {"exo": 2, "base": 2}
    assert r["wall_s"] >= 0.0
    calls.update(exo=0, base=0)
    run_case(BenchCase("toy4", "-", setup, repeats=2))
    assert calls == {"exo": 3, "base": 3}                 # one untimed warm-up each


def test_quick_mode_judges_every_target_or_says_it_does_not():
    """Every case with a target in a full run is judged in quick mode too, or its target
    says that the quick sample does not judge it (never skipped silently)."""
    from exo_opt.bench import discover

    full, quick = discover(quick=False), discover(quick=True)
    assert len(full) == len(quick)
    for f, q in zip(full, quick):
        if f.goal is not None and q.goal is None:
            assert "not judged in quick mode" in q.target, q.name
