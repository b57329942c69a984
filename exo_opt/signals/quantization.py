"""Quantized position signals (encoders): detect the step, and rebuild the motion between
the steps.

An encoder records x_k = Δ·round(x(t_k)/Δ). Used as an exact model input, the staircase
error (uniform in ±Δ/2, σ = Δ/√12, but a deterministic function of the motion, not noise)
biases whatever the model reads from the input's fine structure: where a play engages
(turning points), how a delay shifts it. A 12-bit motor encoder (Δ = 0.088°) errs by as
much as the joint sensor's noise.

**Step** (:func:`quantization_step`): Δ is the smallest gap between distinct recorded
values (refined as the span over its whole number of steps), accepted when every value is
an integer multiple of it from the first (to 0.01 Δ: values written with few digits stay on
the lattice, continuous ones do not) and the signal spans at least ``min_levels`` levels;
else the signal is not quantized.

**Transition-time reconstruction** (:func:`dequantize`). Between samples k and k+1 whose
recorded values differ, the motion crossed the half-way level (x_k + x_{k+1})/2 — at the
mid time t_{k+½} to within half a sample. These crossings are the knots of a piecewise
linear reconstruction. Where the motion turns between two crossings of the same half-level
(a plateau of one recorded level between a rise and a fall), a knot is added mid-plateau at
the extreme of the parabola x = P − c (t − t_m)² through the two crossings and the crossing
before them (and the one after, averaged): h = P − x_½ = c (T/2)² beyond the half-level for
a plateau of duration T, clipped to [0, Δ] (the motion stayed within the recorded level's
cell). Before the first crossing and after the
last the recorded value is kept. For a motion that is smooth on the scale of a sample the
error falls from Δ/√12 to a fraction of it (tested at 12 bits: a slow sine 4× lower RMS
and its extremes within 0.02 Δ; at speeds of several steps per sample the crossing times are
only known to half a sample, and the gain is 2×).
"""

from __future__ import annotations

import numpy as np


def quantization_step(x: np.ndarray, min_levels: int = 8) -> float | None:
    """The quantization step Δ of a recorded signal [its unit], or None when the signal is
    not on a lattice (or spans fewer than ``min_levels`` levels)."""
    x = np.asarray(x, dtype=float)
    if x.size < 2 or not np.all(np.isfinite(x)):
        return None
    levels = np.unique(x)
    if levels.size < min_levels:
        return None
    step = float(np.min(np.diff(levels)))
    if step <= 0:
        return None
    # refined over the whole span, so values written with few digits do not drift off it
    step = float(levels[-1] - levels[0]) / round(float(levels[-1] - levels[0]) / step)
    k = (levels - levels[0]) / step
    if np.max(np.abs(k - np.round(k))) > 0.01:
        return None
    return step


def dequantize(x: np.ndarray, t: np.ndarray, step: float) -> np.ndarray:
    """Continuous estimate of a quantized signal x (step Δ = ``step``) at the times t [s]
    (module docstring: knots at the mid-time of each level change, at the half-way level;
    one mid-plateau knot at each turning point)."""
    x = np.asarray(x, dtype=float)
    t = np.asarray(t, dtype=float)
    dx = np.diff(x)
    k = np.flatnonzero(dx != 0)
    if k.size < 2:
        return x.copy()
    tk = 0.5 * (t[k] + t[k + 1])
    xk = 0.5 * (x[k] + x[k + 1])
    sgn = np.sign(dx[k])
    # a turn between change i and i + 1: the motion rose through a half-level and fell back
    # through the same one (or the reverse) — one recorded level in between
    i = np.flatnonzero((sgn[1:] != sgn[:-1]) & (xk[1:] == xk[:-1]))
    if i.size:
        tm = 0.5 * (tk[i] + tk[i + 1])
        half = 0.5 * (tk[i + 1] - tk[i])
        # the parabola x = P − c (t − t_m)² through the two crossings and the crossing before
        # (and after) them: h = P − x_i = c·half², averaged over the two sides where present
        hs = []
        for j in (i - 1, i + 2):
            ok = (j >= 0) & (j < tk.size)
            jj = np.clip(j, 0, tk.size - 1)
            den = (tk[jj] - tm) ** 2 - half ** 2
            c = np.abs(xk[i] - xk[jj]) / np.where(ok & (den > 0), den, np.inf)
            hs.append(np.where(ok & (den > 0), c * half ** 2, np.nan))
        H = np.vstack(hs)
        n = np.sum(np.isfinite(H), axis=0)
        h = np.clip(np.where(n > 0, np.nansum(H, axis=0) / np.maximum(n, 1), 0.0), 0.0, step)
        tt = np.concatenate([tk, tm])
        xx = np.concatenate([xk, xk[i] + sgn[i] * h])
        order = np.argsort(tt, kind="stable")
        tk, xk = tt[order], xx[order]
    out = np.interp(t, tk, xk)
    out[t < tk[0]] = x[t < tk[0]]
    out[t > tk[-1]] = x[t > tk[-1]]
    return out
