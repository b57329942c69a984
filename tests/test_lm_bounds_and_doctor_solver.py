"""The bounded Levenberg–Marquardt (active bounds held in the step) against SciPy's bounded
least squares, the engine's ``method = "lm"`` against its IPOPT solve on a series model,
its Jacobian against finite differences of the exact prediction, and the bad inputs."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from exo_opt.errors import ProblemError, UnknownName


def _box_problem(seed=3, m=60, n=5):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((m, n)) @ np.diag([1.0, 3.0, 0.3, 1.0, 2.0])
    A[:, 1] += 0.9 * A[:, 0]                      # correlated columns: a clipped full step bends
    x_true = np.array([0.8, -0.5, 0.2, 1.5, -0.7])
    b = A @ x_true + 0.05 * rng.standard_normal(m)
    lo = np.array([0.0, 0.0, -np.inf, -1.0, -0.2])   # two bounds the optimum rests on
    hi = np.array([np.inf, 2.0, np.inf, 1.0, np.inf])

    def terms(x):
        r = np.tanh(0.2 * (A @ x)) / 0.2 - b      # mildly nonlinear residual
        J = (1.0 - np.tanh(0.2 * (A @ x)) ** 2)[:, None] * A
        return 0.5 * float(r @ r), J.T @ r, J.T @ J

    def resid(x):
        return np.tanh(0.2 * (A @ x)) / 0.2 - b

    def jac(x):
        return (1.0 - np.tanh(0.2 * (A @ x)) ** 2)[:, None] * A

    return terms, resid, jac, lo, hi


def test_bounded_gauss_newton_reaches_the_bounded_optimum_of_scipy():
    from scipy.optimize import least_squares

    from exo_opt.calibration.gauss_newton import bounded_gauss_newton

    terms, resid, jac, lo, hi = _box_problem()
    x0 = np.zeros(5)
    x, cost, it, ok, reason, _ = bounded_gauss_newton(terms, lambda v: terms(v)[0], x0, lo, hi,
                                                      xtol=1e-12, ftol=1e-14, gtol=1e-12, max_iter=200)
    ref = least_squares(resid, x0, jac=jac, bounds=(lo, hi), method="trf", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert ok, reason
    assert np.all(x >= lo) and np.all(x <= hi)
    active = np.isclose(ref.x, lo) | np.isclose(ref.x, hi)
    assert 1 <= active.sum() <= 4                 # the case exercises active bounds
    assert np.max(np.abs(x - ref.x)) < 1e-6
    assert abs(cost - ref.cost) <= 1e-9 * ref.cost
    # and the optimum is a bounded one: the unbounded minimizer lies outside the box
    free = least_squares(resid, x0, jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert np.any(free.x < lo - 1e-3) or np.any(free.x > hi + 1e-3)


def test_settle_stops_after_a_step_the_model_predicted_without_differencing_there():
    # ``settle``: an objective whose Jacobian is expensive (the polish's finite differences)
    # stops at a point reached by a full Gauss-Newton step whose decrease was small and
    # predicted to 10 %, without evaluating the terms there; it lands on the same optimum
    from exo_opt.calibration.gauss_newton import bounded_gauss_newton

    terms, resid, jac, lo, hi = _box_problem()
    calls = {"terms": 0}

    def counted(x):
        calls["terms"] += 1
        return terms(x)

    x0 = np.zeros(5)
    out = {}
    for settle in (0.0, 1e-3):
        calls["terms"] = 0
        x, cost, it, ok, reason, _ = bounded_gauss_newton(counted, lambda v: terms(v)[0], x0, lo, hi, xtol=1e-12,
                                                          ftol=1e-14, gtol=1e-12, max_iter=200, settle=settle)
        out[settle] = (x, cost, reason, calls["terms"], ok)
    (x_a, c_a, r_a, n_a, ok_a), (x_b, c_b, r_b, n_b, ok_b) = out[0.0], out[1e-3]
    assert ok_a and ok_b and r_b == "settled" and r_a != "settled"
    assert n_b < n_a                                 # at least the terms at the last point saved
    assert c_a <= c_b <= c_a + 1e-3                  # within the settle threshold of the optimum
    assert np.max(np.abs(x_b - x_a)) < 1e-2 and np.all(x_b >= lo) and np.all(x_b <= hi)


def _sea_problem(method):
    from exo_opt import effects as fx
    from exo_opt.actuators.simulation import Simulator
    from exo_opt.bench.cases_diagnosis import _plant
    from exo_opt.diagnosis.cases import hidden_case
    from exo_opt.diagnosis.fitting import Fitter, FitSettings
    from exo_opt.diagnosis.search import noise_floor

    plant = _plant()
    case = hidden_case(Simulator(plant.model), [fx.create("backlash", c_r=0.05, c_l=-0.06),
                                                fx.create("time_delay", delay=0.006)], duration=12.0, seed=5)
    sig = noise_floor(plant, case.recording)
    return Fitter(plant, case.recording, sig, FitSettings(solver=method, fit_samples=400))


def test_engine_lm_matches_ipopt_on_the_doctor_series_model():
    lm, ip = _sea_problem("lm"), _sea_problem("ipopt")
    names = ["backlash", "time_delay"]
    a = lm.fit(names, start={"time_delay.delay": 0.004, "backlash.c_r": 0.03, "backlash.c_l": -0.03})
    b = ip.fit(names, start={"time_delay.delay": 0.004, "backlash.c_r": 0.03, "backlash.c_l": -0.03})
    assert a.success and b.success
    for k in a.theta:
        assert abs(a.theta[k] - b.theta[k]) <= 1e-5 * max(abs(b.theta[k]), 1e-3), k
        assert abs(a.se[k] - b.se[k]) <= 1e-3 * b.se[k], k
    assert abs(a.chi2 - b.chi2) <= 1e-6 * b.chi2
    # recovery of the hidden values, not only agreement of two solvers
    assert abs(a.theta["time_delay.delay"] - 0.006) < 5e-4
    assert abs(a.theta["backlash.c_r"] - 0.05) < 5e-3 and abs(a.theta["backlash.c_l"] + 0.06) < 5e-3


def test_engine_weighted_jacobian_matches_finite_differences_of_the_smooth_chain():
    fitter = _sea_problem("lm")
    names = ["backlash", "time_delay"]
    pr = fitter.problem(names)
    p = pr.params
    th = p.nominal[p.free].copy()
    th[p.free_names.index("backlash.c_r")] = 0.04
    th[p.free_names.index("backlash.c_l")] = -0.05
    # 2.65 samples: at a whole or half sample the play's memory (a maximum over rows of the
    # delayed input) has kinks in the delay where two rows of a turn symmetric about a
    # half-sample time cross, and the derivative there is one-sided
    th[p.free_names.index("time_delay.delay")] = 0.0053
    J = pr.weighted_jacobian(th)                          # (channels, rows, params), / σ
    model = fitter.model(names)
    sig = np.array([fitter.sigma[c] for c in fitter.plant.channels])[:, None]

    def smooth(v):                                        # the weighted smooth chain evaluated numerically
        Y, _ = model.symbolic(ca.DM(p.full(v)), None, None, None)
        return np.asarray(ca.DM(Y)) / sig

    for i in range(p.n_free):
        h = 1e-7 * max(abs(th[i]), 1e-2)
        e = np.zeros_like(th)
        e[i] = h
        fd = (smooth(th + e) - smooth(th - e)) / (2 * h)
        assert np.max(np.abs(J[:, :, i] - fd)) <= 1e-5 * max(np.max(np.abs(fd)), 1e-12), p.free_names[i]


def test_bad_solver_names_and_lm_on_a_constrained_problem_are_refused():
    from exo_opt.calibration import SolverSettings
    from exo_opt.diagnosis.fitting import FitSettings

    with pytest.raises(ProblemError, match="valid: ipopt, lm"):
        SolverSettings(method="newton")
    with pytest.raises(UnknownName):
        FitSettings(solver="newton")
    from exo_opt.bench.cases_calibration import _problem

    pb, _ = _problem("finger_calibration")              # closed chains: latent per-sample joints
    pb.settings = SolverSettings(method="lm")
    pb._nlp = None
    with pytest.raises(ProblemError, match="needs a problem without constraints or latent variables") as err:
        pb.setup()
    assert "\n" not in str(err.value)


def test_score_without_building_the_candidate_set_agrees_with_the_smooth_chain_score():
    """The score test's two Jacobians — the fitted model's own plus exact-simulation columns
    for the candidate (``lm``), and the smooth chain of the enlarged set (``ipopt``) — give
    the same statistic to a few per cent, on a present effect (large) and absent ones."""
    lm, ip = _sea_problem("lm"), _sea_problem("ipopt")
    start = {"time_delay.delay": 0.004}
    cur_lm, cur_ip = lm.fit(["time_delay"], start=start), ip.fit(["time_delay"], start=start)
    out = {}
    for c in ("backlash", "coulomb_friction", "sensor_offset", "series_compliance"):
        a, b = lm.score(cur_lm, c)[0], ip.score(cur_ip, c)[0]
        out[c] = (a, b)
        assert abs(a - b) <= 0.05 * max(b, 20.0), (c, a, b)
    from scipy.stats import chi2

    assert out["backlash"][0] > 10 * chi2.isf(1e-3, 2)   # the hidden one is far past the test's threshold
    assert out["sensor_offset"][0] < chi2.isf(1e-3, 1)    # an absent, separable one is not
