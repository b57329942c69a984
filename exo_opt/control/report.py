"""Closed-loop study results (``exo-opt closed-loop``): ``DIR/result.json`` (``status``, the
study's figures of merit in SI units, a ``units`` map, the files written), CSV of the time
series and figures."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from exo_opt.io import atomic_path, savefig_atomic, write_json
from exo_opt.model.plots import plt


def plot_panels(path: str | Path, t: np.ndarray, panels: list[tuple[str, list[tuple[str, np.ndarray]], str]],
                title: str) -> Path:
    """Stacked time-series panels against t [s]: (panel title, [(label, series)], y unit);
    each y axis is labelled "<panel title> [<unit>]"."""
    fig, axs = plt.subplots(len(panels), 1, figsize=(8, 2.3 * len(panels)), sharex=True, squeeze=False)
    for ax, (ptitle, series, unit) in zip(axs[:, 0], panels):
        for label, y in series:
            ax.plot(t, y, lw=1.0, label=label)
        ax.set_ylabel(f"{ptitle} [{unit}]", fontsize=8)
        ax.set_title(ptitle, fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axs[-1, 0].set_xlabel("t [s]")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    savefig_atomic(fig, path, dpi=110)
    plt.close(fig)
    return Path(path)


def write_series(path: str | Path, columns: dict[str, np.ndarray]) -> Path:
    """CSV of equally long series (header = names with units)."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], float).reshape(len(columns[names[0]]), -1) for n in names])
    header = []
    for n in names:
        c = np.asarray(columns[n]).reshape(len(columns[names[0]]), -1).shape[1]
        header += [n] if c == 1 else [f"{n}[{i}]" for i in range(c)]
    with atomic_path(path) as tmp:
        np.savetxt(tmp, data, delimiter=",", header=",".join(header), comments="", fmt="%.10g")
    return Path(path)


# unit suffixes of report keys (names say units): checked in this order
_SUFFIX_UNITS = (("_percent", "%"), ("_fraction", "share (0-1)"), ("_rad_s", "rad/s"), ("_Nm", "N·m"),
                 ("_rad", "rad"), ("_deg", "deg"), ("_hz", "Hz"), ("_Hz", "Hz"), ("_mm", "mm"), ("_s", "s"),
                 ("_W", "W"), ("_N", "N"), ("_m", "m"))


def units_by_name(obj, prefix: str = "") -> dict[str, str]:
    """``{"<path>": SI unit}`` for every key of a nested report whose name ends in a unit
    suffix (``rms_Nm`` → N·m, ``bandwidth_hz`` → Hz, ``time_s`` → s, ``*_percent`` → %, ...);
    the unit holds for the value and everything inside it."""
    out = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            path = f"{prefix}{k}"
            unit = next((u for sfx, u in _SUFFIX_UNITS if str(k).endswith(sfx)), None)
            if unit is not None:
                out[path] = unit
            else:
                out.update(units_by_name(v, path + "."))
    return out


class ClosedLoopResult:
    """A closed-loop study: ``report`` (JSON-able dict), ``series`` (name -> columns for the
    CSV), ``figures`` (callables writing PNGs into a folder), ``lines`` for the terminal;
    ``units``: SI units of report entries whose key names no unit (merged with those that do,
    :func:`units_by_name`, into the ``units`` map of the JSON)."""

    status = "ok"

    def __init__(self, report: dict, series: dict, figures: list, lines: list[str], units: dict | None = None):
        self.report, self.series, self.figures, self.lines = report, series, figures, lines
        self.units = dict(units or {})
        self.files: list[str] = []

    def to_json(self) -> dict:
        return {"status": self.status, **self.report, "files": self.files,
                "units": {**units_by_name(self.report), **self.units}}

    def write(self, out_dir: str | Path) -> None:
        """Time series (CSV) and figures first, then ``result.json`` (atomic, last)."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        files = [write_series(out / f"{name}.csv", cols) for name, cols in self.series.items()]
        for fig in self.figures:
            files.append(fig(out))
        self.files = [str(f) for f in files] + [str(out / "result.json")]
        write_json(out / "result.json", self.to_json())

    def summary(self) -> str:
        return "\n".join(self.lines)


def fmt(v, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}g}"


def write_and_print(result, out_dir: str | Path) -> None:
    """Write a Result (``write(out_dir)``) and print its summary and files (CLI commands)."""
    result.write(Path(out_dir))
    print(result.summary())
    for f in result.files:
        print(f"  wrote {f}")
