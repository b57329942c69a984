"""Synthesized walking recording: shank angular velocity and hip angle with known gait events.

Source curves. Hip flexion angle: :class:`exo_opt.human.gait.HipGaitProfile` (the shipped
reconstruction of D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed.,
2009, ch. 5, natural cadence). Knee flexion angle: a periodic cubic spline through landmark
values read approximately (about ±3°) from the same chapter's normative knee curve
(:data:`KNEE_LANDMARKS_DEG`), smoothed to the same number of Fourier harmonics. These are
reconstructions of published normative curves, not subject data.

Sagittal shank inclination (forward rotation positive, flexion-positive joint angles) and the
angular velocity a shank gyroscope measures:

    φ_s = θ_hip − θ_knee,      ω_s = dφ_s/dt = (θ̂'_hip(c) − θ̂'_knee(c)) / T_i      [rad, rad/s]

with c ∈ [0, 1) the gait-cycle fraction inside stride i of duration T_i [s] (c advances
linearly within each stride). Stride times: T_i = T (1 + σ ε_i), ε_i ~ N(0, 1) (stride-to-stride
variability σ, fixed seed), and from stride ``change_at`` on the nominal time becomes
``stride_time_after`` (a speed change mid-run; joint-angle amplitudes are kept, only the
timing scales). The gyroscope adds white noise of σ_ω [rad/s].

Crouch gait (a documented transformation of the normal curves, not subject data). Crouch
gait in cerebral palsy walks with excessive knee and hip flexion throughout stance (Rodda &
Graham 2001, Eur. J. Neurol. 8 suppl. 5; Steele et al. 2010, J. Biomech. 43, grade crouch by
the minimum knee flexion in stance). With offsets Δ_k (knee) and Δ_h (hip) [rad]:

    θ_knee,c = θ_min + Δ_k + (θ_knee − θ_min) (θ_max − θ_min − Δ_k) / (θ_max − θ_min)
    θ_hip,c  = θ_hip + Δ_h

(θ_min, θ_max the extremes of the normal knee curve): the knee never extends below
θ_min + Δ_k, keeps its peak swing flexion, and so moves through a smaller range; the hip is
flexed by Δ_h throughout (hip extension deficit). The phase timing (Perry & Burnfield) is
kept. The values of Δ_k, Δ_h are the problem file's, stated there.

True gait phases (Perry & Burnfield, *Gait Analysis: Normal and Pathological Function*,
2nd ed., 2010): loading response 0–12 %, mid-stance 12–31 %, terminal stance 31–50 %,
pre-swing 50–62 %, initial swing 62–75 %, mid-swing 75–87 %, terminal swing 87–100 % of the
stride from initial contact (:data:`PHASE_STARTS`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_opt.errors import ProblemError
from exo_opt.human.gait import HipGaitProfile, _evaluate, _fourier

#: knee flexion landmarks (gait-cycle fraction, deg), Winter 2009 ch. 5, read approximately
KNEE_LANDMARKS_DEG = [(0.0, 5.0), (0.05, 12.0), (0.15, 19.0), (0.25, 13.0), (0.40, 5.0), (0.50, 10.0),
                      (0.60, 38.0), (0.65, 52.0), (0.72, 62.0), (0.80, 50.0), (0.90, 20.0), (0.95, 7.0),
                      (1.0, 5.0)]
PHASES = ("LR", "MidSt", "TerSt", "PreSw", "InSw", "MidSw", "TerSw")
#: start of each phase as a fraction of the stride (Perry & Burnfield 2010)
PHASE_STARTS = (0.0, 0.12, 0.31, 0.50, 0.62, 0.75, 0.87)


@dataclass(frozen=True)
class GaitRecordingSpec:
    """stride_time T [s]; strides; stride_cv σ [-]; change_at: first stride of the new speed
    (None: no change); stride_time_after [s]; gyro_noise σ_ω [rad/s]; dt [s]; seed;
    knee_offset Δ_k, hip_offset Δ_h [rad]: crouch gait (0, 0: normal walking)."""

    stride_time: float = 1.2
    strides: int = 20
    stride_cv: float = 0.02
    change_at: int | None = 10
    stride_time_after: float = 1.0
    gyro_noise: float = 0.05
    dt: float = 0.001
    seed: int = 0
    harmonics: int = 8
    knee_offset: float = 0.0
    hip_offset: float = 0.0

    @property
    def crouch(self) -> bool:
        return self.knee_offset != 0.0 or self.hip_offset != 0.0

    def validate(self) -> None:
        if not (self.stride_time > 0 and self.stride_time_after > 0 and self.dt > 0 and self.strides >= 2):
            raise ProblemError("gait recording needs stride times > 0 s, dt > 0 s and at least 2 strides")
        if not 0 <= self.stride_cv < 0.2 or self.gyro_noise < 0:
            raise ProblemError(f"stride_cv must be in [0, 0.2) and gyro_noise >= 0; got {self.stride_cv}, "
                               f"{self.gyro_noise}")
        lo, hi = knee_range(self.harmonics)
        if not 0.0 <= self.knee_offset < hi - lo:
            raise ProblemError(f"knee_offset must be in [0, {np.degrees(hi - lo):.1f}) deg (the normal knee range); "
                               f"got {np.degrees(self.knee_offset):.1f} deg")
        if not 0.0 <= self.hip_offset <= np.radians(45.0):
            raise ProblemError(f"hip_offset must be in [0, 45] deg (extra hip flexion of crouch); got "
                               f"{np.degrees(self.hip_offset):.1f} deg")


@dataclass
class GaitRecording:
    """Samples t [s], shank angular velocity omega (measured, noisy) and omega_true [rad/s],
    hip angle [rad] and hip velocity [rad/s], gait-cycle fraction cycle [0, 1), true phase
    index (0..6, :data:`PHASES`); events: (time [s], phase index entered) of every true phase
    start, and the initial contact ending the last stride; stride_times [s]."""

    t: np.ndarray
    omega: np.ndarray
    omega_true: np.ndarray
    hip_angle: np.ndarray
    hip_velocity: np.ndarray
    cycle: np.ndarray
    phase: np.ndarray
    events: list
    stride_times: np.ndarray


def knee_coefficients(harmonics: int = 8) -> np.ndarray:
    """Fourier coefficients of the knee flexion reconstruction over the gait-cycle fraction."""
    from scipy.interpolate import CubicSpline

    ph = np.array([p for p, _ in KNEE_LANDMARKS_DEG])
    ang = np.radians([a for _, a in KNEE_LANDMARKS_DEG])
    u = np.linspace(0.0, 1.0, 257)
    return _fourier(u, CubicSpline(ph, ang, bc_type="periodic")(u), harmonics)


def knee_range(harmonics: int = 8) -> tuple[float, float]:
    """(θ_min, θ_max) [rad] of the normal knee flexion reconstruction over the cycle."""
    k = _evaluate(knee_coefficients(harmonics), np.linspace(0.0, 1.0, 1001))
    return float(k.min()), float(k.max())


def synthesize(spec: GaitRecordingSpec | None = None) -> GaitRecording:
    """Walking recording of ``spec`` (see the module docstring)."""
    spec = spec or GaitRecordingSpec()
    spec.validate()
    rng = np.random.default_rng(spec.seed)
    nominal = np.array([spec.stride_time if spec.change_at is None or i < spec.change_at else spec.stride_time_after
                        for i in range(spec.strides)])
    T = nominal * (1.0 + spec.stride_cv * rng.standard_normal(spec.strides))
    starts = np.concatenate([[0.0], np.cumsum(T)])
    t = np.arange(int(np.floor(starts[-1] / spec.dt))) * spec.dt
    i = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, spec.strides - 1)
    c = (t - starts[i]) / T[i]
    hip = HipGaitProfile(stride_time=1.0, harmonics=spec.harmonics)
    knee = knee_coefficients(spec.harmonics)
    hip_angle = hip.angle(c) + spec.hip_offset
    hip_vel = hip.angle(c, 1) / T[i]
    knee_scale = 1.0
    if spec.knee_offset:
        lo, hi = knee_range(spec.harmonics)
        knee_scale = (hi - lo - spec.knee_offset) / (hi - lo)
    omega_true = hip_vel - knee_scale * _evaluate(knee, c, 1) / T[i]
    omega = omega_true + spec.gyro_noise * rng.standard_normal(t.size)
    starts_arr = np.array(PHASE_STARTS)
    phase = np.searchsorted(starts_arr, c, side="right") - 1
    events = [(float(starts[k] + f * T[k]), j) for k in range(spec.strides) for j, f in enumerate(PHASE_STARTS)]
    events.append((float(starts[-1]), 0))          # the initial contact that ends the last stride
    return GaitRecording(t, omega, omega_true, hip_angle, hip_vel, c, phase.astype(int), events, T)
