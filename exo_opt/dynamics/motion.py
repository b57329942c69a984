"""Prescribed input motions for position-controlled actuators.

:class:`OpenCloseCycles`: several coordinates moved together between a start and an end
position (``cycles`` times there and back), the lead coordinate (the first) at a constant
cruise speed ω [rad/s] with constant-acceleration blends of ``blend`` seconds at each end of
a stroke (a trapezoidal speed profile: acceleration ω/blend), ``dwell`` seconds at rest at
each end. All coordinates follow the same normalized path s(t) ∈ [0, 1]:

    q*(t) = q_start + s(t) (q_end − q_start),   v* = ṡ (q_end − q_start),   a* = s̈ (q_end − q_start)

One stroke lasts T = |Δq_lead| / ω + blend. ``phase(t)`` is +1 while closing (start → end),
−1 while opening, 0 at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_opt.errors import ProblemError


@dataclass(frozen=True)
class OpenCloseCycles:
    """start, end: positions [rad | m] of the coordinates; speed: cruise speed of the first
    one [rad/s | m/s]; blend [s]; dwell [s]; cycles; lead_in: rest before the first stroke [s]."""

    start: tuple
    end: tuple
    speed: float
    blend: float = 0.04
    dwell: float = 0.1
    cycles: int = 3
    lead_in: float = 0.05

    def __post_init__(self):
        if len(self.start) != len(self.end) or not self.start:
            raise ProblemError("motion: start and end need the same number of coordinates (>= 1)")
        if not self.speed > 0 or not self.blend > 0 or self.dwell < 0 or self.lead_in < 0 or self.cycles < 1:
            raise ProblemError("motion: speed and blend must be > 0, dwell and lead_in >= 0, cycles >= 1")
        if abs(self.end[0] - self.start[0]) == 0:
            raise ProblemError("motion: the lead coordinate does not move (start = end)")

    @property
    def stroke(self) -> float:
        """Duration of one stroke [s]."""
        return abs(self.end[0] - self.start[0]) / self.speed + self.blend

    @property
    def duration(self) -> float:
        return self.lead_in + self.cycles * 2 * (self.stroke + self.dwell)

    def _s(self, tau: float):
        """Normalized stroke (s, ṡ, s̈) at time tau into a stroke."""
        T, tb = self.stroke, self.blend
        sd = 1.0 / (T - tb)                      # cruise rate of s [1/s]
        acc = sd / tb
        if tau <= 0:
            return 0.0, 0.0, 0.0
        if tau >= T:
            return 1.0, 0.0, 0.0
        if tau < tb:
            return 0.5 * acc * tau ** 2, acc * tau, acc
        if tau > T - tb:
            u = T - tau
            return 1.0 - 0.5 * acc * u ** 2, acc * u, -acc
        return 0.5 * acc * tb ** 2 + sd * (tau - tb), sd, 0.0

    def _where(self, t: float) -> tuple[int, float]:
        """(segment, time into it): 0 rest, 1 closing stroke, 2 rest closed, 3 opening stroke."""
        t0 = t - self.lead_in
        period = 2 * (self.stroke + self.dwell)
        if t0 < 0 or t0 >= self.cycles * period:
            return 0, 0.0
        u = t0 - int(t0 // period) * period
        T = self.stroke
        if u < T:
            return 1, u
        if u < T + self.dwell:
            return 2, 0.0
        if u < 2 * T + self.dwell:
            return 3, u - T - self.dwell
        return 0, 0.0

    def normalized(self, t: float) -> tuple[float, float, float]:
        """(s, ṡ, s̈) of the path at time t [s]."""
        seg, u = self._where(t)
        if seg == 1:
            return self._s(u)
        if seg == 3:
            s, sd, sdd = self._s(u)
            return 1.0 - s, -sd, -sdd
        return (1.0 if seg == 2 else 0.0), 0.0, 0.0

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q*, v*, a*) of every coordinate at time t [s]."""
        s, sd, sdd = self.normalized(t)
        q0, q1 = np.asarray(self.start, float), np.asarray(self.end, float)
        d = q1 - q0
        return q0 + s * d, sd * d, sdd * d

    def breakpoints(self) -> list[float]:
        """Times [s] where the prescribed acceleration jumps (stroke starts, blend ends, stroke
        ends), in order, without 0 and the end."""
        out = []
        T, tb = self.stroke, self.blend
        for k in range(self.cycles):
            t0 = self.lead_in + k * 2 * (T + self.dwell)
            for s0 in (t0, t0 + T + self.dwell):
                out += [s0, s0 + tb, s0 + T - tb, s0 + T]
        return sorted(x for x in set(out) if 0 < x < self.duration)

    def phase(self, t: float) -> int:
        """+1 closing (start → end), −1 opening, 0 at rest."""
        return {1: 1, 3: -1}.get(self._where(t)[0], 0)
