"""Heat maps of torque maps (matplotlib, Agg). Angles shown in degrees; points that are not
valid are blank (unreachable / outside limits) and singular ones are marked with ×."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from exo_opt.io import savefig_atomic
from exo_opt.model.plots import plt, structural_zeros

if TYPE_CHECKING:  # annotations only: the result module draws its figures with this one
    from exo_opt.torque_map.result import TorqueMap


def _axis_scale(unit: str) -> tuple[float, str]:
    return (180.0 / math.pi, "deg") if unit == "rad" else (1.0, unit)


def _panels(tmap: TorqueMap, name: str) -> list[tuple[tuple, str]]:
    a = tmap.arrays[name]
    comp = a.data.shape[len(tmap.shape):]
    if not comp:
        return [((), name)]
    idx = np.indices(comp).reshape(len(comp), -1).T
    out = []
    for row in idx:
        labs = [a.labels[d][i] if d < len(a.labels) else str(i) for d, i in enumerate(row)]
        out.append((tuple(row), f"{name}[{', '.join(labs)}]"))
    return out


def heatmaps(tmap: TorqueMap, name: str, path: str | Path, scale: float = 1.0, unit: str | None = None,
             cmap: str = "viridis", log: bool = False, max_panels: int = 12) -> Path:
    """One figure with a panel per component of array ``name`` (1-D grids: line plots), in
    ``unit`` after multiplying by ``scale`` (default: the array's own unit). Entries below
    1e-12 × the array's largest |value| over the valid points are structural zeros, drawn
    as exactly 0 (a panel that is zero everywhere says so in its title)."""
    path = Path(path)
    a = tmap.arrays[name]
    panels = _panels(tmap, name)[:max_panels]
    ncol = min(len(panels), 3 if len(panels) != 4 else 2)
    nrow = math.ceil(len(panels) / ncol)
    fig, axs = plt.subplots(nrow, ncol, figsize=(4.3 * ncol, 3.5 * nrow), squeeze=False)
    valid = tmap.valid
    ax0 = tmap.axes[0]
    s0, u0 = _axis_scale(ax0.unit)
    shown = np.where(valid.reshape(valid.shape + (1,) * (a.data.ndim - valid.ndim)), a.data, np.nan)
    for p, (comp, title) in enumerate(panels):
        ax = axs[p // ncol, p % ncol]
        raw = shown[(Ellipsis,) + comp] if comp else shown
        Z = structural_zeros(raw, shown) * scale
        if np.isfinite(Z).any() and np.all(Z[np.isfinite(Z)] == 0.0):
            title += " ≡ 0 (structural zero)" if np.any(raw[np.isfinite(raw)] != 0) else " ≡ 0"
        if log:
            Z = np.log10(np.where(Z > 0, Z, np.nan))
        if len(tmap.axes) == 1:
            ax.plot(ax0.values * s0, Z, ".-")
            ax.set_xlabel(f"{ax0.name} [{u0}]")
            ax.set_ylabel(("log10 " if log else "") + f"{name} [{unit or a.unit}]")
            ax.grid(alpha=0.3)
        else:
            ax1 = tmap.axes[1]
            s1, u1 = _axis_scale(ax1.unit)
            X, Y = np.meshgrid(ax0.values * s0, ax1.values * s1, indexing="ij")
            cs = ax.pcolormesh(X, Y, Z, shading="auto", cmap=cmap)
            fig.colorbar(cs, ax=ax, label=("log10 " if log else "") + f"{name} [{unit or a.unit}]")
            sing = tmap.singular
            if sing.any():
                ax.plot(X[sing], Y[sing], "x", color="crimson", ms=4, label="singular")
                ax.legend(fontsize=7, loc="upper right")
            ax.set_xlabel(f"{ax0.name} [{u0}]")
            ax.set_ylabel(f"{ax1.name} [{u1}]")
        ax.set_title(title, fontsize=8)
    for p in range(len(panels), nrow * ncol):
        axs[p // ncol, p % ncol].axis("off")
    fig.suptitle(textwrap.fill(f"{tmap.system}: {a.description} (blank: unreachable or outside limits)",
                               width=int(14 * 4.3 * ncol)), fontsize=9)
    fig.tight_layout()
    savefig_atomic(fig, path, dpi=110)
    plt.close(fig)
    return path


def map_figures(tmap: TorqueMap, out_dir: str | Path) -> list[Path]:
    """The standard figures of a finger or cable map."""
    out_dir = Path(out_dir)
    files = []
    specs = {
        "finger": [("sea_torque_unit", {}), ("achievable_torque", {}), ("condition", {"log": True}),
                   ("motor_angle_rated", {"scale": 180 / math.pi, "unit": "deg"}),
                   ("reaction_rated_norm", {}), ("rated_feasible", {"cmap": "RdYlGn"})],
        "cable": [("condition", {"log": True}), ("tension_rated", {}), ("torque_range", {}),
                  ("achievable_torque", {}), ("rated_residual", {}), ("reaction_rated_norm", {})],
    }[tmap.kind]
    for name, kw in specs:
        if name in tmap.arrays:
            files.append(heatmaps(tmap, name, out_dir / f"{name}.png", **kw))
    return files
