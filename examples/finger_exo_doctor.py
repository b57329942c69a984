"""The model doctor on a loop model: the finger exoskeleton testbed with hidden joint effects.

Run ``python examples/finger_exo_doctor.py OUT_DIR``: it writes OUT_DIR/recording.csv (8 s of
urdf/index_finger_exo_testbed.urdf integrated with Pinocchio's constrained dynamics through its
two loops, PD-tracking a multi-sine, with 2 mN·m·s/rad viscous friction hidden on exo_mcp and a
1 mN·m passive torque on exo_pip; torque noise 0.2 mN·m), diagnoses it with
problems/finger_exo_diagnosis.toml and writes OUT_DIR/doctor/diagnosis.json and figures.

``python examples/finger_exo_doctor.py each`` instead diagnoses the clean recording and then
hides each joint effect alone (seed 2, same motion and noise) and prints what the doctor
names for it.

The singles-and-pairs study on this loop model is
``python examples/rigid_body_study.py --model finger_exo N_CLEAN N_EFFECT [OUT.json]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


# the reference stays within 2 × amplitude of the centre: exo_mcp in [-0.45, 0.55] rad, exo_pip in
# [-0.15, 0.85] rad, inside the loops' reach (exo_mcp < 0.69 rad, less when exo_pip < 0)
EXCITATION = dict(amplitude=0.25, centre=(0.05, 0.35), f_min=0.3, f_max=2.0, kp=0.05, kd=1e-3)
NOISE = dict(duration=8.0, torque_noise=2e-4, position_noise=2e-5, velocity_noise=1e-3)


def simulate(hidden: dict, seed: int = 2):
    """8 s of the testbed with ``hidden`` effects; the testbed's inertias are 1e-5..1e-4 kg·m²,
    so the PD gains and the noise are scaled to them."""
    from exo_opt.diagnosis.rigid_body_sim import Excitation, simulate_recording
    from exo_opt.problems import load_problem

    problem = load_problem(ROOT / "problems" / "finger_exo_diagnosis.toml")
    rec = simulate_recording(str(problem.model_path), problem.joints, hidden, excitation=Excitation(**EXCITATION),
                             seed=seed, **NOISE)
    return problem, rec


def record(out_dir: str | Path, seed: int = 2) -> Path:
    from exo_opt import effects as fx
    from exo_opt.signals.recording import Recording, write_csv

    hidden = {"exo_mcp": [fx.create("viscous_friction", coefficient=2e-3)],
              "exo_pip": [fx.create("torque_offset", torque=1e-3)]}
    _, rec = simulate(hidden, seed)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "recording.csv"
    write_csv(path, Recording(rec.columns, rec.source))
    return path


def each() -> None:
    from exo_opt import effects as fx

    problem, rec = simulate({})
    d = problem.diagnose(rec, problem.model([]), seed=0)
    print(f"hidden nothing -> {[(e['joint'], e['name'], e['parameters']) for e in d.effects()]} [{d.verdict}]",
          flush=True)
    for joint, effect in [("exo_mcp", fx.create("viscous_friction", coefficient=2e-3)),
                          ("exo_pip", fx.create("torque_offset", torque=1e-3)),
                          ("exo_pip", fx.create("actuator_inertia", inertia=1e-5)),
                          ("exo_mcp", fx.create("time_delay", delay=0.008)),
                          ("exo_mcp", fx.create("joint_coulomb_friction", torque=1e-3))]:
        problem, rec = simulate({joint: [effect]})
        d = problem.diagnose(rec, problem.model([]), seed=0)
        named = [(e["joint"], e["name"], e["parameters"]) for e in d.effects()]
        print(f"hidden {joint}: {effect!r} -> {named} [{d.verdict}]", flush=True)


if __name__ == "__main__":
    from exo_opt.cli import main

    if len(sys.argv) > 1 and sys.argv[1] == "each":
        each()
        sys.exit(0)
    out = sys.argv[1] if len(sys.argv) > 1 else "out/finger_exo"
    data = record(out)
    sys.exit(main(["diagnose", str(ROOT / "problems" / "finger_exo_diagnosis.toml"), "--data", str(data),
                   "--out", str(Path(out) / "doctor")]))
