"""Rigid-body identification benchmark (target: identification at least as fast as a plain
numpy least squares of the same regressor model, ratio ≥ 1 in one run, same answer).

``rigid_body_identification_tiago``: the TIAGo identification recording (FIGAROH examples,
Apache-2.0; 8 joints, 5 torque channels, about 4 000 samples in the fit half) conditioned
once; both sides start from the same augmented regressor X (inertial + friction columns),
torques and row weights, and return the base parameters of the weighted least squares:
exo_opt by the column-scaled normal equations of the base columns (Cholesky, one BLAS
thread), the baseline by ``numpy.linalg.lstsq`` (SVD) on the stacked weighted base
regressor, both with one BLAS thread. ``max_relative_difference`` compares the two answers. The physically
consistent IPOPT estimate on the same data is timed once and reported beside them.
Without the recording the case runs on 8 000 random states of the repository's cable arm
(synthetic torques with friction and noise).
"""

from __future__ import annotations


import numpy as np

from exo_opt.bench import BenchCase, Goal
from exo_opt.data import bundled, development_recording

_EFFORT = development_recording("real/tiago/effort.csv")
TIAGO = _EFFORT.parent if _EFFORT is not None else None  # the real TIAGo run, where there is one


def _tiago_inputs():
    from exo_opt.problems import load_problem
    from exo_opt.problems import RunOptions

    pb = load_problem(bundled("problems/tiago_arm_identification.toml"))
    files = [TIAGO / f for f in ("position.csv", "velocity.csv", "effort.csv")]
    opts = RunOptions(progress=False, data=files[0], data_files=tuple(files))
    res = pb.run(opts)
    st, mo = res.ident.setup, res.motion
    h = mo.t.size // 2
    return st, mo.q[:h], mo.v[:h], mo.a[:h], mo.tau[:h], "TIAGo recording, fit half"


def _synthetic_inputs():
    from exo_opt.dynamics.identification import FrictionModel, make_setup
    from exo_opt.dynamics.rigid_body import RigidBodyModel

    m = RigidBodyModel(bundled("urdf/cable_arm.urdf"), ["shoulder_rx", "shoulder_ry", "shoulder_rz", "elbow"])
    st = make_setup(m, FrictionModel(0.01))
    q, v, a = m.random_states(8000, seed=1)
    rng = np.random.default_rng(2)
    x = st.x_nominal.copy()
    x[st.n_inertial:] = rng.uniform(0.05, 0.5, x.size - st.n_inertial)
    tau = st.regressor(q, v, a) @ x + 0.01 * rng.standard_normal((8000, m.n))
    return st, q, v, a, tau, "cable arm, 8 000 random states"


def _setup():
    from exo_opt.dynamics.identification import (NormalEquations, base_least_squares, consistent_fit,
                                                 residual_weights)
    from exo_opt.executor import small_blas

    st, q, v, a, tau, what = _tiago_inputs() if TIAGO is not None else _synthetic_inputs()
    X = st.regressor(q, v, a)
    with small_blas():
        w = residual_weights(st, X, tau)
    state = {}

    def run_exo():
        with small_blas():
            state["exo"] = base_least_squares(st, X, tau, w)

    def run_numpy():
        with small_blas():  # the same BLAS threading on both sides
            Xb = st.base.columns(X)[:, st.fit, :] * w[st.fit][None, :, None]
            tw = (tau[:, st.fit] * w[st.fit][None, :]).reshape(-1)
            state["numpy"] = np.linalg.lstsq(Xb.reshape(-1, Xb.shape[2]), tw, rcond=None)[0]

    run_exo()
    run_numpy()
    with small_blas():
        sol = consistent_fit(st, NormalEquations.build(X, tau, st.fit, w))
    diff = np.max(np.abs(state["exo"] - state["numpy"]) / np.maximum(np.abs(state["numpy"]), 1e-3))
    info = {"data": what, "rows": int(tau.shape[0] * st.fit.sum()), "base_parameters": st.base.rank,
            "max_relative_difference": f"{diff:.1e}",
            "consistent_ipopt_s": f"{sol.time_s:.2f}", "consistent_iterations": sol.iterations}
    return run_exo, run_numpy, info


def cases(quick: bool) -> list[BenchCase]:
    return [BenchCase("rigid_body_identification_tiago", "numpy.linalg.lstsq, same weighted base regressor",
                      _setup, repeats=3 if quick else 9, goal=Goal(min_ratio=1.0))]
