"""Argument helpers shared by the sub-commands."""

from __future__ import annotations

from exo_opt.config import parse_quantity
from exo_opt.errors import ExoOptError, UnknownName


def parse_value(text: str, what: str, unit: str | None = None) -> float:
    """A typed quantity in SI (:func:`exo_opt.config.parse_quantity`): ``0.35``, ``20deg``,
    ``5ms``, ``3mm``; ``unit`` is the SI unit expected (None: any, converted to SI)."""
    return parse_quantity(text, unit, what)


def parse_assignments(items: list[str] | None, what: str) -> dict[str, float]:
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ExoOptError(f"{what}: '{item}' is not NAME=VALUE")
        k, v = item.split("=", 1)
        out[k.strip()] = parse_value(v, f"{what} {k}")
    return out


def independent_configuration(system, solver, values: dict[str, float]):
    """Close the chain at the given independent coordinates (others at reference) and check
    joint limits; raises typed errors naming what is wrong."""
    ind = solver.independent
    for k in values:
        if k not in ind:
            raise UnknownName("independent coordinate", k, ind, where="--config")
    qi = system.q_reference[solver.i_ind].copy()
    for k, v in values.items():
        qi[ind.index(k)] = v
    q_try = system.q_reference.copy()
    q_try[solver.i_ind] = qi
    system.check_limits(q_try, names=ind)
    res = solver.solve(qi)
    bad = system.limit_violations(res.q)
    if bad:
        raise system.outside_limits(bad)
    return res
