"""What would decide: the experiment that best separates effect sets a recording cannot
tell apart.

**Experiment space.** :class:`ExperimentSpace` holds what a new experiment may change: each
plant input's trajectory u_i(t) within |u_i| ≤ ``input_max`` [input units], |du_i/dt| ≤
``rate_max`` [units/s], for at most ``duration_max`` [s] at ``sample_rate`` [Hz] (the bench
spec's ``[experiment]`` limits, declared in the problem file's ``[experiment]`` table). The
candidates are periodic waves u_i(t) = m + a·w(2π f t + φ_i), w a sine or a triangle, over a
grid of offsets m, amplitudes a ≤ input_max − |m| and frequencies f with the peak rate
(2π f a for a sine, 4 f a for a triangle) ≤ rate_max; every input of a multi-input plant
runs the same wave with its own phase φ_i = 2π i/(golden ratio).

**Separation.** For two fitted alternatives A and B, simulated (the plant's exact
simulation, with each fit's effects and free nominal parameters) under a candidate
experiment, S_AB = Σ_c Σ_k ((ŷ_A,ck − ŷ_B,ck)/σ_c)² [χ² units]: the expected χ² by which
the right model beats the other on a recording of that experiment (white noise σ_c). The
proposal maximises min over pairs of S_AB. Its claim is then checked the hard way: B's
parameters are refitted to A's noise-free prediction of the proposed experiment (the
calibration engine, every start the diagnosis uses); the χ² left, S*_AB ≤ S_AB, is what no
choice of B's parameters can remove. The experiment separates when S*_AB ≥ the margin m
for every pair. Any θ_B bounds S*_AB from above, so B is refitted first on the screened
seconds of the experiment (least squares on the exact simulation) and its χ² over the
whole is the bound S⁺_AB; only a bound at
or above m (a claim that the pair separates) is refitted over the whole experiment
(:class:`Refits`); a pair is inseparable once one direction is below m.

**Outside the bench.** When no allowed experiment separates, the same search runs with
the limits widened (amplitude and rate × ``outside_factor``, bounded by what the plant can
represent) and over the plant's unmeasured signals (:meth:`Plant.unmeasured_signals`:
e.g. the spring deflection of an SEA), each with the noise a sensor for it would have; the
report names the best of them with its predicted separation.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_opt.diagnosis.fitting import Fit, Fitter, FitSettings
from exo_opt.diagnosis.plant import Plant, Recording

_GOLDEN = (1 + 5 ** 0.5) / 2


@dataclass(frozen=True)
class ExperimentSpace:
    """Limits of a new experiment [input units, units/s, s, Hz] (module docstring);
    ``outside_factor``: how far the limits are widened to ask what an experiment beyond the
    bench would show."""

    input_max: float
    rate_max: float
    duration_max: float
    sample_rate: float
    outside_factor: float = 3.0

    def widened(self) -> "ExperimentSpace":
        return ExperimentSpace(self.input_max * self.outside_factor, self.rate_max * self.outside_factor,
                               self.duration_max, self.sample_rate, self.outside_factor)


@dataclass(frozen=True)
class Candidate:
    """One periodic experiment: wave ("sine" | "triangle"), offset m, amplitude a [input
    units], frequency f [Hz], duration [s]."""

    wave: str
    offset: float
    amplitude: float
    frequency: float
    duration: float

    def peak_rate(self) -> float:
        return (2 * np.pi if self.wave == "sine" else 4.0) * self.frequency * self.amplitude

    def signal(self, t: np.ndarray, phase: float = 0.0) -> np.ndarray:
        x = 2 * np.pi * self.frequency * t + phase
        if self.wave == "sine":
            w = np.sin(x)
        else:
            w = 2 / np.pi * np.arcsin(np.sin(x))
        # start from the offset and ramp the amplitude in over the first period (no jump at t = 0)
        ramp = np.clip(t * self.frequency, 0.0, 1.0)
        return self.offset + self.amplitude * ramp * w

    def describe(self, unit: str = "") -> str:
        s, u = (180 / np.pi, "deg") if unit == "rad" else (1.0, unit)
        return (f"{self.wave} of {self.amplitude * s:.3g} {u} amplitude about {self.offset * s:+.3g} {u} at "
                f"{self.frequency:.3g} Hz for {self.duration:.3g} s (peak rate {self.peak_rate() * s:.3g} {u}/s)")

    def to_json(self) -> dict:
        return {"wave": self.wave, "offset": self.offset, "amplitude": self.amplitude,
                "frequency_hz": self.frequency, "duration_s": self.duration, "peak_rate": self.peak_rate()}


def candidates(space: ExperimentSpace) -> list[Candidate]:
    """The grid of allowed periodic experiments (module docstring)."""
    out = []
    for wave in ("sine", "triangle"):
        for mf in (0.0, -0.5, 0.5):
            m = mf * space.input_max
            room = space.input_max - abs(m)
            for af in (1.0, 0.5, 0.2, 0.05):
                a = af * room
                k = 2 * np.pi if wave == "sine" else 4.0
                fmax = space.rate_max / (k * a)
                for f in sorted({min(fmax, f) for f in (0.1, 0.3, 1.0, 3.0, fmax)}):
                    if f * space.duration_max >= 2 and f <= 0.25 * space.sample_rate:
                        out.append(Candidate(wave, m, a, float(f), space.duration_max))
    return out


def recording_of(plant: Plant, cand: Candidate, space: ExperimentSpace, duration: float | None = None) -> Recording:
    """The inputs of a candidate experiment as a recording (columns ``t`` and the plant's
    inputs), over ``duration`` [s] (default the candidate's)."""
    t = np.arange(int(round((duration or cand.duration) * space.sample_rate))) / space.sample_rate
    cols = {"t": t}
    for i, u in enumerate(plant.inputs):
        cols[u] = cand.signal(t, 2 * np.pi * i / _GOLDEN)
    return Recording(cols, "proposed experiment")


def _predict(plant: Plant, rec: Recording, fit: Fit, unmeasured: bool = False) -> dict:
    effs, nom = fit.effects(), fit.nominal_vector(plant)
    if unmeasured:
        return plant.unmeasured_signals(rec, effs, nominal=nom)
    return plant.simulate(rec, effs, nominal=nom)


def _separation(pa: dict, pb: dict, sigma: dict) -> float:
    return float(sum(np.sum(((pa[c] - pb[c]) / sigma[c]) ** 2) for c in sigma))


class Refits:
    """Refits of alternatives to each other's predictions on one experiment's inputs ``rec``.

    Every prediction of the same experiment has the same inputs, hence the same fitting rows
    and smooth chains; the engine problem of an effect set is set up once and moved from one
    prediction to the next (:meth:`~exo_opt.diagnosis.fitting.Fitter.with_recording`), so
    the refits of B to A and of A to B share their set-up.

    **Short first.** S*_AB = min_θB χ²(θ_B) over the whole experiment, so the χ² of *any*
    θ_B bounds it from above. With ``short`` (the experiment's first seconds, a few periods
    of the steady state: :func:`screen_duration`), B is first refitted there by bounded
    least squares on the exact simulation (:func:`~exo_opt.diagnosis.competitors.polish`,
    started at B's own fit: no smooth chain to set up), and the exact full-rate χ² of that
    θ_B over the whole experiment is the bound S⁺ ≥ S*. When S⁺ < ``margin`` the pair is inseparable on that
    experiment and S⁺ is reported; otherwise B is refitted over the whole experiment (every
    start the diagnosis uses) and the smaller χ² is S*."""

    def __init__(self, plant: Plant, rec: Recording, sigma: dict, settings: FitSettings,
                 short: Recording | None = None):
        self.plant, self.rec, self.sigma, self.settings = plant, rec, dict(sigma), settings
        self.short = short if short is not None and len(short) < len(rec) else None
        self._fitters: dict[tuple, Fitter] = {}
        self.full_refits = 0

    def _fitter(self, rec: Recording, a: Fit, b: Fit) -> Fitter:
        pa = _predict(self.plant, rec, a)
        data = Recording({**rec.columns, **{c: pa[c] for c in self.plant.channels}},
                         "prediction of " + "+".join(a.names))
        universe = tuple(sorted(set(a.names) | set(b.names)))
        key = (len(rec), universe)
        base = self._fitters.get(key)
        if base is None:
            self._fitters[key] = Fitter(self.plant, data, self.sigma, self.settings, universe=list(universe))
            return self._fitters[key]
        return base.with_recording(data)

    def chi2(self, a: Fit, b: Fit, margin: float | None = None) -> float:
        """S*_AB [χ² units] (:func:`refit_separation`); with ``margin`` and a short copy, the
        bound S⁺ when it is already below the margin (class docstring)."""
        full = self._fitter(self.rec, a, b)
        bound = np.inf
        if self.short is not None and margin is not None:
            from exo_opt.diagnosis.competitors import polish

            fs = self._fitter(self.short, a, b)
            th = polish(self.plant, fs, fs.evaluate(b.names, b.theta)).theta
            bound = float(full.evaluate(b.names, th).chi2)
            if bound < margin:
                return bound
        self.full_refits += 1
        f = full.fit(b.names, b.theta, also_from=b.names, evaluate=False)
        return min(bound, float(full.evaluate(b.names, f.theta).chi2))


def refit_separation(plant: Plant, rec: Recording, a: Fit, b: Fit, sigma: dict, settings: FitSettings,
                     refits: Refits | None = None) -> float:
    """S*_AB: χ² left after refitting B's parameters to A's noise-free prediction on ``rec``
    (the experiment's inputs) [χ² units]; ``refits``: a :class:`Refits` on ``rec`` whose
    set-up is reused (default a new one)."""
    return (refits or Refits(plant, rec, sigma, settings)).chi2(a, b)


@dataclass
class Proposal:
    """The experiment that best separates the alternatives, and what would where none does.

    Pairs are named "A vs B". best: the allowed candidate chosen; separation / refit: S and
    S* per pair on it [χ² units] (a refit below the margin is the bound S⁺ ≥ S*, module
    docstring); separates: the pairs it separates (S* ≥ margin);
    inseparable: pairs no allowed candidate separates; largest: the largest S per pair over
    the candidates tried; outside: (best candidate with widened limits, S per inseparable
    pair); sensors: {signal: {pair: S}} for the inseparable pairs on ``best``; file: the
    excitation written (:meth:`write`)."""

    alternatives: list[list[str]]
    best: Candidate
    separation: dict[str, float]
    refit: dict[str, float]
    margin: float
    separates: list[str]
    inseparable: list[str]
    tried: int
    largest: dict[str, float]
    outside: tuple | None = None
    sensors: dict[str, dict] = field(default_factory=dict)
    input_unit: str = ""
    outside_factor: float = 1.0
    recording: Recording | None = None
    file: str = ""

    def to_json(self) -> dict:
        out = {"alternatives": self.alternatives, "margin_chi2": self.margin, "separates": self.separates,
               "inseparable": self.inseparable, "best": self.best.to_json() if self.separates else None,
               "predicted_separation_chi2": self.separation, "separation_after_refit_chi2": self.refit,
               "candidates_tried": self.tried, "largest_separation_chi2": self.largest, "file": self.file}
        if self.outside is not None:
            cand, sep = self.outside
            out["outside_limits"] = {"experiment": cand.to_json(), "predicted_separation_chi2": sep}
        if self.sensors:
            out["sensors_predicted_separation_chi2"] = self.sensors
        return out

    def sentences(self) -> list[str]:
        s = []
        if self.separates:
            pairs = "; ".join(f"{k}: χ² {self.refit[k]:.3g}" for k in self.separates)
            s.append(f"what would decide: {self.best.describe(self.input_unit)} — separation after refitting "
                     f"each alternative to the other's prediction: {pairs} (margin {self.margin:g})")
            if self.file:
                s.append(f"experiment written to {self.file}")
        if self.inseparable:
            worst = max(self.largest[k] for k in self.inseparable)
            s.append(f"no experiment within the bench limits separates {', '.join(self.inseparable)} "
                     f"({self.tried} tried; largest predicted separation χ² {worst:.3g}, margin {self.margin:g})")
            for name, per in self.sensors.items():
                m = min(per.values())
                if m >= self.margin:
                    s.append(f"what would decide: a sensor of {name} (predicted separation χ² ≥ {m:.3g})")
            if self.outside is not None:
                cand, sep = self.outside
                m = min(sep.values()) if sep else 0.0
                if m >= self.margin:
                    s.append(f"outside the bench limits this would: {cand.describe(self.input_unit)} (predicted "
                             f"separation χ² ≥ {m:.3g})")
                else:
                    s.append(f"nor would an experiment beyond the limits (input and rate × {self.outside_factor:g}: "
                             f"predicted separation χ² {m:.3g}): on every input tried they are the same map "
                             f"from input to recorded channels")
        return s

    def write(self, out_dir: str | Path, name: str = "experiment.csv") -> Path:
        """Write the proposed experiment's inputs (``t`` and the plant's inputs, SI) as CSV."""
        from exo_opt.io import write_text_atomic

        p = Path(out_dir) / name
        cols = list(self.recording.columns)
        data = np.column_stack([self.recording.columns[c] for c in cols])
        lines = [",".join(cols)] + [",".join(f"{v:.9g}" for v in row) for row in data]
        write_text_atomic(p, "\n".join(lines) + "\n")
        self.file = str(p)
        return p


def _pairs(fits: list[Fit]):
    return list(itertools.combinations(range(len(fits)), 2))


def _label(fits, i, j) -> str:
    return f"{'+'.join(fits[i].names)} vs {'+'.join(fits[j].names)}"


SCREEN_S = 10.0
"""Candidates are screened on their first max(SCREEN_S, 3 periods) seconds and the
separation scaled to the full duration (periodic, so χ² grows with time); the best one is
simulated in full."""


def screen_duration(cand: Candidate) -> float:
    """Seconds of a candidate that are screened: max(:data:`SCREEN_S`, 3 periods), at most
    its duration."""
    return min(cand.duration, max(SCREEN_S, 3.0 / cand.frequency))


def _separations(plant, fits, sigma, rec) -> dict[str, float]:
    preds = [_predict(plant, rec, f) for f in fits]
    return {_label(fits, i, j): _separation(preds[i], preds[j], sigma) for i, j in _pairs(fits)}


def _search(plant: Plant, fits: list[Fit], sigma: dict, space: ExperimentSpace, margin: float):
    """Screen every candidate; returns (best candidate, its full-duration separations,
    pairs some candidate separates by ≥ margin, number tried, largest screened S per pair)."""
    cands = candidates(space)
    table = []
    for cand in cands:
        T = screen_duration(cand)
        seps = _separations(plant, fits, sigma, recording_of(plant, cand, space, T))
        table.append({k: v * cand.duration / T for k, v in seps.items()})
    keys = list(table[0])
    largest = {k: max(row[k] for row in table) for k in keys}
    separable = [k for k in keys if largest[k] >= margin] or keys
    i = int(np.argmax([min(row[k] for k in separable) for row in table]))
    best = cands[i]
    per = _separations(plant, fits, sigma, recording_of(plant, best, space))
    return best, per, [k for k in separable if largest[k] >= margin], len(cands), largest


def propose(plant: Plant, rec: Recording, fits: list[Fit], sigma: dict, space: ExperimentSpace, margin: float,
            settings: FitSettings) -> Proposal:
    """Search the allowed experiments for the one that best separates ``fits`` (module
    docstring): it maximises the smallest separation over the pairs some allowed experiment
    can separate; pairs none can are reported with the sensors and wider limits that would."""
    best, per, separable, tried, largest = _search(plant, fits, sigma, space, margin)
    erec = recording_of(plant, best, space)
    refit = {}
    index = {_label(fits, i, j): (i, j) for i, j in _pairs(fits)}
    refits = Refits(plant, erec, sigma, settings, recording_of(plant, best, space, screen_duration(best)))
    for k, (i, j) in index.items():
        if per[k] < margin:  # the refit starts at B's values, so S* <= S: nothing to check
            refit[k] = per[k]
            continue
        # both directions: either alternative may be the true one (the pair is inseparable as
        # soon as one direction is below the margin)
        refit[k] = refits.chi2(fits[i], fits[j], margin)
        if refit[k] >= margin:
            refit[k] = min(refit[k], refits.chi2(fits[j], fits[i], margin))
    inseparable = [k for k in index if k not in separable or refit[k] < margin]
    separates = [k for k in index if k not in inseparable]
    unit = getattr(plant, "input_units", {}).get(plant.inputs[0], "") if plant.inputs else ""
    prop = Proposal([f.names for f in fits], best, per, refit, margin, separates, inseparable, tried,
                    {k: float(v) for k, v in largest.items()}, input_unit=unit,
                    outside_factor=space.outside_factor, recording=erec)
    if inseparable:
        wide = space.widened()
        sub = sorted({i for k in inseparable for i in index[k]})
        sfits = [fits[i] for i in sub]
        ob, oper, _, _, _ = _search(plant, sfits, sigma, wide, margin)
        prop.outside = (ob, {k: float(v) for k, v in oper.items() if k in inseparable})
        noise = getattr(plant, "unmeasured_noise", None)
        if noise is not None:
            preds = [_predict(plant, erec, f, unmeasured=True) for f in fits]
            for name, s in noise(sigma).items():
                prop.sensors[name] = {k: _separation({name: preds[index[k][0]][name]},
                                                     {name: preds[index[k][1]][name]}, {name: s})
                                      for k in inseparable}
    return prop


SPACE_KEYS = {"input_max", "rate_max", "duration_max", "sample_rate", "outside_factor"}


def space_from_table(table: dict, plant: Plant, rec: Recording, where: str) -> ExperimentSpace:
    """ExperimentSpace from a problem file's ``[experiment]`` table (keys ``input_max``,
    ``rate_max``, ``duration_max``, ``sample_rate``, ``outside_factor``; quantities with units
    allowed); limits not given default to what the recording itself did (its largest |u|,
    |du/dt|, its duration and sample rate)."""
    from exo_opt.config import check_keys, number

    check_keys(table, SPACE_KEYS, f"{where} [experiment]")
    t = rec.t
    dt = float(np.median(np.diff(t)))
    us = [rec[u] for u in plant.inputs]
    dflt = {"input_max": max(float(np.max(np.abs(u))) for u in us),
            "rate_max": max(float(np.max(np.abs(np.diff(u)))) / dt for u in us),
            "duration_max": float(t[-1] - t[0] + dt), "sample_rate": 1.0 / dt, "outside_factor": 3.0}
    units = {"input_max": None, "rate_max": None, "duration_max": "s", "sample_rate": "Hz", "outside_factor": None}
    vals = {k: number(table, k, f"{where} [experiment]", v, unit=units[k], positive=True) for k, v in dflt.items()}
    return ExperimentSpace(**vals)
