"""Several recordings of one system (exo_opt.diagnosis.multi): combining, per-experiment
evaluation, and a joint diagnosis that one recording alone cannot make."""

from __future__ import annotations

import json

import numpy as np
import pytest

from exo_opt import effects as fx
from exo_opt.cli import main
from exo_opt.diagnosis import DiagnosisSettings, FitSettings, Workflow
from exo_opt.diagnosis.multi import ExperimentsPlant, combine
from exo_opt.diagnosis.plant import Recording
from exo_opt.errors import DataError
from exo_opt.signals.excitation import Sampled
from exo_opt.actuators.simulation import NoiseSettings, Simulator

from conftest import PROBLEMS
from sea_fixtures import plant  # noqa: F401  (fixture)

SETTINGS = DiagnosisSettings(fit=FitSettings(fit_samples=1000))


def _triangle(t, A, v):
    return A * (1 - 4 * np.abs((t * v / (4 * A)) % 1.0 - 0.5))


def _rec(sim, phi_t, effects, seed, t0=0.0):
    t = np.arange(0, 16, 0.002)
    r = sim.simulate(Sampled(t, phi_t(t)), t=t, effects=effects, seed=seed)
    cols = dict(r.columns)
    cols["t"] = cols["t"] + t0
    return Recording(cols, f"rec{seed}")


def test_combine_merges_continued_files_and_separates_experiments(plant):
    sim = Simulator(plant.model)
    a = _rec(sim, lambda t: 0.5 * np.sin(t), [], 1)
    b = _rec(sim, lambda t: 0.5 * np.sin(t), [], 2, t0=a.t[-1] + 0.002)  # continues a
    c = _rec(sim, lambda t: 0.2 * np.sin(2 * t), [], 3, t0=100.0)      # another experiment
    rec, starts = combine([a, b, c], ["phi", "q", "tau"])
    assert starts == [0, len(a) + len(b)] and len(rec) == len(a) + len(b) + len(c)
    assert np.allclose(np.diff(rec.t), 0.002)
    slow = Recording(dict(a.columns, t=np.arange(len(a)) * 0.004), "slow")
    with pytest.raises(DataError, match="sample period"):
        combine([a, slow], ["phi", "q", "tau"])


def test_each_experiment_starts_its_own_memory(plant):
    sim = Simulator(plant.model, noise=NoiseSettings.none())
    effs = [fx.create("backlash", c_r=0.05, c_l=-0.07), fx.create("time_delay", delay=0.01)]
    a = _rec(sim, lambda t: 0.6 * np.sin(1.3 * t), effs, 1)
    b = _rec(sim, lambda t: -0.4 + 0.3 * np.cos(2.1 * t), effs, 2)
    rec, starts = combine([a, b], ["phi", "q", "tau"])
    mp = ExperimentsPlant(plant, starts)
    out = mp.simulate(rec, effs)
    for part, (s, e) in ((a, (0, len(a))), (b, (len(a), len(rec)))):
        for c in ("q", "tau"):  # the simulator's own channels of each experiment
            assert np.allclose(out[c][s:e], part[c], atol=1e-12)
    rows = mp.fitting_rows(rec, 40, effs)
    f = mp.smooth(rec, effs, rows)
    th = np.array([0.05, -0.07, 0.01])
    q_s = np.array(f(th)[0]).ravel()
    assert np.allclose(q_s, out["q"][rows], atol=1e-6)


def test_two_recordings_decide_what_one_cannot(plant, tmp_path):
    # alone, the slow triangle cannot tell a delay from friction; with a second, faster
    # experiment of the same system the joint fit names the delay (common parameter)
    sim = Simulator(plant.model, noise=NoiseSettings(motor_encoder_bits=None))
    hidden = [fx.create("time_delay", delay=0.01)]
    slow = _rec(sim, lambda t: _triangle(t, 0.3, 0.1), hidden, 3)
    fast = _rec(sim, lambda t: _triangle(t, 0.3, 0.6), hidden, 4)
    rec, starts = combine([slow, fast], ["phi", "q", "tau"])
    d = Workflow(ExperimentsPlant(plant, starts), rec, settings=SETTINGS).run()
    assert d.effect_names == ["time_delay"], d.history
    assert ["coulomb_friction"] not in [a.names for a in d.alternatives]
    assert d.final.theta["time_delay.delay"] == pytest.approx(0.01, abs=1e-3)
    # the command line takes --data twice
    for name, r in (("slow.csv", slow), ("fast.csv", fast)):
        cols = list(r.columns)
        np.savetxt(tmp_path / name, np.column_stack([r.columns[c] for c in cols]), delimiter=",",
                   header=",".join(cols), comments="")
    rc = main(["diagnose", str(PROBLEMS / "sea_testbed_diagnosis.toml"), "--data", str(tmp_path / "slow.csv"),
               "--data", str(tmp_path / "fast.csv"), "--out", str(tmp_path / "out"), "--no-progress"])
    assert rc == 0
    out = json.loads((tmp_path / "out" / "diagnosis.json").read_text())
    assert [e["name"] for e in out["effects"]] == ["time_delay"]


def test_the_wrapper_counts_noise_as_the_inner_plant_does():
    """The experiments wrapper keeps the inner plant's noise model: its residual spacing,
    known channel noise, correlation length and effective-sample count (a low-passed channel
    must not be counted as white because it was recorded in two files)."""
    from exo_opt.diagnosis.multi import ExperimentsPlant
    from exo_opt.diagnosis.plant import Plant
    from exo_opt.signals.recording import Recording

    class Filtered(Plant):
        channels = ["y"]
        residual_spacing = 4.0
        channel_noise = {"y": 0.1}

        def correlation_samples(self, rec):
            return 7

        def effective_samples(self, rec, residual, decimate=1):
            return len(residual) / (self.residual_spacing * decimate)

    inner = Filtered()
    wrapped = ExperimentsPlant(inner, [0, 50])
    rec = Recording({"t": np.arange(100) * 0.01, "y": np.zeros(100)}, "two experiments")
    assert wrapped.residual_spacing == 4.0 and wrapped.channel_noise == {"y": 0.1}
    assert wrapped.correlation_samples(rec) == 7
    assert wrapped.effective_samples(rec, np.ones(100), 2) == 12.5
