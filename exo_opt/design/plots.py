"""Figures of the design problems (matplotlib, Agg). Degrees and mm on screen only."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from exo_opt.model.plots import plt
from exo_opt.io import savefig_atomic


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    savefig_atomic(fig, path, dpi=120)
    plt.close(fig)
    return path


def finger_spring_figures(problem, sol, out_dir: Path, joints: tuple[str, ...],
                          seed_stiffness: dict[str, float]) -> list[Path]:
    """Feasible region over (k_MCP, k_PIP) with the optimum, catalogue and seed points
    (``seed_stiffness`` [N/m] by joint); task torque demand and the motor angles of the
    chosen springs."""
    JOINTS, SEED_STIFFNESS = joints, seed_stiffness
    out_dir = Path(out_dir)
    req = sol.requirements
    iv = {j: problem.feasible_interval(j, req) for j in JOINTS}
    lo, hi = problem.sea.k_bounds
    fig, ax = plt.subplots(figsize=(6.2, 5.0))
    kx = np.geomspace(lo, hi, 300)
    X, Y = np.meshgrid(kx, kx)
    ok = ((X >= iv["MCP"][0]) & (X <= iv["MCP"][1]) & (Y >= iv["PIP"][0]) & (Y <= iv["PIP"][1]))
    ax.contourf(X, Y, ok.astype(float), levels=[0.5, 1.5], colors=["#cde8cd"])
    for j, axis in (("MCP", "x"), ("PIP", "y")):
        for v, lab in zip(iv[j], (f"{j}: φ ≤ 60° / travel", f"{j}: φ ≥ 20° (resolution)")):
            (ax.axvline if axis == "x" else ax.axhline)(v, color="0.4", lw=0.8, ls="--")
            if axis == "x":
                ax.text(v, hi * 0.8, lab, rotation=90, fontsize=7, va="top", ha="right")
            else:
                ax.text(lo * 1.1, v, lab, fontsize=7, va="bottom")
    rates = problem.catalogue.rates()
    RX, RY = np.meshgrid(rates, rates)
    ax.plot(RX.ravel(), RY.ravel(), ".", color="0.6", ms=3, label="catalogue pairs")
    if sol.ok:
        ax.plot(sol.x["k_MCP"], sol.x["k_PIP"], "*", ms=14, color="C3", label="NLP optimum")
    snap = problem.snap(req)
    if snap["MCP"] and snap["PIP"]:
        ax.plot(snap["MCP"]["rate"], snap["PIP"]["rate"], "s", ms=9, mfc="none", mew=2, color="C0",
                label=f"catalogue choice ({snap['MCP']['part']}, {snap['PIP']['part']})")
    ax.plot(SEED_STIFFNESS["MCP"], SEED_STIFFNESS["PIP"], "D", color="C1", label="Agarwal 2015 (2816, 744 N/m)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("k_MCP [N/m]")
    ax.set_ylabel("k_PIP [N/m]")
    ax.set_title("feasible spring rates (green) and chosen point", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    files = [_save(fig, out_dir / "feasible_region.png")]

    dem = problem.torque_demand()
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.6))
    for i, j in enumerate(JOINTS):
        axs[0].plot(dem.t, dem.tau_exo[:, i], label=f"exo {j} τ_j")
        axs[0].plot(dem.t, dem.tau_finger[:, i], ls="--", label=f"finger {j} τ_f")
        k = snap[j]["rate"] if snap[j] else sol.x[f"k_{j}"]
        phi = problem.sea.actuator(k).deflection_motor_angle(req["torque_scale"] * dem.tau_exo[:, i])
        axs[1].plot(dem.t, np.degrees(phi), label=f"{j}, k = {k:.0f} N/m")
    for v in (20, 60):
        axs[1].axhline(v, color="0.5", ls=":", lw=0.8)
        axs[1].axhline(-v, color="0.5", ls=":", lw=0.8)
    axs[0].set_xlabel("t [s]")
    axs[0].set_ylabel("torque [N·m]")
    axs[0].legend(fontsize=7)
    axs[1].set_xlabel("t [s]")
    axs[1].set_ylabel("spring-deflection motor angle [deg]")
    axs[1].legend(fontsize=7)
    files.append(_save(fig, out_dir / "torque_demand.png"))
    return files


def hip_spring_figures(problem, sol, out_dir: Path) -> list[Path]:
    """Objective and constraint margins over K with the feasible band and the chosen K; the
    motor torque–speed plane with the envelope."""
    out_dir = Path(out_dir)
    K = np.geomspace(*problem.k_bounds, 400)
    ev = problem.evaluate_grid(K, sol.requirements)
    fig, axs = plt.subplots(2, 1, figsize=(6.5, 6.5), sharex=True)
    axs[0].plot(K, ev["objective"], color="k", label=problem.objective_label)
    feas = ev["feasible"]
    for a in axs:
        a.fill_between(K, 0, 1, where=feas, transform=a.get_xaxis_transform(), color="#cde8cd", label="feasible")
    if sol.ok:
        for a in axs:
            a.axvline(sol.x["K"], color="C3", lw=1.5, label=f"chosen K = {sol.x['K']:.0f} N·m/rad")
    axs[0].set_ylabel(problem.objective_label)
    axs[0].legend(fontsize=7)
    for name, margin in ev["margins"].items():
        axs[1].plot(K, margin, label=name)
    axs[1].axhline(0, color="0.3", lw=0.8)
    axs[1].set_ylabel("scaled constraint g (≤ 0 feasible) [-]")
    axs[1].set_ylim(-2, 2)
    axs[1].set_xscale("log")
    axs[1].set_xlabel("spring stiffness K [N·m/rad]")
    axs[1].legend(fontsize=7, ncol=2)
    files = [_save(fig, out_dir / "feasible_region.png")]
    if sol.ok:
        tr = problem.motor_trajectory(sol.x["K"], sol.requirements["torque_scale"])
        fig, ax = plt.subplots(figsize=(5.5, 4.2))
        ax.plot(tr["motor_speed"] * 60 / (2 * np.pi), tr["motor_torque"], label="gait cycle")
        m = problem.motor
        w = np.linspace(-m.max_speed, m.max_speed, 200)
        w0 = sol.requirements["no_load_speed"]
        env = m.stall_torque * np.clip(1 - np.abs(w) / w0, 0, None)
        tpk = sol.requirements["motor_peak_torque"]
        tco = sol.requirements["motor_continuous_torque"]
        ax.plot(w * 60 / (2 * np.pi), np.minimum(env, tpk), "k--", lw=0.8, label="speed–torque / burst limit")
        ax.plot(w * 60 / (2 * np.pi), -np.minimum(env, tpk), "k--", lw=0.8)
        ax.axhline(tco, color="C2", ls=":", label="continuous torque (rms)")
        ax.axhline(-tco, color="C2", ls=":")
        ax.set_xlabel("motor speed [rpm]")
        ax.set_ylabel("motor torque [N·m]")
        ax.legend(fontsize=7)
        ax.set_title(f"EC60 flat, N = {problem.gear_ratio:g}, K = {sol.x['K']:.0f} N·m/rad", fontsize=9)
        files.append(_save(fig, out_dir / "motor_operating_points.png"))
    return files


def _group_key(group: str):
    """Sort key of a posture group: finger sizes numerically, named postures by name."""
    try:
        return (0, float(group), "")
    except ValueError:
        return (1, 0.0, group)


def _tag_key(tag: str):
    """Sort key of a posture tag ``<group>`` or ``<size>:<sample>``."""
    head, _, k = tag.partition(":")
    return (_group_key(head), int(k) if k.isdigit() else 0, tag)


def linkage_figure(problem, sol):
    """Mechanism drawings (x, y [mm]) at the optimized postures with the optimized link
    lengths: one panel per posture group in sorted order — per finger size s (postures
    tagged ``<s>:<k>``, panel titled "hand size s × nominal") or per named posture
    (e.g. "extended", "flexed"), postures coloured along the flexion. Returns the Figure,
    or None when the solve failed."""
    from exo_opt.model.plots import plot_mechanism

    if not sol.ok:
        return None
    sysm = problem.system
    tags = sorted({k[2:].split("]")[0] for k in sol.x if k.startswith("q[")}, key=_tag_key)
    groups = {}
    for tag in tags:
        groups.setdefault(tag.split(":")[0], []).append(tag)
    fig, axs = plt.subplots(1, len(groups), figsize=(4.5 * len(groups), 4.2), squeeze=False)
    saved = sysm.p.copy()
    try:
        for a, (g, tg) in zip(axs[0], groups.items()):
            p = sysm.p_nominal.copy()
            for n, v in sol.x.items():
                if n in sysm.parameter_names:
                    p[sysm.parameter_index(n)] = v
            sized = hasattr(problem, "size_parameters") and ":" in tg[0]
            if sized:
                for n, v in problem.size_parameters(float(g)).items():
                    p[sysm.parameter_index(n)] = v
            sysm.set_parameters(p)
            cmap = plt.get_cmap("viridis")
            for c, tag in enumerate(tg):
                q = np.array([sol.x[f"q[{tag}].{nm}"] for nm in sysm.coordinate_names])
                plot_mechanism(a, sysm, q, color=cmap(c / max(len(tg) - 1, 1)), alpha=0.8)
            what = f"hand size {float(g):g} × nominal" if sized else f"{g} posture"
            a.set_title(f"{problem.name}: {what}" + (f", {len(tg)} postures" if len(tg) > 1 else ""), fontsize=9)
            a.grid(alpha=0.3)
    finally:
        sysm.set_parameters(saved)
    return fig


def linkage_figures(problem, sol, out_dir: Path) -> list[Path]:
    """``mechanism.png``: :func:`linkage_figure` (nothing when the solve failed)."""
    fig = linkage_figure(problem, sol)
    return [] if fig is None else [_save(fig, Path(out_dir) / "mechanism.png")]


def _req_label(nlp, name: str) -> str:
    unit = nlp.requirements[nlp.requirement_names().index(name)].unit
    return f"{name} [{unit}]" if unit else name


def _display(values: np.ndarray, unit: str) -> tuple[np.ndarray, str]:
    """Angles in degrees on screen only."""
    return (np.degrees(values), "deg") if unit == "rad" else (values, unit)


def sweep_figures(result, out_dir: Path, max_panels: int = 4) -> list[Path]:
    """Optimum vs requirement: with one swept axis, the objective and the reported parameters
    against it; with two or more, maps over the first two axes (later axes at their first
    value). Infeasible variants are shaded red, not-converged ones marked grey."""
    from matplotlib.colors import ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    out_dir = Path(out_dir)
    nlp = result.sweep.nlp
    names = list(result.axes)
    units = {r.name: r.unit for r in nlp.requirements}
    shown = ["objective"] + result.parameter_names()[: max_panels - 1]
    status = result.statuses().reshape(result.sweep.shape)
    var_units = {v.name: v.unit for v in nlp.variables}

    def label(q):
        if q == "objective":
            return f"objective [{nlp.objective_unit or '-'}]"
        return f"{q} [{var_units.get(q) or '-'}]"

    if len(names) == 1:
        x, xu = _display(result.axes[names[0]], units[names[0]])
        fig, axs = plt.subplots(len(shown), 1, figsize=(6.5, 2.2 * len(shown) + 0.6), sharex=True, squeeze=False)
        dx = np.diff(x).min() if len(x) > 1 else 1.0
        for a, q in zip(axs[:, 0], shown):
            a.plot(x, result.values(q), "o-", ms=3, color="k")
            for xi, st in zip(x, status):
                if st == "infeasible":
                    a.axvspan(xi - dx / 2, xi + dx / 2, color="#f4c7c3", lw=0)
                elif st == "not_converged":
                    a.axvline(xi, color="0.5", ls=":", lw=1)
            a.set_ylabel(label(q), fontsize=8)
        handles = ([Patch(color="#f4c7c3", label="infeasible")] if np.any(status == "infeasible") else []) + \
            ([Line2D([], [], color="0.5", ls=":", label="not converged")] if np.any(status == "not_converged") else [])
        if handles:
            axs[0, 0].legend(handles=handles, fontsize=7, loc="best")
        axs[0, 0].set_title(f"{nlp.name}: {nlp.objective_description}", fontsize=8)
        axs[-1, 0].set_xlabel(f"{names[0]} [{xu or '-'}]")
    else:
        sel = (slice(None), slice(None)) + (0,) * (len(names) - 2)
        x, xu = _display(result.axes[names[0]], units[names[0]])
        y, yu = _display(result.axes[names[1]], units[names[1]])
        st2 = status[sel]
        ncol = min(2, len(shown))
        nrow = -(-len(shown) // ncol)
        fig, axs = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 4.0 * nrow), squeeze=False)
        for a, q in zip(axs.ravel(), shown):
            v = result.values(q)[sel]
            m = a.pcolormesh(y, x, v, shading="nearest", cmap="viridis")
            fig.colorbar(m, ax=a, label=label(q))
            bad = np.ma.masked_where(st2 != "infeasible", np.ones_like(v))
            a.pcolormesh(y, x, bad, shading="nearest", cmap=ListedColormap(["#e05a4f"]), alpha=0.55)
            nc = np.argwhere(st2 == "not_converged")
            if len(nc):
                a.plot(y[nc[:, 1]], x[nc[:, 0]], "x", color="0.4", ms=4)
            a.set_xlabel(f"{names[1]} [{yu or '-'}]")
            a.set_ylabel(f"{names[0]} [{xu or '-'}]")
            a.set_title(f"{q} (red: infeasible)", fontsize=9)
        for a in axs.ravel()[len(shown):]:
            a.set_visible(False)
        if len(names) > 2:
            fig.suptitle("at " + ", ".join(f"{n} = {result.axes[n][0]:.4g}" for n in names[2:]), fontsize=9)
    return [_save(fig, out_dir / "sweep.png")]


def population_coverage_figure(result, out_dir: Path) -> Path:
    """Coverage of the fresh wearers (finger lengths in mm) by the single-hand and the robust
    design: served wearers green, others red by reason; scenario wearers and the active ones
    marked on the robust panel. With one finger length the vertical axis is the result's
    ``coverage_axis()`` (label, value per fresh wearer, value per scenario wearer) when it has one."""
    fresh = result.fresh
    names = fresh.names
    sc = result.scenarios
    X = fresh.lengths[:, 0] * 1e3
    if len(names) > 1:
        ylabel, Y, Ys = f"{names[1]} [mm]", fresh.lengths[:, 1] * 1e3, sc.lengths[:, 1] * 1e3
    elif hasattr(result, "coverage_axis"):
        ylabel, Y, Ys = result.coverage_axis()
    else:
        ylabel, Y, Ys = "", np.zeros(len(fresh)), np.zeros(len(sc))
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.6), sharex=True, sharey=True)
    panels = (("single-hand design", result.nominal_records, result.nominal_served_fraction),
              (f"robust design ({result.problem.robust.formulation})", result.robust_records, result.served_fraction))
    labels = getattr(result, "reason_labels", None) or {
        "torque": "peak torque > torque_max", "infeasible": "ROM / σ_min / closure infeasible",
        "not_converged": "not converged"}
    palette = ("#e08030", "#c02020", "#802080", "#2060c0", "#806020")
    for ax, (title, recs, frac) in zip(axes, panels):
        if recs:
            served = np.array([r["served"] for r in recs])
            ax.scatter(X[served], Y[served], s=6, color="#3a9a3a", label="served")
            for (reason, lab), c in zip(labels.items(), palette):
                m = np.array([r["reason"] == reason for r in recs])
                if m.any():
                    ax.scatter(X[m], Y[m], s=10, color=c, marker="x", label=lab)
            ax.set_title(f"{title}: {100 * frac:.1f} % of {len(recs)} served")
        else:
            ax.set_title(f"{title}: not verified (solve failed)")
        ax.set_xlabel(f"{names[0]} [mm]")
        ax.grid(alpha=0.3)
    axes[1].scatter(sc.lengths[:, 0] * 1e3, Ys, s=14, facecolors="none", edgecolors="k", lw=0.6,
                    label="scenario wearers")
    act = result.active_wearers()
    if act:
        axes[1].scatter([a["lengths"][names[0]] * 1e3 for a in act], [Ys[a["index"]] for a in act],
                        s=60, marker="*", color="k", label="active wearers")
    axes[0].set_ylabel(ylabel)
    for ax in axes:
        ax.legend(fontsize=7, loc="upper left")
    return _save(fig, Path(out_dir) / "population_coverage.png")
