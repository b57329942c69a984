"""Figures of a one-axis sweep: limb outputs and Jacobian entries along the swept coordinate.

:func:`exo_opt.model.plots.sweep_figures` draws ``outputs.png`` and ``jacobian.png`` as
heat maps over two swept coordinates; with one swept coordinate the same two figures are
curves, drawn here. Points that close but leave a joint limit are drawn hollow, points
within every limit filled; angles in degrees, lengths in millimetres.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from exo_opt.config import screen_unit
from exo_opt.io import savefig_atomic
from exo_opt.model.plots import plt
from exo_opt.model.system import System

ZERO = 1e-9
"""|∂θ/∂q| below this everywhere [SI] is drawn as an exact zero (values ~1e-16 are rounding)."""


def _curve(ax, x, y, valid, closed, label=None):
    line, = ax.plot(np.where(closed, x, np.nan), np.where(closed, y, np.nan), "-", lw=0.8, alpha=0.6)
    c = line.get_color()
    ax.plot(x[valid], y[valid], "o", ms=4, color=c, label=label)
    out = closed & ~valid
    if out.any():
        ax.plot(x[out], y[out], "o", ms=4, mfc="none", color=c)


def sweep_line_figures(result, system: System, out_dir: str | Path) -> list[Path]:
    """``outputs.png`` (each limb output θ_k [deg or mm] against the swept coordinate q) and
    ``jacobian.png`` (each entry ∂θ_k/∂q_j of J, in SI units: rad/rad, m/rad, ...) of a
    :class:`~exo_opt.model.workspace.SweepResult` with one axis; returns the files written."""
    axes = result.spec.axes
    if len(axes) != 1:
        return []
    out_dir = Path(out_dir)
    a = axes[0]
    sx, ux = screen_unit(system.coordinate_unit(a.name))
    x = result.grid[:, 0] * sx
    valid, closed = result.valid, result.closed
    files = []
    n_out = len(result.outputs)
    fig, axs = plt.subplots(1, n_out, figsize=(4.0 * n_out, 3.4), squeeze=False)
    for k, name in enumerate(result.outputs):
        s, u = screen_unit(system.coordinate_unit(name))
        ax = axs[0, k]
        y = result.column(name) * s
        _curve(ax, x, y, valid, closed)
        if closed.any() and np.ptp(y[closed]) < ZERO * s:  # constant: no offset axis around rounding noise
            m = float(np.mean(y[closed]))
            ax.set_ylim(m - 1.0, m + 1.0)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.set_xlabel(f"{a.name} [{ux}]")
        ax.set_ylabel(f"{name} [{u}]")
        ax.set_title(f"{name} (hollow: outside a joint limit)", fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{system.name}: limb outputs over {a.name}", fontsize=9)
    fig.tight_layout()
    files.append(out_dir / "outputs.png")
    savefig_atomic(fig, files[-1], dpi=120)
    plt.close(fig)
    no, ni = result.J.shape[1:]
    fig, axs = plt.subplots(no, ni, figsize=(3.8 * ni, 2.8 * no), squeeze=False)
    for i in range(no):
        for j in range(ni):
            unit = f"{system.coordinate_unit(result.outputs[i])}/{system.coordinate_unit(result.inputs[j])}"
            ax = axs[i, j]
            y = result.J[:, i, j]
            zero = not np.any(np.abs(y[closed]) > ZERO)  # rounding noise of an entry that is 0
            _curve(ax, x, np.where(zero, 0.0, y), valid, closed)
            ax.set_title(f"∂{result.outputs[i]}/∂{result.inputs[j]}" + (" ≡ 0" if zero else ""), fontsize=9)
            ax.set_ylabel(f"[{unit}]")
            ax.set_xlabel(f"{a.name} [{ux}]")
            ax.grid(alpha=0.3)
    fig.suptitle(f"{system.name}: Jacobian J = ∂θ/∂q over {a.name} (hollow: outside a joint limit)", fontsize=9)
    fig.tight_layout()
    files.append(out_dir / "jacobian.png")
    savefig_atomic(fig, files[-1], dpi=110)
    plt.close(fig)
    return files
