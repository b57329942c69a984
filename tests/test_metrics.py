"""Torque-tracking metrics: fidelity, RMSE % of peak, |G_CL| from chirps, -3 dB bandwidth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from exo_opt.errors import DataError
from exo_opt.signals.excitation import Chirp
from exo_opt.signals.metrics import (
    amplitude_spectrum,
    band_problems,
    bandwidth_3db,
    closed_loop_magnitude,
    fidelity,
    rmse,
    rmse_percent_of_peak,
)


def test_fidelity_and_rmse_values():
    t = np.linspace(0, 10, 5001)
    yd = 0.15 * np.sin(2 * np.pi * 0.5 * t)
    assert fidelity(yd, yd) == 100.0
    e = 0.01 * np.sin(2 * np.pi * 3.0 * t)
    y = yd + e
    assert fidelity(y, yd) == pytest.approx((1 - np.var(e) / np.var(y)) * 100)
    assert rmse(y, yd) == pytest.approx(0.01 / np.sqrt(2), rel=1e-3)
    assert rmse_percent_of_peak(y, yd, peak="desired") == pytest.approx(0.01 / np.sqrt(2) / 0.15 * 100, rel=1e-3)
    assert rmse_percent_of_peak(y, yd) == pytest.approx(rmse(y, yd) / np.max(np.abs(y)) * 100)


def test_table1_percentages_share_one_peak_per_row():
    # Agarwal 2015 Table 1: (RMSE [N m], % of peak) for best fit, estimated, actual
    rows = {0.15: [(0.0128, 8.76), (0.0132, 9.00), (0.0136, 9.28)],
            0.30: [(0.0179, 5.54), (0.0379, 11.76), (0.0374, 11.59)]}
    for nominal, cols in rows.items():
        peaks = [e / (pct / 100) for e, pct in cols]
        assert max(peaks) / min(peaks) < 1.01
        assert abs(np.mean(peaks) / nominal - 1) < 0.1
    # a measured signal with that peak reproduces the printed percentage
    t = np.linspace(0, 2, 2001)
    yd = 0.15 * np.sin(2 * np.pi * 0.5 * t)
    y = 0.1465 / 0.15 * yd
    assert rmse_percent_of_peak(y, yd) == pytest.approx(rmse(y, yd) / 0.1465 * 100, rel=1e-6)


def test_amplitude_spectrum_of_a_sine():
    fs = 500.0
    t = np.arange(0, 4, 1 / fs)
    f, X = amplitude_spectrum(0.3 * np.sin(2 * np.pi * 5 * t), fs)
    assert f[np.argmax(X)] == pytest.approx(5.0) and np.max(X) == pytest.approx(0.3, rel=1e-9)


def test_closed_loop_magnitude_and_bandwidth_of_a_known_second_order_system():
    fs = 500.0
    t = np.arange(0, 60, 1 / fs)
    r = Chirp(0.1, 0.1, 20.0, 60.0)(t)
    wn, z = 2 * np.pi * 4.0, 0.7
    b, a, _ = signal.cont2discrete(([wn ** 2], [1, 2 * z * wn, wn ** 2]), 1 / fs, method="bilinear")
    y = signal.lfilter(np.ravel(b), np.ravel(a), r)
    fr = closed_loop_magnitude(y, r, fs, band=(0.2, 15.0), smooth_bins=15)
    H = np.abs(wn ** 2 / ((2j * np.pi * fr.frequency) ** 2 + 2j * z * wn * 2 * np.pi * fr.frequency + wn ** 2))
    mid = (fr.frequency > 0.5) & (fr.frequency < 12)
    assert np.median(np.abs(fr.magnitude[mid] / H[mid] - 1)) < 0.05
    bw = bandwidth_3db(fr.frequency, fr.magnitude)
    assert bw == pytest.approx(4.0, rel=0.08)  # ζ = 0.707: -3 dB at ω_n
    assert np.isinf(bandwidth_3db([1, 2, 3], [1, 1, 1]))  # never drops within the band
    assert bandwidth_3db([1, 2, 3], [1, 0.1, 0.1], reference_level=1.0) == pytest.approx(2 ** 0.15, rel=1e-9)  # log-f interpolation


def test_bad_inputs():
    with pytest.raises(DataError, match="different lengths"):
        fidelity(np.zeros(3), np.zeros(4))
    with pytest.raises(DataError, match="constant"):
        fidelity(np.ones(5), np.zeros(5))
    with pytest.raises(DataError, match="NaN"):
        rmse(np.array([1.0, np.nan]), np.zeros(2))
    fs = 500.0
    t = np.arange(0, 2, 1 / fs)
    r = Chirp(0.1, 0.5, 5.0, 2.0)(t)
    with pytest.raises(DataError, match="too short"):
        closed_loop_magnitude(r, r, fs, band=(0.5, 5.0))
    assert any("Nyquist" in p for p in band_problems(10, 500, (1, 300)))
