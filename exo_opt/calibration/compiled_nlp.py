"""Compiled per-sample callbacks for pointwise least-squares calibrations.

For a pointwise model without latent variables the cost is a sum over samples,
f(x) = Σ_k c_k(x; u_k, a_k, y_k, w_k) + prior, c_k = ½‖w_k ⊙ (ŷ(θ(x), u_k, a_k) − y_k)‖².
Fully expanding it for IPOPT makes one SX graph per sample (hundreds of thousands of VM
instructions for the exact Hessian of a 300-sample cable problem). Here the per-sample
value, gradient and exact Hessian are CasADi SX functions, *mapped* over the samples with
summation and generated as C (CasADi writes a loop around the per-sample code, so the
source stays small whatever N), compiled once with the system compiler, cached by source
hash under ``$EXO_OPT_CACHE`` and loaded as ``casadi.external`` functions. IPOPT gets
f (with its compiled Jacobian for CasADi's multiplier bookkeeping), ``grad_f`` and the exact
``hess_lag`` from them. Numbers are identical to the expanded formulation (tested); only
the evaluation is faster.

:func:`build` also does variable projection of affine parameters; :func:`build_latent` does
the same compilation for models with per-sample latent variables and constraints (the
simultaneous closed-chain formulation), assembling the sparse constraint Jacobian and
Lagrangian Hessian from per-sample blocks.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from exo_opt.model.compiled import cached_library, find_compiler


def eligible(model) -> bool:
    """Pointwise SX model without latent variables, and a C compiler on the machine."""
    return bool(model.pointwise and model.n_latent == 0 and model.symbol == "SX" and find_compiler())


def lm_eligible(model) -> bool:
    """An MX model (its maps and scans stay loops, so its generated C stays small; an expanded
    SX series would be one statement per operation, minutes of compiler time) for the ``lm``
    method, and a C compiler on the machine."""
    return bool(model.symbol == "MX" and find_compiler())


def _library(functions: list[ca.Function], tag: str, on_build=None) -> Path:
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{tag}.c", {"with_header": False})
        for f in functions:
            cg.add(f)
        cg.generate(tmp + os.sep)
        src = Path(tmp) / f"{tag}.c"
        return cached_library(tag, [src], ["-O2"], on_build) / f"lib{tag}.so"


def compiled_lm(rj: ca.Function, gn: ca.Function, on_build=None) -> tuple[ca.Function, ca.Function]:
    """The ``lm`` method's residual-and-Jacobian and Gauss–Newton-terms functions generated as
    one C library, compiled once (cached by the hash of its source, :func:`_library`;
    ``on_build()`` is called when it is not in the cache yet) and loaded as ``casadi.external``
    functions: the same numbers as CasADi's virtual machine to rounding, solves 1.1–2.8× faster on the
    diagnosis's effect models. Raises CompilationError if the compiler fails."""
    lib = str(_library([rj, gn], "calib_lm", on_build))
    return ca.external(rj.name(), lib), ca.external(gn.name(), lib)


def affine_parameters(model, theta_of_x, n_free: int, rows: list[int]) -> list[int]:
    """Free parameters the weighted residual is affine in, with coefficients that depend on no
    parameter: r_k(x) = r0_k(x_p) + J_l,k x_l with J_l,k a function of the sample's data only
    (offsets, initial cable lengths, sensor biases). Decided symbolically on one sample."""
    x = ca.SX.sym("x", n_free)
    u = ca.SX.sym("u", len(model.inputs))
    a = ca.SX.sym("a", model.n_aux)
    Yh, _ = model.symbolic(theta_of_x(x), u, a, ca.SX.zeros(0, 1))
    J = ca.jacobian(Yh[rows, :], x)
    return [i for i in range(n_free) if J[:, i].nnz() and not ca.depends_on(J[:, i], x)]


