"""Helpers shared by the design problem kinds (reading typed tables from problem files)."""

from __future__ import annotations

from pathlib import Path

from exo_opt.errors import ProblemError
from exo_opt.config import resolve_relative
from exo_opt import config
from exo_opt.config import check_keys


def checked_model(problem_file: Path, tab: dict, keys: set[str]):
    """Check the top-level keys of a design problem file and load its ``model`` (URDF, relative
    to the file) as a :class:`~exo_opt.model.system.System`."""
    from exo_opt.model.system import System

    where = str(problem_file)
    check_keys(tab, keys, where)
    if "model" not in tab:
        raise ProblemError(f"{where}: missing 'model' (URDF path)")
    return System.from_urdf(path(problem_file, tab, "model"))


def table(parent: dict, key: str, allowed: set[str], where: str, required: bool = False) -> dict:
    """A sub-table with its keys checked (empty if absent and not required)."""
    t = parent.get(key, None)
    if t is None:
        if required:
            raise ProblemError(f"{where}: missing table [{key}]")
        return {}
    if not isinstance(t, dict):
        raise ProblemError(f"{where}: '{key}' must be a table")
    check_keys(t, allowed, f"{where} [{key}]")
    return t

def number(t: dict, key: str, default, where: str, positive: bool = False) -> float:
    """``t[key]`` (or ``default``) as an SI number, units accepted (:func:`exo_opt.config.number`)."""
    return config.number(t, key, where, default, positive=positive)


def path(problem_file: Path, t: dict, key: str, default: Path | None = None) -> Path | None:
    if key not in t:
        return default
    return resolve_relative(problem_file, t[key])


def finger_table(tab: dict, system, where: str, default: dict) -> dict:
    """``finger = {parameter = segment}``: the wearer's length parameters of the model and the
    segment-ratio spread each follows (:data:`exo_opt.human.population.SEGMENTS`)."""
    from exo_opt.errors import UnknownName
    from exo_opt.human.population import SEGMENTS

    finger = tab.get("finger", default)
    if not isinstance(finger, dict) or not finger:
        raise ProblemError(f"{where}: 'finger' must be a table {{parameter = segment}} with segments "
                           f"{', '.join(SEGMENTS)}")
    for n in finger:
        if n not in system.parameter_names:
            raise UnknownName("parameter", n, system.parameter_names, where=f"{where}: finger")
    return dict(finger)


def population_table(file: Path, tab: dict, system, finger: dict, where: str):
    """``[population]`` (``size = [lo, hi]`` hand-size factors, ``truncate`` [SD], optional
    ``ratio_cv = {segment = cv}``, optional ``csv`` of measured hands [m]) →
    (:class:`~exo_opt.human.population.PopulationModel` about the model's nominal lengths,
    measured :class:`~exo_opt.human.population.Population` or None)."""
    from exo_opt.human.population import RATIO_CV, SEGMENTS, Population, PopulationModel

    pt = table(tab, "population", {"size", "truncate", "ratio_cv", "csv"}, where)
    size = config.numbers(pt, "size", f"{where} [population]", n=2, default=[0.8, 1.2])
    if not size[0] <= size[1]:
        raise ProblemError(f"{where} [population]: size must be [lower, upper]; got {size}")
    cv = pt.get("ratio_cv")
    if cv is not None:
        if not isinstance(cv, dict) or any(k not in SEGMENTS for k in cv):
            raise ProblemError(f"{where} [population]: ratio_cv must be a table of {', '.join(SEGMENTS)}")
        given = {k: number(cv, k, None, where, positive=True) for k in cv}
        cv = {k: given.get(k, RATIO_CV[k]) for k in SEGMENTS}
    nominal = {n: float(system.p_nominal[system.parameter_index(n)]) for n in finger}
    model = PopulationModel(nominal, dict(finger), (size[0], size[1]), cv,
                            number(pt, "truncate", 2.0, f"{where} [population]", positive=True))
    measured = None
    if "csv" in pt:
        lims = {n: (float(system.p_lower[system.parameter_index(n)]), float(system.p_upper[system.parameter_index(n)]))
                for n in finger}
        measured = Population.from_csv(path(file, pt, "csv"), list(finger), lims)
    return model, measured


def robust_table(tab: dict, where: str, torque_max: bool = True):
    """``[robust]`` (``formulation``, ``fraction``, ``confidence``, ``verify`` wearers,
    ``threads``, and with ``torque_max`` the peak motor torque [N·m]) →
    :class:`~exo_opt.design.population.RobustSettings`."""
    from exo_opt.design.population import FORMULATIONS, RobustSettings

    keys = {"formulation", "fraction", "confidence", "verify", "threads"} | ({"torque_max"} if torque_max else set())
    rt = table(tab, "robust", keys, where)
    form = rt.get("formulation", "chance")
    if form not in FORMULATIONS:
        raise ProblemError(f"{where} [robust]: formulation '{form}' unknown; valid: {', '.join(FORMULATIONS)}")
    w = f"{where} [robust]"
    return RobustSettings(form, number(rt, "fraction", 0.95, w), number(rt, "confidence", 0.99, w),
                          number(rt, "torque_max", 1.5, w, positive=True) if torque_max else RobustSettings.torque_max,
                          int(number(rt, "verify", 1000, w, positive=True)),
                          int(number(rt, "threads", 2, w, positive=True)))
