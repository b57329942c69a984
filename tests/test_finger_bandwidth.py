"""Finger SEA torque bandwidth on the locked-joint rig (Agarwal 2015 sec. 7.1.3 / 8.1.3)."""

from __future__ import annotations

import numpy as np
import pytest

from exo_opt.signals.excitation import Chirp
from exo_opt.signals.metrics import frequency_response
from exo_opt.control.finger import exo_torque_program
from exo_opt.control.finger_bandwidth import SEED_BANDWIDTH_MIN_HZ, locked_sea_chirp
from exo_opt.problems import load_problem

from conftest import PROBLEMS

CHIRP = Chirp(0.1, 0.1, 100.0, 8.0, "linear")


@pytest.fixture(scope="module")
def rig():
    pb = load_problem(PROBLEMS / "finger_control.toml")
    spec = pb.controller_spec(pb.plant())
    return spec, exo_torque_program(spec, "rig_ctrl")


def _closed_form(f, dt, tm, g, f_i):
    """X/T_d of the sampled loop: servo x⁺ = a x + (1 − a) U, U = T_d + C (T_d − x) in torque
    units (U = k_s α φ_cmd), C(z) = g + g 2π f_i dt / (1 − z⁻¹) (the normalized PI design)."""
    z = np.exp(2j * np.pi * f * dt)
    a = np.exp(-dt / tm)
    L = (1 - a) / (z - a)
    Cz = g + g * 2 * np.pi * f_i * dt / (1 - 1 / z)
    return L * (1 + Cz) / (1 + L * Cz)


def test_locked_sea_bandwidth_is_the_motor_servo_loop_and_exceeds_the_seed_bound(rig):
    """The model's SEA torque loop is the motor servo (t_m = 5 ms) under the PI of the
    normalized design (loop gain 0.5, integral corner 2 Hz): its −3 dB point, from the closed
    form of the sampled loop, is about 57 Hz — more than twenty times the seed's "over 2.5 Hz".
    The seed's rig adds dynamics the model does not have (motor current/position loops, cable
    friction, the load-cell screws of sec. 8.1.1). A 0.2 s servo puts the same loop below it."""
    spec, prog = rig
    dt = spec.dt
    r = locked_sea_chirp(prog, spec.seas, spec.zero_angles, 0, CHIRP, dt, 0.005)
    fr = frequency_response(dt, r["tau_d"], r["tau"], CHIRP.f0, CHIRP.f1)
    exact = _closed_form(fr.frequency, dt, 0.005, 0.5, 2.0)
    k = fr.frequency < 80.0
    assert np.max(np.abs(fr.magnitude_db[k] - 20 * np.log10(np.abs(exact[k])))) < 0.5
    f = np.geomspace(0.1, 100, 5000)
    db = 20 * np.log10(np.abs(_closed_form(f, dt, 0.005, 0.5, 2.0)))
    f3 = f[np.where(db >= -3)[0][-1]]
    assert fr.bandwidth_hz() == pytest.approx(f3, rel=0.05)
    assert fr.bandwidth_hz() > 20 * SEED_BANDWIDTH_MIN_HZ
    slow = locked_sea_chirp(prog, spec.seas, spec.zero_angles, 0, Chirp(0.1, 0.1, 10.0, 8.0, "linear"), dt, 0.2)
    fs = frequency_response(dt, slow["tau_d"], slow["tau"], 0.1, 10.0)
    assert fs.bandwidth_hz() < SEED_BANDWIDTH_MIN_HZ


def test_unmodelled_backlash_lowers_the_bandwidth(rig):
    """Bowden-cable play of ±0.03 rad that the controller does not compensate lowers the
    bandwidth (the play eats part of every reversal)."""
    spec, prog = rig
    nominal = locked_sea_chirp(prog, spec.seas, spec.zero_angles, 0, CHIRP, spec.dt, 0.005)
    play = locked_sea_chirp(prog, [s.with_backlash(0.03, -0.03) for s in spec.seas], spec.zero_angles, 0, CHIRP,
                            spec.dt, 0.005)
    b0 = frequency_response(spec.dt, nominal["tau_d"], nominal["tau"], 0.1, 100.0).bandwidth_hz()
    b1 = frequency_response(spec.dt, play["tau_d"], play["tau"], 0.1, 100.0).bandwidth_hz()
    assert b1 < 0.9 * b0
