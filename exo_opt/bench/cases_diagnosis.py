"""Model-doctor benchmarks (targets: diagnosis of a 20 k-sample recording ≤ 30 s with
progress shown, per stage; false-positive rate on clean recordings ≤ 5 %; exact effect set
on mixed hidden-effect recordings).

* ``diagnosis_20k_recording``: the bench protocol (40 s at 500 Hz) with backlash and a time
  delay hidden; baseline: exhaustive search — every single effect and pair fitted with
  SciPy ``least_squares`` (finite differences on the exact simulator), chosen by BIC; the
  doctor must be ≥ 2× faster with the same answer (it does more: out-of-sample acceptance,
  backward pass, ambiguity and competitor fits). The doctor's effect models are built once
  per plant and reused across recordings, generated as C (``FitSettings(compile=True)``;
  compiled once per effect set and cached on disk): the case builds them on another
  recording of the protocol (seed 18, untimed, its time with set-up reported as
  ``first_recording_s``, with ``effect_models_compiled_now`` of them compiled then rather
  than found in the cache), and times the diagnosis of the bench recording with them.
* ``diagnosis_false_positive_rate``: clean recordings over many seeds (100; bench protocol
  of 20, 30 and 40 s), fraction with any named effect; baseline: a residual-whiteness detector (Ljung–Box p < 0.05 on the nominal
  residual, MATLAB ``resid`` style), which only says "something is wrong".
* ``diagnosis_mixed_cases``: mixed hidden-effect recordings (clean, singles, pairs; random
  magnitudes, backlash asymmetry 0.8–1.2), fraction correct: the exact effect set, or
  ``ambiguous`` with the hidden set among the alternatives whose simulated predictions
  differ by less than the BIC margin (an honest ambiguity); how many were ambiguous. A hidden
  backlash + coulomb_friction pair is structurally unidentifiable in the quasi-static linear
  chain (friction at the joint is a play of half-width F_c/(k_s α) on the motor angle and
  plays compose: the recording equals one of a wider backlash, c_r + F_c/(k_s α),
  c_l − F_c/(k_s α)); such rows are flagged and counted apart as well.
* ``diagnosis_cable_arm``: the cable arm with a drifting shoulder centre (|d| ≈ 10 mm) and
  clean, several seeds: named sets, drift error [mm], time per diagnosis; baseline: the
  nominal identification alone (the seed's calibration, same engine).
"""

from __future__ import annotations

import itertools

import numpy as np

from exo_opt.bench import BenchCase, Goal
from exo_opt.data import bundled

SEA = bundled("urdf/sea_testbed.urdf")
VOCABULARY = ["backlash", "coulomb_friction", "time_delay", "sensor_offset", "series_compliance",
              "spring_nonlinearity"]


def _plant():
    from exo_opt.diagnosis import SEAPlant
    from exo_opt.model.system import System

    return SEAPlant.from_system(System.from_urdf(SEA))


def exhaustive_baseline(plant, rec, names=VOCABULARY, max_nfev: int = 60) -> list[str]:
    """Every effect set of size ≤ 2 fitted by SciPy least_squares on the exact model; BIC."""
    from scipy.optimize import least_squares

    from exo_opt import effects as fx
    from exo_opt.signals import residuals as rs
    from exo_opt.diagnosis.fitting import with_values
    from exo_opt.diagnosis.search import noise_floor

    sig = noise_floor(plant, rec)

    def chi(res):
        return np.concatenate([res[c] / sig[c] for c in plant.channels])

    def resid(ns, pn, x):
        sim = plant.simulate(rec, with_values(ns, pn, x))
        return chi({c: rec[c] - sim[c] for c in plant.channels})

    r0 = resid([], [], np.zeros(0))
    n_eff = sum(rs.effective_samples(r0[i * len(rec):(i + 1) * len(rec)]) for i in range(2))
    best, best_bic = [], rs.gaussian_ic(float(r0 @ r0), n_eff, 0, n=r0.size)
    for k in (1, 2):
        for ns in itertools.combinations(names, k):
            ps = [p for n in ns for p in fx.effect_class(n).parameters]
            pn = [f"{n}.{p.name}" for n in ns for p in fx.effect_class(n).parameters]
            x0 = np.array([p.small for p in ps])
            lo, hi = np.array([p.lower for p in ps]), np.array([p.upper for p in ps])
            sol = least_squares(lambda x: resid(list(ns), pn, x), x0, bounds=(lo, hi), max_nfev=max_nfev,
                                x_scale=np.array([p.prior_std for p in ps]))
            b = rs.gaussian_ic(float(sol.fun @ sol.fun), n_eff, len(ps), n=r0.size)
            if b < best_bic - 10:
                best, best_bic = list(ns), b
    return best


