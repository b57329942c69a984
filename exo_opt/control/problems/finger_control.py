"""Problem kind ``finger_control``: a finger (or exoskeleton-joint) torque controller, its
closed-loop simulation and its generated C.

Problem file keys (SI units, angles in rad)::

    kind = "finger_control"
    model = "../urdf/index_finger_exo.urdf"
    controller = "finger"            # "finger" (Agarwal eq. 11 + allocation) | "exo" (eq. 8)
    name = "finger_ctrl"             # C identifier of the generated code
    dt = 0.002                       # sample time [s] (500 Hz)
    joints = ["mcp", "pip"]
    zero_angles = "rest"             # motor zero: "rest" (relaxed finger of the plant) or [rad, ...]
    newton_iterations = 3
    controller_parameters = {}       # geometry the controller uses {name: value} (default nominal)
    [[sea]] ...                      # the controller's SEA models and limits (exo_opt.control.problems.readers)
    [gains]  loop_gain, f_integral, f_derivative  (normalized design)  or  kp, kd, ki = [...]
             integral_max, f_filter
    [reactions] joints, max          # optional reaction-force bounds of the allocation QP
    qp_solver = "auto"               # allocation QP: "auto" (dense active set when small) | "active_set" | "osqp"
    [qp] ...                         # OSQP settings (qp_solver = "osqp")
    [plant]  parameters = {}, damping = [...] (exoskeleton joints), finger_damping = [...],
             motor_time_constant, angle_noise, seed, substeps,
             passive = "shipped" (exo_opt.human coefficients) | "none" (model-file springs only)
    [[plant.sea]]                    # true SEAs (default: the controller's)
    [[plant.passive]]                # or per joint: A, B, C, D, E, F (Agarwal eq. 14)
    [trajectory] amplitude, mean, phase, frequency, duration, skip
    [[variants]] name, plant = {...}, gains = {...}    # extra runs (sensitivity)
    [seed] normalized_rms_percent = [..], rms_Nm = [..], source = "..."   # seed numbers to compare
    [bandwidth] amplitude [N m], f0, f1 [Hz], duration [s], kind = "linear" | "log",
                plant_backlash = [c_r, c_l] [rad]   # locked-joint SEA chirps
                (exo_opt.control.finger_bandwidth); result "bandwidth_hz" per SEA joint
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from exo_opt.human.passive_torque import COEFFICIENTS, PassiveJointTorque, finger_passive_torques
from exo_opt.control.finger import (FINGER_QP, FingerControllerSpec, PIDGains, default_gains, exo_torque_program,
                              finger_torque_program)
from exo_opt.control.finger_sim import FingerPlant, FingerSimulation, sinusoid
from exo_opt.control.report import ClosedLoopResult, fmt, plot_panels
from exo_opt.errors import ProblemError
from exo_opt.output import progress_bar
from exo_opt.problems import RunOptions
from exo_opt.control.problems import readers as C
from exo_opt.config import check_keys, format_quantity, number, numbers

KEYS = {"kind", "model", "controller", "name", "dt", "joints", "zero_angles", "newton_iterations",
        "controller_parameters", "sea", "gains", "reactions", "qp", "qp_solver", "plant", "trajectory", "variants", "seed",
        "bandwidth"}
BANDWIDTH_KEYS = {"amplitude", "f0", "f1", "duration", "kind", "plant_backlash"}
PLANT_KEYS = {"parameters", "damping", "finger_damping", "motor_time_constant", "angle_noise", "seed", "substeps",
              "sea", "passive"}
TRAJ_KEYS = {"amplitude", "mean", "phase", "frequency", "duration", "skip"}
GAIN_KEYS = {"loop_gain", "f_integral", "f_derivative", "kp", "kd", "ki", "integral_max", "f_filter"}


def _gains(tab: dict, seas, where: str) -> PIDGains:
    check_keys(tab, GAIN_KEYS, where)
    n = len(seas)
    if any(k in tab for k in ("kp", "kd", "ki")):
        g = PIDGains(numbers(tab, "kp", where, n, 0.0), numbers(tab, "kd", where, n, 0.0),
                     numbers(tab, "ki", where, n, 0.0))
    else:
        g = default_gains(seas, number(tab, "loop_gain", where, 0.5), number(tab, "f_integral", where, 2.0),
                          number(tab, "f_derivative", where, 0.0))
    g.integral_max = numbers(tab, "integral_max", where, n, 0.05)
    g.f_filter = number(tab, "f_filter", where, 20.0)
    return g


def _passive(spec, joints: list[str], where: str) -> list:
    """Passive finger torques: "shipped" (exo_opt.human data), "none" (model-file springs
    only) or one [[plant.passive]] table of coefficients A..F per joint."""
    if spec == "none":
        return [None] * len(joints)
    if spec == "shipped":
        shipped = finger_passive_torques()
        for j in joints:
            if j not in shipped:
                from exo_opt.errors import UnknownName
                raise UnknownName("passive-torque joint", j, sorted(shipped), where=where)
        return [shipped[j] for j in joints]
    if not isinstance(spec, list) or len(spec) != len(joints):
        raise ProblemError(f"{where}: passive must be \"shipped\", \"none\" or one [[plant.passive]] table "
                           f"per joint ({', '.join(joints)})")
    out = []
    for j, row in zip(joints, spec):
        check_keys(row, set(COEFFICIENTS), f"{where} passive {j}")
        out.append(PassiveJointTorque(j, *(number(row, c, f"{where} passive {j}") for c in COEFFICIENTS)))
    return out


@dataclass
class FingerControl:
    """The loaded problem (see module docstring)."""

    path: Path
    table: dict
    controller: str
    name: str
    spec: FingerControllerSpec
    plant_table: dict
    trajectory: dict
    variants: list = field(default_factory=list)
    seed: dict = field(default_factory=dict)

    # ----------------------------------------------------------------- pieces
    def plant(self, overrides: dict | None = None) -> FingerPlant:
        tab = {**self.plant_table, **(overrides or {})}
        where = f"{self.path}: [plant]"
        check_keys(tab, PLANT_KEYS, where)
        truth = C.model(self.path, self.table)
        truth.set_parameters(truth.parameter_vector(tab.get("parameters", {})))
        n = len(self.spec.seas)
        if "sea" in tab:
            seas, _ = C.seas(self.path, {"sea": tab["sea"]}, truth)
        else:
            seas = list(self.spec.seas)
        joints = list(self.spec.joints or truth.roles["limb"][:n])
        passive = _passive(tab.get("passive", "none"), joints, where)
        try:
            return FingerPlant(truth, seas, passive, joints, numbers(tab, "finger_damping", where, n, 0.0),
                               numbers(tab, "damping", where, n, 0.002),
                               number(tab, "motor_time_constant", where, 0.005),
                               number(tab, "angle_noise", where, 0.0), int(tab.get("seed", 0)))
        except ValueError as exc:
            raise ProblemError(f"{where}: {exc}") from None

    def controller_spec(self, plant: FingerPlant | None = None, gains: dict | None = None) -> FingerControllerSpec:
        spec = self.spec
        if self.table.get("zero_angles", "rest") == "rest":
            plant = plant or self.plant()
            spec = replace(spec, zero_angles=list(plant.theta_rest_exo))
        if gains:
            spec = replace(spec, gains=_gains({**self.table.get("gains", {}), **gains}, spec.seas, f"{self.path}: gains"))
        return spec

    def program(self, plant: FingerPlant | None = None, gains: dict | None = None):
        spec = self.controller_spec(plant, gains)
        if self.controller == "finger":
            return finger_torque_program(spec, self.name)
        return exo_torque_program(spec, self.name)

    def tau_d(self):
        tr = self.trajectory
        n = len(self.spec.seas)
        w = f"{self.path}: [trajectory]"
        return sinusoid(numbers(tr, "amplitude", w, n), numbers(tr, "mean", w, n, 0.0),
                        number(tr, "frequency", w, 0.5), numbers(tr, "phase", w, n, 0.0))

    def simulate(self, duration: float | None = None, variant: dict | None = None):
        variant = variant or {}
        plant = self.plant(variant.get("plant"))
        prog = self.program(plant, variant.get("gains"))
        sim = FingerSimulation(plant, prog, self.spec.dt, int(self.plant_table.get("substeps", 8)), self.controller)
        dur = duration or number(self.trajectory, "duration", str(self.path), 10.0)
        return sim.run(dur, self.tau_d()), plant, prog

    def recorded_inputs(self, steps: int) -> np.ndarray:
        """Measurements of a closed-loop run (``steps`` samples) with a NaN sample inserted."""
        res, _, _ = self.simulate(duration=steps * self.spec.dt)
        U = res.inputs.copy()
        if len(U) > 10:
            U[len(U) // 2, len(self.spec.seas)] = np.nan
        return U

    # -------------------------------------------------------------------- run
    def run(self, options: RunOptions | None = None) -> ClosedLoopResult:
        options = options or RunOptions()
        dur = options.duration
        skip = number(self.trajectory, "skip", str(self.path), 0.5)
        runs = [{"name": "nominal"}] + list(self.variants)
        joints = list(self.spec.joints or self.spec.system.roles["limb"][: len(self.spec.seas)])
        report = {"kind": "finger_control", "controller": self.controller, "dt": self.spec.dt,
                  "trajectory": self.trajectory, "runs": {}}
        lines = [f"{self.spec.system.name}: {self.controller}-joint torque control at {1 / self.spec.dt:g} Hz, "
                 f"sinusoids at {self.trajectory.get('frequency', 0.5)} Hz"]
        nominal = None
        bar = progress_bar(total=len(runs), desc="closed-loop", unit="run", enabled=options.progress)
        for v in runs:
            bar.set_postfix_str(v["name"])
            res, plant, prog = self.simulate(dur, v)
            bar.update(1)
            m = res.metrics(skip, joints)
            flags = res.flags.astype(int)
            m["flags"] = {name: int(np.sum((flags & bit) > 0)) for bit, name in prog.flags.items()}
            m["samples"] = int(len(res.t))
            report["runs"][v["name"]] = m
            cells = "  ".join(f"{j} {fmt(m[j]['normalized_rms_percent'])} % ({fmt(1e3 * m[j]['rms_Nm'])} mN m)"
                              for j in joints)
            sat = m["flags"].get("motor_command_saturated", 0)
            lines.append(f"  {v['name']:<30} normalized RMS: {cells}" + (f"  [motor window reached in {sat} samples]"
                                                                          if sat else ""))
            if nominal is None:
                nominal = (res, plant)
        bar.close()
        if self.seed:
            report["seed"] = self.seed
            s = self.seed
            if "normalized_rms_percent" in s:
                lines.append("  seed: " + "  ".join(f"{j} {v} %" for j, v in zip(joints, s["normalized_rms_percent"]))
                             + f" ({s.get('source', '')})")
            if "rms_Nm" in s:
                lines.append("  seed: " + "  ".join(f"{j} {1e3 * v:.3g} mN m" for j, v in zip(joints, s["rms_Nm"]))
                             + f" ({s.get('source', '')})")
        res, plant = nominal
        report["plant"] = {"rest_finger_angles": plant.rest_theta.tolist(),
                           "rest_exo_angles": plant.theta_rest_exo.tolist(), "inertia": plant.inertia.tolist()}
        series = {"closed_loop": {"t": res.t, "tau_d": res.tau_d, "tau_f": res.tau_f, "tau_alloc": res.tau_alloc,
                                  "tau_est": res.tau_est, "theta": res.theta, "exo": res.exo, "phi_cmd": res.phi_cmd,
                                  "phi": res.phi, "flags": res.flags}}
        label = "finger" if self.controller == "finger" else "SEA"

        def fig(out):
            n = res.tau_d.shape[1]
            panels = [(f"{label} torque, {joints[i] if self.controller == 'finger' else plant.actuated[i]}",
                       [("desired", res.tau_d[:, i]), ("delivered", res.tau_f[:, i]),
                        ("estimate", res.tau_est[:, i])], "N m") for i in range(n)]
            panels.append(("exoskeleton angles", [(a, np.degrees(res.exo[:, i])) for i, a in enumerate(plant.actuated)], "deg"))
            panels.append(("motor angle commands", [(a, np.degrees(res.phi_cmd[:, i])) for i, a in enumerate(plant.actuated)], "deg"))
            return plot_panels(out / "tracking.png", res.t, panels, f"{plant.system.name}: closed-loop torque tracking")

        figs = [fig]
        if "bandwidth" in self.table:
            figs.append(self._bandwidth(plant, report, lines, options.progress))
        return ClosedLoopResult(report, series, figs, lines,
                                units={"dt": "s", "plant.rest_finger_angles": "rad", "plant.rest_exo_angles": "rad",
                                       "plant.inertia": "kg·m²"})

    def _bandwidth(self, plant: FingerPlant, report: dict, lines: list, progress: bool = True):
        """Locked-joint SEA chirps (exo_opt.control.finger_bandwidth); returns the Bode figure."""
        from exo_opt.control.bandwidth import plot_bode
        from exo_opt.signals.excitation import Chirp
        from exo_opt.control.finger_bandwidth import SEED_BANDWIDTH_MIN_HZ, SEED_FIT_PERCENT, finger_sea_bandwidth

        where = f"{self.path}: [bandwidth]"
        bw = self.table["bandwidth"]
        check_keys(bw, BANDWIDTH_KEYS, where)
        chirp = Chirp(number(bw, "amplitude", where, 0.1), number(bw, "f0", where, 0.1),
                      number(bw, "f1", where, 100.0), number(bw, "duration", where, 20.0),
                      str(bw.get("kind", "linear")))
        spec = self.controller_spec(plant)
        prog = exo_torque_program(spec, f"{self.name}_sea")
        tm = number(self.plant_table, "motor_time_constant", where, 0.005)
        runs = {"nominal": list(spec.seas)}
        shown = {"nominal": "nominal"}
        if "plant_backlash" in bw:
            c = numbers(bw, "plant_backlash", where, 2)
            runs[f"unmodelled backlash {c[0]:g} / {c[1]:g} rad"] = [s.with_backlash(c[0], c[1]) for s in spec.seas]
            shown[f"unmodelled backlash {c[0]:g} / {c[1]:g} rad"] = (f"unmodelled backlash {format_quantity(c[0], 'rad', 3)}"
                                                                    f" / {format_quantity(c[1], 'rad', 3)}")
        report["bandwidth_chirp"] = {"amplitude_Nm": chirp.amplitude, "f0_hz": chirp.f0, "f1_hz": chirp.f1,
                                     "duration_s": chirp.duration, "kind": chirp.kind,
                                     "condition": "exoskeleton joints locked, SEA torque controller (eq. 8)"}
        report["seed_bandwidth"] = {"bandwidth_hz_min": SEED_BANDWIDTH_MIN_HZ, "second_order_fit_percent": SEED_FIT_PERCENT,
                                    "source": "Agarwal 2015 sec. 8.1.3"}
        responses = {}
        lines.append(f"  locked-joint SEA chirp {chirp.f0:g}-{chirp.f1:g} Hz, {chirp.amplitude:g} N m ({chirp.kind}); "
                     f"seed: > {SEED_BANDWIDTH_MIN_HZ:g} Hz, second-order fit {SEED_FIT_PERCENT:g} %")
        bar = progress_bar(total=len(runs), desc="bandwidth", unit="run", enabled=progress)
        for label, seas in runs.items():
            bar.set_postfix_str(shown[label])
            st = finger_sea_bandwidth(prog, seas, spec.zero_angles, plant.actuated, chirp, spec.dt, tm)
            bar.update(1)
            key = "bandwidth_hz" if label == "nominal" else f"bandwidth_hz ({label})"
            report[key] = {a: (v if np.isfinite(v) else None) for a, v in st["bandwidth_hz"].items()}
            report["second_order_fit" if label == "nominal" else f"second_order_fit ({label})"] = st["second_order"]
            for a in plant.actuated:
                v = st["bandwidth_hz"][a]
                so = st["second_order"][a]
                lines.append(f"    {shown[label]:<40} {a}: {fmt(v) if np.isfinite(v) else '> ' + fmt(chirp.f1)} Hz, "
                             f"second-order fit {so['fit_percent']:.1f} % (f_n {so['fn_hz']:.3g} Hz, "
                             f"zeta {so['zeta']:.2g})")
                responses[f"{a}, {label}"] = st["responses"][a]
        bar.close()

        def fig_bode(out):
            return plot_bode(out / "bode.png", responses, f"{plant.system.name}: SEA torque / chirp, joints locked")

        return fig_bode


def _qp_solver(table: dict, where: str) -> str:
    v = table.get("qp_solver", "auto")
    if v not in ("auto", "active_set", "osqp"):
        raise ProblemError(f"{where}: qp_solver must be 'auto', 'active_set' or 'osqp', got {v!r}")
    return v


def load(path: Path, table: dict) -> FingerControl:
    where = str(path)
    check_keys(table, KEYS, where)
    system = C.model(path, table)
    system.set_parameters(system.parameter_vector(table.get("controller_parameters", {})))
    seas, limits = C.seas(path, table, system)
    controller = table.get("controller", "finger")
    if controller not in ("finger", "exo"):
        raise ProblemError(f"{where}: controller must be 'finger' or 'exo', got {controller!r}")
    react = table.get("reactions", {})
    check_keys(react, {"joints", "max"}, f"{where}: [reactions]")
    zero = table.get("zero_angles", "rest")
    if zero != "rest":
        zero = numbers(table, "zero_angles", where, len(seas))
    spec = FingerControllerSpec(system, seas, limits, _gains(table.get("gains", {}), seas, f"{where}: [gains]"),
                                number(table, "dt", where, 0.002), table.get("joints"), react.get("joints"),
                                number(react, "max", where) if react.get("joints") else None,
                                None if zero == "rest" else zero, int(table.get("newton_iterations", 3)),
                                qp=C.qp_settings(table, where, FINGER_QP), qp_solver=_qp_solver(table, where))
    if spec.dt <= 0:
        raise ProblemError(f"{where}: dt must be > 0")
    traj = table.get("trajectory", {})
    check_keys(traj, TRAJ_KEYS, f"{where}: [trajectory]")
    name = table.get("name", "finger_ctrl" if controller == "finger" else "exo_ctrl")
    variants = table.get("variants", [])
    for v in variants:
        check_keys(v, {"name", "plant", "gains"}, f"{where}: [[variants]]")
        if "name" not in v:
            raise ProblemError(f"{where}: every [[variants]] needs a name")
    return FingerControl(path, table, controller, name, spec, table.get("plant", {}), traj, variants,
                         table.get("seed", {}))
