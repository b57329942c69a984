"""Measured study of the rigid-body doctor on forward-simulated recordings.

``python examples/rigid_body_study.py N_CLEAN N_EFFECT [OUT.json [SEED0]]`` simulates the two-joint
chain of urdf/arm_3dof.urdf (shoulder_pitch, elbow; Pinocchio ABA integration, exact friction
sign, rotor inertia as armature, 20 mN·m torque noise) N_CLEAN times with no effect and
N_EFFECT times with hidden joint effects (each single effect and the friction / offset+inertia
pairs in turn, on alternating joints, magnitudes drawn 0.75–1.25 × a reference), diagnoses
each, and counts: recordings with any named effect among the clean ones; joints whose named
set equals the hidden set; true values inside the reported 95 % intervals.

``--model finger_exo`` (first argument) runs the same study on the loop model instead: the finger
exoskeleton testbed of examples/finger_exo_doctor.py (urdf/index_finger_exo_testbed.urdf through its
two loops, joints exo_mcp and exo_pip, the problem file problems/finger_exo_diagnosis.toml, 0.2 mN·m
torque noise), with magnitudes scaled to its 1e-5..1e-4 kg·m² inertias.

``python examples/rigid_body_study.py spread N`` hides each single effect at its reference
magnitude on the first joint in N recordings (noise and excitation seeds 500…) and prints, per
effect, the mean bias of the estimate, its spread against the mean reported standard error (a
ratio above 1: the intervals are too narrow), the RMS of (estimate − truth)/s.e. and the count
of truths inside the 95 % intervals.

``--set KEY=VALUE`` (repeatable, before the other arguments) sets a ``[settings]`` key of the
diagnosis problem for every recording, e.g. ``--set covariance=ar1`` (the AR(1)-scaled
Gauss–Newton errors the doctor reported before the sandwich ones), ``--set filter_torque=true``
or ``--set testable_chi2=25`` (numbers are read as numbers).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODELS = {
    "arm": {"joints": ["shoulder_pitch", "elbow"],
            "reference": {"viscous_friction": ("coefficient", 0.05), "joint_coulomb_friction": ("torque", 0.08),
                          "torque_offset": ("torque", 0.06), "actuator_inertia": ("inertia", 0.02),
                          "time_delay": ("delay", 0.008)}},
    "finger_exo": {"joints": ["exo_mcp", "exo_pip"],
                   "reference": {"viscous_friction": ("coefficient", 2e-3), "joint_coulomb_friction": ("torque", 1e-3),
                                 "torque_offset": ("torque", 1e-3), "actuator_inertia": ("inertia", 1e-5),
                                 "time_delay": ("delay", 0.008)}},
}
MODEL = "arm"
JOINTS = MODELS[MODEL]["joints"]
REFERENCE = MODELS[MODEL]["reference"]


SETTINGS: dict = {}


def use_model(name: str) -> None:
    """Select the study's model (``arm`` or ``finger_exo``)."""
    global MODEL, JOINTS, REFERENCE
    if name not in MODELS:
        raise SystemExit(f"unknown model '{name}' (valid: {', '.join(MODELS)})")
    MODEL, JOINTS, REFERENCE = name, MODELS[name]["joints"], MODELS[name]["reference"]
def parse_value(text: str):
    """A ``--set`` value: true / false, a number, else the text."""
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


SETS = [["viscous_friction"], ["joint_coulomb_friction"], ["torque_offset"], ["actuator_inertia"], ["time_delay"],
        ["viscous_friction", "joint_coulomb_friction"], ["torque_offset", "actuator_inertia"]]


