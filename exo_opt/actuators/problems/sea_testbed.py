"""Problem kind ``sea_testbed``: an SEA-driven sprung joint as a simulated bench.

Problem file keys (SI units)::

    kind = "sea_testbed"
    model = "../urdf/sea_testbed.urdf"     # model file with a bowden_sea <actuator>
    actuator = "sea"                       # optional: which actuator (default: the first)
    default_excitation = "bench"
    [recording]  sample_rate = 500.0, columns = ["t", "phi", "q", "tau"]
    [noise]      q = 8.7e-4 (rad), tau = 1e-3 (N m), motor_encoder_bits = 12
    [[excitations.NAME]]  segments (see exo_opt.signals.excitation.segment_from_table)

:class:`SEATestbed` builds the :class:`~exo_opt.actuators.simulation.SEAJointModel` and
:class:`~exo_opt.actuators.simulation.Simulator` and simulates recordings with effects switched on
(:meth:`SEATestbed.simulate`), the entry point of ``exo-opt simulate``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from exo_opt import effects as fx
from exo_opt.errors import ProblemError, UnknownName
from exo_opt.signals.excitation import Sampled, from_table
from exo_opt.config import resolve_relative
from exo_opt.signals.recording import Recording
from exo_opt.actuators.simulation import CHANNELS, NoiseSettings, SEAJointModel, Simulator
from exo_opt.model.system import System
from exo_opt.config import check_keys, parse_quantity, parse_unit

KEYS = {"kind", "model", "actuator", "default_excitation", "recording", "noise", "excitations"}


@dataclass
class SEATestbed:
    """A simulated SEA bench: model, simulator, named excitations, recording columns."""

    path: Path
    system: System
    model: SEAJointModel
    simulator: Simulator
    excitations: dict
    default_excitation: str
    columns: list[str]

    def excitation(self, name: str | None = None):
        name = name or self.default_excitation
        if name not in self.excitations:
            raise UnknownName("excitation", name, sorted(self.excitations), where=str(self.path))
        return self.excitations[name]

    def simulate(self, excitation: str | None = None, duration: float | None = None,
                 effects: list[fx.Effect] | None = None, seed: int = 0, noise: bool = True,
                 phi: Recording | None = None) -> Recording:
        """A recording with the named excitation (or the motor angle of ``phi``), effects
        switched on, seeded noise (``noise=False``: exact channels, no quantization)."""
        sim = self.simulator if noise else Simulator(self.model, self.simulator.sample_rate, NoiseSettings.none())
        if phi is not None:
            phi.check(["phi"], time="t", min_samples=2)
            t = phi.columns["t"]
            exc = Sampled(t - t[0], phi.columns["phi"])
            duration = duration or exc.duration + 1.0 / sim.sample_rate
        else:
            exc = self.excitation(excitation)
        return sim.simulate(exc, duration, effects, seed)

    def run(self, options) -> "NominalCheck":
        """The nominal recording of the default excitation (seed ``options.seed``) checked
        against the spec's nominal relations: q = g φ with g = α k_s/(k_s + k_t) and τ = k_t q
        (slopes fitted by least squares through the origin; residual RMS against the model's
        nominal map, which is the sensor noise). Makes the bench regressible."""
        import numpy as np

        rec = self.simulate(seed=int(options.seed))
        phi, q, tau = (np.asarray(rec.columns[c]) for c in ("phi", "q", "tau"))
        q_nom, tau_nom = self.model.nominal(phi)
        gain = float(phi @ q / (phi @ phi))
        kt = float(q @ tau / (q @ q))
        chans = {c: {"rms": float(np.sqrt(np.mean(np.asarray(rec.columns[c]) ** 2))),
                     "min": float(np.min(rec.columns[c])), "max": float(np.max(rec.columns[c]))}
                 for c in ("phi", "q", "tau")}
        rel = {"gain_q_over_phi": gain, "gain_nominal": float(self.model.gain),
               "load_stiffness_fit": kt, "load_stiffness_nominal": float(self.model.load_stiffness),
               "rms_q_minus_nominal": float(np.sqrt(np.mean((q - q_nom) ** 2))),
               "rms_tau_minus_nominal": float(np.sqrt(np.mean((tau - tau_nom) ** 2)))}
        return NominalCheck(self.default_excitation, int(q.size), float(rec.columns["t"][-1]), chans, rel)

    def __str__(self) -> str:
        m = self.model
        ex = ", ".join(f"{k} ({v.duration:g} s)" for k, v in self.excitations.items())
        return (f"SEA testbed {self.system.name} ({self.path}): actuator α = {m.actuator.alpha:g}, "
                f"k_s = {m.actuator.rotational_stiffness:g} N m/rad, load k_t = {m.load_stiffness:g} N m/rad, "
                f"q/φ = {m.gain:.4f}; {self.simulator.sample_rate:g} Hz; excitations: {ex}")


@dataclass
class NominalCheck:
    """The nominal bench recording summarized: channel statistics [rad, N m] and the fitted
    nominal relations next to the model's values."""

    excitation: str
    samples: int
    duration: float
    channels: dict
    relations: dict

    def to_json(self) -> dict:
        return {"status": "simulated", "excitation": self.excitation, "samples": self.samples,
                "duration_s": self.duration, "recording": self.channels, "relations": self.relations}


