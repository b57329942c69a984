"""Files shipped with the package: models (``urdf/``; ``dynamics_models/`` for models whose extra
loops are spring couplings and do not close kinematically), problem files (``problems/``) and
small recordings made by the project's own simulators (``recordings/``), used by the demo,
the README tour, the bench and the regression goldens. In a source checkout the folders
``urdf/`` and ``problems/`` at the repository root are these same files.
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent


def bundled(name: str) -> Path:
    """Path of a shipped file, e.g. ``bundled("problems/finger_calibration.toml")``."""
    return ROOT / name


def development_recording(name: str) -> Path | None:
    """A development recording of the benches (``cable_arm/arm_dev.csv``, ``sea_testbed/…``),
    looked for in the folder named by ``$EXO_OPT_DEV_DATA``, else in a ``shared/data`` folder
    beside a source checkout; None when there is none (the caller says what it needs)."""
    import os

    roots = [Path(os.environ["EXO_OPT_DEV_DATA"])] if os.environ.get("EXO_OPT_DEV_DATA") else []
    roots += [p / "shared" / "data" for p in ROOT.parents[:4]]
    for r in roots:
        if (r / name).is_file():
            return r / name
    return None
