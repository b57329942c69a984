"""Rigid-body model-doctor benchmark on a real recording (target: ≤ 20 s for the 8 k-sample,
8-joint TIAGo run).

* ``diagnosis_rigid_body_tiago``: the whole doctor (conditioning, inverse dynamics, per-joint
  workflow with out-of-sample acceptance, backward pass, confounders; no figures) on the
  TIAGo identification recording (FIGAROH examples, Apache-2.0; the development copy in
  ../shared/data/real/tiago, skipped when absent). Baseline: what a FIGAROH user runs on
  the same conditioned data — per joint, one numpy least-squares fit of viscous + Coulomb
  friction + offset on the rigid-body residual (no selection, no out-of-sample test). The
  info reports both RMS ratios (after/before) per joint, the effects named per joint, the
  joints reported untestable and the doctor's CPU time (the wall time counts other loads on
  a shared machine).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from exo_opt.bench import BenchCase, Goal
from exo_opt.data import bundled, development_recording

def _data_dir() -> Path | None:
    """The real TIAGo run (a development recording), None where there is none."""
    effort = development_recording("real/tiago/effort.csv")
    return effort.parent if effort is not None else None


def _least_squares_baseline(problem, crec) -> dict:
    """Per-joint numpy least squares of [q̇, sign q̇, 1] on τ − τ_rb; RMS after/before."""
    from exo_opt.diagnosis.rigid_body import rigid_column, velocity_column

    out = {}
    for j in problem.joints:
        y = crec[problem.columns["torque"][j]] - crec[rigid_column(j)]
        v = crec[velocity_column(j)]
        X = np.column_stack([v, np.sign(v), np.ones_like(v)])
        b = np.linalg.lstsq(X, y, rcond=None)[0]
        out[j] = float(np.sqrt(np.mean((y - X @ b) ** 2)) / np.sqrt(np.mean(y ** 2)))
    return out


def _case_tiago(data: Path):
    def setup():
        from exo_opt.problems import load_problem

        problem = load_problem(bundled("problems/tiago_arm_diagnosis.toml"))
        files = [data / "position.csv", data / "velocity.csv", data / "effort.csv"]
        model = problem.model(files)
        rec = problem.read(files)
        crec, _ = problem.condition(rec, model)
        box = {}

        import time

        def run_exo():
            c0 = time.process_time()
            box["d"] = problem.diagnose(problem.read(files), model)
            info["exo_opt_cpu_s"] = round(time.process_time() - c0, 2)  # last timed call (wall time shares the cores)

        def run_base():
            r = problem.read(files)
            c, _ = problem.condition(r, model)
            box["ls"] = _least_squares_baseline(problem, c)

        info = {"samples": len(crec), "joints": len(problem.joints)}

        def facts():                 # from the timed calls (each side runs once)
            j = box["d"].to_json()
            info.update({
                "rms_ratio_doctor": {k: round(j["rms_after"][k] / j["rms_before"][k], 3) for k in j["rms_after"]},
                "rms_ratio_least_squares": {k: round(v, 3) for k, v in box["ls"].items()},
                "named": {k: sorted(e["name"] for e in j["effects"] if e["joint"] == k) for k in j["rms_after"]},
                "untestable_joints": [u["joint"] for u in j["untested"] if "effect" not in u]})

        def run_base_facts():
            run_base()
            facts()

        return run_exo, run_base_facts, info

    return setup


def cases(quick: bool) -> list[BenchCase]:
    data = _data_dir()
    if data is None:
        return []
    return [BenchCase("diagnosis_rigid_body_tiago", "per-joint numpy least squares of friction + offset (FIGAROH)",
                      _case_tiago(data), repeats=1, goal=Goal(max_s=20.0),
                      warmup=not quick)]   # quick: the doctor runs once (its facts come from the timed calls)
