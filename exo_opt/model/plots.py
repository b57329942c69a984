"""Figures (matplotlib, Agg backend). Angles are shown in degrees, lengths in mm."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from exo_opt.io import savefig_atomic  # noqa: E402
from exo_opt.model.system import System  # noqa: E402


def _display(name: str, kinds: dict[str, str]) -> tuple[float, str]:
    """Scale factor and unit label for showing a coordinate on screen."""
    return (1e3, "mm") if kinds.get(name) == "prismatic" else (180.0 / np.pi, "deg")


_SCREEN = {"rad": (180.0 / np.pi, "deg"), "m": (1e3, "mm"), "N m": (1.0, "N·m"), "N·m": (1.0, "N·m"),
           "rad/s": (180.0 / np.pi, "deg/s"), "s": (1e3, "ms")}


def screen_unit(si_unit: str) -> tuple[float, str]:
    """(scale, unit) to show a quantity of SI unit ``si_unit`` to a person: rad → deg,
    m → mm, s → ms, N m → N·m; other units unchanged (scale 1)."""
    return _SCREEN.get(si_unit, (1.0, si_unit))


def break_gaps(t: np.ndarray, *series: np.ndarray, factor: float = 1.5):
    """(t, *series) with a NaN row inserted wherever the time step exceeds ``factor`` × the
    median step, so that plotted lines stop at data gaps instead of bridging them.

    t: sample times [s] (or sample numbers), increasing; series: arrays of len(t) (1-D or
    N × k). Arrays are returned as floats; with fewer than three samples they are unchanged."""
    t = np.asarray(t, float)
    ys = [np.asarray(y, float) for y in series]
    if t.size < 3:
        return (t, *ys)
    dt = np.diff(t)
    gaps = np.flatnonzero(dt > factor * np.median(dt)) + 1
    if gaps.size == 0:
        return (t, *ys)
    return (np.insert(t, gaps, np.nan), *(np.insert(y, gaps, np.nan, axis=0) for y in ys))


def mechanism_segments(system: System, q: np.ndarray, data=None) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """Line segments (world points a, b, is_limb) drawing every link: from the link's joint
    origin to each point attached to it (child joints, loop frames); is_limb marks links
    moved by a limb joint."""
    model = system.model
    data = data or model.createData()
    pin.framesForwardKinematics(model, data, q)
    segs = []
    limb = set(system.roles["limb"])
    for j in range(1, model.njoints):
        o = data.oMi[j].translation
        pts = [data.oMi[c].translation for c in range(1, model.njoints) if model.parents[c] == j]
        pts += [data.oMf[f].translation for lp in system.loops for f in (lp.frame1, lp.frame2)
                if model.frames[f].parentJoint == j]
        for p in pts:
            segs.append((np.array(o), np.array(p), model.names[j] in limb))
    root_pts = [data.oMi[c].translation for c in range(1, model.njoints) if model.parents[c] == 0]
    for i, a in enumerate(root_pts):
        for b in root_pts[i + 1:]:
            segs.append((np.array(a), np.array(b), False))
    return segs


def plot_mechanism(ax, system: System, q: np.ndarray, plane=(0, 1), color="k", alpha=1.0, label=None):
    """Draw the mechanism at q projected on the given world axes (mm)."""
    for k, (a, b, is_limb) in enumerate(mechanism_segments(system, q)):
        ax.plot([1e3 * a[plane[0]], 1e3 * b[plane[0]]], [1e3 * a[plane[1]], 1e3 * b[plane[1]]],
                "-o", color=color, alpha=alpha * (0.45 if is_limb else 1.0), ms=2.5,
                lw=5.0 if is_limb else 1.5, solid_capstyle="round", label=label if k == 0 else None)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")


#: |J entry| below this fraction of the largest |J| entry is a structural zero.
STRUCTURAL_ZERO = 1e-12


def structural_zeros(values: np.ndarray, reference: np.ndarray | None = None,
                     rel: float = STRUCTURAL_ZERO) -> np.ndarray:
    """Copy of ``values`` with entries |v| < rel × max|reference| (finite entries of
    ``reference``, default ``values``) set to exactly 0: rounding noise of quantities that
    are zero by the structure of the mechanism. NaN stays NaN."""
    v = np.array(values, float)
    ref = np.abs(np.asarray(values if reference is None else reference, float))
    ref = ref[np.isfinite(ref)]
    scale = float(ref.max()) if ref.size else 0.0
    v[np.isfinite(v) & (np.abs(v) < rel * scale)] = 0.0
    return v


def _si_unit(name: str, kinds: dict[str, str]) -> str:
    return "m" if kinds.get(name) == "prismatic" else "rad"


def robust_limit(values: np.ndarray, percentile: float = 99.0) -> float:
    """Colour limit v for a symmetric scale [−v, v]: the ``percentile`` of |values| taken as
    an order statistic of the data (numpy ``method="lower"``), so that with up to 100 finite
    values the single largest one never sets the scale. Values beyond v are drawn at the
    ends of the scale (the colour bar shows arrows). 0 when no value is finite and nonzero."""
    a = np.abs(np.asarray(values, float))
    a = a[np.isfinite(a) & (a > 0)]
    if a.size == 0:
        return 0.0
    if a.size == 1:
        return float(a[0])
    return float(np.percentile(a, percentile, method="lower"))


def jacobian_figure(result, system: System):
    """Figure of the closed-chain Jacobian J = ∂θ/∂q_a over a 2-D sweep: one panel per entry
    ∂θ_i/∂q_j [SI: rad/rad, m/rad, rad/m or m/m] on the swept grid (degrees / mm on the axes).

    Entries with |J_ij| < ``STRUCTURAL_ZERO`` × max|J| (over every entry and valid point)
    are structural zeros and drawn as exactly 0; a panel that is zero everywhere says so
    in its title. Each panel has a diverging scale symmetric about 0 with limits
    ±:func:`robust_limit` of its values, so one outlying point cannot compress the rest;
    blank cells are unreachable or outside the joint limits. Returns the Figure."""
    kinds = dict(zip(system.coordinate_names, system.joint_kinds))
    shape = result.shape()
    axes = result.spec.axes
    X = result.grid[:, 0].reshape(shape)
    Y = result.grid[:, 1].reshape(shape)
    sx, ux = _display(axes[0].name, kinds)
    sy, uy = _display(axes[1].name, kinds)
    valid = result.valid
    J = structural_zeros(np.where(valid[:, None, None], result.J, np.nan))
    no, ni = J.shape[1:]
    fig, axs = plt.subplots(no, ni, figsize=(4.0 * ni, 3.2 * no), squeeze=False)
    for i in range(no):
        for j in range(ni):
            Z = J[:, i, j].reshape(shape)
            out, inp = result.outputs[i], result.inputs[j]
            unit = f"{_si_unit(out, kinds)}/{_si_unit(inp, kinds)}"
            v = robust_limit(Z)
            zero = v == 0.0 and np.isfinite(Z).any()
            ax = axs[i, j]
            cs = ax.pcolormesh(X * sx, Y * sy, Z, shading="auto", cmap="coolwarm",
                               vmin=-(v or 1.0), vmax=v or 1.0)
            clipped = bool(np.nanmax(np.abs(Z), initial=0.0) > v) if not zero else False
            fig.colorbar(cs, ax=ax, label=f"∂{out}/∂{inp} [{unit}]", extend="both" if clipped else "neither")
            ax.set_title(f"∂{out}/∂{inp}" + (" ≡ 0 (structural zero)" if zero else ""), fontsize=9)
            ax.set_xlabel(f"{axes[0].name} [{ux}]")
            ax.set_ylabel(f"{axes[1].name} [{uy}]")
    fig.suptitle(f"{system.name}: closed-chain Jacobian (blank: unreachable or out of limits)", fontsize=9)
    fig.tight_layout()
    return fig


def sweep_figures(result, system: System, out_dir: str | Path) -> list[Path]:
    """Figures of a :class:`~exo_opt.model.workspace.SweepResult`: outputs and Jacobian entries
    over the swept coordinates, and mechanism snapshots."""
    out_dir = Path(out_dir)
    kinds = dict(zip(system.coordinate_names, system.joint_kinds))
    shape = result.shape()
    axes = result.spec.axes
    files = []
    valid = result.valid
    if len(axes) == 2:
        X = result.grid[:, 0].reshape(shape)
        Y = result.grid[:, 1].reshape(shape)
        sx, ux = _display(axes[0].name, kinds)
        sy, uy = _display(axes[1].name, kinds)
        shown = [nm for nm in result.outputs
                 if valid.any() and np.ptp(result.column(nm)[valid]) > 1e-9]
        n_out = max(len(shown), 1)
        fig, axs = plt.subplots(1, n_out, figsize=(4.2 * n_out, 3.6), squeeze=False)
        for k, name in enumerate(shown):
            s, u = _display(name, kinds)
            Z = np.where(valid, result.column(name), np.nan).reshape(shape) * s
            ax = axs[0, k]
            cs = ax.pcolormesh(X * sx, Y * sy, Z, shading="auto", cmap="viridis")
            fig.colorbar(cs, ax=ax, label=f"{name} [{u}]")
            ax.set_xlabel(f"{axes[0].name} [{ux}]")
            ax.set_ylabel(f"{axes[1].name} [{uy}]")
            ax.set_title(f"{name} (blank: unreachable or out of limits)", fontsize=8)
        if not shown:
            axs[0, 0].set_axis_off()
            axs[0, 0].text(0.5, 0.5, "no coordinate varies over the valid points", ha="center")
        fig.tight_layout()
        files.append(out_dir / "outputs.png")
        savefig_atomic(fig, files[-1], dpi=120)
        plt.close(fig)
        files.append(out_dir / "jacobian.png")
        fig = jacobian_figure(result, system)
        savefig_atomic(fig, files[-1], dpi=110)
        plt.close(fig)
    # 1-D slices through the reference point of every swept axis
    fig, axs = plt.subplots(1, len(axes), figsize=(4.5 * len(axes), 3.5), squeeze=False)
    for d, a in enumerate(axes):
        sa, ua = _display(a.name, kinds)
        other = [i for i in range(len(axes)) if i != d]
        mask = valid.copy()
        for o in other:
            mid = axes[o].values()[np.argmin(np.abs(axes[o].values() - system.q_reference[system.index(axes[o].name)]))]
            mask &= np.isclose(result.grid[:, o], mid)
        ax = axs[0, d]
        for name in result.outputs:
            s, u = _display(name, kinds)
            ax.plot(result.grid[mask, d] * sa, result.column(name)[mask] * s, ".-", label=f"{name} [{u}]")
        ax.set_xlabel(f"{a.name} [{ua}]")
        units = sorted({_display(name, kinds)[1] for name in result.outputs})
        ax.set_ylabel(f"closed-chain coordinate [{' | '.join(units)}]")
        ax.set_title(f"along {a.name}, others at reference", fontsize=8)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    files.append(out_dir / "slices.png")
    savefig_atomic(fig, files[-1], dpi=120)
    plt.close(fig)
    # mechanism snapshots across the valid set
    idx = np.flatnonzero(valid)
    if idx.size:
        pick = idx[np.linspace(0, idx.size - 1, min(6, idx.size)).astype(int)]
        fig, ax = plt.subplots(figsize=(6, 5))
        cmap = plt.get_cmap("plasma")
        for c, k in enumerate(pick):
            plot_mechanism(ax, system, result.Q[k], color=cmap(c / max(len(pick) - 1, 1)), alpha=0.8)
        ax.set_title(f"{system.name}: configurations across the sweep", fontsize=9)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        files.append(out_dir / "mechanism.png")
        savefig_atomic(fig, files[-1], dpi=120)
        plt.close(fig)
    return files
