"""Competing explanations: fit every effect set that could explain the recording as well as
the accepted one, and decide which of them the recording cannot tell apart.

The search (:mod:`exo_opt.diagnosis.search`) fits every candidate with a significant score
at each step and ends with an accepted effect set B. The competitors of B are the sets one
step away from it:

* a swap, B − {e} ∪ {c}, for every e in B and every c that is a confounder of e (declared
  by either effect module) or whose own fit at the step e was accepted came within
  10 × the margin of e's in BIC;
* an addition, B ∪ {c}, for every confounder c of a member (while B has fewer than
  ``max_effects``): effects that trade off against each other (two plays composing into
  one wider play) explain a recording equally in many proportions.

Each is fitted (warm start from B and a start at c's typical magnitude) and evaluated with
the plant's exact simulation at the full rate, then polished there (:func:`polish`) unless
no polish could bring it within the margin (:func:`polish_could_matter`). A competitor A **explains the recording
equally** when all of these hold (noise-floor units σ_c per channel, N samples):

* its residual is within ``explained_ratio`` σ on every channel;
* its likelihood differs from B's by less than the margin m (``bic_margin``, 10: the
  strength of evidence the search needs to accept an effect is the strength needed to set
  an alternative aside):
  |n_eff log(χ²_A / χ²_B)| ≤ m (n_eff: effective samples, as in the BIC);
* its predictions differ from B's by less than the noise can detect:
  S_AB = (n_eff/N) Σ_c Σ_k ((ŷ_A,ck − ŷ_B,ck)/σ_c)² ≤ m — S_AB is the expected χ² gain of
  the right model over the other on a recording like this one, so S_AB ≤ m means no
  recording of this experiment can decide between them at that margin;
* every effect of A does something: switching it off in A (the others kept) moves A's
  predictions by S > ``activity_chi2`` (the ``testable_chi2`` of the workflow, 100: what
  a large effect must cause to be testable at all). A set with an effect fitted near "off"
  is not a different explanation. (Checked for a set that passes the three tests above;
  for one that fails them ``activity`` stays empty.)

Every equal set is an *alternative*; B itself is one. The most parsimonious alternative
(fewest effects, then fewest parameters, then the lowest BIC) is the one reported in
``effects``; the verdict is ``ambiguous`` when there is more than one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from exo_opt import effects as fx
from exo_opt.diagnosis.fitting import Deferred, Fit, Fitter, intervals_95, prior_terms
from exo_opt.diagnosis.plant import Plant, canonical


def separation_chi2(a: dict, b: dict, sigma: dict, channels: list[str], n_eff_ratio: float = 1.0) -> float:
    """S = (n_eff/N) Σ_c Σ_k ((a_ck − b_ck)/σ_c)² [χ² units, dimensionless]: how far two
    predictions (or two residual vectors) are apart in noise units over a recording."""
    return float(n_eff_ratio * sum(np.sum(((np.asarray(a[c]) - np.asarray(b[c])) / sigma[c]) ** 2)
                                   for c in channels))


@dataclass
class Alternative:
    """One effect set fitted as a competitor of the accepted set.

    fit: the exact full-rate fit; delta_loglik: n_eff log(χ²/χ²_B) against the accepted set;
    separation: S against the accepted set's predictions [χ² units]; activity: S of switching
    each effect off in this set [χ² units] (empty when the set failed another test); equal:
    explains the recording equally (module docstring)."""

    fit: Fit
    delta_loglik: float
    delta_bic: float
    separation: float
    activity: dict[str, float]
    rms_over_noise: dict[str, float]
    equal: bool = False
    failed: list[str] = field(default_factory=list)

    @property
    def names(self) -> list[str]:
        return list(self.fit.names)

    @property
    def n_params(self) -> int:
        return int(sum(len(fx.effect_class(n).parameters) for n in self.fit.names))

    def to_json(self) -> dict:
        return {"effects": self.names,
                "parameters": {n: self.fit.values(n) for n in self.fit.names},
                "evidence": {"delta_loglik": float(self.delta_loglik), "delta_bic": float(self.delta_bic),
                             "separation_chi2": float(self.separation),
                             "effect_activity_chi2": {k: float(v) for k, v in self.activity.items()},
                             "rms_over_noise": {k: float(v) for k, v in self.rms_over_noise.items()},
                             "chi2": float(self.fit.chi2), "equal": bool(self.equal),
                             "failed": list(self.failed)}}


def competitor_sets(accepted: list[str], testable: list[str], max_effects: int,
                    close: list[str] = ()) -> list[list[str]]:
    """Effect sets one step from ``accepted``: swaps of each member for each of its
    confounders (declared by either effect) and each candidate in ``close`` (whose own fit
    came within reach of the accepted one during the search), and additions of each
    confounder (canonical order, no duplicates)."""
    acc = canonical(accepted)
    conf = set()
    for e in acc:
        conf.update(c for c in fx.effect_class(e).confounders if c in testable)
        conf.update(c for c in testable if e in fx.effect_class(c).confounders)
    conf -= set(acc)
    swaps = [c for c in canonical(conf | set(close)) if c not in acc and c in testable]
    out, seen = [], {tuple(acc)}
    for e in acc:
        for c in swaps:
            s = tuple(canonical([n for n in acc if n != e] + [c]))
            if s not in seen:
                seen.add(s)
                out.append(list(s))
    if len(acc) < max_effects:
        for c in canonical(conf):
            s = tuple(canonical(acc + [c]))
            if s not in seen:
                seen.add(s)
                out.append(list(s))
    return out


POLISH_SETTLE = 0.5
"""The polish stops after a full Gauss–Newton step that lowered ½χ² by at most this much,
within 10 % of its prediction (the next step would gain a few hundredths of χ², far below
any margin the comparisons use), instead of differencing the simulation there once more."""


def polish(plant: Plant, fitter: Fitter, fit: Fit, max_iter: int = 20) -> Fit:
    """Refine a fit on the full-rate exact simulation (the fitting copy's optimum is a few
    of its own standard errors from the full-rate one, and full-rate χ² differences between
    competitors are what decide): the bounded Levenberg–Marquardt of
    :func:`~exo_opt.calibration.gauss_newton.bounded_gauss_newton` on
    r(θ) = ((y_c − ŷ_c(θ))/σ_c, (θ − off)/σ_prior) over all samples, started at the fit, in
    unknowns scaled by the priors (or the magnitude), with the Jacobian by forward differences
    of the exact simulation (step 10⁻⁴ of the scaled unknown, backwards at an upper bound:
    the exact model's memory and interpolation are piecewise linear, so differences see what
    the data see); trial points cost one simulation, and it settles after a step the model
    predicted to 10 % (:data:`POLISH_SETTLE`). The better of the two by full-rate χ² is
    returned, with its standard errors and 95 % intervals evaluated at the polished θ."""
    from exo_opt.calibration.gauss_newton import bounded_gauss_newton
    from exo_opt.diagnosis.fitting import with_values

    if not fit.theta:
        return fit
    defaults, finite, std, w_prior, prior0 = prior_terms(plant, fit.names)
    keys = [d.name for d in defaults]
    lo = np.array([d.lower for d in defaults], dtype=float)
    hi = np.array([d.upper for d in defaults], dtype=float)
    x0 = np.clip(np.array([fit.theta.get(k, d.nominal) for k, d in zip(keys, defaults)]), lo, hi)
    scale = np.where(finite, std, np.maximum(np.abs(x0), 1e-3))
    n_nom = len(plant.nominal_defaults())
    rec, chans = fitter.rec, plant.channels

    def resid(z):
        x = z * scale
        sim = fitter.simulate(with_values(fit.names, keys, x), x[:n_nom])
        r = [(rec[c] - sim[c]) / fitter.sigma[c] for c in chans]
        return np.concatenate(r + [(x - prior0) * w_prior])

    zlo, zhi = lo / scale, hi / scale

    def terms(z):  # ½‖r‖², Jᵀr, JᵀJ with J = ∂r/∂z by forward differences
        r = resid(z)
        J = np.empty((r.size, z.size))
        for j in range(z.size):
            h = 1e-4 * max(abs(z[j]), 1.0)
            h = -h if z[j] + h > zhi[j] else h
            e = np.zeros_like(z)
            e[j] = h
            J[:, j] = (resid(z + e) - r) / h
        return 0.5 * float(r @ r), J.T @ r, J.T @ J

    def cost(z):  # trial points: one simulation (terms reuses it if the point is accepted)
        r = resid(z)
        return 0.5 * float(r @ r)

    z, *_ = bounded_gauss_newton(terms, cost, x0 / scale, zlo, zhi, xtol=1e-8, ftol=1e-8, gtol=1e-8,
                                 max_iter=max_iter, settle=POLISH_SETTLE)
    new = fitter.evaluate(fit.names, dict(zip(keys, np.clip(z * scale, lo, hi))))
    if new.chi2 >= fit.chi2:
        return fit
    # the reported θ is the polished one: its errors and 95 % intervals are taken there (when
    # first read: a competitor that is set aside is compared by χ² only)
    new.se = Deferred(lambda: fitter.standard_errors(new))
    new.intervals = Deferred(lambda: intervals_95(new.theta, new.se))
    new.success, new.iterations, new.time_s = fit.success, fit.iterations, fit.time_s
    return new


def polish_could_matter(plant: Plant, fitter: Fitter, best: Fit, fit: Fit, margin: float,
                        safety: float = 100.0) -> bool:
    """Whether polishing ``fit`` (:func:`polish`) could make it an equal explanation beside
    ``best``. A polish lowers χ² by about what one Gauss–Newton step on the full-rate
    objective predicts, Δ = gᵀ(JᵀJ + W_p²)⁻¹g with g = Jᵀr − W_p²(θ − off) (J the fit's
    smooth-chain Jacobian interpolated to the full rate, r the exact weighted residuals,
    :meth:`~exo_opt.diagnosis.fitting.Fitter.scores`; W_p the prior weights). A competitor
    whose χ² lowered by ``safety`` × Δ still fails the likelihood test,
    n_eff log((χ² − safety·Δ)/χ²_B) > m, is taken to fail it polished too, and its polish is
    skipped. Measured on the bench's 20 k recording (every competitor of backlash + delay):
    the actual drop was 0.85–1.35 Δ near an optimum and 13 Δ for a fit far from one (offset
    + delay, χ² 6.0·10⁶ against 4.1·10⁴), hence the factor 100."""
    if not fit.theta or fit.chi2 <= best.chi2:
        return True
    defaults, _, _, w_prior, prior0 = prior_terms(plant, fit.names)
    x = np.array([fit.theta[d.name] for d in defaults])
    w2 = w_prior ** 2
    g, JtJ = fitter.gradient(fit)
    g = g - w2 * (x - prior0)
    H = JtJ + np.diag(w2)
    scale = np.sqrt(np.maximum(np.diag(H), 1e-300))
    step = np.linalg.lstsq(H / np.outer(scale, scale), g / scale, rcond=1e-12)[0] / scale
    drop = max(float(g @ step), 0.0)
    lowest = fit.chi2 - safety * drop
    if lowest <= best.chi2:
        return True
    ne = min(best.n_eff, fit.n_eff)
    return ne * np.log(lowest / max(best.chi2, 1e-300)) <= margin


def _activity(plant: Plant, fitter: Fitter, fit: Fit, sigma: dict, ratio: float) -> dict[str, float]:
    """S of switching each effect of ``fit`` off (the others at their fitted values)."""
    pred = {c: fitter.rec[c] - fit.residuals[c] for c in plant.channels}
    out = {}
    for e in fit.names:
        effs = [x for x in fit.effects() if x.name != e]
        sim = fitter.simulate(effs, fit.nominal_vector(plant))
        out[e] = separation_chi2(pred, sim, sigma, plant.channels, ratio)
    return out


def assess(plant: Plant, fitter: Fitter, best: Fit, other: Fit, sigma: dict, margin: float,
           explained_ratio: float, activity_chi2: float = 100.0) -> Alternative:
    """Compare a fitted competitor with the accepted fit (module docstring)."""
    ne = min(best.n_eff, other.n_eff)
    ratio = ne / max(best.n, 1)
    dll = float(ne * np.log(max(other.chi2, 1e-300) / max(best.chi2, 1e-300)))
    dbic = other.bic(ne) - best.bic(ne)
    sep = separation_chi2(best.residuals, other.residuals, sigma, plant.channels, ratio)
    rms = {c: v / sigma[c] for c, v in other.rms().items()}
    failed = []
    if any(v > explained_ratio for v in rms.values()):
        failed.append("residual above the noise floor")
    if abs(dll) > margin:
        failed.append("likelihood differs by more than the margin")
    if sep > margin:
        failed.append("predictions differ by more than the noise")
    # the activity check (one simulation per effect) decides only for a set that passes the others
    act = _activity(plant, fitter, other, sigma, ratio) if other.names and not failed else {}
    idle = [e for e, v in act.items() if v <= max(margin, activity_chi2)]
    if idle:
        failed.append("effect without influence: " + ", ".join(idle))
    return Alternative(other, dll, dbic, sep, act, rms, not failed, failed)


def parsimony_key(alt: Alternative) -> tuple:
    """Order of preference among equal explanations: fewer effects, fewer parameters, lower BIC."""
    return (len(alt.names), alt.n_params, alt.delta_bic)


def fit_competitors(plant: Plant, fitter: Fitter, best: Fit, close: list[str], testable: list[str],
                    sigma: dict, margin: float, explained_ratio: float, max_effects: int,
                    known: dict | None = None, note=None, activity_chi2: float = 100.0) -> list[Alternative]:
    """Fit every competitor set of ``best`` (:func:`competitor_sets`) and assess it; the
    accepted set comes first (separation 0, ``equal`` when its own effects are all active
    and it is at the floor). ``known``: fits made during the search, {tuple(names): Fit};
    a competitor is fitted from the accepted fit's values (before its polish: the starts the
    search's own swap fits used, so the fitter returns those fits again, :meth:`Fitter.fit`)
    and its new effects at their typical magnitude, and the better of that and its known fit
    is kept."""
    known = known or {}
    sets = competitor_sets(best.names, testable, max_effects, close)
    accepted = best
    if sets:  # refined only when there is something to compare it with
        best = polish(plant, fitter, best)
    own = assess(plant, fitter, best, best, sigma, margin, explained_ratio, activity_chi2)
    out = [own]
    for names in sets:
        new = [n for n in names if n not in best.names]
        if note is not None:
            note(f"competitor {' + '.join(names)}")
        start = {k: v for k, v in accepted.theta.items() if k.split(".", 1)[0] in names or "." not in k
                 or k.split(".", 1)[0] not in fx.available()}
        f = fitter.fit(names, start, also_from=new)
        old = known.get(tuple(canonical(names)))
        if old is not None and old.chi2 < f.chi2:
            f = old
        if polish_could_matter(plant, fitter, best, f, margin):
            f = polish(plant, fitter, f)
        out.append(assess(plant, fitter, best, f, sigma, margin, explained_ratio, activity_chi2))
    return out


def explanation(alts: list[Alternative], n: int) -> str:
    """One sentence: which sets the recording cannot tell apart, and why (in noise units)."""
    names = [" + ".join(a.names) or "nothing" for a in alts]
    worst = max((a.separation for a in alts), default=0.0)
    rms = np.sqrt(worst / max(n, 1))
    return (f"{' or '.join(names)}: this recording cannot tell them apart because their fitted predictions "
            f"differ by at most {rms:.2g} σ RMS (χ² {worst:.3g} over {n} samples, below the margin), "
            f"each at the noise floor")
