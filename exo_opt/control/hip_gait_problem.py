"""Problem kind ``hip_gait_assistance``: gait-phase-synchronized hip assistance on a
synthesized walking recording (De Groof sec. II-F, III), run by ``exo-opt closed-loop``; the
gait event detector is the program ``exo-opt codegen`` generates.

Problem file keys (SI units; angles in rad, torques in N·m)::

    kind = "hip_gait_assistance"
    name = "gait_events"            # C identifier of the generated detector
    [recording]   stride_time, strides, stride_cv, change_at, stride_time_after, gyro_noise, dt, seed,
                  knee_offset, hip_offset (crouch gait, exo_opt.human.gait_recording)
    [detector]    any field of exo_opt.control.gait_events.PARAMS
    [controller]  any field of exo_opt.control.hip_sea.PARAMS (the SEA controller)
    [plant]       gain, stiffness, damping, inertia, delay, motor_torque_max, quantize
    [[schemes]]   name, torque [N m] (0: transparent), phases = ["LR", "MidSt"], controller = {...}
    skip = 2.0                      # seconds left out of the figures of merit
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_opt.actuators import LockedOutputPlant
from exo_opt.control.gait_events import PARAMS as GED_PARAMS
from exo_opt.control.gait_events import gait_event_program
from exo_opt.control.hip_gait import (SEED_ASSISTANCE_NM, SEED_CROUCH_ASSISTANCE_NM, SEED_TRANSPARENT,
                                      AssistanceScheme, evaluate, simulate)
from exo_opt.control.hip_sea import PARAMS as SEA_PARAMS
from exo_opt.control.hip_sim import HipPlant
from exo_opt.control.report import ClosedLoopResult, plot_panels
from exo_opt.errors import ProblemError
from exo_opt.human.gait_recording import GaitRecordingSpec, synthesize
from exo_opt.config import check_keys, number
from exo_opt.problems import RunOptions

KEYS = {"kind", "name", "recording", "detector", "controller", "plant", "schemes", "skip"}
REC_KEYS = {"stride_time", "strides", "stride_cv", "change_at", "stride_time_after", "gyro_noise", "dt", "seed",
            "knee_offset", "hip_offset"}
PLANT_KEYS = {"gain", "stiffness", "damping", "inertia", "delay", "motor_torque_max", "quantize"}
SCHEME_KEYS = {"name", "torque", "phases", "controller"}


@dataclass
class HipGaitAssistance:
    path: Path
    name: str
    recording: GaitRecordingSpec
    detector: dict
    controller: dict
    plant: HipPlant
    schemes: list = field(default_factory=list)
    skip: float = 2.0

    def program(self):
        return gait_event_program(self.name, dict(self.detector, dt=self.recording.dt))

    def recorded_inputs(self, steps: int) -> np.ndarray:
        """The first ``steps`` gyroscope samples of the recording, with a NaN sample inserted."""
        U = synthesize(self.recording).omega[:steps, None].copy()
        if len(U) > 10:
            U[len(U) // 2, 0] = np.nan
        return U

    def run(self, options: RunOptions | None = None) -> ClosedLoopResult:
        rec = synthesize(self.recording)
        spec = self.recording
        source = ("hip: Winter 2009 reconstruction (exo_opt/human/data); knee: Winter 2009 landmarks "
                  "(exo_opt.human.gait_recording); phases: Perry & Burnfield 2010")
        if spec.crouch:
            source += (f"; crouch: knee minimum raised by {np.degrees(spec.knee_offset):.3g} deg at the same peak, "
                       f"hip flexed by {np.degrees(spec.hip_offset):.3g} deg (exo_opt.human.gait_recording)")
        report = {"kind": "hip_gait_assistance", "recording": {
            "duration_s": float(rec.t[-1]), "strides": len(rec.stride_times),
            "stride_times_s": rec.stride_times.tolist(), "gait": "crouch" if spec.crouch else "normal",
            "knee_offset_rad": spec.knee_offset, "hip_offset_rad": spec.hip_offset, "source": source},
            "seed_transparent": SEED_TRANSPARENT,
            "seed_assistance_Nm": SEED_CROUCH_ASSISTANCE_NM if spec.crouch else SEED_ASSISTANCE_NM, "schemes": {}}
        lines = [f"hip gait assistance{' (crouch gait)' if spec.crouch else ''}: {len(rec.stride_times)} strides, stride time "
                 f"{self.recording.stride_time:g} s" + (f" -> {self.recording.stride_time_after:g} s from stride "
                                                        f"{self.recording.change_at}" if self.recording.change_at
                                                        is not None else "")
                 + f", variability {100 * self.recording.stride_cv:g} %"]
        runs = {}
        for sc in self.schemes:
            scheme = AssistanceScheme(float(sc.get("torque", 0.0)), list(sc.get("phases", ["LR", "MidSt"])))
            pars = dict(self.controller, **sc.get("controller", {}))
            r = simulate(rec, scheme, self.plant, pars, self.detector)
            ev = evaluate(rec, r, scheme, self.skip)
            report["schemes"][sc["name"]] = ev
            runs[sc["name"]] = r
            g = ev["gait_events"]
            lines.append(f"  {sc['name']}: events detected {g['detected']}, missed {g['missed']}, false {g['false']}, "
                         f"max timing error {1e3 * g['max_error_s']:.3g} ms, phase error rms "
                         f"{ev['phase_error_rms']:.3g} % of the stride")
            if ev["transparent_torque_error_rms_Nm"] is not None:
                lines.append(f"    zero-setpoint torque error rms {ev['transparent_torque_error_rms_Nm']:.3g} N m, peak "
                             f"{ev['transparent_torque_error_peak_Nm']:.3g} N m (seed transparent mode: 0.53-0.57 / "
                             f"2.1-2.8 N m)")
            if "assistance" in ev:
                a = ev["assistance"]
                lines.append(f"    assistance {a['setpoint_Nm']:g} N m in {'+'.join(a['phases'])}: mean "
                             f"{a['mean_torque_Nm']:.4g} N m, rms error {a['tracking_error_rms_Nm']:.3g} N m, peak "
                             f"{a['peak_torque_Nm']:.3g} N m; motor at its limit {100 * ev['motor_saturated_fraction']:.2g} % "
                             f"of the time")
            if ev["torque_bound_disabled"]:
                lines.append(f"    safety: torque bound tripped at {ev['first_disable_s']:.3f} s (motor disabled)")
            if ev["angle_bound_samples"]:
                lines.append(f"    safety: angle bound active in {ev['angle_bound_samples']} samples")
        first = next(iter(runs.values()))
        series = {"gait": {"t": rec.t, "omega": rec.omega, "omega_f": first.omega_f, "phase_true": rec.phase,
                           "hip_angle": rec.hip_angle,
                           **{f"phase_{n}": r.phase for n, r in runs.items()},
                           **{f"tau_{n}": r.tau for n, r in runs.items()},
                           **{f"tau_sp_{n}": r.tau_sp for n, r in runs.items()}}}

        def fig(out):
            k = rec.t <= min(rec.t[-1], self.skip + 4 * self.recording.stride_time)
            panels = [("shank angular velocity", [("measured", rec.omega[k]), ("filtered", first.omega_f[k])], "rad/s"),
                      ("gait phase (0 LR ... 6 TerSw)", [("true", rec.phase[k])] + [(n, r.phase[k]) for n, r in runs.items()],
                       "-")]
            panels += [(f"SEA torque, {n}", [("setpoint (smoothed)", r.tau_sp[k]), ("measured", r.tau[k])], "N m")
                       for n, r in runs.items()]
            panels.append(("hip angle", [("hip", np.degrees(rec.hip_angle[k]))], "deg"))
            return plot_panels(out / "gait_assistance.png", rec.t[k], panels,
                               "hip gait-phase-synchronized assistance (cf. De Groof Figs. 14-15)")

        units = {"phase_error_rms": "% of the stride", "phase_agreement": "share of samples (0-1)"}
        return ClosedLoopResult(report, series, [fig], lines, units)


def load(path: Path, table: dict) -> HipGaitAssistance:
    where = str(path)
    check_keys(table, KEYS, where)
    rt = table.get("recording", {})
    check_keys(rt, REC_KEYS, f"{where}: [recording]")
    d = GaitRecordingSpec()
    rec = GaitRecordingSpec(
        number(rt, "stride_time", where, d.stride_time), int(rt.get("strides", d.strides)),
        number(rt, "stride_cv", where, d.stride_cv),
        None if rt.get("change_at", d.change_at) in (None, -1) else int(rt.get("change_at", d.change_at)),
        number(rt, "stride_time_after", where, d.stride_time_after), number(rt, "gyro_noise", where, d.gyro_noise),
        number(rt, "dt", where, d.dt), int(rt.get("seed", d.seed)),
        knee_offset=number(rt, "knee_offset", where, d.knee_offset),
        hip_offset=number(rt, "hip_offset", where, d.hip_offset))
    rec.validate()
    det = table.get("detector", {})
    check_keys(det, {f.name for f in GED_PARAMS}, f"{where}: [detector]")
    det = {k: number(det, k, where) for k in det}
    ctrl = table.get("controller", {})
    check_keys(ctrl, {f.name for f in SEA_PARAMS}, f"{where}: [controller]")
    ctrl = {k: number(ctrl, k, where) for k in ctrl}
    pl = table.get("plant", {})
    check_keys(pl, PLANT_KEYS, f"{where}: [plant]")
    dm = LockedOutputPlant()
    model = LockedOutputPlant(*(number(pl, k, where, getattr(dm, k)) for k in ("gain", "stiffness", "damping",
                                                                                   "inertia", "delay")))
    plant = HipPlant(model, motor_torque_max=number(pl, "motor_torque_max", where, 0.8),
                     quantize=bool(pl.get("quantize", True)))
    schemes = table.get("schemes", [{"name": "transparent", "torque": 0.0}])
    for s in schemes:
        check_keys(s, SCHEME_KEYS, f"{where}: [[schemes]]")
        if "name" not in s:
            raise ProblemError(f"{where}: every [[schemes]] needs a name")
        check_keys(s.get("controller", {}), {f.name for f in SEA_PARAMS}, f"{where}: [[schemes]] controller")
        AssistanceScheme(number(s, "torque", where, 0.0), list(s.get("phases", ["LR", "MidSt"])))
    skip = number(table, "skip", where, 2.0)
    return HipGaitAssistance(path, str(table.get("name", "gait_events")), rec, det, ctrl, plant, schemes, skip)
