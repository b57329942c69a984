"""Typed errors of exo_opt.

Every error a user can trigger derives from :class:`ExoOptError` and carries what is
needed to fix the input. The command line turns any of them into a single line on
stderr and a non-zero exit code.
"""

from __future__ import annotations

from typing import Iterable, Sequence


def _list(names: Iterable[str], limit: int = 40) -> str:
    names = list(names)
    shown = ", ".join(names[:limit])
    if len(names) > limit:
        shown += f", ... ({len(names) - limit} more)"
    return shown or "(none)"


class ExoOptError(Exception):
    """Base class of all user-facing errors."""

    exit_code = 2


class InputFileError(ExoOptError):
    """A file is missing, unreadable or malformed."""

    def __init__(self, path: str, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


class ModelError(ExoOptError):
    """A model description is inconsistent."""


class UnknownName(ModelError):
    """A name (link, joint, frame, parameter, column...) does not exist.

    Parameters
    ----------
    kind: what sort of name it is ("link", "joint", ...)
    name: the offending name
    valid: the names that would have been accepted
    where: optional context (file, loop, ...)
    """

    def __init__(self, kind: str, name: str, valid: Sequence[str], where: str = ""):
        self.kind = kind
        self.name = name
        self.valid = list(valid)
        ctx = f"{where}: " if where else ""
        super().__init__(f"{ctx}unknown {kind} '{name}'; valid: {_list(self.valid)}")


class UnsupportedJoint(ModelError):
    def __init__(self, joint: str, jtype: str, supported: Sequence[str]):
        self.joint = joint
        self.jtype = jtype
        super().__init__(
            f"joint '{joint}' has unsupported type '{jtype}'; supported: {_list(supported)}"
        )


class LoopDoesNotClose(ModelError):
    """A loop closure cannot be satisfied at the configuration it was checked at."""

    def __init__(self, loop: str, residual: float, detail: str = ""):
        self.loop = loop
        self.residual = float(residual)
        extra = f" ({detail})" if detail else ""
        super().__init__(
            f"loop '{loop}' does not close: residual {self.residual:.3e}{extra}"
        )


class ClosureError(ExoOptError):
    """The closure solver could not produce a valid configuration."""


class ClosureDidNotConverge(ClosureError):
    def __init__(self, residual: float, iterations: int, independent: dict | None = None):
        self.residual = float(residual)
        self.iterations = int(iterations)
        self.independent = dict(independent or {})
        at = ""
        if self.independent:
            at = " at " + ", ".join(f"{k}={v:.6g}" for k, v in self.independent.items())
        super().__init__(
            f"closure did not converge after {self.iterations} iterations "
            f"(residual {self.residual:.3e}){at}"
        )


class SingularConfiguration(ClosureError):
    """The constraint Jacobian w.r.t. the dependent coordinates is (near) singular."""

    def __init__(self, condition_number: float, rank: int, needed: int, direction: str = ""):
        self.condition_number = float(condition_number)
        self.rank = int(rank)
        self.needed = int(needed)
        self.direction = direction
        extra = f"; singular direction {direction}" if direction else ""
        super().__init__(
            f"near-singular configuration: constraint Jacobian rank {self.rank}/{self.needed}, "
            f"condition number {self.condition_number:.3e}{extra}"
        )


class OutsideJointLimits(ExoOptError):
    """Coordinates outside their joint limits: ``violations`` (name, value, lower, upper) [SI];
    ``shown``: the same as text for people, with units (e.g. ``exo_mcp=20 deg not in
    [-20.1 deg, 91.7 deg]``, see :meth:`exo_opt.model.system.System.outside_limits`), and
    ``hint`` appended once (e.g. that values take a unit)."""

    def __init__(self, violations: Sequence[tuple[str, float, float, float]],
                 shown: Sequence[str] | None = None, hint: str = ""):
        self.violations = list(violations)
        parts = list(shown) if shown else [f"{n}={v:.6g} not in [{lo:.6g}, {hi:.6g}]"
                                           for n, v, lo, hi in self.violations]
        super().__init__("configuration outside joint limits: " + "; ".join(parts) + (f" {hint}" if hint else ""))


class InvalidValue(ExoOptError, ValueError):
    """A value given to the Python API is outside what the model accepts (a ValueError too,
    so numeric code may catch it as one)."""


class ProblemError(ExoOptError):
    """A problem file or problem object is invalid."""


class DataError(ExoOptError):
    """A recording (CSV) is unusable for what was asked."""


class SolverError(ExoOptError):
    """A numerical solver failed in a way the user must act on."""


class CompilationError(ExoOptError):
    """The C compiler failed; the message carries its output."""

    def __init__(self, command: list[str], output: str):
        self.command = command
        self.output = output
        first = next((ln for ln in output.splitlines() if "error" in ln.lower()), output.strip()[:200])
        super().__init__(f"C compilation failed ({' '.join(command[:2])} ...): {first}")


class NoGolden(InputFileError):
    """A problem file has no golden result to check against."""


class NotRegressible(ExoOptError):
    """The problem's kind has no ``run`` / ``to_json`` to compare."""


class DesignInfeasible(ExoOptError):
    """A design problem has no feasible point (the message names the conflicting constraints)."""

    exit_code = 3
