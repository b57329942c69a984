"""Problem kind ``finger_spring_sizing`` (problems/finger_spring_sizing.toml).

Keys: ``kind``, ``name``, ``model`` (URDF, relative to the file), ``catalogue`` (spring
catalogue TOML; default the shipped one), ``passive_torque`` (coefficients TOML; default the
shipped one), tables ``[task]`` (frequency [Hz], samples, dip_ratio, damping [N·m·s/rad ×2],
``[task.motion.<joint>]`` mean/amplitude [rad], ``[task.torque.<joint>]`` amplitude/mean [N·m],
phase [rad]) and ``[sea]`` (r_s, r_m [m], phi_min, phi_max [rad], max_deflection [m],
joint_angle_noise [rad], k_bounds [N/m ×2]). SI units throughout.
"""

from __future__ import annotations

from pathlib import Path

from exo_opt.design.catalogue import SpringCatalogue
from exo_opt.design.finger_spring import FingerSpringSizing, FingerTask, SEAGeometry
from exo_opt.errors import ProblemError
from exo_opt.human.passive_torque import finger_passive_torques
from exo_opt.config import check_keys
from exo_opt.design.problems.readers import checked_model, number, path, table

JOINTS = ("mcp", "pip")


KEYS = {"kind", "name", "model", "catalogue", "passive_torque", "task", "sea"}


def load(file: Path, tab: dict) -> FingerSpringSizing:
    system = checked_model(file, tab, KEYS)
    task, sea, catalogue, passive = sizing_tables(file, tab)
    return FingerSpringSizing(system, task, sea, catalogue, passive, name=tab.get("name", file.stem))


def sizing_tables(file: Path, tab: dict) -> tuple[FingerTask, SEAGeometry, SpringCatalogue, dict]:
    """``[task]``, ``[sea]``, ``catalogue`` and ``passive_torque`` of a finger spring-sizing file."""
    where = str(file)
    t = table(tab, "task", {"frequency", "samples", "dip_ratio", "damping", "motion", "torque"}, where)
    task = FingerTask()
    task.frequency = number(t, "frequency", task.frequency, where, positive=True)
    task.samples = int(number(t, "samples", task.samples, where, positive=True))
    task.dip_ratio = number(t, "dip_ratio", task.dip_ratio, where)
    if "damping" in t:
        d = t["damping"]
        if not isinstance(d, list) or len(d) != 2:
            raise ProblemError(f"{where} [task]: damping must be two numbers [N·m·s/rad]")
        task.damping = (float(d[0]), float(d[1]))
    motion = table(t, "motion", set(JOINTS), f"{where} [task]")
    for j, v in motion.items():
        check_keys(v, {"mean", "amplitude"}, f"{where} [task.motion.{j}]")
        task.motion_mean[j] = number(v, "mean", task.motion_mean[j], where)
        task.motion_amplitude[j] = number(v, "amplitude", task.motion_amplitude[j], where)
    torque = table(t, "torque", set(JOINTS), f"{where} [task]")
    for j, v in torque.items():
        check_keys(v, {"amplitude", "mean", "phase"}, f"{where} [task.torque.{j}]")
        task.torque_amplitude[j] = number(v, "amplitude", task.torque_amplitude[j], where)
        task.torque_mean[j] = number(v, "mean", task.torque_mean[j], where)
        task.torque_phase[j] = number(v, "phase", task.torque_phase[j], where)
    s = table(tab, "sea", {"r_s", "r_m", "phi_min", "phi_max", "max_deflection", "joint_angle_noise", "k_bounds"}, where)
    sea = SEAGeometry()
    for k in ("r_s", "r_m", "phi_min", "phi_max", "max_deflection", "joint_angle_noise"):
        setattr(sea, k, number(s, k, getattr(sea, k), f"{where} [sea]"))
    if "k_bounds" in s:
        kb = s["k_bounds"]
        if not isinstance(kb, list) or len(kb) != 2:
            raise ProblemError(f"{where} [sea]: k_bounds must be [lower, upper] in N/m")
        sea.k_bounds = (float(kb[0]), float(kb[1]))
    catalogue = SpringCatalogue.load(path(file, tab, "catalogue"))
    passive = finger_passive_torques(path(file, tab, "passive_torque"))
    return task, sea, catalogue, passive
