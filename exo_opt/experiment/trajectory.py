"""Continuous excitation trajectories: Fourier joint paths optimized by IPOPT.

Each model input (joint coordinate) i follows a finite Fourier series of period T (the
recording duration), so the path is smooth and starts where it ends:

    u_i(t) = c_i + Σ_{h=1..H} a_ih sin(h ω t) + b_ih cos(h ω t),      ω = 2π / T.

Joint ranges and the speed limit are linear in the coefficients and are imposed at every
sample of the bench rate (t_k = k / rate, k = 0 … N−1):

    u_min,i + m ≤ u_i(t_k) ≤ u_max,i − m,      |u̇_i(t_k)| ≤ v_max − m_v

(m, m_v: small safety margins), first on a coarse time grid (2 Hz), then verified at the bench
rate (the grid is refined and the path re-optimized if a sample between grid points
leaves the limits). The objective is a criterion (:mod:`.criteria`) of the
calibration's expected Fisher information when ``n_samples`` of the N recorded samples are
drawn at random (the calibration's ``random`` selection):

    I(c, a, b) = P + (n_samples / G) Σ_{g=1..G} B(u(t_g))ᵀ B(u(t_g)),

on G quadrature times t_g spread over the period, B the weighted fit Jacobian of
:mod:`.fisher` (weights with the input noise propagated through the exact sensitivities).
IPOPT gets the exact gradient from CasADi (the Hessian by limited-memory quasi-Newton).

E-optimal paths (criterion ``e``, maximize λ_min(I)) optimize a smooth surrogate of the
non-smooth smallest eigenvalue, Kiefer's φ_p criterion (:func:`.selection.symbolic_cost`):
(1/p) log tr I⁻ᵖ with p = 16, which lies between −log λ_min and −log λ_min + (log n)/p
(tr I⁻ᵖ = Σ λ_i⁻ᵖ is dominated by the smallest eigenvalue). The reported cost is the
exact −λ_min of the designed path.

Robust (pseudo-Bayesian) design: with linearization points θ_1 … θ_R (prior draws,
:func:`~exo_opt.experiment.fisher.prior_draws`) the objective is the mean criterion
(1/R) Σ_j φ(I(c, a, b; θ_j)), each I_j built as above with B evaluated at θ_j. A direction
with no information at θ₀ (entering only to second order there) then still shapes the path.
Models with latent per-sample variables (closed chains) are designed by sample selection or
as a sweep whose every pose closes (:mod:`.sweep`) instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from exo_opt.errors import ProblemError, SolverError
from exo_opt.experiment import criteria
from exo_opt.experiment.fisher import FisherModel, sensitivity_function
from exo_opt.experiment.selection import symbolic_cost


@dataclass(frozen=True)
class Limits:
    """Where a recording must stay: per-input ranges [SI], speed limit [unit/s], longest
    duration [s] and the sample rate [Hz] (a bench spec's ``[limits]``)."""

    lower: tuple
    upper: tuple
    speed_max: float = np.inf
    duration_max: float = np.inf
    rate: float = 50.0

    def check(self, names: list[str], duration: float) -> None:
        """One-line :class:`ProblemError` when no trajectory can satisfy the limits."""
        if len(self.lower) != len(names) or len(self.upper) != len(names):
            raise ProblemError(f"limits: q_min / q_max need {len(names)} values ({', '.join(names)}), "
                               f"got {len(self.lower)} / {len(self.upper)}")
        for n, lo, hi in zip(names, self.lower, self.upper):
            if not (np.isfinite(lo) and np.isfinite(hi)) or lo >= hi:
                raise ProblemError(f"limits: no trajectory can satisfy the range of '{n}': "
                                   f"[{lo:g}, {hi:g}] is empty or unbounded")
        if not self.speed_max > 0:
            raise ProblemError(f"limits: speed_max must be > 0 rad/s, got {self.speed_max:g}")
        if not self.rate > 0:
            raise ProblemError(f"limits: rate must be > 0 Hz, got {self.rate:g}")
        if not 0 < duration <= self.duration_max:
            raise ProblemError(f"limits: duration {duration:g} s not in (0, {self.duration_max:g}] s")
        if duration * self.rate < 2:
            raise ProblemError(f"limits: duration {duration:g} s at {self.rate:g} Hz gives fewer than 2 samples")


@dataclass
class FourierPath:
    """u(t) = c + Σ_h a_h sin(hωt) + b_h cos(hωt) per input (module docstring).

    c: (n_u,); a, b: (n_u, H) [SI]; period: T [s].
    """

    c: np.ndarray
    a: np.ndarray
    b: np.ndarray
    period: float

    @staticmethod
    def basis(t: np.ndarray, H: int, period: float) -> tuple[np.ndarray, np.ndarray]:
        """(Φ, Φ̇): (len(t), 1 + 2H) rows [1, sin(hωt), cos(hωt)] and their time derivatives."""
        w = 2 * np.pi / period
        h = np.arange(1, H + 1)
        wt = np.outer(t, h) * w
        Phi = np.hstack([np.ones((len(t), 1)), np.sin(wt), np.cos(wt)])
        dPhi = np.hstack([np.zeros((len(t), 1)), w * h * np.cos(wt), -w * h * np.sin(wt)])
        return Phi, dPhi

    def coefficients(self) -> np.ndarray:
        return np.hstack([self.c[:, None], self.a, self.b])

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Inputs (n_u, len(t)) [SI]."""
        Phi, _ = self.basis(np.asarray(t, float), self.a.shape[1], self.period)
        return self.coefficients() @ Phi.T

    def speed(self, t: np.ndarray) -> np.ndarray:
        """Input rates (n_u, len(t)) [SI/s]."""
        _, dPhi = self.basis(np.asarray(t, float), self.a.shape[1], self.period)
        return self.coefficients() @ dPhi.T


@dataclass
class TrajectoryDesign:
    """Result of :func:`design_trajectory`: the path, its samples and the solver's account."""

    path: FourierPath
    t: np.ndarray
    U: np.ndarray
    cost: float
    cost_start: float
    iterations: int
    status: str
    success: bool


def _start(limits: Limits, n_u: int, H: int, period: float) -> FourierPath:
    """A feasible, deterministic start: each joint swings over half its range at its own
    harmonic (so the joints are not in phase)."""
    lo, hi = np.array(limits.lower, float), np.array(limits.upper, float)
    c = 0.5 * (lo + hi)
    a = np.zeros((n_u, H))
    b = np.zeros((n_u, H))
    w = 2 * np.pi / period
    for i in range(n_u):
        h = 1 + (i % H)
        amp = 0.25 * (hi[i] - lo[i])
        if np.isfinite(limits.speed_max):
            amp = min(amp, 0.5 * limits.speed_max / (h * w))
        a[i, h - 1] = amp
        b[i, (h + i) % H] = 0.5 * amp
        if np.isfinite(limits.speed_max):
            b[i, (h + i) % H] = min(0.5 * amp, 0.25 * limits.speed_max / (((h + i) % H + 1) * w))
    return FourierPath(c, a, b, period)


def design_trajectory(fisher: FisherModel, limits: Limits, duration: float, n_samples: int,
                      criterion: str = "d", harmonics: int = 6, quadrature: int = 150,
                      T: np.ndarray | None = None, n_target: int = 1, margin: float = 1e-2,
                      max_iter: int = 150, print_level: int = 0,
                      thetas: np.ndarray | None = None, basis: np.ndarray | None = None) -> TrajectoryDesign:
    """Fourier path minimizing ``criterion`` of the expected information (module docstring).

    fisher: the problem's :class:`FisherModel` (model without latent variables);
    limits, duration [s]: where and how long; n_samples: samples the calibration draws;
    harmonics H; quadrature G: times the information is integrated on; margin: kept inside
    the ranges [SI] and below the speed limit [SI/s]; thetas: (R, n_θ) full parameter
    vectors [SI] to average the criterion over (robust design; default: ``fisher.theta``
    only, the local design); T: the target matrix, or one per row of ``thetas``; basis: V
    (n_free × r) of :func:`.criteria.informed_basis`, the criterion is that of Vᵀ I V.
    """
    criteria.check(criterion)
    model, problem = fisher.model, fisher.problem
    if model.n_latent or model.n_aux:
        raise ProblemError(f"{problem.name}: trajectory design needs a model without latent or auxiliary "
                           f"variables; design a sample selection (--design samples) or a sweep (--design sweep)")
    names = [s.name for s in problem.inputs]
    limits.check(names, duration)
    n_u, H = len(names), int(harmonics)
    t = np.arange(int(round(duration * limits.rate))) / limits.rate
    Phi, dPhi = FourierPath.basis(t, H, duration)
    tg = (np.arange(quadrature) + 0.5) * duration / quadrature
    Phig, _ = FourierPath.basis(tg, H, duration)
    lo, hi = np.array(limits.lower, float), np.array(limits.upper, float)

    C = ca.MX.sym("C", n_u, 1 + 2 * H)
    Ug = C @ ca.DM(Phig.T)  # n_u × G
    # per-sample weighted information at the linearization point (SX, mapped over G)
    f = sensitivity_function(model, problem, fisher.fit_outputs)
    pp = problem.params
    prior = criteria.reduce(fisher.prior, basis)
    n_p = prior.shape[0]
    thetas = np.atleast_2d(fisher.theta if thetas is None else np.asarray(thetas, float))
    Ts = list(T) if isinstance(T, (list, tuple)) else [T] * len(thetas)
    if len(Ts) != len(thetas):
        raise ValueError("one target matrix per linearization point")
    u = ca.SX.sym("u", n_u)
    sig_c = ca.DM([c.sigma for c in problem.fit_channels])
    sig_u = ca.DM([s.sigma for s in problem.inputs])
    Isym = ca.SX.sym("I", n_p, n_p)
    crits = {}
    J = 0
    infos = []
    for th, Tj in zip(thetas, Ts):
        # per-sample weighted information at this linearization point (SX, mapped over G)
        x_lin = ca.DM((th[pp.free] - pp.nominal[pp.free]) / pp.scale)
        Jx, Ju, _, _ = f(x_lin, u, ca.SX.zeros(0, 1), ca.SX.zeros(0, 1))
        w = 1 / ca.sqrt(sig_c ** 2 + (Ju ** 2) @ (sig_u ** 2))
        B = ca.diag(w) @ Jx
        if basis is not None:
            B = B @ ca.DM(basis)
        m_fun = ca.Function("info_sample", [u], [ca.vec(B.T @ B)])
        Msum = ca.sum2(m_fun.map(quadrature)(Ug))
        I = ca.DM(prior) + (n_samples / quadrature) * ca.reshape(Msum, n_p, n_p)
        infos.append(I)
        key = id(Tj)
        if key not in crits:
            crits[key] = ca.Function("criterion", [Isym], [symbolic_cost(criterion, Isym, Tj, n_target)])
        J = J + crits[key](I) / len(thetas)
    Cv = ca.vec(C)
    info_fun = ca.Function("information", [Cv], infos)
    exact_e = criterion == "e"
    if exact_e:   # the exact criterion: mean −λ_min of the information matrices
        def cost_fun(c):
            return float(np.mean([criteria.cost("e", np.array(I)) for I in info_fun(c)]))
    else:
        cost_fun = ca.Function("cost", [Cv], [J])
    vmax_all = limits.speed_max if np.isfinite(limits.speed_max) else np.inf
    opts = {"ipopt.print_level": print_level, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-6,
            "ipopt.max_iter": max_iter, "ipopt.hessian_approximation": "limited-memory",
            "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 10, "error_on_fail": False}
    start = _start(limits, n_u, H, duration)
    x0 = start.coefficients().ravel(order="F")
    cost_start = float(cost_fun(x0))
    n_c = x0.size
    # the limits hold on a coarse grid with a margin; verified (and the grid refined) at the
    # bench rate afterwards
    n_grid = min(len(t), max(8 * H, int(np.ceil(duration * 2))))
    passes = 0
    for _ in range(4):
        passes += 1
        tc = np.linspace(0.0, duration, n_grid, endpoint=False)
        Phc, dPhc = FourierPath.basis(tc, H, duration)
        g = ca.vertcat(ca.vec(C @ ca.DM(Phc.T)), ca.vec(C @ ca.DM(dPhc.T)))
        vmax = vmax_all - margin
        lbg = np.concatenate([np.repeat((lo + margin)[:, None], n_grid, 1).ravel(order="F"),
                              np.full(n_u * n_grid, -vmax)])
        ubg = np.concatenate([np.repeat((hi - margin)[:, None], n_grid, 1).ravel(order="F"),
                              np.full(n_u * n_grid, vmax)])
        solver = ca.nlpsol("trajectory_design", "ipopt", {"x": Cv, "f": J, "g": g}, opts)
        sol = solver(x0=x0, lbg=lbg, ubg=ubg)
        st = solver.stats()
        xs_opt = np.array(sol["x"]).ravel()
        coef = xs_opt[:n_c].reshape((n_u, 1 + 2 * H), order="F")
        path = FourierPath(coef[:, 0], coef[:, 1:H + 1], coef[:, H + 1:], duration)
        U = path(t)
        ok = np.all(np.isfinite(U))
        inside = ok and np.all(U >= lo[:, None]) and np.all(U <= hi[:, None])
        fast = ok and np.all(np.abs(path.speed(t)) <= vmax_all)
        if inside and fast:
            break
        n_grid = min(len(t), 2 * n_grid)
        x0 = xs_opt
    else:
        raise SolverError(f"trajectory design: IPOPT ended ({st.get('return_status')}) with a path outside "
                          f"the limits; no feasible excitation found")
    cost = float(cost_fun(coef.ravel(order="F"))) if exact_e else float(sol["f"])
    return TrajectoryDesign(path, t, U, cost, cost_start, int(st.get("iter_count", -1)),
                            str(st.get("return_status")), bool(st.get("success", False)))
