"""Two effects that hide each other (a series compliance softens, a stiffening spring
stiffens) and the refits of the experiment proposal (exo_opt.diagnosis.search /
.experiment / .fitting).

Recordings come from the simulator (:class:`exo_opt.actuators.simulation.Simulator`), never from
the fitting code.
"""

from __future__ import annotations

import numpy as np
import pytest

from exo_opt import effects as fx
from exo_opt.diagnosis import DiagnosisSettings, FitSettings, Workflow
from exo_opt.diagnosis.cases import bench_excitation, hidden_case
from exo_opt.diagnosis.experiment import Candidate, ExperimentSpace, Refits, recording_of, screen_duration
from exo_opt.diagnosis.fitting import Fitter
from exo_opt.diagnosis.plant import Recording
from exo_opt.diagnosis.search import noise_floor
from exo_opt.errors import DataError

from sea_fixtures import plant, sim  # noqa: F401  (fixtures)

SETTINGS = DiagnosisSettings(fit=FitSettings(fit_samples=1000))
DEG = np.pi / 180


def test_large_compliance_with_a_stiffening_spring_is_named(plant, sim):
    # the study's series_compliance + spring_nonlinearity case (large: fraction 0.2, β 1):
    # at the nominal model only the compliance has a significant score (the stiffening
    # spring cancels part of it); the compliance alone fails its held-out test; once it is
    # in, the spring's score is large, and the pair passes
    hidden = {"series_compliance": {"fraction": 0.2}, "spring_nonlinearity": {"beta": 1.0}}
    effs = [fx.create(n, **v) for n, v in hidden.items()]
    case = hidden_case(sim, effs, bench_excitation(20.0), 20.0, seed=129)
    d = Workflow(plant, Recording(case.recording.columns), settings=SETTINGS).run()
    assert d.scores[0]["scores"][0]["effect"] == "series_compliance"
    sig0 = {s["effect"]: s["p"] for s in d.scores[0]["scores"]}
    assert sig0["spring_nonlinearity"] > SETTINGS.score_alpha  # masked at the nominal model
    masked = [h for h in d.history if h["step"] == "masked partners"]
    assert masked and masked[0]["partners"][0]["effect"] == "spring_nonlinearity"
    assert d.verdict == "explained" and sorted(d.effect_names) == sorted(hidden), d.history
    assert d.final.theta["series_compliance.fraction"] == pytest.approx(0.2, abs=0.02)
    assert d.final.theta["spring_nonlinearity.beta"] == pytest.approx(1.0, abs=0.15)
    for c in ("q", "tau"):
        assert d.final.rms()[c] <= SETTINGS.explained_ratio * d.sigma[c]


def test_a_single_effect_is_not_paired(plant, sim):
    # a large compliance alone passes by itself: no pair is tried, nothing is added
    case = hidden_case(sim, [fx.create("series_compliance", fraction=0.2)], bench_excitation(20.0), 20.0, seed=9)
    d = Workflow(plant, Recording(case.recording.columns), settings=SETTINGS).run()
    assert d.effect_names == ["series_compliance"], d.history
    assert not [h for h in d.history if h["step"] in ("masked partners", "try pair")]
    assert d.final.theta["series_compliance.fraction"] == pytest.approx(0.2, abs=0.02)


def _prediction(plant, rec, effects, name):
    out = plant.simulate(rec, effects)
    return Recording({**rec.columns, **{c: out[c] for c in plant.channels}}, name)


