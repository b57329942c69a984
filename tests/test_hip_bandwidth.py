"""Hip SEA locked-output bandwidth by simulated chirps (De Groof sec. II-D) and the chirp tools."""

from __future__ import annotations

import numpy as np
import pytest

from exo_opt.actuators import LockedOutputPlant
from exo_opt.control.bandwidth import fit_second_order, simulate_second_order
from exo_opt.signals.excitation import Chirp
from exo_opt.signals.metrics import frequency_response
from exo_opt.control.hip_bandwidth import SEED_BANDWIDTH, hip_chirp_study
from exo_opt.control.hip_sim import HipPlant
from exo_opt.errors import ProblemError

PLANT = HipPlant(LockedOutputPlant(73.51, 200.0, 6.982, 0.5818, 0.005), motor_torque_max=0.80)


def test_chirp_phase_is_the_integral_of_its_frequency():
    for kind in ("log", "linear"):
        ch = Chirp(2.0, 1.0, 50.0, 4.0, kind)
        t = np.linspace(0, 4, 4001)
        h = 1e-6
        assert np.allclose((ch.phase(t + h) - ch.phase(t - h)) / (2 * h), 2 * np.pi * ch.frequency(t), rtol=1e-6)
        assert ch.frequency(0.0) == pytest.approx(1.0) and ch.frequency(4.0) == pytest.approx(50.0)
    with pytest.raises(ProblemError, match="0 < f0 < f1"):
        Chirp(1.0, 10.0, 5.0)


def test_frequency_response_and_bandwidth_of_a_known_second_order_system():
    """A chirp through ωn = 2π·5 Hz, ζ = 0.7 (simulated by ZOH, not by the estimator): the
    estimate follows |G| = 1/√((1 − r²)² + (2ζr)²) and the −3 dB point is the closed form
    f_n √(1 − 2ζ² + √((1 − 2ζ²)² + 1)) = 5.10 Hz."""
    dt, zeta, fn = 0.002, 0.7, 5.0
    ch = Chirp(1.0, 0.5, 50.0, 20.0, "log")
    t = np.arange(int(20.0 / dt)) * dt
    u = ch(t)
    y = simulate_second_order(dt, u, 1.0, 2 * np.pi * fn, zeta)
    fr = frequency_response(dt, u, y, 0.5, 30.0)
    r = fr.frequency / fn
    exact = 1 / np.sqrt((1 - r ** 2) ** 2 + (2 * zeta * r) ** 2)
    assert np.max(np.abs(fr.magnitude_db - 20 * np.log10(exact))) < 0.5
    a = 1 - 2 * zeta ** 2
    assert fr.bandwidth_hz() == pytest.approx(fn * np.sqrt(a + np.sqrt(a * a + 1)), rel=0.02)
    fit = fit_second_order(dt, u, y + np.random.default_rng(0).normal(0, 0.01, y.shape), 2 * np.pi * 3)
    assert fit["fn_hz"] == pytest.approx(fn, rel=0.01) and fit["zeta"] == pytest.approx(zeta, rel=0.02)
    assert 95.0 < fit["fit_percent"] < 100.0


@pytest.fixture(scope="module")
def study():
    return hip_chirp_study((5.0, 20.0), PLANT, duration=5.0, substeps=4)


def test_locked_output_bandwidth_falls_with_amplitude_like_the_seed(study):
    """Seed: 13.8 Hz at 5 N·m and 6.2 Hz at 20 N·m. The model gives about 13.1 and 7.0 Hz with
    a 5 s chirp (13.7 and 6.8 Hz with the problem file's 10 s): within 20 % of the seed, a
    halving of the bandwidth that a linear loop would not show."""
    bw = study["bandwidth_hz"]
    for a in (5.0, 20.0):
        assert bw[a] == pytest.approx(SEED_BANDWIDTH[a], rel=0.2)
    assert 1.6 < bw[5.0] / bw[20.0] < 2.6          # seed ratio 2.2
    assert study["saturated_fraction"][20.0] > study["saturated_fraction"][5.0] > 0.2


def test_without_the_motor_limit_the_bandwidth_is_that_of_the_linear_loop(study):
    """With the motor limit removed the loop is linear: its bandwidth is the −3 dB point of
    the continuous model T = P(k_ff + PD)/(1 + P·PD), P = K N_p e^{−sT_d}/(I s² + B s + K),
    with T_d = 5 ms transport + 0.5 ms zero-order hold (34.6 Hz), far above the saturated ones."""
    kp, kd, Fd, kff, Np, K, B, I = 0.089, 0.0041, 2 * np.pi * 50, 0.0123, 73.51, 200.0, 6.982, 0.5818
    f = np.geomspace(1, 100, 20000)
    s = 2j * np.pi * f
    PD = kp + kd * Fd * s / (Fd + s)
    P = K * Np * np.exp(-s * 0.0055) / (I * s ** 2 + B * s + K)
    db = 20 * np.log10(np.abs(P * (kff + PD) / (1 + P * PD)))
    f3 = f[np.where(db >= -3)[0][-1]]
    assert study["bandwidth_hz_without_saturation"] == pytest.approx(f3, rel=0.06)
    assert study["bandwidth_hz_without_saturation"] > 2 * study["bandwidth_hz"][5.0]
