"""Configuration read from people: one TOML reader and one reader for quantities.

Every problem file goes through :func:`read_toml`; every number a person types, in a problem
file or on the command line, goes through :func:`parse_quantity` (or the table helpers
:func:`number` / :func:`numbers` built on it), so ``"20deg"``, ``"5ms"``, ``"3mm"``,
``"2.5Hz"`` or ``"0.3N*m/rad"`` are accepted wherever a quantity is read, converted to SI,
and a unit that does not fit is refused with the unit that was expected.

Units are products and quotients of prefixed base units (``N*m/rad``, ``N·mm/deg``,
``kg*m^2``, ``mN·m``). Each base unit has an SI factor and a dimension over
(m, kg, s, A, rad); a value carries the dimension of its unit and is compared with the
expected one. Angles are a dimension of their own, so ``20deg`` is refused where a length
is expected. Plain numbers are taken as already in SI.

Problem-file checks (:func:`check_problem_table`, run on every file before its kind builds):

:func:`check_problem_table` runs on the parsed TOML of every problem file before its kind
builds anything (:func:`exo_opt.problems.load_problem`). It walks the whole table and checks
each key it knows — the same key means the same thing in every kind — so a wrong type or
range is a one-line :class:`~exo_opt.errors.ProblemError` naming the file, the table path
of the key, the value and what was expected, instead of a ``TypeError`` deep inside:

* NaN is refused everywhere; ±inf only in bounds (``lower``, ``upper``, ``std``,
  ``bounds``, ``k_bounds``, ``max_*``).
* integers (``count``, ``runs``, ``max_iter``, ``starts``, ``decimate`` ...) must be TOML
  integers (not ``50.7``, not ``"fifty"``), in range;
* numbers (``sigma`` [channel unit], ``tol`` [-], ``duration`` [s], ``rate`` [Hz],
  ``torque_max`` [N·m] ...) must be numbers or arrays of numbers (or tables of them), with
  the sign the quantity needs (a negative ``torque_max`` is refused; ``rated_torque`` is signed);
* names (``urdf``, ``csv``, ``kind`` ...) must be strings; ``columns``/``outputs`` lists of
  strings (``columns = "exo_pip_base"`` is refused rather than read letter by letter);
* ``ipopt`` option tables are checked against IPOPT itself (a trivial NLP is set up with
  them): an unknown option or invalid value names the option.
"""

from __future__ import annotations

import math
import os
import re
import sys
from pathlib import Path
from typing import Any

from exo_opt.errors import InputFileError, ProblemError, UnknownName

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

