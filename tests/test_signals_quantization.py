"""Encoder quantization: step detection and the transition-time reconstruction
(exo_opt/signals/quantization.py), against motions known in closed form."""

from __future__ import annotations

import numpy as np
import pytest

from exo_opt.signals.quantization import dequantize, quantization_step

STEP = 2 * np.pi / 4096            # a 12-bit encoder [rad]
T = np.arange(0.0, 20.0, 0.002)    # 500 Hz


def _quantize(x, step=STEP):
    return np.round(x / step) * step


@pytest.mark.parametrize("x", [np.radians(2) * np.sin(2 * np.pi * 0.05 * T) + 0.3,
                               np.radians(20) * np.sin(2 * np.pi * 0.5 * T),
                               np.radians(15) * np.sin(2 * np.pi * (0.2 + 0.1 * T) * T)],
                         ids=["slow", "sine", "chirp"])
def test_reconstruction_is_closer_to_the_motion_than_the_staircase(x):
    xq = _quantize(x)
    assert quantization_step(xq) == pytest.approx(STEP, rel=1e-9)
    y = dequantize(xq, T, STEP)
    raw = np.sqrt(np.mean((xq - x) ** 2))
    assert raw == pytest.approx(STEP / np.sqrt(12), rel=0.05)      # the staircase's own error
    assert np.sqrt(np.mean((y - x) ** 2)) < 0.65 * raw
    assert np.max(np.abs(y - x)) <= 0.6 * STEP                      # never worse than a step


def test_slow_motion_and_its_turning_points_are_rebuilt_to_a_fraction_of_a_step():
    x = np.radians(2) * np.sin(2 * np.pi * 0.05 * T) + 0.3
    y = dequantize(_quantize(x), T, STEP)
    assert np.sqrt(np.mean((y - x) ** 2)) < 0.3 * STEP / np.sqrt(12)    # ≥ 3x lower RMS
    # the extremes (where a play engages) within a tenth of a step, not half of one
    for k in (np.argmax(x), np.argmin(x)):
        assert abs(y[k] - x[k]) < 0.05 * STEP


def test_step_of_a_signal_written_with_few_digits_and_of_unquantized_ones():
    xq = _quantize(np.radians(10) * np.sin(2 * np.pi * 0.3 * T))
    assert quantization_step(np.round(xq, 8)) == pytest.approx(STEP, rel=1e-5)
    assert quantization_step(np.random.default_rng(0).normal(size=2000)) is None   # continuous
    assert quantization_step(np.array([0.0, 1.0, 0.0, 1.0] * 50)) is None          # two levels only
    assert quantization_step(np.array([0.0, 1.0, 2.37, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0])) is None  # off-lattice
    assert quantization_step(np.array([1.0, np.nan] * 10)) is None


def test_a_signal_without_level_changes_is_returned_unchanged():
    x = np.full(T.size, 3 * STEP)
    assert np.array_equal(dequantize(x, T, STEP), x)
