"""Competing explanations, the stop rule at the noise floor, observational equivalence and
the experiment that would decide (exo_opt.diagnosis.competitors / .experiment).

Recordings come from the simulator (:class:`exo_opt.actuators.simulation.Simulator`, exact play and
stick/slip scans), never from the fitting code; separations are re-computed here from the
simulator's own outputs.
"""

from __future__ import annotations

import numpy as np
import pytest

from exo_opt import System, effects as fx
from exo_opt.diagnosis import DiagnosisSettings, FitSettings, SEAPlant, Workflow
from exo_opt.diagnosis.cases import bench_excitation, hidden_case
from exo_opt.diagnosis.competitors import competitor_sets
from exo_opt.diagnosis.experiment import ExperimentSpace, candidates
from exo_opt.diagnosis.plant import Recording
from exo_opt.diagnosis.report import summary, to_json
from exo_opt.signals.excitation import Chirp, GrowingSine, Sampled
from exo_opt.actuators.simulation import NoiseSettings, Simulator

from conftest import URDF
from sea_fixtures import plant, sim  # noqa: F401  (fixtures)

SETTINGS = DiagnosisSettings(fit=FitSettings(fit_samples=1000))
DEG = np.pi / 180
BENCH = ExperimentSpace(input_max=60 * DEG, rate_max=10.0, duration_max=16.0, sample_rate=500.0)


def _run(plant, rec, experiment=BENCH):
    return Workflow(plant, Recording(rec.columns), settings=SETTINGS, experiment=experiment).run()


def _sim_channels(model, t, phi, effects):
    """Noise-free q, τ of the simulator's model (not the plant adapter the fits use)."""
    out = model.outputs(t, Sampled(t, phi), effects)
    return {"q": out["q"], "tau": out["tau"]}


def _separation(a, b, sigma):
    return sum(float(np.sum(((a[c] - b[c]) / sigma[c]) ** 2)) for c in ("q", "tau"))


def test_competitor_sets_swap_and_add_confounders():
    testable = ["backlash", "coulomb_friction", "time_delay", "sensor_offset"]
    sets = competitor_sets(["coulomb_friction"], testable, 4)
    assert ["backlash"] in sets and ["time_delay"] in sets  # swaps for its confounders
    assert ["backlash", "coulomb_friction"] in sets         # a play composing with the friction
    assert ["sensor_offset"] not in sets                    # not a confounder, not close
    assert ["sensor_offset"] in competitor_sets(["coulomb_friction"], testable, 4, close=["sensor_offset"])
    assert all(len(s) == 1 for s in competitor_sets(["coulomb_friction"], testable, 1))


def test_stop_rule_finds_structure_at_the_noise_floor(plant, sim):
    # a q offset of 0.3 σ: the nominal residual is within 1.05 σ in RMS (√1.09 = 1.044), but
    # its mean is 0.3 σ over 8000 samples — the score test sees it and the search goes on
    sigma_q = sim.noise.q
    case = hidden_case(sim, [fx.create("sensor_offset", offset=0.3 * sigma_q)], bench_excitation(16.0), 16.0, seed=4)
    d = _run(plant, case.recording, experiment=None)
    assert d.nominal.rms()["q"] <= 1.05 * d.sigma["q"]  # the old rule would have stopped here
    assert d.effect_names == ["sensor_offset"], d.history
    assert d.final.theta["sensor_offset.offset"] == pytest.approx(0.3 * sigma_q, rel=0.35)
    stop = [h for h in d.history if h["step"] == "stop"][-1]
    assert "no structure left" in stop["reason"]


def test_stop_rule_does_not_invent_structure_on_clean_recordings(plant, sim):
    for seed in (31, 32):
        case = hidden_case(sim, [], bench_excitation(16.0), 16.0, seed=seed)
        d = _run(plant, case.recording, experiment=None)
        assert d.effect_names == [] and d.verdict == "explained", d.history


