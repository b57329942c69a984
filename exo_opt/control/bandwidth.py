"""Closed-loop torque bandwidth by simulated chirp experiments (De Groof sec. II-D,
Agarwal 2015 sec. 7.1.3 / 8.1.3).

Excitation (:class:`exo_opt.signals.excitation.Chirp`, the project's one chirp). A chirp torque
setpoint of amplitude A [N·m] sweeping f0 → f1 [Hz] in T [s]:

    logarithmic (De Groof: "1-100 Hz logarithmic chirp"):
        τ_d(t) = A sin(2π f0 T/ln(f1/f0) · (exp(t ln(f1/f0)/T) − 1)),   f(t) = f0 (f1/f0)^(t/T)
    linear (Agarwal eq. 16, τ_d = τ_A sin(2π(f0 + f1' t) t) with f1' = (f1 − f0)/(2T)):
        τ_d(t) = A sin(2π (f0 t + (f1 − f0) t²/(2T))),                     f(t) = f0 + (f1 − f0) t/T

Frequency response and bandwidth. From the sampled setpoint u and the delivered torque y,
:func:`exo_opt.signals.metrics.frequency_response` (H1 averaged over logarithmic frequency
bins) and :func:`exo_opt.signals.metrics.bandwidth_3db` (the lowest frequency above which |H|
stays below −3 dB; "over f1" when it never drops) — one implementation, in the signals layer.

A second-order model G(s) = g ω_n² / (s² + 2ζω_n s + ω_n²) is identified from the same
time series (least squares on the simulated response, :func:`fit_second_order`) and its
fit is reported as in MATLAB ``compare``: fit = 100 (1 − ‖y − ŷ‖ / ‖y − ȳ‖) [%].
"""

from __future__ import annotations

import numpy as np


def simulate_second_order(dt: float, u: np.ndarray, gain: float, wn: float, zeta: float) -> np.ndarray:
    """Response of g ω_n²/(s² + 2ζω_n s + ω_n²) to u held over each sample (exact ZOH
    discretization, run as a difference equation)."""
    from scipy.signal import cont2discrete, lfilter

    num, den, _ = cont2discrete(([gain * wn ** 2], [1.0, 2 * zeta * wn, wn ** 2]), dt, method="zoh")
    return lfilter(np.ravel(num), den, np.asarray(u, float))


def fit_percent(y: np.ndarray, y_hat: np.ndarray) -> float:
    """100 (1 − ‖y − ŷ‖ / ‖y − ȳ‖) [%] (normalized RMS fit)."""
    return float(100.0 * (1.0 - np.linalg.norm(y - y_hat) / np.linalg.norm(y - np.mean(y))))


def fit_second_order(dt: float, u: np.ndarray, y: np.ndarray, wn0: float) -> dict:
    """Identify (g, ω_n [rad/s], ζ) of a second-order model from u → y by nonlinear least
    squares on the simulated output; returns them with the fit [%] and f_n = ω_n/2π [Hz]."""
    from scipy.optimize import least_squares

    def res(x):
        return simulate_second_order(dt, u, x[0], np.exp(x[1]), np.exp(x[2])) - y

    best = None
    for z0 in (0.3, 0.7, 1.5):
        sol = least_squares(res, [1.0, np.log(wn0), np.log(z0)], method="lm")
        if best is None or sol.cost < best.cost:
            best = sol
    g, wn, zeta = best.x[0], float(np.exp(best.x[1])), float(np.exp(best.x[2]))
    y_hat = simulate_second_order(dt, u, g, wn, zeta)
    return {"gain": float(g), "wn_rad_s": wn, "fn_hz": wn / (2 * np.pi), "zeta": zeta,
            "fit_percent": fit_percent(y, y_hat)}


def plot_bode(path, responses: dict, title: str, level_db: float = -3.0):
    """Bode figure (magnitude [dB], phase [deg] against f [Hz], log axis) of {label: FrequencyResponse}."""
    from exo_opt.io import savefig_atomic
    from exo_opt.model.plots import plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for label, fr in responses.items():
        bw = fr.bandwidth_hz(level_db)
        lab = f"{label}: {bw:.3g} Hz" if np.isfinite(bw) else f"{label}: > {fr.frequency[-1]:.3g} Hz"
        a1.semilogx(fr.frequency, fr.magnitude_db, label=lab)
        a2.semilogx(fr.frequency, fr.phase_deg, label=label)
    a1.axhline(level_db, color="k", lw=0.8, ls="--")
    a1.set_ylabel("magnitude [dB]")
    a2.set_ylabel("phase [deg]")
    a2.set_xlabel("frequency [Hz]")
    a1.legend(fontsize=8, title="-3 dB bandwidth")
    a1.grid(True, which="both", alpha=0.3)
    a2.grid(True, which="both", alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    savefig_atomic(fig, path, dpi=110)
    plt.close(fig)
    return path
