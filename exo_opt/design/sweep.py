"""Requirement sweeps: one design NLP solved for many requirement variants.

The NLP is built once per worker with the requirements as its parameters
(:class:`~exo_opt.design.nlp.DesignNLP`), then re-solved for each variant, warm-started from
the neighbouring variant (x, λ_x, λ_g with IPOPT's warm-start options; across an infeasible
region the phase-1 problem is warm-started instead, see :meth:`DesignNLP.solve`).

Variants are the full factorial of the swept axes, visited in boustrophedon ("snake") order
so that consecutive variants differ by one step of one axis, and cut into contiguous chunks.
The chunks are mapped over the shared executor (:class:`~exo_opt.executor.Executor`: local
processes, or Dask with a scheduler address); each worker builds its solver once (a
per-process cache keyed by the problem) and solves its chunks in order. A tqdm bar counts the
finished chunks.

:func:`grid_search` is the baseline of the hip benchmark: the same model and constraints
evaluated on a grid of the spring rate, vectorized in numpy.

Build, then run::

    sweep = RequirementSweep(ProblemFile("problems/hip_spring_sizing.toml"),
                             {"torque_scale": np.linspace(0.5, 1.5, 25),
                              "motor_peak_torque": np.linspace(0.35, 0.8, 40)})
    print(sweep)
    result = sweep.run(Executor())
    result.write("out/hip_sweep")          # sweep.csv, sweep.png, result.json
"""

from __future__ import annotations

import csv
import itertools
import threading
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from exo_opt.config import format_quantity, unit_label
from exo_opt.errors import ProblemError, UnknownName
from exo_opt.executor import cached
from exo_opt.io import atomic_path, write_json


@dataclass(frozen=True)
class ProblemFile:
    """Picklable factory of the design problem in a problem file (a path every worker can
    read: on Dask, a shared file system)."""

    path: str

    def __call__(self):
        from exo_opt.problems import load_problem

        return load_problem(Path(self.path), command="design")


def variants(axes: dict[str, np.ndarray]) -> list[dict]:
    """Full factorial of requirement values {name: values}, last axis fastest."""
    names = list(axes)
    return [dict(zip(names, vals)) for vals in itertools.product(*[np.asarray(axes[n], dtype=float) for n in names])]


def snake_order(shape: tuple[int, ...]) -> np.ndarray:
    """Flat indices (C order) of a full factorial grid in boustrophedon order: consecutive
    entries differ by one step along one axis."""
    if not shape:
        return np.zeros(0, dtype=int)
    if len(shape) == 1:
        return np.arange(shape[0])
    inner = snake_order(shape[1:])
    size = int(np.prod(shape[1:]))
    return np.concatenate([i * size + (inner if i % 2 == 0 else inner[::-1]) for i in range(shape[0])])


def _nlp_of(factory, built=None):
    """The factory's NLP, built once per process (and thread); ``built`` seeds the cache."""
    def build():
        if built is not None:
            return built
        prob = factory()
        return prob.nlp or prob.build()
    return cached(f"design-sweep:{factory!r}:{threading.get_ident()}", build)


def _variant_record(nlp, sol) -> dict:
    active = []
    for a in sol.active:
        label = a.name if a.group.startswith("bound:") else a.group
        if label not in active:
            active.append(label)
    return {"status": sol.status, "objective": sol.objective if sol.ok else float("nan"),
            "parameters": nlp.reported(sol.x) if sol.ok else {}, "active": active if sol.ok else [],
            "conflicts": [c["name"] for c in (sol.conflicts or {}).get("needs_slack", [])],
            "iterations": sol.iterations, "time_s": sol.time_s}


def solve_chunk(factory, fixed: dict, chunk: list[tuple[int, dict]]) -> list[tuple[int, dict]]:
    """Solve consecutive variants ``[(index, requirements), ...]`` of one sweep in order,
    each warm-started from the one before (the worker's NLP is built once per process)."""
    nlp = _nlp_of(factory)
    out, prev = [], None
    for idx, req in chunk:
        sol = nlp.solve({**fixed, **req}, warm=prev)
        prev = sol if sol.status in ("optimal", "infeasible") else None
        out.append((idx, _variant_record(nlp, sol)))
    return out