def test_symmetric_backlash_is_friction_and_no_bench_experiment_separates(plant, sim):
    # symmetric backlash c and joint friction F_c = k_s α c are the same play on this
    # quasi-static bench: ambiguous, the one-parameter friction in `effects`
    c = 3.4 * DEG
    exc = bench_excitation(16.0)
    case = hidden_case(sim, [fx.create("backlash", c_r=c, c_l=-c)], exc, 16.0, seed=7)
    d = _run(plant, case.recording)
    assert d.verdict == "ambiguous", d.history
    sets = [sorted(a.names) for a in d.alternatives]
    assert ["backlash"] in sets and ["coulomb_friction"] in sets
    assert d.effect_names == ["coulomb_friction"]  # most parsimonious
    ks, alpha = plant.model.actuator.rotational_stiffness, plant.model.actuator.alpha
    assert d.final.theta["coulomb_friction.torque"] == pytest.approx(ks * alpha * c, rel=0.03)
    # independently of the fits: the simulator's predictions of every alternative differ by
    # less than the margin on this recording
    t, phi = case.recording.t, case.recording["phi"]
    preds = [_sim_channels(plant.model, t, phi, a.fit.effects()) for a in d.alternatives]
    for a in preds[1:]:
        assert _separation(preds[0], a, d.sigma) < SETTINGS.bic_margin
    out = to_json(d)
    assert out["verdict"] == "ambiguous" and len(out["alternatives"]) == len(d.alternatives)
    assert out["effects"][0]["name"] == "coulomb_friction"
    text = summary(d)
    assert "cannot tell them apart" in text and "no experiment within the bench limits" in text
    p = d.proposal
    assert p is not None and not p.separates and p.tried == len(candidates(BENCH))
    assert max(p.refit.values()) < SETTINGS.bic_margin
    assert max(p.largest.values()) < SETTINGS.bic_margin  # on every candidate tried
    # the alternatives stay equivalent on excitations the search did not try (the friction
    # refitted to each): a chirp to 4 Hz and a slow growing sine
    from exo_opt.diagnosis.experiment import refit_separation

    fr = next(a.fit for a in d.alternatives if a.names == ["coulomb_friction"])
    bl = next(a.fit for a in d.alternatives if a.names == ["backlash"])
    for other in (Chirp(50 * DEG, 0.2, 4.0, 8.0), GrowingSine(0.3, 5 * DEG, 55 * DEG, 8.0)):
        tt = np.arange(0, 8.0, 0.002)
        rec = Recording({"t": tt, "phi": other(tt)})
        assert refit_separation(plant, rec, bl, fr, d.sigma, SETTINGS.fit) < SETTINGS.bic_margin
    # what would decide: a spring-deflection sensor or a pulley encoder sees the difference
    assert max(min(per.values()) for per in p.sensors.values()) > 100 * SETTINGS.bic_margin
    assert "a sensor of" in text


def test_delay_or_friction_on_a_slow_triangle_and_the_experiment_that_separates_them(plant):
    # slow constant-speed triangle with two reversals: a delay T and a friction band
    # F_c = k_s α v T shift the joint alike; the proposed experiment separates them, and a
    # recording of it (simulated with the hidden delay) names the delay alone
    sim = Simulator(plant.model, noise=NoiseSettings(motor_encoder_bits=None))
    t = np.arange(0, 16, 0.002)
    A, v = 0.3, 0.1
    tri = A * (1 - 4 * np.abs((t * v / (4 * A)) % 1.0 - 0.5))
    hidden = [fx.create("time_delay", delay=0.01)]
    rec = sim.simulate(Sampled(t, tri), t=t, effects=hidden, seed=3)
    d = _run(plant, rec)
    assert d.verdict == "ambiguous", d.history
    sets = [sorted(a.names) for a in d.alternatives]
    assert ["time_delay"] in sets and ["coulomb_friction"] in sets
    p = d.proposal
    key = next(k for k in p.separates if set(k.split(" vs ")) == {"time_delay", "coulomb_friction"})
    assert p.refit[key] >= SETTINGS.bic_margin
    phi_new = p.recording["phi"]
    assert np.max(np.abs(phi_new)) <= BENCH.input_max + 1e-12
    assert np.max(np.abs(np.diff(phi_new))) / 0.002 <= BENCH.rate_max * 1.001
    assert "what would decide" in summary(d)
    # verify by simulation: record the proposed experiment with the hidden effect
    t2 = p.recording.t
    rec2 = sim.simulate(Sampled(t2, phi_new), t=t2, effects=hidden, seed=4)
    d2 = _run(plant, rec2, experiment=None)
    assert d2.effect_names == ["time_delay"], d2.history
    assert ["coulomb_friction"] not in [sorted(a.names) for a in d2.alternatives], d2.history


