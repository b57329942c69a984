"""Problem kind ``calibration``: a TOML file describing a :class:`~exo_opt.calibration.CalibrationProblem`.

Layout (every table documented in docs/calibration.md; unknown keys are errors)::

    kind = "calibration"
    name = "finger_calibration"
    [model]        urdf, type = "closed_chain" | "cables", inputs, outputs, formulation
    [[parameters]] name, components, nominal, lower, upper, std, scale (one table per block)
    fixed = {component = value}
    [inputs]       model input = "column" | {column, sigma}
    [[channels]]   columns, outputs, use = "fit" | "validate", sigma
    [samples]      selection = "all" | "random" | "uniform" | "designed", count, decimate, criterion
    [experiment]   design-experiment settings (exo_opt.experiment.design)
    [data]         csv, time, strict
    [data.synthetic]  truth, duration, rate, noise, [[data.synthetic.sweep]], sweep_file
    [validation]   csv | synthetic = {duration, phase_shift, seed_offset}
    [monte_carlo]  runs, spread, center, resample, prior_mean, tolerance, validate, restarts
    [solver]       tol, max_iter, hessian, print_level, starts, expand, separable, ipopt
    [baseline]     method = "pinv_iteration" | "scipy_least_squares", ...

Paths are relative to the problem file; ``--data CSV`` replaces ``[data]``'s recording.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exo_opt.errors import ProblemError
from exo_opt.config import check_keys, number, resolve_relative

TOP = {"kind", "name", "description", "model", "parameters", "fixed", "inputs", "channels", "samples",
       "data", "validation", "monte_carlo", "solver", "baseline", "regression", "experiment"}
MODEL_TYPES = ("closed_chain", "cables")


def _table(t: dict, key: str, where: str) -> dict:
    v = t.get(key, {})
    if not isinstance(v, dict):
        raise ProblemError(f"{where}: '{key}' must be a table")
    return v


def build_model(path: Path, spec: dict):
    """Measurement model from the ``[model]`` table."""
    from exo_opt.calibration.models import CableModel, ClosedChainModel
    from exo_opt.model.system import System

    where = f"{path}: [model]"
    check_keys(spec, {"urdf", "type", "inputs", "outputs", "formulation", "newton_iterations"}, where)
    if "urdf" not in spec:
        raise ProblemError(f"{where}: 'urdf' missing")
    system = System.from_urdf(resolve_relative(path, spec["urdf"]))
    mtype = spec.get("type", "closed_chain")
    if mtype == "closed_chain":
        return ClosedChainModel(system, spec.get("inputs"), spec.get("outputs"),
                                spec.get("formulation", "simultaneous"), int(spec.get("newton_iterations", 6)))
    if mtype == "cables":
        return CableModel(system, spec.get("inputs"))
    from exo_opt.errors import UnknownName

    raise UnknownName("model type", str(mtype), MODEL_TYPES, where=where)


@dataclass(frozen=True)
class Synthetic:
    """``[data.synthetic]``: truth {parameter: value}, sweep inputs, duration [s], rate [Hz],
    noise {column: σ}, seed; ``recorded``: the (duration, rate, sweep tables) of a
    ``sweep_file`` that replaces the sweep of the fit recording (e.g. one written by
    ``exo-opt design-experiment``; the validation recording keeps the file's own sweep), and
    ``sweep_file`` the path it was read from (named in errors about it)."""

    truth: dict
    sweep: tuple
    duration: float
    rate: float
    noise: dict
    seed: int
    recorded: tuple | None = None
    sweep_file: Path | None = None


@dataclass(frozen=True)
class SyntheticValidation:
    """``[validation] synthetic``: duration [s], phase shift of the sweep [rad], seed offset."""

    duration: float | None
    phase_shift: float
    seed_offset: int


@dataclass(frozen=True)
class CalibrationTask:
    """A loaded ``calibration`` problem file (frozen): builds the problem for a run and runs it.

    Everything in the file is read and checked once, by :func:`load`, before any data is
    read or solver built; ``run(options)`` follows :mod:`exo_opt.problems` (returns a
    CalibrationResult).
    """

    path: Path
    name: str
    model: object
    blocks: tuple
    channels: tuple
    inputs: tuple
    selection: object
    solver: object
    starts: int
    monte_carlo: dict
    fixed: dict | None
    data_csv: Path | None
    time_column: str | None
    strict_columns: bool
    synthetic: Synthetic | None
    validation_csv: Path | None
    validation_synthetic: SyntheticValidation | None
    baseline: dict | None
    experiment: dict  # the [experiment] table, read by exo_opt.experiment.design

    # --------------------------------------------------------------- data
    def _sweep(self, duration: float | None = None):
        from exo_opt.calibration.synthetic import SineInput, Sweep

        syn = self.synthetic
        return Sweep([SineInput(**s) for s in syn.sweep], float(duration if duration is not None else syn.duration),
                     syn.rate)

    def _fit_sweep(self):
        """The sweep of the fit recording: the ``sweep_file``'s when given, else the file's own."""
        from exo_opt.calibration.synthetic import SineInput, Sweep

        rec = self.synthetic.recorded
        if rec is None:
            return self._sweep()
        duration, rate, tables = rec
        return Sweep([SineInput(**s) for s in tables], float(duration), float(rate))

    def truth(self) -> dict:
        return dict(self.synthetic.truth) if self.synthetic else {}

    def recordings(self, data: Path | None, seed: int):
        """(fit recording, validation recording or None, truth dict)."""
        from exo_opt.calibration.synthetic import simulate
        from exo_opt.signals.recording import read_csv

        truth = {}
        syn = self.synthetic
        if data is not None:
            rec = read_csv(data)
        elif self.data_csv is not None:
            rec = read_csv(self.data_csv)
        elif syn is not None:
            truth = dict(syn.truth)
            try:
                rec = simulate(self.model, self._theta_with(truth), self._fit_sweep(), syn.noise,
                               np.random.default_rng(syn.seed + seed))
            except ProblemError as exc:
                if syn.recorded is None or syn.sweep_file is None:
                    raise
                raise ProblemError(f"{syn.sweep_file}: {exc}") from None
        else:
            raise ProblemError(f"{self.path}: no data: give [data] csv, [data.synthetic] or --data CSV")
        val = None
        if self.validation_csv is not None:
            val = read_csv(self.validation_csv)
        elif self.validation_synthetic is not None:
            vs = self.validation_synthetic
            truth = truth or dict(syn.truth)
            val = simulate(self.model, self._theta_with(truth), self._sweep(vs.duration), syn.noise,
                           np.random.default_rng(syn.seed + seed + vs.seed_offset), phase_shift=vs.phase_shift)
        return rec, val, truth

    def _theta_with(self, values: dict) -> np.ndarray:
        from exo_opt.errors import UnknownName

        defaults = self.model.parameter_defaults()
        names = [p.name for p in defaults]
        th = np.array([p.nominal for p in defaults], dtype=float)
        for k, val in values.items():
            if k not in names:
                raise UnknownName("parameter", k, names, where=f"{self.path}: truth")
            th[names.index(k)] = float(val)
        return th

    def problem(self, data: Path | None = None, seed: int = 0):
        """The :class:`~exo_opt.calibration.CalibrationProblem` for a recording (or the synthetic one)."""
        from exo_opt.calibration import CalibrationProblem

        rec, val, truth = self.recordings(data, seed)
        return CalibrationProblem(self.model, list(self.blocks), list(self.channels), rec, val, list(self.inputs),
                                  self.selection, self.fixed, truth, self.solver,
                                  time_column=self.time_column, name=self.name,
                                  strict_columns=self.strict_columns)

    # ---------------------------------------------------------------- run
    def run(self, options):
        from exo_opt.calibration import MonteCarloSettings, calibrate
        from exo_opt.calibration.baselines import run_baseline
        from exo_opt.executor import Executor

        pb = self.problem(options.data, options.seed)
        mc = None
        if options.monte_carlo:
            mc = MonteCarloSettings(**{**self.monte_carlo, "runs": int(options.monte_carlo)})
        executor = options.executor or Executor(workers=1, progress=options.progress)
        res = calibrate(pb, seed=options.seed, starts=self.starts, monte_carlo_settings=mc, executor=executor)
        if self.baseline:
            res.extra["baseline"] = run_baseline(pb, res, dict(self.baseline), where=f"{self.path}: [baseline]")
        return res

    def __repr__(self) -> str:
        return f"CalibrationTask({self.path})"


# ------------------------------------------------------------------- reading the file
def _blocks(path: Path, table: dict) -> tuple:
    from exo_opt.calibration import ParameterBlock

    blocks = table.get("parameters")
    if not blocks or not isinstance(blocks, list):
        raise ProblemError(f"{path}: [[parameters]] missing (one table per estimated block)")
    out = []
    for b in blocks:
        check_keys(b, {"name", "components", "nominal", "lower", "upper", "std", "scale", "vector"},
                   f"{path}: [[parameters]]")
        if "name" not in b:
            raise ProblemError(f"{path}: a [[parameters]] table has no 'name'")
        out.append(ParameterBlock(**b))
    return tuple(out)


def _channels(path: Path, table: dict) -> tuple:
    from exo_opt.calibration import Channel

    chans = table.get("channels")
    if not chans or not isinstance(chans, list):
        raise ProblemError(f"{path}: [[channels]] missing")
    out = []
    for c in chans:
        where = f"{path}: [[channels]]"
        check_keys(c, {"columns", "outputs", "use", "sigma"}, where)
        cols = c.get("columns")
        if not cols or not isinstance(cols, list):
            raise ProblemError(f"{where}: 'columns' must be a list of column names")
        outs = c.get("outputs", cols)
        if len(outs) != len(cols):
            raise ProblemError(f"{where}: outputs ({len(outs)}) and columns ({len(cols)}) differ in length")
        sig = c.get("sigma", 1.0)
        sig = sig if isinstance(sig, list) else [sig] * len(cols)
        sig = [number({"sigma": x}, "sigma", where, positive=True) for x in sig]
        if len(sig) != len(cols):
            raise ProblemError(f"{where}: sigma ({len(sig)}) and columns ({len(cols)}) differ in length")
        for col, o, s in zip(cols, outs, sig):
            out.append(Channel(col, o, c.get("use", "fit"), float(s)))
    return tuple(out)


def _inputs(path: Path, table: dict) -> tuple:
    from exo_opt.calibration import InputSignal

    out = []
    for name, v in _table(table, "inputs", str(path)).items():
        if isinstance(v, str):
            out.append(InputSignal(name, v))
        elif isinstance(v, dict):
            where = f"{path}: [inputs] {name}"
            check_keys(v, {"column", "sigma"}, where)
            out.append(InputSignal(name, v.get("column"), number(v, "sigma", where, 0.0, nonnegative=True)))
        else:
            raise ProblemError(f"{path}: [inputs] {name} must be a column name or {{column, sigma}}")
    return tuple(out)


def _selection(path: Path, table: dict):
    from exo_opt.calibration import SampleSelection

    where = f"{path}: [samples]"
    s = _table(table, "samples", str(path))
    check_keys(s, {"selection", "count", "decimate", "criterion", "robust"}, where)
    count = int(number(s, "count", where, positive=True)) if "count" in s else None
    return SampleSelection(s.get("selection", "all"), count, int(number(s, "decimate", where, 1, positive=True)),
                           s.get("criterion", "d"), number(s, "robust", where, 0, nonnegative=True))


def _solver(path: Path, table: dict):
    from exo_opt.calibration import SolverSettings

    where = f"{path}: [solver]"
    s = dict(_table(table, "solver", str(path)))
    check_keys(s, {"tol", "max_iter", "hessian", "print_level", "starts", "expand", "separable", "ipopt"}, where)
    starts = int(number(s, "starts", where, 1, positive=True))
    s.pop("starts", None)
    for key in ("tol",):
        if key in s:
            s[key] = number(s, key, where, positive=True)
    for key in ("max_iter", "print_level"):
        if key in s:
            s[key] = int(number(s, key, where, nonnegative=True))
    ipopt = s.pop("ipopt", {})
    if not isinstance(ipopt, dict):
        raise ProblemError(f"{where}: 'ipopt' must be a table of IPOPT options")
    return SolverSettings(**s, extra={f"ipopt.{k}": v for k, v in ipopt.items()}), starts


def _synthetic(path: Path, d: dict) -> Synthetic | None:
    if "synthetic" not in d:
        return None
    where = f"{path}: [data.synthetic]"
    syn = d["synthetic"]
    check_keys(syn, {"truth", "duration", "rate", "noise", "sweep", "seed", "sweep_file"}, where)
    sweep = _sweep_tables(syn.get("sweep", []), f"{path}: [[data.synthetic.sweep]]")
    recorded = sf = None
    if "sweep_file" in syn:
        from exo_opt.config import read_toml

        if not isinstance(syn["sweep_file"], str):
            raise ProblemError(f"{where}: sweep_file must be a path (a string, relative to the problem file), "
                               f"got {syn['sweep_file']!r}")
        sf = resolve_relative(path, syn["sweep_file"])
        if not sf.exists():
            raise ProblemError(f"{where}: sweep_file {sf} does not exist")
        t = read_toml(sf)
        check_keys(t, {"duration", "rate", "sweep"}, str(sf))
        if not t.get("sweep"):
            raise ProblemError(f"{sf}: no [[sweep]] tables")
        recorded = (number(t, "duration", str(sf), unit="s", positive=True),
                    number(t, "rate", str(sf), syn.get("rate", 100.0), unit="Hz", positive=True),
                    _sweep_tables(t["sweep"], f"{sf}: [[sweep]]"))
    noise = {k: number(syn.get("noise", {}), k, f"{where} noise", nonnegative=True) for k in syn.get("noise", {})}
    truth = {k: number(syn.get("truth", {}), k, f"{where} truth") for k in syn.get("truth", {})}
    return Synthetic(truth, tuple(sweep), number(syn, "duration", where, 20.0, unit="s", positive=True),
                     number(syn, "rate", where, 100.0, unit="Hz", positive=True), noise,
                     int(number(syn, "seed", where, 0)), recorded, sf)


def _sweep_tables(tables, where: str) -> tuple:
    """Checked ``[[sweep]]`` tables (numbers or equal-length lists of numbers, SI)."""
    out = []
    for s in tables:
        check_keys(s, {"name", "center", "amplitude", "frequency", "phase", "follow"}, where)
        if "name" not in s:
            raise ProblemError(f"{where}: a sweep table has no 'name'")
        t = dict(s)
        for k in ("center", "amplitude", "frequency", "phase"):
            v = t.get(k)
            if isinstance(v, list):
                t[k] = [number({k: x}, k, f"{where} {s['name']}") for x in v]
            elif v is not None:
                t[k] = number(t, k, f"{where} {s['name']}")
        sizes = {len(t[k]) for k in ("amplitude", "frequency", "phase") if isinstance(t.get(k), list)}
        if len(sizes) > 1 or isinstance(t.get("center"), list):
            raise ProblemError(f"{where} {s['name']}: amplitude, frequency and phase lists must have one "
                               f"length, center one number")
        out.append(t)
    return tuple(out)


def load(path: Path, table: dict) -> CalibrationTask:
    """Read and check a ``calibration`` problem file (see the module docstring)."""
    path = Path(path)
    check_keys(table, TOP, str(path))
    d = _table(table, "data", str(path))
    check_keys(d, {"csv", "time", "strict", "synthetic"}, f"{path}: [data]")
    v = _table(table, "validation", str(path))
    check_keys(v, {"csv", "synthetic"}, f"{path}: [validation]")
    synthetic = _synthetic(path, d)
    val_syn = None
    if "synthetic" in v:
        if synthetic is None:
            raise ProblemError(f"{path}: [validation] synthetic needs [data.synthetic]")
        vs = v["synthetic"]
        where = f"{path}: [validation.synthetic]"
        check_keys(vs, {"duration", "phase_shift", "seed_offset"}, where)
        val_syn = SyntheticValidation(number(vs, "duration", where, unit="s", positive=True) if "duration" in vs else None,
                                      number(vs, "phase_shift", where, 1.0), int(number(vs, "seed_offset", where, 1000)))
    mc = dict(_table(table, "monte_carlo", str(path)))
    check_keys(mc, {"runs", "spread", "center", "resample", "prior_mean", "tolerance", "validate", "restarts"},
               f"{path}: [monte_carlo]")
    baseline = table.get("baseline")
    if baseline is not None and not isinstance(baseline, dict):
        raise ProblemError(f"{path}: 'baseline' must be a table")
    fixed = table.get("fixed")
    if fixed is not None:
        if not isinstance(fixed, dict):
            raise ProblemError(f"{path}: 'fixed' must be a table of parameter values")
        fixed = {k: number(fixed, k, f"{path}: fixed") for k in fixed}
    solver, starts = _solver(path, table)
    name = table.get("name", path.stem)
    if not isinstance(name, str):
        raise ProblemError(f"{path}: 'name' must be a string")
    model = build_model(path, _table(table, "model", str(path)))
    if synthetic is not None and synthetic.recorded is not None:
        from exo_opt.errors import UnknownName

        for s in synthetic.recorded[2]:
            if s["name"] not in model.inputs:
                raise UnknownName("model input", s["name"], list(model.inputs), where=f"{synthetic.sweep_file}: [[sweep]]")
    return CalibrationTask(
        path=path, name=name, model=model,
        blocks=_blocks(path, table), channels=_channels(path, table), inputs=_inputs(path, table),
        selection=_selection(path, table), solver=solver, starts=starts, monte_carlo=mc, fixed=fixed,
        data_csv=resolve_relative(path, d["csv"]) if "csv" in d else None,
        time_column=d.get("time", "t" if synthetic is not None else None), strict_columns=bool(d.get("strict", False)),
        synthetic=synthetic, validation_csv=resolve_relative(path, v["csv"]) if "csv" in v else None,
        validation_synthetic=val_syn, baseline=dict(baseline) if baseline else None,
        experiment=dict(_table(table, "experiment", str(path))))
