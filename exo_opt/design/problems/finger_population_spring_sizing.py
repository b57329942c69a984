"""Problem kind ``finger_population_spring_sizing`` (problems/finger_population_spring_sizing.toml).

The keys of ``finger_spring_sizing`` (``model``, ``catalogue``, ``passive_torque``, ``[task]``,
``[sea]``) plus the population keys shared with ``exofing_population_design``: ``finger``
(the wearer's length parameters of the model, each with its segment, e.g. ``{l_AH =
"proximal"}``), ``[population]`` (``size = [lo, hi]`` hand-size factors within 0.8–1.2,
``truncate`` [SD], optional ``ratio_cv``, optional ``csv`` of measured hands) and ``[robust]``
(``formulation`` worst_case | chance | expected, ``fraction``, ``confidence``, ``verify``
wearers, ``threads``). SI units throughout.
"""

from __future__ import annotations

from pathlib import Path

from exo_opt.design.finger_spring_population import FingerSpringPopulationDesign
from exo_opt.design.problems.finger_spring_sizing import KEYS, sizing_tables
from exo_opt.design.problems.readers import checked_model, finger_table, population_table, robust_table


def load(file: Path, tab: dict) -> FingerSpringPopulationDesign:
    where = str(file)
    system = checked_model(file, tab, KEYS | {"finger", "population", "robust"})
    finger = finger_table(tab, system, where, {"l_AH": "proximal"})
    model, measured = population_table(file, tab, system, finger, where)
    robust = robust_table(tab, where, torque_max=False)
    task, sea, catalogue, passive = sizing_tables(file, tab)
    return FingerSpringPopulationDesign(system, model, robust, task, sea, catalogue, passive,
                                        name=tab.get("name", file.stem), source=str(Path(file).resolve()),
                                        measured=measured)
