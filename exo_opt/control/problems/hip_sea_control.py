"""Problem kind ``hip_sea_control``: the hip SEA torque controller (De Groof sec. II-C/D/F),
its closed-loop studies and its generated C.

Problem file keys (SI units; cut-offs in Hz as in the seed's Table 1)::

    kind = "hip_sea_control"
    name = "hip_sea"
    [controller]   any field of exo_opt.control.hip_sea.PARAMS (kp, kd, fd, fb, kff, N, K, B, I,
                   f_sp, r_lim, angle_min, angle_max, torque_max, motor_torque_max, dt, ...)
    [plant]        gain, stiffness, damping, inertia, delay (identified locked-output model),
                   motor_torque_max, quantize
    [steps]        sizes = [5.0, 15.0], duration, t_step
    [pendulum]     inertia, damping, gravity_torque, amplitude, duration, push_until
    [bandwidth]    amplitudes = [5.0, 10.0, 15.0, 20.0] (chirp amplitudes [N m]), f0, f1 [Hz],
                   duration [s], substeps: locked-output chirp experiments
                   (exo_opt.control.hip_bandwidth); result "bandwidth_hz" keyed by amplitude
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_opt.actuators import LockedOutputPlant
from exo_opt.control.hip_sea import PARAMS, hip_sea_program
from exo_opt.control.hip_sim import CONDITIONS, SEED_FIG8, SEED_PENDULUM, HipPlant, HipSEASimulation, pendulum_study, step_study
from exo_opt.control.report import ClosedLoopResult, fmt, plot_panels
from exo_opt.errors import ProblemError
from exo_opt.problems import RunOptions
from exo_opt.config import check_keys, number, numbers

KEYS = {"kind", "name", "controller", "plant", "steps", "pendulum", "bandwidth"}
BANDWIDTH_KEYS = {"amplitudes", "f0", "f1", "duration", "substeps"}
PLANT_KEYS = {"gain", "stiffness", "damping", "inertia", "delay", "motor_torque_max", "quantize"}


@dataclass
class HipSEAControl:
    path: Path
    name: str
    params: dict
    plant: HipPlant
    steps: dict = field(default_factory=dict)
    pendulum: dict = field(default_factory=dict)
    bandwidth: dict | None = None

    def program(self):
        return hip_sea_program(self.name, self.params)

    def recorded_inputs(self, steps: int) -> np.ndarray:
        """Measurements of a closed-loop run: a 15 N m step with smoothing, then a pendulum
        push, with a NaN sample inserted (``steps`` samples in all)."""
        half = max(steps // 2, 1)
        dt = HipSEASimulation(self.plant, self.params).dt
        a = HipSEASimulation(self.plant, self.params).run(half * dt, lambda t: 15.0 if t > 0.02 else 0.0).inputs
        pend = HipPlant(self.plant.model, 2.2, 0.1, 0.0, self.plant.motor_torque_max)
        b = HipSEASimulation(pend, self.params).run((steps - half) * dt, lambda t: 0.0,
                                                    lambda t: 20 * np.sin(2 * np.pi * 1.3 * t)).inputs
        U = np.vstack([a, b])[:steps]
        if len(U) > 10:
            U[len(U) // 3, 1] = np.nan
        return U

    def run(self, options: RunOptions | None = None) -> ClosedLoopResult:
        where = str(self.path)
        sizes = numbers(self.steps, "sizes", where, default=[5.0, 15.0])
        st = step_study(sizes, list(CONDITIONS), number(self.steps, "duration", where, 0.6),
                        number(self.steps, "t_step", where, 0.05), self.plant, self.params)
        pd = self.pendulum
        pend_plant = HipPlant(self.plant.model, number(pd, "inertia", where, 2.2), number(pd, "damping", where, 0.1),
                              number(pd, "gravity_torque", where, 0.0), self.plant.motor_torque_max)
        pe = pendulum_study(number(pd, "duration", where, 5.0), number(pd, "push_until", where, 3.0),
                            number(pd, "amplitude", where, 30.0), pend_plant, self.params)
        locked = HipSEASimulation(self.plant, self.params)
        rho_locked = locked.spectral_radius()
        report = {"kind": "hip_sea_control", "step_response": {c: {str(a): m for a, m in d.items()}
                                                                for c, d in st["metrics"].items()},
                  "seed_fig8": {str(a): v for a, v in SEED_FIG8.items()},
                  "pendulum": {k: v for k, v in pe.items() if k != "series"}, "seed_pendulum": SEED_PENDULUM,
                  "locked_output_spectral_radius": rho_locked}
        lines = ["hip SEA: PD + feed-forward + DOB at 1 kHz, 5 ms transport delay",
                 f"  locked output: spectral radius of the linearized loop {rho_locked:.5f} (< 1: stable)",
                 "  step      condition            overshoot %   rise ms   2% settle ms   (seed: no smoothing / both)"]
        for a in sizes:
            for c in CONDITIONS:
                m = st["metrics"][c][a]
                seed = ""
                if a in SEED_FIG8 and c in ("regular", "rate_limit+lowpass"):
                    i = 0 if c == "regular" else 1
                    s = SEED_FIG8[a]
                    seed = (f"   seed {s['overshoot_percent'][i]:g} / {1e3 * s['rise_time_s'][i]:g} / "
                            f"{1e3 * s['settling_time_s'][i]:g}")
                lines.append(f"  {a:>4g} N m  {c:<20} {fmt(m['overshoot_percent'], 3):>9}   "
                             f"{fmt(1e3 * m['rise_time_s'], 3):>7}   {fmt(1e3 * m['settling_time_s'], 3):>10}{seed}")
        lines.append(f"  pendulum {pend_plant.load_inertia:g} kg m^2 moved by hand: torque error peak "
                     f"{pe['peak_error']:.3g} N m, rms {pe['rms_error']:.3g} N m (seed {SEED_PENDULUM['peak_error']} / "
                     f"{SEED_PENDULUM['rms_error']}), swing {np.degrees(pe['swing_rad']):.0f} deg; after release rms "
                     f"{pe['rms_error_after_release']:.2g} N m; spectral radius {pe['spectral_radius']:.5f} "
                     f"({pe['spectral_radius_without_free_motion']:.4f} without the pendulum's free motion)")
        ser = st["series"]
        series = {"step_responses": {"t": ser[(list(CONDITIONS)[0], sizes[0])].t,
                                     **{f"tau_{c}_{a:g}": ser[(c, a)].tau for c in CONDITIONS for a in sizes}},
                  "pendulum": {"t": pe["series"].t, "tau": pe["series"].tau, "theta_load": pe["series"].theta_load,
                               "u_motor": pe["series"].u}}

        def fig_steps(out):
            t = ser[(list(CONDITIONS)[0], sizes[0])].t
            panels = [(f"{a:g} N m step", [(c, ser[(c, a)].tau) for c in CONDITIONS], "N m") for a in sizes]
            return plot_panels(out / "step_responses.png", t, panels, "hip SEA spring torque, locked output (cf. Fig. 8)")

        def fig_pend(out):
            s = pe["series"]
            panels = [("spring torque (setpoint 0)", [("tau", s.tau)], "N m"),
                      ("pendulum angle", [("theta", np.degrees(s.theta_load))], "deg"),
                      ("motor torque command", [("u", s.u)], "N m")]
            return plot_panels(out / "pendulum.png", s.t, panels, "hip SEA with the pendulum load (cf. Fig. 9)")

        figs = [fig_steps, fig_pend]
        if self.bandwidth is not None:
            figs.append(self._bandwidth(report, lines, series))
        return ClosedLoopResult(report, series, figs, lines,
                                units={**{f"{t}.{k}": "N·m" for t in ("pendulum", "seed_pendulum")
                                          for k in ("peak_error", "rms_error", "rms_error_after_release")},
                                       "locked_output_spectral_radius": "1"})

    def _bandwidth(self, report: dict, lines: list, series: dict):
        """Chirp experiments (exo_opt.control.hip_bandwidth): fills report and lines, returns the Bode figure."""
        from exo_opt.control.bandwidth import plot_bode
        from exo_opt.control.hip_bandwidth import SEED_BANDWIDTH, hip_chirp_study

        where = f"{self.path}: [bandwidth]"
        bw = self.bandwidth
        amps = numbers(bw, "amplitudes", where, default=[5.0, 10.0, 15.0, 20.0])
        f0, f1 = number(bw, "f0", where, 1.0), number(bw, "f1", where, 100.0)
        study = hip_chirp_study(amps, self.plant, self.params, f0, f1, number(bw, "duration", where, 10.0),
                                substeps=int(bw.get("substeps", 4)))
        report["bandwidth_hz"] = {f"{a:g}": v for a, v in study["bandwidth_hz"].items()}
        report["bandwidth_hz_without_saturation"] = study["bandwidth_hz_without_saturation"]
        report["bandwidth_saturated_fraction"] = {f"{a:g}": v for a, v in study["saturated_fraction"].items()}
        report["seed_bandwidth_hz"] = {f"{a:g}": v for a, v in SEED_BANDWIDTH.items()}
        report["bandwidth_chirp"] = {"f0_hz": f0, "f1_hz": f1, "duration_s": number(bw, "duration", where, 10.0),
                                     "kind": "log", "condition": "locked output, no DOB, no setpoint smoothing"}
        lines.append(f"  locked-output chirp {f0:g}-{f1:g} Hz (no DOB, no smoothing), -3 dB bandwidth:")
        for a, v in study["bandwidth_hz"].items():
            seed = f"   seed {SEED_BANDWIDTH[a]:g} Hz" if a in SEED_BANDWIDTH else ""
            lines.append(f"    {a:>4g} N m: {v:.3g} Hz  (motor at its limit {100 * study['saturated_fraction'][a]:.0f} % "
                         f"of the time){seed}")
        lines.append(f"    without the motor limit: {study['bandwidth_hz_without_saturation']:.3g} Hz at any amplitude")
        series["bode"] = {f"f_{a:g}": fr.frequency for a, fr in study["responses"].items()}
        series["bode"].update({f"mag_db_{a:g}": fr.magnitude_db for a, fr in study["responses"].items()})
        series["bode"].update({f"phase_deg_{a:g}": fr.phase_deg for a, fr in study["responses"].items()})

        def fig_bode(out):
            resp = {f"{a:g} N m": fr for a, fr in study["responses"].items()}
            resp["no motor limit"] = study["response_without_saturation"]
            return plot_bode(out / "bode.png", resp, "hip SEA, locked output: spring torque / chirp setpoint")

        return fig_bode


def load(path: Path, table: dict) -> HipSEAControl:
    where = str(path)
    check_keys(table, KEYS, where)
    ctrl = table.get("controller", {})
    check_keys(ctrl, {f.name for f in PARAMS}, f"{where}: [controller]")
    params = {k: number(ctrl, k, where) for k in ctrl}
    if params.get("dt", 0.001) <= 0:
        raise ProblemError(f"{where}: controller dt must be > 0")
    pl = table.get("plant", {})
    check_keys(pl, PLANT_KEYS, f"{where}: [plant]")
    d = LockedOutputPlant()
    model = LockedOutputPlant(*(number(pl, k, where, getattr(d, k)) for k in ("gain", "stiffness", "damping",
                                                                                  "inertia", "delay")))
    plant = HipPlant(model, motor_torque_max=number(pl, "motor_torque_max", where, 0.8),
                     quantize=bool(pl.get("quantize", True)))
    check_keys(table.get("steps", {}), {"sizes", "duration", "t_step"}, f"{where}: [steps]")
    check_keys(table.get("pendulum", {}), {"inertia", "damping", "gravity_torque", "amplitude", "duration",
                                           "push_until"}, f"{where}: [pendulum]")
    bw = table.get("bandwidth")
    if bw is not None:
        check_keys(bw, BANDWIDTH_KEYS, f"{where}: [bandwidth]")
    return HipSEAControl(path, table.get("name", "hip_sea"), params, plant, table.get("steps", {}),
                         table.get("pendulum", {}), bw)
