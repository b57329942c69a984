"""Effective samples of a band-limited residual: the long-run count of the rigid-body plant
(:func:`exo_opt.signals.residuals.long_run_effective_samples`, :meth:`JointPlant.effective_samples`)
against the AR(1) count, on residuals whose true count is known by construction.

The band-limited residuals are made in the frequency domain (white Gaussian noise with every
DFT bin above f_c set to zero: an ideal band, no Butterworth, no time-domain filter), and the
true count comes from a Monte Carlo over independent realizations, N_eff = E[γ₀]/Var(ē) (the
count for which the mean's variance is that of N_eff independent samples), not from the
formula under test; it is checked against 2 f_c T, the independent values a band of cut-off
f_c carries over T seconds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from exo_opt.diagnosis.plant import Recording
from exo_opt.diagnosis.rigid_body import JointPlant
from exo_opt.diagnosis.rigid_body_problem import load
from exo_opt.diagnosis.rigid_body_sim import problem_table
from exo_opt.errors import ProblemError
from exo_opt.signals import residuals as rs

from conftest import URDF

FS, FC, N = 200.0, 4.0, 4000          # 200 Hz sampling, 4 Hz band, 20 s
L = int(np.ceil(1.0 / (FC / FS)))     # the sandwich's window: one period of the cut-off, 50 samples


def band_limited(rng: np.random.Generator, n: int = N, fc: float = FC, fs: float = FS) -> np.ndarray:
    """White noise with its DFT zeroed above fc [Hz] (an ideal low-pass band), unit variance."""
    X = np.fft.rfft(rng.standard_normal(n))
    X[np.fft.rfftfreq(n, 1.0 / fs) > fc] = 0.0
    x = np.fft.irfft(X, n)
    return x / np.std(x)


def monte_carlo_count(make, runs: int = 400, seed: int = 11) -> float:
    """N_eff = mean demeaned variance / variance of the sample mean, over independent runs."""
    rng = np.random.default_rng(seed)
    xs = np.array([make(rng) for _ in range(runs)])
    return float(np.mean(np.var(xs, axis=1)) / np.var(xs.mean(axis=1), ddof=1))


def test_band_limited_residual_long_run_count_within_30_percent_ar1_off_by_10x():
    truth = monte_carlo_count(band_limited)
    assert 0.8 * 2 * FC * N / FS < truth < 1.25 * 2 * FC * N / FS  # the generator: 2 f_c T = 160
    rng = np.random.default_rng(5)
    plant = JointPlant("j", "q_j", "tau_j")  # the raw-torque plant: residual spacing 1
    for _ in range(5):
        e = band_limited(rng)
        lr = rs.long_run_effective_samples(e, L)
        ar1 = rs.effective_samples(e)
        assert 0.7 * truth < lr < 1.3 * truth, (lr, truth)
        assert ar1 < truth / 10, (ar1, truth)          # ρ₁ → 1: the lag-1 count collapses
        # what the doctor counts for this residual (BIC, score test) on a recording
        # conditioned at f_c: the long-run count, not the AR(1) one
        counted = plant.effective_samples(_recording(e, FC), e)
        assert 0.7 * truth < counted < 1.3 * truth, (counted, truth)


def test_long_run_count_limits():
    rng = np.random.default_rng(2)
    w = rng.standard_normal(20_000)
    assert 0.9 * w.size < rs.long_run_effective_samples(w, L) <= w.size  # white: N
    rho = 0.5
    a = np.empty_like(w)
    a[0] = w[0]
    for k in range(1, w.size):
        a[k] = rho * a[k - 1] + w[k]
    want = w.size * (1 - rho) / (1 + rho)                                # AR(1): N(1 − ρ)/(1 + ρ)
    assert 0.85 * want < rs.long_run_effective_samples(a, 40) < 1.15 * want
    # white noise plus a slow drift 3× its size: never below one sample per window
    t = np.arange(w.size) / FS
    slow = 3.0 * np.sin(2 * np.pi * 0.05 * t)
    n_slow = rs.long_run_effective_samples(w + slow, L)
    assert w.size / (L + 1) <= n_slow < 0.2 * w.size


def _recording(e: np.ndarray, cutoff_hz: float | None) -> Recording:
    meta = {"conditioning": {"cutoff_hz": cutoff_hz}} if cutoff_hz else {}
    return Recording({"t": np.arange(e.size) / FS, "tau_j": e}, "synthetic", meta)


def test_joint_plant_counts_from_the_long_run_variance_at_the_sandwich_bandwidth():
    e = band_limited(np.random.default_rng(8))
    rec = _recording(e, FC)
    plant = JointPlant("j", "q_j", "tau_j")
    lags = plant.correlation_samples(rec)
    assert lags in (L, L + 1)  # ⌈1/(f_c Δt)⌉ with Δt from the time column
    assert plant.effective_samples(rec, e) == pytest.approx(rs.long_run_effective_samples(e, lags))
    # a residual decimated by 5 is counted with the window in its own samples, L/5
    assert plant.effective_samples(rec, e[::5], 5) == pytest.approx(
        rs.long_run_effective_samples(e[::5], round(lags / 5)))
    # the former count, kept behind the setting, and without conditioning facts
    spaced = JointPlant("j", "q_j", "tau_j", residual_spacing=12.5, sample_count="ar1")
    assert spaced.effective_samples(rec, e) == rs.effective_samples(e, 12.5)
    assert spaced.effective_samples(rec, e[::5], 5) == rs.effective_samples(e[::5], 2.5)
    assert plant.effective_samples(_recording(e, None), e) == rs.effective_samples(e, 1.0)


def test_filtered_white_noise_counts_its_independent_samples():
    """White noise through the conditioning's zero-phase Butterworth (``filter_torque``):
    the plant counts N g², the independent noise samples, never more."""
    from exo_opt.signals.conditioning import lowpass, lowpass_noise_gain

    g2 = lowpass_noise_gain(FS, FC)
    y = lowpass(np.random.default_rng(4).standard_normal(20_000), FS, FC)
    plant = JointPlant("j", "q_j", "tau_j", residual_spacing=1 / g2)
    n = plant.effective_samples(_recording(y, FC), y)
    assert 0.85 * y.size * g2 < n <= y.size * g2 * (1 + 1e-12)
    assert rs.effective_samples(y) < 0.4 * y.size * g2  # the lag-1 count


def test_other_plants_keep_the_ar1_count():
    from exo_opt.diagnosis.plant import Plant

    e = band_limited(np.random.default_rng(9))
    rec = _recording(e, FC)
    p = Plant()
    assert p.effective_samples(rec, e) == rs.effective_samples(e, 1.0)
    assert p.effective_samples(rec, e[::4], 4) == rs.effective_samples(e[::4], 0.25)


def test_sample_count_setting():
    urdf = str(URDF / "arm_3dof.urdf")
    pr = load(Path("simulated.toml"), problem_table(urdf, ["elbow"]))
    assert pr.settings.sample_count == "long_run"
    assert load(Path("simulated.toml"), problem_table(urdf, ["elbow"], sample_count="ar1")).settings.sample_count == "ar1"
    with pytest.raises(ProblemError, match="sample_count"):
        load(Path("simulated.toml"), problem_table(urdf, ["elbow"], sample_count="lag1"))