def _sample_functions(model, theta_of_x, n_free: int, rows: list[int], N: int, name: str,
                      linear: list[int]):
    """Compiled, sample-mapped and summed ½‖w⊙(ŷ−y)‖²: value, (value, gradient), Hessian, and,
    for ``linear`` parameters l, the l-part of the gradient and the constant block H_ll."""
    nu, na, ny = len(model.inputs), model.n_aux, len(rows)
    x = ca.SX.sym("x", n_free)
    u, a = ca.SX.sym("u", nu), ca.SX.sym("a", na)
    y, w = ca.SX.sym("y", ny), ca.SX.sym("w", ny)
    Yh, _ = model.symbolic(theta_of_x(x), u, a, ca.SX.zeros(0, 1))
    c = 0.5 * ca.sumsqr(w * (Yh[rows, :] - y))
    g = ca.gradient(c, x)
    H = ca.densify(ca.hessian(c, x)[0])
    ins = [x, u, a, y, w]
    per_sample = {"c": [c], "g": [c, g], "h": [H]}
    if linear:  # the blocks variable projection needs (see build)
        nonlin = [i for i in range(n_free) if i not in set(linear)]
        per_sample = {"c": [c], "g": [c, g[nonlin]], "h": [H[nonlin, :]],
                      "gl": [g[linear]], "m": [H[linear, linear]]}
    # Jacobians of what enters f: CasADi differentiates the NLP's f once at set-up
    return _compile_mapped({k: (ins, outs, [True] * len(outs)) for k, outs in per_sample.items()},
                           N, f"ls_{name}"[:40], ("c", "gl", "m"))


def _compile_mapped(per_sample: dict, N: int, tag: str, differentiable: tuple) -> dict:
    """Per-sample SX functions {key: (inputs, outputs, summed?)} mapped over N samples (summed
    outputs reduced), generated as one C library (with the Jacobians of the ``differentiable``
    keys), compiled and cached (:func:`_library`), loaded as ``casadi.external`` functions."""
    mapped = {}
    for key, (args, outs, red) in per_sample.items():
        fm = ca.Function(f"{tag[:2]}_{key}1", args, outs).map(N, [False] * len(args), red)
        mapped[key] = ca.Function(f"{tag}_{key}", fm.mx_in(), fm.call(fm.mx_in()))
    lib = _library(list(mapped.values()) + [mapped[k].jacobian() for k in differentiable if k in mapped], tag)
    return {key: ca.external(f"{tag}_{key}", str(lib)) for key in mapped}


def _unpack(P: ca.MX, nu: int, na: int, ny: int, N: int):
    """Split the NLP parameter vector [vec U, vec A, vec Y, vec W, mu]."""
    o, parts = 0, []
    for n in (nu, na, ny, ny):
        parts.append(ca.reshape(P[o:o + n * N], n, N))
        o += n * N
    return parts, P[o:]


