"""Named effects: switchable model parts that the nominal model leaves out.

One module per effect, each defining one :class:`Effect` subclass with a small contract
(mirroring pink's tasks/limits):

- ``name``: the word from the bench vocabulary (``backlash``, ``coulomb_friction``, ...);
- ``stage``: where in an actuator → joint → sensor chain it acts (:data:`STAGES`);
- ``parameters``: :class:`EffectParameter` s with units, bounds, prior σ, the "off" value
  and typical small / large magnitudes (for generating hidden-effect data);
- ``signature`` (what it leaves in residuals) and ``confounders`` (effects it can be
  mistaken for), for diagnosis;
- an exact numeric part (simulation) and a smooth CasADi part (fitting) through the
  stage's hook methods (see :class:`Effect`).

Models consume effects by stage, never by name, so any model with an actuator chain can
switch any effect on; the nominal model is the one with every effect off.
:func:`create` builds an effect from its name and values, :func:`available` lists them,
:func:`sample` draws random magnitudes with a seeded generator.
"""

from __future__ import annotations

import functools
import importlib
import pkgutil
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from exo_opt.errors import InvalidValue, UnknownName

STAGES = ("timing", "transmission", "spring", "friction", "measurement", "kinematics", "joint_torque")
"""timing: delays the outputs relative to the input; transmission: maps the motor angle
sequence (memory allowed); spring: changes the spring law τ_s(δ); friction: a stick/slip
band at the driven joint; measurement: changes a recorded channel; kinematics: moves a
model frame (a joint centre) with the configuration; joint_torque: adds a torque to one
joint's rigid-body torque (friction, offsets, reflected rotor inertia; one instance per joint)."""


@dataclass(frozen=True)
class EffectParameter:
    """One parameter of an effect [SI unit ``unit``].

    off: value that switches the effect off; lower/upper: physical bounds; prior_std:
    prior standard deviation around ``off`` for fitting; small/large: typical magnitudes
    (signed like the parameter) used when generating test data.
    """

    name: str
    unit: str
    off: float
    lower: float
    upper: float
    prior_std: float
    small: float
    large: float
    description: str = ""


class Effect:
    """Base class. Subclasses set the class attributes and implement their stage's hooks:

    - timing: ``delay() -> float`` [s] (outputs lag the input by it);
    - transmission: ``exact(x)`` / ``smooth(x, values, eps)`` on a motor-angle sequence;
    - spring: ``torque(delta, tau, values)`` maps the linear spring torque τ at deflection
      δ to the effect's (pure arithmetic: numpy and CasADi alike);
    - friction: ``band(values) -> float`` [N·m], the static friction torque;
    - measurement: ``channel`` and ``measure(y, values)`` on that channel;
    - kinematics: ``displacement(cos_elevation, values)`` -> [δx, δy, δz] [m], how far a
      joint centre moves with the elevation of the segment it carries;
    - joint_torque: ``joint_torque(qd, qdd, values, smooth)`` -> the torque [N·m] the effect
      adds to one joint's rigid-body torque at joint velocity q̇ [rad/s] and acceleration
      q̈ [rad/s²] (``smooth``: the CasADi-differentiable form); ``word`` is the name the
      result reports (the vocabulary word, with the joint beside it).

    ``values`` default to the current values (``self.values``); the smooth hooks accept
    CasADi symbols in their place so the parameters can be fitted.
    """

    name: ClassVar[str] = ""
    stage: ClassVar[str] = ""
    parameters: ClassVar[tuple[EffectParameter, ...]] = ()
    signature: ClassVar[str] = ""
    confounders: ClassVar[tuple[str, ...]] = ()

    def __init__(self, **values: float):
        names = [p.name for p in self.parameters]
        self.values = {p.name: float(p.off) for p in self.parameters}
        for k, v in values.items():
            if k not in names:
                raise UnknownName(f"{self.name} parameter", k, names)
            self.values[k] = float(v)
        self.check()

    # ----------------------------------------------------------------- contract
    def check(self) -> None:
        """Raise ValueError if a value is outside its bounds."""
        for p in self.parameters:
            v = self.values[p.name]
            if not (p.lower <= v <= p.upper):
                from exo_opt.config import format_quantity, format_range

                hint = {"rad": " (give a unit, e.g. 3deg; plain numbers are SI)",
                        "s": " (give a unit, e.g. 5ms; plain numbers are SI)"}.get(p.unit, "")
                raise InvalidValue(f"{self.name}.{p.name} = {format_quantity(v, p.unit)} outside "
                                   f"{format_range(p.lower, p.upper, p.unit)}{hint}")

    @property
    def parameter_names(self) -> list[str]:
        return [p.name for p in self.parameters]

    def vector(self) -> np.ndarray:
        return np.array([self.values[n] for n in self.parameter_names])

    @property
    def is_off(self) -> bool:
        return all(self.values[p.name] == p.off for p in self.parameters)

    @classmethod
    def from_magnitude(cls, magnitude: float) -> "Effect":
        """The effect with its primary (first) parameter set to ``magnitude`` (SI)."""
        return cls(**{cls.parameters[0].name: magnitude})

    @classmethod
    def sample(cls, rng: np.random.Generator, size: str = "large") -> "Effect":
        """Random magnitude: uniform between 0.5× and 1.5× the typical ``size`` value."""
        vals = {}
        for p in cls.parameters:
            typical = p.small if size == "small" else p.large
            vals[p.name] = float(np.clip(typical * rng.uniform(0.5, 1.5), p.lower, p.upper))
        return cls(**vals)

    def describe(self) -> dict:
        return {"name": self.name, "stage": self.stage, "values": dict(self.values),
                "parameters": [p.__dict__ for p in self.parameters],
                "signature": self.signature, "confounders": list(self.confounders)}

    def __repr__(self) -> str:
        vals = ", ".join(f"{k}={v:.6g}" for k, v in self.values.items())
        return f"{type(self).__name__}({vals})"


def available() -> list[str]:
    """Names of all effects (modules of this package)."""
    return sorted(_registry())


@functools.lru_cache(maxsize=1)
def _registry() -> dict[str, type[Effect]]:
    """{name: class} of the effect modules (scanned once; the package does not change at run time)."""
    out = {}
    for info in pkgutil.iter_modules(__path__):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{__name__}.{info.name}")
        for obj in vars(mod).values():
            if isinstance(obj, type) and issubclass(obj, Effect) and obj is not Effect and obj.name:
                out[obj.name] = obj
    return out


def effect_class(name: str) -> type[Effect]:
    reg = _registry()
    if name not in reg:
        raise UnknownName("effect", name, sorted(reg))
    return reg[name]


def create(name: str, **values: float) -> Effect:
    """Build the effect ``name`` with the given parameter values (others off)."""
    return effect_class(name)(**values)


def sample(names: list[str], rng: np.random.Generator, size: str = "large") -> list[Effect]:
    """Random-magnitude effects for hidden-effect test recordings (seeded ``rng``)."""
    return [effect_class(n).sample(rng, size) for n in names]


def by_stage(effects: list[Effect], stage: str) -> list[Effect]:
    """The effects of one stage, in the given order (off effects dropped)."""
    if stage not in STAGES:
        raise UnknownName("effect stage", stage, STAGES)
    return [e for e in effects if e.stage == stage and not e.is_off]


__all__ = ["Effect", "EffectParameter", "STAGES", "available", "create", "effect_class", "sample", "by_stage"]
