"""The problem-kind registry: which module loads each ``kind`` and which commands run it.

A problem file (TOML) names its kind at the top level (``kind = "calibration"``). Each kind
is owned by its domain package, which keeps the problem class and its file loader side by
side; the table below only names the loader module (imported when a file of that kind is
read, so nothing here imports a domain at start-up) and the sub-commands that accept it.
A loader module has ``load(path: Path, table: dict) -> problem``. Every problem file may
carry a ``[regression]`` table (fields and tolerances for ``exo-opt regress``); it belongs
to the regression harness and is not passed to the loader.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path

from exo_opt.config import read_toml
from exo_opt.errors import ProblemError, UnknownName


@dataclass(frozen=True)
class Kind:
    """A problem kind: ``loader`` module path and the ``commands`` that accept it."""

    name: str
    loader: str
    commands: tuple[str, ...]


KINDS: dict[str, Kind] = {k.name: k for k in (
    Kind("calibration", "exo_opt.calibration.file", ("calibrate",)),
    Kind("hip_plant", "exo_opt.actuators.problems.hip_plant", ("calibrate",)),
    Kind("sea_backlash", "exo_opt.actuators.problems.sea_backlash", ("calibrate",)),
    Kind("spring_stiffness", "exo_opt.actuators.problems.spring_stiffness", ("calibrate",)),
    Kind("sea_torque_estimation", "exo_opt.actuators.problems.sea_torque_estimation", ("calibrate",)),
    Kind("sea_testbed", "exo_opt.actuators.problems.sea_testbed", ("simulate",)),
    Kind("rigid_body_identification", "exo_opt.dynamics.problem", ("calibrate",)),
    Kind("diagnosis", "exo_opt.diagnosis.file", ("diagnose",)),
    Kind("finger_spring_sizing", "exo_opt.design.problems.finger_spring_sizing", ("design",)),
    Kind("hip_spring_sizing", "exo_opt.design.problems.hip_spring_sizing", ("design",)),
    Kind("exofing_link_design", "exo_opt.design.problems.exofing_link_design", ("design",)),
    Kind("finger_link_design", "exo_opt.design.problems.finger_link_design", ("design",)),
    Kind("exofing_population_design", "exo_opt.design.problems.exofing_population_design", ("design",)),
    Kind("finger_population_spring_sizing", "exo_opt.design.problems.finger_population_spring_sizing", ("design",)),
    Kind("finger_control", "exo_opt.control.problems.finger_control", ("closed-loop", "codegen")),
    Kind("hip_sea_control", "exo_opt.control.problems.hip_sea_control", ("closed-loop", "codegen")),
    Kind("cable_tension", "exo_opt.control.problems.cable_tension", ("closed-loop", "codegen")),
    Kind("hip_gait_assistance", "exo_opt.control.hip_gait_problem", ("closed-loop", "codegen")),
    Kind("exofing_dynamics", "exo_opt.dynamics.exofing_problem", ("closed-loop",)),
    Kind("finger_torque_map", "exo_opt.torque_map.problems.finger_torque_map", ("torque-map",)),
    Kind("cable_torque_map", "exo_opt.torque_map.problems.cable_torque_map", ("torque-map",)),
)}


def available(command: str | None = None) -> list[str]:
    """Kind names, all or those ``command`` accepts."""
    return sorted(k for k, v in KINDS.items() if command is None or command in v.commands)


def load_problem(path: str | Path, allowed: list[str] | None = None, *, command: str | None = None):
    """Read a problem file and build its problem object.

    ``allowed`` (kind names) or ``command`` (a sub-command name) restricts the kinds
    accepted; an unknown or disallowed kind is a :class:`ProblemError` /
    :class:`UnknownName` naming the valid ones.
    """
    from exo_opt.config import check_problem_table

    path = Path(path)
    table = read_toml(path)
    check_problem_table(table, path)
    kind = table.get("kind")
    valid = available(command) if allowed is None else [k for k in available(command) if k in allowed]
    if kind is None:
        raise ProblemError(f"{path}: missing top-level 'kind'; valid kinds: {', '.join(valid)}")
    if kind not in valid:
        raise UnknownName("problem kind", str(kind), valid, where=str(path))
    mod = importlib.import_module(KINDS[kind].loader)
    table = {k: v for k, v in table.items() if k != "regression"}
    try:
        return mod.load(path, table)
    except (TypeError, ValueError, KeyError, AttributeError) as exc:  # a value the checks above do not know
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ProblemError(f"{path}: invalid value in the problem file ({type(exc).__name__}: {msg})") from None
