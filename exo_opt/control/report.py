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


#: unit tokens in report keys (``peak_torque_Nm``, ``bandwidth_hz_min``, ``rise_time_s``)
UNIT_TOKENS = {"Nm": "N·m", "N": "N", "W": "W", "hz": "Hz", "s": "s", "rad": "rad", "deg": "deg", "m": "m",
               "mm": "mm", "percent": "%", "fraction": "share (0-1)"}


def units_of(report: dict, explicit: dict | None = None) -> dict:
    """Units map {key: unit} of a report: every key (at any depth) with a unit token after its
    first word (:data:`UNIT_TOKENS`), then ``explicit`` entries for keys that carry none."""
    out: dict[str, str] = {}

    def walk(d):
        if isinstance(d, dict):
            for k, v in d.items():
                words = str(k).split("_")
                for w in reversed(words[1:]):
                    if w in UNIT_TOKENS:
                        out.setdefault(str(k), UNIT_TOKENS[w])
                        break
                walk(v)
        elif isinstance(d, (list, tuple)):
            for v in d:
                walk(v)

    walk(report)
    out.update(explicit or {})
    return dict(sorted(out.items()))


class ClosedLoopResult:
    """A closed-loop study: ``report`` (JSON-able dict), ``series`` (name -> columns for the
    CSV), ``figures`` (callables writing PNGs into a folder), ``lines`` for the terminal;
    ``units``: units of report keys that carry no unit token (:func:`units_of` adds the rest)."""

    status = "ok"

    def __init__(self, report: dict, series: dict, figures: list, lines: list[str], units: dict | None = None):
        self.report, self.series, self.figures, self.lines = report, series, figures, lines
        self.units = dict(units or {})
        self.files: list[str] = []

    def to_json(self) -> dict:
        return {"status": self.status, **self.report, "units": units_of(self.report, self.units), "files": self.files}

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
