"""Where the model doctor's time goes on the bench's 20 k-sample recording, with and without
compiled effect models (``FitSettings.compile``), against the exhaustive SciPy search.

    python examples/doctor_speed.py [--runs 5]

1. Per effect set: one Levenberg–Marquardt solve of the engine problem on the set's fitting
   copy (``CalibrationProblem.solve`` from the set's typical small magnitudes), on CasADi's
   virtual machine (the expanded SX chain) and as generated C (the MX chain, compiled once and
   cached under ``$EXO_OPT_CACHE``): time, iterations, and the largest difference of θ.
2. The whole diagnosis, alternating the exhaustive search, the doctor on the virtual machine
   and the compiled doctor (models built beforehand on another recording of the protocol, as
   the bench case does): the best of ``--runs`` times, the ratios, the solves and exact
   simulations each diagnosis ran, and the time of one exact simulation.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from exo_opt import effects as fx
from exo_opt.actuators.simulation import Simulator
from exo_opt.bench.cases_diagnosis import _plant, exhaustive_baseline
from exo_opt.diagnosis import DiagnosisSettings, FitSettings, diagnose
from exo_opt.diagnosis.cases import hidden_case
from exo_opt.diagnosis.fitting import Fitter
from exo_opt.diagnosis.search import noise_floor
from exo_opt.executor import small_blas

SETS = [["backlash"], ["time_delay"], ["backlash", "spring_nonlinearity"], ["time_delay", "backlash"],
        ["time_delay", "backlash", "coulomb_friction"]]


def _best(f, repeats: int = 30) -> float:
    f()
    t0 = time.perf_counter()
    for _ in range(repeats):
        f()
    return (time.perf_counter() - t0) / repeats


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5, help="timed diagnoses per variant (default 5)")
    runs = ap.parse_args().runs
    effs = [fx.create("backlash", c_r=np.radians(3.2), c_l=np.radians(-3.8)), fx.create("time_delay", delay=0.008)]
    vm_plant, c_plant = _plant(), _plant()
    rec = hidden_case(Simulator(vm_plant.model), effs, duration=40.0, seed=17).recording
    other = hidden_case(Simulator(vm_plant.model), effs, duration=40.0, seed=18).recording
    vm_s, c_s = DiagnosisSettings(), DiagnosisSettings(fit=FitSettings(compile=True))
    with small_blas():
        print("1. one solve of each effect set on its fitting copy of the 20 k recording")
        sig = noise_floor(vm_plant, rec)
        fv, fc = Fitter(_plant(), rec, sig, vm_s.fit), Fitter(_plant(), rec, sig, c_s.fit)
        for names in SETS:
            pv, pc = fv.problem(names), fc.problem(names)
            small = {f"{n}.{q.name}": q.small for n in names for q in fx.effect_class(n).parameters}
            th = np.array([small.get(k, v) for k, v in zip(pv.params.names, pv.params.nominal)])[pv.params.free]
            a, b = pv.solve(th, identifiability=False), pc.solve(th, identifiability=False)
            diff = float(np.max(np.abs(a.theta - b.theta) / np.maximum(np.abs(a.theta), 1e-12)))
            tv = _best(lambda: pv.solve(th, identifiability=False), 10)
            tc = _best(lambda: pc.solve(th, identifiability=False), 10)
            print(f"   {' + '.join(names):42s} {fv.copy(names).n:5d} rows, {a.iterations} iterations   "
                  f"VM {tv * 1e3:6.2f} ms   C {tc * 1e3:6.2f} ms   {tv / tc:4.1f}x   θ differs by {diff:.1e} (rel.)"
                  f"{'' if pc.compiled else '   (not compiled: no C compiler)'}")
        print("2. the whole diagnosis (models built on another recording of the protocol first)")
        t0 = time.perf_counter()
        diagnose(vm_plant, other, settings=vm_s)
        print(f"   first recording, virtual machine: {time.perf_counter() - t0:.2f} s")
        t0 = time.perf_counter()
        diagnose(c_plant, other, settings=c_s)
        print(f"   first recording, compiled: {time.perf_counter() - t0:.2f} s (compiles what the cache lacks)")
        times = {"exhaustive": [], "doctor, VM": [], "doctor, compiled": []}
        out = {}
        for _ in range(runs):
            t0 = time.perf_counter()
            out["exhaustive"] = exhaustive_baseline(vm_plant, rec)
            times["exhaustive"].append(time.perf_counter() - t0)
            for label, plant, settings in (("doctor, VM", vm_plant, vm_s), ("doctor, compiled", c_plant, c_s)):
                t0 = time.perf_counter()
                out[label] = diagnose(plant, rec, settings=settings)
                times[label].append(time.perf_counter() - t0)
        base = min(times["exhaustive"])
        print(f"   exhaustive search: {base:.3f} s (best of {runs}), names {sorted(out['exhaustive'])}")
        for label in ("doctor, VM", "doctor, compiled"):
            d = out[label]
            t = d.timings
            print(f"   {label}: {min(times[label]):.3f} s, ratio {base / min(times[label]):.2f}; "
                  f"{sorted(d.effect_names)} {d.verdict}, chi2 {d.final.chi2:.3f}; {t['solves']} solves "
                  f"{t['ipopt_s']:.3f} s, {t['simulations']} exact simulations")
        one = _best(lambda: vm_plant.simulate(rec, effs), repeats=20)
        n = out["doctor, compiled"].timings["simulations"]
        print(f"   one exact simulation with backlash + delay: {one * 1e3:.2f} ms "
              f"({n} of them ≈ {n * one:.3f} s of the compiled doctor)")


if __name__ == "__main__":
    main()