def load(path: Path, table: dict) -> SEATestbed:
    where = str(path)
    check_keys(table, KEYS, where)
    if "model" not in table:
        raise ProblemError(f"{where}: missing 'model' (the model file)")
    system = System.from_urdf(resolve_relative(path, table["model"]))
    model = SEAJointModel.from_system(system, table.get("actuator"))
    rec = table.get("recording", {})
    check_keys(rec, {"sample_rate", "columns"}, f"{where} [recording]")
    columns = list(rec.get("columns", list(CHANNELS)))
    if sorted(columns) != sorted(CHANNELS):
        raise ProblemError(f"{where} [recording]: columns must be {', '.join(CHANNELS)} in any order, got {columns}")
    fs = float(rec.get("sample_rate", 500.0))
    if fs <= 0:
        raise ProblemError(f"{where} [recording]: sample_rate must be > 0 Hz")
    nz = table.get("noise", {})
    check_keys(nz, {"q", "tau", "motor_encoder_bits"}, f"{where} [noise]")
    d = NoiseSettings()
    bits = nz.get("motor_encoder_bits", d.motor_encoder_bits)
    noise = NoiseSettings(float(nz.get("q", d.q)), float(nz.get("tau", d.tau)), int(bits) if bits else None)
    exc_tab = table.get("excitations", {})
    if not exc_tab:
        raise ProblemError(f"{where}: no [[excitations.NAME]] defined")
    excitations = {name: from_table(segs, f"{where} excitations.{name}") for name, segs in exc_tab.items()}
    default = table.get("default_excitation", next(iter(excitations)))
    if default not in excitations:
        raise UnknownName("excitation", default, sorted(excitations), where=f"{where} default_excitation")
    return SEATestbed(path, system, model, Simulator(model, fs, noise), excitations, default, columns)


def _si_unit(unit: str) -> str | None:
    """An effect parameter's unit as :func:`~exo_opt.config.parse_quantity` expects it (None
    for dimensionless or free-form units)."""
    try:
        parse_unit(unit)
    except ValueError:
        return None
    return unit if unit.strip() not in ("", "1", "-") else None


def parse_effects(specs: list[str]) -> list[fx.Effect]:
    """Effects from ``NAME=VALUE`` (primary parameter / magnitude, SI) or ``NAME.PARAM=VALUE``
    strings; several strings for one effect combine."""
    values: dict[str, dict[str, float]] = {}
    magnitude: dict[str, float] = {}
    for s in specs:
        if "=" not in s:
            raise ProblemError(f"effect '{s}' is not NAME=VALUE or NAME.PARAM=VALUE")
        key, val = s.split("=", 1)
        name, _, par = key.strip().partition(".")
        cls = fx.effect_class(name)
        if par and par not in [p.name for p in cls.parameters]:
            raise UnknownName(f"{name} parameter", par, [p.name for p in cls.parameters])
        param = next(p for p in cls.parameters if p.name == par) if par else cls.parameters[0]
        v = parse_quantity(val, _si_unit(param.unit), f"effect {key.strip()}")
        if par:
            values.setdefault(name, {})[par] = v
        else:
            magnitude[name] = v
    out = []
    for name in dict.fromkeys(list(magnitude) + list(values)):
        cls = fx.effect_class(name)
        try:
            e = cls.from_magnitude(magnitude[name]) if name in magnitude else cls()
            if name in values:
                e = cls(**{**e.values, **values[name]})
        except ValueError as exc:
            raise ProblemError(f"effect {name}: {exc}") from None
        out.append(e)
    return out


def effects_summary(effs: list[fx.Effect]) -> str:
    """``backlash (c_r = 3 deg, c_l = -3 deg), ...`` — the effects switched on, with units."""
    from exo_opt.config import format_quantity

    if not effs:
        return "none (nominal)"
    return ", ".join(f"{e.name} (" + ", ".join(f"{p.name} = {format_quantity(e.values[p.name], p.unit)}"
                                              for p in e.parameters) + ")" for e in effs)


__all__ = ["SEATestbed", "load", "parse_effects", "effects_summary"]
