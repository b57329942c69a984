"""Measured study of the rigid-body doctor on forward-simulated recordings.

``python examples/rigid_body_study.py N_CLEAN N_EFFECT [OUT.json [SEED0 [COVARIANCE]]]`` simulates the two-joint
chain of urdf/arm_3dof.urdf (shoulder_pitch, elbow; Pinocchio ABA integration, exact friction
sign, rotor inertia as armature, 20 mN·m torque noise) N_CLEAN times with no effect and
N_EFFECT times with hidden joint effects (each single effect and the friction / offset+inertia
pairs in turn, on alternating joints, magnitudes drawn 0.75–1.25 × a reference), diagnoses
each, and counts: recordings with any named effect among the clean ones; joints whose named
set equals the hidden set; true values inside the reported 95 % intervals.

``python examples/rigid_body_study.py spread N [COVARIANCE]`` hides each single effect at its
reference magnitude on shoulder_pitch in N recordings (noise and excitation seeds 500…) and
prints, per effect, the mean bias of the estimate, its spread against the mean reported
standard error (a ratio above 1: the intervals are too narrow), the RMS of
(estimate − truth)/s.e. and the count of truths inside the 95 % intervals.

COVARIANCE (``FitSettings.covariance``): "sandwich" (default) or "ar1" (the scaled
Gauss–Newton errors the doctor reported before, for comparison).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
JOINTS = ["shoulder_pitch", "elbow"]
REFERENCE = {"viscous_friction": ("coefficient", 0.05), "joint_coulomb_friction": ("torque", 0.08),
             "torque_offset": ("torque", 0.06), "actuator_inertia": ("inertia", 0.02), "time_delay": ("delay", 0.008)}
SETS = [["viscous_friction"], ["joint_coulomb_friction"], ["torque_offset"], ["actuator_inertia"], ["time_delay"],
        ["viscous_friction", "joint_coulomb_friction"], ["torque_offset", "actuator_inertia"]]


def diagnose(hidden: dict, seed: int, covariance: str = "sandwich"):
    from exo_opt.diagnosis.rigid_body_problem import load
    from exo_opt.diagnosis.rigid_body_sim import problem_table, simulate_recording

    urdf = str(ROOT / "urdf" / "arm_3dof.urdf")
    rec = simulate_recording(urdf, JOINTS, hidden, seed=seed)
    pr = load(Path("simulated.toml"), problem_table(urdf, JOINTS, covariance=covariance))
    return pr.diagnose(rec, pr.model([]))


def study(n_clean: int, n_effect: int, seed0: int = 1000, log=None, covariance: str = "sandwich") -> dict:
    from exo_opt import effects as fx
    from exo_opt.diagnosis.rigid_body_problem import word

    out = {"clean": [], "effects": []}
    for k in range(n_clean):
        d = diagnose({}, seed0 + k, covariance)
        out["clean"].append(sorted(f"{e['joint']}:{e['name']}" for e in d.effects()))
        if log:
            log(f"clean {k}: {out['clean'][-1]}")
    rng = np.random.default_rng(seed0)
    for k in range(n_effect):
        names = SETS[k % len(SETS)]
        joint = JOINTS[(k // len(SETS)) % 2]
        hidden = {joint: [fx.create(n, **{REFERENCE[n][0]: REFERENCE[n][1] * rng.uniform(0.75, 1.25)}) for n in names]}
        d = diagnose(hidden, seed0 + 10_000 + k, covariance)
        named = {j: sorted(e["name"] for e in d.effects() if e["joint"] == j) for j in JOINTS}
        want = {j: sorted(word(e.name) for e in hidden.get(j, [])) for j in JOINTS}
        inside, total = 0, 0
        for e in d.effects():
            truth = next((h for h in hidden.get(e["joint"], []) if h.name == e["effect"]), None)
            if truth is None:
                continue
            for p, (lo, hi) in e["interval_95"].items():
                total += 1
                inside += int(lo <= truth.values[p] <= hi)
        out["effects"].append({"hidden": {j: [repr(e) for e in v] for j, v in hidden.items()}, "named": named,
                               "exact": named == want, "inside_95": inside, "estimates": total})
        if log:
            log(f"effects {k}: {out['effects'][-1]}")
    c = out["clean"]
    e = out["effects"]
    out["summary"] = {
        "clean_recordings": len(c), "clean_with_no_effect": sum(1 for x in c if not x),
        "effect_recordings": len(e), "exact_set": sum(1 for x in e if x["exact"]),
        "estimates_inside_95": sum(x["inside_95"] for x in e), "estimates": sum(x["estimates"] for x in e)}
    return out


def spread(n: int, log=print, covariance: str = "sandwich") -> dict:
    """Per single effect over n recordings: mean relative bias [%], std(estimates) / mean(s.e.),
    RMS of (estimate − truth)/s.e. (1 for honest errors; it weighs every recording alike, where
    the spread ratio is led by the recordings with the widest errors) and how many truths lie
    inside estimate ± 1.96 s.e."""
    from exo_opt import effects as fx

    out = {}
    for name in ("actuator_inertia", "time_delay", "joint_coulomb_friction", "viscous_friction", "torque_offset"):
        p, val = REFERENCE[name]
        est, se = [], []
        for s in range(n):
            d = diagnose({"shoulder_pitch": [fx.create(name, **{p: val})]}, 500 + s, covariance)
            e = [e for e in d.effects() if e["joint"] == "shoulder_pitch" and e["effect"] == name]
            if e:
                est.append(e[0]["parameters"][p])
                se.append(e[0]["standard_errors"][p])
        est, se = np.array(est), np.array(se)
        z = (est - val) / se
        out[name] = {"named": len(est), "bias_percent": float(100 * (est.mean() - val) / val),
                     "spread_over_se": float(est.std(ddof=1) / se.mean()), "rms_z": float(np.sqrt(np.mean(z ** 2))),
                     "inside_95": int(np.sum(np.abs(z) <= 1.96))}
        log(f"{name}: named {len(est)}/{n}, mean bias {out[name]['bias_percent']:+.2f} %, "
            f"spread / reported s.e. {out[name]['spread_over_se']:.2f}, RMS (estimate − truth)/s.e. "
            f"{out[name]['rms_z']:.2f}, {out[name]['inside_95']}/{len(est)} inside the 95 % interval")
    return out


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "spread":
        spread(int(sys.argv[2]) if len(sys.argv) > 2 else 8, covariance=sys.argv[3] if len(sys.argv) > 3 else "sandwich")
        sys.exit(0)
    n_clean = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    n_eff = int(sys.argv[2]) if len(sys.argv) > 2 else 14
    t0 = time.perf_counter()
    seed0 = int(sys.argv[4]) if len(sys.argv) > 4 else 1000
    cov = sys.argv[5] if len(sys.argv) > 5 else "sandwich"
    res = study(n_clean, n_eff, seed0, log=lambda m: print(m, flush=True), covariance=cov)
    res["summary"]["wall_s"] = time.perf_counter() - t0
    print(json.dumps(res["summary"], indent=1))
    if len(sys.argv) > 3:
        Path(sys.argv[3]).write_text(json.dumps(res, indent=1))
