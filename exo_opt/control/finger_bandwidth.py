"""Torque bandwidth of the finger exoskeleton's Bowden-cable SEAs on a locked-joint rig
(Agarwal 2015 sec. 7.1.3 / 8.1.3, Fig. 12).

The seed fixes the exoskeleton joint to a load cell, commands a linear chirp torque (its
eq. 16) through the SEA torque controller (eq. 7-8) and reads a −3 dB bandwidth "of over
2.5 Hz" from the magnitude of the measured response; an identified second-order model fits
the data by 85.06 %. Here the same experiment runs on the models: the exoskeleton-joint torque
controller of the problem (:func:`~exo_opt.control.finger.exo_torque_program`, the same SEA
models, gains and limits) with each joint locked at its motor-zero angle (q = q0); the rig is

    φ̇ = (φ_cmd − φ)/t_m                       (motor position servo)
    q̃ = play(α φ; α c_r, α c_l)                 (Bowden-cable backlash, Yun eq. 5)
    τ = k_s (q̃ − (q − q0)) = k_s q̃              (load-cell torque, locked joint)

with the motor servo integrated exactly over sub-steps and the play updated after each.
One joint is excited at a time (the other held at zero torque).
"""

from __future__ import annotations

import numpy as np

from exo_opt.control.bandwidth import fit_second_order
from exo_opt.signals.excitation import Chirp
from exo_opt.signals.metrics import frequency_response
from exo_opt.control.program import PythonStep, StepProgram

#: Agarwal 2015 sec. 8.1.3: bandwidth "of over 2.5 Hz" [Hz] and the second-order fit [%]
SEED_BANDWIDTH_MIN_HZ = 2.5
SEED_FIT_PERCENT = 85.06


def locked_sea_chirp(program: StepProgram, seas, zero_angles, joint: int, chirp: Chirp, dt: float,
                     motor_time_constant: float = 0.005, substeps: int = 8) -> dict:
    """Run ``chirp`` on SEA ``joint`` of the exoskeleton-joint controller ``program`` with all
    joints locked at ``zero_angles`` [rad]. Returns t [s], tau_d, tau [N·m] of that joint and
    the motor angle commands phi_cmd [rad] (all joints)."""
    n = len(seas)
    ctrl = PythonStep(program)
    sl = {k: program.outputs.slice(k) for k in program.outputs.names}
    N = int(round(chirp.duration / dt))
    t = np.arange(N) * dt
    alpha = np.array([s.alpha for s in seas])
    ks = np.array([s.rotational_stiffness for s in seas])
    c_r = np.array([s.c_r for s in seas])
    c_l = np.array([s.c_l for s in seas])
    phi, qt = np.zeros(n), np.zeros(n)
    q_a = np.asarray(zero_angles, float)
    h = dt / substeps
    decay = np.exp(-h / motor_time_constant) if motor_time_constant > 0 else 0.0
    tau_d, tau, phi_cmd = np.zeros(N), np.zeros(N), np.zeros((N, n))
    for k in range(N):
        td = np.zeros(n)
        td[joint] = chirp(t[k])
        y = ctrl.step(np.concatenate([td, q_a, phi]))
        cmd = y[sl["phi_cmd"]]
        tau_d[k], tau[k], phi_cmd[k] = td[joint], ks[joint] * qt[joint], cmd
        for _ in range(substeps):
            phi = cmd + (phi - cmd) * decay
            qt = np.clip(qt, alpha * (phi - c_r), alpha * (phi - c_l))
    return {"t": t, "tau_d": tau_d, "tau": tau, "phi_cmd": phi_cmd}


def finger_sea_bandwidth(program: StepProgram, seas, zero_angles, names, chirp: Chirp, dt: float,
                         motor_time_constant: float = 0.005, substeps: int = 8) -> dict:
    """Chirp every SEA in turn (:func:`locked_sea_chirp`). Returns per joint name the −3 dB
    bandwidth [Hz], the frequency response, the identified second-order model with its fit [%],
    and the series."""
    out = {"bandwidth_hz": {}, "responses": {}, "second_order": {}, "series": {}}
    for j, name in enumerate(names):
        r = locked_sea_chirp(program, seas, zero_angles, j, chirp, dt, motor_time_constant, substeps)
        fr = frequency_response(dt, r["tau_d"], r["tau"], chirp.f0 if chirp.f0 > 0 else 0.1, chirp.f1)
        bw = fr.bandwidth_hz()
        out["responses"][name] = fr
        out["bandwidth_hz"][name] = bw
        wn0 = 2 * np.pi * (bw if np.isfinite(bw) else chirp.f1)
        out["second_order"][name] = fit_second_order(dt, r["tau_d"], r["tau"], wn0)
        out["series"][name] = r
    return out
