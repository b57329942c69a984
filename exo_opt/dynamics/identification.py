"""Identification of inertial parameters and joint friction from joint torques.

Model of the measured torque of actuated joint j at sample k:

    τ_jk = Y_j(q_k, q̇_k, q̈_k) π + f_v,j q̇_jk + f_c,j tanh(q̇_jk / v_s) + τ_0,j + I_a,j q̈_jk,

π the standard inertial parameters (:mod:`exo_opt.dynamics.rigid_body`), f_v viscous friction
[N·m·s/rad], f_c Coulomb friction [N·m] with the sign smoothed over the stated velocity
scale v_s [rad/s] (tanh reaches 0.76 at v_s), τ_0 a constant offset [N·m] and I_a the
reflected actuator (rotor) inertia [kg·m²] (N, kg, N·s/m on prismatic joints). The model is
linear in x = [π; φ], φ the four friction/actuator parameters per fitted joint:
τ = X x, X = [Y, F] the augmented regressor.

Two estimates on the same rows and weights (row weight w_j = 1/σ_j, σ_j the RMS residual of
a first unweighted base-parameter fit of joint j):

(a) **plain weighted least squares** on the base regressor (the FIGAROH practice):
    β̂ = argmin ‖diag(w)(X_B β − τ)‖², solved from the column-scaled normal equations by
    Cholesky; X_B the base columns (:mod:`exo_opt.dynamics.base_parameters`).
(b) **physically consistent**: x(θ, φ) with each body's π from its log-Cholesky θ
    (:mod:`exo_opt.dynamics.pseudo_inertia`, pseudo-inertia positive definite by
    construction), f_v, f_c, I_a ≥ 0, solved with CasADi/IPOPT:

        min  (1/N_r) ‖diag(w)(X x − τ)‖² + (λ / n_b) Σ_b [−log det(J₀,b⁻¹ J_b) + tr(J₀,b⁻¹ J_b) − 4],

    N_r the number of rows, λ the prior weight and the bracket the log-det (entropic)
    divergence of body b's pseudo-inertia J_b from the URDF's J₀,b (zero at J_b = J₀,b,
    infinite on the boundary of consistency; log det J_b = 2(4α + d1 + d2 + d3) is linear in
    θ). The data term is evaluated from the normal equations (XᵀWX, XᵀWτ), so the NLP size
    does not grow with the recording. The prior holds the directions the data cannot see
    (the non-base combinations) near the URDF values; on the identifiable ones it weighs
    λ against a data term of order 1 per row.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from exo_opt.dynamics.base_parameters import BaseParameters, base_parameters
from exo_opt.dynamics.pseudo_inertia import (log_cholesky_factor, log_cholesky_from_parameters,
                                             log_det_from_log_cholesky, min_eigenvalues,
                                             parameters_from_log_cholesky, parameters_from_pseudo_inertia,
                                             pseudo_inertia)
from exo_opt.dynamics.rigid_body import RigidBodyModel
from exo_opt.errors import ProblemError, SolverError
from exo_opt.executor import small_blas

EXPAND = False  # MX graph: building the expanded SX Hessian costs more than it saves here
FRICTION_TERMS = ("viscous", "coulomb", "offset", "actuator_inertia")
FRICTION_UNITS = {"revolute": ("N·m·s/rad", "N·m", "N·m", "kg·m²"), "prismatic": ("N·s/m", "N", "N", "kg")}


@dataclass(frozen=True)
class FrictionModel:
    """Joint-level terms added to the rigid-body torque. velocity_scale: v_s of the smooth
    Coulomb sign tanh(q̇ / v_s) [rad/s or m/s]; terms: which of ``FRICTION_TERMS`` to use."""

    velocity_scale: float = 0.01
    terms: tuple[str, ...] = FRICTION_TERMS

    def __post_init__(self):
        if not self.velocity_scale > 0:
            raise ProblemError(f"Coulomb velocity scale must be > 0, got {self.velocity_scale}")
        bad = [t for t in self.terms if t not in FRICTION_TERMS]
        if bad:
            raise ProblemError(f"unknown friction term '{bad[0]}'; valid: {', '.join(FRICTION_TERMS)}")

    def columns(self, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """(N, n, n·len(terms)) regressor of the joint terms: joint j's columns act on row j."""
        N, n = v.shape
        cols = {"viscous": v, "coulomb": np.tanh(v / self.velocity_scale), "offset": np.ones_like(v),
                "actuator_inertia": a}
        m = len(self.terms)
        F = np.zeros((N, n, n * m))
        for j in range(n):
            for i, term in enumerate(self.terms):
                F[:, j, j * m + i] = cols[term][:, j]
        return F


