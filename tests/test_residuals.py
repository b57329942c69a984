"""Residual statistics on series with known properties."""

from __future__ import annotations

import numpy as np
import pytest

from exo_opt.signals import residuals as R


def test_noise_floor_estimators_recover_white_noise_under_a_smooth_signal(rng):
    dt = 0.002
    t = np.arange(20000) * dt
    sig = 0.3 * np.sin(2 * np.pi * 0.5 * t) + 0.1 * np.sin(2 * np.pi * (0.5 + 0.2 * t) * t)
    sigma = 1e-3
    x = sig + sigma * rng.standard_normal(t.size)
    assert R.noise_floor_highpass(x, dt, f_cut=40.0) == pytest.approx(sigma, rel=0.05)
    assert R.noise_floor_differences(x, order=3) == pytest.approx(sigma, rel=0.05)


def test_ljung_box_accepts_white_and_rejects_ar1(rng):
    w = rng.standard_normal(5000)
    _, p_white = R.ljung_box(w)
    ar = np.zeros(5000)
    for k in range(1, 5000):
        ar[k] = 0.8 * ar[k - 1] + w[k]
    _, p_ar = R.ljung_box(ar)
    assert p_white > 0.01 and p_ar < 1e-10
    assert R.ar1_coefficient(ar) == pytest.approx(0.8, abs=0.03)
    assert R.effective_samples(ar) == pytest.approx(5000 * 0.2 / 1.8, rel=0.15)


def test_cross_correlation_lag_recovers_a_sub_sample_delay():
    dt = 0.002
    t = np.arange(10000) * dt
    u = np.sin(2 * np.pi * (0.3 + 0.15 * t) * t)
    delay = 0.0073
    y = np.sin(2 * np.pi * (0.3 + 0.15 * (t - delay)) * (t - delay))
    est = R.cross_correlation_lag(u, y, dt, max_lag_s=0.05)
    assert est.lag_s == pytest.approx(delay, abs=0.0005)
    assert est.peak > 0.95


def test_the_short_lag_correlation_equals_the_fft_one(rng):
    # up to 256 lags each side the peak comes from direct sums; beyond, from the full FFT
    # correlation: the same normalized values at the same lags
    dt = 0.002
    u = np.cumsum(rng.standard_normal(6000))
    y = np.roll(u, 7) + 0.3 * rng.standard_normal(6000)
    short = R.cross_correlation_lag(u, y, dt, max_lag_s=0.1)      # 50 lags: direct
    long_ = R.cross_correlation_lag(u, y, dt, max_lag_s=0.6)      # 300 lags: FFT
    m = short.lags_s.size // 2
    mid = long_.lags_s.size // 2
    np.testing.assert_allclose(short.xcorr, long_.xcorr[mid - m: mid + m + 1], rtol=1e-9, atol=1e-12)
    assert short.lag_s == pytest.approx(long_.lag_s, abs=1e-12) and short.lag_s == pytest.approx(7 * dt, abs=dt / 2)


def test_binned_mean_equals_the_per_bin_means(rng):
    # against the plain per-bin loop (masks, np.mean / np.std): the same bins, means, standard
    # errors; a bin with a single sample (x tied at the top) is left out by both
    x = np.concatenate([rng.uniform(-1, 1, 997), [5.0, 5.0, 9.0]])
    r = np.sin(3 * x) + 0.1 * rng.standard_normal(x.size)
    for bins in (20, 7):
        c, m, se = R.binned_mean(x, r, bins)
        edges = np.quantile(x, np.linspace(0, 1, bins + 1))
        idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, bins - 1)
        ref = [(np.mean(x[idx == b]), np.mean(r[idx == b]), np.std(r[idx == b], ddof=1) / np.sqrt(np.sum(idx == b)))
               for b in range(bins) if np.sum(idx == b) >= 2]
        np.testing.assert_allclose(np.column_stack([c, m, se]), np.array(ref), rtol=1e-10, atol=1e-14)
        assert 1 <= c.size <= bins
    c, m, se = R.binned_mean(np.array([0.0, 1.0, 2.0]), np.array([1.0, 2.0, 3.0]), 20)
    assert c.size == 0 and m.size == 0 and se.size == 0  # every bin below 2 samples


def test_split_by_sign_finds_a_direction_step(rng):
    v = np.sin(np.linspace(0, 20, 4000))
    r = 0.01 * np.sign(v) + 0.001 * rng.standard_normal(4000)
    mp, mn, step = R.split_by_sign(v, r)
    assert step == pytest.approx(0.02, abs=1e-3)


def test_blocked_splits_never_leak_and_bootstrap_shapes(rng):
    for tr, te in R.blocked_splits(1000, 5, "forward"):
        assert tr.max() < te.min()
    for tr, te in R.blocked_splits(1000, 5, "blocked", gap=10):
        assert not set(tr) & set(range(max(te.min() - 10, 0), te.max() + 11))
    boots = R.moving_block_bootstrap(1000, 50, 7, rng)
    assert len(boots) == 7 and all(len(b) == 1000 and b.max() < 1000 for b in boots)
    with pytest.raises(ValueError):
        R.blocked_splits(5, 5)


