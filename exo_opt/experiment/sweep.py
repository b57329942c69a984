"""Sweep design for closed chains: the multi-sine excitation a calibration's samples are drawn from.

A calibration problem's synthetic recording is a sweep of the model inputs
(``[[data.synthetic.sweep]]``, :class:`~exo_opt.calibration.synthetic.Sweep`). The designed
sweep is a multi-sine of period T (the recording's duration) per input, a Fourier path as in
:mod:`.trajectory`:

    u_i(t) = c_i + Σ_{h=1..H} a_ih sin(hωt) + b_ih cos(hωt)
           = c_i + Σ_h A_ih sin(hωt + φ_ih),     ω = 2π/T,  A = √(a² + b²),  φ = atan2(b, a),

written in the problem file's sweep layout (``amplitude``, ``frequency``, ``phase`` as lists,
frequencies h/T). Closed chains need every pose of it to close. The design is one NLP in the
*simultaneous* form: at each constrained pose u(t_g) the dependent coordinates z_g are
variables tied by the loop equations g(θ, u_g, z_g) = 0 of the full model (every loop, also
those the fit leaves out), and

* the closed configuration q(u_g, z_g) stays inside the model file's joint limits less a
  margin m_q (:data:`LIMIT_MARGIN`), for every coordinate (inputs, limb joints, sliders);
* the closure stays away from the loops' reach: det G_z(u_g, z_g) — zero where the loops
  fold, i.e. at the edge of the workspace (on the finger exoskeleton exo_mcp cannot pass
  ≈ 0.69 rad, less when exo_pip < 0) — keeps at least the fraction δ (:data:`REACH_MARGIN`)
  of its value at the model's reference configuration, with the same sign (same assembly mode);
* the input speeds stay below a limit (by default the fastest speed of the problem's own sweep
  per input; ``speed_max`` of ``--limits`` when given).

The objective is the criterion (:mod:`.criteria`; :func:`.selection.symbolic_cost`) of the
expected information when the calibration draws ``n_samples`` rows at random,

    I = P + (n_samples / G) Σ_g B(u_g, z_g)ᵀ B(u_g, z_g),     t_g = (g + ½) T / G,

B the weighted fit Jacobian through the closure by the implicit-function theorem
(:func:`~exo_opt.experiment.fisher.sensitivity_function`), input noise propagated as in the
calibration — the Fisher information of sample selection, not a second one. IPOPT solves it
with exact CasADi gradients (Hessian: limited-memory quasi-Newton). The start is the problem's
own sweep (each sine moved to its nearest harmonic of 1/T), shrunk about its centres until every
sample closes inside the margins. The designed path is then closed numerically at every sample
of the recording rate (the closure the simulator uses); a sample that does not close, leaves a
range or exceeds the speed limit adds its time to the constrained poses and the NLP is solved
again (at most 4 passes).

Robust design (``thetas``): the criterion averaged over prior draws θ_j, each with its own
closed configurations z_gj at the quadrature poses (so every pose has to close at every draw).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from exo_opt.errors import ProblemError, SolverError
from exo_opt.experiment import criteria
from exo_opt.experiment.fisher import FisherModel, sensitivity_function
from exo_opt.experiment.selection import symbolic_cost
from exo_opt.experiment.trajectory import FourierPath

#: the speed limit is imposed at the constrained poses with this factor (checked at every sample)
SPEED_SAFETY = 0.95

#: reach margin δ: det G_z / det G_z(reference) ≥ δ at every constrained pose [1]
REACH_MARGIN = 0.25
#: joint-limit margin m_q for revolute [rad] and prismatic [m] coordinates
LIMIT_MARGIN = {"revolute": 0.02, "prismatic": 5e-4}


def path_to_sweep(path: FourierPath, names: list[str], tol: float = 0.0) -> list[dict]:
    """The path as ``[[data.synthetic.sweep]]`` tables: per input ``center`` and lists of
    ``amplitude`` [SI], ``frequency`` [Hz], ``phase`` [rad] (components of amplitude ≤ ``tol`` dropped)."""
    out = []
    for i, nm in enumerate(names):
        A = np.hypot(path.a[i], path.b[i])
        phi = np.arctan2(path.b[i], path.a[i])
        keep = np.flatnonzero(A > tol)
        out.append({"name": nm, "center": float(path.c[i]),
                    "amplitude": [float(A[h]) for h in keep],
                    "frequency": [float((h + 1) / path.period) for h in keep],
                    "phase": [float(phi[h]) for h in keep]})
    return out


def sweep_toml(sweep: list[dict], duration: float, rate: float, header: str = "") -> str:
    """A ``[data.synthetic] sweep_file``: ``duration`` [s], ``rate`` [Hz] and ``[[sweep]]`` tables."""
    def num(v):
        return "[" + ", ".join(repr(float(x)) for x in v) + "]" if isinstance(v, (list, tuple)) else repr(float(v))

    lines = [f"# {h}" if h else "#" for h in header.splitlines()]
    lines += [f"duration = {float(duration)!r}", f"rate = {float(rate)!r}"]
    for s in sweep:
        lines += ["", "[[sweep]]", f'name = "{s["name"]}"']
        lines += [f"{k} = {num(s[k])}" for k in ("center", "amplitude", "frequency", "phase") if k in s]
        if s.get("follow"):
            lines.append("follow = {" + ", ".join(f"{j} = {float(v)!r}" for j, v in s["follow"].items()) + "}")
    return "\n".join(lines) + "\n"


@dataclass
class SweepDesign:
    """Result of :func:`design_sweep`: the path, its sweep tables, its samples at the rate
    (t [s], U (n_u, N) [SI]), the criterion at the start and at the end, the solver's account."""

    path: FourierPath
    start: FourierPath
    sweep: list
    t: np.ndarray
    U: np.ndarray
    cost: float
    cost_start: float
    iterations: int
    status: str
    success: bool
    passes: int
    speed_max: np.ndarray
    reach_margin: float
    limit_margin: dict


