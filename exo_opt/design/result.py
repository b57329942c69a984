"""Design results: ``result.json`` + figures + a terminal summary (the ``exo_opt.problems`` protocol).

``result.json``::

    {"status": "optimal" | "infeasible" | "not_converged",
     "kind": str, "problem": str,
     "parameters": {name: value (SI)},                 # the chosen design
     "active_constraints": [{"name", "group", "value", "multiplier", "unit"}],
     "sensitivities": {requirement: {"value", "dx_dr", "elasticity", "dobjective_dr", ...}},
     "conflicts": {"needs_slack": [...], "conflicts_with": [...]},   # infeasible only
     "objective": {"description", "value", "unit"},
     "solver": {"name": "ipopt", "iterations", "time_s", "return_status"},
     "details": {...problem specific...}, "figures": [file names]}
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from exo_opt.config import format_quantity, unit_label
from exo_opt.io import write_json
from exo_opt.design.nlp import DesignNLP, DesignSolution


@dataclass
class DesignResult:
    """Everything a design run produced; ``figures`` are callables ``(out_dir) -> [paths]``."""

    kind: str
    problem: str
    solution: DesignSolution
    nlp: DesignNLP
    parameters: dict
    sensitivities: dict = field(default_factory=dict)
    details: dict = field(default_factory=dict)
    figure_makers: list[Callable] = field(default_factory=list)
    status_override: str | None = None
    notes: list[str] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    parameter_units: dict[str, str] = field(default_factory=dict)  # for parameters that are no NLP variable

    def unit(self, name: str) -> str:
        """SI unit of parameter ``name``: given in ``parameter_units``, else its NLP variable's."""
        if name in self.parameter_units:
            return self.parameter_units[name]
        return next((v.unit for v in self.nlp.variables if v.name == name), "")

    def units(self) -> dict[str, str]:
        """The ``units`` map of result.json: ``"<field>.<name>": SI unit`` for the parameters,
        requirements, constraint groups, the objective and the solver time."""
        sol = self.solution
        out = {f"parameters.{k}": unit_label(self.unit(k)) for k in self.parameters}
        out.update({f"requirements.{r.name}": unit_label(r.unit) for r in self.nlp.requirements
                    if r.name in (sol.requirements or {})})
        out.update({f"constraints.{g.name}": unit_label(g.unit) for g in self.nlp.groups
                    if g.name in (sol.constraints or {})})
        out["objective.value"] = unit_label(self.nlp.objective_unit)
        out["solver.time_s"] = "s"
        return out

    @property
    def status(self) -> str:
        return self.status_override or self.solution.status

    def to_json(self) -> dict:
        sol = self.solution
        out = {
            "status": self.status,
            "kind": self.kind,
            "problem": self.problem,
            "parameters": self.parameters,
            "active_constraints": [a.to_json() for a in sol.active],
            "sensitivities": self.sensitivities,
            "objective": {"description": self.nlp.objective_description, "value": sol.objective,
                          "unit": self.nlp.objective_unit},
            "constraints": sol.constraints,
            "requirements": sol.requirements,
            "solver": {"name": "ipopt", "iterations": sol.iterations, "time_s": sol.time_s,
                       "return_status": sol.ipopt_status},
            "details": self.details,
            "notes": self.notes,
            "figures": self.figures,
            "units": self.units(),
        }
        if sol.conflicts is not None or self.status == "infeasible":
            out["conflicts"] = sol.conflicts or self.details.get("conflicts", {})
        return out

    def write(self, out_dir: Path) -> None:
        """Figures first, then result.json (atomic), so a result file never points at missing figures."""
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        files = []
        for make in self.figure_makers:
            files += [Path(f).name for f in make(out_dir)]
        self.figures = files
        write_json(out_dir / "result.json", self.to_json())

    def conflict_text(self) -> str:
        c = self.to_json().get("conflicts") or {}
        need = ", ".join(n["name"] for n in c.get("needs_slack", []))
        partners = ", ".join(p["name"] for p in c.get("conflicts_with", []))
        return f"requirements conflict: {need or '?'} cannot hold" + (f" together with {partners}" if partners else "")

    def summary(self) -> str:
        lines = [f"{self.problem} ({self.kind}): {self.status}"]
        if self.status == "infeasible":
            lines.append("  " + self.conflict_text())
        for k, v in self.parameters.items():
            if isinstance(v, (int, float)):
                lines.append(f"  {k:<24} {format_quantity(v, self.unit(k), 6)}")
        if self.solution.active:
            lines.append("  active: " + "; ".join(a.name for a in self.solution.active))
        lines += [f"  {n}" for n in self.notes]
        lines.append(f"  IPOPT {self.solution.iterations} iterations, {self.solution.time_s * 1e3:.1f} ms")
        return "\n".join(lines)