def test_fitter_moved_to_another_recording_fits_as_a_new_one(plant):
    space = ExperimentSpace(input_max=60 * DEG, rate_max=10.0, duration_max=12.0, sample_rate=500.0)
    rec = recording_of(plant, Candidate("triangle", 0.0, 0.5, 0.4, 12.0), space)
    sigma = {"q": 1e-3, "tau": 1e-3}
    a = _prediction(plant, rec, [fx.create("coulomb_friction", torque=0.02)], "friction")
    b = _prediction(plant, rec, [fx.create("coulomb_friction", torque=0.05)], "more friction")
    first = Fitter(plant, a, sigma, SETTINGS.fit, universe=["coulomb_friction"])
    fa = first.fit(["coulomb_friction"], evaluate=False)
    moved = first.with_recording(b)
    fb = moved.fit(["coulomb_friction"], evaluate=False)
    assert moved.setup_time == 0.0  # nothing set up again
    fresh = Fitter(plant, b, sigma, SETTINGS.fit, universe=["coulomb_friction"]).fit(["coulomb_friction"],
                                                                                       evaluate=False)
    assert fb.theta["coulomb_friction.torque"] == pytest.approx(fresh.theta["coulomb_friction.torque"], rel=1e-9)
    assert fa.theta["coulomb_friction.torque"] == pytest.approx(0.02, rel=0.02)
    assert fb.theta["coulomb_friction.torque"] == pytest.approx(0.05, rel=0.02)
    # the first fitter still fits its own recording
    again = first.fit(["coulomb_friction"], evaluate=False)
    assert again.theta["coulomb_friction.torque"] == pytest.approx(fa.theta["coulomb_friction.torque"], rel=1e-9)
    other = recording_of(plant, Candidate("sine", 0.0, 0.5, 0.3, 12.0), space)
    with pytest.raises(DataError):
        first.with_recording(_prediction(plant, other, [], "other experiment"))


def test_refit_bound_is_an_upper_bound_and_decides_only_below_the_margin(plant, sim):
    # two fitted alternatives from a recording, refitted to each other's predictions on a
    # proposed experiment: the short bound S+ is never below the full refit S* (both exact
    # full-rate χ² of some θ_B, S* the minimum), and above the margin the full refit runs
    case = hidden_case(sim, [fx.create("time_delay", delay=0.01)], bench_excitation(16.0), 16.0, seed=3)
    rec = Recording(case.recording.columns)
    sigma = noise_floor(plant, rec)
    fitter = Fitter(plant, rec, sigma, SETTINGS.fit, universe=["time_delay", "coulomb_friction"])
    delay = fitter.fit(["time_delay"], also_from=["time_delay"])
    friction = fitter.fit(["coulomb_friction"], also_from=["coulomb_friction"])
    space = ExperimentSpace(input_max=60 * DEG, rate_max=10.0, duration_max=14.0, sample_rate=500.0)
    cand = Candidate("triangle", 0.0, 0.5, 1.0, 14.0)
    erec = recording_of(plant, cand, space)
    short = recording_of(plant, cand, space, screen_duration(cand))
    bounded = Refits(plant, erec, sigma, SETTINGS.fit, short)
    exact = Refits(plant, erec, sigma, SETTINGS.fit)
    s_full = exact.chi2(delay, friction)
    s_big = bounded.chi2(delay, friction, margin=1e12)   # bound below: returned as is
    s_small = bounded.chi2(delay, friction, margin=1e-9)  # bound above: the full refit decides
    assert bounded.full_refits == 1
    assert s_big >= s_full * (1 - 1e-6)
    assert s_small == pytest.approx(min(s_big, s_full), rel=1e-9)
    assert s_full > SETTINGS.bic_margin  # a triangle at 1 Hz does separate a delay from a friction band


def _fresh_plant():
    """A plant of its own (no effect models built yet)."""
    from exo_opt import System
    from exo_opt.diagnosis import SEAPlant

    from conftest import URDF

    return SEAPlant.from_system(System.from_urdf(URDF / "sea_testbed.urdf"))