def test_information_criterion_penalizes_correlated_samples_less_confidently():
    # same RSS improvement, fewer effective samples -> smaller IC gain
    gain_white = R.gaussian_ic(1.0, 1000, 2, n=1000) - R.gaussian_ic(0.98, 1000, 3, n=1000)
    gain_corr = R.gaussian_ic(1.0, 100, 2, n=1000) - R.gaussian_ic(0.98, 100, 3, n=1000)
    assert gain_white > gain_corr
    assert gain_corr < 0  # 2 % RSS drop is not worth a parameter with 100 effective samples


def _direct_bartlett(S, L):
    out = S.T @ S
    for h in range(1, L + 1):
        G = S[:-h].T @ S[h:]
        out += (1 - h / (L + 1)) * (G + G.T)
    return out


def test_long_run_covariance_is_the_bartlett_sum_and_positive_semidefinite(rng):
    """L = 0 is SᵀS; the frequency-domain path (long windows) equals the lag sum; every
    bandwidth gives a positive semi-definite matrix, even on a score series built to have
    negative lag correlations."""
    S = rng.standard_normal((1500, 3))
    S[1:, 2] -= 0.9 * S[:-1, 2]  # negative lag-1 correlation
    assert np.allclose(R.long_run_covariance(S, 0), S.T @ S)
    for L in (3, 40, 400):
        omega = R.long_run_covariance(S, L)
        assert np.allclose(omega, _direct_bartlett(S, L), rtol=1e-10, atol=1e-8)
        assert np.linalg.eigvalsh(omega).min() > -1e-9 * np.abs(omega).max()


def test_bartlett_bandwidth_grows_with_correlation(rng):
    """The AR(1) plug-in rule: white scores need (almost) no window, ρ = 0.9 a long one."""
    n = 4000
    w = rng.standard_normal((n, 2))
    ar = np.zeros_like(w)
    for k in range(1, n):
        ar[k] = 0.9 * ar[k - 1] + w[k]
    assert R.bartlett_bandwidth(w) <= 3
    # α = 4ρ²/((1−ρ)²(1+ρ)²) = 89.8 for ρ = 0.9: S_T = 1.1447 (α n)^{1/3} ≈ 81 (ρ̂ = 0.89…0.91: 76…88)
    assert 65 <= R.bartlett_bandwidth(ar) <= 100


def _regression_study(noise, bandwidth, reps=200, n=2000, seed=3):
    """Monte-Carlo spread of OLS slopes of y = X β + u against the mean sandwich and plain
    standard errors; X: a slow sine and a slow random walk-like regressor (fixed), u drawn by
    ``noise(rng, n)`` each repetition (generated outside the estimator)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n)
    X = np.column_stack([np.sin(2 * np.pi * t / 400.0),
                         np.convolve(rng.standard_normal(n + 199), np.ones(200) / 200, "valid")])
    X /= X.std(axis=0)
    XtX_inv = np.linalg.inv(X.T @ X)
    est, se_hac, se_ols = [], [], []
    for _ in range(reps):
        u = noise(rng, n)
        b = XtX_inv @ X.T @ u
        e = u - X @ b
        S = X * e[:, None]
        L = bandwidth(S)
        cov = XtX_inv @ R.long_run_covariance(S, L) @ XtX_inv
        est.append(b)
        se_hac.append(np.sqrt(np.diag(cov)))
        se_ols.append(np.sqrt(np.diag(XtX_inv) * (e @ e) / (n - 2)))
    spread = np.std(est, axis=0, ddof=1)
    return spread / np.mean(se_hac, axis=0), spread / np.mean(se_ols, axis=0)


def test_sandwich_error_matches_the_monte_carlo_spread_under_ar1_noise():
    """AR(1) noise ρ = 0.7 (scipy's lfilter, not the estimator's code): with the automatic
    bandwidth the sandwich s.e. is within ±25 % of the spread of the estimates, while the
    plain OLS s.e. is too small by about √((1+ρ)/(1−ρ)) ≈ 2.4 for these slow regressors."""
    from scipy.signal import lfilter

    ratio_hac, ratio_ols = _regression_study(lambda rng, n: lfilter([1.0], [1.0, -0.7], rng.standard_normal(n)),
                                             R.bartlett_bandwidth)
    assert np.all((ratio_hac > 0.8) & (ratio_hac < 1.25)), ratio_hac
    assert np.all(ratio_ols > 1.8), ratio_ols


def test_sandwich_error_matches_the_monte_carlo_spread_under_band_limited_noise():
    """Noise low-pass filtered at f_c = 0.02 of the sample rate (zero-phase Butterworth, as
    the rigid-body conditioning filters) with a window of one cut-off period, ⌈1/(f_c Δt)⌉ = 50
    samples (the rigid-body plant's rule): within ±25 % of the Monte-Carlo spread; the plain
    s.e. is far too small."""
    from scipy.signal import butter, filtfilt

    b, a = butter(4, 0.02 / 0.5)
    ratio_hac, ratio_ols = _regression_study(lambda rng, n: filtfilt(b, a, rng.standard_normal(n)) + 0.05 * rng.standard_normal(n),
                                             lambda S: 50)
    assert np.all((ratio_hac > 0.8) & (ratio_hac < 1.25)), ratio_hac
    assert np.all(ratio_ols > 2.0), ratio_ols
