"""Locked-output controlled bandwidth of the hip SEA by chirp experiments (De Groof sec. II-D).

The seed applies a 1-100 Hz logarithmic chirp torque setpoint of 5, 10, 15 and 20 N·m
amplitude to the controlled SEA P_c in locked output, without the disturbance observer, and
reports bandwidths of 13.8, 8.5, 7.0 and 6.2 Hz: the bandwidth falls with amplitude because of
the motor saturation and the 5 ms transport delay in the loop. Here the same experiment runs
on :class:`~exo_opt.control.hip_sim.HipSEASimulation` (the controller's step program, the
identified plant, the delay line, the motor torque limit); the bandwidth is read from the H1
frequency response (:mod:`exo_opt.control.bandwidth`). The chirp duration is not in the seed
(a choice of the problem file). The same chirp with the motor limit removed gives the linear
loop's bandwidth, which does not depend on the amplitude.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from exo_opt.signals.excitation import Chirp
from exo_opt.signals.metrics import frequency_response
from exo_opt.control.hip_sim import HipPlant, HipSEASimulation

#: De Groof sec. II-D: controlled bandwidth in locked output [Hz] by chirp amplitude [N·m]
SEED_BANDWIDTH = {5.0: 13.8, 10.0: 8.5, 15.0: 7.0, 20.0: 6.2}

#: the seed's experiment: P_c without the DOB, no setpoint smoothing
CHIRP_CONDITION = {"dob_on": 0.0, "rate_limit_on": 0.0, "lowpass_on": 0.0}


def hip_chirp_study(amplitudes=(5.0, 10.0, 15.0, 20.0), plant: HipPlant | None = None, params: dict | None = None,
                    f0: float = 1.0, f1: float = 100.0, duration: float = 10.0, condition: dict | None = None,
                    unsaturated: bool = True, substeps: int = 10) -> dict:
    """Chirp each amplitude [N·m] through the locked-output loop.

    Returns {"bandwidth_hz": {A: Hz}, "responses": {A: FrequencyResponse},
    "saturated_fraction": {A: share of samples at the motor limit}, and, with ``unsaturated``,
    "bandwidth_hz_without_saturation" / "response_without_saturation" (first amplitude,
    motor limit removed in plant and controller)}.
    """
    plant = plant or HipPlant()
    plant = replace(plant, load_inertia=None)
    pars = dict(params or {}, **(CHIRP_CONDITION if condition is None else condition))
    out = {"bandwidth_hz": {}, "responses": {}, "saturated_fraction": {}}
    sim = HipSEASimulation(plant, pars, substeps=substeps)
    for A in amplitudes:
        ch = Chirp(float(A), f0, f1, duration, "log")
        res = sim.run(duration, ch)
        fr = frequency_response(sim.dt, res.tau_d, res.tau, f0, f1)
        out["responses"][float(A)] = fr
        out["bandwidth_hz"][float(A)] = fr.bandwidth_hz()
        out["saturated_fraction"][float(A)] = float(np.mean(np.abs(res.u) >= plant.motor_torque_max * (1 - 1e-9)))
    if unsaturated and len(amplitudes):
        free = replace(plant, motor_torque_max=np.inf)
        sim = HipSEASimulation(free, dict(pars, motor_torque_max=1e9), substeps=substeps)
        A = float(amplitudes[0])
        res = sim.run(duration, Chirp(A, f0, f1, duration, "log"))
        fr = frequency_response(sim.dt, res.tau_d, res.tau, f0, f1)
        out["response_without_saturation"] = fr
        out["bandwidth_hz_without_saturation"] = fr.bandwidth_hz()
    return out
