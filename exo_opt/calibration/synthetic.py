"""Synthetic recordings from any measurement model: known truth, sweeps, sensor noise.

A :class:`Sweep` drives each model input with a sinusoid

    u_i(t) = c_i + a_i sin(2π f_i t + φ_i) + Σ_j k_ij (u_j(t) − c_j)

(a multi-sine when amplitude, frequency and phase are lists: Σ_h a_ih sin(2π f_ih t + φ_ih), e.g.
a designed sweep, :mod:`exo_opt.experiment.sweep`)
(the coupling ``follow = {j: k_ij}`` keeps a joint inside a range that moves with another,
e.g. the PIP actuator band that shifts with the MCP actuator of a finger exoskeleton).
:func:`simulate` evaluates the model with the true parameters on the true inputs, drops
the samples where the model cannot be evaluated (a closure that does not assemble) or that
its ``admissible(θ, U)`` rejects (e.g. joints outside their limits), and
adds independent Gaussian noise of the given σ to inputs and outputs — what the sensors
would have recorded. Columns are named by the model's inputs/outputs (or renamed).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from exo_opt.errors import ProblemError
from exo_opt.signals.recording import Recording
from exo_opt.calibration.models import MeasurementModel


@dataclass
class SineInput:
    """One swept input: center c, amplitude a, frequency f [Hz], phase φ [rad], coupling;
    amplitude, frequency and phase may be lists of one length (a multi-sine)."""

    name: str
    center: float = 0.0
    amplitude: float | list = 0.0
    frequency: float | list = 0.0
    phase: float | list = 0.0
    follow: dict[str, float] = field(default_factory=dict)

    def __post_init__(self):
        sizes = {len(v) for v in (self.amplitude, self.frequency, self.phase) if isinstance(v, (list, tuple))}
        if len(sizes) > 1:
            raise ProblemError(f"sweep of '{self.name}': amplitude, frequency and phase lists differ in length")

    def wave(self, t: np.ndarray, shift: float = 0.0) -> np.ndarray:
        """Σ_h a_h sin(2π f_h t + φ_h + shift) (without the centre)."""
        a, f, ph = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, float))
                                         for v in (self.amplitude, self.frequency, self.phase)))
        return np.sum(a[:, None] * np.sin(2 * np.pi * f[:, None] * t[None, :] + ph[:, None] + shift), axis=0)


@dataclass
class Sweep:
    """Sinusoidal excitation of the model inputs over ``duration`` [s] at ``rate`` [Hz]."""

    inputs: list[SineInput]
    duration: float = 20.0
    rate: float = 100.0

    def __post_init__(self):
        if self.duration <= 0 or self.rate <= 0:
            raise ProblemError(f"sweep duration and rate must be > 0, got {self.duration}, {self.rate}")

    def time(self) -> np.ndarray:
        return np.arange(int(round(self.duration * self.rate))) / self.rate

    def signals(self, names: list[str], t: np.ndarray | None = None, phase_shift: float = 0.0) -> np.ndarray:
        """(len(names), N) true inputs; inputs without a sine are held at 0."""
        t = self.time() if t is None else t
        by = {s.name: s for s in self.inputs}
        for n in by:
            if n not in names:
                from exo_opt.errors import UnknownName

                raise UnknownName("model input", n, names, where="sweep")
        base = {n: by[n].center + by[n].wave(t, phase_shift * (k + 1)) for k, n in enumerate(by)}
        out = np.zeros((len(names), len(t)))
        for i, n in enumerate(names):
            if n in by:
                out[i] = base[n] + sum(kij * (base[j] - by[j].center) for j, kij in by[n].follow.items())
        return out


def simulate(model: MeasurementModel, theta: np.ndarray, sweep: Sweep, noise: dict[str, float],
             rng: np.random.Generator, phase_shift: float = 0.0, time_column: str = "t",
             truth_columns: bool = False) -> Recording:
    """Recording of the model's inputs and outputs at θ under the sweep, with sensor noise.

    noise: {column: σ} (missing: exact). Samples where the model fails are dropped.
    truth_columns: also store the noise-free values as ``<name>_true``.
    """
    t = sweep.time()
    U = sweep.signals(model.inputs, t, phase_shift)
    Y = model.predict(theta, U)
    ok = np.all(np.isfinite(Y), axis=0)
    if hasattr(model, "admissible"):
        ok &= model.admissible(theta, U)
    if ok.sum() < 2:
        raise ProblemError(f"the sweep leaves {int(ok.sum())} valid samples; choose ranges where the model "
                           f"can be evaluated")
    cols = {time_column: t[ok]}
    for names, M in ((model.inputs, U), (model.outputs, Y)):
        for n, v in zip(names, M):
            if n in cols:
                continue
            clean = v[ok]
            s = float(noise.get(n, 0.0))
            cols[n] = clean + s * rng.standard_normal(clean.shape) if s > 0 else clean.copy()
            if truth_columns:
                cols[f"{n}_true"] = clean.copy()
    return Recording(cols, source="<synthetic>")
