"""The diagnosis report: ``diagnosis.json`` (docs/contracts.md), figures, and words.

JSON: ``{"effects": [{"name", "parameters": {param: SI value}, "evidence": {...}}],
"verdict": "explained"|"ambiguous"|"unexplained", "rms_before": {channel: v},
"rms_after": {channel: v}, "noise_floor": {channel: v}}`` plus ``ambiguous`` (pairs that
explain the data equally), ``untested`` (candidates the recording cannot test, with the
reason), ``scores`` (score statistics per step), ``location`` (where the nominal model
disagrees), ``excitation`` (what the recording contains), ``history`` and ``timings_s``.
Effects are empty when the nominal model explains the data.

Figures (``DIR/figures``): residuals before/after per channel (degrees and mN·m on screen),
and for each named effect the signature that named it: the direction step (residual vs input
rate), the delay's cross-correlation peak, the offset histogram, the gain/cubic trend vs load,
the residual vs position.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from exo_opt import effects as fx
from exo_opt.signals import residuals as rs
from exo_opt.config import unit_label
from exo_opt.io import savefig_atomic, write_json
from exo_opt.diagnosis import signatures as sg
from exo_opt.diagnosis.search import Diagnosis

_DEG = 180.0 / np.pi


def _screen(unit: str) -> tuple[float, str]:
    return {"rad": (_DEG, "deg"), "N m": (1e3, "mN·m"), "m": (1e3, "mm"), "s": (1e3, "ms")}.get(unit, (1.0, unit))


def to_json(d: Diagnosis) -> dict:
    effects = []
    for name in d.final.names:
        ev = d.evidence.get(name)
        item = {"name": name, "parameters": d.final.values(name),
                "standard_errors": {k.split(".", 1)[1]: v for k, v in d.final.se.items() if k.startswith(name + ".")},
                "evidence": ev.to_json() if ev else {}}
        alts = [c for e, c, _ in d.ambiguous if e == name]
        if alts:
            item["ambiguous_with"] = alts
        effects.append(item)
    nominal = [k for k in d.final.theta if "." not in k or k.split(".", 1)[0] not in fx.available()]
    return {
        "effects": effects,
        "verdict": d.verdict,
        "rms_before": d.nominal.rms(),
        "rms_after": d.final.rms(),
        "noise_floor": dict(d.sigma),
        "noise_floor_method": "MAD of third differences of each recorded channel",
        "noise_floor_spectrum": dict(d.sigma_spectrum),
        "nominal_parameters": {k: d.final.theta[k] for k in nominal},
        "ambiguous": [{"effects": [e, c], "delta_bic": v} for e, c, v in d.ambiguous],
        "alternatives": [a.to_json() for a in d.alternatives],
        "explanation": d.explanation,
        "experiment": d.proposal.to_json() if d.proposal is not None else None,
        "untested": [{"name": n, "reason": r} for n, r in d.untested.items()],
        "scores": d.scores,
        "location": d.location,
        "excitation": d.facts,
        "history": d.history,
        "fit_decimation": d.decimate,
        "timings_s": d.timings,
        "units": units(d),
    }


def units(d: Diagnosis) -> dict[str, str]:
    """The ``units`` map of diagnosis.json: ``"<field>.<name>": SI unit`` for the effect
    parameters (and their standard errors), the per-channel RMS and noise floors, the nominal
    parameters and the stage timings."""
    cu = d.plant.channel_units
    out = {}
    for name in d.final.names:
        for p in fx.effect_class(name).parameters:
            out[f"effects.{name}.{p.name}"] = unit_label(p.unit) or "1"
    for f in ("rms_before", "rms_after", "noise_floor", "noise_floor_spectrum"):
        out.update({f"{f}.{c}": unit_label(cu.get(c, "")) for c in d.plant.channels})
    nominal_units = {p.name: p.unit for p in d.plant.nominal_defaults()}
    for k in d.final.theta:
        if "." not in k or k.split(".", 1)[0] not in fx.available():
            out[f"nominal_parameters.{k}"] = unit_label(nominal_units.get(k, ""))
    out.update({f"timings_s.{k}": "s" for k in d.timings if k not in ("solves", "models_set_up", "simulations")})
    return out


def _fmt(v: float, unit: str) -> str:
    s, u = _screen(unit)
    return f"{v * s:.3g} {u}"


def summary(d: Diagnosis) -> str:
    """Terminal summary in words."""
    units = d.plant.channel_units
    lines = []
    if not d.final.names:
        lines.append("nothing missing: the nominal model explains the recording" if d.verdict == "explained"
                     else "no effect could be named: the residual stays above the noise floor")
    for name in d.final.names:
        cls = fx.effect_class(name)
        vals = ", ".join(f"{p.name} = {_fmt(d.final.theta[f'{name}.{p.name}'], p.unit)}" for p in cls.parameters)
        lines.append(f"missing effect: {name}, {vals}")
    if d.explanation:
        lines.append(d.explanation)
    if d.proposal is not None:
        lines.extend(d.proposal.sentences())
    rb, ra = d.nominal.rms(), d.final.rms()
    parts = []
    for c in d.plant.channels:
        s, u = _screen(units.get(c, ""))
        parts.append(f"{c} RMS {rb[c] * s:.3g} {u} → {ra[c] * s:.3g} {u}, noise {d.sigma[c] * s:.3g} {u}")
    lines.append("; ".join(parts))
    for n, r in d.untested.items():
        lines.append(f"not tested: {n} ({r})")
    lines.append(f"verdict: {d.verdict}")
    return "\n".join(lines)


def figures(d: Diagnosis, out_dir: str | Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir) / "figures"
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    t = d.recording.t
    chans = d.plant.channels
    fig, axes = plt.subplots(len(chans), 1, figsize=(9, 2.6 * len(chans)), sharex=True, squeeze=False)
    for ax, c in zip(axes[:, 0], chans):
        s, u = _screen(d.plant.channel_units.get(c, ""))
        ax.plot(t, d.nominal.residuals[c] * s, lw=0.5, color="tab:red", label="nominal model")
        ax.plot(t, d.final.residuals[c] * s, lw=0.5, color="tab:blue",
                label="with " + (", ".join(d.final.names) or "no effect"))
        ax.axhspan(-d.sigma[c] * s, d.sigma[c] * s, color="0.8", zorder=0, label="±noise floor")
        ax.set_ylabel(f"{c} residual [{u}]")
        ax.legend(loc="upper left", fontsize=7)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"diagnosis: {d.verdict}")
    p = out / "residuals.png"
    savefig_atomic(fig, p, dpi=110)
    plt.close(fig)
    paths.append(p)
    for name in d.final.names:
        p = out / f"signature_{name}.png"
        _signature_figure(d, name, p, plt)
        paths.append(p)
    return paths


def without(d: Diagnosis, name: str) -> tuple[dict, dict]:
    """(context, residuals) of the final model with ``name`` switched off (the others kept at
    their fitted values): the residual in which ``name`` leaves its signature alone."""
    effs = [e for e in d.final.effects() if e.name != name]
    sim = d.plant.simulate(d.recording, effs, nominal=d.final.nominal_vector(d.plant))
    res = {c: d.recording[c] - sim[c] for c in d.plant.channels}
    pred = {c: sim[c] for c in d.plant.channels}
    ctx = dict(d.ctx_nominal, predictions=pred)
    return ctx, res


def _signature_figure(d: Diagnosis, name: str, path: Path, plt) -> None:
    """The plot that named ``name``: its signature feature in the residual of the final model
    without it (the nominal residual when it is the only effect)."""
    ctx, res = without(d, name)
    fig = signature_figure(name, d.plant.effect_channels(fx.create(name)), ctx, res,
                           d.plant.channel_units, d.plant.signal_labels)
    savefig_atomic(fig, path, dpi=110)
    plt.close(fig)


def signature_figure(name: str, channels: list[str], ctx: dict, res: dict, channel_units: dict,
                     signal_labels: dict):
    """Figure of the signature feature that names effect ``name``, one panel per channel the
    effect acts on, titled "<channel>: <effect>, <what is shown>".

    ctx: the plant context (``signals`` with ``input`` [rad], ``rate`` [rad/s], ``load``
    [N·m]; ``predictions`` and ``measured`` per channel [SI]; ``dt`` [s]); res: residual
    per channel [SI, the channel's unit in ``channel_units``]; signal_labels: display names
    of the signals. Residuals are shown in deg / mN·m / mm, lags in ms. Features:
    direction step (residual vs input, rising and falling), input lag (normalized
    cross-correlation of prediction and measurement against the lag, its peak), channel
    mean (histogram of the residual and its mean), otherwise the residual and its binned
    mean against the load (gain, cubic) or the input position. Returns the Figure."""
    import matplotlib.pyplot as plt

    chans = list(channels)
    f = sg.features_of(name)[0]
    ncol = min(3, len(chans))
    nrow = -(-len(chans) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5 * ncol, 3.6 * nrow), squeeze=False)
    for ax in axes.ravel()[len(chans):]:
        ax.set_visible(False)
    sig = ctx["signals"]
    for ax, c in zip(axes.ravel(), chans):
        s, u = _screen(channel_units.get(c, ""))
        r = res[c] * s
        step = max(1, len(r) // 4000)
        if f == "direction_step":
            ax.plot(sig["input"][::step] * _DEG, r[::step], ".", ms=1, alpha=0.4, color="0.5")
            up = sig["rate"] > 0
            ax.plot(sig["input"][up][::step] * _DEG, r[up][::step], ".", ms=1.5, color="tab:red", label="input rising")
            ax.plot(sig["input"][~up][::step] * _DEG, r[~up][::step], ".", ms=1.5, color="tab:blue", label="input falling")
            ax.set_xlabel(f"{signal_labels.get('input', 'input position')} [deg]")
            ax.set_ylabel(f"{c} residual without {name} [{u}]")
            ax.set_title(f"{c}: {name}, residual steps with the direction of motion", fontsize=9)
            ax.legend(fontsize=7, markerscale=6)
        elif f == "input_lag":
            est = rs.cross_correlation_lag(ctx["predictions"][c], ctx["measured"][c], ctx["dt"], 0.05)
            ax.plot(est.lags_s * 1e3, est.xcorr, color="tab:blue")
            ax.axvline(est.lag_s * 1e3, color="tab:red", label=f"peak at {est.lag_s * 1e3:.2f} ms")
            ax.set_xlabel("lag of measurement behind model [ms]")
            ax.set_ylabel(f"{c}: normalized cross-correlation [-]")
            ax.set_title(f"{c}: {name}, cross-correlation of model and measurement", fontsize=9)
            ax.legend(fontsize=7)
        elif f == "channel_mean":
            ax.hist(r, bins=80, color="tab:blue")
            ax.axvline(np.mean(r), color="tab:red", label=f"mean {np.mean(r):.3g} {u}")
            ax.set_xlabel(f"{c} residual without {name} [{u}]")
            ax.set_ylabel("count")
            ax.set_title(f"{c}: {name}, constant offset", fontsize=9)
            ax.legend(fontsize=7)
        else:
            on_load = f in ("gain", "cubic")
            x = sig["load"] if on_load else sig["input"]
            xs, xu = (1e3, "mN·m") if on_load else (_DEG, "deg")
            ax.plot(x[::step] * xs, r[::step], ".", ms=1, color="tab:blue")
            centres, means, _ = rs.binned_mean(x, r, bins=20)
            ax.plot(centres * xs, means, "-", color="tab:red", lw=1.5, label="binned mean")
            ax.legend(fontsize=7)
            what = "load" if on_load else "input"
            ax.set_xlabel(f"{signal_labels.get(what, 'nominal ' + what)} [{xu}]")
            ax.set_ylabel(f"{c} residual without {name} [{u}]")
            ax.set_title(f"{c}: {name}, residual vs {'load' if on_load else 'position'}", fontsize=9)
    fig.tight_layout()
    return fig


def write_report(d: Diagnosis, out_dir: str | Path, with_figures: bool = True) -> Path:
    """Write ``DIR/diagnosis.json`` (atomic) and the figures; returns the JSON path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if with_figures:
        figures(d, out)
    if d.proposal is not None and d.proposal.separates:  # a non-empty list of pairs
        d.proposal.write(out)
    p = out / "diagnosis.json"
    write_json(p, to_json(d))
    return p
