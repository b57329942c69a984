"""The ``exo-opt`` command line.

Sub-commands live in :mod:`exo_opt.cli`, one module per command, each exposing
``register(subparsers)`` that adds its parser and sets ``func(args) -> int``. Typed
:class:`~exo_opt.errors.ExoOptError` s become one line on stderr and a non-zero exit.
"""

from __future__ import annotations

import argparse
import importlib
import math
import pkgutil
import signal
import sys
import warnings

from exo_opt import __version__
from exo_opt.errors import ExoOptError
from exo_opt.output import Terminated, check_output_dir, check_output_file, run_folder, terminate_on_sigterm


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults after each option's help (where there is a default and the help does not
    already name it); the example line kept as written."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default is None or action.default is False or "(default" in text:
            return text
        return super()._get_help_string(action)


EXAMPLES = {
    "bench": "bench --quick --json out/bench.json",
    "calibrate": "calibrate problems/finger_calibration.toml --monte-carlo 100 --seed 0 --out out/finger",
    "check": "check urdf/index_finger_exo.urdf --samples 200",
    "closed-loop": "closed-loop problems/finger_control.toml --out out/control",
    "codegen": "codegen problems/finger_control.toml --out out/c",
    "demo": "demo --out out/demo",
    "design": "design problems/hip_spring_sizing.toml --sweep torque_scale=0.5:1.5:25 --out out/hip_sweep",
    "design-experiment": "design-experiment problems/cable_arm_calibration.toml --out out/arm_design",
    "diagnose": "diagnose problems/sea_testbed_diagnosis.toml --data out/rec.csv --out out/doctor",
    "regress": "regress check problems/*.toml",
    "simulate": "simulate problems/sea_testbed.toml --effect backlash=3deg --out out/rec.csv",
    "sweep": "sweep urdf/index_finger_exo.urdf --n 41 --out out/sweep --html",
    "torque-map": "torque-map problems/finger_torque_map.toml --out out/map",
    "view": "view urdf/index_finger_exo.urdf --config exo_mcp=20deg --html out/finger.html",
}
"""One example per sub-command, shown at the end of its --help."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="exo-opt",
        description="Model-based optimization of rehabilitation exoskeletons.",
    )
    parser.add_argument("--version", action="version", version=f"exo_opt {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    add_parser = sub.add_parser

    def add_with_defaults(name, **kw):
        """Every sub-command's --help shows the defaults and one example."""
        kw.setdefault("formatter_class", _HelpFormatter)
        if name in EXAMPLES:
            kw.setdefault("epilog", f"example: exo-opt {EXAMPLES[name]}")
        return add_parser(name, **kw)

    sub.add_parser = add_with_defaults
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{__name__}.{info.name}")
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    saved_sigterm = terminate_on_sigterm()
    saved_format, warnings.formatwarning = warnings.formatwarning, _one_line_warning
    try:
        return _run(args)
    except ExoOptError as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"exo-opt {args.command}: error: {msg}", file=sys.stderr)
        return exc.exit_code
    except Terminated:
        print(f"exo-opt {args.command}: terminated (SIGTERM); partial outputs removed", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print(f"exo-opt {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of stdout went away (``exo-opt ... | head``): stop quietly
        _silence_stdout()
        return 141
    finally:
        warnings.formatwarning = saved_format
        if saved_sigterm is not None:
            signal.signal(signal.SIGTERM, saved_sigterm)


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's final flush of a closed pipe does
    not print a traceback."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    return f"exo-opt: warning: {str(message).splitlines()[0] if str(message) else category.__name__}\n"


def _run(args) -> int:
    """Check every declared output before any work, then run the command; a command whose
    parser sets ``out_folder`` (the attribute holding its output folder) runs inside
    :func:`exo_opt.output.run_folder` (locked; staged unless ``stage_outputs=False``);
    ``out_files`` (attributes holding output files) are checked, ``stdout_files`` of them may
    be ``-``."""
    for name, value in vars(args).items():  # every numeric option: NaN / inf are never meant
        if isinstance(value, float) and not math.isfinite(value):
            raise ExoOptError(f"--{name.replace('_', '-')}: {value} is not a finite number")
    stdout_ok = set(getattr(args, "stdout_files", ()))
    for attr in getattr(args, "out_files", ()):
        value = getattr(args, attr, None)
        if value is not None:
            check_output_file(value, f"--{attr.replace('_', '-')}", allow_stdout=attr in stdout_ok)
    folder = getattr(args, "out_folder", None)
    if folder is None or getattr(args, folder, None) is None:
        return int(args.func(args) or 0)
    where = f"--{folder.replace('_', '-')}"
    if not getattr(args, "stage_outputs", True):
        check_output_dir(getattr(args, folder), where)
        return int(args.func(args) or 0)
    with run_folder(getattr(args, folder), where):
        return int(args.func(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
