"""Diagnosis problems: a plant built from a model file, the candidate effects, settings.

Problem file (``kind = "diagnosis"``, TOML, SI units)::

    kind = "diagnosis"
    name = "sea_testbed"
    model = "../urdf/sea_testbed.urdf"      # relative to the problem file
    plant = "sea_joint"                    # a key of PLANTS: "sea_joint" | "cables", or "rigid_body"
                                           # (:mod:`exo_opt.diagnosis.rigid_body_problem`)
    candidates = ["backlash", ...]         # optional: default every effect the plant hosts
    [columns]                              # optional: recording column of each plant signal
                                           # (sea_joint: phi, q, tau; cables: coordinates, cables)
    [kinematics]                           # cables only: joint, segment, rest_axis,
                                           # segment_axis, l0_std (see CablePlant)
    [settings]                             # optional: DiagnosisSettings / FitSettings fields
    [experiment]                           # optional: limits of a new experiment (input_max,
                                           # rate_max, duration_max, sample_rate; SI), see
                                           # exo_opt.diagnosis.experiment.ExperimentSpace

``DiagnosisProblem.run(options)`` reads ``options.data`` (one CSV or a list of them: several
experiments of the system, :mod:`exo_opt.diagnosis.multi`; checked: missing channels,
NaN, non-uniform sampling are one-line errors) and returns a :class:`DiagnosisResult`
(``to_json`` = the ``diagnose`` contract, ``write(dir)``, ``summary()``).
"""

from __future__ import annotations

from dataclasses import replace, dataclass, field, fields
from pathlib import Path

from exo_opt.errors import ProblemError, UnknownName
from exo_opt.diagnosis.fitting import FitSettings
from exo_opt.diagnosis.plant import Plant, Recording, SEAPlant
from exo_opt.diagnosis.search import Diagnosis, DiagnosisSettings, Workflow


def _sea_plant(system, table: dict, where: str) -> Plant:
    cols = dict(table.get("columns", {}))
    valid = {"phi", "q", "tau"}
    for k in cols:
        if k not in valid:
            raise UnknownName("column role", k, sorted(valid), where=f"{where} [columns]")
    return SEAPlant.from_system(system, columns={"phi": "phi", "q": "q", "tau": "tau", **cols})


def _cable_plant(system, table: dict, where: str) -> Plant:
    from exo_opt.model.cables import read_cables
    from exo_opt.config import check_keys
    from exo_opt.diagnosis.cable_arm import CablePlant

    cols = dict(table.get("columns", {}))
    coords, cables = list(system.coordinate_names), [c.name for c in read_cables(system)]
    for k in cols:
        if k not in coords + cables:
            raise UnknownName("column role", k, coords + cables, where=f"{where} [columns]")
    kin = dict(table.get("kinematics", {}))
    check_keys(kin, {"joint", "segment", "rest_axis", "segment_axis", "l0_std"}, f"{where} [kinematics]")
    kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in kin.items()}
    kw = {{"joint": "drift_joint"}.get(k, k): v for k, v in kw.items()}
    return CablePlant(system, {k: v for k, v in cols.items() if k in coords},
                      {k: v for k, v in cols.items() if k in cables}, **kw)


PLANTS = {"sea_joint": (_sea_plant, ()), "cables": (_cable_plant, ("kinematics",))}


def settings_from_table(table: dict, where: str) -> DiagnosisSettings:
    """DiagnosisSettings from a [settings] table (FitSettings fields are accepted too)."""
    from exo_opt.config import check_keys

    dnames = {f.name for f in fields(DiagnosisSettings)} - {"fit"}
    fnames = {f.name for f in fields(FitSettings)}
    check_keys(table, dnames | fnames, f"{where} [settings]")
    kw = {k: v for k, v in table.items() if k in dnames}
    fk = {k: v for k, v in table.items() if k in fnames}
    switches = {f.name for f in (*fields(DiagnosisSettings), *fields(FitSettings)) if isinstance(f.default, bool)}
    for k, v in table.items():
        if k in switches:
            if not isinstance(v, bool):
                raise ProblemError(f"{where} [settings]: '{k}' must be true or false, got {v!r}")
        elif isinstance(v, bool) or not isinstance(v, (int, float, str)):
            raise ProblemError(f"{where} [settings]: '{k}' must be a number, got {v!r}")
    return DiagnosisSettings(fit=FitSettings(**fk), **kw)


