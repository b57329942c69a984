"""Statistics of model residuals in time series: noise floor, whiteness, lags, effective
sample size, information criteria, blocked splits and block bootstraps.

These are the measuring instruments of model diagnosis: they say whether a residual is at
the sensor noise floor, where it is not white, how far it lags an input, and whether an
improvement holds out of sample. Everything works on uniformly sampled 1-D arrays
(sample period ``dt`` [s]).
"""

from __future__ import annotations

from exo_opt.errors import InvalidValue
from dataclasses import dataclass
from math import comb

import numpy as np
from scipy import signal, stats


# ------------------------------------------------------------------ noise floor
def noise_floor_highpass(x: np.ndarray, dt: float, f_cut: float) -> float:
    """White-noise standard deviation from the spectrum above ``f_cut`` [Hz].

    For white noise of variance σ² sampled at fs = 1/dt the one-sided PSD is flat at
    2σ²/fs. The excitation and most model errors live below ``f_cut``, so the median
    Welch PSD over (f_cut, fs/2) estimates the flat level robustly:
    σ̂ = sqrt(median(PSD) · fs / 2) (the median is corrected for the χ² bias of the
    Welch average).
    """
    x = np.asarray(x, dtype=float)
    fs = 1.0 / dt
    if not 0 < f_cut < fs / 2:
        raise InvalidValue(f"f_cut {f_cut} Hz must lie in (0, {fs / 2}) Hz")
    nper = int(min(len(x), max(256, 2 ** int(np.log2(max(len(x) // 8, 256))))))
    f, P = signal.welch(x - np.mean(x), fs=fs, nperseg=nper, detrend="linear")
    band = (f > f_cut) & (f < 0.98 * fs / 2)
    if band.sum() < 4:
        raise InvalidValue("too few frequency bins above f_cut")
    n_avg = max(1, 2 * len(x) // nper - 1)
    dof = 2 * n_avg
    median_bias = stats.chi2.median(dof) / dof  # median of chi2_dof/dof
    level = np.median(P[band]) / median_bias
    return float(np.sqrt(level * fs / 2.0))


def noise_floor_differences(x: np.ndarray, order: int = 3) -> float:
    """White-noise σ from the MAD of the ``order``-th difference (robust to smooth signal).

    The k-th difference of white noise has variance C(2k, k) σ²; a smooth signal
    contributes (2π f dt)^k of its amplitude, negligible at high sampling rates.
    """
    d = np.diff(np.asarray(x, dtype=float), n=order)
    c = float(np.sqrt(comb(2 * order, order)))
    mad = np.median(np.abs(d - np.median(d)))
    return float(mad / 0.6744897501960817 / c)


# ---------------------------------------------------------------- whiteness / lags
def autocorrelation(r: np.ndarray, max_lag: int) -> np.ndarray:
    """Sample autocorrelation ρ_k, k = 0..max_lag (biased estimator)."""
    r = np.asarray(r, dtype=float) - np.mean(r)
    n = len(r)
    den = float(r @ r)
    if den == 0:
        return np.concatenate([[1.0], np.zeros(max_lag)])
    if max_lag <= 64:   # a few lags: direct sums, O(n·max_lag), cheaper than the full FFT
        lags = range(min(max_lag, n - 1) + 1)
        out = np.array([float(r[: n - k] @ r[k:]) for k in lags])
        return np.concatenate([out, np.zeros(max_lag + 1 - out.size)]) / den
    full = signal.correlate(r, r, mode="full", method="fft")[n - 1: n + max_lag]
    return full / den


def ljung_box(r: np.ndarray, lags: int = 20) -> tuple[float, float]:
    """Ljung–Box Q statistic and p-value for whiteness of r (H0: white)."""
    n = len(r)
    rho = autocorrelation(r, lags)[1:]
    q = n * (n + 2) * np.sum(rho ** 2 / (n - np.arange(1, lags + 1)))
    return float(q), float(stats.chi2.sf(q, lags))


def ar1_coefficient(r: np.ndarray) -> float:
    """Lag-1 autocorrelation of r, clipped to (-0.999, 0.999)."""
    return float(np.clip(autocorrelation(r, 1)[1], -0.999, 0.999))


def effective_samples(r: np.ndarray, spacing: float = 1.0) -> float:
    """Effective number of independent samples for an AR(1)-like residual:
    N_eff = (N / m) (1 − ρ_m) / (1 + ρ_m), ρ_m the autocorrelation at lag round(m).

    m = ``spacing`` ≥ 1 is the number of samples one independent noise sample spans
    (1: white sensor noise, the AR(1) formula with ρ₁). A channel passed through a low-pass
    whose white-noise variance ratio is g² = Σ h_k² carries noise that decorrelates over
    m = 1/g² samples (for an ideal low-pass of cut-off f_c: 1/(2 f_c Δt)); counting at that
    lag keeps N_eff = N g² for filtered white noise, where the lag-1 formula would give a
    small fraction of it."""
    m = max(float(spacing), 1.0)
    lag = max(int(round(m)), 1)
    r = np.asarray(r, dtype=float)
    if lag >= len(r):
        return 1.0
    rho = float(np.clip(autocorrelation(r, lag)[lag], 0.0, 0.999)) if lag > 1 else max(ar1_coefficient(r), 0.0)
    return float(len(r) / m * (1 - rho) / (1 + rho))


def long_run_effective_samples(r: np.ndarray, bandwidth: int) -> float:
    """Effective number of independent samples of a residual from its long-run variance:

        N_eff = N γ̂₀ / Ω̂,   Ω̂ = γ̂₀ + 2 Σ_{h=1}^{L} (1 − h/(L+1)) γ̂_h

    (γ̂_h = Σ_t ẽ_t ẽ_{t+h} / N of the demeaned residual ẽ; Ω̂ the Bartlett / Newey–West
    long-run variance, :func:`long_run_covariance`, at L = ``bandwidth`` samples), clipped to
    [1, N]. N_eff is the count for which the sample mean's variance is that of N_eff
    independent samples, Var(ē) = γ₀/N_eff (N Var(ē) → 2π f(0) = Ω as N grows), which is
    what a BIC term or a score statistic needs: the χ² a slow spurious parameter takes out of
    the residual scales with Ω, its BIC penalty with N_eff. Cases: white noise gives N;
    AR(1) gives N(1 − ρ)/(1 + ρ) (for L ≫ 1/(1 − ρ)), the formula of
    :func:`effective_samples`; white noise low-passed at f_c (sampling step Δt, an ideal
    band of two-sided width 2 f_c) gives N · 2 f_c Δt = 2 f_c T independent values over
    T = N Δt — the lag-1 AR(1) count, with ρ₁ → 1, gives a small fraction of that. The
    window bounds what slow structure can do: with Ω̂ ≤ (L + 1) γ̂₀ (Bartlett weights of an
    L+1 box) N_eff never falls below N/(L+1), so a residual of white noise plus slow model
    error counts at least one sample per window instead of collapsing to a handful."""
    x = np.asarray(r, dtype=float).ravel()
    n = x.size
    if n < 2:
        return float(max(n, 1))
    x = x - x.mean()
    g0 = float(x @ x)
    if g0 <= 0:
        return float(n)
    omega = float(long_run_covariance(x[:, None], int(bandwidth))[0, 0])
    return float(np.clip(n * g0 / max(omega, 1e-300), 1.0, n))


@dataclass
class LagEstimate:
    """Lag of y behind u [s] from the peak of the cross-correlation of their derivatives."""

    lag_s: float
    peak: float            # normalized cross-correlation at the peak
    lags_s: np.ndarray
    xcorr: np.ndarray


def cross_correlation_lag(u: np.ndarray, y: np.ndarray, dt: float, max_lag_s: float,
                          differentiate: bool = True) -> LagEstimate:
    """Lag at which y best matches u (positive: y is late), with sub-sample parabolic
    interpolation of the peak. Derivatives (``differentiate``) remove slow trends."""
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if differentiate:
        u, y = np.gradient(u, dt), np.gradient(y, dt)
    u = u - u.mean()
    y = y - y.mean()
    n = len(u)
    m = int(round(max_lag_s / dt))
    if 0 <= m < n and 2 * m + 1 <= 512:  # a few lags: 2m + 1 direct sums, cheaper than the full FFT
        seg = np.correlate(np.concatenate([np.zeros(m), y, np.zeros(m)]), u, mode="valid")
    else:
        full = signal.correlate(y, u, mode="full", method="fft")
        mid = n - 1
        seg = full[mid - m: mid + m + 1]
    norm = np.sqrt(float(u @ u) * float(y @ y)) or 1.0
    seg = seg / norm
    lags = np.arange(-m, m + 1) * dt
    k = int(np.argmax(seg))
    shift = 0.0
    if 0 < k < len(seg) - 1:
        a, b, c = seg[k - 1], seg[k], seg[k + 1]
        den = a - 2 * b + c
        shift = 0.5 * (a - c) / den if den != 0 else 0.0
    return LagEstimate(float((k - m + shift) * dt), float(seg[k]), lags, seg)


# --------------------------------------------------------------- binned signatures
def binned_mean(x: np.ndarray, r: np.ndarray, bins: int = 20) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean of r in equal-count bins of x: (bin centres, means, standard errors)."""
    x = np.asarray(x, dtype=float)
    r = np.asarray(r, dtype=float)
    edges = np.quantile(x, np.linspace(0, 1, bins + 1))
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, bins - 1)
    count = np.bincount(idx, minlength=bins)
    keep = count >= 2  # bins of fewer than 2 samples are left out
    n = np.maximum(count, 1)
    centres = np.bincount(idx, x, minlength=bins) / n
    means = np.bincount(idx, r, minlength=bins) / n
    var = np.bincount(idx, (r - means[idx]) ** 2, minlength=bins) / np.maximum(count - 1, 1)
    ses = np.sqrt(var) / np.sqrt(n)
    return centres[keep], means[keep], ses[keep]


def split_by_sign(v: np.ndarray, r: np.ndarray, deadband: float = 0.0) -> tuple[float, float, float]:
    """Mean residual for v > deadband, v < −deadband, and their difference (a step at v = 0
    is the signature of direction-dependent effects: friction, backlash)."""
    pos = r[v > deadband]
    neg = r[v < -deadband]
    mp = float(np.mean(pos)) if pos.size else np.nan
    mn = float(np.mean(neg)) if neg.size else np.nan
    return mp, mn, mp - mn


# -------------------------------------------------------- out-of-sample machinery
def blocked_splits(n: int, k: int = 5, mode: str = "forward", gap: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Train/test index pairs for time series.

    mode "forward": leave-future-out — fold j trains on blocks 0..j-1 and tests on block j
    (j = 1..k-1); mode "blocked": k contiguous test blocks, training on the rest with
    ``gap`` samples removed on both sides of the test block (no leakage through
    autocorrelation).
    """
    if k < 2 or n < 2 * k:
        raise InvalidValue(f"cannot split {n} samples into {k} blocks")
    bounds = np.linspace(0, n, k + 1).astype(int)
    out = []
    if mode == "forward":
        for j in range(1, k):
            train = np.arange(0, max(bounds[j] - gap, 1))
            test = np.arange(bounds[j], bounds[j + 1])
            out.append((train, test))
    elif mode == "blocked":
        for j in range(k):
            test = np.arange(bounds[j], bounds[j + 1])
            keep = np.ones(n, dtype=bool)
            keep[max(bounds[j] - gap, 0): min(bounds[j + 1] + gap, n)] = False
            out.append((np.flatnonzero(keep), test))
    else:
        raise InvalidValue(f"mode '{mode}' not in forward, blocked")
    return out


def moving_block_bootstrap(n: int, block: int, n_boot: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Index arrays of moving-block bootstrap resamples (blocks of ``block`` samples keep
    the autocorrelation structure)."""
    if block < 1 or block > n:
        raise InvalidValue(f"block length {block} not in [1, {n}]")
    n_blocks = int(np.ceil(n / block))
    out = []
    for _ in range(n_boot):
        starts = rng.integers(0, n - block + 1, size=n_blocks)
        idx = (starts[:, None] + np.arange(block)[None, :]).ravel()[:n]
        out.append(idx)
    return out


def gaussian_ic(rss: float, n_eff: float, n_params: int, kind: str = "bic", n: int | None = None) -> float:
    """Information criterion of a Gaussian least-squares fit with autocorrelated residuals.

    The log-likelihood −(n/2) log(RSS/n) counts n samples, but correlated residuals carry
    only n_eff independent ones; scaling the likelihood by n_eff/n (equivalently using
    n_eff throughout) keeps the penalty honest:
    BIC = n_eff log(RSS/n) + p log(n_eff),  AIC = n_eff log(RSS/n) + 2p.
    """
    n = n or n_eff
    base = n_eff * np.log(max(rss, 1e-300) / n)
    if kind == "bic":
        return float(base + n_params * np.log(max(n_eff, 1.0)))
    if kind == "aic":
        return float(base + 2 * n_params)
    raise InvalidValue(f"kind '{kind}' not in bic, aic")


# ------------------------------------------------ autocorrelation-consistent covariance
def long_run_covariance(scores: np.ndarray, bandwidth: int) -> np.ndarray:
    """Newey–West (Bartlett-kernel) long-run covariance of a sum of score contributions.

    For per-sample contributions s_t (rows of ``scores``, N × p) of an estimating equation
    g = Σ_t s_t, the variance of g under heteroskedastic, autocorrelated (stationary over
    the correlation length) s_t is estimated by

        Ω̂ = Γ̂_0 + Σ_{h=1}^{L} (1 − h/(L+1)) (Γ̂_h + Γ̂_hᵀ),     Γ̂_h = Σ_t s_t s_{t+h}ᵀ

    with L = ``bandwidth`` [samples]. The Bartlett weights make Ω̂ positive semi-definite
    for every L (they are the autocorrelation of a box of L+1 samples); L = 0 is the
    heteroskedasticity-only (White) estimate. The sums are not divided by N: Ω̂ ≈ Var(g).
    """
    S = np.asarray(scores, dtype=float)
    S = S.reshape(S.shape[0], -1)
    n = S.shape[0]
    L = int(min(max(int(bandwidth), 0), max(n - 1, 0)))
    if L <= 8:
        out = S.T @ S
        for h in range(1, L + 1):
            G = S[:-h].T @ S[h:]
            out += (1.0 - h / (L + 1.0)) * (G + G.T)
        return out
    # long windows in the frequency domain: Ω̂ = (1/M) Σ_k Ŵ_k F_k^H F_k with F the DFT of the
    # zero-padded scores (M ≥ N + L: no wrap-around) and Ŵ ≥ 0 the DFT of the Bartlett weights
    m = 1 << int(np.ceil(np.log2(n + L + 1)))
    F = np.fft.rfft(S, n=m, axis=0)
    w = np.zeros(m)
    h = np.arange(L + 1)
    w[: L + 1] = 1.0 - h / (L + 1.0)
    w[m - L:] = w[1: L + 1][::-1]
    W = np.fft.rfft(w).real
    c = np.full(F.shape[0], 2.0)
    c[0] = 1.0
    if m % 2 == 0:
        c[-1] = 1.0
    out = ((F.conj() * (c * W)[:, None]).T @ F).real / m
    return 0.5 * (out + out.T)


def bartlett_bandwidth(scores: np.ndarray, max_fraction: float = 0.25) -> int:
    """Data-dependent Bartlett bandwidth L [samples] for :func:`long_run_covariance`
    (Andrews 1991, AR(1) plug-in, the rule Newey–West 1994 refine).

    Each score column a (scaled to unit variance) is summarized by an AR(1) fit, lag-1
    autocorrelation ρ_a and innovation variance σ_a² = 1 − ρ_a²; the asymptotically
    MSE-optimal Bartlett bandwidth is

        S_T = 1.1447 (α̂ N)^{1/3},   α̂ = Σ_a 4ρ_a²σ_a⁴ / ((1−ρ_a)⁶(1+ρ_a)²)  /  Σ_a σ_a⁴/(1−ρ_a)⁴,

    and L = ⌈S_T⌉ − 1 lags (the Bartlett weight 1 − h/(L+1) vanishes at S_T), at most
    ``max_fraction`` × N. White scores give L = 0 (the White estimate); ρ = 0.5 at N = 3000
    gives L ≈ 20. The rule grows like N^{1/3}, so the estimate is consistent, and it needs no
    time scale from the plant (the same rule serves every model the fitter fits)."""
    S = np.asarray(scores, dtype=float)
    S = S.reshape(S.shape[0], -1)
    n = S.shape[0]
    if n < 4:
        return 0
    num, den = 0.0, 0.0
    for a in range(S.shape[1]):
        x = S[:, a] - S[:, a].mean()
        if not np.any(x):
            continue
        rho = float(np.clip(autocorrelation(x, 1)[1], -0.97, 0.97))
        s4 = (1.0 - rho * rho) ** 2
        num += 4.0 * rho * rho * s4 / ((1.0 - rho) ** 6 * (1.0 + rho) ** 2)
        den += s4 / (1.0 - rho) ** 4
    if den <= 0:
        return 0
    st = 1.1447 * (num / den * n) ** (1.0 / 3.0)
    return int(min(max(int(np.ceil(st)) - 1, 0), int(max_fraction * n)))
