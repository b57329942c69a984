"""Torque-tracking metrics (Agarwal et al. 2015, sec. 7.1 and Table 1).

- fidelity F = (1 − var(y − y_d) / var(y)) · 100 %                         (eq. 15)
- RMSE and RMSE as a percentage of the peak desired torque                  (Table 1)
- closed-loop magnitude |G_CL(jω)| = |τ_m(jω)| / |τ_r(jω)| from the single-sided
  amplitude spectra (FFT) of measured and reference torque                  (eq. 16–17),
  optionally smoothed by a moving average over frequency (the seed's "filtered")
- frequency response of a chirp experiment by log-binned H1 averaging (De Groof sec. II-D)
- −3 dB bandwidth: the lowest frequency above which |G| stays below 10^(−3/20) times its
  low-frequency level (or unit gain), interpolated in log f.

Inputs are arrays in SI units; frequencies are in Hz.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from exo_opt.errors import DataError, InvalidValue


def _pair(y, yd):
    y = np.asarray(y, dtype=float).reshape(-1)
    yd = np.asarray(yd, dtype=float).reshape(-1)
    if y.shape != yd.shape:
        raise DataError(f"measured and desired have different lengths ({y.size} vs {yd.size})")
    if y.size < 2:
        raise DataError("needs at least 2 samples")
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(yd))):
        raise DataError("measured or desired torque contains NaN or infinite values")
    return y, yd


def fidelity(y, yd) -> float:
    """Force/torque fidelity F [%] of measured y against desired y_d (Agarwal eq. 15)."""
    y, yd = _pair(y, yd)
    v = np.var(y)
    if v == 0:
        raise DataError("the measured torque is constant: fidelity undefined")
    return float((1 - np.var(y - yd) / v) * 100)


def rmse(y, yd) -> float:
    """Root-mean-square error [units of y]."""
    y, yd = _pair(y, yd)
    return float(np.sqrt(np.mean((y - yd) ** 2)))


def rmse_percent_of_peak(y, yd, peak: str = "measured") -> float:
    """RMSE as a percentage of the peak torque [%] (Agarwal Table 1).

    peak: "measured" (max |y|, default) or "desired" (max |y_d|). The seed's Table 1 divides
    every column of a row by one common peak that is not the nominal 0.15 / 0.30 N·m
    (0.0128/8.76 % = 0.0132/9.00 % = 0.0136/9.28 % ≈ 0.1465 N·m), i.e. the measured one.
    """
    y, yd = _pair(y, yd)
    if peak not in ("measured", "desired"):
        raise InvalidValue(f"peak must be 'measured' or 'desired', got {peak!r}")
    p = float(np.max(np.abs(y if peak == "measured" else yd)))
    if p == 0:
        raise DataError(f"the {peak} torque is zero: percent of peak undefined")
    return rmse(y, yd) / p * 100


def amplitude_spectrum(x, sample_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Single-sided amplitude spectrum: frequencies [Hz] and |X| (a sine of amplitude A gives A)."""
    x = np.asarray(x, dtype=float).reshape(-1)
    n = x.size
    X = np.abs(np.fft.rfft(x)) / n
    X[1:] *= 2
    if n % 2 == 0:
        X[-1] /= 2
    return np.fft.rfftfreq(n, 1.0 / sample_rate), X


@dataclass
class FrequencyResponse:
    """Frequency response estimate: bin frequencies [Hz], complex H (output/input) per bin,
    the band it covers [Hz], and the magnitude |G| [-] used for the bandwidth (|H|, or |H|
    smoothed over frequency when the estimator smooths), warnings about the data."""

    frequency: np.ndarray
    H: np.ndarray
    band: tuple[float, float]
    magnitude: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)

    def __post_init__(self):
        self.frequency = np.asarray(self.frequency, dtype=float)
        self.H = np.asarray(self.H, dtype=complex)
        if self.magnitude is None:
            self.magnitude = np.abs(self.H)

    @property
    def raw_magnitude(self) -> np.ndarray:
        """|H| before any smoothing [-]."""
        return np.abs(self.H)

    @property
    def magnitude_db(self) -> np.ndarray:
        """20 log10 |G| [dB]."""
        return 20 * np.log10(self.magnitude)

    @property
    def phase_deg(self) -> np.ndarray:
        """Unwrapped phase of H [deg]."""
        return np.degrees(np.unwrap(np.angle(self.H)))

    def bandwidth_hz(self, level_db: float = -3.0, reference_level: float | None = 1.0) -> float:
        """Bandwidth [Hz] by :func:`bandwidth_3db` (default: ``level_db`` below 0 dB, i.e. a
        unit-gain reference)."""
        return bandwidth_3db(self.frequency, self.magnitude, reference_level, level_db)

    def to_json(self) -> dict:
        return {"f_hz": self.frequency.tolist(), "magnitude_db": self.magnitude_db.tolist(),
                "phase_deg": self.phase_deg.tolist()}


