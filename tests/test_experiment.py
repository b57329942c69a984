"""Experiment design: Fisher information through loop closures, criteria, selection,
trajectories, the design-experiment command and the designed sample selection."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import PROBLEMS


@pytest.fixture(scope="module")
def finger_setup():
    from exo_opt.experiment.fisher import FisherModel
    from exo_opt.problems import load_problem

    task = load_problem(PROBLEMS / "finger_calibration.toml")
    pb = task.problem()
    fm = FisherModel(pb, task.model)
    U = pb.input_matrix(pb.data)[:, ::3]
    return task, pb, fm, fm.pool(U)


def test_fit_jacobian_through_closure_matches_finite_differences(finger_setup):
    """B_k / w_k = ∂z/∂x from the implicit-function theorem on the CasADi loop equations vs
    central differences of the numeric (Pinocchio) closure."""
    task, pb, fm, pool = finger_setup
    p, th0 = pb.params, pb.theta_nominal
    rows = [pb.model.output_index(c.output) for c in pb.fit_channels]
    ks = [3, 40, 130, 200]
    W = pb.effective_weights(pool.U[:, ks])  # the calibration's weights (finite differences of predict)
    checked = 0
    for j, k in enumerate(ks):
        Uk = pool.U[:, [k]]
        fd = np.zeros((len(rows), p.n_free))
        for i in range(p.n_free):
            h = 1e-6
            tp, tm = th0.copy(), th0.copy()
            tp[p.free[i]] += h * p.scale[i]
            tm[p.free[i]] -= h * p.scale[i]
            fd[:, i] = (pb.model.predict(tp, Uk)[rows, -1] - pb.model.predict(tm, Uk)[rows, -1]) / (2 * h)
        if not np.all(np.isfinite(fd)):  # the numeric closure from the reference pose missed it
            continue
        checked += 1
        assert np.max(np.abs(pool.B[k] - W[:, j][:, None] * fd)) < 1e-5 * np.max(np.abs(pool.B[k]))
        assert np.max(np.abs(pool.B[k])) > 1.0  # a real signal, not zeros
    assert checked >= 2


def test_predicted_covariance_is_the_calibrations_gauss_newton_covariance(finger_setup):
    """Posterior se of the Fisher model at the fitted θ and the fit rows = the calibration's
    identifiability se (residual factor removed); computed by different code paths."""
    from exo_opt.experiment.fisher import FisherModel

    task, pb, _, _ = finger_setup
    rows = pb.fit_rows(np.random.default_rng(0))
    sol = pb.solve(None, rows)
    ident = sol.identifiability
    from exo_opt.experiment.fisher import _evaluate

    fm = FisherModel(pb, task.model, theta=sol.theta)
    U = pb.input_matrix(pb.data, rows)
    J, _, _ = _evaluate(pb.model, pb, fm.fit_outputs, U, sol.theta)
    # the calibration weights its residuals at the nominal θ: the same weights here
    B = pb.effective_weights(U).T[:, :, None] * J
    c = ident.residual_variance_factor
    I = np.einsum("kri,krj->ij", B, B) / c + fm.prior
    se = fm.scale * np.sqrt(np.diag(np.linalg.inv(I)))
    se_cal = np.array([ident.standard_errors[n] for n in pb.params.free_names])
    assert np.all(np.isfinite(se_cal))
    np.testing.assert_allclose(se, se_cal, rtol=1e-3)


def test_criteria_against_dense_linear_algebra(rng):
    from exo_opt.experiment import criteria

    A = rng.standard_normal((3, 5, 5))
    I = np.einsum("kij,klj->kil", A, A) + 0.1 * np.eye(5)
    g = rng.standard_normal((7, 5))
    T, nt = criteria.target_matrix(g)
    inv = np.linalg.inv(I)
    np.testing.assert_allclose(criteria.cost("d", I), -np.linalg.slogdet(I)[1], rtol=1e-12)
    np.testing.assert_allclose(criteria.cost("a", I), np.trace(inv, axis1=1, axis2=2), rtol=1e-10)
    np.testing.assert_allclose(criteria.cost("e", I), -np.linalg.eigvalsh(I)[:, 0], rtol=1e-10)
    np.testing.assert_allclose(criteria.cost("target", I, T, nt),
                               [np.trace(g @ M @ g.T) / 7 for M in inv], rtol=1e-10)
    assert criteria.cost("d", np.zeros((5, 5))) == np.inf


def test_e_criterion_over_the_informed_directions(rng):
    """A data information with a known null vector v: λ_min(P + M) is the prior's vᵀPv = 1 for
    every M, while λ_min(Vᵀ(P + M)V) over the informed basis is the smallest informed eigenvalue."""
    from exo_opt.experiment import criteria

    v = np.array([0.0, 0.0, 0.0, 0.0, -0.833, 1.0])
    v /= np.linalg.norm(v)
    Q = np.linalg.qr(np.column_stack([v, rng.standard_normal((6, 5))]))[0]   # first column ±v
    lam = np.array([0.0, 4.0, 30.0, 200.0, 900.0, 5e4])
    M = Q @ np.diag(lam) @ Q.T
    I = np.eye(6) + M
    assert criteria.cost("e", I) == pytest.approx(-1.0, abs=1e-9)
    V = criteria.informed_basis(M)
    assert V.shape == (6, 5) and np.allclose(V.T @ V, np.eye(5)) and np.allclose(V.T @ v, 0.0, atol=1e-9)
    N = criteria.uninformed(M)
    assert N.shape == (6, 1) and abs(abs(float(N[:, 0] @ v)) - 1.0) < 1e-9
    assert criteria.cost("e", criteria.reduce(I, V)) == pytest.approx(-5.0, rel=1e-9)
    assert criteria.reduce(np.stack([I, 2 * I]), V).shape == (2, 5, 5)
    assert criteria.informed_basis(M + np.eye(6)) is None      # everything informed: no reduction
    assert criteria.reduce(I, None) is I


def test_symbolic_criteria_equal_numeric(rng):
    import casadi as ca

    from exo_opt.experiment import criteria
    from exo_opt.experiment.selection import symbolic_cost

    A = rng.standard_normal((4, 4))
    I = A @ A.T + 0.5 * np.eye(4)
    g = rng.standard_normal((3, 4))
    T, nt = criteria.target_matrix(g)
    S = ca.SX.sym("I", 4, 4)
    for name in ("d", "a", "target"):
        f = ca.Function("f", [S], [symbolic_cost(name, S, T, nt)])
        assert float(f(I)) == pytest.approx(float(criteria.cost(name, I, T, nt)), rel=1e-10)


def test_selection_optimal_beats_greedy_and_random(finger_setup):
    from exo_opt.errors import ProblemError
    from exo_opt.experiment import criteria, selection

    _, _, fm, pool = finger_setup
    M = pool.M
    g = selection.greedy(M, fm.prior, 20, "d", pool.ok)
    o = selection.optimal(M, fm.prior, 20, "d", pool.ok)
    r = np.random.default_rng(3)
    rand = [criteria.cost("d", fm.prior + M[r.choice(len(M), 20, replace=False)].sum(0)) for _ in range(30)]
    assert len(o.rows) == 20 == len(set(o.rows.tolist()))
    assert o.cost <= g.cost + 1e-9
    assert o.cost < np.min(rand) - 0.5  # far better than any of 30 random draws
    ex = selection.exchange(M, fm.prior, np.arange(20), "a", pool.ok)
    assert ex.cost <= criteria.cost("a", fm.prior + M[:20].sum(0)) + 1e-12
    with pytest.raises(ProblemError, match="fewer than"):
        selection.greedy(M, fm.prior, len(M) + 1, "d", pool.ok)


def test_no_free_parameters_is_an_error():
    from exo_opt.errors import ProblemError
    from exo_opt.experiment.fisher import FisherModel

    fake = SimpleNamespace(params=SimpleNamespace(n_free=0), name="empty", theta_nominal=np.zeros(2),
                           model=None)
    with pytest.raises(ProblemError, match="no free parameters"):
        FisherModel(fake)


def _arm(shared):
    from exo_opt.experiment.fisher import FisherModel
    from exo_opt.problems import load_problem

    task = load_problem(PROBLEMS / "cable_arm_calibration.toml")
    pb = task.problem(shared / "data" / "cable_arm" / "arm_dev.csv")
    return task, pb, FisherModel(pb, task.model)


def test_trajectory_design_stays_inside_limits_and_improves(shared):
    from exo_opt.errors import ProblemError
    from exo_opt.experiment import criteria
    from exo_opt.experiment.trajectory import Limits, design_trajectory

    task, pb, fm = _arm(shared)
    lim = Limits((-0.6981, -0.1745, -0.5236, 0.0), (0.6981, 1.2217, 0.5236, 1.7453), 1.0, 60.0, 50.0)
    d = design_trajectory(fm, lim, 12.0, 100, "d", harmonics=2, quadrature=30, max_iter=25)
    assert d.U.shape == (4, 600)
    assert np.all(d.U >= np.array(lim.lower)[:, None]) and np.all(d.U <= np.array(lim.upper)[:, None])
    assert np.max(np.abs(np.diff(d.U, axis=1))) * lim.rate <= lim.speed_max * 1.01
    assert d.cost < d.cost_start - 1.0
    pool = fm.pool(d.U)  # exact information on the bench-rate samples agrees with the quadrature
    exact = criteria.cost("d", fm.information(pool, np.full(600, 100 / 600)))
    assert abs(exact - d.cost) < 0.05 * abs(d.cost)
    with pytest.raises(ProblemError, match="no trajectory can satisfy"):
        Limits((0.0, 0.0, 0.0, 0.5), (1.0, 1.0, 1.0, 0.2)).check(list(task.model.inputs), 10.0)
    with pytest.raises(ProblemError, match="duration"):
        lim.check(list(task.model.inputs), 90.0)


def _cli(argv):
    from exo_opt.cli import main

    return main(argv)


def test_design_experiment_command_samples(tmp_path, capsys):
    out = tmp_path / "finger"
    rc = _cli(["design-experiment", str(PROBLEMS / "finger_calibration.toml"), "--out", str(out),
               "--samples", "30", "--criterion", "target"])
    assert rc == 0
    ex = json.loads((out / "experiment.json").read_text())
    assert ex["design"] == "samples" and ex["samples"] == 30 and len(ex["rows"]) == 30
    assert ex["criterion"]["designed"] < ex["criterion"]["default"]
    assert set(ex["targets"]["designed"]) == {"mcp", "pip"}
    assert ex["targets"]["designed"]["mcp"] < ex["targets"]["default"]["mcp"]
    assert "greedy" in ex["baseline"]["method"]
    assert set(ex["rests_on_prior"]["designed"]) <= {"l_FG", "l_GH"}  # the redundant sensor cannot split them
    head = (out / "trajectory.csv").read_text().splitlines()
    assert head[0] == "t,exo_mcp,exo_pip,exo_dip" and len(head) == 31
    assert (out / "motion.png").exists() and (out / "intervals.png").exists()
    # a second run on the same folder is refused; a pool smaller than the count is an error
    assert _cli(["design-experiment", str(PROBLEMS / "finger_calibration.toml"), "--out", str(out)]) == 2
    rc = _cli(["design-experiment", str(PROBLEMS / "finger_calibration.toml"), "--out", str(tmp_path / "b"),
               "--samples", "100000"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and "smaller than the 100000 samples" in err[-1] and len(err) == 2


def test_design_experiment_command_bad_limits(tmp_path, capsys, shared):
    spec = tmp_path / "limits.toml"
    spec.write_text("[limits]\nq_min = [0.0, 0.0, 0.0, 1.0]\nq_max = [0.5, 0.5, 0.5, 0.5]\n"
                    "speed_max = 1.0\nduration_max = 60.0\nrate = 50.0\n")
    rc = _cli(["design-experiment", str(PROBLEMS / "cable_arm_calibration.toml"), "--out", str(tmp_path / "o"),
               "--limits", str(spec), "--data", str(shared / "data" / "cable_arm" / "arm_dev.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "no trajectory can satisfy the range of 'elbow'" in err[0]


def test_calibration_with_designed_selection(finger_setup):
    """[samples] selection = "designed": the calibration fits the optimal rows and converges."""
    from exo_opt.calibration import calibrate
    from exo_opt.experiment import selection
    from exo_opt.config import read_toml
    from exo_opt.calibration.file import load

    path = PROBLEMS / "finger_calibration.toml"
    table = read_toml(path)
    table["samples"] = {"selection": "designed", "count": 50, "criterion": "d"}
    pb = load(path, table).problem()
    rows = pb.fit_rows(np.random.default_rng(1))
    assert np.array_equal(rows, pb.fit_rows(np.random.default_rng(2)))  # deterministic
    _, _, fm, _ = finger_setup
    pool = fm.pool(pb.input_matrix(pb.data))
    opt = selection.optimal(pool.M, fm.prior, 50, "d", pool.ok)
    assert np.array_equal(np.sort(rows), opt.rows)
    res = calibrate(pb)
    assert res.status == "converged"
    err = np.abs(res.solution.theta - pb.theta_truth)[pb.params.free]
    assert err.max() < 0.01  # within the prior's reach of the truth (m)


def test_study_records_a_path_with_the_engines_simulator():
    """PathInput drives the calibration engine's simulator: noise-free columns equal the
    cable model's predictions; geometries are drawn with the bench-case spreads."""
    from exo_opt.experiment.study import PathInput, problem_columns, random_geometry, record
    from exo_opt.problems import load_problem

    task = load_problem(PROBLEMS / "cable_arm_calibration.toml")
    m = task.model
    t = np.arange(20) / 50.0
    U = np.vstack([0.3 * np.sin(t), 0.4 + 0.2 * t, 0.1 * np.cos(t), 0.8 + 0.1 * t])
    rng = np.random.default_rng(5)
    theta = random_geometry(m, rng)
    rec = record(task, theta, PathInput(t, U, list(m.inputs)), {}, rng, problem_columns(task))
    Y = m.predict(theta, U)
    assert rec.columns["q4"] == pytest.approx(U[3]) and rec.columns["t"] == pytest.approx(t)
    assert rec.columns["l5"] == pytest.approx(Y[m.output_index("cable5.length")], abs=1e-12)
    assert rec.columns["theta2"] == pytest.approx(Y[m.output_index("cable2.motor")], abs=1e-12)
    names = [d.name for d in m.parameter_defaults()]
    nominal = np.array([d.nominal for d in m.parameter_defaults()])
    draws = np.array([random_geometry(m, rng) for _ in range(400)]) - nominal
    sd = draws.std(axis=0)
    assert 4.2e-3 < sd[names.index("P_S.x")] < 5.8e-3 and 2.5e-3 < sd[names.index("P_F.z")] < 3.5e-3
    assert 1.6e-3 < sd[names.index("l0.cable5")] < 2.4e-3 and sd[names.index("r.cable1")] == 0.0