def diagnose(hidden: dict, seed: int):
    if MODEL == "finger_exo":
        sys.path.insert(0, str(ROOT / "examples"))
        from finger_exo_doctor import simulate

        from exo_opt.config import read_toml
        from exo_opt.diagnosis.rigid_body_problem import load

        problem, rec = simulate(hidden, seed)
        if SETTINGS:
            path = ROOT / "problems" / "finger_exo_diagnosis.toml"
            table = read_toml(path)
            table["settings"] = {**table.get("settings", {}), **SETTINGS}
            problem = load(path, table)
        return problem.diagnose(rec, problem.model([]), seed=0)
    from exo_opt.diagnosis.rigid_body_problem import load
    from exo_opt.diagnosis.rigid_body_sim import problem_table, simulate_recording

    urdf = str(ROOT / "urdf" / "arm_3dof.urdf")
    rec = simulate_recording(urdf, JOINTS, hidden, seed=seed)
    pr = load(Path("simulated.toml"), problem_table(urdf, JOINTS, **SETTINGS))
    return pr.diagnose(rec, pr.model([]))


def study(n_clean: int, n_effect: int, seed0: int = 1000, log=None) -> dict:
    """Clean and hidden-effect recordings, diagnosed (module docstring). A recording whose
    motion leaves the loop closure's reach (the closure does not converge at a sample: the
    multi-sine drives the finger testbed past its workspace boundary for some seeds) is
    counted under ``skipped`` with the reason, not diagnosed."""
    from exo_opt import effects as fx
    from exo_opt.diagnosis.rigid_body_problem import word
    from exo_opt.errors import ClosureDidNotConverge

    out = {"clean": [], "effects": [], "skipped": []}

    def run(hidden, seed):
        try:
            return diagnose(hidden, seed)
        except ClosureDidNotConverge as exc:
            out["skipped"].append({"seed": seed, "reason": str(exc)})
            if log:
                log(f"seed {seed} skipped: {exc}")
            return None

    for k in range(n_clean):
        d = run({}, seed0 + k)
        if d is None:
            continue
        out["clean"].append(sorted(f"{e['joint']}:{e['name']}" for e in d.effects()))
        if log:
            log(f"clean {k}: {out['clean'][-1]}")
    rng = np.random.default_rng(seed0)
    for k in range(n_effect):
        names = SETS[k % len(SETS)]
        joint = JOINTS[(k // len(SETS)) % 2]
        hidden = {joint: [fx.create(n, **{REFERENCE[n][0]: REFERENCE[n][1] * rng.uniform(0.75, 1.25)}) for n in names]}
        d = run(hidden, seed0 + 10_000 + k)
        if d is None:
            continue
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
        "estimates_inside_95": sum(x["inside_95"] for x in e), "estimates": sum(x["estimates"] for x in e),
        "skipped": len(out["skipped"])}
    return out


def spread(n: int, log=print) -> dict:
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
            d = diagnose({JOINTS[0]: [fx.create(name, **{p: val})]}, 500 + s)
            e = [e for e in d.effects() if e["joint"] == JOINTS[0] and e["effect"] == name]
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
    while len(sys.argv) > 2 and sys.argv[1] in ("--model", "--set"):
        if sys.argv[1] == "--model":
            use_model(sys.argv[2])
        else:
            key, _, value = sys.argv[2].partition("=")
            SETTINGS[key] = parse_value(value)
        del sys.argv[1:3]
    if len(sys.argv) > 1 and sys.argv[1] == "spread":
        spread(int(sys.argv[2]) if len(sys.argv) > 2 else 8)
        sys.exit(0)
    n_clean = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    n_eff = int(sys.argv[2]) if len(sys.argv) > 2 else 14
    t0 = time.perf_counter()
    seed0 = int(sys.argv[4]) if len(sys.argv) > 4 else 1000
    res = study(n_clean, n_eff, seed0, log=lambda m: print(m, flush=True))
    res["summary"]["wall_s"] = time.perf_counter() - t0
    print(json.dumps(res["summary"], indent=1))
    if len(sys.argv) > 3:
        Path(sys.argv[3]).write_text(json.dumps(res, indent=1))