def _case_20k():
    from exo_opt import effects as fx
    from exo_opt.diagnosis import DiagnosisSettings, FitSettings, diagnose
    from exo_opt.diagnosis.cases import hidden_case
    from exo_opt.actuators.simulation import Simulator

    import time

    plant = _plant()
    effs = [fx.create("backlash", c_r=np.radians(3.2), c_l=np.radians(-3.8)), fx.create("time_delay", delay=0.008)]
    case = hidden_case(Simulator(plant.model), effs, duration=40.0, seed=17)
    info = {"samples": len(case.recording), "hidden": sorted(case.truth)}
    # the plant's effect models are built once and reused across recordings, generated as C
    # (FitSettings.compile; compiled libraries are cached on disk): they are built here on
    # another recording of the protocol (other noise, seed 18), and the timed runs diagnose
    # the bench recording with them; the first diagnosis, set-up included, is reported
    settings = DiagnosisSettings(fit=FitSettings(compile=True))
    other = hidden_case(Simulator(plant.model), effs, duration=40.0, seed=18)
    t0 = time.perf_counter()
    first = diagnose(plant, other.recording, settings=settings)
    info["first_recording_s"] = round(time.perf_counter() - t0, 3)
    info["first_recording_setup_s"] = round(first.timings["setup_s"], 3)
    built = [m["problem"] for m in plant.__dict__.get("_shared_models", {}).values() if m["problem"] is not None]
    info["effect_models"] = len(built)
    info["effect_models_compiled"] = sum(bool(p.compiled) for p in built)
    info["effect_models_compiled_now"] = sum(bool(p.compiled_now) for p in built)  # the rest came from the cache

    def run_exo():
        from exo_opt.bench import OPTIONS

        d = diagnose(plant, case.recording, settings=settings, progress=OPTIONS["progress"])
        info["named"] = d.effect_names
        info["verdict"] = d.verdict
        info["per_stage_s"] = {k: round(v, 3) for k, v in d.timings.items()}
        info["rms_after_over_noise"] = {c: d.final.rms()[c] / d.sigma[c] for c in d.sigma}

    def run_base():
        from exo_opt.executor import small_blas

        with small_blas():  # the same BLAS threading as the doctor's
            info["baseline_named"] = exhaustive_baseline(plant, case.recording)

    return run_exo, run_base, info


