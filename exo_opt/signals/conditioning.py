"""Signal conditioning for dynamics identification: spectrum-chosen zero-phase low-pass,
differentiation, border trimming, decimation.

Cut-off from the spectrum. The one-sided power spectral density S(f) of the detrended
signal (Welch, Hann windows) is compared with its noise floor S_n, the median of S over
the upper half of the band (f > f_N / 2, f_N = f_s / 2 the Nyquist frequency, where the
motion of a mechanical system has no power left). The cut-off f_c is the highest
frequency below f_N / 2 at which S still exceeds ``margin`` · S_n (default 10, i.e. 10 dB
above the floor), clamped to [``min_cutoff``, 0.45 f_s]. The white-noise RMS implied by
the floor is σ_n = √(S_n f_N) (reported in the signal's units).

Filtering is a Butterworth low-pass of order ``order`` applied forward and backward
(``scipy.signal.sosfiltfilt``): zero phase, magnitude response |H|², so the effective order
doubles and the −3 dB point moves slightly below f_c. Derivatives are second-order central
differences on the filtered signal over the actual time stamps (``numpy.gradient``). Borders
are trimmed by ``trim`` seconds each side (default 3 / f_c, where the filter transients
live), then every ``decimate``-th sample is kept (f_c must be below the new Nyquist
frequency).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.signal

from exo_opt.errors import DataError, ProblemError


@dataclass(frozen=True)
class ConditioningSettings:
    """cutoff: low-pass cut-off [Hz] (None: chosen from the spectrum); order: Butterworth
    order (per pass); margin: power ratio over the noise floor that still counts as signal;
    min_cutoff [Hz]; trim: seconds removed at each border (None: 3 / cutoff); decimate: keep
    every k-th sample after filtering."""

    cutoff: float | None = None
    order: int = 4
    margin: float = 10.0
    min_cutoff: float = 0.5
    trim: float | None = None
    decimate: int = 1

    def __post_init__(self):
        if self.cutoff is not None and not self.cutoff > 0:
            raise ProblemError(f"cut-off must be > 0 Hz, got {self.cutoff}")
        if self.order < 1 or self.decimate < 1:
            raise ProblemError(f"filter order and decimation must be >= 1, got {self.order}, {self.decimate}")
        if not self.margin > 1:
            raise ProblemError(f"noise margin must be > 1, got {self.margin}")
        if self.trim is not None and self.trim < 0:
            raise ProblemError(f"trim must be >= 0 s, got {self.trim}")


@dataclass(frozen=True)
class SpectralEstimate:
    """cutoff [Hz]; noise_floor: PSD level [unit²/Hz]; noise_rms: √(S_n f_N) [unit]."""

    cutoff: float
    noise_floor: float
    noise_rms: float


def sampling_rate(t: np.ndarray) -> tuple[float, float]:
    """(mean sampling rate [Hz], relative jitter std(Δt)/mean(Δt)) of a time column [s]."""
    dt = np.diff(np.asarray(t, dtype=float))
    if dt.size < 1 or np.any(dt <= 0):
        raise DataError("time stamps must increase")
    return float(1.0 / dt.mean()), float(dt.std() / dt.mean())


def spectral_cutoff(x: np.ndarray, fs: float, margin: float = 10.0, min_cutoff: float = 0.5) -> SpectralEstimate:
    """Cut-off and noise floor of one signal sampled at ``fs`` [Hz] (see module docstring)."""
    x = scipy.signal.detrend(np.asarray(x, dtype=float))
    n = x.size
    if n < 64:
        raise DataError(f"{n} samples are too few to estimate a spectrum (at least 64)")
    f, S = scipy.signal.welch(x, fs=fs, nperseg=min(n, 1024))
    fn = fs / 2
    upper = f > fn / 2
    floor = float(np.median(S[upper]))
    above = np.flatnonzero((S > margin * floor) & (f <= fn / 2))
    fc = float(f[above[-1]]) if above.size else min_cutoff
    fc = float(np.clip(fc, min_cutoff, 0.45 * fs))
    return SpectralEstimate(fc, floor, float(np.sqrt(max(floor, 0.0) * fn)))


def lowpass(x: np.ndarray, fs: float, cutoff: float, order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth low-pass (forward-backward) of x along its first axis."""
    if not 0 < cutoff < fs / 2:
        raise ProblemError(f"cut-off {cutoff:g} Hz must lie in (0, {fs / 2:g}) Hz (Nyquist)")
    sos = scipy.signal.butter(order, cutoff, btype="low", fs=fs, output="sos")
    x = np.asarray(x, dtype=float)
    padlen = min(3 * (2 * len(sos) + 1), x.shape[0] - 1)
    return scipy.signal.sosfiltfilt(sos, x, axis=0, padlen=padlen)


