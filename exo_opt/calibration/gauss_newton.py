"""Unconstrained calibration by a compiled residual/Jacobian and Levenberg–Marquardt.

For a pointwise model without latent variables or constraints (e.g. the cable model), the
calibration is a plain weighted least-squares problem in the free parameters θ_f,

    minimize ½‖r(θ_f)‖²,   r = [ vec(W ∘ (Ŷ(θ, U) − Y)) ;  (θ_f − μ) / σ_prior ],

the same residual the IPOPT problem and :func:`exo_opt.calibration.baselines.residual_vector`
minimize. :func:`residual_functions` compiles (CasADi → C) one function for r alone and
one for r with its exact Jacobian ∂r/∂θ_f (per-sample Jacobians from one mapped CasADi
graph), so any least-squares code can be handed the *same* residual and Jacobian.
:func:`levenberg_marquardt` solves it with one compiled evaluation of (½‖r‖², Jᵀr, JᵀJ)
per iteration, summed over the samples in C (the n_r × n_θ Jacobian never leaves it). In
the scaled unknowns x = (θ_f − θ_nominal)/scale the step solves

    (JᵀJ + λ diag(JᵀJ)) δ = −Jᵀr        (λ ≈ 0: Gauss–Newton; ×10 after a failed step),

and the cost along δ, nearly a parabola, is sampled at δ and at the parabola's minimizer
(cost-only evaluations, no Jacobian); bounds are kept by projection, with the bounds the
solution rests on held fixed in the step (:func:`bounded_gauss_newton`). It stops when the
Gauss–Newton model predicts a relative decrease below ``ftol``, the step is below ``xtol``
(relative), the cost decrease below ``ftol`` (relative) or the gradient below ``gtol``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from exo_opt.errors import ProblemError

_TRACE = False


@dataclass
class LeastSquaresFunctions:
    """r(θ_f) and (r, J)(θ_f) of a calibration problem on fixed rows (compiled).

    residual(theta_free) -> r; residual_jacobian(theta_free) -> (r, J) with J = ∂r/∂θ_f;
    n_residuals; the problem's parameters (bounds, scale) for the solvers.
    """

    residual: object
    residual_jacobian: object
    n_residuals: int
    params: object
    cost: object = None
    gauss_newton: object = None


def residual_functions(problem, rows: np.ndarray) -> LeastSquaresFunctions:
    """Compiled residual and exact Jacobian of ``problem`` on ``rows`` (module docstring)."""
    from exo_opt.model.compiled import fast_function

    m, p = problem.model, problem.params
    if m.n_latent or m.n_aux or not m.pointwise:
        raise ProblemError(f"{m.name}: the compiled least-squares path needs a pointwise model without latent "
                           "variables (use the IPOPT solve)")
    U = problem.input_matrix(problem.data, rows)
    Y = problem.data.matrix([c.column for c in problem.fit_channels], rows)
    W = problem.effective_weights(U)
    out_rows = [m.output_index(c.output) for c in problem.fit_channels]
    N, nf, ny = U.shape[1], p.n_free, len(out_rows)
    xf = ca.SX.sym("theta_free", nf)
    sel = np.zeros((len(p.names), nf))
    sel[p.free, np.arange(nf)] = 1.0
    u = ca.SX.sym("u", len(m.inputs))
    fixed = np.asarray(p.nominal, float).copy()
    fixed[p.free] = 0.0
    theta = ca.DM(fixed) + ca.DM(sel) @ xf       # θ: the free entries are the unknowns themselves
    yh, _ = m.symbolic(theta, u, ca.SX.zeros(0, 1), ca.SX.zeros(0, 1))
    yh = yh[out_rows]
    per_r = ca.Function("ls_sample", [xf, u], [yh])
    per_rj = ca.Function("ls_sample_jac", [xf, u], [yh, ca.jacobian(yh, xf)])
    # Gauss-Newton terms summed over the samples inside C: ½‖w∘(ŷ − y)‖², Jᵀr, JᵀJ
    ys, ws = ca.SX.sym("y", ny), ca.SX.sym("w", ny)
    e = ws * (yh - ys)
    Je = ws * ca.jacobian(yh, xf)  # row-wise weights (ws broadcast over columns)
    per_gn = ca.Function("ls_sample_gn", [xf, u, ys, ws], [0.5 * ca.sumsqr(e), Je.T @ e, Je.T @ Je])
    per_c = ca.Function("ls_sample_cost", [xf, u, ys, ws], [0.5 * ca.sumsqr(e)])
    # mapped (a loop over samples in the generated C), weighting and prior rows in numpy
    xm, Um = ca.MX.sym("theta_free", nf), ca.MX.sym("U", len(m.inputs), N)
    Ym, Wm = ca.MX.sym("Y", ny, N), ca.MX.sym("W", ny, N)
    fr = fast_function(ca.Function("ls_predict", [xm, Um], [per_r.map(N, "serial")(ca.repmat(xm, 1, N), Um)]))
    fj = fast_function(ca.Function("ls_predict_jac", [xm, Um],
                                   list(per_rj.map(N, "serial")(ca.repmat(xm, 1, N), Um))))
    fgn = fast_function(ca.Function("ls_gauss_newton", [xm, Um, Ym, Wm],
                                    list(per_gn.map(N, [True, False, False, False], [True, True, True])(xm, Um, Ym, Wm))))
    fc = fast_function(ca.Function("ls_cost", [xm, Um, Ym, Wm],
                                   [per_c.map(N, [True, False, False, False], [True])(xm, Um, Ym, Wm)]))
    prior = np.isfinite(p.std[p.free])
    mu, sd = p.nominal[p.free][prior], p.std[p.free][prior]
    Pm = np.zeros((int(prior.sum()), nf))
    Pm[np.arange(int(prior.sum())), np.flatnonzero(prior)] = 1.0 / sd
    Uc, Yc, Wc = (np.ascontiguousarray(a) for a in (U, Y, W))
    PtP = Pm.T @ Pm

    def residual(th):
        Yh = np.asarray(fr(th, Uc)[0]).reshape(ny, N)
        return np.concatenate([(W * (Yh - Y)).ravel(), Pm @ th - mu / sd])

    def residual_jacobian(th):
        Yh, J = fj(th, Uc)
        Yh = np.asarray(Yh).reshape(ny, N)
        J = np.asarray(J).reshape(ny, N, nf) * W[:, :, None]   # sample k's block: columns k·nf..
        return (np.concatenate([(W * (Yh - Y)).ravel(), Pm @ th - mu / sd]),
                np.vstack([J.reshape(ny * N, nf), Pm]))

    def cost(th):
        rp = Pm @ th - mu / sd
        return float(np.asarray(fc(th, Uc, Yc, Wc)[0]).reshape(-1)[0]) + 0.5 * float(rp @ rp)

    def gauss_newton(th):
        c, g, H = fgn(th, Uc, Yc, Wc)
        rp = Pm @ th - mu / sd
        return (float(np.asarray(c).reshape(-1)[0]) + 0.5 * float(rp @ rp),
                np.asarray(g, float).reshape(-1) + Pm.T @ rp, np.asarray(H, float).reshape(nf, nf) + PtP)

    return LeastSquaresFunctions(residual, residual_jacobian, ny * N + int(prior.sum()), p, cost, gauss_newton)


@dataclass
class LMResult:
    """theta_free: solution; cost: ½‖r‖²; iterations: Gauss-Newton evaluations (cost,
    Jᵀr, JᵀJ); converged; time_s [s]; reason: which test stopped it; residual_evaluations:
    cost-only evaluations of the line search."""

    theta_free: np.ndarray
    cost: float
    iterations: int
    converged: bool
    time_s: float
    reason: str
    residual_evaluations: int = 0


def bounded_gauss_newton(terms, cost_at, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                         xtol: float = 1e-10, ftol: float = 1e-10, gtol: float = 1e-10,
                         max_iter: int = 100, settle: float = 0.0) -> tuple[np.ndarray, float, int, bool, str, int]:
    """Levenberg–Marquardt on ½‖r(x)‖² with box bounds lo ≤ x ≤ hi (scaled unknowns x).

    ``terms(x)`` → (½‖r‖², g = Jᵀr, A = JᵀJ); ``cost_at(x)`` → ½‖r‖² alone, or None: the
    trial point is evaluated by ``terms`` and its terms are kept when it is accepted (cheaper
    when ``terms`` costs less than a cost evaluation plus itself, as when both are one call
    into the same compiled function). Each iteration
    fixes the *active* bounds — x_i at a bound with the gradient pushing outwards
    (x_i ≤ lo_i and g_i > 0, or x_i ≥ hi_i and g_i < 0) — solves

        (A_FF + λ diag(A_FF)) δ_F = −g_F        on the free unknowns F (δ = 0 on the active ones)

    and projects x + δ onto the box (the projected Newton method: a plain clip of the full
    step would let a bound the optimum rests on bend the step of every other unknown). The
    cost along δ, nearly a parabola, is sampled at δ and at the parabola's minimizer. It stops
    when the projected gradient g_F is below ``gtol``·max(1, cost), the model predicts a
    relative decrease below ``ftol``, the step is below ``xtol`` (relative) or the cost
    decrease below ``ftol`` (relative). ``settle`` > 0 (absolute cost units): it also stops,
    without evaluating ``terms`` there, after a Gauss–Newton step (λ ≤ 10⁻³) that lowered
    the cost by at most ``settle`` and whose full step's decrease was within 10 % of the
    model's prediction — the model is that accurate, so the next step would gain a small
    fraction of ``settle``
    (for an objective whose terms cost many cost evaluations, e.g. finite differences).
    Returns (x, cost, iterations, converged, reason, cost-only evaluations)."""
    x = np.clip(np.asarray(x0, float), lo, hi)
    cost, g, A = terms(x)
    lam, it, n_res, reason, converged = 1e-6, 1, 0, "iteration limit", False
    while it < max_iter:
        free = ~(((x <= lo) & (g > 0)) | ((x >= hi) & (g < 0)))
        if not free.any() or np.max(np.abs(g[free])) <= gtol * max(1.0, cost):
            reason, converged = "gradient", True
            break
        Af = A[np.ix_(free, free)]
        d = np.maximum(np.diag(Af), 1e-12)
        step = np.zeros_like(x)
        try:
            step[free] = -np.linalg.solve(Af + lam * np.diag(d), g[free])
        except np.linalg.LinAlgError:
            lam *= 10
            if lam > 1e8:
                reason = "singular"
                break
            continue
        step = np.clip(x + step, lo, hi) - x
        gs = float(g @ step)
        pred = -(gs + 0.5 * step @ (A @ step))
        if pred <= ftol * cost and lam < 1e-2:  # the Gauss-Newton model has nothing left to gain
            reason, converged = "predicted decrease", True
            break
        # the cost along the step is nearly a parabola: one trial point (cost only) fixes
        # its curvature, and the minimizer of that parabola is tried next
        trial = None
        if cost_at is None:
            trial = terms(x + step)
            c1 = trial[0]
        else:
            c1 = cost_at(x + step)
        n_res += 1
        kappa = 2.0 * (c1 - cost - gs)
        a_best, c_best = 1.0, c1
        if kappa > 0:
            a_star = float(np.clip(-gs / kappa, 0.05, 4.0))
            if abs(a_star - 1.0) > 0.05:
                xs_ = np.clip(x + a_star * step, lo, hi)
                cs = terms(xs_)[0] if cost_at is None else cost_at(xs_)
                n_res += 1
                if cs < c_best:
                    a_best, c_best = a_star, cs
        if c_best < cost:
            xn = np.clip(x + a_best * step, lo, hi)
            drop = cost - c_best
            if settle > 0 and lam <= 1e-3 and drop <= settle and abs(cost - c1 - pred) <= 0.1 * pred:
                x, cost, it = xn, float(c_best), it + 1
                reason, converged = "settled", True
                break
            cn, gn, An = trial if (trial is not None and a_best == 1.0) else terms(xn)
            it += 1
            if _TRACE:
                print(f"it {it} cost {cost:.12g} -> {cn:.12g} pred {pred:.3g} alpha {a_best:.3g} lam {lam:.3g}")
            small_f = cost - cn <= ftol * cost
            dx = np.linalg.norm(xn - x)
            x, cost, g, A = xn, cn, gn, An
            lam = max(lam / 10, 1e-9)
            if dx <= xtol * (xtol + np.linalg.norm(x)):
                reason, converged = "step", True
                break
            if small_f:
                reason, converged = "cost", True
                break
        else:
            lam *= 10
            if lam > 1e8:
                reason = "no decrease"
                break
    return x, float(cost), it, converged, reason, n_res


def levenberg_marquardt(fns: LeastSquaresFunctions, theta_start: np.ndarray | None = None,
                        xtol: float = 1e-10, ftol: float = 1e-10, gtol: float = 1e-10,
                        max_iter: int = 100) -> LMResult:
    """Minimize ½‖r‖² from ``theta_start`` (free parameters, default nominal); module docstring
    and :func:`bounded_gauss_newton`."""
    p = fns.params
    nom, sc = p.nominal[p.free], p.scale
    lo, hi = (p.lower[p.free] - nom) / sc, (p.upper[p.free] - nom) / sc
    t0 = time.perf_counter()
    x = np.zeros(p.n_free) if theta_start is None else (np.asarray(theta_start, float) - nom) / sc
    S = np.outer(sc, sc)

    def terms(xv):  # cost, gradient and Gauss-Newton matrix in the scaled unknowns
        c, g, H = fns.gauss_newton(nom + sc * xv)
        return c, sc * g, S * H

    x, cost, it, converged, reason, n_res = bounded_gauss_newton(
        terms, lambda xv: fns.cost(nom + sc * xv), x, lo, hi, xtol, ftol, gtol, max_iter)
    return LMResult(nom + sc * x, cost, it, converged, time.perf_counter() - t0, reason, n_res)


def scipy_exact_jacobian(fns: LeastSquaresFunctions, method: str = "trf", theta_start: np.ndarray | None = None,
                         tol: float = 1e-10) -> dict:
    """``scipy.optimize.least_squares`` with the same compiled residual and exact Jacobian
    (``method`` "trf" with the bounds, or "lm", MINPACK, unbounded: only when every bound is
    infinite or inactive at the start)."""
    from scipy.optimize import least_squares

    p = fns.params
    x0 = p.nominal[p.free] if theta_start is None else np.asarray(theta_start, float)
    kw = {"bounds": (p.lower[p.free], p.upper[p.free])} if method == "trf" else {}
    t0 = time.perf_counter()
    sol = least_squares(fns.residual, x0, jac=lambda th: fns.residual_jacobian(th)[1], method=method,
                        x_scale=p.scale, xtol=tol, ftol=tol, gtol=tol, **kw)
    return {"theta_free": sol.x, "cost": float(sol.cost), "nfev": int(sol.nfev),
            "njev": int(sol.njev) if sol.njev is not None else None, "success": bool(sol.success),
            "time_s": time.perf_counter() - t0}


__all__ = ["LeastSquaresFunctions", "residual_functions", "LMResult", "bounded_gauss_newton", "levenberg_marquardt",
           "scipy_exact_jacobian"]