def band_problems(duration: float, sample_rate: float, band: tuple[float, float],
                  min_cycles: float = 3.0) -> list[str]:
    """Reasons a recording of ``duration`` [s] at ``sample_rate`` [Hz] cannot resolve ``band``
    [Hz]: upper edge at or above Nyquist, fewer than ``min_cycles`` periods of the lower edge."""
    f_lo, f_hi = band
    out = []
    if not (0 < f_lo < f_hi):
        out.append(f"band {f_lo:g}..{f_hi:g} Hz must satisfy 0 < low < high")
        return out
    if f_hi >= sample_rate / 2:
        out.append(f"band upper edge {f_hi:g} Hz is at or above the Nyquist frequency {sample_rate / 2:g} Hz")
    if duration * f_lo < min_cycles:
        out.append(f"recording of {duration:.3g} s is too short for the band: {duration * f_lo:.2g} periods of "
                   f"the lowest frequency {f_lo:g} Hz, at least {min_cycles:g} needed "
                   f"(≥ {min_cycles / f_lo:.3g} s)")
    return out


def closed_loop_magnitude(measured, reference, sample_rate: float, band: tuple[float, float] | None = None,
                          smooth_bins: int = 1, min_reference: float = 1e-3) -> FrequencyResponse:
    """|G_CL(jω)| = |τ_m(jω)| / |τ_r(jω)| (Agarwal eq. 17) over ``band`` [Hz].

    Bins where the reference carries less than ``min_reference`` of its peak amplitude are
    dropped (no excitation, no information). ``smooth_bins`` > 1 applies a moving average
    of that many bins to the magnitude. Raises DataError when the recording cannot
    resolve the band (see :func:`band_problems`).
    """
    y, r = _pair(measured, reference)
    duration = y.size / sample_rate
    f, R = amplitude_spectrum(r, sample_rate)
    if band is None:
        band = (f[1], f[-1] * 0.999)
    problems = band_problems(duration, sample_rate, band)
    if problems:
        raise DataError(problems[0])
    keep = (f >= band[0]) & (f <= band[1]) & (R > min_reference * np.max(R[1:]))
    if np.count_nonzero(keep) < 3:
        raise DataError(f"the reference has no content in {band[0]:g}..{band[1]:g} Hz")
    # the ratio of the two FFTs: its modulus is the ratio of the amplitude spectra (eq. 17)
    H = np.fft.rfft(y)[keep] / np.fft.rfft(r)[keep]
    mag = np.abs(H)
    if smooth_bins > 1:
        k = np.ones(smooth_bins) / smooth_bins
        pad = np.pad(mag, (smooth_bins // 2, smooth_bins - 1 - smooth_bins // 2), mode="edge")
        mag = np.convolve(pad, k, mode="valid")
    return FrequencyResponse(f[keep], H, (float(band[0]), float(band[1])), mag)


def frequency_response(dt: float, u, y, f_lo: float, f_hi: float, bins_per_decade: int = 30) -> FrequencyResponse:
    """H1 estimate of y/u (sampled every dt [s]) averaged over logarithmic bins b in
    [f_lo, f_hi] [Hz] (chirp experiments, De Groof sec. II-D):

        H(f_b) = Σ_{f∈b} Y(f) U*(f) / Σ_{f∈b} |U(f)|²,

    the best linear approximation of a (saturating, delayed) loop at the excitation
    amplitude; each bin is reported at its geometric centre."""
    u = np.asarray(u, float) - np.mean(u)
    y = np.asarray(y, float) - np.mean(y)
    U, Y = np.fft.rfft(u), np.fft.rfft(y)
    f = np.fft.rfftfreq(len(u), dt)
    nb = max(2, int(round(bins_per_decade * np.log10(f_hi / f_lo))))
    edges = np.geomspace(f_lo, f_hi, nb + 1)
    fc, H = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        k = (f >= a) & (f < b)
        if not k.any():
            continue
        fc.append(np.sqrt(a * b))
        H.append(np.sum(Y[k] * np.conj(U[k])) / np.sum(np.abs(U[k]) ** 2))
    return FrequencyResponse(np.array(fc), np.array(H), (float(f_lo), float(f_hi)))


def bandwidth_3db(frequency, magnitude, reference_level: float | None = None, level_db: float = -3.0) -> float:
    """Bandwidth [Hz]: the lowest frequency above which the magnitude stays more than
    |level_db| below ``reference_level`` (default: the mean of the lowest 5 % of the band;
    1.0 for a unit-gain loop), i.e. the last crossing of

        20 log10(|G(f)| / reference_level) = level_db,

    interpolated linearly in log f between the bins around it. inf when the magnitude is
    still above the level at the top of the band; the first frequency when it is below
    everywhere."""
    f = np.asarray(frequency, dtype=float)
    m = np.asarray(magnitude, dtype=float)
    if reference_level is None:
        k = max(1, int(0.05 * f.size))
        reference_level = float(np.mean(m[:k]))
    db = 20 * np.log10(m / reference_level)
    above = np.flatnonzero(db >= level_db)
    if above.size == 0:
        return float(f[0])
    k = int(above[-1])
    if k == len(db) - 1:
        return float("inf")
    x0, x1 = np.log(f[k]), np.log(f[k + 1])
    y0, y1 = db[k], db[k + 1]
    return float(np.exp(x0 + (level_db - y0) * (x1 - x0) / (y1 - y0)))


@dataclass
class TransferEstimate:
    """H1 frequency-response estimate: frequency [Hz], H (complex, output/input), coherence
    γ² [-], number of averaged segments, segment length [samples]."""

    frequency: np.ndarray
    H: np.ndarray
    coherence: np.ndarray
    segments: int
    nperseg: int

    def log_magnitude_sigma(self) -> np.ndarray:
        """Standard error of ln|H| per bin, sqrt((1 − γ²) / (2 n γ²)) (Bendat & Piersol)."""
        g = np.clip(self.coherence, 1e-12, 1 - 1e-12)
        return np.sqrt((1 - g) / (2 * self.segments * g))


def transfer_estimate(u, y, sample_rate: float, f_low: float, cycles: float = 2.0,
                      min_segments: int = 8) -> TransferEstimate:
    """H1 = P_yu / P_uu with Hamming windows and 50 % overlap (like MATLAB ``tfestimate``,
    De Groof sec. II-D); the segment length holds ``cycles`` periods of the lowest frequency
    of interest ``f_low`` [Hz] (next power of two). Coherence estimated from few segments is
    biased towards 1 even where there is no signal, so at least ``min_segments`` averaged
    segments are required: DataError otherwise (chirp too short for the band)."""
    from scipy import signal

    u, y = _pair(u, y)
    nper = int(2 ** np.ceil(np.log2(cycles * sample_rate / f_low)))
    need = (min_segments + 1) * (nper // 2)
    if y.size < need:
        raise DataError(f"recording of {y.size / sample_rate:.3g} s is too short for {f_low:g} Hz: "
                        f"{min_segments} averaged segments of {cycles:g} periods need {need / sample_rate:.3g} s")
    kw = dict(fs=sample_rate, window="hamming", nperseg=nper, noverlap=nper // 2, detrend=False)
    f, Puu = signal.welch(u, **kw)
    _, Pyu = signal.csd(u, y, **kw)
    _, C = signal.coherence(u, y, **kw)
    H = Pyu / np.where(Puu > 0, Puu, np.inf)
    segments = (y.size - nper) // (nper // 2) + 1
    return TransferEstimate(f, H, C, int(segments), nper)