@dataclass
class DiagnosisProblem:
    """A plant, its candidate effects and the workflow settings (inspect before running)."""

    name: str
    plant: Plant
    candidates: list[str] | None = None
    settings: DiagnosisSettings = field(default_factory=DiagnosisSettings)
    source: str = ""
    torque_limit: float | None = None  # largest joint effort limit of the model [N·m]
    experiment: dict = field(default_factory=dict)

    def __repr__(self):
        cands = self.candidates or self.plant.candidates
        return (f"diagnosis problem '{self.name}' ({self.source}): plant {self.plant.name}, inputs "
                f"{', '.join(self.plant.inputs)}, channels {', '.join(self.plant.channels)}; candidates "
                f"{', '.join(cands)}")

    def read(self, path) -> Recording:
        """The recording, with its columns present and plausible in SI units (time [s],
        input angles [rad], channels in the plant's ``channel_units``; see
        :mod:`exo_opt.signals.plausibility`)."""
        from exo_opt.signals.plausibility import check_units

        from exo_opt.diagnosis.plant import read_csv

        rec = read_csv(path, self.plant.inputs + self.plant.channels)
        limits = {}
        if self.torque_limit:  # a torque 20x the model's effort limit is in mN·m, not N·m
            limits["N m"] = max(20.0 * self.torque_limit, 1.0)
        check_units(rec.source, rec.columns, self.column_units(), time="t", limits=limits)
        return rec

    def column_units(self) -> dict[str, str]:
        """{column: unit} of the recording: the plant's inputs are joint angles [rad] (a
        SEA's motor angle in link coordinates), its channels carry ``channel_units`` (SEA: by
        role ``q``/``tau``; cable winch angles: multi-turn motor angles)."""
        units = {c: "rad" for c in self.plant.inputs}
        cu = dict(getattr(self.plant, "channel_units", {}) or {})
        roles = getattr(self.plant, "columns", None)
        for c in self.plant.channels:
            u = cu.get(c)
            if u is None and isinstance(roles, dict):
                u = next((cu[r] for r, col in roles.items() if col == c and r in cu), None)
            if u == "rad" and c not in (roles.values() if isinstance(roles, dict) else ()):
                u = "motor_rad"  # winch / motor channel: may turn several times
            if u is not None:
                units[c] = u
        return units

    def workflow(self, rec: Recording, progress: bool = False, plant: Plant | None = None,
                 settings=None) -> Workflow:
        from exo_opt.diagnosis.experiment import space_from_table

        plant = plant or self.plant
        space = space_from_table(self.experiment, plant, rec, self.source or self.name)
        return Workflow(plant, rec, self.candidates, settings or self.settings, progress, experiment=space)

    def run_settings(self, options):
        """The file's settings with this run's seed (block bootstrap) and fitting-copy size;
        the loaded problem itself is not changed."""
        fit = self.settings.fit
        if options.fit_samples is not None:
            fit = replace(fit, fit_samples=int(options.fit_samples))
        return replace(self.settings, seed=int(options.seed), fit=fit)

    def recordings(self, data) -> tuple[Recording, Plant]:
        """(recording, plant) for one CSV or several: several experiments of one system are
        laid end to end and the plant evaluates each on its own
        (:mod:`exo_opt.diagnosis.multi`); files that continue each other in time merge."""
        from exo_opt.diagnosis.multi import ExperimentsPlant, combine

        paths = list(data) if isinstance(data, (list, tuple)) else [data]
        recs = [self.read(p) for p in paths]
        if len(recs) == 1:
            return recs[0], self.plant
        rec, starts = combine(recs, self.plant.inputs + self.plant.channels)
        return rec, (ExperimentsPlant(self.plant, starts) if len(starts) > 1 else self.plant)

    def run(self, options) -> "DiagnosisResult":
        if options.data is None:
            raise ProblemError(f"{self.name}: diagnosis needs a recording (--data CSV)")
        rec, plant = self.recordings(list(options.data_files) or options.data)
        return DiagnosisResult(self.workflow(rec, options.progress, plant, self.run_settings(options)).run())


@dataclass
class DiagnosisResult:
    diagnosis: Diagnosis

    @property
    def status(self) -> str:
        return self.diagnosis.verdict

    def to_json(self) -> dict:
        from exo_opt.diagnosis.report import to_json

        return to_json(self.diagnosis)

    def write(self, out_dir: Path) -> None:
        from exo_opt.diagnosis.report import write_report

        write_report(self.diagnosis, out_dir)

    def summary(self) -> str:
        from exo_opt.diagnosis.report import summary

        return summary(self.diagnosis)


def load(path: Path, table: dict) -> DiagnosisProblem:
    """Problem-file loader (see module docstring)."""
    from exo_opt.config import resolve_relative
    from exo_opt.config import check_keys
    from exo_opt.model.system import System

    where = str(path)
    plant_kind = table.get("plant", "sea_joint")
    if plant_kind not in PLANTS:
        raise UnknownName("plant", str(plant_kind), sorted([*PLANTS, "rigid_body"]), where=where)
    build, extra = PLANTS[plant_kind]
    check_keys(table, {"kind", "name", "model", "plant", "candidates", "columns", "settings", "experiment", *extra},
               where)
    if "model" not in table:
        raise ProblemError(f"{where}: missing 'model' (the model file of the plant)")
    system = System.from_urdf(resolve_relative(path, table["model"]))
    plant = build(system, table, where)
    cands = table.get("candidates")
    if cands is not None:
        if not isinstance(cands, list) or not all(isinstance(c, str) for c in cands) or not cands:
            raise ProblemError(f"{where}: 'candidates' must be a non-empty list of effect names")
        plant.check_candidates(cands, where)
    settings = settings_from_table(dict(table.get("settings", {})), where)
    import numpy as np

    experiment = table.get("experiment", {})
    if not isinstance(experiment, dict):
        raise ProblemError(f"{where}: [experiment] must be a table of limits")
    from exo_opt.diagnosis.experiment import SPACE_KEYS

    check_keys(experiment, SPACE_KEYS, f"{where} [experiment]")
    effort = np.asarray(system.model.effortLimit, dtype=float)
    effort = effort[np.isfinite(effort) & (effort > 0)]
    return DiagnosisProblem(str(table.get("name", path.stem)), plant, cands, settings, where,
                            float(effort.max()) if effort.size else None, dict(experiment))
