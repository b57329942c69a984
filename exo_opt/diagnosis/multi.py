"""One system, several recordings: common effect parameters, per-recording excitation.

:func:`combine` reads several recordings of the same plant into one diagnosis recording:
files whose time continues the previous one (first time = last time + one sample period)
are one recording split over files and are merged on their time column; any other file is
a separate experiment. The experiments are laid end to end on one uniform time axis (each
shifted to start one sample after the previous one ends) and their boundaries kept.

:class:`ExperimentsPlant` wraps any plant (:class:`~exo_opt.diagnosis.plant.Plant`) so the
workflow sees one recording while the physics sees each experiment on its own: the exact
simulation, the smooth chain and the fitting rows are evaluated per experiment (memory —
play, stick/slip, a delay's lag window — starts afresh in each) and stacked; the effect
and free nominal parameters are the same for all, so the fit is the joint one. Nothing
in the workflow changes.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from exo_opt.diagnosis.plant import Plant, Recording
from exo_opt.errors import DataError


def combine(recordings: list[Recording], columns: list[str]) -> tuple[Recording, list[int]]:
    """(one recording of every experiment end to end, start row of each experiment).

    columns: the plant's inputs and channels (each file must have them). All files must
    share the sample period (relative 1e-3), else DataError."""
    if not recordings:
        raise DataError("no recording given")
    need = ["t"] + list(columns)
    groups: list[list[Recording]] = []
    dt0 = None
    for rec in recordings:
        rec.require(need)
        dt = rec.check_uniform()
        if dt0 is None:
            dt0 = dt
        elif abs(dt - dt0) > 1e-3 * dt0:
            raise DataError(f"{rec.source}: sample period {dt:.6g} s differs from the first recording's "
                            f"{dt0:.6g} s (resample to one rate first)")
        if groups and abs(rec.t[0] - (groups[-1][-1].t[-1] + dt0)) <= 1e-3 * dt0:
            groups[-1].append(rec)  # the same recording continued in the next file
        else:
            groups.append([rec])
    cols = {c: [] for c in need}
    starts, n = [], 0
    for g in groups:
        starts.append(n)
        m = sum(len(r) for r in g)
        for c in need[1:]:
            cols[c].append(np.concatenate([r[c] for r in g]))
        cols["t"].append((n + np.arange(m)) * dt0)
        n += m
    src = " + ".join(r.source for r in recordings)
    out = Recording({c: np.concatenate(v) for c, v in cols.items()}, src)
    out.meta["experiments"] = [{"start_row": s, "sources": [r.source for r in g]} for s, g in zip(starts, groups)]
    return out, starts


class ExperimentsPlant(Plant):
    """A plant evaluated per experiment on a combined recording (module docstring)."""

    def __init__(self, inner: Plant, starts: list[int]):
        self.inner = inner
        self.starts = list(starts)

    def __getattr__(self, name):  # everything the contract does not evaluate is the inner plant's
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    # the contract's attributes, delegated explicitly (class attributes of Plant would shadow)
    name = property(lambda self: self.inner.name)
    inputs = property(lambda self: self.inner.inputs)
    channels = property(lambda self: self.inner.channels)
    channel_units = property(lambda self: self.inner.channel_units)
    stages = property(lambda self: self.inner.stages)
    noisy_inputs = property(lambda self: self.inner.noisy_inputs)
    signal_labels = property(lambda self: self.inner.signal_labels)
    input_units = property(lambda self: self.inner.input_units)
    unmeasured_noise = property(lambda self: getattr(self.inner, "unmeasured_noise", None))
    residual_spacing = property(lambda self: self.inner.residual_spacing)
    channel_noise = property(lambda self: self.inner.channel_noise)

    def correlation_samples(self, rec):
        return self.inner.correlation_samples(rec)

    def effective_samples(self, rec, residual, decimate=1):
        return self.inner.effective_samples(rec, residual, decimate)

    @property
    def candidates(self):
        return self.inner.candidates

    def check_candidates(self, names, where=""):
        return self.inner.check_candidates(names, where)

    def nominal_defaults(self):
        return self.inner.nominal_defaults()

    def parameter_defaults(self, effects):
        return self.inner.parameter_defaults(effects)

    def effect_channels(self, effect):
        return self.inner.effect_channels(effect)

    def _spans(self, n: int) -> list[tuple[int, int]]:
        s = [k for k in self.starts if k < n] + [n]
        return list(zip(s[:-1], s[1:]))

    @staticmethod
    def _part(rec: Recording, a: int, b: int) -> Recording:
        return Recording({k: v[a:b] for k, v in rec.columns.items()}, rec.source, rec.meta)

    def _stack(self, parts: list[dict]) -> dict:
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def simulate(self, rec, effects, nominal=None):
        return self._stack([self.inner.simulate(self._part(rec, a, b), effects, nominal=nominal)
                            for a, b in self._spans(len(rec))])

    def unmeasured_signals(self, rec, effects, nominal=None):
        return self._stack([self.inner.unmeasured_signals(self._part(rec, a, b), effects, nominal=nominal)
                            for a, b in self._spans(len(rec))])

    def signals(self, rec):
        return self._stack([self.inner.signals(self._part(rec, a, b)) for a, b in self._spans(len(rec))])

    def fitting_rows(self, rec, decimate, effects):
        return np.concatenate([a + np.asarray(self.inner.fitting_rows(self._part(rec, a, b), decimate, effects),
                                              dtype=int) for a, b in self._spans(len(rec))])

    def smooth(self, rec, effects, rows=None):
        """θ -> (ŷ_c at ``rows``) with each experiment's smooth chain at its own rows."""
        rows = np.arange(len(rec)) if rows is None else np.asarray(rows, dtype=int)
        fs = []
        for a, b in self._spans(len(rec)):
            r = rows[(rows >= a) & (rows < b)] - a
            if r.size:
                fs.append(self.inner.smooth(self._part(rec, a, b), effects, r))
        th = ca.SX.sym("theta", fs[0].size1_in(0))
        outs = [f(th) for f in fs]
        outs = [o if isinstance(o, (list, tuple)) else [o] for o in outs]
        per_channel = [ca.vertcat(*[ca.reshape(o[c], -1, 1) for o in outs]) for c in range(len(outs[0]))]
        return ca.Function("experiments", [th], per_channel)