def _limits(system, margin: dict) -> tuple[np.ndarray, np.ndarray]:
    m = np.array([margin.get(kind, 0.0) for kind in system.joint_kinds])
    return np.array(system.lower, float) + m, np.array(system.upper, float) - m


class _Reach:
    """det G_z of the full model's loop equations relative to the reference configuration."""

    def __init__(self, full, theta0: np.ndarray):
        sym = full.sym
        nz = len(sym.i_dep)
        u, z, th = ca.SX.sym("u", len(full.inputs)), ca.SX.sym("z", nz), ca.SX.sym("th", len(theta0))
        q = sym._assemble(u, z)
        G = ca.vec(sym.residual_expr(q, th))
        self.pose = ca.Function("pose", [th, u, z], [G, q, ca.det(ca.jacobian(G, z))])
        qr = np.asarray(full.system.q_reference, float)
        ref = float(self.pose(theta0, qr[sym.i_ind], qr[sym.i_dep])[2])
        if not abs(ref) > 0:
            raise ProblemError(f"{full.system.path}: the loop closure is singular at the reference configuration")
        self.ref = ref
        self.nz = nz

    def ratio(self, theta, U, Z) -> np.ndarray:
        m = U.shape[1]
        return np.array(self.pose.map(m)(ca.repmat(ca.DM(theta), 1, m), U, Z)[2]).ravel() / self.ref


def check_poses(full, reach: _Reach, theta, U, margin: dict, delta: float,
                robust: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(ok, Z) for the poses U: the model's numeric closure at θ (continuation from pose to
    pose, as the simulator closes a recording) succeeds, every coordinate lies inside its
    joint limits less ``margin`` and det G_z / det G_z,ref ≥ δ; Z the closed dependent coordinates.
    ``robust=False``: continuation only, no Pinocchio fallback (fails fast outside the workspace)."""
    Q, ok = full.close(theta, U, robust=robust)
    lo, hi = _limits(full.system, margin)
    Qn = np.where(ok[:, None], Q, full.system.q_reference)
    inside = np.all((Qn >= lo - 1e-9) & (Qn <= hi + 1e-9), axis=1)
    Z = Qn[:, full.sym.i_dep].T
    r = reach.ratio(theta, U, Z) if delta > 0 else np.ones(U.shape[1])
    return ok & inside & (r >= delta - 1e-9), Z


def _start(base: list, names: list[str], duration: float, H: int) -> FourierPath:
    """The problem's sweep on harmonics of 1/T: each sine at its nearest harmonic, couplings applied."""
    n = len(names)
    c, a, b = np.zeros(n), np.zeros((n, H)), np.zeros((n, H))
    by = {s["name"]: s for s in base}
    comps = {}
    for nm, s in by.items():
        amps, freqs, phases = (np.atleast_1d(np.asarray(s.get(k, 0.0), float)) for k in ("amplitude", "frequency", "phase"))
        freqs = np.broadcast_to(freqs, amps.shape)
        phases = np.broadcast_to(phases, amps.shape)
        comps[nm] = [(A, int(np.clip(round(f * duration), 1, H)), ph) for A, f, ph in zip(amps, freqs, phases) if f]
    for i, nm in enumerate(names):
        s = by.get(nm)
        if s is None:
            continue
        c[i] = float(s.get("center", 0.0))
        for src, k in [(nm, 1.0)] + [(j, float(v)) for j, v in (s.get("follow") or {}).items()]:
            for A, h, ph in comps.get(src, []):
                a[i, h - 1] += k * A * np.cos(ph)
                b[i, h - 1] += k * A * np.sin(ph)
    return FourierPath(c, a, b, float(duration))