@dataclass
class IdentificationSetup:
    """Everything both estimates share.

    model; friction; fit: (n,) bool, joints whose torque channel is fitted; names, units:
    of x = [π; φ]; base: base-parameter structure of X on the fitted rows (from random
    states); x_nominal: [π_URDF; 0]; prior_weight λ.
    """

    model: RigidBodyModel
    friction: FrictionModel
    fit: np.ndarray
    names: list[str]
    units: list[str]
    base: BaseParameters
    x_nominal: np.ndarray
    prior_weight: float = 1e-3

    @property
    def n_inertial(self) -> int:
        return 10 * self.model.n_bodies

    def regressor(self, q, v, a) -> np.ndarray:
        """Augmented regressor X (N, n, p)."""
        return np.concatenate([self.model.regressor(q, v, a), self.friction.columns(v, a)], axis=2)


def make_setup(model: RigidBodyModel, friction: FrictionModel, fit: np.ndarray | None = None,
               prior_weight: float = 1e-3, structural_samples: int = 300, seed: int = 0) -> IdentificationSetup:
    """Names, units, nominal values and the base structure of X restricted to the fitted
    joints' rows, from ``structural_samples`` random states (fixed seed)."""
    with small_blas():
        return _make_setup(model, friction, fit, prior_weight, structural_samples, seed)


def _make_setup(model, friction, fit, prior_weight, structural_samples, seed) -> IdentificationSetup:
    fit = np.ones(model.n, bool) if fit is None else np.asarray(fit, bool)
    if not fit.any():
        raise ProblemError("no joint torque to fit")
    names = model.parameter_names + [f"{j}.{t}" for j in model.joints for t in friction.terms]
    units = model.parameter_units + [FRICTION_UNITS[k][FRICTION_TERMS.index(t)]
                                     for k in model.kinds for t in friction.terms]
    x0 = np.concatenate([model.standard_parameters(), np.zeros(model.n * len(friction.terms))])
    setup = IdentificationSetup(model, friction, fit, names, units, None, x0, prior_weight)
    q, v, a = model.random_states(structural_samples, seed)
    X = setup.regressor(q, v, a)[:, fit, :].reshape(-1, len(names))
    setup.base = base_parameters(X, names)
    return setup


@dataclass
class NormalEquations:
    """Weighted normal equations of the rows of the fitted joints: H = XᵀW²X, g = XᵀW²τ,
    c = τᵀW²τ, rows N_r (W = diag of the row weights)."""

    H: np.ndarray
    g: np.ndarray
    c: float
    rows: int

    @classmethod
    def build(cls, X: np.ndarray, tau: np.ndarray, fit: np.ndarray, w: np.ndarray) -> "NormalEquations":
        Xw = (X[:, fit, :] * w[fit][None, :, None]).reshape(-1, X.shape[2])
        tw = (tau[:, fit] * w[fit][None, :]).reshape(-1)
        return cls(Xw.T @ Xw, Xw.T @ tw, float(tw @ tw), int(tw.size))

    def cost(self, x: np.ndarray) -> float:
        """Mean weighted squared residual (1/N_r)‖W(Xx − τ)‖²."""
        return float((x @ self.H @ x - 2 * self.g @ x + self.c) / self.rows)


