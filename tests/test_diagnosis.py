"""Model doctor on recordings with hidden effects (the project's own generator, fixed seeds).

Short recordings (16 s at 500 Hz: growing sine then chirp, the bench protocol compressed)
and a 1000-row fitting copy keep the CPU modest; the full studies are in the bench
(``exo-opt bench``, cases ``diagnosis_*``). Tolerances on recovered parameters are stated
per effect in RECOVERY (relative, or absolute where the parameter is small).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from exo_opt import effects as fx
from exo_opt.diagnosis import DiagnosisSettings, FitSettings, Workflow, diagnose
from exo_opt.diagnosis.cases import bench_excitation, hidden_case
from exo_opt.diagnosis.fitting import Fitter
from exo_opt.diagnosis.report import summary, to_json
from exo_opt.diagnosis.search import noise_floor
from exo_opt.diagnosis.signatures import count_reversals
from exo_opt.errors import DataError
from exo_opt.signals.excitation import Sampled
from exo_opt.diagnosis.plant import Recording
from exo_opt.actuators.simulation import Simulator

from sea_fixtures import plant, sim  # noqa: F401  (fixtures)

SETTINGS = DiagnosisSettings(fit=FitSettings(fit_samples=1000))
EXC = bench_excitation(16.0)
DEG = np.pi / 180
# (relative tolerance, absolute tolerance) per parameter [SI]
RECOVERY = {"backlash.c_r": (0.08, 0.2 * DEG), "backlash.c_l": (0.08, 0.2 * DEG),
            "coulomb_friction.torque": (0.08, 5e-4), "time_delay.delay": (0.15, 1e-3),
            "sensor_offset.offset": (0.05, 0.05 * DEG), "series_compliance.fraction": (0.08, 0.005),
            "spring_nonlinearity.beta": (0.15, 0.05)}


def _case(sim, effects, seed=1, exc=EXC):
    return hidden_case(sim, effects, exc, exc.duration, seed=seed)


def _check_recovery(d, truth):
    for name, vals in truth.items():
        for p, v in vals.items():
            rel, ab = RECOVERY[f"{name}.{p}"]
            est = d.final.theta[f"{name}.{p}"]
            assert abs(est - v) <= max(rel * abs(v), ab), (name, p, est, v)


def _honest(d, names):
    """The exact hidden set is named; ``ambiguous`` only with the hidden set among the
    alternatives and alternatives that really are equivalent on this recording (their
    simulated predictions differ by less than the ambiguity margin in noise units).

    On this bench a backlash is never alone: plays compose, so backlash + joint friction
    is a wider backlash, and a symmetric one is the friction (docs/diagnosis.md) — the
    doctor now says so instead of answering "explained" with one of them."""
    assert sorted(d.effect_names) == sorted(names), d.history
    if d.verdict == "explained":
        return
    assert d.verdict == "ambiguous", d.history
    assert sorted(names) in [sorted(a.names) for a in d.alternatives]
    t, phi = d.recording.t, d.recording["phi"]
    preds = [d.plant.model.outputs(t, Sampled(t, phi), a.fit.effects()) for a in d.alternatives]
    for p in preds[1:]:
        sep = sum(float(np.sum(((p[c] - preds[0][c]) / d.sigma[c]) ** 2)) for c in ("q", "tau"))
        assert sep < SETTINGS.bic_margin


def _check_gap(d):
    for c, s in d.sigma.items():
        assert d.final.rms()[c] <= 1.3 * s
    assert any(d.nominal.rms()[c] > 2 * d.final.rms()[c] for c in d.sigma)


def test_clean_recording_names_no_effect(plant, sim):
    d = diagnose(plant, _case(sim, [], seed=3).recording, settings=SETTINGS)
    assert d.effect_names == [] and d.verdict == "explained"
    out = to_json(d)
    assert out["effects"] == [] and set(out["rms_before"]) == {"q", "tau"}
    assert out["noise_floor"]["q"] == pytest.approx(0.05 * DEG, rel=0.1)
    assert out["noise_floor"]["tau"] == pytest.approx(1e-3, rel=0.1)
    assert "nothing missing" in summary(d)


@pytest.mark.parametrize("effect", [
    fx.create("backlash", c_r=3.5 * DEG, c_l=-4.4 * DEG),
    fx.create("coulomb_friction", torque=0.015),
    fx.create("time_delay", delay=0.008),
    fx.create("sensor_offset", offset=2.5 * DEG),
    fx.create("series_compliance", fraction=0.15),
    fx.create("spring_nonlinearity", beta=0.8),
], ids=lambda e: e.name)
def test_single_large_effect_is_named_and_recovered(plant, sim, effect):
    case = _case(sim, [effect], seed=11)
    d = diagnose(plant, case.recording, settings=SETTINGS)
    _honest(d, [effect.name])
    _check_recovery(d, case.truth)
    _check_gap(d)
    ev = d.evidence[effect.name]
    assert ev.accepted and ev.delta_bic < -10 and ev.heldout_gain > 10 and ev.interval_excludes_off
    assert ev.signature_after < ev.signature_before


@pytest.mark.parametrize("effect", [
    fx.create("backlash", c_r=1.0 * DEG, c_l=-1.1 * DEG),
    fx.create("sensor_offset", offset=0.5 * DEG),
], ids=lambda e: e.name)
def test_single_small_effect_is_named(plant, sim, effect):
    case = _case(sim, [effect], seed=5)
    d = diagnose(plant, case.recording, settings=SETTINGS)
    _honest(d, [effect.name])
    _check_gap(d)


@pytest.mark.parametrize("effects", [
    [fx.create("backlash", c_r=3.0 * DEG, c_l=-3.6 * DEG), fx.create("time_delay", delay=0.01)],
    [fx.create("sensor_offset", offset=-2.0 * DEG), fx.create("series_compliance", fraction=0.12)],
], ids=lambda es: "+".join(e.name for e in es))
def test_pairs_are_named(plant, sim, effects):
    case = _case(sim, effects, seed=21)
    d = diagnose(plant, case.recording, settings=SETTINGS)
    _honest(d, [e.name for e in effects])
    _check_recovery(d, case.truth)
    _check_gap(d)


def test_partly_cancelling_pair_is_added_together(plant, sim):
    # a series compliance (softer) and a stiffening spring partly cancel: neither passes alone
    # (the compliance alone does not even lower BIC), the joint step names both
    effects = [fx.create("series_compliance", fraction=0.12), fx.create("spring_nonlinearity", beta=1.0)]
    case = _case(sim, effects, seed=21)
    d = diagnose(plant, case.recording, settings=SETTINGS)
    assert sorted(d.effect_names) == ["series_compliance", "spring_nonlinearity"], d.history
    assert any(h["step"] == "try pair" and h["accepted"] for h in d.history)
    _check_recovery(d, case.truth)
    _check_gap(d)


def test_score_statistic_points_at_the_hidden_effect(plant, sim):
    rec = _case(sim, [fx.create("sensor_offset", offset=1.0 * DEG)], seed=2).recording
    f = Fitter(plant, rec, noise_floor(plant, rec), FitSettings(fit_samples=800))
    nominal = f.fit([])
    lm = {c: f.score(nominal, c)[0] for c in ("sensor_offset", "series_compliance", "time_delay")}
    assert lm["sensor_offset"] > 100 * max(lm["series_compliance"], lm["time_delay"], 1.0)


def test_score_statistic_sees_a_large_memory_effect(plant, sim):
    # backlash 4.5 deg: the residual is far from linear in c at "off", yet the score (taken
    # just inside the physical range, with the variance left after the step) ranks it first
    rec = _case(sim, [fx.create("backlash", c_r=4.5 * DEG, c_l=-4.5 * DEG)], seed=2).recording
    f = Fitter(plant, rec, noise_floor(plant, rec), FitSettings(fit_samples=800))
    nominal = f.fit([])
    lm = f.screen(plant.candidates, nominal)
    assert max(lm, key=lambda c: lm[c][0]) in ("backlash", "coulomb_friction")
    assert lm["backlash"][0] > 100 and lm["sensor_offset"][0] < 0.1 * lm["backlash"][0]


def test_smooth_chain_matches_exact_simulation_on_the_fitting_rows(plant, sim):
    import casadi as ca

    rec = _case(sim, [], seed=4).recording
    f = Fitter(plant, rec, noise_floor(plant, rec), FitSettings(fit_samples=800))
    full = Fitter(dataclasses.replace(plant, delay_window=None), rec, noise_floor(plant, rec), FitSettings(fit_samples=800))
    names = ["time_delay", "backlash", "sensor_offset", "series_compliance"]
    cp, base = f.copy(names), f.copy(["backlash"])  # the delay's rows after each turning point
    assert base.n < cp.n < 2 * 800 and set(base.rows) < set(cp.rows)
    assert np.sum(cp.weights ** 2) == pytest.approx(cp.n)
    theta = np.array([0.0063, 2.0 * DEG, -2.5 * DEG, 1.5 * DEG, 0.1])
    late = np.array([0.0163, 2.0 * DEG, -2.5 * DEG, 1.5 * DEG, 0.1])
    # delay windows of 6 samples of 2 ms: "off" and 6.3 ms in the first (0 … 12 ms), 16.3 ms
    # (8.15 samples) in the one centred on 8 samples (10 … 22 ms)
    assert (f.window(names, {}), f.window(names, theta), f.window(names, late)) == (0, 0, 5)
    # the exact simulation runs at the full rate; the smooth chain only on the kept rows: in
    # each delay's window (its own rows and lags), and with the whole delay range at once
    for m, th in ((f.model(names), theta), (f.model(names, 5), late), (full.model(names), theta),
                  (full.model(names), late)):
        Y, _ = m.symbolic(ca.DM(th), None, None, None)
        assert np.allclose(np.array(ca.DM(Y)), m.predict(th), atol=3e-5)
    # a window leaves out the rows only other delays need, and continues its interpolation
    # linearly beyond its ends (16.3 ms is 2.15 samples past the first window)
    assert f.copy(names, 5).n < full.copy(names).n
    Y, _ = f.model(names).symbolic(ca.DM(late), None, None, None)
    assert not np.allclose(np.array(ca.DM(Y)), f.model(names).predict(late), atol=3e-5)


def test_quadrature_weights_represent_the_whole_recording():
    from exo_opt.diagnosis.fitting import quadrature_weights

    rows = np.array([0, 10, 11, 12, 20, 30])
    w2 = quadrature_weights(rows, 40) ** 2 * 40 / rows.size  # samples each row stands for
    assert np.allclose(w2, [5, 5.5, 1, 4.5, 9, 15]) and w2.sum() == pytest.approx(40)


def test_unseparable_excitation_gives_ambiguous(plant):
    # slow constant-speed triangle with two reversals: a delay T and a friction band
    # F_c = k_s α v T both shift the joint by a constant against the direction of motion; they
    # differ only in the 2T after each reversal, which two reversals at this noise cannot show
    from exo_opt.actuators.simulation import NoiseSettings

    sim = Simulator(plant.model, noise=NoiseSettings(motor_encoder_bits=None))
    t = np.arange(0, 16, 0.002)
    A, v = 0.3, 0.1
    tri = A * (1 - 4 * np.abs((t * v / (4 * A)) % 1.0 - 0.5))
    rec = sim.simulate(Sampled(t, tri), t=t, effects=[fx.create("time_delay", delay=0.01)], seed=3)
    d = diagnose(plant, Recording(rec.columns), settings=SETTINGS)
    assert d.verdict == "ambiguous"
    pairs = {frozenset((e, c)) for e, c, _ in d.ambiguous}
    assert frozenset(("time_delay", "coulomb_friction")) in pairs
    assert "ambiguous" in summary(d)
    out = to_json(d)
    assert out["verdict"] == "ambiguous" and any("ambiguous_with" in e for e in out["effects"])


def test_separable_triangle_names_the_delay(plant, sim):
    # the same kind of excitation with many reversals separates them: the delay is named
    t = np.arange(0, 16, 0.002)
    A, v = 0.3, 0.3
    tri = A * (1 - 4 * np.abs((t * v / (4 * A)) % 1.0 - 0.5))
    rec = sim.simulate(Sampled(t, tri), t=t, effects=[fx.create("time_delay", delay=0.006)], seed=3)
    d = diagnose(plant, Recording(rec.columns), settings=SETTINGS)
    assert d.effect_names == ["time_delay"] and d.verdict == "explained", d.history
    assert d.final.theta["time_delay.delay"] == pytest.approx(0.006, abs=1e-3)


def test_recording_without_reversals_reports_untested_candidates(plant, sim):
    t = np.arange(0, 6, 0.002)
    ramp = -0.8 + 0.25 * t  # monotone: no reversal
    rec = sim.simulate(Sampled(t, ramp), t=t, effects=[], seed=1)
    d = diagnose(plant, rec, settings=SETTINGS)
    assert "no reversals" in d.untested["backlash"] and "no reversals" in d.untested["coulomb_friction"]
    assert count_reversals(ramp, 0.002) == 0
    assert {u["name"] for u in to_json(d)["untested"]} >= {"backlash", "coulomb_friction"}


def test_slow_small_excitation_cannot_test_a_delay(plant, sim):
    t = np.arange(0, 20, 0.002)
    slow = 0.01 * np.sin(2 * np.pi * 0.03 * t)  # 0.6 deg at 0.03 Hz: a lag costs nothing
    rec = sim.simulate(Sampled(t, slow), t=t, effects=[], seed=1)
    d = diagnose(plant, rec, settings=SETTINGS)
    assert "frequency content" in d.untested["time_delay"]
    assert "load range" in d.untested["spring_nonlinearity"]


def test_too_short_recording_tests_nothing(plant, sim):
    rec = _case(sim, [fx.create("backlash", c_r=0.05, c_l=-0.05)], seed=1).recording.slice_time(0, 0.2)
    d = diagnose(plant, rec, settings=SETTINGS)
    assert d.effect_names == [] and set(d.untested) == set(plant.candidates)
    assert all("too short" in r for r in d.untested.values())
    assert d.verdict == "unexplained"


def _rec(**cols):
    return Recording(cols, source="bad.csv")


@pytest.mark.parametrize("mutate,match", [
    (lambda c: c.pop("tau"), "missing column"),
    (lambda c: c["q"].__setitem__(7, np.nan), "non-finite value"),
    (lambda c: c["t"].__setitem__(slice(50, None), c["t"][50:] + 0.01), "not uniform"),
])
def test_bad_recordings_are_clear_errors(plant, sim, mutate, match):
    rec = _case(sim, [], seed=1).recording
    cols = {k: v.copy() for k, v in rec.columns.items()}
    mutate(cols)
    with pytest.raises(DataError, match=match):
        Workflow(plant, _rec(**cols), settings=SETTINGS).run()


def test_unknown_candidate_is_rejected(plant):
    from exo_opt.errors import UnknownName

    with pytest.raises(UnknownName, match="valid: backlash"):
        Workflow(plant, _rec(t=np.arange(10.0), phi=np.zeros(10), q=np.zeros(10), tau=np.zeros(10)),
                 candidates=["backlashh"])