# dimension exponents over (m, kg, s, A, rad)
_BASE: dict[str, tuple[float, tuple[int, ...]]] = {
    "m": (1.0, (1, 0, 0, 0, 0)),
    "g": (1e-3, (0, 1, 0, 0, 0)),
    "s": (1.0, (0, 0, 1, 0, 0)),
    "min": (60.0, (0, 0, 1, 0, 0)),
    "h": (3600.0, (0, 0, 1, 0, 0)),
    "A": (1.0, (0, 0, 0, 1, 0)),
    "rad": (1.0, (0, 0, 0, 0, 1)),
    "deg": (math.pi / 180.0, (0, 0, 0, 0, 1)),
    "°": (math.pi / 180.0, (0, 0, 0, 0, 1)),
    "rev": (2.0 * math.pi, (0, 0, 0, 0, 1)),
    "N": (1.0, (1, 1, -2, 0, 0)),
    "Nm": (1.0, (2, 1, -2, 0, 0)),
    "J": (1.0, (2, 1, -2, 0, 0)),
    "W": (1.0, (2, 1, -3, 0, 0)),
    "V": (1.0, (2, 1, -3, -1, 0)),
    "Hz": (1.0, (0, 0, -1, 0, 0)),
    "Pa": (1.0, (-1, 1, -2, 0, 0)),
}
_PREFIX = {"G": 1e9, "M": 1e6, "k": 1e3, "c": 1e-2, "m": 1e-3, "u": 1e-6, "µ": 1e-6, "μ": 1e-6, "n": 1e-9}
_NUMBER = re.compile(r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*(.*?)\s*$")
_SUPERSCRIPT = str.maketrans({"²": "2", "³": "3", "⁻": "-", "¹": "1"})


def _base_unit(token: str) -> tuple[float, tuple[int, ...]]:
    """Factor and dimension of one factor of a unit: prefix + base + optional exponent."""
    tok = token.translate(_SUPERSCRIPT).replace("^", "")
    m = re.fullmatch(r"([A-Za-zµμ°]+)(-?\d+)?", tok)
    if not m:
        raise ValueError(token)
    name, exp = m.group(1), int(m.group(2) or 1)
    if name in _BASE:
        f, d = _BASE[name]
    elif len(name) > 1 and name[0] in _PREFIX and name[1:] in _BASE:
        f, d = _BASE[name[1:]]
        f = _PREFIX[name[0]] * f
    else:
        raise ValueError(token)
    return f ** exp, tuple(x * exp for x in d)


def parse_unit(text: str) -> tuple[float, tuple[int, ...]]:
    """SI factor and dimension of a unit expression such as ``N*mm/deg`` or ``kg·m²``.

    Raises ValueError when a factor is not a known unit.
    """
    text = re.sub(r"N\*m(?![A-Za-z])", "Nm", text.strip().replace("·", "*").replace(" ", "*"))
    if not text or text == "1":
        return 1.0, (0, 0, 0, 0, 0)
    factor, dim = 1.0, [0, 0, 0, 0, 0]
    parts = re.split(r"([*/])", text)
    sign = 1
    for part in parts:
        if part == "*":
            sign = sign if sign else 1
            continue
        if part == "/":
            sign = -1
            continue
        if not part:
            continue
        f, d = _base_unit(part)
        factor *= f ** sign
        dim = [a + sign * b for a, b in zip(dim, d)]
    return factor, tuple(dim)


def parse_quantity(value, unit: str | None = None, what: str = "value") -> float:
    """A finite number in SI from a number or a string with a unit.

    ``value``: an int/float (taken as SI) or a string ``"<number>[unit]"`` (``"20deg"``,
    ``"5 ms"``, ``"3mm"``, ``"0.3N*m/rad"``). ``unit``: the SI unit expected (``"rad"``,
    ``"s"``, ``"m"``, ``"N*m/rad"``, …; None accepts any unit and converts it to SI).
    Raises :class:`ProblemError` naming ``what``, the text, and the unit expected.
    """
    hint = f" [{unit}], e.g. " + _example(unit) if unit else " (SI units, or e.g. 20deg, 5ms, 3mm)"
    if isinstance(value, bool):
        raise ProblemError(f"{what}: {value!r} is not a number{hint}")
    if isinstance(value, (int, float)):
        x = float(value)
    elif isinstance(value, str):
        m = _NUMBER.match(value)
        if value.strip().lstrip("+-").lower() in ("nan", "inf", "infinity"):
            raise ProblemError(f"{what}: {value!r} is not a finite number")
        if not m:
            raise ProblemError(f"{what}: '{value}' is not a number{hint}")
        x = float(m.group(1))
        if m.group(2):
            try:
                f, d = parse_unit(m.group(2))
            except ValueError:
                raise ProblemError(f"{what}: '{value}' has an unknown unit '{m.group(2)}'{hint}") from None
            if unit is not None and d != parse_unit(unit)[1]:
                raise ProblemError(f"{what}: '{value}' is not in a unit of {unit}{hint}")
            x *= f
    else:
        raise ProblemError(f"{what}: {value!r} is not a number{hint}")
    if not math.isfinite(x):
        raise ProblemError(f"{what}: {value!r} is not a finite number")
    return x


def _example(unit: str) -> str:
    return {"rad": "20deg", "m": "3mm", "s": "5ms", "Hz": "2.5Hz", "rad/s": "30deg/s",
            "N*m": "35N*m", "N": "12N"}.get(unit, f"1{unit}")


# units a person reads: SI unit -> (factor, unit on screen); angles in degrees, lengths in mm
SCREEN_UNITS: dict[str, tuple[float, str]] = {
    "rad": (180.0 / math.pi, "deg"), "m": (1e3, "mm"), "rad/s": (180.0 / math.pi, "deg/s"),
    "m/s": (1e3, "mm/s"), "N m": (1.0, "N·m"), "N*m": (1.0, "N·m"), "Nm": (1.0, "N·m"),
    "N m/rad": (1.0, "N·m/rad"), "N*m/rad": (1.0, "N·m/rad"), "1": (1.0, ""),
}


def unit_label(unit: str | None) -> str:
    """An SI unit as written in result files' ``units`` maps: ``N m`` / ``N*m`` / ``Nm`` →
    ``N·m``, ``*`` → ``·``; "" (not declared) stays ""; dimensionless is ``1``."""
    u = (unit or "").strip()
    if not u:
        return ""
    return u.replace("N m", "N·m").replace("N*m", "N·m").replace("Nm", "N·m").replace("*", "·")


def screen_unit(unit: str | None) -> tuple[float, str]:
    """(factor, unit) that turn an SI value in ``unit`` into what a person reads:
    ``value_shown = factor · value_SI`` (rad → deg, m → mm, rad/s → deg/s, N m → N·m, ...);
    any other unit is shown in SI (factor 1), written as in :func:`unit_label`."""
    unit = (unit or "").strip()
    return SCREEN_UNITS.get(unit, (1.0, unit_label(unit)))


def format_quantity(value, unit: str | None, digits: int = 4, signed: bool = False,
                    decimals: int | None = None) -> str:
    """An SI value (a number or a sequence of numbers) in ``unit`` as text for people, in
    screen units (:func:`screen_unit`): ``format_quantity(0.0481, "rad") == "2.756 deg"``,
    ``format_quantity(0.008, "m") == "8 mm"``; ``digits`` significant digits; None or NaN
    is ``-``; a sequence is ``[a, b] unit``; ``decimals`` (instead of ``digits``): a fixed
    number of decimals in screen units (``format_quantity(0.5, "rad", decimals=1) == "28.6 deg"``)."""
    f, u = screen_unit(unit)
    sign = "+" if signed else ""

    def one(x) -> str:
        try:
            x = float(x)
        except (TypeError, ValueError):
            return "-"
        if not math.isfinite(x):
            return "-" if math.isnan(x) else f"{'-' if x < 0 else sign}inf"
        v = x * f
        text = f"{v:{sign}.{decimals}f}" if decimals is not None else f"{v:{sign}.{digits}g}"
        return text.replace("-", "", 1) if float(text) == 0 else text  # never "-0 deg"

    if isinstance(value, (list, tuple)) or (hasattr(value, "ndim") and getattr(value, "ndim", 0) > 0):
        text = "[" + ", ".join(one(x) for x in list(value)) + "]"
    else:
        text = one(value)
    return f"{text} {u}".rstrip() if text != "-" else text


def format_range(lower: float, upper: float, unit: str | None, digits: int = 4) -> str:
    """``[lower unit, upper unit]`` in screen units, e.g. ``[-20.1 deg, 91.7 deg]``."""
    return f"[{format_quantity(lower, unit, digits)}, {format_quantity(upper, unit, digits)}]"


def number(table: dict, key: str, where: str, default=None, *, unit: str | None = None,
           positive: bool = False, nonnegative: bool = False) -> float:
    """``table[key]`` as a finite SI number (see :func:`parse_quantity`); ``default`` when
    absent (absent without a default is an error); optional sign checks."""
    v = table.get(key, default)
    if v is None:
        raise ProblemError(f"{where}: '{key}' is required")
    x = parse_quantity(v, unit, f"{where}: {key}")
    if positive and not x > 0:
        raise ProblemError(f"{where}: '{key}' must be > 0, got {v!r}")
    if nonnegative and x < 0:
        raise ProblemError(f"{where}: '{key}' must be >= 0, got {v!r}")
    return x


def numbers(table: dict, key: str, where: str, n: int | None = None, default=None, *,
            unit: str | None = None) -> list[float]:
    """``table[key]`` as a list of SI numbers; a scalar is repeated ``n`` times; ``n`` checks
    the length."""
    v = table.get(key, default)
    if v is None:
        raise ProblemError(f"{where}: '{key}' is required")
    vals = v if isinstance(v, list) else [v] * (n or 1)
    out = [parse_quantity(x, unit, f"{where}: {key}") for x in vals]
    if n is not None and len(out) != n:
        raise ProblemError(f"{where}: '{key}' needs {n} values, got {len(out)}")
    return out


def check_keys(table: dict, allowed: set[str] | list[str], where: str) -> None:
    """Raise for keys not in ``allowed`` (typos in problem files are errors, not silence)."""
    if not isinstance(table, dict):
        raise ProblemError(f"{where}: expected a table, got {type(table).__name__}")
    extra = sorted(set(table) - set(allowed))
    if extra:
        raise UnknownName("key", extra[0], sorted(allowed), where=where)


def read_toml(path: str | Path) -> dict:
    """Parse a TOML file; a missing, unreadable or malformed file is an :class:`InputFileError`."""
    path = Path(path)
    if path.is_dir():
        raise InputFileError(str(path), "is a directory, expected a TOML file")
    if not path.is_file():
        raise InputFileError(str(path), "file not found")
    try:
        return tomllib.loads(path.read_bytes().decode("utf-8-sig"))
    except UnicodeDecodeError as exc:
        raise InputFileError(str(path), f"not a UTF-8 text file (byte {exc.start}); expected TOML") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(str(path), f"malformed TOML: {exc}") from None
    except OSError as exc:
        raise InputFileError(str(path), f"cannot read: {exc.strerror}") from None


def resolve_relative(base_file: str | Path, ref: str | Path) -> Path:
    """A path written in a file, relative to that file's folder (absolute paths unchanged)."""
    ref = Path(ref)
    return ref if ref.is_absolute() else (Path(base_file).resolve().parent / ref).resolve()


# ----------------------------------------------------------------- problem-file checks


_A_NUMBER = "a number"
# key -> (expected kind, lower bound, lower bound inclusive?)
INTEGERS = {
    "count": 1, "runs": 1, "max_iter": 0, "starts": 1, "decimate": 1, "newton_iterations": 1,
    "fit_samples": 2, "substeps": 1, "csv_max_points": 0, "motor_encoder_bits": 1, "print_level": 0,
}
POSITIVE = {  # strictly > 0
    "sigma", "tol", "duration", "rate", "sample_rate", "dt", "stride_time", "torque_max",
    "force_max", "tau_max", "motor_torque_max", "stall_torque", "continuous_torque", "peak_torque",
    "max_speed", "no_load_speed", "reduction", "ratio", "inertia", "rotor_inertia", "body_mass",
    "sizes", "t_step", "motor_pulley_radius", "sea_pulley_radius", "lever_arm", "sigma_min",
    "tolerance", "q_sigma", "tau_sigma", "torque_sigma",
}
NONNEGATIVE = {"spread", "std", "noise", "angle_noise", "joint_angle_noise", "hysteresis", "delay",
               "skip", "smoothing", "l0_std", "phase_shift", "damping", "efficiency"}
NUMBERS = POSITIVE | NONNEGATIVE | {
    "lower", "upper", "nominal", "scale", "center", "amplitude", "frequency", "phase", "mean",
    "stiffness", "gain", "rated_torque", "kp", "kd", "ki", "kff", "pretension", "t_min", "t_max", "angle_min",
    "angle_max", "phi_min", "phi_max", "motor_angle_min", "motor_angle_max", "f0", "f1",
}
INF_OK = {"lower", "upper", "std", "bounds", "k_bounds", "tolerance"}
STRINGS = {"urdf", "csv", "kind", "name", "formulation", "method", "selection", "use", "time",
           "excitation", "default_excitation", "column", "objective", "structure", "description"}
STRING_LISTS = {"columns", "outputs", "joints", "candidates", "fields", "estimate", "design",
                "reaction_joints", "finger"}


def _fail(path, where: str, key: str, value: Any, expected: str):
    shown = repr(value) if not isinstance(value, (dict, list)) or len(repr(value)) <= 60 else type(value).__name__
    loc = f"[{where}] " if where else ""
    raise ProblemError(f"{path}: {loc}{key} = {shown}: expected {expected}")


def _numbers(value: Any):
    """Yield the leaves of a number / array / table of numbers in SI (a quantity string such
    as ``"5ms"`` converted); None for a non-number."""
    if isinstance(value, bool):
        yield None
    elif isinstance(value, (int, float)):
        yield value
    elif isinstance(value, str):
        try:
            yield parse_quantity(value)
        except ProblemError:
            yield None
    elif isinstance(value, list):
        for v in value:
            yield from _numbers(v)
    elif isinstance(value, dict):
        for v in value.values():
            yield from _numbers(v)
    else:
        yield None


def _check_key(path, where: str, key: str, value: Any) -> None:
    if key in INTEGERS:
        if isinstance(value, dict):  # e.g. per-run seeds or nested tables of that name
            return
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(path, where, key, value, f"an integer >= {INTEGERS[key]}")
        if value < INTEGERS[key]:
            _fail(path, where, key, value, f"an integer >= {INTEGERS[key]}")
    elif key in NUMBERS:
        if isinstance(value, str) and key in ("center", "nominal"):  # a word there ("truth", "trusted") is the kind's
            return
        for x in _numbers(value):
            if x is None:
                _fail(path, where, key, value, f"{_A_NUMBER} or an array of numbers (SI units, or e.g. 20deg, 5ms, 3mm)")
            if key in POSITIVE and not x > 0:
                _fail(path, where, key, value, "a number > 0 (SI units, or with a unit, e.g. 5ms)")
            if key in NONNEGATIVE and not x >= 0:
                _fail(path, where, key, value, "a number >= 0 (SI units, or with a unit, e.g. 5ms)")
    elif key in STRINGS:
        if not isinstance(value, str):
            _fail(path, where, key, value, "a string")
        if not value.strip() and key in ("urdf", "csv", "kind"):
            _fail(path, where, key, value, "a non-empty string")
    elif key in STRING_LISTS:
        if isinstance(value, dict) or (key == "design" and where.endswith("experiment")):
            return  # [experiment] design = "trajectory" | "samples" is one word
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            _fail(path, where, key, value, 'a list of strings, e.g. ["a", "b"]')


def _walk(path, where: str, table: dict) -> None:
    for key, value in table.items():
        _check_finite(path, where, key, value)
        _check_key(path, where, key, value)
        sub = f"{where}.{key}" if where else key
        if key == "ipopt" and isinstance(value, dict):
            check_ipopt_options(value, f"{path}: [{sub}]")
        if isinstance(value, dict):
            _walk(path, sub, value)
        elif isinstance(value, list):
            for item in value:
                if isinstance(item, dict):
                    _walk(path, sub, item)


def _leaves(value: Any):
    """Numbers of a value and of its (nested) arrays, not of tables inside them."""
    if isinstance(value, list):
        for v in value:
            yield from _leaves(v)
    elif isinstance(value, float):
        yield value


def _check_finite(path, where: str, key: str, value: Any) -> None:
    for x in _leaves(value):
        if isinstance(x, float) and math.isnan(x):
            _fail(path, where, key, value, "a number, not NaN")
        if isinstance(x, float) and math.isinf(x) and key not in INF_OK and not key.startswith("max"):
            _fail(path, where, key, value, "a finite number")


def check_problem_table(table: dict, path) -> None:
    """Raise :class:`ProblemError` for the first value of a known key with the wrong type,
    sign or a NaN (see module docstring)."""
    _walk(path, "", table)


def check_ipopt_options(options: dict, where: str) -> None:
    """Set up a one-variable NLP with these IPOPT options (keys without the ``ipopt.``
    prefix); raise :class:`ProblemError` naming an unknown option or an invalid value."""
    bad = []
    for key, value in options.items():
        if not _ipopt_accepts({str(key): value}):
            bad.append((key, value))
    if bad:
        key, value = bad[0]
        raise ProblemError(f"{where}: IPOPT option {key} = {value!r} is unknown or has an invalid value "
                           "(see the IPOPT options reference)")


def _ipopt_accepts(options: dict) -> bool:
    import casadi as ca

    x = ca.SX.sym("x")
    opts = {f"ipopt.{k}": v for k, v in options.items()}
    opts.setdefault("ipopt.print_level", 0)
    opts["print_time"] = False
    opts["ipopt.sb"] = "yes"
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:  # IPOPT prints option documentation on errors
            os.dup2(null.fileno(), 1)
            try:
                ca.nlpsol("option_check", "ipopt", {"x": x, "f": x * x}, opts)
            except (RuntimeError, TypeError, NotImplementedError):
                return False
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    return True