def solve_least_squares(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    """argmin of xᵀHx − 2gᵀx for H positive definite: Jacobi-scaled Cholesky."""
    d = np.sqrt(np.maximum(np.diag(H), 1e-300))
    Hs = H / d[:, None] / d[None, :]
    try:
        c = scipy.linalg.cho_factor(Hs, check_finite=False)
    except np.linalg.LinAlgError:
        raise SolverError("the base regressor is rank deficient on these data: the recording does not "
                          "excite every base parameter") from None
    return scipy.linalg.cho_solve(c, g / d, check_finite=False) / d


def base_least_squares(setup: IdentificationSetup, X: np.ndarray, tau: np.ndarray,
                       w: np.ndarray) -> np.ndarray:
    """(a) plain weighted least squares: base parameters β̂ (r,) on the base columns of X."""
    Xb = setup.base.columns(X)
    ne = NormalEquations.build(Xb, tau, setup.fit, w)
    return solve_least_squares(ne.H, ne.g)


def residual_weights(setup: IdentificationSetup, X: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """w_j = 1/σ_j, σ_j the RMS residual of joint j after an unweighted base least squares
    (weights of unfitted joints are 0)."""
    beta = base_least_squares(setup, X, tau, setup.fit.astype(float))
    r = setup.base.columns(X) @ beta - tau
    sig = np.sqrt(np.mean(r ** 2, axis=0))
    w = np.zeros(setup.model.n)
    w[setup.fit] = 1.0 / np.maximum(sig[setup.fit], 1e-12)
    return w


def prior_scales(setup: IdentificationSetup) -> np.ndarray:
    """Per-parameter scales s_i [kg, kg·m, kg·m²]: mass max(m, 0.1 kg), first moments 0.1 m ×
    that, inertias (0.1 m)² × that (the metric of :meth:`Identification.baseline_standard`)."""
    m = np.maximum(setup.x_nominal[:setup.n_inertial:10], 0.1)
    per = np.array([1.0, 0.1, 0.1, 0.1] + [0.01] * 6)
    return (m[:, None] * per[None, :]).reshape(-1)


@dataclass
class ConsistentSolution:
    """x [π; φ] (p,); theta: log-Cholesky parameters (n_b, 10); iterations; time_s; status;
    cost: mean weighted squared residual; prior: λ-weighted divergence from the URDF."""

    x: np.ndarray
    theta: np.ndarray
    iterations: int
    time_s: float
    status: str
    cost: float
    prior: float


def nominal_pseudo_inertias(setup: IdentificationSetup, floor: float = 1e-6) -> list[np.ndarray]:
    """URDF pseudo-inertias J₀ of the bodies, each lifted to λ_min ≥ floor·max(1, m) when
    the URDF inertial is not physically consistent (the prior needs J₀ ≻ 0)."""
    out = []
    for b in range(setup.model.n_bodies):
        J = pseudo_inertia(setup.x_nominal[10 * b:10 * b + 10])
        lo = floor * max(1.0, J[3, 3])
        lam = np.linalg.eigvalsh(J)[0]
        out.append(J + (lo - lam) * np.eye(4) if lam < lo else J)
    return out


def consistent_fit(setup: IdentificationSetup, ne: NormalEquations, tol: float = 1e-9,
                   max_iter: int = 500) -> ConsistentSolution:
    """(b) the physically consistent estimate by CasADi/IPOPT (see module docstring).

    ne: normal equations of the full augmented regressor X (p columns). Starts from the
    (lifted) URDF inertials and the friction of a least-squares fit with those inertials.
    """
    import casadi as ca

    nb, nt, ni = setup.model.n_bodies, len(setup.friction.terms), setup.n_inertial
    J0 = nominal_pseudo_inertias(setup)
    th0 = np.concatenate([log_cholesky_from_parameters(parameters_from_pseudo_inertia(J)) for J in J0])
    fit_idx = np.flatnonzero(setup.fit)
    phi_idx = np.array([ni + j * nt + i for j in fit_idx for i in range(nt)], dtype=int)
    th = ca.SX.sym("theta", 10 * nb)
    pis, div = [], 0
    for b in range(nb):
        tb = th[10 * b:10 * b + 10]
        U = log_cholesky_factor(tb, ca.exp, ca.SX.zeros)
        J = ca.mtimes(U, U.T)
        pis.extend(parameters_from_pseudo_inertia(J))
        J0inv = np.linalg.inv(J0[b])
        div += (-log_det_from_log_cholesky(tb) + np.linalg.slogdet(J0[b])[1]
                + ca.sum1(ca.sum2(ca.DM(J0inv) * J)) - 4)
    inertial = ca.Function("inertial", [th], [ca.vertcat(*pis), div])
    z = ca.MX.sym("z", 10 * nb + phi_idx.size)
    pi_mx, div_mx = inertial(z[:10 * nb])
    xk = ca.vertcat(pi_mx, z[10 * nb:])
    keep = np.concatenate([np.arange(ni), phi_idx])
    H, g = ne.H[np.ix_(keep, keep)], ne.g[keep]
    data = (ca.bilin(ca.DM(H), xk, xk) - 2 * ca.dot(ca.DM(g), xk) + ne.c) / ne.rows
    prior = setup.prior_weight * div_mx / nb
    lbz = np.full(z.shape[0], -np.inf)
    for k, gi in enumerate(phi_idx):
        if setup.friction.terms[(gi - ni) % nt] in ("viscous", "coulomb", "actuator_inertia"):
            lbz[10 * nb + k] = 0.0
    # friction start: least squares with the URDF inertials, clipped into its bounds
    x0 = np.concatenate([parameters_from_pseudo_inertia(J) for J in J0])
    Hp = ne.H[np.ix_(phi_idx, phi_idx)]
    gp = ne.g[phi_idx] - ne.H[np.ix_(phi_idx, np.arange(ni))] @ x0
    try:
        ph0 = np.maximum(solve_least_squares(Hp, gp), lbz[10 * nb:])
    except SolverError:
        ph0 = np.zeros(phi_idx.size)
    solver = ca.nlpsol("consistent", "ipopt", {"x": z, "f": data + prior},
                       {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": tol,
                        "ipopt.max_iter": max_iter, "expand": EXPAND})
    t0 = time.perf_counter()
    sol = solver(x0=np.concatenate([th0, ph0]), lbx=lbz, ubx=np.full(z.shape[0], np.inf))
    elapsed = time.perf_counter() - t0
    stats = solver.stats()
    zs = np.asarray(sol["x"]).reshape(-1)
    theta = zs[:10 * nb].reshape(nb, 10)
    x = np.zeros(len(setup.names))
    x[:ni] = np.concatenate([parameters_from_log_cholesky(t) for t in theta])
    x[phi_idx] = zs[10 * nb:]
    f_prior = float(inertial(zs[:10 * nb])[1]) * setup.prior_weight / nb
    return ConsistentSolution(x, theta, int(stats.get("iter_count", -1)), elapsed,
                              "converged" if stats.get("success") else str(stats.get("return_status")),
                              ne.cost(x), f_prior)


def rms_per_joint(pred: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """RMS of (pred − τ) per joint [N·m | N]."""
    return np.sqrt(np.mean((pred - tau) ** 2, axis=0))


@dataclass
class Identification:
    """Both estimates on one fit set and their validation on another.

    fields keyed "fit" / "validation": rms [N·m] per joint of the nominal model (URDF
    inertials, no friction), of (a) the baseline and of (b) ours.
    """

    setup: IdentificationSetup
    weights: np.ndarray
    beta_baseline: np.ndarray
    consistent: ConsistentSolution
    rms: dict = field(default_factory=dict)

    @property
    def x(self) -> np.ndarray:
        return self.consistent.x

    @property
    def beta(self) -> np.ndarray:
        return self.setup.base.project(self.consistent.x)

    def min_eigenvalues(self) -> np.ndarray:
        return min_eigenvalues(self.x[:self.setup.n_inertial])

    def baseline_standard(self) -> np.ndarray:
        """Standard parameters closest (Euclidean, in the scaled units of the prior) to the
        URDF that reproduce the baseline's base parameters: x = x₀ + S K_Sᵀ⁺ (β − K x₀) —
        the baseline's own best case for a consistency check."""
        s = np.concatenate([prior_scales(self.setup), np.ones(len(self.setup.names) - self.setup.n_inertial)])
        K = self.setup.base.K
        x0 = self.setup.x_nominal
        Ks = K * s[None, :]
        dz = np.linalg.lstsq(Ks, self.beta_baseline - K @ x0, rcond=None)[0]
        return x0 + s * dz


def identify(setup: IdentificationSetup, fit_data: tuple, validation_data: tuple | None = None,
             tol: float = 1e-9) -> Identification:
    """Fit both estimates on ``fit_data`` = (q, v, a, τ) arrays (N, n) and report RMS per joint
    on it and on ``validation_data`` (same form; None: in-sample only)."""
    with small_blas():
        return _identify(setup, fit_data, validation_data, tol)


def _identify(setup, fit_data, validation_data, tol) -> Identification:
    q, v, a, tau = fit_data
    X = setup.regressor(q, v, a)
    w = residual_weights(setup, X, tau)
    beta_b = base_least_squares(setup, X, tau, w)
    ne = NormalEquations.build(X, tau, setup.fit, w)
    sol = consistent_fit(setup, ne, tol=tol)
    ident = Identification(setup, w, beta_b, sol)
    ident.rms["fit"] = evaluate(setup, ident, X, tau)
    if validation_data is not None:
        qv, vv, av, tv = validation_data
        ident.rms["validation"] = evaluate(setup, ident, setup.regressor(qv, vv, av), tv)
    return ident


def evaluate(setup: IdentificationSetup, ident: Identification, X: np.ndarray, tau: np.ndarray) -> dict:
    """RMS per joint [N·m | N] of the nominal model, the baseline and ours on (X, τ)."""
    return {"nominal": rms_per_joint(X @ setup.x_nominal, tau),
            "baseline": rms_per_joint(setup.base.columns(X) @ ident.beta_baseline, tau),
            "ours": rms_per_joint(X @ ident.x, tau)}