def test_effect_models_are_built_once_and_reused_across_recordings():
    # two recordings of one protocol (other noise): a plant that has diagnosed the first sets
    # up no effect model for the second, and its answer equals a fresh plant's on it
    from exo_opt.actuators.simulation import Simulator
    from exo_opt.diagnosis import diagnose

    settings = DiagnosisSettings(fit=FitSettings(fit_samples=600))
    exc = bench_excitation(12.0)
    warm = _fresh_plant()
    simulator = Simulator(warm.model)
    effs = [fx.create("backlash", c_r=np.radians(2.5), c_l=np.radians(-3.0))]
    rec_a = hidden_case(simulator, effs, exc, exc.duration, seed=31).recording
    rec_b = hidden_case(simulator, effs, exc, exc.duration, seed=32).recording
    first = diagnose(warm, rec_a, settings=settings)
    again = diagnose(warm, rec_b, settings=settings)
    alone = diagnose(_fresh_plant(), rec_b, settings=settings)
    assert first.timings["models_set_up"] > 0 and alone.timings["models_set_up"] > 0
    assert again.timings["models_set_up"] == 0
    assert again.effect_names == alone.effect_names == ["backlash"]
    assert again.final.theta.keys() == alone.final.theta.keys()
    for k, v in alone.final.theta.items():
        assert again.final.theta[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
        assert again.final.se[k] == pytest.approx(alone.final.se[k], rel=1e-6), k
    assert again.final.chi2 == pytest.approx(alone.final.chi2, rel=1e-12)
    # another length of recording: new models (the data's shape is part of the key)
    short = hidden_case(simulator, effs, bench_excitation(8.0), 8.0, seed=33).recording
    assert diagnose(warm, short, settings=settings).timings["models_set_up"] > 0


def test_problem_rebinding_rejects_another_model_or_other_channels():
    from exo_opt.actuators.simulation import Simulator
    from exo_opt.calibration import Channel
    from exo_opt.errors import ProblemError

    own = _fresh_plant()
    exc = bench_excitation(8.0)
    rec = hidden_case(Simulator(own.model), [], exc, exc.duration, seed=3).recording
    f = Fitter(own, rec, noise_floor(own, rec), FitSettings(fit_samples=400))
    pr = f.problem(["backlash"])
    with pytest.raises(ProblemError, match="parameters differ"):
        pr.with_data(pr.data, model=f.model(["sensor_offset"]))
    with pytest.raises(ProblemError, match="outputs and uses"):
        pr.with_data(pr.data, channels=[Channel("tau", sigma=1.0)])


@pytest.mark.parametrize("delay", [0.0041, 0.0171])
def test_a_delay_fitted_in_windows_matches_the_whole_range_fit(plant, sim, delay):
    # the windowed fit (rows and lags of 6 samples of delay around the current value, moved
    # when the solution leaves them) against the fit on every lag of the 30 ms range at once:
    # the same effect set from the same starts; the two use different fitting rows, so they
    # agree to a fraction of a standard error, not to the digit
    import dataclasses

    effs = [fx.create("backlash", c_r=2 * DEG, c_l=-2.5 * DEG), fx.create("time_delay", delay=delay)]
    rec = Recording(hidden_case(sim, effs, bench_excitation(16.0), 16.0, seed=5).recording.columns)
    sig = noise_floor(plant, rec)
    names = ["time_delay", "backlash"]
    win = Fitter(plant, rec, sig, FitSettings(fit_samples=1000))
    full = Fitter(dataclasses.replace(plant, delay_window=None), rec, sig, FitSettings(fit_samples=1000))
    a = win.fit(names, {}, also_from=["time_delay"])
    b = full.fit(names, {}, also_from=["time_delay"])
    assert full.n_solves == 2  # one solve per start
    # from "off" (window 0 … 12 ms) a 17 ms delay is reached by moving the window
    assert win.n_solves > 2 or delay < 0.012
    k0 = win.window(names, a.theta)
    assert k0 * win.dt <= a.theta["time_delay.delay"] <= (k0 + plant.delay_window) * win.dt
    assert a.theta["time_delay.delay"] == pytest.approx(delay, abs=5 * b.se["time_delay.delay"])
    for k in a.theta:
        assert abs(a.theta[k] - b.theta[k]) <= 1.0 * b.se[k], k
    assert abs(a.chi2 - b.chi2) <= 10.0 and a.chi2 / a.n < 1.1  # χ² per sample ≈ 1 at the noise floor


def test_the_doctor_answers_the_same_with_delay_windows_at_the_end_of_the_range(plant, sim):
    # a 27 ms delay sits in the last window (24 … 30 ms, k₀ = J − W): every window move of
    # the search must end there, and the diagnosis equals the whole-range plant's
    import dataclasses

    rec = Recording(hidden_case(sim, [fx.create("time_delay", delay=0.027)], bench_excitation(16.0), 16.0,
                                seed=7).recording.columns)
    a = Workflow(plant, rec, settings=SETTINGS).run()
    b = Workflow(dataclasses.replace(plant, delay_window=None), rec, settings=SETTINGS).run()
    assert a.effect_names == b.effect_names == ["time_delay"] and a.verdict == b.verdict == "explained"
    assert a.final.theta["time_delay.delay"] == pytest.approx(0.027, abs=3 * a.final.se["time_delay.delay"])
    assert a.final.theta["time_delay.delay"] == pytest.approx(b.final.theta["time_delay.delay"], rel=1e-6)
    assert a.final.chi2 == pytest.approx(b.final.chi2, rel=1e-6)


def test_gradient_terms_equal_the_sums_of_the_full_rate_scores(plant, sim):
    # Fitter.gradient (the interpolation's transpose and its tridiagonal Gram matrix) against
    # Fitter.scores (the Jacobian interpolated to every sample, then summed): two
    # constructions of Σ_t s_t and JᵀJ; a wrong weight or segment shows far above rounding
    effs = [fx.create("backlash", c_r=2 * DEG, c_l=-2.5 * DEG), fx.create("time_delay", delay=0.006)]
    rec = Recording(hidden_case(sim, effs, bench_excitation(16.0), 16.0, seed=5).recording.columns)
    for names in (["backlash"], ["time_delay", "backlash"], ["time_delay", "backlash", "coulomb_friction"]):
        f = Fitter(plant, rec, noise_floor(plant, rec), FitSettings(fit_samples=1000))
        fit = f.fit(names, {}, also_from=names[:1])
        g, JtJ = f.gradient(fit)
        assert not f._scores  # nothing N × p was built
        S, JtJ_s, _ = f.scores(fit)
        np.testing.assert_allclose(g, S.sum(axis=0), rtol=1e-9, atol=1e-9 * np.max(np.abs(S.sum(axis=0))))
        np.testing.assert_allclose(JtJ, JtJ_s, rtol=1e-9, atol=1e-12 * np.max(np.abs(JtJ_s)))
        assert np.all(np.abs(g) > 0) and np.all(np.diag(JtJ) > 0)


def test_interpolation_transpose_is_the_adjoint_of_np_interp():
    # <M v, r> = <v, Mᵀ r> for random v, r, with rows that start after 0 and end before n
    # (np.interp holds the ends) and the Gram matrix (Mv)ᵀ(Mw)
    from exo_opt.diagnosis.fitting import FittingCopy

    rng = np.random.default_rng(3)
    n = 500
    rows = np.unique(np.concatenate([[7, 480], rng.choice(np.arange(8, 480), 60, replace=False)]))
    cp = FittingCopy(rows, np.ones(rows.size), np.ones(rows.size, dtype=bool), None)
    t = np.arange(n, dtype=float)
    V = rng.standard_normal((rows.size, 3))
    MV = np.column_stack([np.interp(t, rows, V[:, k]) for k in range(3)])
    r = rng.standard_normal(n)
    np.testing.assert_allclose(V.T @ cp.interpolate_transposed(r), MV.T @ r, rtol=1e-12)
    np.testing.assert_allclose(cp.interpolated_gram(V, n), MV.T @ MV, rtol=1e-12)