def build(model, theta_of_x, n_free: int, rows: list[int], N: int, prior_weight: np.ndarray,
          opts: dict, name: str, linear: list[int] | None = None):
    """IPOPT solver with parameters [vec U, vec A, vec Y, vec W, mu] (same layout as the
    expanded formulation). Raises CompilationError if the C compiler fails.

    Without ``linear``: the solver is over all free x. With ``linear`` (indices l from
    :func:`affine_parameters`; the others p): **variable projection**. The cost is exactly
    quadratic in x_l with the constant Hessian H_ll = M + diag(w_l²) (M = Σ_k J_l,kᵀ J_l,k), so
    for every x_p the best x_l is one Newton step from any point (here x_l = 0):

        x_l*(x_p) = −(M + diag w_l²)⁻¹ ∇_l f(x_p, 0),

    and IPOPT solves the reduced problem in x_p alone with f_red(x_p) = f(x_p, x_l*),
    ∇f_red = ∇_p f(x_p, x_l*) (envelope theorem) and the exact reduced Hessian, the Schur
    complement H_pp − H_pl H_ll⁻¹ H_lp at (x_p, x_l*). Same minimizer as the full problem when
    the bounds on x_l are inactive; fewer iterations when x_l couples into a curved valley.
    Returns ``(solver, complete, full_gradient)``: ``complete(x_p, p) -> x`` rebuilds the full
    vector; the projected solver takes ``[p, s]`` with s the objective scale (use IPOPT's
    gradient-based rule on ``full_gradient(x0, p)``: the reduced problem's own start gradient
    is far smaller, and its tolerance would otherwise sit at the rounding floor)."""
    nu, na, ny = len(model.inputs), model.n_aux, len(rows)
    ext = _sample_functions(model, theta_of_x, n_free, rows, N, name, linear or [])
    n_par = (nu + na + 2 * ny) * N + n_free
    P = ca.MX.sym("p", n_par)
    data, mu = _unpack(P, nu, na, ny, N)
    pw2 = ca.DM(prior_weight ** 2)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", 0)
    opts = dict(opts)

    def full_xf(X):
        return ext["c"](X, *data) + 0.5 * ca.sumsqr(ca.DM(prior_weight) * (X - mu))

    def full_xg(X):
        fv, gv = ext["g"](X, *data)
        return fv + 0.5 * ca.sumsqr(ca.DM(prior_weight) * (X - mu)), gv + pw2 * (X - mu)

    def full_xh(X):
        return ext["h"](X, *data) + ca.diag(pw2)

    if not linear:
        X = ca.MX.sym("x", n_free)
        fv, gv = full_xg(X)
        opts["grad_f"] = ca.Function("nlp_grad_f", [X, P], [fv, gv], ["x", "p"], ["f", "grad"])
        opts["hess_lag"] = ca.Function("nlp_hess_l", [X, P, lam_f, lam_g], [ca.triu(lam_f * full_xh(X))],
                                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        return ca.nlpsol(name, "ipopt", {"x": X, "p": P, "f": full_xf(X)}, opts), None, None

    lin = list(linear)
    nonlin = [i for i in range(n_free) if i not in set(lin)]
    Xp = ca.MX.sym("x", len(nonlin))
    Hll = ext["m"](ca.DM.zeros(n_free), *data) + ca.diag(pw2[lin])

    def complete(Xp):
        X0 = _scatter(Xp, ca.MX.zeros(len(lin)), nonlin, lin, n_free)
        grad_l = ext["gl"](X0, *data) + pw2[lin] * (X0[lin] - mu[lin])
        return _scatter(Xp, -ca.solve(Hll, grad_l), nonlin, lin, n_free)

    X = complete(Xp)
    Xf = ca.MX.sym("x_full", n_free)
    grad_full = _scatter(ext["g"](Xf, *data)[1], ext["gl"](Xf, *data), nonlin, lin, n_free) + pw2 * (Xf - mu)
    full_gradient = ca.Function(f"{name}_full_grad", [Xf, P], [grad_full], ["x", "p"], ["grad"])
    # the objective scale as a parameter: the full problem's gradient-based scale at the start
    # (IPOPT's rule, min(1, 100/‖∇f(x0)‖∞)), so the tolerance means what it means there
    scale = ca.MX.sym("obj_scale")
    P_data, P = P, ca.vertcat(P, scale)
    fv, gv = ext["g"](X, *data)
    fv = fv + 0.5 * ca.sumsqr(ca.DM(prior_weight) * (X - mu))
    gv = gv + pw2[nonlin] * (X[nonlin] - mu[nonlin])
    Hp = ext["h"](X, *data)  # rows p of the data Hessian at (x_p, x_l*)
    Hpp = Hp[:, nonlin] + ca.diag(pw2[nonlin])
    Hred = Hpp - Hp[:, lin] @ ca.solve(Hll, Hp[:, lin].T)
    opts["grad_f"] = ca.Function("nlp_grad_f", [Xp, P], [scale * fv, scale * gv], ["x", "p"], ["f", "grad"])
    opts["hess_lag"] = ca.Function("nlp_hess_l", [Xp, P, lam_f, lam_g], [ca.triu((scale * lam_f) * Hred)],
                                   ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    opts.setdefault("ipopt.nlp_scaling_method", "none")
    solver = ca.nlpsol(name, "ipopt", {"x": Xp, "p": P, "f": scale * full_xf(X)}, opts)
    return solver, ca.Function(f"{name}_complete", [Xp, P_data], [X], ["x", "p"], ["x_full"]), full_gradient


def _scatter(xp, xl, nonlin: list[int], lin: list[int], n: int):
    """Full vector from its parts at the given index sets."""
    parts = [None] * n
    for k, i in enumerate(nonlin):
        parts[i] = xp[k]
    for k, i in enumerate(lin):
        parts[i] = xl[k]
    return ca.vertcat(*parts)


def eligible_latent(model) -> bool:
    """Pointwise SX model with per-sample latent variables and constraints (the simultaneous
    closed-chain formulation), and a C compiler on the machine."""
    return bool(model.pointwise and model.n_latent > 0 and model.symbol == "SX" and find_compiler())


def build_latent(model, theta_of_x, n_free: int, rows: list[int], N: int, prior_weight: np.ndarray,
                 opts: dict, name: str):
    """IPOPT solver over [x; vec Z] with the constraints vec G (same layout and parameters
    [vec U, vec A, vec Y, vec W, mu] as the expanded simultaneous formulation), evaluated by
    compiled per-sample functions.

    Sample k contributes c_k(x, z_k) = ½‖w_k ⊙ (ŷ_k − y_k)‖² and its equations G_k(x, z_k) = 0.
    Compiled and mapped over the samples: c; (c, ∇_x c summed, ∇_z c per sample); G;
    (∂G_k/∂x, ∂G_k/∂z_k); and the Hessian blocks of L_k = σ c_k + λ_kᵀ G_k (∇²_xx summed,
    ∇²_xz and ∇²_zz per sample). The sparse NLP matrices are assembled from the blocks:

        ∇g = [ [∂G_k/∂x]_k (stacked)  |  blockdiag_k ∂G_k/∂z_k ],
        ∇²L = [ Σ_k ∇²_xx L_k + σ W_p²   [∇²_xz L_k]_k ]
              [        ·                 blockdiag_k ∇²_zz L_k ]   (upper triangle).

    Same numbers as the expanded formulation (tested); only the evaluation is faster."""
    nu, na, ny, nz = len(model.inputs), model.n_aux, len(rows), model.n_latent
    x = ca.SX.sym("x", n_free)
    z = ca.SX.sym("z", nz)
    u, a = ca.SX.sym("u", nu), ca.SX.sym("a", na)
    y, w = ca.SX.sym("y", ny), ca.SX.sym("w", ny)
    Yh, G = model.symbolic(theta_of_x(x), u, a, z)
    G = ca.vec(G)
    ng = G.numel()
    sig, lam = ca.SX.sym("sigma"), ca.SX.sym("lam", ng)
    c = 0.5 * ca.sumsqr(w * (Yh[rows, :] - y))
    Lk = sig * c + ca.dot(lam, G)
    Hxx, _ = ca.hessian(Lk, x)
    ins = [x, z, u, a, y, w]
    per_sample = {  # name: (outputs, summed?)
        "c": ([c], [True]),
        "g": ([c, ca.gradient(c, x), ca.gradient(c, z)], [True, True, False]),
        "G": ([G], [False]),
        "J": ([ca.densify(ca.jacobian(G, x)), ca.densify(ca.jacobian(G, z))], [False, False]),
        "H": ([ca.densify(Hxx), ca.densify(ca.jacobian(ca.gradient(Lk, x), z)),
               ca.densify(ca.hessian(Lk, z)[0])], [True, False, False]),
    }
    ext = _compile_mapped({k: (ins + ([sig, lam] if k == "H" else []), outs, red)
                           for k, (outs, red) in per_sample.items()}, N, f"lt_{name}"[:40], ("c", "G"))

    n_par = (nu + na + 2 * ny) * N + n_free
    P = ca.MX.sym("p", n_par)
    data, mu = _unpack(P, nu, na, ny, N)
    X = ca.MX.sym("x", n_free + nz * N)
    xs, Zm = X[:n_free], ca.reshape(X[n_free:], nz, N)
    args = [xs, Zm, *data]
    pw, pw2 = ca.DM(prior_weight), ca.DM(prior_weight ** 2)
    prior = 0.5 * ca.sumsqr(pw * (xs - mu))
    f = ext["c"](*args) + prior
    g = ca.vec(ext["G"](*args))
    fv, gx, gz = ext["g"](*args)
    Jx, Jz = ext["J"](*args)
    jac = ca.horzcat(ca.vertcat(*ca.horzsplit(Jx, n_free)), ca.diagcat(*ca.horzsplit(Jz, nz)))
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", ng * N)
    Hxx, Hxz, Hzz = ext["H"](*args, lam_f, ca.reshape(lam_g, ng, N))
    H = ca.blockcat([[Hxx + lam_f * ca.diag(pw2), Hxz],
                     [ca.MX(nz * N, n_free), ca.diagcat(*ca.horzsplit(Hzz, nz))]])
    opts = dict(opts)
    opts["grad_f"] = ca.Function("nlp_grad_f", [X, P], [fv + prior, ca.vertcat(gx + pw2 * (xs - mu), ca.vec(gz))],
                                 ["x", "p"], ["f", "grad"])
    opts["jac_g"] = ca.Function("nlp_jac_g", [X, P], [g, jac], ["x", "p"], ["g", "jac_g_x"])
    opts["hess_lag"] = ca.Function("nlp_hess_l", [X, P, lam_f, lam_g], [ca.triu(H)],
                                   ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return ca.nlpsol(name, "ipopt", {"x": X, "p": P, "f": f, "g": g}, opts)
