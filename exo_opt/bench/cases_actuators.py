"""Actuator benchmarks (targets: backlash identification on a 20 000-sample recording
≤ 1 s and ≥ 2× the vectorized SciPy fit; simulation of a 40 s SEA-testbed recording at 500 Hz ≤ 1 s).

- ``backlash_identification_20k``: (α, c_r, c_l) of the ``sea_backlash`` problem's synthetic
  recording by the exact-play alternating least squares
  (:func:`exo_opt.actuators.backlash_ls.backlash_least_squares`, started from
  :func:`~exo_opt.actuators.identification.backlash_initial_guess`) against
  ``scipy.optimize.least_squares`` on the same residual with the vectorized play
  (:func:`exo_opt.signals.play.play`), finite-difference Jacobian, from the same start — same data,
  same parameters, same optimum (target ≥ 2× and ≤ 1 s). The whole problem workflow
  (smoothed-play IPOPT fit and identifiability) is reported once as information.
- ``sea_testbed_simulation_40s``: the vectorized simulator (clamp scans, vectorized Newton)
  with backlash, Coulomb friction, delay and spring nonlinearity switched on, against a
  naive per-sample Python loop of the same quasi-static model.
"""

from __future__ import annotations


import numpy as np

from exo_opt.bench import BenchCase, Goal
from exo_opt.data import bundled

PROBLEMS = bundled("problems")


def _backlash_case():
    import time

    from scipy.optimize import least_squares

    from exo_opt.actuators.backlash_ls import backlash_least_squares
    from exo_opt.actuators.identification import backlash_initial_guess
    from exo_opt.problems import load_problem
    from exo_opt.signals.play import play
    from exo_opt.problems import RunOptions

    pb = load_problem(PROBLEMS / "sea_backlash.toml")
    rec = pb.synthesize()
    g = pb.load_gain
    phi, q = rec.columns["phi"], rec.columns["q"]
    truth = np.array([0.6, 0.07, -0.09])
    state = {}
    bounds = ([0.05, 0.0, -0.5], [20.0, 0.5, 0.0])

    def run_exo():
        fit = backlash_least_squares(phi, q, g, backlash_initial_guess(phi, q, g))
        state["exo"] = np.array([fit.alpha, fit.c_r, fit.c_l])
        state["fit"] = fit

    def scipy_from(x0):
        return least_squares(lambda th: g * th[0] * play(phi, th[1], min(th[2], th[1])) - q, x0, bounds=bounds,
                             xtol=1e-12, ftol=1e-12, gtol=1e-12)

    def run_base():
        res = scipy_from(np.clip(backlash_initial_guess(phi, q, g), bounds[0], bounds[1]))
        state["base"] = res.x
        state["nfev"] = res.nfev

    run_exo()
    run_base()
    t0 = time.perf_counter()
    cold = scipy_from([0.6, 0.01, -0.01])
    t_cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    r = pb.identify(rec, RunOptions(progress=False))
    t_wf = time.perf_counter() - t0
    wf = np.array([r.parameters[n] for n in ("alpha", "c_r", "c_l")])
    info = {"samples": int(rec.n),
            "max_diff": f"{np.max(np.abs(state['exo'] - state['base'])):.1e} (alpha [-], c_r, c_l [rad])",
            "exo_opt_error (alpha, c_r, c_l) vs truth": np.array2string(state["exo"] - truth, precision=2),
            "baseline_error vs truth": np.array2string(state["base"] - truth, precision=2),
            "exo_opt pattern iterations / converged": f"{state['fit'].iterations} / {state['fit'].converged}",
            "baseline function evaluations": int(state["nfev"]),
            "baseline from the nominal start (0.6, 0.01, -0.01)": f"{t_cold:.2f} s, "
            f"max |θ - θ_exo| {np.max(np.abs(cold.x - state['exo'])):.1e}",
            "sea_backlash problem workflow (smoothed-play IPOPT + identifiability), one run":
                f"{t_wf:.2f} s, max |θ - θ_exo| {np.max(np.abs(wf - state['exo'])):.1e}"}
    return run_exo, run_base, info


def _simulation_case():
    from exo_opt import effects as fx
    from exo_opt.problems import load_problem

    tb = load_problem(PROBLEMS / "sea_testbed.toml")
    m = tb.model
    effs = [fx.create("backlash", c_r=0.07, c_l=-0.09), fx.create("coulomb_friction", torque=0.01),
            fx.create("time_delay", delay=0.007), fx.create("spring_nonlinearity", beta=1.0)]
    exc = tb.excitation()
    t = tb.simulator.time(40.0)
    ks, kt, a = m.actuator.rotational_stiffness, m.load_stiffness, m.actuator.alpha
    dref = fx.effect_class("spring_nonlinearity").reference_deflection
    state = {}

    def naive():
        q_out = np.empty(t.size)
        u, q = None, None
        for k, tk in enumerate(t):
            phi = float(exc(np.array([max(tk - 0.007, 0.0)]))[0])
            u = phi if u is None else min(max(u, phi - 0.07), phi + 0.09)
            qt = a * u

            def eq(f):
                d = (kt * qt + f) / (ks + kt)
                for _ in range(50):
                    g = ks * d * (1 + (d / dref) ** 2) + kt * d - kt * qt - f
                    dg = ks * (1 + 3 * (d / dref) ** 2) + kt
                    d -= g / dg
                    if abs(g) < 1e-15:
                        break
                return qt - d

            lo, hi = eq(0.01), eq(-0.01)
            q = eq(0.0) if q is None else min(max(q, lo), hi)
            q_out[k] = q
        state["naive"] = q_out

    def run_exo():
        state["exo"] = m.outputs(t, exc, effs)["q"]

    run_exo()
    naive()
    info = {"samples": int(t.size), "max_abs_difference_rad": f"{np.max(np.abs(state['exo'] - state['naive'])):.1e}"}
    return run_exo, naive, info


def cases(quick: bool) -> list[BenchCase]:
    return [
        BenchCase("backlash_identification_20k", "scipy least_squares on the vectorized exact play (FD Jacobian), "
                  "from the same start", _backlash_case, repeats=1 if quick else 3,
                  goal=Goal(max_s=1.0, min_ratio=2.0)),
        BenchCase("sea_testbed_simulation_40s", "naive per-sample Python loop",
                  _simulation_case, repeats=1 if quick else 3, goal=Goal(max_s=1.0),
                  warmup=False),   # set-up has run both once already
    ]