class RequirementSweep:
    """Build-then-run sweep of a design problem over requirement axes.

    factory: picklable callable returning the problem object (e.g. :class:`ProblemFile`);
    axes: [:class:`~exo_opt.model.workspace.SweepAxis`] (n values from lower to upper, SI units) or
    {name: values}; fixed: requirement values held for every variant;
    chunk: variants per task (default: 4 tasks per worker, 10 tasks in this process).
    """

    def __init__(self, factory, axes, fixed: dict | None = None, chunk: int | None = None, nlp=None):
        self.factory = factory
        if isinstance(axes, dict):
            axes = [(k, np.asarray(v, dtype=float).ravel()) for k, v in axes.items()]
        else:
            axes = [(a.name, a.values()) for a in axes]
        if not axes:
            raise ProblemError("a sweep needs at least one requirement axis")
        names = [n for n, _ in axes]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ProblemError(f"requirement '{dup[0]}' is swept twice")
        for n, v in axes:
            if not len(v):
                raise ProblemError(f"sweep axis '{n}' has no values")
        self.axes = dict(axes)
        self.fixed = dict(fixed or {})
        both = sorted(set(self.fixed) & set(self.axes))
        if both:
            raise ProblemError(f"requirement '{both[0]}' is both swept and fixed")
        if chunk is not None and chunk < 1:
            raise ProblemError(f"sweep chunk must be >= 1, got {chunk}")
        self.chunk = chunk
        self.nlp = _nlp_of(factory, nlp)
        valid = self.nlp.requirement_names()
        for n in [*self.axes, *self.fixed]:
            if n not in valid:
                raise UnknownName("requirement", n, valid, where=f"{self.nlp.name} sweep")

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.axes.values())

    def variants(self) -> list[dict]:
        return variants(self.axes)

    def __str__(self) -> str:
        lines = [f"RequirementSweep of '{self.nlp.name}': {int(np.prod(self.shape))} variants"]
        for n, v in self.axes.items():
            r = self.nlp.requirements[self.nlp.requirement_names().index(n)]
            lines.append(f"  {n:<24} {v[0]:.6g} .. {v[-1]:.6g} ({len(v)} values) {r.unit}")
        for n, v in self.fixed.items():
            lines.append(f"  {n:<24} = {v:.6g} (fixed)")
        return "\n".join(lines)

    def chunks(self, tasks: int = 1) -> list[list[tuple[int, dict]]]:
        """Contiguous pieces of the snake order, ``[(flat index, requirements), ...]``, about
        ``tasks`` of them unless ``chunk`` fixes their size."""
        reqs = self.variants()
        order = snake_order(self.shape)
        size = self.chunk or max(1, -(-len(reqs) // max(tasks, 1)))
        return [[(int(i), reqs[i]) for i in order[k: k + size]] for k in range(0, len(order), size)]

    def run(self, executor=None, progress: bool = True) -> "SweepResult":
        """Solve every variant on ``executor`` (None: in this process)."""
        from exo_opt.executor import Executor

        executor = executor or Executor(workers=1, progress=progress)
        chunks = self.chunks(10 if executor.backend == "serial" else 4 * executor.workers)
        t0 = time.perf_counter()
        parts = executor.map(partial(solve_chunk, self.factory, self.fixed), chunks, desc="design sweep", chunksize=1)
        records: list = [None] * int(np.prod(self.shape))
        for part in parts:
            for idx, rec in part:
                records[idx] = rec
        return SweepResult(self, records, time.perf_counter() - t0, repr(executor))


@dataclass
class SweepResult:
    """Per-variant records (status, objective, reported parameters, active constraint
    groups, conflicting groups, IPOPT iterations, time) in C order of the axes."""

    sweep: RequirementSweep
    records: list[dict]
    time_s: float
    executor: str
    figures: list[str] = field(default_factory=list)

    @property
    def axes(self) -> dict[str, np.ndarray]:
        return self.sweep.axes

    def statuses(self) -> np.ndarray:
        return np.array([r["status"] for r in self.records])

    def counts(self) -> dict[str, int]:
        st = self.statuses()
        return {k: int(np.sum(st == k)) for k in ("optimal", "infeasible", "not_converged")}

    @property
    def status(self) -> str:
        """"optimal" (every variant), "partial" (some), "infeasible" (none optimal)."""
        c = self.counts()
        return "optimal" if c["optimal"] == len(self.records) else ("partial" if c["optimal"] else "infeasible")

    def parameter_names(self) -> list[str]:
        return self.sweep.nlp.reported_names()

    def values(self, name: str) -> np.ndarray:
        """A reported parameter (or "objective") per variant, NaN where not optimal, shaped as the grid."""
        if name == "objective":
            v = [r["objective"] for r in self.records]
        else:
            v = [r["parameters"].get(name, np.nan) for r in self.records]
        return np.array(v, dtype=float).reshape(self.sweep.shape)

    def table(self) -> list[dict]:
        """Rows of the CSV: index, requirement values, status, objective, parameters,
        active constraints, conflicts, iterations, time."""
        rows = []
        for i, (req, rec) in enumerate(zip(self.sweep.variants(), self.records)):
            row = {"index": i, **req, "status": rec["status"], "objective": rec["objective"]}
            row.update({n: rec["parameters"].get(n, np.nan) for n in self.parameter_names()})
            row.update({"active_constraints": "; ".join(rec["active"]), "conflicts": "; ".join(rec["conflicts"]),
                        "iterations": rec["iterations"], "time_s": rec["time_s"]})
            rows.append(row)
        return rows

    def write_csv(self, path: Path) -> None:
        rows = self.table()
        with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            for row in rows:
                w.writerow({k: ("" if isinstance(v, float) and not np.isfinite(v) else
                                (f"{v:.10g}" if isinstance(v, float) else v)) for k, v in row.items()})

    def to_json(self) -> dict:
        nlp = self.sweep.nlp
        ok = self.statuses() == "optimal"
        units = {r.name: r.unit for r in nlp.requirements}
        params = {}
        for n in self.parameter_names():
            v = self.values(n).ravel()[ok]
            params[n] = {"min": float(np.min(v)), "max": float(np.max(v))} if v.size else None
        obj = self.values("objective").ravel()[ok]
        feasible = {}
        for k, (n, vals) in enumerate(self.axes.items()):
            grid = np.moveaxis(ok.reshape(self.sweep.shape), k, 0).reshape(len(vals), -1)
            hit = vals[np.any(grid, axis=1)]
            feasible[n] = [float(hit.min()), float(hit.max())] if hit.size else None
        c = self.counts()
        return {
            "status": self.status, "problem": nlp.name,
            "sweep": {"axes": [{"name": n, "lower": float(v[0]), "upper": float(v[-1]), "n": len(v), "unit": units[n]}
                               for n, v in self.axes.items()],
                      "fixed": self.sweep.fixed, "variants": len(self.records), "counts": c,
                      "executor": self.executor, "time_s": self.time_s,
                      "time_per_variant_s": self.time_s / max(len(self.records), 1),
                      "ipopt_iterations_mean": float(np.mean([r["iterations"] for r in self.records]))},
            "parameters": params,
            "objective": {"description": nlp.objective_description, "unit": nlp.objective_unit,
                          "min": float(obj.min()) if obj.size else None, "max": float(obj.max()) if obj.size else None},
            "feasible_range": feasible,
            "csv": "sweep.csv", "figures": self.figures,
            "units": {**{f"parameters.{n}": unit_label(self.unit(n)) for n in params},
                      **{f"sweep.axes.{n}": unit_label(units[n]) for n in self.axes},
                      **{f"feasible_range.{n}": unit_label(units[n]) for n in self.axes},
                      "objective": unit_label(nlp.objective_unit), "sweep.time_s": "s",
                      "sweep.time_per_variant_s": "s"},
        }

    def unit(self, name: str) -> str:
        """SI unit of a reported parameter (its NLP variable's)."""
        return next((v.unit for v in self.sweep.nlp.variables if v.name == name), "")

    def write(self, out_dir) -> None:
        """sweep.csv and the figure first, then result.json (atomic)."""
        from exo_opt.design.plots import sweep_figures

        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        self.write_csv(out_dir / "sweep.csv")
        self.figures = [Path(f).name for f in sweep_figures(self, out_dir)]
        write_json(out_dir / "result.json", self.to_json())

    def summary(self) -> str:
        js = self.to_json()
        c = js["sweep"]["counts"]
        lines = [f"{js['problem']} sweep: {js['sweep']['variants']} variants — {c['optimal']} optimal, "
                 f"{c['infeasible']} infeasible, {c['not_converged']} not converged "
                 f"({self.time_s:.2f} s, {1e3 * js['sweep']['time_per_variant_s']:.1f} ms/variant, {self.executor})"]
        for n, r in js["parameters"].items():
            if r:
                lines.append(f"  {n:<24} {format_quantity(r['min'], self.unit(n), 6)} .. "
                             f"{format_quantity(r['max'], self.unit(n), 6)}")
        return "\n".join(lines)


def grid_search(problem, reqs: list[dict], K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Baseline for the hip problem: best feasible K on the grid for each variant (NaN if none)."""
    best_K, best_f = np.full(len(reqs), np.nan), np.full(len(reqs), np.nan)
    for i, r in enumerate(reqs):
        ev = problem.evaluate_grid(K, r)
        f = np.where(ev["feasible"], ev["objective"], np.inf)
        j = int(np.argmin(f))
        if np.isfinite(f[j]):
            best_K[i], best_f[i] = K[j], f[j]
    return best_K, best_f
