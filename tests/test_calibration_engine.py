"""Calibration engine on tiny synthetic models: recovery, intervals, identifiability, trajectories."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from exo_opt.calibration import (CalibrationProblem, Channel, FunctionModel, InputSignal, MonteCarloSettings,
                                 ParameterBlock, ParameterDefault, Recording, SampleSelection, TrajectoryModel,
                                 calibrate, combination_text)
from exo_opt.errors import DataError, ProblemError, UnknownName


def sine_model():
    th = ca.SX.sym("th", 3)
    u = ca.SX.sym("u", 1)
    f = ca.Function("h", [th, u], [th[0] * ca.sin(th[1] * u) + th[2]])
    params = [ParameterDefault("a", 1.0, 0.0, 5.0), ParameterDefault("b", 1.0, 0.1, 3.0), ParameterDefault("c", 0.0)]
    return FunctionModel(f, params, ["u"], ["y"], name="sine")


def sine_data(noise, rng, n=200, truth=(1.3, 1.7, 0.2)):
    u = np.linspace(-2, 2, n)
    y = truth[0] * np.sin(truth[1] * u) + truth[2] + noise * rng.standard_normal(n)
    return Recording({"t": np.arange(n) * 0.01, "u": u, "y": y})


def blocks():
    return [ParameterBlock("a"), ParameterBlock("b"), ParameterBlock("c")]


def test_noise_free_recovery_is_exact(rng):
    pb = CalibrationProblem(sine_model(), blocks(), [Channel("y", sigma=0.01)], sine_data(0.0, rng))
    sol = pb.solve()
    assert sol.success
    assert np.max(np.abs(sol.theta - [1.3, 1.7, 0.2])) < 1e-8


def test_noisy_estimates_fall_within_reported_intervals():
    hits, total = 0, 0
    for seed in range(20):
        rng = np.random.default_rng(seed)
        pb = CalibrationProblem(sine_model(), blocks(), [Channel("y", sigma=0.05)], sine_data(0.05, rng, n=60))
        sol = pb.solve()
        for name, truth in zip("abc", (1.3, 1.7, 0.2)):
            lo, hi = sol.identifiability.intervals[name]
            hits += lo <= truth <= hi
            total += 1
    # 95 % intervals: expect ~57 of 60; allow sampling variation
    assert hits >= 0.85 * total


def test_unidentifiable_sum_is_named_and_rests_on_prior(rng):
    th = ca.SX.sym("th", 3)
    u = ca.SX.sym("u", 1)
    f = ca.Function("h", [th, u], [(th[0] + th[1]) * u + th[2]])
    params = [ParameterDefault("a", 0.0, std=0.1), ParameterDefault("b", 0.0, std=0.1), ParameterDefault("c", 0.0)]
    m = FunctionModel(f, params, ["u"], ["y"])
    u = np.linspace(-1, 1, 40)
    rec = Recording({"u": u, "y": 0.3 * u + 0.1})
    pb = CalibrationProblem(m, blocks(), [Channel("y", sigma=0.01)], rec)
    sol = pb.solve()
    idf = sol.identifiability
    assert idf.rank == 2 and idf.n_parameters == 3
    assert idf.unidentifiable == ["a - b"]
    assert set(idf.rests_on_prior) == {"a", "b"}
    assert sol.theta[0] + sol.theta[1] == pytest.approx(0.3, abs=1e-3)
    assert sol.theta[0] == pytest.approx(sol.theta[1], abs=1e-9)  # equal priors split the sum evenly


def test_combination_text():
    assert combination_text(np.array([0.0, 1.0, -1.0]), ["x", "y", "z"]) == "y - z"
    assert combination_text(np.array([-2.0, 1.0, 0.0]), ["x", "y", "z"]) == "x - 0.5·y"


def test_input_noise_raises_effective_sigma(rng):
    pb = CalibrationProblem(sine_model(), blocks(), [Channel("y", sigma=0.01)], sine_data(0.0, rng),
                            inputs=[InputSignal("u", sigma=0.1)])
    U = pb.input_matrix(pb.data)
    w = pb.effective_weights(U)
    dy = np.cos(U[0])  # at nominal a = b = 1
    assert np.allclose(1 / w[0] ** 2, 0.01 ** 2 + (dy * 0.1) ** 2, rtol=1e-6)


def test_trajectory_model_with_memory_recovers_its_parameters():
    # first-order lag y_k = y_{k-1} + a (b u_k - y_{k-1}): a time series, not snapshots
    def build(theta, U):
        y, out = 0.0, []
        for k in range(U.shape[1]):
            y = y + theta[0] * (theta[1] * U[0, k] - y)
            out.append(y)
        return ca.horzcat(*out)

    params = [ParameterDefault("a", 0.5, 0.01, 1.0), ParameterDefault("b", 1.0, 0.0, 5.0)]
    m = TrajectoryModel(build, params, ["u"], ["y"])
    n = 120
    u = np.sign(np.sin(np.arange(n) / 9.0))
    y, ys = 0.0, []
    for k in range(n):
        y = y + 0.2 * (2.5 * u[k] - y)
        ys.append(y)
    rec = Recording({"u": u, "y": np.array(ys)})
    pb = CalibrationProblem(m, [ParameterBlock("a"), ParameterBlock("b")], [Channel("y", sigma=0.01)], rec,
                            selection=SampleSelection("uniform", 40))
    sol = pb.solve()
    assert sol.success
    assert np.allclose(sol.theta, [0.2, 2.5], atol=1e-8)


def test_monte_carlo_and_multistart(rng):
    pb = CalibrationProblem(sine_model(), blocks(), [Channel("y", sigma=0.01)], sine_data(0.01, rng),
                            truth={"a": 1.3, "b": 1.7, "c": 0.2})
    res = calibrate(pb, seed=3, starts=3, monte_carlo_settings=MonteCarloSettings(runs=8, spread=0.2, tolerance=0.01))
    mc = res.to_json()["monte_carlo"]
    assert mc["runs"] == 8 and mc["success_rate"] == 1.0 and mc["near_truth_rate"] == 1.0
    assert res.status == "converged"


def test_bad_problem_definitions_are_typed_errors(rng):
    rec = sine_data(0.0, rng)
    with pytest.raises(ProblemError, match="lower bound 2 > upper bound 1"):
        CalibrationProblem(sine_model(), [ParameterBlock("a", lower=2.0, upper=1.0)], [Channel("y")], rec)
    with pytest.raises(UnknownName, match="unknown parameter 'd'"):
        CalibrationProblem(sine_model(), [ParameterBlock("d")], [Channel("y")], rec)
    with pytest.raises(UnknownName, match="unknown model output 'z'"):
        CalibrationProblem(sine_model(), blocks(), [Channel("y", output="z")], rec)
    with pytest.raises(DataError, match="2 residuals for 3 unknown"):
        pass_ = CalibrationProblem(sine_model(), blocks(), [Channel("y")], rec.rows(np.arange(2)))  # noqa: F841
    with pytest.raises(DataError, match="missing column"):
        CalibrationProblem(sine_model(), blocks(), [Channel("y")], Recording({"u": rec.columns["u"]}))
    with pytest.raises(ProblemError, match="sigma must be a positive"):
        Channel("y", sigma=0.0)


def test_compiled_callbacks_give_the_expanded_solution(rng):
    from exo_opt.calibration import SolverSettings

    rec = sine_data(0.01, rng)
    a = CalibrationProblem(sine_model(), blocks(), [Channel("y", sigma=0.01)], rec)
    b = CalibrationProblem(sine_model(), blocks(), [Channel("y", sigma=0.01)], rec,
                           settings=SolverSettings(compile=False))
    sa, sb = a.solve(), b.solve()
    assert a.compiled and not b.compiled
    assert np.max(np.abs(sa.theta - sb.theta)) < 1e-10 and sa.cost == pytest.approx(sb.cost, rel=1e-12)
    assert abs(sa.iterations - sb.iterations) <= 2  # rounding differs in the last digits


def test_variable_projection_eliminates_the_offset_and_keeps_the_minimizer(rng):
    """c enters y = a sin(b u) + c affinely with a constant coefficient: it is eliminated, and
    the reduced IPOPT problem reaches the full problem's optimum."""
    from exo_opt.calibration import SolverSettings

    rec = sine_data(0.02, rng)
    a = CalibrationProblem(sine_model(), blocks(), [Channel("y", sigma=0.02)], rec)
    b = CalibrationProblem(sine_model(), blocks(), [Channel("y", sigma=0.02)], rec,
                           settings=SolverSettings(separable=False))
    sa, sb = a.solve(), b.solve()
    assert a.eliminated == ["c"] and sa.eliminated == ["c"] and sb.eliminated == []
    assert sa.success and np.max(np.abs(sa.theta - sb.theta)) < 1e-9
    assert sa.cost == pytest.approx(sb.cost, rel=1e-12)
    # identifiability is computed on the full parameter vector either way
    assert sa.identifiability.rank == sb.identifiability.rank == 3
    assert sa.identifiability.intervals["c"] == pytest.approx(sb.identifiability.intervals["c"], rel=1e-6)


def test_variable_projection_falls_back_when_the_eliminated_parameter_hits_its_bound(rng):
    """Truth c = 0.2 but c <= 0.1: the projected optimum leaves the box, so the full problem is
    solved (warm-started) and c ends on its bound."""
    rec = sine_data(0.0, rng)
    pb = CalibrationProblem(sine_model(), [ParameterBlock("a"), ParameterBlock("b"),
                                           ParameterBlock("c", lower=-1.0, upper=0.1)],
                            [Channel("y", sigma=0.01)], rec)
    sol = pb.solve()
    assert pb.eliminated == ["c"] and sol.eliminated == []
    assert sol.success and sol.theta[2] == pytest.approx(0.1, abs=1e-7)


def test_variable_projection_finds_no_affine_parameter_where_coefficients_depend_on_others():
    from exo_opt.calibration import compiled_nlp

    m = sine_model()
    # a multiplies sin(b u) (depends on b), b is inside the sine: only c qualifies
    assert compiled_nlp.affine_parameters(m, lambda x: x, 3, [0]) == [2]