def _case_false_positives(quick: bool):
    from exo_opt.diagnosis import DiagnosisSettings, diagnose
    from exo_opt.diagnosis.cases import hidden_case
    from exo_opt.diagnosis.search import noise_floor
    from exo_opt.signals.residuals import ljung_box
    from exo_opt.actuators.simulation import Simulator

    plant = _plant()
    sim = Simulator(plant.model)
    n = QUICK_FALSE_POSITIVE if quick else 100
    # the bench protocol at 20, 30 and 40 s (chirp up to 3.2 Hz), seeds 1000..
    durations = (20.0,) if quick else (20.0, 30.0, 40.0)
    recs = [hidden_case(sim, [], duration=durations[k % len(durations)], seed=1000 + k).recording for k in range(n)]
    info = {"recordings": n, "durations_s": list(durations)}

    def run_exo():
        named = [diagnose(plant, r, settings=DiagnosisSettings()).effect_names for r in recs]
        # the evidence tests alone: the search is not allowed to stop at the noise floor
        forced = [diagnose(plant, r, settings=DiagnosisSettings(floor_ratio=0.0)).effect_names for r in recs[:max(1, n // 4)]]
        info["false_positive_rate_forced_search"] = f"{sum(bool(x) for x in forced)}/{len(forced)}"
        info["named_forced_search"] = sorted({e for x in forced for e in x})
        from scipy.stats import beta

        k = int(sum(bool(x) for x in named))
        info["false_positive_rate"] = k / n
        info["false_positive_rate_upper_95"] = float(beta.ppf(0.95, k + 1, n - k))  # one-sided Clopper-Pearson
        info["named_on_clean"] = sorted({e for x in named for e in x})

    def run_base():
        flags = []
        for r in recs:
            sig = noise_floor(plant, r)
            sim_r = plant.simulate(r, [])
            flags.append(any(ljung_box((r[c] - sim_r[c])[::5] / sig[c], 20)[1] < 0.05 for c in plant.channels))
        info["whiteness_detector_rate"] = float(np.mean(flags))

    return run_exo, run_base, info


def _case_mixed(quick: bool):
    from exo_opt.diagnosis import DiagnosisSettings, diagnose
    from exo_opt.diagnosis.cases import mixed_cases
    from exo_opt.actuators.simulation import Simulator

    plant = _plant()
    n = QUICK_MIXED if quick else 16
    cases = mixed_cases(Simulator(plant.model), VOCABULARY, n, seed=2026, duration=20.0 if quick else 40.0)
    info = {"cases": n, "duration_s": 20.0 if quick else 40.0}

    def run_exo():
        from exo_opt.signals.excitation import Sampled

        S = DiagnosisSettings()
        rows = []
        for c in cases:
            d = diagnose(plant, c.recording, settings=S)
            exact = sorted(d.effect_names) == sorted(c.truth) and d.verdict != "ambiguous"
            alts = [sorted(a.names) for a in d.alternatives]
            sep = 0.0
            if d.verdict == "ambiguous":  # honest: the simulator's predictions of the alternatives agree
                t, phi = c.recording.t, c.recording["phi"]
                preds = [plant.model.outputs(t, Sampled(t, phi), a.fit.effects()) for a in d.alternatives]
                sep = max(sum(float(np.sum(((p[ch] - preds[0][ch]) / d.sigma[ch]) ** 2)) for ch in ("q", "tau"))
                          for p in preds[1:])
            honest = d.verdict == "ambiguous" and sorted(c.truth) in alts and sep < S.bic_margin
            rows.append({"hidden": sorted(c.truth), "named": d.effect_names, "verdict": d.verdict, "exact": exact,
                         "alternatives": alts, "alternatives_separation_chi2": sep,
                         "correct": exact or honest,
                         "identifiable": not {"backlash", "coulomb_friction"} <= set(c.truth),
                         "rms_after_over_noise": max(d.final.rms()[ch] / d.sigma[ch] for ch in d.sigma)})
        info["correct"] = f"{sum(r['correct'] for r in rows)}/{n}"
        info["ambiguous"] = f"{sum(r['verdict'] == 'ambiguous' for r in rows)}/{n}"
        info["exact_set"] = f"{sum(r['exact'] for r in rows)}/{n}"
        ident = [r for r in rows if r["identifiable"]]
        info["exact_set_identifiable"] = f"{sum(r['exact'] for r in ident)}/{len(ident)}"
        info["max_rms_after_over_noise"] = max(r["rms_after_over_noise"] for r in rows)
        info["rows"] = rows

    return run_exo, None, info


def _case_cable_arm(quick: bool):
    import time

    from exo_opt import effects as fx
    from exo_opt.diagnosis.cases import cable_arm_case
    from exo_opt.problems import load_problem

    problem = load_problem(bundled("problems/cable_arm_diagnosis.toml"),
                           allowed=["diagnosis"])
    seeds = [11] if quick else [11, 12, 13, 14, 15]
    drift = fx.create("joint_center_drift", d_x=0.006, d_y=0.002, d_z=-0.008)
    cases = [cable_arm_case(problem.plant, [drift], seed=s) for s in seeds]
    if not quick:                    # quick: the drifting recording only (clean ones not judged)
        cases += [cable_arm_case(problem.plant, [], seed=100 + s) for s in seeds]
    info = {"recordings": len(cases), "samples": len(cases[0].recording), "drift_mm": [6.0, 2.0, -8.0]}

    def run_exo():
        rows, times = [], []
        for c in cases:
            t0 = time.perf_counter()
            d = problem.workflow(c.recording).run()
            times.append(time.perf_counter() - t0)
            row = {"hidden": sorted(c.truth), "named": d.effect_names, "verdict": d.verdict,
                   "rms_after_over_noise": round(max(d.final.rms()[ch] / d.sigma[ch] for ch in d.sigma), 3)}
            if "joint_center_drift" in d.effect_names:
                est = d.final.values("joint_center_drift")
                row["drift_error_mm"] = round(1e3 * max(abs(est[k] - drift.values[k]) for k in est), 2)
            rows.append(row)
        info["exact_set"] = f"{sum(sorted(r['named']) == r['hidden'] for r in rows)}/{len(rows)}"
        info["s_per_diagnosis"] = round(float(np.mean(times)), 2)
        info["rows"] = rows

    def run_base():
        from exo_opt.diagnosis.fitting import Fitter
        from exo_opt.diagnosis.search import noise_floor

        for c in cases:
            Fitter(problem.plant, c.recording, noise_floor(problem.plant, c.recording), problem.settings.fit).fit([])

    return run_exo, run_base, info


def _fraction(text: str) -> float:
    """'k/n' -> k / n."""
    k, n = str(text).split("/")
    return int(k) / int(n)


#: quick-mode sample sizes of the accuracy cases (too small to judge their targets)
QUICK_FALSE_POSITIVE = 3
QUICK_MIXED = 1


def cases(quick: bool) -> list[BenchCase]:
    # quick mode: each diagnosis runs once (no untimed warm-up: the models compile in set-up);
    # the rate targets need their full samples and are not judged on the quick ones
    fp_goal = Goal(check=lambda i: i["false_positive_rate"] <= 0.05, check_text="false-positive rate ≤ 5 %")
    mixed_goal = Goal(check=lambda i: _fraction(i["correct"]) >= 15 / 16,
                      check_text="exact set or honest ambiguity in ≥ 15/16 of the cases")
    not_judged = " — not judged in quick mode ({} recordings of 20 s)"
    return [
        BenchCase("diagnosis_20k_recording", "exhaustive singles+pairs, scipy least_squares (exact model)",
                  _case_20k, repeats=1 if quick else 3,
                  target="≤ 30 s for a 20 k-sample recording, per stage reported; ≥ 2× faster than the "
                         "exhaustive search, same answer",
                  goal=Goal(max_s=30.0, min_ratio=2.0,
                            check=lambda i: sorted(i["named"]) == sorted(i["baseline_named"]),
                            check_text="same effect set as the exhaustive search"),
                  warmup=False),  # the models were built on another recording in set-up
        BenchCase("diagnosis_false_positive_rate", "Ljung-Box whiteness detector on the nominal residual",
                  lambda: _case_false_positives(quick), repeats=1,
                  target="false-positive rate ≤ 5 % over 100 clean recordings"
                         + (not_judged.format(QUICK_FALSE_POSITIVE) if quick else ""),
                  goal=None if quick else fp_goal, warmup=not quick),
        BenchCase("diagnosis_mixed_cases", "none (accuracy case)", lambda: _case_mixed(quick), repeats=1,
                  target="exact effect set, or an honest ambiguity with it among the alternatives, in ≥ 15 of 16 "
                         "mixed cases (ambiguous answers counted and reported)"
                         + (not_judged.format(QUICK_MIXED) if quick else ""),
                  goal=None if quick else mixed_goal, warmup=not quick),
        BenchCase("diagnosis_cable_arm", "nominal identification alone (same engine)", lambda: _case_cable_arm(quick),
                  repeats=1, target="drift named on every drifting recording, nothing on clean ones"
                                    + (" (quick: 1 drifting recording; nothing-on-clean not judged in quick mode)"
                                       if quick else ""),
                  goal=Goal(check=lambda i: _fraction(i["exact_set"]) == 1.0,
                            check_text="the exact set on every recording"), warmup=not quick),
    ]
