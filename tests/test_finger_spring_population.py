"""Population-robust finger SEA spring sizing (exo_opt.design.finger_spring_population): the
robust NLP against the closed-form feasible intervals, the served check against the same
intervals, a small CLI run (robust design serves more fresh wearers than the single-hand
one), unreachable wearers, bad input."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from exo_opt.cli import main
from exo_opt.design.finger_spring import JOINTS
from exo_opt.design.finger_spring_population import DemandTask
from exo_opt.problems import load_problem

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "problems" / "finger_population_spring_sizing.toml"


def problem_file(tmp_path, name="pop.toml", **subs) -> Path:
    """The shipped problem with the model path made absolute and the first line of each key replaced."""
    text = SHIPPED.read_text().replace('model = "../urdf/index_finger_exo.urdf"',
                                       f'model = "{ROOT / "urdf" / "index_finger_exo.urdf"}"')
    for key, value in subs.items():
        lines = [ln for ln in text.splitlines() if ln.split("=")[0].strip() == key]
        assert lines, key
        text = text.replace(lines[0], f"{key} = {value}", 1)
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def problem():
    return load_problem(SHIPPED, command="design")


def closed_form_interval(problem, peak: float) -> tuple[float, float]:
    """[k_lo, k_hi] [N/m] of one joint at peak torque [N·m]: range and travel give the lower
    bound, resolution the upper one (φ = τ/(2 k r_s r_m), d = τ/(2 k r_s))."""
    s = problem.sea
    lo = max(peak / (2 * s.r_s * s.r_m * s.phi_max), peak / (2 * s.r_s * s.max_deflection))
    return lo, peak / (2 * s.r_s * s.r_m * s.phi_min)


def test_robust_rates_are_the_stiffest_every_scenario_wearer_allows(problem):
    """The objective falls with k, so the optimum is min_w k_hi(w) per joint (if ≥ max_w k_lo);
    the same for worst-case/chance (min max f_w) and expected (min mean f_w)."""
    pop = problem.population.sample(4, seed=[3, 0])
    peaks = np.array([problem.wearer_demand(w)["peak"] for w in pop.wearers()])
    assert peaks.shape == (4, 2) and np.ptp(peaks[:, 0]) > 1e-3  # wearers differ by > 1 N·mm
    for form in ("chance", "expected"):
        sol = problem.solve_robust(peaks, form)
        assert sol.status == "optimal"
        for i, j in enumerate(JOINTS):
            k_hi = min(closed_form_interval(problem, p)[1] for p in peaks[:, i])
            assert sol.design[f"k_{j}"] == pytest.approx(k_hi, rel=1e-6)
    # the wearer with the smallest demand limits the design (resolution at both joints)
    limiting = int(np.argmin(peaks[:, 0]))
    assert sol.active[limiting] == ["resolution_MCP", "resolution_PIP"]
    assert all(not a for w, a in enumerate(sol.active) if w != limiting)
    # the single-hand design equals the existing single-wearer sizing (the nominal hand)
    nominal = problem.solve_robust(np.array([problem.torque_demand().peak]), "worst_case")
    single = problem.nlp.solve()
    for j in JOINTS:
        assert nominal.design[f"k_{j}"] == pytest.approx(single.x[f"k_{j}"], rel=1e-6)


def test_served_check_agrees_with_the_closed_form_intervals(problem):
    peaks = [[0.180, 0.0515], [0.186, 0.0530], [0.150, 0.0520], [0.60, 0.150]]
    designs = [{"k_MCP": 4300.0, "k_PIP": 1230.0}, {"k_MCP": 2816.0, "k_PIP": 744.0}, {"k_MCP": 8000.0, "k_PIP": 300.0}]
    seen = set()
    for d in designs:
        for pk in peaks:
            rec = problem.check_wearer(d, {"peak": pk})
            ok = all(lo <= d[f"k_{j}"] <= hi for j, (lo, hi) in
                     zip(JOINTS, (closed_form_interval(problem, p) for p in pk)))
            assert rec["served"] == ok
            seen.add(rec["served"])
    assert seen == {True, False}
    assert problem.check_wearer(designs[0], {"peak": None})["reason"] == "unreachable"


def test_small_run_robust_design_serves_more_fresh_wearers(tmp_path, capsys):
    """Worst case over the population box (its vertices and centre: the longest finger is a
    scenario wearer) against the single nominal hand, on 24 fresh wearers."""
    out = tmp_path / "out"
    rc = main(["design", str(problem_file(tmp_path, formulation='"worst_case"')), "--verify", "24", "--seed", "2",
               "--workers", "1", "--no-progress", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    r = json.loads((out / "result.json").read_text())
    assert r["status"] == "optimal" and set(r["parameters"]) == {"k_MCP", "k_PIP"}
    assert r["units"]["k_MCP"] == "N/m" and r["verification"]["wearers"] == 24
    sf, nf = r["served_fraction"], r["nominal_served_fraction"]
    # robust rates are softer than the single-hand ones: they keep the motor angle ≥ φ_min for
    # the lighter-demand (longer) fingers the single-hand springs are too stiff for
    for j in JOINTS:
        assert r["parameters"][f"k_{j}"] < r["nominal_parameters"][f"k_{j}"]
    assert r["population"]["scenarios"] == 5 and r["population"]["unreachable_scenarios"] == 0
    assert sf == 1.0 and 0.3 <= nf < 1.0  # the box contains every fresh wearer
    assert set(r["verification"]["nominal"]) <= {"served", "resolution"}
    assert (out / "population_coverage.png").exists() and r["figures"] == ["population_coverage.png"]
    assert "served on 24 fresh wearers: robust 100.0 %" in capsys.readouterr().out


def test_picklable_demand_task_gives_the_in_process_demand(problem):
    task = pickle.loads(pickle.dumps(DemandTask(str(SHIPPED.resolve()))))
    w = {"l_AH": 0.043}
    assert task(w)["peak"] == pytest.approx(problem.wearer_demand(w)["peak"], rel=1e-9)


def test_a_wearer_the_device_cannot_fit_is_unreachable_not_an_error(tmp_path):
    # the single-wearer file's larger MCP motion (5-45 deg) drives the exo PIP joint past its
    # 1.6 rad limit for long proximal phalanges
    p = load_problem(problem_file(tmp_path, mean="0.44", amplitude="0.35"), command="design")
    assert p.wearer_demand({"l_AH": 0.045})["reason"] == "ok"
    d = p.wearer_demand({"l_AH": 0.051})
    assert d["peak"] is None and d["reason"] == "unreachable" and "exo_pip" in d["message"]


@pytest.mark.parametrize("subs, message", [
    ({"fraction": "1.2"}, "fraction must be in (0, 1)"),
    ({"size": "[0.7, 1.02]"}, "outside the anthropometric data"),
    ({"size": "[0.95, 1.1]"}, "outside the model's 38.0–52.0 mm"),
    ({"formulation": '"minimax"'}, "formulation 'minimax' unknown"),
    ({"threads": "2\ntorque_max = 1.5"}, "torque_max"),
    ({"finger": '{ l_XY = "proximal" }'}, "l_XY"),
])
def test_bad_problem_files_are_one_line_errors(tmp_path, capsys, subs, message):
    rc = main(["design", str(problem_file(tmp_path, **subs)), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "out" / "result.json").exists()


def test_bad_command_lines_are_one_line_errors(tmp_path, capsys):
    rc = main(["design", str(SHIPPED), "--population", "2", "--dask", "tcp://127.0.0.1:9", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in err and len(err.splitlines()) == 1
    rc = main(["design", str(SHIPPED), "--population", "0", "--out", str(tmp_path / "o")])
    assert rc == 2 and "--population must be >= 1" in capsys.readouterr().err
    assert not (tmp_path / "o" / "result.json").exists()