def harmonics_for(base: list, duration: float) -> int:
    """Harmonics of 1/T that hold the problem's sweep (its fastest sine), at least 5."""
    f = [float(x) for s in base for x in np.atleast_1d(s.get("frequency", 0.0))]
    return int(max(5, round(max(f, default=0.0) * duration)))


def design_sweep(fisher: FisherModel, base: list, duration: float, rate: float, n_samples: int,
                 criterion: str = "d", harmonics: int | None = None, quadrature: int | None = None, T=None,
                 n_target: int = 1, thetas: np.ndarray | None = None, speed_max=None,
                 reach_margin: float = REACH_MARGIN, limit_margin: dict | None = None, between: int = 1,
                 max_iter: int = 120, print_level: int = 0, basis: np.ndarray | None = None) -> SweepDesign:
    """Multi-sine sweep minimizing ``criterion`` of the expected information, every sample
    closing inside the ranges (module docstring).

    fisher: the problem's :class:`FisherModel` (closed-chain model, simultaneous formulation);
    base: the problem's ``[[data.synthetic.sweep]]`` tables (the start; its speeds set the
    default speed limit); duration T [s], rate [Hz]: the designed recording; n_samples: rows
    the calibration draws; harmonics H (default :func:`harmonics_for`); quadrature G (default
    max(120, 8 H)); T: target matrix (or one per row of ``thetas``); thetas: (R, n_θ)
    linearization points of a robust design [SI]; speed_max: per-input speed limit [SI/s]
    (scalar or list; default the problem sweep's fastest speed per input); reach_margin δ [1];
    limit_margin m_q by joint kind [rad, m] (default :data:`LIMIT_MARGIN`); basis: V (n_free × r)
    of :func:`.criteria.informed_basis` — the criterion is that of Vᵀ I V (criterion ``e`` over
    the directions the data inform; None: I itself).
    """
    criteria.check(criterion)
    problem, model, full = fisher.problem, fisher.model, fisher.full_model
    if not (model.n_latent and getattr(full, "sym", None) is not None and not full.n_aux):
        raise ProblemError(f"{problem.name}: sweep design needs a closed-chain model in the simultaneous "
                           f"formulation (latent dependent coordinates)")
    if not duration > 0:
        raise ProblemError(f"sweep design: the duration must be > 0 s, got {duration:g} s")
    if not rate > 0 or duration * rate < 2:
        raise ProblemError(f"sweep design: duration {duration:g} s at {rate:g} Hz gives fewer than 2 samples")
    if not base:
        raise ProblemError(f"{problem.name}: sweep design needs the problem's [[data.synthetic.sweep]] inputs")
    names = list(full.inputs)
    from exo_opt.errors import UnknownName

    for s in base:
        if s["name"] not in names:
            raise UnknownName("model input", s["name"], names, where="[[data.synthetic.sweep]]")
    margin = dict(LIMIT_MARGIN if limit_margin is None else limit_margin)
    system = full.system
    lo, hi = _limits(system, margin)
    if np.any(lo >= hi):
        bad = [system.coordinate_names[i] for i in np.flatnonzero(lo >= hi)]
        raise ProblemError(f"sweep design: no sweep can satisfy the range of {', '.join(bad)} "
                           f"(empty or narrower than the {margin} margin)")
    H = int(harmonics or harmonics_for(base, duration))
    G = int(quadrature or max(120, 8 * H))
    th0 = fisher.theta
    local = thetas is None
    thetas = np.atleast_2d(th0 if local else np.asarray(thetas, float))
    Ts = list(T) if isinstance(T, (list, tuple)) else [T] * len(thetas)
    reach = _Reach(full, th0)
    t_rows = np.arange(int(round(duration * rate))) / rate
    tg = (np.arange(G) + 0.5) * duration / G
    # speed limit: the problem's own sweep (its own duration) unless given
    from exo_opt.calibration.synthetic import SineInput, Sweep

    if speed_max is None:
        tb = np.arange(0.0, 200.0, 0.01)
        Ub = Sweep([SineInput(**s) for s in base], 200.0, 100.0).signals(names, tb)
        vmax = np.abs(np.gradient(Ub, tb, axis=1)).max(axis=1)
        vmax = np.where(vmax > 0, vmax, np.inf)
    else:
        vmax = np.broadcast_to(np.asarray(speed_max, float), (len(names),)).copy()
    if not np.all(vmax > 0):
        raise ProblemError(f"sweep design: speed limits must be > 0, got {vmax.tolist()}")

    # a feasible start: the problem's sweep shrunk about its centres
    start = _start(base, names, duration, H)
    centre = start.c[:, None]
    if not check_poses(full, reach, th0, centre, margin, reach_margin)[0].all():
        raise ProblemError(f"{problem.name}: the centre of the problem's sweep ({', '.join(f'{n} = {v:.3g}' for n, v in zip(names, start.c))} "
                           f"SI) does not close inside the joint ranges with the reach margin; no feasible sweep")
    for _ in range(25):
        ok = check_poses(full, reach, th0, start(t_rows), margin, reach_margin, robust=False)[0].all()
        ok = ok and np.all(np.abs(start.speed(t_rows)) <= vmax[:, None])
        ok = ok and (local or all(full.close(th, start(tg), robust=False)[1].all() for th in thetas))
        if ok:
            break
        start = FourierPath(start.c, 0.85 * start.a, 0.85 * start.b, duration)
    else:
        raise ProblemError(f"{problem.name}: no sweep about the problem's centres closes inside the joint "
                           f"ranges with the reach margin; no feasible sweep")

    pp = problem.params
    keep = list(range(reach.nz)) if getattr(model, "_keep", None) is None else list(model._keep[0])
    f_sens = sensitivity_function(model, problem, fisher.fit_outputs)
    sig_c = ca.DM([c.sigma for c in problem.fit_channels])
    sig_u = ca.DM([s.sigma for s in problem.inputs])
    x_s, u_s, z_s = ca.SX.sym("x", pp.n_free), ca.SX.sym("u", len(names)), ca.SX.sym("z", reach.nz)
    Jx, Ju, _, _ = f_sens(x_s, u_s, ca.SX.zeros(0, 1), z_s[keep])
    B = ca.diag(1 / ca.sqrt(sig_c ** 2 + (Ju ** 2) @ (sig_u ** 2))) @ Jx
    if basis is not None:
        B = B @ ca.DM(basis)
    info_fun = ca.Function("info_pose", [x_s, u_s, z_s], [ca.vec(B.T @ B)])
    prior = criteria.reduce(fisher.prior, basis)
    n_p = prior.shape[0]
    Isym = ca.SX.sym("I", n_p, n_p)
    crit_funs = {}

    def crit(Tj):
        if id(Tj) not in crit_funs:
            crit_funs[id(Tj)] = ca.Function("criterion", [Isym], [symbolic_cost(criterion, Isym, Tj, n_target)])
        return crit_funs[id(Tj)]

    sign = np.sign(reach.ref)
    n_c = len(names) * (1 + 2 * H)
    extra_t = np.zeros(0)
    start0 = start
    passes = 0
    cost_start = None
    while True:
        passes += 1
        C = ca.SX.sym("C", len(names), 1 + 2 * H)
        w, w0, lbw, ubw, g, lbg, ubg = [ca.vec(C)], [start.coefficients().ravel(order="F")], \
            [-np.inf] * n_c, [np.inf] * n_c, [], [], []

        def constrain(expr, lb, ub):
            g.append(ca.vec(expr))
            n_e = expr.numel()
            lbg.extend(np.broadcast_to(lb, (n_e,)).tolist())
            ubg.extend(np.broadcast_to(ub, (n_e,)).tolist())

        def closed(theta, times, tag, limits_margin: dict | None, delta: float):
            """Poses u at ``times`` (variables, = C Φ(t)) with latent z tied by the loops at θ,
            inside the limits and the reach; the speed limit at the same times."""
            m = len(times)
            Phi, dPhi = FourierPath.basis(times, H, duration)
            U_sym = ca.SX.sym(f"u_{tag}", len(names), m)
            Z = ca.SX.sym(f"z_{tag}", reach.nz, m)
            Zs = check_poses(full, reach, theta, start(times), {}, 0.0)[1]
            w.extend([ca.vec(U_sym), ca.vec(Z)])
            w0.extend([start(times).ravel(order="F"), np.asarray(Zs).ravel(order="F")])
            lbw.extend([-np.inf] * ((len(names) + reach.nz) * m))
            ubw.extend([np.inf] * ((len(names) + reach.nz) * m))
            R, Q, D = reach.pose.map(m)(ca.repmat(ca.DM(theta), 1, m), U_sym, Z)
            constrain(U_sym - C @ ca.DM(Phi.T), 0.0, 0.0)
            constrain(R, 0.0, 0.0)
            if limits_margin is not None:
                l_, h_ = _limits(system, limits_margin)
                constrain(Q, np.tile(l_, m), np.tile(h_, m))
            constrain(sign * D / abs(reach.ref), delta, np.inf)
            constrain(C @ ca.DM(dPhi.T), -np.tile(SPEED_SAFETY * vmax, m), np.tile(SPEED_SAFETY * vmax, m))
            return U_sym, Z

        cost = 0
        for j, (th, Tj) in enumerate(zip(thetas, Ts)):
            # local: the quadrature poses carry every constraint; robust: they must close at
            # each draw (same assembly mode), the ranges and the reach are imposed at θ₀ below
            Uq, Zq = closed(th, tg, f"q{j}", margin if local else None, reach_margin if local else 0.0)
            x_lin = ca.DM((th[pp.free] - pp.nominal[pp.free]) / pp.scale)
            Msum = ca.sum2(info_fun.map(G)(ca.repmat(x_lin, 1, G), Uq, Zq))
            I = ca.DM(prior) + (n_samples / G) * ca.reshape(Msum, n_p, n_p)
            cost = cost + crit(Tj)(I) / len(thetas)
        # constraint-only poses between the quadrature times (so the path cannot bulge out
        # between them), then the times of samples that failed the check of a former pass
        tc = np.concatenate([tg[:-1, None] + np.arange(1, between + 1)[None, :] * (tg[1] - tg[0]) / (between + 1)
                             ]).ravel() if between else np.zeros(0)
        tc = np.concatenate([tc, extra_t] + ([] if local else [tg]))
        if tc.size:
            closed(th0, tc, "extra", margin, reach_margin)
        wv = ca.vertcat(*w)
        x0 = np.concatenate([np.asarray(v, float).ravel() for v in w0])
        opts = {"ipopt.print_level": print_level, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-6,
                "ipopt.max_iter": max_iter, "ipopt.hessian_approximation": "limited-memory",
                "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 8, "error_on_fail": False}
        solver = ca.nlpsol("sweep_design", "ipopt", {"x": wv, "f": cost, "g": ca.vertcat(*g)}, opts)
        if cost_start is None:
            cost_start = float(ca.Function("cost", [wv], [cost])(x0))
        sol = solver(x0=x0, lbx=np.array(lbw, float), ubx=np.array(ubw, float), lbg=np.array(lbg, float),
                     ubg=np.array(ubg, float))
        st = solver.stats()
        coef = np.array(sol["x"]).ravel()[:n_c].reshape((len(names), 1 + 2 * H), order="F")
        path = FourierPath(coef[:, 0], coef[:, 1:H + 1], coef[:, H + 1:], duration)
        U = path(t_rows)
        bad = ~check_poses(full, reach, th0, U, {}, 0.0)[0]
        fast = np.any(np.abs(path.speed(t_rows)) > vmax[:, None] * (1 + 1e-6), axis=0)
        if print_level:
            print(f"sweep design pass {passes}: {st.get('return_status')}, {st.get('iter_count')} iterations, "
                  f"criterion {float(sol['f']):.4f}; {int(bad.sum())} sample(s) not closed or outside a range, "
                  f"{int(fast.sum())} too fast, of {len(t_rows)}")
        bad |= fast
        if not bad.any():
            break
        if passes >= 4:
            raise SolverError(f"sweep design: IPOPT ended ({st.get('return_status')}) with {int(bad.sum())} "
                              f"sample(s) that do not close, leave a joint range or exceed the speed limit; "
                              f"no feasible sweep found")
        idx = np.flatnonzero(bad)
        extra_t = np.unique(np.concatenate([extra_t, t_rows[idx[np.linspace(0, len(idx) - 1,
                                                                           min(60, len(idx))).astype(int)]]]))
        start = path   # the next pass starts from this path
    return SweepDesign(path, start0, path_to_sweep(path, names), t_rows, U, float(sol["f"]), cost_start,
                       int(st.get("iter_count", -1)), str(st.get("return_status")), bool(st.get("success", False)),
                       passes, vmax, float(reach_margin), margin)