def test_finger_study_example_runs():
    """examples/experiment_design_study.py is a fixture: two Monte Carlo runs on designed rows."""
    import importlib.util

    from conftest import ROOT

    spec = importlib.util.spec_from_file_location("study", ROOT / "examples" / "experiment_design_study.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = mod.finger(runs=2, rows=("designed",))
    assert out["criterion"]["designed"] < out["criterion"]["default"]
    d = out["designed"]
    assert d["success_rate"] == 1.0 and set(d["median_validation_rms_deg"]) == {"mcp", "pip"}
    assert 0.0 < d["median_validation_rms_deg"]["mcp"] < 10.0


def test_candidates_whose_loops_do_not_close_are_left_out_of_the_pool(finger_setup):
    """A pose where the chain does not assemble at θ₀ has no defined information: the
    robust numeric closure (Pinocchio fallback, a different path from the pool's loop
    residual check) fails there, and the pool marks it unusable; nearly every pose it closes
    is a candidate, and the designed samples are all closed poses."""
    from exo_opt.experiment import selection

    task, pb, fm, pool = finger_setup
    _, closed = pb.model.close(pb.theta_nominal, pool.U)
    assert 5 <= int((~closed).sum()) < len(closed) // 2  # the recording does leave the workspace
    assert not np.any(pool.ok & ~closed)
    assert int((pool.ok & closed).sum()) >= 0.98 * int(closed.sum())
    assert np.all(pool.B[~pool.ok] == 0.0)
    rows = selection.optimal(pool.M, fm.prior, 20, "d", pool.ok).rows
    assert np.all(closed[rows])


def test_prior_draws_follow_the_prior_with_a_fixed_seed(shared):
    from exo_opt.errors import ProblemError
    from exo_opt.experiment.fisher import prior_draws

    _, pb, _ = _arm(shared)
    p = pb.params
    d = prior_draws(pb, 400, 3)
    assert d.shape == (400, len(p.names))
    np.testing.assert_array_equal(d, prior_draws(pb, 400, 3))
    assert not np.array_equal(d, prior_draws(pb, 400, 4))
    fixed = np.setdiff1d(np.arange(len(p.names)), p.free)
    np.testing.assert_array_equal(d[:, fixed], np.repeat(pb.theta_nominal[None, fixed], 400, axis=0))
    inside = d[:, p.free]
    assert np.all(inside >= p.lower[p.free]) and np.all(inside <= p.upper[p.free])
    # spread of the unclipped components about θ₀ ≈ the prior σ (two-sided)
    sd = np.sqrt(np.mean((inside - pb.theta_nominal[p.free]) ** 2, axis=0))
    unclipped = np.mean((inside == p.lower[p.free]) | (inside == p.upper[p.free]), axis=0) < 0.01
    assert unclipped.sum() >= 10
    ratio = sd[unclipped] / p.std[p.free][unclipped]
    assert np.all(ratio > 0.85) and np.all(ratio < 1.15)
    with pytest.raises(ProblemError, match="prior draws must be >= 1"):
        prior_draws(pb, 0)
    no_prior = SimpleNamespace(name="flat", theta_nominal=pb.theta_nominal,
                               params=SimpleNamespace(std=np.full(len(p.names), np.inf), free=p.free,
                                                      n_free=p.n_free))
    with pytest.raises(ProblemError, match="needs a prior"):
        prior_draws(no_prior, 4)


def test_the_local_information_is_blind_to_a_squared_offset_and_a_prior_draw_is_not(shared):
    """Cable arm: the forearm cuff's y offset enters the elbow cables only through
    s = P_E.y + P_F.y − P_U.y squared, so at the nominal s = 0 no motion gives information on
    P_F.y (a local design cannot see it); at a prior draw with s ≠ 0 the same motion does."""
    from exo_opt.experiment.fisher import FisherModel, prior_draws

    task, pb, fm = _arm(shared)
    U = pb.input_matrix(pb.data)[:, ::10]
    names = fm.names
    k = names.index("P_F.y")
    I0 = fm.information(fm.pool(U)) - fm.prior
    assert I0[k, k] < 1e-12 * np.max(np.diag(I0))
    th = prior_draws(pb, 4, 0)
    s = [t[pb.params.names.index("P_E.y")] + t[pb.params.names.index("P_F.y")] - t[pb.params.names.index("P_U.y")]
         for t in th]
    assert min(abs(v) for v in s) > 1e-3
    Ij = FisherModel(pb, task.model, theta=th[0])
    I1 = Ij.information(Ij.pool(U)) - Ij.prior
    assert I1[k, k] > 1e-3 * np.max(np.diag(I1))


def test_robust_selection_minimizes_the_mean_criterion_over_draws(finger_setup):
    from exo_opt.experiment import criteria, selection
    from exo_opt.experiment.fisher import FisherModel, prior_draws

    task, pb, fm, pool = finger_setup
    draws = prior_draws(pb, 4, 0)
    pools = [FisherModel(pb, task.model, theta=t).pool(pool.U) for t in draws]
    M4 = np.stack([p.M for p in pools])
    rob = selection.optimal(M4, fm.prior, 20, "d", pool.ok)
    loc = selection.optimal(pool.M, fm.prior, 20, "d", pool.ok)
    greedy = selection.greedy(M4, fm.prior, 20, "d", pool.ok)

    def mean_cost(rows):  # by hand, one draw at a time
        return np.mean([criteria.cost("d", fm.prior + p.M[rows].sum(0)) for p in pools])

    assert rob.cost == pytest.approx(mean_cost(rob.rows), rel=1e-12)
    assert rob.cost <= greedy.cost + 1e-9
    assert rob.cost < mean_cost(loc.rows)   # the local design is not the robust optimum
    assert not np.array_equal(rob.rows, loc.rows)


def test_robust_trajectory_objective_is_the_mean_over_draws(shared):
    from exo_opt.experiment import criteria
    from exo_opt.experiment.fisher import FisherModel, prior_draws
    from exo_opt.experiment.trajectory import Limits, design_trajectory

    task, pb, fm = _arm(shared)
    lim = Limits((-0.6981, -0.1745, -0.5236, 0.0), (0.6981, 1.2217, 0.5236, 1.7453), 1.0, 60.0, 50.0)
    draws = prior_draws(pb, 3, 0)
    d = design_trajectory(fm, lim, 12.0, 100, "d", harmonics=2, quadrature=30, max_iter=20, thetas=draws)
    assert np.all(d.U >= np.array(lim.lower)[:, None]) and np.all(d.U <= np.array(lim.upper)[:, None])
    assert d.cost < d.cost_start - 1.0
    exact = []
    for th in draws:  # the information on the bench-rate samples, each at its own θ_j
        fj = FisherModel(pb, task.model, theta=th)
        exact.append(criteria.cost("d", fj.information(fj.pool(d.U), np.full(600, 100 / 600))))
    assert abs(np.mean(exact) - d.cost) < 0.05 * abs(d.cost)
    local = criteria.cost("d", fm.information(fm.pool(d.U), np.full(600, 100 / 600)))
    assert abs(local - d.cost) > 1e-3   # the draws do change the objective


def test_design_experiment_robust_option_and_bad_values(tmp_path, capsys):
    out = tmp_path / "rob"
    rc = _cli(["design-experiment", str(PROBLEMS / "finger_calibration.toml"), "--out", str(out),
               "--samples", "30", "--robust", "3"])
    assert rc == 0
    ex = json.loads((out / "experiment.json").read_text())
    r = ex["robust"]
    assert r["draws"] == 3 and r["seed"] == 0
    assert r["criterion"]["designed"] < r["criterion"]["default"]
    assert set(r["half_width_95_rms"]["designed"]) == set(ex["parameters"]["designed"])
    assert all(ex["units"][f"robust.half_width_95_rms.{n}"] == "m" for n in r["half_width_95_rms"]["designed"])
    # the robust half-widths are the RMS over draws at their own θ_j: not the nominal ones
    hw0 = {n: v["half_width_95"] for n, v in ex["parameters"]["designed"].items()}
    assert any(abs(r["half_width_95_rms"]["designed"][n] - hw0[n]) > 0.05 * hw0[n] for n in hw0)
    capsys.readouterr()
    rc = _cli(["design-experiment", str(PROBLEMS / "finger_calibration.toml"), "--out", str(tmp_path / "b"),
               "--robust", "-2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--robust must be >= 0" in err[0]
    from exo_opt.config import read_toml
    from exo_opt.calibration.file import load
    from exo_opt.errors import ProblemError
    from exo_opt.experiment.design import ExperimentSettings, resolve_settings

    table = read_toml(PROBLEMS / "finger_calibration.toml")
    table["experiment"] = {"design": "samples", "robust": 2.5}
    with pytest.raises(ProblemError, match="robust must be an integer >= 0"):
        resolve_settings(load(PROBLEMS / "finger_calibration.toml", table), ExperimentSettings())


def test_smooth_e_surrogate_brackets_the_smallest_eigenvalue(rng):
    import casadi as ca

    from exo_opt.experiment.selection import E_POWER, symbolic_cost

    A = rng.standard_normal((6, 6))
    I = A @ A.T + np.diag([1e-2, 1, 10, 100, 1e3, 1e4])
    lam = np.linalg.eigvalsh(I)
    S = ca.SX.sym("I", 6, 6)
    v = float(ca.Function("f", [S], [symbolic_cost("e", S)])(I))
    assert v == pytest.approx(np.log(np.sum(lam ** -float(E_POWER))) / E_POWER, rel=1e-9)
    assert -np.log(lam[0]) <= v <= -np.log(lam[0]) + np.log(6) / E_POWER


def test_e_optimal_trajectory_raises_the_smallest_eigenvalue(shared):
    """Cable arm without the unidentifiable P_F.y (P_E.y − P_F.y has no information on any
    path): the E-optimal path (smooth surrogate, robust over 3 prior draws) has a larger
    mean λ_min, computed exactly on the bench-rate samples, than the start and than the
    D-optimal path under the same settings."""
    from exo_opt.calibration.file import load
    from exo_opt.config import read_toml
    from exo_opt.experiment import criteria
    from exo_opt.experiment.fisher import FisherModel, prior_draws
    from exo_opt.experiment.trajectory import Limits, _start, design_trajectory

    path = PROBLEMS / "cable_arm_calibration.toml"
    table = read_toml(path)
    for b in table["parameters"]:
        if b["name"] == "P_F":
            b["components"] = ["P_F.x", "P_F.z"]
    task = load(path, table)
    pb = task.problem(shared / "data" / "cable_arm" / "arm_dev.csv")
    fm = FisherModel(pb, task.model)
    lim = Limits((-0.6981, -0.1745, -0.5236, 0.0), (0.6981, 1.2217, 0.5236, 1.7453), 1.0, 60.0, 50.0)
    draws = prior_draws(pb, 3, 0)
    fms = [FisherModel(pb, task.model, theta=th) for th in draws]

    def lam_min(U):
        return np.mean([-criteria.cost("e", f.information(f.pool(U), np.full(U.shape[1], 100 / U.shape[1])))
                        for f in fms])

    e = design_trajectory(fm, lim, 12.0, 100, "e", harmonics=2, quadrature=30, max_iter=40, thetas=draws)
    d = design_trajectory(fm, lim, 12.0, 100, "d", harmonics=2, quadrature=30, max_iter=40, thetas=draws)
    start = _start(lim, 4, 2, 12.0)(e.t)
    assert np.all(e.U >= np.array(lim.lower)[:, None]) and np.all(e.U <= np.array(lim.upper)[:, None])
    assert lam_min(e.U) > lam_min(start) + 0.05
    assert lam_min(e.U) > lam_min(d.U) + 0.03
    assert e.cost == pytest.approx(-lam_min(e.U), rel=0.02)


def test_calibration_with_robust_designed_selection(finger_setup):
    """[samples] selection = "designed", robust = 3: the rows of the pseudo-Bayesian design
    (stack of the pools at the prior draws), not the local ones; bad values are one-line errors."""
    from exo_opt.calibration.file import load
    from exo_opt.config import read_toml
    from exo_opt.errors import ProblemError
    from exo_opt.experiment import selection
    from exo_opt.experiment.fisher import FisherModel, prior_draws

    path = PROBLEMS / "finger_calibration.toml"
    table = read_toml(path)
    table["samples"] = {"selection": "designed", "count": 30, "criterion": "d", "robust": 3}
    pb = load(path, table).problem()
    rows = pb.fit_rows()
    task, pb0, fm, _ = finger_setup
    U = pb0.input_matrix(pb0.data)
    pool = fm.pool(U)
    M4 = np.stack([FisherModel(pb0, task.model, theta=t).pool(U).M for t in prior_draws(pb0, 3, 0)])
    rob = selection.optimal(M4, fm.prior, 30, "d", pool.ok)
    loc = selection.optimal(pool.M, fm.prior, 30, "d", pool.ok)
    assert np.array_equal(np.sort(rows), rob.rows) and not np.array_equal(rob.rows, loc.rows)
    for bad in (-1, 1.5):
        table["samples"]["robust"] = bad
        with pytest.raises(ProblemError, match="robust"):
            load(path, table).problem()
