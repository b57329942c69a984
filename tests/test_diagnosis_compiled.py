"""The doctor's effect models generated as C (``FitSettings.compile``): the MX template of the
SEA chain, the ``lm`` functions compiled by the calibration engine
(:func:`exo_opt.calibration.compiled_nlp.compiled_lm`), their fallbacks and their bad input.

The reference is the same fit on CasADi's virtual machine from the expanded SX template —
another construction of the same chain (SX expansion against MX maps and scans turned into
loops of C) — and the exact simulation the recordings come from.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from exo_opt import effects as fx
from exo_opt.calibration import compiled_nlp
from exo_opt.model import compiled as cc
from exo_opt.diagnosis import DiagnosisSettings, FitSettings, Workflow
from exo_opt.diagnosis.cases import bench_excitation, hidden_case
from exo_opt.diagnosis.fitting import Fitter
from exo_opt.diagnosis.plant import Recording
from exo_opt.diagnosis.search import noise_floor
from exo_opt.errors import CompilationError, InvalidValue
from exo_opt.model.compiled import find_compiler

from sea_fixtures import plant, sim  # noqa: F401  (fixtures)

DEG = np.pi / 180
NAMES = ["time_delay", "backlash"]
needs_cc = pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")


@pytest.fixture(scope="module")
def rec(sim):
    effs = [fx.create("backlash", c_r=2 * DEG, c_l=-2.5 * DEG), fx.create("time_delay", delay=0.0063)]
    return Recording(hidden_case(sim, effs, bench_excitation(8.0), 8.0, seed=21).recording.columns)


def _fitter(plant, rec, compile_):
    # a plant of its own: the built effect models are kept on the plant, per settings
    own = dataclasses.replace(plant)
    return Fitter(own, rec, noise_floor(own, rec), FitSettings(fit_samples=600, compile=compile_))


@needs_cc
def test_a_compiled_fit_equals_the_virtual_machine_fit(plant, rec):
    vm, c = _fitter(plant, rec, False), _fitter(plant, rec, True)
    a = vm.fit(NAMES, {}, also_from=["time_delay"])
    b = c.fit(NAMES, {}, also_from=["time_delay"])
    w = c.window(NAMES, b.theta)
    assert c.problem(NAMES, w).compiled and not vm.problem(NAMES, vm.window(NAMES, a.theta)).compiled
    assert c.model(NAMES, w).symbol == "MX" and vm.model(NAMES).symbol == "SX"
    for k in a.theta:
        assert b.theta[k] == pytest.approx(a.theta[k], rel=1e-7, abs=1e-12), k
    assert b.chi2 == pytest.approx(a.chi2, rel=1e-9)
    assert b.theta["time_delay.delay"] == pytest.approx(0.0063, abs=4 * a.se["time_delay.delay"])
    # the residual Jacobian the standard errors and score tests read: same to rounding
    th = np.array([b.theta[k] for k in c.active(NAMES)])
    Ja, Jb = vm._weighted_jacobian(NAMES, th), c._weighted_jacobian(NAMES, th)
    np.testing.assert_allclose(Jb, Ja, rtol=1e-8, atol=1e-10 * np.max(np.abs(Ja)))
    for k in a.se:
        assert b.se[k] == pytest.approx(a.se[k], rel=1e-6), k


@needs_cc
def test_the_compiled_doctor_answers_as_the_virtual_machine(plant, rec):
    S = DiagnosisSettings(fit=FitSettings(fit_samples=600))
    a = Workflow(dataclasses.replace(plant), rec, settings=S).run()
    b = Workflow(dataclasses.replace(plant), rec,
                 settings=dataclasses.replace(S, fit=FitSettings(fit_samples=600, compile=True))).run()
    assert b.effect_names == a.effect_names and b.verdict == a.verdict
    assert "backlash" in b.effect_names and "time_delay" in b.effect_names
    alternatives = [sorted(sorted(x.names) for x in d.alternatives) for d in (a, b)]
    assert alternatives[0] == alternatives[1]
    for k in a.final.theta:
        assert b.final.theta[k] == pytest.approx(a.final.theta[k], rel=1e-6), k
    assert b.final.chi2 == pytest.approx(a.final.chi2, rel=1e-8)


def test_without_a_compiler_the_models_stay_on_the_virtual_machine(plant, rec, monkeypatch):
    monkeypatch.setattr(cc, "_compiler", lambda cc_env, path: None)  # no C compiler on the machine
    f = _fitter(plant, rec, True)
    fit = f.fit(["backlash"], {})
    assert f.model(["backlash"]).symbol == "SX" and not f.problem(["backlash"]).compiled
    assert np.isfinite(fit.chi2)


@needs_cc
def test_a_failed_compilation_warns_and_fits_on_the_virtual_machine(plant, rec, monkeypatch):
    def broken(rj, gn, on_build=None):
        raise CompilationError(["cc"], "simulated compiler failure")

    monkeypatch.setattr(compiled_nlp, "compiled_lm", broken)
    f, ref = _fitter(plant, rec, True), _fitter(plant, rec, False)
    with pytest.warns(UserWarning, match="stay on CasADi's virtual machine"):
        fit = f.fit(["backlash"], {})
    assert not f.problem(["backlash"]).compiled and f.model(["backlash"]).symbol == "MX"
    assert fit.chi2 == pytest.approx(ref.fit(["backlash"], {}).chi2, rel=1e-9)


@pytest.mark.parametrize("value", ["yes", 1, None])
def test_compile_must_be_a_boolean(value):
    with pytest.raises(InvalidValue, match="compile must be true or false"):
        FitSettings(compile=value)


def test_a_problem_file_with_a_bad_compile_setting_is_a_one_line_error(tmp_path, capsys):
    from exo_opt.cli import main

    from conftest import PROBLEMS

    bad = tmp_path / "p.toml"
    bad.write_text('kind = "diagnosis"\nmodel = "%s"\n[settings]\ncompile = "yes"\n'
                   % (PROBLEMS.parent / "urdf" / "sea_testbed.urdf"))
    assert main(["diagnose", str(bad), "--data", "x.csv", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "'compile' must be true or false, got 'yes'" in err
    assert not (tmp_path / "out").exists()


def test_a_switch_and_a_number_are_checked_apart_in_a_problem_file(tmp_path, capsys):
    from exo_opt.cli import main

    from conftest import PROBLEMS

    bad = tmp_path / "p.toml"
    head = 'kind = "diagnosis"\nmodel = "%s"\n[settings]\n' % (PROBLEMS.parent / "urdf" / "sea_testbed.urdf")
    bad.write_text(head + "fit_samples = true\n")
    assert main(["diagnose", str(bad), "--data", "x.csv", "--out", str(tmp_path / "out")]) == 2
    assert "fit_samples = True: expected an integer >= 2" in capsys.readouterr().err
    bad.write_text(head + "compile = 1\n")
    assert main(["diagnose", str(bad), "--data", "x.csv", "--out", str(tmp_path / "out")]) == 2
    assert "'compile' must be true or false, got 1" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_diagnosis_counts_its_exact_simulations(plant, rec):
    # every exact full-rate simulation the workflow runs goes through the fitter's memo: the
    # count in timings equals the plant's own calls (a memoized one is not counted)
    own = dataclasses.replace(plant)
    calls = []
    original = own.simulate

    def counted(*a, **k):
        calls.append(1)
        return original(*a, **k)

    own.simulate = counted
    d = Workflow(own, rec, settings=DiagnosisSettings(fit=FitSettings(fit_samples=600))).run()
    assert d.timings["simulations"] == len(calls) > 10