def test_experiment_limits_from_the_problem_file(tmp_path, capsys):
    from exo_opt.cli import main
    from exo_opt.diagnosis.experiment import space_from_table

    from conftest import PROBLEMS

    rec = Recording({"t": np.arange(100) * 0.002, "phi": 0.2 * np.sin(np.arange(100) * 0.01),
                     "q": np.zeros(100), "tau": np.zeros(100)})
    plant = SEAPlant.from_system(System.from_urdf(URDF / "sea_testbed.urdf"))
    sp = space_from_table({"input_max": 1.0, "rate_max": 10.0}, plant, rec, "p.toml")
    assert (sp.input_max, sp.rate_max, sp.sample_rate) == (1.0, 10.0, pytest.approx(500.0))
    assert sp.duration_max == pytest.approx(0.2)  # not given: what the recording did
    for c in candidates(sp.widened()):  # every candidate respects its limits
        assert abs(c.offset) + c.amplitude <= 3.0 + 1e-12 and c.peak_rate() <= 30.0 * (1 + 1e-12)
    bad = tmp_path / "p.toml"
    bad.write_text((PROBLEMS / "sea_testbed_diagnosis.toml").read_text().replace(
        'model = "../urdf/', f'model = "{URDF}/').replace("rate_max = 10.0", "rate_maxx = 10.0"))
    assert main(["diagnose", str(bad), "--data", "x.csv", "--out", str(tmp_path / "o")]) != 0
    err = capsys.readouterr().err.strip()
    assert "unknown key 'rate_maxx'" in err and len(err.splitlines()) == 1


def test_study_example_runs_on_clean_recordings():
    import importlib.util

    from conftest import URDF as _U

    path = _U.parent / "examples" / "study_diagnosis_ambiguity.py"
    spec = importlib.util.spec_from_file_location("study_diagnosis_ambiguity", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = mod.run_clean(2, duration=8.0)
    assert out["n"] == 2 and out["false"] == 0 and 0.7 < out["upper95"] < 0.8  # (1 − 0.05^(1/2))


def test_a_competitor_with_an_idle_effect_is_not_an_equal_explanation(plant, sim):
    # backlash alone, recorded by the simulator; backlash + a q offset of σ_q·√(2/N) (it moves
    # the predictions by S ≈ 2) explains it as well in χ² and predictions, but the offset does
    # nothing: switching it off moves them by far less than the activity threshold, so the set
    # fails only "effect without influence". A set that fails the likelihood test first is
    # not simulated once more per effect (activity left empty).
    from exo_opt.diagnosis.competitors import assess
    from exo_opt.diagnosis.fitting import Fitter
    from exo_opt.diagnosis.search import noise_floor

    case = hidden_case(sim, [fx.create("backlash", c_r=2 * DEG, c_l=-2.5 * DEG)], bench_excitation(16.0), 16.0,
                       seed=6)
    rec = Recording(case.recording.columns)
    sig = noise_floor(plant, rec)
    f = Fitter(plant, rec, sig, FitSettings(fit_samples=1000))
    best = f.fit(["backlash"], {}, also_from=["backlash"])
    tiny = sim.noise.q * np.sqrt(2.0 / len(rec))
    idle = f.evaluate(["backlash", "sensor_offset"], {**best.theta, "sensor_offset.offset": tiny})
    a = assess(plant, f, best, idle, sig, 10.0, 1.3, 100.0)
    assert a.failed == ["effect without influence: sensor_offset"] and not a.equal
    assert 0.5 < a.activity["sensor_offset"] < 10.0 and a.activity["backlash"] > 1e3
    assert a.separation == pytest.approx(a.activity["sensor_offset"], rel=1e-9)  # the same two predictions
    own = assess(plant, f, best, best, sig, 10.0, 1.3, 100.0)
    assert own.equal and own.activity["backlash"] > 100.0
    nothing = f.fit([], {})
    worse = assess(plant, f, best, f.fit(["sensor_offset"], {}), sig, 10.0, 1.3, 100.0)
    assert "likelihood differs by more than the margin" in worse.failed and worse.activity == {}
    assert nothing.chi2 > best.chi2