def lowpass_noise_gain(fs: float, cutoff: float, order: int = 4) -> float:
    """White-noise variance ratio g² = σ²_out / σ²_in = Σ_k h_k² of :func:`lowpass` (zero-phase
    Butterworth, forward-backward), h its impulse response (Σ_k h_k = 1).

    For an ideal low-pass g² = 2 f_c / f_s; the forward-backward Butterworth (power gain
    |H(f)|⁴ = (1 + (f/f_c)^(2·order))⁻²) is close to it. Filtered white noise of σ_in has
    σ_out = g σ_in and decorrelates over 1/g² samples. Computed from the impulse response
    at the centre of a zero series 40 cut-off periods long (no border effects)."""
    n = int(max(1025, 2 * int(20 * fs / cutoff) + 1))
    x = np.zeros(n)
    x[n // 2] = 1.0
    h = lowpass(x, fs, cutoff, order)
    return float(np.sum(h ** 2))


def lowpass_impulse_response(fs: float, cutoff: float, order: int = 4, rtol: float = 1e-4) -> np.ndarray:
    """Taps h_{−K..K} of :func:`lowpass` away from the borders (zero-phase, so symmetric;
    Σ h_k = 1): H[x]_i = Σ_k h_k x_{i−k}. Taken at the centre of a zero series 40 cut-off
    periods long, the tails below ``rtol`` × max |h| dropped (K the last tap kept)."""
    n = int(max(1025, 2 * int(20 * fs / cutoff) + 1))
    x = np.zeros(n)
    x[n // 2] = 1.0
    h = lowpass(x, fs, cutoff, order)
    big = np.flatnonzero(np.abs(h) >= rtol * np.max(np.abs(h)))
    K = int(max(n // 2 - big[0], big[-1] - n // 2))
    return h[n // 2 - K: n // 2 + K + 1]


def differentiate(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """dx/dt by second-order central differences on the time stamps t [s] (first axis)."""
    return np.gradient(np.asarray(x, dtype=float), np.asarray(t, dtype=float), axis=0, edge_order=2)


@dataclass
class ConditionedMotion:
    """Filtered, differentiated, trimmed and decimated joint signals (N rows, n joints).

    t [s]; q [rad | m]; v [rad/s | m/s]; a [rad/s² | m/s²]; tau [N·m | N] (None if not given);
    cutoff: the common cut-off used [Hz]; estimates: per signal name, its spectral estimate;
    rows: indices of the kept rows in the raw recording; fs: raw sampling rate [Hz];
    jitter: relative sampling jitter; velocity_source: "recorded" or "differentiated".
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray | None
    cutoff: float
    estimates: dict[str, SpectralEstimate]
    rows: np.ndarray
    fs: float
    jitter: float
    velocity_source: str
    notes: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return {"cutoff_hz": self.cutoff, "sampling_rate_hz": self.fs, "sampling_jitter": self.jitter,
                "velocity": self.velocity_source, "samples_kept": int(self.rows.size),
                "first_row": int(self.rows[0]), "last_row": int(self.rows[-1]),
                "decimation": int(self.rows[1] - self.rows[0]) if self.rows.size > 1 else 1,
                "signals": {k: {"cutoff_hz": e.cutoff, "noise_floor_psd": e.noise_floor, "noise_rms": e.noise_rms}
                            for k, e in self.estimates.items()},
                "notes": list(self.notes)}


def condition_motion(t: np.ndarray, q: np.ndarray, v: np.ndarray | None, tau: np.ndarray | None,
                     names: list[str], settings: ConditioningSettings = ConditioningSettings()) -> ConditionedMotion:
    """Condition joint positions q (N, n), optional recorded velocities v and torques tau.

    The cut-off (when not given) is the largest of the per-joint spectral cut-offs of the
    velocity signals (recorded, else differentiated from the positions), so no joint's
    motion is cut; the same filter is applied to q, v, τ of every joint (the model then
    sees consistently filtered inputs and outputs). q̈ = d/dt of the filtered q̇.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    fs, jitter = sampling_rate(t)
    v_raw = differentiate(q, t) if v is None else np.asarray(v, dtype=float)
    estimates = {}
    for j, name in enumerate(names):
        estimates[f"{name}.velocity"] = spectral_cutoff(v_raw[:, j], fs, settings.margin, settings.min_cutoff)
    if tau is not None:
        for j, name in enumerate(names):
            estimates[f"{name}.torque"] = spectral_cutoff(tau[:, j], fs, settings.margin, settings.min_cutoff)
    fc = settings.cutoff if settings.cutoff is not None else max(
        e.cutoff for k, e in estimates.items() if k.endswith(".velocity"))
    if fc >= fs / 2:
        raise ProblemError(f"cut-off {fc:g} Hz is not below the Nyquist frequency {fs / 2:g} Hz")
    new_nyquist = fs / (2 * settings.decimate)
    if fc > 0.8 * new_nyquist:
        raise ProblemError(f"decimation by {settings.decimate} leaves a Nyquist frequency of {new_nyquist:g} Hz, "
                           f"too close to the cut-off {fc:g} Hz (keep cut-off < 0.8 × Nyquist)")
    qf = lowpass(q, fs, fc, settings.order)
    vf = lowpass(v_raw, fs, fc, settings.order) if v is not None else differentiate(qf, t)
    af = differentiate(vf, t)
    tf = lowpass(tau, fs, fc, settings.order) if tau is not None else None
    trim_s = settings.trim if settings.trim is not None else 3.0 / fc
    k0 = int(np.searchsorted(t, t[0] + trim_s))
    k1 = int(np.searchsorted(t, t[-1] - trim_s, side="right"))
    rows = np.arange(k0, k1, settings.decimate)
    if rows.size < 2:
        raise DataError(f"the recording ({t[-1] - t[0]:.3g} s) is too short for a border trim of {trim_s:.3g} s "
                        "each side")
    notes = []
    if jitter > 0.01:
        notes.append(f"sampling jitter {100 * jitter:.1f} % of the mean step: the filter assumes the mean rate "
                     f"{fs:.4g} Hz")
    return ConditionedMotion(t[rows], qf[rows], vf[rows], af[rows], None if tf is None else tf[rows], float(fc),
                             estimates, rows, fs, jitter, "recorded" if v is not None else "differentiated", notes)
