"""Excitation signals x(t) for simulations and experiments (motor angle [rad] or torque [N·m]).

- :class:`GrowingSine`: A(t) sin(2π f t) with A growing linearly (Yun Fig. 4 protocol:
  sinusoidal sweeps of growing amplitude);
- :class:`Chirp`: A sin(2π (f₀ t + (f₁ − f₀) t² / (2T))), linear (Agarwal eq. 16, whose
  f₁ is (f₁ − f₀)/(2T) here) or logarithmic (De Groof);
- :class:`Sequence`: segments one after the other (each starts at its local t = 0);
- :class:`Sampled`: a recorded signal, linearly interpolated.

:func:`from_table` builds any of them from a problem-file table (SI units).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_opt.errors import ProblemError, UnknownName


@dataclass(frozen=True)
class GrowingSine:
    """frequency f [Hz]; amplitude from ``amplitude_start`` to ``amplitude_end`` over ``duration`` [s]."""

    frequency: float
    amplitude_start: float
    amplitude_end: float
    duration: float

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        a = self.amplitude_start + (self.amplitude_end - self.amplitude_start) * np.clip(t / self.duration, 0, 1)
        return a * np.sin(2 * np.pi * self.frequency * t)


@dataclass(frozen=True)
class Chirp:
    """A sin(φ(t)): amplitude A [rad | N·m] > 0; frequencies f0 → f1 [Hz] (0 ≤ f0 < f1; f0 > 0
    for a logarithmic sweep) over ``duration`` T [s]; ``kind`` "linear" or "logarithmic"
    ("log" is the same).

        linear:       φ = 2π (f0 t + (f1 − f0) t² / (2T)),            f(t) = f0 + (f1 − f0) t / T
        logarithmic:  φ = 2π f0 T / L (exp(t L / T) − 1), L = ln(f1/f0),  f(t) = f0 (f1/f0)^(t/T)

    The one chirp of the project: excitation segments, identification recordings and the
    closed-loop bandwidth experiments (:mod:`exo_opt.control.bandwidth`) all use it."""

    amplitude: float
    f0: float = 1.0
    f1: float = 100.0
    duration: float = 10.0
    kind: str = "linear"

    def __post_init__(self):
        if self.kind not in ("linear", "logarithmic", "log"):
            raise ProblemError(f"chirp kind '{self.kind}' invalid; valid: linear, logarithmic (or log)")
        if self.kind == "log":
            object.__setattr__(self, "kind", "logarithmic")
        if self.kind == "logarithmic" and not self.f0 > 0:
            raise ProblemError(f"a logarithmic chirp needs f0 > 0 (0 < f0 < f1 [Hz]), got f0 = {self.f0}")
        if not (0 <= self.f0 < self.f1) or not self.duration > 0 or not self.amplitude > 0:
            raise ProblemError(f"chirp needs 0 < f0 < f1 [Hz] (f0 = 0 allowed when linear), duration > 0 s and "
                               f"amplitude > 0; got f0 = {self.f0}, f1 = {self.f1}, duration = {self.duration}, "
                               f"amplitude = {self.amplitude}")

    def phase(self, t):
        """Phase φ(t) = 2π ∫₀ᵗ f dt [rad] at time t [s]."""
        t = np.asarray(t, dtype=float)
        if self.kind == "logarithmic":
            L = np.log(self.f1 / self.f0)
            return 2 * np.pi * self.f0 * self.duration / L * (np.exp(t * L / self.duration) - 1.0)
        return 2 * np.pi * (self.f0 * t + (self.f1 - self.f0) * t ** 2 / (2 * self.duration))

    def frequency(self, t):
        """Instantaneous frequency f(t) [Hz]."""
        t = np.asarray(t, dtype=float)
        if self.kind == "logarithmic":
            return self.f0 * (self.f1 / self.f0) ** (t / self.duration)
        return self.f0 + (self.f1 - self.f0) * t / self.duration

    def __call__(self, t):
        """A sin(φ(t))."""
        return self.amplitude * np.sin(self.phase(t))


@dataclass(frozen=True)
class Sequence:
    """Segments played one after the other; each segment needs a ``duration`` [s]."""

    segments: tuple

    @property
    def duration(self) -> float:
        return float(sum(s.duration for s in self.segments))

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        out = np.zeros_like(t)
        start = 0.0
        for k, s in enumerate(self.segments):
            last = k == len(self.segments) - 1
            m = (t >= start) & ((t < start + s.duration) | last)
            out[m] = s(t[m] - start)
            start += s.duration
        return out


@dataclass(frozen=True)
class Sampled:
    """A sampled signal x(t) (e.g. a recorded motor angle), linearly interpolated, held outside."""

    t: np.ndarray
    x: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def __call__(self, t):
        return np.interp(np.asarray(t, dtype=float), self.t, self.x)


def _num(table: dict, key: str, where: str, n: int | None = None):
    if key not in table:
        raise ProblemError(f"{where}: missing '{key}'")
    v = table[key]
    if n is None:
        if not isinstance(v, (int, float)):
            raise ProblemError(f"{where}: '{key}' must be a number, got {v!r}")
        return float(v)
    if not (isinstance(v, list) and len(v) == n and all(isinstance(x, (int, float)) for x in v)):
        raise ProblemError(f"{where}: '{key}' must be a list of {n} numbers, got {v!r}")
    return [float(x) for x in v]


SEGMENT_KEYS = {"growing_sine": {"type", "duration", "frequency", "amplitude"},
                "chirp": {"type", "duration", "frequency", "amplitude", "kind"},
                "sine": {"type", "duration", "frequency", "amplitude"}}


def segment_from_table(table: dict, where: str):
    """One segment: {type = "growing_sine"|"sine"|"chirp", duration [s], frequency [Hz]
    (chirp: [f0, f1]), amplitude (growing_sine: [start, end]), kind (chirp)}."""
    from exo_opt.config import check_keys

    typ = table.get("type")
    if typ not in SEGMENT_KEYS:
        raise UnknownName("excitation type", str(typ), sorted(SEGMENT_KEYS), where=where)
    check_keys(table, SEGMENT_KEYS[typ], where)
    dur = _num(table, "duration", where)
    if dur <= 0:
        raise ProblemError(f"{where}: duration must be > 0 s, got {dur}")
    if typ == "growing_sine":
        a0, a1 = _num(table, "amplitude", where, 2)
        return GrowingSine(_num(table, "frequency", where), a0, a1, dur)
    if typ == "sine":
        a = _num(table, "amplitude", where)
        return GrowingSine(_num(table, "frequency", where), a, a, dur)
    f0, f1 = _num(table, "frequency", where, 2)
    return Chirp(_num(table, "amplitude", where), f0, f1, dur, table.get("kind", "linear"))


def from_table(table, where: str = "excitation"):
    """A Sequence from a list of segment tables (or a single segment table)."""
    segs = table if isinstance(table, list) else [table]
    if not segs:
        raise ProblemError(f"{where}: no segments")
    return Sequence(tuple(segment_from_table(s, f"{where}[{k}]") for k, s in enumerate(segs)))
