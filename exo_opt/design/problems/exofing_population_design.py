"""Problem kind ``exofing_population_design`` (problems/exofing_population_design.toml).

Keys: ``kind``, ``name``, ``model`` (URDF), ``design`` (link lengths to choose), ``finger``
(the wearer's finger-length parameters, each with its segment: ``{l_prox = "proximal",
l_mid = "middle"}``), ``[population]`` (``size = [lo, hi]`` hand-size factors within 0.8–1.2,
``truncate`` [SD], optional ``ratio_cv = {proximal = .., middle = ..}``, optional ``csv`` of
measured hands used as the scenarios), ``[robust]`` (``formulation`` worst_case | chance |
expected, ``fraction``, ``confidence``, ``torque_max`` [N·m], ``verify`` wearers, ``threads``),
``[requirements]`` (samples, mcp_start, mcp_end, pip_dip_rom [rad], sigma_min, spring
[N·m/rad]) and ``[bounds]`` (name = [lower, upper] in m).
"""

from __future__ import annotations

from pathlib import Path

from exo_opt.design.links import ExoFingRequirements
from exo_opt.design.population import ExoFingPopulationDesign
from exo_opt.design.problems.exofing_link_design import bounds_table
from exo_opt.design.problems.readers import (checked_model, finger_table, number, population_table, robust_table,
                                             table)

REQ = ("mcp_start", "mcp_end", "pip_dip_rom", "sigma_min", "spring")


def load(file: Path, tab: dict) -> ExoFingPopulationDesign:
    where = str(file)
    system = checked_model(file, tab, {"kind", "name", "model", "design", "finger", "population", "robust",
                                       "requirements", "bounds"})
    finger = finger_table(tab, system, where, {"l_prox": "proximal", "l_mid": "middle"})
    model, measured = population_table(file, tab, system, finger, where)
    robust = robust_table(tab, where)
    r = table(tab, "requirements", {"samples", *REQ}, where)
    req = ExoFingRequirements()
    for k in REQ:
        setattr(req, k, number(r, k, getattr(req, k), f"{where} [requirements]"))
    req.sizes = [1.0]
    req.samples = int(number(r, "samples", req.samples, where, positive=True))
    return ExoFingPopulationDesign(system, model, robust, tab.get("design"), req, bounds_table(tab, where),
                                   name=tab.get("name", file.stem), source=str(Path(file).resolve()),
                                   measured=measured)
