"""Gait-phase-synchronized hip assistance in closed loop (De Groof sec. II-F, III, Figs. 14-15).

Per 1 kHz sample: the gait event detector (:mod:`exo_opt.control.gait_events`) reads the
shank gyroscope of the walking recording; the assistance scheme turns the detected phase into
a torque setpoint — a constant torque τ_a [N·m] in the chosen phases, zero (transparent mode)
elsewhere — which the hip SEA controller (:mod:`exo_opt.control.hip_sea`: rate limit +
low-pass, PD + feed-forward + DOB, safety bounds) tracks. Flexion is positive, so the seed's
extension assistance is τ_a = −35 N·m.

Plant: the identified locked-output SEA model of :mod:`exo_opt.control.hip_sim` whose output
is moved by the walker, θ_L(t) = the recording's hip angle (the thigh cuff follows the thigh;
cuff compliance and backlash are not modelled):

    I θ̈_m + B θ̇_m + K (θ_m − θ_L(t)) = N_p u(t − T_d),      τ = K (θ_m − θ_L)

integrated with RK4 on sub-steps, the motor command delayed by T_d and saturated.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from exo_opt.control.gait_events import detected_events, gait_event_program, score_events
from exo_opt.control.hip_sea import FLAG_ANGLE_BOUND, FLAG_SATURATED, FLAG_TORQUE_BOUND, hip_sea_program
from exo_opt.control.hip_sim import HipPlant
from exo_opt.control.program import PythonStep
from exo_opt.errors import ProblemError
from exo_opt.human.gait_recording import PHASES, GaitRecording

#: De Groof sec. III: transparent mode, 4 km/h, five strides: rms / peak torque error [N·m]
SEED_TRANSPARENT = {"rms_Nm": (0.53, 0.57), "peak_Nm": (2.1, 2.8)}
#: De Groof sec. II-G: stance extension torque reached in normal walking (4 km/h, 1.2 s strides)
#: and in simulated crouch gait (2 km/h; the participant reported lifting at 16 N·m, Fig. 16)
SEED_ASSISTANCE_NM = 35.0
SEED_CROUCH_ASSISTANCE_NM = 16.0


@dataclass
class AssistanceScheme:
    """Constant torque [N·m] in the named phases (:data:`PHASES`); 0 N·m: transparent mode."""

    torque: float = 0.0
    phases: list = field(default_factory=lambda: ["LR", "MidSt"])

    def __post_init__(self):
        bad = [p for p in self.phases if p not in PHASES]
        if bad:
            from exo_opt.errors import UnknownName
            raise UnknownName("gait phase", bad[0], list(PHASES))
        self.index = {PHASES.index(p) for p in self.phases}

    def setpoint(self, phase: int) -> float:
        return float(self.torque) if int(phase) in self.index else 0.0


@dataclass
class GaitRun:
    """Series at 1 kHz: t [s], detected and true phase, setpoint and smoothed setpoint,
    spring torque τ, motor command u [N·m], hip angle [rad], flags of the SEA controller."""

    t: np.ndarray
    phase: np.ndarray
    phase_true: np.ndarray
    tau_d: np.ndarray
    tau_sp: np.ndarray
    tau: np.ndarray
    u: np.ndarray
    hip: np.ndarray
    flags: np.ndarray
    omega_f: np.ndarray


def simulate(rec: GaitRecording, scheme: AssistanceScheme, plant: HipPlant | None = None,
             sea_params: dict | None = None, ged_params: dict | None = None, substeps: int = 4) -> GaitRun:
    """Run detector + scheme + SEA controller on the recording (see the module docstring)."""
    plant = plant or HipPlant()
    m = plant.model
    dt = float(rec.t[1] - rec.t[0])
    sea = hip_sea_program(params=dict(sea_params or {}, dt=dt))
    ged = gait_event_program(params=dict(ged_params or {}, dt=dt))
    cs, cg = PythonStep(sea), PythonStep(ged)
    n = len(rec.t)
    delay = int(round(m.delay / dt))
    buf = [0.0] * (delay + 1)
    out = {k: np.zeros(n) for k in ("phase", "tau_d", "tau_sp", "tau", "u", "flags", "omega_f")}
    th_m, w_m = float(rec.hip_angle[0]), 0.0
    umax = plant.motor_torque_max
    h = dt / substeps
    tt = rec.t
    hip = rec.hip_angle

    def acc(th, w, thl, u):
        return (m.gain * u - m.damping * w - m.stiffness * (th - thl)) / m.inertia

    for k in range(n):
        yg = cg.step([rec.omega[k]])
        ph = int(yg[0])
        sp = scheme.setpoint(ph)
        s = np.array([th_m, w_m, hip[k], 0.0])
        d_mot, d_out = plant.encoders(s)
        ys = cs.step([sp, d_mot, d_out, 1.0])
        buf.append(float(ys[0]))
        ua = float(np.clip(buf.pop(0), -umax, umax))
        out["phase"][k], out["omega_f"][k] = ph, yg[2]
        out["tau_d"][k], out["tau_sp"][k], out["u"][k], out["flags"][k] = sp, ys[1], ys[0], ys[5]
        out["tau"][k] = m.stiffness * (th_m - hip[k])
        t0 = tt[k]
        for j in range(substeps):
            ta, tb = t0 + j * h, t0 + (j + 0.5) * h
            tc = t0 + (j + 1) * h
            la, lb, lc = np.interp([ta, tb, tc], tt, hip)
            k1 = (w_m, acc(th_m, w_m, la, ua))
            k2 = (w_m + 0.5 * h * k1[1], acc(th_m + 0.5 * h * k1[0], w_m + 0.5 * h * k1[1], lb, ua))
            k3 = (w_m + 0.5 * h * k2[1], acc(th_m + 0.5 * h * k2[0], w_m + 0.5 * h * k2[1], lb, ua))
            k4 = (w_m + h * k3[1], acc(th_m + h * k3[0], w_m + h * k3[1], lc, ua))
            th_m += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            w_m += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return GaitRun(tt, out["phase"], rec.phase, out["tau_d"], out["tau_sp"], out["tau"], out["u"], hip,
                   out["flags"], out["omega_f"])


def evaluate(rec: GaitRecording, run: GaitRun, scheme: AssistanceScheme, skip: float = 2.0) -> dict:
    """Figures of merit of a run after ``skip`` seconds.

    gait_events: detected / missed / false / max_error_s (matching window ±25 % of the
    nominal stride); phase_error_rms: RMS event timing error as a share of the stride [%];
    phase_agreement: share of samples whose detected phase is the true one; torque error
    τ − τ_d (transparent mode: τ_d = 0) RMS and peak [N·m] over the samples with a zero
    setpoint whose smoothed setpoint has also returned to zero (|τ_sp| < 0.01 N·m); assistance: mean and RMS error of τ against τ_a on the samples where the
    smoothed setpoint has reached τ_a (within 1 %), and the delivered peak [N·m]."""
    if skip >= rec.t[-1]:
        raise ProblemError(f"skip {skip} s is longer than the recording ({rec.t[-1]:.3g} s)")
    T = float(np.median(rec.stride_times))
    truth = [e for e in rec.events if e[0] > 0.0]
    sc = score_events(detected_events(run.t, run.phase), truth, 0.25 * T)
    k = run.t >= skip
    zero = k & (run.tau_d == 0.0) & (np.abs(run.tau_sp) < 0.01)
    e = run.tau - run.tau_d
    f = run.flags.astype(int)
    res = {"gait_events": {kk: sc[kk] for kk in ("detected", "missed", "false", "max_error_s")},
           "gait_event_errors_per_phase_s": {PHASES[p]: v for p, v in sc["per_phase"].items()},
           "phase_error_rms": (100.0 * sc["rms_error_s"] / T) if sc["rms_error_s"] is not None else None,
           "phase_agreement": float(np.mean(run.phase[k] == run.phase_true[k])),
           "transparent_torque_error_rms_Nm": float(np.sqrt(np.mean(e[zero] ** 2))) if zero.any() else None,
           "transparent_torque_error_peak_Nm": float(np.max(np.abs(e[zero]))) if zero.any() else None,
           "motor_saturated_fraction": float(np.mean((f[k] & FLAG_SATURATED) > 0)),
           "angle_bound_samples": int(np.sum((f & FLAG_ANGLE_BOUND) > 0)),
           "torque_bound_disabled": bool(np.any((f & FLAG_TORQUE_BOUND) > 0)),
           "first_disable_s": (float(run.t[np.argmax((f & FLAG_TORQUE_BOUND) > 0)])
                               if np.any((f & FLAG_TORQUE_BOUND) > 0) else None)}
    if scheme.torque != 0.0:
        held = k & (np.abs(run.tau_sp - scheme.torque) <= 0.01 * abs(scheme.torque))
        res["assistance"] = {
            "setpoint_Nm": scheme.torque, "phases": list(scheme.phases),
            "held_samples": int(held.sum()),
            "mean_torque_Nm": float(np.mean(run.tau[held])) if held.any() else None,
            "tracking_error_rms_Nm": float(np.sqrt(np.mean((run.tau[held] - scheme.torque) ** 2))) if held.any() else None,
            "peak_torque_Nm": float(np.max(np.abs(run.tau[k]))),
        }
    return res
